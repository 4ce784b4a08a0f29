"""The arm's self-motion: the postures it can pass through continuously with the end effector held.

A 7-joint arm holding a 6-D pose (position and orientation) keeps one degree of freedom, the
elbow's swivel about the shoulder-wrist line. The postures it can reach from a given one without
moving the end effector form a curve in joint space (the self-motion manifold; Burdick 1989,
"On the inverse kinematics of redundant manipulators: characterization of the self-motion
manifolds"). ``self_motion_postures`` traces that curve by continuation: a step along the task
Jacobian's null direction, then Newton corrections back onto the pose, both ways until a joint
limit. Postures on another branch (the elbow, shoulder or wrist flipped: ``q4``, ``q2`` or ``q6``
of the other sign on the iiwa) are not on the curve: an IK search that samples start postures can
find them, a null-space motion from the current posture cannot reach them.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from dmp_obstacle_avoidance.arm.kinematics import ArmModel
from dmp_obstacle_avoidance.compiled.segments import null_direction

#: Newton iterations back onto the pose after each step, and the damping of their least squares.
CORRECTIONS = 5
CORRECTION_DAMPING = 1e-8


def hold_pose(arm: ArmModel, q, position, rotation, iterations: int = CORRECTIONS, data=None) -> np.ndarray:
    """``q`` moved (damped Gauss-Newton on ``[p_d - p; log3(R_d R^T)]``) until the end effector is
    at ``position`` with ``rotation``; the kinematics in ``data`` (``ArmModel.placement_and_jacobian``)."""
    q = np.array(q, float)
    error = np.empty(6)
    for _ in range(iterations):
        placement, J = arm.placement_and_jacobian(q, data)
        error[:3] = position - placement.translation
        error[3:] = pin.log3(rotation @ placement.rotation.T)
        q += J.T @ np.linalg.solve(J @ J.T + CORRECTION_DAMPING * np.eye(6), error)
    return q


def self_motion_postures(arm: ArmModel, q0, step: float = 0.03, max_steps: int = 400,
                         limit_margin: float = 0.05) -> np.ndarray:
    """The postures of the self-motion through ``q0`` (end-effector pose of ``q0`` held), ``step``
    (rad, joint-space arc length) apart, from one joint limit (less ``limit_margin``) to the other,
    ``q0`` among them; ``(n, nq)``, ordered along the curve. An arm with no null space (6 joints or
    fewer) has only ``q0``. A curve that closes on itself (no limit met) stops after ``max_steps``
    each way."""
    q0 = np.array(q0, float)
    if arm.nq <= 6:
        return q0[None, :]
    placement = arm.forward(q0)
    position, rotation = placement.translation.copy(), placement.rotation.copy()
    lower, upper = arm.lower + limit_margin, arm.upper - limit_margin
    sides = []
    for sign in (1.0, -1.0):
        q, previous, side = q0.copy(), None, []
        for _ in range(max_steps):
            _, J = arm.placement_and_jacobian(q)
            direction = null_direction(np.ascontiguousarray(J))
            # the SVD's sign is arbitrary: keep going the way the curve went
            if (previous is None and sign < 0) or (previous is not None and direction @ previous < 0):
                direction = -direction
            previous = direction
            q = hold_pose(arm, q + step * direction, position, rotation)
            if np.any(q < lower) or np.any(q > upper):
                break
            side.append(q.copy())
        sides.append(side)
    return np.array(sides[1][::-1] + [q0] + sides[0])
