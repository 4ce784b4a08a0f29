"""Bounds no avoidance can beat on a scene, and the controller's own model of
the arm at a goal: what ``bench/bench_avoidance.py`` judges its figures
against (``test/test_bench_bounds.py`` checks them).

* ``point_bounds``: per scene, the least path overhead of any path that keeps a
  clearance from the obstacle (round its inscribed ball; from the appearance on,
  round every ball inside it: ``shortest_path_bound``) and the least peak
  acceleration that can (``acceleration_lower_bound``);
* ``arm_model_clearance_at_goal``: whether the shipped controller's tool,
  forearm and housing points can be at the goal (else its barrier stops short).

The real arm's side (PyBullet's link shapes) is ``sim.goal_feasibility``.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np

from dmp_obstacle_avoidance.common.barrier_constants import LR_POINT, LR_RADIUS
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.rollout import modelled_arm
from dmp_obstacle_avoidance.control.random_scenes import clearance_along
from dmp_obstacle_avoidance.coupling import CouplingModel


def inscribed_radius(ob) -> float:
    kind = ob.kind
    if kind == "sphere":
        return ob.radius
    if kind == "ellipsoid":
        return float(min(ob.semi_axes))
    if kind == "cylinder":
        return min(ob.radius, ob.height / 2)
    return float(min(ob.half))


def ball_detour(start, goal, center, radius) -> float:
    """Length of the shortest path from ``start`` to ``goal`` (both outside) around the ball."""
    d = goal - start
    s = float(np.clip((center - start) @ d / (d @ d), 0.0, 1.0))
    if np.linalg.norm(start + s * d - center) >= radius:
        return float(np.linalg.norm(d))
    a, b = float(np.linalg.norm(start - center)), float(np.linalg.norm(goal - center))
    angle = math.acos(float(np.clip((start - center) @ (goal - center) / (a * b), -1.0, 1.0)))
    arc = angle - math.acos(min(1.0, radius / a)) - math.acos(min(1.0, radius / b))
    return (math.sqrt(max(a * a - radius * radius, 0.0)) + math.sqrt(max(b * b - radius * radius, 0.0))
            + radius * max(arc, 0.0))


def detour_lower_bound(start, goal, center, radius) -> float:
    """Shortest path from start to goal around a ball, over the straight distance, minus 1."""
    a, b = np.linalg.norm(start - center), np.linalg.norm(goal - center)
    if a <= radius or b <= radius:
        return float("nan")
    return ball_detour(start, goal, center, radius) / float(np.linalg.norm(goal - start)) - 1.0


def shortest_path_bound(start, goal, body, rng, samples: int = 400) -> float:
    """A length no path from ``start`` to ``goal`` outside the convex ``body`` can beat.

    Every ball inside the body is an obstacle too, so the path is at least
    as long as the way around the worst of them: balls centred on the
    straight segment and at random points of the body, each of radius
    ``-signed_distance`` (inside the body). Rigorous, and tighter than the
    inscribed sphere at the centre for long boxes and cylinders."""
    candidates = np.vstack([np.linspace(start, goal, 200), body.center[None],
                            body.center + rng.uniform(-body.bounding_radius, body.bounding_radius, (samples, 3))])
    depth = -np.asarray(body.signed_distance(candidates), float)
    best = float(np.linalg.norm(goal - start))
    for center, radius in zip(candidates[depth > 0], depth[depth > 0]):
        best = max(best, ball_detour(start, goal, center, radius))
    return best


def overhead_bound_from_appearance(rs, clearance: float):
    """Per scene, the least path overhead of any avoidance that keeps ``clearance``
    from the obstacle (at its appearance pose): the nominal path up to the
    appearance, then the shortest way round from there (turning on the spot:
    a dynamic system does worse). ``None`` when the nominal point is already
    within ``clearance`` at the appearance or the goal is: no path keeps it."""
    timed = rs.scene.obstacles[0]
    body = timed.obstacle.rounded(clearance)  # the exact clearance: the shape swept by a ball
    k = min(int(np.searchsorted(rs.nominal_t, timed.appear)), len(rs.nominal_t) - 1)
    here, goal = rs.nominal_y[k], np.asarray(rs.scene.goal, float)
    if float(body.signed_distance(here)) < 0.0 or float(body.signed_distance(goal)) < 0.0:
        return None
    steps = np.linalg.norm(np.diff(rs.nominal_y, axis=0), axis=1)
    rng = np.random.default_rng(0)
    return (float(steps[:k].sum()) + shortest_path_bound(here, goal, body, rng)) / float(steps.sum()) - 1.0


def acceleration_lower_bound(rs, clearance: float, horizon: float = 1.0, samples: int = 1000) -> float:
    """The least peak acceleration that can keep ``clearance`` from the obstacle after it appears.

    With ``|a| <= A`` from the nominal state ``(p, v)`` at the appearance, the point at time ``t``
    later lies in the ball ``B(p + v t, A t^2 / 2)``; when that ball is inside the obstacle grown
    by ``clearance`` (its signed distance there at most ``-A t^2 / 2``), contact cannot be avoided.
    So ``A >= max_t 2 (clearance - d(p + v t)) / t^2`` (moving obstacles at their velocity): v^2 / 2D
    head-on at distance D. Rigorous, and weak: it ignores that the path must stay clear at every t."""
    timed = rs.scene.obstacles[0]
    t, y = rs.nominal_t, rs.nominal_y
    k = min(int(np.searchsorted(t, timed.appear)), len(t) - 2)
    velocity = (y[k + 1] - y[max(k - 1, 0)]) / (t[k + 1] - t[max(k - 1, 0)])
    later = np.linspace(horizon / samples, horizon, samples)
    depth = clearance - clearance_along(timed, t[k] + later, y[k] + np.outer(later, velocity))
    return float(np.max(np.where(depth > 0.0, 2.0 * depth / later ** 2, 0.0)))


class PointBounds(NamedTuple):
    """What no avoidance of a scene's obstacle can beat (``point_bounds``)."""

    inscribed: float            # path overhead round the inscribed ball grown by the clearance (nan: inside)
    tool: Optional[float]       # overhead from the appearance on, the tool's clearance kept (None: blocked)
    point: Optional[float]      # the same for the bare point (the barrier margin only)
    tool_acceleration: float    # least peak acceleration that keeps the tool's clearance (m/s^2)


def point_bounds(rs, inflation: float, margin: float) -> PointBounds:
    """The bounds of one ``random_scenes.RandomScene`` for a tool of clearance ``inflation``
    (``obstacle_inflation + barrier_margin``) and a bare point of clearance ``margin``."""
    timed = rs.scene.obstacles[0]
    return PointBounds(
        inscribed=detour_lower_bound(rs.scene.start, rs.scene.goal, timed.obstacle.center,
                                     inscribed_radius(timed.obstacle) + inflation),
        tool=overhead_bound_from_appearance(rs, inflation),
        point=overhead_bound_from_appearance(rs, margin),
        tool_acceleration=acceleration_lower_bound(rs, inflation))


def arm_model_clearance_at_goal(scene, times, config=None, dmp=None) -> float:
    """The barrier's least ``h`` with the setpoint at the goal, over all its rows and over
    ``times``: the controlled point's (``d - margin``) and, with ``arm_rows``, every link's of the
    arm the IK puts there (``control.rollout.modelled_arm``: ``d - radius - margin`` at each witness
    point). Below 0 the shipped controller's own model of the arm cannot be at that goal, so its
    barrier stops short of it (a goal miss by design, as for ``goal_free``)."""
    config = config or ControllerConfig()
    controller = ReactiveController(dmp=dmp, coupling=CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)), config=config)
    goal, timed = np.asarray(scene.goal, float), scene.obstacles[0]
    controller.update_measurement(goal, np.zeros(3), 0.0)
    arm = controller.measured_arm
    if arm is not None:
        kinematic = modelled_arm(arm)
        kinematic.set_obstacles({})
        kinematic.place_at(goal)
        controller.update_joint_state(arm.joint_names, kinematic.q, 0.0)
    controller.tick(0.001, 0.001)  # the points placed for the setpoint at the goal
    least = np.inf
    for t in (times if np.any(timed.obstacle.velocity) else times[:1]):
        ob = timed.at(float(t))
        if ob is None:
            continue
        controller.upsert_obstacle(("scene", 0), ob, float(t))
        rows = controller.obstacles()[controller.obstacle_layout().barrier_first:]
        # no row: the selection left the obstacle out, beyond the barrier's reach of every point
        least = min(least, min((float(row.signed_distance(goal)) for row in rows), default=np.inf)
                    - config.barrier_margin)
        for row in controller.current_link_rows():
            point = row[LR_POINT:LR_POINT + 3]
            least = min(least, float(ob.signed_distance(point)) - float(row[LR_RADIUS]) - config.barrier_margin)
    return least
