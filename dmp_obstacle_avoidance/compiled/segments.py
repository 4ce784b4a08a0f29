"""Compiled clearance of segments (link capsules' axes) to packed obstacles.

For whole-arm avoidance (``sim.link_avoidance``): per (segment, obstacle)
pair, the sampled segment point nearest the obstacle, its clearance (signed
distance minus the capsule's radius) and the unit normal pointing away from
the obstacle there. Same shape queries as the controller's tick
(``compiled.geometry``), so no PyBullet query sits in the 1 kHz IK.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_CENTER, closest_point, signed_distance


@njit(cache=True)
def segment_clearances(starts, ends, radii, samples, kinds, rows, n_obs, reach, points, normals, clearances):
    """Fill ``points`` / ``normals`` ``(S, n_obs, 3)`` and ``clearances``
    ``(S, n_obs)`` for segments ``starts[s] -> ends[s]``; a pair farther
    than ``reach`` (bounding spheres) gets ``inf`` and is not searched.
    Returns the smallest clearance."""
    best = np.inf
    p = np.empty(3)
    c = np.empty(3)
    for s in range(starts.shape[0]):
        half = 0.0
        mid = np.empty(3)
        for j in range(3):
            mid[j] = 0.5 * (starts[s, j] + ends[s, j])
            half += (ends[s, j] - starts[s, j]) ** 2
        half = 0.5 * math.sqrt(half)
        for i in range(n_obs):
            gap = 0.0
            for j in range(3):
                gap += (rows[i, OB_CENTER + j] - mid[j]) ** 2
            if math.sqrt(gap) - rows[i, OB_BOUND] - half - radii[s] > reach:
                clearances[s, i] = np.inf
                continue
            nearest, k_best = np.inf, 0
            for k in range(samples):
                u = k / (samples - 1.0)
                for j in range(3):
                    p[j] = starts[s, j] + u * (ends[s, j] - starts[s, j])
                d = signed_distance(kinds[i], rows[i], p)
                if d < nearest:
                    nearest, k_best = d, k
            u = k_best / (samples - 1.0)
            for j in range(3):
                p[j] = starts[s, j] + u * (ends[s, j] - starts[s, j])
                points[s, i, j] = p[j]
            if nearest > 1e-9:
                closest_point(kinds[i], rows[i], p, c)
                for j in range(3):
                    c[j] = p[j] - c[j]
            else:  # the axis is inside: away from the centre
                for j in range(3):
                    c[j] = p[j] - rows[i, OB_CENTER + j]
            size = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            for j in range(3):
                normals[s, i, j] = c[j] / size if size > 1e-12 else (1.0 if j == 2 else 0.0)
            clearances[s, i] = nearest - radii[s]
            best = min(best, clearances[s, i])
    return best
