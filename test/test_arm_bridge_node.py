"""arm_bridge, and iiwa_sim on joint commands, as separate processes driven over DDS: bad
setpoints, joint states and joint commands are refused with a throttled message, the arm
holds, and nothing non-finite is published."""
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Transform, Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from ros_helpers import observer, ROOT, node_process, spin_until

BRIDGE = str(ROOT / "config" / "arm_bridge.yaml")
SIM = str(ROOT / "config" / "iiwa_sim.yaml")
JOINTS = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
Q0 = [0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def ros(tmp_path):
    with observer("bridge_test") as (domain, node, executor):
        yield domain, node, executor, tmp_path


def setpoint(position, velocity=(0.0, 0.0, 0.0)):
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = "world"
    point = MultiDOFJointTrajectoryPoint()
    tf, vel = Transform(), Twist()
    tf.translation.x, tf.translation.y, tf.translation.z = map(float, position)
    tf.rotation.y = 1.0
    vel.linear.x, vel.linear.y, vel.linear.z = map(float, velocity)
    point.transforms, point.velocities = [tf], [vel]
    msg.points = [point]
    return msg


def values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.values}


def test_the_bridge_refuses_bad_setpoints_and_joint_states_holds_and_publishes_only_finite_commands(ros):
    domain, node, executor, tmp = ros
    commands, status = [], []
    node.create_subscription(JointTrajectory, "joint_trajectory", commands.append, RELIABLE)
    node.create_subscription(DiagnosticStatus, "arm_bridge/status", status.append, 10)
    pub_setpoint = node.create_publisher(MultiDOFJointTrajectory, "setpoint", RELIABLE)
    pub_joints = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    q = list(Q0)

    def feed(seconds, message=None, joints=None):
        """Joint states of the arm following every command (a perfect robot) and ``message`` as the
        setpoint, at 100 Hz, for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if commands:
                q[:] = commands[-1].points[0].positions
            js = joints or JointState(name=JOINTS, position=[float(v) for v in q])
            js.header.stamp = node.get_clock().now().to_msg()
            pub_joints.publish(js)
            if message is not None:
                pub_setpoint.publish(message)
            executor.spin_once(timeout_sec=0.01)

    with node_process(["arm_bridge", "--ros-args", "--params-file", BRIDGE], domain, tmp / "bridge.log"):
        assert spin_until(executor, lambda: len(status) > 0, 30), (tmp / "bridge.log").read_text()
        feed(1.0)
        assert commands, (tmp / "bridge.log").read_text()
        held = commands[-1]
        assert held.joint_names == JOINTS and values(status[-1])["mode"] == "holding"
        assert np.allclose(held.points[0].positions, Q0, atol=1e-9)  # no setpoint yet: where the arm is
        from dmp_obstacle_avoidance.arm.tracker import KinematicArm
        kinematic = KinematicArm()
        start = kinematic.arm.ee_position(np.array(Q0))
        target = start + np.array([0.0, 0.08, 0.0])

        def reached() -> bool:
            moved = np.array(commands[-1].points[0].positions)
            return bool(np.linalg.norm(kinematic.arm.ee_position(moved) - target) < 0.005)
        # 2 s on an idle machine; on a busy one this loop's joint states come late, and the bridge
        # rightly holds while they are stale, so it is given until the generous bound
        end = time.monotonic() + 30.0
        feed(2.0, setpoint(target))
        while not reached() and time.monotonic() < end:
            feed(0.2, setpoint(target))
        assert reached(), (len(commands), [(values(m)["mode"], values(m).get("reason")) for m in status[-5:]])
        moved = np.array(commands[-1].points[0].positions)
        assert values(status[-1])["mode"] == "tracking"
        n = len(commands)
        for bad in (setpoint([np.nan, 0.0, 0.5]), setpoint([3.0, 0.0, 0.5]), setpoint(target, [np.inf, 0, 0])):
            feed(0.4, bad)
        feed(0.3, None, JointState(name=["elbow"] + JOINTS[1:], position=list(q)))
        feed(0.3, None, JointState(name=JOINTS, position=[float("nan")] * 7))
        feed(0.5)
        spin_until(executor, lambda: False, 0.3)
        last = values(status[-1])
        refused = dict(kv.split("=") for kv in last["refused"].split(","))
        assert int(refused["setpoint"]) >= 3 and int(refused["joint_states"]) >= 2, last["refused"]
        assert last["mode"] == "holding" and "older" in last["reason"]
        after = commands[n:]
        positions = np.array([m.points[0].positions for m in after])
        velocities = np.array([m.points[0].velocities for m in after])
        assert len(after) > 100 and np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))
        # the arm held where the last accepted setpoint left it: bad input moved nothing
        assert np.abs(positions - moved).max() < 0.01
    log = (tmp / "bridge.log").read_text()
    # throttled: a second of bad setpoints at 100 Hz gives a handful of lines, not a hundred
    assert 1 <= log.count("setpoint refused") <= 8, log.count("setpoint refused")


def test_the_simulated_arm_refuses_bad_joint_commands_and_holds(ros):
    domain, node, executor, tmp = ros
    joints, status = [], []
    node.create_subscription(JointState, "joint_states", joints.append, 50)
    node.create_subscription(DiagnosticStatus, "iiwa_sim/status", status.append, 10)
    pub_trajectory = node.create_publisher(JointTrajectory, "joint_trajectory", RELIABLE)
    pub_positions = node.create_publisher(Float64MultiArray, "commands", RELIABLE)

    def trajectory(names, positions, velocities=()):
        point = JointTrajectoryPoint(positions=[float(v) for v in positions],
                                     velocities=[float(v) for v in velocities])
        point.time_from_start.nanosec = 4_000_000
        return JointTrajectory(joint_names=names, points=[point])

    def stream(seconds, publish):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            publish()
            executor.spin_once(timeout_sec=0.004)

    with node_process(["iiwa_sim", "--ros-args", "--params-file", SIM, "-p", "command_interface:=joint"], domain,
                      tmp / "sim.log"):
        assert spin_until(executor, lambda: len(joints) > 20 and status, 30), (tmp / "sim.log").read_text()
        assert values(status[-1])["command_interface"] == "joint"
        q0 = np.array(joints[-1].position)
        goal = q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2])
        stream(1.5, lambda: pub_trajectory.publish(trajectory(JOINTS[::-1], goal[::-1])))  # by name, any order
        assert np.abs(np.array(joints[-1].position) - goal).max() < 0.01
        n = len(joints)
        wild = goal + 0.5
        for bad in (trajectory(JOINTS[:-1] + ["elbow"], wild), trajectory(JOINTS, [np.nan] * 7),
                    trajectory(JOINTS, wild, [np.inf] * 7), trajectory(JOINTS[:3], wild[:3])):
            stream(0.3, lambda: pub_trajectory.publish(bad))
        stream(0.3, lambda: pub_positions.publish(Float64MultiArray(data=[float("nan")] * 7)))
        stream(0.3, lambda: pub_positions.publish(Float64MultiArray(data=[0.1] * 3)))
        spin_until(executor, lambda: False, 0.3)
        assert int(values(status[-1])["refused"]) >= 6  # every kind of bad command, each several times
        after = np.array([m.position for m in joints[n:]])
        assert len(after) > 50 and np.all(np.isfinite(after))
        assert np.abs(after - goal).max() < 0.01  # held the last accepted command
    assert (tmp / "sim.log").read_text().count("refused") <= 14  # throttled
