"""Unroll a scene through the controller the node runs: ``ReactiveController.tick``
at a fixed rate with a perfect tracker (the measured state is the setpoint),
the same defaults, limits, inflation, coupling safety and collision barrier.

This is the one offline unroll of the product: ``dmp-oa rollout``,
``bench/bench_avoidance.py`` and the tests use it, so their figures are the
node's. Obstacles appear and vanish on the scene's timeline; moving ones are
re-sent at ``obstacle_rate_hz`` (as ``obstacle_scenario`` does) with their
velocity, which the coupling and the barrier use between updates.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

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


def rollout_scene(scene: Scene, coupling=None, dmp=None, config: Optional[ControllerConfig] = None,
                  rate_hz: float = 1000.0, settle: Optional[float] = None,
                  obstacle_rate_hz: float = 50.0) -> Rollout:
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
    start = np.asarray(scene.start, float)
    controller.update_measurement(start, np.zeros(3), 0.0)
    controller.set_goal(scene.goal, force=True)
    t, y, yd, ydd, ct, flags, scale = [0.0], [start], [np.zeros(3)], [np.zeros(3)], [np.zeros(3)], [0], [1.0]
    present = {}
    reached = np.inf
    for i in range(1, n_max + 1):
        now = i * dt
        for k, timed in enumerate(scene.obstacles):
            ob = timed.at(now)
            if ob is None:
                if present.pop(k, None) is not None:
                    controller.delete_obstacle(("scene", k))
            elif k not in present or (np.any(ob.velocity) and i % resend == 0):
                controller.upsert_obstacle(("scene", k), ob, now)
                present[k] = ob
        sp = controller.tick(now, dt)
        controller.update_measurement(sp.position, sp.velocity, now)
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
                   reached, dict(controller.limit_counts), np.array(scale))
