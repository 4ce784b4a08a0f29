"""Unroll a scene through the controller the node runs: ``ReactiveController.tick``
at a fixed rate with a perfect tracker (the measured state is the setpoint),
the same defaults, limits, inflation, coupling safety and collision barrier.

This is the one offline unroll of the product: ``dmp-oa rollout``,
``bench/bench_avoidance.py`` and the tests use it, so their figures are the
node's. Obstacles appear and vanish on the scene's timeline; moving ones are
re-sent at ``obstacle_rate_hz`` (as ``obstacle_scenario`` does) with their
velocity, which the coupling and the barrier use between updates.

With ``arm_rows`` on, the perfect tracker has an arm: the IK layer
(``arm.tracker.KinematicArm``, the simulator's, with its null-space link
avoidance) follows the setpoints every tick, and its joint positions are the
joint states the controller measures, at ``joint_state_rate_hz`` (250 Hz, as
the simulator's closed loop feeds them). The point is judged; the arm is
modelled.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q
from dmp_obstacle_avoidance.arm.tracker import KinematicArm
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.geometry.scenes import Scene


@dataclass
class Rollout:
    t: np.ndarray              # (T,) s from the movement's start; row 0 is the start
    y: np.ndarray              # (T, 3) setpoint positions
    yd: np.ndarray             # (T, 3)
    ydd: np.ndarray            # (T, 3)
    coupling: np.ndarray       # (T, 3) C_t of each tick
    limit_flags: np.ndarray    # (T,) LimitFlag bits of each tick
    reached_at: float          # s: when the movement settled at its goal (inf: it did not)
    limit_counts: dict = field(default_factory=dict)
    time_scale: Optional[np.ndarray] = None  # (T,) the DMP's tau multiplier after each tick (barrier_slowdown)
    q: Optional[np.ndarray] = None           # (T, nq) the modelled arm's joint positions (arm_rows on)


def rollout_scene(scene: Scene, coupling=None, dmp=None, config: Optional[ControllerConfig] = None,
                  rate_hz: float = 1000.0, settle: Optional[float] = None,
                  obstacle_rate_hz: float = 50.0, joint_state_rate_hz: float = 250.0) -> Rollout:
    """Run one movement from ``scene.start`` to ``scene.goal`` (tau = its duration).

    ``coupling``/``dmp`` as ``ReactiveController`` takes them (``None``: its
    defaults); ``config`` defaults to the shipped ``ControllerConfig``, with
    ``movement_duration`` set to the scene's. The run ends when the movement
    has settled at its goal or ``settle`` s (default ``1 + duration / 2``)
    after its nominal end."""
    config = ControllerConfig(**{k: v for k, v in vars(config or ControllerConfig()).items()
                                 if not k.startswith("_")})
    config.movement_duration = float(scene.duration)
    controller = ReactiveController(dmp=dmp, coupling=coupling, config=config)
    dt = 1.0 / rate_hz
    settle = 1.0 + 0.5 * scene.duration if settle is None else float(settle)
    n_max = int(round((scene.duration + settle) * rate_hz))
    resend = max(1, int(round(rate_hz / obstacle_rate_hz)))
    joint_state_every = max(1, int(round(rate_hz / joint_state_rate_hz)))  # as the simulator publishes them
    start = np.asarray(scene.start, float)
    controller.update_measurement(start, np.zeros(3), 0.0)
    arm = modelled_arm(controller.measured_arm) if controller.measured_arm is not None else None
    if arm is not None:
        arm.set_obstacles({})
        arm.place_at(start, dt)
        names = arm.arm.joint_names
        controller.update_joint_state(names, arm.q, 0.0)
    controller.set_goal(scene.goal, force=True)
    t, y, yd, ydd, ct, flags, scale = [0.0], [start], [np.zeros(3)], [np.zeros(3)], [np.zeros(3)], [0], [1.0]
    q = [arm.q.copy()] if arm is not None else None
    present = {}
    reached = np.inf
    for i in range(1, n_max + 1):
        now = i * dt
        changed = False
        for k, timed in enumerate(scene.obstacles):
            ob = timed.at(now)
            if ob is None:
                if present.pop(k, None) is not None:
                    controller.delete_obstacle(("scene", k))
                    changed = True
            elif k not in present or (np.any(ob.velocity) and i % resend == 0):
                controller.upsert_obstacle(("scene", k), ob, now)
                present[k] = ob
                changed = True
        sp = controller.tick(now, dt)
        controller.update_measurement(sp.position, sp.velocity, now)
        if arm is not None:
            if changed:  # the IK's links see what the controller does
                arm.set_obstacles(dict(present))
            arm.step(sp.position, sp.velocity, dt)
            if i % joint_state_every == 0:
                controller.update_joint_state(names, arm.q, now)
            q.append(arm.q.copy())
        t.append(now)
        y.append(sp.position)
        yd.append(sp.velocity)
        ydd.append(sp.acceleration)
        ct.append(sp.coupling)
        flags.append(sp.limit_flags)
        scale.append(controller.state.time_scale if controller.state is not None else 1.0)
        if controller.mode is Mode.HOLDING and controller.reason is Reason.GOAL_REACHED:
            reached = now
            break
    return Rollout(np.array(t), np.array(y), np.array(yd), np.array(ydd), np.array(ct), np.array(flags),
                   reached, dict(controller.limit_counts), np.array(scale), None if q is None else np.array(q))


_ARMS = {}


def modelled_arm(measured) -> KinematicArm:
    """The IK layer (``arm.tracker.KinematicArm``) for a controller's measured arm: one per arm
    model and process (its capsules are fitted once); each use re-places it (``place_at``)."""
    arm = _ARMS.get(id(measured.arm))
    if arm is None or arm.arm is not measured.arm:
        q_init = DEFAULT_Q if measured.arm.nq == len(DEFAULT_Q) else 0.5 * (measured.arm.lower + measured.arm.upper)
        arm = _ARMS[id(measured.arm)] = KinematicArm(measured.arm, q_init)
    return arm
