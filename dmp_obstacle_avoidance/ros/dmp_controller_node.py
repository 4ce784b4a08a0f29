"""``dmp_controller``: the reactive DMP controller as a ROS 2 node (DESIGN.md section 4).

In: ``obstacles`` (MarkerArray, reliable), ``ee_state`` (Odometry, best effort,
depth 1), ``joint_states`` (JointState, sensor-data QoS: the measured arm, whose
links get barrier rows), ``goal`` (PoseStamped). Out: ``setpoint`` (MultiDOFJointTrajectory,
one point), ``setpoint_pose`` (PoseStamped) and ``setpoint_twist`` (TwistStamped), the same setpoint
decimated to ``cartesian_output_rate_hz`` for Cartesian stacks, ``status`` (DiagnosticStatus, ~10 Hz),
``~/markers`` (planned path, coupling vector, and the point clusters as obstacles). Services ``~/start``,
``~/stop``, ``~/reset``. With ``use_points``: ``points`` (sensor_msgs/PointCloud2, sensor-data QoS, in
``points_frame_id`` or ``frame_id``), a depth camera's cloud; each cluster becomes an obstacle
(``perception.pipeline``). ``use_markers`` false: ``obstacles`` is not subscribed.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Transform, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, PointCloud2
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from dmp_obstacle_avoidance.common.limits import LimitFlag
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.perception.config import PointsConfig
from dmp_obstacle_avoidance.ros.conversions import apply_marker_array, frame_matches, obstacle_to_marker
from dmp_obstacle_avoidance.ros.parameter_tables import CONTROLLER, controller_config, points_config
from dmp_obstacle_avoidance.ros.point_clouds import cloud_xyz
from dmp_obstacle_avoidance.ros.params import ConfigError, declare_all
from dmp_obstacle_avoidance.ros.refusals import Refusals
from dmp_obstacle_avoidance.ros.runtime import Publications, run_node

SPEC = CONTROLLER  # the parameter table (parameter_tables.py): descriptors, defaults, live or restart-only

def _extra_check(values):
    if any(lo >= hi for lo, hi in zip(values["workspace_min"], values["workspace_max"])):
        return "workspace_min must be below workspace_max on every axis"
    return None


class LoopStatistics:
    """Timer periods, missed ticks and overruns of one movement, from its start to
    its last tick. A missed tick is one the loop did not run: the ticks the elapsed
    time calls for less those that ran (jitter that catches up misses none)."""

    def __init__(self, period: float, size: int = 4096):
        self.period = period
        self._periods = np.zeros(size)
        self.reset(0.0)

    def reset(self, now: float):
        self.n = 0
        self.ticks = 0
        self.overruns = 0
        self.started = self.last = now

    def add(self, now: float, dt: float, overran: bool):
        self._periods[self.n % len(self._periods)] = dt
        self.n += 1
        self.ticks += 1
        self.last = now
        self.overruns += int(overran)

    @property
    def missed(self) -> int:
        return max(0, int(round((self.last - self.started) / self.period)) - self.ticks)

    def summary(self) -> dict:
        n = min(self.n, len(self._periods))
        periods = self._periods[:n] * 1e3 if n else np.zeros(1)
        elapsed = self.last - self.started
        return {"period_median_ms": f"{float(np.median(periods)):.4f}",
                "period_p99_ms": f"{float(np.percentile(periods, 99)):.4f}",
                "period_max_ms": f"{float(periods.max()):.4f}",
                "missed_ticks": str(self.missed), "overruns": str(self.overruns),
                "movement_ticks": str(self.ticks),
                "movement_rate_hz": f"{self.ticks / elapsed:.1f}" if elapsed > 0 else "0.0"}


class DmpControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("dmp_controller", **kwargs)
        self.values = declare_all(self, SPEC, _extra_check, self._on_live)
        v = self.values
        self.executor_kind = v["executor"]
        self.frame_id = v["frame_id"]
        choice = build_coupling(CouplingParameters.from_mapping(v), fall_back=True)
        for warning in choice.warnings:
            self.get_logger().warning(warning)
        source = self.coupling_description = choice.description
        try:
            self.controller = ReactiveController(dmp=choice.dmp, coupling=choice.coupling,
                                                 config=controller_config(v))
            if v["use_points"]:
                self.controller.enable_points(points_config(v))
        except ValueError as exc:  # e.g. a robot_description that does not load
            raise ConfigError(str(exc)) from None
        started = time.monotonic()
        backend = self.controller.warm_up()  # compile (or load the cached kernel) before the timer starts
        self.warm_up_s = time.monotonic() - started

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
        if v["use_markers"]:
            self.create_subscription(MarkerArray, "obstacles", self._on_obstacles, reliable)
        if v["use_points"]:
            self.create_subscription(PointCloud2, "points", self._on_points, qos_profile_sensor_data)
        self.clouds = 0
        self._cluster_keys = set()
        self._last_cloud_stamp = -np.inf
        self.cloud_seconds = np.zeros(64)  # the last clouds' processing times
        self.create_subscription(Odometry, "ee_state", self._on_ee_state, best_effort)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, "goal", self._on_goal, reliable)
        self.pub_setpoint = self.create_publisher(MultiDOFJointTrajectory, "setpoint", reliable)
        self.pub_pose = self.create_publisher(PoseStamped, "setpoint_pose", reliable)
        self.pub_twist = self.create_publisher(TwistStamped, "setpoint_twist", reliable)
        self.pub_status = self.create_publisher(DiagnosticStatus, "status", 10)
        self.pub_markers = self.create_publisher(MarkerArray, "~/markers", 10)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/reset", self._on_reset)

        # Messages built once and refilled each tick: no allocation of ROS messages on the hot path.
        self._msg = MultiDOFJointTrajectory()
        self._msg.header.frame_id = self.frame_id
        self._point = MultiDOFJointTrajectoryPoint()
        self._tf, self._vel, self._acc = Transform(), Twist(), Twist()
        # the orientation the arm holds (the IK's), so setpoint and setpoint_pose are one full pose
        r = self._tf.rotation
        r.x, r.y, r.z, r.w = map(float, np.asarray(v["tool_orientation"]) / np.linalg.norm(v["tool_orientation"]))
        self._point.transforms, self._point.velocities, self._point.accelerations = [self._tf], [self._vel], [self._acc]
        self._msg.points = [self._point]
        self._pose, self._twist = PoseStamped(), TwistStamped()
        self._pose.header.frame_id = self._twist.header.frame_id = self.frame_id
        self._pose.pose.orientation = r
        rate = v["cartesian_output_rate_hz"]
        self._cartesian_every = max(1, int(round(v["rate_hz"] / rate))) if rate > 0 else 0
        self._published = 0

        self.period = 1.0 / v["rate_hz"]
        self.loop = LoopStatistics(self.period)       # the current movement's
        self._movement_seen = self.controller.movement_index
        self.ticks = 0
        self._started = None  # first tick
        self.refusals = Refusals(self.get_logger())
        self.publications = Publications(self)
        self._last_stamp = None  # header stamp of the last accepted ee_state
        self._last_joint_stamp = None  # ... and joint_states
        self._last_tick = None
        self._window_start = time.monotonic()
        self._window_ticks = 0
        self.achieved_rate = 0.0
        self._next_status = 0.0
        self._next_markers = 0.0
        self._status_key = None
        self.create_timer(self.period, self._on_timer)
        self.get_logger().info(f"dmp_controller ready: {v['rate_hz']:.0f} Hz, coupling {source}, "
                               f"executor {self.executor_kind}, {backend} tick (ready in {self.warm_up_s:.2f} s)")

    # ------------------------------------------------------------ helpers
    def _now(self) -> float:
        return time.monotonic()

    def _on_live(self, changed, values):
        """A live parameter changed (already checked against the table)."""
        try:
            config = controller_config(values).validate()
        except ValueError as exc:
            return str(exc)
        self.controller.config = config  # takes effect on the next tick (obstacle_timeout included)
        if "coupling_max" in changed or "project_orthogonal" in changed:
            self.controller.set_coupling_safety(CouplingParameters.from_mapping(values).safety())
        if self.controller.cloud_obstacles is not None and set(changed) & set(PointsConfig.PARAMETERS):
            try:
                self.controller.cloud_obstacles.set_config(points_config(values))
            except ValueError as exc:
                return str(exc)
        return None

    # ------------------------------------------------------------- inputs
    def _frame_ok(self, header, what) -> bool:
        if not frame_matches(header, self.frame_id):
            self.refusals.refuse(what, f"frame {header.frame_id!r} is not {self.frame_id!r} (no TF here)")
            return False
        return True

    def _on_ee_state(self, msg: Odometry):
        if not self._frame_ok(msg.header, "ee_state"):
            return
        p, v, o = msg.pose.pose.position, msg.twist.twist.linear, msg.pose.pose.orientation
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if self._last_stamp is not None and stamp < self._last_stamp:
            return self.refusals.refuse("ee_state", "stamp older than the previous one (out of order)")
        # an all-zero quaternion is Odometry's default: a publisher that sends no orientation
        orientation = [o.x, o.y, o.z, o.w] if (o.x or o.y or o.z or o.w) else None
        reason = self.controller.update_measurement([p.x, p.y, p.z], [v.x, v.y, v.z], self._now(), orientation)
        if reason:
            return self.refusals.refuse("ee_state", reason)
        self._last_stamp = stamp

    def _on_joint_states(self, msg: JointState):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if self._last_joint_stamp is not None and stamp < self._last_joint_stamp:
            return self.refusals.refuse("joint_states", "stamp older than the previous one (out of order)")
        reason = self.controller.update_joint_state(msg.name, msg.position, self._now(), measured=stamp)
        if reason:
            return self.refusals.refuse("joint_states", reason)
        self._last_joint_stamp = stamp

    def _on_goal(self, msg: PoseStamped):
        if not self._frame_ok(msg.header, "goal"):
            return
        p = msg.pose.position
        before = self.controller.goal
        reason = self.controller.set_goal([p.x, p.y, p.z])
        if reason:
            self.refusals.refuse("goal", reason)
        elif self.controller.goal is not before:
            self.get_logger().info(f"new goal {[round(p.x, 4), round(p.y, 4), round(p.z, 4)]} "
                                   f"({self.controller.mode})")

    def _on_obstacles(self, msg: MarkerArray):
        problems = apply_marker_array(self.controller, msg, self._now(), self.frame_id)
        if problems:
            self.refusals.refuse("obstacle", f"{problems[0]} ({len(problems)} in this message)")

    def _on_points(self, msg: PointCloud2):
        in_world = frame_matches(msg.header, self.frame_id)
        if not in_world and not frame_matches(msg.header, self.values["points_frame_id"]):
            return self.refusals.refuse("points", f"frame {msg.header.frame_id!r} is neither "
                                        f"{self.values['points_frame_id']!r} nor {self.frame_id!r} (no TF here)")
        points, reason = cloud_xyz(msg)
        if reason:
            return self.refusals.refuse("points", reason)
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp < self._last_cloud_stamp:
            return self.refusals.refuse("points", "stamp older than the previous cloud's (out of order)")
        self._last_cloud_stamp = stamp
        ros_now = self.get_clock().now().nanoseconds * 1e-9
        age = min(max(ros_now - stamp, 0.0), 0.5)  # a clock apart by more is not believed
        known = set(self._cluster_keys)
        result, refused = self.controller.update_points(points, stamp, self._now(), age, in_world)
        for key in sorted(set(result.obstacles) - known):
            ob = result.obstacles[key]
            self.get_logger().info(f"cluster {key}: a {result.families[key]} at "
                                   f"{np.round(ob.center, 3).tolist()}, {1e3 * ob.bounding_radius:.0f} mm")
        self._cluster_keys = set(self.controller.cloud_obstacles.tracker.tracks)
        if not result.refused:
            self.cloud_seconds[self.clouds % len(self.cloud_seconds)] = result.total_seconds
            self.clouds += 1
        if result.warning:
            self.refusals.refuse("points", result.warning)
        if refused:
            self.refusals.refuse("points", f"{refused[0]} ({len(refused)} in this cloud)")

    def _on_start(self, request, response):
        reason = self.controller.start()
        response.success = reason is None
        response.message = reason or f"moving to {list(self.values['default_goal'])}"
        return response

    def _on_stop(self, request, response):
        self.controller.stop()
        response.success, response.message = True, "stopping"
        return response

    def _on_reset(self, request, response):
        self.controller.reset()
        response.success, response.message = True, "reset: holding"
        return response

    # --------------------------------------------------------------- loop
    def _on_timer(self):
        start = self._now()
        if self._started is None:
            self._started = start - self.period  # the first tick completes one period
        dt = self.period if self._last_tick is None else start - self._last_tick
        self._last_tick = start
        c = self.controller
        sp = c.tick(start, dt)
        if sp is not None:
            self._publish(sp)
        self.ticks += 1
        self._window_ticks += 1
        if c.movement_index != self._movement_seen:  # a new movement: its statistics start now
            self._movement_seen = c.movement_index
            self.loop.reset(start)
        elif c.mode in (Mode.MOVING, Mode.PAUSED):
            self.loop.add(start, dt, self._now() - start > self.period)
        key = (c.mode, c.reason, c.obstacles_version, c.at_rest, c.braking_link)
        if start >= self._next_status or key != self._status_key:  # a pause, a stop, a new obstacle: at once
            self._status_key = key
            self._next_status = start + 1.0 / self.values["status_rate_hz"]
            self._publish_status(sp, start)
        if self.values["markers_rate_hz"] > 0 and sp is not None and start >= self._next_markers:
            self._next_markers = start + 1.0 / self.values["markers_rate_hz"]
            self._publish_markers(sp)

    def _publish(self, sp):
        self._msg.header.stamp = self.get_clock().now().to_msg()
        t, v, a = self._tf.translation, self._vel.linear, self._acc.linear
        t.x, t.y, t.z = float(sp.position[0]), float(sp.position[1]), float(sp.position[2])
        v.x, v.y, v.z = float(sp.velocity[0]), float(sp.velocity[1]), float(sp.velocity[2])
        a.x, a.y, a.z = float(sp.acceleration[0]), float(sp.acceleration[1]), float(sp.acceleration[2])
        self.publications.publish(self.pub_setpoint, self._msg)
        if self._cartesian_every and self._published % self._cartesian_every == 0:
            # the same tick's setpoint, stamped alike: a consumer can match the three
            self._pose.header.stamp = self._twist.header.stamp = self._msg.header.stamp
            p = self._pose.pose.position
            p.x, p.y, p.z = t.x, t.y, t.z
            self._twist.twist.linear = v
            self.publications.publish(self.pub_pose, self._pose)
            self.publications.publish(self.pub_twist, self._twist)
        self._published += 1

    def _publish_status(self, sp, now):
        elapsed = now - self._window_start
        if elapsed > 0:
            self.achieved_rate = self._window_ticks / elapsed
        self._window_start, self._window_ticks = now, 0
        c = self.controller
        layout = c.obstacle_layout()
        status = DiagnosticStatus()
        status.name = "dmp_controller"
        status.hardware_id = "dmp_controller"
        stale = c.reason is Reason.STALE
        status.level = DiagnosticStatus.WARN if c.reason.is_warning else DiagnosticStatus.OK
        status.message = f"{c.mode}: {c.reason}"
        values = {
            "mode": c.mode, "reason": c.reason, "coupling_source": self.coupling_description,
            "stale_ee_state": str(stale).lower(),
            "at_rest": str(c.at_rest).lower(), "movement": str(c.movement_index), "pauses": str(c.pauses),
            "phase": f"{sp.phase:.4f}" if sp is not None else "nan",
            "active_obstacles": str(len(c.registry.obstacles())),
            # the barrier's rows: one per considered obstacle and arm point too
            "arm_point_obstacles": str(layout.rows - layout.barrier_first),
            "considered_obstacles": str(len(layout.considered)),
            "obstacles_over_budget": str(c.over_budget),
            # the measured arm: off | tool alone: no joint_states yet | measured | stale
            "arm": c.arm_status,
            "link_rows": str(len(c.current_link_rows())),
            # the joints near a URDF limit, each kept off it by a row (joint_limit_rows)
            "joint_limit_rows": str(len(c.current_barrier_rows()) - len(c.current_link_rows())),
            # the link (or "<joint> (joint limit)") the barrier last braked for
            "braking_link": c.braking_link,
            "coupling_norm": f"{float(np.linalg.norm(c.last_coupling)):.6g}",
            "coupling": ",".join(f"{float(v):.6g}" for v in c.last_coupling),
            "limits_hit": ",".join(f"{k}={v}" for k, v in sorted(c.limit_counts.items())),
            "last_limits": ",".join(sp.limits) if sp is not None else "",
            "barrier_active": str(sp is not None and bool(sp.limit_flags & LimitFlag.BARRIER)).lower(),
            # the DMP's tau multiplier: barrier_slowdown while the barrier acts, back to 1 after
            "time_scale": f"{c.state.time_scale:.3f}" if c.state is not None else "1.000",
            "backend": c.backend,
            "rate_hz": f"{self.values['rate_hz']:.1f}", "achieved_rate_hz": f"{self.achieved_rate:.1f}",
            **self.loop.summary(),
            "ticks": str(self.ticks),
            "total_missed_ticks": str(max(0, int(round((now - self._started) / self.period)) - self.ticks)),
            "refused": self.refusals.summary(),
            **self._points_status(),
            "publish_failures": str(self.publications.failed),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.publications.publish(self.pub_status, status)

    def _points_status(self) -> dict:
        cloud = self.controller.last_cloud
        if not self.values["use_points"]:
            return {}
        n = min(self.clouds, len(self.cloud_seconds))
        clusters = len(self.controller.cloud_clusters())
        return {"clouds": str(self.clouds),  # used (refused ones are counted in refused)
                # the clusters the controller avoids now: the last cloud's and those living on (points_timeout)
                "point_clusters": str(clusters),
                "cloud_ms_median": f"{1e3 * float(np.median(self.cloud_seconds[:n])):.3f}" if n else "nan",
                "cloud_counts": ",".join(f"{k}={v}" for k, v in cloud.counts.items()) if cloud is not None else ""}

    def _publish_markers(self, sp):
        c = self.controller
        stamp = self.get_clock().now().to_msg()
        path = Marker()
        path.header.frame_id, path.header.stamp = self.frame_id, stamp
        path.ns, path.id, path.type, path.action = "planned_path", 0, Marker.LINE_STRIP, Marker.ADD
        path.scale.x = 0.005
        path.color.g, path.color.a = 0.8, 1.0
        path.pose.orientation.w = 1.0
        path.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in c.planned_path()]
        arrow = Marker()
        arrow.header.frame_id, arrow.header.stamp = self.frame_id, stamp
        arrow.ns, arrow.id, arrow.type, arrow.action = "coupling", 0, Marker.ARROW, Marker.ADD
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.01, 0.02, 0.02
        arrow.color.r, arrow.color.a = 1.0, 1.0
        arrow.pose.orientation.w = 1.0
        tip = sp.position + 0.002 * sp.coupling
        arrow.points = [Point(x=float(sp.position[0]), y=float(sp.position[1]), z=float(sp.position[2])),
                        Point(x=float(tip[0]), y=float(tip[1]), z=float(tip[2]))]
        markers = [path, arrow]
        if self.values["use_points"]:
            # the clusters as the controller believes them; DELETEALL first drops the ended tracks'
            clear = Marker(ns="point_clusters", action=Marker.DELETEALL)
            clear.header.frame_id = self.frame_id
            markers.append(clear)
            for key, ob in c.cloud_clusters().items():
                m = obstacle_to_marker(ob, "point_clusters", key.track, self.frame_id)
                m.header.stamp = stamp
                markers.append(m)
        self.publications.publish(self.pub_markers, MarkerArray(markers=markers))


def main(args=None):
    return run_node(DmpControllerNode, "dmp_controller", args)


if __name__ == "__main__":
    sys.exit(main())
