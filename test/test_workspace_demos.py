"""The default demonstration set: random workspace scenes passed over or around,
minimum-jerk through one or two via points; and the DMP fit it needs."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.control.random_scenes import DISTANCE, WORKSPACE
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.dmp.minimum_jerk import minimum_jerk, minimum_jerk_via, minimum_jerk_vias
from dmp_obstacle_avoidance.geometry.shapes import Box, Sphere
from dmp_obstacle_avoidance.learning import workspace_demos
from dmp_obstacle_avoidance.learning.workspace_demos import avoidance_vias, generate_workspace_trials


def test_two_via_points_minimum_jerk_is_rest_to_rest_through_both_and_c4():
    t = np.linspace(0.0, 1.2, 12001)
    start, goal = np.zeros(3), np.array([0.4, 0.1, 0.0])
    vias = [np.array([0.1, 0.05, 0.12]), np.array([0.3, 0.08, 0.12])]
    y = minimum_jerk_vias(t, start, vias, [0.4, 0.8], goal, 1.2)
    assert np.allclose(y[0], start) and np.allclose(y[-1], goal)
    assert np.allclose(y[4000], vias[0], atol=1e-9) and np.allclose(y[8000], vias[1], atol=1e-9)
    derivative = y
    for order in range(1, 4):  # no jump up to the jerk at either via point (the 4th is below the noise of finite differences)
        derivative = np.gradient(derivative, t, axis=0)
        steps = np.abs(np.diff(derivative[200:-200], axis=0)).max(axis=1)
        typical = np.median(steps)
        for k in (4000 - 200, 8000 - 200):
            assert steps[k - 3:k + 3].max() < 5 * max(typical, steps[k - 60:k - 30].max()), order
    v = np.gradient(y, t, axis=0)
    assert np.abs(v[0]).max() < 1e-3 and np.abs(v[-1]).max() < 1e-3
    # no via point: the straight reach; one: the one-via path
    assert np.allclose(minimum_jerk_vias(t, start, [], [], goal, 1.2), minimum_jerk(t, start, goal, 1.2))
    assert np.allclose(minimum_jerk_vias(t, start, vias[:1], [0.5], goal, 1.2),
                       minimum_jerk_via(t, start, vias[0], goal, 0.5, 1.2))
    with pytest.raises(ValueError, match="via_times"):
        minimum_jerk_vias(t, start, vias, [0.8, 0.4], goal, 1.2)


def test_a_long_obstacle_gets_two_via_points_and_a_compact_one_one():
    start, goal = np.array([0.4, -0.3, 0.4]), np.array([0.4, 0.3, 0.4])
    long_box = Box([0.4, 0.0, 0.38], [0.08, 0.30, 0.06])   # 30 cm along the path, low: over it
    mode, vias, _ = avoidance_vias(start, goal, long_box, 0.04)
    assert mode == "over" and len(vias) == 2
    assert all(v[2] >= 0.38 + 0.03 + 0.04 - 1e-9 for v in vias)   # the top plus the clearance
    sphere = Sphere([0.42, 0.0, 0.4], 0.05)   # 2 cm to the +x side of a reach along +y: around it on -x
    mode, vias, _ = avoidance_vias(start, goal, sphere, 0.04)
    assert mode == "left" and len(vias) == 1 and vias[0][0] < 0.4 - 0.05
    assert sphere.signed_distance(vias[0]) >= 0.04 - workspace_demos.SHIFT_STEP
    beside = Sphere([0.4, 0.0, 0.55], 0.05)                # 10 cm above the path: the hand stays on it
    assert avoidance_vias(start, goal, beside, 0.04) == ("straight", [], [])


def test_generated_set_is_deterministic_covers_the_workspace_and_is_clear():
    a = generate_workspace_trials(seed=5, n_subjects=2, scenes_per_subject=12)
    b = generate_workspace_trials(seed=5, n_subjects=2, scenes_per_subject=12)
    assert len(a) == len(b) == 2 * 12 * 2
    assert all(np.array_equal(x.y, y.y) and np.array_equal(x.t, y.t) for x, y in zip(a, b))
    lo, hi = np.array(WORKSPACE[0]), np.array(WORKSPACE[1])
    obstacle_trials = [tr for tr in a if tr.kind == "obstacle"]
    assert {tr.obstacles[0].kind for tr in obstacle_trials} == {"sphere", "ellipsoid", "cylinder", "box"}
    assert {tr.mode for tr in obstacle_trials} >= {"over", "left", "right"}
    for tr in obstacle_trials:
        start, goal = tr.y[0], tr.y[-1]
        assert np.all(start > lo - 0.01) and np.all(start < hi + 0.01) and np.all(goal > lo - 0.01)
        assert DISTANCE[0] - 0.01 <= np.linalg.norm(goal - start) <= DISTANCE[1] + 0.01
        assert tr.obstacles[0].signed_distance(tr.y).min() > 0.01      # at least half the subject's clearance
        # a bounded, human detour: never further than MAX_DETOUR (plus the widening) off the straight line
        along = (goal - start) / np.linalg.norm(goal - start)
        offsets = (tr.y - start) - np.outer((tr.y - start) @ along, along)
        assert np.linalg.norm(offsets, axis=1).max() <= 1.25 * workspace_demos.MAX_DETOUR + 0.01
        assert 95 <= (len(tr.t) - 1) / tr.duration <= 305
    # every scene has its obstacle-free reach, for the DMP
    assert sum(tr.kind == "baseline" for tr in a) == len(obstacle_trials)


def test_dmp_fit_weighs_each_demo_by_its_amplitude():
    """Random starts and goals: an axis that barely moves in one demo must not spoil
    the forcing term (its normalised target is noise over a tiny amplitude)."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.5, 400)
    demos = []
    for start, goal in [((0.4, -0.3, 0.4), (0.6, 0.3, 0.5)), ((0.5, 0.2, 0.3), (0.5005, -0.2, 0.6)),
                        ((0.6, 0.0, 0.5), (0.3, 0.1, 0.3))]:
        y = minimum_jerk(t, np.array(start), np.array(goal), 1.5) + rng.normal(0.0, 2e-4, (len(t), 3))
        demos.append((t, y))
    dmp = DMP(n_dims=3, amplitude_scaling=True).fit_many(demos)
    start, goal = np.array([0.35, 0.3, 0.6]), np.array([0.65, -0.1, 0.3])
    run = dmp.rollout(dt=0.002, y0=start, goal=goal, tau=1.5)
    reference = minimum_jerk(run.t, start, goal, 1.5)
    assert np.abs(run.y - reference).max() < 0.01
