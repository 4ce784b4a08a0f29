"""Core obstacles -> visualization_msgs/Marker (rclpy messages); the other
direction is the pure ``marker_conversion`` module."""
from __future__ import annotations

from visualization_msgs.msg import Marker

from ..obstacles import Cylinder, Ellipsoid, Obstacle, Sphere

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
