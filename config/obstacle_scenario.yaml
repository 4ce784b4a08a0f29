# obstacle_scenario parameters, generated from the node's parameter table by `dmp-oa params obstacle_scenario --yaml` (descriptions: docs/parameters.md)
# ros2 run dmp_obstacle_avoidance obstacle_scenario --ros-args --params-file <this file>
obstacle_scenario:
  ros__parameters:
    scenario: sphere_mid_motion             # restart-only
    approach_time: 10.0                     # s, [0, 120], restart-only
    start_tolerance: 0.01                   # m, [0.0001, 1], restart-only
    rate_hz: 50.0                           # Hz, [1, 1000], restart-only
    republish_period: 0.5                   # s, [0.05, 60], live
    sensor_only: false                      # restart-only
    frame_id: world                         # read-only
