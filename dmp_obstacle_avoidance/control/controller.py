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
``max_acceleration``, within 67 ms from 0.5 m/s, inside the collision barrier
(a moving obstacle pushes the braked setpoint aside); fresh states resume the
*same* movement from the held setpoint with its phase and goal).

The arm is measured (``update_joint_state``): its links' capsules, from the
URDF, each get barrier rows (``control.link_rows``) while ``arm_rows`` is on.
Before the first joint states the controller runs with the tool alone (or,
with ``require_joint_states``, holds); joint states that go stale during a
movement pause it (``Reason.JOINT_STATES_STALE``) as a stale end-effector
state does, since the links' rows would describe an arm that has moved.

The obstacles and the tool points are an ``ObstacleSet``; the moving tick has
two implementations behind ``control.moving_step.MOVING_STEP``.
"""
from __future__ import annotations

import math
from typing import Hashable, Optional

import numpy as np

from dmp_obstacle_avoidance.arm.measured_arm import measured_arm
from dmp_obstacle_avoidance.common.limits import LimitFlag
from dmp_obstacle_avoidance.common.vectors import is_finite_vector3
from dmp_obstacle_avoidance.control.barrier import filter_acceleration, link_conditions
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters
from dmp_obstacle_avoidance.control.link_rows import LinkRows
from dmp_obstacle_avoidance.control.modes import Mode, Reason
from dmp_obstacle_avoidance.control.moving_step import MOVING_STEP, barrier_config
from dmp_obstacle_avoidance.control.obstacle_layout import ObstacleLayout
from dmp_obstacle_avoidance.control.obstacle_set import ObstacleSet
from dmp_obstacle_avoidance.control.setpoint import Setpoint
from dmp_obstacle_avoidance.coupling.models import CouplingModel
from dmp_obstacle_avoidance.dmp import DMP
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.perception.config import PointsConfig
from dmp_obstacle_avoidance.perception.tracking import ClusterKey

_NONFINITE, _GOAL_REACHED = int(LimitFlag.NONFINITE), int(LimitFlag.GOAL_REACHED)


class ReactiveController:
    """DMP + coupling model + obstacle registry + measured end-effector state."""

    def __init__(self, dmp: Optional[DMP] = None, coupling: Optional[CouplingModel] = None,
                 config: Optional[ControllerConfig] = None):
        self._config = (config or ControllerConfig()).validate()
        self.dmp = dmp if dmp is not None else DMP.minimum_jerk(1.0)
        self.coupling = coupling if coupling is not None else CouplingParameters().hand_tuned()
        c = self._config
        self.measured_arm = measured_arm(c.robot_description, c.urdf_path, c.end_effector_frame, c.tool_offset) \
            if c.arm_rows else None
        self.obstacle_set = ObstacleSet(self._config, self._locate, self.measured_arm)
        self.link_rows = LinkRows()
        self.joint_time = -math.inf     # stamp of the last joint states accepted
        self.braking_link = ""          # the link the barrier last braked for ("" none)
        self.registry = self.obstacle_set.registry
        self.mode = Mode.WAITING
        self.reason = Reason.NO_STATE
        self.state = None               # DMPState of the running (or paused) movement
        self.goal = None
        self.measured_position = None
        self.measured_velocity = np.zeros(3)
        self.measured_time = -math.inf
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
        self.cloud_obstacles = None     # perception.pipeline.CloudObstacles, once enable_points
        self.last_cloud = None          # its last CloudResult

    # ------------------------------------------------------------- config
    @property
    def config(self) -> ControllerConfig:
        return self._config

    @config.setter
    def config(self, config: ControllerConfig):
        config = config.validate()
        if config.arm_rows and self.measured_arm is None:
            self.measured_arm = measured_arm(config.robot_description, config.urdf_path, config.end_effector_frame,
                                             config.tool_offset)
            self.obstacle_set.measured_arm = self.measured_arm
        self._config = config
        self.obstacle_set.set_config(self._config)
        if self.cloud_obstacles is not None:
            self.cloud_obstacles.workspace = (np.asarray(config.workspace_min, float),
                                              np.asarray(config.workspace_max, float))

    def set_coupling_safety(self, safety):
        """Replace the coupling's safety filter (clamp, projection); the next tick uses it."""
        self.coupling.safety = safety

    @property
    def backend(self) -> str:
        """The moving-step implementation in use: ``compiled`` or ``numpy``
        (``compiled`` falls back to ``numpy`` for a coupling it cannot pack)."""
        if self._config.backend == "compiled" and self.compiled_tick() is not None:
            return "compiled"
        return "numpy"

    def compiled_tick(self):
        """The compiled tick's runner (``compiled.runner.CompiledTick``), built on first use;
        ``None`` for a coupling it cannot pack."""
        if self._compiled is None:
            from dmp_obstacle_avoidance.compiled.runner import CompiledTick
            self._compiled = CompiledTick.build(self) or False
        return self._compiled or None

    def warm_up(self):
        """Compile (or load from numba's cache) the kernels now -- the tick's and the measured
        arm's -- not on the first tick of a movement or the first joint states; the node calls
        this before its timer starts."""
        runner = self.compiled_tick() if self._config.backend == "compiled" else None
        if runner is not None:
            runner.warm_up()
        if self.measured_arm is not None:
            self.measured_arm.warm_up()
        if self.cloud_obstacles is not None:
            self.cloud_obstacles.warm_up()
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
            self.obstacle_set.set_tool_orientation(orientation / size)
        return None

    def update_joint_state(self, names, positions, stamp: float, measured: Optional[float] = None) -> Optional[str]:
        """The arm's measured joint positions by name (a ``sensor_msgs/JointState``'s); refused
        (the reason) when a joint of the model is missing or named twice, a position is not
        finite or past its limits, or the stamp is older than the last one accepted. Without
        ``arm_rows`` (and without clouds to self-filter) they are ignored. ``measured``: when they
        were measured, on the clouds' clock (default ``stamp``), for the self-filter."""
        arm = self.measured_arm if self._config.arm_rows else None
        body = self.cloud_obstacles.arm_body if self.cloud_obstacles is not None else None
        if arm is None and body is None:
            return None
        if not math.isfinite(stamp):
            return "joint_states stamp is not finite"
        if stamp < self.joint_time:
            return "joint_states are older than the last ones (out of order)"
        q, reason = (arm or body.arm).joint_positions(names, positions)
        if reason:
            return reason
        if arm is not None:
            arm.update(q, setpoint=self.position)
        if body is not None:
            body.record(q, stamp if measured is None else measured)
        self.joint_time = float(stamp)
        return None

    # ------------------------------------------------------- point clouds
    def enable_points(self, config: PointsConfig):
        """Take obstacles from point clouds (``update_points``): the pipeline
        (``perception.pipeline.CloudObstacles``) with the arm's body for its self-filter."""
        from dmp_obstacle_avoidance.arm.self_filter import ArmBody
        from dmp_obstacle_avoidance.perception.pipeline import CloudObstacles
        c = self._config
        arm = measured_arm(c.robot_description, c.urdf_path, c.end_effector_frame, c.tool_offset)  # its own posture
        workspace = (np.asarray(c.workspace_min, float), np.asarray(c.workspace_max, float))
        self.cloud_obstacles = CloudObstacles(config, workspace, ArmBody(arm))

    def update_points(self, points, stamp: float, now: float, age: float = 0.0, in_world: bool = False):
        """One cloud (``(N, 3)`` or ``(H, W, 3)``, the camera's frame unless ``in_world``) stamped
        ``stamp`` (the joint states' clock), ``age`` s old: its clusters become the obstacles
        ``ClusterKey(track)``, each living ``points_timeout`` unless seen again. Returns the
        ``CloudResult`` and the refusals (reasons)."""
        pipeline = self.cloud_obstacles
        result = pipeline.process(points, stamp, age, in_world)
        if result.refused:
            return result, []
        lifetime = pipeline.config.points_timeout
        refused = []
        for key, ob in result.obstacles.items():
            reason = self.obstacle_set.upsert(ClusterKey(key), ob, now, lifetime)
            if reason:
                refused.append(f"cluster {key}: {reason}")
        for key in [k for k in self.cloud_clusters() if k.track not in pipeline.tracker.tracks]:
            self.registry.delete(key)  # its track ended
        self.last_cloud = result
        return result, refused

    def cloud_clusters(self):
        """``{ClusterKey: obstacle}``: the obstacles the point clouds gave, now."""
        return {k: ob for k, ob in self.registry.as_dict().items() if isinstance(k, ClusterKey)}

    @property
    def arm_status(self) -> str:
        """How the arm is known: ``off`` (no arm rows), ``tool alone`` (no joint states yet),
        ``measured`` or ``stale``."""
        if self.measured_arm is None or not self._config.arm_rows:
            return "off"
        if self.joint_time == -math.inf:
            return "tool alone: no joint_states yet"
        return "measured" if self.reason is not Reason.JOINT_STATES_STALE else "stale"

    def _joint_states_missing(self, now: float) -> Optional["Reason"]:
        """The reason the movement must not run for lack of joint states, or ``None``."""
        c = self._config
        if self.measured_arm is None or not c.arm_rows:
            return None
        if self.joint_time == -math.inf:
            return Reason.NO_JOINT_STATES if c.require_joint_states else None
        return Reason.JOINT_STATES_STALE if now - self.joint_time > c.joint_state_timeout else None

    def set_goal(self, goal, force: bool = False) -> Optional[str]:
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

    def start(self) -> Optional[str]:
        """Replay the default movement of the config from where the arm is."""
        return self.set_goal(self._config.default_goal, force=True)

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

    # The obstacle verbs (``ObstacleSet``): a marker conversion (or any caller) updates the
    # controller's obstacles through these, never its registry.
    def upsert_obstacle(self, key: Hashable, obstacle: Obstacle, now: float, lifetime: float = 0.0,
                        signature: Optional[tuple] = None) -> Optional[str]:
        """Add or replace the obstacle under ``key``; refused (the reason) when too wide."""
        return self.obstacle_set.upsert(key, obstacle, now, lifetime, signature)

    def refresh_obstacle(self, key: Hashable, signature: tuple, now: float, lifetime: float = 0.0) -> bool:
        return self.registry.refresh(key, signature, now, lifetime)

    def delete_obstacle(self, key: Hashable) -> bool:
        return self.registry.delete(key)

    def clear_obstacles(self, namespace: Optional[str] = None):
        """A marker DELETEALL: the markers' obstacles (of ``namespace``); the clouds' stay."""
        for key in [k for k in self.registry.as_dict() if not isinstance(k, ClusterKey)
                    and (namespace is None or (isinstance(k, tuple) and k[0] == namespace))]:
            self.registry.delete(key)

    @property
    def obstacles_version(self) -> int:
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
        self.position = np.array(position, float)
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)
        self.state = None

    def _begin(self, goal):
        start = self.position if self.position is not None else self.measured_position
        self.state = self.dmp.start(start, goal, self._config.movement_duration, yd0=self.velocity)
        self.movement_index += 1
        self.pauses = 0
        self.braking_link = ""
        if self.mode != Mode.PAUSED:  # a paused controller starts the new movement when states return
            self.mode, self.reason = Mode.MOVING, Reason.MOVING

    def obstacle_layout(self) -> ObstacleLayout:
        """The rows the tick sees (``control.obstacle_layout``), current for the setpoint."""
        return self.obstacle_set.layout()

    def obstacles(self):
        """Every row of ``obstacle_layout()`` as an obstacle object, in row order (the numpy tick's input)."""
        return self.obstacle_set.objects()

    def current_link_rows(self):
        """The measured arm's link rows (``compiled.links``) for the considered obstacles: none
        without ``arm_rows`` or joint states."""
        if not self._arm_rows_on():
            return self.link_rows.rows[:0]
        return self.link_rows.current(self.obstacle_layout(), self.measured_arm)

    def current_barrier_rows(self):
        """``current_link_rows`` and, with ``joint_limit_rows``, the measured arm's joint-limit rows
        (``compiled.links``): the rows both ticks' barriers project on."""
        if not self._arm_rows_on():
            return self.link_rows.rows[:0]
        return self.link_rows.barrier_rows(self.obstacle_layout(), self.measured_arm, self._config.joint_limit_rows)

    def _arm_rows_on(self) -> bool:
        arm, c = self.measured_arm, self._config
        return arm is not None and c.arm_rows and arm.q is not None and c.barrier

    def record_brake(self, capsule: int):
        """The barrier braked for row name ``capsule`` (``MeasuredArm.row_names``: a link, or a joint's
        limit; -1: it did not brake for the arm)."""
        if capsule >= 0:
            self.braking_link = self.measured_arm.row_names[capsule]
            key = f"link_brake:{self.braking_link}"
            self.limit_counts[key] = self.limit_counts.get(key, 0) + 1

    @property
    def tool_points(self) -> np.ndarray:
        """``(m, 4)``: the arm points' world positions (at the last setpoint) and radii: the
        controlled point and the tool points."""
        return self.obstacle_set.arm_points()

    @property
    def over_budget(self) -> int:
        """Obstacles within reach beyond ``obstacle_budget`` (> 0: the movement brakes)."""
        return self.obstacle_set.over_budget

    def _locate(self):
        return (self.position if self.position is not None else self.measured_position), self.measured_position

    # --------------------------------------------------------------- tick
    def tick(self, now: float, dt: float) -> Optional[Setpoint]:
        """One control step; ``None`` until an end-effector state has arrived."""
        c = self._config
        if self.measured_position is None:
            return None
        dt = min(max(float(dt), 0.0), c.max_dt) if math.isfinite(dt) else 0.0
        self.registry.prune(now)
        self.registry.predict(now, c.obstacle_prediction_period, c.obstacle_prediction_horizon)
        if self.mode == Mode.WAITING:
            self._hold(self.measured_position, Reason.HOLDING)
            if self._resume_goal is not None:
                goal, self._resume_goal = self._resume_goal, None
                self.set_goal(goal, force=True)

        stale = now - self.measured_time > c.ee_timeout
        # A tick after a stall of the controller itself longer than the timeout cannot
        # tell a dead feed from states still queued behind the stall: it judges on the next.
        late = now - self._previous_tick > c.ee_timeout
        self._previous_tick = now
        if self.mode in (Mode.MOVING, Mode.PAUSED):
            self.obstacle_set.select_if_stale(self.position)
        joints = self._joint_states_missing(now) if not late else None
        if self.mode == Mode.MOVING and ((stale and not late) or self.over_budget or joints):
            self._pause(Reason.STALE if stale else (joints or Reason.OBSTACLE_BUDGET))
        elif self.mode == Mode.PAUSED:
            if not stale and not self.over_budget and not joints:
                self._resume()
            else:
                self.reason = Reason.STALE if stale else (joints or Reason.OBSTACLE_BUDGET)

        flags = 0
        coupling = None
        if self.mode == Mode.MOVING and dt > 0:
            flags = MOVING_STEP[self.backend](self, dt)
            coupling = self.last_coupling
            if flags & _NONFINITE:
                # cannot happen with finite inputs; if it does, hold the last measured position
                self._hold(self.measured_position, Reason.NONFINITE)
            elif flags & _GOAL_REACHED:
                self._hold(self.position, Reason.GOAL_REACHED)
        else:
            barrier_flags = 0
            if self.mode in (Mode.STOPPING, Mode.PAUSED) and dt > 0:
                barrier_flags = self._decelerate(dt, c.max_acceleration)
            elif self.mode == Mode.HOLDING and stale != (self.reason == Reason.STALE):
                self.reason = Reason.STALE if stale else Reason.HOLDING
            flags = barrier_flags | self.apply_limits()
        for name in LimitFlag.names(flags):
            self.limit_counts[name] = self.limit_counts.get(name, 0) + 1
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

    def _decelerate(self, dt, deceleration) -> int:
        """Brake the setpoint to rest at ``deceleration`` (a pause or a stop), within the collision
        barrier: the DMP is frozen, the obstacles are not, and a moving obstacle must not find a
        sitting arm (the brake is projected onto the same conditions as a moving tick's command,
        without the slide: nothing is to be reached). Returns ``LimitFlag`` bits of the barrier."""
        speed = float(np.sqrt(self.velocity @ self.velocity))
        if speed == 0.0:
            brake = np.zeros(3)
        elif speed <= deceleration * dt:
            brake = -self.velocity / dt
        else:
            brake = -self.velocity * (deceleration / speed)
        guarded, flags = self._barrier_on_brake(brake)
        if flags:
            velocity, self.acceleration = self.velocity + guarded * dt, guarded
        else:  # at rest this tick exactly, or slower by the brake
            velocity = np.zeros(3) if speed <= deceleration * dt else self.velocity + brake * dt
            self.acceleration = brake
        self.position = self.position + 0.5 * (self.velocity + velocity) * dt
        self.velocity = velocity
        if self.mode == Mode.STOPPING and not flags and speed <= deceleration * dt:
            self._hold(self.position, self.reason)
        return flags

    def _barrier_on_brake(self, brake):
        """``(acceleration, LimitFlag bits)``: ``brake`` through the barrier (``moving_step``'s
        conditions at the setpoint), bits 0 where no condition binds."""
        c = self._config
        if not c.barrier:
            return brake, 0
        layout = self.obstacle_layout()
        self.obstacles()  # brings obstacle_set.barrier_objects up to date with the layout
        objects, link_rows = self.obstacle_set.barrier_objects, self.current_barrier_rows()
        if not objects and not len(link_rows):
            return brake, 0
        config = barrier_config(c)
        goal = None if self.state is None else self.state.goal_target
        links = link_conditions(link_rows, layout.considered, self.position, self.velocity, config, goal=goal)
        guarded, flags, braked = filter_acceleration(brake, self.position, self.velocity, objects, config,
                                                     c.max_acceleration, curvature_rows=layout.curvature_rows,
                                                     links=links)
        self.record_brake(braked)
        return guarded, int(flags)

    def apply_limits(self) -> int:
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


