"""Held-out demonstrations unrolled through the controller the node runs.

A learnt model is judged the way it will be used (thesis 7.4: by unrolling,
not by its fit): each held-out obstacle trial becomes a scene -- the trial's
start, goal, duration and obstacle, present from the start -- and runs
through ``control.rollout.rollout_scene``, i.e. ``ReactiveController.tick``
with the controller's parameters (limits, inflation, coupling safety,
routing of untrained shapes, collision barrier). Figures per trial: the
unrolled NMSE per axis against the demonstration over its duration (the
error's mean square over the demonstration's variance on that axis, thesis
7.4), the minimum clearance of the controlled point to the obstacle (the
demonstrator's hand is a point too) and the goal error.

``dmp-oa learn`` refuses to ship a model whose held-out trials collide this
way with the barrier on; ``dmp-oa evaluate`` reports the figures for the
learnt model and, on the same trials, for the hand-tuned eq. 5.1b term.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import List, Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.dmp import derivatives
from dmp_obstacle_avoidance.geometry.scenes import Scene, TimedObstacle
from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance
from dmp_obstacle_avoidance.learning.coupling_fit import unrolled_nmse
from dmp_obstacle_avoidance.learning.demonstrations import Trial


@dataclass
class ControllerUnroll:
    trial: Trial
    y: np.ndarray             # (T, 3) setpoints at 1 kHz
    nmse: np.ndarray          # (3,) over the demonstration's duration
    min_clearance: float      # m, the controlled point to the trial's obstacles
    goal_error: float         # m at the end of the run

    @property
    def collides(self) -> bool:
        return not self.min_clearance > 0.0


def trial_scene(trial: Trial, smoothed: Optional[np.ndarray] = None) -> Scene:
    """The trial as a scene: its start and goal (of ``smoothed``, the Savitzky-Golay positions,
    computed when not given), duration and obstacles from t = 0."""
    y = derivatives(trial.t, trial.y)[0] if smoothed is None else smoothed
    return Scene(y[0], y[-1], trial.duration, [TimedObstacle(ob, 0.0) for ob in trial.obstacles],
                 name=trial.file.rsplit(".", 1)[0] or "trial")


def unroll_trial(trial: Trial, coupling, dmp, config: Optional[ControllerConfig] = None) -> ControllerUnroll:
    """One held-out trial through the controller's tick (perfect tracker, 1 kHz)."""
    y_demo, _, _ = derivatives(trial.t, trial.y)
    scene = trial_scene(trial, y_demo)
    run = rollout_scene(scene, coupling, dmp, config)
    if not np.all(np.isfinite(run.y)):
        return ControllerUnroll(trial, run.y, np.full(3, np.inf), -np.inf, np.inf)
    nmse = unrolled_nmse(run.t, run.y, trial.t, y_demo, trial.duration)
    clearance = float(min_signed_distance(trial.obstacles, run.y).min())
    return ControllerUnroll(trial, run.y, nmse, clearance, float(np.linalg.norm(run.y[-1] - scene.goal)))


def unroll_trials(trials: Sequence[Trial], coupling, dmp, config: Optional[ControllerConfig] = None,
                  progress=None) -> List[ControllerUnroll]:
    out = []
    for i, trial in enumerate(trials):
        out.append(unroll_trial(trial, coupling, dmp, config))
        if progress and (i + 1) % 25 == 0:
            progress(f"unrolled {i + 1} of {len(trials)} held-out trials through the controller")
    return out


def executed_states(config: Optional[ControllerConfig] = None, every: int = 4):
    """For ``learn_neural_coupling(executed=...)``: a training trial run the way the model will
    run, through ``ReactiveController.tick`` with ``config`` (default: the shipped one, barrier and
    arm points on); ``(t, Y, YD)`` of every ``every``-th setpoint, ``None`` if it went non-finite."""
    def run(dmp, model, tt):
        result = rollout_scene(trial_scene(tt.trial, tt.y), model, dmp, config)
        if not np.all(np.isfinite(result.y)):
            return None
        return result.t[::every], result.y[::every], result.yd[::every]
    return run


def with_barrier(config: Optional[ControllerConfig]) -> ControllerConfig:
    """``config`` (default: the shipped one) with the collision barrier on."""
    return replace(config or ControllerConfig(), barrier=True)


def summarise(runs: Sequence[ControllerUnroll]) -> dict:
    """Median and worst NMSE per axis, collisions, goal misses (>= 1 cm), minimum clearance."""
    if not runs:
        return {"trials": 0}
    nmse = np.array([r.nmse for r in runs])
    return {"trials": len(runs), "nmse_median": np.median(nmse, axis=0).tolist(),
            "nmse_p90": np.percentile(nmse, 90, axis=0).tolist(), "nmse_max": nmse.max(axis=0).tolist(),
            "collisions": int(sum(r.collides for r in runs)),
            "goal_misses": int(sum(r.goal_error >= 0.01 for r in runs)),
            "min_clearance": float(min(r.min_clearance for r in runs))}
