"""obstacle_scenario as a process: late joiners get the scene, timeline and motion."""
import os
import subprocess
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from ros_helpers import node_process, ros_env, spin_until, unique_domain

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp(msg) -> float:
    """A message's header stamp in seconds (a MarkerArray's: its first marker's)."""
    header = msg.markers[0].header if isinstance(msg, MarkerArray) else msg.header
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def client(domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("scenario_test", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return context, node, executor


def test_timeline_late_joiners_and_motion(tmp_path):
    domain = unique_domain()
    scenario = tmp_path / "crossing.yaml"  # its own timing, independent of the shipped scenarios
    scenario.write_text("start: [0.55, -0.3, 0.45]\ngoal: [0.55, 0.3, 0.45]\nduration: 2.0\nobstacles:\n"
                        "  - {shape: sphere, center: [0.75, 0.05, 0.45], radius: 0.05, velocity: [-0.15, 0, 0],"
                        " appear: 0.0, vanish: 5.0}\n")
    args = ["obstacle_scenario", "--ros-args", "-p", f"scenario:={scenario}", "-p", "approach_time:=0.5"]
    with node_process(args, domain, tmp_path / "scenario.log"):
        time.sleep(1.5)  # join late: after the goal switched and the obstacle appeared
        context, node, executor = client(domain)
        try:
            goals, arrays = [], []
            node.create_subscription(PoseStamped, "goal", goals.append, LATCHED)
            node.create_subscription(MarkerArray, "obstacles", lambda m: arrays.append((time.monotonic(), m)), LATCHED)
            ok = spin_until(executor, lambda: goals and len(arrays) > 5, 20)
            assert ok, (len(goals), len(arrays), (tmp_path / "scenario.log").read_text())
            assert goals[-1].pose.position.y == 0.3 and goals[-1].header.frame_id == "world"
            sphere = [m for m in arrays[-1][1].markers if m.action == Marker.ADD][0]
            assert sphere.type == Marker.SPHERE and sphere.scale.x == 0.1
            # it moves at -0.15 m/s along x (by the markers' own stamps: delivery on a busy machine is late)
            (_, a1), (_, a2) = arrays[1], arrays[-1]
            speed = (a2.markers[0].pose.position.x - a1.markers[0].pose.position.x) / (stamp(a2) - stamp(a1))
            assert abs(speed + 0.15) < 0.03
            # and vanishes at scenario time 5 s
            assert spin_until(executor, lambda: arrays[-1][1].markers[0].action == Marker.DELETE, 8)
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)


def test_goal_goes_to_start_first_then_goal(tmp_path):
    domain = unique_domain()
    # approach_time covers discovery: under a saturated core it took ~3 s here
    args = ["obstacle_scenario", "--ros-args", "-p", "scenario:=sphere_mid_motion", "-p", "approach_time:=6.0"]
    context, node, executor = client(domain)
    try:
        goals, arrays = [], []
        node.create_subscription(PoseStamped, "goal", lambda m: goals.append((time.monotonic(), m)), LATCHED)
        node.create_subscription(MarkerArray, "obstacles", lambda m: arrays.append((time.monotonic(), m)), LATCHED)
        with node_process(args, domain, tmp_path / "s.log"):
            assert spin_until(executor, lambda: goals, 20)
            assert goals[0][1].pose.position.y == -0.3  # the scenario start
            assert not arrays  # the sphere appears only at scenario time 0.5 s
            assert spin_until(executor, lambda: goals[-1][1].pose.position.y == 0.3 and arrays, 12)
            switched = next(stamp(g) for _, g in goals if g.pose.position.y == 0.3)
            starts = [t for t, g in goals if g.pose.position.y == -0.3]
            assert len(starts) >= 2  # the heartbeat re-sends the goal for late volatile subscribers
            # the sphere appears at scenario time 0.5 s, counted from the goal's switch (the node's stamps)
            appeared = stamp(arrays[0][1]) - switched
            assert 0.45 < appeared < 1.0  # late ticks on a busy machine publish it later, never sooner
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_unknown_scenario_exits_with_the_list(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "obstacle_scenario")
    result = subprocess.run([exe, "--ros-args", "-p", "scenario:=nope"], env=ros_env(unique_domain()),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "no scenario 'nope'" in result.stderr and "sphere_mid_motion" in result.stderr


def test_sensor_only_sends_the_scene_to_the_world_alone(tmp_path):
    """``--sensor-only`` (the parameter ``sensor_only``): the scene goes to ``world_obstacles`` (the
    simulated world, which the camera sees) and nothing to ``obstacles`` (the controller's)."""
    domain = unique_domain()
    args = ["obstacle_scenario", "--sensor-only", "--ros-args", "-p", "scenario:=sphere_mid_motion",
            "-p", "approach_time:=0.2"]
    with node_process(args, domain, tmp_path / "scenario.log"):
        context, node, executor = client(domain)
        try:
            world, controller = [], []
            node.create_subscription(MarkerArray, "world_obstacles", world.append, LATCHED)
            node.create_subscription(MarkerArray, "obstacles", controller.append, LATCHED)
            assert spin_until(executor, lambda: len(world) > 1, 20), (tmp_path / "scenario.log").read_text()
            spin_until(executor, lambda: False, 1.0)
            assert world[-1].markers[0].type == Marker.SPHERE and controller == []
            assert node.count_publishers("obstacles") == 0 and node.count_publishers("world_obstacles") == 1
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)
