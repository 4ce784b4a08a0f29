"""Learning the coupling term from generated demonstrations, judged by unrolling."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.learning.coupling_fit import coupling_targets, evaluate_trial, learn_coupling, unroll
from dmp_obstacle_avoidance.learning.generator import generate_trials
from dmp_obstacle_avoidance.learning.demonstrations import DemoSet
from dmp_obstacle_avoidance.geometry.shapes import Sphere


@pytest.fixture(scope="module")
def sphere_set():
    trials = generate_trials(seed=1, n_subjects=2, shapes=("sphere",), repetitions=2)
    return DemoSet(trials).split(held_out_every=5)


@pytest.fixture(scope="module")
def learnt(sphere_set):
    train, _ = sphere_set
    return learn_coupling(train, method="ridge", corrective_iterations=2)


def test_targets_vanish_without_obstacle_effect(sphere_set):
    train, _ = sphere_set
    dmp, model, _, data = learn_coupling(train, method="ridge", corrective_iterations=0)
    baseline = train.baseline()[0]
    tt = coupling_targets(dmp, baseline)
    # low-passed (21 samples): the rest is twice-differentiated sensor noise
    smooth = lambda a: np.column_stack([np.convolve(a[:, j], np.ones(21) / 21, "valid") for j in range(3)])
    rms = lambda a: float(np.sqrt(np.mean(smooth(a)[10:-10] ** 2)))
    # a baseline trial needs (almost) no coupling; an avoidance trial needs a lot
    assert rms(tt.target) < 0.2 * rms(data.targets[0].target)
    assert data.X.shape[1] == 615


@pytest.mark.system
def test_unrolled_model_reproduces_held_out_trials(sphere_set, learnt):
    _, held = sphere_set
    dmp, model, reports, _ = learnt
    assert len(held.trials) >= 8
    for trial in held.trials:
        result = evaluate_trial(dmp, model, trial)
        assert not result.diverged
        assert np.all(result.nmse < 0.5), (trial.file, result.nmse)
        assert result.min_clearance > 0, trial.file
        assert result.goal_error < 0.01
    assert model.metadata["corrective_iterations"] == 2 and len(reports) == 3


@pytest.mark.system
def test_without_corrective_iterations_the_unrolled_model_collides(sphere_set):
    train, held = sphere_set
    dmp, model, _, _ = learn_coupling(train, method="ridge", corrective_iterations=0)
    clearances = [evaluate_trial(dmp, model, trial).min_clearance for trial in held.trials]
    assert min(clearances) < 0  # what the corrective iterations fix (section 7.4's feedback loop)


@pytest.mark.system
def test_no_divergence_on_random_unseen_scenes(learnt):
    dmp, model, _, _ = learnt
    rng = np.random.default_rng(42)
    for _ in range(16):  # seeded; the draws near the start or the goal are skipped
        start = np.array([0.45, -0.35, 0.40]) + rng.normal(0, 0.05, 3)
        goal = np.array([0.55, 0.35, 0.50]) + rng.normal(0, 0.05, 3)
        centre = start + rng.uniform(0.3, 0.7) * (goal - start) + rng.normal(0, 0.04, 3)
        sphere = Sphere(centre, rng.uniform(0.03, 0.12))  # sizes and positions not in training
        if sphere.signed_distance(goal) < 0.03 or sphere.signed_distance(start) < 0.03:
            continue
        traj = unroll(dmp, model, start, goal, rng.uniform(0.8, 2.5), [sphere], dt=0.004, duration_factor=3.0)
        assert np.all(np.isfinite(traj.y))
        assert np.abs(traj.y - goal).max() < 1.0
        assert np.linalg.norm(traj.y[-1] - goal) < 0.01


def test_shared_structure_is_rotation_equivariant(sphere_set):
    from scipy.spatial.transform import Rotation
    train, _ = sphere_set
    dmp, model, _, _ = learn_coupling(train, method="ridge", corrective_iterations=0, structure="shared")
    W = model.weights
    assert np.all(W[0, 1::3] == 0) and np.all(W[0, 2::3] == 0)
    assert np.array_equal(W[0, 0::3], W[1, 1::3]) and np.array_equal(W[0, 0::3], W[2, 2::3])
    # rotating the whole scene rotates the coupling term (no obstacle near the goal: no goal weighting)
    R = Rotation.from_euler("xyz", [0.4, -0.2, 1.0])
    y, yd, centre = np.array([0.1, 0.0, 0.0]), np.array([1.0, 0.2, 0.0]), np.array([0.3, 0.05, 0.02])
    c = model.raw(y, yd, [Sphere(centre, 0.06)])
    # (the sphere turns with the scene: its surface points are its local axis ends)
    c_rot = model.raw(R.apply(y), R.apply(yd), [Sphere(R.apply(centre), 0.06, orientation=R.as_quat())])
    assert np.linalg.norm(c) > 0.1
    assert np.allclose(c_rot, R.apply(c), atol=1e-9 * np.linalg.norm(c) + 1e-9)


@pytest.mark.system
def test_bounded_model_does_not_diverge_on_16_random_unseen_scenes(sphere_set):
    from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid
    train, _ = sphere_set
    dmp, model, reports, _ = learn_coupling(train, method="bounded", corrective_iterations=1)
    assert model.metadata["method"] == "bounded"
    assert max(max(abs(r.w_min), abs(r.w_max)) for r in reports) < 1e3  # the ridge refit keeps weights bounded
    rng = np.random.default_rng(7)
    scenes = 0
    while scenes < 16:  # seeded, four of each shape
        start = rng.uniform([0.3, -0.4, 0.35], [0.6, -0.2, 0.55])
        goal = rng.uniform([0.4, 0.2, 0.35], [0.7, 0.45, 0.6])
        centre = start + rng.uniform(0.3, 0.7) * (goal - start) + rng.normal(0, 0.03, 3)
        size = rng.uniform(0.03, 0.12)
        kind = scenes % 4
        obstacle = [Sphere(centre, size), Ellipsoid(centre, [size, 0.7 * size, 1.3 * size]),
                    Box(centre, [2 * size, 1.5 * size, size]), Cylinder(centre, 0.6 * size, 0.4)][kind]
        if obstacle.signed_distance(goal) < 0.03 or obstacle.signed_distance(start) < 0.03:
            continue
        scenes += 1
        traj = unroll(dmp, model, start, goal, rng.uniform(0.8, 2.5), [obstacle], dt=0.004, duration_factor=3.0)
        assert np.all(np.isfinite(traj.y)), obstacle
        assert np.abs(traj.y - goal).max() < 1.0, obstacle
        assert np.linalg.norm(traj.y[-1] - goal) < 0.01, obstacle
