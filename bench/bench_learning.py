"""ARD and ridge on 30,000 x 615 coupling features: ours vs scikit-learn's
ARDRegression / Ridge in the same run (JSON lines). Features and targets come
from a generated demonstration set, as in training. Then ``make model``'s rebuild of
the default model against the shipped file: its time, and how far its weights and
feature scales are from the shipped ones (the same library versions give the same
file; others move the weights by summation order, which the corrective iterations
amplify)."""
import time

import numpy as np
from _common import emit

from dmp_obstacle_avoidance.learning.coupling_fit import baseline_dmp, training_data
from dmp_obstacle_avoidance.learning.generator import generate_trials
from dmp_obstacle_avoidance.learning.demonstrations import DemoSet
from dmp_obstacle_avoidance.coupling.features import FeatureBasis
from dmp_obstacle_avoidance.learning.regression import GramStats, fit_ard, fit_ridge


def problem(n=30000, seed=0):
    demo_set = DemoSet(generate_trials(seed=seed, n_subjects=4))
    dmp = baseline_dmp(demo_set)
    data = training_data(dmp, FeatureBasis.default(), demo_set.with_obstacles())
    rng = np.random.default_rng(seed)
    rows = rng.permutation(len(data.T))
    Xs = data.scaled()
    return Xs[rows[:n]], data.T[rows[:n], 2], Xs[rows[n:n + 10000]], data.T[rows[n:n + 10000], 2]


def main():
    from sklearn.linear_model import ARDRegression, Ridge
    X, t, Xv, tv = problem()
    emit("learning_problem", n_samples=len(t), n_regressors=X.shape[1])
    start = time.perf_counter()
    stats = GramStats.from_data(X, t)
    ours = fit_ard(stats=stats)
    ours_s = time.perf_counter() - start
    start = time.perf_counter()
    ref = ARDRegression(fit_intercept=False).fit(X, t)
    ref_s = time.perf_counter() - start
    same = bool(np.array_equal(ours.active, ref.lambda_ < ref.threshold_lambda))
    mse = lambda w: float(np.mean((Xv @ w - tv) ** 2))
    emit("ard_fit", ours_s=round(ours_s, 3), sklearn_s=round(ref_s, 3), speedup=round(ref_s / ours_s, 1),
         same_active_set=same, active_ours=int(ours.active.sum()), active_sklearn=int((ref.lambda_ < 1e4).sum()),
         test_mse_ours=mse(ours.weights), test_mse_sklearn=mse(ref.coef_),
         iterations_ours=ours.n_iter, iterations_sklearn=int(ref.n_iter_))
    lam = 0.006 * len(t)
    start = time.perf_counter()
    w = fit_ridge(X, t, lam=lam)
    ours_s = time.perf_counter() - start
    start = time.perf_counter()
    ridge = Ridge(alpha=lam, fit_intercept=False).fit(X, t)
    ref_s = time.perf_counter() - start
    emit("ridge_fit", ours_s=round(ours_s, 3), sklearn_s=round(ref_s, 3), speedup=round(ref_s / ours_s, 2),
         max_weight_difference=float(np.abs(w - ridge.coef_).max()), test_mse_ours=mse(w), test_mse_sklearn=mse(ridge.coef_))


def default_model_rebuild():
    import tempfile
    from pathlib import Path

    from dmp_obstacle_avoidance.coupling.model_files import default_model_path, load_model_file
    from dmp_obstacle_avoidance.learning.default_model import build_default_model
    _, shipped = load_model_file(default_model_path())
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = build_default_model(Path(tmp) / "model.npz", Path(tmp) / "demos")
        seconds = time.perf_counter() - start
        _, rebuilt = load_model_file(path)
    if hasattr(shipped, "network"):  # the neural default: its network's arrays
        ours, theirs = (np.concatenate([a.reshape(-1) for a in m.network.arrays().values()]) for m in (rebuilt, shipped))
        emit("default_model_rebuild", seconds=round(seconds, 1), numpy=np.__version__, family="neural",
             weight_difference_relative=float(np.linalg.norm(ours - theirs) / np.linalg.norm(theirs)))
        return
    emit("default_model_rebuild", seconds=round(seconds, 1), numpy=np.__version__, family="linear",
         weight_difference_relative=float(np.linalg.norm(rebuilt.weights - shipped.weights)
                                          / np.linalg.norm(shipped.weights)),
         feature_scale_difference_relative=float(np.abs(rebuilt.feature_scale / shipped.feature_scale - 1).max()))


if __name__ == "__main__":
    main()
    default_model_rebuild()
