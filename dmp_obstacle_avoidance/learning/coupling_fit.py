"""Learning a coupling term from demonstrations (thesis 5.2-5.3, 7.2-7.5).

1. A baseline DMP from the obstacle-free trials (amplitude scaling on, so one
   forcing term serves every start and goal of the set-up).
2. Along every obstacle trial, with the trial's own tau, start and goal::

       C_target = tau^2 ydd - alpha_z (beta_z (g - y) - tau yd) - f(x)

   (DESIGN.md section 2; x the open-loop phase of the trial).
3. Features along the trial states, one regression per output axis over all
   regressors (three components of every feature, section 5.2), on
   standardised regressors (column RMS), with ridge, ARD or the bounded fit.
4. Corrective iterations (DAgger, Ross et al. 2011): unrolled, a model fitted
   on the demonstrated states meets states the demos never visit -- in the
   demos the coupling grows *while* the hand already rises, so a hand that has
   not yet risen gets too little of it, and the DMP passes on the wrong side
   (section 7.4's feedback loop; measured: 12 of 19 held-out sphere trials
   collided). Each iteration unrolls the current model on the training scenes
   and labels the visited states with the coupling that steers back to the
   demonstration, ``C_target(t) + tau^2 (K_p (y_demo - y) + K_d (yd_demo - yd))``;
   the aggregated data is refitted. Two iterations (the default) removed them:
   0 of 57 held-out sphere, box and ellipsoid trials collide.
5. Every model is judged by unrolling it (section 7.4), not only by its fit.

Regularisation strengths are per sample (``lambda = ridge_lam * N``), so they
keep their meaning as corrective iterations add data.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from dmp_obstacle_avoidance.coupling import CouplingModel, CouplingSafety
from dmp_obstacle_avoidance.coupling.unroll import unroll
from dmp_obstacle_avoidance.learning.demonstrations import DemonstrationError, DemoSet, Trial
from dmp_obstacle_avoidance.dmp import DMP, derivatives
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.learning.regression import GramStats, fit_ard, fit_ard_sequential, fit_bounded, fit_ridge
from dmp_obstacle_avoidance.geometry.shapes import min_signed_distance

#: ridge (eq. 5.4b); ard: Tipping & Faul's sequential evidence maximisation; ard_em: the EM updates of
#: eq. 5.12 (scikit-learn's ARDRegression); bounded: ARD's selection with a ridge refit
METHODS = ("ridge", "ard", "ard_em", "bounded")
#: ``per_axis``: each output axis regresses on all three components of every
#: feature (thesis 5.2, 615 weights by default). ``shared``: one gamma per vector
#: feature for all axes, the form of eq. 5.1b (205 weights): rotation-equivariant,
#: so what is learnt on one path and direction carries over to the others.
STRUCTURES = ("per_axis", "shared")


def baseline_dmp(demo_set: DemoSet, n_basis: int = 50) -> DMP:
    baselines = demo_set.baseline()
    if not baselines:
        raise DemonstrationError("the demonstration set has no baseline (obstacle-free) trials")
    dmp = DMP(n_dims=3, n_basis=n_basis, amplitude_scaling=True)
    return dmp.fit_many([(tr.t, tr.y) for tr in baselines])


@dataclass
class TrialTargets:
    trial: Trial
    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    target: np.ndarray   # (T, 3) C_target
    tau: float
    goal: np.ndarray


def coupling_targets(dmp: DMP, trial: Trial) -> TrialTargets:
    y, yd, ydd = derivatives(trial.t, trial.y)
    tau = trial.duration
    y0, goal = y[0], y[-1]
    x = dmp.phase(trial.t, tau)
    f = (dmp.basis(x) @ dmp.weights.T) * dmp._scale(y0, goal)
    target = dmp.forcing_target(trial.t, y, yd, ydd, tau, goal) - f
    return TrialTargets(trial, trial.t, y, yd, target, tau, goal)


@dataclass
class TrainingData:
    X: np.ndarray        # (N, n_regressors), unscaled
    T: np.ndarray        # (N, 3)
    scale: np.ndarray    # (n_regressors,)
    targets: List[TrialTargets]

    def scaled(self) -> np.ndarray:
        return self.X / self.scale


def training_data(dmp: DMP, basis: FeatureBasis, trials: List[Trial], structure: str = "per_axis") -> TrainingData:
    rows, outs, targets = [], [], []
    for trial in trials:
        tt = coupling_targets(dmp, trial)
        phis = basis.evaluate_batch(tt.y, tt.yd, trial.obstacles, goal=tt.goal, tau=tt.tau)
        rows.append(phis.reshape(len(phis), -1))
        outs.append(tt.target)
        targets.append(tt)
    if not rows:
        raise DemonstrationError("no obstacle trials to learn from")
    X = np.vstack(rows)
    scale = np.sqrt(np.mean(X * X, axis=0))
    if structure == "shared":  # one scale per vector feature keeps the model equivariant
        scale = np.repeat(np.sqrt(np.mean(scale.reshape(-1, 3) ** 2, axis=1)), 3)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return TrainingData(X, np.vstack(outs), scale, targets)


class NormalEquations:
    """Accumulated ``X^T X``, ``X^T T``, ``T^T T`` of scaled regressors, for three axes."""

    def __init__(self, n_regressors: int):
        self.gram = np.zeros((n_regressors, n_regressors))
        self.xt = np.zeros((n_regressors, 3))
        self.tt = np.zeros(3)
        self.t_sum = np.zeros(3)
        self.n = 0

    def add(self, Xs: np.ndarray, T: np.ndarray):
        self.gram += Xs.T @ Xs
        self.xt += Xs.T @ T
        self.tt += np.einsum("ij,ij->j", T, T)
        self.t_sum += T.sum(axis=0)
        self.n += len(T)

    def axis(self, a: int) -> GramStats:
        return GramStats(self.gram, self.xt[:, a], float(self.tt[a]), self.n, float(self.t_sum[a]))

    def shared(self) -> GramStats:
        """The stacked three-axis problem of one gamma per vector feature:
        regressor index 3 j + a holds component a of feature j."""
        m = self.gram.shape[0] // 3
        g = self.gram.reshape(m, 3, m, 3)
        gram = np.einsum("iaja->ij", g)
        xt = np.einsum("iaa->i", self.xt.reshape(m, 3, 3))
        return GramStats(gram, xt, float(self.tt.sum()), 3 * self.n, float(self.t_sum.sum()))


@dataclass
class AxisReport:
    w_min: float
    w_max: float
    mse: float
    active: int


def hand_tuned_prior(basis: FeatureBasis, gamma=(1000.0, 1000.0, 10.0), k: float = 2.0,
                     beta: float = 20.0 / np.pi) -> np.ndarray:
    """The hand-tuned eq. 5.1b model as raw weights (3, M) of ``basis``
    (``None`` when the basis lacks its features)."""
    try:
        rows = [basis.grid_index(0, k, beta), basis.grid_index(1, k, beta), basis.phi3_index(k)]
    except ValueError:
        return None
    weights = np.zeros((3, basis.n_regressors))
    for g, j in zip(gamma, rows):
        for a in range(3):
            weights[a, 3 * j + a] = g
    return weights


def _shifted(stats: GramStats, w0: np.ndarray) -> GramStats:
    """The problem in ``w - w0``: ridge on it shrinks towards ``w0``, not zero."""
    xt = stats.xt - stats.gram @ w0
    tt = stats.tt - 2.0 * float(w0 @ stats.xt) + float(w0 @ stats.gram @ w0)
    return GramStats(stats.gram, xt, max(tt, 0.0), stats.n, stats.t_sum)


def _fit_one(stats: GramStats, method: str, lam: float, callback, ard_options, prior=None) -> np.ndarray:
    if method == "ridge":
        if prior is not None:
            return prior + fit_ridge(None, None, lam=lam, stats=_shifted(stats, prior))
        return fit_ridge(None, None, lam=lam, stats=stats)
    if method == "ard":
        result = fit_ard_sequential(stats=stats, progress=callback, **ard_options)
    elif method == "ard_em":
        result = fit_ard(stats=stats, progress=callback, **ard_options)
    else:
        result = fit_bounded(stats=stats, lam=lam, progress=callback, **ard_options)
    if callback is not None:
        callback.finished(result)
    return result.weights


def _ard_progress(progress, label: str, every: int = 25):
    """An ARD callback that reports every ``every`` iterations (and the first)."""
    class Report:
        def __call__(self, iteration, n_active, change):
            if iteration == 1 or iteration % every == 0:
                progress(f"{label}: ARD iteration {iteration}, {n_active} active, step {change:.3g}")

        def finished(self, result):
            how = "converged" if result.converged else "stopped (iteration limit)"
            progress(f"{label}: ARD {how} after {result.n_iter} iterations, "
                     f"{int(result.active.sum())} of {len(result.active)} regressors active")
    return Report()


def fit_weights(equations: NormalEquations, method: str = "bounded", ridge_lam: float = 0.006,
                progress: Optional[Callable[[str], None]] = None, structure: str = "per_axis",
                prior: Optional[np.ndarray] = None, **ard_options):
    """Weights (3, M) on the scaled regressors, and a Table 7.1 row per axis."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if structure not in STRUCTURES:
        raise ValueError(f"structure must be one of {STRUCTURES}, got {structure!r}")
    lam = ridge_lam * equations.n
    if structure == "shared":
        callback = None if progress is None else _ard_progress(progress, "shared")
        shared_prior = None if prior is None else prior[0, 0::3]
        gamma = _fit_one(equations.shared(), method, 3 * lam, callback, ard_options, shared_prior)
        weights = np.zeros((3, equations.gram.shape[0]))
        for a in range(3):
            weights[a, a::3] = gamma
        reports = []
        for a in range(3):
            stats = equations.axis(a)
            w = weights[a]
            reports.append(AxisReport(float(gamma.min()), float(gamma.max()), float(stats.residual(w) / stats.n),
                                      int(np.count_nonzero(gamma))))
        return weights, reports
    weights = np.zeros((3, equations.gram.shape[0]))
    reports = []
    for axis in range(3):
        stats = equations.axis(axis)
        callback = None
        if progress is not None:
            callback = _ard_progress(progress, f"axis {'xyz'[axis]}")
        w = _fit_one(stats, method, lam, callback, ard_options, None if prior is None else prior[axis])
        weights[axis] = w
        residual = stats.residual(w) / stats.n
        reports.append(AxisReport(float(w.min()), float(w.max()), float(residual), int(np.count_nonzero(w))))
    return weights, reports


def corrective_samples(dmp: DMP, model: CouplingModel, tt: TrialTargets, gain: float = 100.0, dt: float = 0.004):
    """States the model visits when unrolled in a training scene, labelled with
    the coupling that steers back to the demonstration: ``(Y, YD, C)``."""
    traj = unroll(dmp, model, tt.y[0], tt.goal, tt.tau, tt.trial.obstacles, dt=dt, duration_factor=1.0)
    if not np.all(np.isfinite(traj.y)):
        return None
    at = lambda a: np.column_stack([np.interp(traj.t, tt.t, a[:, j]) for j in range(3)])
    kd = 2.0 * np.sqrt(gain)  # critically damped return to the demonstration
    target = at(tt.target) + tt.tau ** 2 * (gain * (at(tt.y) - traj.y) + kd * (at(tt.yd) - traj.yd))
    return traj.y, traj.yd, target


def learn_coupling(demo_set: DemoSet, basis: Optional[FeatureBasis] = None, method: str = "ridge",
                   safety: Optional[CouplingSafety] = None, corrective_iterations: int = 2,
                   corrective_gain: float = 100.0, progress: Optional[Callable[[str], None]] = None,
                   structure: str = "per_axis", prior: str = "none", obstacle_inflation: float = 0.0,
                   **fit_options):
    """Baseline DMP + coupling model from a demonstration set.

    ``obstacle_inflation``: learn on the obstacles grown by it, as a controller with that
    ``obstacle_inflation`` shows them to its coupling term (``DemoSet.grown``).

    ``safety`` defaults to the clamp plus the orthogonal projection: unrolled
    without it, learnt weights (which mix feature components across axes)
    inject energy and some DMPs diverge (measured: 4 of 19 held-out trials)."""
    basis = basis or FeatureBasis.default()
    safety = safety or CouplingSafety(max_norm=200.0, project_orthogonal=True)
    say = progress or (lambda message: None)
    demo_set.require_avoidance()
    dmp = baseline_dmp(demo_set)
    demo_set = demo_set.grown(obstacle_inflation)
    data = training_data(dmp, basis, demo_set.with_obstacles(), structure)
    fit_options["structure"] = structure
    if prior == "hand_tuned" and method == "ridge":
        raw = hand_tuned_prior(basis)
        if raw is not None:  # weights act on scaled regressors: W_scaled = W_raw * scale
            fit_options["prior"] = raw * data.scale
    elif prior not in ("hand_tuned", "none"):
        raise ValueError(f"prior must be 'hand_tuned' or 'none', got {prior!r}")
    equations = NormalEquations(basis.n_regressors)
    equations.add(data.scaled(), data.T)
    say(f"{len(data.targets)} obstacle trials, {len(data.T)} samples, {basis.n_regressors} regressors")
    weights, reports = fit_weights(equations, method, progress=progress, **fit_options)
    demo_reports = reports
    for iteration in range(corrective_iterations):
        model = CouplingModel(basis, weights, data.scale, safety=safety)
        added = 0
        for tt in data.targets:
            samples = corrective_samples(dmp, model, tt, corrective_gain)
            if samples is None:
                continue
            Y, YD, C = samples
            phis = basis.evaluate_batch(Y, YD, tt.trial.obstacles, goal=tt.goal, tau=tt.tau)
            equations.add(phis.reshape(len(phis), -1) / data.scale, C)
            added += len(C)
        say(f"corrective iteration {iteration + 1}/{corrective_iterations}: {added} unrolled states added")
        weights, reports = fit_weights(equations, method, progress=progress, **fit_options)
    metadata = {"method": method, "structure": structure, "obstacle_inflation": float(obstacle_inflation), "prior": prior if "prior" in fit_options else "none", "n_samples": int(equations.n), "n_trials": len(data.targets),
                "corrective_iterations": int(corrective_iterations),
                "trained_shapes": sorted({o.kind for tt in data.targets for o in tt.trial.obstacles}),
                "training_mse": [r.mse for r in reports], "active": [r.active for r in reports],
                "w_min": [r.w_min for r in reports], "w_max": [r.w_max for r in reports],
                "demo_fit_mse": [r.mse for r in demo_reports], "version": 1}
    model = CouplingModel(basis, weights, data.scale, safety=safety, metadata=metadata)
    model.dmp = dmp
    return dmp, model, reports, data


@dataclass
class UnrollResult:
    t: np.ndarray
    y: np.ndarray
    ydd: np.ndarray
    nmse: np.ndarray          # (3,) over the demo's duration
    min_clearance: float
    goal_error: float
    diverged: bool


def unrolled_nmse(t, y, trial_t, trial_y, duration: float) -> np.ndarray:
    """NMSE per axis (thesis 7.4) of an unrolled path ``(t, y)`` against the (smoothed)
    demonstration ``(trial_t, trial_y)`` over its ``duration``: the error's mean square
    over the demonstration's variance on that axis."""
    inside = t <= duration
    demo = np.column_stack([np.interp(t[inside], trial_t, trial_y[:, j]) for j in range(trial_y.shape[1])])
    err = y[inside] - demo
    return np.mean(err ** 2, axis=0) / np.maximum(np.var(demo, axis=0), 1e-12)


def evaluate_trial(dmp: DMP, model: CouplingModel, trial: Trial, dt: float = 0.002) -> UnrollResult:
    y, _, _ = derivatives(trial.t, trial.y)
    start, goal, tau = y[0], y[-1], trial.duration
    traj = unroll(dmp, model, start, goal, tau, trial.obstacles, dt)
    nmse = unrolled_nmse(traj.t, traj.y, trial.t, y, tau)
    finite = np.all(np.isfinite(traj.y))
    clearance = float(min_signed_distance(trial.obstacles, traj.y).min()) if finite else -np.inf
    goal_error = float(np.linalg.norm(traj.y[-1] - goal)) if finite else np.inf
    diverged = (not finite) or goal_error > 0.05 or float(np.abs(traj.y - goal).max()) > 2.0
    return UnrollResult(traj.t, traj.y, traj.ydd, nmse, clearance, goal_error, diverged)
