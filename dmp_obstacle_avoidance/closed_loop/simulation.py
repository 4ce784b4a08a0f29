"""The closed loop without ROS: the ``ReactiveController`` and the
``ArmSimulator`` cores together in simulated time, faster than real time.

Each 1 ms physics step the simulator tracks the last setpoint (differential
IK, computed torque, PyBullet); the controller ticks at its own rate on the
end-effector and joint states the simulator would publish (position,
velocity and orientation, and the joint positions, at ``state_rate_hz``, as
the node receives ``ee_state`` and ``joint_states``); the
controller learns of obstacles at ``obstacle_rate_hz`` (the scenario node's
marker rate) while the physics world holds their exact pose every step. The
run is judged on the arm, not a point: every millisecond the clearance of any
link to any obstacle and the contact count.

``physics_batches`` replays how the ``iiwa_sim`` node exchanges messages on a
busy machine: it steps the physics in batches, so the setpoints reach the
physics, and the states the controller, only between batches; ``tick_gaps``
replays a late controller, whose ticks come at irregular intervals.

``dmp-oa simulate`` and ``bench/bench_avoidance.py --sim`` use this path.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.closed_loop.judge import ClearanceJudge
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.geometry.scenes import Scene
from dmp_obstacle_avoidance.sim.simulator import ArmSimulator, SimConfig

CSV_COLUMNS = ("t", "x", "y", "z", "q1", "q2", "q3", "q4", "q5", "q6", "q7", "clearance", "contacts")


@dataclass
class SimulatedRun:
    name: str
    t: np.ndarray              # (T,) s from the movement's start, one row per physics step
    y: np.ndarray              # (T, 3) the controlled point (the simulator's end effector)
    q: np.ndarray              # (T, 7) joint positions, URDF joint order
    clearance: np.ndarray      # (T,) m, the arm's minimum distance to any obstacle (inf: none present)
    contacts: np.ndarray       # (T,) contact points between the arm and an obstacle
    setpoint: np.ndarray       # (T, 3) the controller's last setpoint
    setpoint_acceleration: np.ndarray  # (T, 3) its acceleration
    goal: np.ndarray
    reached_at: float          # s: when the controller settled at its goal (inf: never)
    closest_link: str          # the link that came closest to an obstacle ("" without obstacles)
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    limit_counts: dict = field(default_factory=dict)
    judge_process: bool = False    # the clearance was measured by closed_loop.judge

    @property
    def min_clearance(self) -> float:
        return float(self.clearance.min()) if len(self.clearance) else float("inf")

    @property
    def peak_measured_acceleration(self) -> float:
        """The measured end effector's peak acceleration (m/s^2): the second derivative of its
        1 kHz positions by a Savitzky-Golay filter (21 ms window, cubic), which keeps the motion
        and drops the millimetre-scale chatter of the physics' contacts and the tracking."""
        if len(self.y) < 21:
            return 0.0
        from scipy.signal import savgol_filter
        dt = float(self.t[1] - self.t[0])
        acceleration = savgol_filter(self.y, 21, 3, deriv=2, delta=dt, axis=0)
        return float(np.linalg.norm(acceleration, axis=1).max())

    @property
    def contact_link(self) -> str:
        """The link that touched an obstacle ("" without contact): the closest one then."""
        return self.closest_link if self.contact else ""

    @property
    def goal_error(self) -> float:
        return float(np.linalg.norm(self.y[-1] - self.goal))

    @property
    def contact(self) -> bool:
        return bool(self.contacts.max(initial=0) > 0 or self.min_clearance < 0.0)

    @property
    def success(self) -> bool:
        """No contact of any link and the end effector within 1 cm of the goal."""
        return not self.contact and self.goal_error < 0.01

    @property
    def joint_limits_kept(self) -> bool:
        return bool(np.all(self.q >= self.joint_lower - 1e-6) and np.all(self.q <= self.joint_upper + 1e-6))

    def write_csv(self, path) -> Path:
        path = Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(CSV_COLUMNS)
            for i in range(len(self.t)):
                writer.writerow([f"{self.t[i]:.3f}", *(f"{v:.6f}" for v in self.y[i]),
                                 *(f"{v:.6f}" for v in self.q[i]),
                                 f"{self.clearance[i]:.6f}" if np.isfinite(self.clearance[i]) else "inf",
                                 int(self.contacts[i])])
        return path


class ClosedLoop:
    """One simulator reused across scenes (PyBullet start-up and the dynamics
    check cost more than a short scene)."""

    def __init__(self, sim_config: Optional[SimConfig] = None, judge_process: bool = True):
        self.sim_config = sim_config or SimConfig()
        self.simulator = ArmSimulator(self.sim_config)
        # the exact clearance in a second process (closed_loop.judge), else in the loop itself
        self.judge = ClearanceJudge(self.sim_config.q_init, self.sim_config.time_step) if judge_process else None

    def close(self):
        if self.judge is not None:
            self.judge.close()
        self.simulator.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, scene: Scene, coupling=None, dmp=None, config: Optional[ControllerConfig] = None,
            controller_rate_hz: float = 1000.0, state_rate_hz: float = 250.0, obstacle_rate_hz: float = 50.0,
            settle: Optional[float] = None, hold_after: float = 0.3,
            clearance_max_distance: float = 0.2,
            physics_batches: Optional[Sequence[int]] = None,
            tick_gaps: Optional[Sequence[int]] = None) -> SimulatedRun:
        """Place the arm at ``scene.start`` at rest, send ``scene.goal`` and run
        until the controller has settled there plus ``hold_after`` s (the arm
        catches up), or ``settle`` s (default ``1 + duration / 2``) past the
        movement's nominal end.

        ``physics_batches`` (physics steps each, cycled): the simulator takes the latest setpoint,
        and the controller the simulator's state, only at the start of each batch (``iiwa_sim``
        behind real time on a busy machine); ``None``: at every step and at ``state_rate_hz``.
        ``tick_gaps`` (physics steps each, cycled; instead of ``controller_rate_hz``): the intervals
        between the controller's ticks, each integrating the time since the last, as the node's
        timer does when it is late."""
        sim = self.simulator
        dt = sim.config.time_step
        config = ControllerConfig(**{k: v for k, v in vars(config or ControllerConfig()).items()
                                     if not k.startswith("_")})
        config.movement_duration = float(scene.duration)
        controller = ReactiveController(dmp=dmp, coupling=coupling, config=config)
        sim.set_obstacles({})
        sim.place_at(scene.start)
        sim.t = 0.0
        settle = 1.0 + 0.5 * scene.duration if settle is None else float(settle)
        n_max = int(round((scene.duration + settle) / dt))
        tick_every = max(1, int(round(1.0 / (controller_rate_hz * dt))))
        state_every = max(1, int(round(1.0 / (state_rate_hz * dt))))
        resend = max(1, int(round(1.0 / (obstacle_rate_hz * dt))))

        joint_names = sim.arm.joint_names

        def feed(now):
            state = sim.state()
            controller.update_measurement(state.ee_position, state.ee_velocity, now,
                                          orientation=state.ee_orientation)
            controller.update_joint_state(joint_names, state.q, now)

        feed(0.0)
        controller.set_goal(scene.goal, force=True)
        rows_t, rows_y, rows_q, rows_c, rows_n, rows_sp, rows_a = [], [], [], [], [], [], []
        judge = self.judge
        if judge is not None:
            judge.begin(scene, clearance_max_distance)
        present, world = {}, {}
        reached, stop_at = np.inf, n_max
        closest, closest_link = np.inf, ""
        setpoint, acceleration = np.asarray(scene.start, float), np.zeros(3)
        batches = None if physics_batches is None else [max(1, int(n)) for n in physics_batches]
        next_batch, batch, pending = 0, 0, None
        gaps = None if tick_gaps is None else [max(1, int(n)) for n in tick_gaps]
        next_tick, last_tick, gap = 0, -gaps[0] if gaps else 0, 0  # the first tick integrates one interval
        for i in range(n_max + 1):
            now = i * dt
            changed = False
            for k, timed in enumerate(scene.obstacles):
                ob = timed.at(now)
                if ob is None:
                    if world.pop(k, None) is not None:
                        changed = True
                    if present.pop(k, None) is not None:
                        controller.delete_obstacle(("scene", k))
                    continue
                if world.get(k) is not ob:
                    world[k], changed = ob, True
                if k not in present or (timed.moving and i % resend == 0):
                    controller.upsert_obstacle(("scene", k), ob, now)
                    present[k] = ob
            if changed:
                sim.set_obstacles({("scene", k): ob for k, ob in world.items()})
            if batches is None:
                if i % state_every == 0 and i > 0:
                    feed(now)
            elif i == next_batch:
                if i > 0:
                    feed(now)
                if pending is not None:
                    sim.command(pending.position, pending.velocity, stamp=now)
                    pending = None
                next_batch, batch = i + batches[batch % len(batches)], batch + 1
            if gaps is None:
                due, interval = i % tick_every == 0, tick_every
            else:
                due, interval = i == next_tick, i - last_tick
            if due:
                sp = controller.tick(now, dt * interval)
                if gaps is not None:
                    last_tick, next_tick, gap = i, i + gaps[gap % len(gaps)], gap + 1
                if sp is not None:
                    setpoint, acceleration = sp.position, sp.acceleration
                    if batches is None:
                        sim.command(sp.position, sp.velocity, stamp=now)
                    else:
                        pending = sp
                if reached == np.inf and controller.mode is Mode.HOLDING and controller.reason is Reason.GOAL_REACHED:
                    reached = now
                    stop_at = min(n_max, i + int(round(hold_after / dt)))
            q = sim.world.joint_state()[0]
            if judge is not None:
                judge.add(now, q)
                contacts = sim.world.contacts()
                distance = np.nan  # filled in from the judge
            else:
                distance, contacts, link = sim.world.closest_link(clearance_max_distance)
                if distance < closest:
                    closest, closest_link = distance, link
            rows_t.append(now)
            rows_y.append(sim.arm.ee_position(q))
            rows_q.append(q.copy())
            rows_c.append(distance)
            rows_n.append(contacts)
            rows_sp.append(setpoint)
            rows_a.append(acceleration)
            if i >= stop_at:
                break
            sim.step(now)
        if judge is not None:
            rows_c, link_index = judge.results()
            if np.any(np.isfinite(rows_c)):
                k = int(np.argmin(rows_c))
                if link_index[k] >= 0 and rows_c[k] < clearance_max_distance:
                    closest_link = sim.world.link_names[link_index[k]]
        return SimulatedRun(scene.name, np.array(rows_t), np.array(rows_y), np.array(rows_q), np.array(rows_c),
                            np.array(rows_n), np.array(rows_sp), np.array(rows_a), np.asarray(scene.goal, float),
                            reached,
                            closest_link, sim.arm.lower.copy(), sim.arm.upper.copy(), dict(controller.limit_counts),
                            judge is not None)


def simulate_scene(scene: Scene, coupling=None, dmp=None, config: Optional[ControllerConfig] = None,
                   sim_config: Optional[SimConfig] = None, **options) -> SimulatedRun:
    """One scene in a fresh simulator (``ClosedLoop`` reuses one across scenes)."""
    with ClosedLoop(sim_config) as loop:
        return loop.run(scene, coupling, dmp, config, **options)
