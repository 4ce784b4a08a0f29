"""The arm's links as capsules, fitted to the URDF's collision geometry.

pinocchio loads the URDF's collision model (coal meshes and primitives,
``pin.buildGeomFromUrdfString``); each link's geometry, in its joint's frame,
is enclosed in one or two capsules (a segment and a radius; two where they
hold it in less volume, ``split_capsules``):

* a mesh or a box: the segment along the principal axis of its vertices
  (SVD), through the middle of their cross-section's extent; for a trial
  radius ``R`` the segment spans exactly what keeps every vertex within ``R``
  of it (``t_v -+ sqrt(R^2 - r_v^2)`` at the vertex's axial ``t_v`` and radial
  ``r_v``), and ``R`` is the trial radius of least capsule volume;
* a cylinder or a capsule: its own axis and radius (exact for a capsule);
* a sphere: a zero-length capsule.

Every vertex lies inside its capsule (a test checks this on the iiwa's meshes
and bounds how far the capsule reaches beyond the mesh), so a capsule clear
of an obstacle proves the link is. Geometry fixed to the world (a base on
joint 0) is left out: no command moves it.

Capsule distances are analytic (``compiled.segments``), fast enough for the
1 kHz tick; coal is used here, where the model is built.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence, Tuple

import coal
import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class LinkCapsule:
    """A capsule fixed to joint ``joint``'s frame (pinocchio joint id): the segment
    ``start -> end`` (in that frame) and ``radius``."""
    name: str
    joint: int
    start: Tuple[float, float, float]
    end: Tuple[float, float, float]
    radius: float



def enclosing_capsule(points: np.ndarray, trials: int = 48) -> Tuple[np.ndarray, np.ndarray, float]:
    """``(start, end, radius)`` of a capsule holding every point (least volume along the
    principal axis, over ``trials`` radii)."""
    points = np.asarray(points, float).reshape(-1, 3)
    center = points.mean(axis=0)
    centred = points - center
    axis = np.linalg.svd(centred, full_matrices=False)[2][0] if len(points) > 1 else np.array([0.0, 0.0, 1.0])
    t = centred @ axis
    radial = centred - np.outer(t, axis)
    # the axis through the middle of the cross-section's extent (not the centroid: a housing on one
    # side would pull the centroid off the middle and widen the capsule)
    basis = np.linalg.svd(radial, full_matrices=False)[2][:2] if len(points) > 2 else np.eye(3)[:2]
    coords = radial @ basis.T
    middle = 0.5 * (coords.min(axis=0) + coords.max(axis=0))
    center = center + basis.T @ middle
    centred = points - center
    t = centred @ axis
    r = np.linalg.norm(centred - np.outer(t, axis), axis=1)
    r_max = float(r.max())
    best = None
    span = max(float(t.max() - t.min()), 1e-9)
    for radius in np.linspace(r_max, r_max + 0.5 * span, trials) if r_max > 0 else [0.0]:
        reach = np.sqrt(np.maximum(radius * radius - r * r, 0.0))
        # every point within ``radius`` of [a, b]: a <= t_v + reach_v and b >= t_v - reach_v
        a, b = float(np.min(t + reach)), float(np.max(t - reach))
        length = max(b - a, 0.0)
        if length == 0.0:  # a ball-like cloud: one centre between them serves every point
            a = b = 0.5 * (a + b)
        volume = np.pi * radius * radius * (length + 4.0 * radius / 3.0)
        if best is None or volume < best[0]:
            best = (volume, a, b, radius)
    _, a, b, radius = best
    return center + a * axis, center + b * axis, float(radius)


def geometry_points(geometry) -> Tuple[np.ndarray, float]:
    """``(points, radius)``: a coal geometry as points and a radius around them that together
    enclose it (mesh and box: the vertices, 0; sphere: the centre; cylinder and capsule: their
    axis ends, their radius)."""
    if isinstance(geometry, coal.Sphere):
        return np.zeros((1, 3)), float(geometry.radius)
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        h = float(geometry.halfLength)
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(geometry.radius)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return corners * half, 0.0
    if hasattr(geometry, "vertices"):
        return np.asarray(geometry.vertices(), float).reshape(-1, 3), 0.0
    raise ValueError(f"collision geometry {type(geometry).__name__} is not supported")


def split_capsules(points: np.ndarray, splits: int = 15) -> List[Tuple[np.ndarray, np.ndarray, float]]:
    """One or two enclosing capsules of ``points``, whichever holds them in the least volume: a
    link with a housing on one side (the iiwa's link 5) fits two far tighter than one."""
    def volume(capsule):
        start, end, radius = capsule
        return np.pi * radius * radius * (float(np.linalg.norm(end - start)) + 4.0 * radius / 3.0)
    best = [enclosing_capsule(points)]
    if len(points) < 8:
        return best
    centred = points - points.mean(axis=0)
    t = centred @ np.linalg.svd(centred, full_matrices=False)[2][0]
    least = volume(best[0])
    for q in np.linspace(0.15, 0.85, splits):
        cut = float(np.quantile(t, q))
        low, high = points[t <= cut], points[t > cut]
        if len(low) < 4 or len(high) < 4:
            continue
        pair = [enclosing_capsule(low), enclosing_capsule(high)]
        total = volume(pair[0]) + volume(pair[1])
        if total < least:
            least, best = total, pair
    return best


def _collision_parts(arm):
    """Per joint: ``(frame name, points, radius)`` of each collision geometry, in the joint's frame
    (joint 0, the universe: the world-fixed geometry, e.g. the base, in the world frame)."""
    geometry_model = pin.buildGeomFromUrdfString(arm.model, arm.urdf_xml, pin.COLLISION,
                                                 package_dirs=arm.package_dirs)
    per_joint = {}
    for ob in geometry_model.geometryObjects:
        joint = int(ob.parentJoint)
        points, radius = geometry_points(ob.geometry)
        if not isinstance(ob.geometry, (coal.Sphere, coal.Cylinder, coal.Capsule, coal.Box)):
            points = points * np.asarray(ob.meshScale, float)
        placed = points @ ob.placement.rotation.T + ob.placement.translation
        per_joint.setdefault(joint, []).append((arm.model.frames[ob.parentFrame].name, placed, radius))
    return per_joint


def link_capsules(arm) -> List[LinkCapsule]:
    """The capsules of every link with collision geometry (``arm``: ``arm.kinematics.ArmModel``),
    in joint order, named after the link; the world-fixed geometry is left out."""
    return _fitted_capsules({j: p for j, p in _collision_parts(arm).items() if j != 0})


def fixed_capsules(arm) -> List[LinkCapsule]:
    """The world-fixed geometry (the base link) as capsules in the world frame (joint 0); none
    when the URDF fixes no collision geometry to the world."""
    parts = _collision_parts(arm).get(0)
    return _fitted_capsules({0: parts}) if parts else []


def _fitted_capsules(parts_by_joint) -> List[LinkCapsule]:
    capsules = []
    for joint, parts in sorted(parts_by_joint.items()):
        name = parts[0][0]
        if len(parts) == 1 and parts[0][2] > 0.0:  # a primitive with a radius: its own axis
            _, points, radius = parts[0]
            fitted = [(points[0], points[-1], radius)]
        else:  # grow point clouds by their radius (primitives among meshes): points round each
            cloud = np.vstack([p if r == 0.0 else np.vstack([p + r * d for d in _DIRECTIONS]) for _, p, r in parts])
            fitted = split_capsules(cloud)
        for k, (start, end, radius) in enumerate(fitted):
            label = name if len(fitted) == 1 else f"{name}[{k}]"
            capsules.append(LinkCapsule(label, joint, tuple(map(float, start)), tuple(map(float, end)),
                                        float(radius)))
    return capsules


def link_points(arm, joint: int) -> np.ndarray:
    """The points of joint ``joint``'s collision geometry in its frame (the vertices of a mesh)."""
    return np.vstack([points for _, points, _ in _collision_parts(arm)[joint]])


def capsules_over_reach(capsules: Sequence[LinkCapsule], points: np.ndarray, directions: int = 300,
                        seed: int = 0) -> float:
    """The most the capsules' union reaches beyond the points' convex hull along random
    directions (m): how much nearer a far obstacle the capsules can be than the link."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(directions, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    support = np.max([np.maximum(u @ np.asarray(c.start), u @ np.asarray(c.end)) + c.radius for c in capsules],
                     axis=0)
    return float(np.max(support - (u @ np.asarray(points).T).max(axis=1)))


def points_outside(capsules: Sequence[LinkCapsule], points: np.ndarray) -> float:
    """The farthest any point lies outside the capsules' union (m; <= 0: all inside)."""
    points = np.asarray(points, float)
    outside = np.full(len(points), np.inf)
    for c in capsules:
        start, end = np.asarray(c.start), np.asarray(c.end)
        axis = end - start
        length2 = float(axis @ axis)
        s = np.clip((points - start) @ axis / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
        outside = np.minimum(outside, np.linalg.norm(points - start - np.outer(s, axis), axis=1) - c.radius)
    return float(outside.max())


_DIRECTIONS: Sequence[np.ndarray] = tuple(np.array(d, float) / np.linalg.norm(d) for d in
                                          [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1),
                                           (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1), (-1, 1, 1),
                                           (-1, 1, -1), (-1, -1, 1), (-1, -1, -1)])
