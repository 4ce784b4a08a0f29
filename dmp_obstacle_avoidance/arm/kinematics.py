"""Kinematics and dynamics of a fixed-base serial arm from its URDF, with pinocchio.

The URDF comes as a string (the ROS ``robot_description`` convention) or a
path; the default is the KUKA iiwa that pybullet_data ships
(``kuka_iiwa/model.urdf``), the arm the simulator runs.
"""
from __future__ import annotations

import importlib.util
import os
from typing import Optional, Sequence

import numpy as np
import pinocchio as pin

#: The iiwa's last link: the end-effector frame of the default arm.
END_EFFECTOR = "lbr_iiwa_link_7"


def iiwa_urdf_path() -> str:
    """``kuka_iiwa/model.urdf`` as shipped by pybullet_data (found without importing PyBullet)."""
    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("pybullet_data not found: is pybullet installed?")
    path = os.path.join(list(spec.submodule_search_locations)[0], "kuka_iiwa", "model.urdf")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path} not found: is pybullet installed?")
    return path


def quaternion_xyzw(rotation) -> np.ndarray:
    """The unit quaternion (x, y, z, w) of a 3 x 3 rotation."""
    return pin.Quaternion(np.asarray(rotation, float)).coeffs().copy()


def rotation_from_xyzw(quaternion) -> np.ndarray:
    """The 3 x 3 rotation of a quaternion (x, y, z, w), normalised first."""
    x, y, z, w = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def rotation_error(target, rotation) -> float:
    """The angle (rad) between two 3 x 3 rotations: ``|log3(target rotation^T)|``."""
    return float(np.linalg.norm(pin.log3(np.asarray(target, float) @ np.asarray(rotation, float).T)))


def yawed(rotation, yaw: float) -> np.ndarray:
    """``rotation`` turned by ``yaw`` (rad) about its own z axis."""
    return np.asarray(rotation, float) @ pin.exp3(np.array([0.0, 0.0, float(yaw)]))


class ArmModel:
    """pinocchio model of a fixed-base serial arm with an end-effector frame
    (plus an optional tool offset expressed in that frame).

    ``urdf_xml`` (the URDF text, e.g. a ``robot_description``) wins over
    ``urdf_path``; neither: the iiwa. ``package_dirs`` are where mesh paths
    (``package://`` or relative) are looked up for the collision model
    (``arm.capsules``); the URDF's own folder is always searched."""

    def __init__(self, urdf_path: Optional[str] = None, end_effector: str = END_EFFECTOR,
                 tool_offset=(0.0, 0.0, 0.0), urdf_xml: Optional[str] = None,
                 package_dirs: Sequence[str] = ()):
        if urdf_xml:
            self.urdf_path = None
            self.urdf_xml = urdf_xml
            self.model = pin.buildModelFromXML(urdf_xml)
        else:
            self.urdf_path = urdf_path or iiwa_urdf_path()
            with open(self.urdf_path) as f:
                self.urdf_xml = f.read()
            self.model = pin.buildModelFromUrdf(self.urdf_path)
        self.package_dirs = list(package_dirs) + ([os.path.dirname(self.urdf_path)] if self.urdf_path else [])
        if not self.model.existFrame(end_effector):
            raise ValueError(f"no frame {end_effector!r} in the URDF "
                             f"(frames: {', '.join(f.name for f in self.model.frames[1:])})")
        parent = self.model.frames[self.model.getFrameId(end_effector)]
        offset = pin.SE3(np.eye(3), np.asarray(tool_offset, float))
        self.ee_frame = self.model.addFrame(pin.Frame("tool", parent.parentJoint, parent.placement * offset,
                                                      pin.FrameType.OP_FRAME))
        self.ee_joint = int(parent.parentJoint)
        self.data = self.model.createData()
        self.nq = self.model.nq
        if self.model.nv != self.nq:
            raise ValueError("only arms of revolute and prismatic joints are supported (nq == nv)")
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.velocity_limit = self.model.velocityLimit.copy()
        self.effort_limit = self.model.effortLimit.copy()

    def forward(self, q, qd=None):
        """Update kinematics; returns the end-effector placement (pin.SE3)."""
        if qd is None:
            pin.framesForwardKinematics(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q, qd)
            pin.updateFramePlacements(self.model, self.data)
        return self.data.oMf[self.ee_frame]

    def ee_position(self, q) -> np.ndarray:
        return self.forward(q).translation.copy()

    def ee_orientation(self, q) -> np.ndarray:
        """The end-effector orientation (x, y, z, w) at ``q``."""
        return quaternion_xyzw(self.forward(q).rotation)

    def jacobian(self, q) -> np.ndarray:
        """6 x nq frame Jacobian in LOCAL_WORLD_ALIGNED (linear rows first)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.ee_frame, pin.LOCAL_WORLD_ALIGNED)

    def placement_and_jacobian(self, q, data=None):
        """End-effector placement and its 6 x nq LOCAL_WORLD_ALIGNED Jacobian
        from one kinematics pass (``computeJointJacobians`` runs the forward
        kinematics itself). The joints' placements (``data.oMi``) and
        Jacobians are current afterwards, in ``data`` (default: the model's own;
        another ``model.createData()`` leaves that at the posture it was at)."""
        data = self.data if data is None else data
        pin.computeJointJacobians(self.model, data, q)
        pin.updateFramePlacements(self.model, data)
        return data.oMf[self.ee_frame], pin.getFrameJacobian(self.model, data, self.ee_frame,
                                                             pin.LOCAL_WORLD_ALIGNED)

    def joint_jacobian(self, joint: int) -> np.ndarray:
        """6 x nq LOCAL_WORLD_ALIGNED Jacobian of joint ``joint``'s frame, from the last
        ``placement_and_jacobian``."""
        return pin.getJointJacobian(self.model, self.data, joint, pin.LOCAL_WORLD_ALIGNED)

    def ee_velocity(self, q, qd) -> np.ndarray:
        return self.jacobian(q)[:3] @ qd

    def mass_matrix(self, q) -> np.ndarray:
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques h(q, qd)."""
        return pin.nonLinearEffects(self.model, self.data, q, qd)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        return pin.rnea(self.model, self.data, q, qd, qdd)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """Joint accelerations of the undamped arm under torques ``tau`` (ABA)."""
        return pin.aba(self.model, self.data, q, qd, tau)


#: rad a measured joint may read past its URDF limit (encoder noise, a limit the driver allows) before it is refused
LIMIT_SLACK = 0.1


def joint_positions(arm: "ArmModel", names: Sequence[str], positions: Sequence[float]):
    """``(q, None)`` in ``arm``'s joint order, or ``(None, reason)``: every joint of the
    model named once (others may be present), as many positions as names, all finite and
    within the URDF's limits (with ``LIMIT_SLACK``). A joint-state or joint-command
    message is mapped by name this way."""
    names, positions = list(names), list(positions)
    if len(names) != len(positions):
        return None, f"{len(names)} joint names but {len(positions)} positions"
    if len(set(names)) != len(names):
        return None, "a joint is named twice"
    where = {name: k for k, name in enumerate(names)}
    missing = [name for name in arm.joint_names if name not in where]
    if missing:
        return None, f"joints missing: {', '.join(missing)} (the arm's: {', '.join(arm.joint_names)})"
    try:
        q = np.array([positions[where[name]] for name in arm.joint_names], float)
    except (TypeError, ValueError):
        return None, "a joint position is not a number"
    if not np.all(np.isfinite(q)):
        return None, "a joint position is not finite"
    outside = (q < arm.lower - LIMIT_SLACK) | (q > arm.upper + LIMIT_SLACK)
    if np.any(outside):
        k = int(np.flatnonzero(outside)[0])
        return None, (f"{arm.joint_names[k]} = {q[k]:.3f} is outside its limits "
                      f"[{arm.lower[k]:.3f}, {arm.upper[k]:.3f}]")
    return q, None
