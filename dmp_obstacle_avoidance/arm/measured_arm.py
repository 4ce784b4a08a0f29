"""The arm as the controller measures it: joint states in, link witness rows out.

``MeasuredArm`` keeps the kinematic model (``arm.kinematics.ArmModel``, from
the URDF) and the links' capsules (``arm.capsules``). A joint-state message
is checked and mapped to the model's joint order by name
(``joint_positions``); ``update`` runs pinocchio's forward kinematics and
Jacobians once and keeps, per capsule, its segment in the world and the maps
``M`` at its ends from the commanded end-effector velocity to the point's
velocity (``compiled.links``):

    qdot = J_ee^T (J_ee J_ee^T + lambda I)^-1 [xdot; 0],   p_dot = J_p qdot = M xdot,

with ``J_p = J_v - [p - o]_x J_w`` the Jacobian of a point ``p`` fixed to the
capsule's joint frame (origin ``o``). The end-effector task keeps the
orientation (the IK's, ``arm.ik``), so ``M`` is the motion the IK gives a link
for a commanded translation; the IK's null-space motion (posture, link
repulsion) comes on top and is what ``M`` leaves out.
"""
from __future__ import annotations

import functools
import math
from typing import List, Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.arm.capsules import LinkCapsule, link_capsules
from dmp_obstacle_avoidance.arm.kinematics import END_EFFECTOR, ArmModel, quaternion_xyzw
from dmp_obstacle_avoidance.common.barrier_constants import LR_WIDTH
from dmp_obstacle_avoidance.compiled.links import witness_rows

#: Damping of the end-effector pseudo-inverse (m^2): only against a singular Jacobian. The IK's own
#: damping (``arm.ik.IKGains.damping``, 1e-3) lags the reference a little, but its position feedback
#: brings the end effector, and so the links, where the undamped map says (with 1e-3 here ``M`` at
#: the flange would read 4 % short of the identity).
MAP_DAMPING = 1e-6
#: A joint position this far past the URDF's limits is not this arm's (rad or m).
LIMIT_SLACK = 0.1


class MeasuredArm:
    """Kinematic model, capsules and the latest measured posture of one arm."""

    def __init__(self, arm: ArmModel, capsules: Optional[Sequence[LinkCapsule]] = None):
        self.arm = arm
        self.capsules: List[LinkCapsule] = list(link_capsules(arm) if capsules is None else capsules)
        n = len(self.capsules)
        self.names = [c.name for c in self.capsules]
        self.radii = np.array([c.radius for c in self.capsules], float)
        self._local_starts = np.array([c.start for c in self.capsules], float).reshape(n, 3)
        self._local_ends = np.array([c.end for c in self.capsules], float).reshape(n, 3)
        self._joints = np.array([c.joint for c in self.capsules], int)
        self.starts, self.ends = np.zeros((n, 3)), np.zeros((n, 3))
        self.maps_start, self.maps_end = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
        self.ee_position = np.zeros(3)
        self.ee_orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self.q = None
        self.version = 0                  # +1 per update
        self._index = {name: i for i, name in enumerate(arm.joint_names)}
        self._rows = np.zeros((max(4 * n, 1), LR_WIDTH))

    @property
    def joint_names(self) -> List[str]:
        return self.arm.joint_names

    def joint_positions(self, names: Sequence[str], positions: Sequence[float]):
        """``(q, None)`` in the model's joint order, or ``(None, reason)``: every joint of the
        model named once (others may be present), as many positions as names, all finite and
        within the URDF's limits (with ``LIMIT_SLACK``)."""
        names, positions = list(names), list(positions)
        if len(names) != len(positions):
            return None, f"{len(names)} joint names but {len(positions)} positions"
        if len(set(names)) != len(names):
            return None, "a joint is named twice"
        where = {name: k for k, name in enumerate(names)}
        missing = [name for name in self.arm.joint_names if name not in where]
        if missing:
            return None, f"joints missing: {', '.join(missing)} (the arm's: {', '.join(self.arm.joint_names)})"
        q = np.array([positions[where[name]] for name in self.arm.joint_names], float)
        if not np.all(np.isfinite(q)):
            return None, "a joint position is not finite"
        outside = (q < self.arm.lower - LIMIT_SLACK) | (q > self.arm.upper + LIMIT_SLACK)
        if np.any(outside):
            k = int(np.flatnonzero(outside)[0])
            return None, (f"{self.arm.joint_names[k]} = {q[k]:.3f} is outside its limits "
                          f"[{self.arm.lower[k]:.3f}, {self.arm.upper[k]:.3f}]")
        return q, None

    def update(self, q) -> None:
        """The posture ``q`` (model order): the capsules' segments, their maps and the end effector."""
        arm = self.arm
        q = np.asarray(q, float)
        placement, J = arm.placement_and_jacobian(q)
        self.q = q.copy()
        self.ee_position = placement.translation.copy()
        self.ee_orientation = quaternion_xyzw(placement.rotation)
        A = J @ J.T
        A[np.diag_indices(6)] += MAP_DAMPING
        # the joint velocity per unit of commanded end-effector velocity (orientation held): nq x 3
        P = J.T @ np.linalg.solve(A, np.eye(6)[:, :3])
        data = arm.data
        for joint in np.unique(self._joints):
            joint = int(joint)
            Jj = arm.joint_jacobian(joint)
            linear, angular = Jj[:3] @ P, Jj[3:] @ P         # 3 x 3 each: origin velocity, angular velocity
            oMi = data.oMi[joint]
            for k in np.flatnonzero(self._joints == joint):
                start = oMi.rotation @ self._local_starts[k] + oMi.translation
                end = oMi.rotation @ self._local_ends[k] + oMi.translation
                self.starts[k], self.ends[k] = start, end
                # v_p = v_o + w x (p - o) = v_o - [p - o]_x w
                self.maps_start[k] = linear - _skew(start - oMi.translation) @ angular
                self.maps_end[k] = linear - _skew(end - oMi.translation) @ angular
        self.version += 1

    def witness_rows(self, kinds, rows, n_obs: int, reach: float) -> np.ndarray:
        """The link rows (``compiled.links``) of the capsules within ``reach`` of the packed obstacles."""
        if self.q is None or n_obs == 0:
            return self._rows[:0]
        needed = len(self.capsules) * n_obs
        if self._rows.shape[0] < needed:
            self._rows = np.zeros((needed, LR_WIDTH))
        m = witness_rows(self.starts, self.ends, self.maps_start, self.maps_end, self.radii, self.ee_position,
                         kinds, rows, n_obs, reach, self._rows)
        return self._rows[:m]

    def segment_gaps(self, centers: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """``(obstacles,)``: the least distance from each bounding sphere to a capsule (m)."""
        if self.q is None or len(centers) == 0:
            return np.full(len(centers), math.inf)
        axis = self.ends - self.starts                                     # (S, 3)
        length2 = np.maximum((axis * axis).sum(axis=1), 1e-18)
        rel = centers[:, None, :] - self.starts[None, :, :]                # (O, S, 3)
        s = np.clip((rel * axis[None]).sum(axis=2) / length2[None], 0.0, 1.0)
        nearest = rel - s[..., None] * axis[None]
        return (np.linalg.norm(nearest, axis=2) - self.radii[None] - bounds[:, None]).min(axis=1)


def measured_arm(robot_description: str = "", urdf_path: str = "", end_effector: str = END_EFFECTOR,
                 tool_offset=(0.0, 0.0, 0.0)) -> MeasuredArm:
    """A new ``MeasuredArm`` of the URDF text (else the file, else the iiwa); the model and its
    capsules are loaded once per process and URDF (``ValueError`` with the reason if it does not load)."""
    arm, capsules = _load(robot_description or "", urdf_path or "", end_effector, tuple(map(float, tool_offset)))
    return MeasuredArm(arm, capsules)


@functools.lru_cache(maxsize=8)
def _load(robot_description: str, urdf_path: str, end_effector: str, tool_offset: tuple):
    try:
        arm = ArmModel(urdf_path or None, end_effector, tool_offset, urdf_xml=robot_description or None)
        return arm, tuple(link_capsules(arm))
    except Exception as exc:  # pinocchio raises several types for a URDF it cannot read
        source = "robot_description" if robot_description else (urdf_path or "the iiwa URDF")
        raise ValueError(f"cannot load the arm from {source}: {exc}") from None


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
