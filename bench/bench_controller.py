"""ReactiveController.tick with the 615-regressor model (1 / 3 / 10 obstacles),
the cost of an obstacle update (marker -> registry -> packed arrays -> the next
tick) with 1 and 200 obstacles, a fresh ellipsoid's first distance, the tick in a crowd of near
obstacles (up to the obstacle budget and far beyond it), and the
dmp_controller node's 1 kHz loop period statistics during a movement (JSON lines)."""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _common import emit, stats, ticker, time_call

from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Sphere
from dmp_obstacle_avoidance.tools.system_run import ros_environment

ROOT = Path(__file__).resolve().parent.parent


def core():
    basis = FeatureBasis.default()
    weights = np.random.default_rng(0).normal(scale=1e-3, size=(3, basis.n_regressors))
    model = CouplingModel(basis, weights, safety=CouplingSafety(max_norm=100.0, project_orthogonal=True))
    kinds = [lambda c: Sphere(c, 0.05), lambda c: Box(c, [0.1, 0.1, 0.1]),
             lambda c: Cylinder(c, 0.04, 0.3), lambda c: Ellipsoid(c, [0.08, 0.05, 0.06])]
    for n in (0, 1, 3, 10):
        c = ReactiveController(coupling=model, config=ControllerConfig(movement_duration=1000.0))
        c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
        for i in range(n):
            c.upsert_obstacle(i, kinds[i % 4](np.array([0.3 + 0.05 * i, 0.4, 0.8])), 0.0)
        c.set_goal([0.5, 0.3, 0.5])
        tick = ticker(c)

        emit("controller_tick", obstacles=n, n_regressors=basis.n_regressors, **stats(time_call(tick, 3000)))
    barrier_cost()


def barrier_cost():
    """The collision barrier's share of the compiled tick: the shipped coupling, obstacles next to
    the path (the barrier binds part of the time), barrier on against off, same ticks."""
    choice = build_coupling()
    for n in (1, 10):
        for barrier in (False, True):
            c = ReactiveController(dmp=choice.dmp, coupling=choice.coupling,
                                   config=ControllerConfig(movement_duration=1000.0, barrier=barrier))
            c.warm_up()
            c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
            c.set_goal([0.5, 0.3, 0.5])
            for i in range(n):
                centre = [0.5, -0.25 + 0.01 * i, 0.5 + 0.02 * i]
                c.upsert_obstacle(("o", i), Sphere(centre, 0.03) if i % 2 == 0 else Box(centre, [0.05] * 3), 0.0)
            tick = ticker(c)

            emit("controller_tick_barrier", obstacles=n, barrier=barrier, **stats(time_call(tick, 3500, warmup=500)),
                 barrier_ticks=c.limit_counts.get("barrier", 0))


def obstacle_update():
    """An ellipsoid that moves (a new pose per update, as a 50 Hz stream sends it), with
    0 or 199 other obstacles half a metre away: the upsert plus the tick after it."""
    dmp, model = build_coupling()[:2]  # the node's default: the learnt model (all four shapes)
    for others in (0, 199):
        c = ReactiveController(dmp=dmp, coupling=model, config=ControllerConfig(movement_duration=1000.0))
        c.warm_up()
        c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
        rng = np.random.default_rng(1)
        for i in range(others):
            c.upsert_obstacle(("crowd", i), Sphere([0.5, rng.uniform(-0.3, 0.3), 1.0], 0.015), 0.0)
        c.set_goal([0.5, 0.3, 0.5])
        clock = {"t": 0.0, "i": 0}

        def update_and_tick():
            clock["t"] += 0.001
            clock["i"] += 1
            c.upsert_obstacle("moving", Ellipsoid([0.55, -0.2 + 1e-4 * clock["i"], 0.5], [0.04, 0.06, 0.03]),
                              clock["t"])
            sp = c.tick(clock["t"], 0.001)
            c.update_measurement(sp.position, sp.velocity, clock["t"])

        def tick_only():
            clock["t"] += 0.001
            sp = c.tick(clock["t"], 0.001)
            c.update_measurement(sp.position, sp.velocity, clock["t"])

        emit("obstacle_update", obstacles=others + 1, what="ellipsoid moved + next tick",
             **stats(time_call(update_and_tick, 1000)), control_period_us=1000)
        emit("obstacle_update", obstacles=others + 1, what="tick alone", **stats(time_call(tick_only, 1000)))
    fresh = []
    for i in range(200):
        ob = Ellipsoid([0.5, 0.0, 0.5], [0.03 + 1e-4 * i, 0.06, 0.045])
        start = time.perf_counter()
        ob.signed_distance(np.array([0.6, 0.1, 0.55]))
        fresh.append((time.perf_counter() - start) * 1e6)
    emit("ellipsoid_first_distance", implementation="numpy reference (safeguarded Newton)", **stats(np.array(fresh)))


def crowd(obstacles=(1, 4, 8, 16, 1000)):
    """The worst case for the tick's cost: every obstacle a small sphere within the influence radius
    and the barrier's reach of the moving point, the shipped controller (learnt model, barrier, arm
    points, ``obstacle_budget``). Up to the budget every one is considered; beyond it the tick
    brakes (``obstacles_over_budget``), so its cost stays bounded whatever the set."""
    choice = build_coupling()
    for n in obstacles:
        c = ReactiveController(dmp=choice.dmp, coupling=choice.coupling,
                               config=ControllerConfig(movement_duration=1000.0))
        c.warm_up()
        rng = np.random.default_rng(2)
        c.update_measurement([0.5, -0.3, 0.5], None, 0.0)
        for i in range(n):
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            c.upsert_obstacle(("crowd", i), Sphere(np.array([0.5, -0.2, 0.5]) + rng.uniform(0.12, 0.3) * direction,
                                                   0.01), 0.0)
        c.set_goal([0.5, 0.3, 0.5])
        tick = ticker(c)

        emit("controller_tick_crowd", obstacles=n, budget=c.config.obstacle_budget,
             **stats(time_call(tick, 2000, warmup=200)), considered=len(c.obstacle_layout().considered),
             over_budget=c.over_budget, mode=str(c.mode), barrier_ticks=c.limit_counts.get("barrier", 0))


def node(seconds=5.0, executor="single"):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Odometry
    domain = 150 + os.getpid() % 80
    env = ros_environment(domain)   # as dmp-oa demo runs the nodes
    exe = os.path.join(os.path.dirname(sys.executable), "dmp_controller")
    proc = subprocess.Popen([exe, "--ros-args", "--params-file", str(ROOT / "config" / "controller.yaml"),
                             "-p", f"executor:={executor}", "-p", "movement_duration:=60.0"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    n = rclpy.create_node("bench_controller", context=context)
    statuses = []
    n.create_subscription(DiagnosticStatus, "status", statuses.append, 10)
    pub = n.create_publisher(Odometry, "ee_state", 10)
    msg = Odometry()
    msg.header.frame_id = "world"
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = 0.5, -0.3, 0.5
    n.create_timer(0.002, lambda: pub.publish(msg))
    from geometry_msgs.msg import PoseStamped
    goal_pub = n.create_publisher(PoseStamped, "goal", 10)
    goal = PoseStamped()
    goal.header.frame_id = "world"
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = 0.5, 0.3, 0.5
    ex = rclpy.executors.SingleThreadedExecutor(context=context)
    ex.add_node(n)
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not (statuses and goal_pub.get_subscription_count()):
        ex.spin_once(timeout_sec=0.01)
    goal_pub.publish(goal)  # a 60 s movement: the loop figures are the movement's
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    proc.terminate()
    proc.wait()
    values = {kv.key: kv.value for kv in statuses[-1].values}
    emit("controller_node_loop", executor=executor, rate_hz=float(values["rate_hz"]),
         achieved_rate_hz=float(values["achieved_rate_hz"]), movement_rate_hz=float(values["movement_rate_hz"]),
         mode=values["mode"], backend=values["backend"],
         period_median_ms=float(values["period_median_ms"]), period_p99_ms=float(values["period_p99_ms"]),
         missed_ticks=int(values["missed_ticks"]), overruns=int(values["overruns"]), ticks=int(values["ticks"]))
    ex.shutdown()
    rclpy.shutdown(context=context)


if __name__ == "__main__":
    core()
    obstacle_update()
    crowd()
    node(executor="single")
    node(executor="events")
