"""Linear coupling models ``C_t = W phi`` over a ``FeatureBasis`` (eq. 5.1b,
5.4a), learnt (ch. 5) or hand-tuned (eq. 5.1b with one k, beta), and a router
that gives each obstacle shape its own model (eq. 5.1c: features add over
obstacles)."""
from __future__ import annotations

import math
from dataclasses import asdict
from typing import Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.coupling import model_format
from dmp_obstacle_avoidance.coupling.features import FeatureBasis, FeatureConfig
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.geometry.shapes import Obstacle


class FilteredCoupling:
    """A coupling term ``raw`` (before the filter) with a ``safety`` filter: the
    callable form every controller and unroll uses, and the filter's report."""

    safety: CouplingSafety

    def raw(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0, weights=None) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, t, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        """``C_t`` after the safety filter (the callable form ``C_t(t, y, yd, obstacles, goal, tau)``)."""
        return self.filtered(y, yd, obstacles, goal, tau)[0]

    def filtered(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0,
                 weights=None) -> tuple:
        """``(C_t, LimitFlag)``: the safety-filtered term and what the filter did."""
        return self.safety.apply(self.raw(y, yd, obstacles, goal, tau, weights), np.asarray(yd, float))


class CouplingModel(FilteredCoupling):
    """Linear coupling term ``C_t[a] = sum_j W[a, j] * r_j / s_j`` (eq. 5.4a).

    ``r = basis.regressors(...)`` is the flattened ``(n_features, 3)`` feature
    array, so each output axis uses all three components of every feature
    (thesis section 5.2). ``feature_scale`` (n_regressors,) divides regressors
    before the weights (the standardisation a fit used); default ones.
    """

    family = "linear"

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
        self.dmp = None  # the baseline DMP it was learnt with, when known (saved with it)

    def save(self, path, dmp=None, metadata: Optional[dict] = None):
        """Write a model file (``.npz``, see ``model_files``): the DMP (``dmp`` or
        the one it was learnt with), the basis config, weights, scaling, safety
        and metadata."""
        dmp = dmp if dmp is not None else self.dmp
        if dmp is None:
            raise ValueError("a model file holds the DMP too: pass dmp= (learn_coupling attaches it)")
        return model_format.write(path, dmp, self.weights, self.feature_scale, asdict(self.safety),
                                  self.basis.to_dict(), {**self.metadata, **(metadata or {})})

    @classmethod
    def load(cls, path, safety: Optional[CouplingSafety] = None) -> "CouplingModel":
        """Read a model file (``allow_pickle=False``); its DMP is ``model.dmp``.
        A missing, corrupt, truncated or mismatched file raises ``ModelFileError``."""
        contents = model_format.read(path)
        model = cls.from_file_contents(contents, safety)
        model.dmp = contents.dmp
        return model

    @classmethod
    def from_file_contents(cls, contents: "model_format.ModelContents",
                           safety: Optional[CouplingSafety] = None) -> "CouplingModel":
        """The model of a file read by ``model_format.read``; ``safety`` overrides the stored filter."""
        if contents.family != cls.family:
            raise model_format.ModelFileError(f"{contents.path}: a {contents.family} model file, not a {cls.family} one")
        try:
            basis = FeatureBasis.from_config(contents.basis)
            if safety is None and contents.safety is not None:
                safety = CouplingSafety(**contents.safety)
            return cls(basis, contents.weights, contents.feature_scale, safety=safety, metadata=contents.metadata)
        except (ValueError, TypeError, KeyError) as exc:
            raise model_format.ModelFileError(f"{contents.path}: {exc}") from None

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

    def describe(self) -> dict:
        return {"n_regressors": self.basis.n_regressors,
                "active": int(np.count_nonzero(np.any(self.weights != 0, axis=0))),
                "w_min": float(self.weights.min()), "w_max": float(self.weights.max()),
                "safety": asdict(self.safety), **self.metadata}


class ShapeRoutedCoupling(FilteredCoupling):
    """One coupling model per obstacle shape, and a fallback for the rest.

    A learnt model serves the shapes it was trained on (its metadata says
    which) and every other obstacle gets ``fallback`` (the hand-tuned
    eq. 5.1b): a model taught on spheres alone has no business steering
    around a cylinder. (On the fig. 7.3 set-up, where subjects go over every
    shape but around the cylinder, the mode is a hidden variable the features
    do not carry, thesis ch. 8: a model taught both let 3-13 of 19 held-out
    cylinder trials touch it. The default workspace set passes every shape the
    shorter way, so its model serves all four.) Features add over obstacles (eq. 5.1c), so routing is exact:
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

    def describe(self) -> dict:
        return {"safety": asdict(self.safety), **self.metadata,
                "models": {kind: m.describe() for kind, m in self.models.items()}}
