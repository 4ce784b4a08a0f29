"""How far along the arm's self-motion the clear postures at a goal lie (JSON lines).

``bench_goal_misses.py`` finds goal misses whose best posture on the self-motion at the goal
(``sim.goal_feasibility.arm_clearance_along_self_motion``) is clear of the obstacle, or nearly.
For each given scene this walks that self-motion (``arm.self_motion``: the tool's pose held,
from one joint limit to the other) and prints, per posture, the real arm's link clearance
(PyBullet's link shapes, the best over the settling window) and the shipped controller's own
model of it (its link rows: the capsules' witness points, ``d - radius``, the least over the
window). It then says how far the clearest posture is from the IK's own posture there
(joint-space arc, rad), how clear the postures in between are, and where the shipped
controller's run ends: the posture of that self-motion nearest its last joint state (the run
stops short of the goal, so this places its elbow swivel, not its exact posture).

    .venv/bin/python bench/bench_self_motion_reach.py [--seed 3] [--scenes 100] [--scene 1 45 57]
"""
import argparse

import numpy as np
from _common import emit

import bench_avoidance
from dmp_obstacle_avoidance.arm.self_motion import self_motion_postures
from dmp_obstacle_avoidance.common.barrier_constants import LR_POINT, LR_RADIUS
from dmp_obstacle_avoidance.control.controller import ReactiveController
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.coupling import CouplingModel
from dmp_obstacle_avoidance.sim.goal_feasibility import arm_clearance_over_window, settling_window


def modelled_clearance(controller, scene, q) -> float:
    """The controller's link rows with the arm at ``q`` and the setpoint at the goal: the least
    ``d - radius`` over the settling window (inf: no link near enough for a row)."""
    timed, least = scene.obstacles[0], np.inf
    controller.update_joint_state(controller.measured_arm.joint_names, q, 0.0)
    for t in settling_window(scene):
        obstacle = timed.at(float(t))
        controller.upsert_obstacle(("scene", 0), obstacle, float(t))
        controller.tick(0.001, 0.001)
        for row in controller.current_link_rows():
            least = min(least, float(obstacle.signed_distance(row[LR_POINT:LR_POINT + 3])) - float(row[LR_RADIUS]))
    return least


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--scenes", type=int, default=100, help="the seed's scene count (as bench_goal_misses)")
    parser.add_argument("--scene", type=int, nargs="+", default=[1, 45, 57], help="scene indices to walk")
    args = parser.parse_args()
    dmp, configs = bench_avoidance.configurations()
    scenes = bench_avoidance.judged_scenes(args.scenes, args.seed, dmp)
    zero = CouplingModel.hand_tuned(gamma=(0.0, 0.0, 0.0))
    coupling, shipped = configs["shipped default controller"]
    bench_avoidance._init_arm()
    sim = bench_avoidance._STATE["arm"].simulator
    for index in args.scene:
        rs = scenes[index]
        goal = np.asarray(rs.scene.goal, float)
        sim.place_at(goal)
        own = sim.ik.q_ref.copy()
        postures = self_motion_postures(sim.arm, own, step=0.03, limit_margin=sim.ik.gains.limit_margin)
        controller = ReactiveController(dmp=dmp, coupling=zero, config=shipped)
        controller.update_measurement(goal, np.zeros(3), 0.0)
        real, modelled = [], []
        for q in postures:
            sim.world.reset(q)
            real.append(arm_clearance_over_window(sim, rs.scene))
            modelled.append(modelled_clearance(controller, rs.scene, q))
        sim.place_at(goal)
        real, modelled = np.array(real), np.array(modelled)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(postures, axis=0), axis=1))])
        i_own = int(np.argmin(np.linalg.norm(postures - own, axis=1)))
        i_best = int(np.argmax(real))
        between = real[min(i_own, i_best):max(i_own, i_best) + 1]
        run = rollout_scene(rs.scene, coupling, dmp, shipped)
        i_end = int(np.argmin(np.linalg.norm(postures - run.q[-1], axis=1)))
        emit("self_motion_reach", seed=args.seed, scene=index, shape=rs.shape, postures=len(postures),
             best_real_clearance_mm=round(1000 * real[i_best], 1),
             modelled_clearance_there_mm=round(1000 * min(modelled[i_best], 1.0), 1),
             own_posture_real_clearance_mm=round(1000 * real[i_own], 1),
             arc_own_to_best_rad=round(float(abs(arc[i_best] - arc[i_own])), 2),
             best_at_joint_limit=bool(i_best in (0, len(postures) - 1)),
             median_real_clearance_between_mm=round(1000 * float(np.median(between)), 1),
             shipped_goal_error_mm=round(1000 * float(np.linalg.norm(run.y[-1] - goal)), 1),
             shipped_end_arc_from_own_rad=round(float(arc[i_end] - arc[i_own]), 2),
             shipped_end_arc_towards_best=bool(np.sign(arc[i_end] - arc[i_own]) == np.sign(arc[i_best] - arc[i_own])),
             real_clearance_every_20th_mm=[round(1000 * float(c), 1) for c in real[::20]],
             modelled_clearance_every_20th_mm=[round(1000 * float(min(c, 1.0)), 1) for c in modelled[::20]])


if __name__ == "__main__":
    main()
