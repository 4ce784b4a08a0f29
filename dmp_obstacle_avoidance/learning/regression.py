"""Linear regression of the coupling weights (thesis sections 5.2-5.3, 7.5).

* ``fit_ridge``: ``w = (lambda I + X^T X)^-1 X^T t`` (eq. 5.4b).
* ``fit_ard``: Bayesian regression with automatic relevance determination
  (Tipping 2001; eq. 5.5-5.12): per-weight precisions ``alpha_i`` and noise
  precision ``beta`` by evidence maximisation,

      Sigma = (A + beta X^T X)^-1,  m = beta Sigma X^T t          (5.7)
      gamma_i = 1 - alpha_i Sigma_ii                                (5.12c)
      alpha_i <- (gamma_i + 2 a1) / (m_i^2 + 2 a2)                  (5.12a)
      beta    <- (N - sum gamma + 2 b1) / (|t - X m|^2 + 2 b2)      (5.12b)

  with the weak Gamma hyper-priors ``a1 = a2 = b1 = b2 = 1e-6`` and the
  initialisation, pruning threshold and stopping rule of scikit-learn's
  ``ARDRegression``, so both select the same features. ``X^T X``, ``X^T t``
  and ``t^T t`` are computed once; every iteration works on the active set
  only (a Cholesky factorisation of an ``n_active`` square matrix), so the cost
  no longer grows with the number of samples.
* ``fit_bounded``: ARD selects the relevant features, a ridge refit on the
  active set bounds their weights. Raw ARD weights explode (Table 7.1: 1e5-1e6)
  and the unrolled DMP diverges (section 7.4); the refit keeps the sparsity and
  the fit error close to ARD's with weights of ridge magnitude.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.linalg import cho_factor, cho_solve, LinAlgError


@dataclass
class ARDResult:
    weights: np.ndarray          # (M,)
    active: np.ndarray           # (M,) bool
    alpha: np.ndarray            # (M,) weight precisions (thesis alpha_i; sklearn lambda_)
    noise_precision: float       # thesis beta (sklearn alpha_)
    n_iter: int
    converged: bool


@dataclass
class GramStats:
    """Sufficient statistics of a least-squares problem: ``X^T X``, ``X^T t``, ``t^T t``, N."""

    gram: np.ndarray
    xt: np.ndarray
    tt: float
    n: int
    t_sum: float = 0.0

    @property
    def t_variance(self) -> float:
        mean = self.t_sum / self.n
        return max(self.tt / self.n - mean * mean, 0.0)

    @classmethod
    def from_data(cls, X, t) -> "GramStats":
        X = np.asarray(X, float)
        t = np.asarray(t, float)
        if X.ndim != 2 or t.shape != (X.shape[0],):
            raise ValueError(f"X must be (N, M) and t (N,), got {X.shape} and {t.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(t))):
            raise ValueError("X and t must be finite")
        return cls(X.T @ X, X.T @ t, float(t @ t), X.shape[0], float(t.sum()))

    def __add__(self, other: "GramStats") -> "GramStats":
        """Statistics of the stacked problems (accumulate trial by trial)."""
        return GramStats(self.gram + other.gram, self.xt + other.xt, self.tt + other.tt,
                         self.n + other.n, self.t_sum + other.t_sum)

    def residual(self, w) -> float:
        """``|t - X w|^2`` without X."""
        return max(self.tt - 2.0 * float(w @ self.xt) + float(w @ self.gram @ w), 0.0)


def fit_ridge(X, t, lam: float = 1e-3, stats: Optional[GramStats] = None) -> np.ndarray:
    """Ridge regression, eq. 5.4b."""
    stats = stats or GramStats.from_data(X, t)
    if lam < 0:
        raise ValueError("lam must be >= 0")
    A = stats.gram.copy()
    A[np.diag_indices_from(A)] += lam
    try:
        return cho_solve(cho_factor(A), stats.xt)
    except LinAlgError:
        return np.linalg.lstsq(A, stats.xt, rcond=None)[0]


def _sigma(gram_active, alpha_active, beta):
    S_inv = beta * gram_active
    S_inv[np.diag_indices_from(S_inv)] += alpha_active
    try:
        factor = cho_factor(S_inv, check_finite=False)
        return cho_solve(factor, np.eye(len(S_inv)), check_finite=False)
    except LinAlgError:
        return np.linalg.pinv(S_inv, hermitian=True)


def fit_ard(X=None, t=None, max_iter: int = 300, tol: float = 1e-3, prune_alpha: float = 1e4,
            stats: Optional[GramStats] = None, progress: Optional[Callable[[int, int, float], None]] = None,
            hyper: float = 1e-6) -> ARDResult:
    """ARD regression (Tipping 2001, thesis eq. 5.5-5.12). ``prune_alpha`` is
    the precision above which a weight is pruned (sklearn's threshold_lambda);
    ``progress(iteration, n_active, change)`` is called every iteration."""
    stats = stats or GramStats.from_data(X, t)
    M = len(stats.xt)
    beta = 1.0 / (stats.t_variance + np.finfo(float).eps)  # sklearn's start: 1 / var(t)
    alpha = np.ones(M)
    active = np.ones(M, bool)
    w = np.zeros(M)
    w_old = None
    converged = False
    n_iter = 0
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        G = stats.gram[np.ix_(idx, idx)]
        S = _sigma(G, alpha[idx], beta)
        w[idx] = beta * (S @ stats.xt[idx])
        residual = stats.residual(w)
        gamma = 1.0 - alpha[idx] * np.diag(S)
        alpha[idx] = (gamma + 2.0 * hyper) / (w[idx] ** 2 + 2.0 * hyper)
        beta = (stats.n - gamma.sum() + 2.0 * hyper) / (residual + 2.0 * hyper)
        active = alpha < prune_alpha
        w[~active] = 0.0
        n_iter = it + 1
        change = np.inf if w_old is None else float(np.sum(np.abs(w_old - w)))
        if progress is not None:
            progress(n_iter, int(active.sum()), change)
        if it > 0 and change < tol:
            converged = True
            break
        w_old = w.copy()
        if not active.any():
            break
    if active.any():
        idx = np.flatnonzero(active)
        S = _sigma(stats.gram[np.ix_(idx, idx)], alpha[idx], beta)
        w[idx] = beta * (S @ stats.xt[idx])
    return ARDResult(weights=w.copy(), active=active.copy(), alpha=alpha.copy(), noise_precision=float(beta),
                     n_iter=n_iter, converged=converged)


def fit_bounded(X=None, t=None, lam: float = 1e-2, stats: Optional[GramStats] = None, **ard_options) -> ARDResult:
    """ARD selection, then a ridge refit (``lam``) on the active set only."""
    stats = stats or GramStats.from_data(X, t)
    ard = fit_ard(X, t, stats=stats, **ard_options)
    w = np.zeros_like(ard.weights)
    idx = np.flatnonzero(ard.active)
    if len(idx):
        sub = GramStats(stats.gram[np.ix_(idx, idx)], stats.xt[idx], stats.tt, stats.n, stats.t_sum)
        w[idx] = fit_ridge(None, None, lam=lam, stats=sub)
    return ARDResult(weights=w, active=ard.active, alpha=ard.alpha, noise_precision=ard.noise_precision,
                     n_iter=ard.n_iter, converged=ard.converged)
