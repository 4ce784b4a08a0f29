"""The arm bridge's parameters, declared once: the ``arm_bridge`` node's table.

``BridgeConfig`` is its ``bridge`` group; the node's own entries (executor,
niceness, frame) are group ``node``. ``config/arm_bridge.yaml`` and
``docs/parameters.md`` are generated from it (``dmp-oa params``).
"""
from __future__ import annotations

import numpy as np

from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.common.parameters import CPU_NICE, FRAME_ID, Parameter, check_fields, config_dataclass, \
    parameter_table

P = Parameter

#: The two joint-command messages a ros2_control arm takes.
COMMAND_TYPES = ("joint_trajectory", "position_commands")

#: ``arm_bridge``'s parameters.
ARM_BRIDGE = parameter_table(
    P("executor", "events", "rclpy executor: single | events", choices=("single", "events")),
    CPU_NICE,
    P("command_rate_hz", 250.0, "joint commands per second (ros2_control arms run at 100-1000 Hz)", "Hz",
      (10.0, 2000.0), group="bridge"),
    P("command_type", "joint_trajectory", "joint_trajectory: trajectory_msgs/JointTrajectory on joint_trajectory "
      "(one point, positions and velocities, reached one command period ahead; joint_trajectory_controller) | "
      "position_commands: std_msgs/Float64MultiArray on commands (positions; forward_position_controller)",
      choices=COMMAND_TYPES, group="bridge"),
    P("setpoint_timeout", 0.05, "a setpoint older than this: hold the last joint position", "s", (0.001, 10.0),
      live=True, group="bridge"),
    P("joint_state_timeout", 0.1, "joint_states older than this: hold the last joint position", "s",
      (0.001, 10.0), live=True, group="bridge"),
    P("following_tolerance", 0.1, "the measured joints farther than this (rad, any joint) from every command of the "
      "following_window before they were measured (their stamp): the arm does not follow, hold; on resuming after a hold, the IK is re-seeded from "
      "the measurement if it is this far from the last command (the arm was moved)", "rad", (0.001, 3.0),
      live=True, group="bridge"),
    P("following_window", 0.2, "how far back the commands the measured joints are compared with go (the "
      "joint_states' delay and the arm's lag)", "s", (0.01, 2.0), group="bridge"),
    P("max_joint_acceleration", 20.0, "joint acceleration limit of the commands (every joint; scales the change "
      "of the joint velocity as a whole, so the path is kept)", "rad/s^2", (0.1, 1000.0), live=True,
      group="bridge"),
    P("joint_velocity_limits", [], "per-joint speed limits, one per joint in the URDF's order, below the URDF's (a "
      "data sheet's: the LBR iiwa 7 R800's are 1.71 1.71 1.75 2.27 2.44 3.14 3.14); empty = the URDF's alone "
      "(pybullet_data's iiwa says 10 rad/s)", "rad/s", (0.01, 100.0), group="bridge"),
    P("velocity_scale", 0.9, "fraction of the URDF's joint velocity limits the commands use", "", (0.05, 1.0),
      group="bridge"),
    P("limit_margin", 0.01, "joint positions stay this far inside the URDF's limits", "rad", (0.0, 0.5),
      group="bridge"),
    P("singularity_slowdown", 40.0, "condition number of the end-effector Jacobian where the commands start to "
      "slow down when moving towards a singularity (as MoveIt Servo's lower_singularity_threshold)", "",
      (1.0, 1e4), live=True, group="bridge"),
    P("singularity_stop", 200.0, "condition number at which motion towards the singularity stops (MoveIt Servo's "
      "hard_stop_singularity_threshold)", "", (1.0, 1e5), live=True, group="bridge"),
    P("ik_position_gain", 50.0, "IK task-space position gain", "1/s", (0.0, 1e3), live=True, group="bridge"),
    P("ik_posture_gain", 2.0, "IK null-space posture gain", "1/s", (0.0, 100.0), live=True, group="bridge"),
    P("ik_damping", 1e-3, "IK damped least squares lambda^2 (the singularity's first guard)", "", (1e-9, 1.0),
      live=True, group="bridge"),
    P("q_rest", list(DEFAULT_Q), "the posture the IK's null space pulls towards; empty = the first measured one",
      "rad", (-6.3, 6.3), group="bridge"),
    P("orientation", list(DOWN), "end-effector orientation held by the IK (x, y, z, w)", "", (-1.0, 1.0),
      length=4, group="bridge"),
    P("urdf_path", "", "the arm's URDF file when robot_description is empty; both empty = pybullet_data's iiwa",
      group="bridge"),
    P("robot_description", "", "the arm's URDF text (the ROS convention); wins over urdf_path", group="bridge"),
    P("end_effector_frame", "lbr_iiwa_link_7", "the URDF frame that carries the controlled point", group="bridge"),
    P("tool_offset", list(FLANGE_TOOL_OFFSET), "the controlled point in end_effector_frame", "m", (-0.5, 0.5),
      length=3, group="bridge"),
    P("shoulder", [0.0, 0.0, 0.36], "the centre of the arm's reach", "m", (-5.0, 5.0), length=3, group="bridge"),
    P("reach", 0.95, "setpoints farther from the shoulder are refused", "m", (0.05, 3.0), live=True,
      group="bridge"),
    P("min_height", 0.02, "setpoints below this height are refused (the floor)", "m", (-5.0, 5.0), live=True,
      group="bridge"),
    P("link_avoidance", True, "the links' null-space push away from obstacles (arm/link_avoidance.py)", live=True,
      group="bridge"),
    P("link_avoidance_influence", 0.12, "link clearance below which the push starts", "m", (0.001, 1.0), live=True,
      group="bridge"),
    P("link_avoidance_max_speed", 0.5, "push speed of a link point at contact", "m/s", (0.0, 5.0), live=True,
      group="bridge"),
    P("link_avoidance_max_acceleration", 30.0, "how fast the push's joint velocity may change, per joint (0: no "
      "limit; a push that jumps jolts the end effector)", "rad/s^2", (0.0, 1000.0), live=True, group="bridge"),
    P("link_avoidance_swivel_search", True, "with a link near an obstacle, search the self-motion for a clearer "
      "elbow swivel and pull the null space there (arm/swivel.py)", live=True, group="bridge"),
    P("obstacle_timeout", 0.0, "drop obstacles not refreshed within this; 0 = keep", "s", (0.0, 3600.0),
      live=True),
    P("status_rate_hz", 10.0, "~/status rate (also at once when holding starts or ends)", "Hz", (0.1, 100.0)),
    FRAME_ID,
)


@config_dataclass(ARM_BRIDGE, group="bridge")
class BridgeConfig:
    """The bridge core's settings (the ``bridge`` entries of ``ARM_BRIDGE``)."""

    def validate(self) -> "BridgeConfig":
        check_fields(self, self.PARAMETERS)
        if self.singularity_stop <= self.singularity_slowdown:
            raise ValueError("singularity_stop must be above singularity_slowdown")
        if self.following_tolerance <= 0.0:
            raise ValueError("following_tolerance must be positive")
        if float(np.linalg.norm(self.orientation)) < 0.5:
            raise ValueError("orientation must be a unit quaternion (x, y, z, w)")
        return self
