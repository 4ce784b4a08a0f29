"""A neural coupling term on obstacle features in a local frame (Rai, Sutanto,
Schaal and Meier, "Learning Feedback Terms for Reactive Planning and Control",
ICRA 2017, arXiv 1610.03557), with the structure that keeps it safe.

For the end effector at ``y`` with the velocity ``u = ydot - pdot`` relative
to an obstacle, the local frame is ``x = u / |u|``, ``z`` the world's up
(``up_axis``) made orthogonal to ``x``, ``y = z x x`` (a frame about the
motion that keeps gravity: people pass over an obstacle, not under it,
thesis 7.3.1). The network ``N`` reads, in that frame,

* the obstacle's centre and its nearest point, relative to ``y`` (3 + 3),
* the signed distance to its surface (1),
* its half-extents along the three axes (the support function, 3),
* the goal relative to ``y`` (3), and the phase speed ``tau |u|`` (1),

and gives three numbers: a curvature (1/m) across the motion (along ``y``
and ``z``) and a change of pace along it (``x``). The term is ::

    C_t = (tau |u|)^2 w_goal f(d) clip(N(inputs), +-kappa_max) . [y; z; x]

so it is zero at rest (``|u| = 0``), bounded (``kappa_max``), zero far
away (``f`` falls smoothly from 1 at the surface to 0 at ``influence``) and
at an obstacle on the goal (``w_goal`` as the linear basis's, eq. 5.1c).
Its part along the motion is what the safety filter's orthogonal projection
(the thesis' convergence condition, ch. 6) removes where it is asked to;
demonstrators speed up on a detour (31 % of the targets' energy on the default
set is along the motion, ``bench/bench_coupling_families.py``), so without it
the path lags theirs. A
path of curvature ``kappa`` at speed ``|u|`` needs ``|u|^2 kappa`` across it;
in the DMP's units (``C_t`` acts as ``C_t / tau^2``) that is ``(tau |u|)^2
kappa``, so one network serves every movement duration. Several obstacles
add (eq. 5.1c).

This numpy code is the reference; ``compiled.neural`` is the same arithmetic
inside the control tick.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Optional, Sequence

import numpy as np

from dmp_obstacle_avoidance.coupling import model_format
from dmp_obstacle_avoidance.coupling.models import FilteredCoupling
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.geometry.shapes import Obstacle

N_INPUTS = 14
N_OUTPUTS = 3
#: below this speed (m/s) the frame is undefined and the term is zero (it scales with the speed squared)
REST_SPEED = 1e-6
#: ``up_axis`` within this of the motion (|z x x| below it): the frame's z falls back to a fixed horizontal
VERTICAL_MOTION = 0.1


@dataclass
class NeuralConfig:
    """What fixes the network's inputs and structure; stored in model files."""

    hidden: list = field(default_factory=lambda: [64, 64])
    influence: float = 0.5            # m: surface distance where the term has faded to zero
    curvature_max: float = 40.0       # 1/m: bound on the network's output
    goal_distance_scale: float = 0.05  # m: w_goal = 1 - exp(-(d_goal / scale)^2); 0 = off
    up_axis: list = field(default_factory=lambda: [0.0, 0.0, 1.0])
    relative_velocity: bool = True

    def validate(self) -> "NeuralConfig":
        self.hidden = [int(h) for h in self.hidden]
        if not self.hidden or any(h < 1 or h > 1024 for h in self.hidden) or len(self.hidden) > 4:
            raise ValueError(f"neural.hidden must be 1-4 layer sizes in 1..1024, got {self.hidden}")
        for name in ("influence", "curvature_max"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"neural.{name} must be finite and > 0, got {value}")
            setattr(self, name, value)
        self.goal_distance_scale = float(self.goal_distance_scale)
        if not np.isfinite(self.goal_distance_scale) or self.goal_distance_scale < 0:
            raise ValueError("neural.goal_distance_scale must be finite and >= 0")
        up = np.asarray(self.up_axis, float).reshape(-1)
        if up.shape != (3,) or not np.all(np.isfinite(up)) or np.linalg.norm(up) < 1e-9:
            raise ValueError(f"neural.up_axis must be a non-zero 3-vector, got {self.up_axis!r}")
        self.up_axis = (up / np.linalg.norm(up)).tolist()
        self.relative_velocity = bool(self.relative_velocity)
        return self


def local_frames(u: np.ndarray, up: np.ndarray):
    """``(X, Y, Z, speed)`` for velocities ``u`` (T, 3): unit axes (T, 3) each."""
    speed = np.linalg.norm(u, axis=1)
    x = u / np.maximum(speed, REST_SPEED)[:, None]
    z = up - (x @ up)[:, None] * x
    zn = np.linalg.norm(z, axis=1)
    vertical = zn < VERTICAL_MOTION
    if np.any(vertical):  # moving along up: any horizontal serves, take the one nearest world x
        side = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        zv = side - (x[vertical] @ side)[:, None] * x[vertical]
        z[vertical], zn[vertical] = zv, np.linalg.norm(zv, axis=1)
    z = z / np.maximum(zn, 1e-12)[:, None]
    y = np.cross(z, x)
    return x, y, z, speed


def fade(d: np.ndarray, influence: float) -> np.ndarray:
    """1 at and inside the surface, 0 from ``influence`` on, a cubic smoothstep between."""
    s = np.clip(1.0 - d / influence, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def goal_weight(obstacle: Obstacle, goal, scale: float) -> float:
    if goal is None or scale <= 0.0:
        return 1.0
    d_goal = max(float(obstacle.signed_distance(np.asarray(goal, float))), 0.0)
    return 1.0 - float(np.exp(-(d_goal / scale) ** 2))


def obstacle_inputs(config: NeuralConfig, Y, YD, obstacle: Obstacle, goal=None, tau: float = 1.0):
    """The network's inputs (T, N_INPUTS) along states ``Y``, ``YD`` (T, 3) for one
    obstacle, and the structure's factors: ``scale = (tau |u|)^2 w_goal f(d)`` (T,)
    and the frame's axes ``Y``, ``Z``, ``X`` (T, 3 each)."""
    Y = np.asarray(Y, float).reshape(-1, 3)
    YD = np.asarray(YD, float).reshape(-1, 3)
    u = YD - obstacle.velocity if config.relative_velocity else YD
    up = np.asarray(config.up_axis, float)
    ax, ay, az, speed = local_frames(u, up)
    frame = np.stack([ax, ay, az], axis=1)  # (T, 3 axes, 3)
    local = lambda v: np.einsum("tij,tj->ti", frame, v)
    d = np.asarray(obstacle.signed_distance(Y), float).reshape(-1)
    nearest = obstacle.closest_point(Y)
    g = np.zeros_like(Y) if goal is None else np.asarray(goal, float) - Y
    extents = np.column_stack([obstacle.support(ax), obstacle.support(ay), obstacle.support(az)])
    phase_speed = tau * speed
    inputs = np.column_stack([local(obstacle.center - Y), local(nearest - Y), d, extents, local(g), phase_speed])
    scale = phase_speed ** 2 * goal_weight(obstacle, goal, config.goal_distance_scale) * fade(d, config.influence)
    scale = np.where(speed > REST_SPEED, scale, 0.0)
    return inputs, scale, ay, az, ax


class Network:
    """A feed-forward network ``tanh`` hidden layers, linear output, on standardised
    inputs: the arrays of a trained ``sklearn.neural_network.MLPRegressor``."""

    def __init__(self, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], input_mean, input_scale):
        self.weights = [np.asarray(w, float) for w in weights]
        self.biases = [np.asarray(b, float).reshape(-1) for b in biases]
        self.input_mean = np.asarray(input_mean, float).reshape(-1)
        self.input_scale = np.asarray(input_scale, float).reshape(-1)
        sizes = [N_INPUTS] + [w.shape[1] for w in self.weights]
        if len(self.weights) != len(self.biases) or len(self.weights) < 2:
            raise ValueError("a network needs at least one hidden layer: weights and biases per layer")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or w.shape[0] != sizes[i] or b.shape != (w.shape[1],):
                raise ValueError(f"layer {i}: weights {w.shape} and biases {b.shape} do not chain from "
                                 f"{sizes[i]} inputs")
        if sizes[-1] != N_OUTPUTS:
            raise ValueError(f"the network must give {N_OUTPUTS} outputs, gives {sizes[-1]}")
        if self.input_mean.shape != (N_INPUTS,) or self.input_scale.shape != (N_INPUTS,):
            raise ValueError(f"input_mean and input_scale must have {N_INPUTS} entries")
        arrays = self.weights + self.biases + [self.input_mean, self.input_scale]
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(self.input_scale <= 0):
            raise ValueError("the network's arrays must be finite, its input scales positive")

    @property
    def hidden(self) -> list:
        return [w.shape[1] for w in self.weights[:-1]]

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        a = (np.asarray(inputs, float) - self.input_mean) / self.input_scale
        for w, b in zip(self.weights[:-1], self.biases[:-1]):
            a = np.tanh(a @ w + b)
        return a @ self.weights[-1] + self.biases[-1]

    def arrays(self) -> dict:
        out = {"input_mean": self.input_mean, "input_scale": self.input_scale}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            out[f"layer{i}.weights"], out[f"layer{i}.biases"] = w, b
        return out

    @classmethod
    def from_arrays(cls, arrays: dict) -> "Network":
        n_layers = sum(1 for k in arrays if k.startswith("layer") and k.endswith(".weights"))
        try:
            return cls([arrays[f"layer{i}.weights"] for i in range(n_layers)],
                       [arrays[f"layer{i}.biases"] for i in range(n_layers)],
                       arrays["input_mean"], arrays["input_scale"])
        except KeyError as exc:
            raise ValueError(f"the network is missing {exc}") from None


class NeuralCouplingModel(FilteredCoupling):
    """``C_t = sum_obstacles (tau |u|)^2 w_goal f(d) clip(N(inputs)) . [y; z; x]`` (module docstring)."""

    family = "neural"

    def __init__(self, config: NeuralConfig, network: Network, safety: Optional[CouplingSafety] = None,
                 metadata: Optional[dict] = None):
        self.config = config.validate()
        self.network = network
        self.safety = safety or CouplingSafety()
        self.metadata = dict(metadata or {})
        self.dmp = None

    def contributions(self, Y, YD, obstacle: Obstacle, goal=None, tau: float = 1.0) -> np.ndarray:
        """One obstacle's term along states (T, 3)."""
        inputs, scale, ay, az, ax = obstacle_inputs(self.config, Y, YD, obstacle, goal, tau)
        kappa = np.clip(self.network(inputs), -self.config.curvature_max, self.config.curvature_max)
        return scale[:, None] * (kappa[:, :1] * ay + kappa[:, 1:2] * az + kappa[:, 2:] * ax)

    def raw(self, y, yd, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0, weights=None) -> np.ndarray:
        total = np.zeros(3)
        for i, obstacle in enumerate(obstacles):
            w = 1.0 if weights is None else float(weights[i])
            if w != 0.0:
                total += w * self.contributions(y, yd, obstacle, goal, tau)[0]
        return total

    def raw_batch(self, Y, YD, obstacles: Sequence[Obstacle], goal=None, tau: float = 1.0) -> np.ndarray:
        Y = np.asarray(Y, float).reshape(-1, 3)
        total = np.zeros_like(Y)
        for obstacle in obstacles:
            total += self.contributions(Y, YD, obstacle, goal, tau)
        return total

    def save(self, path, dmp=None, metadata: Optional[dict] = None):
        dmp = dmp if dmp is not None else self.dmp
        if dmp is None:
            raise ValueError("a model file holds the DMP too: pass dmp=")
        return model_format.write_neural(path, dmp, self.network.arrays(), asdict(self.config),
                                         asdict(self.safety), {**self.metadata, **(metadata or {})})

    @classmethod
    def from_file_contents(cls, contents: "model_format.ModelContents",
                           safety: Optional[CouplingSafety] = None) -> "NeuralCouplingModel":
        try:
            config = NeuralConfig(**contents.basis)
            network = Network.from_arrays(contents.arrays)
            if safety is None and contents.safety is not None:
                safety = CouplingSafety(**contents.safety)
            model = cls(config, network, safety=safety, metadata=contents.metadata)
        except (ValueError, TypeError, KeyError) as exc:
            raise model_format.ModelFileError(f"{contents.path}: {exc}") from None
        if network.hidden != config.hidden:
            raise model_format.ModelFileError(f"{contents.path}: the network's layers {network.hidden} are not "
                                              f"the configured {config.hidden}")
        model.dmp = contents.dmp
        return model

    def describe(self) -> dict:
        return {"family": self.family, "hidden": self.network.hidden, "config": asdict(self.config),
                "safety": asdict(self.safety), **self.metadata}
