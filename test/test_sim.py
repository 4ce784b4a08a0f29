"""The arm simulator core (no ROS): pinocchio vs PyBullet, tracking, holding, clearance."""
import os

import numpy as np
import pybullet as pb
import pytest

from conftest import minimum_jerk
from dmp_obstacle_avoidance.geometry.shapes import Box, Sphere
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, iiwa_urdf_path
from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig


@pytest.fixture(scope="module")
def sim():
    simulator = ArmSimulator(SimConfig(tool_offset=[0.0, 0.0, 0.0]))  # the link-7 frame, as PyBullet reports it
    yield simulator
    simulator.close()


def random_configurations(arm, n, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(arm.lower * 0.9, arm.upper * 0.9) for _ in range(n)]


def test_pinocchio_matches_pybullet(sim):
    arm, world = sim.arm, sim.world
    body, client, link = world.robot, world.client, world.ee_link
    rng = np.random.default_rng(1)
    try:
        _compare_models(arm, world, body, client, link, rng)
    finally:
        world.reset(sim.ik.q_ref)


def _compare_models(arm, world, body, client, link, rng):
    for q in random_configurations(arm, 10):
        qd, qdd = rng.normal(size=7), rng.normal(size=7)
        world.reset(q)
        position, orientation = world.ee_pose()
        placement = ArmModel.forward(arm, q)
        assert np.allclose(placement.translation, position, atol=1e-6)
        # measured here: this PyBullet takes localPosition in the URDF link
        # frame (its docs say the COM frame); [0, 0, 0] is the link-7 origin
        jac_lin, _ = pb.calculateJacobian(body, link, [0.0, 0.0, 0.0], q.tolist(), [0.0] * 7,
                                          [0.0] * 7, physicsClientId=client)
        assert np.allclose(arm.jacobian(q)[:3], np.array(jac_lin), atol=1e-6)
        tau_pb = pb.calculateInverseDynamics(body, q.tolist(), qd.tolist(), qdd.tolist(), physicsClientId=client)
        assert np.allclose(arm.inverse_dynamics(q, qd, qdd), tau_pb, atol=1e-6)
        M = arm.mass_matrix(q)
        assert np.allclose(M, M.T) and np.allclose(M, pb.calculateMassMatrix(body, q.tolist(), physicsClientId=client),
                                                   atol=1e-6)


def test_dynamics_self_check_detects_damping():
    simulator = ArmSimulator()
    try:
        assert simulator.dynamics_error < 1e-4
        for j in simulator.world.joints:  # put the URDF damping back: the check must fail
            pb.changeDynamics(simulator.world.robot, j, jointDamping=0.5, physicsClientId=simulator.world.client)
        with pytest.raises(RuntimeError, match="dynamics differ"):
            simulator.verify_dynamics()
    finally:
        simulator.close()


def test_tracks_minimum_jerk_path_and_holds():
    simulator = ArmSimulator()
    try:
        start = simulator.state().ee_position
        goal = start + np.array([0.0, 0.4, 0.0])
        t = np.arange(0, 1.5 + 1e-9, 0.001)
        path = minimum_jerk(t, start, goal, 1.5)
        velocity = np.gradient(path, 0.001, axis=0)
        errors = []
        for p, v in zip(path, velocity):
            assert simulator.command(p, v, stamp=simulator.t) is None
            simulator.step()
            state = simulator.state()
            errors.append(np.linalg.norm(state.ee_position - p))
            arm = simulator.arm
            assert np.all(state.q >= arm.lower) and np.all(state.q <= arm.upper)
        errors = np.array(errors)
        assert np.sqrt(np.mean(errors ** 2)) < 0.003
        assert errors.max() < 0.008
        # no further setpoints: after the command timeout it holds
        for _ in range(150):
            simulator.step()
        held = simulator.state().ee_position
        for _ in range(2000):
            simulator.step()
        assert simulator.state().holding
        assert np.linalg.norm(simulator.state().ee_position - held) < 0.001
    finally:
        simulator.close()


def test_refuses_bad_setpoints_and_keeps_the_last_good_one(sim):
    sim.world.reset(sim.ik.q_ref)
    good = sim.state().ee_position
    assert sim.command(good, np.zeros(3), stamp=sim.t) is None
    assert "not finite" in sim.command([np.nan, 0, 0.5])
    assert "not finite" in sim.command(good, [0, np.inf, 0])
    assert "out of reach" in sim.command([3.0, 0.0, 0.5])
    assert "floor" in sim.command([0.5, 0.0, -0.2])
    assert np.array_equal(sim._command[0], good)
    for _ in range(50):
        sim.step()
    assert np.linalg.norm(sim.state().ee_position - good) < 1e-3


def read_binary_stl(path):
    data = open(path, "rb").read()
    count = int(np.frombuffer(data[80:84], np.uint32)[0])
    records = np.frombuffer(data[84:84 + 50 * count], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    return records["v"].reshape(-1, 3).astype(float)


def test_clearance_equals_analytic_distance():
    simulator = ArmSimulator(SimConfig(tool_offset=[0.0, 0.0, 0.0]))  # placements in the link-7 frame
    try:
        # The flange face of link 7 is its mesh's top plane (z max in the link frame):
        # a sphere on the flange axis, beyond the face, is (gap - r) away from it.
        vertices = read_binary_stl(os.path.join(os.path.dirname(iiwa_urdf_path()), "meshes", "link_7.stl"))
        face = vertices[:, 2].max()
        placement = simulator.arm.forward(simulator.state().q)
        axis = placement.rotation[:, 2]
        for gap, radius in ((0.05, 0.02), (0.12, 0.05)):
            centre = placement.translation + (face + gap + radius) * axis
            simulator.set_obstacles({("s", 0): Sphere(centre, radius)})
            clearance, contacts = simulator.clearance()
            assert clearance == pytest.approx(gap, abs=0.001)
            assert contacts == 0
        # moved into the flange: negative clearance (penetration) and contacts
        centre = placement.translation + (face + 0.015) * axis
        simulator.set_obstacles({("s", 0): Sphere(centre, 0.02)})
        simulator.step()
        clearance, contacts = simulator.clearance()
        assert clearance < 0 and contacts > 0
        # obstacles are replaced, moved and removed by key
        simulator.set_obstacles({("b", 1): Box([0.5, 0.5, 0.3], [0.1, 0.1, 0.1])})
        assert list(simulator.world.bodies) == [("b", 1)]
        # the search is bounded: an obstacle beyond it reads as the bound
        assert simulator.clearance(max_distance=0.05)[0] == pytest.approx(0.05)
        simulator.set_obstacles({})
        assert simulator.clearance()[0] == np.inf
    finally:
        simulator.close()


def test_one_solve_ik_equals_the_explicit_pseudo_inverse(sim):
    """z + J^T (J J^T + l I)^-1 (v - J z) is J# v + (I - J# J) z, without forming J# or the projector."""
    from dmp_obstacle_avoidance.arm.ik import damped_least_squares_step
    rng = np.random.default_rng(4)
    arm = sim.arm
    for q in random_configurations(arm, 20, seed=3):
        _, J = arm.placement_and_jacobian(q)
        twist, q_rest = rng.normal(size=6) * 0.1, rng.uniform(arm.lower * 0.5, arm.upper * 0.5)
        gain, damping = 2.0, 1e-3
        J_pinv = J.T @ np.linalg.inv(J @ J.T + damping * np.eye(6))
        expected = J_pinv @ twist + (np.eye(7) - J_pinv @ J) @ (gain * (q_rest - q))
        out = [np.empty(7) for _ in range(3)]
        flags = damped_least_squares_step(J, twist, gain, q_rest, damping, np.full(7, 1e-6), q, np.zeros(7),
                                          np.full(7, -10.0), np.full(7, 10.0), 0.001, *out, np.zeros(7), 20.0)
        assert flags == 0
        np.testing.assert_allclose(out[1], expected, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out[0], q + 0.001 * expected, rtol=0, atol=1e-15)


def test_a_joint_held_at_its_limit_leaves_the_task_to_the_other_joints(sim):
    """The elbow 1 mrad from its lower limit, a task that needs it to fold on (the joint velocity
    that the task alone asks for has q4 at -1 rad/s): q4 moves at most its room towards the limit,
    and the other six joints are the damped least-squares solution of the task without it (its
    column out of J, its motion out of v), so the end effector does what the six joints can.
    Cutting q4's speed alone (the other joints as they were) misses the task by far more."""
    from dmp_obstacle_avoidance.arm.ik import damped_least_squares_step
    arm = sim.arm
    rng = np.random.default_rng(7)
    dt, deceleration, damping, elbow = 0.001, 20.0, 1e-3, 3
    for q in random_configurations(arm, 10, seed=5):
        q[elbow] = arm.lower[elbow] + 0.001
        _, J = arm.placement_and_jacobian(q)
        wanted = rng.normal(size=7) * 0.2
        wanted[elbow] = -1.0
        twist = J @ wanted
        out = [np.empty(7) for _ in range(3)]
        flags = damped_least_squares_step(J, twist, 0.0, q, damping, np.full(7, 1e-6), q, np.zeros(7),
                                          arm.lower, arm.upper, dt, *out, np.zeros(7), deceleration)
        qd = out[1]
        room = min(np.sqrt(2.0 * deceleration * 0.001), 0.001 / dt)
        assert flags & 2 and qd[elbow] == pytest.approx(-room)
        assert out[0][elbow] >= arm.lower[elbow]
        free = J.copy()
        free[:, elbow] = 0.0
        rest = twist - J[:, elbow] * qd[elbow]
        expected = free.T @ np.linalg.solve(free @ free.T + damping * np.eye(6), rest)
        expected[elbow] = qd[elbow]
        np.testing.assert_allclose(qd, expected, rtol=1e-9, atol=1e-12)
        full = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), twist)
        cut = full.copy()
        cut[elbow] = qd[elbow]
        assert np.linalg.norm(J @ qd - twist) < 0.5 * np.linalg.norm(J @ cut - twist)


def test_a_setpoint_not_yet_refreshed_is_carried_on_at_its_velocity_until_it_times_out():
    """Between setpoints (the node steps the physics in batches; a late controller sends fewer) the
    IK's target moves on at the setpoint's velocity instead of pulling the arm back to it, until the
    setpoint is older than ``command_timeout`` (50 ms): then the reference holds where it is, and a
    controller that stops sending leaves the arm there. 40 ms after a setpoint at 0.2 m/s the IK's
    reference is 8 mm on; from 50 ms on it stays 10 mm on."""
    simulator = ArmSimulator(SimConfig())
    try:
        start = simulator.state().ee_position
        velocity = np.array([0.0, 0.2, 0.0])
        assert simulator.command(start, velocity, stamp=simulator.t) is None
        moved = []
        for k in range(1, 121):
            simulator.step()
            if k in (40, 50, 120):
                moved.append(simulator.arm.ee_position(simulator.ik.q_ref) - start)
                assert simulator.holding == (k > 50), k
        at_40, at_50, at_120 = moved
        assert 0.0075 < at_40[1] < 0.0085 and abs(at_40[0]) < 1e-4 and abs(at_40[2]) < 1e-4, at_40
        assert 0.0095 < at_50[1] < 0.0105, at_50
        np.testing.assert_allclose(at_120, at_50, atol=1e-6)
    finally:
        simulator.close()
