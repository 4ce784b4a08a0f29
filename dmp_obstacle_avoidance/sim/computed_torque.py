"""Computed-torque (inverse-dynamics) joint control with pinocchio."""
from __future__ import annotations

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.arm.kinematics import ArmModel


class ComputedTorqueController:
    """``tau = M(q) (qdd_d + Kd (qd_d - qd) + Kp (q_d - q)) + h(q, qd)``,
    by RNEA in one pass, saturated at the URDF effort limits."""

    def __init__(self, arm: ArmModel, kp: float = 400.0, kd: float = 40.0):
        self.arm = arm
        self.kp = np.full(arm.nq, float(kp))
        self.kd = np.full(arm.nq, float(kd))
        self._qdd = np.zeros(arm.nq)

    def torque(self, q, qd, q_d, qd_d, qdd_d):
        _commanded_acceleration(q, qd, q_d, qd_d, qdd_d, self.kp, self.kd, self._qdd)
        tau = self.arm.inverse_dynamics(q, qd, self._qdd)
        saturated = _saturate(tau, self.arm.effort_limit)
        return tau, saturated


@njit(cache=True)
def _commanded_acceleration(q, qd, q_d, qd_d, qdd_d, kp, kd, out):
    for i in range(q.shape[0]):
        out[i] = qdd_d[i] + kd[i] * (qd_d[i] - qd[i]) + kp[i] * (q_d[i] - q[i])


@njit(cache=True)
def _saturate(tau, limit):
    """Clip ``tau`` to ``[-limit, limit]`` in place; True if any joint was clipped."""
    clipped = False
    for i in range(tau.shape[0]):
        if tau[i] > limit[i]:
            tau[i] = limit[i]
            clipped = True
        elif tau[i] < -limit[i]:
            tau[i] = -limit[i]
            clipped = True
    return clipped
