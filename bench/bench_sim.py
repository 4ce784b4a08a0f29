"""Simulator real-time factor: physics + IK + computed torque at 1 kHz, the
core without ROS, and the iiwa_sim node's achieved ee_state rate (JSON lines)."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.sim.simulator import ArmSimulator

ROOT = Path(__file__).resolve().parent.parent


def core(seconds=3.0):
    sim = ArmSimulator()
    start = sim.state().ee_position
    n = int(seconds / sim.config.time_step)
    begin = time.perf_counter()
    for i in range(n):
        t = i * sim.config.time_step
        sim.command(start + [0.0, 0.15 * np.sin(2 * t), 0.0], [0.0, 0.3 * np.cos(2 * t), 0.0], stamp=sim.t)
        sim.step()
    wall = time.perf_counter() - begin
    sim.close()
    emit("sim_core_realtime_factor", physics_hz=1000, sim_seconds=seconds,
         realtime_factor=round(seconds / wall, 2), us_per_step=round(1e6 * wall / n, 1))


def node(seconds=5.0):
    import rclpy
    from nav_msgs.msg import Odometry
    domain = 100 + os.getpid() % 100
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    exe = os.path.join(os.path.dirname(sys.executable), "iiwa_sim")
    proc = subprocess.Popen([exe, "--ros-args", "--params-file", str(ROOT / "config" / "iiwa_sim.yaml")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    n = rclpy.create_node("bench_sim", context=context)
    stamps = []
    n.create_subscription(Odometry, "ee_state", lambda m: stamps.append(time.monotonic()), 100)
    ex = rclpy.executors.SingleThreadedExecutor(context=context)
    ex.add_node(n)
    end = time.monotonic() + 30
    while len(stamps) < 200 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    stamps.clear()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    proc.terminate()
    proc.wait()
    gaps = np.diff(stamps) * 1e3
    emit("sim_node_ee_state_rate", configured_hz=1000, achieved_hz=round(len(stamps) / seconds, 1),
         gap_median_ms=round(float(np.median(gaps)), 3), gap_p99_ms=round(float(np.percentile(gaps, 99)), 3))
    ex.shutdown()
    rclpy.shutdown(context=context)


if __name__ == "__main__":
    core()
    node()
