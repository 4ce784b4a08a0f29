"""ARD and ridge on 30,000 x 615 coupling features: ours vs scikit-learn's
ARDRegression / Ridge in the same run (JSON lines). Features and targets come
from a generated demonstration set, as in training."""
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


if __name__ == "__main__":
    main()
