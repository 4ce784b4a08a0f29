"""Demonstrations from rosbag2 recordings (sqlite3 or MCAP), with ``rosbags``.

A bag holds one trial: the hand as ``geometry_msgs/PoseStamped`` on one topic,
the obstacles as ``visualization_msgs/MarkerArray`` on another (markers are
applied in order with ADD/MODIFY/DELETE semantics; the obstacles present when
the hand moved are the trial's). Time comes from the header stamps, falling
back to the bag's receive times when stamps are zero.
"""
from __future__ import annotations

from pathlib import Path
import numpy as np

from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, Trial, write_demo_set, load_demo_set
from dmp_obstacle_avoidance.ros.conversions import frame_matches, apply_marker_array
from dmp_obstacle_avoidance.geometry.registry import ObstacleRegistry


def _stamp(header, fallback_ns):
    t = header.stamp.sec + 1e-9 * header.stamp.nanosec
    return t if t > 0 else 1e-9 * fallback_ns


def read_bag_trial(bag: Path, hand_topic: str = "/hand", obstacles_topic: str = "/obstacles",
                   frame_id: str = "world") -> Trial:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    bag = Path(bag)
    if not bag.exists():
        raise DemonstrationError(f"{bag}: no such bag")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    times, points = [], []
    registry = ObstacleRegistry()
    problems = []
    try:
        with Reader(bag) as reader:
            topics = {c.topic: c for c in reader.connections}
            if hand_topic not in topics:
                raise DemonstrationError(f"{bag}: no topic {hand_topic!r}; it has {sorted(topics)}")
            wanted = [topics[hand_topic]] + ([topics[obstacles_topic]] if obstacles_topic in topics else [])
            for connection, timestamp, raw in reader.messages(connections=wanted):
                msg = typestore.deserialize_cdr(raw, connection.msgtype)
                if connection.topic == hand_topic:
                    if not frame_matches(msg.header, frame_id):
                        problems.append(f"hand pose in frame {msg.header.frame_id!r}")
                        continue
                    p = msg.pose.position
                    times.append(_stamp(msg.header, timestamp))
                    points.append([p.x, p.y, p.z])
                else:
                    problems += apply_marker_array(registry, msg, 1e-9 * timestamp, frame_id)
    except DemonstrationError:
        raise
    except Exception as exc:  # rosbags raises its own types for damaged bags
        raise DemonstrationError(f"{bag}: cannot read the bag ({exc})") from None
    if problems:
        raise DemonstrationError(f"{bag}: {problems[0]} ({len(problems)} problems)")
    if len(times) < 20:
        raise DemonstrationError(f"{bag}: {len(times)} hand poses on {hand_topic}, at least 20 needed")
    t = np.asarray(times)
    order = np.argsort(t, kind="stable")
    t, y = t[order], np.asarray(points)[order]
    keep = np.r_[True, np.diff(t) > 0]  # drop repeated stamps
    t, y = t[keep] - t[0], y[keep]
    obstacles = registry.obstacles()
    return Trial(t=t, y=y, kind="obstacle" if obstacles else "baseline", obstacles=obstacles, file=f"{bag.stem}.csv")


def import_bag(bag, demos_dir, hand_topic: str = "/hand", obstacles_topic: str = "/obstacles",
               subject: str = "", path: int = 0, direction: str = "forward") -> Trial:
    """Append a bag's trial to a demonstration set (created when missing)."""
    trial = read_bag_trial(Path(bag), hand_topic, obstacles_topic)
    trial.subject, trial.path, trial.direction = subject, path, direction
    demos_dir = Path(demos_dir)
    existing = load_demo_set(demos_dir).trials if (demos_dir / "manifest.yaml").is_file() else []
    if any(tr.file == trial.file for tr in existing):
        raise DemonstrationError(f"{demos_dir}: already holds a trial {trial.file}")
    write_demo_set(demos_dir, existing + [trial])
    return trial
