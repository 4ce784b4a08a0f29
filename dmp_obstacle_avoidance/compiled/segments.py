"""Compiled clearance of segments (link capsules' axes) to packed obstacles.

For whole-arm avoidance (``sim.link_avoidance``): per (segment, obstacle)
pair, the sampled segment point nearest the obstacle, its clearance (signed
distance minus the capsule's radius) and the unit normal pointing away from
the obstacle there. Same shape queries as the controller's tick
(``compiled.geometry``), so no PyBullet query sits in the 1 kHz IK.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_CENTER, closest_point, signed_distance


@njit(cache=True)
def segment_clearances(starts, ends, radii, samples, kinds, rows, n_obs, reach, points, normals, clearances):
    """Fill ``points`` / ``normals`` ``(S, n_obs, 3)`` and ``clearances``
    ``(S, n_obs)`` for segments ``starts[s] -> ends[s]``; a pair farther
    than ``reach`` (bounding spheres) gets ``inf`` and is not searched.
    Returns the smallest clearance."""
    best = np.inf
    p = np.empty(3)
    c = np.empty(3)
    for s in range(starts.shape[0]):
        half = 0.0
        mid = np.empty(3)
        for j in range(3):
            mid[j] = 0.5 * (starts[s, j] + ends[s, j])
            half += (ends[s, j] - starts[s, j]) ** 2
        half = 0.5 * math.sqrt(half)
        for i in range(n_obs):
            gap = 0.0
            for j in range(3):
                gap += (rows[i, OB_CENTER + j] - mid[j]) ** 2
            if math.sqrt(gap) - rows[i, OB_BOUND] - half - radii[s] > reach:
                clearances[s, i] = np.inf
                continue
            nearest, k_best = np.inf, 0
            for k in range(samples):
                u = k / (samples - 1.0)
                for j in range(3):
                    p[j] = starts[s, j] + u * (ends[s, j] - starts[s, j])
                d = signed_distance(kinds[i], rows[i], p)
                if d < nearest:
                    nearest, k_best = d, k
            u = k_best / (samples - 1.0)
            for j in range(3):
                p[j] = starts[s, j] + u * (ends[s, j] - starts[s, j])
                points[s, i, j] = p[j]
            if nearest > 1e-9:
                closest_point(kinds[i], rows[i], p, c)
                for j in range(3):
                    c[j] = p[j] - c[j]
            else:  # the axis is inside: away from the centre
                for j in range(3):
                    c[j] = p[j] - rows[i, OB_CENTER + j]
            size = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            for j in range(3):
                normals[s, i, j] = c[j] / size if size > 1e-12 else (1.0 if j == 2 else 0.0)
            clearances[s, i] = nearest - radii[s]
            best = min(best, clearances[s, i])
    return best


@njit(cache=True)
def null_direction(task_jacobian):
    """The task's one null-space direction: the last right-singular vector of the 6 x 7 Jacobian
    (compiled: numpy's SVD call costs 35 us here, most of it Python overhead)."""
    return np.linalg.svd(task_jacobian)[2][-1].copy()


@njit(cache=True)
def null_space_push(clearances, normals, points, joint_index, jacobians, origins, null, joint_velocity,
                    influence, max_speed):
    """``(gain, weight, active)`` of ``arm.link_avoidance``'s least squares over the link points
    within ``influence``: per point ``p`` (capsule ``k``'s closest point to obstacle ``i``, normal
    ``n``), ``J_p x = J_v x - (p - o) x (J_w x)`` of its joint's Jacobian, ``along = n . J_p e``
    (``e`` the null direction) and the missing outward speed ``s(u) max_speed - n . J_p qd``; the
    push is ``e gain / (weight + damping)`` with ``gain = sum along * missing`` and ``weight = sum
    along^2`` over the points whose outward speed falls short."""
    gain, weight, active = 0.0, 0.0, False
    n_capsules, n_obstacles = clearances.shape
    nq = null.shape[0]
    for k in range(n_capsules):
        j = joint_index[k]
        for i in range(n_obstacles):
            d = clearances[k, i]
            if d >= influence:
                continue
            active = True
            u = min(1.0, 1.0 - d / influence)
            r0 = points[k, i, 0] - origins[j, 0]
            r1 = points[k, i, 1] - origins[j, 1]
            r2 = points[k, i, 2] - origins[j, 2]
            along = 0.0
            current = 0.0
            for c in range(nq):
                # J_p[:, c] = J_v[:, c] - r x J_w[:, c]
                w0, w1, w2 = jacobians[j, 3, c], jacobians[j, 4, c], jacobians[j, 5, c]
                p0 = jacobians[j, 0, c] - (r1 * w2 - r2 * w1)
                p1 = jacobians[j, 1, c] - (r2 * w0 - r0 * w2)
                p2 = jacobians[j, 2, c] - (r0 * w1 - r1 * w0)
                outward = normals[k, i, 0] * p0 + normals[k, i, 1] * p1 + normals[k, i, 2] * p2
                along += outward * null[c]
                current += outward * joint_velocity[c]
            missing = max_speed * u * u * (3.0 - 2.0 * u) - current
            if missing > 0.0:
                gain += along * missing
                weight += along * along
    return gain, weight, active


@njit(cache=True)
def rate_limit(velocity, last, step):
    """Clip each joint's ``velocity`` in place to within ``step`` of ``last``, then copy it into
    ``last`` (``arm.link_avoidance``'s acceleration limit on the push, without numpy's temporaries)."""
    for i in range(velocity.shape[0]):
        lo, hi = last[i] - step, last[i] + step
        if velocity[i] < lo:
            velocity[i] = lo
        elif velocity[i] > hi:
            velocity[i] = hi
        last[i] = velocity[i]


@njit(cache=True, nogil=True)
def points_in_capsules(points, starts, ends, radii, margin, inside):
    """``inside[i]`` set when point ``i`` lies within a capsule (segment ``starts[k] -> ends[k]``,
    radius ``radii[k] + margin``): a depth cloud's self-filter (``arm.self_filter``)."""
    n_caps = starts.shape[0]
    for i in range(points.shape[0]):
        if inside[i]:
            continue
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for k in range(n_caps):
            ax, ay, az = ends[k, 0] - starts[k, 0], ends[k, 1] - starts[k, 1], ends[k, 2] - starts[k, 2]
            rx, ry, rz = px - starts[k, 0], py - starts[k, 1], pz - starts[k, 2]
            length2 = ax * ax + ay * ay + az * az
            s = (rx * ax + ry * ay + rz * az) / length2 if length2 > 1e-18 else 0.0
            s = min(max(s, 0.0), 1.0)
            dx, dy, dz = rx - s * ax, ry - s * ay, rz - s * az
            r = radii[k] + margin
            if dx * dx + dy * dy + dz * dz <= r * r:
                inside[i] = True
                break
