"""Kinematics and dynamics of the KUKA iiwa from its URDF, with pinocchio."""
from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

END_EFFECTOR = "lbr_iiwa_link_7"


def iiwa_urdf_path() -> str:
    """``kuka_iiwa/model.urdf`` as shipped by pybullet_data."""
    import pybullet_data
    path = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path} not found: is pybullet installed?")
    return path


class ArmModel:
    """pinocchio model of a fixed-base serial arm with an end-effector frame
    (plus an optional tool offset expressed in that frame)."""

    def __init__(self, urdf_path: str = None, end_effector: str = END_EFFECTOR,
                 tool_offset=(0.0, 0.0, 0.0)):
        self.urdf_path = urdf_path or iiwa_urdf_path()
        self.model = pin.buildModelFromUrdf(self.urdf_path)
        self.data = self.model.createData()
        if not self.model.existFrame(end_effector):
            raise ValueError(f"no frame {end_effector!r} in {self.urdf_path}")
        parent = self.model.frames[self.model.getFrameId(end_effector)]
        offset = pin.SE3(np.eye(3), np.asarray(tool_offset, float))
        self.ee_frame = self.model.addFrame(pin.Frame("tool", parent.parentJoint, parent.placement * offset,
                                                      pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self.nq = self.model.nq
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

    def jacobian(self, q) -> np.ndarray:
        """6 x nq frame Jacobian in LOCAL_WORLD_ALIGNED (linear rows first)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.ee_frame, pin.LOCAL_WORLD_ALIGNED)

    def placement_and_jacobian(self, q):
        """End-effector placement and its 6 x nq LOCAL_WORLD_ALIGNED Jacobian
        from one kinematics pass (``computeJointJacobians`` runs the forward
        kinematics itself)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self.data.oMf[self.ee_frame], pin.getFrameJacobian(self.model, self.data, self.ee_frame,
                                                                  pin.LOCAL_WORLD_ALIGNED)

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
