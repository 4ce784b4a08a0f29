"""The tool points: spheres along the tool axis that the controller keeps clear
besides the controlled point and the arm's links (``control.link_rows``).

They stand for a tool the URDF does not carry (a gripper, a probe): each lies
on the tool axis (from the controlled point towards the wrist), placed by the
measured end-effector orientation, and moves rigidly with the controlled
point while the orientation is held. A point ``p = y + o`` with radius ``r`` is
kept clear through the controlled point ``y``: it touches an obstacle exactly
when ``y`` touches the obstacle grown by ``r`` and shifted by ``-o`` (a
Minkowski shift; Khatib 1986 controls several such points of one body, here
the translation is shared).
"""
from __future__ import annotations

import numpy as np


def rotation_from_quaternion(quaternion) -> np.ndarray:
    """3 x 3 rotation of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def tool_axis_world(quaternion, axis) -> np.ndarray:
    """The tool axis (end-effector frame, towards the wrist) in the world, unit length."""
    axis = np.asarray(axis, float)
    return rotation_from_quaternion(quaternion) @ (axis / np.linalg.norm(axis))
