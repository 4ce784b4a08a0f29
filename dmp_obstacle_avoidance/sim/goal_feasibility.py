"""Can the real arm hold a goal clear of an obstacle at all? The arm's side of
the bounds ``bench/bench_avoidance.py`` judges against: a scene where no
posture of the arm (PyBullet's link shapes, the simulator's IK, the tool
pointing down) keeps its links clear at the goal, or where the goal is out of
the elbow's reach, is infeasible for every controller.

Each function takes an ``ArmSimulator`` and poses it (``place_at``); none
steps the physics.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pybullet as pb

from dmp_obstacle_avoidance.arm.kinematics import quaternion_xyzw, rotation_error, rotation_from_xyzw, yawed
from dmp_obstacle_avoidance.arm.self_motion import self_motion_postures


class ArmAtGoal(NamedTuple):
    """The arm's largest link clearance at the goal over the settling window (m)."""

    own: float      # in the IK's own posture
    best: float     # over the postures tried (``arm_clearance_at_goal_any_posture``)


class WristReach(NamedTuple):
    """Where the wrist can be (``wrist_reach``)."""

    shoulder: np.ndarray            # the shoulder (joint 2) in the world
    wrist_from_point: np.ndarray    # the wrist centre (joint 6) from the end effector, orientation held
    nearest: float                  # the least shoulder-to-wrist distance the elbow's limit allows
    farthest: float                 # the arm's length


def arm_clearance_at_goal(sim, scene, max_distance=0.2) -> float:
    """The arm at rest at the goal (flange down) against the obstacle's last pose."""
    timed = scene.obstacles[0]
    sim.place_at(scene.goal)
    end = min(timed.vanish - 1e-6, 2.0 * scene.duration + 1.0)
    sim.set_obstacles({"goal": timed.at(max(end, timed.appear))})
    distance = sim.world.closest_link(max_distance)[0]
    sim.set_obstacles({})
    return float(distance)


def settling_window(scene, count=12):
    """The settling window's times, ``[duration, 2 duration + 1]``, from the obstacle's appearance on."""
    return np.linspace(max(scene.duration, scene.obstacles[0].appear), 2.0 * scene.duration + 1.0, count)


def flange_blocked_at_goal(sim, scene, tolerance=0.01) -> bool:
    """Whether the flange (link 7, fixed by the end-effector pose with the orientation held) penetrates
    the obstacle by more than ``tolerance`` with the end effector at the goal, throughout the settling
    window (``[duration, 2 duration + 1]``): then no end effector within ``tolerance`` of the goal keeps
    link 7 clear (PyBullet's penetration depth is the shortest translation that separates the two)."""
    timed = scene.obstacles[0]
    world = sim.world
    sim.place_at(scene.goal)
    blocked = True
    for t in settling_window(scene):
        ob = timed.at(float(t))
        if ob is None:
            blocked = False
            break
        sim.set_obstacles({"goal": ob})
        points = pb.getClosestPoints(world.robot, world.bodies["goal"][0], 2.0 * tolerance,
                                     linkIndexA=world.ee_link, physicsClientId=world.client)
        if min((p[8] for p in points), default=np.inf) >= -tolerance:
            blocked = False
            break
    sim.set_obstacles({})
    return blocked


def arm_clearance_over_window(sim, scene) -> float:
    """The arm as placed: its links' largest clearance to the obstacle over the settling window (the
    obstacle absent at one of its times: inf)."""
    timed, best = scene.obstacles[0], -np.inf
    for t in settling_window(scene):
        ob = timed.at(float(t))
        if ob is None:
            best = np.inf
            break
        sim.set_obstacles({"goal": ob})
        best = max(best, float(sim.world.closest_link(0.2)[0]))
    sim.set_obstacles({})
    return best


def arm_clearance_in_posture(sim, q, obstacle, max_distance=0.2) -> float:
    """The real arm's link clearance to ``obstacle`` with its joints at ``q`` (PyBullet's link
    shapes; ``max_distance`` when farther)."""
    sim.world.reset(q)
    sim.set_obstacles({"obstacle": obstacle})
    clearance = float(sim.world.closest_link(max_distance)[0])
    sim.set_obstacles({})
    return clearance


def arm_clearance_at_appearance(sim, scene, t, q) -> float:
    """The real arm's link clearance to the obstacle as it appears, in the posture a run had then
    (``q`` at times ``t``; before the obstacle appears every controller moves alike). Negative: it
    appears with a link inside it, which no controller can avoid."""
    timed = scene.obstacles[0]
    return arm_clearance_in_posture(sim, q[min(int(np.searchsorted(t, timed.appear)), len(q) - 1)],
                                    timed.at(timed.appear))


def arm_clearance_along_self_motion(sim, scene, step: float = 0.03) -> float:
    """The real arm at the goal in the IK's own posture and in every posture of its self-motion
    from there (``arm.self_motion``: the elbow swivelled, the tool's pose held, up to the joint
    limits): the largest link clearance over those postures and the settling window. These are the
    postures a null-space motion can reach from the IK's own; ``arm_clearance_at_goal_any_posture``
    also finds the other branches (elbow, shoulder or wrist flipped), which it cannot."""
    sim.place_at(np.asarray(scene.goal, float))
    best = -np.inf
    for q in self_motion_postures(sim.arm, sim.ik.q_ref, step=step, limit_margin=sim.ik.gains.limit_margin):
        sim.world.reset(q)
        best = max(best, arm_clearance_over_window(sim, scene))
    sim.place_at(np.asarray(scene.goal, float))
    return best


def yawed_xyzw(rotation, yaw: float) -> list:
    """``rotation`` turned by ``yaw`` about its own z axis (the tool's axis), as (x, y, z, w)."""
    return quaternion_xyzw(yawed(rotation, yaw)).tolist()


def arm_clearance_at_goal_any_posture(sim, scene, samples: int = 30, tolerance: float = 0.01,
                                      seed: int = 0) -> "ArmAtGoal":
    """The real arm (PyBullet's link shapes) at rest with the end effector at the goal and the tool
    pointing down: the largest clearance of its links to the obstacle over the settling window
    (``_window``) and over the arm's postures. The postures are the IK's own (``place_at``) and, while
    none is clearer than ``-tolerance``, up to ``samples`` more: each from a random start posture,
    which its null space is pulled towards (the elbow's swivel), with the tool turned by a random yaw
    about its axis; a posture the IK cannot bring within 2 mm and 0.01 rad of the pose is skipped.

    Below ``-tolerance``, every posture tried has a link inside the obstacle by more than the goal
    tolerance, at every time of the window: no arm that keeps its links clear, the tool pointing
    down, holds the end effector within the tolerance of that goal. Links 6 and 7 move with the tool's
    pose, up to that yaw (PyBullet's penetration depth is the least translation that frees them), so
    for them the sample covers the postures; for links 1-5 the swivel is sampled. ``own`` is the IK's
    own posture's clearance alone, ``best`` the largest over the postures tried."""
    goal = np.asarray(scene.goal, float)
    down = sim.ik.rotation_target.copy()
    sim.place_at(goal)
    own = best = arm_clearance_over_window(sim, scene)
    rng = np.random.default_rng(seed)
    lower, upper = sim.arm.lower + 0.05, sim.arm.upper - 0.05
    for _ in range(samples):
        if best >= -tolerance:
            break
        orientation = yawed_xyzw(down, float(rng.uniform(-np.pi, np.pi)))
        sim.place_at(goal, posture=rng.uniform(lower, upper), orientation=orientation)
        placement = sim.arm.forward(sim.ik.q_ref)
        wanted = rotation_from_xyzw(orientation)
        if np.linalg.norm(sim.arm.ee_position(sim.ik.q_ref) - goal) > 0.002 \
                or rotation_error(wanted, placement.rotation) > 0.01:
            continue
        best = max(best, arm_clearance_over_window(sim, scene))
    return ArmAtGoal(own, best)


def wrist_reach(sim) -> "WristReach":
    """The iiwa's shoulder (joint 2), the wrist
    centre (joint 6) from the end effector with the orientation held, and the shoulder-to-wrist
    distances its elbow's URDF limits allow. The shoulder (joints 1-3) and the wrist (joints 5-7)
    are spherical and the elbow (joint 4) has no offset, so that distance depends on the elbow
    angle alone: ``sqrt(a^2 + b^2 + 2 a b cos q4)``."""
    arm = sim.arm
    q = sim.ik.q_ref.copy()
    arm.forward(q)
    shoulder, elbow, wrist = (arm.data.oMi[j].translation.copy() for j in (2, 4, 6))
    a, b = float(np.linalg.norm(elbow - shoulder)), float(np.linalg.norm(wrist - elbow))
    bend = max(abs(float(arm.lower[3])), abs(float(arm.upper[3])))
    nearest = math.sqrt(a * a + b * b + 2.0 * a * b * math.cos(bend))
    return WristReach(shoulder, wrist - arm.ee_position(q), nearest, a + b)


def goal_out_of_reach(scene, reach: "WristReach", tolerance=0.01) -> bool:
    """No end effector within ``tolerance`` of the goal, orientation held, is reachable: its wrist
    would be nearer the shoulder than the elbow's limit allows, or farther than the arm's length."""
    distance = float(np.linalg.norm(np.asarray(scene.goal, float) + reach.wrist_from_point - reach.shoulder))
    return distance + tolerance < reach.nearest or distance - tolerance > reach.farthest
