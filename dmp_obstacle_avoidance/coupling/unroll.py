"""Unroll a DMP with a coupling term through obstacles, without the
controller: the open-loop integration learning and offline checks use
(``DMP.rollout`` with ``C_t`` evaluated at the start of each step)."""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from dmp_obstacle_avoidance.dmp import DMP, Trajectory
from dmp_obstacle_avoidance.geometry.scenes import Scene
from dmp_obstacle_avoidance.geometry.shapes import Obstacle


def unroll_through(dmp: DMP, coupling, start, goal, tau: float,
                   obstacles_at: Callable[[float], Sequence[Obstacle]], dt: float, duration: float) -> Trajectory:
    """The one unroll loop: ``coupling(t, y, yd, obstacles, goal=, tau=)`` with
    the obstacles present at each step's time (none: no coupling)."""
    goal = np.asarray(goal, float)

    def term(t, y, yd):
        obstacles = obstacles_at(t)
        if not obstacles or coupling is None:
            return np.zeros(3)
        return coupling(t, y, yd, obstacles, goal=goal, tau=tau)
    return dmp.rollout(dt=dt, y0=start, goal=goal, tau=tau, coupling=term, duration=duration)


def unroll(dmp: DMP, model, start, goal, tau, obstacles: Sequence[Obstacle], dt: float = 0.002,
           duration_factor: float = 2.0) -> Trajectory:
    """Through static obstacles, for ``duration_factor * tau``."""
    obstacles = list(obstacles)
    return unroll_through(dmp, model, start, goal, tau, lambda t: obstacles, dt, duration_factor * tau)


def unroll_scene(dmp: DMP, model, scene: Scene, dt: float = 0.001, settle: float = 1.0) -> Trajectory:
    """Through a timed scene, for its duration plus ``settle``."""
    return unroll_through(dmp, model, scene.start, scene.goal, scene.duration, scene.obstacles_at, dt,
                          scene.duration + settle)
