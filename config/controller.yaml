# dmp_controller parameters (ros2 run dmp_obstacle_avoidance dmp_controller --ros-args --params-file config/controller.yaml)
dmp_controller:
  ros__parameters:
    rate_hz: 1000.0
    executor: events            # single | events (events: 1 kHz with three nodes and a recorder on two cores)
    backend: compiled           # compiled (numba kernel, built before the timer starts) | numpy (the reference)
    cpu_nice: -10               # niceness requested at start-up (root / CAP_SYS_NICE); a control loop
                                # must not share the CPU equally with batch work
    model_file: ""              # learnt coupling model (.npz); empty = the default model (below)
    use_learnt_model: true      # false: the hand-tuned eq. 5.1b coupling (gamma, k, beta) only
    untrained_shapes: hand_tuned    # obstacles of shapes the model never saw: hand_tuned | model
    movement_duration: 2.0      # s, tau of a new movement
    default_goal: [0.5, 0.3, 0.5]
    gamma: [4000.0, 4000.0, 40.0]   # hand-tuned eq. 5.1b
    k: 2.0
    beta: 6.366197723675814     # 20/pi
    coupling_max: 100.0
    project_orthogonal: true
    feature_source: dmp         # dmp | measured
    phase_stop_gain: 0.0
    max_velocity: 1.0
    max_acceleration: 10.0
    max_jerk: 1000.0            # m/s^3: no acceleration steps (an obstacle appearing); 0 = none
    barrier: true               # collision barrier: the setpoint stays outside every inflated obstacle
    barrier_margin: 0.005       # m beyond the inflated surface
    barrier_k0: 100.0           # h'' + k1 h' + k0 h >= 0 (Nguyen & Sreenath 2016), lambda^2 ...
    barrier_k1: 20.0            # ... and 2 lambda: a double pole at -10 /s
    barrier_slide: 1.0          # blocked push -> sliding around the obstacle (no deadlock behind it)
    barrier_curvature: true     # h'' with its curvature term: the point may curve round the obstacle
    barrier_slowdown: 1.0       # tau x this while the barrier acts: a gentler return to the path; 1 = off
    barrier_slowdown_correction: 0.0  # m/s^2: the barrier's change of the command that slows it fully (0: any)
    barrier_slowdown_return: 0.1  # s: tau's return to nominal once the barrier lets go
    workspace_min: [-0.9, -0.9, 0.05]
    workspace_max: [0.9, 0.9, 1.2]
    ee_timeout: 0.05            # s: stale ee_state -> pause the movement (DMP frozen), brake the setpoint;
                                # fresh states resume the same movement
    obstacle_timeout: 0.0
    obstacle_inflation: 0.04    # m: the iiwa flange reaches ~4 cm beyond the ee point the coupling steers
    tool_point_offsets: [0.02, 0.04, 0.06, 0.08, 0.10]  # m up the tool axis from the controlled point: the
    tool_point_radii: [0.045, 0.055, 0.063, 0.065, 0.07] # flange (link 7) and wrist (link 6) as spheres the barrier keeps clear
    tool_axis: [0.0, 0.0, -1.0]             # end-effector frame, towards the wrist
    tool_orientation: [0.0, 1.0, 0.0, 0.0]  # (x, y, z, w) until ee_state brings the measured one
    tool_points_coupling: false             # the coupling acts on the tool points too (the barrier always does)
    forearm_point_offsets: [0.0, 0.16]        # m from the wrist towards the elbow: the forearm (link 5) as spheres,
    forearm_point_radii: [0.07, 0.07]         # placed by a planar elbow-up model of the arm:
    housing_point_offsets: [-0.02, 0.03, 0.08]  # m: the joint-6 housing on one side of the forearm (link 5),
    housing_point_radii: [0.055, 0.055, 0.055]  # placed as the forearm points, then sideways along the
    housing_sideways: 0.045                     # wrist joint's axis (tool axis x towards the elbow)
    wrist_offset: 0.13                        # m up the tool axis to the wrist centre
    shoulder: [0.0, 0.0, 0.36]                # m, the shoulder (joint 2)
    upper_arm_length: 0.42                    # m
    forearm_length: 0.40                      # m
    influence_radius: 0.4       # m: obstacles farther (bounding sphere) are culled before the kernel...
    influence_band: 0.1         # m: ...fading out smoothly over this band
    obstacle_budget: 16         # obstacles a tick considers at most (nearest first); more near: it brakes
    max_obstacle_size: 5.0      # m: wider obstacles (bounding sphere) are refused
    retarget_radius: 0.1        # m: nearer new goals retarget the running movement, farther ones start a new one
    status_rate_hz: 10.0
    markers_rate_hz: 5.0
    frame_id: world
