"""Discrete Dynamic Movement Primitive (thesis ch. 3, Ijspeert et al. 2013).

Transformation system (eq. 3.1), written in the first-order form of
Ijspeert et al. 2013 with ``z = tau * ydot``::

    tau * zdot = alpha_z * (beta_z * (g - y) - z) + f(x) + C_t
    tau * ydot = z

Canonical system (eq. 3.2) with phase stopping as its coupling term ``C_c``::

    tau * xdot = -alpha_x * x / (1 + alpha_phase * |y_measured - y|^2)

which equals ``-alpha_x * x + C_c`` with ``C_c >= 0`` growing with the tracking
error, so the phase waits while the arm lags its setpoint.

Forcing term (eq. 3.3a-b)::

    f(x) = sum_i psi_i(x) w_i / sum_i psi_i(x) * x * s,
    psi_i(x) = exp(-h_i (x - c_i)^2)

with ``s = g - y0`` when amplitude scaling is on and ``s = 1`` otherwise (the
thesis form, the default). Kernel centres are equally spaced in time.

Learning (eq. 3.4, in the ``z = tau * ydot`` form of DESIGN.md section 2)::

    f_target = tau^2 * ydd - alpha_z * (beta_z * (g - y) - tau * yd)

solved by regularised least squares over all kernels at once.

Integration: semi-implicit (symplectic) Euler on ``(z, y)`` -- velocity first,
then position with the new velocity -- and the exact exponential solution for
the phase over each step. It is stable for the stiff ``alpha_z = 25`` system at
the 1 kHz control rate; ``n_substeps`` splits a long step into equal sub-steps.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from dmp_obstacle_avoidance.dmp.minimum_jerk import minimum_jerk_profile

CouplingFn = Callable[[float, np.ndarray, np.ndarray], np.ndarray]

#: Version of the ``to_dict`` layout; bumped when a key changes meaning.
DMP_DICT_VERSION = 1


@dataclass
class Trajectory:
    """A sampled trajectory: ``t`` (K,), ``y``/``yd``/``ydd`` (K, n_dims)."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    x: Optional[np.ndarray] = None


@dataclass
class DMPState:
    """The integrator state of one running movement (mutated by ``DMP.step``).

    ``goal`` is the attractor the transformation system uses now; ``goal_target``
    is where it is heading when the goal filter is on (see ``DMP.retarget``).
    ``time_scale`` (>= 1) slows the movement down online: ``DMP.step`` integrates
    with ``tau * time_scale`` (``dmp.temporal_coupling``); ``tau`` itself stays the
    movement's nominal duration.
    """

    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    x: float
    t: float
    y0: np.ndarray
    goal: np.ndarray
    goal_target: np.ndarray
    tau: float
    time_scale: float = 1.0

    def copy(self) -> "DMPState":
        return DMPState(self.y.copy(), self.yd.copy(), self.ydd.copy(), self.x, self.t,
                        self.y0.copy(), self.goal.copy(), self.goal_target.copy(),
                        self.tau, self.time_scale)


def derivatives(t: np.ndarray, y: np.ndarray, window_s: float = 0.05,
                polyorder: int = 3) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed position, velocity and acceleration of a sampled trajectory.

    A Savitzky-Golay differentiator (scipy) on a uniform resampling of the
    samples; irregular time stamps are accepted and the result is interpolated
    back onto them. ``window_s`` is the filter window in seconds.
    """
    # Imported here: scipy.signal and scipy.interpolate take about 1.5 s to import, and a node
    # that only runs a stored model never differentiates a demonstration.
    from scipy.interpolate import make_interp_spline
    from scipy.signal import savgol_filter

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if t.ndim != 1 or len(t) != len(y):
        raise ValueError("t must be (T,) and y (T, n_dims) with the same T")
    if len(t) < polyorder + 2:
        raise ValueError(f"need at least {polyorder + 2} samples, got {len(t)}")
    dts = np.diff(t)
    if np.any(dts <= 0):
        raise ValueError("time stamps must be strictly increasing")
    dt = float(np.mean(dts))
    uniform = np.allclose(dts, dt, rtol=1e-6, atol=1e-12)
    if uniform:
        tu, yu = t, y
    else:
        # Irregular stamps: resample at the mean rate through a cubic spline
        # (linear interpolation would leave kinks that the second derivative sees).
        tu = np.linspace(t[0], t[-1], len(t))
        dt = tu[1] - tu[0]
        yu = make_interp_spline(t, y, k=3, axis=0)(tu)
    window = max(polyorder + 2, int(round(window_s / dt)) | 1)
    if window % 2 == 0:
        window += 1
    window = min(window, len(tu) if len(tu) % 2 == 1 else len(tu) - 1)
    if window <= polyorder:
        raise ValueError("too few samples for the smoothing differentiator")
    ys = savgol_filter(yu, window, polyorder, deriv=0, axis=0, mode="interp")
    yd = savgol_filter(yu, window, polyorder, deriv=1, delta=dt, axis=0, mode="interp")
    ydd = savgol_filter(yu, window, polyorder, deriv=2, delta=dt, axis=0, mode="interp")
    if not uniform:
        back = lambda a: np.column_stack([np.interp(t, tu, a[:, j]) for j in range(a.shape[1])])
        ys, yd, ydd = back(ys), back(yd), back(ydd)
    return ys, yd, ydd


class DMP:
    """A discrete DMP over ``n_dims`` independent dimensions sharing one phase.

    Parameters
    ----------
    n_dims, n_basis : int
        Output dimensions and Gaussian kernels per dimension (default 50).
    alpha_z, beta_z, alpha_x : float
        Gains of eq. 3.1-3.2; defaults ``25``, ``alpha_z / 4``, ``alpha_z / 3``.
    amplitude_scaling : bool
        Multiply ``f`` by ``g - y0`` (off by default, as eq. 3.3a).
    alpha_phase : float
        Phase-stopping gain (eq. 3.2 ``C_c``); 0 disables it. Only acts when
        ``step`` is given a measured position.
    alpha_goal : float
        Goal filter gain: ``tau * gdot = alpha_goal * (g_target - g)`` after a
        ``retarget``; 0 makes a new goal take effect at once (a jump in the
        attractor, which the second-order system still turns into a smooth
        position change).
    regularization : float
        Ridge term of the forcing-term fit.
    n_substeps : int
        Semi-implicit Euler sub-steps per ``step``.
    """

    def __init__(self, n_dims: int = 3, n_basis: int = 50, alpha_z: float = 25.0,
                 beta_z: Optional[float] = None, alpha_x: Optional[float] = None,
                 amplitude_scaling: bool = False, alpha_phase: float = 0.0,
                 alpha_goal: float = 12.5, regularization: float = 1e-8,
                 n_substeps: int = 1):
        if n_dims < 1 or n_basis < 2:
            raise ValueError("n_dims must be >= 1 and n_basis >= 2")
        self.n_dims = int(n_dims)
        self.n_basis = int(n_basis)
        self.alpha_z = float(alpha_z)
        self.beta_z = float(alpha_z / 4.0 if beta_z is None else beta_z)
        self.alpha_x = float(alpha_z / 3.0 if alpha_x is None else alpha_x)
        self.amplitude_scaling = bool(amplitude_scaling)
        self.alpha_phase = float(alpha_phase)
        self.alpha_goal = float(alpha_goal)
        self.regularization = float(regularization)
        self.n_substeps = int(n_substeps)
        for name in ("alpha_z", "beta_z", "alpha_x"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if self.alpha_phase < 0 or self.alpha_goal < 0 or self.n_substeps < 1:
            raise ValueError("alpha_phase, alpha_goal must be >= 0 and n_substeps >= 1")
        # Centres equally spaced in normalised time s in [0, 1]: c_i = exp(-alpha_x s_i).
        self.centers = np.exp(-self.alpha_x * np.linspace(0.0, 1.0, self.n_basis))
        spacing = np.abs(np.diff(self.centers))
        spacing = np.append(spacing, spacing[-1])
        # Neighbouring kernels cross at half height.
        self.widths = 4.0 * np.log(2.0) / spacing ** 2
        self.weights = np.zeros((self.n_dims, self.n_basis))
        self.y0 = np.zeros(self.n_dims)
        self.goal = np.zeros(self.n_dims)
        self.tau = 1.0
        self.fitted = False
        self._psi = np.empty(self.n_basis)  # scratch buffer for step()

    @classmethod
    def minimum_jerk(cls, duration: float = 1.0, n_dims: int = 3, **kwargs) -> "DMP":
        """A DMP whose shape is the minimum-jerk straight reach (Flash & Hogan
        1985) for *any* start and goal: learnt with amplitude scaling from a
        reach that moves every dimension by one unit."""
        kwargs.setdefault("amplitude_scaling", True)
        dmp = cls(n_dims=n_dims, **kwargs)
        t = np.linspace(0.0, duration, max(200, int(duration * 1000)))
        shape, sd, sdd = minimum_jerk_profile(t / duration)
        sd, sdd = sd / duration, sdd / duration ** 2
        ones = np.ones(n_dims)
        return dmp.fit(t, np.outer(shape, ones), np.outer(sd, ones), np.outer(sdd, ones))

    # ------------------------------------------------------------------ basis
    def basis(self, x: np.ndarray) -> np.ndarray:
        """Normalised, phase-weighted kernel activations ``psi_i x / sum psi`` (T, n_basis)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        psi = np.exp(-self.widths * (x[:, None] - self.centers) ** 2)
        return psi * (x / np.maximum(psi.sum(axis=1), 1e-300))[:, None]

    def phase(self, t: np.ndarray, tau: Optional[float] = None) -> np.ndarray:
        """Open-loop phase ``x(t) = exp(-alpha_x t / tau)`` (eq. 3.2 with C_c = 0)."""
        tau = self.tau if tau is None else tau
        return np.exp(-self.alpha_x * np.asarray(t, dtype=float) / tau)

    def _scale(self, y0: np.ndarray, goal: np.ndarray) -> np.ndarray:
        if not self.amplitude_scaling:
            return np.ones(self.n_dims)
        return goal - y0

    # ---------------------------------------------------------------- fitting
    def forcing_target(self, t: np.ndarray, y: np.ndarray, yd: np.ndarray,
                       ydd: np.ndarray, tau: float, goal: np.ndarray) -> np.ndarray:
        """``f_target = tau^2 ydd - alpha_z (beta_z (g - y) - tau yd)`` (eq. 3.4)."""
        return tau ** 2 * ydd - self.alpha_z * (self.beta_z * (goal - y) - tau * yd)

    def _prepare_demo(self, t, y, yd=None, ydd=None):
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if y.shape[1] != self.n_dims:
            raise ValueError(f"demo has {y.shape[1]} dims, DMP has {self.n_dims}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ValueError("demo contains NaN or inf")
        if yd is None or ydd is None:
            # start and goal then come from the smoothed positions (sensor noise stays out of g - y0)
            y, yd, ydd = derivatives(t, y)
        t = t - t[0]
        tau = float(t[-1])
        if tau <= 0:
            raise ValueError("demo duration must be > 0")
        return t, y, np.asarray(yd, float), np.asarray(ydd, float), tau

    def fit(self, t, y, yd=None, ydd=None) -> "DMP":
        """Learn the forcing term from one demonstration (eq. 3.4)."""
        return self.fit_many([(t, y) if yd is None else (t, y, yd, ydd)])

    def fit_many(self, demos: Sequence[Tuple]) -> "DMP":
        """Learn one forcing term from several demos ``(t, y[, yd, ydd])``.

        Each demo uses its own duration (``tau``), start and goal; the stored
        ``y0``, ``goal`` and ``tau`` (rollout defaults) are their means.
        """
        if len(demos) == 0:
            raise ValueError("fit_many needs at least one demo")
        # With amplitude scaling the forcing term is ``f(x) (g - y0)`` per axis, so the fit
        # minimises its error in the demo's own units: a demo weighs in with its
        # amplitude squared per axis, and an axis that barely moves (whose normalised
        # target would be noise over a tiny amplitude) carries no weight.
        grams = np.zeros((self.n_dims, self.n_basis, self.n_basis))
        rhs = np.zeros((self.n_dims, self.n_basis))
        starts, goals, taus = [], [], []
        for demo in demos:
            t, y, yd, ydd, tau = self._prepare_demo(*demo)
            y0, goal = y[0], y[-1]
            target = self.forcing_target(t, y, yd, ydd, tau, goal)
            scale = self._scale(y0, goal)
            X = self.basis(self.phase(t, tau))
            gram = X.T @ X
            grams += scale[:, None, None] ** 2 * gram
            rhs += scale[:, None] * (X.T @ target).T
            starts.append(y0)
            goals.append(goal)
            taus.append(tau)
        self.weights = np.zeros((self.n_dims, self.n_basis))
        for axis in range(self.n_dims):
            gram = grams[axis]
            if not np.any(gram):
                continue  # no demo moves along this axis: no shape to learn
            gram[np.diag_indices_from(gram)] += self.regularization * max(1.0, np.trace(gram) / len(gram))
            self.weights[axis] = np.linalg.solve(gram, rhs[axis])
        self.y0 = np.mean(starts, axis=0)
        self.goal = np.mean(goals, axis=0)
        self.tau = float(np.mean(taus))
        self.fitted = True
        return self

    # ---------------------------------------------------------------- running
    def start(self, y0=None, goal=None, tau: Optional[float] = None,
              yd0=None) -> DMPState:
        """A state at the start of a movement: phase 1, at ``y0`` (and ``yd0``, default rest)."""
        y0 = self.y0.copy() if y0 is None else np.array(y0, dtype=float).reshape(self.n_dims)
        goal = self.goal.copy() if goal is None else np.array(goal, dtype=float).reshape(self.n_dims)
        tau = self.tau if tau is None else float(tau)
        if not (np.all(np.isfinite(y0)) and np.all(np.isfinite(goal))):
            raise ValueError("start and goal must be finite")
        if not np.isfinite(tau) or tau <= 0:
            raise ValueError(f"tau must be finite and > 0, got {tau}")
        yd = np.zeros(self.n_dims) if yd0 is None else np.array(yd0, dtype=float).reshape(self.n_dims)
        return DMPState(y=y0.copy(), yd=yd, ydd=np.zeros(self.n_dims), x=1.0, t=0.0,
                        y0=y0, goal=goal.copy(), goal_target=goal.copy(), tau=tau)

    def retarget(self, state: DMPState, goal) -> DMPState:
        """Move the goal of a running movement; the attractor follows it through
        the goal filter (``alpha_goal``) or jumps when ``alpha_goal == 0``."""
        goal = np.array(goal, dtype=float).reshape(self.n_dims)
        if not np.all(np.isfinite(goal)):
            raise ValueError("goal must be finite")
        state.goal_target = goal
        if self.alpha_goal == 0.0:
            state.goal = goal.copy()
        return state

    def step(self, state: DMPState, dt: float, coupling_term=None,
             y_measured=None, alpha_phase: Optional[float] = None) -> DMPState:
        """Advance ``state`` by ``dt`` seconds in place and return it.

        ``coupling_term`` is ``C_t`` of eq. 3.1 (n_dims,), held over the step;
        ``y_measured`` drives phase stopping (eq. 3.2) when ``alpha_phase``
        (this call's, else the DMP's) is > 0.
        """
        if dt <= 0:
            return state
        alpha_phase = self.alpha_phase if alpha_phase is None else float(alpha_phase)
        h = dt / self.n_substeps
        tau = state.tau * state.time_scale
        for _ in range(self.n_substeps):
            x = state.x
            np.subtract(x, self.centers, out=self._psi)
            np.square(self._psi, out=self._psi)
            np.multiply(self._psi, -self.widths, out=self._psi)
            np.exp(self._psi, out=self._psi)
            total = self._psi.sum()
            f = self.weights @ self._psi
            f *= x / total if total > 1e-300 else 0.0
            if self.amplitude_scaling:
                f *= state.goal - state.y0
            z = tau * state.yd
            zd = self.alpha_z * (self.beta_z * (state.goal - state.y) - z) + f
            if coupling_term is not None:
                zd += coupling_term
            zd /= tau
            z = z + h * zd
            state.ydd = zd / tau
            state.yd = z / tau
            state.y = state.y + h * state.yd
            slow = 1.0
            if alpha_phase > 0.0 and y_measured is not None:
                err = y_measured - state.y
                slow = 1.0 / (1.0 + alpha_phase * float(err @ err))
            state.x = x * np.exp(-self.alpha_x * slow * h / tau)
            if self.alpha_goal > 0.0:
                state.goal = state.goal + (h * self.alpha_goal / tau) * (state.goal_target - state.goal)
            state.t += h
        return state

    def preview(self, state: DMPState, horizon: float, points: int = 40) -> np.ndarray:
        """Positions (points + 1, n_dims) of the movement from ``state`` over the
        next ``horizon`` seconds without coupling; ``state`` is not changed."""
        state = state.copy()
        dt = max(horizon / max(points, 1), 1e-3)
        out = np.empty((points + 1, self.n_dims))
        out[0] = state.y
        for i in range(1, points + 1):
            self.step(state, dt)
            out[i] = state.y
        return out

    def rollout(self, dt: float = 0.001, y0=None, goal=None, tau: Optional[float] = None,
                coupling: Optional[CouplingFn] = None,
                duration: Optional[float] = None) -> Trajectory:
        """Integrate a whole movement with ``step`` (so both agree exactly).

        ``coupling(t, y, yd) -> C_t`` is evaluated at the start of each step;
        ``duration`` defaults to ``tau``.
        """
        state = self.start(y0, goal, tau)
        duration = state.tau if duration is None else float(duration)
        if not np.isfinite(duration) or duration < 0:
            raise ValueError("duration must be finite and >= 0")
        n = int(round(duration / dt)) + 1
        ts = np.empty(n)
        ys = np.empty((n, self.n_dims))
        yds = np.empty((n, self.n_dims))
        ydds = np.empty((n, self.n_dims))
        xs = np.empty(n)
        for i in range(n):
            if i > 0:
                ct = None if coupling is None else np.asarray(
                    coupling(state.t, state.y, state.yd), dtype=float)
                self.step(state, dt, ct)
            ts[i], xs[i] = state.t, state.x
            ys[i], yds[i], ydds[i] = state.y, state.yd, state.ydd
        return Trajectory(t=ts, y=ys, yd=yds, ydd=ydds, x=xs)

    # ---------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        """Plain numbers and arrays only (for ``.npz`` model files)."""
        return {
            "version": DMP_DICT_VERSION,
            "n_dims": self.n_dims, "n_basis": self.n_basis,
            "alpha_z": self.alpha_z, "beta_z": self.beta_z, "alpha_x": self.alpha_x,
            "amplitude_scaling": self.amplitude_scaling, "alpha_phase": self.alpha_phase,
            "alpha_goal": self.alpha_goal, "regularization": self.regularization,
            "n_substeps": self.n_substeps,
            "weights": self.weights.copy(), "y0": self.y0.copy(), "goal": self.goal.copy(),
            "tau": self.tau, "fitted": self.fitted,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "DMP":
        try:
            version = int(np.asarray(data.get("version", DMP_DICT_VERSION)))
            if version != DMP_DICT_VERSION:
                raise ValueError(f"unsupported DMP layout version {version}")
            scalar = lambda k: np.asarray(data[k]).item()
            dmp = cls(n_dims=int(scalar("n_dims")), n_basis=int(scalar("n_basis")),
                      alpha_z=float(scalar("alpha_z")), beta_z=float(scalar("beta_z")),
                      alpha_x=float(scalar("alpha_x")),
                      amplitude_scaling=bool(scalar("amplitude_scaling")),
                      alpha_phase=float(scalar("alpha_phase")),
                      alpha_goal=float(scalar("alpha_goal")),
                      regularization=float(scalar("regularization")),
                      n_substeps=int(scalar("n_substeps")))
            weights = np.asarray(data["weights"], dtype=float)
            if weights.shape != (dmp.n_dims, dmp.n_basis):
                raise ValueError(f"weights have shape {weights.shape}, expected {(dmp.n_dims, dmp.n_basis)}")
            dmp.weights = weights.copy()
            dmp.y0 = np.asarray(data["y0"], dtype=float).reshape(dmp.n_dims)
            dmp.goal = np.asarray(data["goal"], dtype=float).reshape(dmp.n_dims)
            dmp.tau = float(scalar("tau"))
            dmp.fitted = bool(scalar("fitted"))
        except KeyError as exc:
            raise ValueError(f"DMP data is missing key {exc}") from None
        if not (np.all(np.isfinite(dmp.weights)) and np.isfinite(dmp.tau) and dmp.tau > 0):
            raise ValueError("DMP data holds non-finite weights or a bad tau")
        return dmp
