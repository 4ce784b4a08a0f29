"""The shipped scenarios through ``dmp-oa simulate``'s loop on time and with a busy
machine's timing (``closed_loop.busy_machine``): ``iiwa_sim``'s physics in batches,
and a late controller timer; the arm's least clearance (PyBullet's link shapes),
goal error and success per scenario and seed (JSON lines).

    python bench/bench_busy_machine.py [--seeds 4]
"""
import argparse

from _common import emit

from dmp_obstacle_avoidance.closed_loop.busy_machine import late_ticks, physics_batches
from dmp_obstacle_avoidance.closed_loop.simulation import ClosedLoop
from dmp_obstacle_avoidance.control.config import ControllerConfig
from dmp_obstacle_avoidance.control.coupling_factory import build_coupling
from dmp_obstacle_avoidance.geometry.scenes import load_scene, scenario_path

SCENARIOS = ("sphere_mid_motion", "box", "cylinder_around", "moving_obstacle", "two_obstacles", "ellipsoid")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args()
    choice = build_coupling()
    with ClosedLoop() as loop:
        for name in SCENARIOS:
            scene = load_scene(scenario_path(name))
            on_time = loop.run(scene, choice.coupling, choice.dmp, ControllerConfig())
            rows = {}
            for label, option, pattern in (("physics_batches", "physics_batches", physics_batches),
                                           ("late_ticks", "tick_gaps", late_ticks)):
                runs = [loop.run(scene, choice.coupling, choice.dmp, ControllerConfig(), **{option: pattern(seed)})
                        for seed in range(args.seeds)]
                rows[label] = {"clearance_mm": [round(1e3 * r.min_clearance, 1) for r in runs],
                               "successes": sum(r.success for r in runs), "contacts": sum(r.contact for r in runs),
                               "goal_error_mm_max": round(1e3 * max(r.goal_error for r in runs), 2)}
            emit("busy_machine_closed_loop", scenario=name, seeds=args.seeds,
                 on_time_clearance_mm=round(1e3 * on_time.min_clearance, 1), on_time_success=on_time.success,
                 on_time_goal_error_mm=round(1e3 * on_time.goal_error, 2), **rows)


if __name__ == "__main__":
    main()
