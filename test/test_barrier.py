"""The collision barrier (control.barrier, compiled.barrier) through the controller's tick:
its guarantee on random scenes with a coupling that pushes *into* the obstacle, no deadlock
with the goal straight behind an obstacle, no acceleration steps, and no effect far away."""
import dataclasses

import numpy as np
import pytest

from dmp_obstacle_avoidance.common.limits import LimitFlag
from dmp_obstacle_avoidance.control.barrier import curvature_term
from dmp_obstacle_avoidance.control.config import POINT_ONLY
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.control.random_scenes import TUNING_SEED, clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Sphere

SEED = 7  # not the tuning seed
assert SEED != TUNING_SEED
#: Eq. 5.1b with negated gains and a radial phi_3: C_t pulls the point towards the obstacle
INTO = CouplingModel.hand_tuned(gamma=(-4000.0, -4000.0, -2000.0), phi3_direction="radial",
                                safety=CouplingSafety(max_norm=100.0, project_orthogonal=False))
ZERO = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))


def nominal(scene):
    run = rollout_scene(scene, ZERO, settle=0.0, config=ControllerConfig(barrier=False))
    return run.t, run.y


#: a seeded sample of bench/bench_barrier.py's 1,000-scene guarantee (0 contacts there too)
SAMPLE = 30


@pytest.fixture(scope="module")
def sample_scenes():
    scenes = [s for s in random_scenes(2 * SAMPLE, SEED, nominal) if s.fair][:SAMPLE]
    assert len(scenes) == SAMPLE and {s.shape for s in scenes} == {"sphere", "ellipsoid", "cylinder", "box"}
    assert sum(np.any(s.scene.obstacles[0].obstacle.velocity) for s in scenes) >= 4  # moving ones too
    return scenes


@pytest.mark.system
def test_the_barrier_keeps_the_point_out_of_random_scenes_against_a_coupling_that_pushes_in(sample_scenes):
    config = ControllerConfig()
    contacts, acted = [], 0
    for s in sample_scenes:
        run = rollout_scene(s.scene, INTO, config=config, settle=0.5)
        limit = max(config.max_acceleration, config.barrier_emergency_acceleration)  # the emergency's at most
        assert np.all(np.isfinite(run.y)) and np.linalg.norm(run.ydd, axis=1).max() <= limit + 1e-9
        clearance = float(clearance_along(s.scene.obstacles[0], run.t, run.y).min())
        acted += bool(run.limit_counts.get("barrier"))
        if clearance <= 0.0:
            contacts.append((s.scene.name, clearance))
    assert contacts == []
    assert acted > 0.9 * len(sample_scenes)  # the coupling really drove the point at the obstacles


@pytest.mark.system
def test_without_the_barrier_that_coupling_collides(sample_scenes):
    """The check above can fail: the same coupling, barrier off, hits most of the same obstacles."""
    hits = sum(float(clearance_along(s.scene.obstacles[0], r.t, r.y).min()) <= 0.0
               for s in sample_scenes for r in [rollout_scene(s.scene, INTO, config=ControllerConfig(barrier=False),
                                                              settle=0.5)])
    assert hits > 0.8 * len(sample_scenes)


@pytest.fixture(scope="module")
def real_arm():
    from dmp_obstacle_avoidance.sim.simulator import ArmSimulator
    sim = ArmSimulator()
    yield sim
    sim.close()


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_the_slide_goes_over_the_top_or_round_the_nearest_rim_as_configured(backend):
    """A level reach meets a box just off its line: its nearest rim is to the side (-y), its top
    3 cm higher. With ``barrier_over_the_top`` 1 the slide takes the point over the top, in the
    vertical plane of the reach; with 0 round the nearest rim, to the side. Both keep the tool's
    clearance and reach the goal."""
    zero = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))
    start, goal = np.array([0.35, 0.0, 0.35]), np.array([0.75, 0.0, 0.35])
    box = Box([0.55, 0.02, 0.35], [0.04, 0.05, 0.05])
    scene = Scene(start, goal, 1.5, [TimedObstacle(box, 0.0)], name="box_just_off_the_line")
    inflated = ControllerConfig().obstacle_inflation
    paths = {}
    for over_the_top in (1.0, 0.0):
        config = ControllerConfig(barrier_over_the_top=over_the_top, backend=backend, **POINT_ONLY)
        run = rollout_scene(scene, zero, None, config)
        assert clearance_along(scene.obstacles[0], run.t, run.y).min() > inflated
        assert np.linalg.norm(run.y[-1] - goal) < 0.002
        paths[over_the_top] = run.y
    assert np.abs(paths[1.0][:, 1]).max() < 1e-3 and paths[1.0][:, 2].max() > 0.41  # over the box
    assert paths[0.0][:, 1].min() < -0.04 and paths[0.0][:, 2].max() < 0.36         # beside it


@pytest.mark.parametrize("obstacle", [Sphere([0.5, 0.0, 0.45], 0.06),
                                      Box([0.5, 0.0, 0.45], [0.1, 0.08, 0.12]),
                                      Cylinder([0.5, 0.0, 0.45], 0.04, 0.3)], ids=lambda o: o.kind)
@pytest.mark.parametrize("coupling", ["default", "none"])
def test_no_deadlock_with_the_goal_straight_behind(obstacle, coupling, real_arm):
    """Start, obstacle centre and goal on one line (head-on): the point goes around and arrives, with
    the modelled arm's links' rows on (they keep the flange, which is wider than the point's own
    clearance, clear too: PyBullet's link shapes in the run's postures)."""
    scene = Scene(np.array([0.5, -0.3, 0.45]), np.array([0.5, 0.3, 0.45]), 1.5, [TimedObstacle(obstacle, 0.0)])
    choice = build_coupling()
    run = rollout_scene(scene, ZERO if coupling == "none" else choice.coupling, choice.dmp, settle=3.0)
    clearance = float(clearance_along(scene.obstacles[0], run.t, run.y).min())
    config = ControllerConfig()
    assert clearance > config.point_clearance + config.barrier_margin - 1e-3  # the point kept its own clearance
    from dmp_obstacle_avoidance.sim.goal_feasibility import arm_clearance_in_posture
    link_clearance = min(arm_clearance_in_posture(real_arm, q, obstacle) for q in run.q[::10])
    assert 0.0 < link_clearance < clearance  # the flange is wider than the point, and its rows kept it clear
    assert np.linalg.norm(run.y[-1] - scene.goal) < 0.01 and np.isfinite(run.reached_at)


@pytest.mark.parametrize("coupling_max, prevented", [(None, 1.5), (100.0, 2.0)])
def test_an_appearing_obstacle_changes_the_command_smoothly(coupling_max, prevented):
    """The coupling and the barrier switch on when the obstacle appears: the acceleration's change
    per tick stays within max_jerk * dt, and the hold at the goal does not step either; with the
    shipped clamp and with a coupling clamped at 100 m/s^2, whose switching on steps the command most."""
    scene = Scene(np.array([0.45, -0.3, 0.45]), np.array([0.55, 0.3, 0.5]), 1.5,
                  [TimedObstacle(Sphere([0.5, 0.02, 0.46], 0.05), 0.4)])
    choice = build_coupling(None if coupling_max is None else CouplingParameters(coupling_max=coupling_max))
    config = ControllerConfig()
    run = rollout_scene(scene, choice.coupling, choice.dmp, config)
    steps = np.linalg.norm(np.diff(run.ydd, axis=0), axis=1)
    assert steps.max() <= config.max_jerk * 0.001 + 1e-9
    appeared = np.searchsorted(run.t, 0.4)
    assert np.linalg.norm(run.coupling[appeared + 5]) > 1.0  # the obstacle did act
    unlimited = rollout_scene(scene, choice.coupling, choice.dmp, ControllerConfig(max_jerk=0.0))
    assert np.linalg.norm(np.diff(unlimited.ydd, axis=0), axis=1).max() > prevented * steps.max()  # what it prevents
    assert np.isfinite(run.reached_at) and np.linalg.norm(run.yd[-1]) == 0.0


def test_far_obstacles_leave_the_movement_alone():
    """Beyond the barrier's reach (and with no coupling) the path is the nominal one, bit for bit."""
    far = Scene(np.array([0.45, -0.3, 0.45]), np.array([0.55, 0.3, 0.5]), 1.5,
                [TimedObstacle(Box([0.5, 0.0, 1.1], [0.1, 0.1, 0.1]), 0.2)])
    alone = Scene(far.start, far.goal, far.duration, [])
    with_box = rollout_scene(far, ZERO)
    without = rollout_scene(alone, ZERO)
    assert with_box.limit_counts.get("barrier", 0) == 0
    assert np.array_equal(with_box.y, without.y)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_the_barrier_keeps_the_exact_clearance_past_a_box_edge(backend):
    """A straight reach passing 6 cm from a box's edge, beyond the 4.5 cm the point keeps: the
    barrier keeps the obstacle's exact growth (the box swept by a ball), which the path only nears
    (it strays 4.7 mm from the free path; 1.2 mm with ``barrier_slowdown: 2``); the box grown
    into a larger box (as the coupling's features see it, and as the barrier does with
    ``tool_points_coupling``) reaches over the path at the edge and pushes it aside by 20 mm
    (10 mm with the slow-down)."""
    start, goal = np.array([0.3, 0.0, 0.4]), np.array([0.7, 0.0, 0.4])
    edge = 0.06 / np.sqrt(2.0)  # the box's edge (along x) 6 cm from the path, diagonally below and beside it
    box = Box([0.5, -edge - 0.03, 0.4 - edge - 0.03], [0.1, 0.06, 0.06])
    scene = Scene(start, goal, 1.5, [TimedObstacle(box, 0.0)])
    # the same configuration without the box (the arm's rows off: the start, 0.3 m out, has the elbow
    # at its limit, whose row bends the start of the path)
    free = rollout_scene(Scene(start, goal, 1.5, []), ZERO, config=ControllerConfig(backend=backend, **POINT_ONLY))
    deviation = {}
    for exact in (True, False):
        config = ControllerConfig(backend=backend, tool_points_coupling=not exact, **POINT_ONLY)
        run = rollout_scene(scene, ZERO, config=config)
        # how far the path strays from the free one, whatever the timing (barrier_slowdown changes it)
        deviation[exact] = float(np.linalg.norm(run.y[:, None] - free.y[None, ::5], axis=2).min(axis=1).max())
        assert float(clearance_along(scene.obstacles[0], run.t, run.y).min()) > 0.045 - 1e-3
    assert deviation[True] < 0.5 * deviation[False] and deviation[False] > 0.006, deviation


@pytest.mark.system
@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_a_moving_obstacle_is_avoided_by_its_relative_velocity(backend):
    """A slow movement along +y and a sphere coming the other way at 0.1 m/s: the barrier acts on
    the closing speed (relative velocity) and the inflated tool stays clear (the controlled point
    alone: its rows keep obstacle_inflation)."""
    scene = Scene(np.array([0.5, -0.2, 0.5]), np.array([0.5, 0.2, 0.5]), 4.0,
                  [TimedObstacle(Sphere([0.5, 0.25, 0.5], 0.05, velocity=[0.0, -0.1, 0.0]), 0.0, 6.0)])
    run = rollout_scene(scene, ZERO, config=ControllerConfig(backend=backend, **POINT_ONLY), settle=3.0)
    clearance = clearance_along(scene.obstacles[0], run.t, run.y)
    assert clearance.min() > 0.04 and run.limit_counts.get("barrier", 0) > 100
    assert np.linalg.norm(run.y[-1] - scene.goal) < 0.01


def test_the_curvature_term_is_the_distance_hessian_along_the_velocity():
    """``u^T (Hess d) u``: ``|u_t|^2 / r`` beside a sphere (its distance's Hessian is
    ``(I - n n^T) / r``), zero along a box's face and along the normal, and zero within twice the
    difference's step of the surface, where it would reach near or inside it."""
    sphere = Sphere([0.5, 0.0, 0.5], 0.06)
    y = np.array([0.5, 0.0, 0.65])
    u = np.array([0.6, 0.2, -0.3])
    tangential = u[:2] @ u[:2]
    d = float(sphere.signed_distance(y))
    assert curvature_term(sphere, y, u, d) == pytest.approx(tangential / 0.15, rel=1e-4)
    grown = sphere.rounded(0.045)
    assert curvature_term(grown, y, u, float(grown.signed_distance(y))) == pytest.approx(tangential / 0.15, rel=1e-4)
    box = Box([0.5, 0.0, 0.5], [0.2, 0.2, 0.1])
    above = np.array([0.52, 0.01, 0.6])
    assert abs(curvature_term(box, above, np.array([0.5, -0.3, 0.0]), 0.05)) < 1e-6
    assert abs(curvature_term(sphere, y, np.array([0.0, 0.0, -1.0]), d)) < 1e-6
    assert curvature_term(sphere, np.array([0.5, 0.0, 0.5615]), u, 0.0015) == 0.0


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_with_the_curvature_term_the_point_follows_a_sphere_round(backend):
    """Head-on past a 6 cm sphere (start, centre and goal on one line). The condition with the
    curvature term is h'' itself, so the point may curve round the grown sphere as its surface
    curves away: its path is within 5 % of the shortest way round (tangent, arc, tangent;
    measured 3.5 %) and it passes within 1 cm of the 5 cm it keeps. With ``n . a`` alone (a
    sufficient condition) every curve towards the sphere is refused, the point leaves along
    each tangent and the path is longer and farther out (measured: 7.2 % longer than the shortest,
    never nearer than 6.1 cm). (The barrier's slow-down, off by default, stays off to see the term
    alone.)"""
    start, goal = np.array([0.5, -0.3, 0.45]), np.array([0.5, 0.3, 0.45])
    sphere = Sphere([0.5, 0.0, 0.45], 0.06)
    scene = Scene(start, goal, 1.5, [TimedObstacle(sphere, 0.0)])
    config = ControllerConfig(backend=backend, barrier_slowdown=1.0, **POINT_ONLY)
    kept, far = sphere.radius + config.obstacle_inflation + config.barrier_margin, 0.3
    shortest = 2.0 * np.sqrt(far ** 2 - kept ** 2) + kept * (np.pi - 2.0 * np.arccos(kept / far))
    overhead, closest = {}, {}
    for curvature in (True, False):
        run = rollout_scene(scene, ZERO, config=dataclasses.replace(config, barrier_curvature=curvature))
        overhead[curvature] = float(np.linalg.norm(np.diff(run.y, axis=0), axis=1).sum()) / shortest - 1.0
        closest[curvature] = float(clearance_along(scene.obstacles[0], run.t, run.y).min())
        assert np.linalg.norm(run.y[-1] - goal) < 0.01
    assert 0.0 <= overhead[True] < 0.05 and 0.045 < closest[True] < 0.06, (overhead, closest)
    assert overhead[False] > overhead[True] + 0.03 and closest[False] > closest[True] + 0.01, (overhead, closest)


def test_the_curvature_term_is_kept_for_the_controlled_point_and_the_tool_points():
    """The curvature term takes the point's velocity to be the controlled point's. That holds for
    the controlled point and the tool points (fixed offsets along the held tool axis): their
    barrier copies all get the term."""
    config = ControllerConfig(tool_point_offsets=[0.02, 0.06], tool_point_radii=[0.045, 0.06])
    c = ReactiveController(config=config)
    c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
    c.tick(0.001, 0.001)
    for k, x in enumerate((0.45, 0.55)):
        c.upsert_obstacle(("a", k), Sphere([x, 0.0, 0.5], 0.05), 0.0)
    layout = c.obstacle_layout()
    barrier = c.obstacles()[layout.barrier_first:]
    assert layout.curvature_rows == 2 * 3 and len(barrier) == 2 * 3
    tool_radii = sorted(r - config.barrier_margin for r in config.tool_point_radii) * 2
    assert sorted(ob.rounding for ob in barrier[2:]) == sorted(tool_radii)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_the_barrier_slows_the_dmp_down_and_the_release_is_gentle(backend):
    """Head-on past a 6 cm sphere. While the barrier slides the point round, the DMP's velocity
    and the point's part ways; at the release the DMP's damping closes the gap within ~40 ms:
    7.4 m/s^2 there without the slow-down (the default). With ``barrier_slowdown: 2`` (``tau``
    doubled while the barrier acts, returning over 0.1 s) that peak is 3.4 m/s^2 (measured),
    the path is no longer, and the movement still settles at its goal, later (2.1 s against
    1.7). With ``barrier_slowdown_correction: 5`` the slow-down follows the size of the
    barrier's correction: in between."""
    start, goal = np.array([0.5, -0.3, 0.45]), np.array([0.5, 0.3, 0.45])
    scene = Scene(start, goal, 1.5, [TimedObstacle(Sphere([0.5, 0.0, 0.45], 0.06), 0.0)])
    config = ControllerConfig(backend=backend, **POINT_ONLY)
    assert config.barrier_slowdown == 1.0 and config.barrier_slowdown_correction == 0.0
    runs = {slowdown: rollout_scene(scene, ZERO, config=dataclasses.replace(config, barrier_slowdown=slowdown))
            for slowdown in (1.0, 2.0)}
    peak, length = {}, {}
    for slowdown, run in runs.items():
        acting = (run.limit_flags & LimitFlag.BARRIER) != 0
        assert acting.sum() > 100 and np.all(run.time_scale[acting] == slowdown)
        assert run.time_scale[-1] < 1.01 and np.isfinite(run.reached_at)
        assert np.linalg.norm(run.y[-1] - goal) < 0.01
        assert float(clearance_along(scene.obstacles[0], run.t, run.y).min()) > 0.045 - 1e-3
        peak[slowdown] = float(np.linalg.norm(run.ydd, axis=1).max())
        length[slowdown] = float(np.linalg.norm(np.diff(run.y, axis=0), axis=1).sum())
    assert peak[2.0] < 0.5 * peak[1.0] and peak[1.0] > 5.0, peak
    assert length[2.0] < 1.01 * length[1.0] and runs[2.0].reached_at > runs[1.0].reached_at
    graded = rollout_scene(scene, ZERO, config=dataclasses.replace(config, barrier_slowdown=2.0,
                                                                   barrier_slowdown_correction=5.0))
    acting = (graded.limit_flags & LimitFlag.BARRIER) != 0
    assert 1.0 < graded.time_scale[acting].min() < graded.time_scale[acting].max() <= 2.0
    assert peak[2.0] < float(np.linalg.norm(graded.ydd, axis=1).max()) < peak[1.0]


def test_the_links_margin_falls_near_the_goal_alike_in_both_backends():
    """``common.barrier_margin.link_margin``: ``barrier_margin`` from ``barrier_goal_radius`` out,
    ``barrier_goal_margin`` within half of it, linear between; no goal (or the goal margin not
    smaller) keeps the margin. The compiled tick's copy is the same function, and a link row's
    bound moves by exactly ``k0`` times the margin it gives up."""
    from dmp_obstacle_avoidance.common.barrier_constants import (LR_EE, LR_MAP, LR_OBSTACLE, LR_POINT, LR_RADIUS,
                                                                  LR_SETPOINT, LR_WIDTH)
    from dmp_obstacle_avoidance.common.barrier_margin import link_margin
    from dmp_obstacle_avoidance.compiled.tick import link_margin_step
    from dmp_obstacle_avoidance.control.barrier import link_conditions
    from dmp_obstacle_avoidance.control.moving_step import barrier_config
    expected = {-1.0: 0.005, 0.0: 0.002, 0.015: 0.002, 0.0225: 0.0035, 0.03: 0.005, 0.2: 0.005}
    for distance, margin in expected.items():
        assert link_margin(0.005, 0.002, 0.03, distance) == pytest.approx(margin, abs=1e-12), distance
    assert link_margin(0.005, 0.008, 0.03, 0.0) == 0.005 and link_margin(0.005, 0.002, 0.0, 0.0) == 0.005
    rng = np.random.default_rng(2)
    for _ in range(200):
        args = rng.uniform([0.0, 0.0, 0.0, -0.05], [0.02, 0.02, 0.1, 0.1])
        assert link_margin_step(*args) == link_margin(*args)
    sphere = Sphere([0.5, 0.0, 0.5], 0.05)
    row = np.zeros((1, LR_WIDTH))
    row[0, LR_OBSTACLE], row[0, LR_RADIUS] = 0, 0.04
    row[0, LR_POINT:LR_POINT + 3] = [0.5, 0.0, 0.5 + 0.05 + 0.04 + 0.01]  # 1 cm above the sphere
    row[0, LR_MAP:LR_MAP + 9] = np.eye(3).reshape(-1)
    y = np.array([0.5, 0.0, 0.3])
    row[0, LR_EE:LR_EE + 3] = row[0, LR_SETPOINT:LR_SETPOINT + 3] = y
    config = barrier_config(ControllerConfig(barrier_margin=0.005, barrier_k0=225.0, barrier_goal_margin=0.002,
                                             barrier_goal_radius=0.03))
    away = link_conditions(row, [sphere], y, np.zeros(3), config, goal=y + [0.0, 0.1, 0.0])[1]
    at_goal = link_conditions(row, [sphere], y, np.zeros(3), config, goal=y)[1]
    no_goal = link_conditions(row, [sphere], y, np.zeros(3), config)[1]
    np.testing.assert_allclose(away, no_goal)
    np.testing.assert_allclose(away - at_goal, 225.0 * 0.003, rtol=1e-9)


def test_a_link_row_keeps_the_link_clear_where_the_arm_lags_its_setpoint():
    """A link row places its link where the arm would be at the setpoint (``p_w + M (y - y_w)``)
    and where it is, lagging its setpoint as measured, carried with the setpoint's motion since
    (``p_w + M (y - s_w)``), and bounds the nearer. An arm measured 6 mm past its setpoint towards
    a sphere (a batch of physics steps carried an old setpoint on) gets the bound of a link 6 mm
    nearer than the setpoint alone says; lagging away from it, or not at all, the setpoint's. Both
    ticks alike. (The link 6 of a random scene's arm, held against a cylinder at a goal it cannot
    reach, rested touching it with the batches of a busy machine:
    ``test_an_arm_held_short_of_a_blocked_goal_on_a_busy_machine_comes_to_rest_clear``.)"""
    from dmp_obstacle_avoidance.common.barrier_constants import (LR_EE, LR_MAP, LR_OBSTACLE, LR_POINT, LR_RADIUS,
                                                                  LR_SETPOINT, LR_WIDTH)
    from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES
    from dmp_obstacle_avoidance.compiled.links import link_conditions as compiled_links
    from dmp_obstacle_avoidance.compiled.packing import obstacle_row
    from dmp_obstacle_avoidance.control.barrier import ACTIVATION, link_conditions
    from dmp_obstacle_avoidance.control.moving_step import barrier_config
    config = barrier_config(ControllerConfig(barrier_margin=0.005, barrier_k0=225.0, barrier_k1=30.0))
    sphere = Sphere([0.5, 0.0, 0.5], 0.05)
    setpoint = np.array([0.5, 0.0, 0.3])  # commanded when the joint states came in, and now

    def bounds(lag):
        """The row's bound with the arm measured ``lag`` (m, along z) from its setpoint; the link
        1 cm above the sphere where the arm is at the setpoint."""
        row = np.zeros((1, LR_WIDTH))
        row[0, LR_OBSTACLE], row[0, LR_RADIUS] = 0, 0.04
        row[0, LR_POINT:LR_POINT + 3] = [0.5, 0.0, 0.5 + 0.05 + 0.04 + 0.01 + lag]
        row[0, LR_MAP:LR_MAP + 9] = np.eye(3).reshape(-1)
        row[0, LR_EE:LR_EE + 3] = setpoint + [0.0, 0.0, lag]
        row[0, LR_SETPOINT:LR_SETPOINT + 3] = setpoint
        numpy_bound = link_conditions(row, [sphere], setpoint, np.zeros(3), config)[1]
        normals, bound, capsules, points = np.zeros((1, 3)), np.zeros(1), np.zeros(1, np.int64), np.zeros((1, 3))
        m = compiled_links(row, 1, np.array([KIND_CODES["sphere"]], np.int64), np.array([obstacle_row(sphere)]),
                           setpoint, np.zeros(3), config.margin, config.joint_limit_margin, config.k0, config.k1,
                           config.emergency_gain, ACTIVATION, normals, bound, capsules, points,
                           np.zeros(1, np.int64), np.zeros(1, np.int64), 0)
        assert m == len(numpy_bound) == 1
        np.testing.assert_allclose(bound, numpy_bound, rtol=0, atol=1e-9)
        return float(numpy_bound[0]), points[0]

    on_setpoint, at = bounds(0.0)
    np.testing.assert_allclose(at, [0.5, 0.0, 0.6], atol=1e-12)
    past, at = bounds(-0.006)       # the arm 6 mm nearer the sphere than its setpoint
    np.testing.assert_allclose(at, [0.5, 0.0, 0.594], atol=1e-12)
    assert past - on_setpoint == pytest.approx(225.0 * 0.006, rel=1e-9)
    behind, at = bounds(0.006)      # 6 mm further from it: the setpoint's placement is the nearer
    np.testing.assert_allclose(at, [0.5, 0.0, 0.6], atol=1e-12)
    assert behind == pytest.approx(on_setpoint, abs=1e-12)


def test_the_stiff_bound_takes_over_only_where_the_soft_condition_has_not_held():
    """``common.barrier_bound``: inside the soft condition's invariant set (``h >= 0``, ``h' >=
    -lambda h``) the soft bound holds, on random states, and for a link row's small excursion past
    its margin; a point inside the margin and fast towards the obstacle gets the stiff one; a zero
    gain is the soft bound alone."""
    from dmp_obstacle_avoidance.common.barrier_bound import condition_bound
    c = ControllerConfig()
    k0, k1, gain = c.barrier_k0, c.barrier_k1, c.barrier_emergency_gain
    lam = 0.5 * k1
    rng = np.random.default_rng(3)
    for h, rate in zip(rng.uniform(0.0, 0.2, 2000), rng.uniform(0.0, 3.0, 2000)):
        hdot = -lam * h + rate - 1.0 if rate > 1.0 else -lam * h * rate  # h' >= -lambda h
        bound, stiff = condition_bound(h, hdot, 0.005, k0, k1, gain)
        assert not stiff and bound == -k1 * hdot - k0 * h
    assert not condition_bound(-0.0005, -0.05, 0.005, k0, k1, gain)[1]  # least h -1.6 mm: the soft one holds
    bound, stiff = condition_bound(-0.0019, -0.3, 0.005, k0, k1, gain)  # 3 mm from a 5 mm margin at 0.3 m/s
    assert stiff and bound == pytest.approx(2 * gain * 0.3 + gain ** 2 * 0.0019)
    assert condition_bound(-0.0019, -0.3, 0.005, k0, k1, 0.0) == (pytest.approx(k1 * 0.3 + k0 * 0.0019), False)
    assert not condition_bound(-0.006, -0.3, 0.005, k0, k1, gain)[1]  # touching already: the soft one
