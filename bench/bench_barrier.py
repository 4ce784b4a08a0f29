"""The collision barrier's guarantee on 1,000 random fair scenes against a coupling
that pulls the point *into* the obstacle (eq. 5.1b with negated gains and a
radial phi_3), through ``control.rollout`` (the node's tick, shipped config).
Prints the contacts (0 expected), how many runs the barrier acted in, the worst
clearance, and the same coupling without the barrier on the first 100 scenes
(most collide: the check can fail). ``test/test_barrier.py`` keeps a seeded
sample of this.

Run: ``.venv/bin/python bench/bench_barrier.py [--scenes 1000] [--seed 7] [--jobs 2]``
"""
import argparse
import time

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.random_scenes import TUNING_SEED, clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety
from dmp_obstacle_avoidance.tools.scale_out import map_in_order


def pushing_in():
    return CouplingModel.hand_tuned(gamma=(-4000.0, -4000.0, -2000.0), phi3_direction="radial",
                                    safety=CouplingSafety(max_norm=100.0, project_orthogonal=False))


def nominal(scene):
    zero = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))
    run = rollout_scene(scene, zero, settle=0.0, config=ControllerConfig(barrier=False))
    return run.t, run.y


def worker(barrier: bool):
    coupling, config = pushing_in(), ControllerConfig(barrier=barrier)

    def run(scene):
        result = rollout_scene(scene.scene, coupling, config=config, settle=0.5)
        finite = bool(np.all(np.isfinite(result.y)))
        peak = float(np.linalg.norm(result.ydd, axis=1).max())
        clearance = float(clearance_along(scene.scene.obstacles[0], result.t, result.y).min())
        return clearance, bool(result.limit_counts.get("barrier")), finite, peak
    return run


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    if args.seed == TUNING_SEED:
        raise SystemExit(f"seed {TUNING_SEED} is the one the defaults were tuned on: judge on another")
    started = time.monotonic()
    scenes = [s for s in random_scenes(int(1.25 * args.scenes) + 50, args.seed, nominal) if s.fair][:args.scenes]
    results = list(map_in_order(worker, (True,), scenes, jobs=args.jobs))
    clearances = np.array([r[0] for r in results])
    emit("barrier_guarantee", seed=args.seed, scenes=len(scenes),
         moving=sum(bool(np.any(s.scene.obstacles[0].obstacle.velocity)) for s in scenes),
         shapes=sorted({s.shape for s in scenes}), contacts=int(np.sum(clearances <= 0.0)),
         barrier_acted=sum(r[1] for r in results), nonfinite_runs=sum(not r[2] for r in results),
         peak_acc_max=round(max(r[3] for r in results), 4), worst_clearance_mm=round(1000 * clearances.min(), 2),
         seconds=round(time.monotonic() - started, 1), jobs=args.jobs)
    started = time.monotonic()
    control = scenes[:100]
    without = list(map_in_order(worker, (False,), control, jobs=args.jobs))
    emit("barrier_guarantee_without_barrier", seed=args.seed, scenes=len(control),
         contacts=sum(r[0] <= 0.0 for r in without), seconds=round(time.monotonic() - started, 1))


if __name__ == "__main__":
    main()
