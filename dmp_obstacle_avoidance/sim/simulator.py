"""The arm simulator: Cartesian setpoints -> differential IK -> computed torque
-> PyBullet physics, one 1 ms step at a time (thesis section 7.6).

No rclpy here; the ``iiwa_sim`` node only converts messages and calls this.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Hashable, Optional

import numpy as np
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.geometry.workspace import setpoint_refusal
from dmp_obstacle_avoidance.sim.computed_torque import ComputedTorqueController
from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.arm.ik import IKGains
from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
from dmp_obstacle_avoidance.arm.tracker import KinematicArm
from dmp_obstacle_avoidance.sim.physics import PyBulletArm
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, joint_positions, quaternion_xyzw


@dataclass
class SimConfig:
    q_init: list = field(default_factory=lambda: list(DEFAULT_Q))
    orientation: Optional[list] = field(default_factory=lambda: list(DOWN))
    tool_offset: list = field(default_factory=lambda: list(FLANGE_TOOL_OFFSET))
    time_step: float = 0.001
    kp: float = 400.0
    kd: float = 40.0
    ik: IKGains = field(default_factory=IKGains)
    command_timeout: float = 0.05
    shoulder: list = field(default_factory=lambda: [0.0, 0.0, 0.36])
    reach: float = 0.95  # metres from the shoulder a setpoint may be
    min_height: float = 0.02
    link_avoidance: LinkAvoidanceConfig = field(default_factory=LinkAvoidanceConfig)
    #: cartesian: setpoints through the IK layer here | joint: joint commands (an arm bridge in front)
    command_interface: str = "cartesian"


@dataclass
class JointCommandTarget:
    """The joint interpolator of a position-controlled arm, in front of the computed-torque
    control (joint mode).

    A command ``(q_c, qd_c)`` to be reached ``duration`` after it arrived (``start``) defines
    the moving target ``q_c + qd_c (t - start - duration)``: the command, carried on at its
    velocity before and after its time. The reference follows it as a critically damped
    second-order filter, ``qdd = w^2 (target - q) + 2 w (qd_c - qd)`` (``bandwidth`` w), so
    commands that arrive late, bunched or not at all for a while leave it smooth. (A cubic
    from the reference to each command, as joint_trajectory_controller splines one point,
    needed up to 675 rad/s^2 for a command 3 ms late at 0.6 rad/s, saturated the wrist's
    torques and let it drift 0.27 rad.)"""
    position: np.ndarray
    velocity: np.ndarray
    start: float
    duration: float
    bandwidth: float = 50.0  # rad/s: a 20 ms time constant, far below the 1 kHz control's

    def reference(self, t: float, q: np.ndarray, qd: np.ndarray, dt: float):
        """``(q, qd, qdd)`` one step ``dt`` on from the reference ``(q, qd)`` at ``t``."""
        w = self.bandwidth
        target = self.position + self.velocity * (t - self.start - self.duration)
        qdd = w * w * (target - q) + 2.0 * w * (self.velocity - qd)
        qd_next = qd + dt * qdd
        return q + dt * qd_next, qd_next, qdd


@dataclass
class ArmState:
    t: float
    q: np.ndarray
    qd: np.ndarray
    ee_position: np.ndarray
    ee_velocity: np.ndarray
    ee_orientation: np.ndarray
    holding: bool
    limits: tuple


class ArmSimulator:
    def __init__(self, config: SimConfig = None):
        self.config = config or SimConfig()
        c = self.config
        self.arm = ArmModel(tool_offset=c.tool_offset)
        self.world = PyBulletArm(c.q_init, c.time_step)
        if self.world.joint_names != self.arm.joint_names:
            raise RuntimeError(f"joint order differs: PyBullet {self.world.joint_names} "
                               f"vs pinocchio {self.arm.joint_names}")
        # the IK layer (arm.tracker), in front of the computed-torque control
        self.kinematic = KinematicArm(self.arm, c.q_init, orientation=c.orientation, gains=c.ik,
                                      link_avoidance=c.link_avoidance)
        self.ik, self.link_repulsion = self.kinematic.ik, self.kinematic.link_repulsion
        self.ik.link_repulsion = None  # settling the orientation below ignores obstacles
        self.control = ComputedTorqueController(self.arm, c.kp, c.kd)
        self.t = 0.0
        self._command = None  # (position, velocity, stamp)
        self._joint_target = None    # joint mode: the last command's target (JointCommandTarget)
        self.limits = ()
        self.holding = True
        self.torque = np.zeros(self.arm.nq)
        self.dynamics_error = self.verify_dynamics()
        if c.orientation is not None:
            self._settle_orientation()
        self.ik.link_repulsion = self.link_repulsion  # after settling: placing the arm ignores obstacles

    def verify_dynamics(self, tolerance: float = 1e-4) -> float:
        """One free PyBullet step from a moving state must equal pinocchio's
        undamped forward dynamics: proves damping is zero and both models agree.
        Returns the joint-velocity mismatch (rad/s); raises past ``tolerance``."""
        q0 = np.array(self.config.q_init, float)
        qd0 = np.linspace(0.8, -0.8, self.arm.nq)
        tau = np.linspace(-5.0, 5.0, self.arm.nq)
        self.world.reset(q0, qd0)
        self.world.step(tau)
        _, qd1 = self.world.joint_state()
        qdd = self.arm.forward_dynamics(q0, qd0, tau)
        error = float(np.max(np.abs(qd1 - (qd0 + self.config.time_step * qdd))))
        self.world.reset(q0)
        if error > tolerance:
            raise RuntimeError(f"PyBullet and pinocchio dynamics differ by {error:.2e} rad/s in one step "
                               "(joint damping not zero, or a different model)")
        return error

    def _settle_orientation(self, steps: int = 3000):
        """Run the IK alone (no physics) to the configured orientation at the
        start position, then place the arm there at rest."""
        self.place_at(self.arm.ee_position(self.ik.q_ref), steps)

    def place_at(self, position, steps: int = 3000, posture=None, orientation=None) -> float:
        """Put the arm at rest with the tool at ``position`` (held orientation),
        by running the IK alone (no physics), and drop any command. Returns the
        remaining position error (m); a scene's start is placed this way.
        The IK starts from ``q_init`` each time: the same target gives the same
        posture (the null space), whatever ran before.

        ``posture`` (7 joint angles) replaces ``q_init`` for this placement, both
        where the IK starts and the rest posture its null space pulls towards:
        another of the arm's redundant postures at the same target.
        ``orientation`` (x, y, z, w) is the tool's orientation for this placement
        instead of the configured one. Both are restored afterwards."""
        error = self.kinematic.place_at(position, self.config.time_step, steps, posture, orientation)
        self.world.reset(self.ik.q_ref)
        self._command = None
        self._joint_target = None
        self.holding = True
        return error

    def close(self):
        self.world.close()

    # ------------------------------------------------------------ commands
    def check_setpoint(self, position, velocity=None, acceleration=None) -> Optional[str]:
        """``None`` if the setpoint is acceptable, else the reason it is refused."""
        c = self.config
        return setpoint_refusal(position, velocity, acceleration, c.shoulder, c.reach, c.min_height)

    def command(self, position, velocity=None, acceleration=None, stamp: float = None) -> Optional[str]:
        """Accept a Cartesian setpoint (refused ones leave the last command in force)."""
        if self.config.command_interface != "cartesian":
            return "setpoints need command_interface cartesian (this arm takes joint commands)"
        reason = self.check_setpoint(position, velocity, acceleration)
        if reason is None:
            self._command = (np.array(position, float),
                             np.zeros(3) if velocity is None else np.array(velocity, float),
                             self.t if stamp is None else float(stamp))
        return reason

    def command_joints(self, positions, velocities=None, duration: float = None) -> Optional[str]:
        """Accept a joint command (joint mode), in the arm's joint order: reach ``positions`` (and
        ``velocities``, if given) ``duration`` s after it arrives, as a ros2_control
        joint_trajectory_controller does with a one-point trajectory of zero stamp (start on
        arrival). Positions alone (a forward position controller's) are reached after the interval
        of the last two commands, at its speed. Refused (``str``, the reason) if not finite or
        outside the URDF's position or velocity limits; the last command then stays in force.

        The reference follows the commands through ``JointCommandTarget``, smooth when they
        arrive late or bunched."""
        if self.config.command_interface != "joint":
            return "joint commands need command_interface joint"
        q = np.asarray(positions, float)
        arm = self.arm
        if q.shape != (arm.nq,) or not np.all(np.isfinite(q)):
            return f"positions must be {arm.nq} finite values"
        outside = (q < arm.lower) | (q > arm.upper)
        if np.any(outside):
            k = int(np.flatnonzero(outside)[0])
            return (f"{arm.joint_names[k]} = {q[k]:.4f} is outside its limits "
                    f"[{arm.lower[k]:.4f}, {arm.upper[k]:.4f}]")
        qd = None
        if velocities is not None and len(velocities):
            qd = np.asarray(velocities, float)
            if qd.shape != (arm.nq,) or not np.all(np.isfinite(qd)):
                return f"velocities must be {arm.nq} finite values"
            if np.any(np.abs(qd) > arm.velocity_limit):
                return "a joint velocity exceeds its URDF limit"
        now, step, last = self.t, self.config.time_step, self._joint_target
        if duration is None or duration <= 0.0:  # positions alone: the interval of the commands
            duration = min(max(now - last.start, step), 0.05) if last is not None else 4 * step
        duration = max(float(duration), step)
        if qd is None:
            previous = last.position if last is not None else self.ik.q_ref
            qd = np.clip((q - previous) / duration, -arm.velocity_limit, arm.velocity_limit)
        self._joint_target = JointCommandTarget(q.copy(), qd.copy(), now, duration)
        self._command = (None, None, now)
        return None

    def command_named_joints(self, names, positions, velocities=(), duration: float = None) -> Optional[str]:
        """``command_joints`` with the joints named (a JointTrajectory's order, any order; all of the
        arm's joints): refused if a name is unknown or missing, or the lengths differ."""
        names = list(names)
        unknown = [name for name in names if name not in self.arm.joint_names]
        if unknown:
            return f"unknown joints: {', '.join(unknown)} (the arm's: {', '.join(self.arm.joint_names)})"
        q, reason = joint_positions(self.arm, names, positions)
        if reason:
            return reason
        qd = None
        if len(velocities):
            if len(velocities) != len(names):
                return f"{len(names)} joint names but {len(velocities)} velocities"
            order = [names.index(name) for name in self.arm.joint_names]
            qd = np.array([velocities[k] for k in order], float)
        return self.command_joints(q, qd, duration)

    def set_obstacles(self, obstacles: Dict[Hashable, Obstacle]):
        self.world.set_obstacles(obstacles)
        self.link_repulsion.set_obstacles(obstacles)

    # ---------------------------------------------------------------- step
    def step(self, now: float = None) -> None:
        """One physics step; ``now`` (s) judges command freshness (default: sim time)."""
        c = self.config
        now = self.t if now is None else now
        q, qd = self.world.joint_state()
        fresh = self._command is not None and now - self._command[2] <= c.command_timeout
        if fresh and self._joint_target is not None:  # joint mode: the interpolator towards the last command
            ik = self.ik
            q_d, qd_d, qdd_d = self._joint_target.reference(now, ik.q_ref, ik.qd_ref, c.time_step)
            ik.q_ref, ik.qd_ref, ik.qdd_ref = q_d, qd_d, qdd_d
            self.limits = ()
            self.holding = False
        elif fresh:
            # The setpoint carried on at its velocity until it times out: between setpoints (the node
            # steps the physics in batches on a busy machine; a late controller sends fewer) the IK's
            # target moves on, not back. That velocity is one the controller's barrier let through:
            # it keeps h' >= -lambda h (lambda = 15 1/s), so over command_timeout (50 ms < 1 / lambda)
            # a point carried on keeps h >= (1 - lambda t) h > 0 from an obstacle at its own velocity,
            # where a target held still would wait in a moving obstacle's way.
            position, velocity, stamp = self._command
            target = position + velocity * max(now - stamp, 0.0)
            q_d, qd_d, qdd_d, self.limits = self.ik.step(target, velocity, c.time_step)
            self.holding = False
        else:
            if not self.holding:  # just went stale: freeze the reference where it is
                self.ik.qd_ref[:] = 0.0
                self.ik.qdd_ref[:] = 0.0
            self.holding = True
            q_d, qd_d, qdd_d = self.ik.q_ref, self.ik.qd_ref, self.ik.qdd_ref
        self.torque, saturated = self.control.torque(q, qd, q_d, qd_d, qdd_d)
        if saturated:
            self.limits = tuple(self.limits) + ("torque",)
        self.world.step(self.torque)
        self.t += c.time_step

    def state(self) -> ArmState:
        q, qd = self.world.joint_state()
        placement, J = self.arm.placement_and_jacobian(q)  # one kinematics pass for pose and velocity
        position = placement.translation.copy()
        velocity = J[:3] @ qd
        orientation = quaternion_xyzw(placement.rotation)
        return ArmState(self.t, q, qd, position, velocity, orientation, self.holding, tuple(self.limits))

    def clearance(self, max_distance: float = 2.0):
        """Arm-obstacle clearance searched up to ``max_distance`` (farther reads as that)."""
        return self.world.clearance(max_distance)


