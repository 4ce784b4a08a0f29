"""The Pastor et al. 2009 steering coupling term (thesis eq. 4.1f), the baseline
the learnt terms are compared with."""
from __future__ import annotations

import math

import numpy as np

from dmp_obstacle_avoidance.coupling.features import rotated_velocity

_Z_AXIS = np.array([0.0, 0.0, 1.0])


def steering_term(y, yd, obstacle_position, gamma: float = 1000.0,
                  beta: float = 20.0 / math.pi) -> np.ndarray:
    """Pastor et al. 2009 steering coupling term (thesis eq. 4.1f).

    ``C_t = gamma * R ydot * theta * exp(-beta * theta)`` with ``theta`` the
    angle between ``o - y`` and ``ydot`` and ``R`` the rotation by pi/2 about
    ``r = (o - y) x ydot``. Zero when at rest; zero head-on (``theta = 0``), as in
    the literature (the learnt features add the head-on deflection).
    """
    v = np.asarray(obstacle_position, float) - np.asarray(y, float)
    ru, theta = rotated_velocity(v, np.asarray(yd, float), _Z_AXIS)
    return gamma * ru * (theta * np.exp(-beta * theta))
