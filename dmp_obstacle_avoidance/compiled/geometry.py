"""Compiled obstacle queries: signed distance, ray point, closest point.

One obstacle is one row of a packed float array (``OB_*`` offsets below) and
its kind code; every query is O(1) compiled work. The numpy shapes of
``obstacles.py`` are the reference these functions are held equal to
(``test/test_compiled.py``); the formulas are the same, written per point.

Row layout: centre (3), rotation matrix row-major (9; world = R local + c),
velocity (3), size (3: sphere r, r, r; ellipsoid semi-axes; cylinder radius,
half height, 0; box half edges), bounding radius (1), rounding (1: the radius of the ball the
shape is swept by, ``Obstacle.rounded``; the signed distance is the shape's less it).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.geometry.shapes import ELLIPSOID_MAX_ITERATIONS

SPHERE, ELLIPSOID, CYLINDER, BOX = 0, 1, 2, 3
KIND_CODES = {"sphere": SPHERE, "ellipsoid": ELLIPSOID, "cylinder": CYLINDER, "box": BOX}

OB_CENTER = 0
OB_ROTATION = 3
OB_VELOCITY = 12
OB_SIZE = 15
OB_BOUND = 18
OB_ROUND = 19
OB_WIDTH = 20


@njit(cache=True, inline="always")
def to_local(row, p, out):
    """``out = R^T (p - c)``."""
    d0 = p[0] - row[0]
    d1 = p[1] - row[1]
    d2 = p[2] - row[2]
    for j in range(3):
        out[j] = d0 * row[3 + j] + d1 * row[6 + j] + d2 * row[9 + j]


@njit(cache=True, inline="always")
def to_world(row, q, out):
    """``out = R q + c``."""
    for i in range(3):
        out[i] = row[3 + 3 * i] * q[0] + row[4 + 3 * i] * q[1] + row[5 + 3 * i] * q[2] + row[i]


@njit(cache=True)
def ellipsoid_local_closest(a0, a1, a2, q, out):
    """Eberly's secular equation by safeguarded Newton in ``s = t + a_min^2``
    (the iteration of ``Ellipsoid._local_closest``)."""
    amax = max(a0, max(a1, a2))
    tiny = 1e-30 * amax
    a = (a0, a1, a2)
    qs = np.empty(3)
    for i in range(3):
        v = q[i]
        if abs(v) < tiny:
            v = -tiny if v < 0 else tiny
        qs[i] = v
    amin2 = min(a0 * a0, min(a1 * a1, a2 * a2))
    off = np.empty(3)
    aq2 = np.empty(3)
    lo = -np.inf
    hi2 = 0.0
    for i in range(3):
        off[i] = a[i] * a[i] - amin2
        aq2[i] = (a[i] * qs[i]) ** 2
        lo = max(lo, a[i] * abs(qs[i]) - off[i])
        hi2 += aq2[i]
    lo = max(lo, 1e-300)
    hi = math.sqrt(hi2)
    s = lo
    for _ in range(ELLIPSOID_MAX_ITERATIONS):
        total = 0.0
        slope = 0.0
        for i in range(3):
            den = s + off[i]
            term = aq2[i] / (den * den)
            total += term
            slope += term / den
        slope *= -2.0
        above = total > 1.0
        if above:
            lo = s
        else:
            hi = s
        newton = s - (total - 1.0) / slope
        candidate = max(newton, s * math.sqrt(total)) if above else newton
        if candidate > lo and candidate < hi:
            step = candidate
        else:
            step = math.sqrt(lo) * math.sqrt(hi)
        done = abs(step - s) <= 1e-15 * s
        s = step
        if done:
            break
    for i in range(3):
        out[i] = a[i] * a[i] * qs[i] / (s + off[i])


@njit(cache=True)
def local_closest(kind, row, q, out):
    """Closest surface point in the local frame (``_local_closest`` of each shape)."""
    if kind == SPHERE:
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
        r = row[OB_SIZE]
        if n > 1e-12:
            for i in range(3):
                out[i] = r * (q[i] / n)
        else:
            out[0], out[1], out[2] = r, 0.0, 0.0
    elif kind == ELLIPSOID:
        ellipsoid_local_closest(row[OB_SIZE], row[OB_SIZE + 1], row[OB_SIZE + 2], q, out)
    elif kind == BOX:
        inside = True
        best = 0
        best_depth = np.inf
        for i in range(3):
            h = row[OB_SIZE + i]
            depth = h - abs(q[i])
            if depth <= 0.0:
                inside = False
            if depth < best_depth:
                best_depth = depth
                best = i
            out[i] = min(max(q[i], -h), h)
        if inside:
            for i in range(3):
                out[i] = q[i]
            h = row[OB_SIZE + best]
            out[best] = -h if q[best] < 0 else h
    else:  # CYLINDER
        radius = row[OB_SIZE]
        half = row[OB_SIZE + 1]
        rho = math.hypot(q[0], q[1])
        if rho > 1e-12:
            ux, uy = q[0] / rho, q[1] / rho
        else:
            ux, uy = 1.0, 0.0
        inside = rho < radius and abs(q[2]) < half
        if inside:
            if (radius - rho) < (half - abs(q[2])):
                out[0], out[1], out[2] = ux * radius, uy * radius, q[2]
            else:
                out[0], out[1] = q[0], q[1]
                out[2] = -half if q[2] < 0 else half
        else:
            if rho > radius:
                out[0], out[1] = ux * radius, uy * radius
            else:
                out[0], out[1] = q[0], q[1]
            out[2] = min(max(q[2], -half), half)


@njit(cache=True)
def local_signed_distance(kind, row, q):
    if kind == SPHERE:
        return math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) - row[OB_SIZE]
    if kind == BOX:
        outside = 0.0
        inside = -np.inf
        for i in range(3):
            d = abs(q[i]) - row[OB_SIZE + i]
            if d > 0.0:
                outside += d * d
            inside = max(inside, d)
        return math.sqrt(outside) + min(inside, 0.0)
    if kind == CYLINDER:
        d0 = math.hypot(q[0], q[1]) - row[OB_SIZE]
        d1 = abs(q[2]) - row[OB_SIZE + 1]
        e0 = max(d0, 0.0)
        e1 = max(d1, 0.0)
        return min(max(d0, d1), 0.0) + math.sqrt(e0 * e0 + e1 * e1)
    c = np.empty(3)
    ellipsoid_local_closest(row[OB_SIZE], row[OB_SIZE + 1], row[OB_SIZE + 2], q, c)
    dist = math.sqrt((q[0] - c[0]) ** 2 + (q[1] - c[1]) ** 2 + (q[2] - c[2]) ** 2)
    level = (q[0] / row[OB_SIZE]) ** 2 + (q[1] / row[OB_SIZE + 1]) ** 2 + (q[2] / row[OB_SIZE + 2]) ** 2
    return -dist if level < 1.0 else dist


@njit(cache=True)
def ray_length(kind, row, w):
    """Centre-to-surface distance along the local unit direction ``w``."""
    if kind == SPHERE:
        return row[OB_SIZE]
    if kind == ELLIPSOID:
        total = 0.0
        for i in range(3):
            total += (w[i] / row[OB_SIZE + i]) ** 2
        return 1.0 / math.sqrt(total)
    if kind == BOX:
        best = np.inf
        for i in range(3):
            if abs(w[i]) > 1e-15:
                best = min(best, row[OB_SIZE + i] / abs(w[i]))
        return best
    radial = math.hypot(w[0], w[1])
    side = row[OB_SIZE] / radial if radial > 1e-15 else np.inf
    cap = row[OB_SIZE + 1] / abs(w[2]) if abs(w[2]) > 1e-15 else np.inf
    return min(side, cap)


@njit(cache=True)
def support(kind, row, n):
    """The body's half-extent along the world unit direction ``n`` (``Obstacle.support``)."""
    m0 = row[OB_ROTATION] * n[0] + row[OB_ROTATION + 3] * n[1] + row[OB_ROTATION + 6] * n[2]
    m1 = row[OB_ROTATION + 1] * n[0] + row[OB_ROTATION + 4] * n[1] + row[OB_ROTATION + 7] * n[2]
    m2 = row[OB_ROTATION + 2] * n[0] + row[OB_ROTATION + 5] * n[1] + row[OB_ROTATION + 8] * n[2]
    if kind == SPHERE:
        h = row[OB_SIZE]
    elif kind == ELLIPSOID:
        h = math.sqrt((m0 * row[OB_SIZE]) ** 2 + (m1 * row[OB_SIZE + 1]) ** 2 + (m2 * row[OB_SIZE + 2]) ** 2)
    elif kind == BOX:
        h = abs(m0) * row[OB_SIZE] + abs(m1) * row[OB_SIZE + 1] + abs(m2) * row[OB_SIZE + 2]
    else:  # CYLINDER
        h = row[OB_SIZE] * math.hypot(m0, m1) + row[OB_SIZE + 1] * abs(m2)
    return h + row[OB_ROUND]


@njit(cache=True)
def signed_distance(kind, row, p):
    q = np.empty(3)
    to_local(row, p, q)
    return local_signed_distance(kind, row, q) - row[OB_ROUND]


@njit(cache=True)
def closest_point(kind, row, p, out):
    q = np.empty(3)
    c = np.empty(3)
    to_local(row, p, q)
    local_closest(kind, row, q, c)
    to_world(row, c, out)


@njit(cache=True)
def ray_point(kind, row, p, out):
    """Where the segment from ``p`` to the centre crosses the surface (fig. 4.2)."""
    if kind == SPHERE:  # no frame change: Sphere.ray_point works in the world frame
        n = 0.0
        for i in range(3):
            n += (p[i] - row[i]) ** 2
        n = math.sqrt(n)
        r = row[OB_SIZE]
        if n > 1e-12:
            for i in range(3):
                out[i] = row[i] + r * ((p[i] - row[i]) / n)
        else:
            out[0], out[1], out[2] = row[0] + r, row[1], row[2]
        return
    q = np.empty(3)
    to_local(row, p, q)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    if n > 1e-12:
        for i in range(3):
            q[i] = q[i] / n
    else:
        q[0], q[1], q[2] = 1.0, 0.0, 0.0
    length = ray_length(kind, row, q)
    for i in range(3):
        q[i] = q[i] * length
    to_world(row, q, out)
