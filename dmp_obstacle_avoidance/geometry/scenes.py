"""Scenes for offline unrolling and scenarios: start, goal, duration and a
timeline of obstacles that appear, move at constant velocity and vanish
(thesis fig. 7.1: obstacles appear while the DMP unrolls).

YAML::

    start: [0.45, -0.35, 0.45]
    goal: [0.55, 0.35, 0.5]
    duration: 2.0
    obstacles:
      - {shape: sphere, center: [0.5, 0.0, 0.45], radius: 0.06, appear: 0.5, vanish: 10.0,
         velocity: [0, 0, 0]}
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import List

import numpy as np

from dmp_obstacle_avoidance.common.vectors import finite_vector3
from dmp_obstacle_avoidance.geometry.shapes import Obstacle, obstacle_from_dict


@dataclass
class TimedObstacle:
    obstacle: Obstacle        # pose at its appearance
    appear: float = 0.0
    vanish: float = float("inf")

    def at(self, t: float):
        """The obstacle at time t, or None while it is absent."""
        if t < self.appear or t >= self.vanish:
            return None
        if not self.moving:
            return self.obstacle
        return self.obstacle.at_time(t - self.appear)

    @property
    def moving(self) -> bool:
        return bool(self.obstacle.velocity[0] or self.obstacle.velocity[1] or self.obstacle.velocity[2])


@dataclass
class Scene:
    start: np.ndarray
    goal: np.ndarray
    duration: float
    obstacles: List[TimedObstacle] = field(default_factory=list)
    name: str = "scene"

    def obstacles_at(self, t: float) -> List[Obstacle]:
        return [ob for ob in (timed.at(t) for timed in self.obstacles) if ob is not None]


def scene_from_dict(data: dict, name: str = "scene") -> Scene:
    if not isinstance(data, dict):
        raise ValueError("a scene must be a mapping with start, goal, duration, obstacles")
    unknown = set(data) - {"start", "goal", "duration", "obstacles", "name", "description"}
    if unknown:
        raise ValueError(f"unknown scene keys {sorted(unknown)}")
    duration = float(data.get("duration", 2.0))
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"scene duration must be > 0, got {duration}")
    timed = []
    for i, entry in enumerate(data.get("obstacles") or []):
        if not isinstance(entry, dict):
            raise ValueError(f"scene obstacle {i} must be a mapping")
        entry = dict(entry)
        appear = float(entry.pop("appear", 0.0))
        vanish = float(entry.pop("vanish", float("inf")))
        if not appear < vanish:
            raise ValueError(f"scene obstacle {i}: appear ({appear}) must be before vanish ({vanish})")
        try:
            timed.append(TimedObstacle(obstacle_from_dict(entry), appear, vanish))
        except ValueError as exc:
            raise ValueError(f"scene obstacle {i}: {exc}") from None
    return Scene(finite_vector3(data["start"], "scene start"), finite_vector3(data["goal"], "scene goal"), duration, timed,
                 str(data.get("name", name)))


def scene_to_dict(scene: Scene) -> dict:
    """The scene in the scene file's fields (``scene_from_dict`` reads it back)."""
    return {"start": list(map(float, scene.start)), "goal": list(map(float, scene.goal)),
            "duration": float(scene.duration), "name": scene.name,
            "obstacles": [{**timed.obstacle.to_dict(), "appear": float(timed.appear),
                           **({"vanish": float(timed.vanish)} if np.isfinite(timed.vanish) else {})}
                          for timed in scene.obstacles]}


def load_scene(path) -> Scene:
    import yaml
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such scene file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from None
    try:
        return scene_from_dict(data, path.stem)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: missing or malformed {exc}") from None
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def scenario_path(name) -> Path:
    """A shipped scenario by name (``config/scenarios/<name>.yaml``) or a YAML path."""
    from dmp_obstacle_avoidance.common.paths import config_path
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path
    candidate = config_path("scenarios", f"{name}.yaml")
    if candidate.is_file():
        return candidate
    raise ValueError(f"no scenario {str(name)!r}; shipped: {', '.join(shipped_scenarios())}")


def shipped_scenarios() -> List[str]:
    from dmp_obstacle_avoidance.common.paths import config_path
    return sorted(p.stem for p in config_path("scenarios").glob("*.yaml"))
