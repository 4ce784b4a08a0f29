"""Marker messages <-> core obstacles (DESIGN.md section 4), both directions.

Marker -> obstacle needs no rclpy (bag import uses it on deserialised
messages); obstacle -> Marker builds ``visualization_msgs`` messages.

Duck-typed: any object with the Marker fields works (rclpy messages in the
nodes, rosbags' deserialised messages when importing demonstrations).
SPHERE (non-uniform scale = ellipsoid), CYLINDER, CUBE; ``scale`` is the full
size as RViz draws it. An all-zero quaternion is taken as identity, as RViz
does; any other non-unit quaternion is refused.
"""
from __future__ import annotations

import math

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Obstacle, Sphere

# visualization_msgs/Marker constants
CUBE, SPHERE, CYLINDER = 1, 2, 3
ADD, MODIFY, DELETE, DELETEALL = 0, 0, 2, 3


def duration_seconds(duration) -> float:
    return float(duration.sec) + 1e-9 * float(duration.nanosec)


def frame_matches(header, frame_id: str) -> bool:
    """A message in ``frame_id`` (with or without a leading slash); no TF here."""
    return header.frame_id in (frame_id, "/" + frame_id)


def marker_key(marker):
    return (marker.ns, int(marker.id))


def marker_to_obstacle(marker, frame_id: str = "world") -> Obstacle:
    """The obstacle a Marker describes; ``ValueError`` with the reason otherwise."""
    if not frame_matches(marker.header, frame_id):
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
        if marker.type == SPHERE:
            if np.allclose(size, size[0]):
                return Sphere(center, size[0] / 2, orientation=quat)
            return Ellipsoid(center, size / 2, orientation=quat)
        if marker.type == CYLINDER:
            return Cylinder(center, max(size[0], size[1]) / 2, size[2], orientation=quat)
        if marker.type == CUBE:
            return Box(center, size, orientation=quat)
    except ValueError as exc:
        raise ValueError(f"marker {marker.ns}/{marker.id}: {exc}") from None
    raise ValueError(f"marker {marker.ns}/{marker.id}: type {marker.type} is not SPHERE, CYLINDER or CUBE")


def apply_marker_array(sink, msg, now: float, frame_id: str = "world"):
    """Apply every marker of a MarkerArray to an obstacle sink (an
    ``ObstacleRegistry`` or a ``ReactiveController``: ``upsert_obstacle``,
    ``refresh_obstacle``, ``delete_obstacle``, ``clear_obstacles``). Returns the
    list of refusal reasons (bad markers are skipped; the rest still apply)."""
    problems = []
    for marker in msg.markers:
        if marker.action == DELETEALL:
            sink.clear_obstacles(marker.ns or None)
        elif marker.action == DELETE:
            sink.delete_obstacle(marker_key(marker))
        elif marker.action == ADD:
            key, lifetime = marker_key(marker), duration_seconds(marker.lifetime)
            p, o, s = marker.pose.position, marker.pose.orientation, marker.scale
            signature = (marker.type, marker.header.frame_id, p.x, p.y, p.z, o.x, o.y, o.z, o.w, s.x, s.y, s.z)
            if sink.refresh_obstacle(key, signature, now, lifetime):
                continue  # re-sent unchanged (a heartbeat of a static scene): nothing to rebuild
            try:
                ob = marker_to_obstacle(marker, frame_id)
            except ValueError as exc:
                problems.append(str(exc))
                continue
            refused = sink.upsert_obstacle(key, ob, now, lifetime, signature)
            if refused:
                problems.append(f"marker {marker.ns}/{marker.id}: {refused}")
        else:
            problems.append(f"marker {marker.ns}/{marker.id}: unknown action {marker.action}")
    return problems


def obstacle_to_marker(ob: Obstacle, ns: str, marker_id: int, frame_id: str = "world"):
    from visualization_msgs.msg import Marker  # only here: the other direction needs no ROS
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
