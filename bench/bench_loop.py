"""The whole system's loop (JSON lines): iiwa_sim, dmp_controller and
obstacle_scenario as processes, plus this recorder, on this machine.

* ``loop``: the controller's 1 kHz timer (period median / p99, missed ticks,
  achieved rate, from its status), the sim's ee_state rate, per executor.
* ``obstacle_to_setpoint``: latency from publishing an obstacle (a sphere
  8 cm ahead of the moving end effector, added and deleted every 0.3 s) to
  the controller tick that first computes a setpoint with it (its status,
  published right after that setpoint; receive times, one clock), next to
  the 1 ms control period it is bounded below by.

Run: ``.venv/bin/python bench/bench_loop.py [--seconds 8]``.
"""
import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.ros.demo_run import DemoSystem

SCENE = """description: bench -- a slow reach, obstacles come from the bench
start: [0.55, -0.30, 0.45]
goal: [0.55, 0.30, 0.45]
duration: {duration}
obstacles: []
"""


def sphere_marker(position, add: bool):
    from visualization_msgs.msg import Marker, MarkerArray
    m = Marker()
    m.header.frame_id = "world"
    m.ns, m.id = "bench", 0
    m.action = Marker.ADD if add else Marker.DELETE
    m.type = Marker.SPHERE
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, position)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.06
    m.color.r = m.color.a = 1.0
    return MarkerArray(markers=[m])


def run(executor: str, seconds: float):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray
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
            while time.monotonic() < end:
                p = system.recorder.latest("/ee_state").pose.pose.position
                ahead = np.array([p.x, p.y + 0.08, p.z])
                events.append((time.monotonic_ns(), add))
                pub.publish(sphere_marker(ahead, add))
                add = not add
                system.recorder.spin(0.3)
            window_end = time.monotonic_ns()
            status = system.recorder.latest("/status")
            loop = {kv.key: kv.value for kv in status.values}
            ee_in_window = system.recorder.since("/ee_state", window_start) - system.recorder.since("/ee_state",
                                                                                                    window_end)
            statuses = [(s, {kv.key: kv.value for kv in m.values}) for s, m in system.recorder.decoded("/status")]
    emit("loop", executor=executor, seconds=seconds, rate_hz=float(loop["achieved_rate_hz"]),
         period_median_ms=float(loop["period_median_ms"]), period_p99_ms=float(loop["period_p99_ms"]),
         missed_ticks=int(loop["missed_ticks"]), overruns=int(loop["overruns"]), ticks=int(loop["ticks"]),
         ee_state_hz=round(ee_in_window / ((window_end - window_start) * 1e-9), 1))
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
    emit("obstacle_to_setpoint", executor=executor, events=len(events), detected=len(lat),
         median_ms=round(float(np.median(lat)), 2) if len(lat) else None,
         p99_ms=round(float(np.percentile(lat, 99)), 2) if len(lat) else None,
         max_ms=round(float(lat.max()), 2) if len(lat) else None, control_period_ms=1.0)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    for executor in ("events", "single"):
        run(executor, args.seconds)


if __name__ == "__main__":
    main()
