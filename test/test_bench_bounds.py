"""The bounds ``bench/bench_avoidance.py`` reports (``closed_loop.bounds``, ``sim.goal_feasibility``). For the point's figures: the overhead
bound, exact for a sphere, never longer than a path that really goes round, tighter than the
inscribed sphere for a long box; the acceleration bound, the braking deceleration head-on.
For the arm's: the --sim upper bound's flange and reach tests. The offline split of the
goals the shipped arm model can be at."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.closed_loop.bounds import (acceleration_lower_bound, arm_model_clearance_at_goal,
                                                       ball_detour, inscribed_radius, overhead_bound_from_appearance,
                                                       shortest_path_bound)
from dmp_obstacle_avoidance.control.config import POINT_ONLY
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.random_scenes import RandomScene
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle
from dmp_obstacle_avoidance.geometry.shapes import Box, Sphere
from dmp_obstacle_avoidance.sim.goal_feasibility import (arm_clearance_at_goal_any_posture, flange_blocked_at_goal,
                                                         goal_out_of_reach, wrist_reach)

START, GOAL = np.array([0.3, 0.0, 0.4]), np.array([0.7, 0.0, 0.4])


def polyline_length(points) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def test_the_bound_around_a_sphere_is_the_tangent_arc_tangent_path():
    sphere = Sphere([0.5, 0.0, 0.4], 0.08)
    a, r = 0.2, 0.08  # start and goal 0.2 m either side of the centre, on one line
    angle = np.pi - 2.0 * np.arccos(r / a)
    exact = 2.0 * np.sqrt(a * a - r * r) + r * angle
    bound = shortest_path_bound(START, GOAL, sphere, np.random.default_rng(0))
    assert abs(bound - exact) < 1e-9


def test_the_bound_never_exceeds_a_path_that_goes_round_and_beats_the_inscribed_sphere():
    long_box = Box([0.5, 0.0, 0.4], [0.24, 0.06, 0.06])  # along the path: the way over is long
    grown = long_box.rounded(0.045)
    over = np.array([START, [0.33, 0.0, 0.48], [0.67, 0.0, 0.48], GOAL])
    dense = np.vstack([np.linspace(p, q, 200) for p, q in zip(over[:-1], over[1:])])
    assert grown.signed_distance(dense).min() >= 0.0  # a feasible way round
    bound = shortest_path_bound(START, GOAL, grown, np.random.default_rng(0))
    inscribed = ball_detour(START, GOAL, long_box.center, inscribed_radius(long_box) + 0.045)
    assert inscribed < bound <= polyline_length(over)
    assert bound > float(np.linalg.norm(GOAL - START)) * 1.02


def test_no_bound_when_the_goal_is_within_the_clearance():
    near_goal = Sphere([0.7, 0.0, 0.45], 0.03)  # its surface 2 cm from the goal
    scene = Scene(START, GOAL, 1.0, [TimedObstacle(near_goal, 0.0)], name="near_goal")
    rs = RandomScene(scene, np.linspace(0.0, 1.0, 11), np.linspace(START, GOAL, 11), True, 0.2)
    assert overhead_bound_from_appearance(rs, 0.045) is None  # no path keeps the tool clear
    assert overhead_bound_from_appearance(rs, 0.005) >= 0.0


def test_the_flange_blocks_a_goal_only_when_it_stays_inside_the_obstacle_by_more_than_the_tolerance():
    """The --sim upper bound's second test: a sphere round the flange at the goal blocks it; one
    that only grazes the flange (inside by less than the 1 cm tolerance), or that leaves before
    the settling window ends, does not."""
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    goal = np.array([0.55, 0.1, 0.4])
    with ClosedLoop(judge_process=False) as loop:
        loop.simulator.place_at(goal)
        flange = loop.simulator.world.ee_pose()[0]

        def blocked(obstacle, vanish=np.inf):
            scene = Scene(START, goal, 1.0, [TimedObstacle(obstacle, 0.0, vanish)], name="flange")
            return flange_blocked_at_goal(loop.simulator, scene)
        assert blocked(Sphere(flange, 0.05))
        # beside the flange (about 5 cm in radius): 2 cm inside it blocks, 5 mm inside does not
        assert blocked(Sphere(flange + [0.08, 0.0, 0.0], 0.05))
        assert not blocked(Sphere(flange + [0.097, 0.0, 0.0], 0.05))
        assert not blocked(Sphere(flange, 0.05), vanish=1.5)
        assert not blocked(Sphere(flange + [0.3, 0.0, 0.0], 0.05))


def test_a_goal_out_of_the_flange_down_arms_reach_is_one_the_ik_cannot_reach_either():
    """The --sim upper bound's third test: a goal low and near the base puts the wrist nearer
    the shoulder than the elbow's limit allows (the IK stops centimetres off); one in the
    middle of the workspace is in reach (the IK gets there)."""
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    with ClosedLoop(judge_process=False) as loop:
        reach = wrist_reach(loop.simulator)
        np.testing.assert_allclose(reach.shoulder, [0.0, 0.0, 0.36], atol=1e-9)
        assert 0.40 < reach.nearest < 0.42 and reach.farthest == pytest.approx(0.82)
        for goal, out in (([0.37, 0.06, 0.28], True), ([0.5, 0.1, 0.4], False), ([0.6, -0.2, 0.5], False)):
            scene = Scene(START, np.array(goal), 1.0, [], name="reach")
            assert goal_out_of_reach(scene, reach) is out
            error = loop.simulator.place_at(goal)
            assert (error > 0.01) if out else (error < 1e-3), (goal, error)


def test_a_goal_just_inside_the_elbows_limit_is_in_reach_only_with_the_goal_tolerance():
    """``avoidance_arm_clear_at_goal`` reads the reach with no tolerance: a goal whose wrist would be
    5 mm nearer the shoulder than the elbow's limit allows is within the 1 cm goal tolerance (the
    IK stops millimetres short of it), but the arm cannot stand at it."""
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    with ClosedLoop(judge_process=False) as loop:
        reach = wrist_reach(loop.simulator)
        direction = np.array([0.4, 0.1, -0.2]) / np.linalg.norm([0.4, 0.1, -0.2])
        goal = reach.shoulder + (reach.nearest - 0.005) * direction - reach.wrist_from_point
        scene = Scene(START, goal, 1.0, [], name="edge_of_reach")
        assert goal_out_of_reach(scene, reach) is False
        assert goal_out_of_reach(scene, reach, tolerance=0.0) is True
        error = loop.simulator.place_at(goal)
        assert 0.004 < error < 0.01, error


def test_the_acceleration_bound_is_the_braking_deceleration_head_on():
    """Heading at 1 m/s straight at a sphere 3 cm away: no acceleration below v^2 / 2D (16.7 m/s^2)
    keeps the point out; heading away, none is needed."""
    t = np.linspace(0.0, 1.0, 1001)
    towards = np.outer(t, [1.0, 0.0, 0.0]) + START
    sphere = Sphere(START + [0.08, 0.0, 0.0], 0.05)
    scene = Scene(START, GOAL, 1.0, [TimedObstacle(sphere, 0.0)], name="head_on")
    rs = RandomScene(scene, t, towards, True, 0.03)
    assert acceleration_lower_bound(rs, 0.0) == pytest.approx(1.0 / (2 * 0.03), rel=1e-3)
    # 1 cm of clearance is 1 cm less room: v^2 / 2 (D - 1 cm)
    assert acceleration_lower_bound(rs, 0.01) == pytest.approx(1.0 / (2 * 0.02), rel=1e-3)
    away = RandomScene(scene, t, START - np.outer(t, [1.0, 0.0, 0.0]), True, 0.03)
    assert acceleration_lower_bound(away, 0.0) == 0.0


def test_a_goal_is_blocked_for_the_arm_model_when_a_tool_point_there_would_be_inside_the_obstacle():
    """A 3 cm sphere 8 cm above a flange-down goal: the inflated tool (4.5 cm) is clear of it at the
    goal, the flange above it (link 7 of the arm the IK puts there, 5.5 cm tall) is not, so the
    shipped controller's barrier stops short of that goal; with the controlled point alone, or the
    sphere 12 cm beside the goal, it is free."""
    goal = np.array([0.55, 0.0, 0.45])
    times = np.linspace(0.0, 3.0, 4)
    above = Scene(START, goal, 1.5, [TimedObstacle(Sphere(goal + [0.0, 0.0, 0.08], 0.03), 0.0)])
    beside = Scene(START, goal, 1.5, [TimedObstacle(Sphere(goal + [0.12, 0.0, 0.0], 0.03), 0.0)])
    assert arm_model_clearance_at_goal(above, times) < -0.01
    assert arm_model_clearance_at_goal(above, times, ControllerConfig(**POINT_ONLY)) == \
        pytest.approx(0.08 - 0.03 - 0.04 - 0.005, abs=1e-3)
    assert arm_model_clearance_at_goal(beside, times) > 0.02
    moving = Scene(START, goal, 1.5, [TimedObstacle(Sphere(goal + [0.12, 0.0, 0.10], 0.03,
                                                           velocity=[-0.04, 0.0, 0.0]), 0.0)])
    assert arm_model_clearance_at_goal(moving, times[:1]) > 0.0 > arm_model_clearance_at_goal(moving, times)


def test_a_goal_whose_wrist_is_inside_the_obstacle_is_blocked_in_every_posture_and_a_swivel_frees_an_elbow():
    """The offline ceiling for an arm that keeps its links clear (``avoidance_arm_ceiling``):
    a sphere round the wrist, 13 cm above a flange-down goal, is inside the arm in every posture the
    tool pointing down allows (links 6 and 7 move with the tool's pose); a small sphere round the
    IK's own elbow blocks that posture only, and another swivel of the elbow holds the goal clear;
    one far away leaves the arm clear at the query's reach. The IK's rest posture and held
    orientation are back afterwards."""
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    goal = np.array([0.55, 0.1, 0.4])
    with ClosedLoop(judge_process=False) as loop:
        sim = loop.simulator
        rest, held = sim.ik.q_rest.copy(), sim.ik.rotation_target.copy()
        sim.place_at(goal)
        elbow = sim.arm.data.oMi[4].translation.copy()

        def clearance(obstacle):
            return arm_clearance_at_goal_any_posture(
                sim, Scene(START, goal, 1.0, [TimedObstacle(obstacle, 0.0)], name="arm"))
        own, best = clearance(Sphere(goal + [0.0, 0.0, 0.13], 0.06))
        assert own < -0.05 and best < -0.05
        own, best = clearance(Sphere(elbow, 0.03))
        assert own < -0.01 and best > 0.0
        assert clearance(Sphere(goal + [0.0, 0.6, 0.0], 0.05)) == (pytest.approx(0.2), pytest.approx(0.2))
        np.testing.assert_array_equal(sim.ik.q_rest, rest)
        np.testing.assert_array_equal(sim.ik.rotation_target, held)
