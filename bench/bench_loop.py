"""The whole system's loop (JSON lines): iiwa_sim, dmp_controller and
obstacle_scenario as processes, plus this recorder, on this machine.

* ``loop``: the controller's 1 kHz timer (period median / p99, missed ticks,
  achieved rate, from its status), the sim's ee_state rate, per executor.
* ``obstacle_to_setpoint``: latency from publishing an obstacle (a sphere
  8 cm ahead of the moving end effector, added and deleted every 0.3 s) to
  the controller tick that first computes a setpoint with it (its status,
  published right after that setpoint; receive times, one clock), next to
  the 1 ms control period it is bounded below by.
* ``load``: ``idle`` or ``hog`` (two busy-loop processes at the same priority
  keep both cores busy for the whole run).
* ``traffic``: ``toggle`` (the sphere above), ``moving_ellipsoid`` (an
  ellipsoid beside the path re-sent at 50 Hz, moving at 0.1 m/s) or
  ``crowd`` (200 small spheres half a metre from the path, published at once
  and re-sent every 0.5 s).

Loop figures are the movement's (the controller counts them from its start).
Run: ``.venv/bin/python bench/bench_loop.py [--seconds 8] [--quick]``.
"""
import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.tools.system_run import DemoSystem

SCENE = """description: bench -- a slow reach, obstacles come from the bench
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: {duration}
obstacles: []
"""


def marker(position, add=True, scale=(0.06, 0.06, 0.06), ns="bench", mid=0):
    from visualization_msgs.msg import Marker
    m = Marker()
    m.header.frame_id = "world"
    m.ns, m.id = ns, mid
    m.action = Marker.ADD if add else Marker.DELETE
    m.type = Marker.SPHERE
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, position)
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = map(float, scale)
    m.color.r = m.color.a = 1.0
    return m


def sphere_marker(position, add: bool):
    from visualization_msgs.msg import MarkerArray
    return MarkerArray(markers=[marker(position, add)])


def crowd():
    """200 small spheres about half a metre from the path (above and beside it)."""
    from visualization_msgs.msg import MarkerArray
    rng = np.random.default_rng(0)
    markers = []
    for i in range(200):
        direction = rng.normal(size=3)
        direction[1] = 0.0
        direction /= np.linalg.norm(direction)
        centre = np.array([0.55, rng.uniform(-0.3, 0.3), 0.45]) + 0.5 * direction
        markers.append(marker(centre, scale=(0.03, 0.03, 0.03), ns="crowd", mid=i))
    return MarkerArray(markers=markers)


def hog_processes(n=2):
    import subprocess
    import sys
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def run(executor: str, seconds: float, load: str = "idle", traffic: str = "toggle"):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray
    hogs = hog_processes() if load == "hog" else []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            scene = Path(tmp) / "bench_slow_reach.yaml"
            scene.write_text(SCENE.format(duration=seconds + 2.0))
            with DemoSystem(str(scene), "learnt", log_dir=Path(tmp) / "logs",
                            controller_args=["-p", f"executor:={executor}"]) as system:
                node = system.recorder.node
                pub = node.create_publisher(MarkerArray, "obstacles", QoSProfile(
                    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
                system.wait_ready({"/ee_state": "iiwa_sim", "/status": "dmp_controller"})
                system.start_scenario()
                if not system.spin_until(lambda: system.scenario_time() >= 0.5, 60.0):
                    raise SystemExit("the scenario did not start")
                events = []
                window_start = time.monotonic_ns()
                end = time.monotonic() + seconds
                add = True
                resend = 0.0
                while time.monotonic() < end:
                    now = time.monotonic()
                    if traffic == "toggle":
                        p = system.recorder.latest("/ee_state").pose.pose.position
                        ahead = np.array([p.x, p.y + 0.08, p.z])
                        events.append((time.monotonic_ns(), add))
                        pub.publish(sphere_marker(ahead, add))
                        add = not add
                        system.recorder.spin(0.3)
                    elif traffic == "moving_ellipsoid":
                        t = now - (end - seconds)
                        centre = [0.55 + 0.12, -0.3 + 0.1 * t, 0.45]  # beside the path, 0.1 m/s along it
                        pub.publish(MarkerArray(markers=[marker(centre, scale=(0.08, 0.12, 0.06), ns="moving")]))
                        system.recorder.spin(0.02)
                    else:  # crowd
                        if now >= resend:
                            pub.publish(crowd())
                            resend = now + 0.5
                        system.recorder.spin(0.05)
                window_end = time.monotonic_ns()
                status = system.recorder.latest("/status")
                loop = {kv.key: kv.value for kv in status.values}
                ee_in_window = system.recorder.since("/ee_state", window_start) - system.recorder.since(
                    "/ee_state", window_end)
                setpoints = system.recorder.since("/setpoint", window_start) - system.recorder.since(
                    "/setpoint", window_end) if "/setpoint" in system.recorder.messages else None
                statuses = [(s, {kv.key: kv.value for kv in m.values}) for s, m in system.recorder.decoded("/status")]
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    window = (window_end - window_start) * 1e-9
    emit("loop", executor=executor, load=load, traffic=traffic, seconds=seconds,
         movement_rate_hz=float(loop["movement_rate_hz"]), configured_hz=float(loop["rate_hz"]),
         setpoints_per_s=None if setpoints is None else round(setpoints / window, 1),
         period_median_ms=float(loop["period_median_ms"]), period_p99_ms=float(loop["period_p99_ms"]),
         missed_ticks_per_movement=int(loop["missed_ticks"]), overruns=int(loop["overruns"]),
         movement_ticks=int(loop["movement_ticks"]), pauses=int(loop["pauses"]),
         active_obstacles=int(loop["active_obstacles"]), ee_state_hz=round(ee_in_window / window, 1))
    if traffic != "toggle":
        return
    # the controller publishes status in the tick that first uses a changed obstacle set, right after
    # that tick's setpoint: the status receive time bounds the obstacle -> setpoint latency from above
    changes = [(s, int(v["active_obstacles"])) for s, v in statuses]
    latencies = []
    for stamp, add in events:
        t_event = stamp * 1e-9
        hit = next((s for s, n in changes if s >= t_event and n == (1 if add else 0)), None)
        if hit is not None and hit - t_event < 0.25:
            latencies.append(hit - t_event)
    lat = np.array(latencies) * 1e3
    emit("obstacle_to_setpoint", executor=executor, load=load, events=len(events), detected=len(lat),
         median_ms=round(float(np.median(lat)), 2) if len(lat) else None,
         p99_ms=round(float(np.percentile(lat, 99)), 2) if len(lat) else None,
         max_ms=round(float(lat.max()), 2) if len(lat) else None, control_period_ms=1.0)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--quick", action="store_true", help="the events executor only")
    parser.add_argument("--traffic", choices=["toggle", "moving_ellipsoid", "crowd"], nargs="+",
                        default=["toggle", "moving_ellipsoid", "crowd"])
    args = parser.parse_args()
    executors = ("events",) if args.quick else ("events", "single")
    for traffic in args.traffic:
        for executor in (executors if traffic == "toggle" else ("events",)):
            for load in ("idle", "hog"):
                run(executor, args.seconds, load, traffic)


if __name__ == "__main__":
    main()
