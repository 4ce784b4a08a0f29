"""Tuning aid: the shipped closed loop (``closed_loop.simulation``, as ``dmp-oa simulate``), or
``dmp-oa rollout``'s path (``--path rollout``), on seeded random scenes with controller parameters
overridden, one JSON line per fair scene, then a summary: through the physics over the *arm-fair*
scenes (the arm at least 3 cm from the obstacle when it appears), offline over the fair ones (the
point judged, as ``bench_avoidance.py`` does).

Use it on the tuning seed (``random_scenes.TUNING_SEED``) only; report figures from
``bench_avoidance.py`` on other seeds.

Run: ``.venv/bin/python bench/sweep_sim.py --scenes 40 --seed 1000 --set max_acceleration=7.5
[--set coupling_max=4] [--path rollout] [--jobs 2] [--shard 0 --shards 2]``. A coupling parameter
(``coupling_max``, ``gamma``, ...) builds the coupling term with it, as the node does.
"""
import argparse
import json
import multiprocessing
import time

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
from dmp_obstacle_avoidance.common.parameters import defaults
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import CouplingParameters, build_coupling
from dmp_obstacle_avoidance.control.random_scenes import clearance_along, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.ros.parameter_tables import IIWA_SIM, sim_config

_STATE = {}


def _setup(overrides: dict, path: str):
    coupling_names = set(CouplingParameters.__dataclass_fields__)
    shipped_dmp = build_coupling().dmp
    choice = build_coupling(CouplingParameters(**{k: v for k, v in overrides.items() if k in coupling_names}))
    _STATE.update(path=path, coupling=choice.coupling, dmp=shipped_dmp,
                  config=ControllerConfig(**{k: v for k, v in overrides.items() if k not in coupling_names}))
    if path == "sim":
        _STATE["loop"] = ClosedLoop(sim_config(defaults(IIWA_SIM)), judge_process=False)


def _run(item):
    k, rs = item
    nominal_length = float(np.linalg.norm(np.diff(rs.nominal_y, axis=0), axis=1).sum())
    started = time.perf_counter()
    if _STATE["path"] == "sim":
        run = _STATE["loop"].run(rs.scene, _STATE["coupling"], _STATE["dmp"], _STATE["config"])
        appear = min(int(np.searchsorted(run.t, rs.scene.obstacles[0].appear)), len(run.t) - 1)
        y, success, contact, goal_error = run.y, run.success, run.contact, run.goal_error
        extra = dict(link=run.contact_link, min_clearance=round(run.min_clearance, 4),
                     at_appearance=round(float(run.clearance[appear]), 4),
                     peak_measured_acc=round(run.peak_measured_acceleration, 2),
                     peak_setpoint_acc=round(float(np.linalg.norm(run.setpoint_acceleration, axis=1).max()), 2))
    else:
        run = rollout_scene(rs.scene, _STATE["coupling"], _STATE["dmp"], _STATE["config"])
        clearance = float(clearance_along(rs.scene.obstacles[0], run.t, run.y).min())
        y, goal_error = run.y, float(np.linalg.norm(run.y[-1] - rs.scene.goal))
        success, contact = clearance > 0 and goal_error < 0.01, clearance <= 0
        extra = dict(min_clearance=round(clearance, 4),
                     peak_setpoint_acc=round(float(np.linalg.norm(run.ydd, axis=1).max()), 2))
    wall = time.perf_counter() - started
    overhead = float(np.linalg.norm(np.diff(y, axis=0), axis=1).sum()) / nominal_length - 1.0
    return dict(scene=k, shape=rs.shape, success=bool(success), contact=bool(contact),
                goal_error=round(float(goal_error), 4), overhead=round(overhead, 4), **extra,
                speed=round(float(run.t[-1]) / wall, 2))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=JSON",
                        help="a controller parameter and its value (JSON), e.g. max_acceleration=7.5")
    parser.add_argument("--path", choices=["sim", "rollout"], default="sim",
                        help="sim: the closed loop with physics; rollout: dmp-oa rollout's (the arm modelled)")
    parser.add_argument("--jobs", type=int, default=1, help="local processes (the scenes are independent)")
    parser.add_argument("--shard", type=int, default=0)
    parser.add_argument("--shards", type=int, default=1)
    args = parser.parse_args()
    overrides = {name: json.loads(value) for name, value in (item.split("=", 1) for item in args.set)}
    shipped_dmp = build_coupling().dmp
    zero = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))

    def nominal(scene):
        run = rollout_scene(scene, zero, shipped_dmp, ControllerConfig(barrier=False, arm_rows=False), settle=0.0)
        return run.t, run.y
    scenes = [rs for rs in random_scenes(args.scenes, args.seed, nominal) if rs.fair]
    items = list(enumerate(scenes))[args.shard::args.shards]
    with multiprocessing.Pool(args.jobs, initializer=_setup, initargs=(overrides, args.path)) as pool:
        rows = sorted(pool.imap_unordered(_run, items), key=lambda r: r["scene"])
    for row in rows:
        emit("sweep_sim_scene", seed=args.seed, path=args.path, overrides=overrides, **row)
    judged = [r for r in rows if r["at_appearance"] >= 0.03] if args.path == "sim" else rows
    if judged:
        peaks = {f"{name}_p90": round(float(np.percentile([r[name] for r in judged], 90)), 2)
                 for name in ("peak_measured_acc", "peak_setpoint_acc") if name in judged[0]}
        emit("sweep_sim", seed=args.seed, path=args.path, overrides=overrides, scenes=len(rows),
             judged=len(judged), judged_over="arm-fair" if args.path == "sim" else "fair",
             successes=sum(r["success"] for r in judged), contacts=sum(r["contact"] for r in judged),
             overhead_pct_median=round(100 * float(np.median([r["overhead"] for r in judged])), 2),
             overhead_pct_p90=round(100 * float(np.percentile([r["overhead"] for r in judged], 90)), 2), **peaks)


if __name__ == "__main__":
    main()
