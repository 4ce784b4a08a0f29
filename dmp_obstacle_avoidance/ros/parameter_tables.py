"""The nodes' parameter tables (``common.parameters``): the controller's is
declared with its core (``control.config.CONTROLLER``), the simulator's and the
scenario's here. The nodes build their ROS parameter descriptors and their
core configs from these tables; the shipped ``config/<node>.yaml`` files and
``docs/parameters.md`` are generated from them (``dmp-oa params``; tests
compare). Plain Python: no rclpy here.
"""
from __future__ import annotations

from dmp_obstacle_avoidance.common.parameters import CPU_NICE, FRAME_ID, Parameter, defaults, parameter_table
from dmp_obstacle_avoidance.control.config import CONTROLLER
from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.bridge.config import ARM_BRIDGE
from dmp_obstacle_avoidance.geometry.camera import DEFAULT_CAMERA_ORIENTATION, DEFAULT_CAMERA_POSITION

P = Parameter

#: ``iiwa_sim``.
IIWA_SIM = parameter_table(
    P("physics_rate_hz", 1000.0, "physics steps per simulated second", "Hz", (100.0, 5000.0)),
    P("executor", "events", "rclpy executor: single | events (events: a third of the CPU of single here)",
      choices=("single", "events")),
    CPU_NICE,
    P("publish_rate_hz", 250.0, "ee_state rate; the node's timer runs at it and steps the physics in "
      "batches (a callback per physics step costs most of the node's CPU)", "Hz", (1.0, 5000.0)),
    P("joint_states_rate_hz", 100.0, "joint_states rate (visualisation)", "Hz", (0.0, 5000.0), live=True),
    P("clearance_rate_hz", 100.0, "clearance / contacts rate", "Hz", (1.0, 1000.0), live=True),
    P("clearance_max_distance", 0.2, "clearance is searched this far; farther obstacles report this value",
      "m", (0.01, 5.0), live=True),
    P("realtime_factor", 1.0, "simulated seconds per wall second", "", (0.1, 20.0)),
    P("publish_clock", False, "publish the simulated time on /clock (for use_sim_time)"),
    P("command_interface", "cartesian", "cartesian: setpoint (MultiDOFJointTrajectory) through the IK here | joint: "
      "joint commands as a ros2_control arm takes them, joint_trajectory (JointTrajectory) or commands "
      "(Float64MultiArray, positions), from an arm_bridge", choices=("cartesian", "joint")),
    P("command_timeout", 0.05, "hold the last joint position when setpoints are older (like MoveIt Servo); "
      "until then a Cartesian setpoint is carried on at its velocity",
      "s", (0.001, 10.0), live=True),
    P("obstacle_timeout", 0.0, "drop obstacles not refreshed within this; 0 = keep", "s", (0.0, 3600.0),
      live=True),
    P("kp", 400.0, "computed-torque position gain", "1/s^2", (1.0, 1e5), live=True),
    P("kd", 40.0, "computed-torque velocity gain", "1/s", (0.1, 1e3), live=True),
    P("ik_position_gain", 50.0, "IK task-space position gain", "1/s", (0.0, 1e3), live=True),
    P("ik_posture_gain", 2.0, "IK null-space posture gain", "1/s", (0.0, 100.0), live=True),
    P("ik_damping", 1e-3, "IK damped least squares lambda^2", "", (1e-9, 1.0), live=True),
    P("q_init", list(DEFAULT_Q), "initial joint configuration", "rad", (-3.1, 3.1), length=7),
    P("orientation", list(DOWN), "end-effector orientation held by the IK (x, y, z, w)", "", (-1.0, 1.0),
      length=4),
    P("tool_offset", list(FLANGE_TOOL_OFFSET), "tool point in the lbr_iiwa_link_7 frame (the flange face: link 7 "
      "ends 4.8 cm past its frame)", "m", (-0.5, 0.5), length=3),
    P("reach", 0.95, "setpoints farther from the shoulder are refused", "m", (0.1, 1.3), live=True),
    P("link_avoidance", True, "whole-arm avoidance: the IK pushes the upper arm and forearm away from obstacles "
      "in the null space of the end-effector task (arm/link_avoidance.py)", live=True),
    P("link_avoidance_influence", 0.12, "link clearance below which the push starts", "m", (0.001, 1.0),
      live=True),
    P("link_avoidance_max_speed", 0.5, "push speed of a link point at contact", "m/s", (0.0, 5.0), live=True),
    P("link_avoidance_max_acceleration", 30.0, "how fast the push's joint velocity may change, per joint (0: no "
      "limit; a push that jumps jolts the end effector)", "rad/s^2", (0.0, 1000.0), live=True),
    P("link_avoidance_swivel_search", True, "with a link near an obstacle, search the self-motion for a clearer "
      "elbow swivel and pull the null space there (arm/swivel.py)", live=True),
    P("camera", False, "render a fixed depth camera (PyBullet's tiny renderer) and publish points "
      "(PointCloud2, x y z float32, the pixels with a return: unorganised, dense) in camera_frame_id"),
    P("camera_rate_hz", 15.0, "depth camera frame rate (simulated time)", "Hz", (0.5, 60.0)),
    P("camera_width", 160, "depth image width", "px", (8, 1280)),
    P("camera_height", 120, "depth image height", "px", (8, 960)),
    P("camera_fov_deg", 50.0, "vertical field of view", "deg", (5.0, 150.0)),
    P("camera_near", 0.2, "nearest return", "m", (0.01, 10.0)),
    P("camera_far", 3.0, "range: farther pixels return nothing", "m", (0.1, 50.0)),
    P("camera_position", list(DEFAULT_CAMERA_POSITION), "optical frame origin in frame_id", "m", (-10.0, 10.0),
      length=3),
    P("camera_orientation", list(DEFAULT_CAMERA_ORIENTATION), "optical frame orientation (x, y, z, w; z along the "
      "view, x right, y down) in frame_id", "", (-1.0, 1.0), length=4),
    P("camera_noise", 0.003, "depth noise, proportional to the depth: sigma = camera_noise * depth", "",
      (0.0, 0.1)),
    P("camera_dropout", 0.02, "share of pixels without a return, drawn each frame", "", (0.0, 0.9)),
    P("camera_frame_id", "camera_depth_optical_frame", "frame of points"),
    FRAME_ID,
)

#: ``obstacle_scenario``.
OBSTACLE_SCENARIO = parameter_table(
    P("scenario", "sphere_mid_motion", "scenario name (config/scenarios/<name>.yaml) or a YAML path"),
    P("approach_time", 10.0, "longest wait for the arm to reach the scenario start", "s", (0.0, 120.0)),
    P("start_tolerance", 0.01, "the scenario begins once ee_state is this close to the start, at rest", "m",
      (0.0001, 1.0)),
    P("rate_hz", 50.0, "republish rate while obstacles move", "Hz", (1.0, 1000.0)),
    P("republish_period", 0.5, "re-send goal and scene this often: volatile subscribers that joined late get "
      "them too", "s", (0.05, 60.0), live=True),
    P("sensor_only", False, "the scene's obstacles go to world_obstacles only (the simulated world: the "
      "depth camera sees them) and not to obstacles: the controller knows them through the camera alone"),
    FRAME_ID,
)

TABLES = {"dmp_controller": CONTROLLER, "iiwa_sim": IIWA_SIM, "obstacle_scenario": OBSTACLE_SCENARIO,
          "arm_bridge": ARM_BRIDGE}


def load_parameter_file(path, node: str = "dmp_controller") -> dict:
    """The values of ``node`` in a ROS parameter YAML (``<node>: ros__parameters:``),
    over the table's defaults, each checked against the table; ``ValueError``
    with the reason for an unknown name or a refused value."""
    import yaml
    from pathlib import Path
    table = TABLES[node]
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the parameter file ({exc})") from None
    section = data.get(node, data.get("/" + node, {})) if isinstance(data, dict) else None
    given = section.get("ros__parameters", {}) if isinstance(section, dict) else None
    if not isinstance(given, dict):
        raise ValueError(f"{path}: no '{node}: ros__parameters:' mapping")
    values = defaults(table)
    for name, value in given.items():
        if name not in table:
            raise ValueError(f"{path}: {node} has no parameter {name!r}")
        if isinstance(table[name].default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        reason = table[name].check(value)
        if reason:
            raise ValueError(f"{path}: {reason}")
        values[name] = list(value) if isinstance(value, (list, tuple)) else value
    return values


def controller_setup(values: dict, model_file=None):
    """``(CouplingParameters, CouplingChoice, ControllerConfig)`` of a controller parameter set,
    as the node builds them; ``model_file`` overrides the set's ``model_file``."""
    from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
    if model_file:
        values = {**values, "model_file": str(model_file)}
    parameters = CouplingParameters.from_mapping(values)
    return parameters, build_coupling(parameters), controller_config(values)


def controller_config(values: dict):
    """The ``ControllerConfig`` of a controller parameter set (its ``controller`` entries)."""
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    return ControllerConfig(**{name: (list(v) if isinstance(v, (list, tuple)) else v)
                               for name, v in values.items() if name in ControllerConfig.PARAMETERS})


def camera_config(values: dict):
    """The ``DepthCameraConfig`` of an ``iiwa_sim`` parameter set."""
    from dmp_obstacle_avoidance.sim.depth_camera import DepthCameraConfig
    return DepthCameraConfig(position=list(values["camera_position"]), orientation=list(values["camera_orientation"]),
                             width=values["camera_width"], height=values["camera_height"],
                             fov_deg=values["camera_fov_deg"], near=values["camera_near"], far=values["camera_far"],
                             noise=values["camera_noise"], dropout=values["camera_dropout"])


def points_config(values: dict):
    """The ``PointsConfig`` of a controller parameter set (its ``points`` entries)."""
    from dmp_obstacle_avoidance.perception.config import PointsConfig
    return PointsConfig(**{name: (list(v) if isinstance(v, (list, tuple)) else v)
                           for name, v in values.items() if name in PointsConfig.PARAMETERS})


def sim_config(values: dict):
    """The ``SimConfig`` of an ``iiwa_sim`` parameter set."""
    from dmp_obstacle_avoidance.arm.ik import IKGains
    from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
    from dmp_obstacle_avoidance.sim.simulator import SimConfig
    return SimConfig(q_init=list(values["q_init"]), orientation=list(values["orientation"]),
                     tool_offset=list(values["tool_offset"]), time_step=1.0 / values["physics_rate_hz"],
                     kp=values["kp"], kd=values["kd"], command_timeout=values["command_timeout"],
                     reach=values["reach"], command_interface=values["command_interface"],
                     ik=IKGains(position_gain=values["ik_position_gain"], posture_gain=values["ik_posture_gain"],
                                damping=values["ik_damping"]),
                     link_avoidance=LinkAvoidanceConfig(enabled=values["link_avoidance"],
                                                        influence=values["link_avoidance_influence"],
                                                        max_speed=values["link_avoidance_max_speed"],
                                                        max_acceleration=values["link_avoidance_max_acceleration"],
                                                        swivel_search=values["link_avoidance_swivel_search"]))
