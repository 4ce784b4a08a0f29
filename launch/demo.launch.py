"""ros2 launch dmp_obstacle_avoidance demo.launch.py [scenario:=NAME] [use_learnt_model:=true|false]

The three nodes of ``dmp-oa demo`` with their YAML files from the package's
share directory: iiwa_sim, dmp_controller, obstacle_scenario. (``dmp-oa demo``
does the same without ``launch`` and also records, summarises and plots.)
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "dmp_obstacle_avoidance"


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    scenario = LaunchConfiguration("scenario")
    use_learnt_model = LaunchConfiguration("use_learnt_model")
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="sphere_mid_motion",
                              description="config/scenarios/<name>.yaml or a path to a scenario YAML"),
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
             parameters=[os.path.join(config, "iiwa_sim.yaml")]),
        Node(package=PACKAGE, executable="dmp_controller", name="dmp_controller", output="screen",
             parameters=[os.path.join(config, "controller.yaml"), {"use_learnt_model": use_learnt_model}]),
        Node(package=PACKAGE, executable="obstacle_scenario", name="obstacle_scenario", output="screen",
             parameters=[os.path.join(config, "obstacle_scenario.yaml"), {"scenario": scenario}]),
    ])
