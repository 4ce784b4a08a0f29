"""``KinematicArm``: the IK layer on its own, without physics.

The differential IK (``arm.ik``) with the links' null-space avoidance
(``arm.link_avoidance``), integrating a joint reference that tracks Cartesian
setpoints. The simulator runs it in front of its computed-torque control, a
real-robot bridge in front of the robot's joint interface, and
``control.rollout`` as the arm of its perfect tracker (the arm's posture is
the reference's: what an ideal joint controller would track).
"""
from __future__ import annotations

from typing import Dict, Hashable, Optional

import numpy as np

from dmp_obstacle_avoidance.arm.defaults import DEFAULT_Q, DOWN, FLANGE_TOOL_OFFSET
from dmp_obstacle_avoidance.arm.ik import DifferentialIK, IKGains
from dmp_obstacle_avoidance.arm.kinematics import ArmModel, rotation_from_xyzw
from dmp_obstacle_avoidance.arm.link_avoidance import LinkAvoidanceConfig, LinkRepulsion
from dmp_obstacle_avoidance.arm.swivel import SwivelConfig, SwivelSearch
from dmp_obstacle_avoidance.geometry.shapes import Obstacle


class KinematicArm:
    """An arm model, its IK and its links' repulsion; ``step`` tracks a setpoint."""

    def __init__(self, arm: Optional[ArmModel] = None, q_init=None, orientation=DOWN, gains: IKGains = None,
                 link_avoidance: LinkAvoidanceConfig = None, velocity_limit=None, swivel: SwivelConfig = None):
        self.arm = arm or ArmModel(tool_offset=FLANGE_TOOL_OFFSET)
        self.q_init = np.array(DEFAULT_Q if q_init is None else q_init, float)
        self.ik = DifferentialIK(self.arm, self.q_init, orientation=orientation, gains=gains,
                                 velocity_limit=velocity_limit)
        self.link_repulsion = LinkRepulsion(self.arm, link_avoidance)
        self.ik.link_repulsion = self.link_repulsion
        self.swivel = SwivelSearch(self.link_repulsion, *self.ik.bounds, swivel)
        self.ik.swivel = self.swivel

    @property
    def q(self) -> np.ndarray:
        return self.ik.q_ref

    def set_obstacles(self, obstacles: Dict[Hashable, Obstacle]):
        self.link_repulsion.set_obstacles(obstacles)

    def step(self, position, velocity, dt: float):
        """One IK step towards the setpoint: ``(q, qd, qdd, limited)``."""
        return self.ik.step(np.asarray(position, float), np.asarray(velocity, float), dt)

    def place_at(self, position, dt: float = 0.001, steps: int = 3000, posture=None, orientation=None) -> float:
        """Put the reference at rest with the tool at ``position`` (held orientation) by running
        the IK alone, links' repulsion off; returns the remaining position error (m).

        The IK starts from ``q_init`` each time (or ``posture``, which is then also the rest
        posture its null space pulls towards): the same target gives the same posture, whatever
        ran before. ``orientation`` (x, y, z, w) replaces the held one for this placement. Both
        are restored afterwards."""
        ik = self.ik
        target = np.asarray(position, float)
        start = np.array(self.q_init if posture is None else posture, float)
        rest, held = ik.q_rest, ik.rotation_target
        if posture is not None:
            ik.q_rest = start.copy()
        if orientation is not None:
            ik.rotation_target = rotation_from_xyzw(orientation)
        ik.reset(start)
        self.link_repulsion.reset()
        self.swivel.reset()
        repulsion, ik.link_repulsion = ik.link_repulsion, None
        for i in range(steps):
            ik.step(target, np.zeros(3), dt)
            if i % 100 == 99 and float(np.abs(ik.qd_ref).max()) < 0.05 \
                    and float(np.linalg.norm(self.arm.ee_position(ik.q_ref) - target)) < 2e-4:
                break  # there: what still moves is the slow null-space posture pull
        ik.link_repulsion = repulsion
        ik.q_rest, ik.rotation_target = rest, held
        ik.qd_ref[:] = 0.0
        ik.qdd_ref[:] = 0.0
        return float(np.linalg.norm(self.arm.ee_position(ik.q_ref) - target))
