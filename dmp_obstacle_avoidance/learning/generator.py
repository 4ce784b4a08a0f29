"""Human-like demonstrations: minimum-jerk via-point reaching (Flash & Hogan 1985)
in the set-up of thesis fig. 7.3, standing in for the recorded human data that
does not ship with the thesis.

Two paths between a start and a goal, recorded to and fro; an obstacle
(sphere, cylinder, ellipsoid, box) at three positions along each path. Each
simulated subject has a clearance, a speed, a sample rate (100-300 Hz) with
timing jitter, and sensor noise. An obstacle trial passes a via point beside
the obstacle -- over it or around it (the mode; thesis 7.3.1: people go over
a sphere and around a tall cylinder) -- and the hand's path is the
minimum-jerk trajectory through that via point: two quintic pieces that meet
with continuous velocity, acceleration, jerk and snap. Nothing here uses the
coupling model. Deterministic from the seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Sequence

import numpy as np

from dmp_obstacle_avoidance.dmp.minimum_jerk import minimum_jerk, minimum_jerk_via  # noqa: F401
from dmp_obstacle_avoidance.learning.demonstrations import Trial, write_demo_set
from dmp_obstacle_avoidance.geometry.shapes import Box, Cylinder, Ellipsoid, Obstacle, Sphere, min_signed_distance

#: Two reaching paths on a table in the robot's workspace (fig. 7.3), metres.
PATHS = [
    (np.array([0.45, -0.35, 0.40]), np.array([0.55, 0.35, 0.50])),
    (np.array([0.30, 0.25, 0.45]), np.array([0.70, -0.15, 0.55])),
]
#: Where along a path the obstacle stands, and how far off the straight line:
#: (fraction, lateral offset, vertical offset). Obstacles stand on the table,
#: their centres a little below the hand's straight path.
POSITIONS = [(0.40, 0.025, -0.025), (0.50, -0.03, -0.02), (0.60, 0.02, -0.03)]
DEFAULT_MODES = {"sphere": "over", "ellipsoid": "over", "box": "over", "cylinder": "around"}
SHAPES = ("sphere", "cylinder", "ellipsoid", "box")


@dataclass
class Subject:
    name: str
    clearance: float      # m kept from the obstacle surface at the via point
    speed: float          # duration multiplier
    rate_hz: float
    noise: float          # m, sensor noise (std)
    jitter: float         # fraction of a sample period (std)
    side: int             # preferred side when going around (+1 / -1)


def make_subjects(n: int, rng) -> List[Subject]:
    return [Subject(name=f"s{i + 1:02d}", clearance=float(rng.uniform(0.03, 0.06)),
                    speed=float(rng.uniform(0.85, 1.2)), rate_hz=float(rng.choice([100.0, 120.0, 200.0, 240.0, 300.0])),
                    noise=float(rng.uniform(0.0001, 0.0004)), jitter=float(rng.uniform(0.0, 0.15)),
                    side=int(rng.choice([-1, 1])))
            for i in range(n)]


def make_obstacle(shape: str, center, scale: float = 1.0) -> Obstacle:
    if shape == "sphere":
        return Sphere(center, 0.06 * scale)
    if shape == "cylinder":
        return Cylinder(center, 0.045 * scale, 0.35 * scale)
    if shape == "ellipsoid":
        return Ellipsoid(center, np.array([0.09, 0.05, 0.06]) * scale)
    if shape == "box":
        return Box(center, np.array([0.10, 0.12, 0.10]) * scale)
    raise ValueError(f"unknown shape {shape!r}; known: {', '.join(SHAPES)}")


def sample_times(duration, subject: Subject, rng):
    """The subject's sample times over ``duration``: its rate with timing jitter, increasing."""
    period = 1.0 / subject.rate_hz
    n = int(duration / period) + 1
    t = np.arange(n) * period + rng.normal(0.0, subject.jitter * period, n)
    t[0], t[-1] = 0.0, (n - 1) * period
    return np.maximum.accumulate(np.clip(t, 0.0, None)) + np.arange(n) * 1e-9


def avoidance_path(t, start, goal, duration, obstacle: Obstacle, mode: str, clearance: float, side: int):
    """Minimum-jerk via-point path passing ``obstacle`` over or around it."""
    axis = goal - start
    length = float(np.linalg.norm(axis))
    along = axis / length
    fraction = float(np.clip((obstacle.center - start) @ along / length, 0.25, 0.75))
    base = start + fraction * axis
    if mode == "over":
        direction = np.array([0.0, 0.0, 1.0])
    else:
        lateral = np.cross([0.0, 0.0, 1.0], along)
        lateral /= np.linalg.norm(lateral)
        offset = (obstacle.center - base) @ lateral
        sign = -np.sign(offset) if abs(offset) > 0.002 else side  # pass on the open side
        direction = sign * lateral
    extent = float(np.linalg.norm(obstacle.ray_point(obstacle.center + direction) - obstacle.center))
    for _ in range(12):
        height = (obstacle.center - base) @ direction + extent + clearance
        via = base + height * direction
        y = minimum_jerk_via(t, start, via, goal, fraction * duration, duration)
        if min_signed_distance([obstacle], y).min() > 0.5 * clearance:
            return y
        clearance *= 1.3  # the smooth path cut the obstacle's corner: pass wider
    return y


def generate_trials(seed: int = 0, n_subjects: int = 4, shapes: Sequence[str] = SHAPES, repetitions: int = 2,
                    duration: float = 1.2, modes: Dict[str, str] = None, mixed_modes: bool = False) -> List[Trial]:
    rng = np.random.default_rng(seed)
    modes = {**DEFAULT_MODES, **(modes or {})}
    subjects = make_subjects(n_subjects, rng)
    trials = []
    for subject in subjects:
        subject_modes = dict(modes)
        if mixed_modes:  # thesis 7.3.1: ellipsoids split subjects between over and around
            subject_modes["ellipsoid"] = str(rng.choice(["over", "around"]))
        for p, (a, b) in enumerate(PATHS):
            for direction, (start, goal) in (("forward", (a, b)), ("backward", (b, a))):
                for r in range(repetitions):
                    T = duration * subject.speed * (1.0 + rng.normal(0.0, 0.04))
                    t = sample_times(T, subject, rng)
                    y = minimum_jerk(t, start, goal, T) + rng.normal(0.0, subject.noise, (len(t), 3))
                    trials.append(Trial(t=t, y=y, kind="baseline", subject=subject.name, path=p,
                                        direction=direction, file=f"{subject.name}_p{p}_{direction}_base_{r}.csv"))
                for shape in shapes:
                    for k, (fraction, offset, drop) in enumerate(POSITIONS):
                        axis = b - a
                        lateral = np.cross([0.0, 0.0, 1.0], axis / np.linalg.norm(axis))
                        lateral /= np.linalg.norm(lateral)
                        # a tall cylinder spans the hand's height: its centre is at the path
                        lift = 0.0 if shape == "cylinder" else drop
                        centre = a + fraction * axis + offset * lateral + np.array([0.0, 0.0, lift])
                        obstacle = make_obstacle(shape, centre)
                        mode = subject_modes[shape]
                        for r in range(repetitions):
                            T = duration * subject.speed * (1.0 + rng.normal(0.0, 0.04)) * 1.1
                            t = sample_times(T, subject, rng)
                            clearance = subject.clearance * (1.0 + rng.normal(0.0, 0.1))
                            y = avoidance_path(t, start, goal, T, obstacle, mode, clearance, subject.side)
                            y = y + rng.normal(0.0, subject.noise, y.shape)
                            trials.append(Trial(t=t, y=y, kind="obstacle", obstacles=[obstacle],
                                                subject=subject.name, path=p, direction=direction, mode=mode,
                                                file=f"{subject.name}_p{p}_{direction}_{shape}{k}_{r}.csv"))
    return trials


def generate_demo_set(out, seed: int = 0, n_subjects: int = 4, shapes: Sequence[str] = SHAPES, **options):
    for shape in shapes:
        if shape not in SHAPES:
            raise ValueError(f"unknown shape {shape!r}; known: {', '.join(SHAPES)}")
    return write_demo_set(out, generate_trials(seed, n_subjects, shapes, **options))
