"""Seeded random avoidance scenes, the kind the product is judged on: a start
and goal in the iiwa workspace, one posed obstacle of any shape that the *nominal* path (the controller without
coupling) runs into, appearing up to 35 % into the movement, a fifth of them
moving. A scene is *fair* when the nominal path is at least ``FAIR_DISTANCE``
from the obstacle when it appears (the others leave the arm no room to react
and are counted apart).

Every caller (bench, tests) uses this one sampler, and unrolls through
``control.rollout`` (the node's tick), with seeds that no tuning here saw:
the defaults were tuned on ``TUNING_SEED`` scenes only.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List

import numpy as np

from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Obstacle, Sphere

SHAPES = ("sphere", "ellipsoid", "cylinder", "box")
WORKSPACE = ((0.35, -0.4, 0.25), (0.65, 0.4, 0.65))
DISTANCE = (0.3, 0.7)         # m between start and goal
DURATION = (1.0, 2.5)         # s
APPEAR_UP_TO = 0.35           # of the duration
MOVING_SHARE = 0.2
MAX_SPEED = 0.1               # m/s
FAIR_DISTANCE = 0.03          # m: nominal point to the obstacle at its appearance
TUNING_SEED = 1000            # the only seed the controller defaults were tuned on


@dataclass
class RandomScene:
    scene: Scene
    nominal_t: np.ndarray
    nominal_y: np.ndarray
    fair: bool
    distance_at_appearance: float

    @property
    def shape(self) -> str:
        return self.scene.obstacles[0].obstacle.kind


def random_rotation(rng) -> np.ndarray:
    """A uniformly random unit quaternion (x, y, z, w)."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_obstacle(rng, kind: str, center, velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    quat = random_rotation(rng)
    if kind == "sphere":
        return Sphere(center, rng.uniform(0.03, 0.08), quat, velocity)
    if kind == "ellipsoid":
        return Ellipsoid(center, rng.uniform(0.03, 0.09, 3), quat, velocity)
    if kind == "cylinder":
        return Cylinder(center, rng.uniform(0.02, 0.05), rng.uniform(0.10, 0.30), quat, velocity)
    return Box(center, rng.uniform(0.04, 0.14, 3), quat, velocity)


def clearance_along(timed: TimedObstacle, t, y) -> np.ndarray:
    """Signed distance of ``y[i]`` to ``timed`` at ``t[i]`` (inf while absent), in one batch."""
    t, y = np.asarray(t), np.asarray(y)
    present = (t >= timed.appear) & (t < timed.vanish)
    out = np.full(len(t), np.inf)
    if np.any(present):
        shifted = y[present] - np.outer(t[present] - timed.appear, timed.obstacle.velocity)
        out[present] = timed.obstacle.signed_distance(shifted)
    return out


def random_scenes(n: int, seed: int, nominal, shapes=SHAPES) -> List[RandomScene]:
    """``n`` scenes; ``nominal(scene) -> (t, y)`` is the path without coupling
    (``control.rollout`` with no obstacle). Shapes take turns."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(WORKSPACE[0]), np.array(WORKSPACE[1])
    out = []
    while len(out) < n:
        start, goal = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if not DISTANCE[0] <= np.linalg.norm(goal - start) <= DISTANCE[1]:
            continue
        duration = float(rng.uniform(*DURATION))
        kind = shapes[len(out) % len(shapes)]
        t, y = nominal(Scene(start, goal, duration, [], name="nominal"))
        appear = float(rng.uniform(0.0, APPEAR_UP_TO) * duration)
        k = int(np.searchsorted(t, rng.uniform(0.3, 0.7) * duration))
        velocity = np.zeros(3)
        if rng.uniform() < MOVING_SHARE:
            direction = rng.normal(size=3)
            velocity = rng.uniform(0.02, MAX_SPEED) * direction / np.linalg.norm(direction)
        # on the path at the nominal time t[k] (a moving one arrives there then), a little off its line
        center = y[k] + rng.normal(0.0, 0.01, 3) - velocity * (t[k] - appear)
        timed = TimedObstacle(random_obstacle(rng, kind, center, velocity), appear)
        if clearance_along(timed, t, y).min() >= 0.0:
            continue  # the nominal path must hit it
        later = np.linspace(appear, 2.0 * duration + 1.0, 40)  # the goal stays free while the arm may be there
        if clearance_along(timed, later, np.repeat(goal[None], len(later), 0)).min() < 0.03 \
                or timed.at(appear).signed_distance(start) < 0.0:
            continue  # a goal inside (or at) the obstacle, or a start inside it, is no avoidance task
        at_appear = y[min(int(np.searchsorted(t, appear)), len(y) - 1)]
        gap = float(timed.at(appear).signed_distance(at_appear))
        scene = Scene(start, goal, duration, [timed], name=f"random_{seed}_{len(out)}")
        out.append(RandomScene(scene, t, y, gap >= FAIR_DISTANCE, gap))
    return out
