"""The basis of coupling-term features (thesis ch. 4, section 5.1, DESIGN.md section 2).

For an end effector at ``y`` with velocity ``ydot`` and an obstacle point ``p``
moving with ``pdot``, with the relative velocity ``u = ydot - pdot`` (eq. 4.1
uses ``ydot``; the relative form is the thesis' own suggestion in ch. 8)::

    v = p - y,  d = |v|,  theta = arccos(v.u / (|v| |u|))  (as atan2(|v x u|, v.u))
    R u = u rotated by pi/2 about r = v x u  (= r_hat x u, away from p)

the vector features are (eq. 4.1g-i, 5.1b)::

    phi_{1,2}(k, beta) = R u * theta exp(-beta theta) * exp(-k d)
    phi_3(k)           = e_3 * exp(-k d)        (e_3 = R u  or  (y - o)/d)

``phi_1`` uses the obstacle centre and ``phi_2`` surface points: the "nearest"
point (``ray``: fig. 4.2, or the exact ``closest`` point) and
``n_surface_points`` representative points. The grid over ``k x beta x points``
(section 5.1) plus ``phi_3`` over ``k`` gives, by default, 5 x 5 x 8 + 5 = 205
vector features; each output axis regresses on all three components of every
feature, 615 regressors (section 7.3).

Options from the CLMC lab's library: ``distance: exp_squared`` (``exp(-k d^2)``),
``pi_minus_theta`` (an extra ``(pi - theta)`` factor), ``tau_scaled_velocity``
(``u`` multiplied by ``tau``).

Guards: ``|u| ~ 0`` gives zero rotated features; ``d ~ 0`` gives ``theta = 0``;
``v`` parallel to ``u`` (head-on, ``r`` undefined) turns ``R u`` towards the
configured ``headon_axis`` (its part orthogonal to ``u``), so a head-on
approach is deflected, not ignored. No input that is finite gives NaN or inf.

Several obstacles (eq. 5.1c): their features are summed with weights
``w_i = 1 - exp(-(d_goal,i / goal_distance_scale)^2)``, ``d_goal,i`` the distance
from the goal to the obstacle's surface (0 inside), so obstacles at the goal
fade and the DMP can still converge; ``goal_distance_scale: 0`` turns it off.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from dmp_obstacle_avoidance.common.vectors import orthogonal_unit
from dmp_obstacle_avoidance.geometry.shapes import Obstacle

#: Below this, a length or a squared length (over its square) counts as zero: a degenerate direction.
DEGENERATE = 1e-9


def parse_beta(value) -> float:
    """A beta value from config: a number or a string ``"N/pi"``."""
    if isinstance(value, str):
        text = value.replace(" ", "").lower()
        if text.endswith("/pi"):
            return float(text[:-3]) / np.pi
        return float(text)
    return float(value)


@dataclass
class FeatureConfig:
    """Everything that defines a basis; plain data, stored in model files."""

    k: list = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0, 5.0])
    beta: list = field(default_factory=lambda: [b / np.pi for b in (5.0, 10.0, 15.0, 20.0, 25.0)])
    phi3_k: Optional[list] = None  # default: the same as k
    include_center: bool = True
    include_nearest: bool = True
    surface_point: str = "ray"  # ray | closest
    n_surface_points: int = 6
    phi3_direction: str = "rotated"  # rotated | radial
    distance: str = "exp"  # exp | exp_squared
    pi_minus_theta: bool = False
    tau_scaled_velocity: bool = False
    relative_velocity: bool = True
    headon_axis: list = field(default_factory=lambda: [0.0, 0.0, 1.0])
    goal_distance_scale: float = 0.05

    def validate(self) -> "FeatureConfig":
        self.k = [float(v) for v in self.k]
        self.beta = [parse_beta(v) for v in self.beta]
        self.phi3_k = list(self.k) if self.phi3_k is None else [float(v) for v in self.phi3_k]
        for name in ("k", "beta", "phi3_k"):
            values = np.asarray(getattr(self, name), float)
            if not np.all(np.isfinite(values)) or np.any(values < 0):
                raise ValueError(f"features.{name} must be finite and >= 0, got {values.tolist()}")
        if self.surface_point not in ("ray", "closest"):
            raise ValueError(f"features.surface_point must be 'ray' or 'closest', got {self.surface_point!r}")
        if self.phi3_direction not in ("rotated", "radial"):
            raise ValueError(f"features.phi3_direction must be 'rotated' or 'radial', got {self.phi3_direction!r}")
        if self.distance not in ("exp", "exp_squared"):
            raise ValueError(f"features.distance must be 'exp' or 'exp_squared', got {self.distance!r}")
        self.n_surface_points = int(self.n_surface_points)
        if self.n_surface_points < 0:
            raise ValueError("features.n_surface_points must be >= 0")
        axis = np.asarray(self.headon_axis, float).reshape(-1)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < DEGENERATE:
            raise ValueError(f"features.headon_axis must be a non-zero 3-vector, got {self.headon_axis!r}")
        self.headon_axis = (axis / np.linalg.norm(axis)).tolist()
        self.goal_distance_scale = float(self.goal_distance_scale)
        if not np.isfinite(self.goal_distance_scale) or self.goal_distance_scale < 0:
            raise ValueError("features.goal_distance_scale must be finite and >= 0")
        if self.n_points == 0 and not self.phi3_k:
            raise ValueError("the basis has no features")
        return self

    @property
    def n_points(self) -> int:
        return int(self.include_center) + int(self.include_nearest) + self.n_surface_points


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(axis=-1)


def rotated_velocity(v: np.ndarray, u: np.ndarray, headon_axis: np.ndarray):
    """``R u`` of eq. 4.1b: ``u`` rotated by pi/2 about ``v x u`` (broadcast over ...).

    Returns ``(Ru, theta)``. ``Ru = r_hat x u = (u (v.u) - v |u|^2) / |v x u|``
    has length ``|u|`` and points away from ``v``'s side. ``theta`` is
    ``atan2(|v x u|, v.u)``: the same angle as eq. 4.1's arccos, but well
    conditioned near head-on, where arccos turns a one-ulp change of the cosine
    into 1e-8 rad. Where ``v`` and ``u`` are parallel to within 1e-4 rad the
    head-on fallback direction is used.
    """
    vu = _dot(v, u)
    vv = _dot(v, v)
    uu = _dot(u, u)
    denom2 = vv * uu
    valid = denom2 > DEGENERATE * DEGENERATE
    cross = np.cross(v, u)
    cross2 = _dot(cross, cross)
    theta = np.arctan2(np.sqrt(cross2), vu)
    all_valid = valid.all()
    if not all_valid:
        theta = np.where(valid, theta, 0.0)  # at the point or at rest: theta = 0
    regular = cross2 > 1e-8 * denom2
    regular &= valid
    all_regular = regular.all()
    inv = 1.0 / np.sqrt(cross2 if all_regular else np.where(regular, cross2, 1.0))
    ru = (u * vu[..., None] - v * uu[..., None]) * inv[..., None]
    if not all_regular:
        ub = np.broadcast_to(u, ru.shape)
        fallback = orthogonal_unit(ub, headon_axis) * np.sqrt(uu)[..., None]
        fallback = np.where((uu > DEGENERATE * DEGENERATE)[..., None], fallback, 0.0)
        ru = np.where(regular[..., None], ru, fallback)
    return ru, theta


class FeatureBasis:
    """A grid of coupling features; ``evaluate`` gives ``(n_features, 3)``."""

    def __init__(self, config: Optional[FeatureConfig] = None):
        self.config = (config or FeatureConfig()).validate()
        c = self.config
        self._k = np.asarray(c.k, float)
        self._beta = np.asarray(c.beta, float)
        self._neg_beta = -self._beta
        self._k3 = np.asarray(c.phi3_k, float)
        self._axis = np.asarray(c.headon_axis, float)
        self.n_points = c.n_points
        self.n_grid_features = self.n_points * len(self._k) * len(self._beta)
        self.n_features = self.n_grid_features + len(self._k3)
        self.n_regressors = 3 * self.n_features

    # ------------------------------------------------------------ building
    @classmethod
    def default(cls) -> "FeatureBasis":
        """The thesis grid: 205 vector features, 615 regressors."""
        return cls(FeatureConfig())

    @classmethod
    def from_config(cls, source: Union[dict, str, Path, FeatureConfig, None]) -> "FeatureBasis":
        """From a mapping, a YAML file (optionally under a ``features:`` key) or a config."""
        if source is None:
            return cls.default()
        if isinstance(source, FeatureConfig):
            return cls(source)
        if isinstance(source, (str, Path)):
            import yaml
            with open(source) as fh:
                source = yaml.safe_load(fh) or {}
        if not isinstance(source, dict):
            raise ValueError(f"a feature config must be a mapping, got {type(source).__name__}")
        data = dict(source.get("features", source))
        known = set(FeatureConfig.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown feature config keys {sorted(unknown)}; known: {sorted(known)}")
        return cls(FeatureConfig(**data))

    def to_dict(self) -> dict:
        return asdict(self.config)

    def feature_names(self) -> list:
        c = self.config
        points = (["center"] if c.include_center else []) + (["nearest"] if c.include_nearest else []) \
            + [f"surface{i}" for i in range(c.n_surface_points)]
        names = [f"phi12[{p},k={k:g},beta={b:.4g}]" for p in points for k in c.k for b in c.beta]
        return names + [f"phi3[k={k:g}]" for k in c.phi3_k]

    def grid_index(self, point: int, k: float, beta: float) -> int:
        """Row of phi_{1,2}(k, beta) at feature point ``point`` (0 = centre, 1 = nearest)."""
        ki = int(np.argmin(np.abs(self._k - k)))
        bi = int(np.argmin(np.abs(self._beta - beta)))
        if not (np.isclose(self._k[ki], k) and np.isclose(self._beta[bi], beta)) or point >= self.n_points:
            raise ValueError(f"phi(point={point}, k={k}, beta={beta}) is not in this basis")
        return point * len(self._k) * len(self._beta) + ki * len(self._beta) + bi

    def phi3_index(self, k: float) -> int:
        ki = int(np.argmin(np.abs(self._k3 - k)))
        if not np.isclose(self._k3[ki], k):
            raise ValueError(f"phi_3(k={k}) is not in this basis")
        return self.n_grid_features + ki

    # ------------------------------------------------------------- points
    def _points(self, obstacles: Sequence[Obstacle], Y: np.ndarray) -> np.ndarray:
        """Feature points for end-effector positions Y (T, 3) -> (T, O, n_points, 3)."""
        c = self.config
        points = np.empty((len(Y), len(obstacles), self.n_points, 3))
        for i, ob in enumerate(obstacles):
            j = 0
            if c.include_center:
                points[:, i, 0] = ob.center
                j = 1
            if c.include_nearest:
                points[:, i, j] = ob.ray_point(Y) if c.surface_point == "ray" else ob.closest_point(Y)
                j += 1
            if c.n_surface_points:
                points[:, i, j:] = ob.cached_surface_points(c.n_surface_points)
        return points

    def goal_weights(self, obstacles: Sequence[Obstacle], goal) -> np.ndarray:
        """Eq. 5.1c weights: 1 far from the goal, falling to 0 at it."""
        scale = self.config.goal_distance_scale
        if goal is None or scale == 0.0:
            return np.ones(len(obstacles))
        goal = np.asarray(goal, float)
        d = np.array([max(ob.distance_to(goal), 0.0) for ob in obstacles])
        return 1.0 - np.exp(-(d / scale) ** 2)

    # ----------------------------------------------------------- features
    def evaluate_batch(self, Y, YD, obstacles: Sequence[Obstacle], goal=None,
                       tau: float = 1.0, weights=None) -> np.ndarray:
        """Features along a trajectory: Y, YD (T, 3) -> (T, n_features, 3).

        ``weights`` (O,), optional, scales every feature of each obstacle (the
        controller's influence cull), on top of the eq. 5.1c goal weights."""
        Y = np.asarray(Y, float).reshape(-1, 3)
        YD = np.asarray(YD, float).reshape(-1, 3)
        T = len(Y)
        out = np.zeros((T, self.n_features, 3))
        if len(obstacles) == 0:
            return out
        c = self.config
        if c.relative_velocity:
            U = YD[:, None, :] - np.array([ob.velocity for ob in obstacles])[None]  # (T, O, 3)
        else:
            U = np.repeat(YD[:, None, :], len(obstacles), axis=1)
        if c.tau_scaled_velocity:
            U = U * tau
        goal_weighted = goal is not None and c.goal_distance_scale > 0.0
        weighted = goal_weighted or weights is not None
        if goal_weighted:
            weights = self.goal_weights(obstacles, goal) * (1.0 if weights is None else np.asarray(weights, float))
        elif weighted:
            weights = np.asarray(weights, float)  # (O,)

        if self.n_points:
            V = self._points(obstacles, Y) - Y[:, None, None, :]  # (T, O, P, 3)
            ru, theta = rotated_velocity(V, U[:, :, None, :], self._axis)
            d = np.sqrt(_dot(V, V))[..., None]  # (T, O, P, 1)
            theta = theta[..., None]
            angular = theta * np.exp(theta * self._neg_beta)  # (T, O, P, B)
            if c.pi_minus_theta:
                angular *= np.pi - theta
            radial = self._distance_term(d, self._k)  # (T, O, P, K)
            if weighted:
                radial *= weights[:, None, None]
            grid = radial[..., :, None] * angular[..., None, :]  # (T, O, P, K, B)
            feats = grid[..., None] * ru[..., None, None, :]  # (T, O, P, K, B, 3)
            feats = feats.sum(axis=1) if len(obstacles) > 1 else feats[:, 0]
            out[:, :self.n_grid_features] = feats.reshape(T, self.n_grid_features, 3)

        if len(self._k3):
            if self.n_points and c.include_center:  # reuse the centre point's geometry
                V0, d0 = V[:, :, 0], d[:, :, 0, 0]
            else:
                V0 = np.array([ob.center for ob in obstacles])[None] - Y[:, None, :]  # (T, O, 3)
                d0 = np.sqrt(_dot(V0, V0))
            if c.phi3_direction == "rotated":
                if self.n_points and c.include_center:
                    direction = ru[:, :, 0]
                else:
                    direction, _ = rotated_velocity(V0, U, self._axis)
            else:
                away = -V0 / np.maximum(d0, DEGENERATE)[..., None]
                # on the centre: push along the head-on axis
                direction = np.where((d0 > DEGENERATE)[..., None], away, self._axis)
            field3 = self._distance_term(d0[..., None], self._k3)  # (T, O, K3)
            if weighted:
                field3 *= weights[:, None]
            out[:, self.n_grid_features:] = (field3[..., None] * direction[:, :, None, :]).sum(axis=1)
        return out

    def evaluate(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0,
                 weights=None) -> np.ndarray:
        """Features at one state: (n_features, 3)."""
        return self.evaluate_batch(np.asarray(y, float)[None], np.asarray(yd, float)[None],
                                   obstacles, goal, tau, weights)[0]

    def regressors(self, y, yd, obstacles, goal=None, tau: float = 1.0, weights=None) -> np.ndarray:
        """The flat regressor vector (n_regressors,) that learnt weights multiply."""
        return self.evaluate(y, yd, obstacles, goal, tau, weights).reshape(-1)

    def _distance_term(self, d, k):
        if self.config.distance == "exp":
            return np.exp(d * -k)
        return np.exp((d * d) * -k)
