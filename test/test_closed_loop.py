"""Whole-arm avoidance through the closed loop (controller and arm simulator
cores, PyBullet physics, no ROS): the tool points, the links' null-space
avoidance, joint limits, and ``dmp-oa simulate``."""
import csv

import numpy as np
import pytest

from dmp_obstacle_avoidance.closed_loop.simulation import CSV_COLUMNS, ClosedLoop
from dmp_obstacle_avoidance.control.arm_points import ARM_POINTS_OFF
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.random_scenes import clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle, load_scene, scenario_path
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Sphere
from dmp_obstacle_avoidance.sim.link_avoidance import LinkAvoidanceConfig, capsule_segments
from dmp_obstacle_avoidance.sim.simulator import SimConfig

#: no coupling: what avoids is the barrier (on the tool points) and the IK's link avoidance
NO_COUPLING = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))
START, GOAL = np.array([0.55, -0.25, 0.45]), np.array([0.55, 0.25, 0.45])


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop() as closed:
        yield closed


def test_tall_cylinder_beside_the_wrist_path_is_avoided(loop):
    """A vertical cylinder 4 cm beside the end-effector path (the point with its 4 cm inflation
    just passes) towers over the wrist: the controlled point alone lets link 6 touch it; the
    tool points keep the whole arm clear and still reach the goal."""
    tall = Cylinder([0.62, 0.0, 0.6], 0.03, 0.3)
    scene = Scene(START, GOAL, 2.0, [TimedObstacle(tall, 0.0)], name="tall_cylinder")
    free = loop.run(Scene(START, GOAL, 2.0, [], name="free"), NO_COUPLING)
    assert clearance_along(scene.obstacles[0], free.t, free.y).min() > 0.035  # the point's own path is clear
    point_only = loop.run(scene, NO_COUPLING, config=ControllerConfig(**ARM_POINTS_OFF))
    assert point_only.contact, "without the tool points the wrist should touch the cylinder"
    assert point_only.closest_link in ("lbr_iiwa_link_6", "lbr_iiwa_link_7")
    whole = loop.run(scene, NO_COUPLING)
    assert whole.success, (whole.min_clearance, whole.closest_link, whole.goal_error)
    assert whole.min_clearance > 0.01


def test_the_null_space_moves_the_elbow_away_with_the_end_effector_still():
    """A box appears 6 mm beside the forearm near the elbow while the arm holds: the link
    avoidance swings the elbow away (the iiwa's one redundant direction), the end effector
    stays within 1 cm; without it the clearance stays where it was."""
    start = np.array([0.55, 0.0, 0.45])
    scene_free = Scene(start, start + [0.0, 0.0005, 0.0], 1.0, [], name="hold")
    with ClosedLoop() as closed:
        held = closed.run(scene_free, NO_COUPLING, settle=1.0)
        _, elbow, wrist = capsule_segments(closed.simulator.arm.model, closed.simulator.arm.data, held.q[-1])[1]
    near_elbow = wrist + 0.8 * (elbow - wrist)
    box = Box(near_elbow + np.array([0.0, 0.05, -0.12]), [0.06, 0.06, 0.06])
    scene = Scene(start, start + [0.0, 0.0005, 0.0], 1.0, [TimedObstacle(box, 0.3)], name="box_by_the_elbow")
    runs = {}
    for enabled in (True, False):
        with ClosedLoop(SimConfig(link_avoidance=LinkAvoidanceConfig(enabled=enabled))) as closed:
            runs[enabled] = closed.run(scene, NO_COUPLING, settle=3.0)
    on, off = runs[True], runs[False]
    appeared = int(np.searchsorted(on.t, 0.31))
    assert 0.0 < off.clearance[appeared] < 0.012  # the box is within reach of the forearm
    assert off.clearance[-1] < off.clearance[appeared] + 0.002  # nothing moves it without link avoidance
    assert on.clearance[-1] > on.clearance[appeared] + 0.005  # the elbow moved away
    assert not on.contact
    assert np.linalg.norm(on.y - start, axis=1).max() < 0.01  # the end effector stayed put
    assert on.closest_link in ("lbr_iiwa_link_3", "lbr_iiwa_link_4", "lbr_iiwa_link_5")


def test_a_box_under_the_forearms_path_is_avoided_by_the_null_space_with_the_end_effector_path_unchanged():
    """A box below and beside the forearm, on the side the reach sweeps it to, clear of the
    end effector and its tool: without link avoidance the forearm hits it; with it the elbow
    swivels away (null space only) and the end-effector path stays within 1 cm of the free one.
    The controller's forearm points are off so that only the IK can avoid."""
    config = ControllerConfig(forearm_point_offsets=[], forearm_point_radii=[], housing_point_offsets=[],
                              housing_point_radii=[])
    with ClosedLoop() as closed:
        free = closed.run(Scene(START, GOAL, 2.0, [], name="free"), NO_COUPLING, config=config)
        _, elbow, wrist = capsule_segments(closed.simulator.arm.model, closed.simulator.arm.data,
                                           free.q[len(free.q) // 2])[1]
    box = Box(elbow + 0.35 * (wrist - elbow) + np.array([0.0, 0.05, -0.10]), [0.06, 0.06, 0.06])
    timed = TimedObstacle(box, 0.0)
    assert clearance_along(timed, free.t, free.y).min() > 0.1  # far from the end-effector path
    scene = Scene(START, GOAL, 2.0, [timed], name="box_under_the_forearm")
    runs = {}
    for enabled in (True, False):
        with ClosedLoop(SimConfig(link_avoidance=LinkAvoidanceConfig(enabled=enabled))) as closed:
            runs[enabled] = closed.run(scene, NO_COUPLING, config=config)
    on, off = runs[True], runs[False]
    assert off.contact and off.closest_link in ("lbr_iiwa_link_4", "lbr_iiwa_link_5")
    assert on.success and on.min_clearance > 0.01, (on.min_clearance, on.closest_link)
    n = min(len(on.y), len(free.y))
    assert np.linalg.norm(on.y[:n] - free.y[:n], axis=1).max() < 0.01


def test_joint_limits_are_never_exceeded(loop):
    """The shipped scenarios and a few random scenes (not the tuning seed), every millisecond."""
    dmp = None
    scenes = [load_scene(scenario_path(name)) for name in ("sphere_mid_motion", "box", "cylinder_around",
                                                           "moving_obstacle", "two_obstacles")]

    def nominal(scene):
        run = rollout_scene(scene, NO_COUPLING, dmp, ControllerConfig(barrier=False), settle=0.0)
        return run.t, run.y
    scenes += [rs.scene for rs in random_scenes(3, 77, nominal)]
    for scene in scenes:
        run = loop.run(scene)
        assert run.joint_limits_kept, scene.name
        assert np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.y)), scene.name


def test_tool_points_touch_exactly_when_their_shifted_copies_do():
    """The controller's tool points: an obstacle copy grown by the point's radius (less the
    barrier's margin) and shifted by minus its offset is touched by the controlled point exactly
    when the point touches the obstacle grown by that much (flange down: the points are straight
    above)."""
    controller = ReactiveController(config=ControllerConfig())
    controller.update_measurement([0.5, 0.0, 0.4], [0.0, 0.0, 0.0], 0.0, orientation=[0.0, 1.0, 0.0, 0.0])
    sphere = Sphere([0.5, 0.1, 0.5], 0.05)
    controller.upsert_obstacle("s", sphere, 0.0)
    obstacles = controller.obstacles()
    config = controller.config
    n_tool, n_forearm = len(config.tool_point_offsets), len(config.forearm_point_offsets)
    n_housing = len(config.housing_point_offsets)
    # the coupling's grown obstacle, the barrier's exact one (the same for a sphere), then a copy per arm point
    assert n_tool and n_forearm and n_housing and len(obstacles) == 2 + n_tool + n_forearm + n_housing
    assert controller.obstacle_layout().coupling_rows == 1 and controller.obstacle_layout().barrier_first == 1
    points = controller.tool_points
    offsets = points[1:, :3] - points[0, :3]
    np.testing.assert_allclose(offsets[:n_tool], np.outer(config.tool_point_offsets, [0.0, 0.0, 1.0]), atol=1e-12)
    # the forearm points: from the wrist above the flange towards the shoulder's axis (x = y = 0), rising
    wrist = np.array([0.0, 0.0, config.wrist_offset])
    towards_elbow = offsets[n_tool + 1:n_tool + n_forearm] - wrist
    assert np.all(towards_elbow[:, 0] < -0.05) and np.all(towards_elbow[:, 2] > 0.0)
    np.testing.assert_allclose(np.linalg.norm(towards_elbow, axis=1), config.forearm_point_offsets[1:], atol=1e-9)
    # the housing points: as far along the forearm as configured, then sideways, square to the tool axis and
    # to the forearm (the reach is in the x-z plane here: sideways is along y)
    direction = towards_elbow[0] / np.linalg.norm(towards_elbow[0])
    housing = offsets[n_tool + n_forearm:] - wrist
    np.testing.assert_allclose(housing @ direction, config.housing_point_offsets, atol=1e-9)
    sideways = housing - np.outer(housing @ direction, direction)
    np.testing.assert_allclose(np.abs(sideways[:, 1]), config.housing_sideways, atol=1e-9)
    np.testing.assert_allclose(sideways[:, [0, 2]], 0.0, atol=1e-9)
    # the radius is the clearance a point keeps: the barrier keeps its margin from the copy grown by the rest
    radii = np.array(list(config.tool_point_radii) + list(config.forearm_point_radii)
                     + list(config.housing_point_radii)) - config.barrier_margin
    rng = np.random.default_rng(3)
    for y in rng.uniform([0.4, -0.1, 0.3], [0.6, 0.2, 0.6], (200, 3)):
        assert obstacles[1].signed_distance(y) == pytest.approx(
            float(sphere.signed_distance(y)) - config.obstacle_inflation, abs=1e-12)
        for copy, offset, radius in zip(obstacles[2:], offsets, radii):
            assert copy.signed_distance(y) == pytest.approx(float(sphere.signed_distance(y + offset)) - radius,
                                                            abs=1e-9)


def test_the_forearm_model_matches_the_iiwa(loop):
    """The controller's planar elbow-up model against pinocchio on the simulated arm: the
    estimated wrist is the real one and the elbow within 3 cm of the real one (the IK's rest
    posture keeps the swivel near, not at, the vertical plane)."""
    from dmp_obstacle_avoidance.control.arm_points import elbow_position
    sim = loop.simulator
    config = ControllerConfig()
    for target in ([0.55, -0.3, 0.45], [0.4, 0.3, 0.3], [0.6, 0.1, 0.6], [0.35, -0.35, 0.5]):
        sim.place_at(target)
        q = sim.world.joint_state()[0]
        _, elbow, wrist = capsule_segments(sim.arm.model, sim.arm.data, q)[1]
        ee = sim.arm.ee_position(q)
        assert np.linalg.norm(ee + [0.0, 0.0, config.wrist_offset] - wrist) < 0.005
        estimate = elbow_position(wrist, config.shoulder, config.upper_arm_length, config.forearm_length)
        assert np.linalg.norm(estimate - elbow) < 0.03, (target, estimate, elbow)


def _stl_vertices(path) -> np.ndarray:
    """The vertices of a binary STL (the iiwa's collision meshes)."""
    data = path.read_bytes()
    count = int.from_bytes(data[80:84], "little")
    facets = np.frombuffer(data[84:84 + 50 * count], dtype=np.dtype([("normal", "<3f4"), ("vertices", "<9f4"),
                                                                       ("attribute", "<u2")]))
    return facets["vertices"].reshape(-1, 3).astype(float)


def test_the_housing_points_cover_link_5_beside_the_wrist(loop):
    """Link 5 carries joint 6 in a housing on one side of the forearm: every vertex of its
    collision mesh by the wrist (link frame z > 6 cm) lies within 1.5 cm of the controller's
    spheres (measured 10-12 mm; the spheres over-reach elsewhere); without the housing points
    some lie over 3 cm out (measured 34-37 mm)."""
    import pybullet as pb
    import pybullet_data
    from pathlib import Path
    mesh = _stl_vertices(Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "meshes" / "link_5.stl")
    mesh = mesh[mesh[:, 2] > 0.06]
    sim, world = loop.simulator, loop.simulator.world
    link_5 = world.link_names.index("lbr_iiwa_link_5")

    def worst_gap(config, q):
        controller = ReactiveController(config=config)
        _, orientation = world.ee_pose()
        controller.update_measurement(sim.arm.ee_position(q), np.zeros(3), 0.0, orientation=orientation)
        spheres = controller.tool_points
        state = pb.getLinkState(world.robot, link_5, computeForwardKinematics=True, physicsClientId=world.client)
        vertices = mesh @ np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3).T + np.array(state[4])
        gaps = np.linalg.norm(vertices[:, None, :] - spheres[None, :, :3], axis=2) - spheres[None, :, 3]
        return float(gaps.min(axis=1).max())
    for target in ([0.55, -0.3, 0.45], [0.4, 0.3, 0.3], [0.6, 0.1, 0.6], [0.35, -0.35, 0.5], [0.5, 0.0, 0.25]):
        sim.place_at(target)
        q = sim.world.joint_state()[0]
        assert worst_gap(ControllerConfig(), q) < 0.015, target
        assert worst_gap(ControllerConfig(housing_point_offsets=[], housing_point_radii=[]), q) > 0.03, target


def test_a_bad_orientation_is_refused_and_keeps_the_last():
    controller = ReactiveController(config=ControllerConfig())
    assert controller.update_measurement([0.5, 0.0, 0.4], None, 0.0, orientation=[0.0, 1.0, 0.0, 0.0]) is None
    before = controller.tool_points.copy()
    for bad in ([np.nan, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 3.0, 0.0, 0.0], [1.0, 0.0]):
        reason = controller.update_measurement([0.5, 0.0, 0.4], None, 1.0, orientation=bad)
        assert reason and "orientation" in reason
    np.testing.assert_array_equal(controller.tool_points, before)
    # a tilted tool moves the points off the vertical
    assert controller.update_measurement([0.5, 0.0, 0.4], None, 2.0, orientation=[0.0, 0.9238795, 0.0, 0.3826834]) \
        is None
    assert abs(controller.tool_points[-1, 0] - 0.5) > 0.05


def test_simulate_cli_writes_one_csv_per_scene(tmp_path):
    from dmp_obstacle_avoidance.tools.cli import main
    out = tmp_path / "runs"
    assert main(["simulate", "--scene", str(scenario_path("sphere_mid_motion")), "box", "--out", str(out)]) == 0
    for name in ("sphere_mid_motion", "box"):
        with (out / f"{name}.csv").open() as f:
            rows = list(csv.reader(f))
        assert tuple(rows[0]) == CSV_COLUMNS
        data = np.array([[float(v) for v in row] for row in rows[1:]])
        assert np.allclose(np.diff(data[:, 0]), 0.001, atol=1e-9)  # one row per millisecond
        scene = load_scene(scenario_path(name))
        assert np.linalg.norm(data[-1, 1:4] - scene.goal) < 0.01
        present = data[:, 0] >= scene.obstacles[0].appear + 0.001
        assert np.all(np.isfinite(data[present, 11])) and data[present, 11].min() > 0.0
        assert data[:, 12].max() == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("iiwa_sim:\n  ros__parameters:\n    link_avoidance_influence: -1.0\n")
    assert main(["simulate", "--scene", "box", "--sim-params", str(bad), "--out", str(out)]) == 2


def test_the_clearance_judge_process_measures_what_the_loop_would():
    """The exact clearance measured in the second process equals the loop's own query, row for row."""
    scene = load_scene(scenario_path("two_obstacles"))
    with ClosedLoop(judge_process=False) as inline:
        expected = inline.run(scene)
    with ClosedLoop() as judged:
        run = judged.run(scene)
    assert run.judge_process and not expected.judge_process
    np.testing.assert_array_equal(run.q, expected.q)
    np.testing.assert_allclose(run.clearance, expected.clearance, rtol=0, atol=1e-9)
    assert run.closest_link == expected.closest_link and run.contacts.max() == expected.contacts.max() == 0


def test_a_run_does_not_depend_on_the_scene_before(loop):
    """The loop reuses one simulator: a scene placed after another runs exactly as in a fresh one."""
    first, second = load_scene(scenario_path("box")), load_scene(scenario_path("cylinder_around"))
    after_other = (loop.run(first), loop.run(second))[1]
    with ClosedLoop() as fresh:
        alone = fresh.run(second)
    np.testing.assert_array_equal(after_other.q, alone.q)
    np.testing.assert_array_equal(after_other.clearance, alone.clearance)


def test_a_placement_keeps_nothing_of_the_links_repulsion_in_the_scene_before():
    """A scene that ends with an obstacle beside the elbow leaves the IK's null-space repulsion
    acting; the next scene's start is placed as in a fresh simulator all the same (the jobs of
    ``dmp-oa simulate --jobs`` run scenes in other orders and must give the same CSVs)."""
    with ClosedLoop(judge_process=False) as loop:
        free = loop.run(Scene(START, GOAL, 1.5, [], name="free"), NO_COUPLING)
        elbow = capsule_segments(loop.simulator.arm.model, loop.simulator.arm.data, free.q[-1])[1][1]
        beside = Scene(START, GOAL, 1.5, [TimedObstacle(Sphere(elbow + np.array([0.0, 0.0, 0.15]), 0.05), 0.0)],
                       name="beside_the_elbow")
        loop.run(beside, NO_COUPLING)
        assert np.any(loop.simulator.ik._secondary != 0.0)  # the repulsion acted to the end: the check can fail
        loop.simulator.place_at(GOAL)
        after = loop.simulator.ik.q_ref.copy()
    with ClosedLoop(judge_process=False) as fresh:
        fresh.simulator.place_at(GOAL)
        np.testing.assert_array_equal(after, fresh.simulator.ik.q_ref)


def test_the_judge_gets_every_shape_and_timeline_back():
    """The scene crosses to the judge process as JSON in the scene format: every shape, pose, velocity and
    appear / vanish time comes back equal."""
    import json
    from dmp_obstacle_avoidance.closed_loop.judge import scene_to_json
    from dmp_obstacle_avoidance.control.random_scenes import random_obstacle
    from dmp_obstacle_avoidance.geometry.scenes import scene_from_dict
    rng = np.random.default_rng(5)
    timed = [TimedObstacle(random_obstacle(rng, kind, [0.5, 0.0, 0.4], [0.0, 0.05, 0.0]), 0.2 * i,
                           3.0 if i % 2 else np.inf) for i, kind in enumerate(("sphere", "ellipsoid", "cylinder", "box"))]
    scene = Scene(START, GOAL, 1.5, timed, name="all_shapes")
    back = scene_from_dict(json.loads(scene_to_json(scene)))
    assert back.name == "all_shapes" and back.duration == 1.5 and np.array_equal(back.goal, GOAL)
    for a, b in zip(scene.obstacles, back.obstacles):
        assert a.obstacle.same_as(b.obstacle) and a.appear == b.appear and a.vanish == b.vanish
