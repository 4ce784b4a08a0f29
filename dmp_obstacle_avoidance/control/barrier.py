"""The collision barrier: a safety filter on the commanded acceleration that
keeps the controlled point outside every (inflated) obstacle, static or
moving, whatever the coupling term does.

Per obstacle ``i`` the barrier is ``h_i = d_i(y) - margin`` with ``d_i`` the
signed distance to the obstacle (already grown by ``obstacle_inflation``, the
tool's radius). The filter enforces the second-order (exponential) control
barrier condition of Nguyen and Sreenath 2016 (see also Ames et al. 2019,
"Control Barrier Functions: Theory and Applications")::

    h_i'' + k1 h_i' + k0 h_i >= 0,   h_i' = n_i . (ydot - pdot_i),

with ``n_i = grad d_i``. With the obstacle's acceleration zero and ``u`` the
velocity relative to it, ``h_i'' = n_i . a + u^T (Hess d_i) u`` exactly, so the
condition is linear in the command: ``n_i . a >= b_i = -k1 h_i' - k0 h_i -
u^T (Hess d_i) u`` (``curvature_term``: a second difference of ``d_i`` along
``u``). For a convex obstacle ``d_i`` is convex outside it and the curvature
term is >= 0: it is how fast the surface curves away from a point moving past
it, which lets the point curve round the obstacle at the clearance it keeps.
Dropping it (``curvature=False``) leaves ``n_i . a >= -k1 h_i' - k0 h_i``,
sufficient but conservative: it refuses every curve towards the obstacle, so
a point sliding past leaves along the tangent and the DMP has to pull it back
(on the tuning scenes, with the earlier gains k0 100, k1 20, the median
detour was 20 % of the path, against 14 % with the term). The term takes the point's velocity to be ``yd``: the
controller keeps it for the controlled point and the tool points (rigid
offsets along the held tool axis). The links' rows (``link_conditions``) have
no curvature term: their points move with ``M yd``, not ``yd``. With ``k1 = 2 lambda,
k0 = lambda^2`` (a double pole at ``-lambda``) and ``h' + lambda h >= 0`` at
the start, ``h`` stays >= 0.

The filtered acceleration is the closest to the nominal one that meets every
condition: ``min |a - a_nom|^2 s.t. n_i . a >= b_i`` -- the closed-form
half-space projection for one active obstacle, Hildreth's dual coordinate
ascent (a few sweeps over the active set) for several. It must also respect
``|a| <= max_acceleration``: if the projection is longer, it is shortened when
that still meets the conditions, else the command brakes at the limit along
the normal of the most violated condition. A point the condition has not held
(an obstacle appearing close to it, fast towards it) gets a stiffer bound
(``common.barrier_bound``), and the limit is then ``emergency_acceleration``. Far from obstacles the conditions
are slack and the nominal acceleration (DMP plus learnt or hand-tuned
coupling) passes unchanged; the steering coupling supplies the tangential
motion, so a goal straight behind an obstacle does not deadlock.

``compiled.barrier`` is the same filter for the compiled tick.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.common.barrier_constants import (ACTIVATION, CURVATURE_STEP, ESCAPE_MIN, FALLBACK_AXES,
                                                              GRADIENT_STEP, JOINT_ACTIVATION, LR_CAPSULE, LR_EE,
                                                              LR_JOINT_LIMIT, LR_MAP, LR_OBSTACLE, LR_POINT, LR_RADIUS,
                                                              LR_SETPOINT, LR_WIDTH, NORMAL_MIN, SWEEPS, UP)
from dmp_obstacle_avoidance.common.barrier_bound import condition_bound
from dmp_obstacle_avoidance.common.barrier_margin import link_margin
from dmp_obstacle_avoidance.common.limits import LimitFlag
from dmp_obstacle_avoidance.geometry.shapes import Obstacle

@dataclass
class BarrierConfig:
    """The barrier's settings; ``control.moving_step.barrier_config`` reads them off a
    ``ControllerConfig``, whose parameter table holds their defaults, units and ranges."""
    enabled: bool
    margin: float       # m beyond the inflated surface
    k0: float           # 1/s^2 (lambda^2)
    k1: float           # 1/s   (2 lambda)
    slide: float        # the blocked push turned into tangential acceleration (0 = pure projection)
    over_the_top: float  # weight of the slide's way over the top (escape_tangent); 0 = the nearest rim
    curvature: bool     # keep the u^T (Hess d) u term of h'' (exact), not only n . a (sufficient)
    goal_margin: float  # m: the links' margin near the goal (common.barrier_margin)
    goal_radius: float  # m: where the links' margin starts to fall towards goal_margin
    joint_limit_margin: float  # rad the joint-limit rows keep inside each limit
    emergency_gain: float = 0.0  # 1/s: the stiff bound near contact (common.barrier_bound); 0 = off
    emergency_acceleration: float = 0.0  # m/s^2 the filter may use while a stiff bound is in force


def distance_and_normal(obstacle: Obstacle, y: np.ndarray):
    """Signed distance at ``y`` and its gradient (unit normal pointing away):
    from the closest surface point outside, by central differences on or
    inside the surface."""
    d = float(obstacle.signed_distance(y))
    if d > 1e-9:
        n = y - obstacle.closest_point(y)
        norm = float(np.sqrt(n @ n))
        if norm > 1e-12:
            return d, n / norm
    n = np.empty(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = GRADIENT_STEP
        n[j] = (float(obstacle.signed_distance(y + e)) - float(obstacle.signed_distance(y - e))) / (2 * GRADIENT_STEP)
    norm = float(np.sqrt(n @ n))
    if norm < 1e-9:  # at a ridge of the distance (the centre): away from the centre, else up
        n = y - obstacle.center
        norm = float(np.sqrt(n @ n))
        if norm < 1e-12:
            n, norm = np.array([0.0, 0.0, 1.0]), 1.0
    return d, n / norm


def curvature_term(obstacle: Obstacle, y, u, d: float) -> float:
    """``u^T (Hess d) u`` at ``y``: the second difference of the signed distance
    along ``u`` (the velocity relative to the obstacle), times ``|u|^2``.

    Outside a convex body the distance is convex, so this is >= 0, and at most
    ``|u_t|^2 / d`` (the distance to the body's nearest point alone curves that
    much; the difference is capped at ``1 / d``). It is what ``h''`` gains when
    the point moves past the body: the part of its path that curves away from
    the surface on its own. Zero within twice ``CURVATURE_STEP`` of the
    surface, where the difference would reach near or inside it."""
    speed_squared = float(u @ u)
    if d <= 2.0 * CURVATURE_STEP or speed_squared < 1e-18:
        return 0.0
    e = CURVATURE_STEP * u / np.sqrt(speed_squared)
    second = (float(obstacle.signed_distance(y + e)) - 2.0 * d + float(obstacle.signed_distance(y - e))) \
        / CURVATURE_STEP ** 2
    return speed_squared * min(max(second, 0.0), 1.0 / d)


def barrier_conditions(obstacles: Sequence[Obstacle], y, yd, config: BarrierConfig, centers=None,
                       curvature_rows: Optional[int] = None, stiff=None):
    """``(normals (m, 3), bounds (m,))`` of the conditions ``n . a >= b``; the
    obstacles' centres are appended to ``centers`` when it is a list, and whether each
    row's stiff bound is in force (``common.barrier_bound``) to ``stiff``. The
    curvature term (``config.curvature``) is kept for the first
    ``curvature_rows`` obstacles (all when ``None``): those whose point moves
    with ``yd``."""
    normals, bounds = [], []
    for index, ob in enumerate(obstacles):
        # the bounding sphere first: d >= |y - c| - bound, so a far obstacle is skipped without its distance
        if float(np.sqrt((y - ob.center) @ (y - ob.center))) - ob.bounding_radius - config.margin > ACTIVATION:
            continue
        d, n = distance_and_normal(ob, y)
        h = d - config.margin
        if h > ACTIVATION:
            continue
        relative = yd - ob.velocity
        hdot = float(n @ relative)
        normals.append(n)
        bound, is_stiff = condition_bound(h, hdot, config.margin, config.k0, config.k1, config.emergency_gain)
        if stiff is not None:
            stiff.append(is_stiff)
        if config.curvature and (curvature_rows is None or index < curvature_rows):
            bound -= curvature_term(ob, y, relative, d)
        bounds.append(bound)
        if centers is not None:
            centers.append(ob.center)
    return np.array(normals).reshape(-1, 3), np.array(bounds)


def project_onto_conditions(a_nominal, normals, bounds, sweeps: int = SWEEPS) -> np.ndarray:
    """``argmin |a - a_nominal|^2`` subject to ``normals @ a >= bounds`` (Hildreth)."""
    a = np.array(a_nominal, float)
    m = len(bounds)
    if m == 0:
        return a
    multipliers = np.zeros(m)
    for _ in range(sweeps if m > 1 else 1):
        for i in range(m):
            n = normals[i]
            nn = float(n @ n)
            if nn < NORMAL_MIN:  # a link the command cannot move: left to the brake
                continue
            step = (bounds[i] - n @ a) / nn
            new = max(0.0, multipliers[i] + step)
            a = a + (new - multipliers[i]) * n
            multipliers[i] = new
    return a


def escape_tangent(n, y, center, goal, over_the_top: float) -> np.ndarray:
    """Unit tangent of the barrier surface (``_|_ n``) to slide along: the sum
    of the tangential parts of ``(goal - y) / |goal - y|`` (towards the goal)
    and of a way round. The way round is towards the obstacle's nearest rim,
    ``(y - centre) / |y - centre|`` (away from its middle), and, weighted by
    ``over_the_top |o|``, over the top: world up less its part along the way
    to the goal, ``o = z - (z . w) w`` with ``w`` that way's unit (``|o|`` is
    the sine of the way's angle from the vertical, so a way straight up or
    down keeps the rim alone); the rim has the rest of the weight. Over the
    top (``over_the_top`` 1), the barrier alone detours less on the tuning
    seed (median overhead 10.6 % against 12.1 %, the same 74 of 79
    successes): an arm's links are above its tool, and over an obstacle they
    pass higher still. Through the physics it missed one more goal on a
    held-out seed, so the default is the rim (docs/avoidance.md). Where the
    sum vanishes, world z (over the top), else world x, is taken. It depends
    on the position only, never on the velocity, so sliding cannot pump
    itself up."""
    def tangential(v):
        size = float(np.sqrt(v @ v))
        if size < 1e-12:
            return np.zeros(3)
        v = v / size
        return v - float(v @ n) * n
    way = goal - y
    length = float(np.sqrt(way @ way))
    over = np.zeros(3)
    if length >= 1e-12 and over_the_top > 0.0:
        up, unit = np.array(UP), way / length
        over = up - float(up @ unit) * unit
    weight = over_the_top * float(np.sqrt(over @ over))
    escape = tangential(way) + weight * tangential(over) + (1.0 - weight) * tangential(y - center)
    size = float(np.sqrt(escape @ escape))
    if size >= ESCAPE_MIN:
        return escape / size
    for axis in FALLBACK_AXES:
        axis = np.array(axis)
        tangent = axis - float(axis @ n) * n
        size = float(np.sqrt(tangent @ tangent))
        if size > 1e-6:
            return tangent / size
    return np.zeros(3)  # unreachable: n cannot be parallel to both axes


def link_conditions(link_rows, obstacles: Sequence[Obstacle], y, yd, config: BarrierConfig, goal=None):
    """``(normals (m, 3), bounds (m,), capsules (m,), points (m, 3), centers (m, 3), stiff (m,))``: the links'
    conditions ``(M^T n) . a >= b`` (``compiled.links``) for the rows ``link_rows`` (``LR_*``) on
    ``obstacles`` (their ``LR_OBSTACLE`` indices), with each row's witness point carried with the
    setpoint ``y``, or with the arm's lag behind its setpoint where that is nearer (``points``), and
    its obstacle's centre (where the row's slide goes round). The margin is ``common.barrier_margin.link_margin``'s for the setpoint's distance to ``goal``.
    A joint-limit row (``LR_JOINT_LIMIT``: ``compiled.links.joint_limit_condition``) has the
    setpoint as its point and no centre (NaN: it does not slide). ``stiff``: the row's stiff bound
    (``common.barrier_bound``) is in force (never for a joint limit)."""
    normals, bounds, capsules, points, centers, stiff = [], [], [], [], [], []
    goal_distance = -1.0 if goal is None else float(np.linalg.norm(np.asarray(y, float) - np.asarray(goal, float)))
    margin = link_margin(config.margin, config.goal_margin, config.goal_radius, goal_distance)
    for row in np.asarray(link_rows, float).reshape(-1, LR_WIDTH):
        if int(row[LR_OBSTACLE]) == LR_JOINT_LIMIT:
            rate = row[LR_MAP:LR_MAP + 3]
            h = float(row[LR_POINT] + rate @ (y - row[LR_EE:LR_EE + 3])) - config.joint_limit_margin
            if h > JOINT_ACTIVATION:
                continue
            normals.append(rate.copy())
            bounds.append(-config.k1 * float(rate @ yd) - config.k0 * h)
            stiff.append(False)
            capsules.append(int(row[LR_CAPSULE]))
            points.append(np.array(y, float))
            centers.append(np.full(3, np.nan))
            continue
        ob = obstacles[int(row[LR_OBSTACLE])]
        M = row[LR_MAP:LR_MAP + 9].reshape(3, 3)
        p = row[LR_POINT:LR_POINT + 3] + M @ (y - row[LR_EE:LR_EE + 3])
        lag = M @ (row[LR_EE:LR_EE + 3] - row[LR_SETPOINT:LR_SETPOINT + 3])
        placed = (p, p + lag) if np.any(lag != 0.0) else (p,)
        radius = float(row[LR_RADIUS])
        if min(float(np.sqrt((x - ob.center) @ (x - ob.center))) for x in placed) \
                - ob.bounding_radius - radius - margin > ACTIVATION:
            continue
        (d, n), p = min(((distance_and_normal(ob, x), x) for x in placed), key=lambda found: found[0][0])
        h = d - radius - margin
        if h > ACTIVATION:
            continue
        normals.append(M.T @ n)
        bound, is_stiff = condition_bound(h, float(n @ (M @ yd - ob.velocity)), margin, config.k0, config.k1,
                                          config.emergency_gain)
        bounds.append(bound)
        stiff.append(is_stiff)
        capsules.append(int(row[LR_CAPSULE]))
        points.append(p)
        centers.append(ob.center)
    return (np.array(normals).reshape(-1, 3), np.array(bounds), np.array(capsules, int),
            np.array(points).reshape(-1, 3), np.array(centers).reshape(-1, 3), np.array(stiff, bool))


def filter_acceleration(a_nominal, y, yd, obstacles: Sequence[Obstacle], config: BarrierConfig,
                        max_acceleration: float, goal=None, curvature_rows: Optional[int] = None, links=None):
    """``(acceleration, LimitFlag, braked)``: the barrier-filtered command.

    Where a condition binds, the push it blocks (``b_i - n_i . a_nominal``)
    is turned, times ``slide``, into acceleration along ``escape_tangent``:
    a point pressed against an obstacle by the DMP's spring slides around it
    instead of resting where the spring and the barrier cancel (the
    deadlock of a goal straight behind an obstacle). The projection then
    meets every condition as before.

    ``links`` (``link_conditions``' output) join the projection without sliding; when the
    command within the limit cannot meet them, it brakes the setpoint to a stop (against its
    velocity) and ``braked`` is the capsule index of that link (else -1); for a joint-limit row
    it backs away from the limit at the limit instead (along the row's normal: stopping where a
    joint is already past its margin would hold it there). While some row's stiff bound is in
    force (``common.barrier_bound``: a point close to contact and fast towards it) the limit is
    ``config.emergency_acceleration`` if that is higher."""
    a_nominal = np.asarray(a_nominal, float)
    link_normals, link_bounds, link_capsules, link_points, link_centers, link_stiff = links if links is not None \
        else (np.zeros((0, 3)), np.zeros(0), (), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool))
    if not config.enabled or (not obstacles and not len(link_bounds)):
        return a_nominal, LimitFlag.NONE, -1
    y, yd = np.asarray(y, float), np.asarray(yd, float)
    centers, stiff = [], []
    normals, bounds = barrier_conditions(obstacles, y, yd, config, centers, curvature_rows, stiff)
    m_obstacles = len(bounds)
    normals, bounds = np.vstack([normals, link_normals]), np.concatenate([bounds, link_bounds])
    if len(bounds) == 0 or np.all(normals @ a_nominal >= bounds):
        return a_nominal, LimitFlag.NONE, -1
    acted = LimitFlag.BARRIER
    if any(stiff) or np.any(link_stiff):  # a stiff bound in force: the emergency's allowance
        acted |= LimitFlag.BARRIER_EMERGENCY
        max_acceleration = max(max_acceleration, config.emergency_acceleration)
    start = a_nominal
    if config.slide > 0.0 and goal is not None:
        start = a_nominal.copy()
        goal = np.asarray(goal, float)
        for i, (n, b) in enumerate(zip(normals, bounds)):
            push = b - float(n @ a_nominal)
            if push <= 0.0:
                continue
            if i < m_obstacles:
                tangent = escape_tangent(n, y, centers[i], goal, config.over_the_top)
            else:  # a link's row: round the obstacle from the link's point, towards the goal
                size = float(np.sqrt(n @ n))
                r = i - m_obstacles
                if size * size < NORMAL_MIN or np.isnan(link_centers[r, 0]):  # a joint limit: nothing to go round
                    continue
                tangent = escape_tangent(n / size, link_points[r], link_centers[r], goal + (link_points[r] - y),
                                         config.over_the_top)
            start = start + (config.slide * push) * tangent
    a = project_onto_conditions(start, normals, bounds)
    if start is not a_nominal and float(a @ a) > max_acceleration ** 2:
        a = project_onto_conditions(a_nominal, normals, bounds)  # no room to slide: the plain projection
    norm = float(np.sqrt(a @ a))
    if norm <= max_acceleration:
        return a, acted, -1
    shortened = a * (max_acceleration / norm)
    if np.all(normals @ shortened >= bounds - 1e-9):
        return shortened, acted, -1
    worst = int(np.argmax(bounds - normals @ shortened))
    if worst >= m_obstacles:  # a link: stop the end effector, which stops the link
        r = worst - m_obstacles
        size = float(np.sqrt(normals[worst] @ normals[worst]))
        if np.isnan(link_centers[r, 0]) and size * size >= NORMAL_MIN:  # a joint limit: back along its rate map
            return (max_acceleration / size) * normals[worst], acted | LimitFlag.BARRIER_BRAKE, \
                int(link_capsules[r])
        speed = float(np.sqrt(yd @ yd))
        stop = -max_acceleration * yd / speed if speed > 1e-12 else np.zeros(3)
        return stop, acted | LimitFlag.BARRIER_BRAKE, int(link_capsules[r])
    return max_acceleration * normals[worst], acted | LimitFlag.BARRIER_BRAKE, -1
