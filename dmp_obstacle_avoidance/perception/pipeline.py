"""A depth camera's cloud to the controller's obstacles (DESIGN.md 5c, "Perception").

``CloudObstacles.process`` takes one cloud (``(N, 3)`` or organised ``(H, W, 3)``, in the camera
frame) and returns the obstacles it shows, keyed by track:

1. finite rows only (a driver marks pixels without a return NaN); a cloud over ``points_max`` is
   thinned (every k-th point);
2. to the world frame (the camera's pose);
3. cropped to the workspace box;
4. voxel grid (``cloud.voxel_downsample``);
5. self-filter: voxels within the arm's capsules grown by ``points_self_filter_margin``, at the
   posture measured nearest the cloud's stamp, are dropped (``arm.self_filter.ArmBody``); without
   a posture within ``points_posture_timeout`` of the stamp the cloud is refused whole;
6. Euclidean clusters (``clusters.euclidean_clusters``), fewer than ``points_min_cluster``
   voxels dropped;
7. tracks (``tracking.ClusterTracker``): the key, the velocity, and a shape per cluster
   (``shape_fit.fit_obstacle``: sphere, upright cylinder, box turned about z, or ellipsoid,
   grown to hold its points and by ``points_inflation``) unless a static track's shape holds
   the cluster already;
8. a moving obstacle is placed where its velocity carries it in the cloud's ``age``.

Fitted shapes rather than the points themselves: the controller's features and its barrier
(the compiled tick) are exact for these four shapes, and a shape closes the side the camera does
not see, which a set of surface points leaves open (docs/architecture.md gives the figures).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from dmp_obstacle_avoidance.arm.self_filter import ArmBody
from dmp_obstacle_avoidance.geometry.camera import camera_pose
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.perception.cloud import crop, finite_rows, to_world, voxel_downsample
from dmp_obstacle_avoidance.perception.clusters import euclidean_clusters
from dmp_obstacle_avoidance.perception.config import PointsConfig
from dmp_obstacle_avoidance.perception.shape_fit import fit_obstacle
from dmp_obstacle_avoidance.perception.tracking import ClusterTracker


@dataclass
class CloudResult:
    """One cloud's outcome: the obstacles by track key, the counts at each stage and the times."""
    obstacles: Dict[int, Obstacle] = field(default_factory=dict)
    families: Dict[int, str] = field(default_factory=dict)
    counts: Dict[str, int] = field(default_factory=dict)
    seconds: Dict[str, float] = field(default_factory=dict)
    warning: Optional[str] = None
    refused: bool = False   # not used at all (``warning`` says why): the obstacles stand as they were

    @property
    def total_seconds(self) -> float:
        return float(sum(self.seconds.values()))


class CloudObstacles:
    """Parameters: ``config`` (``PointsConfig``), the workspace box, and the arm's body for the
    self-filter (``None``: no self-filter)."""

    def __init__(self, config: PointsConfig, workspace: Tuple[np.ndarray, np.ndarray],
                 arm_body: Optional[ArmBody] = None):
        self.config = config.validate()
        self.workspace = workspace
        self.arm_body = arm_body
        self.tracker = ClusterTracker(gate=config.points_track_gate, timeout=config.points_timeout)
        self.rotation, self.translation = camera_pose(config.camera_position, config.camera_orientation)

    def set_config(self, config: PointsConfig):
        self.config = config.validate()
        self.tracker.gate, self.tracker.timeout = config.points_track_gate, config.points_timeout

    def process(self, points, stamp: float, age: float = 0.0, in_world: bool = False) -> CloudResult:
        """The obstacles of one cloud stamped ``stamp`` (the joint states' clock), placed where
        their velocities carry them in ``age`` (s: the cloud's age now). ``in_world``: the cloud
        is in the world frame already."""
        c = self.config
        result = CloudResult()
        clock = time.perf_counter
        t0 = clock()
        points = finite_rows(points)
        result.counts["finite"] = len(points)
        if len(points) > c.points_max:
            step = int(np.ceil(len(points) / c.points_max))
            result.warning = f"{len(points)} points over points_max {c.points_max}: every {step}th kept"
            points = points[::step]
        if not in_world:
            points = to_world(points, self.rotation, self.translation)
        points = crop(points, *self.workspace)
        result.counts["in_workspace"] = len(points)
        voxels = voxel_downsample(points, c.points_voxel_size)
        result.counts["voxels"] = len(voxels)
        t1 = clock()
        if self.arm_body is not None and len(voxels):
            posed = self.arm_body.pose_at(stamp)
            if posed is None or abs(posed - stamp) > c.points_posture_timeout:
                # the arm's own points would be taken for obstacles (after a points_max warning, if any)
                result.warning = "; ".join(filter(None, [result.warning, ("no joint_states yet" if posed is None else
                                  f"no joint_states within {c.points_posture_timeout} s of the cloud's stamp "
                                  f"(nearest {posed - stamp:+.3f} s)") + ": the arm cannot be told from obstacles"]))
                result.refused = True
                return result
            voxels = voxels[~self.arm_body.mask(voxels, c.points_self_filter_margin)]
        result.counts["not_arm"] = len(voxels)
        t2 = clock()
        clusters = euclidean_clusters(voxels, c.points_cluster_tolerance, c.points_min_cluster)
        result.counts["clusters"] = len(clusters)
        t3 = clock()

        def fit(cluster):
            view = cluster.mean(axis=0) - self.translation
            return fit_obstacle(cluster, view / np.linalg.norm(view), c.points_inflation)
        tracks = self.tracker.update([voxels[members] for members in clusters], stamp, fit)
        t4 = clock()
        for track in tracks:
            ob = track.obstacle
            if ob.velocity.any() and age > 0.0:
                ob = ob.moved(center=ob.center + ob.velocity * age)
            result.obstacles[track.key] = ob
            result.families[track.key] = track.family
        t5 = clock()
        result.seconds = {"prepare": t1 - t0, "self_filter": t2 - t1, "cluster": t3 - t2,
                          "fit_and_track": t4 - t3, "place": t5 - t4}
        return result

    def warm_up(self):
        """Compile the self-filter's kernel (numba's cache) on a throw-away cloud."""
        if self.arm_body is not None:
            self.arm_body.mask(np.zeros((1, 3)), 0.0)
