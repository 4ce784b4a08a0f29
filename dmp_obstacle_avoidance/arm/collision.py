"""Exact link-obstacle distances and witness points with coal.

Each moving link's collision geometry (``pin.buildGeomFromUrdfString``) becomes
one convex coal shape in its joint's frame: a mesh its convex hull (qhull, as
PyBullet collides a link's mesh), a primitive itself. ``LinkHulls.witnesses``
asks coal's GJK/EPA for the signed distance of each (link, obstacle) pair and
the two nearest points; the link's is the witness point whose barrier row the
controller keeps (``arm.measured_arm``). A pair whose capsules
(``arm.capsules``, which enclose the link) are farther than the reach is not
asked: coal only runs where a row can come of it.
"""
from __future__ import annotations

from typing import List, Sequence, Tuple

import coal
import numpy as np
import pinocchio as pin

from dmp_obstacle_avoidance.geometry.shapes import Obstacle


def obstacle_shape(ob: Obstacle):
    """The coal shape of an obstacle (in its own frame) and its placement."""
    kind = ob.kind
    if kind == "sphere":
        shape = coal.Sphere(float(ob.radius))
    elif kind == "ellipsoid":
        shape = coal.Ellipsoid(*map(float, ob.semi_axes))
    elif kind == "cylinder":
        shape = coal.Cylinder(float(ob.radius), float(ob.height))
    elif kind == "box":
        shape = coal.Box(*map(float, 2.0 * np.asarray(ob.half, float)))
    else:
        raise ValueError(f"no coal shape for a {kind}")
    return shape, coal.Transform3s(np.asarray(ob.rotation, float), np.asarray(ob.center, float))


class LinkHulls:
    """One convex coal shape per moving link of an ``arm.kinematics.ArmModel``."""

    def __init__(self, arm):
        geometry_model = pin.buildGeomFromUrdfString(arm.model, arm.urdf_xml, pin.COLLISION,
                                                     package_dirs=arm.package_dirs)
        self.names: List[str] = []
        self.joints: List[int] = []
        self._shapes, self._placements = [], []
        for ob in geometry_model.geometryObjects:
            if int(ob.parentJoint) == 0:
                continue  # fixed to the world: no command moves it
            geometry = ob.geometry
            if hasattr(geometry, "buildConvexHull"):  # a mesh: its convex hull, scaled as the URDF says
                scale = np.asarray(ob.meshScale, float)
                if np.any(scale != 1.0):
                    vertices = np.asarray(geometry.vertices(), float) * scale
                    geometry = coal.BVHModelOBBRSS()
                    geometry.beginModel(0, len(vertices))
                    geometry.addVertices(vertices)
                    geometry.endModel()
                geometry.buildConvexHull(True, "Qt")
                geometry = geometry.convex
            self.names.append(arm.model.frames[ob.parentFrame].name)
            self.joints.append(int(ob.parentJoint))
            self._shapes.append(geometry)
            self._placements.append(ob.placement.copy())
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()
        self._obstacles = {}  # id(obstacle) -> (obstacle, shape, transform)

    def __len__(self) -> int:
        return len(self._shapes)

    def witnesses(self, joint_placements, obstacles: Sequence[Obstacle], candidates) -> List[Tuple[int, int, float,
                                                                                                  np.ndarray]]:
        """``(link, obstacle, signed distance, the link's nearest point in the world)`` for every
        pair ``(link, obstacle index)`` in ``candidates``; ``joint_placements[j]`` is joint ``j``'s
        placement (pin.SE3)."""
        out = []
        cache, fresh = self._obstacles, {}
        result, request = self._result, self._request
        link_poses = {}
        for link, i in candidates:
            ob = obstacles[i]
            entry = cache.get(id(ob))
            if entry is None or entry[0] is not ob:
                entry = (ob, *obstacle_shape(ob))
            fresh[id(ob)] = entry
            pose = link_poses.get(link)
            if pose is None:
                placement = joint_placements[self.joints[link]] * self._placements[link]
                pose = link_poses[link] = coal.Transform3s(placement.rotation, placement.translation)
            result.clear()
            distance = coal.distance(self._shapes[link], pose, entry[1], entry[2], request, result)
            # a rounded obstacle (Obstacle.rounded) is its shape swept by a ball: that much nearer
            out.append((link, i, float(distance) - float(getattr(ob, "rounding", 0.0)),
                        np.array(result.getNearestPoint1())))
        self._obstacles = fresh
        return out
