"""The arm layer without the simulator: the URDF's collision geometry as capsules (bounded
against the meshes with coal), the measured arm's maps and link rows, the IK on its own, and
an arm other than the iiwa (a 6-joint chain generated here)."""
import coal
import numpy as np
import pinocchio as pin
import pytest

from dmp_obstacle_avoidance.arm.capsules import capsules_over_reach, link_capsules, link_points, points_outside
from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, rotation_error
from dmp_obstacle_avoidance.arm.measured_arm import MAP_DAMPING, MeasuredArm, measured_arm
from dmp_obstacle_avoidance.arm.self_motion import self_motion_postures
from dmp_obstacle_avoidance.arm.tracker import KinematicArm
from dmp_obstacle_avoidance.common.barrier_constants import LINK_REACH, LR_CAPSULE, LR_MAP, LR_POINT, LR_RADIUS
from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES
from dmp_obstacle_avoidance.compiled.packing import obstacle_row
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.geometry.shapes import Box, Sphere


@pytest.fixture(scope="module")
def iiwa():
    return ArmModel(tool_offset=FLANGE_TOOL_OFFSET)


def six_joint_urdf() -> str:
    """A 6-joint arm (yaw, pitch, pitch, roll, pitch, roll) with cylinder and box links."""
    links, joints = [], []
    axes = ("0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1")
    lengths = (0.15, 0.35, 0.30, 0.10, 0.10, 0.06)
    for i in range(7):
        geometry = '<box size="0.12 0.12 0.1"/>' if i == 0 else \
            f'<cylinder radius="0.04" length="{lengths[i - 1]}"/>'
        offset = 0.05 if i == 0 else lengths[i - 1] / 2
        links.append(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                     f'ixy="0" ixz="0" iyz="0"/></inertial><collision><origin xyz="0 0 {offset}"/>'
                     f'<geometry>{geometry}</geometry></collision></link>')
    for i in range(6):
        z = 0.1 if i == 0 else lengths[i - 1]
        joints.append(f'<joint name="j{i + 1}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                      f'<origin xyz="0 0 {z}"/><axis xyz="{axes[i]}"/>'
                      f'<limit lower="-2.9" upper="2.9" effort="100" velocity="2"/></joint>')
    return f'<robot name="six">{"".join(links)}{"".join(joints)}</robot>'


def test_the_capsules_hold_every_vertex_of_the_iiwa_meshes_and_over_reach_by_at_most_5_cm(iiwa):
    capsules = link_capsules(iiwa)
    assert sorted({c.joint for c in capsules}) == list(range(1, 8))  # every moving link, not the base
    for joint in range(1, 8):
        mine = [c for c in capsules if c.joint == joint]
        points = link_points(iiwa, joint)
        assert points_outside(mine, points) < 1e-9, joint
        assert capsules_over_reach(mine, points) < 0.05, joint  # measured 2.6-4.5 cm


def test_capsule_distances_bound_coal_mesh_distances(iiwa):
    """Spheres round each link, distances to the link's collision mesh by coal (on the mesh's BVH)
    against the capsules' analytic distance: never larger (a clear capsule proves a clear link).
    How much smaller, per link (measured: median 0.9-2.1 cm, p90 1.8-4.0 cm; the worst, 11 cm,
    in the hollows of the shoulder and elbow housings, which a capsule fills): median <= 2.5 cm,
    p90 <= 4.5 cm, and for the wrist and flange (links 6, 7), which pass closest to obstacles
    the tool avoids, at most 3.5 cm anywhere."""
    geometry = pin.buildGeomFromUrdfString(iiwa.model, iiwa.urdf_xml, pin.COLLISION, package_dirs=iiwa.package_dirs)
    capsules = link_capsules(iiwa)
    rng = np.random.default_rng(2)
    request = coal.DistanceRequest()
    compared = 0
    for ob in geometry.geometryObjects:
        if ob.parentJoint == 0:
            continue
        mine = [c for c in capsules if c.joint == ob.parentJoint]
        mesh_pose = coal.Transform3s(ob.placement.rotation, ob.placement.translation)
        errors = []
        for _ in range(200):
            radius = float(rng.uniform(0.02, 0.08))
            center = rng.normal(0.0, 0.2, 3) + np.array([0.0, 0.0, 0.1])
            result = coal.DistanceResult()
            mesh = float(coal.distance(ob.geometry, mesh_pose, coal.Sphere(radius), coal.Transform3s(np.eye(3), center),
                                       request, result))
            if mesh <= 0.0 or mesh > 0.2:
                continue  # coal's mesh distance is a lower bound on contact only; far spheres say little
            capsule = min(_capsule_distance(c, center) - radius for c in mine)
            assert capsule <= mesh + 1e-6, (ob.name, center, capsule, mesh)
            errors.append(mesh - capsule)
        compared += len(errors)
        assert np.median(errors) <= 0.025 and np.percentile(errors, 90) <= 0.045, ob.name
        if ob.parentJoint >= 6:
            assert max(errors) <= 0.035, ob.name
    assert compared > 500


def _capsule_distance(capsule, point) -> float:
    a, b = np.asarray(capsule.start), np.asarray(capsule.end)
    axis = b - a
    s = np.clip((point - a) @ axis / max(axis @ axis, 1e-18), 0.0, 1.0)
    return float(np.linalg.norm(point - a - s * axis)) - capsule.radius


def test_the_maps_predict_each_links_motion_for_a_commanded_translation(iiwa):
    """``M`` at each capsule's ends against the motion of the ends when the joints move by the
    IK's pseudo-inverse of a small end-effector translation (orientation held)."""
    arm = MeasuredArm(iiwa)
    q = np.array(DEFAULT_Q) + 0.1
    arm.update(q)
    starts, ends, maps_start, maps_end = arm.starts.copy(), arm.ends.copy(), arm.maps_start.copy(), \
        arm.maps_end.copy()
    _, J = iiwa.placement_and_jacobian(q)
    v = np.array([0.01, -0.02, 0.015])
    qd = J.T @ np.linalg.solve(J @ J.T + MAP_DAMPING * np.eye(6), np.concatenate([v, np.zeros(3)]))
    eps = 1e-4
    arm.update(q + eps * qd)
    np.testing.assert_allclose((arm.starts - starts) / eps, np.einsum("kij,j->ki", maps_start, v), atol=1e-4)
    np.testing.assert_allclose((arm.ends - ends) / eps, np.einsum("kij,j->ki", maps_end, v), atol=1e-4)
    # the flange's link moves with the end effector: its map is nearly the identity
    np.testing.assert_allclose(maps_end[-1], np.eye(3), atol=0.05)


def test_a_joint_near_its_limit_gets_a_row_whose_rate_predicts_the_iks_motion(iiwa):
    """The elbow 0.1 rad from its lower limit: one joint-limit row for it (the others are farther than
    ``JOINT_REACH`` from theirs), its room the 0.1 rad, and its rate map the room's change when the
    end effector is moved by a small translation with its orientation held (Gauss-Newton from the
    posture, as the IK tracks it)."""
    from dmp_obstacle_avoidance.arm.self_motion import hold_pose
    from dmp_obstacle_avoidance.common.barrier_constants import JOINT_REACH, LR_EE, LR_JOINT_LIMIT, LR_OBSTACLE
    arm = MeasuredArm(iiwa)
    q = np.array(DEFAULT_Q, float)
    q[3] = iiwa.lower[3] + 0.1
    arm.update(q)
    rooms = np.minimum(q - iiwa.lower, iiwa.upper - q)
    rows = arm.joint_limit_rows()
    assert len(rows) == int(np.sum(rooms <= JOINT_REACH)) >= 1
    elbow = [r for r in rows if arm.row_names[int(r[LR_CAPSULE])] == f"{iiwa.joint_names[3]} (joint limit)"]
    assert len(elbow) == 1 and elbow[0][LR_OBSTACLE] == LR_JOINT_LIMIT
    row = elbow[0]
    assert row[LR_POINT] == pytest.approx(0.1)
    np.testing.assert_allclose(row[LR_EE:LR_EE + 3], arm.ee_position)
    placement = iiwa.forward(q)
    position, rotation = placement.translation.copy(), placement.rotation.copy()  # the model's data moves on
    for step in ([0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, -0.002]):
        moved = hold_pose(iiwa, q, position + step, rotation, iterations=20)
        change = moved[3] - q[3]
        assert change == pytest.approx(float(row[LR_MAP:LR_MAP + 3] @ step), rel=0.02, abs=2e-5), step


def test_joint_states_are_refused_when_they_are_not_this_arms(iiwa):
    arm = MeasuredArm(iiwa)
    names = list(iiwa.joint_names)
    q = list(DEFAULT_Q)
    assert arm.joint_positions(names, q)[1] is None
    shuffled = arm.joint_positions(names[::-1], q[::-1])  # by name, in any order
    np.testing.assert_array_equal(shuffled[0], q)
    for bad_names, bad_q, words in ((names[:-1], q[:-1], "missing"), (["x"] + names[1:], q, "missing"),
                                    (names, q[:-1], "positions"), (names + names[:1], q + q[:1], "twice"),
                                    (names, [np.nan] + q[1:], "finite"), (names, [5.0] + q[1:], "limits")):
        result, reason = arm.joint_positions(bad_names, bad_q)
        assert result is None and words in reason, (bad_names, reason)


def test_the_ik_runs_on_its_own_and_keeps_the_links_clear_in_its_null_space(iiwa):
    """``KinematicArm`` without any simulator: it tracks a setpoint, and with a sphere beside the
    elbow its null space swivels the elbow away while the end effector holds."""
    kinematic = KinematicArm(iiwa)
    target = np.array([0.55, 0.0, 0.45])
    assert kinematic.place_at(target) < 1e-3
    iiwa.forward(kinematic.q)
    elbow = iiwa.data.oMi[4].translation.copy()
    sphere = Sphere(elbow + np.array([0.0, 0.1, 0.0]), 0.05)
    before = float(sphere.signed_distance(elbow))
    kinematic.set_obstacles({"s": sphere})
    for _ in range(1500):
        kinematic.step(target, np.zeros(3), 0.001)
    iiwa.forward(kinematic.q)
    assert float(sphere.signed_distance(iiwa.data.oMi[4].translation)) > before + 0.02
    assert np.linalg.norm(iiwa.ee_position(kinematic.q) - target) < 2e-3


def test_the_links_push_starts_within_its_acceleration_limit_when_an_obstacle_appears_at_the_elbow(iiwa):
    """A sphere appearing 6 cm from the elbow of an arm at rest: the null-space push's joint
    velocity rises at most ``max_acceleration`` per second and joint, and the reference's joints
    within twice that (the end effector held, the push and the task's feedback on the pose are all
    that move them); without the limit the first update jumps to its full speed at once (3.8 rad/s:
    on a bench scene the physics' end effector jolted at 9.7 m/s^2)."""
    def first_steps(max_acceleration):
        kinematic = KinematicArm(iiwa)
        target = np.array([0.55, 0.0, 0.45])
        assert kinematic.place_at(target) < 1e-3
        iiwa.forward(kinematic.q)
        elbow = iiwa.data.oMi[4].translation.copy()
        kinematic.link_repulsion.config.max_acceleration = max_acceleration
        kinematic.link_repulsion.config.swivel_search = False
        kinematic.set_obstacles({"s": Sphere(elbow + np.array([0.0, 0.1, 0.0]), 0.04)})
        speeds = []
        for _ in range(60):
            kinematic.step(target, np.zeros(3), 0.001)
            speeds.append(kinematic.ik.qd_ref.copy())
        return np.array(speeds)
    limited, free = first_steps(30.0), first_steps(0.0)
    def rise(speeds):  # the largest joint acceleration of the reference (rad/s^2)
        return np.abs(np.diff(np.vstack([np.zeros(iiwa.nq), speeds]), axis=0)).max() / 0.001
    assert rise(limited) < 2 * 30.0, rise(limited)   # the task's feedback on the held pose adds some
    assert rise(free) > 10 * rise(limited), (rise(free), rise(limited))
    assert np.abs(limited[-1]).max() > 0.5  # and the push still gets going


def test_the_self_motion_holds_the_pose_swivels_the_elbow_and_stays_on_its_branch(iiwa):
    """``self_motion_postures``: every posture has the end effector where ``q0`` has it (position and
    orientation), within the joint limits, one step from the next; the elbow sweeps round the
    shoulder-wrist line by tens of centimetres; the elbow joint keeps its sign (one branch)."""
    kinematic = KinematicArm(iiwa)
    assert kinematic.place_at(np.array([0.5, 0.1, 0.4])) < 1e-3
    q0 = kinematic.q.copy()
    reference = iiwa.forward(q0)
    position, rotation = reference.translation.copy(), reference.rotation.copy()
    postures = self_motion_postures(iiwa, q0, step=0.03)
    assert len(postures) > 50 and any(np.allclose(q, q0) for q in postures)
    elbows = []
    for q in postures:
        placement = iiwa.forward(q)
        assert np.linalg.norm(placement.translation - position) < 1e-5
        assert rotation_error(rotation, placement.rotation) < 1e-4
        assert np.all(q >= iiwa.lower + 0.05) and np.all(q <= iiwa.upper - 0.05)
        elbows.append(iiwa.data.oMi[4].translation.copy())
    steps = np.linalg.norm(np.diff(postures, axis=0), axis=1)
    assert steps.max() < 0.06  # continuous: no jump to another branch
    assert np.ptp(np.array(elbows), axis=0).max() > 0.3
    assert np.all(np.sign(postures[:, 3]) == np.sign(q0[3]))
    six = ArmModel(urdf_xml=six_joint_urdf(), end_effector="l6")
    q6 = np.array([0.3, 0.6, 0.9, 0.2, 0.7, 0.1])
    np.testing.assert_array_equal(self_motion_postures(six, q6), q6[None, :])  # no null space


def test_the_swivel_search_picks_a_clearer_posture_of_the_same_pose_and_none_when_nothing_is_near(iiwa):
    """``SwivelSearch`` on a tilted box against the forearm of the IK's own posture at a goal (the
    physics bench's seed 17, scene 43): the waypoint it returns holds the end-effector pose, stays
    within the IK's joint bounds, and its capsules are clearer than the start's, as is the posture it
    chose; inside the IK loop the search spreads over steps; with the box far from every link the
    posture task keeps the rest posture."""
    kinematic = KinematicArm(iiwa)
    goal = np.array([0.42737261557384726, -0.03225526851794147, 0.4797090659348079])
    assert kinematic.place_at(goal) < 1e-3
    q0 = kinematic.q.copy()
    box = Box([0.4915277680879674, -0.1573054384548674, 0.5692438008576008],
              [0.07421149996693753, 0.13987154624639045, 0.08497425315617235],
              orientation=[0.25317941224405544, 0.4472183639836284, 0.7353262047989944, -0.44180458651701326])
    kinematic.set_obstacles({"box": box})
    swivel = kinematic.swivel
    start = swivel.clearance(q0)
    assert start < swivel.config.trigger
    waypoint = swivel.search(q0)
    assert waypoint is not None
    reference = iiwa.forward(q0)
    position, rotation = reference.translation.copy(), reference.rotation.copy()
    placement = iiwa.forward(waypoint)
    assert np.linalg.norm(placement.translation - position) < 1e-5
    assert rotation_error(rotation, placement.rotation) < 1e-4
    lower, upper = kinematic.ik.bounds
    assert np.all(waypoint >= lower) and np.all(waypoint <= upper)
    assert swivel.clearance(waypoint) > start
    assert swivel.chosen_clearance >= start + swivel.config.min_gain
    # inside the IK loop the same search spreads over steps: after one step it is under way, not done
    kinematic.link_repulsion.reset()
    kinematic.step(goal, np.zeros(3), 0.001)   # the repulsion measures the clearance
    kinematic.step(goal, np.zeros(3), 0.001)   # the search starts
    assert not swivel.active
    steps = 0
    while not swivel.active and steps < 200:
        kinematic.step(goal, np.zeros(3), 0.001)
        steps += 1
    walked = 2 * int(swivel.config.max_arc / swivel.config.step)
    assert 2 <= steps <= walked // round(swivel.config.postures_per_second * 0.001) + 1, steps
    far = Box(box.center + np.array([0.0, 0.0, 1.5]), box.size)
    kinematic.set_obstacles({"box": far})
    kinematic.link_repulsion.reset()
    for _ in range(8):
        kinematic.step(goal, np.zeros(3), 0.001)
    rest = kinematic.ik.q_rest
    assert not swivel.active and swivel.posture(kinematic.q, rest, goal, np.zeros(3), 0.001) is rest


def test_a_six_joint_arm_from_a_generated_urdf_gets_its_kinematics_and_link_rows():
    """Any serial chain pinocchio loads: its links become capsules (cylinders exactly), its maps
    are the identity at the end effector (a 6-joint arm has no null space), and an obstacle by its
    second link gives that link rows in the controller's tick."""
    xml = six_joint_urdf()
    arm = measured_arm(robot_description=xml, end_effector="l6", tool_offset=(0.0, 0.0, 0.06))
    assert arm.joint_names == [f"j{i}" for i in range(1, 7)]
    assert len(arm.capsules) == 6 and all(c.radius == pytest.approx(0.04) for c in arm.capsules)
    assert arm.names == [f"l{i}" for i in range(1, 7)]  # the rows name the links
    q = np.array([0.3, 0.6, 0.9, 0.2, 0.7, 0.1])
    arm.update(q)
    _, J = arm.arm.placement_and_jacobian(q)
    assert np.linalg.matrix_rank(J) == 6
    # the tool point is on the last capsule's axis end: there the map is the identity
    np.testing.assert_allclose(arm.maps_end[-1], np.eye(3), atol=2e-2)
    middle = 0.5 * (arm.starts[1] + arm.ends[1])
    box = Box(middle + np.array([0.0, 0.12, 0.0]), [0.06, 0.06, 0.06])
    rows = arm.witness_rows([box], np.array([KIND_CODES["box"]]), np.array([obstacle_row(box)]), LINK_REACH)
    assert 1 in rows[:, LR_CAPSULE].astype(int)  # the second link (l2) has a row
    second = rows[rows[:, LR_CAPSULE] == 1][0]
    along = [arm.starts[1] + u * (arm.ends[1] - arm.starts[1]) for u in np.linspace(0.0, 1.0, 2001)]
    nearest = min(float(box.signed_distance(p)) for p in along)
    # coal's witness is on the cylinder's surface: its radius nearer the box than the axis
    assert float(box.signed_distance(second[LR_POINT:LR_POINT + 3])) == pytest.approx(nearest - 0.04, abs=1e-4)
    assert second[LR_RADIUS] == 0.0
    assert np.any(second[LR_MAP:LR_MAP + 9] != 0.0)
    controller = ReactiveController(config=ControllerConfig(robot_description=xml, end_effector_frame="l6",
                                                            tool_offset=[0.0, 0.0, 0.06]))
    ee = arm.ee_position
    assert controller.update_joint_state(arm.joint_names, q, 0.0) is None
    controller.update_measurement(ee, np.zeros(3), 0.0)
    controller.upsert_obstacle("box", box, 0.0)
    controller.set_goal(ee + np.array([0.0, 0.05, 0.0]))
    for i in range(1, 50):
        sp = controller.tick(i * 1e-3, 1e-3)
        controller.update_measurement(sp.position, sp.velocity, i * 1e-3)
        controller.update_joint_state(arm.joint_names, q, i * 1e-3)
    assert controller.arm_status == "measured" and len(controller.current_link_rows()) >= 1
    assert np.all(np.isfinite(sp.position))


def test_a_urdf_that_does_not_load_is_a_config_error():
    with pytest.raises(ValueError, match="robot_description"):
        ReactiveController(config=ControllerConfig(robot_description="<robot name='broken'><link"))
    with pytest.raises(ValueError, match="no frame"):
        ReactiveController(config=ControllerConfig(end_effector_frame="nowhere"))


def test_the_measured_arms_link_clearances_are_pybullets_distances_to_the_same_links():
    """``MeasuredArm.link_clearances`` (coal on the links' convex hulls) against PyBullet's closest
    points of the same URDF at the same postures, spheres near the wrist: within 2 mm (measured:
    1.0 mm, PyBullet's contact margin), and a sphere on a link reads inside it."""
    import pybullet as pb
    import pybullet_data
    arm = measured_arm()
    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(pybullet_data.getDataPath() + "/kuka_iiwa/model.urdf", useFixedBase=True,
                            physicsClientId=client)
        links = [pb.getJointInfo(robot, j, physicsClientId=client)[12].decode()
                 for j in range(pb.getNumJoints(robot, physicsClientId=client))]
        rng = np.random.default_rng(0)
        errors = []
        for _ in range(20):
            q = np.clip(np.asarray(DEFAULT_Q) + rng.normal(0.0, 0.3, 7), arm.arm.lower, arm.arm.upper)
            for j, value in enumerate(q):
                pb.resetJointState(robot, j, float(value), physicsClientId=client)
            arm.update(q)
            center = arm.ee_position + rng.normal(0.0, 0.15, 3)
            sphere = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.05, physicsClientId=client),
                                        basePosition=center.tolist(), physicsClientId=client)
            mine = arm.link_clearances([Sphere(center, 0.05)])
            for k, name in enumerate(arm.hulls.names):
                points = pb.getClosestPoints(robot, sphere, 0.3, linkIndexA=links.index(name), physicsClientId=client)
                if points:
                    errors.append(mine[k] - min(p[8] for p in points))
            pb.removeBody(sphere, physicsClientId=client)
    finally:
        pb.disconnect(client)
    assert len(errors) > 40 and np.max(np.abs(errors)) <= 0.002
    k = arm.hulls.names.index("lbr_iiwa_link_5")
    capsule = [c.name for c in arm.capsules].index("lbr_iiwa_link_5[0]")
    on_the_forearm = Sphere(0.5 * (arm.starts[capsule] + arm.ends[capsule]), 0.03)
    assert arm.link_clearances([on_the_forearm])[k] < 0.0
