"""Cluster identity over frames, so an obstacle keeps its key and gets a velocity.

Each frame's fitted clusters are assigned to the tracks by the Hungarian method
(``scipy.optimize.linear_sum_assignment``) on the distance from a cluster's fitted centre to a
track's centre predicted at the frame's stamp; a pair farther than ``gate`` is no match. An
unmatched cluster starts a track; a track unmatched for ``timeout`` ends.

The velocity is the fitted centre's displacement over the stamps' interval, smoothed
exponentially (``smoothing``, the previous estimate's weight); below ``still_speed`` it reads
zero, so the jitter of a static obstacle's fit does not make it a moving one. A static track
keeps its obstacle object while the new cluster's points lie inside it (95 % of them within
``keep_within`` of it) or its new fit is within ``keep_within`` of it: the controller's obstacle
set does not change for noise, and a static obstacle partly hidden -- behind the arm, or with
its side next to the arm taken by the self-filter -- keeps the shape it was seen with whole,
rather than shrinking where the arm is.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np
from scipy.optimize import linear_sum_assignment

from dmp_obstacle_avoidance.geometry.shapes import Obstacle


@dataclass
class Track:
    key: int
    obstacle: Obstacle      # as last published (grown, at its velocity)
    family: str
    center: np.ndarray      # fitted centre at ``stamp``
    stamp: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frames: int = 1

    def predicted(self, stamp: float) -> np.ndarray:
        return self.center + self.velocity * (stamp - self.stamp)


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

    def update(self, fits, stamp: float, clusters=None) -> List[Track]:
        """The tracks of this frame's fits (``shape_fit.Fit``), in the fits' order; ``clusters``:
        each fit's points."""
        for key in [k for k, t in self.tracks.items() if stamp - t.stamp > self.timeout]:
            del self.tracks[key]
        keys = list(self.tracks)
        assigned = {}
        if keys and fits:
            predicted = np.array([self.tracks[k].predicted(stamp) for k in keys])
            centers = np.array([f.obstacle.center for f in fits])
            cost = np.linalg.norm(centers[:, None, :] - predicted[None], axis=2)
            rows, cols = linear_sum_assignment(np.where(cost <= self.gate, cost, 1e6))
            assigned = {int(r): keys[int(c)] for r, c in zip(rows, cols) if cost[r, c] <= self.gate}
        out = []
        for i, fit in enumerate(fits):
            key = assigned.get(i)
            points = None if clusters is None else clusters[i]
            out.append(self._continue(self.tracks[key], fit, stamp, points) if key is not None
                       else self._start(fit, stamp))
        return out

    def _start(self, fit, stamp: float) -> Track:
        track = Track(self._next_key, fit.obstacle, fit.family, fit.obstacle.center.copy(), float(stamp))
        self._next_key += 1
        self.tracks[track.key] = track
        return track

    def _continue(self, track: Track, fit, stamp: float, points=None) -> Track:
        dt = stamp - track.stamp
        center = fit.obstacle.center
        if dt > 1e-6:
            raw = (center - track.center) / dt
            if float(np.linalg.norm(raw)) > self.max_speed:
                raw = track.velocity  # a jump (a refit of another side), not a motion
            a = self.smoothing if track.frames > 1 else 0.0
            track.velocity = a * track.velocity + (1.0 - a) * raw
        moving = float(np.linalg.norm(track.velocity)) >= self.still_speed
        velocity = track.velocity if moving else np.zeros(3)
        previous = track.obstacle
        static = not moving and not previous.velocity.any()
        holds = static and points is not None and float(np.percentile(previous.signed_distance(points), 95)) \
            <= self.keep_within
        unchanged = holds or (static and fit.family == track.family
                              and float(np.linalg.norm(center - previous.center)) <= self.keep_within
                              and _same_size(fit.obstacle, previous, self.keep_within))
        if unchanged:
            track.stamp = float(stamp)
            track.frames += 1
            return track  # its centre too: the velocity is measured against the shape kept
        track.obstacle = fit.obstacle.moved(velocity=velocity)
        track.family, track.center, track.stamp = fit.family, center.copy(), float(stamp)
        track.frames += 1
        return track
