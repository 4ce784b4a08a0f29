"""Differential inverse kinematics: damped least squares on the end-effector
task (position from the setpoint, orientation held), a posture task in the
null space, joint position and velocity limits (thesis section 7.6)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot_model import ArmModel


@dataclass
class IKGains:
    position_gain: float = 50.0      # 1/s, task-space error feedback
    orientation_gain: float = 20.0   # 1/s
    posture_gain: float = 2.0        # 1/s, null-space pull to the rest posture
    damping: float = 1e-3            # DLS damping lambda^2
    limit_margin: float = 0.05       # rad kept from the joint limits
    velocity_scale: float = 0.9      # fraction of the URDF velocity limit used


class DifferentialIK:
    """Integrates a joint reference ``q_ref`` that tracks Cartesian setpoints.

    ``qd = J# (v_d + K e) + (I - J# J) k_p (q_rest - q)`` with the damped
    pseudo-inverse ``J# = J^T (J J^T + lambda^2 I)^-1``; ``e`` stacks the position
    error and the orientation error ``log3(R_d R^T)``.
    """

    def __init__(self, arm: ArmModel, q_init, orientation=None, q_rest=None, gains: IKGains = None):
        self.arm = arm
        self.gains = gains or IKGains()
        self.q_ref = np.array(q_init, float)
        self.qd_ref = np.zeros(arm.nq)
        self.qdd_ref = np.zeros(arm.nq)
        self.q_rest = self.q_ref.copy() if q_rest is None else np.array(q_rest, float)
        placement = arm.forward(self.q_ref)
        self.rotation_target = placement.rotation.copy() if orientation is None \
            else self._rotation_from_xyzw(orientation)
        self._diagonal = np.diag_indices(6)
        self._inverse_vmax = 1.0 / (self.gains.velocity_scale * arm.velocity_limit)
        self._lower = arm.lower + self.gains.limit_margin
        self._upper = arm.upper - self.gains.limit_margin

    @staticmethod
    def _rotation_from_xyzw(quat):
        x, y, z, w = np.asarray(quat, float) / np.linalg.norm(quat)
        return pin.Quaternion(w, x, y, z).toRotationMatrix()

    def reset(self, q):
        self.q_ref = np.array(q, float)
        self.qd_ref[:] = 0.0
        self.qdd_ref[:] = 0.0

    def step(self, position, velocity, dt: float):
        """Advance the joint reference towards the Cartesian setpoint. Returns
        ``(q_ref, qd_ref, qdd_ref, limited)``; ``limited`` names the limits that acted.

        ``J# v + (I - J# J) z = z + J# (v - J z)``: one linear solve with the
        damped ``J J^T``, no explicit pseudo-inverse or null-space projector."""
        g = self.gains
        arm = self.arm
        placement, J = arm.placement_and_jacobian(self.q_ref)
        twist = np.empty(6)
        twist[:3] = g.position_gain * (np.asarray(position) - placement.translation)
        twist[:3] += velocity
        twist[3:] = g.orientation_gain * pin.log3(self.rotation_target @ placement.rotation.T)
        posture = g.posture_gain * (self.q_rest - self.q_ref)
        JJt = J @ J.T
        JJt[self._diagonal] += g.damping
        qd = posture + J.T @ np.linalg.solve(JJt, twist - J @ posture)
        limited = ()
        ratio = np.max(np.abs(qd) * self._inverse_vmax)
        if ratio > 1.0:
            qd /= ratio
            limited = ("joint_velocity",)
        q_next = self.q_ref + dt * qd
        clipped = np.clip(q_next, self._lower, self._upper)
        if np.any(clipped != q_next):
            limited += ("joint_position",)
            qd = (clipped - self.q_ref) / dt
        self.qdd_ref = (qd - self.qd_ref) / dt
        self.qd_ref = qd
        self.q_ref = clipped
        return self.q_ref, self.qd_ref, self.qdd_ref, limited
