"""The point-cloud pipeline's parameters: entries of the ``dmp_controller`` table (group
``points``; ``control.config`` includes them) and the ``PointsConfig`` they make."""
from __future__ import annotations

from dmp_obstacle_avoidance.common.parameters import Parameter, check_fields, config_dataclass, parameter_table
from dmp_obstacle_avoidance.geometry.camera import DEFAULT_CAMERA_ORIENTATION, DEFAULT_CAMERA_POSITION

P = Parameter

#: The controller's point-cloud parameters, in its table's order.
POINTS_PARAMETERS = (
    P("use_markers", True, "take obstacles from obstacles (MarkerArray)"),
    P("use_points", False, "take obstacles from points (PointCloud2, a depth camera): each cluster of the "
      "cloud becomes an obstacle"),
    P("points_frame_id", "camera_depth_optical_frame", "the frame clouds come in (besides frame_id itself); "
      "its pose in frame_id is camera_position / camera_orientation (no TF here)", group="points"),
    P("camera_position", list(DEFAULT_CAMERA_POSITION), "origin of points_frame_id in frame_id", "m", (-10.0, 10.0),
      length=3, group="points"),
    P("camera_orientation", list(DEFAULT_CAMERA_ORIENTATION), "orientation (x, y, z, w) of points_frame_id in "
      "frame_id", "", (-1.0, 1.0), length=4, group="points"),
    P("points_timeout", 0.5, "a cluster no longer seen (occluded, out of view) lives on this long", "s",
      (0.01, 60.0), live=True, group="points"),
    P("points_voxel_size", 0.01, "voxel grid edge: one point per occupied voxel", "m", (0.002, 0.2), live=True,
      group="points"),
    P("points_cluster_tolerance", 0.025, "points nearer than this belong to one cluster", "m", (0.003, 0.5),
      live=True, group="points"),
    P("points_min_cluster", 8, "clusters of fewer voxels are noise", "", (1, 100000), live=True, group="points"),
    P("points_self_filter_margin", 0.03, "points within the arm's capsules grown by this are the arm itself "
      "(depth noise, and the arm's motion between joint states)", "m", (0.0, 0.3), live=True, group="points"),
    P("points_posture_timeout", 0.1, "a cloud is used only with a joint state measured this near its stamp "
      "(before the first joint states, or with stale ones, the arm cannot be told from obstacles: the cloud is "
      "refused)", "s", (0.001, 10.0), live=True, group="points"),
    P("points_inflation", 0.005, "a fitted shape is grown until 95 % of its points are inside, then by this",
      "m", (0.0, 0.2), live=True, group="points"),
    P("points_max", 100000, "a larger cloud is thinned to this many points (every k-th), with a warning", "",
      (100, 10000000), live=True, group="points"),
    P("points_track_gate", 0.15, "a cluster within this of a track's predicted centre continues it", "m",
      (0.01, 2.0), live=True, group="points"),
)
POINTS = parameter_table(*POINTS_PARAMETERS)


@config_dataclass(POINTS, group="points")
class PointsConfig:
    """The pipeline's settings (``pipeline.CloudObstacles``)."""

    def validate(self) -> "PointsConfig":
        check_fields(self, self.PARAMETERS)
        if sum(v * v for v in self.camera_orientation) < 0.25:
            raise ValueError("camera_orientation must be a unit quaternion (x, y, z, w)")
        return self
