"""Minimum-jerk profiles (Flash & Hogan 1985): the straight reach the default
DMP is learnt from, and the via-point paths of the demonstration generator."""
from __future__ import annotations

import numpy as np


def minimum_jerk_profile(s):
    """The normalised quintic ``10 s^3 - 15 s^4 + 6 s^5`` and its first two
    derivatives with respect to ``s`` (``s`` in [0, 1])."""
    s = np.asarray(s, float)
    return (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5,
            30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4,
            60 * s - 180 * s ** 2 + 120 * s ** 3)


def minimum_jerk(t, start, goal, duration):
    """Positions (T, n) of the rest-to-rest minimum-jerk reach from ``start`` to ``goal``."""
    s = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)
    return start + np.outer(minimum_jerk_profile(s)[0], goal - start)


def minimum_jerk_via(t, start, via, goal, t_via, duration):
    """Minimum-jerk path from rest at ``start`` through ``via`` at ``t_via`` to
    rest at ``goal`` (Flash & Hogan 1985): piecewise quintic, C4 at the via point."""
    t1, t2 = float(t_via), float(duration - t_via)

    def rows(tau):  # value, 1st..4th derivative of [1, tau, ..., tau^5]
        p = np.array([tau ** k for k in range(6)])
        d1 = np.array([k * tau ** (k - 1) if k >= 1 else 0.0 for k in range(6)])
        d2 = np.array([k * (k - 1) * tau ** (k - 2) if k >= 2 else 0.0 for k in range(6)])
        d3 = np.array([k * (k - 1) * (k - 2) * tau ** (k - 3) if k >= 3 else 0.0 for k in range(6)])
        d4 = np.array([k * (k - 1) * (k - 2) * (k - 3) * tau ** (k - 4) if k >= 4 else 0.0 for k in range(6)])
        return p, d1, d2, d3, d4

    A = np.zeros((12, 12))
    b = np.zeros((12, 3))
    p0, v0, a0, _, _ = rows(0.0)
    p1, v1, a1, j1, s1 = rows(t1)
    p2, v2, a2, _, _ = rows(t2)
    A[0, :6], b[0] = p0, start
    A[1, :6] = v0
    A[2, :6] = a0
    A[3, :6], b[3] = p1, via
    A[4, 6:], b[4] = p0, via
    A[5, 6:], b[5] = p2, goal
    A[6, 6:] = v2
    A[7, 6:] = a2
    for r, (left, right) in enumerate([(v1, v0), (a1, a0), (j1, rows(0.0)[3]), (s1, rows(0.0)[4])]):
        A[8 + r, :6], A[8 + r, 6:] = left, -right
    coef = np.linalg.solve(A, b)
    t = np.asarray(t, float)
    out = np.empty((len(t), 3))
    first = t <= t1
    powers1 = np.vander(t[first], 6, increasing=True)
    powers2 = np.vander(np.clip(t[~first] - t1, 0.0, t2), 6, increasing=True)
    out[first] = powers1 @ coef[:6]
    out[~first] = powers2 @ coef[6:]
    return out
