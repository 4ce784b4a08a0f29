"""Cluster identity over frames, so an obstacle keeps its key and gets a velocity.

Each frame's clusters are assigned to the tracks by the Hungarian method
(``scipy.optimize.linear_sum_assignment``) on the distance from a cluster's centroid to a
track's last centroid carried on at its velocity to the frame's stamp; a pair farther than
``gate`` is no match. An unmatched cluster starts a track; a track unmatched for ``timeout``
ends.

The velocity is the fitted centre's displacement over the stamps' interval (the centroid moves
as the visible part does), smoothed
exponentially (``smoothing``, the previous estimate's weight); below ``still_speed`` it reads
zero, so the jitter of a static obstacle's fit does not make it a moving one. A static track
keeps its obstacle object while the new cluster's points lie inside it (95 % of them within
``keep_within`` of it; then the cluster is not fitted at all) or its new fit is within
``keep_within`` of it: the controller's obstacle
set does not change for noise, and a static obstacle partly hidden -- behind the arm, or with
its side next to the arm taken by the self-filter -- keeps the shape it was seen with whole,
rather than shrinking where the arm is.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List

import numpy as np
from scipy.optimize import linear_sum_assignment

from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.perception.shape_fit import surface_distance


@dataclass(frozen=True)
class ClusterKey:
    """A track's key among the controller's obstacles: apart from the markers' ``(ns, id)`` keys, so
    no marker (not even a DELETEALL) touches what the camera sees."""
    track: int


@dataclass
class Track:
    key: int
    obstacle: Obstacle      # as last published (grown, at its velocity)
    family: str
    center: np.ndarray      # fitted centre at ``stamp``
    stamp: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frames: int = 1
    centroid: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the cluster's mean at ``stamp``


def _same_size(a: Obstacle, b: Obstacle, tolerance: float) -> bool:
    pa, pb = a._params(), b._params()
    return pa.keys() == pb.keys() and all(
        np.all(np.abs(np.asarray(pa[k], float) - np.asarray(pb[k], float)) <= tolerance) for k in pa)


class ClusterTracker:
    def __init__(self, gate: float = 0.15, timeout: float = 0.5, smoothing: float = 0.5,
                 still_speed: float = 0.03, keep_within: float = 0.004, max_speed: float = 3.0):
        self.gate, self.timeout = float(gate), float(timeout)
        self.smoothing, self.still_speed = float(smoothing), float(still_speed)
        self.keep_within, self.max_speed = float(keep_within), float(max_speed)
        self.tracks: Dict[int, Track] = {}
        self._next_key = 0

    def reset(self):
        self.tracks.clear()

    def update(self, clusters, stamp: float, fit: Callable) -> List[Track]:
        """The tracks of this frame's clusters (point arrays): each matched to a track by its
        centroid, fitted (``fit(points)``: a ``shape_fit.Fit`` or ``None``) unless its static track's
        obstacle holds it already; in the clusters' order, without those no shape fits."""
        for key in [k for k, t in self.tracks.items() if stamp - t.stamp > self.timeout]:
            del self.tracks[key]
        keys = list(self.tracks)
        centroids = [c.mean(axis=0) for c in clusters]
        assigned = {}
        if keys and clusters:
            predicted = np.array([self.tracks[k].centroid + self.tracks[k].velocity * (stamp - self.tracks[k].stamp)
                                  for k in keys])
            cost = np.linalg.norm(np.array(centroids)[:, None, :] - predicted[None], axis=2)
            rows, cols = linear_sum_assignment(np.where(cost <= self.gate, cost, 1e6))
            assigned = {int(r): keys[int(c)] for r, c in zip(rows, cols) if cost[r, c] <= self.gate}
        out = []
        for i, points in enumerate(clusters):
            track = self.tracks.get(assigned.get(i))
            if track is not None and self._holds(track, points):
                track.stamp, track.centroid = float(stamp), centroids[i]
                track.frames += 1
                out.append(track)  # its centre too: the velocity is measured against the shape kept
                continue
            fitted = fit(points)
            if fitted is None:
                continue
            out.append(self._continue(track, fitted, stamp, centroids[i]) if track is not None
                       else self._start(fitted, stamp, centroids[i]))
        return out

    def _holds(self, track: Track, points) -> bool:
        """A static track's obstacle still holds the cluster (95 % of it within ``keep_within``)."""
        if track.obstacle.velocity.any() or float(np.linalg.norm(track.velocity)) >= self.still_speed:
            return False
        return float(np.percentile(surface_distance(track.obstacle, points), 95)) <= self.keep_within

    def _start(self, fit, stamp: float, centroid) -> Track:
        track = Track(self._next_key, fit.obstacle, fit.family, fit.obstacle.center.copy(), float(stamp),
                      centroid=centroid)
        self._next_key += 1
        self.tracks[track.key] = track
        return track

    def _continue(self, track: Track, fit, stamp: float, centroid) -> Track:
        dt = stamp - track.stamp
        center = fit.obstacle.center
        if dt > 1e-6:
            raw = (center - track.center) / dt
            if float(np.linalg.norm(raw)) > self.max_speed:
                raw = track.velocity  # a jump (a refit of another side), not a motion
            a = self.smoothing if track.frames > 1 else 0.0
            track.velocity = a * track.velocity + (1.0 - a) * raw
        moving = float(np.linalg.norm(track.velocity)) >= self.still_speed
        previous = track.obstacle
        unchanged = (not moving and not previous.velocity.any() and fit.family == track.family
                     and float(np.linalg.norm(center - previous.center)) <= self.keep_within
                     and _same_size(fit.obstacle, previous, self.keep_within))
        if not unchanged:
            track.obstacle = fit.obstacle.moved(velocity=track.velocity if moving else np.zeros(3))
            track.family = fit.family
        track.center, track.centroid, track.stamp = center.copy(), centroid, float(stamp)
        track.frames += 1
        return track
