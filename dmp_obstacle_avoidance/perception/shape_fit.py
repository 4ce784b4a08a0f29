"""An obstacle shape from the points a depth camera sees of it (one side only).

Four families, the shapes the controller's features and barrier know (``geometry.shapes``), each
fitted by least squares to the points' surface:

* sphere: the algebraic fit ``|p|^2 = 2 c . p + (r^2 - |c|^2)``, then Gauss-Newton steps on the
  geometric residual ``|p - c| - r``;
* upright cylinder (axis along the world z, as posts and bottles stand): the same for a circle in
  x-y, the height from the points' z span;
* box turned about z: the yaw of the least-area rectangle round the points' x-y projection (a
  rotating-calipers search in 2 degree steps), the size from the points' spans in that frame;
* axis-aligned ellipsoid: the algebraic fit ``a x^2 + b y^2 + c z^2 + d x + e y + f z = 1``.

The unseen side is the family's continuation: a sphere's, cylinder's or ellipsoid's surface
equation closes it; a box seen from above-front shows its top face, which gives its footprint,
and its front face, which gives its height. Of the families that fit, the simplest whose RMS
surface residual is within ``SIMPLER_WITHIN`` of the best one is taken (a sphere fits a box's
points worse than the box does, but an ellipsoid fits a sphere's as well as the sphere). The
chosen shape is then grown until the 95th percentile of the points lies inside it (the camera's
noise and a fit that falls short), and by ``inflation`` on every side.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Obstacle, Sphere

#: A simpler family is taken if its RMS residual is at most this factor of the best one's plus 0.5 mm.
SIMPLER_WITHIN = (1.1, 0.0005)
#: The least extent of a fitted shape along any axis (m): a patch seen edge-on is no thinner.
MIN_SIZE = 0.02
_YAWS = np.radians(np.arange(0.0, 90.0, 2.0))


@dataclass
class Fit:
    obstacle: Obstacle
    family: str
    rms: float          # m: RMS signed distance of the points to the fitted surface, before growing


def _gauss_newton_sphere(points: np.ndarray, center: np.ndarray, radius: float, steps: int = 3):
    for _ in range(steps):
        d = points - center
        n = np.maximum(np.sqrt((d * d).sum(axis=1)), 1e-12)
        jac = np.column_stack([-d / n[:, None], -np.ones(len(points))])
        try:  # the normal equations: a 4 x 4 (3 x 3) solve
            step = np.linalg.solve(jac.T @ jac, -(jac.T @ (n - radius)))
        except np.linalg.LinAlgError:
            break
        center, radius = center + step[:-1], radius + step[-1]
    return center, radius


def _sphere_in(points: np.ndarray):
    """Centre and radius of the sphere (or circle, for 2-D points) nearest the points."""
    a = np.column_stack([2.0 * points, np.ones(len(points))])
    try:
        x = np.linalg.solve(a.T @ a, a.T @ (points * points).sum(axis=1))
    except np.linalg.LinAlgError:
        return np.zeros(points.shape[1]), math.nan
    center = x[:-1]
    radius = math.sqrt(max(float(x[-1] + center @ center), 1e-10))
    return _gauss_newton_sphere(points, center, radius)


def _faces_camera(center, points, view) -> bool:
    """A convex body's centre lies behind the surface the camera sees of it."""
    return view is None or float((np.asarray(center) - points.mean(axis=0)) @ view) > 0.0


def _half_span(points):
    return 0.5 * float(np.max(np.ptp(points, axis=0)))


def fit_sphere(points, view=None) -> Optional[Obstacle]:
    center, radius = _sphere_in(points)
    if not (math.isfinite(radius) and radius < 3.0 * max(_half_span(points), MIN_SIZE)
            and _faces_camera(center, points, view)):
        return None  # a flat patch fits a sphere of any size
    return Sphere(center, max(radius, 0.5 * MIN_SIZE))


def fit_cylinder(points, view=None) -> Optional[Obstacle]:
    low, high = float(points[:, 2].min()), float(points[:, 2].max())
    # the circle from the side wall alone: the caps' points lie inside it and would shrink it
    side = points[(points[:, 2] > low + 0.01) & (points[:, 2] < high - 0.01)]
    center_xy, radius = _sphere_in((side if len(side) >= 10 else points)[:, :2])
    center = np.array([center_xy[0], center_xy[1], 0.5 * (low + high)])
    if not (math.isfinite(radius) and radius < 3.0 * max(_half_span(points[:, :2]), MIN_SIZE)
            and _faces_camera(center[:2], points[:, :2], None if view is None else view[:2])):
        return None
    return Cylinder(center, max(radius, 0.5 * MIN_SIZE), max(high - low, MIN_SIZE))


def fit_box(points, view=None) -> Obstacle:
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    c, s = np.cos(_YAWS), np.sin(_YAWS)
    u = xy[:, :1] * c + xy[:, 1:] * s            # (N, yaws): along the box's x
    v = -xy[:, :1] * s + xy[:, 1:] * c           # ... its y
    area = np.ptp(u, axis=0) * np.ptp(v, axis=0)
    k = int(np.argmin(area))
    yaw = float(_YAWS[k])
    # the faces at the spans' 1st and 99th percentiles: the noise's outliers do not widen the box
    # (``grown_to_hold`` takes them in again)
    local = np.column_stack([u[:, k], v[:, k], points[:, 2]])
    lo, hi = np.percentile(local, 1, axis=0), np.percentile(local, 99, axis=0)
    mid = 0.5 * (lo + hi)
    center_xy = points[:, :2].mean(axis=0) + np.array([mid[0] * c[k] - mid[1] * s[k], mid[0] * s[k] + mid[1] * c[k]])
    return Box([center_xy[0], center_xy[1], mid[2]], np.maximum(hi - lo, MIN_SIZE),
               orientation=[0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def fit_ellipsoid(points, view=None) -> Optional[Obstacle]:
    mean = points.mean(axis=0)
    x, y, z = (points - mean).T  # about the points' mean: the equation's right side 1 stays positive
    a = np.column_stack([x * x, y * y, z * z, x, y, z])
    try:
        theta = np.linalg.solve(a.T @ a, a.sum(axis=0))
    except np.linalg.LinAlgError:
        return None
    quadratic, linear = theta[:3], theta[3:]
    if np.any(quadratic <= 1e-9):
        return None
    center = mean - linear / (2.0 * quadratic)
    scale = 1.0 + float((linear * linear / (4.0 * quadratic)).sum())
    semi_axes = np.sqrt(scale / quadratic)
    if not (np.all(np.isfinite(semi_axes)) and semi_axes.max() < 3.0 * max(_half_span(points), MIN_SIZE)
            and _faces_camera(center, points, view)):
        return None
    return Ellipsoid(center, np.maximum(semi_axes, 0.5 * MIN_SIZE))


#: Simplest first.
FAMILIES = (("sphere", fit_sphere), ("cylinder", fit_cylinder), ("box", fit_box), ("ellipsoid", fit_ellipsoid))


def surface_distance(obstacle: Obstacle, points: np.ndarray) -> np.ndarray:
    """The points' signed distances to the surface: exact, but for an ellipsoid Sampson's first-order
    approximation ``f / |grad f|`` of ``f = |(p - c) / a|^2 - 1`` (the exact one is an iterative
    solve, 2.4 ms for 150 points here, 20 times the others'; near the surface they agree)."""
    if type(obstacle) is Ellipsoid:
        q = obstacle.to_local(points) / obstacle.semi_axes
        f = (q * q).sum(axis=1) - 1.0
        gradient = 2.0 * q / obstacle.semi_axes
        return f / np.maximum(np.sqrt((gradient * gradient).sum(axis=1)), 1e-12)
    return obstacle.signed_distance(points)


def surface_rms(obstacle: Obstacle, points: np.ndarray) -> float:
    d = surface_distance(obstacle, points)
    return float(np.sqrt(np.mean(d * d)))


def grown_to_hold(obstacle: Obstacle, points: np.ndarray, inflation: float) -> Obstacle:
    """The shape grown until 95 % of the points are inside it, then by ``inflation``."""
    outside = float(np.percentile(surface_distance(obstacle, points), 95))
    return obstacle.inflated(max(outside, 0.0) + inflation)


def fit_obstacle(points: np.ndarray, view=None, inflation: float = 0.0, families=FAMILIES,
                 accept_rms: float = 0.0015) -> Optional[Fit]:
    """The obstacle of one cluster's points (``(N, 3)``, world frame; ``view``: the camera's
    viewing direction at the cluster, to tell a body's inside from its outside). A family whose
    RMS residual is at most ``accept_rms`` ends the search (simplest first). ``None`` for
    fewer than 4 points."""
    points = np.asarray(points, float)
    if len(points) < 4:
        return None
    fits = []
    for family, fit in families:
        obstacle = fit(points, view)
        if obstacle is not None:
            fits.append(Fit(obstacle, family, surface_rms(obstacle, points)))
            if fits[-1].rms <= accept_rms:
                break  # as good as the camera's noise allows: no other family can be worth its cost
    if not fits:
        return None
    best = min(f.rms for f in fits)
    factor, extra = SIMPLER_WITHIN
    chosen = next(f for f in fits if f.rms <= factor * best + extra)
    return Fit(grown_to_hold(chosen.obstacle, points, inflation), chosen.family, chosen.rms)
