"""The reactive controller: one DMP step with the obstacle coupling term per
control tick, wrapped in a small state machine and safety limits.

Pure numpy (and numba for the compiled tick); the ``dmp_controller`` node
converts messages and calls ``tick``.

Modes: ``waiting`` (no end-effector state yet), ``holding`` (at rest at the
held position: before any goal, after a movement, after a stop), ``moving``
(DMP running), ``stopping`` (decelerating at ``max_acceleration`` after
``stop()``; the movement is dropped), ``paused`` (the end-effector state is
stale: the DMP is frozen -- phase and transformation system, as eq. 3.2's
phase stopping does for a lagging arm -- and the setpoint brakes to rest at
``max_acceleration``, within 50 ms from 0.5 m/s; fresh states resume the
*same* movement from the held setpoint with its phase and goal).

The moving tick -- features, coupling model, its safety filter, the DMP step,
the velocity / acceleration / workspace limits -- has two implementations
behind ``MOVING_STEP``: ``numpy`` (the reference, readable) and ``compiled``
(one numba kernel over packed arrays, ``compiled/``), held equal by a test.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Hashable, Optional

import numpy as np

from dmp_obstacle_avoidance.common.limits import SPEED_LIMIT_GAIN, LimitFlag
from dmp_obstacle_avoidance.control.arm_points import forearm_offsets, tool_axis_world
from dmp_obstacle_avoidance.control.barrier import ACTIVATION, BarrierConfig, filter_acceleration
from dmp_obstacle_avoidance.common.vectors import finite_vector3, is_finite_vector3
from dmp_obstacle_avoidance.control.coupling_factory import DEFAULT_GAMMA, CouplingParameters  # noqa: F401
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.control.obstacle_layout import ObstacleLayout
from dmp_obstacle_avoidance.coupling.models import CouplingModel
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.dmp.temporal_coupling import slowed_time_scale
from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry
from dmp_obstacle_avoidance.geometry.shapes import Obstacle

MODES = tuple(Mode)
#: The iiwa's flange and wrist around the tool axis above the flange face (measured on the URDF's collision
#: meshes with the flange down: link 7 is 4-5 cm in radius up to 5 cm, link 6 about 6 cm up to 9 cm, link 5
#: leaves the axis above that): sphere centres up the axis and their radii, 2 cm apart so that the spheres
#: over-reach the links by at most ~1 cm.
TOOL_POINT_OFFSETS = (0.02, 0.04, 0.06, 0.08, 0.10)
TOOL_POINT_RADII = (0.045, 0.055, 0.063, 0.065, 0.07)
#: The iiwa's forearm near the wrist (link 5, about 7 cm in radius), which null-space motion barely moves:
#: the wrist and, 16 cm from it, the forearm's round part (between them link 5 is only the housing below).
FOREARM_POINT_OFFSETS = (0.0, 0.16)
FOREARM_POINT_RADII = (0.07, 0.07)
#: The iiwa's joint-6 housing: link 5 carries joint 6 on one side of the forearm, 3-10 cm off its axis from 5 cm
#: past the wrist to 10 cm towards the elbow (link_5.stl), and nothing on the other side. Spheres that far
#: sideways, along the wrist joint's axis (tool axis x towards the elbow; the controller's elbow model places it
#: within 1 mm of the simulated iiwa's on the IK's postures), at these distances from the wrist towards the elbow.
HOUSING_POINT_OFFSETS = (-0.02, 0.03, 0.08)
HOUSING_POINT_RADII = (0.055, 0.055, 0.055)
HOUSING_SIDEWAYS = 0.045
#: Every arm point off: the controlled point alone avoids (whole-arm avoidance off).
ARM_POINTS_OFF = {"tool_point_offsets": [], "tool_point_radii": [], "forearm_point_offsets": [],
                  "forearm_point_radii": [], "housing_point_offsets": [], "housing_point_radii": []}
#: The forearm points are re-placed when the setpoint moved this far (m): they turn slowly with the reach,
#: and each re-placement re-packs the copies.
FOREARM_TOLERANCE = 0.005
#: The obstacles the tick considers are re-selected when the setpoint moved this far (m).
NEAR_TOLERANCE = 0.01
#: The tool points are re-placed (and the obstacles re-packed) when one moves farther than this (m).
TOOL_POINT_TOLERANCE = 0.002
STALE_REASON = Reason.STALE   # compatibility: the reason of a stale-state pause
_NONFINITE, _GOAL_REACHED = int(LimitFlag.NONFINITE), int(LimitFlag.GOAL_REACHED)


@dataclass
class ControllerConfig:
    """The controller core's settings. The node's parameter table
    (``ros.parameter_tables.CONTROLLER``) holds the same defaults; a test compares them."""

    movement_duration: float = 2.0      # s: tau of a new movement
    default_goal: list = field(default_factory=lambda: [0.5, 0.3, 0.5])
    max_velocity: float = 1.0           # m/s
    max_acceleration: float = 10.0      # m/s^2
    workspace_min: list = field(default_factory=lambda: [-0.9, -0.9, 0.05])
    workspace_max: list = field(default_factory=lambda: [0.9, 0.9, 1.2])
    ee_timeout: float = 0.05            # s: older measured state -> pause the movement
    obstacle_timeout: float = 0.0       # s: 0 = obstacles stay until deleted
    feature_source: str = "dmp"         # dmp | measured
    phase_stop_gain: float = 0.0        # alpha_phase of eq. 3.2 (needs measured feedback)
    goal_tolerance: float = 0.002       # m: movement done when this close and slow
    settle_speed: float = 0.005         # m/s
    max_dt: float = 0.02                # s: a longer gap between ticks is integrated as this
    obstacle_inflation: float = 0.04    # m: obstacles grown by the tool's radius (the coupling avoids a point)
    retarget_radius: float = 0.1        # m: a new goal this close retargets the running movement
    influence_radius: float = 0.4       # m: obstacles farther (bounding sphere) are culled; 0 = never
    influence_band: float = 0.1         # m: their features fade out smoothly over this band
    obstacle_budget: int = 16           # obstacles the tick considers at most (nearest first); more within
                                        # reach: the movement brakes
    max_obstacle_size: float = 5.0      # m: an obstacle with a wider bounding sphere is refused
    backend: str = "compiled"           # compiled | numpy (the reference)
    barrier: bool = True                # the collision barrier (control.barrier) on the acceleration
    barrier_margin: float = 0.005       # m: kept beyond the inflated surface
    barrier_k0: float = 100.0           # 1/s^2: h'' + k1 h' + k0 h >= 0 (lambda^2 of a double pole)
    barrier_k1: float = 20.0            # 1/s (2 lambda)
    barrier_slide: float = 1.0          # blocked push turned into sliding along the obstacle (no deadlock)
    barrier_curvature: bool = True      # the barrier counts how the surface curves away (exact h'';
                                        # the controlled point and the tool points)
    barrier_slowdown: float = 1.0       # the DMP's tau is multiplied by this while the barrier acts (1 = off)
    barrier_slowdown_correction: float = 0.0  # m/s^2: the barrier's change of the command that slows it fully
                                              # (0: any change)
    barrier_slowdown_return: float = 0.1  # s: time constant of tau's return once the barrier lets go
    max_jerk: float = 1000.0            # m/s^3: clip on the acceleration's change per tick; 0 = none
    # The tool and wrist as spheres along the tool axis (the controlled point itself is the first,
    # with radius obstacle_inflation); defaults cover the iiwa's flange (link 7) and wrist (link 6).
    tool_point_offsets: list = field(default_factory=lambda: list(TOOL_POINT_OFFSETS))  # m up the axis
    tool_point_radii: list = field(default_factory=lambda: list(TOOL_POINT_RADII))      # m
    tool_axis: list = field(default_factory=lambda: [0.0, 0.0, -1.0])  # end-effector frame, towards the wrist
    tool_orientation: list = field(default_factory=lambda: [0.0, 1.0, 0.0, 0.0])  # (x, y, z, w) until measured
    tool_points_coupling: bool = False  # the coupling acts on the tool points too (the barrier always does)
    # The forearm (wrist to elbow) as spheres, placed by a planar elbow-up model of the arm (control.arm_points);
    # defaults: the iiwa (shoulder = joint 2, elbow = joint 4, wrist = joint 6 13 cm above the flange face).
    forearm_point_offsets: list = field(default_factory=lambda: list(FOREARM_POINT_OFFSETS))  # m from the wrist
    forearm_point_radii: list = field(default_factory=lambda: list(FOREARM_POINT_RADII))      # m
    # The joint-6 housing beside the forearm: spheres placed as the forearm points, then sideways along the
    # wrist joint's axis.
    housing_point_offsets: list = field(default_factory=lambda: list(HOUSING_POINT_OFFSETS))  # m from the wrist
    housing_point_radii: list = field(default_factory=lambda: list(HOUSING_POINT_RADII))      # m
    housing_sideways: float = HOUSING_SIDEWAYS  # m along tool axis x towards the elbow
    wrist_offset: float = 0.13          # m up the tool axis from the controlled point to the wrist centre
    shoulder: list = field(default_factory=lambda: [0.0, 0.0, 0.36])  # m, world
    upper_arm_length: float = 0.42      # m, shoulder to elbow
    forearm_length: float = 0.40        # m, elbow to wrist

    def __setattr__(self, name, value):
        # a version the controller compares to know when to re-pack its arrays
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_version", getattr(self, "_version", 0) + 1)

    def validate(self) -> "ControllerConfig":
        for name in ("movement_duration", "max_velocity", "max_acceleration", "ee_timeout", "max_dt",
                     "goal_tolerance", "settle_speed", "influence_band", "barrier_slowdown_return",
                     "max_obstacle_size"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
            setattr(self, name, value)
        for name in ("obstacle_timeout", "phase_stop_gain", "obstacle_inflation", "retarget_radius",
                     "influence_radius", "barrier_margin", "barrier_k0", "barrier_k1", "barrier_slide", "max_jerk",
                     "barrier_slowdown_correction"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
            setattr(self, name, value)
        self.barrier_slowdown = float(self.barrier_slowdown)
        if not (math.isfinite(self.barrier_slowdown) and self.barrier_slowdown >= 1.0):
            raise ValueError(f"barrier_slowdown must be finite and >= 1, got {self.barrier_slowdown}")
        self.obstacle_budget = int(self.obstacle_budget)
        if self.obstacle_budget < 1:
            raise ValueError(f"obstacle_budget must be at least 1, got {self.obstacle_budget}")
        if 0 < self.influence_radius < self.influence_band:
            raise ValueError("influence_band must not exceed influence_radius")
        lo, hi = np.asarray(self.workspace_min, float), np.asarray(self.workspace_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ValueError("workspace_min must be below workspace_max on every axis")
        finite_vector3(self.default_goal, "default_goal")
        if self.feature_source not in ("dmp", "measured"):
            raise ValueError(f"feature_source must be 'dmp' or 'measured', got {self.feature_source!r}")
        self.barrier = bool(self.barrier)
        self.barrier_curvature = bool(self.barrier_curvature)
        self.tool_points_coupling = bool(self.tool_points_coupling)
        for points in ("tool_point", "forearm_point", "housing_point"):
            offsets = np.asarray(getattr(self, f"{points}_offsets"), float).reshape(-1)
            radii = np.asarray(getattr(self, f"{points}_radii"), float).reshape(-1)
            if offsets.shape != radii.shape or not (np.all(np.isfinite(offsets)) and np.all(np.isfinite(radii))) \
                    or np.any(radii < 0):
                raise ValueError(f"{points}_offsets and {points}_radii must be finite lists of one length "
                                 "(radii >= 0)")
            setattr(self, f"{points}_offsets", offsets.tolist())
            setattr(self, f"{points}_radii", radii.tolist())
        for name in ("wrist_offset", "upper_arm_length", "forearm_length"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
            setattr(self, name, value)
        self.housing_sideways = float(self.housing_sideways)  # either side of the forearm
        if not math.isfinite(self.housing_sideways):
            raise ValueError(f"housing_sideways must be finite, got {self.housing_sideways}")
        finite_vector3(self.shoulder, "shoulder")
        axis = finite_vector3(self.tool_axis, "tool_axis")
        if float(np.linalg.norm(axis)) < 1e-6:
            raise ValueError("tool_axis must not be zero")
        quat = np.asarray(self.tool_orientation, float)
        if quat.shape != (4,) or not np.all(np.isfinite(quat)) or float(np.linalg.norm(quat)) < 0.5:
            raise ValueError("tool_orientation must be a unit quaternion (x, y, z, w)")
        if self.backend not in MOVING_STEP:
            raise ValueError(f"backend must be one of {sorted(MOVING_STEP)}, got {self.backend!r}")
        return self


class Setpoint:
    """One tick's command. ``limit_flags`` are ``LimitFlag`` bits; ``limits``
    and ``status`` name them only when asked (not on every tick)."""

    __slots__ = ("position", "velocity", "acceleration", "phase", "mode", "coupling", "limit_flags")

    def __init__(self, position, velocity, acceleration, phase, mode, coupling, limit_flags=0):
        self.position, self.velocity, self.acceleration = position, velocity, acceleration
        self.phase, self.mode, self.coupling, self.limit_flags = phase, mode, coupling, limit_flags

    @property
    def limits(self) -> tuple:
        return LimitFlag.names(self.limit_flags)

    @property
    def status(self) -> str:
        names = self.limits
        return self.mode if not names else f"{self.mode} (limited: {', '.join(names)})"


def influence_weights(obstacles, y, radius: float, band: float) -> np.ndarray:
    """Per obstacle: 1 within ``radius - band`` of its bounding sphere, 0 beyond
    ``radius``, a cubic smoothstep between (``compiled.coupling.influence_weight``)."""
    n = len(obstacles)
    if radius <= 0.0:
        return np.ones(n)
    out = np.empty(n)
    for i, ob in enumerate(obstacles):
        d = math.sqrt(float(((y - ob.center) ** 2).sum())) - ob.bounding_radius
        if d >= radius:
            out[i] = 0.0
        elif d <= radius - band:
            out[i] = 1.0
        else:
            s = (radius - d) / band
            out[i] = s * s * (3.0 - 2.0 * s)
    return out


class ReactiveController:
    """DMP + coupling model + obstacle registry + measured end-effector state."""

    def __init__(self, dmp: Optional[DMP] = None, coupling: Optional[CouplingModel] = None,
                 config: Optional[ControllerConfig] = None):
        self._config = (config or ControllerConfig()).validate()
        self.dmp = dmp if dmp is not None else DMP.minimum_jerk(1.0)
        self.coupling = coupling if coupling is not None else CouplingParameters().hand_tuned()
        self.registry = ObstacleRegistry(timeout=self._config.obstacle_timeout, estimate_velocity=True)
        self._layout = None             # ObstacleLayout of the considered obstacles (obstacle_layout)
        self._layout_key = None
        self._grown = {}                # id(registry obstacle) -> (it, its inflated copy, its rounded copy)
        self._obstacles = []            # obstacle_layout() as objects (obstacles()), built for _obstacles_layout
        self._obstacles_layout = None
        self._barrier_obstacles = []    # obstacles()[barrier_first:], kept with it
        self._tool_copies = {}          # id(registry obstacle) -> (it, its copies for the arm points)
        self._copies_growth = None      # (tool_points_coupling, barrier_margin) the copies were made with
        self._tool_offsets = None       # (m, 3) world offsets of the tool points from the controlled point
        self._tool_version = 0
        self._tool_quaternion = None
        self._tool_geometry = None
        self._tool_config_version = None
        self._forearm_placed_at = None
        self._considered = ()           # the registry obstacles the tick sees (_select_considered)
        self.over_budget = 0            # obstacles within reach beyond obstacle_budget (> 0: braking)
        self._considered_at = None      # setpoint position of the last selection
        self._considered_key = None     # (registry version, arm points version, config, its version) of it
        self._considered_version = 0
        self.mode = Mode.WAITING
        self.reason = Reason.NO_STATE
        self.state = None               # DMPState of the running (or paused) movement
        self.goal = None
        self.measured_position = None
        self.measured_velocity = np.zeros(3)
        self.measured_time = -math.inf
        self.hold_position = None
        self.position = None            # last commanded setpoint
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self._resume_goal = None        # goal to start once the first state arrives
        self.last_coupling = np.zeros(3)
        self.limit_counts = {}
        self.movement_index = 0         # +1 for every new movement (not for a resume)
        self.pauses = 0                 # stale-state pauses of the current movement
        self._compiled = None           # compiled.runner.CompiledTick, built on first use
        self._previous_tick = -math.inf

    # ------------------------------------------------------------- config
    @property
    def config(self) -> ControllerConfig:
        return self._config

    @config.setter
    def config(self, config: ControllerConfig):
        self._config = config.validate()
        self.registry.timeout = self._config.obstacle_timeout

    def set_coupling_safety(self, safety):
        """Replace the coupling's safety filter (clamp, projection); the next tick uses it."""
        self.coupling.safety = safety

    @property
    def backend(self) -> str:
        """The moving-step implementation in use: ``compiled`` or ``numpy``
        (``compiled`` falls back to ``numpy`` for a coupling it cannot pack)."""
        if self._config.backend == "compiled" and self._compiled_tick() is not None:
            return "compiled"
        return "numpy"

    def _compiled_tick(self):
        if self._compiled is None:
            from dmp_obstacle_avoidance.compiled.runner import CompiledTick
            self._compiled = CompiledTick.build(self) or False
        return self._compiled or None

    def warm_up(self):
        """Compile (or load from numba's cache) the kernel now, not on the first
        tick of a movement; the node calls this before its timer starts."""
        runner = self._compiled_tick() if self._config.backend == "compiled" else None
        if runner is not None:
            runner.warm_up()
        return self.backend

    # ------------------------------------------------------------- inputs
    def update_measurement(self, position, velocity, stamp: float, orientation=None) -> Optional[str]:
        """The arm's measured end-effector state; refused (reason) if not finite
        or older than the last one accepted. ``orientation`` (x, y, z, w), when
        given, places the tool's control points (``tool_points``)."""
        position = np.asarray(position, float)
        velocity = np.zeros(3) if velocity is None else np.asarray(velocity, float)
        if not (is_finite_vector3(position) and is_finite_vector3(velocity)):
            return "end-effector state is not finite"
        if orientation is not None:
            orientation = np.asarray(orientation, float)
            size = float(np.sqrt(orientation @ orientation)) if orientation.shape == (4,) else math.nan
            if not (math.isfinite(size) and abs(size - 1.0) < 0.1):
                return "end-effector orientation is not a finite unit quaternion"
        if stamp < self.measured_time:
            return "end-effector state is older than the last one (out of order)"
        self.measured_position, self.measured_velocity, self.measured_time = position, velocity, float(stamp)
        if orientation is not None:
            self._set_tool_orientation(orientation / size)
        return None

    def set_goal(self, goal, now: float, force: bool = False) -> Optional[str]:
        """Move to ``goal``. A goal equal to the current one is ignored (a
        publisher's heartbeat; after ``stop`` it does not restart the arm)
        unless ``force``."""
        goal = np.asarray(goal, float)
        if not is_finite_vector3(goal):
            return "goal is not finite"
        lo, hi = np.asarray(self._config.workspace_min), np.asarray(self._config.workspace_max)
        if np.any(goal < lo) or np.any(goal > hi):
            return f"goal {np.round(goal, 3).tolist()} is outside the workspace box"
        if not force and self.goal is not None and np.allclose(goal, self.goal, rtol=0.0, atol=1e-9) \
                and self.mode in (Mode.MOVING, Mode.HOLDING, Mode.WAITING, Mode.PAUSED):
            return None  # a repeated goal (e.g. a publisher's heartbeat) changes nothing
        previous, self.goal = self.goal, goal
        nearby = previous is not None and float(np.linalg.norm(goal - previous)) <= self._config.retarget_radius
        running = self.mode in (Mode.MOVING, Mode.PAUSED) and self.state is not None
        if running and self.state.t < self.state.tau and nearby:
            self.dmp.retarget(self.state, goal)  # smooth: through the goal filter
        elif running or (self.mode in (Mode.HOLDING, Mode.STOPPING) and self.position is not None):
            # A far goal, or a movement whose phase is over: retargeting would
            # scale the running forcing term by the new amplitude (or leave a
            # bare spring); a fresh movement from the current position and
            # velocity keeps the primitive's shape and timing.
            self._begin(goal)
        else:
            self._resume_goal = goal  # waiting: start once the arm is known
        return None

    def start(self, now: float) -> Optional[str]:
        """Replay the default movement of the config from where the arm is."""
        return self.set_goal(self._config.default_goal, now, force=True)

    def stop(self):
        """Decelerate at the acceleration limit and hold; the movement is dropped."""
        self._resume_goal = None
        if self.mode in (Mode.MOVING, Mode.PAUSED):
            self.mode, self.reason = Mode.STOPPING, Reason.STOP_REQUESTED
            self.state = None

    def reset(self):
        """Forget the movement and the goal; hold where the arm is now."""
        self.state = None
        self.goal = None
        self._resume_goal = None
        if self.measured_position is not None:
            self._hold(self.measured_position, Reason.RESET)
        else:
            self.mode, self.reason = Mode.WAITING, Reason.NO_STATE

    # The obstacle verbs of ``ObstacleRegistry``: a marker conversion (or any caller)
    # updates the controller's obstacles through these, never its registry.
    def upsert_obstacle(self, key: Hashable, obstacle: Obstacle, now: float, lifetime: float = 0.0,
                        signature: Optional[tuple] = None) -> Optional[str]:
        """Add or replace the obstacle under ``key``; refused (the reason, and the obstacle the key
        held stays) when it is wider than ``max_obstacle_size``."""
        size = 2.0 * obstacle.bounding_radius
        if not size <= self._config.max_obstacle_size:
            return (f"{obstacle.kind} of {size:.3g} m is wider than max_obstacle_size "
                    f"({self._config.max_obstacle_size:g} m)")
        self.registry.upsert(key, obstacle, now, lifetime, signature)
        return None

    def refresh_obstacle(self, key: Hashable, signature: tuple, now: float, lifetime: float = 0.0) -> bool:
        return self.registry.refresh(key, signature, now, lifetime)

    def delete_obstacle(self, key: Hashable) -> bool:
        return self.registry.delete(key)

    def clear_obstacles(self, namespace: Optional[str] = None):
        self.registry.clear(namespace)

    @property
    def obstacles_version(self) -> int:
        """Changes whenever the obstacle set does."""
        return self.registry.version

    def planned_path(self, points: int = 40) -> np.ndarray:
        """The rest of the running movement without coupling (``(points + 1, 3)``,
        empty when not moving): the preview a visualisation shows."""
        if self.state is None:
            return np.zeros((0, 3))
        return self.dmp.preview(self.state, horizon=max(self.state.tau * 1.2 - self.state.t, 0.0), points=points)

    # ------------------------------------------------------------ helpers
    def _hold(self, position, reason):
        self.mode, self.reason = Mode.HOLDING, reason
        self.hold_position = np.array(position, float)
        self.position = self.hold_position.copy()
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.state = None

    def _begin(self, goal):
        start = self.position if self.position is not None else self.measured_position
        self.state = self.dmp.start(start, goal, self._config.movement_duration, yd0=self.velocity)
        self.movement_index += 1
        self.pauses = 0
        if self.mode != Mode.PAUSED:  # a paused controller starts the new movement when states return
            self.mode, self.reason = Mode.MOVING, Reason.MOVING

    def _set_tool_orientation(self, quaternion):
        last = self._tool_quaternion
        if last is not None and self._tool_offsets is not None and \
                min(float(np.abs(quaternion - last).max()), float(np.abs(quaternion + last).max())) < 1e-3:
            return  # a rotation of at most ~0.1 degree: no point moves by the tolerance
        self._place_arm_points(quaternion=quaternion)

    def _place_arm_points(self, quaternion=None, position=None):
        """Place the tool points for the measured orientation (x, y, z, w) and the
        forearm points for the setpoint (``control.arm_points``); the obstacles
        are re-built only when a point moved past ``TOOL_POINT_TOLERANCE``."""
        c = self._config
        if quaternion is not None:
            self._tool_quaternion = quaternion
        axis = tool_axis_world(self._tool_quaternion if self._tool_quaternion is not None else c.tool_orientation,
                               c.tool_axis)
        offsets = np.outer(np.asarray(c.tool_point_offsets, float), axis)
        if c.forearm_point_offsets or c.housing_point_offsets:
            if position is None:
                position = self.position if self.position is not None else self.measured_position
            position = np.zeros(3) if position is None else position
            self._forearm_placed_at = np.array(position, float)
            sideways = [0.0] * len(c.forearm_point_offsets) + [c.housing_sideways] * len(c.housing_point_offsets)
            offsets = np.vstack([offsets, forearm_offsets(position, axis, c.wrist_offset, c.shoulder,
                                                          c.upper_arm_length, c.forearm_length,
                                                          c.forearm_point_offsets + c.housing_point_offsets,
                                                          sideways)])
        if self._tool_offsets is None or offsets.shape != self._tool_offsets.shape or \
                (len(offsets) and float(np.abs(offsets - self._tool_offsets).max()) > TOOL_POINT_TOLERANCE):
            self._tool_offsets = offsets
            self._tool_version += 1

    def _follow_setpoint(self):
        """Once the setpoint has moved past the tolerance, re-place the forearm points (the
        obstacles are then re-selected by ``obstacle_layout``, which the moving step asks for)."""
        p = self.position
        placed = self._forearm_placed_at
        reach_placed = self._config.forearm_point_offsets or self._config.housing_point_offsets
        if reach_placed and (placed is None or (p[0] - placed[0]) ** 2 + (p[1] - placed[1]) ** 2
                             + (p[2] - placed[2]) ** 2 > FOREARM_TOLERANCE ** 2):
            self._place_arm_points(position=p)

    def _select_considered_if_stale(self, position):
        at = self._considered_at
        if self._considered_key != (self.registry.version, self._tool_version, id(self._config),
                                    self._config._version) or at is None \
                or position is None or (position[0] - at[0]) ** 2 + (position[1] - at[1]) ** 2 \
                + (position[2] - at[2]) ** 2 > NEAR_TOLERANCE ** 2:
            self._select_considered(position)

    def _select_considered(self, position):
        """The registry obstacles the tick considers, in registry order: every one that the
        coupling or the barrier can meet before the next selection, nearest first, at most
        ``obstacle_budget``. An obstacle can be met when its bounding sphere comes within
        ``influence_radius`` of the controlled point (the coupling weighs it) or within the
        barrier's ``ACTIVATION`` of an arm point's sphere (the barrier gives it a condition), plus
        the ``NEAR_TOLERANCE`` the setpoint may move before the next selection; the others add
        nothing to the tick. More of them than the budget: ``over_budget`` counts the rest and the
        tick brakes, since leaving any out would change the command."""
        c = self._config
        self._current_tool_offsets()  # placed first: placing them may bump the version compared here
        self._considered_at = None if position is None else np.array(position, float)
        self._considered_key = (self.registry.version, self._tool_version, id(c), c._version)
        obstacles = self.registry.obstacles()
        if position is None or not obstacles:
            within, gaps = np.arange(len(obstacles)), np.arange(len(obstacles), dtype=float)
        else:
            gaps = self._gaps(obstacles, position)
            within = np.flatnonzero(gaps <= 0.0)
        budget = c.obstacle_budget
        over = max(0, len(within) - budget)
        if over:  # the nearest, kept in registry order
            within = np.sort(within[np.argsort(gaps[within], kind="stable")[:budget]])
        considered = tuple(obstacles[i] for i in within)
        self.over_budget = over
        if len(considered) != len(self._considered) or any(a is not b for a, b in zip(considered, self._considered)):
            self._considered = considered
            self._considered_version += 1

    def _gaps(self, obstacles, position) -> np.ndarray:
        """Per obstacle, how far its bounding sphere is from being met (<= 0: it can be): the least,
        over the controlled point and the arm points, of its clearance less that point's reach."""
        c = self._config
        centers = np.array([ob.center for ob in obstacles]).reshape(-1, 3)
        bounds = np.array([ob.bounding_radius for ob in obstacles])
        offsets = self._current_tool_offsets()
        points = np.vstack([position, position + offsets])
        # an arm point's copy may be a grown shape (tool_points_coupling), whose bounding sphere is at
        # most sqrt(3) times the radius larger: the selection must not leave out a row that can bind
        radii = np.concatenate([[c.obstacle_inflation], np.sqrt(3.0) * np.asarray(self._arm_point_radii(), float)])
        reach = np.full(len(points), ACTIVATION + NEAR_TOLERANCE)
        reach[0] = max(c.influence_radius if c.influence_radius > 0.0 else np.inf,
                       ACTIVATION + c.barrier_margin) + NEAR_TOLERANCE
        if c.feature_source == "measured" and self.measured_position is not None:
            reach[0] += float(np.linalg.norm(self.measured_position - position))  # features at the arm
        distance = np.linalg.norm(centers[:, None, :] - points[None, :, :], axis=2)
        return (distance - bounds[:, None] - radii[None, :] - reach[None, :]).min(axis=1)

    def _arm_point_radii(self) -> tuple:
        c = self._config
        return tuple(c.tool_point_radii) + tuple(c.forearm_point_radii) + tuple(c.housing_point_radii)

    @property
    def tool_points(self) -> np.ndarray:
        """``(m, 4)``: the arm points' world positions (at the last setpoint) and radii: the
        controlled point, the tool points, the forearm points."""
        c = self._config
        origin = self.position if self.position is not None else self.measured_position
        origin = np.zeros(3) if origin is None else origin
        offsets = self._current_tool_offsets()
        points = np.vstack([origin, origin + offsets])
        radii = np.concatenate([[c.obstacle_inflation], np.asarray(self._arm_point_radii(), float)])
        return np.column_stack([points, radii])

    def _current_tool_offsets(self) -> np.ndarray:
        c = self._config
        version = (id(c), c._version)  # per tick: compare the config's version, not its geometry
        if self._tool_offsets is not None and version == self._tool_config_version:
            return self._tool_offsets
        self._tool_config_version = version
        geometry = (tuple(c.tool_point_offsets), tuple(c.tool_axis), tuple(c.forearm_point_offsets),
                    tuple(c.housing_point_offsets), c.housing_sideways, c.wrist_offset, tuple(c.shoulder),
                    c.upper_arm_length, c.forearm_length)
        if self._tool_offsets is None or geometry != self._tool_geometry:
            self._tool_geometry, self._tool_offsets = geometry, None
            self._place_arm_points()
        return self._tool_offsets

    def obstacle_layout(self) -> ObstacleLayout:
        """The considered obstacles' rows (``control.obstacle_layout``): each grown by
        ``obstacle_inflation`` for the coupling, its exact growth for the barrier, and for every
        arm point a copy rounded by its radius (less the barrier's margin: the radius is the
        clearance the point keeps) and shifted by minus its offset: the point at ``y + o``
        touches an obstacle exactly when ``y`` touches the shifted copy, so the coupling and the
        barrier keep every point clear through the controlled point (orientation held; the
        points move rigidly with it). Unless the coupling sees the copies too
        (``tool_points_coupling``), the barrier keeps the point out of the obstacles' exact
        growth (``rounded``; a box grown into a larger box over-reaches at its corners by 0.73 r),
        while the coupling's features see the grown shape, whose surface and ray points are
        exact. Cached per version; an unchanged obstacle keeps its grown shapes."""
        c = self._config
        offsets = self._current_tool_offsets()
        radii = self._arm_point_radii()
        self._select_considered_if_stale(self.position if self.position is not None else self.measured_position)
        key = (self._considered_version, c.obstacle_inflation, self._tool_version, radii, c.tool_points_coupling,
               c.barrier_margin)
        if key != self._layout_key:
            inflation, exact = c.obstacle_inflation, not c.tool_points_coupling
            same_growth = self._layout_key is not None and self._layout_key[1] == inflation \
                and self._layout_key[4] == c.tool_points_coupling
            previous = self._grown if same_growth else {}
            self._grown = {}
            for ob in self._considered:
                grown = previous.get(id(ob))
                if grown is None or grown[0] is not ob:
                    grown = (ob, ob.inflated(inflation), ob.rounded(inflation) if exact else None)
                self._grown[id(ob)] = grown
            bodies = list(self._grown.values())
            self._layout = ObstacleLayout(
                considered=self._considered, grown=tuple(g for _, g, _ in bodies),
                exact=tuple(r for _, _, r in bodies) if exact else (), offsets=offsets,
                copy_radii=np.maximum(np.asarray(radii, float) - c.barrier_margin, 0.0),
                rigid_points=len(c.tool_point_offsets), copies_coupled=not exact)
            self._layout_key = key
        return self._layout

    @property
    def coupling_obstacles(self) -> int:
        """The first this many of ``obstacles()`` are the coupling's."""
        return self.obstacle_layout().coupling_rows

    @property
    def barrier_first(self) -> int:
        """The barrier's obstacles are ``obstacles()[barrier_first:]``."""
        return self.obstacle_layout().barrier_first

    @property
    def curvature_rows(self) -> int:
        """The first this many of the barrier's obstacles get its curvature term."""
        return self.obstacle_layout().curvature_rows

    def obstacles(self):
        """Every row of ``obstacle_layout()`` as an obstacle object, in row order (the numpy
        tick's input; the compiled tick packs the copies without them). A point that did not
        move keeps its copy, so re-placing the forearm points re-builds theirs only."""
        layout = self.obstacle_layout()
        if self._obstacles_layout is layout:
            return self._obstacles
        c = self._config
        growth = (c.tool_points_coupling, c.barrier_margin)
        previous = self._tool_copies if growth == self._copies_growth else {}
        self._copies_growth, self._tool_copies = growth, {}
        radii = self._arm_point_radii()
        for ob in layout.considered:
            before = previous.get(id(ob))
            before = before[1] if before is not None and before[0] is ob else ()
            copies = []
            for j, (offset, radius) in enumerate(zip(layout.offsets, radii)):
                if j < len(before) and before[j][1] == radius and np.array_equal(before[j][0], offset):
                    copies.append(before[j])
                else:
                    grow = ob.inflated if layout.copies_coupled else ob.rounded
                    copies.append((offset, radius, grow(float(layout.copy_radii[j]), center=ob.center - offset)))
            self._tool_copies[id(ob)] = (ob, copies)
        per_obstacle = [self._tool_copies[id(ob)][1] for ob in layout.considered]
        copies = [per_obstacle[i][j][2] for i, j in layout.copy_order()]
        self._obstacles = list(layout.grown) + list(layout.exact) + copies
        self._barrier_obstacles = self._obstacles[layout.barrier_first:]
        self._obstacles_layout = layout
        return self._obstacles

    def _count(self, flags: int):
        for name in LimitFlag.names(flags):
            self.limit_counts[name] = self.limit_counts.get(name, 0) + 1

    # --------------------------------------------------------------- tick
    def tick(self, now: float, dt: float) -> Optional[Setpoint]:
        """One control step; ``None`` until an end-effector state has arrived."""
        c = self._config
        if self.measured_position is None:
            return None
        dt = min(max(float(dt), 0.0), c.max_dt) if math.isfinite(dt) else 0.0
        self.registry.prune(now)
        if self.mode == Mode.WAITING:
            self._hold(self.measured_position, Reason.HOLDING)
            if self._resume_goal is not None:
                goal, self._resume_goal = self._resume_goal, None
                self.set_goal(goal, now, force=True)

        stale = now - self.measured_time > c.ee_timeout
        # A tick after a stall of the controller itself longer than the timeout cannot
        # tell a dead feed from states still queued behind the stall: it judges on the next.
        late = now - self._previous_tick > c.ee_timeout
        self._previous_tick = now
        if self.mode in (Mode.MOVING, Mode.PAUSED):
            self._select_considered_if_stale(self.position)
        if self.mode == Mode.MOVING and ((stale and not late) or self.over_budget):
            self._pause(Reason.STALE if stale else Reason.OBSTACLE_BUDGET)
        elif self.mode == Mode.PAUSED:
            if not stale and not self.over_budget:
                self._resume()
            else:
                self.reason = Reason.STALE if stale else Reason.OBSTACLE_BUDGET

        flags = 0
        coupling = None
        if self.mode == Mode.MOVING and dt > 0:
            self._follow_setpoint()
            flags = MOVING_STEP[self.backend](self, dt)
            coupling = self.last_coupling
            if flags & _NONFINITE:
                # cannot happen with finite inputs; if it does, hold the last measured position
                self._hold(self.measured_position, Reason.NONFINITE)
            elif flags & _GOAL_REACHED:
                self._hold(self.position, Reason.GOAL_REACHED)
        else:
            if self.mode in (Mode.STOPPING, Mode.PAUSED) and dt > 0:
                self._decelerate(dt, c.max_acceleration)
            elif self.mode == Mode.HOLDING and stale != (self.reason == Reason.STALE):
                self.reason = Reason.STALE if stale else Reason.HOLDING
            flags = self._apply_limits()
        if flags:
            self._count(flags)
        if coupling is None:
            coupling = self.last_coupling = np.zeros(3)
        return Setpoint(self.position.copy(), self.velocity.copy(), self.acceleration.copy(),
                        self.state.x if self.state is not None else 0.0, self.mode, coupling,
                        flags & ~_GOAL_REACHED)

    def _pause(self, reason: "Reason"):
        """Freeze the movement; the setpoint brakes to rest at the acceleration limit."""
        self.mode, self.reason = Mode.PAUSED, reason
        self.pauses += 1

    def _resume(self):
        """The same movement continues from where the setpoint is (same phase,
        time and goal); the DMP state takes the setpoint's position and velocity."""
        state = self.state
        state.y, state.yd, state.ydd = self.position.copy(), self.velocity.copy(), self.acceleration.copy()
        self.mode, self.reason = Mode.MOVING, Reason.MOVING

    @property
    def at_rest(self) -> bool:
        """The setpoint is not moving (holding, waiting, or paused and braked)."""
        return not self.velocity.any()

    def _moving_step_numpy(self, dt: float) -> int:
        """The reference moving tick; returns ``LimitFlag`` bits."""
        c = self._config
        state = self.state
        obstacles = self.obstacles()
        coupled = obstacles[:self.coupling_obstacles]
        flags = 0
        coupling = np.zeros(3)
        if coupled:
            if c.feature_source == "measured":
                y, yd = self.measured_position, self.measured_velocity
            else:
                y, yd = state.y, state.yd
            weights = influence_weights(coupled, y, c.influence_radius, c.influence_band)
            near = np.flatnonzero(weights > 0.0)
            nearby = [coupled[i] for i in near]
            if not hasattr(self.coupling, "raw"):
                # any callable C_t(t, y, yd, obstacles, goal, tau), e.g. a user's own term:
                # the numpy tick only, with the obstacles inside the influence radius
                if nearby:
                    coupling = np.asarray(self.coupling(state.t, y, yd, nearby, goal=state.goal_target,
                                                        tau=state.tau), float)
            else:
                raw = self.coupling.raw(y, yd, nearby, goal=state.goal_target, tau=state.tau,
                                        weights=weights[near]) if nearby else coupling
                coupling, safety_flags = self.coupling.safety.apply(raw, np.asarray(yd, float))
                flags |= safety_flags
        y_measured = self.measured_position if c.phase_stop_gain > 0 else None
        previous_velocity, previous_acceleration = self.velocity, self.acceleration
        self.dmp.step(state, dt, coupling, y_measured=y_measured, alpha_phase=c.phase_stop_gain)
        # The limits act on the DMP state itself, so it continues from where the setpoint really is:
        # jerk, then acceleration, then the collision barrier (within the acceleration limit), then speed
        # (approached smoothly, then clipped).
        velocity = state.yd
        acceleration = (velocity - previous_velocity) / dt
        if c.max_jerk > 0.0:
            change = acceleration - previous_acceleration
            size, allowed = float(np.sqrt(change @ change)), c.max_jerk * dt
            if size > allowed:
                acceleration = previous_acceleration + change * (allowed / size)
                flags |= LimitFlag.JERK
        a_norm = float(np.sqrt(acceleration @ acceleration))
        if a_norm > c.max_acceleration:
            acceleration = acceleration * (c.max_acceleration / a_norm)
            flags |= LimitFlag.ACCELERATION
        correction = 0.0
        if c.barrier and self._barrier_obstacles:
            nominal = acceleration
            acceleration, barrier_flags = filter_acceleration(acceleration, self.position, previous_velocity,
                                                              self._barrier_obstacles, self._barrier_config(),
                                                              c.max_acceleration, goal=state.goal_target,
                                                              curvature_rows=self.curvature_rows)
            flags |= barrier_flags
            if barrier_flags & LimitFlag.BARRIER:
                change = acceleration - nominal
                correction = float(np.sqrt(change @ change))
        state.time_scale = slowed_time_scale(state.time_scale, correction, c.barrier_slowdown,
                                             c.barrier_slowdown_correction, c.barrier_slowdown_return, dt)
        speed = float(np.sqrt(previous_velocity @ previous_velocity))
        if speed > 0.0:  # approach the speed limit smoothly (SPEED_LIMIT_GAIN), then clip what is left
            along = float(acceleration @ previous_velocity) / speed
            bound = SPEED_LIMIT_GAIN * (c.max_velocity - speed)
            if along > bound:
                acceleration = acceleration - ((along - bound) / speed) * previous_velocity
                flags |= LimitFlag.VELOCITY
        velocity = previous_velocity + acceleration * dt
        v_norm = float(np.sqrt(velocity @ velocity))
        if v_norm > c.max_velocity:
            velocity = velocity * (c.max_velocity / v_norm)
            acceleration = (velocity - previous_velocity) / dt
            flags |= LimitFlag.VELOCITY
        self.position, self.velocity, self.acceleration = self.position + velocity * dt, velocity, acceleration
        flags |= self._apply_limits()
        self.last_coupling = coupling
        if flags & _NONFINITE:
            return flags
        state.y, state.yd, state.ydd = self.position.copy(), self.velocity.copy(), self.acceleration.copy()
        if state.t > state.tau and float(np.linalg.norm(self.position - state.goal_target)) < c.goal_tolerance \
                and v_norm < c.settle_speed:
            flags |= LimitFlag.GOAL_REACHED
        return flags

    def _barrier_config(self) -> BarrierConfig:
        c = self._config
        return BarrierConfig(enabled=c.barrier, margin=c.barrier_margin, k0=c.barrier_k0, k1=c.barrier_k1,
                             slide=c.barrier_slide, curvature=c.barrier_curvature)

    def _moving_step_compiled(self, dt: float) -> int:
        return self._compiled.step(self, dt)

    def _decelerate(self, dt, deceleration):
        speed = float(np.sqrt(self.velocity @ self.velocity))
        if speed == 0.0:
            self.acceleration = np.zeros(3)
        elif speed <= deceleration * dt:
            self.acceleration = -self.velocity / dt
            self.position = self.position + 0.5 * self.velocity * dt
            self.velocity = np.zeros(3)
        else:
            self.acceleration = -self.velocity * (deceleration / speed)
            new_velocity = self.velocity + self.acceleration * dt
            self.position = self.position + 0.5 * (self.velocity + new_velocity) * dt
            self.velocity = new_velocity
        if self.mode == Mode.STOPPING and speed <= deceleration * dt:
            self._hold(self.position, self.reason)

    def _apply_limits(self) -> int:
        """Workspace box and finiteness of the setpoint; returns ``LimitFlag`` bits."""
        c = self._config
        flags = 0
        lo, hi = np.asarray(c.workspace_min), np.asarray(c.workspace_max)
        if np.any(self.position < lo) or np.any(self.position > hi):
            clipped = np.clip(self.position, lo, hi)
            outward = (self.position != clipped)
            self.position = clipped
            self.velocity = np.where(outward, 0.0, self.velocity)
            self.acceleration = np.where(outward, 0.0, self.acceleration)
            flags |= LimitFlag.WORKSPACE
        if not (np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.velocity))
                and np.all(np.isfinite(self.acceleration))):
            if self.mode != Mode.MOVING:
                self._hold(self.measured_position, Reason.NONFINITE)
            flags |= LimitFlag.NONFINITE
        return flags


#: The moving tick's implementations; ``ControllerConfig.backend`` picks one.
MOVING_STEP = {"numpy": ReactiveController._moving_step_numpy,
               "compiled": ReactiveController._moving_step_compiled}
