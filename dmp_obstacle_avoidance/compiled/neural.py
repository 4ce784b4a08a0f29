"""Compiled neural coupling term: ``coupling.neural.NeuralCouplingModel.raw``
for one obstacle, inside the control tick.

A model row's network is packed flat (``compiled.packing``): ``network``
(M, P) holds, per layer, the weights (inputs x outputs, row-major) then the
biases, after the input mean and scale; ``model_options`` gives the layer
count (``MI_LAYERS``) and sizes (``MI_SIZE0`` on: the inputs, each hidden
layer, the outputs) and ``model_scalars`` the structure's constants
(``MF_INFLUENCE``, ``MF_CURVATURE_MAX``, ``MF_GOAL_SCALE``, ``MF_UP``).
``activations`` (2, H_max) is the scratch of the forward pass, ``scratch``
(>= 15) holds the frame.
"""
from __future__ import annotations

import math

from numba import njit

from dmp_obstacle_avoidance.compiled.geometry import OB_VELOCITY, closest_point, signed_distance, support
from dmp_obstacle_avoidance.coupling.neural import N_INPUTS, REST_SPEED, VERTICAL_MOTION

MI_LAYERS = 12   # model_options columns after the linear basis's (compiled.coupling.MI_*)
MI_SIZE0 = 13
MAX_LAYERS = 5   # weight layers: 4 hidden + the output
MF_INFLUENCE, MF_CURVATURE_MAX, MF_UP = 4, 5, 6   # model_scalars columns (MF_GOAL_SCALE is shared)


@njit(cache=True)
def _frame(u, up, x, y, z):
    """``local_frames`` for one velocity; returns the speed."""
    speed = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    s = max(speed, REST_SPEED)
    for j in range(3):
        x[j] = u[j] / s
    p = x[0] * up[0] + x[1] * up[1] + x[2] * up[2]
    for j in range(3):
        z[j] = up[j] - p * x[j]
    zn = math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    if zn < VERTICAL_MOTION:
        s0, s1 = (1.0, 0.0) if abs(up[0]) < 0.9 else (0.0, 1.0)
        p = x[0] * s0 + x[1] * s1
        z[0], z[1], z[2] = s0 - p * x[0], s1 - p * x[1], -p * x[2]
        zn = math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    zn = max(zn, 1e-12)
    for j in range(3):
        z[j] = z[j] / zn
    y[0] = z[1] * x[2] - z[2] * x[1]
    y[1] = z[2] * x[0] - z[0] * x[2]
    y[2] = z[0] * x[1] - z[1] * x[0]
    return speed


@njit(cache=True)
def add_neural_term(m, model_options, model_scalars, network, kind, row, y, yd, goal, has_goal, tau, relative,
                    weight, activations, scratch, out):
    """Add one obstacle's term, times ``weight``, to ``out`` (3,)."""
    x = scratch[0:3]
    fy = scratch[3:6]
    fz = scratch[6:9]
    v = scratch[9:12]
    up = model_scalars[m, MF_UP:MF_UP + 3]
    for j in range(3):
        v[j] = yd[j] - row[OB_VELOCITY + j] if relative else yd[j]
    speed = _frame(v, up, x, fy, fz)
    if not speed > REST_SPEED:
        return
    d = signed_distance(kind, row, y)
    influence = model_scalars[m, MF_INFLUENCE]
    s = min(max(1.0 - d / influence, 0.0), 1.0)
    f = s * s * (3.0 - 2.0 * s)
    if f == 0.0:
        return
    w_goal = 1.0
    scale = model_scalars[m, 0]
    if has_goal and scale > 0.0:
        dg = max(signed_distance(kind, row, goal), 0.0)
        w_goal = 1.0 - math.exp(-(dg / scale) ** 2)
    phase_speed = tau * speed
    factor = phase_speed * phase_speed * w_goal * f * weight
    if factor == 0.0:
        return
    a = activations[0]
    nearest = scratch[12:15]
    closest_point(kind, row, y, nearest)
    for i in range(3):
        axis = scratch[3 * i:3 * i + 3]
        a[i] = (row[0] - y[0]) * axis[0] + (row[1] - y[1]) * axis[1] + (row[2] - y[2]) * axis[2]
        a[3 + i] = (nearest[0] - y[0]) * axis[0] + (nearest[1] - y[1]) * axis[1] + (nearest[2] - y[2]) * axis[2]
        a[7 + i] = support(kind, row, axis)
        if has_goal:
            a[10 + i] = (goal[0] - y[0]) * axis[0] + (goal[1] - y[1]) * axis[1] + (goal[2] - y[2]) * axis[2]
        else:
            a[10 + i] = 0.0
    a[6] = d
    a[13] = phase_speed
    params = network[m]
    for i in range(N_INPUTS):
        a[i] = (a[i] - params[i]) / params[N_INPUTS + i]
    offset = 2 * N_INPUTS
    n_layers = model_options[m, MI_LAYERS]
    src, dst = 0, 1
    for layer in range(n_layers):
        n_in = model_options[m, MI_SIZE0 + layer]
        n_out = model_options[m, MI_SIZE0 + layer + 1]
        inp = activations[src]
        res = activations[dst]
        bias = offset + n_in * n_out
        for o in range(n_out):
            acc = params[bias + o]
            for i in range(n_in):
                acc += inp[i] * params[offset + i * n_out + o]
            res[o] = math.tanh(acc) if layer < n_layers - 1 else acc
        offset = bias + n_out
        src, dst = dst, src
    result = activations[src]
    bound = model_scalars[m, MF_CURVATURE_MAX]
    k0 = min(max(result[0], -bound), bound)
    k1 = min(max(result[1], -bound), bound)
    k2 = min(max(result[2], -bound), bound)
    for j in range(3):
        out[j] += factor * (k0 * fy[j] + k1 * fz[j] + k2 * x[j])
