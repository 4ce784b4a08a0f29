"""ros2 launch dmp_obstacle_avoidance demo.launch.py [scenario:=NAME] [params_file:=FILE]
    [bridge:=true|false] [camera:=true|false] [rviz:=true|false] [record:=true|false]
    [use_learnt_model:=true|false]

The nodes of ``dmp-oa demo`` with their YAML files from the package's share directory:
iiwa_sim, dmp_controller, obstacle_scenario; with ``bridge:=true`` also arm_bridge, and
iiwa_sim takes joint commands as a ros2_control arm would (``dmp-oa demo --bridge``); with
``camera:=true`` the scene reaches the controller through iiwa_sim's depth camera alone
(``points``; the scenario sensor-only, the controller without markers: ``dmp-oa demo --camera``).
``params_file`` (one YAML with sections for any of the nodes, or ``/**``) is applied over
the shipped files. ``rviz:=true`` adds robot_state_publisher (the iiwa's URDF as
``robot_description``), a world -> lbr_iiwa_link_0 transform and RViz with
``rviz/demo.rviz`` (and the camera frame's transform, for the cloud); ``record:=true`` records the run with ``ros2 bag record``.
(``dmp-oa demo`` does the same without ``launch`` and also summarises and plots.)
"""
import importlib.util
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = "dmp_obstacle_avoidance"
#: what record:=true records (the topics dmp-oa demo analyses)
RECORDED = ["/ee_state", "/setpoint", "/setpoint_pose", "/joint_states", "/joint_trajectory", "/status",
            "/clearance", "/contacts", "/obstacles", "/world_obstacles", "/goal", "/obstacle_scenario/scenario_time",
            "/iiwa_sim/status", "/arm_bridge/status"]


def iiwa_description() -> str:
    """The iiwa's URDF from pybullet_data (the arm iiwa_sim simulates), its mesh paths made absolute
    file:// URIs so RViz finds them."""
    spec = importlib.util.find_spec("pybullet_data")  # found without importing PyBullet
    folder = os.path.join(list(spec.submodule_search_locations)[0], "kuka_iiwa")
    with open(os.path.join(folder, "model.urdf")) as f:
        text = f.read()
    return text.replace('filename="meshes/', f'filename="file://{folder}/meshes/')


def camera_transform_arguments(sim_yaml: str):
    """static_transform_publisher's arguments for the simulated camera's frame, from iiwa_sim's YAML."""
    import yaml
    with open(sim_yaml) as f:
        values = yaml.safe_load(f)["iiwa_sim"]["ros__parameters"]
    (x, y, z), (qx, qy, qz, qw) = values["camera_position"], values["camera_orientation"]
    return ["--x", str(x), "--y", str(y), "--z", str(z), "--qx", str(qx), "--qy", str(qy), "--qz", str(qz),
            "--qw", str(qw), "--frame-id", "world", "--child-frame-id", values["camera_frame_id"]]


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, "config")
    scenario = LaunchConfiguration("scenario")
    params_file = LaunchConfiguration("params_file")
    bridge = LaunchConfiguration("bridge")
    rviz = LaunchConfiguration("rviz")
    record = LaunchConfiguration("record")
    use_learnt_model = LaunchConfiguration("use_learnt_model")
    camera = LaunchConfiguration("camera")
    command_interface = PythonExpression(["'joint' if '", bridge, "'.lower() == 'true' else 'cartesian'"])
    camera_on = PythonExpression(["'", camera, "'.lower() == 'true'"])
    markers_on = PythonExpression(["'", camera, "'.lower() != 'true'"])
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="sphere_mid_motion",
                              description="config/scenarios/<name>.yaml or a path to a scenario YAML"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(config, "overrides.yaml"),
                              description="a ROS parameter YAML applied over the shipped config/<node>.yaml files"),
        DeclareLaunchArgument("bridge", default_value="false",
                              description="true: arm_bridge turns setpoints into joint commands, iiwa_sim takes "
                                          "them (command_interface joint)"),
        DeclareLaunchArgument("camera", default_value="false",
                              description="true: obstacles through iiwa_sim's simulated depth camera only"),
        DeclareLaunchArgument("rviz", default_value="false", description="RViz with rviz/demo.rviz"),
        DeclareLaunchArgument("record", default_value="false", description="ros2 bag record the run"),
        DeclareLaunchArgument("use_learnt_model", default_value="true",
                              description="false: the hand-tuned eq. 5.1b coupling only"),
        # UDP on 127.0.0.1 alone (no shared-memory ports a killed node could leave locked) and writers
        # that wait at most 2 ms; SYSTEM_DEFAULT lets rmw_fastrtps apply that profile as it is
        # (docs/architecture.md, "A peer that dies"); as dmp-oa demo runs the nodes
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.join(config, "fastdds_profile.xml")),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT"),
        # a publish must never block a control loop when a peer dies
        SetEnvironmentVariable("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS"),
        Node(package=PACKAGE, executable="iiwa_sim", name="iiwa_sim", output="screen",
             parameters=[os.path.join(config, "iiwa_sim.yaml"), params_file,
                         {"command_interface": command_interface, "camera": camera_on}]),
        Node(package=PACKAGE, executable="arm_bridge", name="arm_bridge", output="screen",
             parameters=[os.path.join(config, "arm_bridge.yaml"), params_file], condition=IfCondition(bridge)),
        Node(package=PACKAGE, executable="dmp_controller", name="dmp_controller", output="screen",
             parameters=[os.path.join(config, "controller.yaml"), params_file,
                         {"use_learnt_model": use_learnt_model, "use_points": camera_on,
                          "use_markers": markers_on}]),
        Node(package=PACKAGE, executable="obstacle_scenario", name="obstacle_scenario", output="screen",
             parameters=[os.path.join(config, "obstacle_scenario.yaml"), params_file,
                         {"scenario": scenario, "sensor_only": camera_on}]),
        Node(package="robot_state_publisher", executable="robot_state_publisher", name="robot_state_publisher",
             parameters=[{"robot_description": iiwa_description()}], condition=IfCondition(rviz)),
        Node(package="tf2_ros", executable="static_transform_publisher", name="world_to_iiwa",
             arguments=["--frame-id", "world", "--child-frame-id", "lbr_iiwa_link_0"], condition=IfCondition(rviz)),
        Node(package="tf2_ros", executable="static_transform_publisher", name="world_to_camera",
             arguments=camera_transform_arguments(os.path.join(config, "iiwa_sim.yaml")), condition=IfCondition(rviz)),
        Node(package="rviz2", executable="rviz2", name="rviz2", arguments=["-d", os.path.join(share, "rviz", "demo.rviz")],
             condition=IfCondition(rviz)),
        ExecuteProcess(cmd=["ros2", "bag", "record", "--output", "dmp_oa_demo_bag", *RECORDED], output="screen",
                       condition=IfCondition(record)),
    ])
