"""Obstacles from depth clouds (JSON lines).

* ``cloud_to_obstacles``: ``CloudObstacles.process`` (perception/pipeline.py) on organised
  160 x 120 clouds the simulated camera (sim/depth_camera.py) renders of every shipped scenario's
  obstacles with the arm at five postures along the scenario's path, each cloud ``--repeats``
  times as a stream at 15 Hz (the first time: the obstacles' first sight, every cluster fitted;
  then a static track's shape holds its cluster): the median time in all and per stage, the first
  sight's, and the self-filter's share.
* ``cloud_peer``: open3d's ``voxel_down_sample`` and ``cluster_dbscan`` (eps the cluster
  tolerance, min_points 1: single linkage, as ours) on the same clouds, in the world frame and
  cropped, against our voxel grid and Euclidean clusters on the same input, in the same run.
  Without open3d (``requirements-bench.txt``) the row says so.
* ``cloud_to_setpoint``: the ``dmp_controller`` node as a process with ``use_points``, fed joint
  states and a cloud (the pixels with a return, as ``iiwa_sim`` publishes them) every 1/15 s over
  DDS; every 0.3 s the cloud switches between the arm alone and the arm with a sphere
  (``points_timeout`` 0.01 s, so a cluster no longer seen goes with the next cloud). ``load``:
  idle, or ``hog`` (two busy loops, one per core, at the test's priority). Latency from publishing the first cloud with (without) the sphere to
  the controller's status that counts one (no) cluster: the status goes out in the tick that
  first computes a setpoint with the changed obstacle set, right after that setpoint, so its
  receive time bounds the cloud -> setpoint latency from above (as ``bench_loop.py``'s
  ``obstacle_to_setpoint``). Beside it: the camera period.

``python bench/bench_points.py [--seconds 12] [--no-node]``
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.arm.measured_arm import measured_arm
from dmp_obstacle_avoidance.arm.self_filter import ArmBody
from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path, shipped_scenarios
from dmp_obstacle_avoidance.perception.cloud import crop, finite_rows, to_world, voxel_downsample
from dmp_obstacle_avoidance.perception.clusters import euclidean_clusters
from dmp_obstacle_avoidance.perception.config import PointsConfig
from dmp_obstacle_avoidance.perception.pipeline import CloudObstacles
from dmp_obstacle_avoidance.sim.depth_camera import DepthCamera
from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig

ROOT = Path(__file__).resolve().parent.parent
WORKSPACE = (np.array([-0.9, -0.9, 0.05]), np.array([0.9, 0.9, 1.2]))
CAMERA_PERIOD_MS = 1000.0 / 15.0


def render_clouds():
    """``[(scenario, cloud (120, 160, 3), q)]``: each shipped scenario's obstacles (all present) with
    the arm at five points of its path."""
    sim = ArmSimulator(SimConfig())
    camera = DepthCamera(sim.world.client)
    clouds = []
    for name in shipped_scenarios():
        scene = load_scene(scenario_path(name))
        obstacles = {i: timed.obstacle for i, timed in enumerate(scene.obstacles)}
        for s in np.linspace(0.0, 1.0, 5):
            sim.set_obstacles({})
            sim.place_at(scene.start + s * (scene.goal - scene.start) + [0.0, 0.0, 0.12 * np.sin(np.pi * s)])
            sim.set_obstacles(obstacles)
            q, _ = sim.world.joint_state()
            clouds.append((name, camera.points(), q.copy()))
    rotation, translation = camera.rotation, camera.translation
    sim.close()
    return clouds, rotation, translation


def pipeline_rows(clouds, repeats: int):
    config = PointsConfig()
    body = ArmBody(measured_arm())
    cloud = CloudObstacles(config, WORKSPACE, body)
    cloud.warm_up()
    totals, first, stages, found = [], [], {}, []
    for k, (name, points, q) in enumerate(clouds):
        cloud.tracker.reset()
        for r in range(repeats):  # the first sight of the scene, then a stream of frames of it
            stamp = k + r / 15.0
            body.record(q, stamp)
            result = cloud.process(points, stamp)
            totals.append(result.total_seconds)
            if r == 0:
                first.append(result.total_seconds)
            for stage, seconds in result.seconds.items():
                stages.setdefault(stage, []).append(seconds)
        found.append(len(result.obstacles))
    total = np.array(totals) * 1e3
    share = float(np.median(np.array(stages["self_filter"]) / np.array(totals)))
    emit("cloud_to_obstacles", clouds=len(clouds), repeats=repeats, points_per_cloud=int(clouds[0][1].size // 3),
         median_ms=round(float(np.median(total)), 3), p90_ms=round(float(np.percentile(total, 90)), 3),
         first_sight_median_ms=round(1e3 * float(np.median(first)), 3),
         **{f"{stage}_median_ms": round(1e3 * float(np.median(v)), 3) for stage, v in stages.items()},
         self_filter_share=round(share, 3), target_median_ms=5.0,
         obstacles_per_cloud=round(float(np.mean(found)), 2))


def peer_rows(clouds, rotation, translation, repeats: int):
    config = PointsConfig()
    inputs = [crop(to_world(finite_rows(points), rotation, translation), *WORKSPACE) for _, points, _ in clouds]
    ours = []
    for _ in range(repeats):
        for points in inputs:
            start = time.perf_counter()
            voxels = voxel_downsample(points, config.points_voxel_size)
            euclidean_clusters(voxels, config.points_cluster_tolerance, 1)
            ours.append(time.perf_counter() - start)
    row = {"clouds": len(inputs), "ours_voxel_and_clusters_median_ms": round(1e3 * float(np.median(ours)), 3)}
    try:
        import open3d as o3d
    except ImportError as exc:
        emit("cloud_peer", **row, open3d=f"not installed ({exc}); pip install -r requirements-bench.txt")
        return
    theirs, counts = [], []
    for _ in range(repeats):
        for points in inputs:
            start = time.perf_counter()
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
            down = pcd.voxel_down_sample(config.points_voxel_size)
            labels = np.asarray(down.cluster_dbscan(eps=config.points_cluster_tolerance, min_points=1))
            theirs.append(time.perf_counter() - start)
            counts.append(int(labels.max()) + 1 if len(labels) else 0)
    ours_counts = [len(euclidean_clusters(voxel_downsample(p, config.points_voxel_size),
                                          config.points_cluster_tolerance, 1)) for p in inputs]
    emit("cloud_peer", **row, open3d_version=o3d.__version__,
         open3d_voxel_and_dbscan_median_ms=round(1e3 * float(np.median(theirs)), 3),
         same_cluster_counts=sum(a == b for a, b in zip(ours_counts, counts[:len(inputs)])))


def node_row(clouds, seconds: float, hog: bool = False):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState, PointCloud2
    from dmp_obstacle_avoidance.ros.point_clouds import xyz_cloud
    sys.path.insert(0, str(ROOT / "test"))
    from ros_helpers import cpu_hog, ros_env, spin_until, unique_domain
    # the arm alone, and the same posture with a sphere, from the sphere_mid_motion scenario's start
    sim = ArmSimulator(SimConfig())
    camera = DepthCamera(sim.world.client)
    sim.place_at([0.55, -0.30, 0.45])
    q, _ = sim.world.joint_state()
    from dmp_obstacle_avoidance.geometry.shapes import Sphere

    def returns():  # the pixels with a return, as iiwa_sim publishes them
        points = camera.points().reshape(-1, 3)
        return points[np.isfinite(points).all(axis=1)]
    alone = returns()
    sim.set_obstacles({"s": Sphere([0.55, 0.02, 0.44], 0.06)})
    with_sphere = returns()
    sim.close()
    domain = unique_domain()
    env = ros_env(domain)
    log = open(Path(tempfile.mkdtemp()) / "controller.log", "w")
    proc = subprocess.Popen([str(Path(sys.executable).parent / "dmp_controller"), "--ros-args", "--params-file",
                             str(ROOT / "config" / "controller.yaml"), "-p", "use_points:=true",
                             # a cluster no longer seen goes at once: its disappearance is timed too
                             "-p", "points_timeout:=0.01"],
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("bench_points", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    statuses = []
    node.create_subscription(DiagnosticStatus, "status", lambda m: statuses.append((time.monotonic(), m)), 100)
    pub_joints = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    pub_points = node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    names = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    events = []
    state = {"sphere": False, "next_switch": 0.0}

    def joints():
        msg = JointState(name=names, position=[float(v) for v in q])
        msg.header.stamp = node.get_clock().now().to_msg()
        pub_joints.publish(msg)

    def frame():
        now = time.monotonic()
        switched = now >= state["next_switch"]
        if switched:
            state["sphere"] = not state["sphere"]
            state["next_switch"] = now + 0.3
        msg = xyz_cloud(with_sphere if state["sphere"] else alone, "camera_depth_optical_frame",
                        node.get_clock().now().to_msg())
        if switched:
            events.append((time.monotonic(), state["sphere"]))
        pub_points.publish(msg)
    node.create_timer(0.01, joints)
    try:
        spin_until(executor, lambda: pub_points.get_subscription_count() > 0 and statuses, 60.0)
        spin_until(executor, lambda: False, 1.0)
        node.create_timer(1.0 / 15.0, frame)
        if hog:
            with cpu_hog():
                spin_until(executor, lambda: False, seconds)
        else:
            spin_until(executor, lambda: False, seconds)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        proc.terminate()
        proc.wait(timeout=20)
    changes = [(t, {kv.key: kv.value for kv in m.values}) for t, m in statuses]
    latencies = []
    for t_event, sphere in events[1:]:
        hit = next((t for t, v in changes if t >= t_event and v.get("point_clusters") == ("1" if sphere else "0")),
                   None)
        if hit is not None and hit - t_event < 0.25:
            latencies.append(hit - t_event)
    lat = np.array(latencies) * 1e3
    last = changes[-1][1] if changes else {}
    emit("cloud_to_setpoint", load="hog" if hog else "idle", events=len(events) - 1, detected=len(lat),
         median_ms=round(float(np.median(lat)), 2) if len(lat) else None,
         p90_ms=round(float(np.percentile(lat, 90)), 2) if len(lat) else None,
         camera_period_ms=round(CAMERA_PERIOD_MS, 1), target_median_ms=round(CAMERA_PERIOD_MS + 5.0, 1),
         node_cloud_ms_median=float(last.get("cloud_ms_median", "nan")),
         controller_rate_hz=float(last.get("achieved_rate_hz", "nan")),
         total_missed_ticks=int(last.get("total_missed_ticks", "0")))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-node", action="store_true")
    args = parser.parse_args()
    clouds, rotation, translation = render_clouds()
    pipeline_rows(clouds, args.repeats)
    peer_rows(clouds, rotation, translation, args.repeats)
    if not args.no_node:
        for hog in (False, True):
            node_row(clouds, args.seconds, hog)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
