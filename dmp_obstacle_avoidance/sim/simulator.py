"""The arm simulator: Cartesian setpoints -> differential IK -> computed torque
-> PyBullet physics, one 1 ms step at a time (thesis section 7.6).

No rclpy here; the ``iiwa_sim`` node only converts messages and calls this.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Hashable, Optional

import numpy as np
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.sim.computed_torque import ComputedTorqueController
from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.arm.ik import IKGains
from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig
from dmp_obstacle_avoidance.arm.tracker import KinematicArm
from dmp_obstacle_avoidance.sim.physics import PyBulletArm
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, quaternion_xyzw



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
        self.holding = True
        return error

    def close(self):
        self.world.close()

    # ------------------------------------------------------------ commands
    def check_setpoint(self, position, velocity=None, acceleration=None) -> Optional[str]:
        """``None`` if the setpoint is acceptable, else the reason it is refused
        (plain float arithmetic: it runs for every setpoint message)."""
        for name, value in (("position", position), ("velocity", velocity), ("acceleration", acceleration)):
            # inf or nan anywhere makes the sum non-finite (finite setpoints are far from overflowing it)
            if value is not None and not math.isfinite(value[0] + value[1] + value[2]):
                return f"{name} is not finite"
        sx, sy, sz = self.config.shoulder
        if math.sqrt((position[0] - sx) ** 2 + (position[1] - sy) ** 2 + (position[2] - sz) ** 2) \
                > self.config.reach:
            return (f"position {np.round(np.asarray(position, float), 3).tolist()} is out of reach "
                    f"({self.config.reach} m from the shoulder)")
        if position[2] < self.config.min_height:
            return f"position z = {position[2]:.3f} m is below the floor margin"
        return None

    def command(self, position, velocity=None, acceleration=None, stamp: float = None) -> Optional[str]:
        """Accept a Cartesian setpoint (refused ones leave the last command in force)."""
        reason = self.check_setpoint(position, velocity, acceleration)
        if reason is None:
            self._command = (np.array(position, float),
                             np.zeros(3) if velocity is None else np.array(velocity, float),
                             self.t if stamp is None else float(stamp))
        return reason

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
        if fresh:
            position, velocity, _ = self._command
            q_d, qd_d, qdd_d, self.limits = self.ik.step(position, velocity, c.time_step)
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


