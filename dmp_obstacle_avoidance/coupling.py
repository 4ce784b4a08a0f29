"""Obstacle-avoidance coupling terms ``C_t`` for the DMP of eq. 3.1.

* ``steering_term``: Pastor et al. 2009 / thesis eq. 4.1f, the baseline.
* ``CouplingModel``: the linear model ``C_t = W phi`` over a ``FeatureBasis``
  (eq. 5.1b, 5.4a), learnt (ch. 5) or hand-tuned (eq. 5.1b with one k, beta).
* ``CouplingSafety``: clamp ``|C_t|`` and, optionally, project it onto the plane
  orthogonal to ``ydot`` so that ``ydot . C_t = 0`` for any weights, the
  condition of the convergence proof of ch. 6 (eq. 6.1h-i).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional, Sequence

import numpy as np

from .features import FeatureBasis, FeatureConfig, rotated_velocity
from .limits import LimitFlag
from .obstacles import Obstacle

_Z_AXIS = np.array([0.0, 0.0, 1.0])


def steering_term(y, yd, obstacle_position, gamma: float = 1000.0,
                  beta: float = 20.0 / math.pi) -> np.ndarray:
    """Pastor et al. 2009 steering coupling term (thesis eq. 4.1f).

    ``C_t = gamma * R ydot * theta * exp(-beta * theta)`` with ``theta`` the
    angle between ``o - y`` and ``ydot`` and ``R`` the rotation by pi/2 about
    ``r = (o - y) x ydot``. Zero when at rest; zero head-on (``theta = 0``), as in
    the literature (the learnt features add the head-on deflection).
    """
    v = np.asarray(obstacle_position, float) - np.asarray(y, float)
    ru, theta = rotated_velocity(v, np.asarray(yd, float), _Z_AXIS)
    return gamma * ru * (theta * np.exp(-beta * theta))


@dataclass
class CouplingSafety:
    """Safety filter on ``C_t``: ``max_norm`` (0 = no clamp) and ``project_orthogonal``."""

    max_norm: float = 0.0
    project_orthogonal: bool = False

    def __post_init__(self):
        self.max_norm = float(self.max_norm)
        if not math.isfinite(self.max_norm) or self.max_norm < 0:
            raise ValueError(f"coupling max_norm must be finite and >= 0, got {self.max_norm}")
        self.project_orthogonal = bool(self.project_orthogonal)

    def apply(self, coupling: np.ndarray, yd: np.ndarray) -> tuple:
        """Filtered ``C_t`` and the ``LimitFlag`` of what acted (``"coupling_clamp" in flags`` works)."""
        flags = 0
        c = coupling
        if not np.all(np.isfinite(coupling)):
            c = np.where(np.isfinite(coupling), coupling, 0.0)
            flags |= LimitFlag.COUPLING_NONFINITE
        if self.project_orthogonal:
            speed2 = float(yd @ yd)
            if speed2 > 1e-18:
                c = c - (float(c @ yd) / speed2) * yd
        if self.max_norm > 0.0:
            norm = float(np.sqrt(c @ c))
            if norm > self.max_norm:
                c = c * (self.max_norm / norm)
                flags |= LimitFlag.COUPLING_CLAMP
        return c, LimitFlag(flags)


class CouplingModel:
    """Linear coupling term ``C_t[a] = sum_j W[a, j] * r_j / s_j`` (eq. 5.4a).

    ``r = basis.regressors(...)`` is the flattened ``(n_features, 3)`` feature
    array, so each output axis uses all three components of every feature
    (thesis section 5.2). ``feature_scale`` (n_regressors,) divides regressors
    before the weights (the standardisation a fit used); default ones.
    """

    def __init__(self, basis: FeatureBasis, weights, feature_scale=None,
                 safety: Optional[CouplingSafety] = None, metadata: Optional[dict] = None):
        self.basis = basis
        weights = np.asarray(weights, float)
        if weights.shape != (3, basis.n_regressors):
            raise ValueError(f"weights must have shape (3, {basis.n_regressors}), got {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise ValueError("weights must be finite")
        scale = np.ones(basis.n_regressors) if feature_scale is None else np.asarray(feature_scale, float)
        if scale.shape != (basis.n_regressors,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError("feature_scale must be positive and finite, one per regressor")
        self.weights = weights
        self.feature_scale = scale
        self._effective = weights / scale  # fold the scaling in once: one mat-vec per tick
        self.safety = safety or CouplingSafety()
        self.metadata = dict(metadata or {})
        self.last_limits = ()
        self.dmp = None  # the baseline DMP it was learnt with, when known (saved with it)

    def save(self, path, dmp=None, metadata: Optional[dict] = None):
        """Write a model file (``.npz``, see ``model_files``): the DMP (``dmp`` or
        the one it was learnt with), the basis config, weights, scaling, safety
        and metadata."""
        from .model_files import save_model
        dmp = dmp if dmp is not None else self.dmp
        if dmp is None:
            raise ValueError("a model file holds the DMP too: pass dmp= (learn_coupling attaches it)")
        return save_model(path, dmp, self, metadata)

    @classmethod
    def load(cls, path, safety: Optional[CouplingSafety] = None) -> "CouplingModel":
        """Read a model file (``allow_pickle=False``); its DMP is ``model.dmp``.
        A missing, corrupt, truncated or mismatched file raises ``ModelFileError``."""
        from .model_files import load_model_file
        dmp, model = load_model_file(path, safety)
        model.dmp = dmp
        return model

    @classmethod
    def hand_tuned(cls, gamma=(1000.0, 1000.0, 10.0), k: float = 2.0, beta: float = 20.0 / math.pi,
                   surface_point: str = "ray", phi3_direction: str = "rotated",
                   safety: Optional[CouplingSafety] = None, **feature_options) -> "CouplingModel":
        """Eq. 5.1b with hand-tuned ``gamma_1..3`` and one ``k``, ``beta``:
        ``C_t = g1 R u phi_1 + g2 R u phi_2 + g3 e_3 phi_3``."""
        config = FeatureConfig(k=[k], beta=[beta], phi3_k=[k], include_center=True,
                               include_nearest=True, n_surface_points=0, surface_point=surface_point,
                               phi3_direction=phi3_direction, **feature_options)
        basis = FeatureBasis(config)
        weights = np.zeros((3, basis.n_regressors))
        for feature, g in enumerate(gamma):  # features: phi_1, phi_2, phi_3
            for axis in range(3):
                weights[axis, 3 * feature + axis] = g
        return cls(basis, weights, safety=safety,
                   metadata={"method": "hand_tuned", "gamma": list(map(float, gamma)),
                             "k": float(k), "beta": float(beta)})

    def raw(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0,
            weights=None) -> np.ndarray:
        """``W phi`` before the safety filter (3,); ``weights`` scale each obstacle's features."""
        if len(obstacles) == 0:
            return np.zeros(3)
        return self._effective @ self.basis.regressors(y, yd, obstacles, goal, tau, weights)

    def raw_batch(self, Y, YD, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        """``W phi`` along a trajectory (T, 3)."""
        phis = self.basis.evaluate_batch(Y, YD, obstacles, goal, tau)
        return phis.reshape(len(phis), -1) @ self._effective.T

    def __call__(self, t, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        c, self.last_limits = self.safety.apply(self.raw(y, yd, obstacles, goal, tau), np.asarray(yd, float))
        return c

    def describe(self) -> dict:
        return {"n_regressors": self.basis.n_regressors,
                "active": int(np.count_nonzero(np.any(self.weights != 0, axis=0))),
                "w_min": float(self.weights.min()), "w_max": float(self.weights.max()),
                "safety": asdict(self.safety), **self.metadata}


class ShapeRoutedCoupling:
    """One coupling model per obstacle shape, and a fallback for the rest.

    A single linear model cannot both go *over* obstacles and *around* them:
    the mode is a hidden variable the features do not carry (thesis ch. 8).
    Measured here: a model learnt from around-a-cylinder demonstrations still
    lets 3-13 of 19 held-out trials touch the cylinder, while the over-mode
    shapes learn cleanly (0 of 57). So a learnt model serves the shapes it was
    trained on and every other obstacle gets ``fallback`` (the hand-tuned
    eq. 5.1b). Features add over obstacles (eq. 5.1c), so routing is exact:
    ``C_t = sum_m W_m phi_m(obstacles of m)``, then one safety filter.
    """

    def __init__(self, models: dict, fallback: CouplingModel, safety: Optional[CouplingSafety] = None):
        if not models:
            raise ValueError("ShapeRoutedCoupling needs at least one shape model")
        self.models = dict(models)
        self.fallback = fallback
        self.safety = safety or CouplingSafety()
        self.metadata = {"routing": {kind: m.metadata.get("method", "model") for kind, m in self.models.items()},
                         "fallback": fallback.metadata.get("method", "model")}
        self.last_limits = ()

    def _groups(self, obstacles, weights=None):
        groups = {}
        for i, obstacle in enumerate(obstacles):
            model = self.models.get(obstacle.kind, self.fallback)
            group = groups.setdefault(id(model), (model, [], []))
            group[1].append(obstacle)
            group[2].append(1.0 if weights is None else weights[i])
        return [(model, group, None if weights is None else np.array(w)) for model, group, w in groups.values()]

    def raw(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0,
            weights=None) -> np.ndarray:
        total = np.zeros(3)
        for model, group, group_weights in self._groups(obstacles, weights):
            total += model.raw(y, yd, group, goal, tau, group_weights)
        return total

    def raw_batch(self, Y, YD, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        total = np.zeros((len(np.asarray(Y).reshape(-1, 3)), 3))
        for model, group, _ in self._groups(obstacles):
            total += model.raw_batch(Y, YD, group, goal, tau)
        return total

    def __call__(self, t, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        c, self.last_limits = self.safety.apply(self.raw(y, yd, obstacles, goal, tau), np.asarray(yd, float))
        return c

    def describe(self) -> dict:
        return {"safety": asdict(self.safety), **self.metadata,
                "models": {kind: m.describe() for kind, m in self.models.items()}}
