"""A pinhole depth camera's geometry: its pose, its optical frame, and depth images to points.

The optical frame is REP 103's ``*_optical_frame``: z forward along the view, x right, y down
in the image. A pose is the frame's origin and orientation (x, y, z, w) in the world. The
default camera stands in front of the arm, above and to the side of the shipped scenes'
workspace, looking down at it, so it sees an obstacle's top and front and the arm's links
from the side.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import quaternion_matrix


def look_at_rotation(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The optical frame's rotation (columns: its x, y, z axes in the world) of a camera at
    ``eye`` looking at ``target``, the image's top towards ``up``."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the view direction is parallel to up")
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def rotation_quaternion(rotation) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix (scipy's ``Rotation``)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(np.asarray(rotation, float)).as_quat()


#: The default camera: 1.15 m in front of the base, 0.9 m up, looking at the shipped scenes' middle.
DEFAULT_CAMERA_POSITION = [1.15, -0.40, 0.90]
DEFAULT_CAMERA_TARGET = [0.55, 0.0, 0.42]
DEFAULT_CAMERA_ORIENTATION = [round(float(v), 6) for v in
                              rotation_quaternion(look_at_rotation(DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_TARGET))]


@dataclass
class PinholeCamera:
    """Intrinsics of a ``width`` x ``height`` image with a vertical field of view ``fov_deg``
    and square pixels (the principal point at the image centre)."""
    width: int = 160
    height: int = 120
    fov_deg: float = 50.0

    @property
    def focal(self) -> float:
        """Pixels per unit of ``x / z`` (and ``y / z``)."""
        return 0.5 * self.height / np.tan(np.radians(0.5 * self.fov_deg))

    def rays(self) -> np.ndarray:
        """``(height, width, 3)``: each pixel centre's ray ``(x / z, y / z, 1)`` in the optical frame."""
        u = (np.arange(self.width) + 0.5 - 0.5 * self.width) / self.focal
        v = (np.arange(self.height) + 0.5 - 0.5 * self.height) / self.focal
        uu, vv = np.meshgrid(u, v)
        return np.dstack([uu, vv, np.ones_like(uu)])


def camera_pose(position, orientation):
    """``(rotation, translation)`` of a pose (position, quaternion x, y, z, w)."""
    return quaternion_matrix(np.asarray(orientation, float) / np.linalg.norm(orientation)), np.asarray(position, float)
