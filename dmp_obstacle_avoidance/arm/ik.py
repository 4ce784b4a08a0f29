"""Differential inverse kinematics: damped least squares on the end-effector
task (position from the setpoint, orientation held), a posture task in the
null space, joint position and velocity limits (thesis section 7.6)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from dmp_obstacle_avoidance.arm.kinematics import ArmModel, rotation_from_xyzw


@dataclass
class IKGains:
    position_gain: float = 50.0      # 1/s, task-space error feedback
    orientation_gain: float = 20.0   # 1/s
    posture_gain: float = 2.0        # 1/s, null-space pull to the rest posture
    damping: float = 1e-3            # DLS damping lambda^2
    #: rad kept from the joint limits: room for the tracking's overshoot past the reference's bound (4 mrad
    #: measured, below), and no more, for a goal that needs a joint within it is out of reach (0.05 left one
    #: 18 mm short, seed 11's scene 9 through the physics; 0.02 left two goals by the elbow's reach 10.3 and
    #: 16.8 mm short, seed 23's scenes 75 and 47 through dmp-oa rollout, 6.8 and 13.2 mm at 0.01; the URDF
    #: limits are what the feasibility test allows)
    limit_margin: float = 0.01
    limit_deceleration: float = 20.0  # rad/s^2 the reference may brake with before a joint limit
    velocity_scale: float = 0.9      # fraction of the URDF velocity limit used


class DifferentialIK:
    """Integrates a joint reference ``q_ref`` that tracks Cartesian setpoints.

    ``qd = J# (v_d + K e) + (I - J# J) k_p (q_rest - q)`` with the damped
    pseudo-inverse ``J# = J^T (J J^T + lambda^2 I)^-1``; ``e`` stacks the position
    error and the orientation error ``log3(R_d R^T)``.
    """

    def __init__(self, arm: ArmModel, q_init, orientation=None, q_rest=None, gains: IKGains = None,
                 velocity_limit=None):
        """``velocity_limit`` (rad/s per joint): the speeds to stay within, below the URDF's (a data
        sheet's); ``velocity_scale`` of the lower of the two is used."""
        self.arm = arm
        self.gains = gains or IKGains()
        self.q_ref = np.array(q_init, float)
        self.qd_ref = np.zeros(arm.nq)
        self.qdd_ref = np.zeros(arm.nq)
        self.q_rest = self.q_ref.copy() if q_rest is None else np.array(q_rest, float)
        placement = arm.forward(self.q_ref)
        self.rotation_target = placement.rotation.copy() if orientation is None \
            else rotation_from_xyzw(orientation)
        self._twist = np.zeros(6)
        self._secondary = np.zeros(arm.nq)
        self.link_repulsion = None      # link_avoidance.LinkRepulsion: the links' null-space obstacle avoidance
        self.swivel = None              # swivel.SwivelSearch: the posture pulled to while a link is near
        limit = arm.velocity_limit if velocity_limit is None else np.minimum(arm.velocity_limit, velocity_limit)
        self.max_speed = self.gains.velocity_scale * limit
        self._inverse_vmax = 1.0 / self.max_speed
        self.jacobian = None  # the end-effector Jacobian at the q_ref the last step started from
        self._lower = arm.lower + self.gains.limit_margin
        self._upper = arm.upper - self.gains.limit_margin

    @property
    def bounds(self):
        """``(lower, upper)``: the joint positions the reference keeps within (the URDF's limits less
        ``limit_margin``)."""
        return self._lower, self._upper

    def reset(self, q):
        self.q_ref = np.array(q, float)
        self.qd_ref[:] = 0.0
        self.qdd_ref[:] = 0.0
        if self.swivel is not None:
            self.swivel.reset()
        # the links' repulsion of the last step: a placement runs without it, and must not keep pushing
        # the null space with what the scene before left there
        self._secondary[:] = 0.0

    def step(self, position, velocity, dt: float):
        """Advance the joint reference towards the Cartesian setpoint. Returns
        ``(q_ref, qd_ref, qdd_ref, limited)``; ``limited`` names the limits that acted."""
        g = self.gains
        posture, posture_gain = self.q_rest, g.posture_gain
        if self.swivel is not None and self.link_repulsion is not None:  # before the kinematics: it uses its own
            posture = self.swivel.posture(self.q_ref, self.q_rest, position, velocity, dt)
            if self.swivel.active:
                posture_gain = self.swivel.config.posture_gain
        placement, J = self.arm.placement_and_jacobian(self.q_ref)
        self.jacobian = J
        twist = self._twist
        twist[:3] = g.position_gain * (position - placement.translation) + velocity
        twist[3:] = g.orientation_gain * pin.log3(self.rotation_target @ placement.rotation.T)
        q, qd, qdd = np.empty(self.arm.nq), np.empty(self.arm.nq), np.empty(self.arm.nq)
        if self.link_repulsion is not None:
            self.link_repulsion.joint_velocity(self._secondary, J, self.qd_ref, dt)  # reads the kinematics above
        flags = damped_least_squares_step(J, twist, posture_gain, posture, g.damping, self._inverse_vmax,
                                          self.q_ref, self.qd_ref, self._lower, self._upper, dt, q, qd, qdd,
                                          self._secondary, g.limit_deceleration)
        self.q_ref, self.qd_ref, self.qdd_ref = q, qd, qdd
        return q, qd, qdd, _LIMIT_NAMES[flags]


_LIMIT_NAMES = ((), ("joint_velocity",), ("joint_position",), ("joint_velocity", "joint_position"))


@njit(cache=True)
def damped_least_squares_step(J, twist, posture_gain, q_rest, damping, inverse_vmax, q_ref, qd_ref, lower, upper,
                              dt, q_out, qd_out, qdd_out, secondary, limit_deceleration):
    """``qd = J# v + (I - J# J) z = z + J^T (J J^T + lambda^2 I)^-1 (v - J z)``
    with the null-space velocity ``z = k (q_rest - q) + secondary`` (the
    posture task plus, e.g., the links' obstacle repulsion): one 6 x 6 solve
    (LAPACK), no explicit pseudo-inverse or null-space projector. Then the
    joint velocity limit (uniform scaling) and the joint position limits: a
    joint's speed towards its limit is at most ``sqrt(2 a d)`` at ``d`` from it
    (braking at ``limit_deceleration`` ends at the limit), so the reference
    slows down before a limit instead of stopping in one tick -- a step the
    torque-limited tracking would overshoot (measured: 4 mrad past q3's
    limit, once in 193 random scenes).

    A joint held at that bound leaves the task to the others: its column is
    taken out of ``J``, its motion out of ``v``, and the rest solved again
    (the clamping loop of Baerlocher and Boulic 2004, "An inverse kinematics
    architecture enforcing an arbitrary number of strict priority levels"),
    one joint per pass, the one furthest past its bound, until none is. Cutting
    the held joint's speed alone leaves the others moving as if it still
    moved: with the elbow at its limit below a goal near the base, the arm's
    error then grew to 18 cm and the swinging wrist met the obstacle. Returns
    flags: 1 velocity limited, 2 position limited."""
    n = q_ref.shape[0]
    z = posture_gain * (q_rest - q_ref) + secondary
    # the speed each joint may move towards each limit this step
    up_room = np.empty(n)
    down_room = np.empty(n)
    for i in range(n):
        above, below = max(upper[i] - q_ref[i], 0.0), max(q_ref[i] - lower[i], 0.0)
        up_room[i] = min(np.sqrt(2.0 * limit_deceleration * above), above / dt)
        down_room[i] = min(np.sqrt(2.0 * limit_deceleration * below), below / dt)
    free_J = J.copy()
    v = twist.copy()
    held = np.zeros(n)          # the held joints' speeds
    is_held = np.zeros(n, np.bool_)
    qd = np.empty(n)
    flags = 0
    scale = 1.0
    for _ in range(n + 1):
        free_z = z.copy()
        for i in range(n):
            if is_held[i]:
                free_z[i] = 0.0
        A = free_J @ free_J.T
        for i in range(6):
            A[i, i] += damping
        x = np.linalg.solve(A, v - free_J @ free_z)
        qd[:] = free_z + free_J.T @ x + held
        ratio = 0.0
        for i in range(n):
            ratio = max(ratio, abs(qd[i]) * inverse_vmax[i])
        scale = 1.0 / ratio if ratio > 1.0 else 1.0
        worst, excess = -1, 0.0
        for i in range(n):
            if is_held[i]:
                continue
            speed = scale * qd[i]
            over = speed - up_room[i] if speed > 0.0 else -speed - down_room[i]
            if over > excess:
                worst, excess = i, over
        if worst < 0:
            break
        bound = up_room[worst] if qd[worst] > 0.0 else -down_room[worst]
        is_held[worst] = True
        held[worst] = bound
        for r in range(6):
            v[r] -= J[r, worst] * bound
            free_J[r, worst] = 0.0
        flags |= 2
    if scale < 1.0:
        flags |= 1
    for i in range(n):
        speed = scale * qd[i]
        target = q_ref[i] + dt * speed
        clipped = min(max(target, lower[i]), upper[i])
        if clipped != target:
            flags |= 2
            speed = (clipped - q_ref[i]) / dt
        q_out[i] = clipped
        qd_out[i] = speed
        qdd_out[i] = (speed - qd_ref[i]) / dt
    return flags
