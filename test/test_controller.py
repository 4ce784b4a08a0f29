"""ReactiveController core (no ROS): modes, movements, limits, stale state."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.geometry.shapes import Box, Sphere, min_signed_distance

START = np.array([0.5, -0.3, 0.5])
GOAL = np.array([0.5, 0.3, 0.5])


def run(controller, seconds, t0=0.0, dt=0.001, ideal_arm=True, on_tick=None):
    """Tick at dt; an ideal arm reports the setpoint as the measured state."""
    out = []
    for i in range(int(round(seconds / dt))):
        now = t0 + (i + 1) * dt
        sp = controller.tick(now, dt)
        if ideal_arm and sp is not None:
            controller.update_measurement(sp.position, sp.velocity, now)
        if on_tick:
            on_tick(now, sp)
        out.append(sp)
    return out


def fresh(**config):
    c = ReactiveController(config=ControllerConfig(**config))
    assert c.tick(0.0, 0.001) is None  # nothing before the first end-effector state
    c.update_measurement(START, None, 0.0)
    return c


def test_holds_before_goal_then_reaches_goal_and_holds():
    c = fresh()
    sps = run(c, 0.2)
    assert all(np.array_equal(sp.position, START) and not sp.velocity.any() for sp in sps)
    assert c.mode == "holding"
    assert c.set_goal(GOAL) is None
    sps = run(c, 5.0, t0=0.2)
    assert c.mode == "holding" and c.reason == "goal reached"
    assert np.linalg.norm(sps[-1].position - GOAL) < 0.003
    speeds = np.array([np.linalg.norm(sp.velocity) for sp in sps])
    assert speeds.max() > 0.3 and speeds[-1] == 0.0


def test_avoids_sphere_on_path_and_converges():
    c = fresh()
    sphere = Sphere([0.5, 0.0, 0.5], 0.08)
    c.upsert_obstacle(("scene", 0), sphere, 0.0)
    c.set_goal(GOAL)
    ys = np.array([sp.position for sp in run(c, 6.0)])
    assert min_signed_distance([sphere], ys).min() > 0.02
    assert np.linalg.norm(ys[-1] - GOAL) < 0.003
    nominal = fresh()
    nominal.set_goal(GOAL)
    ys0 = np.array([sp.position for sp in run(nominal, 6.0)])
    assert min_signed_distance([sphere], ys0).min() < 0  # the test can fail


def test_retarget_while_moving_is_smooth():
    c = fresh()
    c.set_goal(GOAL)
    sps = run(c, 0.8)
    new_goal = GOAL + np.array([0.0, 0.05, 0.06])  # within retarget_radius: the movement bends
    c.set_goal(new_goal)
    assert c.state.t > 0.7  # the same movement, retargeted
    sps += run(c, 6.0, t0=0.8)
    acc = np.array([sp.acceleration for sp in sps])
    assert np.abs(np.diff(acc, axis=0))[700:].max() < 0.2  # no acceleration step at the new goal
    assert np.linalg.norm(sps[-1].position - new_goal) < 0.003


def test_stop_decelerates_within_the_limit_then_holds():
    c = fresh(max_acceleration=5.0)
    c.set_goal(GOAL)
    run(c, 0.9)
    c.stop()
    sps = run(c, 0.5, t0=0.9)
    assert c.mode == "holding"
    assert max(np.linalg.norm(sp.acceleration) for sp in sps) <= 5.0 + 1e-9
    assert np.linalg.norm(sps[-1].velocity) == 0.0
    held = sps[-1].position
    assert np.allclose(run(c, 0.2, t0=1.4)[-1].position, held)


def test_a_paused_setpoint_gives_way_to_an_obstacle_moving_at_it():
    """Paused (the end-effector state stale): the DMP is frozen, but a sphere coming at 0.15 m/s
    (re-sent each tick, as a tracked or marker obstacle is) pushes the braked setpoint aside within
    the barrier, inside the acceleration limit; the same brake without the barrier lets it run into
    the held setpoint (the test can fail)."""
    def paused_under_sphere(barrier):
        c = fresh(barrier=barrier)
        c.set_goal(GOAL)
        run(c, 0.5)
        velocity = np.array([0.0, 0.0, -0.15])
        sphere = Sphere(c.position + [0.0, 0.0, 0.12], 0.05, velocity=velocity)

        def move_sphere(now, sp):
            c.upsert_obstacle(("scene", 0), sphere.moved(center=sphere.center + velocity * (now - 0.5)), now)
        sps = run(c, 1.0, t0=0.5, ideal_arm=False, on_tick=move_sphere)  # the last state came at 0.5 s
        gaps = [float(sphere.moved(center=sphere.center + velocity * (i + 1) * 0.001).signed_distance(sp.position))
                for i, sp in enumerate(sps)]
        return c, sps, gaps
    c, sps, gaps = paused_under_sphere(True)
    assert c.mode == "paused" and c.limit_counts.get("barrier", 0) > 0
    assert min(gaps) > 0.0
    assert max(np.linalg.norm(sp.acceleration) for sp in sps) <= c.config.max_acceleration + 1e-9
    assert all(np.all(np.isfinite(sp.position)) for sp in sps)
    _, _, unguarded = paused_under_sphere(False)
    assert min(unguarded) < 0.0


def test_stale_measurement_pauses_within_100_ms_and_resumes_the_same_movement():
    c = fresh()
    c.set_goal(GOAL)
    run(c, 0.5)
    movement, phase, speed = c.movement_index, c.state.x, float(np.linalg.norm(c.velocity))
    assert speed < 0.5  # the 100 ms promise: 50 ms to notice, then at most 50 ms braking at 10 m/s^2
    # the measurement stops arriving at t = 0.5
    sps = run(c, 0.3, t0=0.5, ideal_arm=False)
    assert c.mode == "paused" and c.reason == "end-effector state is stale" and c.at_rest
    rest = next(i for i, sp in enumerate(sps) if not sp.velocity.any())
    assert rest <= 100  # ticks of 1 ms after the last state
    assert rest >= 50 + speed / c.config.max_acceleration / 0.001 - 1  # braked, not stopped dead
    assert max(np.linalg.norm(sp.acceleration) for sp in sps) <= c.config.max_acceleration + 1e-9
    assert all(np.array_equal(sp.position, sps[-1].position) for sp in sps[rest:])
    # the DMP was frozen from the pause on (it ran 50 ticks before noticing): phase constant
    paused = [sp.phase for sp in sps[51:]]
    assert paused[0] < phase and all(x == paused[0] for x in paused) and c.state.x == paused[0]
    held = sps[-1].position
    c.update_measurement(held, np.zeros(3), 0.8)
    sps = run(c, 5.0, t0=0.8)
    assert c.movement_index == movement and c.pauses == 1  # the same movement, resumed
    assert np.linalg.norm(sps[0].position - held) < 1e-4  # from the held setpoint, no jump
    # and smoothly: from rest (zero acceleration) the command ramps at most max_jerk * dt per tick
    # (the DMP, stopped mid-movement, asks for 5 m/s^2 at once)
    acc = np.array([np.zeros(3)] + [sp.acceleration for sp in sps])
    steps = np.linalg.norm(np.diff(acc, axis=0), axis=1)
    assert steps.max() <= c.config.max_jerk * 0.001 + 1e-9 and np.linalg.norm(acc, axis=1).max() > 4.0
    assert np.linalg.norm(sps[-1].position - GOAL) < 0.003  # arrived


def test_limits_act_and_are_reported():
    c = fresh(max_velocity=0.2, workspace_max=[0.9, 0.1, 1.2])
    c.set_goal([0.5, 0.1, 0.5])
    sps = run(c, 0.01)
    c.config.workspace_max = [0.9, 0.05, 1.2]  # tighter than the goal: the box clips
    sps += run(c, 6.0, t0=0.01)
    assert max(np.linalg.norm(sp.velocity) for sp in sps) <= 0.2 + 1e-12
    assert any("velocity" in sp.limits for sp in sps)
    assert all(sp.position[1] <= 0.05 + 1e-12 for sp in sps)
    assert c.limit_counts["workspace"] > 0 and c.limit_counts["velocity"] > 0


def test_refuses_bad_inputs_and_output_stays_finite():
    c = fresh()
    assert "not finite" in c.update_measurement([np.nan, 0, 0], None, 1.0)
    assert "out of order" in c.update_measurement(START, None, -1.0)
    assert "not finite" in c.set_goal([np.inf, 0, 0])
    assert "workspace" in c.set_goal([5.0, 0, 0])
    # degenerate obstacles: the arm on an obstacle's centre, inside a box
    c.upsert_obstacle("s", Sphere(START, 0.05), 0.0)
    c.upsert_obstacle("b", Box(START + [0, 0.1, 0], [0.3, 0.05, 0.3]), 0.0)
    c.set_goal(GOAL)
    for sp in run(c, 4.0, dt=0.001) + run(c, 0.5, t0=4.0, dt=0.05):
        assert np.all(np.isfinite(sp.position)) and np.all(np.isfinite(sp.velocity))
        assert np.linalg.norm(sp.acceleration) <= c.config.max_acceleration + 1e-9


def test_reset_and_start():
    c = fresh(default_goal=[0.4, 0.2, 0.6])
    c.start()
    run(c, 0.5)
    c.reset()
    assert c.mode == "holding" and c.goal is None
    c.start()
    sps = run(c, 5.0, t0=0.5)
    assert np.linalg.norm(sps[-1].position - [0.4, 0.2, 0.6]) < 0.003


def test_config_validation():
    with pytest.raises(ValueError, match="workspace"):
        ControllerConfig(workspace_min=[0, 0, 0], workspace_max=[1, -1, 1]).validate()
    with pytest.raises(ValueError, match="feature_source"):
        ControllerConfig(feature_source="camera").validate()


def test_repeated_goal_is_a_heartbeat_not_a_restart():
    c = fresh()
    c.set_goal(GOAL)
    run(c, 5.0)
    assert c.mode == "holding" and c.reason == "goal reached"
    for i in range(5):  # the same goal again, as a publisher's heartbeat sends it
        c.set_goal(GOAL)
        assert c.mode == "holding"
    c.set_goal(START)
    run(c, 0.1, t0=10.0)
    c.stop()
    run(c, 1.0, t0=10.1)
    c.set_goal(START)  # after a stop the heartbeat does not restart the arm...
    assert c.mode == "holding"
    c.start()  # ...an explicit start does
    assert c.mode == "moving"


def test_far_new_goal_starts_a_fresh_movement_with_its_timing():
    c = fresh()
    c.set_goal(GOAL)
    run(c, 0.3)
    assert c.mode == "moving"
    c.set_goal(START)  # 0.6 m away: not a retarget
    assert c.state.t == 0.0 and c.state.x == 1.0
    speed_before = np.linalg.norm(c.velocity)
    sps = run(c, 0.3, t0=0.3)
    # continuous velocity at the switch, and the primitive's slow start (not a bare spring)
    assert np.linalg.norm(sps[0].velocity) == pytest.approx(speed_before, abs=0.02)
    assert abs(sps[-1].position[1] - sps[0].position[1]) < 0.05


def test_a_stall_of_the_controller_itself_is_not_taken_for_a_dead_feed():
    c = fresh()
    c.set_goal(GOAL)
    run(c, 0.5)
    # the controller's own process stalls for 80 ms (longer than ee_timeout); the states the arm
    # sent meanwhile are still queued when the next tick runs
    sp = c.tick(0.58, 0.08)
    assert c.mode == "moving" and c.pauses == 0
    c.update_measurement(sp.position, sp.velocity, 0.58)  # the queue drains
    run(c, 0.1, t0=0.58)
    assert c.mode == "moving" and c.pauses == 0
    # a feed that is really dead pauses on the first on-time tick after the stall
    c.tick(0.76, 0.08)
    assert c.mode == "moving"
    c.tick(0.761, 0.001)
    assert c.mode == "paused" and c.pauses == 1


@pytest.mark.system
def test_a_coupling_of_the_users_own_runs_on_the_numpy_tick():
    from dmp_obstacle_avoidance.coupling import steering_term
    calls = []

    def pastor(t, y, yd, obstacles, goal=None, tau=1.0):
        calls.append(len(obstacles))
        return sum(steering_term(y, yd, ob.center, gamma=3000.0) for ob in obstacles)

    c = ReactiveController(coupling=pastor)
    assert c.backend == "numpy"  # nothing to pack: the reference tick runs it
    c.update_measurement(START, None, 0.0)
    c.upsert_obstacle("s", Sphere([0.5, 0.0, 0.52], 0.05), 0.0)
    c.upsert_obstacle("far", Sphere([0.5, 0.0, 1.5], 0.05), 0.0)  # beyond influence_radius: culled
    c.set_goal(GOAL)
    sps = run(c, 3.0)
    assert calls and set(calls) == {1}
    assert max(np.linalg.norm(sp.coupling) for sp in sps) > 1.0


@pytest.mark.system
@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_obstacles_out_of_reach_change_nothing_and_cost_no_rows(backend):
    """200 small spheres a metre from the path beside one on it: the tick considers the one alone,
    and the setpoints are those of the one alone, bit for bit."""
    def path(crowd):
        c = fresh(backend=backend, movement_duration=1.0)
        c.upsert_obstacle("near", Sphere([0.5, 0.0, 0.53], 0.04), 0.0)
        for i in range(crowd):
            c.upsert_obstacle(("far", i), Sphere([0.3 + 0.002 * i, 1.2, 1.1], 0.01), 0.0)
        c.set_goal(GOAL)
        points = np.array([sp.position for sp in run(c, 0.8)])  # past the sphere on the path
        return points, c
    alone, _ = path(0)
    crowded, c = path(200)
    np.testing.assert_array_equal(alone, crowded)
    assert len(c.obstacle_layout().considered) == 1 and c.over_budget == 0 and len(c.registry.obstacles()) == 201


def test_more_obstacles_within_reach_than_the_budget_brake_the_movement_until_they_leave():
    c = fresh(obstacle_budget=4, movement_duration=1.0)
    c.set_goal(GOAL)
    run(c, 0.3)
    assert c.mode == "moving"
    ahead = c.position + np.array([0.12, 0.15, 0.0])
    for i in range(6):  # within the influence radius and the barrier's reach, beside the path
        c.upsert_obstacle(("crowd", i), Sphere(ahead + [0.03 * i, 0.0, 0.0], 0.01), 0.3)
    sps = run(c, 0.3, t0=0.3)
    assert c.mode == "paused" and c.reason == "more obstacles within reach than obstacle_budget: braking"
    assert c.over_budget == 2 and len(c.obstacle_layout().considered) == 4
    assert np.linalg.norm(sps[-1].velocity) == 0.0  # braked to rest
    assert all(np.linalg.norm(sp.acceleration) <= c.config.max_acceleration + 1e-9 for sp in sps)
    c.delete_obstacle(("crowd", 0))
    c.delete_obstacle(("crowd", 1))
    run(c, 2.5, t0=0.6)
    assert c.mode == "holding" and c.reason == "goal reached" and c.movement_index == 1  # the same movement
    assert np.linalg.norm(c.position - GOAL) < 0.003


def test_an_obstacle_wider_than_max_obstacle_size_is_refused_and_the_one_before_stays():
    c = fresh(max_obstacle_size=3.0)
    assert c.upsert_obstacle("a", Box([0.5, 0.0, 0.5], [0.1, 0.1, 0.1]), 0.0) is None
    reason = c.upsert_obstacle("a", Sphere([0.4, 0.0, 0.4], 0.5e9), 0.1)
    assert reason and "max_obstacle_size" in reason and "1e+09 m" in reason
    (kept,) = c.registry.obstacles()
    assert kept.kind == "box"
    assert c.upsert_obstacle("wall", Box([1.0, 0.0, 0.5], [0.05, 2.5, 1.5]), 0.2) is None  # 2.9 m across


def _arm_controller(**overrides):
    """A controller with the iiwa measured at its default posture, the end effector where it is."""
    from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q
    c = ReactiveController(config=ControllerConfig(**overrides))
    names = c.measured_arm.joint_names
    assert c.update_joint_state(names, DEFAULT_Q, 0.0) is None
    c.update_measurement(c.measured_arm.ee_position, np.zeros(3), 0.0)
    return c, names, list(DEFAULT_Q)


def test_malformed_joint_states_are_refused_and_the_last_ones_kept():
    c, names, q = _arm_controller()
    version = c.measured_arm.version
    bad = [(names[:-1], q[:-1], "missing"), (names, [np.nan] + q[1:], "finite"), (names, q[:3], "positions"),
           (["wrong"] * 7, q, "twice"), ([n + "_x" for n in names], q, "missing"), (names, [9.0] + q[1:], "limits")]
    for bad_names, bad_q, words in bad:
        reason = c.update_joint_state(bad_names, bad_q, 0.01)
        assert reason and words in reason, reason
    assert "out of order" in c.update_joint_state(names, q, -1.0)
    assert c.measured_arm.version == version  # nothing refused was taken
    np.testing.assert_array_equal(c.measured_arm.q, q)
    c.set_goal(c.measured_arm.ee_position + [0.0, 0.1, 0.0])
    for i in range(1, 200):
        sp = c.tick(i * 1e-3, 1e-3)
        c.update_measurement(sp.position, sp.velocity, i * 1e-3)
        c.update_joint_state(names, [np.inf] * 7, i * 1e-3)  # refused every time: the arm goes stale
        assert np.all(np.isfinite(sp.position)) and np.all(np.isfinite(sp.acceleration))
    assert c.mode is Mode.PAUSED and c.reason is Reason.JOINT_STATES_STALE and c.arm_status == "stale"


def test_joint_states_lost_mid_movement_pause_it_and_their_return_resumes_it():
    c, names, q = _arm_controller()
    goal = c.measured_arm.ee_position + np.array([0.0, 0.2, 0.0])
    c.set_goal(goal)
    now = 0.0
    for i in range(1, 3000):
        now = i * 1e-3
        sp = c.tick(now, 1e-3)
        c.update_measurement(sp.position, sp.velocity, now)
        lost = 300 <= i < 700
        if not lost:
            c.update_joint_state(names, q, now)
        if i == 650:
            assert c.mode is Mode.PAUSED and c.reason is Reason.JOINT_STATES_STALE
            assert c.at_rest  # braked to rest within the 350 ms since the timeout
        if c.reason is Reason.GOAL_REACHED:
            break
    assert c.pauses == 1 and c.reason is Reason.GOAL_REACHED and np.linalg.norm(c.position - goal) < 0.01


def test_without_joint_states_it_runs_with_the_tool_alone_unless_they_are_required():
    free = ReactiveController(config=ControllerConfig())
    free.update_measurement([0.5, 0.0, 0.4], np.zeros(3), 0.0)
    free.set_goal([0.5, 0.1, 0.4])
    free.tick(0.001, 0.001)
    assert free.mode is Mode.MOVING and free.arm_status.startswith("tool alone")
    held = ReactiveController(config=ControllerConfig(require_joint_states=True))
    held.update_measurement([0.5, 0.0, 0.4], np.zeros(3), 0.0)
    held.set_goal([0.5, 0.1, 0.4])
    for i in range(1, 20):
        held.tick(i * 1e-3, 1e-3)
        held.update_measurement([0.5, 0.0, 0.4], np.zeros(3), i * 1e-3)
    assert held.mode is Mode.PAUSED and held.reason is Reason.NO_JOINT_STATES and held.at_rest
    off = ReactiveController(config=ControllerConfig(arm_rows=False))
    assert off.measured_arm is None and off.arm_status == "off"
    assert off.update_joint_state(["anything"], [np.nan], 0.0) is None  # no arm: ignored


def test_with_the_tool_alone_the_point_keeps_the_tools_radius():
    """Before the first joint states the links have no rows, so the point's own rows keep the tool's
    radius (``obstacle_inflation``), as with ``arm_rows`` off; once the arm is measured the links' rows
    keep the flange and the wrist, and the point's keep ``point_clearance``."""
    config = ControllerConfig()
    sphere = Sphere([0.5, 0.0, 0.5], 0.08)
    c = fresh()
    c.upsert_obstacle(("scene", 0), sphere, 0.0)
    c.set_goal(GOAL)
    ys = np.array([sp.position for sp in run(c, 6.0)])
    assert c.arm_status.startswith("tool alone")
    assert c.obstacle_set.point_clearance() == config.obstacle_inflation
    assert min_signed_distance([sphere], ys).min() > config.obstacle_inflation
    assert np.linalg.norm(ys[-1] - GOAL) < 0.003
    measured, _, _ = _arm_controller()
    assert measured.arm_status == "measured" and measured.obstacle_set.point_clearance() == config.point_clearance


def test_late_ticks_do_not_change_the_movement():
    """A timer that fires late (every fourth tick 6 ms after the last) integrates each gap in one
    step: past a sphere the path stays within 1 mm of a punctual 1 kHz timer's (0.6 mm here). The
    sphere sits off the line from start to goal: on the line, which side the point passes is
    decided by rounding, and any change of the steps may flip it."""
    start, goal = np.array([0.5, -0.3, 0.5]), np.array([0.5, 0.3, 0.5])

    def run(gaps):
        c = ReactiveController(config=ControllerConfig(arm_rows=False, movement_duration=2.0))
        c.update_measurement(start, np.zeros(3), 0.0)
        c.upsert_obstacle(("s", 0), Sphere([0.52, 0.0, 0.49], 0.05), 0.0)
        c.set_goal(goal)
        t, path = 0.0, {}
        for gap in gaps:
            t += gap
            sp = c.tick(t, gap)
            c.update_measurement(sp.position, sp.velocity, t)  # an ideal arm
            path[round(t, 6)] = sp.position.copy()
        return path
    punctual = run([0.001] * 2500)
    late = run([0.001, 0.001, 0.001, 0.006] * 278)
    common = [t for t in late if t in punctual]
    assert len(common) > 1000
    assert max(float(np.linalg.norm(late[t] - punctual[t])) for t in common) < 1e-3
    assert min(float(np.linalg.norm(p - goal)) for p in punctual.values()) < 0.02  # it got past the sphere
