"""Computed-torque (inverse-dynamics) joint control with pinocchio."""
from __future__ import annotations

import numpy as np

from .robot_model import ArmModel


class ComputedTorqueController:
    """``tau = M(q) (qdd_d + Kd (qd_d - qd) + Kp (q_d - q)) + h(q, qd)``,
    saturated at the URDF effort limits."""

    def __init__(self, arm: ArmModel, kp: float = 400.0, kd: float = 40.0):
        self.arm = arm
        self.kp = np.full(arm.nq, float(kp))
        self.kd = np.full(arm.nq, float(kd))

    def torque(self, q, qd, q_d, qd_d, qdd_d):
        qdd = qdd_d + self.kd * (qd_d - qd) + self.kp * (q_d - q)
        tau = self.arm.inverse_dynamics(q, qd, qdd)  # RNEA: M(q) qdd + h(q, qd) in one pass
        limit = self.arm.effort_limit
        saturated = bool(np.any(np.abs(tau) > limit))
        return np.clip(tau, -limit, limit), saturated
