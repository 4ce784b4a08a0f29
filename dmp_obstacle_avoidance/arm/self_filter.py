"""The arm's own body in a depth image: which points of a cloud are the arm, from the arm model.

A camera that sees the workspace sees the arm too. ``ArmBody`` keeps the arm's capsules
(``arm.capsules``: the URDF's collision geometry, each link enclosed by one or two capsules, and the
world-fixed base) and a short history of measured postures; ``mask`` marks the points within a
capsule grown by ``margin``, at the posture measured nearest the cloud's stamp (a cloud is rendered
before it is processed: the arm has moved on since). The margin covers the depth noise and the
posture's age between joint states.
"""
from __future__ import annotations

import collections
from typing import Optional

import numpy as np

from dmp_obstacle_avoidance.arm.capsules import fixed_capsules
from dmp_obstacle_avoidance.arm.measured_arm import MeasuredArm
from dmp_obstacle_avoidance.compiled.segments import points_in_capsules


class ArmBody:
    """The arm's volume for a self-filter: its moving capsules at a measured posture, and the base.

    Parameters
    ----------
    arm : MeasuredArm
        The arm model (its own instance: the controller's keeps the latest posture only).
    history : float
        Seconds of postures kept to match a cloud's stamp.
    """

    def __init__(self, arm: MeasuredArm, history: float = 0.5):
        self.arm = arm
        base = fixed_capsules(arm.arm)
        self._base_starts = np.array([c.start for c in base], float).reshape(-1, 3)
        self._base_ends = np.array([c.end for c in base], float).reshape(-1, 3)
        self._base_radii = np.array([c.radius for c in base], float)
        self.history = float(history)
        self._postures = collections.deque()        # (stamp, number, q), oldest first
        self._recorded = 0
        self._posed: Optional[int] = None           # the number of the posture the capsules are at

    def record(self, q, stamp: float) -> None:
        """A measured posture (model joint order) at ``stamp`` (s, the joint states' clock)."""
        self._recorded += 1
        self._postures.append((float(stamp), self._recorded, np.array(q, float)))
        while len(self._postures) > 1 and self._postures[0][0] < stamp - self.history:
            self._postures.popleft()

    def pose_at(self, stamp: float) -> Optional[float]:
        """Place the capsules at the posture measured nearest ``stamp``; that posture's stamp, or
        ``None`` without any posture yet."""
        if not self._postures:
            return None
        nearest = min(self._postures, key=lambda entry: (abs(entry[0] - stamp), -entry[1]))  # ties: the newest
        if self._posed != nearest[1]:
            self.arm.update(nearest[2])
            self._posed = nearest[1]
        return nearest[0]

    def mask(self, points: np.ndarray, margin: float) -> np.ndarray:
        """``(N,)`` bool: the points inside the arm's capsules (at the last ``pose_at``) or the base's,
        grown by ``margin``. Without a posture only the base is known."""
        points = np.ascontiguousarray(points, float).reshape(-1, 3)
        inside = np.zeros(len(points), np.bool_)
        parts = [(self._base_starts, self._base_ends, self._base_radii)]
        if self._posed is not None:
            parts.append((self.arm.starts, self.arm.ends, self.arm.radii))
        for starts, ends, radii in parts:
            if len(starts) and len(points):
                points_in_capsules(points, starts, ends, radii, float(margin), inside)
        return inside
