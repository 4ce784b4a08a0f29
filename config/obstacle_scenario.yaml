# obstacle_scenario parameters (ros2 run dmp_obstacle_avoidance obstacle_scenario --ros-args --params-file config/obstacle_scenario.yaml)
obstacle_scenario:
  ros__parameters:
    scenario: sphere_mid_motion   # config/scenarios/<name>.yaml, or a path to a scenario YAML
    approach_time: 10.0           # s: longest wait for the arm to reach the scenario start
    start_tolerance: 0.01         # m: scenario time 0 once ee_state is this close to the start, at rest
    rate_hz: 50.0                 # republish rate while obstacles move
    republish_period: 0.5         # s: goal and scene re-sent for volatile late joiners
    frame_id: world
