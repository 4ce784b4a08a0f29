"""Where the arm is, seen from the end effector: the control points the
controller keeps clear besides the controlled point itself.

* **Tool points** lie on the tool axis (from the controlled point towards
  the wrist), placed by the measured end-effector orientation: they move
  rigidly with the controlled point while the orientation is held.
* **Forearm points** lie on the forearm (wrist to elbow), placed by a planar
  elbow-up model of the arm -- the shoulder, the upper-arm and forearm
  lengths, the elbow in the vertical plane through the shoulder axis and the
  wrist (the iiwa's posture with its redundant swivel at rest). They move with
  the reach, so the controller re-places them as the setpoint moves. A point
  may also sit *sideways*, along the wrist joint's axis (``tool axis x
  towards the elbow``): the iiwa's link 5 carries joint 6 in a housing on one
  side of the forearm, up to 10 cm off its axis, and nothing on the other.

Each point ``p = y + o`` with radius ``r`` is kept clear through the
controlled point ``y``: it touches an obstacle exactly when ``y`` touches the
obstacle grown by ``r`` and shifted by ``-o`` (a Minkowski shift; Khatib 1986
controls several such points of one body, here the translation is shared).
"""
from __future__ import annotations

import math

import numpy as np


#: The iiwa's flange and wrist around the tool axis above the flange face (measured on the URDF's collision
#: meshes with the flange down: link 7 is 4-5 cm in radius up to 5 cm, link 6 about 6 cm up to 9 cm, link 5
#: leaves the axis above that): sphere centres up the axis and their radii, 2 cm apart so that the spheres
#: over-reach the links by at most ~1 cm.
TOOL_POINT_OFFSETS = (0.02, 0.04, 0.06, 0.08, 0.10)
TOOL_POINT_RADII = (0.045, 0.055, 0.063, 0.065, 0.07)
#: The iiwa's forearm near the wrist (link 5, about 7 cm in radius), which null-space motion barely moves:
#: the wrist and, 16 cm from it, the forearm's round part (between them link 5 is only the housing below).
FOREARM_POINT_OFFSETS = (0.0, 0.16)
FOREARM_POINT_RADII = (0.07, 0.07)
#: The iiwa's joint-6 housing: link 5 carries joint 6 on one side of the forearm, 3-10 cm off its axis from 5 cm
#: past the wrist to 10 cm towards the elbow (link_5.stl), and nothing on the other side. Spheres that far
#: sideways, along the wrist joint's axis (tool axis x towards the elbow; the controller's elbow model places it
#: within 1 mm of the simulated iiwa's on the IK's postures), at these distances from the wrist towards the elbow.
HOUSING_POINT_OFFSETS = (-0.02, 0.03, 0.08)
HOUSING_POINT_RADII = (0.055, 0.055, 0.055)
HOUSING_SIDEWAYS = 0.045
#: The iiwa's planar elbow-up model: the wrist centre up the tool axis from the flange face, the shoulder
#: (joint 2) in the world, shoulder to elbow (joint 4) and elbow to wrist (joint 6).
WRIST_OFFSET = 0.13
SHOULDER = (0.0, 0.0, 0.36)
UPPER_ARM_LENGTH = 0.42
FOREARM_LENGTH = 0.40
#: Every arm point off: the controlled point alone avoids (whole-arm avoidance off).
ARM_POINTS_OFF = {"tool_point_offsets": [], "tool_point_radii": [], "forearm_point_offsets": [],
                  "forearm_point_radii": [], "housing_point_offsets": [], "housing_point_radii": []}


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


def elbow_position(wrist, shoulder, upper_arm: float, forearm: float) -> np.ndarray:
    """The elbow of a planar elbow-up two-link arm from ``shoulder`` to ``wrist``
    (law of cosines in the vertical plane through the shoulder's vertical axis;
    an out-of-reach wrist stretches the arm towards it)."""
    wrist, shoulder = np.asarray(wrist, float), np.asarray(shoulder, float)
    horizontal = wrist[:2] - shoulder[:2]
    r = float(math.hypot(horizontal[0], horizontal[1]))
    u = horizontal / r if r > 1e-9 else np.array([1.0, 0.0])
    z = float(wrist[2] - shoulder[2])
    d = min(max(math.hypot(r, z), 1e-9), upper_arm + forearm)
    cosine = (upper_arm * upper_arm + d * d - forearm * forearm) / (2.0 * upper_arm * d)
    angle = math.atan2(z, r) + math.acos(min(max(cosine, -1.0), 1.0))
    return np.array([shoulder[0] + upper_arm * math.cos(angle) * u[0],
                     shoulder[1] + upper_arm * math.cos(angle) * u[1],
                     shoulder[2] + upper_arm * math.sin(angle)])


def forearm_offsets(position, axis_world, wrist_offset: float, shoulder, upper_arm: float, forearm: float,
                    distances, sideways=None) -> np.ndarray:
    """``(m, 3)`` offsets from the controlled point of the points at ``distances``
    from the wrist towards the elbow (the wrist is ``wrist_offset`` up the tool axis)
    and ``sideways`` (default 0) along ``tool axis x towards the elbow``: the wrist
    joint's axis (the iiwa's joint 6), on the side of its housing."""
    distances = np.asarray(distances, float)
    if distances.size == 0:
        return np.zeros((0, 3))
    axis_world = np.asarray(axis_world, float)
    wrist_from_point = wrist_offset * axis_world
    wrist = np.asarray(position, float) + wrist_from_point
    towards_elbow = elbow_position(wrist, shoulder, upper_arm, forearm) - wrist
    towards_elbow /= max(float(np.linalg.norm(towards_elbow)), 1e-9)
    offsets = wrist_from_point + np.outer(distances, towards_elbow)
    if sideways is not None and len(sideways):
        side = np.cross(axis_world, towards_elbow)
        norm = float(np.linalg.norm(side))
        # a tool axis along the forearm (the wrist stretched straight) leaves the side undefined: none then
        side = side / norm if norm > 1e-6 else np.zeros(3)
        offsets = offsets + np.outer(np.asarray(sideways, float), side)
    return offsets
