# obstacle_scenario parameters (ros2 run dmp_obstacle_avoidance obstacle_scenario --ros-args --params-file config/obstacle_scenario.yaml)
obstacle_scenario:
  ros__parameters:
    scenario: sphere_mid_motion   # config/scenarios/<name>.yaml, or a path to a scenario YAML
    approach_time: 3.0            # s: first send the arm to the scenario start
    rate_hz: 50.0                 # republish rate while obstacles move
    frame_id: world
