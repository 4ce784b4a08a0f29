"""Scene / scenario YAML: timed obstacles, validation, the shipped scenarios."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.common.paths import config_path
from dmp_obstacle_avoidance.geometry.scenes import load_scene, scene_from_dict

SHIPPED = sorted(config_path("scenarios").glob("*.yaml"))


def test_issue_scenarios_ship():
    names = {p.stem for p in SHIPPED}
    assert {"sphere_mid_motion", "two_obstacles", "cylinder_around", "ellipsoid", "box", "moving_obstacle"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_block_the_path(path):
    scene = load_scene(path)
    line = scene.start + np.linspace(0, 1, 200)[:, None] * (scene.goal - scene.start)
    times = [max(t.appear, 0.0) for t in scene.obstacles]
    # some obstacle, while present, lies on the straight path (or crosses it, for the moving one)
    hits = [min(ob.signed_distance(line).min() for ob in [t.at(s) for s in np.arange(t0, t0 + 3.0, 0.05)]
                if ob is not None) for t, t0 in zip(scene.obstacles, times)]
    assert min(hits) < 0, path.name


def test_timeline_and_motion():
    scene = scene_from_dict({"start": [0, 0, 0], "goal": [1, 0, 0], "duration": 2.0, "obstacles": [
        {"shape": "sphere", "center": [0.5, 0, 0], "radius": 0.1, "appear": 0.5, "vanish": 1.5,
         "velocity": [0, 0.2, 0]}]})
    assert scene.obstacles_at(0.4) == []
    assert np.allclose(scene.obstacles_at(1.0)[0].center, [0.5, 0.1, 0.0])
    assert scene.obstacles_at(1.5) == []


@pytest.mark.parametrize("data, message", [
    ({"start": [0, 0], "goal": [1, 0, 0]}, "start must be 3 finite"),
    ({"start": [0, 0, 0], "goal": [1, 0, 0], "duration": -1}, "duration must be > 0"),
    ({"start": [0, 0, 0], "goal": [1, 0, 0], "obstacles": [{"shape": "sphere", "center": [0, 0, 0],
                                                            "radius": 0.1, "appear": 2, "vanish": 1}]}, "before vanish"),
    ({"start": [0, 0, 0], "goal": [1, 0, 0], "obstacles": [{"shape": "cone"}]}, "unknown obstacle shape"),
    ({"start": [0, 0, 0], "goal": [1, 0, 0], "speed": 3}, "unknown scene keys"),
])
def test_bad_scenes_are_refused(data, message):
    with pytest.raises(ValueError, match=message):
        scene_from_dict(data)
