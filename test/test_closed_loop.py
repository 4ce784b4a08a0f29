"""Whole-arm avoidance through the closed loop (controller and arm simulator
cores, PyBullet physics, no ROS): the controller's link rows from the measured
arm, the tool points, the links' null-space avoidance, joint limits, and
``dmp-oa simulate``."""
import csv

import numpy as np
import pytest

from dmp_obstacle_avoidance.closed_loop.busy_machine import late_ticks, physics_batches
from dmp_obstacle_avoidance.closed_loop.simulation import CSV_COLUMNS, ClosedLoop
from dmp_obstacle_avoidance.control.config import POINT_ONLY
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.control.random_scenes import clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle, load_scene, scenario_path
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Sphere
from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
from dmp_obstacle_avoidance.sim.simulator import SimConfig

#: no coupling: what avoids is the barrier (the controlled point's and the links' rows) and the IK's link avoidance
NO_COUPLING = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))
START, GOAL = np.array([0.55, -0.25, 0.45]), np.array([0.55, 0.25, 0.45])


def elbow_and_wrist(arm, q):
    """The elbow (joint 4) and the wrist (joint 6) of the iiwa at ``q``."""
    arm.forward(q)
    return arm.data.oMi[4].translation.copy(), arm.data.oMi[6].translation.copy()


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop() as closed:
        yield closed


def test_tall_cylinder_beside_the_wrist_path_is_avoided(loop):
    """A vertical cylinder 4 cm beside the end-effector path (the point with its 4 cm inflation
    just passes) towers over the wrist: the controlled point alone lets link 6 touch it; the
    links' rows keep the whole arm clear and still reach the goal."""
    tall = Cylinder([0.62, 0.0, 0.6], 0.03, 0.3)
    scene = Scene(START, GOAL, 2.0, [TimedObstacle(tall, 0.0)], name="tall_cylinder")
    free = loop.run(Scene(START, GOAL, 2.0, [], name="free"), NO_COUPLING)
    assert clearance_along(scene.obstacles[0], free.t, free.y).min() > 0.035  # the point's own path is clear
    point_only = loop.run(scene, NO_COUPLING, config=ControllerConfig(**POINT_ONLY))
    assert point_only.contact, "without the links' rows the wrist should touch the cylinder"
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
        elbow, wrist = elbow_and_wrist(closed.simulator.arm, held.q[-1])
    near_elbow = wrist + 0.8 * (elbow - wrist)
    box = Box(near_elbow + np.array([0.0, 0.05, -0.12]), [0.06, 0.06, 0.06])
    scene = Scene(start, start + [0.0, 0.0005, 0.0], 1.0, [TimedObstacle(box, 0.3)], name="box_by_the_elbow")
    runs = {}
    for enabled in (True, False):  # the controller's link rows off: only the IK's null space can move the elbow
        with ClosedLoop(SimConfig(link_avoidance=LinkAvoidanceConfig(enabled=enabled))) as closed:
            runs[enabled] = closed.run(scene, NO_COUPLING, config=ControllerConfig(**POINT_ONLY), settle=3.0)
    on, off = runs[True], runs[False]
    appeared = int(np.searchsorted(on.t, 0.31))
    assert 0.0 < off.clearance[appeared] < 0.012  # the box is within reach of the forearm
    assert off.clearance[-1] < off.clearance[appeared] + 0.002  # nothing moves it without link avoidance
    assert on.clearance[-1] > on.clearance[appeared] + 0.005  # the elbow moved away
    assert not on.contact
    assert np.linalg.norm(on.y - start, axis=1).max() < 0.01  # the end effector stayed put
    assert on.closest_link in ("lbr_iiwa_link_3", "lbr_iiwa_link_4", "lbr_iiwa_link_5")


def test_a_forearm_pushed_into_a_box_it_passes_below_is_kept_clear_by_either_layer():
    """A box below and beside the forearm, on the side the reach sweeps it to, far from the end
    effector's path: with neither the controller's link rows nor the IK's null space the forearm
    hits it. The link rows alone keep it clear (the end effector gives way, or brakes); the null
    space alone does too (the elbow swivels, the end-effector path stays within 1 cm)."""
    with ClosedLoop() as closed:
        free = closed.run(Scene(START, GOAL, 2.0, [], name="free"), NO_COUPLING, config=ControllerConfig(**POINT_ONLY))
        elbow, wrist = elbow_and_wrist(closed.simulator.arm, free.q[len(free.q) // 2])
    box = Box(elbow + 0.35 * (wrist - elbow) + np.array([0.0, 0.05, -0.10]), [0.06, 0.06, 0.06])
    timed = TimedObstacle(box, 0.0)
    assert clearance_along(timed, free.t, free.y).min() > 0.1  # far from the end-effector path
    scene = Scene(START, GOAL, 2.0, [timed], name="box_under_the_forearm")
    runs = {}
    for rows, null_space in ((False, False), (True, False), (False, True)):
        config = ControllerConfig() if rows else ControllerConfig(**POINT_ONLY)
        with ClosedLoop(SimConfig(link_avoidance=LinkAvoidanceConfig(enabled=null_space))) as closed:
            runs[rows, null_space] = closed.run(scene, NO_COUPLING, config=config)
    neither, rows_only, null_only = runs[False, False], runs[True, False], runs[False, True]
    assert neither.contact and neither.closest_link in ("lbr_iiwa_link_4", "lbr_iiwa_link_5")
    assert not rows_only.contact and rows_only.min_clearance > 0.0, (rows_only.min_clearance,
                                                                      rows_only.closest_link)
    assert null_only.success and null_only.min_clearance > 0.01, (null_only.min_clearance, null_only.closest_link)
    n = min(len(null_only.y), len(free.y))
    assert np.linalg.norm(null_only.y[:n] - free.y[:n], axis=1).max() < 0.01


def test_a_goal_under_a_sphere_is_stopped_short_of_without_contact(loop):
    """The goal lies 4.5 cm below a sphere's surface: the controlled point with its inflation fits
    there, the wrist above it cannot (no posture of the arm holds the tool down at that goal with
    its links clear). The controller stops short and no link touches."""
    from dmp_obstacle_avoidance.sim.goal_feasibility import arm_clearance_at_goal_any_posture
    goal = np.array([0.55, 0.1, 0.35])
    sphere = Sphere(goal + np.array([0.0, 0.0, 0.045 + 0.07]), 0.07)
    scene = Scene(START, goal, 2.0, [TimedObstacle(sphere, 0.0)], name="goal_under_a_sphere")
    assert float(sphere.signed_distance(goal)) > 0.04  # the point alone would fit
    assert arm_clearance_at_goal_any_posture(loop.simulator, scene, samples=10).best < -0.01  # the arm cannot
    run = loop.run(scene, NO_COUPLING)
    assert not run.contact and run.min_clearance > 0.0, (run.min_clearance, run.closest_link)
    assert run.goal_error > 0.02  # stopped short
    assert np.all(np.isfinite(run.y))


def test_a_way_round_past_the_elbows_reach_is_held_where_the_arm_can_follow():
    """An ellipsoid over a goal near the base (a scene of the physics bench, seed 11): the barrier's
    way round goes under it towards the base, where the wrist is nearer the shoulder than the
    elbow's lower limit, less a margin of 0.02 rad (the IK's and the rows'), lets it be. Without the
    joint-limit rows the setpoint goes there, the IK stops the elbow at its bound, the arm falls
    behind (3.8 mm; 1 cm, and link 6 grazing the ellipsoid, with 0.05 rad; with the shipped 0.01 the
    way round is within the elbow's reach), is pushed past the IK's bound and comes nearer the
    ellipsoid (by 0.9 mm: the links' rows place the lagging arm where it is; 1.3 mm when they placed
    it at its setpoint); with them the setpoint stays where the arm follows (the elbow within its
    margin) and every link stays over 1 mm clear, short of the goal (no posture holds it)."""
    from dmp_obstacle_avoidance.arm.ik import IKGains
    from dmp_obstacle_avoidance.geometry.shapes import Ellipsoid
    ellipsoid = Ellipsoid([0.5287, 0.0513, 0.3643], [0.0573, 0.0557, 0.0811])
    scene = Scene(np.array([0.5734, 0.0477, 0.5632]), np.array([0.4844, 0.0526, 0.2750]), 1.83,
                  [TimedObstacle(ellipsoid, 0.52)], name="ellipsoid_over_a_goal_near_the_base")
    margin = 0.02
    with ClosedLoop(SimConfig(ik=IKGains(limit_margin=margin))) as loop:
        elbow_bound = loop.simulator.arm.lower[3] + margin
        held = loop.run(scene, NO_COUPLING, config=ControllerConfig(joint_limit_margin=margin))
        free = loop.run(scene, NO_COUPLING, config=ControllerConfig(joint_limit_margin=margin, joint_limit_rows=False))

    def lag(run):
        return float(np.linalg.norm(run.setpoint - run.y, axis=1).max())
    assert not held.contact and held.min_clearance > 0.001, (held.min_clearance, held.closest_link)
    assert lag(held) < 0.002 and held.q[:, 3].min() > elbow_bound - 0.002, (lag(held), held.q[:, 3].min())
    assert held.goal_error > 0.02
    assert lag(free) > max(0.003, 4 * lag(held)) and free.q[:, 3].min() < elbow_bound, (lag(free), free.q[:, 3].min())
    assert free.min_clearance < held.min_clearance - 0.0005, (free.min_clearance, held.min_clearance)


def test_a_forearm_held_beside_a_box_at_the_goal_swivels_the_elbow_round_to_clear_it(loop):
    """A tilted box beside a goal (a scene of the physics bench, seed 17): in the IK's own posture there
    the forearm is against the box, and the clearance along the self-motion stays flat for over a
    radian of swivel. The links' repulsion alone follows that flat gradient and stops the elbow with
    the forearm a millimetre from the box, where the barrier holds the setpoint short of the goal.
    The swivel search (``arm.swivel``) finds the clear postures further round, and the elbow swings
    there: the end effector reaches the goal, every link clear, the end effector held on its path."""
    # the bench's values to the last digit (a tilted box)
    box = Box([0.4915277680879674, -0.1573054384548674, 0.5692438008576008],
              [0.07421149996693753, 0.13987154624639045, 0.08497425315617235],
              orientation=[0.25317941224405544, 0.4472183639836284, 0.7353262047989944, -0.44180458651701326])
    scene = Scene(np.array([0.5603113433960915, -0.3199756914935297, 0.6430102727649067]),
                  np.array([0.42737261557384726, -0.03225526851794147, 0.4797090659348079]), 2.3722064342047267,
                  [TimedObstacle(box, 0.0960624004758817)], name="box_beside_the_goal")
    shipped = build_coupling()  # the default model, as the bench ran it
    links = loop.simulator.link_repulsion.config
    try:
        links.swivel_search = False
        stuck = loop.run(scene, shipped.coupling, shipped.dmp)
    finally:
        links.swivel_search = True
    swung = loop.run(scene, shipped.coupling, shipped.dmp)
    assert not stuck.contact and not swung.contact, (stuck.min_clearance, swung.min_clearance)
    assert stuck.goal_error > 0.01, stuck.goal_error
    assert swung.goal_error < 0.003 and swung.min_clearance > 0.001, (swung.goal_error, swung.min_clearance)
    assert float(np.linalg.norm(swung.setpoint - swung.y, axis=1).max()) < 0.01
    # the elbow went round: the base and shoulder joints far from where the repulsion alone left them
    # (q1 0.40 -> 0.78 rad, q2 0.15 -> 1.43 rad when this was written)
    assert abs(swung.q[-1, 0] - stuck.q[-1, 0]) > 0.2 and abs(swung.q[-1, 1] - stuck.q[-1, 1]) > 0.8


def test_a_swivel_far_round_the_self_motion_is_reached_within_the_rollouts_window():
    """A tilted ellipsoid beside a goal (a scene of the rollout bench, seed 3): where the arm arrives,
    its forearm is against the ellipsoid and the links' rows hold the setpoint 2 cm short; the clear
    postures of that pose lie about 3.4 rad of elbow swivel round, the clearance rising all the way.
    The swivel search chooses them, and the posture task pulls the elbow there. At the IK's own
    posture gain (2 1/s) it takes 2.7 s, and the run ends (``rollout_scene``'s settle window) first;
    at the swivel's gain (``SwivelConfig.posture_gain``) the goal is reached within it, every link
    clear. ``dmp-oa rollout``'s modelled arm (``control.rollout.modelled_arm``), no physics."""
    from dmp_obstacle_avoidance.control.rollout import modelled_arm
    from dmp_obstacle_avoidance.geometry.shapes import Ellipsoid
    # the bench's values (its rotation matrix as a quaternion)
    ellipsoid = Ellipsoid([0.46171353059439396, 0.00533705907040174, 0.4618181289270627],
                          [0.04434034267411922, 0.05716666348927814, 0.06827604990701627],
                          orientation=[0.8467131666741413, -0.3736930556863964, -0.377359252885291,
                                       -0.03209840765936157])
    scene = Scene(np.array([0.5311740959588852, -0.13547115825654255, 0.5562383422774722]),
                  np.array([0.4259151478714468, 0.12110795183430123, 0.36711096109453106]), 1.9476673823014359,
                  [TimedObstacle(ellipsoid, 0.3919134800116085)], name="ellipsoid_by_the_goal")
    shipped = build_coupling()
    arm = ReactiveController(config=ControllerConfig()).measured_arm  # the shipped controller's arm model
    swivel = modelled_arm(arm).ik.swivel.config
    gain = swivel.posture_gain
    try:
        swivel.posture_gain = 2.0
        slow = rollout_scene(scene, shipped.coupling, shipped.dmp)
    finally:
        swivel.posture_gain = gain
    fast = rollout_scene(scene, shipped.coupling, shipped.dmp)
    assert gain > 2.0
    assert np.linalg.norm(slow.y[-1] - scene.goal) > 0.01 and slow.reached_at == np.inf
    assert np.linalg.norm(fast.y[-1] - scene.goal) < 0.003 and fast.reached_at < slow.t[-1]
    for q in fast.q[::20]:
        arm.update(q)
        assert arm.link_clearances([ellipsoid]).min() > 0.0
    # the elbow went round: the base joint far from where the slower pull had it at the window's end
    # (0.41 rad when this was written)
    assert abs(fast.q[-1, 0] - slow.q[-1, 0]) > 0.25


def test_the_self_motion_at_a_goal_swivels_the_elbow_out_of_a_sphere_the_own_posture_is_in(loop):
    """A sphere where the IK's own posture at the goal has its elbow: along the self-motion
    (``arm.self_motion``, the postures a null-space motion reaches with the tool held) the elbow
    swivels out of it, so the clearance along it is positive where the own posture's is not."""
    from dmp_obstacle_avoidance.sim.goal_feasibility import arm_clearance_along_self_motion, arm_clearance_over_window
    sim, goal = loop.simulator, np.array([0.5, 0.15, 0.35])
    sim.place_at(goal)
    elbow, _ = elbow_and_wrist(sim.arm, sim.ik.q_ref)
    sphere = Sphere(elbow + np.array([0.0, 0.0, 0.08]), 0.06)
    scene = Scene(START, goal, 2.0, [TimedObstacle(sphere, 0.0)], name="sphere_at_the_elbow")
    own = arm_clearance_over_window(sim, scene)
    along = arm_clearance_along_self_motion(sim, scene)
    assert own < 0.0 < along, (own, along)


def test_an_obstacle_appearing_on_the_elbow_is_inside_the_arm_at_its_appearance(loop):
    """``arm_clearance_at_appearance`` takes the run's posture at the obstacle's appearance: a
    sphere appearing at 0.5 s round where the elbow is then reads negative, the same sphere
    appearing where the elbow was at the start, after the arm has moved on, does not."""
    from dmp_obstacle_avoidance.sim.goal_feasibility import arm_clearance_at_appearance
    sim = loop.simulator
    t = np.array([0.0, 0.5, 1.0])
    sim.place_at(START)
    q_start = sim.ik.q_ref.copy()
    sim.place_at(GOAL)
    q_goal = sim.ik.q_ref.copy()
    q = np.array([q_start, q_goal, q_goal])
    elbow_at_goal, _ = elbow_and_wrist(sim.arm, q_goal)
    on_elbow = Scene(START, GOAL, 1.0, [TimedObstacle(Sphere(elbow_at_goal, 0.05), 0.5)], name="on_the_elbow")
    assert arm_clearance_at_appearance(sim, on_elbow, t, q) < 0.0
    elbow_at_start, _ = elbow_and_wrist(sim.arm, q_start)
    left_behind = Scene(START, GOAL, 1.0, [TimedObstacle(Sphere(elbow_at_start, 0.05), 0.5)], name="left_behind")
    assert np.linalg.norm(elbow_at_start - elbow_at_goal) > 0.15
    assert arm_clearance_at_appearance(sim, left_behind, t, q) > 0.0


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
    """The controller's tool points (a tool the URDF does not carry): an obstacle copy grown by the
    point's radius (less the barrier's margin) and shifted by minus its offset is touched by the
    controlled point exactly when the point touches the obstacle grown by that much (flange
    down: the points are straight above)."""
    config = ControllerConfig(tool_point_offsets=[0.03, 0.08], tool_point_radii=[0.05, 0.06])
    controller = ReactiveController(config=config)
    controller.update_measurement([0.5, 0.0, 0.4], [0.0, 0.0, 0.0], 0.0, orientation=[0.0, 1.0, 0.0, 0.0])
    sphere = Sphere([0.5, 0.1, 0.5], 0.05)
    controller.upsert_obstacle("s", sphere, 0.0)
    obstacles = controller.obstacles()
    # the coupling's grown obstacle, the barrier's exact one (the same for a sphere), then a copy per tool point
    assert len(obstacles) == 2 + 2
    assert controller.obstacle_layout().coupling_rows == 1 and controller.obstacle_layout().barrier_first == 1
    points = controller.tool_points
    offsets = points[1:, :3] - points[0, :3]
    np.testing.assert_allclose(offsets, np.outer(config.tool_point_offsets, [0.0, 0.0, 1.0]), atol=1e-12)
    radii = np.array(config.tool_point_radii) - config.barrier_margin
    rng = np.random.default_rng(3)
    for y in rng.uniform([0.4, -0.1, 0.3], [0.6, 0.2, 0.6], (200, 3)):
        assert obstacles[1].signed_distance(y) == pytest.approx(
            float(sphere.signed_distance(y)) - controller.obstacle_set.point_clearance(), abs=1e-12)
        for copy, offset, radius in zip(obstacles[2:], offsets, radii):
            assert copy.signed_distance(y) == pytest.approx(float(sphere.signed_distance(y + offset)) - radius,
                                                            abs=1e-9)


def test_the_controllers_capsules_of_the_measured_arm_enclose_pybullets_links(loop):
    """The controller knows the arm from its joint states: at several postures of the simulated
    iiwa, spheres near the arm are never nearer PyBullet's link shapes than the controller's
    capsules say, beyond the margin PyBullet keeps round its convex hulls (measured: within 1.2 mm
    the other way in 265 of 266 samples, 7.9 mm once, at link 2)."""
    sim = loop.simulator
    controller = ReactiveController(config=ControllerConfig())
    arm = controller.measured_arm
    rng = np.random.default_rng(8)
    compared = near = 0
    for n, target in enumerate(([0.55, -0.3, 0.45], [0.4, 0.3, 0.3], [0.6, 0.1, 0.6], [0.35, -0.35, 0.5])):
        sim.place_at(target)
        q = sim.world.joint_state()[0]
        assert controller.update_joint_state(arm.joint_names, q, float(n)) is None
        for _ in range(25):
            k = int(rng.integers(len(arm.capsules)))
            center = arm.starts[k] + rng.uniform() * (arm.ends[k] - arm.starts[k]) + rng.normal(0.0, 0.12, 3)
            sim.set_obstacles({"s": Sphere(center, 0.03)})
            measured, _, link = sim.world.closest_link(0.5)
            if link == "base":
                continue  # the base is fixed: no capsule (no command moves it)
            axis = arm.ends - arm.starts
            s = np.clip(np.einsum("kj,kj->k", center - arm.starts, axis) / np.maximum(
                np.einsum("kj,kj->k", axis, axis), 1e-18), 0.0, 1.0)
            capsules = float((np.linalg.norm(center - arm.starts - s[:, None] * axis, axis=1) - arm.radii).min()) \
                - 0.03
            if 0.0 < float(measured) < 0.5:  # (inside, PyBullet's penetration depth is another measure)
                assert capsules <= measured + 0.01, (target, center, capsules, measured)
                near += capsules > measured + 0.002
                compared += 1
    sim.set_obstacles({})
    assert compared > 50 and near <= 0.05 * compared


def test_the_controllers_link_rows_measure_what_pybullet_measures(loop):
    """The links' rows sit at coal's nearest points of each link's convex hull (as PyBullet collides a
    link's mesh): at postures of the simulated iiwa, the least row clearance to a sphere near the arm
    equals PyBullet's closest-point distance within 2 mm (its collision margin)."""
    from dmp_obstacle_avoidance.common.barrier_constants import LINK_REACH, LR_POINT
    from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES
    from dmp_obstacle_avoidance.compiled.packing import obstacle_row
    sim = loop.simulator
    controller = ReactiveController(config=ControllerConfig())
    arm = controller.measured_arm
    rng = np.random.default_rng(9)
    errors = []
    for n, target in enumerate(([0.55, -0.3, 0.45], [0.4, 0.3, 0.3], [0.6, 0.1, 0.6])):
        sim.place_at(target)
        q = sim.world.joint_state()[0]
        assert controller.update_joint_state(arm.joint_names, q, float(n)) is None
        for _ in range(20):
            k = int(rng.integers(len(arm.capsules)))
            sphere = Sphere(arm.starts[k] + rng.uniform() * (arm.ends[k] - arm.starts[k]) + rng.normal(0.0, 0.1, 3),
                            0.03)
            sim.set_obstacles({"s": sphere})
            measured, _, link = sim.world.closest_link(0.5)
            rows = arm.witness_rows([sphere], np.array([KIND_CODES["sphere"]]), np.array([obstacle_row(sphere)]),
                                    LINK_REACH)
            if link == "base" or not 0.0 < float(measured) < 0.2 or not len(rows):
                continue
            ours = min(float(sphere.signed_distance(row[LR_POINT:LR_POINT + 3])) for row in rows)
            errors.append(ours - float(measured))
    sim.set_obstacles({})
    assert len(errors) > 30
    assert np.abs(errors).max() < 0.002, np.abs(errors).max()


def test_a_bad_orientation_is_refused_and_keeps_the_last():
    controller = ReactiveController(config=ControllerConfig(tool_point_offsets=[0.1], tool_point_radii=[0.05]))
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


def test_simulate_cli_replays_a_busy_machine_on_request(tmp_path, capsys):
    """``dmp-oa simulate --busy-machine SEED``: the same scene with ``closed_loop.busy_machine``'s
    timing. The path differs from the punctual one, and still reaches the goal without contact."""
    from dmp_obstacle_avoidance.tools.cli import main
    paths = {}
    for label, extra in (("on_time", []), ("busy", ["--busy-machine", "3"])):
        assert main(["simulate", "--scene", "cylinder_around", "--out", str(tmp_path / label), *extra]) == 0
        with (tmp_path / label / "cylinder_around.csv").open() as f:
            paths[label] = np.array([[float(v) for v in row] for row in list(csv.reader(f))[1:]])
    assert "busy machine's timing (seed 3)" in capsys.readouterr().out
    on_time, busy = paths["on_time"], paths["busy"]
    n = min(len(on_time), len(busy))
    assert np.abs(busy[:n, 1:4] - on_time[:n, 1:4]).max() > 0.001
    goal = load_scene(scenario_path("cylinder_around")).goal
    assert np.linalg.norm(busy[-1, 1:4] - goal) < 0.01
    assert np.nanmin(busy[:, 11]) > 0.0 and busy[:, 12].max() == 0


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
        elbow = elbow_and_wrist(loop.simulator.arm, free.q[-1])[0]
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


def test_a_sphere_appearing_beside_a_fast_flange_is_avoided_with_the_emergency_bound(loop):
    """A sphere appears 3 mm from the flange of an arm moving at 0.3 m/s towards it (tool
    inflation left to the links' own shapes). Braking at max_acceleration takes 6 mm, and the
    soft barrier lets the link go 8.8 mm further: the flange touches. The stiff bound
    (``common.barrier_bound``) with its emergency acceleration keeps it clear, and only then
    exceeds max_acceleration."""
    start, goal = np.array([0.5902, -0.2893, 0.6159]), np.array([0.4657, 0.2465, 0.4864])
    sphere = Sphere([0.5403, -0.0800, 0.5720], 0.0561)
    scene = Scene(start, goal, 2.214, [TimedObstacle(sphere, 0.7482)], name="sphere_by_the_flange")
    runs = {gain: loop.run(scene, NO_COUPLING, config=ControllerConfig(barrier_emergency_gain=gain))
            for gain in (ControllerConfig().barrier_emergency_gain, 0.0)}
    on, off = runs[ControllerConfig().barrier_emergency_gain], runs[0.0]
    appeared = int(np.searchsorted(on.t, 0.7482))
    assert 0.0 < on.clearance[appeared] < 0.005  # the sphere appears within the links' margin
    assert off.contact and off.closest_link == "lbr_iiwa_link_7", (off.min_clearance, off.closest_link)
    assert not on.contact and on.min_clearance > 0.0 and on.success, (on.min_clearance, on.goal_error)
    config = ControllerConfig()
    peak = float(np.linalg.norm(on.setpoint_acceleration, axis=1).max())
    assert config.max_acceleration < peak <= config.barrier_emergency_acceleration + 1e-9
    assert float(np.linalg.norm(off.setpoint_acceleration, axis=1).max()) <= config.max_acceleration + 1e-9
    assert on.limit_counts.get("barrier_emergency", 0) > 0 and "barrier_emergency" not in off.limit_counts


@pytest.mark.parametrize("name", ["cylinder_around", "moving_obstacle"])
def test_a_busy_simulator_node_stepping_the_physics_in_batches_leaves_the_arm_clear(loop, name):
    """``iiwa_sim`` behind real time steps the physics in batches (4-9 ms, and 15-44 ms in one of
    seven: what its ee_state gaps read with two busy loops on its core), and takes the newest setpoint
    only between them. The simulator carries a setpoint on at its velocity until ``command_timeout``.
    Carried for 10 ms and then held, the arm stopped short of the setpoints for the rest of a long
    batch: link 6 touched cylinder_around's cylinder (12.5 mm on time) in each of four seeds, and
    moving_obstacle's sphere (18.5 mm on time) was passed at 1.7-9.8 mm (``bench/bench_busy_machine.py``)."""
    choice = build_coupling()
    scene = load_scene(scenario_path(name))
    on_time = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())
    for seed in (0, 2):
        run = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig(), physics_batches=physics_batches(seed))
        assert run.success and not run.contact, (seed, run.contact_link, run.min_clearance)
        assert run.min_clearance > (0.003 if name == "cylinder_around" else 0.012), (seed, run.min_clearance)
        assert on_time.min_clearance - run.min_clearance < 0.01, (seed, on_time.min_clearance, run.min_clearance)


#: A random scene (``bench/bench_avoidance.py --sim --seed 17``, scene 14): a cylinder appears over the
#: way down to a goal that no posture of the arm holds clear of it.
BLOCKED_GOAL = {"start": [0.6237223641189414, 0.14906895646952933, 0.5614023171325986],
                "goal": [0.6324065763307402, -0.0804499192006537, 0.2952042744806298],
                "duration": 1.224727242647103, "name": "random_17_14",
                "obstacles": [{"shape": "cylinder", "center": [0.6374584619655803, 0.023009778547014928,
                                                                0.4342245581443848],
                               "orientation": [-0.2510590771909035, -0.5401682346733373, 0.37790386453161995,
                                               -0.7087850782726803],
                               "velocity": [0.0, 0.0, 0.0], "radius": 0.04528162497367155,
                               "height": 0.13467587303408107, "appear": 0.3979200081364707}]}


def test_an_arm_held_short_of_a_blocked_goal_on_a_busy_machine_comes_to_rest_clear(loop):
    """The links' rows hold the arm short of a goal it cannot reach clear of a cylinder (4.8 cm
    short, 4.3 mm clear, on time). With a busy machine's timing (``closed_loop.busy_machine``)
    the arm lags its setpoints by up to 8 mm, and the rows, which placed each link where the
    arm would be at the setpoint, let link 6 come to rest on the cylinder (1.5 s in contact, to
    the end). They also place the link where the arm is, lagging, and bound the nearer
    (``compiled.links``): the arm comes to rest clear."""
    from dmp_obstacle_avoidance.closed_loop.busy_machine import timing
    from dmp_obstacle_avoidance.geometry.scenes import scene_from_dict
    choice = build_coupling()
    scene = scene_from_dict(BLOCKED_GOAL, BLOCKED_GOAL["name"])
    on_time = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())
    assert not on_time.contact and on_time.goal_error > 0.03, (on_time.contact_link, on_time.goal_error)
    busy = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig(), **timing(0))
    resting = busy.t >= busy.t[-1] - 0.5
    assert busy.clearance[resting].min() > 0.002, (busy.contact_link, busy.clearance[resting].min())
    assert busy.goal_error > 0.03, busy.goal_error


@pytest.mark.parametrize("name", ["cylinder_around", "moving_obstacle"])
def test_a_late_controller_keeps_the_outcome_through_the_physics(loop, name):
    """The controller's timer late: ticks 3-5 ms apart, and 10-25 ms in one of eight (a 1 kHz
    timer sharing a busy core), each integrating the time since the last. The setpoints reach
    the simulator as they are made. The arm reaches the same goal as on time with no contact, and
    its clearance stays within 2 mm of the punctual run's (measured: -0.1 to +3.0 mm, on all six
    shipped scenarios)."""
    choice = build_coupling()
    scene = load_scene(scenario_path(name))
    on_time = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())
    assert on_time.success
    late = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig(), tick_gaps=late_ticks(1))
    assert late.success and not late.contact, (late.contact_link, late.min_clearance)
    assert late.min_clearance > on_time.min_clearance - 0.002, (on_time.min_clearance, late.min_clearance)
    assert abs(late.goal_error - on_time.goal_error) < 0.001, (on_time.goal_error, late.goal_error)
