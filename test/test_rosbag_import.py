"""Importing demonstrations from real rosbag2 files (written here with rosbags)."""
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, load_demo_set
from dmp_obstacle_avoidance.tools.bag_import import import_bag, read_bag_trial

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def header(t, frame="world"):
    sec = int(t)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((t - sec) * 1e9)),
                                    frame_id=frame)


def pose_msg(t, p, frame="world"):
    Point, Quat, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    return T["geometry_msgs/msg/PoseStamped"](header=header(t, frame),
                                              pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                                                        orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)))


def marker_array(t, centre, radius):
    V3, Color = T["geometry_msgs/msg/Vector3"], T["std_msgs/msg/ColorRGBA"]
    Point, Quat, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Marker = T["visualization_msgs/msg/Marker"]
    m = Marker(header=header(t), ns="scene", id=1, type=2, action=0,
               pose=Pose(position=Point(x=centre[0], y=centre[1], z=centre[2]), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
               scale=V3(x=2 * radius, y=2 * radius, z=2 * radius), color=Color(r=1.0, g=0.0, b=0.0, a=1.0),
               lifetime=Duration(sec=0, nanosec=0), frame_locked=False, points=[], colors=[], texture_resource="",
               texture=T["sensor_msgs/msg/CompressedImage"](header=header(t), format="", data=np.zeros(0, np.uint8)),
               uv_coordinates=[], text="", mesh_resource="",
               mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
               mesh_use_embedded_materials=False)
    return T["visualization_msgs/msg/MarkerArray"](markers=[m])


def write_bag(path, storage, with_obstacle=True, frame="world", n=120):
    with Writer(path, version=9, storage_plugin=storage) as writer:
        hand = writer.add_connection("/hand", "geometry_msgs/msg/PoseStamped", typestore=TS)
        obstacles = writer.add_connection("/obstacles", "visualization_msgs/msg/MarkerArray", typestore=TS)
        t0 = 100.0
        if with_obstacle:
            msg = marker_array(t0, [0.5, 0.0, 0.45], 0.06)
            writer.write(obstacles, int(t0 * 1e9), TS.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"))
        for i in range(n):
            t = t0 + i / 120.0
            s = i / (n - 1)
            p = [0.45 + 0.1 * s, -0.35 + 0.7 * s, 0.45 + 0.1 * np.sin(np.pi * s)]
            writer.write(hand, int(t * 1e9), TS.serialize_cdr(pose_msg(t, p, frame), "geometry_msgs/msg/PoseStamped"))


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=["sqlite3", "mcap"])
def test_bag_becomes_a_trial(tmp_path, storage):
    write_bag(tmp_path / "trial01", storage)
    trial = read_bag_trial(tmp_path / "trial01")
    assert trial.kind == "obstacle" and trial.obstacles[0].kind == "sphere"
    assert trial.obstacles[0].radius == pytest.approx(0.06)
    assert len(trial.t) == 120 and trial.t[0] == 0.0 and trial.duration == pytest.approx(119 / 120)
    assert np.allclose(trial.y[-1], [0.55, 0.35, 0.45])
    import_bag(tmp_path / "trial01", tmp_path / "demos", subject="s01")
    write_bag(tmp_path / "base01", storage, with_obstacle=False)
    import_bag(tmp_path / "base01", tmp_path / "demos", subject="s01")
    demo_set = load_demo_set(tmp_path / "demos")
    assert [tr.kind for tr in demo_set.trials] == ["obstacle", "baseline"]
    with pytest.raises(DemonstrationError, match="already holds"):
        import_bag(tmp_path / "trial01", tmp_path / "demos")


def test_bad_bags_are_explained(tmp_path):
    with pytest.raises(DemonstrationError, match="no such bag"):
        read_bag_trial(tmp_path / "missing")
    write_bag(tmp_path / "wrongframe", StoragePlugin.SQLITE3, frame="map")
    with pytest.raises(DemonstrationError, match="frame 'map'"):
        read_bag_trial(tmp_path / "wrongframe")
    write_bag(tmp_path / "short", StoragePlugin.SQLITE3, n=5)
    with pytest.raises(DemonstrationError, match="at least 20"):
        read_bag_trial(tmp_path / "short")
    write_bag(tmp_path / "ok", StoragePlugin.SQLITE3)
    with pytest.raises(DemonstrationError, match="no topic '/wrist'"):
        read_bag_trial(tmp_path / "ok", hand_topic="/wrist")
