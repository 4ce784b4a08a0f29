"""The links' barrier conditions: one row per (link capsule, obstacle) near each other.

At a joint-state measurement (``arm.measured_arm.MeasuredArm``) each link
capsule's *witness point* -- the point of its axis nearest the obstacle -- is
found (``witness_rows``), together with the 3 x 3 map ``M`` from the
commanded end-effector velocity to that point's velocity:
``p_dot = J_p J_ee^# [x_dot; 0] = M x_dot`` (``J_p`` the point's Jacobian,
``J_ee^#`` the damped pseudo-inverse of the end-effector Jacobian with the
orientation held, as the IK tracks it; DESIGN.md 5c). A row packs, from
``LR_*`` on: the obstacle's index, the capsule's, the witness point, ``M``
(row-major), the end effector's measured position ``y_w``, the capsule's
radius and the setpoint ``s_w`` last commanded when the joint states came in.

Each tick (``link_conditions``) the point is carried with the setpoint
(``p = p_w + M (y - y_w)``: where the link will be once the arm tracks the
setpoint) and gets the condition of the tool's barrier (``control.barrier``)
on ``h = d(p) - radius - margin``, written in the command:
``h'' ~= n . M a`` (the change of ``M`` over a tick neglected), so
``(M^T n) . a >= -k1 n . (M yd - v_o) - k0 h``: linear in the command, one more
row of the same projection.

An arm that lags its setpoint (late setpoints, a batch of physics steps, a
push) is not where ``p`` puts it: ``p_a = p_w + M (y - s_w)`` carries the link
as measured with the setpoint's motion since, and the condition is that of the
nearer of ``p`` and ``p_a`` (behind its setpoint on the way to an obstacle the
arm is farther from it than ``p``; carried past it, or pushed, it is nearer).

The same table carries the *joint-limit rows* (``LR_JOINT_LIMIT``,
``joint_limit_condition``): with ``P`` the joints' velocities per commanded
end-effector velocity (``place_capsules``), a joint near a limit gets the
barrier on its room to it, ``g . a >= -k1 g . yd - k0 h`` with ``g`` its row of
``P`` (signed towards the limit's inside). Without them the setpoint could go
where the arm's reach ends (the elbow at its limit below a goal near the base):
the arm stops following, and the links' rows, which place the links where the
arm would be had it followed, no longer hold for the arm that is there.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.common.barrier_constants import (JOINT_ACTIVATION, LR_CAPSULE, LR_EE, LR_JOINT_LIMIT,
                                                              LR_MAP, LR_OBSTACLE, LR_POINT, LR_RADIUS, LR_SETPOINT)
from dmp_obstacle_avoidance.compiled.barrier import bound_step, distance_and_normal
from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_CENTER, OB_VELOCITY, signed_distance

#: Golden-section steps for a witness point: the signed distance of a convex obstacle is convex
#: along a segment, so the search converges to its minimum; 32 steps shrink the interval by 2e-7.
WITNESS_STEPS = 32
_GOLDEN = 0.6180339887498949


@njit(cache=True)
def _distance_at(start, end, kind, row, s, p):
    for j in range(3):
        p[j] = start[j] + s * (end[j] - start[j])
    return signed_distance(kind, row, p)


@njit(cache=True)
def segment_witness(start, end, kind, row):
    """``(s, d)``: the fraction along ``start -> end`` of the point nearest the obstacle and
    its signed distance there (golden-section search: one distance per step)."""
    p = np.empty(3)
    lo, hi = 0.0, 1.0
    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    da, db = _distance_at(start, end, kind, row, a, p), _distance_at(start, end, kind, row, b, p)
    for _ in range(WITNESS_STEPS):
        if da <= db:
            hi, b, db = b, a, da
            a = hi - _GOLDEN * (hi - lo)
            da = _distance_at(start, end, kind, row, a, p)
        else:
            lo, a, da = a, b, db
            b = lo + _GOLDEN * (hi - lo)
            db = _distance_at(start, end, kind, row, b, p)
    best, d = (a, da) if da <= db else (b, db)
    for s in (0.0, 1.0):  # the minimum at an end: the search only comes within its tolerance of it
        e = _distance_at(start, end, kind, row, s, p)
        if e < d:
            best, d = s, e
    return best, d


@njit(cache=True)
def place_capsules(ee_jacobian, damping, jacobians, rotations, origins, joint_of, local_starts, local_ends,
                   starts, ends, maps_start, maps_end, linear, angular, joint_map):
    """The capsules' segments in the world and the maps ``M`` at their ends (``arm.measured_arm``):
    ``P = J_ee^T (J_ee J_ee^T + damping I)^-1 [I_3; 0]`` (nq x 3, into ``joint_map``: the joints'
    velocities per commanded end-effector velocity, orientation held), then per end point ``p`` of a
    capsule on joint ``j`` (origin ``o``, rotation ``R``, 6 x nq Jacobian ``J_j``, row
    ``joint_of[k]`` of the joint arrays): ``p = R p_local + o`` and
    ``M = J_j,v P + (J_j,w P) x (p - o)`` column by column (``v_p = v_o + w x (p - o)``);
    ``linear`` / ``angular`` (J, 3, 3) receive each joint's ``J_j,v P`` and ``J_j,w P``."""
    A = ee_jacobian @ ee_jacobian.T
    for i in range(6):
        A[i, i] += damping
    rhs = np.zeros((6, 3))
    for i in range(3):
        rhs[i, i] = 1.0
    P = ee_jacobian.T @ np.linalg.solve(A, rhs)
    joint_map[:, :] = P
    n_joints = jacobians.shape[0]
    for j in range(n_joints):
        linear[j] = jacobians[j, :3] @ P
        angular[j] = jacobians[j, 3:] @ P
    r = np.empty(3)
    for k in range(joint_of.shape[0]):
        j = joint_of[k]
        for local, points, maps in ((local_starts, starts, maps_start), (local_ends, ends, maps_end)):
            for a in range(3):
                r[a] = rotations[j, a, 0] * local[k, 0] + rotations[j, a, 1] * local[k, 1] \
                    + rotations[j, a, 2] * local[k, 2]
                points[k, a] = origins[j, a] + r[a]
            for c in range(3):
                w0, w1, w2 = angular[j, 0, c], angular[j, 1, c], angular[j, 2, c]
                maps[k, 0, c] = linear[j, 0, c] + w1 * r[2] - w2 * r[1]
                maps[k, 1, c] = linear[j, 1, c] + w2 * r[0] - w0 * r[2]
                maps[k, 2, c] = linear[j, 2, c] + w0 * r[1] - w1 * r[0]


@njit(cache=True)
def place_limit_rows(q, lower, upper, reach, joint_map, ee_position, first_index, out):
    """Write a joint-limit row (``LR_JOINT_LIMIT``) into ``out`` for each finite URDF limit within
    ``reach`` of its joint, the lower limits first, then the upper ones; returns how many. A row
    holds the room to the limit (positive inside) at ``LR_POINT``, the room's rate per commanded
    end-effector velocity (the joint's row of ``joint_map``, signed towards the inside) at
    ``LR_MAP``, the end effector at ``LR_EE``, and ``first_index`` plus the joint at ``LR_CAPSULE``
    (what the row names: ``arm.measured_arm.MeasuredArm.row_names``). An infinite limit is never near."""
    nq = q.shape[0]
    m = 0
    for side in range(2):
        for joint in range(nq):
            room = q[joint] - lower[joint] if side == 0 else upper[joint] - q[joint]
            if not room <= reach:
                continue
            sign = 1.0 if side == 0 else -1.0
            out[m, :] = 0.0
            out[m, LR_OBSTACLE] = LR_JOINT_LIMIT
            out[m, LR_CAPSULE] = first_index + joint
            out[m, LR_POINT] = room
            for a in range(3):
                out[m, LR_MAP + a] = sign * joint_map[joint, a]
                out[m, LR_EE + a] = ee_position[a]
            m += 1
    return m


@njit(cache=True)
def point_map(linear, angular, origin, p, out):
    """``M`` (3 x 3) of a point ``p`` fixed to a joint: ``linear + angular x (p - origin)`` column by column."""
    r0, r1, r2 = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
    for c in range(3):
        w0, w1, w2 = angular[0, c], angular[1, c], angular[2, c]
        out[0, c] = linear[0, c] + w1 * r2 - w2 * r1
        out[1, c] = linear[1, c] + w2 * r0 - w0 * r2
        out[2, c] = linear[2, c] + w0 * r1 - w1 * r0


@njit(cache=True)
def hull_rows(points, links, obstacles, joint_rows, linear, angular, origins, ee_position, out):
    """Fill ``out[:len(points)]`` with the rows of the links' exact witness points (radius 0):
    row ``r`` is link ``links[r]``'s point ``points[r]`` nearest obstacle ``obstacles[r]``, on the
    joint of row ``joint_rows[r]`` of ``place_capsules``' ``linear`` / ``angular`` / ``origins``,
    with its ``point_map``."""
    M = np.empty((3, 3))
    for r in range(points.shape[0]):
        j = joint_rows[r]
        point_map(linear[j], angular[j], origins[j], points[r], M)
        out[r, LR_OBSTACLE] = obstacles[r]
        out[r, LR_CAPSULE] = links[r]
        out[r, LR_RADIUS] = 0.0
        for a in range(3):
            out[r, LR_POINT + a] = points[r, a]
            out[r, LR_EE + a] = ee_position[a]
            for b in range(3):
                out[r, LR_MAP + 3 * a + b] = M[a, b]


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
def joint_limit_condition(row, y, yd, joint_margin, k0, k1, normal):
    """A joint-limit row's condition ``normal . a >= bound`` (``LR_JOINT_LIMIT``): returns ``bound``,
    or NaN when the joint is farther than ``JOINT_ACTIVATION`` from its limit less ``joint_margin``.
    With ``g`` the row's rate map (``LR_MAP``'s first three), the joint's room carried with the
    setpoint is ``h = room + g . (y - y_w) - joint_margin``, ``h' = g . yd``, ``h'' ~= g . a`` (the
    change of ``g`` over a tick neglected, as for a link's ``M``): the barrier's
    ``h'' + k1 h' + k0 h >= 0`` on the joint."""
    h = row[LR_POINT] - joint_margin
    hdot = 0.0
    for a in range(3):
        g = row[LR_MAP + a]
        h += g * (y[a] - row[LR_EE + a])
        hdot += g * yd[a]
        normal[a] = g
    if h > JOINT_ACTIVATION:
        return math.nan
    return -k1 * hdot - k0 * h


@njit(cache=True)
def link_conditions(link_rows, n_links, kinds, rows, y, yd, margin, joint_margin, k0, k1, emergency_gain, activation,
                    normals, bounds, capsules, points, obstacles, stiff, first):
    """Write the links' conditions ``normals[r] . a >= bounds[r]`` from row ``first`` on, with the
    row's capsule index in ``capsules``, its obstacle's in ``obstacles`` and its point ``points[r]``
    (the witness carried with the setpoint, or with the arm's lag where that is nearer: where the
    barrier's slide starts from); returns the index after the last row written.
    A joint-limit row (``LR_JOINT_LIMIT``) gets ``joint_limit_condition``'s, with obstacle -1 (no slide)
    and the setpoint as its point. ``stiff[r]``: row ``r``'s stiff bound (``common.barrier_bound``) is in
    force (never for a joint limit)."""
    m = first
    p = np.empty(3)
    n = np.empty(3)
    p_lag = np.empty(3)
    n_lag = np.empty(3)
    for r in range(n_links):
        i = int(link_rows[r, LR_OBSTACLE])
        if i == LR_JOINT_LIMIT:
            bound = joint_limit_condition(link_rows[r], y, yd, joint_margin, k0, k1, normals[m])
            if bound == bound:  # not NaN: within the activation
                bounds[m] = bound
                capsules[m] = int(link_rows[r, LR_CAPSULE])
                obstacles[m] = -1
                stiff[m] = 0
                for a in range(3):
                    points[m, a] = y[a]
                m += 1
            continue
        lagging = False
        for a in range(3):
            shift = 0.0
            lag = 0.0
            for b in range(3):
                shift += link_rows[r, LR_MAP + 3 * a + b] * (y[b] - link_rows[r, LR_EE + b])
                lag += link_rows[r, LR_MAP + 3 * a + b] * (link_rows[r, LR_EE + b] - link_rows[r, LR_SETPOINT + b])
            p[a] = link_rows[r, LR_POINT + a] + shift
            p_lag[a] = p[a] + lag
            lagging = lagging or lag != 0.0
        radius = link_rows[r, LR_RADIUS]
        gap = math.sqrt((p[0] - rows[i, OB_CENTER]) ** 2 + (p[1] - rows[i, OB_CENTER + 1]) ** 2
                        + (p[2] - rows[i, OB_CENTER + 2]) ** 2) - rows[i, OB_BOUND] - radius
        if lagging:
            gap = min(gap, math.sqrt((p_lag[0] - rows[i, OB_CENTER]) ** 2 + (p_lag[1] - rows[i, OB_CENTER + 1]) ** 2
                                     + (p_lag[2] - rows[i, OB_CENTER + 2]) ** 2) - rows[i, OB_BOUND] - radius)
        if gap - margin > activation:
            continue
        h = distance_and_normal(kinds[i], rows[i], p, n) - radius - margin
        if lagging:
            h_lag = distance_and_normal(kinds[i], rows[i], p_lag, n_lag) - radius - margin
            if h_lag < h:
                h = h_lag
                for a in range(3):
                    p[a], n[a] = p_lag[a], n_lag[a]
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
        bound, is_stiff = bound_step(h, hdot, margin, k0, k1, emergency_gain)
        bounds[m] = bound
        stiff[m] = 1 if is_stiff else 0
        capsules[m] = int(link_rows[r, LR_CAPSULE])
        obstacles[m] = i
        for a in range(3):
            points[m, a] = p[a]
        m += 1
    return m
