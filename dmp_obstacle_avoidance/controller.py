"""The reactive controller: one DMP step with the obstacle coupling term per
control tick, wrapped in a small state machine and safety limits.

Pure numpy; the ``dmp_controller`` node converts messages and calls ``tick``.

Modes: ``waiting`` (no end-effector state yet), ``holding`` (at rest at the
held position: before any goal, after a movement, after a stop), ``moving``
(DMP running), ``stopping`` (decelerating at ``max_acceleration``; after
``stop()``, or while the end-effector state is stale).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Hashable, Optional

import numpy as np

from .coupling import CouplingModel, CouplingSafety
from .dmp import DMP
from .obstacle_registry import ObstacleRegistry
from .obstacles import Obstacle


#: Hand-tuned eq. 5.1b gains for 2 s movements; C_t acts as C_t / tau^2 on the
#: acceleration, so slower movements need larger gains for the same detour.
DEFAULT_GAMMA = (4000.0, 4000.0, 40.0)


@dataclass
class ControllerConfig:
    movement_duration: float = 2.0      # s: tau of a new movement
    default_goal: list = field(default_factory=lambda: [0.5, 0.3, 0.5])
    max_velocity: float = 1.0           # m/s
    max_acceleration: float = 10.0      # m/s^2
    workspace_min: list = field(default_factory=lambda: [-0.9, -0.9, 0.05])
    workspace_max: list = field(default_factory=lambda: [0.9, 0.9, 1.2])
    ee_timeout: float = 0.03            # s: older measured state -> stop and hold
    obstacle_timeout: float = 0.0       # s: 0 = obstacles stay until deleted
    feature_source: str = "dmp"         # dmp | measured
    phase_stop_gain: float = 0.0        # alpha_phase of eq. 3.2 (needs measured feedback)
    goal_tolerance: float = 0.002       # m: movement done when this close and slow
    settle_speed: float = 0.005         # m/s
    max_dt: float = 0.02                # s: a longer gap between ticks is integrated as this
    obstacle_inflation: float = 0.0     # m: obstacles grown by the tool's radius (the coupling avoids a point)
    retarget_radius: float = 0.1        # m: a new goal this close retargets the running movement

    def validate(self) -> "ControllerConfig":
        for name in ("movement_duration", "max_velocity", "max_acceleration", "ee_timeout", "max_dt",
                     "goal_tolerance", "settle_speed"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
            setattr(self, name, value)
        for name in ("obstacle_timeout", "phase_stop_gain", "obstacle_inflation", "retarget_radius"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
            setattr(self, name, value)
        lo, hi = np.asarray(self.workspace_min, float), np.asarray(self.workspace_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ValueError("workspace_min must be below workspace_max on every axis")
        goal = np.asarray(self.default_goal, float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError("default_goal must be 3 finite numbers")
        if self.feature_source not in ("dmp", "measured"):
            raise ValueError(f"feature_source must be 'dmp' or 'measured', got {self.feature_source!r}")
        return self


@dataclass
class Setpoint:
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    phase: float
    status: str
    coupling: np.ndarray
    limits: tuple = ()


class ReactiveController:
    """DMP + coupling model + obstacle registry + measured end-effector state."""

    def __init__(self, dmp: Optional[DMP] = None, coupling: Optional[CouplingModel] = None,
                 config: Optional[ControllerConfig] = None):
        self.config = (config or ControllerConfig()).validate()
        self.dmp = dmp if dmp is not None else DMP.minimum_jerk(1.0)
        self.coupling = coupling if coupling is not None else CouplingModel.hand_tuned(
            gamma=DEFAULT_GAMMA, safety=CouplingSafety(max_norm=100.0, project_orthogonal=True))
        self.registry = ObstacleRegistry(timeout=self.config.obstacle_timeout, estimate_velocity=True)
        self._obstacles = []
        self._obstacles_version = -1
        self._inflation = self.config.obstacle_inflation
        self.mode = "waiting"
        self.reason = "no end-effector state yet"
        self.state = None               # DMPState of the running movement
        self.goal = None
        self.measured_position = None
        self.measured_velocity = np.zeros(3)
        self.measured_time = -math.inf
        self.hold_position = None
        self.position = None            # last commanded setpoint
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self._resume_goal = None        # goal to resume once a stale feed recovers
        self.last_coupling = np.zeros(3)
        self.limit_counts = {}
        self._zero = np.zeros(3)

    # ------------------------------------------------------------- inputs
    def update_measurement(self, position, velocity, stamp: float) -> Optional[str]:
        """The arm's measured end-effector state; refused (reason) if not finite
        or older than the last one accepted."""
        position = np.asarray(position, float)
        velocity = np.zeros(3) if velocity is None else np.asarray(velocity, float)
        if position.shape != (3,) or not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity))):
            return "end-effector state is not finite"
        if stamp < self.measured_time:
            return "end-effector state is older than the last one (out of order)"
        self.measured_position, self.measured_velocity, self.measured_time = position, velocity, float(stamp)
        return None

    def set_goal(self, goal, now: float, force: bool = False) -> Optional[str]:
        """Move to ``goal``. A goal equal to the current one is ignored (a
        publisher's heartbeat; after ``stop`` it does not restart the arm)
        unless ``force``."""
        goal = np.asarray(goal, float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            return "goal is not finite"
        lo, hi = np.asarray(self.config.workspace_min), np.asarray(self.config.workspace_max)
        if np.any(goal < lo) or np.any(goal > hi):
            return f"goal {np.round(goal, 3).tolist()} is outside the workspace box"
        if not force and self.goal is not None and np.allclose(goal, self.goal, rtol=0.0, atol=1e-9) \
                and self.mode in ("moving", "holding", "waiting"):
            return None  # a repeated goal (e.g. a publisher's heartbeat) changes nothing
        previous, self.goal = self.goal, goal
        nearby = previous is not None and float(np.linalg.norm(goal - previous)) <= self.config.retarget_radius
        if self.mode == "moving" and self.state is not None and self.state.t < self.state.tau and nearby:
            self.dmp.retarget(self.state, goal)  # smooth: through the goal filter
        elif self.mode == "moving" and self.state is not None:
            # A far goal, or a movement whose phase is over: retargeting would
            # scale the running forcing term by the new amplitude (or leave a
            # bare spring); a fresh movement from the current position and
            # velocity keeps the primitive's shape and timing.
            self._begin(goal, now)
        elif self.mode in ("holding", "stopping") and self.position is not None:
            self._begin(goal, now)
        else:
            self._resume_goal = goal  # waiting: start once the arm is known
        return None

    def start(self, now: float) -> Optional[str]:
        """Replay the default movement of the config from where the arm is."""
        return self.set_goal(self.config.default_goal, now, force=True)

    def stop(self):
        """Decelerate at the acceleration limit and hold."""
        self._resume_goal = None
        if self.mode == "moving":
            self.mode, self.reason = "stopping", "stop requested"

    def reset(self):
        """Forget the movement and the goal; hold where the arm is now."""
        self.state = None
        self.goal = None
        self._resume_goal = None
        if self.measured_position is not None:
            self._hold(self.measured_position, "reset")
        else:
            self.mode, self.reason = "waiting", "no end-effector state yet"

    def upsert_obstacle(self, key: Hashable, obstacle: Obstacle, now: float, lifetime: float = 0.0):
        self.registry.upsert(key, obstacle, now, lifetime)

    # ------------------------------------------------------------ helpers
    def _hold(self, position, reason):
        self.mode, self.reason = "holding", reason
        self.hold_position = np.array(position, float)
        self.position = self.hold_position.copy()
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.state = None

    def _begin(self, goal, now):
        start = self.position if self.position is not None else self.measured_position
        self.state = self.dmp.start(start, goal, self.config.movement_duration, yd0=self.velocity)
        self.mode, self.reason = "moving", "moving to goal"

    def obstacles(self):
        if self.registry.version != self._obstacles_version or self._inflation != self.config.obstacle_inflation:
            self._inflation = self.config.obstacle_inflation
            self._obstacles = [ob.inflated(self._inflation) for ob in self.registry.obstacles()]
            self._obstacles_version = self.registry.version
        return self._obstacles

    def _limit(self, name, acted):
        acted.append(name)
        self.limit_counts[name] = self.limit_counts.get(name, 0) + 1

    # --------------------------------------------------------------- tick
    def tick(self, now: float, dt: float) -> Optional[Setpoint]:
        """One control step; ``None`` until an end-effector state has arrived."""
        c = self.config
        if self.measured_position is None:
            return None
        dt = min(max(float(dt), 0.0), c.max_dt) if math.isfinite(dt) else 0.0
        self.registry.prune(now)
        acted = []
        if self.mode == "waiting":
            self._hold(self.measured_position, "holding position")
            if self._resume_goal is not None:
                goal, self._resume_goal = self._resume_goal, None
                self.set_goal(goal, now, force=True)

        stale = now - self.measured_time > c.ee_timeout
        if stale and self.mode == "moving":
            self._resume_goal = self.goal
            self.mode, self.reason = "stopping", "end-effector state is stale"
        elif not stale and self._resume_goal is not None and self.mode in ("holding", "stopping") \
                and self.reason == "end-effector state is stale":
            goal, self._resume_goal = self._resume_goal, None
            self.set_goal(goal, now, force=True)

        coupling = self._zero
        if self.mode == "moving" and dt > 0:
            coupling = self._step_dmp(now, dt, acted)
        elif self.mode == "stopping" and dt > 0:
            self._decelerate(dt)
        elif stale and self.mode == "holding":
            self.reason = "end-effector state is stale"

        self._apply_limits(dt, acted)
        self.last_coupling = coupling
        status = self.mode if not acted else f"{self.mode} (limited: {', '.join(acted)})"
        return Setpoint(self.position.copy(), self.velocity.copy(), self.acceleration.copy(),
                        self.state.x if self.state is not None else 0.0, status, coupling, tuple(acted))

    def _step_dmp(self, now, dt, acted):
        c = self.config
        state = self.state
        obstacles = self.obstacles()
        coupling = self._zero
        if obstacles:
            if c.feature_source == "measured":
                y, yd = self.measured_position, self.measured_velocity
            else:
                y, yd = state.y, state.yd
            coupling = self.coupling(now, y, yd, obstacles, goal=state.goal_target, tau=state.tau)
            for name in self.coupling.last_limits:
                self._limit(name, acted)
        self.dmp.alpha_phase = c.phase_stop_gain
        y_measured = self.measured_position if c.phase_stop_gain > 0 else None
        previous_velocity = self.velocity
        self.dmp.step(state, dt, coupling, y_measured=y_measured)
        # The safety limits act on the DMP state itself, so it continues from
        # where the setpoint really is.
        velocity = state.yd
        acceleration = (velocity - previous_velocity) / dt
        a_norm = float(np.sqrt(acceleration @ acceleration))
        if a_norm > c.max_acceleration:
            acceleration = acceleration * (c.max_acceleration / a_norm)
            velocity = previous_velocity + acceleration * dt
            self._limit("acceleration", acted)
        v_norm = float(np.sqrt(velocity @ velocity))
        if v_norm > c.max_velocity:
            velocity = velocity * (c.max_velocity / v_norm)
            acceleration = (velocity - previous_velocity) / dt
            self._limit("velocity", acted)
        position = self.position + velocity * dt
        state.y, state.yd, state.ydd = position, velocity, acceleration
        self.position, self.velocity, self.acceleration = position, velocity, acceleration
        if state.t > state.tau and float(np.linalg.norm(position - state.goal_target)) < c.goal_tolerance \
                and v_norm < c.settle_speed:
            self._hold(position, "goal reached")
        return coupling

    def _decelerate(self, dt):
        c = self.config
        speed = float(np.sqrt(self.velocity @ self.velocity))
        if speed <= c.max_acceleration * dt:
            self.acceleration = -self.velocity / dt if speed > 0 else np.zeros(3)
            self.position = self.position + 0.5 * self.velocity * dt
            self.velocity = np.zeros(3)
            reason = self.reason
            self._hold(self.position, reason)
            return
        self.acceleration = -self.velocity * (c.max_acceleration / speed)
        new_velocity = self.velocity + self.acceleration * dt
        self.position = self.position + 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity

    def _apply_limits(self, dt, acted):
        c = self.config
        lo, hi = np.asarray(c.workspace_min), np.asarray(c.workspace_max)
        if np.any(self.position < lo) or np.any(self.position > hi):
            clipped = np.clip(self.position, lo, hi)
            outward = (self.position != clipped)
            self.position = clipped
            self.velocity = np.where(outward, 0.0, self.velocity)
            self.acceleration = np.where(outward, 0.0, self.acceleration)
            if self.state is not None:
                self.state.y, self.state.yd = self.position.copy(), self.velocity.copy()
            self._limit("workspace", acted)
        if not (np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.velocity))
                and np.all(np.isfinite(self.acceleration))):
            # cannot happen with finite inputs; if it does, hold the last measured position
            self._hold(self.measured_position, "non-finite state: holding")
            self._limit("nonfinite", acted)
