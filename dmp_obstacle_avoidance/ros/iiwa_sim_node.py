"""``iiwa_sim``: the PyBullet KUKA iiwa as a ROS 2 node (DESIGN.md section 4).

In: ``setpoint`` (trajectory_msgs/MultiDOFJointTrajectory, one point),
``obstacles`` (visualization_msgs/MarkerArray). Out: ``joint_states``,
``ee_state`` (nav_msgs/Odometry), ``clearance`` (std_msgs/Float64, negative =
penetration), ``contacts`` (std_msgs/Int32), ``~/status``
(diagnostic_msgs/DiagnosticStatus: tracking or holding, at 10 Hz and on change).

The timer callback steps the physics as many 1 ms steps as real time (times
``realtime_factor``) has advanced since the start, so missed timer ticks do not
slow the simulated clock; catch-up is capped, and the cap's hits are counted.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Int32
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from ..obstacle_registry import ObstacleRegistry
from ..sim.ik import IKGains
from ..sim.simulator import DEFAULT_Q, DOWN, ArmSimulator, SimConfig
from ..marker_conversion import apply_marker_array
from .params import Param, declare_all
from .runtime import run_node

SPEC = {
    "physics_rate_hz": Param(1000.0, "physics steps per simulated second", (100.0, 5000.0)),
    "publish_rate_hz": Param(1000.0, "joint_states / ee_state rate", (1.0, 5000.0)),
    "clearance_rate_hz": Param(100.0, "clearance / contacts rate", (1.0, 1000.0)),
    "realtime_factor": Param(1.0, "simulated seconds per wall second", (0.1, 20.0)),
    "publish_clock": Param(False, "publish the simulated time on /clock (for use_sim_time)"),
    "command_timeout": Param(0.1, "hold the last joint position when setpoints are older (s)", (0.001, 10.0)),
    "obstacle_timeout": Param(0.0, "drop obstacles not refreshed within this (s); 0 = keep", (0.0, 3600.0)),
    "kp": Param(400.0, "computed-torque position gain (1/s^2)", (1.0, 1e5)),
    "kd": Param(40.0, "computed-torque velocity gain (1/s)", (0.1, 1e3)),
    "ik_position_gain": Param(50.0, "IK task-space position gain (1/s)", (0.0, 1e3)),
    "ik_posture_gain": Param(2.0, "IK null-space posture gain (1/s)", (0.0, 100.0)),
    "ik_damping": Param(1e-3, "IK damped least squares lambda^2", (1e-9, 1.0)),
    "q_init": Param(list(DEFAULT_Q), "initial joint configuration (rad)", (-3.1, 3.1), length=7),
    "orientation": Param(list(DOWN), "end-effector orientation held by the IK (x, y, z, w)", (-1.0, 1.0), length=4),
    "tool_offset": Param([0.0, 0.0, 0.0], "tool point in the lbr_iiwa_link_7 frame (m)", (-0.5, 0.5), length=3),
    "reach": Param(0.95, "setpoints farther from the shoulder are refused (m)", (0.1, 1.3)),
    "frame_id": Param("world", "frame of every message", read_only=True),
}


def _extra_check(values):
    if np.linalg.norm(values["orientation"]) < 0.5:
        return "orientation must be a unit quaternion"
    return None


class IiwaSimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("iiwa_sim", **kwargs)
        values = declare_all(self, SPEC, _extra_check)
        self.values = values
        config = SimConfig(q_init=list(values["q_init"]), orientation=list(values["orientation"]),
                           tool_offset=list(values["tool_offset"]), time_step=1.0 / values["physics_rate_hz"],
                           kp=values["kp"], kd=values["kd"], command_timeout=values["command_timeout"],
                           reach=values["reach"],
                           ik=IKGains(position_gain=values["ik_position_gain"],
                                      posture_gain=values["ik_posture_gain"], damping=values["ik_damping"]))
        self.sim = ArmSimulator(config)
        self.frame_id = values["frame_id"]
        self.registry = ObstacleRegistry(timeout=values["obstacle_timeout"])
        self._registry_version = -1
        self.add_on_set_parameters_callback(self._on_change)

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.create_subscription(MultiDOFJointTrajectory, "setpoint", self._on_setpoint, reliable)
        self.create_subscription(MarkerArray, "obstacles", self._on_obstacles, reliable)
        self.pub_joints = self.create_publisher(JointState, "joint_states", 10)
        self.pub_ee = self.create_publisher(Odometry, "ee_state", 10)
        self.pub_clearance = self.create_publisher(Float64, "clearance", 10)
        self.pub_contacts = self.create_publisher(Int32, "contacts", 10)
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", 10)

        self._joint_msg = JointState()
        self._joint_msg.name = list(self.sim.arm.joint_names)
        self._odom = Odometry()
        self._odom.header.frame_id = self.frame_id
        self._odom.child_frame_id = "lbr_iiwa_link_7"
        self._clearance_msg, self._contacts_msg = Float64(), Int32()
        self.pub_clock = None
        if values["publish_clock"]:
            from rosgraph_msgs.msg import Clock
            self.pub_clock = self.create_publisher(Clock, "/clock", 10)
            self._clock_msg = Clock()

        self.refused = 0
        self.capped_steps = 0
        self._wall_start = time.monotonic()
        self._sim_start = self.sim.t
        self._next_publish = 0.0
        self._next_clearance = 0.0
        self._next_status = 0.0
        self._was_holding = None
        self.create_timer(1.0 / values["physics_rate_hz"], self._on_timer)
        self.get_logger().info(
            f"iiwa_sim ready: {values['physics_rate_hz']:.0f} Hz physics, command timeout "
            f"{values['command_timeout']} s, end effector at {np.round(self.sim.state().ee_position, 3).tolist()}")

    def close(self):
        self.sim.close()

    # ------------------------------------------------------------ inputs
    def _on_change(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for prm in params:
            if prm.name == "kp":
                self.sim.control.kp[:] = prm.value
            elif prm.name == "kd":
                self.sim.control.kd[:] = prm.value
            elif prm.name == "command_timeout":
                self.sim.config.command_timeout = prm.value
            elif prm.name == "ik_position_gain":
                self.sim.ik.gains.position_gain = prm.value
            elif prm.name == "ik_posture_gain":
                self.sim.ik.gains.posture_gain = prm.value
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str):
        self.refused += 1
        self.get_logger().warn(f"setpoint refused, holding: {reason}", throttle_duration_sec=1.0)

    def _on_setpoint(self, msg: MultiDOFJointTrajectory):
        if msg.header.frame_id not in (self.frame_id, "/" + self.frame_id):
            return self._refuse(f"frame {msg.header.frame_id!r} is not {self.frame_id!r}")
        if not msg.points or not msg.points[0].transforms:
            return self._refuse("no point / transform in the trajectory")
        point = msg.points[0]
        t = point.transforms[0].translation
        position = [t.x, t.y, t.z]
        velocity = None
        if point.velocities:
            v = point.velocities[0].linear
            velocity = [v.x, v.y, v.z]
        acceleration = None
        if point.accelerations:
            a = point.accelerations[0].linear
            acceleration = [a.x, a.y, a.z]
        reason = self.sim.command(position, velocity, acceleration, stamp=self.sim.t)
        if reason:
            self._refuse(reason)

    def _on_obstacles(self, msg: MarkerArray):
        problems = apply_marker_array(self.registry, msg, self.sim.t, self.frame_id)
        for problem in problems[:3]:
            self.get_logger().warn(f"obstacle refused: {problem}", throttle_duration_sec=1.0)

    # -------------------------------------------------------------- loop
    def _on_timer(self):
        target = self._sim_start + (time.monotonic() - self._wall_start) * self.values["realtime_factor"]
        steps = int((target - self.sim.t) / self.sim.config.time_step)
        if steps > 50:  # far behind (a stall): do not spiral, drop the backlog
            self.capped_steps += steps - 50
            self._sim_start -= (steps - 50) * self.sim.config.time_step
            steps = 50
        if steps <= 0:
            return
        if self.registry.prune(self.sim.t) or self.registry.version != self._registry_version:
            self.sim.set_obstacles(self.registry.as_dict())
            self._registry_version = self.registry.version
        for _ in range(steps):
            self.sim.step()
        now = self.sim.t
        if self.pub_clock is not None:
            self._clock_msg.clock.sec = int(now)
            self._clock_msg.clock.nanosec = int((now - int(now)) * 1e9)
            self.pub_clock.publish(self._clock_msg)
        if now >= self._next_publish:
            self._next_publish = now + 1.0 / self.values["publish_rate_hz"]
            self._publish_state()
        if now >= self._next_clearance:
            self._next_clearance = now + 1.0 / self.values["clearance_rate_hz"]
            clearance, contacts = self.sim.clearance()
            self._clearance_msg.data = float(clearance) if np.isfinite(clearance) else float("inf")
            self._contacts_msg.data = int(contacts)
            self.pub_clearance.publish(self._clearance_msg)
            self.pub_contacts.publish(self._contacts_msg)
        # at 10 Hz, and at once when the arm starts or stops holding (a dead controller shows within ms)
        if now >= self._next_status or self.sim.holding != self._was_holding:
            self._next_status = now + 0.1
            self._was_holding = self.sim.holding
            self._publish_status()

    def _publish_status(self):
        status = DiagnosticStatus(name="iiwa_sim", hardware_id="iiwa_sim")
        holding = self.sim.holding
        status.level = DiagnosticStatus.WARN if holding else DiagnosticStatus.OK
        status.message = "holding: no fresh setpoint" if holding else "tracking setpoints"
        values = {"mode": "holding" if holding else "tracking", "sim_time": f"{self.sim.t:.4f}",
                  "refused": str(self.refused), "capped_steps": str(self.capped_steps)}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.pub_status.publish(status)

    def _publish_state(self):
        s = self.sim.state()
        stamp = self.get_clock().now().to_msg()
        self._joint_msg.header.stamp = stamp
        self._joint_msg.position = s.q.tolist()
        self._joint_msg.velocity = s.qd.tolist()
        self._joint_msg.effort = self.sim.torque.tolist()
        self.pub_joints.publish(self._joint_msg)
        o = self._odom
        o.header.stamp = stamp
        pose, twist = o.pose.pose, o.twist.twist
        pose.position.x, pose.position.y, pose.position.z = map(float, s.ee_position)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = map(float, s.ee_orientation)
        twist.linear.x, twist.linear.y, twist.linear.z = map(float, s.ee_velocity)
        self.pub_ee.publish(o)


def main(args=None):
    return run_node(IiwaSimNode, "iiwa_sim", args)


if __name__ == "__main__":
    sys.exit(main())
