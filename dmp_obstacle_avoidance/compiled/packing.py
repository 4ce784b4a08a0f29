"""Packing the controller's objects into the flat arrays the kernel reads.

Rebuilt only when the obstacle set, the coupling or a parameter changes; a
tick only writes dt and the state. Couplings that are not linear feature
models or neural ones (``CouplingModel``, ``NeuralCouplingModel``, and
``ShapeRoutedCoupling`` over them) cannot be packed:
``pack_coupling`` returns ``None`` and the controller uses the numpy tick.
"""
from __future__ import annotations

import numpy as np

from dmp_obstacle_avoidance.compiled.coupling import (MF_AXIS, MF_GOAL_SCALE, MF_WIDTH, MI_CENTER, MI_CLOSEST, MI_NB,
                                                      MI_NEAREST, MI_NK, MI_NK3, MI_NSURF, MI_PI_MINUS, MI_RADIAL3,
                                                      MI_RELATIVE, MI_SQUARED, MI_TAU_SCALED, MI_WIDTH)
from dmp_obstacle_avoidance.compiled.geometry import (KIND_CODES, OB_BOUND, OB_CENTER, OB_ROTATION, OB_ROUND, OB_SIZE,
                                                      OB_VELOCITY, OB_WIDTH)
from dmp_obstacle_avoidance.compiled.tick import (DP_ALPHA_GOAL, DP_ALPHA_X, DP_ALPHA_Z, DP_AMPLITUDE, DP_BETA_Z,
                                                  DP_SUBSTEPS, DP_WIDTH)
from dmp_obstacle_avoidance.compiled.neural import MAX_LAYERS, MF_CURVATURE_MAX, MF_INFLUENCE, MF_UP, MI_LAYERS, MI_SIZE0
from dmp_obstacle_avoidance.coupling import CouplingModel, ShapeRoutedCoupling
from dmp_obstacle_avoidance.coupling.neural import N_INPUTS, NeuralCouplingModel
from dmp_obstacle_avoidance.geometry.shapes import SHAPES, Box, Cylinder, Ellipsoid, Sphere


class PackedDMP:
    """The DMP's weights, kernel centres and widths, and its gains."""

    def __init__(self, dmp):
        self.weights = np.ascontiguousarray(dmp.weights, float)
        self.centers = np.ascontiguousarray(dmp.centers, float)
        self.widths = np.ascontiguousarray(dmp.widths, float)
        self.params = np.zeros(DP_WIDTH)
        self.params[DP_ALPHA_Z] = dmp.alpha_z
        self.params[DP_BETA_Z] = dmp.beta_z
        self.params[DP_ALPHA_X] = dmp.alpha_x
        self.params[DP_ALPHA_GOAL] = dmp.alpha_goal
        self.params[DP_AMPLITUDE] = float(dmp.amplitude_scaling)
        self.params[DP_SUBSTEPS] = dmp.n_substeps
        self.psi = np.zeros(len(self.centers))


def _network_row(network) -> np.ndarray:
    """A ``coupling.neural.Network`` flat, in ``compiled.neural``'s layout."""
    parts = [network.input_mean, network.input_scale]
    for w, b in zip(network.weights, network.biases):
        parts += [w.reshape(-1), b]
    return np.concatenate(parts)


class PackedCoupling:
    """Models (one row each) and the shape -> model routing of a coupling."""

    def __init__(self, models, routing, safety):
        self.models = models
        self.routing = routing          # kind code -> model row
        self.safety = safety
        linear = [m for m in models if isinstance(m, CouplingModel)]
        neural = [m for m in models if isinstance(m, NeuralCouplingModel)]
        n_k = max([len(m.basis.config.k) for m in linear], default=1)
        n_b = max([len(m.basis.config.beta) for m in linear], default=1)
        n_k3 = max([max(len(m.basis.config.phi3_k), 1) for m in linear], default=1)
        n_reg = max([m.basis.n_regressors for m in linear], default=1)
        networks = [_network_row(m.network) if isinstance(m, NeuralCouplingModel) else np.zeros(1) for m in models]
        self.network = np.zeros((len(models), max(len(n) for n in networks)))
        widest = max([max(m.network.hidden + [N_INPUTS]) for m in neural], default=1)
        self.activations = np.zeros((2, widest))
        M = len(models)
        self.model_options = np.zeros((M, MI_WIDTH), np.int64)
        self.model_scalars = np.zeros((M, MF_WIDTH))
        self.distance_decays = np.zeros((M, max(n_k, 1)))
        self.angle_decays = np.zeros((M, max(n_b, 1)))
        self.phi3_decays = np.zeros((M, n_k3))
        self.model_weights = np.zeros((M, 3, n_reg))
        self.n_surface = np.zeros(M, np.int64)
        for r, model in enumerate(models):
            if isinstance(model, NeuralCouplingModel):
                self._pack_neural(r, model, networks[r])
                continue
            c = model.basis.config
            row = self.model_options[r]
            row[MI_NK], row[MI_NB], row[MI_NK3] = len(c.k), len(c.beta), len(c.phi3_k)
            row[MI_CENTER], row[MI_NEAREST] = int(c.include_center), int(c.include_nearest)
            row[MI_CLOSEST] = int(c.surface_point == "closest")
            row[MI_NSURF] = c.n_surface_points
            row[MI_RADIAL3] = int(c.phi3_direction == "radial")
            row[MI_SQUARED] = int(c.distance == "exp_squared")
            row[MI_PI_MINUS], row[MI_TAU_SCALED] = int(c.pi_minus_theta), int(c.tau_scaled_velocity)
            row[MI_RELATIVE] = int(c.relative_velocity)
            self.model_scalars[r, MF_GOAL_SCALE] = c.goal_distance_scale
            self.model_scalars[r, MF_AXIS:MF_AXIS + 3] = c.headon_axis
            self.distance_decays[r, :len(c.k)] = c.k
            self.angle_decays[r, :len(c.beta)] = c.beta
            self.phi3_decays[r, :len(c.phi3_k)] = c.phi3_k
            self.model_weights[r, :, :model.basis.n_regressors] = model._effective
            self.n_surface[r] = c.n_surface_points
        self.phi = np.zeros(n_reg)
        self.max_surface = int(self.n_surface.max())

    def _pack_neural(self, r, model, flat):
        c, network = model.config, model.network
        if len(network.weights) > MAX_LAYERS:
            raise ValueError(f"the compiled tick runs networks of up to {MAX_LAYERS - 1} hidden layers")
        row = self.model_options[r]
        row[MI_LAYERS] = len(network.weights)
        sizes = [N_INPUTS] + [w.shape[1] for w in network.weights]
        row[MI_SIZE0:MI_SIZE0 + len(sizes)] = sizes
        row[MI_RELATIVE] = int(c.relative_velocity)
        self.model_scalars[r, MF_GOAL_SCALE] = c.goal_distance_scale
        self.model_scalars[r, MF_INFLUENCE] = c.influence
        self.model_scalars[r, MF_CURVATURE_MAX] = c.curvature_max
        self.model_scalars[r, MF_UP:MF_UP + 3] = c.up_axis
        self.network[r, :len(flat)] = flat


def pack_coupling(coupling):
    """A ``PackedCoupling`` for a linear or neural model or a shape-routed set of them, else ``None``."""
    if isinstance(coupling, (CouplingModel, NeuralCouplingModel)):
        return PackedCoupling([coupling], {code: 0 for code in KIND_CODES.values()}, coupling.safety)
    if isinstance(coupling, ShapeRoutedCoupling):
        models, rows = [], {}
        for model in list(coupling.models.values()) + [coupling.fallback]:
            if not isinstance(model, (CouplingModel, NeuralCouplingModel)):
                return None
            if id(model) not in rows:
                rows[id(model)] = len(models)
                models.append(model)
        routing = {code: rows[id(coupling.models.get(kind, coupling.fallback))]
                   for kind, code in KIND_CODES.items()}
        return PackedCoupling(models, routing, coupling.safety)
    return None


def obstacle_row(ob) -> np.ndarray:
    """The float row of one obstacle (layout in ``compiled.geometry``)."""
    row = np.zeros(OB_WIDTH)
    row[OB_CENTER:OB_CENTER + 3] = ob.center
    row[OB_ROTATION:OB_ROTATION + 9] = ob.rotation.reshape(-1)
    row[OB_VELOCITY:OB_VELOCITY + 3] = ob.velocity
    if isinstance(ob, Sphere):
        row[OB_SIZE:OB_SIZE + 3] = ob.radius
    elif isinstance(ob, Ellipsoid):
        row[OB_SIZE:OB_SIZE + 3] = ob.semi_axes
    elif isinstance(ob, Cylinder):
        row[OB_SIZE], row[OB_SIZE + 1] = ob.radius, ob.height / 2.0
    elif isinstance(ob, Box):
        row[OB_SIZE:OB_SIZE + 3] = ob.half
    else:
        raise ValueError(f"cannot pack obstacle {ob!r}")
    row[OB_BOUND] = ob.bounding_radius
    row[OB_ROUND] = ob.rounding
    return row


class PackedObstacles:
    """Rows for a list of obstacles under one coupling's routing. An obstacle
    object never changes (a new pose is a new object), so its rows are cached
    on it: re-packing after one marker update computes one row."""

    def __init__(self, obstacles, packed: PackedCoupling, coupled=None):
        n = len(obstacles)
        self.n = n
        width = max(packed.max_surface, 1)
        coupled = n if coupled is None else coupled  # the rest are the barrier's only: no surface points
        rows = [_rows(ob, packed, width, i < coupled) for i, ob in enumerate(obstacles)]
        if rows:
            self.obstacle_codes = np.array([r[0] for r in rows], np.int64)
            self.obstacle_rows = np.array([r[1] for r in rows])
            self.surface_points = np.array([r[2] for r in rows])
        else:
            self.obstacle_codes = np.zeros((1, 3), np.int64)
            self.obstacle_rows = np.zeros((1, OB_WIDTH))
            self.surface_points = np.zeros((1, width, 3))


    @classmethod
    def from_layout(cls, layout, packed: PackedCoupling) -> "PackedObstacles":
        """The rows of a ``control.obstacle_layout.ObstacleLayout`` whose copies are exact
        (``copies_coupled`` false): the grown and exact shapes from their objects, every arm
        point's copy from its obstacle's row with the centre shifted by minus the offset and the
        rounding (and bounding radius) grown by the copy's radius -- the row
        ``Obstacle.rounded(r, center=c - o)`` would pack, without building that object."""
        self = cls.__new__(cls)
        bodies = list(layout.grown) + list(layout.exact)
        n_bodies, n_points = len(bodies), len(layout.copy_radii)
        self.n = n_bodies + len(layout.considered) * n_points
        width = max(packed.max_surface, 1)
        if self.n == 0:
            self.obstacle_codes, self.obstacle_rows, self.surface_points = np.zeros((1, 3), np.int64), np.zeros((1,
            OB_WIDTH)), np.zeros((1, width, 3))
            return self
        self.obstacle_codes = np.zeros((self.n, 3), np.int64)
        self.obstacle_rows = np.zeros((self.n, OB_WIDTH))
        self.surface_points = np.zeros((self.n, width, 3))
        for i, ob in enumerate(bodies):
            index, row, surface = _rows(ob, packed, width, i < len(layout.grown))
            self.obstacle_codes[i], self.obstacle_rows[i], self.surface_points[i] = index, row, surface
        if len(layout.considered) and n_points:
            base = [_rows(ob, packed, width, False) for ob in layout.considered]
            order = np.array(layout.copy_order(), np.int64).reshape(-1, 2)
            obstacle, point = order[:, 0], order[:, 1]
            copies = np.array([row for _, row, _ in base])[obstacle]
            copies[:, OB_CENTER:OB_CENTER + 3] -= np.asarray(layout.offsets, float)[point]
            copies[:, OB_ROUND] += layout.copy_radii[point]
            copies[:, OB_BOUND] += layout.copy_radii[point]
            self.obstacle_rows[n_bodies:] = copies
            self.obstacle_codes[n_bodies:] = np.array([index for index, _, _ in base], np.int64)[obstacle]
        return self


def _rows(ob, packed: PackedCoupling, width: int, coupled: bool = True):
    key = (id(packed), width, coupled)
    cached = getattr(ob, "_packed_rows", None)
    if cached is None or cached[0] != key:
        code = KIND_CODES[ob.kind]
        model = packed.routing[code]
        n_surface = int(packed.n_surface[model]) if coupled else 0
        surface = np.zeros((width, 3))
        if n_surface:
            surface[:n_surface] = ob.cached_surface_points(n_surface)
        cached = ob._packed_rows = (key, ((code, model, n_surface), obstacle_row(ob), surface))
    return cached[1]


assert set(KIND_CODES) == set(SHAPES)
