"""Scenes per second of ``dmp-oa rollout`` and ``dmp-oa simulate`` with 1 and 2 local jobs
(``--jobs``, ``tools/scale_out.py``), on the same random fair scenes, and whether the CSVs of
the runs are equal. The commands run as a user runs them (subprocesses), start-up included.

Run: ``.venv/bin/python bench/bench_scale_out.py [--scenes 20] [--seed 3] [--jobs 1 2]``
"""
import argparse
import filecmp
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _common import emit

from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.random_scenes import TUNING_SEED, random_scenes
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.geometry.scenes import scene_to_dict

DMP_OA = str(Path(sys.executable).parent / "dmp-oa")


def write_scenes(folder: Path, n: int, seed: int):
    zero, config = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0)), ControllerConfig(barrier=False)

    def nominal(scene):
        run = rollout_scene(scene, zero, settle=0.0, config=config)
        return run.t, run.y
    scenes = [s for s in random_scenes(2 * n + 10, seed, nominal) if s.fair][:n]
    files = []
    for i, s in enumerate(scenes):
        data = scene_to_dict(s.scene)
        data["name"] = f"scene_{i:03d}"
        files.append(folder / f"scene_{i:03d}.yaml")
        files[-1].write_text(yaml.safe_dump(data))
    return files


def run(command: str, files, out: Path, jobs: int) -> float:
    started = time.perf_counter()
    subprocess.run([DMP_OA, command, "--scene", *map(str, files), "--out", str(out), "--jobs", str(jobs)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    if args.seed == TUNING_SEED:
        raise SystemExit(f"seed {TUNING_SEED} is the one the defaults were tuned on")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = write_scenes(tmp, args.scenes, args.seed)
        for command in ("rollout", "simulate"):
            walls = {}
            for jobs in args.jobs:
                walls[jobs] = run(command, files, tmp / f"{command}_{jobs}", jobs)
            first = args.jobs[0]
            names = sorted(p.name for p in (tmp / f"{command}_{first}").iterdir())
            equal = all(filecmp.cmp(tmp / f"{command}_{first}" / n, tmp / f"{command}_{jobs}" / n, shallow=False)
                        for jobs in args.jobs[1:] for n in names)
            for jobs, wall in walls.items():
                emit("scale_out", command=command, scenes=len(files), jobs=jobs, seconds=round(wall, 2),
                     scenes_per_second=round(len(files) / wall, 3), wall_vs_one_job=round(wall / walls[first], 3),
                     csvs_equal_to_one_job=equal)


if __name__ == "__main__":
    main()
