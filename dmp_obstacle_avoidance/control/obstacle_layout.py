"""``ObstacleLayout``: the rows both ticks see for one obstacle set, and in what order.

The controller considers a set of registry obstacles (``ObstacleSet``'s
selection: those the coupling or the barrier can meet, nearest first, at most
``obstacle_budget``). For them the tick sees, in this order:

1. ``grown``: each grown by ``obstacle_inflation`` (the tool's radius): the
   coupling's features (all rows are the coupling's when ``copies_coupled``);
2. ``exact``: each obstacle's exact growth (``Obstacle.rounded``) by the point's own clearance
   (``ObstacleSet.point_clearance``: ``point_clearance`` beside the links' rows, else the same radius),
   for the barrier (none when ``copies_coupled``);
3. one copy per obstacle and arm point ``j``: the obstacle shifted by ``-offsets[j]`` and
   rounded by ``copy_radii[j]`` (grown, when ``copies_coupled``), so that the point at
   ``y + offsets[j]`` touches the obstacle exactly when ``y`` touches the copy. The tool
   points' copies come first (``rigid_points`` per obstacle): those points move rigidly with
   the controlled point, so the barrier's curvature term holds for them too.

The Python obstacle objects of the copies (``ObstacleSet.objects``) are only
built for the numpy reference; the compiled tick packs the copies' rows straight from
the obstacles' rows and these offsets (``compiled.packing.PackedObstacles.from_layout``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from dmp_obstacle_avoidance.geometry.shapes import Obstacle


@dataclass(frozen=True, eq=False)
class ObstacleLayout:
    considered: Tuple[Obstacle, ...]   # the registry obstacles, registry order
    grown: Tuple[Obstacle, ...]        # each grown by obstacle_inflation (the coupling's)
    exact: Tuple[Obstacle, ...]        # each rounded by obstacle_inflation (empty when copies_coupled)
    offsets: np.ndarray                # (P, 3) the arm points' offsets from the controlled point (world)
    copy_radii: np.ndarray             # (P,) each point's clearance less the barrier margin (>= 0)
    rigid_points: int                  # the first this many points are the tool points
    copies_coupled: bool               # tool_points_coupling: the coupling sees the copies (grown shapes)

    @property
    def copies(self) -> int:
        return len(self.considered) * len(self.copy_radii)

    @property
    def rows(self) -> int:
        return len(self.grown) + len(self.exact) + self.copies

    @property
    def coupling_rows(self) -> int:
        """The first this many rows are the coupling's."""
        return self.rows if self.copies_coupled else len(self.grown)

    @property
    def barrier_first(self) -> int:
        """The barrier's rows are those from this one on."""
        return 0 if self.copies_coupled else len(self.grown)

    @property
    def curvature_rows(self) -> int:
        """The first this many of the barrier's rows get its curvature term (the controlled point's
        own rows and the tool points' copies)."""
        own = len(self.grown) if self.copies_coupled else len(self.exact)
        return own + len(self.considered) * self.rigid_points

    def copy_order(self):
        """``(obstacle index, point index)`` of every copy, in row order."""
        n, p, rigid = len(self.considered), len(self.copy_radii), self.rigid_points
        return [(i, j) for i in range(n) for j in range(rigid)] + [(i, j) for i in range(n) for j in range(rigid, p)]
