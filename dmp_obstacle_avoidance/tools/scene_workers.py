"""The per-process workers of ``dmp-oa rollout`` and ``dmp-oa simulate``
(``tools.scale_out.map_in_order``): each builds its controller set-up (and, for
``simulate``, its simulator) once from the parameter sets, then runs one scene per
call and returns the run; the caller writes the CSVs and prints the lines."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from dmp_obstacle_avoidance.control.random_scenes import clearance_along
from dmp_obstacle_avoidance.geometry.scenes import Scene


@dataclass
class TimedRun:
    """One scene's run and the wall time it took in its worker."""
    scene: Scene
    run: object   # control.rollout.Rollout or closed_loop.simulation.SimulatedRun
    wall: float   # s

    @property
    def point_clearance(self) -> float:
        """The controlled point's least clearance to any of the scene's obstacles (inf: none)."""
        return min((float(clearance_along(timed, self.run.t, self.run.y).min()) for timed in self.scene.obstacles),
                   default=float("inf"))


def _setup(values: dict, model: Optional[str]):
    from dmp_obstacle_avoidance.ros.parameter_tables import controller_setup
    _, choice, config = controller_setup(values, model)
    return choice, config


def rollout_worker(values: dict, model: Optional[str]):
    """``scene -> TimedRun`` through ``control.rollout`` with this parameter set."""
    from dmp_obstacle_avoidance.control.rollout import rollout_scene
    choice, config = _setup(values, model)

    def run(scene: Scene) -> TimedRun:
        started = time.perf_counter()
        result = rollout_scene(scene, choice.coupling, choice.dmp, config, rate_hz=values["rate_hz"])
        return TimedRun(scene, result, time.perf_counter() - started)
    return run


def simulate_worker(values: dict, sim_values: dict, model: Optional[str], arm_points_off: bool,
                    busy_machine: Optional[int] = None):
    """``scene -> TimedRun`` through ``closed_loop.simulation`` with one simulator (and its
    clearance judge process) per worker; ``busy_machine`` (a seed): with a busy machine's timing
    (``closed_loop.busy_machine``: the physics in batches, the controller's ticks late)."""
    import atexit

    from dmp_obstacle_avoidance.closed_loop.busy_machine import timing as busy_timing
    from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
    from dmp_obstacle_avoidance.control.config import POINT_ONLY
    from dmp_obstacle_avoidance.ros.parameter_tables import sim_config
    choice, config = _setup(values, model)
    sim_values = dict(sim_values)
    if arm_points_off:
        for name, value in POINT_ONLY.items():
            setattr(config, name, list(value) if isinstance(value, list) else value)
        sim_values["link_avoidance"] = False
    loop = ClosedLoop(sim_config(sim_values))
    atexit.register(loop.close)
    timing = {} if busy_machine is None else busy_timing(busy_machine)

    def run(scene: Scene) -> TimedRun:
        started = time.perf_counter()
        result = loop.run(scene, choice.coupling, choice.dmp, config, controller_rate_hz=values["rate_hz"],
                          state_rate_hz=sim_values["publish_rate_hz"],
                          clearance_max_distance=sim_values["clearance_max_distance"], **timing)
        return TimedRun(scene, result, time.perf_counter() - started)
    return run


def describe_rollout(timed: TimedRun) -> str:
    run, scene = timed.run, timed.scene
    reached = f"settled at {run.reached_at:.2f} s" if np.isfinite(run.reached_at) else "did not settle"
    return (f"{scene.name}: {len(run.t)} ticks, {reached}, goal error "
            f"{1000 * np.linalg.norm(run.y[-1] - scene.goal):.2f} mm, min clearance "
            f"{1000 * timed.point_clearance:.1f} mm, peak |a| {np.linalg.norm(run.ydd, axis=1).max():.2f} m/s^2")


def describe_simulated(timed: TimedRun) -> str:
    run = timed.run
    verdict = "success" if run.success else (f"contact ({run.contact_link})" if run.contact else "goal missed")
    return (f"{run.name}: {verdict}; arm clearance {1000 * run.min_clearance:.1f} mm "
            f"(closest: {run.closest_link or 'none'}), {int(run.contacts.max(initial=0))} contacts, goal error "
            f"{1000 * run.goal_error:.2f} mm, peak acceleration {run.peak_measured_acceleration:.1f} m/s^2 "
            f"(measured; setpoint {float(np.linalg.norm(run.setpoint_acceleration, axis=1).max()):.1f}), "
            f"joint limits {'kept' if run.joint_limits_kept else 'EXCEEDED'}; "
            f"{run.t[-1]:.2f} s simulated in {timed.wall:.2f} s ({run.t[-1] / timed.wall:.1f}x real time)")
