# arm_bridge parameters, generated from the node's parameter table by `dmp-oa params arm_bridge --yaml` (descriptions: docs/parameters.md)
# ros2 run dmp_obstacle_avoidance arm_bridge --ros-args --params-file <this file>
arm_bridge:
  ros__parameters:
    executor: events                        # single | events, restart-only
    cpu_nice: -10                           # [-20, 19], restart-only
    command_rate_hz: 250.0                  # Hz, [10, 2000], restart-only
    command_type: joint_trajectory          # joint_trajectory | position_commands, restart-only
    setpoint_timeout: 0.05                  # s, [0.001, 10], live
    joint_state_timeout: 0.1                # s, [0.001, 10], live
    following_tolerance: 0.1                # rad, [0.001, 3], live
    following_window: 0.2                   # s, [0.01, 2], restart-only
    max_joint_acceleration: 20.0            # rad/s^2, [0.1, 1000], live
    joint_velocity_limits: []               # rad/s, [0.01, 100], restart-only
    velocity_scale: 0.9                     # [0.05, 1], restart-only
    limit_margin: 0.01                      # rad, [0, 0.5], restart-only
    singularity_slowdown: 40.0              # [1, 10000], live
    singularity_stop: 200.0                 # [1, 100000], live
    ik_position_gain: 50.0                  # 1/s, [0, 1000], live
    ik_posture_gain: 2.0                    # 1/s, [0, 100], live
    ik_damping: 0.001                       # [1e-09, 1], live
    q_rest: [0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0] # rad, [-6.3, 6.3], restart-only
    orientation: [0.0, 1.0, 0.0, 0.0]       # [-1, 1], restart-only
    urdf_path: ""                           # restart-only
    robot_description: ""                   # restart-only
    end_effector_frame: lbr_iiwa_link_7     # restart-only
    tool_offset: [0.0, 0.0, 0.05]           # m, [-0.5, 0.5], restart-only
    shoulder: [0.0, 0.0, 0.36]              # m, [-5, 5], restart-only
    reach: 0.95                             # m, [0.05, 3], live
    min_height: 0.02                        # m, [-5, 5], live
    link_avoidance: true                    # live
    link_avoidance_influence: 0.12          # m, [0.001, 1], live
    link_avoidance_max_speed: 0.5           # m/s, [0, 5], live
    link_avoidance_max_acceleration: 30.0   # rad/s^2, [0, 1000], live
    link_avoidance_swivel_search: true      # live
    obstacle_timeout: 0.0                   # s, [0, 3600], live
    status_rate_hz: 10.0                    # Hz, [0.1, 100], restart-only
    frame_id: world                         # read-only
