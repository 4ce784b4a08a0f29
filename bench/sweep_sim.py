"""Tuning aid: the shipped closed loop (``closed_loop.simulation``, as ``dmp-oa simulate``) on seeded
random scenes with controller parameters overridden, one JSON line per fair scene, then a summary
over the *arm-fair* ones (the arm at least 3 cm from the obstacle when it appears).

Use it on the tuning seed (``random_scenes.TUNING_SEED``) only; report figures from
``bench_avoidance.py --sim`` on other seeds.

Run: ``.venv/bin/python bench/sweep_sim.py --scenes 40 --seed 1000 --set max_acceleration=7.5
[--shard 0 --shards 2]``.
"""
import argparse
import json
import time

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
from dmp_obstacle_avoidance.common.parameters import defaults
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.control.random_scenes import random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, sim_config


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=JSON",
                        help="a controller parameter and its value (JSON), e.g. max_acceleration=7.5")
    parser.add_argument("--shard", type=int, default=0)
    parser.add_argument("--shards", type=int, default=1)
    args = parser.parse_args()
    overrides = {name: json.loads(value) for name, value in (item.split("=", 1) for item in args.set)}
    choice = build_coupling()
    zero = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))

    def nominal(scene):
        run = rollout_scene(scene, zero, choice.dmp, ControllerConfig(barrier=False, arm_rows=False), settle=0.0)
        return run.t, run.y
    scenes = [rs for rs in random_scenes(args.scenes, args.seed, nominal) if rs.fair]
    rows = []
    with ClosedLoop(sim_config(defaults(IIWA_SIM)), judge_process=False) as loop:
        for k, rs in list(enumerate(scenes))[args.shard::args.shards]:
            started = time.perf_counter()
            run = loop.run(rs.scene, choice.coupling, choice.dmp, ControllerConfig(**overrides))
            wall = time.perf_counter() - started
            appear = min(int(np.searchsorted(run.t, rs.scene.obstacles[0].appear)), len(run.t) - 1)
            nominal_length = float(np.linalg.norm(np.diff(rs.nominal_y, axis=0), axis=1).sum())
            row = dict(scene=k, shape=rs.shape, success=run.success, contact=run.contact, link=run.contact_link,
                       goal_error=round(run.goal_error, 4), min_clearance=round(run.min_clearance, 4),
                       at_appearance=round(float(run.clearance[appear]), 4),
                       overhead=round(float(np.linalg.norm(np.diff(run.y, axis=0), axis=1).sum()) / nominal_length
                                      - 1.0, 3),
                       peak_measured_acc=round(run.peak_measured_acceleration, 2),
                       peak_setpoint_acc=round(float(np.linalg.norm(run.setpoint_acceleration, axis=1).max()), 2),
                       speed=round(float(run.t[-1]) / wall, 2))
            rows.append(row)
            emit("sweep_sim_scene", seed=args.seed, overrides=overrides, **row)
    fair = [r for r in rows if r["at_appearance"] >= 0.03]
    if fair:
        emit("sweep_sim", seed=args.seed, overrides=overrides, scenes=len(rows), arm_fair=len(fair),
             successes=sum(r["success"] for r in fair), contacts=sum(r["contact"] for r in fair),
             overhead_pct_median=round(100 * float(np.median([r["overhead"] for r in fair])), 1),
             peak_measured_acc_p90=round(float(np.percentile([r["peak_measured_acc"] for r in fair], 90)), 2),
             peak_setpoint_acc_p90=round(float(np.percentile([r["peak_setpoint_acc"] for r in fair], 90)), 2))


if __name__ == "__main__":
    main()
