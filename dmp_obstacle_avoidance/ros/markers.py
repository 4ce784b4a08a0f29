"""visualization_msgs/Marker <-> core obstacles (DESIGN.md section 4).

SPHERE (non-uniform scale = ellipsoid), CYLINDER, CUBE; ``scale`` is the full
size as RViz draws it. An all-zero quaternion is taken as identity, as RViz
does; any other non-unit quaternion is refused.
"""
from __future__ import annotations

import math

import numpy as np
from visualization_msgs.msg import Marker

from ..obstacles import Box, Cylinder, Ellipsoid, Obstacle, Sphere


def duration_seconds(duration) -> float:
    return float(duration.sec) + 1e-9 * float(duration.nanosec)


def marker_key(marker):
    return (marker.ns, int(marker.id))


def marker_to_obstacle(marker, frame_id: str = "world") -> Obstacle:
    """The obstacle a Marker describes; ``ValueError`` with the reason otherwise."""
    if marker.header.frame_id not in (frame_id, "/" + frame_id):
        raise ValueError(f"marker {marker.ns}/{marker.id}: frame {marker.header.frame_id!r} is not {frame_id!r} (no TF here)")
    p, o, s = marker.pose.position, marker.pose.orientation, marker.scale
    center = [p.x, p.y, p.z]
    quat = [o.x, o.y, o.z, o.w]
    if not all(math.isfinite(v) for v in center + quat + [s.x, s.y, s.z]):
        raise ValueError(f"marker {marker.ns}/{marker.id}: pose or scale is not finite")
    if quat == [0.0, 0.0, 0.0, 0.0]:
        quat = [0.0, 0.0, 0.0, 1.0]
    size = np.array([s.x, s.y, s.z])
    if np.any(size <= 0):
        raise ValueError(f"marker {marker.ns}/{marker.id}: scale must be > 0, got {size.tolist()}")
    try:
        if marker.type == Marker.SPHERE:
            if np.allclose(size, size[0]):
                return Sphere(center, size[0] / 2, orientation=quat)
            return Ellipsoid(center, size / 2, orientation=quat)
        if marker.type == Marker.CYLINDER:
            return Cylinder(center, max(size[0], size[1]) / 2, size[2], orientation=quat)
        if marker.type == Marker.CUBE:
            return Box(center, size, orientation=quat)
    except ValueError as exc:
        raise ValueError(f"marker {marker.ns}/{marker.id}: {exc}") from None
    raise ValueError(f"marker {marker.ns}/{marker.id}: type {marker.type} is not SPHERE, CYLINDER or CUBE")


def obstacle_to_marker(ob: Obstacle, ns: str, marker_id: int, frame_id: str = "world") -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.ns, m.id, m.action = ns, int(marker_id), Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, ob.center)
    (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
     m.pose.orientation.w) = map(float, ob.orientation)
    if isinstance(ob, Sphere):
        m.type, size = Marker.SPHERE, [2 * ob.radius] * 3
    elif isinstance(ob, Ellipsoid):
        m.type, size = Marker.SPHERE, list(2 * ob.semi_axes)
    elif isinstance(ob, Cylinder):
        m.type, size = Marker.CYLINDER, [2 * ob.radius, 2 * ob.radius, ob.height]
    else:
        m.type, size = Marker.CUBE, list(ob.size)
    m.scale.x, m.scale.y, m.scale.z = map(float, size)
    m.color.r, m.color.a = 0.8, 0.6
    return m


def apply_marker_array(registry, msg, now: float, frame_id: str = "world"):
    """Apply every marker of a MarkerArray to an ObstacleRegistry. Returns the
    list of refusal reasons (bad markers are skipped; the rest still apply)."""
    problems = []
    for marker in msg.markers:
        if marker.action == Marker.DELETEALL:
            registry.clear(marker.ns or None)
        elif marker.action == Marker.DELETE:
            registry.delete(marker_key(marker))
        elif marker.action in (Marker.ADD, Marker.MODIFY):
            try:
                ob = marker_to_obstacle(marker, frame_id)
            except ValueError as exc:
                problems.append(str(exc))
                continue
            registry.upsert(marker_key(marker), ob, now, duration_seconds(marker.lifetime))
        else:
            problems.append(f"marker {marker.ns}/{marker.id}: unknown action {marker.action}")
    return problems
