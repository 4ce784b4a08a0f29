"""``JointCommandBridge``: Cartesian setpoints in, joint commands for a robot out.

The controller's setpoints (a position and velocity of the controlled point) become
joint positions and velocities at the robot's command rate, through the same IK
layer the simulator runs (``arm.tracker.KinematicArm``: damped least squares with
the links' null-space avoidance, thesis section 7.6). On top of the IK, per command:

1. the setpoint is carried one command period ahead at its velocity (a command is
   the posture to be in one period from now, as ``time_from_start`` says), and the IK
   integrates over the time from the last command's target to this one's: a late
   command catches up instead of leaving the arm behind the controller;
2. the change of the joint velocity is limited to ``max_joint_acceleration * dt``
   (scaled as a whole, so the joints keep their ratios);
3. the singularity guard (``bridge.singularity``) slows motion towards a singularity (after
   the acceleration limit: there, slowing down wins);
4. the positions stay within the URDF's limits less ``limit_margin`` and the speeds
   within ``velocity_scale`` of its velocity limits, or of ``joint_velocity_limits`` where
   lower (the IK's own limits, re-applied after 2 and 3).

The IK integrates its own reference from the last command, as MoveIt Servo does; the
measured joints seed it, and re-seed it on resuming after a hold if they are more than
``following_tolerance`` from the last command (the arm was moved). While tracking, measured
joints farther than that from every command of the ``following_window`` before they were
measured (their stamp: a late joint state is no fault) mean the
arm does not follow (a fault, a collision, a driver that dropped the commands): the bridge
holds for one window, then starts again from the measured posture, so the commands never
wind up away from the arm. (Re-seeding there instead, from measurements one joint-state period old, made the
commands jump back and saturated the wrist's torques.) A stale setpoint or stale joint
state holds the last commanded position at zero velocity. No rclpy here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Hashable, Optional, Sequence, Tuple

import numpy as np

from dmp_obstacle_avoidance.arm.ik import IKGains
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, joint_positions
from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
from dmp_obstacle_avoidance.arm.tracker import KinematicArm
from dmp_obstacle_avoidance.bridge.config import BridgeConfig
from dmp_obstacle_avoidance.bridge.singularity import condition_number, singularity_scale
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.geometry.workspace import setpoint_refusal

#: The link avoidance's update rate (``LinkAvoidanceConfig.every`` counts IK steps).
LINK_AVOIDANCE_RATE_HZ = 250.0


@dataclass
class JointCommand:
    """One command: joint positions and velocities in the arm's joint order."""
    positions: np.ndarray
    velocities: np.ndarray
    holding: bool
    reason: str                 # why it holds ("" while tracking)
    limits: Tuple[str, ...]     # the limits that acted on this command
    singularity_scale: float    # 1 = no slow-down
    condition_number: float     # of the end-effector Jacobian where the command starts


def load_arm(config: BridgeConfig) -> ArmModel:
    """The arm of ``robot_description``, else ``urdf_path``, else the iiwa (``ValueError`` with the reason)."""
    try:
        return ArmModel(config.urdf_path or None, config.end_effector_frame, config.tool_offset,
                        urdf_xml=config.robot_description or None)
    except Exception as exc:  # pinocchio raises several types for a URDF it cannot read
        source = "robot_description" if config.robot_description else (config.urdf_path or "the iiwa URDF")
        raise ValueError(f"cannot load the arm from {source}: {exc}") from None


class JointCommandBridge:
    """The IK layer between a Cartesian controller and a robot's joint interface."""

    def __init__(self, config: Optional[BridgeConfig] = None, arm: Optional[ArmModel] = None):
        self.config = c = (config or BridgeConfig()).validate()
        self.arm = arm or load_arm(c)
        n = self.arm.nq
        if c.q_rest and len(c.q_rest) != n:
            raise ValueError(f"q_rest has {len(c.q_rest)} values but the arm has {n} joints")
        self.dt = 1.0 / c.command_rate_hz
        gains = IKGains(position_gain=c.ik_position_gain, posture_gain=c.ik_posture_gain, damping=c.ik_damping,
                        limit_margin=c.limit_margin, velocity_scale=c.velocity_scale)
        links = LinkAvoidanceConfig(enabled=c.link_avoidance, influence=c.link_avoidance_influence,
                                    max_speed=c.link_avoidance_max_speed, swivel_search=c.link_avoidance_swivel_search,
                                    max_acceleration=c.link_avoidance_max_acceleration,
                                    every=max(1, int(round(c.command_rate_hz / LINK_AVOIDANCE_RATE_HZ))))
        if c.joint_velocity_limits and len(c.joint_velocity_limits) != n:
            raise ValueError(f"joint_velocity_limits has {len(c.joint_velocity_limits)} values but the arm has "
                             f"{n} joints")
        rest = np.array(c.q_rest, float) if c.q_rest else np.clip(np.zeros(n), self.arm.lower, self.arm.upper)
        self.kinematic = KinematicArm(self.arm, rest, orientation=c.orientation, gains=gains, link_avoidance=links,
                                      velocity_limit=c.joint_velocity_limits or None)
        self.ik = self.kinematic.ik
        self.max_speed = self.ik.max_speed
        self._rest_from_measurement = not c.q_rest
        self.lower = self.arm.lower + c.limit_margin
        self.upper = self.arm.upper - c.limit_margin
        self.measured: Optional[np.ndarray] = None
        self.measured_at = -np.inf
        self.setpoint: Optional[Tuple[np.ndarray, np.ndarray]] = None
        self.setpoint_at = -np.inf
        self.q_command: Optional[np.ndarray] = None
        self._last_target: Optional[float] = None  # when the last tracking command was to be reached
        self.qd_command = np.zeros(n)
        self.holding = True
        self.reason = "no joint_states yet"
        self.resyncs = 0
        # the commands of the last following_window (and a second more: joint states arrive late), with
        # the times they were issued at
        size = max(2, int(round((c.following_window + 1.0) * c.command_rate_hz)) + 1)
        self._recent = np.zeros((size, n))
        self._recent_times = np.full(size, np.inf)
        self._recent_count = 0
        self.measured_when = -np.inf  # when the measured posture was the arm's (its stamp, else its arrival)
        self._not_following_until = -np.inf
        self.not_following = 0
        self.limit_counts: Dict[str, int] = {}

    @property
    def joint_names(self) -> Sequence[str]:
        return self.arm.joint_names

    # ------------------------------------------------------------ inputs
    def update_joint_state(self, names, positions, now: float, measured: Optional[float] = None) -> Optional[str]:
        """The measured joints by name, arrived at ``now``, measured at ``measured`` (the message's stamp
        on this clock, if known) (``None``, or why they are refused: then nothing changes)."""
        q, reason = joint_positions(self.arm, names, positions)
        if reason:
            return reason
        if self.measured is None and self._rest_from_measurement:
            self.ik.q_rest = q.copy()
        self.measured, self.measured_at = q, float(now)
        self.measured_when = float(now) if measured is None else min(float(measured), float(now))
        return None

    def update_setpoint(self, position, velocity=None, now: float = 0.0) -> Optional[str]:
        """A Cartesian setpoint of the controlled point (``None``, or why it is refused; a refused
        one leaves the last in force)."""
        c = self.config
        reason = setpoint_refusal(position, velocity, None, c.shoulder, c.reach, c.min_height)
        if reason:
            return reason
        self.setpoint = (np.array(position, float), np.zeros(3) if velocity is None else np.array(velocity, float))
        self.setpoint_at = float(now)
        return None

    def set_obstacles(self, obstacles: Dict[Hashable, Obstacle]):
        self.kinematic.set_obstacles(obstacles)

    # ----------------------------------------------------------- command
    def command(self, now: float) -> Optional[JointCommand]:
        """The joint command for one period from ``now``; ``None`` before the first joint state
        (the arm's posture is unknown, so there is nothing safe to command)."""
        if self.measured is None:
            return None
        c, ik, dt = self.config, self.ik, self.dt
        if self.q_command is None:
            self._seed(self.measured)
        if now - self.measured_at > c.joint_state_timeout:
            return self._hold(f"joint_states older than {c.joint_state_timeout} s")
        if self.setpoint is None:
            return self._hold("no setpoint yet")
        if now - self.setpoint_at > c.setpoint_timeout:
            return self._hold(f"setpoint older than {c.setpoint_timeout} s")
        if now < self._not_following_until:
            return self._hold(self.reason)
        if self.holding and float(np.max(np.abs(self.measured - self.q_command))) > c.following_tolerance:
            self._seed(self.measured)  # resuming: the arm was moved while held
            self.resyncs += 1
        elif not self.holding:
            off = self._distance_to_recent(self.measured)
            if off > c.following_tolerance:
                self._not_following_until = now + c.following_window
                self.not_following += 1
                return self._hold(f"the arm does not follow: {off:.3f} rad from every command of the "
                                  f"{c.following_window} s before it was measured")
        position, velocity = self.setpoint
        target = now + dt
        if self._last_target is not None:  # late (or early) ticks: the time this command covers
            dt = min(max(target - self._last_target, 0.25 * self.dt), 5.0 * self.dt)
        ahead = min(max(target - self.setpoint_at, 0.0), c.setpoint_timeout)
        q_before, qd_before = self.q_command, self.qd_command
        q_ik, qd_ik, _, limits = ik.step(position + ahead * velocity, velocity, dt)
        kappa_now = condition_number(ik.jacobian)  # the IK's Jacobian, at q_before
        limits = list(limits)
        qd = qd_ik.copy()
        scale = 1.0
        if kappa_now > c.singularity_slowdown:  # near one: is this step going towards it?
            kappa_ahead = condition_number(self.arm.jacobian(q_ik))
            scale = singularity_scale(kappa_now, kappa_ahead, c.singularity_slowdown, c.singularity_stop)
        change = qd - qd_before
        largest = float(np.max(np.abs(change)))
        if largest > c.max_joint_acceleration * dt:
            qd = qd_before + change * (c.max_joint_acceleration * dt / largest)
            limits.append("joint_acceleration")
        if scale < 1.0:  # after the acceleration limit: towards a singularity, slowing down wins
            qd *= scale
            limits.append("singularity")
        speed = float(np.max(np.abs(qd) / self.max_speed))
        if speed > 1.0:
            qd /= speed
            limits.append("joint_velocity")
        q = np.clip(q_before + dt * qd, self.lower, self.upper)
        if np.any(q != q_before + dt * qd):
            limits.append("joint_position")
        qd = (q - q_before) / dt
        ik.q_ref, ik.qd_ref, ik.qdd_ref = q, qd.copy(), (qd - qd_before) / dt
        self.q_command, self.qd_command = q.copy(), qd.copy()
        slot = self._recent_count % len(self._recent)
        self._recent[slot], self._recent_times[slot] = q, now
        self._recent_count += 1
        self._last_target = target
        self.holding, self.reason = False, ""
        for name in limits:
            self.limit_counts[name] = self.limit_counts.get(name, 0) + 1
        return JointCommand(q, qd, False, "", tuple(dict.fromkeys(limits)), scale, kappa_now)

    def _distance_to_recent(self, q) -> float:
        """The measured posture's distance (largest joint) to the nearest of the commands the arm
        could have been following when it was measured: those issued in the ``following_window``
        before the measurement (not before its arrival: a late joint state is no fault). 0 when no
        command is that old yet."""
        count = min(self._recent_count, len(self._recent))
        times = self._recent_times[:count]
        when = self.measured_when
        chosen = (times <= when) & (times >= when - self.config.following_window)
        if not np.any(chosen):
            return 0.0
        return float(np.min(np.max(np.abs(self._recent[:count][chosen] - q), axis=1)))

    def _seed(self, q):
        q = np.clip(q, self.lower, self.upper)
        self.ik.reset(q)
        self.kinematic.link_repulsion.reset()
        self.q_command, self.qd_command = q.copy(), np.zeros(self.arm.nq)
        self._recent_count = 0
        self._recent_times[:] = np.inf
        self._last_target = None

    def _hold(self, reason: str) -> JointCommand:
        ik = self.ik
        self.qd_command[:] = 0.0
        ik.q_ref = self.q_command.copy()
        ik.qd_ref[:] = 0.0
        ik.qdd_ref[:] = 0.0
        self.holding, self.reason = True, reason
        self._last_target = None
        return JointCommand(self.q_command.copy(), np.zeros(self.arm.nq), True, reason, (), 1.0, float("nan"))
