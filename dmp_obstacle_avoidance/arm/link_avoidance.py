"""Whole-arm avoidance in the null space of the end-effector task.

The iiwa has 7 joints for a 6-D task (position and held orientation), so one
direction of joint motion (the elbow's swivel about the shoulder-wrist line)
moves the links without moving the end effector. Classic redundancy
resolution (Maciejewski and Klein 1985, "Obstacle avoidance for kinematically
redundant manipulators in dynamically varying environments"; Flacco, Kroeger,
De Luca and Khatib 2012, "A depth space approach to human-robot collision
avoidance") pushes each link's point closest to an obstacle away along the
obstacle's normal, as a speed along the end-effector task's null space
(below); ``ik.damped_least_squares_step`` adds it there, so the end-effector
path is unchanged.

The links are the capsules fitted to the URDF's collision geometry
(``arm.capsules``), sampled at a few points along their axes; distances are the exact
analytic signed distances to the four obstacle shapes (``geometry.shapes``),
so no PyBullet query sits in the 1 kHz IK. The push grows smoothly from zero
at ``influence`` to ``max_speed`` at contact (Flacco et al.'s repulsive
magnitude, a smoothstep here)::

    v_i = max_speed * s(1 - d_i / influence) * n_i,   s(u) = u^2 (3 - 2u),

and, as Maciejewski and Klein's ``(J_p N)^+ (v - J_p qd)`` restricted to the
task's one null-space direction ``e`` (the last right-singular vector of the
task Jacobian), the null-space speed is the damped least-squares solution of
``n_i . J_i e s = |v_i| - n_i . J_i qd`` over the points within the influence,
counting only those whose outward speed falls short (``J_i`` the point's
Jacobian, ``qd`` the IK's whole current joint velocity). Maciejewski and
Klein subtract only the task's part ``J^+ xdot``; subtracting all of ``qd``,
the push already under way included, makes the push a feedback on each
point's outward speed that cannot overshoot: with the task's part alone the
elbow test pushed so hard that the held end effector moved 10.5 mm. The
earlier ``N J_i^+ v_i`` (the push mapped through the point's own Jacobian,
then projected) lost most of it in the projection: on a reach past a box
below and beside the forearm it kept 0.3 mm where this keeps 39 mm.

The push's joint velocity changes by at most ``max_acceleration`` per second
and joint (``joint_velocity`` clips it against the last step's): an obstacle
appearing by the elbow made it jump to 3.8 rad/s in one update, which the
torque-limited tracking cannot follow, and the end effector jolted (16 m/s^2
through the physics with the setpoint at 7.5; docs/avoidance.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Hashable, Optional, Sequence

import numpy as np
import pinocchio as pin

from dmp_obstacle_avoidance.arm.capsules import LinkCapsule, link_capsules
from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES, OB_WIDTH
from dmp_obstacle_avoidance.compiled.packing import obstacle_row
from dmp_obstacle_avoidance.compiled.segments import null_direction, null_space_push, rate_limit, segment_clearances
from dmp_obstacle_avoidance.geometry.shapes import Obstacle, Sphere


@dataclass
class LinkAvoidanceConfig:
    enabled: bool = True
    influence: float = 0.12      # m of clearance where the push starts
    max_speed: float = 0.5       # m/s at contact
    damping: float = 1e-3        # added to sum (n . J_p e)^2 of the null-space speed's least squares (m^2)
    samples: int = 7             # points per capsule
    every: int = 4               # IK steps per update (250 Hz at 1 kHz): a slow secondary task, held between
    max_acceleration: float = 30.0  # rad/s^2 per joint the push's velocity may change by (0: no limit; see below)
    swivel_search: bool = True   # search the self-motion for the elbow's swivel when a link is near (arm.swivel)
    capsules: Optional[Sequence[LinkCapsule]] = None  # None: the URDF's, fitted (arm.capsules.link_capsules)


class LinkRepulsion:
    """Joint velocities that move the links away from the obstacles (to be
    projected into the end-effector task's null space)."""

    def __init__(self, arm, config: LinkAvoidanceConfig = None):
        self.arm = arm
        self.model, self.data = arm.model, arm.data
        self.config = config or LinkAvoidanceConfig()
        self.capsules = list(self.config.capsules) if self.config.capsules is not None else link_capsules(arm)
        n = len(self.capsules)
        self._starts, self._ends = np.zeros((n, 3)), np.zeros((n, 3))
        self._radii = np.array([c.radius for c in self.capsules], float)
        self._local_starts = np.array([c.start for c in self.capsules], float).reshape(n, 3)
        self._local_ends = np.array([c.end for c in self.capsules], float).reshape(n, 3)
        joints = np.array([c.joint for c in self.capsules], int)
        self.capsule_joints = [int(j) for j in joints]   # each capsule's joint (pinocchio id)
        self._joint_ids = [int(j) for j in np.unique(joints)]
        self._joint_of = np.searchsorted(self._joint_ids, joints)
        self._jacobians = np.zeros((len(self._joint_ids), 6, arm.nq))
        self._origins = np.zeros((len(self._joint_ids), 3))
        self.set_obstacles({})
        self.closest = np.inf         # the last computed link clearance (m), for status
        self.active = False
        self._held = np.zeros(arm.nq)
        self._last = np.zeros(arm.nq)   # the push of the last IK step (rate-limited)
        self._countdown = 0
        self._warm_up()

    def _warm_up(self):
        """Compile (or load from numba's cache) the clearance kernel now, not on the
        first obstacle near the arm inside the 1 kHz loop."""
        rows = np.array([obstacle_row(Sphere([0.5, 0.0, 0.5], 0.05))])
        n = len(self._radii)
        segment_clearances(np.zeros((n, 3)), np.ones((n, 3)), self._radii, self.config.samples,
                           np.zeros(1, np.int64), rows, 1, 1.0, np.zeros((n, 1, 3)), np.zeros((n, 1, 3)),
                           np.zeros((n, 1)))
        null = null_direction(np.ones((6, self.arm.nq)))
        null_space_push(np.zeros((n, 1)), np.zeros((n, 1, 3)), np.zeros((n, 1, 3)), self._joint_of, self._jacobians,
                        self._origins, null, np.zeros(self.arm.nq), 1.0, 1.0)
        rate_limit(np.zeros(self.arm.nq), np.zeros(self.arm.nq), 1.0)

    def reset(self):
        """Forget the held push (a new start)."""
        self._held[:] = 0.0
        self._last[:] = 0.0
        self._countdown = 0
        self.active, self.closest = False, np.inf

    @property
    def n_obstacles(self) -> int:
        return self._n

    @property
    def local_starts(self) -> np.ndarray:
        """``(capsules, 3)``: each capsule's axis start in its joint's frame."""
        return self._local_starts

    @property
    def local_ends(self) -> np.ndarray:
        return self._local_ends

    def segment_clearance(self, starts, ends) -> float:
        """The least clearance (m) of the capsules with their axes at ``starts -> ends`` (world) to
        the obstacles, searched within the influence (inf: none within it)."""
        n, rows = len(self._radii), max(self._n, 1)
        return segment_clearances(starts, ends, self._radii, self.config.samples, self._kinds, self._rows, self._n,
                                  self.config.influence, np.empty((n, rows, 3)), np.empty((n, rows, 3)),
                                  np.empty((n, rows)))

    def set_obstacles(self, obstacles: Dict[Hashable, Obstacle]):
        obstacles = list(obstacles.values())
        self._n = len(obstacles)
        rows = max(self._n, 1)
        self._kinds = np.array([KIND_CODES[ob.kind] for ob in obstacles] or [0], np.int64)
        self._rows = np.array([obstacle_row(ob) for ob in obstacles]) if obstacles else np.zeros((1, OB_WIDTH))
        n = len(self._radii)
        self._points, self._normals = np.zeros((n, rows, 3)), np.zeros((n, rows, 3))
        self._clearances = np.full((n, rows), np.inf)

    def joint_velocity(self, out: np.ndarray, task_jacobian: np.ndarray, joint_velocity: np.ndarray,
                       dt: float) -> bool:
        """Write the repulsive joint velocity into ``out`` (nq, along the null
        space of ``task_jacobian``, the IK's 6 x nq end-effector Jacobian);
        returns whether any link is within the influence. ``joint_velocity`` is
        the IK's current joint velocity, whose outward speed the push completes; ``dt``
        the IK's step (s), over which ``out`` changes by at most ``max_acceleration * dt``
        per joint. The joint placements and Jacobians must be current
        (``pin.computeJointJacobians`` of the IK step)."""
        active = self._push(out, task_jacobian, joint_velocity)
        step = self.config.max_acceleration * dt
        if step > 0.0:
            rate_limit(out, self._last, step)
        else:
            self._last[:] = out
        return active

    def _push(self, out, task_jacobian, joint_velocity) -> bool:
        c = self.config
        if not c.enabled or self._n == 0:
            out[:] = 0.0
            self.active, self.closest, self._countdown = False, np.inf, 0
            return False
        if self._countdown > 0:
            self._countdown -= 1
            out[:] = self._held
            return self.active
        self._countdown = max(int(c.every), 1) - 1
        out[:] = 0.0
        self.active = False
        data = self.data
        # one read of each joint's placement (a pinocchio accessor costs a microsecond)
        homogeneous = np.array([data.oMi[j].homogeneous for j in self._joint_ids])
        rotations = homogeneous[:, :3, :3][self._joint_of]
        origins = homogeneous[:, :3, 3][self._joint_of]
        self._starts[:] = np.einsum("kij,kj->ki", rotations, self._local_starts) + origins
        self._ends[:] = np.einsum("kij,kj->ki", rotations, self._local_ends) + origins
        self.closest = segment_clearances(self._starts, self._ends, self._radii, c.samples, self._kinds, self._rows,
                                          self._n, c.influence, self._points, self._normals, self._clearances)
        if self.closest >= c.influence:
            self._held[:] = 0.0
            return False
        # Maciejewski and Klein's (J_p N)^+ (v_p - J_p qd): along the task's one null-space direction,
        # the least-squares speed that gives each point the outward speed the arm's current motion
        # lacks (a forearm swept towards an obstacle by the reach is held back); compiled, with the
        # Jacobians of the joints whose capsules are near
        null = null_direction(np.ascontiguousarray(task_jacobian))
        near = self._clearances.min(axis=1) < c.influence
        for j in np.unique(self._joint_of[near]):
            self._jacobians[j] = pin.getJointJacobian(self.model, data, self._joint_ids[j], pin.LOCAL_WORLD_ALIGNED)
            self._origins[j] = homogeneous[j, :3, 3]
        gain, weight, self.active = null_space_push(self._clearances, self._normals, self._points, self._joint_of,
                                                    self._jacobians, self._origins, null,
                                                    np.ascontiguousarray(joint_velocity, dtype=float),
                                                    c.influence, c.max_speed)
        if weight > 0.0:
            out += null * (gain / (weight + c.damping))
        self._held[:] = out
        return self.active

