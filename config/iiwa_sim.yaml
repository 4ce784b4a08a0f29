# iiwa_sim parameters (ros2 run dmp_obstacle_avoidance iiwa_sim --ros-args --params-file config/iiwa_sim.yaml)
iiwa_sim:
  ros__parameters:
    physics_rate_hz: 1000.0
    executor: events            # single | events (the events executor costs far less per callback)
    cpu_nice: -10               # niceness requested at start-up (root / CAP_SYS_NICE); a control loop
                                # must not share the CPU equally with batch work
    publish_rate_hz: 250.0      # ee_state; the timer runs at this rate, the physics in batches of 1 ms steps
    joint_states_rate_hz: 100.0 # visualisation only
    clearance_rate_hz: 100.0
    clearance_max_distance: 0.2 # m: the clearance search is bounded; farther reads as this
    realtime_factor: 1.0
    publish_clock: false        # true with realtime_factor != 1 and use_sim_time on the other nodes
    command_timeout: 0.05       # s: hold when setpoints stop (like MoveIt Servo), well within 100 ms of a dead controller
    obstacle_timeout: 0.0       # s, 0 = obstacles stay until deleted
    kp: 400.0                   # computed torque, 1/s^2
    kd: 40.0                    # 1/s
    ik_position_gain: 50.0
    ik_posture_gain: 2.0
    ik_damping: 0.001
    q_init: [0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]
    orientation: [0.0, 1.0, 0.0, 0.0]   # flange pointing down (x, y, z, w)
    tool_offset: [0.0, 0.0, 0.05]   # m, link-7 frame: the flange face (link 7 ends 4.8 cm past its frame), so the
                                    # controlled point is the arm's lowest point when the flange points down
    reach: 0.95
    link_avoidance: true            # the IK pushes the upper arm and forearm away from obstacles (null space)
    link_avoidance_influence: 0.12  # m of link clearance where the push starts
    link_avoidance_max_speed: 0.5   # m/s at contact
    frame_id: world
