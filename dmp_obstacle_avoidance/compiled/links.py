"""The links' barrier conditions: one row per (link capsule, obstacle) near each other.

At a joint-state measurement (``arm.measured_arm.MeasuredArm``) each link
capsule's *witness point* -- the point of its axis nearest the obstacle -- is
found (``witness_rows``), together with the 3 x 3 map ``M`` from the
commanded end-effector velocity to that point's velocity:
``p_dot = J_p J_ee^# [x_dot; 0] = M x_dot`` (``J_p`` the point's Jacobian,
``J_ee^#`` the damped pseudo-inverse of the end-effector Jacobian with the
orientation held, as the IK tracks it; DESIGN.md 5c). A row packs, from
``LR_*`` on: the obstacle's index, the capsule's, the witness point, ``M``
(row-major), the end effector's measured position and the capsule's radius.

Each tick (``link_conditions``) the point is carried with the setpoint
(``p = p_w + M (y - y_w)``: where the link will be once the arm tracks the
setpoint) and gets the condition of the tool's barrier (``control.barrier``)
on ``h = d(p) - radius - margin``, written in the command:
``h'' ~= n . M a`` (the change of ``M`` over a tick neglected), so
``(M^T n) . a >= -k1 n . (M yd - v_o) - k0 h``: linear in the command, one more
row of the same projection.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.common.barrier_constants import (LR_CAPSULE, LR_EE, LR_MAP, LR_OBSTACLE, LR_POINT,
                                                              LR_RADIUS)
from dmp_obstacle_avoidance.compiled.barrier import distance_and_normal
from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_CENTER, OB_VELOCITY, signed_distance

#: Ternary-search steps for a witness point: the signed distance of a convex obstacle is convex
#: along a segment, so the search converges to its minimum; 40 steps shrink the interval by 1e-7.
WITNESS_STEPS = 40


@njit(cache=True)
def segment_witness(start, end, kind, row):
    """``(s, d)``: the fraction along ``start -> end`` of the point nearest the obstacle and
    its signed distance there."""
    p = np.empty(3)
    lo, hi = 0.0, 1.0
    for _ in range(WITNESS_STEPS):
        a = lo + (hi - lo) / 3.0
        b = hi - (hi - lo) / 3.0
        for j in range(3):
            p[j] = start[j] + a * (end[j] - start[j])
        da = signed_distance(kind, row, p)
        for j in range(3):
            p[j] = start[j] + b * (end[j] - start[j])
        if da <= signed_distance(kind, row, p):
            hi = b
        else:
            lo = a
    s = 0.5 * (lo + hi)
    for j in range(3):
        p[j] = start[j] + s * (end[j] - start[j])
    return s, signed_distance(kind, row, p)


@njit(cache=True)
def witness_rows(starts, ends, maps_start, maps_end, radii, ee_position, kinds, rows, n_obs, reach, out):
    """Fill ``out`` with the rows of every (capsule, obstacle) pair whose clearance (signed
    distance less the radius) is within ``reach``; returns how many. ``maps_start`` /
    ``maps_end`` ``(S, 3, 3)``: ``M`` at each segment's ends (a point between them moves with
    the same rigid body, so its map is their blend)."""
    m = 0
    for s_index in range(starts.shape[0]):
        half = 0.0
        for j in range(3):
            half += (ends[s_index, j] - starts[s_index, j]) ** 2
        half = 0.5 * math.sqrt(half)
        for i in range(n_obs):
            gap = 0.0
            for j in range(3):
                gap += (rows[i, OB_CENTER + j] - 0.5 * (starts[s_index, j] + ends[s_index, j])) ** 2
            if math.sqrt(gap) - rows[i, OB_BOUND] - half - radii[s_index] > reach:
                continue
            s, d = segment_witness(starts[s_index], ends[s_index], kinds[i], rows[i])
            if d - radii[s_index] > reach or m >= out.shape[0]:
                continue
            out[m, LR_OBSTACLE] = i
            out[m, LR_CAPSULE] = s_index
            for j in range(3):
                out[m, LR_POINT + j] = starts[s_index, j] + s * (ends[s_index, j] - starts[s_index, j])
                out[m, LR_EE + j] = ee_position[j]
            for a in range(3):
                for b in range(3):
                    out[m, LR_MAP + 3 * a + b] = (1.0 - s) * maps_start[s_index, a, b] + s * maps_end[s_index, a, b]
            out[m, LR_RADIUS] = radii[s_index]
            m += 1
    return m


@njit(cache=True)
def link_conditions(link_rows, n_links, kinds, rows, y, yd, margin, k0, k1, activation, normals, bounds, capsules,
                    points, obstacles, first):
    """Write the links' conditions ``normals[r] . a >= bounds[r]`` from row ``first`` on, with the
    row's capsule index in ``capsules``, its obstacle's in ``obstacles`` and its point ``points[r]`` (the witness carried with the
    setpoint: where the barrier's slide starts from); returns the index after the last row written."""
    m = first
    p = np.empty(3)
    n = np.empty(3)
    for r in range(n_links):
        i = int(link_rows[r, LR_OBSTACLE])
        for a in range(3):
            shift = 0.0
            for b in range(3):
                shift += link_rows[r, LR_MAP + 3 * a + b] * (y[b] - link_rows[r, LR_EE + b])
            p[a] = link_rows[r, LR_POINT + a] + shift
        radius = link_rows[r, LR_RADIUS]
        gap = math.sqrt((p[0] - rows[i, OB_CENTER]) ** 2 + (p[1] - rows[i, OB_CENTER + 1]) ** 2
                        + (p[2] - rows[i, OB_CENTER + 2]) ** 2) - rows[i, OB_BOUND] - radius
        if gap - margin > activation:
            continue
        h = distance_and_normal(kinds[i], rows[i], p, n) - radius - margin
        if h > activation:
            continue
        hdot = 0.0
        for a in range(3):
            velocity = 0.0
            normal = 0.0
            for b in range(3):
                velocity += link_rows[r, LR_MAP + 3 * a + b] * yd[b]
                normal += link_rows[r, LR_MAP + 3 * b + a] * n[b]   # (M^T n)_a
            hdot += n[a] * (velocity - rows[i, OB_VELOCITY + a])
            normals[m, a] = normal
        bounds[m] = -k1 * hdot - k0 * h
        capsules[m] = int(link_rows[r, LR_CAPSULE])
        obstacles[m] = i
        for a in range(3):
            points[m, a] = p[a]
        m += 1
    return m
