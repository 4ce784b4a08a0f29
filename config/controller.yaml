# dmp_controller parameters, generated from the node's parameter table by `dmp-oa params dmp_controller --yaml` (descriptions: docs/parameters.md)
# ros2 run dmp_obstacle_avoidance dmp_controller --ros-args --params-file <this file>
dmp_controller:
  ros__parameters:
    rate_hz: 1000.0                         # Hz, [10, 2000], restart-only
    executor: events                        # single | events, restart-only
    cpu_nice: -10                           # [-20, 19], restart-only
    backend: compiled                       # compiled | numpy, restart-only
    model_file: ""                          # restart-only
    use_learnt_model: true                  # restart-only
    model_family: auto                      # auto | linear | neural, restart-only
    untrained_shapes: hand_tuned            # hand_tuned | model, restart-only
    movement_duration: 2.0                  # s, [0.1, 3600], live
    default_goal: [0.5, 0.3, 0.5]           # m, [-2, 2], live
    gamma: [4000.0, 4000.0, 40.0]           # [0, 1e+06], restart-only
    k: 2.0                                  # 1/m, [0, 100], restart-only
    beta: 6.366197723675814                 # 1/rad, [0, 100], restart-only
    coupling_max: 4.0                       # m/s^2, [0, 1e+06], live
    project_orthogonal: true                # live
    feature_source: dmp                     # dmp | measured, live
    phase_stop_gain: 0.0                    # 1/m^2, [0, 1e+06], live
    max_velocity: 1.0                       # m/s, [0.01, 10], live
    max_acceleration: 7.5                   # m/s^2, [0.1, 200], live
    max_jerk: 1000.0                        # m/s^3, [0, 1e+06], live
    barrier: true                           # live
    barrier_margin: 0.005                   # m, [0, 0.5], live
    barrier_goal_margin: 0.002              # m, [0, 0.5], live
    barrier_goal_radius: 0.03               # m, [0, 0.5], live
    barrier_k0: 225.0                       # 1/s^2, [0, 100000], live
    barrier_k1: 30.0                        # 1/s, [0, 1000], live
    barrier_emergency_gain: 50.0            # 1/s, [0, 1000], live
    barrier_emergency_acceleration: 40.0    # m/s^2, [0, 500], live
    barrier_slide: 1.0                      # [0, 10], live
    barrier_over_the_top: 0.0               # [0, 1], live
    barrier_curvature: true                 # live
    barrier_slowdown: 1.0                   # [1, 10], live
    barrier_slowdown_correction: 0.0        # m/s^2, [0, 100], live
    barrier_slowdown_return: 0.1            # s, [0.001, 10], live
    workspace_min: [-0.9, -0.9, 0.05]       # m, [-5, 5], live
    workspace_max: [0.9, 0.9, 1.2]          # m, [-5, 5], live
    ee_timeout: 0.05                        # s, [0.001, 10], live
    obstacle_timeout: 0.0                   # s, [0, 3600], live
    obstacle_prediction_period: 0.02        # s, [0, 1], live
    obstacle_prediction_horizon: 0.3        # s, [0, 5], live
    retarget_radius: 0.1                    # m, [0, 10], live
    obstacle_inflation: 0.04                # m, [0, 0.5], live
    point_clearance: 0.01                   # m, [0, 0.5], live
    arm_rows: true                          # live
    joint_limit_rows: true                  # live
    joint_limit_margin: 0.01                # rad, [0, 0.5], live
    urdf_path: ""                           # restart-only
    robot_description: ""                   # restart-only
    end_effector_frame: lbr_iiwa_link_7     # restart-only
    tool_offset: [0.0, 0.0, 0.05]           # m, [-2, 2], restart-only
    joint_state_timeout: 0.1                # s, [0.001, 10], live
    require_joint_states: false             # live
    tool_point_offsets: []                  # m, [-1, 1], live
    tool_point_radii: []                    # m, [0, 0.5], live
    tool_axis: [0.0, 0.0, -1.0]             # [-1, 1], live
    tool_orientation: [0.0, 1.0, 0.0, 0.0]  # [-1, 1], live
    tool_points_coupling: false             # live
    influence_radius: 0.4                   # m, [0, 10], live
    influence_band: 0.1                     # m, [0.001, 10], live
    obstacle_budget: 16                     # [1, 1000], live
    max_obstacle_size: 5.0                  # m, [0.01, 1000], live
    cartesian_output_rate_hz: 100.0         # Hz, [0, 2000], restart-only
    status_rate_hz: 10.0                    # Hz, [0.1, 100], live
    markers_rate_hz: 5.0                    # Hz, [0, 100], live
    goal_tolerance: 0.002                   # m, [1e-06, 0.1], live
    settle_speed: 0.005                     # m/s, [1e-06, 1], live
    max_dt: 0.02                            # s, [0.0001, 1], live
    use_markers: true                       # restart-only
    use_points: false                       # restart-only
    points_frame_id: camera_depth_optical_frame # restart-only
    camera_position: [1.15, -0.4, 0.9]      # m, [-10, 10], restart-only
    camera_orientation: [0.777202, 0.415946, -0.222798, -0.416301] # [-1, 1], restart-only
    points_timeout: 0.5                     # s, [0.01, 60], live
    points_voxel_size: 0.01                 # m, [0.002, 0.2], live
    points_cluster_tolerance: 0.025         # m, [0.003, 0.5], live
    points_min_cluster: 8                   # [1, 100000], live
    points_self_filter_margin: 0.03         # m, [0, 0.3], live
    points_posture_timeout: 0.1             # s, [0.001, 10], live
    points_inflation: 0.005                 # m, [0, 0.2], live
    points_max: 100000                      # [100, 1e+07], live
    points_track_gate: 0.15                 # m, [0.01, 2], live
    frame_id: world                         # read-only
