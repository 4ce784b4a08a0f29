"""``LinkRows``: the measured arm's link rows for the obstacles the tick considers, and its
joint-limit rows.

The rows (``compiled.links``) are found at each joint-state update of the
measured arm (``arm.measured_arm.MeasuredArm``) or change of the considered
obstacles, for those obstacles as they are (the links' own capsule radii
replace the tool's inflation); both ticks read them, the numpy one through
``control.barrier.link_conditions``, the compiled one through
``compiled.links.link_conditions``.
"""
from __future__ import annotations

import numpy as np

from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES, OB_WIDTH
from dmp_obstacle_avoidance.common.barrier_constants import LINK_REACH, LR_WIDTH
from dmp_obstacle_avoidance.compiled.packing import obstacle_row


class LinkRows:
    """Packed obstacle rows of a layout's considered obstacles and the arm's witness rows for them."""

    def __init__(self):
        self._layout = None
        self._arm_version = None
        self.kinds = np.zeros(1, np.int64)
        self.obstacle_rows = np.zeros((1, OB_WIDTH))
        self.rows = np.zeros((0, LR_WIDTH))
        self._barrier_rows = None

    def current(self, layout, arm) -> np.ndarray:
        """The rows for ``layout`` (``control.obstacle_layout``) and the arm's latest posture."""
        if layout is not self._layout:
            self._layout, self._arm_version = layout, None
            considered = layout.considered
            self.kinds = np.array([KIND_CODES[ob.kind] for ob in considered] or [0], np.int64)
            self.obstacle_rows = np.array([obstacle_row(ob) for ob in considered]) if considered \
                else np.zeros((1, OB_WIDTH))
        if arm.version != self._arm_version:
            self._arm_version = arm.version
            self.rows = arm.witness_rows(layout.considered, self.kinds, self.obstacle_rows, LINK_REACH)
            self._barrier_rows = None
        return self.rows

    def barrier_rows(self, layout, arm, joint_limits: bool) -> np.ndarray:
        """``current``'s link rows followed by the arm's joint-limit rows (``joint_limits``): what
        the barrier projects on besides the tool's own conditions."""
        links = self.current(layout, arm)
        if not joint_limits:
            return links
        if self._barrier_rows is None:
            self._barrier_rows = np.concatenate([links, arm.joint_limit_rows()])
        return self._barrier_rows
