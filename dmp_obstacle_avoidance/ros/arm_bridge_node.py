"""``arm_bridge``: the controller's Cartesian setpoints as joint commands for a robot arm.

In: ``setpoint`` (trajectory_msgs/MultiDOFJointTrajectory, one point, reliable),
``joint_states`` (sensor_msgs/JointState, sensor-data QoS), ``obstacles``
(visualization_msgs/MarkerArray, reliable: the links' null-space avoidance).
Out, at ``command_rate_hz``: ``joint_trajectory`` (trajectory_msgs/JointTrajectory,
one point, positions and velocities, ``time_from_start`` one command period: a
ros2_control joint_trajectory_controller) or ``commands`` (std_msgs/Float64MultiArray,
positions: a forward_position_controller), as ``command_type`` says; ``~/status``
(diagnostic_msgs/DiagnosticStatus, ``status_rate_hz`` and at once when holding starts
or ends). The core is ``bridge.joint_commands.JointCommandBridge``; this converts.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from dmp_obstacle_avoidance.bridge.config import ARM_BRIDGE, BridgeConfig
from dmp_obstacle_avoidance.bridge.joint_commands import JointCommandBridge
from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry
from dmp_obstacle_avoidance.ros.conversions import apply_marker_array, frame_matches
from dmp_obstacle_avoidance.ros.params import ConfigError, declare_all
from dmp_obstacle_avoidance.ros.refusals import Refusals
from dmp_obstacle_avoidance.ros.runtime import Publications, run_node

SPEC = ARM_BRIDGE


def bridge_config(values: dict) -> BridgeConfig:
    """The core's config of a parameter set (its ``bridge`` entries)."""
    return BridgeConfig(**{name: (list(v) if isinstance(v, (list, tuple)) else v)
                           for name, v in values.items() if name in BridgeConfig.PARAMETERS})


class ArmBridgeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("arm_bridge", **kwargs)
        self.values = v = declare_all(self, SPEC, None, self._on_live)
        self.executor_kind = v["executor"]
        self.frame_id = v["frame_id"]
        try:
            self.bridge = JointCommandBridge(bridge_config(v))
        except ValueError as exc:  # a URDF that does not load, a q_rest of the wrong length
            raise ConfigError(str(exc)) from None
        self.registry = ObstacleRegistry(timeout=v["obstacle_timeout"])
        self._registry_version = -1
        self.refusals = Refusals(self.get_logger())
        self.publications = Publications(self)

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        # commands: reliable, the newest alone (a queued old command is never the one to follow)
        command_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.create_subscription(MultiDOFJointTrajectory, "setpoint", self._on_setpoint, command_qos)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data)
        self.create_subscription(MarkerArray, "obstacles", self._on_obstacles, reliable)
        self.command_type = v["command_type"]
        names = list(self.bridge.joint_names)
        if self.command_type == "joint_trajectory":
            self.pub_command = self.create_publisher(JointTrajectory, "joint_trajectory", command_qos)
            self._msg = JointTrajectory(joint_names=names)
            self._point = JointTrajectoryPoint()
            period = Duration()
            period.sec, period.nanosec = 0, int(round(1e9 * self.bridge.dt))
            self._point.time_from_start = period
            self._msg.points = [self._point]
        else:
            self.pub_command = self.create_publisher(Float64MultiArray, "commands", command_qos)
            self._msg = Float64MultiArray()
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", 10)
        self.commands = 0
        self.holds = 0
        self.last = None
        self._next_status = 0.0
        self._was_holding = None
        self._compute_time = np.zeros(1024)
        self.create_timer(self.bridge.dt, self._on_timer)
        self.get_logger().info(f"arm_bridge ready: {v['command_rate_hz']:.0f} Hz {self.command_type} for "
                               f"{len(names)} joints ({', '.join(names)})")

    def _on_live(self, changed, values):
        try:
            config = bridge_config(values).validate()
        except ValueError as exc:
            return str(exc)
        b = self.bridge
        b.config = config
        gains = b.ik.gains
        gains.position_gain, gains.posture_gain, gains.damping = \
            config.ik_position_gain, config.ik_posture_gain, config.ik_damping
        links = b.kinematic.link_repulsion.config
        links.enabled, links.influence, links.max_speed, links.max_acceleration, links.swivel_search = \
            config.link_avoidance, config.link_avoidance_influence, config.link_avoidance_max_speed, \
            config.link_avoidance_max_acceleration, config.link_avoidance_swivel_search
        if "obstacle_timeout" in changed:
            self.registry.timeout = float(values["obstacle_timeout"])
        return None

    # ------------------------------------------------------------- inputs
    def _on_setpoint(self, msg: MultiDOFJointTrajectory):
        if not frame_matches(msg.header, self.frame_id):
            return self.refusals.refuse("setpoint", f"frame {msg.header.frame_id!r} is not {self.frame_id!r}")
        if not msg.points or not msg.points[0].transforms:
            return self.refusals.refuse("setpoint", "no point / transform in the trajectory")
        point = msg.points[0]
        t = point.transforms[0].translation
        velocity = None
        if point.velocities:
            lin = point.velocities[0].linear
            velocity = [lin.x, lin.y, lin.z]
        reason = self.bridge.update_setpoint([t.x, t.y, t.z], velocity, time.monotonic())
        if reason:
            self.refusals.refuse("setpoint", f"{reason} (the last one stays in force)")

    def _on_joint_states(self, msg: JointState):
        now = time.monotonic()
        measured = None
        stamp = msg.header.stamp
        if stamp.sec or stamp.nanosec:  # when the arm was there, on this clock (a late message is no fault)
            age = self.get_clock().now().nanoseconds * 1e-9 - (stamp.sec + 1e-9 * stamp.nanosec)
            if 0.0 <= age < 1.0:
                measured = now - age
        reason = self.bridge.update_joint_state(msg.name, msg.position, now, measured)
        if reason:
            self.refusals.refuse("joint_states", reason)

    def _on_obstacles(self, msg: MarkerArray):
        problems = apply_marker_array(self.registry, msg, time.monotonic(), self.frame_id)
        if problems:
            self.refusals.refuse("obstacle", f"{problems[0]} ({len(problems)} in this message)")

    # --------------------------------------------------------------- loop
    def _on_timer(self):
        now = time.monotonic()
        if self.registry.prune(now) or self.registry.version != self._registry_version:
            self.bridge.set_obstacles(self.registry.as_dict())
            self._registry_version = self.registry.version
        command = self.bridge.command(now)
        if command is not None:
            self._compute_time[self.commands % len(self._compute_time)] = time.monotonic() - now
            self.commands += 1
            self.holds += int(command.holding)
            self.last = command
            self._publish(command)
        holding = self.bridge.holding
        if now >= self._next_status or holding != self._was_holding:
            self._next_status = now + 1.0 / self.values["status_rate_hz"]
            self._was_holding = holding
            self._publish_status()

    def _publish(self, command):
        positions = command.positions.tolist()
        if self.command_type == "joint_trajectory":
            # header.stamp stays zero: "start on arrival", joint_trajectory_controller's rule for a
            # streamed one-point trajectory (a stamp would be read as a start time in its clock)
            self._point.positions = positions
            self._point.velocities = command.velocities.tolist()
        else:
            self._msg.data = positions
        self.publications.publish(self.pub_command, self._msg)

    def _publish_status(self):
        b = self.bridge
        status = DiagnosticStatus(name="arm_bridge", hardware_id="arm_bridge")
        status.level = DiagnosticStatus.WARN if b.holding else DiagnosticStatus.OK
        status.message = f"holding: {b.reason}" if b.holding else "tracking setpoints"
        n = min(self.commands, len(self._compute_time))
        values = {"mode": "holding" if b.holding else "tracking", "reason": b.reason,
                  "command_type": self.command_type, "commands": str(self.commands), "holds": str(self.holds),
                  "resyncs": str(b.resyncs),
                  "compute_median_ms": f"{1e3 * float(np.median(self._compute_time[:n])):.4f}" if n else "nan",
                  "singularity_scale": f"{self.last.singularity_scale:.3f}" if self.last else "1.000",
                  "condition_number": f"{self.last.condition_number:.1f}" if self.last else "nan",
                  "link_avoidance_active": str(b.kinematic.link_repulsion.active).lower(),
                  "link_avoidance_swivel": str(b.kinematic.swivel.active).lower(),
                  "limits_hit": ",".join(f"{k}={c}" for k, c in sorted(b.limit_counts.items())),
                  "refused": self.refusals.summary(), "publish_failures": str(self.publications.failed)}
        status.values = [KeyValue(key=k, value=val) for k, val in values.items()]
        self.publications.publish(self.pub_status, status)


def main(args=None):
    return run_node(ArmBridgeNode, "arm_bridge", args)


if __name__ == "__main__":
    sys.exit(main())
