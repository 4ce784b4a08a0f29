"""``iiwa_sim``: the PyBullet KUKA iiwa as a ROS 2 node (DESIGN.md section 4).

In: ``setpoint`` (trajectory_msgs/MultiDOFJointTrajectory, one point) with
``command_interface`` cartesian; with joint, as a ros2_control arm, ``joint_trajectory``
(trajectory_msgs/JointTrajectory: its first point, reached at ``time_from_start``) and
``commands`` (std_msgs/Float64MultiArray: joint positions); both:
``obstacles`` and ``world_obstacles`` (visualization_msgs/MarkerArray: the world's bodies;
a scenario run sensor-only sends them to the simulator alone). Out: ``points``
(sensor_msgs/PointCloud2, with ``camera``: the depth camera's returns, sensor-data QoS), ``joint_states`` (at
``joint_states_rate_hz``), ``ee_state`` (nav_msgs/Odometry, at ``publish_rate_hz``), ``clearance`` (std_msgs/Float64, negative =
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
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64, Float64MultiArray, Int32
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry
from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, camera_config, sim_config
from dmp_obstacle_avoidance.ros.point_clouds import xyz_cloud
from dmp_obstacle_avoidance.sim.simulator import ArmSimulator
from dmp_obstacle_avoidance.ros.conversions import apply_marker_array, duration_seconds, frame_matches
from dmp_obstacle_avoidance.ros.refusals import Refusals
from dmp_obstacle_avoidance.ros.params import ConfigError, declare_all
from dmp_obstacle_avoidance.ros.runtime import Publications, run_node

SPEC = IIWA_SIM  # the parameter table (parameter_tables.py): descriptors, defaults, live or restart-only


def _extra_check(values):
    if np.linalg.norm(values["orientation"]) < 0.5:
        return "orientation must be a unit quaternion"
    return None


class IiwaSimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("iiwa_sim", **kwargs)
        self.publications = Publications(self)  # a failed publish is counted, never fatal
        values = declare_all(self, SPEC, _extra_check, self._on_live)
        self.values = values
        self.sim = ArmSimulator(sim_config(values))
        self.executor_kind = values["executor"]
        self.frame_id = values["frame_id"]
        self.registry = ObstacleRegistry(timeout=values["obstacle_timeout"])
        self._registry_version = -1

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        if values["command_interface"] == "joint":  # commands: reliable, the newest alone
            command_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
            self.create_subscription(JointTrajectory, "joint_trajectory", self._on_joint_trajectory, command_qos)
            self.create_subscription(Float64MultiArray, "commands", self._on_position_commands, command_qos)
        else:
            self.create_subscription(MultiDOFJointTrajectory, "setpoint", self._on_setpoint, reliable)
        self.create_subscription(MarkerArray, "obstacles", self._on_obstacles, reliable)
        self.create_subscription(MarkerArray, "world_obstacles", self._on_obstacles, reliable)
        self.camera = None
        if values["camera"]:  # rendered in a process of its own: a render must not delay the physics
            from dmp_obstacle_avoidance.sim.camera_process import CameraProcess, CameraStartError
            try:
                self.camera = CameraProcess(camera_config(values), self.sim.world.joint_state()[0])
            except CameraStartError as exc:  # camera: true cannot be honoured
                self.sim.close()
                raise ConfigError(f"camera: {exc}") from None
            self.pub_points = self.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
        self._next_frame = 0.0
        self.frames = 0
        self._closest_link = ""   # the link nearest an obstacle (PyBullet's shapes), with the clearance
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

        self.refusals = Refusals(self.get_logger())
        self.capped_steps = 0
        self._wall_start = time.monotonic()
        self._sim_start = self.sim.t
        self._next_publish = 0.0
        self._next_joints = 0.0
        self._next_clearance = 0.0
        self._next_status = 0.0
        self._was_holding = None
        # The timer runs at the ee_state rate and steps the physics in batches of
        # physics_rate / publish_rate (1 ms steps): a callback per physics step
        # would cost most of the node's CPU in executor overhead.
        self.create_timer(1.0 / min(values["publish_rate_hz"], values["physics_rate_hz"]), self._on_timer)
        self.get_logger().info(
            f"iiwa_sim ready: {values['physics_rate_hz']:.0f} Hz physics, command timeout "
            f"{values['command_timeout']} s, end effector at {np.round(self.sim.state().ee_position, 3).tolist()}")

    def helper_pids(self):
        """The processes that work for this node (the camera's renderer): they run at its ``cpu_nice``."""
        return [self.camera.pid] if self.camera is not None else []

    def close(self):
        if self.camera is not None:
            self.camera.close()
        self.sim.close()

    # ------------------------------------------------------------ inputs
    def _on_live(self, changed, values):
        """A live parameter changed (checked against the table); rates are read each tick."""
        sim = self.sim
        for name, value in changed.items():
            if name == "kp":
                sim.control.kp[:] = value
            elif name == "kd":
                sim.control.kd[:] = value
            elif name == "command_timeout":
                sim.config.command_timeout = value
            elif name == "reach":
                sim.config.reach = value
            elif name == "obstacle_timeout":
                self.registry.timeout = float(value)
            elif name == "ik_position_gain":
                sim.ik.gains.position_gain = value
            elif name == "ik_posture_gain":
                sim.ik.gains.posture_gain = value
            elif name == "ik_damping":
                sim.ik.gains.damping = value
            elif name == "link_avoidance":
                sim.link_repulsion.config.enabled = bool(value)
            elif name == "link_avoidance_influence":
                sim.link_repulsion.config.influence = float(value)
            elif name == "link_avoidance_max_speed":
                sim.link_repulsion.config.max_speed = float(value)
            elif name == "link_avoidance_max_acceleration":
                sim.link_repulsion.config.max_acceleration = float(value)
            elif name == "link_avoidance_swivel_search":
                sim.link_repulsion.config.swivel_search = bool(value)
        return None

    def _refuse(self, reason: str):
        self.refusals.refuse("setpoint", f"{reason} (holding)")

    def _on_setpoint(self, msg: MultiDOFJointTrajectory):
        if not frame_matches(msg.header, self.frame_id):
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

    def _on_joint_trajectory(self, msg: JointTrajectory):
        if not msg.points:
            return self.refusals.refuse("joint_trajectory", "no point in the trajectory (holding)")
        point = msg.points[0]
        reason = self.sim.command_named_joints(msg.joint_names, point.positions, point.velocities,
                                               duration_seconds(point.time_from_start))
        if reason:
            self.refusals.refuse("joint_trajectory", f"{reason} (holding)")

    def _on_position_commands(self, msg: Float64MultiArray):
        reason = self.sim.command_joints(msg.data, None, None)
        if reason:
            self.refusals.refuse("commands", f"{reason} (holding)")

    def _on_obstacles(self, msg: MarkerArray):
        problems = apply_marker_array(self.registry, msg, self.sim.t, self.frame_id)
        if problems:
            self.refusals.refuse("obstacle", f"{problems[0]} ({len(problems)} in this message)")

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
            self.publications.publish(self.pub_clock, self._clock_msg)
        v = self.values
        if now >= self._next_publish:
            self._next_publish = now + 1.0 / v["publish_rate_hz"] - 0.5 * self.sim.config.time_step
            self._publish_ee_state()
        if v["joint_states_rate_hz"] > 0 and now >= self._next_joints:
            self._next_joints = now + 1.0 / v["joint_states_rate_hz"]
            self._publish_joints()
        if self.camera is not None:
            self._camera(now)
        if now >= self._next_clearance:
            self._next_clearance = now + 1.0 / v["clearance_rate_hz"]
            clearance, contacts, self._closest_link = self.sim.world.closest_link(v["clearance_max_distance"])
            self._clearance_msg.data = float(clearance) if np.isfinite(clearance) else float("inf")
            self._contacts_msg.data = int(contacts)
            self.publications.publish(self.pub_clearance, self._clearance_msg)
            self.publications.publish(self.pub_contacts, self._contacts_msg)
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
                  "command_interface": self.sim.config.command_interface,
                  "refused": str(self.refusals.total), "capped_steps": str(self.capped_steps),
                  # whole-arm avoidance: the links' push in the null space acts, and their clearance (capsules)
                  "link_avoidance_active": str(self.sim.link_repulsion.active).lower(),
                  "link_clearance": f"{self.sim.link_repulsion.closest:.4f}",
                  "link_avoidance_swivel": str(self.sim.kinematic.swivel.active).lower(),
                  "camera_frames": str(self.frames),
                  "camera_renderer": ("running" if self.camera.alive else "exited") if self.camera else "off",
                  "camera_latency_ms": f"{1e3 * self.camera.latency:.1f}" if self.camera else "nan",
                  "closest_link": self._closest_link}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.publications.publish(self.pub_status, status)

    def _camera(self, now: float):
        """Publish a rendered frame when one is back; ask for the next at ``camera_rate_hz``
        (simulated time), in the posture and among the obstacles of this instant."""
        rendered = self.camera.poll()
        if rendered is not None:
            stamp, points = rendered
            self._publish_points(stamp, points)
        if now >= self._next_frame and self.camera.alive:  # a dead renderer shows in the status
            q, _ = self.sim.world.joint_state()
            obstacles = {key: body[1] for key, body in self.sim.world.bodies.items()}
            # stamped with the posture's time, on the joint states' clock: the self-filter matches the two
            if self.camera.request(q, obstacles, self.get_clock().now().nanoseconds * 1e-9):
                self._next_frame = now + 1.0 / self.values["camera_rate_hz"]

    def _publish_points(self, stamp: float, points):
        # The pixels with a return only (unorganised, dense), as depth drivers publish by default: a
        # 160 x 120 organised cloud is 230 kB, past Linux's default socket buffer (212 kB), which a
        # best-effort reader then loses whole when it is slow; the returns are a sixth of it here.
        seconds = int(stamp)
        msg = xyz_cloud(points, self.values["camera_frame_id"],
                        Time(sec=seconds, nanosec=min(int(round((stamp - seconds) * 1e9)), 999_999_999)))
        self.publications.publish(self.pub_points, msg)
        self.frames += 1

    def _publish_joints(self):
        q, qd = self.sim.world.joint_state()
        self._joint_msg.header.stamp = self.get_clock().now().to_msg()
        self._joint_msg.position = q.tolist()
        self._joint_msg.velocity = qd.tolist()
        self._joint_msg.effort = self.sim.torque.tolist()
        self.publications.publish(self.pub_joints, self._joint_msg)

    def _publish_ee_state(self):
        s = self.sim.state()
        o = self._odom
        o.header.stamp = self.get_clock().now().to_msg()
        pose, twist = o.pose.pose, o.twist.twist
        pose.position.x, pose.position.y, pose.position.z = map(float, s.ee_position)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = map(float, s.ee_orientation)
        twist.linear.x, twist.linear.y, twist.linear.z = map(float, s.ee_velocity)
        self.publications.publish(self.pub_ee, o)


def main(args=None):
    return run_node(IiwaSimNode, "iiwa_sim", args)


if __name__ == "__main__":
    sys.exit(main())
