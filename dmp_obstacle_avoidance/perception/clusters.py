"""Euclidean clustering: points nearer than a tolerance to each other belong to one obstacle.

PCL's ``EuclideanClusterExtraction``, built from scipy: a k-d tree finds the neighbour pairs
(``cKDTree.query_pairs``) and the pairs' graph gives the clusters as its connected components
(``scipy.sparse.csgraph``). On a voxel grid with a tolerance of about two voxels this is
single-linkage clustering, as DBSCAN with ``min_samples`` 1.
"""
from __future__ import annotations

from typing import List

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def euclidean_clusters(points: np.ndarray, tolerance: float, min_points: int = 1) -> List[np.ndarray]:
    """The index arrays of the clusters of ``points`` (``(N, 3)``) with at least ``min_points``
    members, largest first. Two points are linked when nearer than ``tolerance`` (m)."""
    n = len(points)
    if n == 0:
        return []
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    clusters = [c for c in np.split(order, bounds) if len(c) >= min_points]
    return sorted(clusters, key=len, reverse=True)
