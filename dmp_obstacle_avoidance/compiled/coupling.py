"""Compiled coupling term: the features of every obstacle (eq. 4.1, 5.1b-c)
times the weights of the model its shape is routed to (eq. 5.4a), summed.

The reference is ``FeatureBasis.evaluate`` + ``CouplingModel.raw`` /
``ShapeRoutedCoupling.raw`` in numpy; this is the same arithmetic per
obstacle and point, over the packed arrays of ``compiled.packing``:

* per model: ``model_options`` (int row ``MI_*``: grid sizes and feature
  options), ``model_scalars`` (``MF_*``: goal-distance scale, head-on axis),
  ``distance_decays`` (k), ``angle_decays`` (beta), ``phi3_decays`` (phi3_k),
  zero-padded rows, and ``model_weights`` (M, 3, R_max): the effective weights
  (weights / feature scale);
* per obstacle: ``obstacle_codes`` (int row ``(kind, model, n_surface)``),
  ``obstacle_rows`` (float row, ``compiled.geometry``'s ``OB_*``) and
  ``surface_points`` (O, S_max, 3).
"""
from __future__ import annotations

import math

from numba import njit

from dmp_obstacle_avoidance.compiled.geometry import OB_BOUND, OB_VELOCITY, closest_point, ray_point, signed_distance
from dmp_obstacle_avoidance.compiled.neural import MI_LAYERS, add_neural_term
from dmp_obstacle_avoidance.coupling.features import DEGENERATE

MI_NK, MI_NB, MI_NK3, MI_CENTER, MI_NEAREST, MI_CLOSEST, MI_NSURF, MI_RADIAL3, MI_SQUARED, \
    MI_PI_MINUS, MI_TAU_SCALED, MI_RELATIVE = range(12)
MI_WIDTH = 19    # and compiled.neural's MI_LAYERS, MI_SIZE0.. (a neural row has MI_LAYERS > 0)
MF_GOAL_SCALE, MF_AXIS = 0, 1
MF_WIDTH = 9     # and compiled.neural's MF_*



@njit(cache=True)
def unit_fallback(u, axis, out):
    """``common.vectors.orthogonal_unit`` for one vector."""
    un = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    den = max(un, 1e-300)
    uh0, uh1, uh2 = u[0] / den, u[1] / den, u[2] / den
    proj = uh0 * axis[0] + uh1 * axis[1] + uh2 * axis[2]
    b0, b1, b2 = axis[0] - proj * uh0, axis[1] - proj * uh1, axis[2] - proj * uh2
    bn = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if not bn > 1e-6:
        a0, a1, a2 = abs(uh0), abs(uh1), abs(uh2)
        i = 0
        if a1 < a0:
            i = 1
        if a2 < (a1 if i == 1 else a0):
            i = 2
        o0 = 1.0 if i == 0 else 0.0
        o1 = 1.0 if i == 1 else 0.0
        o2 = 1.0 if i == 2 else 0.0
        po = o0 * uh0 + o1 * uh1 + o2 * uh2
        b0, b1, b2 = o0 - po * uh0, o1 - po * uh1, o2 - po * uh2
    cn = max(math.sqrt(b0 * b0 + b1 * b1 + b2 * b2), 1e-300)
    out[0], out[1], out[2] = b0 / cn, b1 / cn, b2 / cn


@njit(cache=True)
def rotated_velocity(v, u, axis, out):
    """``R u`` (into ``out``) and ``theta`` of eq. 4.1b (``features.rotated_velocity``)."""
    vu = v[0] * u[0] + v[1] * u[1] + v[2] * u[2]
    vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    denom2 = vv * uu
    valid = denom2 > DEGENERATE * DEGENERATE
    c0 = v[1] * u[2] - v[2] * u[1]
    c1 = v[2] * u[0] - v[0] * u[2]
    c2 = v[0] * u[1] - v[1] * u[0]
    cross2 = c0 * c0 + c1 * c1 + c2 * c2
    theta = math.atan2(math.sqrt(cross2), vu) if valid else 0.0
    if valid and cross2 > 1e-8 * denom2:
        inv = 1.0 / math.sqrt(cross2)
        for j in range(3):
            out[j] = (u[j] * vu - v[j] * uu) * inv
    elif uu > DEGENERATE * DEGENERATE:
        unit_fallback(u, axis, out)
        s = math.sqrt(uu)
        for j in range(3):
            out[j] = out[j] * s
    else:
        out[0], out[1], out[2] = 0.0, 0.0, 0.0
    return theta


@njit(cache=True, inline="always")
def _distance_term(squared, d, k):
    return math.exp((d * d) * -k) if squared else math.exp(d * -k)


@njit(cache=True)
def influence_weight(row, y, radius, band):
    """Smooth cull: 1 within ``radius - band`` of the bounding sphere, 0 beyond
    ``radius``, a cubic smoothstep between (``radius`` 0 = no culling)."""
    if radius <= 0.0:
        return 1.0
    d = math.sqrt((y[0] - row[0]) ** 2 + (y[1] - row[1]) ** 2 + (y[2] - row[2]) ** 2) - row[OB_BOUND]
    if d >= radius:
        return 0.0
    inner = radius - band
    if d <= inner:
        return 1.0
    s = (radius - d) / band
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def add_obstacle_features(m, model_options, model_scalars, distance_decays, angle_decays, phi3_decays, kind, row,
                          surface, n_surface,
                          y, yd, goal, has_goal, tau, weight, phi, scratch):
    """Add one obstacle's features, times ``weight``, to ``phi`` ((F, 3) flat)."""
    nk, nb, nk3 = model_options[m, MI_NK], model_options[m, MI_NB], model_options[m, MI_NK3]
    axis = model_scalars[m, MF_AXIS:MF_AXIS + 3]
    squared = model_options[m, MI_SQUARED] == 1
    u = scratch[0:3]
    v = scratch[3:6]
    p = scratch[6:9]
    ru = scratch[9:12]
    ru0 = scratch[12:15]
    for j in range(3):
        u[j] = yd[j] - row[OB_VELOCITY + j] if model_options[m, MI_RELATIVE] == 1 else yd[j]
        if model_options[m, MI_TAU_SCALED] == 1:
            u[j] = u[j] * tau
    w = weight
    scale = model_scalars[m, MF_GOAL_SCALE]
    if has_goal and scale > 0.0:
        dg = max(signed_distance(kind, row, goal), 0.0)
        w = (1.0 - math.exp(-(dg / scale) ** 2)) * weight
    n_points = model_options[m, MI_CENTER] + model_options[m, MI_NEAREST] + n_surface
    grid = nk * nb
    d0 = 0.0
    for point in range(n_points):
        if model_options[m, MI_CENTER] == 1 and point == 0:
            for j in range(3):
                p[j] = row[j]
        elif model_options[m, MI_NEAREST] == 1 and point == model_options[m, MI_CENTER]:
            if model_options[m, MI_CLOSEST] == 1:
                closest_point(kind, row, y, p)
            else:
                ray_point(kind, row, y, p)
        else:
            s = point - model_options[m, MI_CENTER] - model_options[m, MI_NEAREST]
            for j in range(3):
                p[j] = surface[s, j]
        for j in range(3):
            v[j] = p[j] - y[j]
        theta = rotated_velocity(v, u, axis, ru)
        d = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if point == 0 and model_options[m, MI_CENTER] == 1:
            d0 = d
            for j in range(3):
                ru0[j] = ru[j]
        base = point * grid
        for ki in range(nk):
            radial = _distance_term(squared, d, distance_decays[m, ki]) * w
            for bi in range(nb):
                angular = theta * math.exp(theta * -angle_decays[m, bi])
                if model_options[m, MI_PI_MINUS] == 1:
                    angular = angular * (math.pi - theta)
                g = radial * angular
                f = 3 * (base + ki * nb + bi)
                for j in range(3):
                    phi[f + j] += g * ru[j]
    if nk3 > 0:
        direction = ru0
        if model_options[m, MI_CENTER] == 0:
            for j in range(3):
                v[j] = row[j] - y[j]
            d0 = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            if model_options[m, MI_RADIAL3] == 0:
                rotated_velocity(v, u, axis, ru0)
        else:
            for j in range(3):
                v[j] = row[j] - y[j]
        if model_options[m, MI_RADIAL3] == 1:
            direction = p
            if d0 > DEGENERATE:
                den = max(d0, DEGENERATE)
                for j in range(3):
                    direction[j] = -v[j] / den
            else:
                for j in range(3):
                    direction[j] = axis[j]
        first = n_points * grid
        for ki in range(nk3):
            field = _distance_term(squared, d0, phi3_decays[m, ki]) * w
            f = 3 * (first + ki)
            for j in range(3):
                phi[f + j] += field * direction[j]


@njit(cache=True)
def coupling_raw(model_options, model_scalars, distance_decays, angle_decays, phi3_decays, model_weights,
                 network, activations, obstacle_codes, obstacle_rows, surface_points, n_obs, y, yd, goal, has_goal,
                 tau, influence_radius, influence_band, phi, scratch, out):
    """``sum_m W_m phi_m(obstacles routed to m)`` into ``out`` (3,); a neural row
    (``MI_LAYERS > 0``) adds ``compiled.neural.add_neural_term`` per obstacle instead."""
    out[0], out[1], out[2] = 0.0, 0.0, 0.0
    n_models = model_options.shape[0]
    for m in range(n_models):
        if model_options[m, MI_LAYERS] > 0:
            for i in range(n_obs):
                if obstacle_codes[i, 1] != m:
                    continue
                weight = influence_weight(obstacle_rows[i], y, influence_radius, influence_band)
                if weight != 0.0:
                    add_neural_term(m, model_options, model_scalars, network, obstacle_codes[i, 0], obstacle_rows[i],
                                    y, yd, goal, has_goal, tau, model_options[m, MI_RELATIVE] == 1, weight,
                                    activations, scratch, out)
            continue
        used = False
        phi[:] = 0.0
        for i in range(n_obs):
            if obstacle_codes[i, 1] != m:
                continue
            weight = influence_weight(obstacle_rows[i], y, influence_radius, influence_band)
            if weight == 0.0:
                continue
            used = True
            add_obstacle_features(m, model_options, model_scalars, distance_decays, angle_decays, phi3_decays,
                                  obstacle_codes[i, 0], obstacle_rows[i], surface_points[i], obstacle_codes[i, 2],
                                  y, yd, goal, has_goal, tau, weight, phi, scratch)
        if not used:
            continue
        W = model_weights[m]
        n_reg = W.shape[1]
        for a in range(3):
            acc = 0.0
            for r in range(n_reg):
                acc += W[a, r] * phi[r]
            out[a] += acc
