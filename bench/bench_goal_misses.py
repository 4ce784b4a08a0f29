"""The shipped controller's goal misses on random scenes, and what posture the real arm has
there (JSON lines).

``bench_avoidance.py`` counts the fair scenes where the shipped controller (arm modelled,
``dmp-oa rollout``'s path) ends more than 1 cm from its goal without a contact. For each
such scene this prints the limits that acted; the real arm's link clearance when the
obstacle appears, in the modelled arm's posture then (inside: the scene is infeasible for
every controller, as ``avoidance_arm_ceiling`` counts it); and the real arm's largest link clearance
at rest at the goal with the tool pointing down (``sim.goal_feasibility``, PyBullet's link
shapes): its IK's own posture; the best of sampled elbow swivels *and* tool yaws (the
feasibility test of ``avoidance_arm_ceiling``); the best of sampled start postures with the
tool's yaw held as the controller holds it, and which of the branch joints (q2, q4, q6 of the
iiwa: shoulder, elbow, wrist) that best posture has flipped against the IK's own; the best along
the self-motion from the IK's own posture (``arm.self_motion``: the postures a null-space motion
can reach with the tool held). Whether freeing the yaw would reach goals that the swivel cannot
is the difference of the second and third; whether the controller's null space could reach the
feasible posture at all, the last against the links' barrier margin.

    .venv/bin/python bench/bench_goal_misses.py [--scenes 100] [--seed 3]
"""
import argparse

import numpy as np
from _common import emit

import bench_avoidance
from dmp_obstacle_avoidance.control.rollout import rollout_scene
from dmp_obstacle_avoidance.sim.goal_feasibility import (arm_clearance_along_self_motion, arm_clearance_at_appearance,
                                                          arm_clearance_at_goal_any_posture, arm_clearance_over_window,
                                                          goal_out_of_reach)

SWIVEL_SAMPLES = 30
#: The iiwa's joints whose sign picks an inverse-kinematics branch (shoulder, elbow, wrist).
BRANCH_JOINTS = (1, 3, 5)


def best_posture_yaw_held(sim, scene, seed: int):
    """The largest clearance over sampled start postures (which the null space pulls towards), the
    tool's orientation the IK's held one; and that posture."""
    goal = np.asarray(scene.goal, float)
    rng = np.random.default_rng(seed)
    lower, upper = sim.arm.lower + 0.05, sim.arm.upper - 0.05
    best, posture = -np.inf, None
    for _ in range(SWIVEL_SAMPLES):
        sim.place_at(goal, posture=rng.uniform(lower, upper))
        if np.linalg.norm(sim.arm.ee_position(sim.ik.q_ref) - goal) <= 0.002:
            clearance = arm_clearance_over_window(sim, scene)
            if clearance > best:
                best, posture = clearance, sim.ik.q_ref.copy()
    return best, posture


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    dmp, configs = bench_avoidance.configurations()
    scenes = bench_avoidance.judged_scenes(args.scenes, args.seed, dmp)
    coupling, config = configs["shipped default controller"]
    bench_avoidance._init_arm()
    sim = bench_avoidance._STATE["arm"].simulator
    margin = config.barrier_margin
    fair = misses = feasible_misses = yaw_only = off_branch = blocked_along = 0
    for index, rs in enumerate(scenes):
        if not rs.fair:
            continue
        fair += 1
        run = rollout_scene(rs.scene, coupling, dmp, config)
        error = float(np.linalg.norm(run.y[-1] - rs.scene.goal))
        if error < 0.01:
            continue
        misses += 1
        appearing = arm_clearance_at_appearance(sim, rs.scene, run.t, run.q)
        at_goal = arm_clearance_at_goal_any_posture(sim, rs.scene, seed=index)
        held, posture = best_posture_yaw_held(sim, rs.scene, seed=index)
        sim.place_at(rs.scene.goal)
        own = sim.ik.q_ref.copy()
        flipped = [f"q{j + 1}" for j in BRANCH_JOINTS
                   if posture is not None and np.sign(posture[j]) != np.sign(own[j])]
        along = arm_clearance_along_self_motion(sim, rs.scene)
        out_of_reach = goal_out_of_reach(rs.scene, bench_avoidance._STATE["reach"])
        feasible = at_goal.best >= -0.01 and appearing > 0.0 and not out_of_reach
        feasible_misses += feasible
        yaw_only += feasible and held < -0.01
        off_branch += feasible and along < margin <= held and bool(flipped)
        blocked_along += feasible and along < margin
        emit("goal_miss", seed=args.seed, scene=index, shape=rs.shape, goal_error_mm=round(1000 * error, 1),
             limits={k: v for k, v in run.limit_counts.items() if v}, arm_feasible=bool(feasible),
             goal_out_of_reach=bool(out_of_reach),
             arm_clearance_at_appearance_mm=round(1000 * appearing, 1),
             own_posture_clearance_mm=round(1000 * at_goal.own, 1),
             best_any_yaw_clearance_mm=round(1000 * at_goal.best, 1),
             best_yaw_held_clearance_mm=round(1000 * held, 1), best_yaw_held_flips=flipped,
             best_along_self_motion_mm=round(1000 * along, 1))
    emit("goal_misses", seed=args.seed, fair=fair, misses=misses, arm_feasible_misses=feasible_misses,
         feasible_only_with_the_yaw_free=yaw_only, feasible_misses_clear_only_on_another_branch=off_branch,
         feasible_misses_within_the_barrier_margin_along_the_self_motion=blocked_along,
         barrier_margin_mm=round(1000 * margin, 1))


if __name__ == "__main__":
    main()
