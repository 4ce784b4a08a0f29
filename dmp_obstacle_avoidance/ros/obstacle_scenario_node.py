"""``obstacle_scenario``: plays a scenario YAML (``config/scenarios/*.yaml``).

Publishes ``goal`` (geometry_msgs/PoseStamped) and ``obstacles``
(visualization_msgs/MarkerArray), both reliable and transient-local so that
late joiners get the current state. With ``sensor_only`` (or ``--sensor-only``
before ``--ros-args``) the obstacles go to ``world_obstacles`` instead: the
simulated world holds them and its depth camera sees them, the controller does not. Timeline: first the goal is the
scenario's start (the controller brings the arm there); scenario time 0 is
when ``ee_state`` shows the arm at rest at the start (or ``approach_time``
after launch, whichever comes first); then the goal switches to the scenario's
goal and obstacles appear, move at constant velocity and vanish at their
scenario times (thesis fig. 7.1).
The scene is republished whenever it changes, at ``rate_hz`` while anything
moves, and every ``republish_period`` with the goal: transient-local serves
late joiners that ask for it, the heartbeat serves volatile subscribers (a
transient-local subscription would refuse volatile publishers such as RViz's
goal tool, so the nodes subscribe volatile).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
from dmp_obstacle_avoidance.ros.conversions import obstacle_to_marker
from dmp_obstacle_avoidance.ros.parameter_tables import OBSTACLE_SCENARIO
from dmp_obstacle_avoidance.ros.params import ConfigError, declare_all
from dmp_obstacle_avoidance.ros.runtime import Publications, run_node

SPEC = OBSTACLE_SCENARIO  # the parameter table (parameter_tables.py)


def resolve_scenario(name: str) -> Path:
    try:
        return scenario_path(name)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


class ObstacleScenarioNode(Node):
    def __init__(self, **kwargs):
        super().__init__("obstacle_scenario", **kwargs)
        self.publications = Publications(self)  # a failed publish is counted, never fatal
        self.values = declare_all(self, SPEC)
        path = resolve_scenario(self.values["scenario"])
        try:
            self.scene = load_scene(path)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.frame_id = self.values["frame_id"]
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_obstacles = self.create_publisher(
            MarkerArray, "world_obstacles" if self.values["sensor_only"] else "obstacles", latched)
        self.pub_goal = self.create_publisher(PoseStamped, "goal", latched)
        self.pub_time = self.create_publisher(Float64, "~/scenario_time", 10)
        self.deadline = time.monotonic() + self.values["approach_time"]
        self.t0 = None
        self.create_subscription(Odometry, "ee_state", self._on_ee_state,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._goal_sent = None
        self._present = set()
        self._next_heartbeat = 0.0
        self._moving = any(any(t.obstacle.velocity) for t in self.scene.obstacles)
        self.create_timer(1.0 / self.values["rate_hz"], self._on_timer)
        self.get_logger().info(f"scenario {self.scene.name} ({path}): {len(self.scene.obstacles)} obstacles, "
                               f"goal {self.scene.goal.tolist()} after {self.values['approach_time']} s approach")

    def _on_ee_state(self, msg):
        if self.t0 is not None:
            return
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        gap = float(np.linalg.norm(np.array([p.x, p.y, p.z]) - self.scene.start))
        speed = float(np.linalg.norm([v.x, v.y, v.z]))
        if gap < self.values["start_tolerance"] and speed < 0.01:
            self.t0 = time.monotonic()
            self.get_logger().info(f"arm at the start ({1000 * gap:.1f} mm): scenario time 0")

    def scenario_time(self) -> float:
        now = time.monotonic()
        if self.t0 is None and now >= self.deadline:
            self.t0 = self.deadline
            self.get_logger().warn("the arm did not reach the scenario start in time: starting anyway")
        return -1.0 if self.t0 is None else now - self.t0

    def _goal(self, position):
        msg = PoseStamped()
        msg.header.frame_id = self.frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
        msg.pose.orientation.w = 1.0
        self.publications.publish(self.pub_goal, msg)

    def _on_timer(self):
        t = self.scenario_time()
        phase = "start" if t < 0 else "goal"
        heartbeat = time.monotonic() >= self._next_heartbeat
        if heartbeat:
            self._next_heartbeat = time.monotonic() + self.values["republish_period"]
        if self._goal_sent != phase or heartbeat:
            self._goal(self.scene.start if phase == "start" else self.scene.goal)
            self._goal_sent = phase
        present = {i for i, timed in enumerate(self.scene.obstacles) if timed.at(t) is not None}
        if present != self._present or (self._moving and present) or (heartbeat and present):
            stamp = self.get_clock().now().to_msg()
            markers = []
            for i, timed in enumerate(self.scene.obstacles):
                ob = timed.at(t)
                if ob is not None:
                    m = obstacle_to_marker(ob, "scenario", i, self.frame_id)
                elif i in self._present:
                    m = Marker(ns="scenario", id=i, action=Marker.DELETE)
                    m.header.frame_id = self.frame_id
                else:
                    continue
                m.header.stamp = stamp
                markers.append(m)
            self.publications.publish(self.pub_obstacles, MarkerArray(markers=markers))
            self._present = present
        self.publications.publish(self.pub_time, Float64(data=float(t)))


def main(args=None):
    argv = list(sys.argv if args is None else args)
    if "--sensor-only" in argv:  # the flag is the parameter: sensor_only:=true
        argv.remove("--sensor-only")
        argv += (["--ros-args"] if "--ros-args" not in argv else []) + ["-p", "sensor_only:=true"]
    return run_node(ObstacleScenarioNode, "obstacle_scenario", argv)


if __name__ == "__main__":
    sys.exit(main())
