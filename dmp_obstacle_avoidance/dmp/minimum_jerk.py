"""Minimum-jerk profiles (Flash & Hogan 1985): the straight reach the default
DMP is learnt from, and the via-point paths of the demonstration generators.

Between rest at the start and rest at the goal, the path of least integrated
squared jerk through via points at given times is piecewise quintic,
continuous up to the fourth derivative at every via point (Flash & Hogan
1985, appendix); one linear solve gives every piece's coefficients."""
from __future__ import annotations

from math import factorial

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
    return minimum_jerk_vias(t, start, [via], [t_via], goal, duration)


def _derivative_row(tau: float, order: int) -> np.ndarray:
    """d^order/dtau^order of the monomials [1, tau, ..., tau^5]."""
    row = np.zeros(6)
    for k in range(order, 6):
        row[k] = factorial(k) / factorial(k - order) * tau ** (k - order)
    return row


def minimum_jerk_vias(t, start, vias, via_times, goal, duration):
    """Positions (T, n) of the minimum-jerk path from rest at ``start`` through
    ``vias[i]`` at ``via_times[i]`` (increasing, inside (0, duration)) to rest at ``goal``."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    vias = np.asarray(vias, float).reshape(-1, len(start))
    knots = np.concatenate([[0.0], np.asarray(via_times, float), [float(duration)]])
    if len(knots) != len(vias) + 2 or np.any(np.diff(knots) <= 0.0):
        raise ValueError("via_times must increase strictly inside (0, duration), one per via point")
    pieces = len(knots) - 1
    spans = np.diff(knots)
    A = np.zeros((6 * pieces, 6 * pieces))
    b = np.zeros((6 * pieces, len(start)))
    r = 0
    for order, value in ((0, start), (1, 0.0), (2, 0.0)):      # rest at the start
        A[r, :6], b[r] = _derivative_row(0.0, order), value
        r += 1
    last = 6 * (pieces - 1)
    for order, value in ((0, goal), (1, 0.0), (2, 0.0)):       # rest at the goal
        A[r, last:last + 6], b[r] = _derivative_row(spans[-1], order), value
        r += 1
    for i, via in enumerate(vias):                             # through each via point, C4 there
        left, right = 6 * i, 6 * (i + 1)
        A[r, left:left + 6], b[r] = _derivative_row(spans[i], 0), via
        A[r + 1, right:right + 6], b[r + 1] = _derivative_row(0.0, 0), via
        r += 2
        for order in range(1, 5):
            A[r, left:left + 6] = _derivative_row(spans[i], order)
            A[r, right:right + 6] = -_derivative_row(0.0, order)
            r += 1
    coef = np.linalg.solve(A, b)
    t = np.clip(np.asarray(t, float), 0.0, float(duration))
    piece = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, pieces - 1)
    local = t - knots[piece]
    powers = np.vander(local, 6, increasing=True)
    out = np.empty((len(t), len(start)))
    for p in range(pieces):
        rows = piece == p
        out[rows] = powers[rows] @ coef[6 * p:6 * p + 6]
    return out
