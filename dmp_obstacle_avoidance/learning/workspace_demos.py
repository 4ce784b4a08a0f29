"""Human-like demonstrations over the iiwa workspace: the default demonstration set.

Where ``generator`` reproduces the fixed set-up of thesis fig. 7.3 (two paths,
three obstacle positions), this set covers what users meet: every scene has its own start and goal in the
workspace of the random bench scenes (``control.random_scenes.WORKSPACE``,
0.3-0.7 m apart), its own duration (1-2.5 s) and one obstacle of any of the
four shapes in a random pose and size, standing on the straight path or
beside it.

The simulated subject passes the obstacle the shorter way: over it (along the
part of +z across the path) or around it on either side, whichever needs the
smaller detour to keep the subject's clearance (over is preferred by
``OVER_PREFERENCE``: people lift over what they can, thesis 7.3.1). The
detour is found on the straight path itself: at each point along it, the
smallest shift in the chosen direction that keeps the clearance. A compact
obstacle gets one via point at the highest shift; a long one (the straight
path runs more than ``LONG_OBSTACLE`` inside it) two, near the ends of the
shifted stretch at the highest shift, so the hand
stays clear along the whole obstacle instead of cutting its corners; the
path is the minimum-jerk one through them (Flash & Hogan 1985). Scenes whose
detour exceeds ``MAX_DETOUR`` are redrawn: a person would not reach there.
An obstacle that the straight path already clears by the subject's clearance
leaves the hand on it (a trial with a zero coupling target, which teaches
the model to stay quiet). Every scene also has its obstacle-free reach, the
baseline for the DMP. Deterministic from the seed; nothing here uses a
coupling model.
"""
from __future__ import annotations

from typing import List, Sequence

import numpy as np

from dmp_obstacle_avoidance.control.random_scenes import DISTANCE, DURATION, SHAPES, WORKSPACE, random_obstacle
from dmp_obstacle_avoidance.dmp.minimum_jerk import minimum_jerk, minimum_jerk_profile, minimum_jerk_vias
from dmp_obstacle_avoidance.geometry.shapes import Obstacle
from dmp_obstacle_avoidance.learning.demonstrations import Trial, write_demo_set
from dmp_obstacle_avoidance.learning.generator import Subject, sample_times, make_subjects

MAX_DETOUR = 0.18          # m: the largest shift off the straight path a subject makes
LONG_OBSTACLE = 0.15       # m of straight path inside the obstacle's shadow: above it, two via points
OVER_PREFERENCE = 0.01     # m a sideways detour must save to be taken instead of going over
BESIDE_UP_TO = 0.04        # m: obstacles stand at most this far off the straight path (surface to path)
ON_PATH_SHARE = 0.75       # of the obstacles stand on the straight path, the others beside it
SHIFT_STEP = 0.0025        # m: resolution of the detour search
SAMPLES_ALONG = 121        # points of the straight path the detour is searched at


def _timed_via(profile_fraction: float, duration: float) -> float:
    """The time the straight minimum-jerk reach passes ``profile_fraction`` of its way."""
    s = np.linspace(0.0, 1.0, 2001)
    return float(np.interp(profile_fraction, minimum_jerk_profile(s)[0], s)) * duration


def detour_directions(start, goal) -> dict:
    """Unit shifts perpendicular to the straight path: ``over`` (the part of +z
    across it) and ``left`` / ``right`` (horizontal)."""
    along = (goal - start) / np.linalg.norm(goal - start)
    up = np.array([0.0, 0.0, 1.0]) - along[2] * along
    if np.linalg.norm(up) < 0.3:   # a nearly vertical reach: "over" is any fixed horizontal
        up = np.cross(along, [1.0, 0.0, 0.0])
    up /= np.linalg.norm(up)
    side = np.cross(up, along)
    return {"over": up, "left": side, "right": -side}


def required_shift(obstacle: Obstacle, points: np.ndarray, direction: np.ndarray, clearance: float) -> np.ndarray:
    """Per straight-path point, the smallest shift along ``direction`` that keeps
    ``clearance`` from ``obstacle`` (``inf`` beyond ``MAX_DETOUR``)."""
    shifts = np.arange(0.0, MAX_DETOUR + SHIFT_STEP, SHIFT_STEP)
    grid = points[:, None, :] + shifts[None, :, None] * direction
    clear = obstacle.signed_distance(grid.reshape(-1, 3)).reshape(grid.shape[:2]) >= clearance
    # the first shift from which every larger one is clear too (no tunnelling into a concave gap)
    from_here = np.flip(np.logical_and.accumulate(np.flip(clear, axis=1), axis=1), axis=1)
    first = np.argmax(from_here, axis=1)
    return np.where(from_here[np.arange(len(points)), first], shifts[first], np.inf)


def avoidance_vias(start, goal, obstacle: Obstacle, clearance: float):
    """``(mode, vias, fractions)`` of the subject's detour, ``mode`` one of
    ``straight`` / ``over`` / ``left`` / ``right``; ``None`` when every detour
    is too far."""
    fractions = np.linspace(0.0, 1.0, SAMPLES_ALONG)
    points = start + np.outer(fractions, goal - start)
    length = float(np.linalg.norm(goal - start))
    best = None
    for mode, direction in detour_directions(start, goal).items():
        shift = required_shift(obstacle, points, direction, clearance)
        if not np.all(np.isfinite(shift)):
            continue
        cost = float(shift.max()) + (0.0 if mode == "over" else OVER_PREFERENCE)
        if best is None or cost < best[0]:
            best = (cost, mode, direction, shift)
    if best is None:
        return None
    _, mode, direction, shift = best
    if shift.max() <= 0.0:
        return "straight", [], []
    shifted = np.flatnonzero(shift > 0.0)
    first, last = shifted[0], shifted[-1]
    shadow = np.flatnonzero(obstacle.signed_distance(points) <= 0.0)  # the path inside the obstacle
    chord = (fractions[shadow[-1]] - fractions[shadow[0]]) * length if len(shadow) else 0.0
    if chord > LONG_OBSTACLE:
        ends = [first + (last - first) // 5, last - (last - first) // 5]
        height = max(shift[first:last + 1].max(), 0.0)
        chosen = [(fractions[k], points[k] + height * direction) for k in ends]
    else:
        k = int(np.argmax(shift))
        chosen = [(fractions[k], points[k] + shift[k] * direction)]
    return mode, [p for _, p in chosen], [f for f, _ in chosen]


def _clear_path(t, start, goal, duration, obstacle, clearance):
    """The minimum-jerk detour that keeps at least half the clearance (``None`` if none does)."""
    planned = avoidance_vias(start, goal, obstacle, clearance)
    if planned is None:
        return None
    mode, vias, fractions = planned
    if not vias:
        return mode, minimum_jerk(t, start, goal, duration)
    times = [_timed_via(f, duration) for f in np.clip(fractions, 0.08, 0.92)]
    base = [start + f * (goal - start) for f in fractions]
    for widen in (1.0, 1.3, 1.6, 2.0):  # the smooth path cuts corners between via points: pass wider
        shifted = [b + widen * (v - b) for b, v in zip(base, vias)]
        if max(float(np.linalg.norm(s - b)) for s, b in zip(shifted, base)) > MAX_DETOUR * 1.25:
            return None
        y = minimum_jerk_vias(t, start, shifted, times, goal, duration)
        if obstacle.signed_distance(y).min() >= 0.5 * clearance:
            return mode, y
    return None


def _random_scene(rng):
    lo, hi = np.array(WORKSPACE[0]), np.array(WORKSPACE[1])
    while True:
        start, goal = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if DISTANCE[0] <= np.linalg.norm(goal - start) <= DISTANCE[1]:
            return start, goal, float(rng.uniform(*DURATION))


def _place_obstacle(rng, kind: str, start, goal, clearance: float):
    """An obstacle of ``kind`` on the straight path or up to ``BESIDE_UP_TO`` beside it,
    with start and goal clear of it by twice the clearance."""
    directions = detour_directions(start, goal)
    for _ in range(50):
        base = start + rng.uniform(0.3, 0.7) * (goal - start)
        obstacle = random_obstacle(rng, kind, base)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        across = np.cos(angle) * directions["left"] + np.sin(angle) * directions["over"]
        reach = float(np.linalg.norm(obstacle.ray_point(obstacle.center - across) - obstacle.center))
        # the near surface ``gap`` from the path: cutting into it (at most to its centre) or beside it
        gap = -rng.uniform(0.0, reach) if rng.uniform() < ON_PATH_SHARE else rng.uniform(0.0, BESIDE_UP_TO)
        center = base + across * (reach + gap)
        obstacle = obstacle.moved(center=center)
        if obstacle.signed_distance(np.array([start, goal])).min() < 2.0 * clearance:
            continue
        return obstacle
    return None


def generate_workspace_trials(seed: int = 0, n_subjects: int = 4, scenes_per_subject: int = 60,
                              shapes: Sequence[str] = SHAPES) -> List[Trial]:
    """Per subject, ``scenes_per_subject`` random scenes: the obstacle-free reach
    (baseline) and the reach past the obstacle. Shapes take turns."""
    for shape in shapes:
        if shape not in SHAPES:
            raise ValueError(f"unknown shape {shape!r}; known: {', '.join(SHAPES)}")
    rng = np.random.default_rng(seed)
    trials = []
    for subject in make_subjects(n_subjects, rng):
        made = 0
        while made < scenes_per_subject:
            start, goal, duration = _random_scene(rng)
            kind = shapes[made % len(shapes)]
            clearance = subject.clearance * (1.0 + rng.normal(0.0, 0.1))
            obstacle = _place_obstacle(rng, kind, start, goal, clearance)
            if obstacle is None:
                continue
            T = duration * subject.speed * (1.0 + rng.normal(0.0, 0.04))
            t = sample_times(T, subject, rng)
            passed = _clear_path(t, start, goal, T, obstacle, clearance)
            if passed is None:
                continue  # too far round for a person: another scene
            mode, y = passed
            name = f"{subject.name}_w{made:03d}"
            trials.append(_noisy(Trial(t=t, y=y, kind="obstacle", obstacles=[obstacle], subject=subject.name,
                                       path=made, mode=mode, file=f"{name}_{kind}.csv"), subject, rng))
            T0 = duration * subject.speed * (1.0 + rng.normal(0.0, 0.04))
            t0 = sample_times(T0, subject, rng)
            trials.append(_noisy(Trial(t=t0, y=minimum_jerk(t0, start, goal, T0), kind="baseline",
                                       subject=subject.name, path=made, file=f"{name}_base.csv"), subject, rng))
            made += 1
    return trials


def _noisy(trial: Trial, subject: Subject, rng) -> Trial:
    trial.y = trial.y + rng.normal(0.0, subject.noise, trial.y.shape)
    return trial


def generate_workspace_demo_set(out, seed: int = 0, n_subjects: int = 4, scenes_per_subject: int = 60,
                                shapes: Sequence[str] = SHAPES):
    return write_demo_set(out, generate_workspace_trials(seed, n_subjects, scenes_per_subject, shapes))
