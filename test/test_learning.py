"""Regression: ridge, ARD (against scikit-learn), bounded fit."""
import numpy as np
import pytest

from dmp_obstacle_avoidance.learning.regression import GramStats, fit_ard, fit_ard_sequential, fit_bounded, fit_ridge


def sparse_problem(seed=0, n=3000, m=100, noise=0.1):
    """Noisy, strongly collinear regressors with a 5-sparse truth."""
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, 20))
    X = np.hstack([Z, Z @ rng.normal(size=(20, m - 20)) * 0.5 + 0.01 * rng.normal(size=(n, m - 20))])
    w = np.zeros(m)
    w[[1, 5, 9, 25, m - 3]] = [2.0, -3.0, 1.5, 0.8, -1.0]
    return X, X @ w + noise * rng.normal(size=n), w


def test_ard_recovers_sparse_truth_where_ridge_does_not():
    X, t, truth = sparse_problem()
    ard = fit_ard(X, t)
    assert set(np.flatnonzero(ard.active)) == {1, 5, 9, 25, 97}
    assert np.abs(ard.weights - truth).max() < 0.02
    ridge = fit_ridge(X, t, lam=1e-3)
    assert np.abs(ridge - truth).max() > 0.5  # collinearity spreads ridge's weights
    assert np.count_nonzero(np.abs(ridge) > 0.05) > 20
    assert ard.converged and ard.noise_precision == pytest.approx(1 / 0.1 ** 2, rel=0.2)


def test_ard_matches_scikit_learn():
    sklearn = pytest.importorskip("sklearn.linear_model")
    for seed in (1, 2):
        X, t, _ = sparse_problem(seed, n=800, m=60, noise=0.3)
        ours = fit_ard(X, t)
        ref = sklearn.ARDRegression(fit_intercept=False).fit(X, t)
        assert np.array_equal(ours.active, ref.lambda_ < 1e4)
        assert np.allclose(ours.weights, ref.coef_, atol=1e-8)
        assert ours.n_iter == ref.n_iter_
        held_X, held_t, _ = sparse_problem(seed + 10, n=400, m=60, noise=0.3)
        assert np.mean((held_X @ ours.weights - held_t) ** 2) == pytest.approx(
            np.mean((ref.predict(held_X) - held_t) ** 2), rel=1e-6)


def test_bounded_fit_keeps_ard_selection_with_bounded_weights():
    X, t, _ = sparse_problem(3)
    X = X * np.r_[np.full(50, 1e-3), np.ones(50)]  # badly scaled columns blow ARD weights up
    ard = fit_ard_sequential(X, t)
    bounded = fit_bounded(X, t, lam=10.0)
    assert np.array_equal(bounded.active, ard.active)
    assert np.abs(bounded.weights).max() < np.abs(ard.weights).max()
    assert np.all(bounded.weights[~bounded.active] == 0)


def test_gram_statistics_give_the_same_residual():
    X, t, _ = sparse_problem(4, n=200, m=40)
    stats = GramStats.from_data(X, t)
    w = np.random.default_rng(0).normal(size=40)
    assert stats.residual(w) == pytest.approx(float(np.sum((t - X @ w) ** 2)), rel=1e-9)
    both = GramStats.from_data(X[:100], t[:100]) + GramStats.from_data(X[100:], t[100:])
    assert np.allclose(both.gram, stats.gram) and both.t_variance == pytest.approx(np.var(t))
    with pytest.raises(ValueError, match="finite"):
        GramStats.from_data(np.full((3, 2), np.nan), np.zeros(3))


def test_ridge_towards_a_prior():
    from dmp_obstacle_avoidance.learning.coupling_fit import _fit_one
    X, t, truth = sparse_problem(5, n=500, m=40)
    stats = GramStats.from_data(X, t)
    prior = np.full(40, 0.3)
    far = _fit_one(stats, "ridge", 1e12, None, {}, prior)
    assert np.allclose(far, prior, atol=1e-6)  # infinite shrinkage: the prior itself
    near = _fit_one(stats, "ridge", 1e-9, None, {}, prior)
    assert np.allclose(near, np.linalg.lstsq(X, t, rcond=None)[0], atol=1e-5)  # none: least squares


@pytest.mark.parametrize("seed", [0, 1])
def test_sequential_ard_recovers_the_known_weights_and_converges(seed):
    """Tipping & Faul's sequential ARD on the known-weight problem: the five true regressors with their
    weights, anything else it keeps near zero, converged well before the iteration limit."""
    X, t, truth = sparse_problem(seed)
    ard = fit_ard_sequential(X, t)
    assert ard.converged and ard.n_iter < 100
    assert set(np.flatnonzero(truth)) <= set(np.flatnonzero(ard.active))
    assert np.abs(ard.weights - truth).max() < 0.02
    assert ard.active.sum() <= 12 and np.abs(ard.weights[truth == 0]).max() < 0.02
    assert ard.noise_precision == pytest.approx(1 / 0.1 ** 2, rel=0.1)
    # the same evidence as the EM updates: both explain the data to the noise level
    em = fit_ard(X, t)
    assert np.mean((X @ ard.weights - t) ** 2) == pytest.approx(np.mean((X @ em.weights - t) ** 2), rel=0.05)
