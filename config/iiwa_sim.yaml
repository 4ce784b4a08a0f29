# iiwa_sim parameters, generated from the node's parameter table by `dmp-oa params iiwa_sim --yaml` (descriptions: docs/parameters.md)
# ros2 run dmp_obstacle_avoidance iiwa_sim --ros-args --params-file <this file>
iiwa_sim:
  ros__parameters:
    physics_rate_hz: 1000.0                 # Hz, [100, 5000], restart-only
    executor: events                        # single | events, restart-only
    cpu_nice: -10                           # [-20, 19], restart-only
    publish_rate_hz: 250.0                  # Hz, [1, 5000], restart-only
    joint_states_rate_hz: 100.0             # Hz, [0, 5000], live
    clearance_rate_hz: 100.0                # Hz, [1, 1000], live
    clearance_max_distance: 0.2             # m, [0.01, 5], live
    realtime_factor: 1.0                    # [0.1, 20], restart-only
    publish_clock: false                    # restart-only
    command_interface: cartesian            # cartesian | joint, restart-only
    command_timeout: 0.05                   # s, [0.001, 10], live
    obstacle_timeout: 0.0                   # s, [0, 3600], live
    kp: 400.0                               # 1/s^2, [1, 100000], live
    kd: 40.0                                # 1/s, [0.1, 1000], live
    ik_position_gain: 50.0                  # 1/s, [0, 1000], live
    ik_posture_gain: 2.0                    # 1/s, [0, 100], live
    ik_damping: 0.001                       # [1e-09, 1], live
    q_init: [0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0] # rad, [-3.1, 3.1], restart-only
    orientation: [0.0, 1.0, 0.0, 0.0]       # [-1, 1], restart-only
    tool_offset: [0.0, 0.0, 0.05]           # m, [-0.5, 0.5], restart-only
    reach: 0.95                             # m, [0.1, 1.3], live
    link_avoidance: true                    # live
    link_avoidance_influence: 0.12          # m, [0.001, 1], live
    link_avoidance_max_speed: 0.5           # m/s, [0, 5], live
    link_avoidance_max_acceleration: 30.0   # rad/s^2, [0, 1000], live
    link_avoidance_swivel_search: true      # live
    camera: false                           # restart-only
    camera_rate_hz: 15.0                    # Hz, [0.5, 60], restart-only
    camera_width: 160                       # px, [8, 1280], restart-only
    camera_height: 120                      # px, [8, 960], restart-only
    camera_fov_deg: 50.0                    # deg, [5, 150], restart-only
    camera_near: 0.2                        # m, [0.01, 10], restart-only
    camera_far: 3.0                         # m, [0.1, 50], restart-only
    camera_position: [1.15, -0.4, 0.9]      # m, [-10, 10], restart-only
    camera_orientation: [0.777202, 0.415946, -0.222798, -0.416301] # [-1, 1], restart-only
    camera_noise: 0.003                     # [0, 0.1], restart-only
    camera_dropout: 0.02                    # [0, 0.9], restart-only
    camera_frame_id: camera_depth_optical_frame # restart-only
    frame_id: world                         # read-only
