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
repulsion) comes on top and is what ``M`` leaves out. The same map's joint
rows (``qdot`` per ``xdot``) give each joint near one of its URDF limits a
joint-limit row (``joint_limit_rows``, ``compiled.links``).
"""
from __future__ import annotations

import functools
import math
from typing import List, Optional, Sequence

import numpy as np
import pinocchio as pin

from dmp_obstacle_avoidance.arm.capsules import LinkCapsule, link_capsules
from dmp_obstacle_avoidance.arm.collision import LinkHulls
from dmp_obstacle_avoidance.arm.kinematics import END_EFFECTOR, ArmModel, joint_positions
from dmp_obstacle_avoidance.common.barrier_constants import (JOINT_REACH, LR_CAPSULE, LR_OBSTACLE, LR_SETPOINT,
                                                              LR_WIDTH)
from dmp_obstacle_avoidance.compiled.links import hull_rows, place_capsules, place_limit_rows, witness_rows

#: Damping of the end-effector pseudo-inverse (m^2): only against a singular Jacobian. The IK's own
#: damping (``arm.ik.IKGains.damping``, 1e-3) lags the reference a little, but its position feedback
#: brings the end effector, and so the links, where the undamped map says (with 1e-3 here ``M`` at
#: the flange would read 4 % short of the identity).
MAP_DAMPING = 1e-6


class MeasuredArm:
    """Kinematic model, capsules, exact link shapes and the latest measured posture of one arm.

    With ``hulls`` (``arm.collision.LinkHulls``) a link's row is at coal's nearest point of the
    link's convex shape (radius 0); without, at the nearest point of its capsules' axes (their
    radius). Either way the capsules select which pairs get a row. ``names`` name what a row's
    ``LR_CAPSULE`` index refers to (the link, or the capsule)."""

    def __init__(self, arm: ArmModel, capsules: Optional[Sequence[LinkCapsule]] = None, hulls=None):
        self.arm = arm
        self.capsules: List[LinkCapsule] = list(link_capsules(arm) if capsules is None else capsules)
        self.hulls = hulls
        n = len(self.capsules)
        self.names = list(hulls.names) if hulls is not None else [c.name for c in self.capsules]
        # what a row's LR_CAPSULE index names: the links (or capsules), then each joint's limits
        self.row_names = self.names + [f"{name} (joint limit)" for name in arm.joint_names]
        self.radii = np.array([c.radius for c in self.capsules], float)
        self._local_starts = np.array([c.start for c in self.capsules], float).reshape(n, 3)
        self._local_ends = np.array([c.end for c in self.capsules], float).reshape(n, 3)
        self._joints = np.array([c.joint for c in self.capsules], int)
        self._joint_ids = [int(j) for j in np.unique(self._joints)]
        self._joint_of = np.searchsorted(self._joint_ids, self._joints)  # each capsule's row of _joint_ids
        self.starts, self.ends = np.zeros((n, 3)), np.zeros((n, 3))
        self.maps_start, self.maps_end = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
        n_joints = len(self._joint_ids)
        self.joint_linear, self.joint_angular = np.zeros((n_joints, 3, 3)), np.zeros((n_joints, 3, 3))
        self.joint_map = np.zeros((arm.nq, 3))  # qdot per commanded xdot (place_capsules' P)
        self._limit_rows = np.zeros((2 * arm.nq, LR_WIDTH))
        self._n_limit_rows = 0
        self._homogeneous = None          # (J, 4, 4): the joints' placements at the last update
        self.ee_position = np.zeros(3)
        self.setpoint = np.zeros(3)       # the setpoint last commanded at the last update
        self.q = None
        self.version = 0                  # +1 per update
        self._rows = np.zeros((max(4 * n, 1), LR_WIDTH))
        self._hull_rows = np.zeros((max(4 * n, 1), LR_WIDTH))
        self._joint_row = {j: k for k, j in enumerate(self._joint_ids)}
        # per joint id, the links (hulls) it carries: a capsule's pair is asked of each
        self._links_of = {j: [] for j in self._joint_ids}
        if hulls is not None:
            for link, joint in enumerate(hulls.joints):
                self._links_of.setdefault(joint, []).append(link)
            # per link, its joint's row of the joint arrays
            self._hull_joint_rows = np.array([self._joint_row.get(j, -1) for j in hulls.joints], np.int64)
        self._links_of_capsule = [self._links_of[int(j)] for j in self._joints]

    @property
    def joint_names(self) -> List[str]:
        return self.arm.joint_names

    def joint_positions(self, names: Sequence[str], positions: Sequence[float]):
        """``(q, None)`` in the model's joint order, or ``(None, reason)`` (``arm.kinematics.joint_positions``)."""
        return joint_positions(self.arm, names, positions)

    def update(self, q, setpoint=None) -> None:
        """The posture ``q`` (model order): the capsules' segments, their maps and the end effector.
        ``setpoint``: the end-effector setpoint last commanded (default: the measured end effector);
        the rows carry it (``LR_SETPOINT``), so that a link is also placed where the arm is, when it
        lags its setpoint (``compiled.links``)."""
        arm = self.arm
        q = np.asarray(q, float)
        placement, J = arm.placement_and_jacobian(q)
        self.q = q.copy()
        self.ee_position = placement.translation.copy()
        self.setpoint = self.ee_position.copy() if setpoint is None else np.array(setpoint, float)
        oMi = arm.data.oMi
        jacobians = np.array([arm.joint_jacobian(j) for j in self._joint_ids])       # (J, 6, nq)
        # one read of each joint's placement (a pinocchio accessor costs a microsecond); its rotation
        # and origin are exact copies of the placement's, and a link's SE3 is rebuilt from them only
        # where coal is asked (witness_rows)
        homogeneous = np.array([oMi[j].homogeneous for j in self._joint_ids])     # (J, 4, 4)
        rotations = np.ascontiguousarray(homogeneous[:, :3, :3])
        origins = np.ascontiguousarray(homogeneous[:, :3, 3])
        place_capsules(np.ascontiguousarray(J), MAP_DAMPING, jacobians, rotations, origins, self._joint_of,
                       self._local_starts, self._local_ends, self.starts, self.ends, self.maps_start, self.maps_end,
                       self.joint_linear, self.joint_angular, self.joint_map)
        self._homogeneous = homogeneous
        self._origins = origins
        self._n_limit_rows = place_limit_rows(self.q, arm.lower, arm.upper, JOINT_REACH, self.joint_map,
                                              self.ee_position, len(self.names), self._limit_rows)
        self._limit_rows[:self._n_limit_rows, LR_SETPOINT:LR_SETPOINT + 3] = self.setpoint
        self.version += 1

    def joint_limit_rows(self) -> np.ndarray:
        """The joint-limit rows of the last update (``compiled.links``): none before one."""
        return self._limit_rows[:self._n_limit_rows]

    def witness_rows(self, obstacles, kinds, rows, reach: float) -> np.ndarray:
        """The link rows (``compiled.links``) for the obstacles (objects, and packed: ``kinds``,
        ``rows``) within ``reach`` of a link."""
        n_obs = len(obstacles)
        if self.q is None or n_obs == 0:
            return self._rows[:0]
        needed = len(self.capsules) * n_obs
        if self._rows.shape[0] < needed:
            self._rows = np.zeros((needed, LR_WIDTH))
        m = witness_rows(self.starts, self.ends, self.maps_start, self.maps_end, self.radii, self.ee_position,
                         kinds, rows, n_obs, reach, self._rows)
        if self.hulls is None or m == 0:
            self._rows[:m, LR_SETPOINT:LR_SETPOINT + 3] = self.setpoint
            return self._rows[:m]
        # the capsules' pairs within reach, asked again of the links' exact shapes
        links_of = self._links_of_capsule
        pairs = sorted({(link, i) for c, i in zip(self._rows[:m, LR_CAPSULE].astype(np.int64).tolist(),
                                                   self._rows[:m, LR_OBSTACLE].astype(np.int64).tolist())
                        for link in links_of[c]})
        placements = self._joint_placements({self.hulls.joints[link] for link, _ in pairs})
        found = [w for w in self.hulls.witnesses(placements, obstacles, pairs) if not w[2] > reach]
        k = len(found)
        if self._hull_rows.shape[0] < k:
            self._hull_rows = np.zeros((k, LR_WIDTH))
        if k:
            links = np.array([w[0] for w in found], np.int64)
            hull_rows(np.array([w[3] for w in found]), links, np.array([w[1] for w in found], np.int64),
                      self._hull_joint_rows[links], self.joint_linear, self.joint_angular, self._origins,
                      self.ee_position, self._hull_rows)
            self._hull_rows[:k, LR_SETPOINT:LR_SETPOINT + 3] = self.setpoint
        return self._hull_rows[:k]

    def _joint_placements(self, joints) -> dict:
        """Joint id -> its placement (pin.SE3) at the last update, for the ``joints`` asked."""
        return {j: pin.SE3(self._homogeneous[self._joint_row[j]]) for j in joints}

    def link_clearances(self, obstacles) -> np.ndarray:
        """``(links,)``: each link's least signed distance (m) to ``obstacles`` at the last update,
        of its exact shape (coal; ``hulls`` needed); ``inf`` with no obstacles."""
        if self.hulls is None or self.q is None:
            raise ValueError("link clearances need the links' exact shapes and an update")
        out = np.full(len(self.hulls), np.inf)
        placements = self._joint_placements(set(self.hulls.joints))
        pairs = [(link, i) for link in range(len(self.hulls)) for i in range(len(obstacles))]
        for link, _, distance, _ in self.hulls.witnesses(placements, list(obstacles), pairs):
            out[link] = min(out[link], distance)
        return out

    def warm_up(self):
        """Compile (or load from numba's cache) the kernels of ``update`` and ``witness_rows`` on a
        throw-away copy, not on the first joint states inside the control loop."""
        from dmp_obstacle_avoidance.compiled.geometry import KIND_CODES
        from dmp_obstacle_avoidance.compiled.packing import obstacle_row
        from dmp_obstacle_avoidance.geometry.shapes import Sphere
        spare = MeasuredArm(self.arm, self.capsules, self.hulls)
        spare.update(np.clip(np.zeros(self.arm.nq), self.arm.lower, self.arm.upper))
        k = len(self.capsules) // 2
        sphere = Sphere(0.5 * (spare.starts[k] + spare.ends[k]) + np.array([0.0, 0.0, 0.15]), 0.05)
        spare.witness_rows([sphere], np.array([KIND_CODES["sphere"]], np.int64), np.array([obstacle_row(sphere)]),
                           1.0)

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
    arm, capsules, hulls = _load(robot_description or "", urdf_path or "", end_effector,
                                 tuple(map(float, tool_offset)))
    return MeasuredArm(arm, capsules, hulls)


@functools.lru_cache(maxsize=8)
def _load(robot_description: str, urdf_path: str, end_effector: str, tool_offset: tuple):
    try:
        arm = ArmModel(urdf_path or None, end_effector, tool_offset, urdf_xml=robot_description or None)
        return arm, tuple(link_capsules(arm)), LinkHulls(arm)
    except Exception as exc:  # pinocchio raises several types for a URDF it cannot read
        source = "robot_description" if robot_description else (urdf_path or "the iiwa URDF")
        raise ValueError(f"cannot load the arm from {source}: {exc}") from None


