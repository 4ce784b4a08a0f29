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


def fit_ard_sequential(X=None, t=None, max_iter: int = 3000, tol: float = 1e-3,
                       stats: Optional[GramStats] = None,
                       progress: Optional[Callable[[int, int, float], None]] = None,
                       beta_every: int = 5, alpha_tol: float = 0.1) -> ARDResult:
    """ARD by the fast marginal-likelihood maximisation of Tipping and Faul
    (2003): the same evidence and model as ``fit_ard`` (eq. 5.5-5.12), but
    built up from an empty model one regressor at a time. Each iteration takes
    the single action -- add a regressor, re-estimate one ``alpha_i`` in
    closed form, or delete one -- that raises the log evidence most; from the
    sparsity and quality factors over the Gram statistics,

        S_m = beta G_mm - beta^2 G_mA Sigma G_Am,  Q_m = beta x_m - beta^2 G_mA Sigma x_A,
        s_m, q_m = alpha_m (S_m, Q_m) / (alpha_m - S_m)  (active m; else S_m, Q_m),
        alpha_m = s_m^2 / (q_m^2 - s_m)  if q_m^2 > s_m,  else pruned (alpha_m = inf).

    The noise precision ``beta`` is re-estimated every ``beta_every``
    iterations (eq. 5.12b). **Converged** when, just after a noise update,
    either the best action raises the log evidence by less than ``tol`` nats
    per sample (``tol * N``), or no addition or deletion does and no
    re-estimate would change an ``alpha_i`` by more than ``alpha_tol`` in log
    (Tipping and Faul's rule; re-estimates alone then only polish the weights). Irrelevant regressors are
    never added, so the active set stays small where the EM updates of
    ``fit_ard`` shrink 600 correlated precisions slowly; ``progress(iteration,
    n_active, gain)`` is called every iteration."""
    stats = stats or GramStats.from_data(X, t)
    G, x, N = stats.gram, stats.xt, stats.n
    M = len(x)
    diag = np.maximum(np.diag(G).copy(), 1e-300)
    beta = 1.0 / (0.1 * stats.t_variance + np.finfo(float).eps)
    alpha = np.full(M, np.inf)
    first = int(np.argmax(x * x / diag))
    alpha[first] = diag[first] / max(x[first] ** 2 / diag[first] - 1.0 / beta, 1e-12 * diag[first])
    converged, n_iter, beta_fresh = False, 0, False
    w = np.zeros(M)
    for it in range(max_iter):
        n_iter = it + 1
        idx = np.flatnonzero(np.isfinite(alpha))
        Sigma = _sigma(G[np.ix_(idx, idx)], alpha[idx], beta)
        mu = beta * (Sigma @ x[idx])
        GA = G[:, idx]                                   # (M, |A|)
        GS = GA @ Sigma
        S = beta * diag - beta ** 2 * np.einsum("ij,ij->i", GS, GA)
        Q = beta * x - beta ** 2 * (GS @ x[idx])
        s, q = S.copy(), Q.copy()
        act = np.isfinite(alpha)
        s[act] = alpha[act] * S[act] / (alpha[act] - S[act])
        q[act] = alpha[act] * Q[act] / (alpha[act] - S[act])
        theta = q * q - s
        gain = np.full(M, -np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            add = (~act) & (theta > 0)
            gain[add] = 0.5 * ((Q[add] ** 2 - S[add]) / S[add] + np.log(S[add] / Q[add] ** 2))
            re = act & (theta > 0)
            new_alpha = np.where(theta > 0, s * s / np.where(theta > 0, theta, 1.0), np.inf)
            d = 1.0 / new_alpha[re] - 1.0 / alpha[re]
            gain[re] = 0.5 * (Q[re] ** 2 / (S[re] + 1.0 / d) - np.log1p(S[re] * d))
            delete = act & (theta <= 0)
            if act.sum() > 1:
                gain[delete] = 0.5 * (Q[delete] ** 2 / (S[delete] - alpha[delete]) - np.log1p(-S[delete] / alpha[delete]))
        gain[~np.isfinite(gain)] = -np.inf
        best = int(np.argmax(gain))
        if progress is not None:
            progress(n_iter, int(act.sum()), float(gain[best]))
        # Tipping & Faul's stopping rule: nothing worth adding or deleting, and the
        # re-estimates would move no alpha by more than ``alpha_tol`` in log
        structural = np.where(re, -np.inf, gain)
        with np.errstate(divide="ignore", invalid="ignore"):
            moves = np.abs(np.log(new_alpha[re] / alpha[re])) if re.any() else np.zeros(1)
        small = (not gain[best] > tol * N) or (not structural.max() > tol * N and float(moves.max()) < alpha_tol)
        if small and beta_fresh:
            converged = True
            w[:] = 0.0
            w[idx] = mu
            break
        if not small:
            alpha[best] = new_alpha[best] if theta[best] > 0 else np.inf
        beta_fresh = False
        if small or it % beta_every == beta_every - 1:  # converged only under a fresh noise estimate
            beta_fresh = True
            idx = np.flatnonzero(np.isfinite(alpha))
            Sigma = _sigma(G[np.ix_(idx, idx)], alpha[idx], beta)
            mu = beta * (Sigma @ x[idx])
            w[:] = 0.0
            w[idx] = mu
            gamma = 1.0 - alpha[idx] * np.diag(Sigma)
            beta = (N - gamma.sum()) / max(stats.residual(w), 1e-300)
    idx = np.flatnonzero(np.isfinite(alpha))
    Sigma = _sigma(G[np.ix_(idx, idx)], alpha[idx], beta)
    w[:] = 0.0
    w[idx] = beta * (Sigma @ x[idx])
    return ARDResult(weights=w.copy(), active=np.isfinite(alpha), alpha=alpha.copy(), noise_precision=float(beta),
                     n_iter=n_iter, converged=converged)


def fit_bounded(X=None, t=None, lam: float = 1e-2, stats: Optional[GramStats] = None, **ard_options) -> ARDResult:
    """ARD selection (the sequential algorithm), then a ridge refit (``lam``) on the active set only."""
    stats = stats or GramStats.from_data(X, t)
    ard = fit_ard_sequential(X, t, stats=stats, **ard_options)
    w = np.zeros_like(ard.weights)
    idx = np.flatnonzero(ard.active)
    if len(idx):
        sub = GramStats(stats.gram[np.ix_(idx, idx)], stats.xt[idx], stats.tt, stats.n, stats.t_sum)
        w[idx] = fit_ridge(None, None, lam=lam, stats=sub)
    return ARDResult(weights=w, active=ard.active, alpha=ard.alpha, noise_precision=ard.noise_precision,
                     n_iter=ard.n_iter, converged=ard.converged)
