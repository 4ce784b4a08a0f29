"""A cloud's first steps: finite rows, the world frame, the workspace box, a voxel grid.

Column by column where numpy reduces an ``(N, 3)`` array along its short axis slowly
(``isfinite(p).all(axis=1)`` on a 160 x 120 cloud: 600 us here; three columns: 30 us)."""
from __future__ import annotations

import numpy as np


def finite_rows(points: np.ndarray) -> np.ndarray:
    """The rows of an ``(..., 3)`` array whose three coordinates are finite, as ``(N, 3)`` float64."""
    points = np.asarray(points).reshape(-1, 3)
    keep = np.isfinite(points[:, 0]) & np.isfinite(points[:, 1]) & np.isfinite(points[:, 2])
    return points[keep].astype(float)


def to_world(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Points of a frame whose pose in the world is ``(rotation, translation)``, in the world."""
    return points @ np.asarray(rotation).T + np.asarray(translation)


def crop(points: np.ndarray, lower, upper) -> np.ndarray:
    """The points inside the axis-aligned box ``[lower, upper]``."""
    inside = np.ones(len(points), bool)
    for k in range(3):
        inside &= (points[:, k] >= lower[k]) & (points[:, k] <= upper[k])
    return points[inside]


def voxel_downsample(points: np.ndarray, size: float) -> np.ndarray:
    """One point per occupied cube of edge ``size`` (m): the mean of the points inside it, as
    PCL's ``VoxelGrid`` and open3d's ``voxel_down_sample`` give. Order: by voxel index."""
    if len(points) == 0:
        return np.zeros((0, 3))
    cells = np.floor(points / size).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.column_stack([np.bincount(inverse, weights=points[:, k], minlength=len(unique)) for k in range(3)])
    return sums / counts[:, None]
