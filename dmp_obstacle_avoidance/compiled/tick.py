"""The compiled moving tick: coupling term, its safety filter, the DMP step
(eq. 3.1-3.2) and the setpoint limits, in one ``@njit`` call.

``control.moving_step.moving_step`` is the numpy implementation of the same
tick, the reference; the two are held equal by ``test/test_compiled.py``. Arrays (all float64 unless noted):

* ``state`` (``ST_*``): the DMP state, updated in place;
* ``setpoint`` (9): position, velocity, acceleration, updated in place;
* ``measured`` (6): measured position and velocity;
* ``cfg`` (``CF_*``): dt and the controller limits;
* ``dmp_w`` (D, N), ``dmp_c`` (N), ``dmp_h`` (N), ``dmp_p`` (``DP_*``);
* the packed coupling models and obstacles of ``compiled.coupling``; the
  collision barrier of ``compiled.barrier`` (``control.barrier``) on the obstacles;
* the links' rows and the joint-limit rows (``compiled.links``: ``link_rows`` (L, ``LR_WIDTH``), the
  obstacles they refer to, ``link_kinds`` / ``link_obstacles``) and their scratch
  (``link_normals`` (L, 3), ``link_bounds`` (L), ``link_capsules`` (L) int, ``link_stiff`` (L) int);
  ``braked[0]`` is set to the capsule the tick braked for (-1: none).

Returns the limit flags (``limits.LimitFlag`` bits).
"""
from __future__ import annotations

import math

from numba import njit

from dmp_obstacle_avoidance.common.barrier_margin import link_margin
from dmp_obstacle_avoidance.common.limits import SPEED_LIMIT_GAIN, LimitFlag
from dmp_obstacle_avoidance.compiled.barrier import F_BARRIER, barrier_filter
from dmp_obstacle_avoidance.compiled.coupling import coupling_raw
from dmp_obstacle_avoidance.compiled.links import link_conditions
from dmp_obstacle_avoidance.dmp.temporal_coupling import slowed_time_scale

ST_Y, ST_YD, ST_YDD, ST_GOAL, ST_GOAL_TARGET, ST_Y0 = 0, 3, 6, 9, 12, 15
ST_X, ST_T, ST_TAU = 18, 19, 20
ST_TIME_SCALE = 21  # DMPState.time_scale: the DMP integrates with tau * this
ST_WIDTH = 22

DP_ALPHA_Z, DP_BETA_Z, DP_ALPHA_X, DP_ALPHA_GOAL, DP_AMPLITUDE, DP_SUBSTEPS = range(6)
DP_WIDTH = 6

CF_DT, CF_MAX_VELOCITY, CF_MAX_ACCELERATION, CF_COUPLING_MAX, CF_PROJECT, CF_MEASURED_FEATURES, \
    CF_PHASE_GAIN, CF_INFLUENCE_RADIUS, CF_INFLUENCE_BAND, CF_GOAL_TOLERANCE, CF_SETTLE_SPEED = range(11)
CF_WORKSPACE_MIN, CF_WORKSPACE_MAX = 11, 14
CF_MAX_JERK, CF_BARRIER, CF_BARRIER_MARGIN, CF_BARRIER_K0, CF_BARRIER_K1, CF_BARRIER_ACTIVATION, \
    CF_BARRIER_SLIDE = range(17, 24)
CF_COUPLING_OBSTACLES = 24  # the first this many obstacles are the coupling's
CF_BARRIER_FIRST = 25       # the barrier's are the obstacles from this one on
CF_BARRIER_CURVATURE = 26   # the first this many barrier rows keep the curvature term of h''
CF_BARRIER_SLOWDOWN, CF_BARRIER_SLOWDOWN_RETURN, CF_BARRIER_SLOWDOWN_CORRECTION = 27, 28, 29
CF_BARRIER_GOAL_MARGIN, CF_BARRIER_GOAL_RADIUS = 30, 31
CF_JOINT_LIMIT_MARGIN = 32  # rad the joint-limit rows keep inside each limit
CF_BARRIER_OVER_THE_TOP = 33  # the slide's weight of the way over the top (control.barrier.escape_tangent)
CF_BARRIER_EMERGENCY_GAIN = 34  # the stiff bound's pole (common.barrier_bound); 0 = off
CF_BARRIER_EMERGENCY_ACCELERATION = 35  # the limit while a stiff bound is in force
CF_WIDTH = 36

# LimitFlag's bits as plain ints: numba compiles a module global in as a constant
F_ACCELERATION, F_VELOCITY, F_WORKSPACE, F_NONFINITE = (int(LimitFlag.ACCELERATION), int(LimitFlag.VELOCITY),
                                                        int(LimitFlag.WORKSPACE), int(LimitFlag.NONFINITE))
F_COUPLING_CLAMP, F_COUPLING_NONFINITE = int(LimitFlag.COUPLING_CLAMP), int(LimitFlag.COUPLING_NONFINITE)
F_GOAL_REACHED, F_JERK = int(LimitFlag.GOAL_REACHED), int(LimitFlag.JERK)

#: ``dmp.temporal_coupling.slowed_time_scale``, compiled: one definition for both ticks
time_scale_step = njit(cache=True)(slowed_time_scale)
#: ``common.barrier_margin.link_margin``, compiled: one definition for both ticks
link_margin_step = njit(cache=True)(link_margin)


@njit(cache=True)
def dmp_step(dmp_w, dmp_c, dmp_h, dmp_p, state, dt, coupling, phase_gain, y_measured, psi):
    """``DMP.step`` on the packed state (eq. 3.1-3.3, phase stopping eq. 3.2)."""
    n_sub = int(dmp_p[DP_SUBSTEPS])
    h = dt / n_sub
    tau = state[ST_TAU] * state[ST_TIME_SCALE]
    az, bz, ax, ag = dmp_p[DP_ALPHA_Z], dmp_p[DP_BETA_Z], dmp_p[DP_ALPHA_X], dmp_p[DP_ALPHA_GOAL]
    n_dims, n_basis = dmp_w.shape
    for _ in range(n_sub):
        x = state[ST_X]
        total = 0.0
        for i in range(n_basis):
            e = x - dmp_c[i]
            psi[i] = math.exp((e * e) * -dmp_h[i])
            total += psi[i]
        gain = x / total if total > 1e-300 else 0.0
        err2 = 0.0
        for d in range(n_dims):
            f = 0.0
            for i in range(n_basis):
                f += dmp_w[d, i] * psi[i]
            f *= gain
            if dmp_p[DP_AMPLITUDE] != 0.0:
                f *= state[ST_GOAL + d] - state[ST_Y0 + d]
            z = tau * state[ST_YD + d]
            zd = az * (bz * (state[ST_GOAL + d] - state[ST_Y + d]) - z) + f
            zd += coupling[d]
            zd /= tau
            z = z + h * zd
            state[ST_YDD + d] = zd / tau
            state[ST_YD + d] = z / tau
            state[ST_Y + d] = state[ST_Y + d] + h * state[ST_YD + d]
            if phase_gain > 0.0:
                e = y_measured[d] - state[ST_Y + d]
                err2 += e * e
        slow = 1.0 / (1.0 + phase_gain * err2) if phase_gain > 0.0 else 1.0
        state[ST_X] = x * math.exp(-ax * slow * h / tau)
        if ag > 0.0:
            for d in range(n_dims):
                state[ST_GOAL + d] = state[ST_GOAL + d] + (h * ag / tau) * (
                    state[ST_GOAL_TARGET + d] - state[ST_GOAL + d])
        state[ST_T] += h


@njit(cache=True)
def safety_filter(c, yd, max_norm, project):
    """``CouplingSafety.apply``: non-finite -> 0, optional projection orthogonal
    to ``ydot`` (ch. 6), clamp of ``|C_t|``. Returns flags."""
    flags = 0
    for j in range(3):
        if not math.isfinite(c[j]):
            c[j] = 0.0
            flags |= F_COUPLING_NONFINITE
    if project:
        speed2 = yd[0] * yd[0] + yd[1] * yd[1] + yd[2] * yd[2]
        if speed2 > 1e-18:
            k = (c[0] * yd[0] + c[1] * yd[1] + c[2] * yd[2]) / speed2
            for j in range(3):
                c[j] = c[j] - k * yd[j]
    if max_norm > 0.0:
        norm = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        if norm > max_norm:
            for j in range(3):
                c[j] = c[j] * (max_norm / norm)
            flags |= F_COUPLING_CLAMP
    return flags


@njit(cache=True)
def moving_tick(dmp_w, dmp_c, dmp_h, dmp_p, state, setpoint, measured, cfg,
                model_options, model_scalars, distance_decays, angle_decays, phi3_decays, model_weights, network,
                activations, obstacle_codes, obstacle_rows, surface_points, n_obs, coupling, phi, scratch, psi,
                link_rows, n_links, link_kinds, link_obstacles, link_normals, link_bounds, link_capsules, link_points,
                link_of_row, link_stiff, braked):
    dt = cfg[CF_DT]
    flags = 0
    if cfg[CF_MEASURED_FEATURES] != 0.0:
        y = measured[0:3]
        yd = measured[3:6]
    else:
        y = state[ST_Y:ST_Y + 3]
        yd = state[ST_YD:ST_YD + 3]
    coupling[:] = 0.0
    n_coupled = min(n_obs, int(cfg[CF_COUPLING_OBSTACLES]))
    if n_coupled > 0:
        coupling_raw(model_options, model_scalars, distance_decays, angle_decays, phi3_decays, model_weights,
                     network, activations, obstacle_codes, obstacle_rows, surface_points, n_coupled, y, yd,
                     state[ST_GOAL_TARGET:ST_GOAL_TARGET + 3], True, state[ST_TAU],
                     cfg[CF_INFLUENCE_RADIUS], cfg[CF_INFLUENCE_BAND], phi, scratch, coupling)
        flags |= safety_filter(coupling, yd, cfg[CF_COUPLING_MAX], cfg[CF_PROJECT] != 0.0)
    dmp_step(dmp_w, dmp_c, dmp_h, dmp_p, state, dt, coupling, cfg[CF_PHASE_GAIN], measured[0:3], psi)

    # The limits act on the DMP state itself, so it continues from where the setpoint really is:
    # jerk, then acceleration, then the collision barrier (within the acceleration limit), then speed
    # (approached smoothly, then clipped).
    acc = scratch[0:3]
    vel = scratch[3:6]
    for j in range(3):
        acc[j] = (state[ST_YD + j] - setpoint[3 + j]) / dt
    max_jerk = cfg[CF_MAX_JERK]
    if max_jerk > 0.0:
        c2 = 0.0
        for j in range(3):
            c2 += (acc[j] - setpoint[6 + j]) ** 2
        size, allowed = math.sqrt(c2), max_jerk * dt
        if size > allowed:
            for j in range(3):
                acc[j] = setpoint[6 + j] + (acc[j] - setpoint[6 + j]) * (allowed / size)
            flags |= F_JERK
    a_norm = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
    max_acc = cfg[CF_MAX_ACCELERATION]
    if a_norm > max_acc:
        for j in range(3):
            acc[j] = acc[j] * (max_acc / a_norm)
        flags |= F_ACCELERATION
    first = min(n_obs, int(cfg[CF_BARRIER_FIRST]))
    correction = 0.0
    braked[0] = -1
    if cfg[CF_BARRIER] != 0.0 and (n_obs > first or n_links > 0):
        nominal = scratch[6:9]
        nominal[:] = acc
        goal = state[ST_GOAL_TARGET:ST_GOAL_TARGET + 3]
        goal_distance = math.sqrt((setpoint[0] - goal[0]) ** 2 + (setpoint[1] - goal[1]) ** 2
                                  + (setpoint[2] - goal[2]) ** 2)
        margin = link_margin_step(cfg[CF_BARRIER_MARGIN], cfg[CF_BARRIER_GOAL_MARGIN], cfg[CF_BARRIER_GOAL_RADIUS],
                                  goal_distance)
        m_links = link_conditions(link_rows, n_links, link_kinds, link_obstacles, setpoint[0:3], setpoint[3:6],
                                  margin, cfg[CF_JOINT_LIMIT_MARGIN], cfg[CF_BARRIER_K0], cfg[CF_BARRIER_K1],
                                  cfg[CF_BARRIER_EMERGENCY_GAIN], cfg[CF_BARRIER_ACTIVATION], link_normals,
                                  link_bounds, link_capsules, link_points, link_of_row, link_stiff, 0)
        barrier_flags = barrier_filter(acc, setpoint[0:3], setpoint[3:6], state[ST_GOAL_TARGET:ST_GOAL_TARGET + 3],
                                obstacle_codes[first:], obstacle_rows[first:], n_obs - first, cfg[CF_BARRIER_MARGIN],
                                cfg[CF_BARRIER_K0],
                                cfg[CF_BARRIER_K1], cfg[CF_BARRIER_SLIDE], cfg[CF_BARRIER_OVER_THE_TOP],
                                int(cfg[CF_BARRIER_CURVATURE]),
                                cfg[CF_BARRIER_ACTIVATION], max_acc, link_normals, link_bounds, m_links, braked,
                                link_points, link_obstacles, link_of_row, cfg[CF_BARRIER_EMERGENCY_GAIN],
                                cfg[CF_BARRIER_EMERGENCY_ACCELERATION], link_stiff)
        if braked[0] >= 0:
            braked[0] = link_capsules[braked[0]]
        flags |= barrier_flags
        if barrier_flags & F_BARRIER:
            correction = math.sqrt((acc[0] - nominal[0]) ** 2 + (acc[1] - nominal[1]) ** 2
                                   + (acc[2] - nominal[2]) ** 2)
    state[ST_TIME_SCALE] = time_scale_step(state[ST_TIME_SCALE], correction, cfg[CF_BARRIER_SLOWDOWN],
                                           cfg[CF_BARRIER_SLOWDOWN_CORRECTION], cfg[CF_BARRIER_SLOWDOWN_RETURN], dt)
    max_vel = cfg[CF_MAX_VELOCITY]
    speed = math.sqrt(setpoint[3] * setpoint[3] + setpoint[4] * setpoint[4] + setpoint[5] * setpoint[5])
    if speed > 0.0:  # approach the speed limit smoothly (SPEED_LIMIT_GAIN), then clip what is left
        along = (acc[0] * setpoint[3] + acc[1] * setpoint[4] + acc[2] * setpoint[5]) / speed
        bound = SPEED_LIMIT_GAIN * (max_vel - speed)
        if along > bound:
            for j in range(3):
                acc[j] = acc[j] - ((along - bound) / speed) * setpoint[3 + j]
            flags |= F_VELOCITY
    for j in range(3):
        vel[j] = setpoint[3 + j] + acc[j] * dt
    v_norm = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
    if v_norm > max_vel:
        for j in range(3):
            vel[j] = vel[j] * (max_vel / v_norm)
            acc[j] = (vel[j] - setpoint[3 + j]) / dt
        flags |= F_VELOCITY
    for j in range(3):
        setpoint[j] = setpoint[j] + vel[j] * dt
        setpoint[3 + j] = vel[j]
        setpoint[6 + j] = acc[j]
    flags |= workspace_limit(setpoint, cfg)
    finite = True
    for j in range(9):
        if not math.isfinite(setpoint[j]):
            finite = False
    if not finite:
        return flags | F_NONFINITE
    for j in range(3):
        state[ST_Y + j] = setpoint[j]
        state[ST_YD + j] = setpoint[3 + j]
        state[ST_YDD + j] = setpoint[6 + j]
    g2 = 0.0
    for j in range(3):
        g2 += (setpoint[j] - state[ST_GOAL_TARGET + j]) ** 2
    if state[ST_T] > state[ST_TAU] and math.sqrt(g2) < cfg[CF_GOAL_TOLERANCE] and v_norm < cfg[CF_SETTLE_SPEED]:
        flags |= F_GOAL_REACHED
    return flags


@njit(cache=True)
def workspace_limit(setpoint, cfg):
    """Clip the position into the workspace box; stop the motion outward."""
    flags = 0
    for j in range(3):
        lo, hi = cfg[CF_WORKSPACE_MIN + j], cfg[CF_WORKSPACE_MAX + j]
        p = setpoint[j]
        if p < lo or p > hi:
            setpoint[j] = min(max(p, lo), hi)
            setpoint[3 + j] = 0.0
            setpoint[6 + j] = 0.0
            flags = F_WORKSPACE
    return flags
