"""The controller's moving tick, two implementations behind one table.

``moving_step`` is the numpy reference: readable, any coupling callable.
``compiled_step`` runs the same tick as one numba kernel over packed arrays
(``compiled.tick.moving_tick`` through ``compiled.runner.CompiledTick``); a
test holds the two equal at 1e-12 (``test/test_compiled.py``).
``ControllerConfig.backend`` picks one from ``MOVING_STEP``.
"""
from __future__ import annotations

import math

import numpy as np

from dmp_obstacle_avoidance.common.limits import SPEED_LIMIT_GAIN, LimitFlag
from dmp_obstacle_avoidance.control.barrier import BarrierConfig, filter_acceleration, link_conditions
from dmp_obstacle_avoidance.dmp.temporal_coupling import slowed_time_scale

_NONFINITE = int(LimitFlag.NONFINITE)


def influence_weights(obstacles, y, radius: float, band: float) -> np.ndarray:
    """Per obstacle: 1 within ``radius - band`` of its bounding sphere, 0 beyond
    ``radius``, a cubic smoothstep between (``compiled.coupling.influence_weight``)."""
    n = len(obstacles)
    if radius <= 0.0:
        return np.ones(n)
    out = np.empty(n)
    for i, ob in enumerate(obstacles):
        d = math.sqrt(float(((y - ob.center) ** 2).sum())) - ob.bounding_radius
        if d >= radius:
            out[i] = 0.0
        elif d <= radius - band:
            out[i] = 1.0
        else:
            s = (radius - d) / band
            out[i] = s * s * (3.0 - 2.0 * s)
    return out


def moving_step(controller, dt: float) -> int:
    """The reference moving tick of ``controller`` (a ``ReactiveController`` in mode moving):
    the coupling term of the considered obstacles (eq. 5.1b / 5.4a) through its safety
    filter, one DMP step (eq. 3.1-3.3), then the jerk, acceleration, barrier, speed and
    workspace limits; returns ``LimitFlag`` bits. ``compiled.tick.moving_tick`` is the same
    step in one numba kernel."""
    c = controller.config
    state = controller.state
    layout = controller.obstacle_layout()
    obstacles = controller.obstacles()
    coupled = obstacles[:layout.coupling_rows]
    flags = 0
    coupling = np.zeros(3)
    if coupled:
        if c.feature_source == "measured":
            y, yd = controller.measured_position, controller.measured_velocity
        else:
            y, yd = state.y, state.yd
        weights = influence_weights(coupled, y, c.influence_radius, c.influence_band)
        near = np.flatnonzero(weights > 0.0)
        nearby = [coupled[i] for i in near]
        if not hasattr(controller.coupling, "raw"):
            # any callable C_t(t, y, yd, obstacles, goal, tau), e.g. a user's own term:
            # the numpy tick only, with the obstacles inside the influence radius
            if nearby:
                coupling = np.asarray(controller.coupling(state.t, y, yd, nearby, goal=state.goal_target,
                                                          tau=state.tau), float)
        else:
            raw = controller.coupling.raw(y, yd, nearby, goal=state.goal_target, tau=state.tau,
                                          weights=weights[near]) if nearby else coupling
            coupling, safety_flags = controller.coupling.safety.apply(raw, np.asarray(yd, float))
            flags |= safety_flags
    y_measured = controller.measured_position if c.phase_stop_gain > 0 else None
    previous_velocity, previous_acceleration = controller.velocity, controller.acceleration
    controller.dmp.step(state, dt, coupling, y_measured=y_measured, alpha_phase=c.phase_stop_gain)
    # The limits act on the DMP state itself, so it continues from where the setpoint really is:
    # jerk, then acceleration, then the collision barrier (within the acceleration limit), then speed
    # (approached smoothly, then clipped).
    velocity = state.yd
    acceleration = (velocity - previous_velocity) / dt
    if c.max_jerk > 0.0:
        change = acceleration - previous_acceleration
        size, allowed = float(np.sqrt(change @ change)), c.max_jerk * dt
        if size > allowed:
            acceleration = previous_acceleration + change * (allowed / size)
            flags |= LimitFlag.JERK
    a_norm = float(np.sqrt(acceleration @ acceleration))
    if a_norm > c.max_acceleration:
        acceleration = acceleration * (c.max_acceleration / a_norm)
        flags |= LimitFlag.ACCELERATION
    correction = 0.0
    barrier_objects = controller.obstacle_set.barrier_objects
    link_rows = controller.current_barrier_rows()
    if c.barrier and (barrier_objects or len(link_rows)):
        nominal = acceleration
        config = barrier_config(c)
        links = link_conditions(link_rows, layout.considered, controller.position, previous_velocity, config,
                                goal=state.goal_target)
        acceleration, barrier_flags, braked = filter_acceleration(acceleration, controller.position,
                                                                  previous_velocity, barrier_objects, config,
                                                                  c.max_acceleration, goal=state.goal_target,
                                                                  curvature_rows=layout.curvature_rows, links=links)
        controller.record_brake(braked)
        flags |= barrier_flags
        if barrier_flags & LimitFlag.BARRIER:
            change = acceleration - nominal
            correction = float(np.sqrt(change @ change))
    state.time_scale = slowed_time_scale(state.time_scale, correction, c.barrier_slowdown,
                                         c.barrier_slowdown_correction, c.barrier_slowdown_return, dt)
    speed = float(np.sqrt(previous_velocity @ previous_velocity))
    if speed > 0.0:  # approach the speed limit smoothly (SPEED_LIMIT_GAIN), then clip what is left
        along = float(acceleration @ previous_velocity) / speed
        bound = SPEED_LIMIT_GAIN * (c.max_velocity - speed)
        if along > bound:
            acceleration = acceleration - ((along - bound) / speed) * previous_velocity
            flags |= LimitFlag.VELOCITY
    velocity = previous_velocity + acceleration * dt
    v_norm = float(np.sqrt(velocity @ velocity))
    if v_norm > c.max_velocity:
        velocity = velocity * (c.max_velocity / v_norm)
        acceleration = (velocity - previous_velocity) / dt
        flags |= LimitFlag.VELOCITY
    controller.position = controller.position + velocity * dt
    controller.velocity, controller.acceleration = velocity, acceleration
    flags |= controller.apply_limits()
    controller.last_coupling = coupling
    if flags & _NONFINITE:
        return flags
    state.y, state.yd = controller.position.copy(), controller.velocity.copy()
    state.ydd = controller.acceleration.copy()
    if state.t > state.tau and float(np.linalg.norm(controller.position - state.goal_target)) < c.goal_tolerance \
            and v_norm < c.settle_speed:
        flags |= LimitFlag.GOAL_REACHED
    return flags


def barrier_config(c) -> BarrierConfig:
    """The barrier's settings of a ``ControllerConfig``."""
    return BarrierConfig(enabled=c.barrier, margin=c.barrier_margin, k0=c.barrier_k0, k1=c.barrier_k1,
                         slide=c.barrier_slide, over_the_top=c.barrier_over_the_top, curvature=c.barrier_curvature,
                         goal_margin=c.barrier_goal_margin,
                         goal_radius=c.barrier_goal_radius, joint_limit_margin=c.joint_limit_margin,
                         emergency_gain=c.barrier_emergency_gain,
                         emergency_acceleration=c.barrier_emergency_acceleration)


def compiled_step(controller, dt: float) -> int:
    """``moving_step`` through the numba kernel (the controller builds its runner on first use)."""
    return controller.compiled_tick().step(controller, dt)


#: The moving tick's implementations; ``ControllerConfig.backend`` picks one.
MOVING_STEP = {"numpy": moving_step, "compiled": compiled_step}
