"""Simulator real-time factor: physics + IK + computed torque at 1 kHz, the
core without ROS; ``dmp-oa simulate``'s loop (controller + simulator) and where
its time goes; the iiwa_sim node's achieved ee_state rate and its CPU per
simulated second with the shipped YAML (JSON lines)."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.sim.simulator import ArmSimulator
from dmp_obstacle_avoidance.tools.system_run import ros_environment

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
         realtime_factor=round(seconds / wall, 2), us_per_step=round(1e6 * wall / n, 1), target=10.0)


def closed_loop(scenarios=("sphere_mid_motion", "box", "cylinder_around", "moving_obstacle", "two_obstacles")):
    """``dmp-oa simulate``'s loop (controller + simulator cores, simulated time), one scene at a
    time: simulated seconds per wall second, with whole-arm avoidance on and off."""
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    from dmp_obstacle_avoidance.control.config import POINT_ONLY
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
    from dmp_obstacle_avoidance.sim.simulator import SimConfig
    choice = build_coupling()
    scenes = [load_scene(scenario_path(name)) for name in scenarios]
    point_only = ControllerConfig(**POINT_ONLY)
    for label, sim_config, config in (("whole arm", SimConfig(), ControllerConfig()),
                                      ("point only", SimConfig(link_avoidance=LinkAvoidanceConfig(enabled=False)),
                                       point_only)):
        with ClosedLoop(sim_config) as loop:
            loop.run(scenes[0], choice.coupling, choice.dmp, config)  # kernels loaded, caches warm
            factors = {}
            for scene in scenes:
                begin = time.perf_counter()
                run = loop.run(scene, choice.coupling, choice.dmp, config)
                factors[scene.name] = round(run.t[-1] / (time.perf_counter() - begin), 2)
        emit("closed_loop_realtime_factor", configuration=label, scenes=len(scenes),
             realtime_factor_median=round(float(np.median(list(factors.values()))), 2),
             realtime_factor_min=min(factors.values()), per_scene=factors, target=10.0)


#: Where ``closed_loop``'s time goes (``breakdown``): label -> (module, class, method). The simulator's
#: step includes the IK's and the physics'; the rest of a step is the loop's own Python (obstacles,
#: recording, the judge's stream).
PARTS = {
    "controller_tick": ("dmp_obstacle_avoidance.control.controller", "ReactiveController", "tick"),
    "controller_joint_state_update": ("dmp_obstacle_avoidance.control.controller", "ReactiveController",
                                      "update_joint_state"),
    "controller_ee_state_update": ("dmp_obstacle_avoidance.control.controller", "ReactiveController",
                                   "update_measurement"),
    "simulator_step": ("dmp_obstacle_avoidance.sim.simulator", "ArmSimulator", "step"),
    "of_which_ik_step": ("dmp_obstacle_avoidance.arm.ik", "DifferentialIK", "step"),
    "of_which_physics_step": ("dmp_obstacle_avoidance.sim.physics", "PyBulletArm", "step"),
    "simulator_state": ("dmp_obstacle_avoidance.sim.simulator", "ArmSimulator", "state"),
    "recorded_ee_position": ("dmp_obstacle_avoidance.arm.kinematics", "ArmModel", "ee_position"),
    "judge_stream": ("dmp_obstacle_avoidance.closed_loop.judge", "ClearanceJudge", "add"),
}


def breakdown(scenario="cylinder_around"):
    """``closed_loop``'s step taken apart on one shipped scenario, whole-arm avoidance on: the
    microseconds per simulated millisecond of each part (``PARTS``; timed by wrapping each method,
    so the total reads a little above an unwrapped run's)."""
    import importlib
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    from dmp_obstacle_avoidance.control.config import ControllerConfig
    from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
    from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path
    spent = dict.fromkeys(PARTS, 0.0)
    originals = []
    for label, (module, cls, method) in PARTS.items():
        owner = getattr(importlib.import_module(module), cls)
        original = getattr(owner, method)
        originals.append((owner, method, original))

        def timed(*args, _original=original, _label=label, **kwargs):
            begin = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                spent[_label] += time.perf_counter() - begin
        setattr(owner, method, timed)
    try:
        choice = build_coupling()
        scene = load_scene(scenario_path(scenario))
        with ClosedLoop() as loop:
            loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())  # kernels loaded, caches warm
            for label in spent:
                spent[label] = 0.0
            begin = time.perf_counter()
            run = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())
            wall = time.perf_counter() - begin
    finally:
        for owner, method, original in originals:
            setattr(owner, method, original)
    steps = len(run.t)
    parts = {label: round(1e6 * seconds / steps, 1) for label, seconds in spent.items()}
    outer = ("controller_tick", "controller_joint_state_update", "controller_ee_state_update", "simulator_step",
             "simulator_state", "recorded_ee_position", "judge_stream")
    emit("closed_loop_breakdown", scenario=scenario, us_per_simulated_ms=round(1e6 * wall / steps, 1),
         realtime_factor=round(run.t[-1] / wall, 2), **{f"{k}_us": v for k, v in parts.items()},
         loop_itself_us=round(1e6 * wall / steps - sum(parts[k] for k in outer), 1),
         budget_at_target_us=100.0)


def _cpu_seconds(pid: int) -> float:
    """user + sys CPU time of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def node(seconds=10.0):
    """The iiwa_sim node with the shipped YAML, tracking a moving setpoint: its
    ee_state rate and its CPU (user + sys) per simulated second."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import Transform, Twist
    from nav_msgs.msg import Odometry
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    domain = 100 + os.getpid() % 100
    env = ros_environment(domain)   # as dmp-oa demo runs the nodes
    exe = os.path.join(os.path.dirname(sys.executable), "iiwa_sim")
    proc = subprocess.Popen([exe, "--ros-args", "--params-file", str(ROOT / "config" / "iiwa_sim.yaml")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    n = rclpy.create_node("bench_sim", context=context)
    stamps, sim_time, start = [], [0.0], [None]

    def on_ee(msg):
        stamps.append(time.monotonic())
        if start[0] is None:
            p = msg.pose.pose.position
            start[0] = np.array([p.x, p.y, p.z])

    def on_status(msg):
        sim_time[0] = float({kv.key: kv.value for kv in msg.values}["sim_time"])

    n.create_subscription(Odometry, "ee_state", on_ee, 100)
    n.create_subscription(DiagnosticStatus, "iiwa_sim/status", on_status, 10)
    pub = n.create_publisher(MultiDOFJointTrajectory, "setpoint", 10)
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = "world"
    point = MultiDOFJointTrajectoryPoint(transforms=[Transform()], velocities=[Twist()])
    point.transforms[0].rotation.w = 1.0
    msg.points = [point]
    ex = rclpy.executors.SingleThreadedExecutor(context=context)
    ex.add_node(n)

    def command(t):  # the arm tracks a sine at 500 Hz setpoints, as the controller would send
        y = start[0] + [0.0, 0.1 * np.sin(2 * t), 0.0]
        point.transforms[0].translation.x, point.transforms[0].translation.y, point.transforms[0].translation.z = y
        point.velocities[0].linear.y = 0.2 * np.cos(2 * t)
        pub.publish(msg)

    end = time.monotonic() + 60
    while (len(stamps) < 200 or sim_time[0] == 0.0) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    stamps.clear()
    cpu0, sim0, t0 = _cpu_seconds(proc.pid), sim_time[0], time.monotonic()
    next_command = t0
    while time.monotonic() < t0 + seconds:
        now = time.monotonic()
        if now >= next_command:
            command(now - t0)
            next_command = now + 0.002
        ex.spin_once(timeout_sec=0.001)
    cpu, sim_seconds = _cpu_seconds(proc.pid) - cpu0, sim_time[0] - sim0
    proc.terminate()
    proc.wait()
    gaps = np.diff(stamps) * 1e3
    emit("sim_node_ee_state_rate", configured_hz=250, achieved_hz=round(len(stamps) / seconds, 1),
         gap_median_ms=round(float(np.median(gaps)), 3), gap_p99_ms=round(float(np.percentile(gaps, 99)), 3))
    emit("sim_node_cpu", wall_seconds=seconds, sim_seconds=round(sim_seconds, 3),
         cpu_seconds=round(cpu, 3), cpu_per_sim_second=round(cpu / max(sim_seconds, 1e-9), 3), target=0.35,
         yaml="config/iiwa_sim.yaml")
    ex.shutdown()
    rclpy.shutdown(context=context)


if __name__ == "__main__":
    core()
    closed_loop()
    breakdown()
    node()
