"""Coupling features (thesis ch. 4, 5.1), the Pastor term and the coupling model."""
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from scipy.spatial.transform import Rotation

from conftest import minimum_jerk
from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety, steering_term
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere, min_signed_distance

coord = st.floats(-1.0, 1.0, allow_nan=False)
vec = st.tuples(coord, coord, coord).map(np.array)


def pastor_reference(y, yd, o, gamma, beta):
    """The literature's term with an independent rotation: scipy's rotvec."""
    v = o - y
    r = np.cross(v, yd)
    theta = math.acos(np.clip(v @ yd / (np.linalg.norm(v) * np.linalg.norm(yd)), -1, 1))
    rotated = Rotation.from_rotvec(0.5 * math.pi * r / np.linalg.norm(r)).apply(yd)
    return gamma * rotated * theta * math.exp(-beta * theta)


@settings(max_examples=100, deadline=None)
@given(y=vec, yd=vec, o=vec)
def test_steering_term_is_pastor_exactly(y, yd, o):
    v = o - y
    assume(np.linalg.norm(yd) > 1e-3 and np.linalg.norm(v) > 1e-3)
    assume(np.linalg.norm(np.cross(v, yd)) > 1e-3 * np.linalg.norm(v) * np.linalg.norm(yd))
    got = steering_term(y, yd, o, gamma=1000.0, beta=20 / math.pi)
    ref = pastor_reference(y, yd, o, 1000.0, 20 / math.pi)
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-9)
    # orthogonal to the velocity, pointing away from the obstacle side
    assert abs(got @ yd) < 1e-6 * (1 + np.linalg.norm(got) * np.linalg.norm(yd))
    assert got @ v <= 1e-9


def test_default_basis_size():
    basis = FeatureBasis.default()
    assert basis.n_features == 205
    assert basis.n_regressors == 615
    assert len(basis.feature_names()) == 205


@settings(max_examples=80, deadline=None)
@given(y=vec, yd=vec)
def test_features_orthogonal_and_away(y, yd):
    basis = FeatureBasis.default()
    ob = Sphere([0.2, 0.1, 0.0], 0.15)
    assume(np.linalg.norm(yd) > 1e-3 and ob.signed_distance(y) > 1e-3)
    phi = basis.evaluate(y, yd, [ob])
    grid = phi[:basis.n_grid_features].reshape(basis.n_points, -1, 3)
    points = basis._points([ob], y[None])[0, 0]
    for p, rows in zip(points, grid):
        v = p - y
        if np.linalg.norm(np.cross(v, yd)) < 1e-3 * np.linalg.norm(v) * np.linalg.norm(yd):
            continue
        assert np.all(np.abs(rows @ yd) < 1e-9 * (1 + np.abs(rows).sum()))
        assert np.all(rows @ v <= 1e-12)  # away from the point
    # phi_3 ("rotated" direction) is orthogonal to the velocity as well
    assert np.all(np.abs(phi[basis.n_grid_features:] @ yd) < 1e-9 * (1 + np.abs(phi).sum()))


def test_radial_phi3_points_away_from_centre():
    basis = FeatureBasis.from_config({"phi3_direction": "radial"})
    ob = Sphere([0.0, 0.0, 0.0], 0.1)
    y = np.array([0.3, 0.1, -0.2])
    phi3 = basis.evaluate(y, np.array([0.0, 1.0, 0.0]), [ob])[basis.n_grid_features:]
    for row, k in zip(phi3, basis.config.phi3_k):
        assert np.allclose(row, y / np.linalg.norm(y) * np.exp(-k * np.linalg.norm(y)))


def test_magnitude_falls_with_distance():
    basis = FeatureBasis.default()
    yd = np.array([1.0, 0.0, 0.0])
    norms = []
    ob = Sphere([0.0, 0.0, 0.0], 0.1)
    w = np.array([np.cos(0.3), np.sin(0.3), 0.0])  # heading 0.3 rad off the centre
    for gap in (0.05, 0.1, 0.2, 0.4, 0.8):
        y = -(0.1 + gap) * w
        norms.append(np.linalg.norm(basis.evaluate(y, yd, [ob]), axis=1))
    norms = np.array(norms)
    # phi_1 (centre: theta fixed along this line) and phi_3 fall with distance
    n_centre = len(basis.config.k) * len(basis.config.beta)
    fixed_angle = np.r_[0:n_centre, basis.n_grid_features:basis.n_features]
    assert np.all(np.diff(norms[:, fixed_angle], axis=0) < 0)
    assert np.all(np.diff(norms.sum(axis=1)) < 0)


@pytest.mark.parametrize("option", [
    {}, {"distance": "exp_squared"}, {"pi_minus_theta": True}, {"tau_scaled_velocity": True},
    {"surface_point": "closest"}, {"phi3_direction": "radial"}, {"relative_velocity": False},
])
def test_degenerate_inputs_never_nan(option):
    basis = FeatureBasis.from_config(option)
    shapes = [Sphere([0, 0, 0], 0.1), Box([0, 0, 0], [0.2, 0.2, 0.2]),
              Cylinder([0, 0, 0], 0.1, 0.3), Ellipsoid([0, 0, 0], [0.2, 0.1, 0.05])]
    cases = [
        (np.zeros(3), np.array([1.0, 0, 0])),        # on the centre
        (np.array([0.5, 0, 0]), np.zeros(3)),        # at rest
        (np.array([0.5, 0, 0]), np.array([-1.0, 0, 0])),  # head-on
        (np.array([0, 0, 0.5]), np.array([0, 0, -1.0])),  # head-on along the fallback axis
        (np.array([0.05, 0.02, 0.0]), np.array([0, 1.0, 0])),  # inside
        (np.array([0.1, 0, 0]), np.array([0, 0, 1e-300])),  # on the surface, tiny speed
        (np.array([1e6, -1e6, 1e6]), np.array([1e6, 1e6, 1e6])),  # huge
    ]
    for ob in shapes:
        for y, yd in cases:
            phi = basis.evaluate(y, yd, [ob], goal=np.array([1.0, 1.0, 1.0]), tau=2.0)
            assert np.all(np.isfinite(phi)), (ob, y, yd)


def test_head_on_approach_is_deflected():
    basis = FeatureBasis.default()
    ob = Sphere([0.5, 0, 0], 0.1)
    phi = basis.evaluate(np.zeros(3), np.array([1.0, 0, 0]), [ob])
    phi3 = phi[basis.n_grid_features:]
    # the centre gives theta = 0: phi_1 vanishes, phi_3 pushes along the fallback axis (z)
    assert np.all(phi3[:, 2] > 0) and np.allclose(phi3[:, :2], 0)


def test_batch_equals_stacked_evaluate():
    rng = np.random.default_rng(3)
    basis = FeatureBasis.from_config({"surface_point": "closest"})
    obstacles = [Box([0.3, 0, 0.2], [0.1, 0.2, 0.1], velocity=[0.1, 0, 0]),
                 Ellipsoid([0, 0.4, 0], [0.1, 0.2, 0.1], Rotation.random(random_state=1).as_quat())]
    Y = rng.normal(size=(40, 3)) * 0.4
    YD = rng.normal(size=(40, 3))
    goal = np.array([0.4, 0.1, 0.2])
    batch = basis.evaluate_batch(Y, YD, obstacles, goal=goal)
    stacked = np.stack([basis.evaluate(y, yd, obstacles, goal=goal) for y, yd in zip(Y, YD)])
    assert batch.shape == (40, basis.n_features, 3)
    assert np.max(np.abs(batch - stacked)) < 1e-12


def test_relative_velocity_of_moving_obstacle():
    basis = FeatureBasis.default()
    y, yd = np.zeros(3), np.array([0.0, 1.0, 0.0])
    moving = Sphere([0.3, 0.3, 0], 0.1, velocity=[0.0, 1.0, 0.0])
    # moving with the end effector: no relative velocity, no rotated features
    phi = basis.evaluate(y, yd, [moving])
    assert np.allclose(phi[:basis.n_grid_features], 0)


def test_goal_weighting_fades_obstacles_at_the_goal():
    basis = FeatureBasis.default()
    near_goal = Sphere([1.0, 0, 0], 0.1)
    w = basis.goal_weights([near_goal, Sphere([0.3, 0, 0], 0.1)], goal=np.array([1.12, 0, 0]))
    assert w[0] < 0.2 and w[1] > 0.99
    y, yd = np.array([0.7, 0.02, 0]), np.array([1.0, 0, 0])
    faded = basis.evaluate(y, yd, [near_goal], goal=np.array([1.12, 0, 0]))
    full = basis.evaluate(y, yd, [near_goal])
    assert np.allclose(faded, w[0] * full)
    off = FeatureBasis.from_config({"goal_distance_scale": 0.0})
    assert np.allclose(off.evaluate(y, yd, [near_goal], goal=np.array([1.12, 0, 0])), full)


def test_feature_config_validation(tmp_path):
    with pytest.raises(ValueError, match="surface_point"):
        FeatureBasis.from_config({"surface_point": "middle"})
    with pytest.raises(ValueError, match="unknown feature config keys"):
        FeatureBasis.from_config({"kk": [1]})
    with pytest.raises(ValueError, match="k must be finite"):
        FeatureBasis.from_config({"k": [1, float("nan")]})
    path = tmp_path / "basis.yaml"
    path.write_text("features:\n  k: [1, 3]\n  beta: ['10/pi', 2.0]\n  n_surface_points: 2\n")
    basis = FeatureBasis.from_config(path)
    assert basis.config.beta[0] == pytest.approx(10 / math.pi)
    assert basis.n_features == 4 * 2 * 2 + 2


def test_coupling_model_is_linear_in_weights():
    basis = FeatureBasis.default()
    rng = np.random.default_rng(0)
    W = rng.normal(size=(3, basis.n_regressors))
    model = CouplingModel(basis, W)
    ob = [Cylinder([0.3, 0.0, 0.0], 0.05, 0.4)]
    y, yd = np.array([0.0, 0.02, 0.01]), np.array([0.8, 0.0, 0.1])
    phi = basis.evaluate(y, yd, ob)
    assert np.allclose(model(0.0, y, yd, ob), W @ phi.reshape(-1))
    assert np.allclose(model(0.0, y, yd, []), 0)
    with pytest.raises(ValueError, match="shape"):
        CouplingModel(basis, W[:, :10])


def test_hand_tuned_matches_eq_5_1b():
    model = CouplingModel.hand_tuned(gamma=(100.0, 50.0, 5.0), k=2.0, beta=20 / math.pi)
    ob = [Sphere([0.3, 0.0, 0.0], 0.1)]
    y, yd = np.array([0.0, 0.05, 0.0]), np.array([1.0, 0.0, 0.0])
    phi = model.basis.evaluate(y, yd, ob)  # rows: phi_1 (centre), phi_2 (ray point), phi_3
    assert np.allclose(model(0.0, y, yd, ob), 100 * phi[0] + 50 * phi[1] + 5 * phi[2])
    # phi_1 with exp(-k d) is the Pastor term damped by distance
    d = np.linalg.norm(ob[0].center - y)
    assert np.allclose(phi[0], steering_term(y, yd, ob[0].center, 1.0, 20 / math.pi) * np.exp(-2 * d))


def test_safety_filter_clamps_and_projects():
    yd = np.array([1.0, 0.0, 0.0])
    c, acted = CouplingSafety(max_norm=5.0, project_orthogonal=True).apply(np.array([10.0, 30.0, 40.0]), yd)
    assert abs(c @ yd) < 1e-12 and np.linalg.norm(c) == pytest.approx(5.0)
    assert "coupling_clamp" in acted
    c, acted = CouplingSafety().apply(np.array([np.nan, 1.0, 0.0]), yd)
    assert np.all(np.isfinite(c)) and "coupling_nonfinite" in acted


def reach_demo():
    t = np.linspace(0.0, 1.0, 1000)
    return DMP().fit(t, minimum_jerk(t, [0.3, -0.3, 0.5], [0.3, 0.3, 0.5], 1.0))


@pytest.mark.system
def test_hand_tuned_coupling_avoids_sphere_on_path():
    """As movement_primitives tests its own term: random starts (10, seeded), sphere on the path."""
    dmp = reach_demo()
    model = CouplingModel.hand_tuned()
    goal = np.array([0.3, 0.3, 0.5])
    rng = np.random.default_rng(7)
    collided_without = 0
    for _ in range(10):
        y0 = np.array([0.3, -0.3, 0.5]) + rng.normal(0, 0.03, 3)
        sphere = [Sphere(np.array([0.3, 0.0, 0.5]) + rng.normal(0, 0.01, 3), 0.06)]
        coupling = lambda t, y, yd: model(t, y, yd, sphere, goal=goal)
        traj = dmp.rollout(dt=0.002, y0=y0, goal=goal, coupling=coupling, duration=3.0)
        assert min_signed_distance(sphere, traj.y).min() > 0
        assert np.linalg.norm(traj.y[-1] - goal) < 0.01
        nominal = dmp.rollout(dt=0.002, y0=y0, goal=goal, duration=3.0)
        collided_without += min_signed_distance(sphere, nominal.y).min() < 0
    assert collided_without == 10  # every scene really blocks the path


@pytest.mark.system
def test_projection_makes_every_static_scene_converge():
    SCENES = 16   # seeded: one or two obstacles of random shapes
    dmp = reach_demo()
    rng = np.random.default_rng(11)
    model = CouplingModel.hand_tuned(gamma=(2000.0, 2000.0, 50.0),
                                     safety=CouplingSafety(project_orthogonal=True))
    shapes = [lambda c: Sphere(c, rng.uniform(0.03, 0.1)),
              lambda c: Box(c, rng.uniform(0.04, 0.2, 3), Rotation.random(random_state=rng).as_quat()),
              lambda c: Cylinder(c, rng.uniform(0.03, 0.08), rng.uniform(0.1, 0.4)),
              lambda c: Ellipsoid(c, rng.uniform(0.03, 0.12, 3), Rotation.random(random_state=rng).as_quat())]
    converged = 0
    for i in range(SCENES):
        start = np.array([0.3, -0.3, 0.5]) + rng.normal(0, 0.05, 3)
        goal = np.array([0.3, 0.3, 0.5]) + rng.normal(0, 0.05, 3)
        obstacles = []
        while len(obstacles) < 1 + i % 2:
            ob = shapes[rng.integers(4)](start + rng.uniform(0.3, 0.7) * (goal - start) + rng.normal(0, 0.03, 3))
            if ob.signed_distance(goal) > 0.02 and ob.signed_distance(start) > 0.02:
                obstacles.append(ob)
        coupling = lambda t, y, yd: model(t, y, yd, obstacles, goal=goal)
        # dt = 4 ms keeps the rollouts cheap; the alpha_z = 25 system is stable there
        traj = dmp.rollout(dt=0.004, y0=start, goal=goal, coupling=coupling, duration=6.0)
        assert np.all(np.isfinite(traj.y))
        converged += np.linalg.norm(traj.y[-1] - goal) < 0.01
    assert converged == SCENES
