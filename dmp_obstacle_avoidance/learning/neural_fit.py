"""Learning the neural coupling term (``coupling.neural``) from demonstrations.

The targets are the linear model's (``coupling_fit.coupling_targets``: what
the baseline DMP lacks to follow each obstacle trial). The structure divides
out what is known, ``C_t = s [y; z; x] kappa`` with ``s = (tau |u|)^2 w_goal
f(d)``, so the network is fitted to ``kappa = [y; z; x]^T C / s`` with the
sample weight ``s^2``: the weighted least squares of ``kappa`` is the least
squares of ``C_t`` itself.

The optimiser is scikit-learn's ``MLPRegressor`` (Adam; ``tanh`` hidden
layers, a linear output). The corrective iterations are the linear model's
(DAgger): the current model is unrolled on the training scenes -- through the
DMP alone, or through the shipped controller (``executed`` =
``held_out.executed_states()``: barrier, arm points, limits, as ``dmp-oa
rollout`` runs it) -- and the states it visits are
labelled with the coupling that steers back to the demonstration; the network
is then trained further on all the data.

Only trials with one obstacle are used: with several, the target is their sum
and does not say which obstacle asked for what.
"""
from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Callable, List, Optional

import numpy as np

from dmp_obstacle_avoidance.compiled.coupling_term import CompiledCouplingTerm
from dmp_obstacle_avoidance.coupling.neural import N_INPUTS, Network, NeuralConfig, NeuralCouplingModel, obstacle_inputs
from dmp_obstacle_avoidance.coupling.safety import CouplingSafety
from dmp_obstacle_avoidance.learning.coupling_fit import TrialTargets, baseline_dmp, corrective_samples, coupling_targets
from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, DemoSet

#: a sample whose structure factor is below this share of the median one carries no information on kappa
MIN_SCALE_SHARE = 1e-4


class Samples:
    """Inputs, curvature targets and weights, growing as iterations add states."""

    def __init__(self):
        self.inputs: List[np.ndarray] = []
        self.kappa: List[np.ndarray] = []
        self.weight: List[np.ndarray] = []

    def add(self, config: NeuralConfig, Y, YD, C, tt: TrialTargets) -> int:
        obstacle = tt.trial.obstacles[0]
        inputs, scale, ay, az, ax = obstacle_inputs(config, Y, YD, obstacle, tt.goal, tt.tau)
        keep = scale > 0.0
        if not np.any(keep):
            return 0
        s = scale[keep]
        kappa = np.column_stack([np.einsum("ij,ij->i", C[keep], axis[keep]) for axis in (ay, az, ax)]) / s[:, None]
        self.inputs.append(inputs[keep])
        self.kappa.append(np.clip(kappa, -config.curvature_max, config.curvature_max))
        self.weight.append(s * s)
        return int(keep.sum())

    def arrays(self):
        X, K, W = np.vstack(self.inputs), np.vstack(self.kappa), np.concatenate(self.weight)
        useful = W > (MIN_SCALE_SHARE * np.median(W)) ** 2
        return X[useful], K[useful], W[useful] / W[useful].mean()


class NetworkFit:
    """One ``MLPRegressor`` trained on, and on again (``warm_start``), as data grows."""

    def __init__(self, config: NeuralConfig, seed: int = 0, epochs: int = 30, later_epochs: int = 10,
                 l2: float = 1e-4):
        from sklearn.neural_network import MLPRegressor
        self.config = config
        self.epochs, self.later_epochs = epochs, later_epochs
        self.mlp = MLPRegressor(hidden_layer_sizes=tuple(config.hidden), activation="tanh", solver="adam",
                                alpha=l2, batch_size=512, learning_rate_init=1e-3, max_iter=epochs,
                                tol=1e-6, n_iter_no_change=1000, random_state=seed, warm_start=True)
        self.mean = self.scale = self.out_scale = None

    def fit(self, X, K, W) -> float:
        """Train; the weighted mean squared error of kappa (1/m^2) on these samples."""
        from sklearn.exceptions import ConvergenceWarning
        # at least ~50 Adam steps an epoch, so a small set is trained as far as a large one
        self.mlp.batch_size = int(np.clip(len(X) // 50, 32, 512))
        if self.mean is None:  # the standardisation of the first data, kept so warm starts stay valid
            self.mean = X.mean(axis=0)
            self.scale = np.maximum(X.std(axis=0), 1e-6)
            self.out_scale = max(float(np.sqrt(np.average(K * K, axis=0, weights=W).mean())), 1e-6)
        else:
            self.mlp.max_iter = self.later_epochs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.mlp.fit((X - self.mean) / self.scale, K / self.out_scale, sample_weight=W)
        residual = self.network()(X) - K
        return float(np.average((residual * residual).sum(axis=1), weights=W))

    def network(self) -> Network:
        weights = [np.array(w) for w in self.mlp.coefs_]
        biases = [np.array(b) for b in self.mlp.intercepts_]
        weights[-1] = weights[-1] * self.out_scale
        biases[-1] = biases[-1] * self.out_scale
        return Network(weights, biases, self.mean, self.scale)


def learn_neural_coupling(demo_set: DemoSet, config: Optional[NeuralConfig] = None,
                          safety: Optional[CouplingSafety] = None, corrective_iterations: int = 3,
                          corrective_gain: float = 100.0, progress: Optional[Callable[[str], None]] = None,
                          seed: int = 0, epochs: int = 30, later_epochs: int = 10, executed=None,
                          obstacle_inflation: float = 0.0):
    """Baseline DMP + neural coupling model from a demonstration set: ``(dmp, model, report)``.

    ``executed``: a callable ``(dmp, model, trial_targets) -> (t, Y, YD) or None``
    that unrolls a model the way it will run (``held_out.executed_states``);
    ``None`` unrolls it through the DMP alone. ``obstacle_inflation``: learn on the obstacles
    grown by it, as the controller shows them to its coupling term (``DemoSet.grown``); the
    executed unroll gets the trial's own obstacles, which that controller grows itself."""
    config = (config or NeuralConfig()).validate()
    safety = safety or CouplingSafety(max_norm=200.0, project_orthogonal=True)
    say = progress or (lambda message: None)
    demo_set.require_avoidance()
    dmp = baseline_dmp(demo_set)
    trials = demo_set.with_obstacles()
    seen = dict(zip(map(id, trials), demo_set.grown(obstacle_inflation).with_obstacles()))
    single = [tr for tr in trials if len(tr.obstacles) == 1]
    if not single:
        raise DemonstrationError("no obstacle trials with one obstacle to learn the neural term from")
    if len(single) < len(trials):
        say(f"{len(trials) - len(single)} trials with several obstacles left out (the neural term learns one at a time)")
    targets = [coupling_targets(dmp, seen[id(tr)]) for tr in single]
    own = {id(tt): tr for tt, tr in zip(targets, single)}
    samples = Samples()
    n = sum(samples.add(config, tt.y, tt.yd, tt.target, tt) for tt in targets)
    say(f"{len(targets)} obstacle trials, {n} samples, {N_INPUTS} inputs, hidden layers {config.hidden}")
    fit = NetworkFit(config, seed, epochs, later_epochs)
    mse = fit.fit(*samples.arrays())
    say(f"fitted on the demonstrations: weighted kappa MSE {mse:.3g} 1/m^2")
    demo_mse = mse
    for iteration in range(corrective_iterations):
        model = NeuralCouplingModel(config, fit.network(), safety)
        term = CompiledCouplingTerm(model)  # the kernel's arithmetic: numpy's per-step cost is 1 ms
        added = 0
        for tt in targets:
            if executed is not None:
                states = executed(dmp, model, replace(tt, trial=own[id(tt)]))
                if states is None:
                    continue
                Y, YD, C = _labelled(tt, *states, corrective_gain)
            else:
                labelled = corrective_samples(dmp, term, tt, corrective_gain)
                if labelled is None:
                    continue
                Y, YD, C = labelled
            added += samples.add(config, Y, YD, C, tt)
        mse = fit.fit(*samples.arrays())
        say(f"corrective iteration {iteration + 1}/{corrective_iterations}: {added} unrolled states added, "
            f"weighted kappa MSE {mse:.3g}")
    metadata = {"family": "neural", "method": "mlp", "n_trials": len(targets), "corrective_iterations":
                int(corrective_iterations), "executed_corrections": executed is not None,
                "trained_shapes": sorted({tr.obstacles[0].kind for tr in single}),
                "training_mse": mse, "demo_fit_mse": demo_mse, "obstacle_inflation": float(obstacle_inflation), "seed": int(seed), "epochs": int(epochs),
                "version": 1}
    model = NeuralCouplingModel(config, fit.network(), safety, metadata)
    model.dmp = dmp
    return dmp, model, {"training_mse": mse, "demo_fit_mse": demo_mse, "samples": int(len(samples.arrays()[0]))}


def _labelled(tt: TrialTargets, t, Y, YD, gain: float):
    """States ``Y``, ``YD`` at times ``t`` labelled with the coupling that steers back to the demonstration."""
    inside = t <= tt.t[-1]
    t, Y, YD = t[inside], Y[inside], YD[inside]
    at = lambda a: np.column_stack([np.interp(t, tt.t, a[:, j]) for j in range(3)])
    kd = 2.0 * np.sqrt(gain)
    return Y, YD, at(tt.target) + tt.tau ** 2 * (gain * (at(tt.y) - Y) + kd * (at(tt.yd) - YD))
