"""Every node's topics and services, declared once: what ``docs/ros_api.md`` is generated
from (``dmp-oa ros-api``), and what a whole-system test compares with the running nodes'
graph (names and types). Plain Python: no rclpy here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional

#: QoS profiles, as the nodes build them
RELIABLE = "reliable, keep last 10"
COMMAND = "reliable, keep last 1"
LATCHED = "reliable, transient local, keep last 1"
BEST_EFFORT_1 = "best effort, keep last 1"
SENSOR_DATA = "sensor data (best effort, keep last 5)"
DEFAULT_10 = "default (reliable, keep last 10)"


@dataclass(frozen=True)
class Interface:
    kind: str         # publisher | subscription | service
    name: str         # as the node names it (relative, ~/private or /absolute)
    type: str         # e.g. trajectory_msgs/msg/MultiDOFJointTrajectory
    qos: str
    description: str
    when: Optional[str] = None  # the parameter setting it exists under; None = always

    def resolved(self, node: str) -> str:
        if self.name.startswith("/"):
            return self.name
        if self.name.startswith("~/"):
            return f"/{node}/{self.name[2:]}"
        return "/" + self.name


P, S, V = "publisher", "subscription", "service"

INTERFACES: Dict[str, List[Interface]] = {
    "dmp_controller": [
        Interface(S, "obstacles", "visualization_msgs/msg/MarkerArray", RELIABLE,
                  "obstacles (SPHERE, CUBE, CYLINDER; ns + id a key; DELETE, DELETEALL)", "use_markers: true"),
        Interface(S, "points", "sensor_msgs/msg/PointCloud2", SENSOR_DATA,
                  "a depth camera's cloud (x, y, z; in points_frame_id or frame_id): each cluster an obstacle",
                  "use_points: true"),
        Interface(S, "ee_state", "nav_msgs/msg/Odometry", BEST_EFFORT_1, "the measured end effector"),
        Interface(S, "joint_states", "sensor_msgs/msg/JointState", SENSOR_DATA,
                  "the measured arm: every link gets barrier rows (by joint name)"),
        Interface(S, "goal", "geometry_msgs/msg/PoseStamped", RELIABLE, "a new goal (a retarget when near)"),
        Interface(P, "setpoint", "trajectory_msgs/msg/MultiDOFJointTrajectory", RELIABLE,
                  "one point per tick: position (with the held orientation), velocity, acceleration"),
        Interface(P, "setpoint_pose", "geometry_msgs/msg/PoseStamped", RELIABLE,
                  "the setpoint's pose at cartesian_output_rate_hz (MoveIt Servo, cartesian_motion_controller)"),
        Interface(P, "setpoint_twist", "geometry_msgs/msg/TwistStamped", RELIABLE,
                  "the setpoint's velocity at cartesian_output_rate_hz (MoveIt Servo's twist command)"),
        Interface(P, "status", "diagnostic_msgs/msg/DiagnosticStatus", DEFAULT_10,
                  "mode, reason, loop statistics, limits, refusals (status_rate_hz and at once on a change)"),
        Interface(P, "~/markers", "visualization_msgs/msg/MarkerArray", DEFAULT_10,
                  "planned path, coupling vector, the point clusters' obstacles (markers_rate_hz)"),
        Interface(V, "~/start", "std_srvs/srv/Trigger", "", "move to default_goal"),
        Interface(V, "~/stop", "std_srvs/srv/Trigger", "", "brake to rest and end the movement"),
        Interface(V, "~/reset", "std_srvs/srv/Trigger", "", "forget the movement and hold"),
    ],
    "iiwa_sim": [
        Interface(S, "setpoint", "trajectory_msgs/msg/MultiDOFJointTrajectory", RELIABLE,
                  "Cartesian setpoints through the simulator's own IK", "command_interface: cartesian"),
        Interface(S, "joint_trajectory", "trajectory_msgs/msg/JointTrajectory", COMMAND,
                  "joint commands as joint_trajectory_controller takes them (first point, start on arrival)",
                  "command_interface: joint"),
        Interface(S, "commands", "std_msgs/msg/Float64MultiArray", COMMAND,
                  "joint positions as forward_position_controller takes them", "command_interface: joint"),
        Interface(S, "obstacles", "visualization_msgs/msg/MarkerArray", RELIABLE, "obstacles as PyBullet bodies"),
        Interface(S, "world_obstacles", "visualization_msgs/msg/MarkerArray", RELIABLE,
                  "the world's bodies no controller is told of (a sensor-only scenario's): the camera sees them"),
        Interface(P, "points", "sensor_msgs/msg/PointCloud2", SENSOR_DATA,
                  "the depth camera's returns: x, y, z float32 in camera_frame_id (camera_rate_hz)", "camera: true"),
        Interface(P, "joint_states", "sensor_msgs/msg/JointState", DEFAULT_10,
                  "joint positions, velocities, torques (joint_states_rate_hz)"),
        Interface(P, "ee_state", "nav_msgs/msg/Odometry", DEFAULT_10, "end-effector pose and velocity"),
        Interface(P, "clearance", "std_msgs/msg/Float64", DEFAULT_10, "arm-obstacle clearance (negative: inside)"),
        Interface(P, "contacts", "std_msgs/msg/Int32", DEFAULT_10, "arm-obstacle contact points"),
        Interface(P, "~/status", "diagnostic_msgs/msg/DiagnosticStatus", DEFAULT_10,
                  "tracking or holding, command interface, refusals (10 Hz and on change)"),
        Interface(P, "/clock", "rosgraph_msgs/msg/Clock", DEFAULT_10, "simulated time", "publish_clock: true"),
    ],
    "arm_bridge": [
        Interface(S, "setpoint", "trajectory_msgs/msg/MultiDOFJointTrajectory", COMMAND, "the controller's setpoints"),
        Interface(S, "joint_states", "sensor_msgs/msg/JointState", SENSOR_DATA, "the robot's measured joints"),
        Interface(S, "obstacles", "visualization_msgs/msg/MarkerArray", RELIABLE,
                  "obstacles for the links' null-space avoidance"),
        Interface(P, "joint_trajectory", "trajectory_msgs/msg/JointTrajectory", COMMAND,
                  "one point (positions, velocities; time_from_start one command period) at command_rate_hz",
                  "command_type: joint_trajectory"),
        Interface(P, "commands", "std_msgs/msg/Float64MultiArray", COMMAND, "joint positions at command_rate_hz",
                  "command_type: position_commands"),
        Interface(P, "~/status", "diagnostic_msgs/msg/DiagnosticStatus", DEFAULT_10,
                  "tracking or holding and why, limits hit, singularity scale, compute time"),
    ],
    "obstacle_scenario": [
        Interface(S, "ee_state", "nav_msgs/msg/Odometry", BEST_EFFORT_1, "waits for the arm at the scenario start"),
        Interface(P, "obstacles", "visualization_msgs/msg/MarkerArray", LATCHED, "the scenario's obstacles",
                  "sensor_only: false"),
        Interface(P, "world_obstacles", "visualization_msgs/msg/MarkerArray", LATCHED,
                  "the scenario's obstacles for the simulated world alone", "sensor_only: true"),
        Interface(P, "goal", "geometry_msgs/msg/PoseStamped", LATCHED, "the scenario's goal"),
        Interface(P, "~/scenario_time", "std_msgs/msg/Float64", DEFAULT_10,
                  "seconds since the scenario began (negative while waiting)"),
    ],
}


def expected_graph(node: str, settings: Dict[str, str] = None) -> Dict[str, Dict[str, str]]:
    """``{kind: {resolved name: type}}`` of ``node`` with ``settings`` (``{"command_interface": "joint"}``):
    the interfaces whose ``when`` the settings meet, else their defaults (the first listed)."""
    settings = dict(settings or {})
    defaults = {"command_interface": "cartesian", "command_type": "joint_trajectory", "publish_clock": "false",
                "use_markers": "true", "use_points": "false", "camera": "false", "sensor_only": "false"}
    chosen = {**defaults, **settings}
    graph: Dict[str, Dict[str, str]] = {P: {}, S: {}, V: {}}
    for i in INTERFACES[node]:
        if i.when is not None:
            key, _, value = i.when.partition(": ")
            if chosen.get(key) != value:
                continue
        graph[i.kind][i.resolved(node)] = i.type
    return graph


def markdown() -> str:
    """``docs/ros_api.md``: every node's topics, services and parameters."""
    from dmp_obstacle_avoidance.ros.parameter_tables import TABLES
    lines = ["# ROS API", "",
             "Generated from `dmp_obstacle_avoidance/ros/interfaces.py` (topics, services) and the parameter tables "
             "(`docs/parameters.md` has each parameter's range and description) by "
             "`dmp-oa ros-api --out docs/ros_api.md`; a test holds this file equal to it, and a whole-system test "
             "holds the running nodes' graph equal to the tables.", "",
             "Names are relative (remap them, e.g. `joint_trajectory:=/joint_trajectory_controller/joint_trajectory`); "
             "`~/` is the node's private namespace. Every node's parameters are ROS parameters "
             "(`--ros-args --params-file config/<node>.yaml`; *live* ones take `ros2 param set`).", ""]
    for node, interfaces in INTERFACES.items():
        lines += [f"## `{node}`", "", "| | name | type | QoS | when | what |", "|---|---|---|---|---|---|"]
        for i in interfaces:
            arrow = {P: "out", S: "in", V: "service"}[i.kind]
            lines.append(f"| {arrow} | `{i.name}` | `{i.type}` | {i.qos} | {i.when or ''} | {i.description} |")
        table = TABLES[node]
        lines += ["", "Parameters: " + ", ".join(
            f"`{p.name}` ({p.type_name}, {'live' if p.live else 'read-only' if p.read_only else 'restart'})"
            for p in table.values()), ""]
    return "\n".join(lines)
