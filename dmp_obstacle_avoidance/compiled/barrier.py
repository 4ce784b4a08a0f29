"""``control.barrier`` for the compiled tick: the same conditions (normals from
the closest point, finite differences on the surface), the same Hildreth
projection and the same acceleration-limit fallback, over packed obstacles."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.common.barrier_constants import (CURVATURE_STEP, ESCAPE_MIN, FALLBACK_AXES,
                                                              GRADIENT_STEP, NORMAL_MIN, SWEEPS, UP)
from dmp_obstacle_avoidance.common.barrier_bound import condition_bound
from dmp_obstacle_avoidance.common.limits import LimitFlag
from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_CENTER, OB_VELOCITY, closest_point, signed_distance

F_BARRIER, F_BARRIER_BRAKE = int(LimitFlag.BARRIER), int(LimitFlag.BARRIER_BRAKE)
F_BARRIER_EMERGENCY = int(LimitFlag.BARRIER_EMERGENCY)

bound_step = njit(cache=True)(condition_bound)


@njit(cache=True)
def distance_and_normal(kind, row, y, n):
    d = signed_distance(kind, row, y)
    p = np.empty(3)
    if d > 1e-9:
        closest_point(kind, row, y, p)
        norm = 0.0
        for j in range(3):
            n[j] = y[j] - p[j]
            norm += n[j] * n[j]
        norm = math.sqrt(norm)
        if norm > 1e-12:
            for j in range(3):
                n[j] /= norm
            return d
    for j in range(3):
        p[0], p[1], p[2] = y[0], y[1], y[2]
        p[j] = y[j] + GRADIENT_STEP
        plus = signed_distance(kind, row, p)
        p[j] = y[j] - GRADIENT_STEP
        n[j] = (plus - signed_distance(kind, row, p)) / (2 * GRADIENT_STEP)
    norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if norm < 1e-9:
        for j in range(3):
            n[j] = y[j] - row[OB_CENTER + j]
        norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        if norm < 1e-12:
            n[0], n[1], n[2] = 0.0, 0.0, 1.0
            norm = 1.0
    for j in range(3):
        n[j] /= norm
    return d


@njit(cache=True)
def curvature_term(kind, row, y, u, d):
    """``control.barrier.curvature_term``: ``u^T (Hess d) u`` by a second difference along ``u``."""
    speed_squared = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    if d <= 2.0 * CURVATURE_STEP or speed_squared < 1e-18:
        return 0.0
    scale = CURVATURE_STEP / math.sqrt(speed_squared)
    p = np.empty(3)
    for j in range(3):
        p[j] = y[j] + scale * u[j]
    plus = signed_distance(kind, row, p)
    for j in range(3):
        p[j] = y[j] - scale * u[j]
    second = (plus - 2.0 * d + signed_distance(kind, row, p)) / (CURVATURE_STEP * CURVATURE_STEP)
    return speed_squared * min(max(second, 0.0), 1.0 / d)


@njit(cache=True)
def _add_tangential(v, n, weight, out):
    size = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if size < 1e-12:
        return
    dot = (v[0] * n[0] + v[1] * n[1] + v[2] * n[2]) / size
    for j in range(3):
        out[j] += weight * (v[j] / size - dot * n[j])


@njit(cache=True)
def escape_tangent(n, y, center, goal, over_the_top, out):
    """``control.barrier.escape_tangent``."""
    out[0], out[1], out[2] = 0.0, 0.0, 0.0
    v = np.empty(3)  # the way to the goal, then over the top, then to the rim
    for j in range(3):
        v[j] = goal[j] - y[j]
    _add_tangential(v, n, 1.0, out)
    length = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    weight = 0.0
    if length >= 1e-12 and over_the_top > 0.0:  # the default (0): the rim alone, no way over to work out
        along = (UP[0] * v[0] + UP[1] * v[1] + UP[2] * v[2]) / length
        for j in range(3):
            v[j] = UP[j] - along * v[j] / length
        weight = over_the_top * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if weight > 0.0:
        _add_tangential(v, n, weight, out)
    for j in range(3):
        v[j] = y[j] - center[j]
    _add_tangential(v, n, 1.0 - weight, out)
    size = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    if size >= ESCAPE_MIN:
        for j in range(3):
            out[j] /= size
        return
    for a in range(len(FALLBACK_AXES)):
        axis = FALLBACK_AXES[a]
        along = axis[0] * n[0] + axis[1] * n[1] + axis[2] * n[2]
        size = 0.0
        for j in range(3):
            out[j] = axis[j] - along * n[j]
            size += out[j] * out[j]
        size = math.sqrt(size)
        if size > 1e-6:
            for j in range(3):
                out[j] /= size
            return
    out[0], out[1], out[2] = 0.0, 0.0, 0.0


@njit(cache=True)
def _project(acc, normals, bounds, m):
    multipliers = np.zeros(m)
    sweeps = SWEEPS if m > 1 else 1
    for _ in range(sweeps):
        for i in range(m):
            na = normals[i, 0] * acc[0] + normals[i, 1] * acc[1] + normals[i, 2] * acc[2]
            nn = normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2
            if nn < NORMAL_MIN:  # a link the command cannot move: left to the brake
                continue
            new = max(0.0, multipliers[i] + (bounds[i] - na) / nn)
            for j in range(3):
                acc[j] += (new - multipliers[i]) * normals[i, j]
            multipliers[i] = new


@njit(cache=True)
def barrier_filter(acc, y, yd, goal, obstacle_codes, obstacle_rows, n_obs, margin, k0, k1, slide, over_the_top,
                   curvature_rows,
                   activation, max_acc, link_normals, link_bounds, n_links, braked, link_points, link_obstacles,
                   link_capsules_obstacle, emergency_gain, emergency_acc, link_stiff):
    """Filter ``acc`` in place; returns the barrier flags. The first ``curvature_rows`` obstacles get
    the curvature term (``control.barrier.barrier_conditions``). The links' conditions
    (``compiled.links.link_conditions``) join the projection, without sliding; when no command
    within the limit meets them, the command brakes the setpoint to a stop and ``braked[0]`` is the
    link row's index (else -1). A link row slides as the controlled point's do, from its point
    ``link_points[r]`` round the centre of obstacle ``link_capsules_obstacle[r]`` (a row of
    ``link_obstacles``), towards the goal as the controlled point sees it; a joint-limit row
    (obstacle -1) does not slide, and when it is the one no command within the limit meets, the
    command backs away from the limit at the limit (along the row's normal) instead of braking.
    While a row's stiff bound is in force (``common.barrier_bound``; ``link_stiff[r]`` for a link
    row) the limit is ``emergency_acc`` if that is higher."""
    braked[0] = -1
    size = max(n_obs + n_links, 1)
    normals = np.empty((size, 3))
    bounds = np.empty(size)
    centers = np.empty((size, 3))
    # per row, the obstacle whose curvature term is still owed (-1: none) and its distance: the term only
    # lowers a bound, so a row the nominal command meets without it needs it only if some row binds
    owed = np.empty(size, np.int64)
    distances = np.empty(size)
    m = 0
    violated = False
    stiff = False
    n = np.empty(3)
    relative = np.empty(3)
    for i in range(n_obs):
        # the bounding sphere first: d >= |y - c| - bound, so a far obstacle is skipped without its distance
        gap = math.sqrt((y[0] - obstacle_rows[i, OB_CENTER]) ** 2 + (y[1] - obstacle_rows[i, OB_CENTER + 1]) ** 2
                        + (y[2] - obstacle_rows[i, OB_CENTER + 2]) ** 2) - obstacle_rows[i, OB_BOUND]
        if gap - margin > activation:
            continue
        d = distance_and_normal(obstacle_codes[i, 0], obstacle_rows[i], y, n)
        h = d - margin
        if h > activation:
            continue
        hdot = 0.0
        na = 0.0
        for j in range(3):
            relative[j] = yd[j] - obstacle_rows[i, OB_VELOCITY + j]
            hdot += n[j] * relative[j]
            na += n[j] * acc[j]
        b, is_stiff = bound_step(h, hdot, margin, k0, k1, emergency_gain)
        if is_stiff:
            stiff = True
        owed[m], distances[m] = -1, d
        if i < curvature_rows:
            if na < b:
                b -= curvature_term(obstacle_codes[i, 0], obstacle_rows[i], y, relative, d)
            else:
                owed[m] = i
        if na < b:
            violated = True
        for j in range(3):
            normals[m, j] = n[j]
            centers[m, j] = obstacle_rows[i, OB_CENTER + j]
        bounds[m] = b
        m += 1
    m_obstacles = m
    origins = np.empty((size, 3))  # where a link row's slide starts: its point
    slides = np.ones(size, np.bool_)  # a joint-limit row (obstacle -1) has nothing to go round
    for r in range(n_links):
        na = link_normals[r, 0] * acc[0] + link_normals[r, 1] * acc[1] + link_normals[r, 2] * acc[2]
        if na < link_bounds[r]:
            violated = True
        if link_stiff[r]:
            stiff = True
        i = link_capsules_obstacle[r]
        slides[m] = i >= 0
        for j in range(3):
            normals[m, j] = link_normals[r, j]
            centers[m, j] = link_obstacles[i, OB_CENTER + j] if i >= 0 else y[j]
            origins[m, j] = link_points[r, j]
        bounds[m] = link_bounds[r]
        owed[m] = -1
        m += 1
    if not violated:
        return 0
    acted = F_BARRIER
    if stiff:  # a stiff bound in force: the emergency's allowance
        acted |= F_BARRIER_EMERGENCY
        if emergency_acc > max_acc:
            max_acc = emergency_acc
    for r in range(m):
        i = owed[r]
        if i >= 0:
            for j in range(3):
                relative[j] = yd[j] - obstacle_rows[i, OB_VELOCITY + j]
            bounds[r] -= curvature_term(obstacle_codes[i, 0], obstacle_rows[i], y, relative, distances[r])
    nominal = acc.copy()
    if slide > 0.0:
        tangent = np.empty(3)
        unit = np.empty(3)
        towards = np.empty(3)
        for i in range(m):
            push = bounds[i] - (normals[i, 0] * nominal[0] + normals[i, 1] * nominal[1] + normals[i, 2] * nominal[2])
            if push > 0.0 and i < m_obstacles:
                escape_tangent(normals[i], y, centers[i], goal, over_the_top, tangent)
            elif push > 0.0 and slides[i]:  # a link's row: round the obstacle from the link's point, towards the goal
                size = math.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
                if size * size < NORMAL_MIN:
                    continue
                for j in range(3):
                    unit[j] = normals[i, j] / size
                    towards[j] = goal[j] + (origins[i, j] - y[j])
                escape_tangent(unit, origins[i], centers[i], towards, over_the_top, tangent)
            else:
                continue
            for j in range(3):
                acc[j] += slide * push * tangent[j]
    _project(acc, normals, bounds, m)
    if slide > 0.0 and acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2] > max_acc * max_acc:
        for j in range(3):
            acc[j] = nominal[j]
        _project(acc, normals, bounds, m)
    norm = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
    if norm <= max_acc:
        return acted
    scale = max_acc / norm
    worst, worst_gap, feasible = 0, -math.inf, True
    for i in range(m):
        gap = bounds[i] - scale * (normals[i, 0] * acc[0] + normals[i, 1] * acc[1] + normals[i, 2] * acc[2])
        if gap > 1e-9:
            feasible = False
        if gap > worst_gap:
            worst, worst_gap = i, gap
    if feasible:
        for j in range(3):
            acc[j] *= scale
        return acted
    if worst >= m_obstacles:  # a link: stop the end effector, which stops the link
        braked[0] = worst - m_obstacles
        size = math.sqrt(normals[worst, 0] ** 2 + normals[worst, 1] ** 2 + normals[worst, 2] ** 2)
        if not slides[worst] and size * size >= NORMAL_MIN:  # a joint limit: back along its rate map
            for j in range(3):
                acc[j] = max_acc * normals[worst, j] / size
            return acted | F_BARRIER_BRAKE
        speed = math.sqrt(yd[0] * yd[0] + yd[1] * yd[1] + yd[2] * yd[2])
        for j in range(3):
            acc[j] = -max_acc * yd[j] / speed if speed > 1e-12 else 0.0
        return acted | F_BARRIER_BRAKE
    for j in range(3):
        acc[j] = max_acc * normals[worst, j]
    return acted | F_BARRIER_BRAKE
