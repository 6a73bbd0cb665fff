"""Generic grey-box fitting: output-error least squares of any model over test days.

:class:`GreyBoxFitter` fits the free :class:`~thermid.sim.parameters.Parameter`\\ s of a
model to one or more :class:`~thermid.ident.problem.Replayable`\\ s by free-run
simulation (output error, the objective of §4.1: "minimizing mean square errors between
the measured data and simulated data"). Parameters with ``per_day=True`` (initial
states) get one copy per day, named ``"<name>@<day_id>"`` in the result.

The Jacobian is a forward finite difference computed as ONE batched ``simulate`` call per
day (batch of ``1 + n_shared_free + n_day_free`` parameter sets; per-day columns of
other days are zero) and handed to ``scipy.optimize.least_squares(method="trf")``. Sets
simulated by the call before are not simulated again (the base point, usually just
evaluated as a residual); a day on the numpy stepping path (``batch_cheap``), where a
batch costs about one set, simulates the whole batch with each residual evaluation.

Uncertainty: ``cov = s^2 (J^T J)^-1`` corrected for autocorrelated residuals, either by
the effective sample size of an AR(1) fit to the residuals (``ci_method="ess"``), or by
a moving-block bootstrap of the residuals with refits from the solution
(``ci_method="block_bootstrap"``, percentile intervals). The method used is written to
the report and the JSON.

Honesty: a parameter at (within :data:`BOUND_RTOL` of) a bound gets no interval and a
:class:`~thermid.errors.BoundWarning` with a suggestion (fix it to its prior, or add the
day kind of :data:`DAY_KIND_FOR_PARAMETER`); the covariance of the others is computed
with it held. Parameters in the null space of a rank-deficient Jacobian are named and get
no interval; a zero or negative variance gives none either. Each free parameter's status
is in ``FitResult.identifiability``. With ``initial_state_band`` the free per-day
parameters stay within that band of their data-based start (``problem.initial_guess``).
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import inspect
import math
import os
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import scipy
from scipy import optimize, stats
from scipy.signal import lfilter

from thermid.errors import BoundWarning, ConfigError, FitError, IdentifiabilityWarning
from thermid.ident.problem import Replayable
from thermid.ident.results import FitResult, code_version
from thermid.metrics import channel_metrics
from thermid.sim.parameters import Parameter, ParameterSet

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
CI_METHODS = ("ess", "block_bootstrap")
CORRELATION_WARN = 0.95  # |corr| above which a pair is named as poorly identifiable
CONDITION_WARN = 1.0e6  # condition number of the column-scaled Jacobian
RHO_MAX = 0.995  # cap of the lag-1 residual autocorrelation in the ESS correction
BOUND_RTOL = 1.0e-3  # a value within this x max(|bound|, |start|) of a bound is at it
RANK_RTOL = 1.0e-9  # singular values below this x the largest are a null-space direction
"""Singular values of the column-scaled finite-difference Jacobian below
``RANK_RTOL * S[0]`` count as zero: two parameters that enter only as a product give
columns equal to ~1e-12 (rounding), which the machine-epsilon rank test would keep."""

DAY_KIND_FOR_PARAMETER: dict[str, str] = {
    "UA_ew": "a cold soak / cool-down day (heater off, large cabin-ambient difference)",
    "UA_iw": "a cold soak / cool-down day (heater off, large cabin-ambient difference)",
    "UA_we": "a cold soak / cool-down day (heater off, large cabin-ambient difference)",
    "C_w": "a cold soak / cool-down day (heater off, large cabin-ambient difference)",
    "C_m": "a heat-up day with a long duration (heater on for 2 h or more)",
    "UA_im": "a heat-up day with a long duration (heater on for 2 h or more)",
    "C_i": "a day with fast heater steps (heater switched on/off every few minutes)",
    "eta_test_heater": "a day with fast heater steps (heater switched on/off every few minutes)",
    "alpha_w": "a sunny soak (parked in the sun, heater off)",
    "alpha_m": "a sunny soak (parked in the sun, heater off)",
    "tau_g": "a sunny soak (parked in the sun, heater off)",
    "T_i0": "a day that starts from a soaked car, or a sensor on that node",
    "T_m0": "a day that starts from a soaked car, or a sensor on that node",
    "T_w0": "a day that starts from a soaked car, or a sensor on that node",
}
"""Parameter -> the kind of test day that excites it (the suggestion of a parameter at a
bound). Exterior conductance (``UA_ew``; ``UA_we`` of the reference RC model) and wall
capacity: a cool-down; interior-mass capacity and
its conductance: a long heat-up (its time constant is hours); air capacity and heater
efficiency: fast heater steps; solar terms (Eq. (3.9)-(3.10)): a sunny soak."""
DAY_KIND_DEFAULT = "a day whose inputs excite it"


def day_kind_for(name: str) -> str:
    """The test-day kind that excites parameter ``name`` (``"name@day"`` allowed)."""
    return DAY_KIND_FOR_PARAMETER.get(name.split("@", 1)[0], DAY_KIND_DEFAULT)


# ----------------------------------------------------------------------------- BLAS threads
def _openblas_handles() -> list[tuple[Any, Any]]:
    """(get, set) thread-count functions of the OpenBLAS copies numpy and scipy ship."""
    found = []
    for mod in (np, scipy):
        libdir = os.path.join(os.path.dirname(mod.__file__), "..", mod.__name__ + ".libs")
        for path in sorted(glob.glob(os.path.join(libdir, "*openblas*.so*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for suffix in ("64_", ""):
                get = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
                put = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    found.append((get, put))
                    break
    return found


_BLAS: list[tuple[Any, Any]] | None = None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one OpenBLAS thread (restored after).

    The Jacobians here are tall and thin (thousands x tens); multi-threaded OpenBLAS
    SVDs of such matrices are ~30x slower than single-threaded ones on a loaded machine.
    Does nothing if the OpenBLAS entry points are not found.
    """
    global _BLAS
    if _BLAS is None:
        try:
            _BLAS = _openblas_handles()
        except Exception:  # noqa: BLE001 - optional speed-up only
            _BLAS = []
    old = [get() for get, _ in _BLAS]
    for _, put in _BLAS:
        put(1)
    try:
        yield
    finally:
        for (_, put), n in zip(_BLAS, old, strict=True):
            put(n)


# ----------------------------------------------------------------------------- layout
class _Layout:
    """Maps the optimiser's global vector to per-day parameter batches."""

    def __init__(self, template: ParameterSet, problems: Sequence[Replayable],
                 warm: Mapping[str, float], band: float | None = None) -> None:
        self.problems = list(problems)
        self.day_ids = [p.day_id for p in self.problems]
        if len(set(self.day_ids)) != len(self.day_ids):
            raise ConfigError(f"day ids must be unique, got {self.day_ids}")
        shared = [p for p in template.items_ if not p.per_day]
        perday = [p for p in template.items_ if p.per_day]
        self.template = template
        self.shared_free = [p for p in shared if p.vary]
        self.shared_fixed = {p.name: float(p.value) for p in shared if not p.vary}
        self.perday_free = [p for p in perday if p.vary]
        self.perday_all = perday
        ns, npd, nd = len(self.shared_free), len(self.perday_free), len(self.problems)
        self.ns, self.npd = ns, npd
        x0 = [float(warm.get(p.name, p.value)) for p in self.shared_free]
        self.perday_values: list[dict[str, float]] = []  # every per-day parameter, each day
        self.perday_guess: list[dict[str, float]] = []  # data-based start, where known
        lb = [p.min for p in self.shared_free]
        ub = [p.max for p in self.shared_free]
        for prob in self.problems:
            vals, gs = {}, {}
            guess = getattr(prob, "initial_guess", None)
            for p in perday:
                key = f"{p.name}@{prob.day_id}"
                g = guess(p.name) if callable(guess) else None
                lo, hi = p.min, p.max
                if g is not None and np.isfinite(g):
                    gs[p.name] = float(g)
                    if band is not None:
                        lo, hi = max(lo, float(g) - band), min(hi, float(g) + band)
                if p.vary:
                    lb.append(lo)
                    ub.append(hi)
                if key in warm:
                    v = warm[key]
                elif g is not None and np.isfinite(g):
                    v = g
                else:
                    v = warm.get(p.name, p.value)
                vals[p.name] = float(min(max(float(v), lo), hi))
            self.perday_values.append(vals)
            self.perday_guess.append(gs)
            x0 += [vals[p.name] for p in self.perday_free]
        self.x0 = np.array(x0, dtype=np.float64)
        self.names = [p.name for p in self.shared_free] + [
            f"{p.name}@{d}" for d in self.day_ids for p in self.perday_free
        ]
        self.free_params = self.shared_free + self.perday_free * nd
        self.lb = np.array(lb, dtype=np.float64)
        self.ub = np.array(ub, dtype=np.float64)
        self.x0 = np.clip(self.x0, self.lb, self.ub)
        self.scale = np.where(np.abs(self.x0) > 0, np.abs(self.x0), 1.0)
        self.day_cols = [
            np.r_[np.arange(ns), ns + d * npd + np.arange(npd)].astype(np.intp) for d in range(nd)
        ]
        self.n_free = self.x0.size

    def day_params(self, d: int, X: np.ndarray) -> dict[str, np.ndarray]:
        """name -> (B,) for day ``d`` from the day's columns ``X`` (B, ns + npd)."""
        b = X.shape[0]
        out = {p.name: X[:, j] for j, p in enumerate(self.shared_free)}
        for name, v in self.shared_fixed.items():
            out[name] = np.full(b, v)
        vals = self.perday_values[d]
        for p in self.perday_all:
            if not p.vary:
                out[p.name] = np.full(b, vals[p.name])
        for j, p in enumerate(self.perday_free):
            out[p.name] = X[:, self.ns + j]
        return out


class _Objective:
    """Weighted output-error residuals and their batched finite-difference Jacobian."""

    def __init__(self, layout: _Layout, measured: Sequence[np.ndarray],
                 weights: Sequence[np.ndarray], diff_step: float) -> None:
        self.L = layout
        self.diff_step = diff_step
        self.valid, self.y, self.w, self.rows = [], [], [], []
        start = 0
        for meas, w in zip(measured, weights, strict=True):
            m = np.asarray(meas, dtype=np.float64)
            flat = m.ravel()
            idx = np.flatnonzero(np.isfinite(flat))
            self.valid.append(idx)
            self.y.append(flat[idx])
            self.w.append(np.broadcast_to(w, m.shape).ravel()[idx].astype(np.float64))
            self.rows.append(slice(start, start + idx.size))
            start += idx.size
            self.shape = m.shape
        self.n = start
        self.nfev = 0
        self.njev = 0
        self.n_simulated = 0  # parameter sets simulated (cache misses), for the checks
        # Per day: outputs of the parameter sets simulated last (their row's bytes -> the
        # (T * n_out) outputs), so the Jacobian's base point, the final residuals and
        # predictions are not simulated again. A member of a batch has the numbers of a
        # simulation of it alone (both sim paths: tests/test_stepping_speed_paths.py).
        # The sets of the call before are kept too: the final residuals are at the last
        # accepted point, which a rejected trial step may have followed.
        self._cache: list[dict[bytes, np.ndarray]] = [{} for _ in layout.problems]
        self._previous: list[dict[bytes, np.ndarray]] = [{} for _ in layout.problems]
        # A day whose batch costs about as much as one parameter set (the numpy stepping
        # path, ``batch_cheap``) simulates the Jacobian's sets with every residual
        # evaluation: the Jacobian least_squares asks for next, at an accepted step, is
        # then read from the cache.
        self._speculate = [bool(getattr(p, "batch_cheap", False)) for p in layout.problems]

    def _outputs(self, d: int, X: np.ndarray) -> np.ndarray:
        """(B, T * n_out) outputs of day ``d`` for its parameter columns ``X`` (B, m),
        simulating only the rows not in the cache, in one batch."""
        cache, previous = self._cache[d], self._previous[d]
        keys = [row.tobytes() for row in X]
        known = {k: cache.get(k, previous.get(k)) for k in keys}
        todo = [i for i, k in enumerate(keys) if known[k] is None]
        if todo:
            prob = self.L.problems[d]
            out = np.asarray(prob.simulate(self.L.day_params(d, X[todo])), dtype=np.float64)
            t, n_out = prob.measured.shape
            if out.shape != (len(todo), t, n_out):
                raise FitError(
                    f"{prob.day_id}: simulate returned shape {out.shape}, expected "
                    f"({len(todo)}, {t}, {n_out})"
                )
            self.n_simulated += len(todo)
            known.update({keys[i]: row for i, row in zip(todo, out.reshape(len(todo), -1), strict=True)})
            self._previous[d], self._cache[d] = cache, known
        return np.stack([known[k] for k in keys])

    def _simulate(self, d: int, X: np.ndarray) -> np.ndarray:
        return self._outputs(d, X)[:, self.valid[d]]

    def predict(self, d: int, x: np.ndarray) -> np.ndarray:
        """Free-run outputs (T, n_out) of day ``d`` at the parameters ``x`` [their units]."""
        return self._outputs(d, x[self.L.day_cols[d]][None, :])[0].reshape(self.L.problems[d].measured.shape)

    def _jac_points(self, d: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The forward-difference parameter sets of day ``d`` at ``x``: ``X`` (m + 1, m),
        row 0 the point itself, row i + 1 column i moved by ``h[i]`` (inward at an upper
        bound; steps exactly representable)."""
        L = self.L
        cols = L.day_cols[d]
        xd = x[cols]
        m = xd.size
        h = self.diff_step * np.maximum(np.abs(xd), L.scale[cols])
        up = xd + h > L.ub[cols]
        h = np.where(up, -h, h)
        X = np.repeat(xd[None, :], m + 1, axis=0)
        X[np.arange(1, m + 1), np.arange(m)] += h
        return X, X[np.arange(1, m + 1), np.arange(m)] - xd

    def residuals_x(self, x: np.ndarray, *, speculate: bool = False) -> np.ndarray:
        r = np.empty(self.n)
        for d, cols in enumerate(self.L.day_cols):
            if speculate and self._speculate[d] and cols.size:
                sim = self._simulate(d, self._jac_points(d, x)[0])[0]
            else:
                sim = self._simulate(d, x[cols][None, :])[0]
            r[self.rows[d]] = (sim - self.y[d]) * self.w[d]
        return r

    def fun(self, z: np.ndarray) -> np.ndarray:
        self.nfev += 1
        r = self.residuals_x(z * self.L.scale, speculate=True)
        bad = ~np.isfinite(r)
        if bad.any():
            if self.nfev == 1:
                raise FitError(
                    f"simulation gives non-finite outputs at the initial parameters "
                    f"({int(bad.sum())} of {r.size} residuals); check initial values and inputs"
                )
            r[bad] = 1.0e10
        return r

    def jac_x(self, x: np.ndarray) -> np.ndarray:
        """Jacobian d r / d x [residual units per parameter unit], shape (n, n_free)."""
        L = self.L
        J = np.zeros((self.n, L.n_free))
        for d, cols in enumerate(L.day_cols):
            if cols.size == 0:
                continue
            X, h = self._jac_points(d, x)
            sim = self._simulate(d, X)
            D = (sim[1:] - sim[0]) / h[:, None]
            J[self.rows[d], cols] = D.T * self.w[d][:, None]
        J[~np.isfinite(J)] = 0.0
        return J

    def jac(self, z: np.ndarray) -> np.ndarray:
        self.njev += 1
        return self.jac_x(z * self.L.scale) * self.L.scale[None, :]


# ----------------------------------------------------------------------------- helpers
def _lag1_autocorrelation(e: np.ndarray) -> float:
    """Lag-1 autocorrelation of a series with NaN gaps (pairs with a NaN are skipped)."""
    ok = np.isfinite(e)
    if ok.sum() < 3:
        return 0.0
    mu = e[ok].mean()
    c = e - mu
    den = np.nansum(c[ok] ** 2)
    pair = ok[1:] & ok[:-1]
    if den == 0.0 or not pair.any():
        return 0.0
    num = np.sum(c[1:][pair] * c[:-1][pair])
    return float(num / den * ok.sum() / max(pair.sum(), 1))


def _ar1_apply(X: np.ndarray, rho: float) -> np.ndarray:
    """R X with R_ij = rho^|i-j| (AR(1) correlation matrix), by two recursive filters."""
    f = lfilter([1.0], [1.0, -rho], X, axis=0)
    b = lfilter([1.0], [1.0, -rho], X[::-1], axis=0)[::-1]
    return f + b - X


def _rho_projection_corrected(rho_hat: float, Jb: np.ndarray) -> float:
    """Undo the downward bias of the residual lag-1 autocorrelation caused by the fit.

    Residuals are r = M e with M = I - Q Q^T (Q spans the block's Jacobian columns and a
    constant). For AR(1) noise e with parameter rho, E[r^T S r] / E[r^T r] (S = symmetric
    lag-1 operator) has a closed form in Q; this solves E[rho_hat](rho) = rho_hat for rho.
    """
    n = Jb.shape[0]
    if rho_hat <= 0.0 or n < 8:
        return rho_hat
    A = np.column_stack([np.ones(n), Jb])
    A = A[:, np.linalg.norm(A, axis=0) > 0]
    Q, Rr = np.linalg.qr(A / np.linalg.norm(A, axis=0))
    keep = np.abs(np.diag(Rr)) > 1e-10 * np.abs(Rr).max()
    Q = Q[:, keep]
    SQ = np.zeros_like(Q)
    SQ[1:] += 0.5 * Q[:-1]
    SQ[:-1] += 0.5 * Q[1:]
    QSQ = Q.T @ SQ

    def expected(rho: float) -> float:
        RQ = _ar1_apply(Q, rho)
        num = (n - 1) * rho - 2.0 * np.sum(SQ * RQ) + np.sum(QSQ * (Q.T @ RQ))
        den = n - np.sum(Q * RQ)
        return num / den * n / (n - 1)

    g_lo = expected(rho_hat) - rho_hat
    if g_lo >= 0.0:
        return rho_hat
    if expected(RHO_MAX) - rho_hat <= 0.0:
        return RHO_MAX
    return float(optimize.brentq(lambda r: expected(r) - rho_hat, rho_hat, RHO_MAX, xtol=1e-6))


def _loss_weights(r: np.ndarray, loss: str, f_scale: float) -> np.ndarray:
    """IRLS weights rho'(z), z = (r / f_scale)^2, of the scipy least_squares losses."""
    z = (r / f_scale) ** 2
    if loss == "linear":
        return np.ones_like(r)
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1e-300)))
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    if loss == "arctan":
        return 1.0 / (1.0 + z * z)
    raise ConfigError(f"loss must be one of {LOSSES}, got {loss!r}")


def _direction_text(v: np.ndarray, names: Sequence[str]) -> str:
    big = np.flatnonzero(np.abs(v) >= 0.1 * np.abs(v).max())
    big = big[np.argsort(-np.abs(v[big]), kind="stable")]
    if v[big[0]] < 0:
        v = -v
    terms = [f"{v[i]:+.2f}*{names[i]}" for i in big]
    return " ".join(terms).lstrip("+")


def predict_day(result: FitResult | ParameterSet, problem: Replayable, template: ParameterSet,
                k: int | None = None) -> np.ndarray:
    """Outputs (T, n_out) of ``problem`` with fitted values; per-day values from ``result``
    if it holds this day, else ``problem.initial_guess`` or the template value.

    Parameters
    ----------
    result : a fit result, or a parameter set of values
    problem : the day to predict
    template : the fitter's parameter set (names, which are per day)
    k : ``None`` for free run, else k-step-ahead (``simulate_k_step``)
    """
    warm = result.values() if isinstance(result, FitResult) else dict(result.values())
    L = _Layout(template.replaced(*[replace(p, vary=False) for p in template.items_]),
                [problem], warm)
    params = L.day_params(0, np.zeros((1, 0)))
    for p in template.items_:
        if not p.per_day:
            params[p.name] = np.array([float(warm.get(p.name, p.value))])
    out = problem.simulate(params) if k is None else problem.simulate_k_step(params, k)
    if out is None:
        raise FitError(f"{problem.day_id}: the model does not support k-step prediction")
    return np.asarray(out)[0]


# ----------------------------------------------------------------------------- fitter
class GreyBoxFitter:
    """Output-error grey-box fitter over test days (sklearn style: ``__init__`` stores).

    Parameters
    ----------
    parameters : the model's parameters (value = start, bounds, vary, per_day)
    loss : scipy least_squares loss, one of ``"linear"``, ``"soft_l1"``, ``"huber"``,
        ``"cauchy"``, ``"arctan"``
    f_scale : soft margin between inlier and outlier residuals [weighted residual units]
    weights : output name -> multiplier of that channel's residual [1/channel unit]
        (e.g. 1/sigma); channels not named get 1
    ci_method : ``"ess"`` (effective-sample-size inflation of the Gauss-Newton
        covariance) or ``"block_bootstrap"`` (moving-block residual bootstrap, refits)
    n_bootstrap : bootstrap replicates [-]
    block_length_s : bootstrap block length [s]; ``None`` = max(T^(1/3), (1+rho)/(1-rho))
        samples from the residual autocorrelation rho
    random_state : seed of the bootstrap generator
    x_scale : passed to least_squares (the engine already scales each parameter by its
        start value, so ``"jac"`` or 1.0 both work)
    max_nfev : maximum residual evaluations of least_squares [-]
    diff_step : relative forward-difference step of the Jacobian [-]
    initial_state_band : half-width [K, the per-day parameter's unit] of the bounds of
        every free per-day parameter (initial state) that has a data-based start
        (``problem.initial_guess``): ``[guess - band, guess + band]`` within its own
        bounds; ``None`` (default) keeps the parameter's own bounds

    Attributes
    ----------
    result_ : :class:`~thermid.ident.results.FitResult` of the last ``fit``
    """

    def __init__(
        self,
        parameters: ParameterSet,
        *,
        loss: str = "linear",
        f_scale: float = 1.0,
        weights: Mapping[str, float] | None = None,
        ci_method: str = "ess",
        n_bootstrap: int = 200,
        block_length_s: float | None = None,
        random_state: int = 0,
        x_scale: Any = "jac",
        max_nfev: int = 200,
        diff_step: float = 1e-4,
        initial_state_band: float | None = None,
    ) -> None:
        self.parameters = parameters
        self.loss = loss
        self.f_scale = f_scale
        self.weights = weights
        self.ci_method = ci_method
        self.n_bootstrap = n_bootstrap
        self.block_length_s = block_length_s
        self.random_state = random_state
        self.x_scale = x_scale
        self.max_nfev = max_nfev
        self.diff_step = diff_step
        self.initial_state_band = initial_state_band

    # ---------------------------------------------------------------- sklearn API
    def get_params(self, deep: bool = False) -> dict[str, Any]:
        """Constructor arguments by name."""
        return {k: getattr(self, k) for k in inspect.signature(type(self).__init__).parameters
                if k != "self"}

    def set_params(self, **params: Any) -> GreyBoxFitter:
        """Set constructor arguments; returns ``self``."""
        known = self.get_params()
        for k, v in params.items():
            if k not in known:
                raise ConfigError(f"GreyBoxFitter has no setting {k!r}; known: {sorted(known)}")
            setattr(self, k, v)
        return self

    def settings(self) -> dict[str, Any]:
        """JSON-ready settings (everything but the parameters)."""
        s = self.get_params()
        s.pop("parameters")
        s["weights"] = None if self.weights is None else {k: float(v) for k, v in
                                                          sorted(self.weights.items())}
        if s["initial_state_band"] is None:  # results of the default keep their bytes
            s.pop("initial_state_band")
        if isinstance(s["x_scale"], np.ndarray):
            s["x_scale"] = s["x_scale"].tolist()
        return s

    def _validate(self, problems: Sequence[Replayable]) -> None:
        if not isinstance(self.parameters, ParameterSet):
            raise ConfigError("GreyBoxFitter.parameters must be a ParameterSet")
        if self.loss not in LOSSES:
            raise ConfigError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.ci_method not in CI_METHODS:
            raise ConfigError(f"ci_method must be one of {CI_METHODS}, got {self.ci_method!r}")
        if not (self.f_scale > 0 and self.diff_step > 0 and self.max_nfev >= 1):
            raise ConfigError("f_scale and diff_step must be > 0 and max_nfev >= 1")
        if self.ci_method == "block_bootstrap" and self.n_bootstrap < 2:
            raise ConfigError("n_bootstrap must be >= 2 for ci_method='block_bootstrap'")
        if self.initial_state_band is not None and not self.initial_state_band > 0:
            raise ConfigError(f"initial_state_band must be > 0 K or None (free), got "
                              f"{self.initial_state_band!r}")
        if not problems:
            raise FitError("fit needs at least one day problem")
        outs = {o for p in problems for o in p.output_names}
        if self.weights:
            unknown = set(self.weights) - outs
            if unknown:
                raise ConfigError(f"weights for unknown outputs {sorted(unknown)}; outputs: {sorted(outs)}")
        if not any(p.vary for p in self.parameters.items_):
            raise FitError("no free parameters (all have vary=False)")

    def _weights(self, prob: Replayable) -> np.ndarray:
        w = self.weights or {}
        return np.array([float(w.get(o, 1.0)) for o in prob.output_names])

    def _solve(self, obj: _Objective, z0: np.ndarray) -> optimize.OptimizeResult:
        L = obj.L
        lb, ub = L.lb / L.scale, L.ub / L.scale
        z0 = np.clip(z0, lb, ub)
        # least_squares needs a strictly feasible start
        span = np.where(np.isfinite(ub - lb), ub - lb, 1.0)
        z0 = np.where(z0 <= lb, lb + 1e-10 * span, z0)
        z0 = np.where(z0 >= ub, ub - 1e-10 * span, z0)
        return optimize.least_squares(
            obj.fun, z0, jac=obj.jac, bounds=(lb, ub), method="trf", loss=self.loss,
            f_scale=self.f_scale, x_scale=self.x_scale, max_nfev=self.max_nfev,
        )

    # ---------------------------------------------------------------- fit
    def fit(
        self,
        problems: Sequence[Replayable],
        warm_start: FitResult | ParameterSet | None = None,
        *,
        model_structure: Mapping[str, Any] | None = None,
        day_hashes: Mapping[str, str] | None = None,
    ) -> FitResult:
        """Fit the free parameters to ``problems``.

        Parameters
        ----------
        problems : the test days
        warm_start : start values: a previous :class:`FitResult` (per-day values of days
            it holds are reused) or a :class:`ParameterSet` of values
        model_structure : caller's description of the model (nodes, effects on), copied
            to the result
        day_hashes : day_id -> data hash; defaults to each problem's ``data_hash``

        Returns
        -------
        :class:`FitResult` (also stored as ``self.result_``)
        """
        with single_threaded_blas():
            return self._fit(problems, warm_start, model_structure, day_hashes)

    def _fit(self, problems, warm_start, model_structure, day_hashes) -> FitResult:
        problems = list(problems)
        self._validate(problems)
        warm = {} if warm_start is None else (
            warm_start.values() if isinstance(warm_start, FitResult)
            else dict(warm_start.values()))
        L = _Layout(self.parameters, problems, warm, self.initial_state_band)
        weights = [self._weights(p) for p in problems]
        obj = _Objective(L, [p.measured for p in problems], weights, self.diff_step)
        if obj.n <= L.n_free:
            raise FitError(f"{obj.n} residuals for {L.n_free} free parameters: nothing to fit")
        z0 = L.x0 / L.scale
        res = self._solve(obj, z0)
        x = res.x * L.scale
        found: list[str] = []

        def warn(msg: str, cat: type[Warning]) -> None:
            found.append(msg)
            warnings.warn(msg, cat, stacklevel=4)

        r = obj.residuals_x(x)
        J = obj.jac_x(x)
        obs_per_day = [np.unravel_index(v, pr.measured.shape)
                       for v, pr in zip(obj.valid, problems, strict=True)]
        n, p = obj.n, L.n_free
        chi2 = float(r @ r)
        # ---- per-(day, channel) residual autocorrelation -> effective sample size
        preds, resid = {}, {}
        row_factor = np.empty(n)
        n_eff_total, rhos = 0.0, []
        for d, prob in enumerate(problems):
            pred = obj.predict(d, x)
            preds[prob.day_id] = pred
            e = pred - prob.measured
            resid[prob.day_id] = e
            blk = np.zeros(e.shape)
            for c in range(e.shape[1]):
                rho = min(max(_lag1_autocorrelation(e[:, c]), 0.0), RHO_MAX)
                sel = obs_per_day[d][1] == c
                Jb = J[obj.rows[d]][sel][:, L.day_cols[d]]
                rho = _rho_projection_corrected(rho, Jb)
                rhos.append(rho)
                nb = int(np.isfinite(e[:, c]).sum())
                neff_b = nb * (1.0 - rho) / (1.0 + rho)
                n_eff_total += neff_b
                blk[:, c] = (1.0 - rho) / (1.0 + rho)  # n_eff / n of this block
            row_factor[obj.rows[d]] = blk.ravel()[obj.valid[d]]
        dof = n_eff_total - p
        # ---- Gauss-Newton covariance with ESS inflation (also gives the conditioning)
        lw = _loss_weights(r, self.loss, self.f_scale)
        # With correlated residuals the fit absorbs ~p * n/n_eff residual "samples", so
        # E[sum r^2] ~ sigma^2 (n - p n/n_eff): s^2 = (sum r^2 / n) n_eff / (n_eff - p).
        s2 = float(np.sum(lw * r * r) / n * n_eff_total / max(n_eff_total - p, 1e-300)) \
            if self.ci_method == "ess" and n_eff_total > p else float(np.sum(lw * r * r) / (n - p))
        Je = J * np.sqrt(lw * row_factor)[:, None]
        names = L.names
        # ---- parameters at a bound: no interval (the curvature there is not that of an
        # interior minimum); the covariance of the others is computed with them held
        ident: dict[str, dict[str, Any]] = {}
        at_bound = np.zeros(p, dtype=bool)
        for i, prm in enumerate(L.free_params):
            for side, b in (("lower", L.lb[i]), ("upper", L.ub[i])):
                if not math.isfinite(b) or at_bound[i]:
                    continue
                tol = BOUND_RTOL * max(abs(b), L.scale[i])
                active = res.active_mask[i] == (-1 if side == "lower" else 1)
                if not (active or abs(x[i] - b) <= tol):
                    continue
                at_bound[i] = True
                prior = float(L.x0[i]) if prm.per_day else float(prm.value)
                kind = day_kind_for(names[i])
                suggestion = (f"fix it to its prior {names[i]} = {prior:.6g} {prm.unit}, or "
                              f"add {kind}")
                ident[names[i]] = {"status": "at_bound", "side": side, "bound": float(b),
                                   "prior": prior, "day_kind": kind, "suggestion": suggestion,
                                   "reason": f"at {side} bound {b:.6g} {prm.unit}"}
                warn(f"{names[i]} = {x[i]:.6g} {prm.unit} is at its {side} bound {b:.6g}; "
                     f"no interval; suggestion: {suggestion}", BoundWarning)
        keep = np.flatnonzero(~at_bound)
        cn = np.linalg.norm(Je, axis=0)
        cov = None
        cond = None
        reason = None
        dead = [i for i in keep if cn[i] == 0]
        if keep.size == 0:
            reason = "every free parameter is at a bound"
        elif dead:
            reason = ", ".join(names[i] for i in dead) + " have no influence on the outputs"
            for i in dead:
                ident[names[i]] = {"status": "no_influence",
                                   "reason": "no influence on the outputs (zero Jacobian column)"}
        else:
            Jk = Je[:, keep] / cn[keep]
            _, S, Vt = np.linalg.svd(Jk, full_matrices=False)
            cond = float(S[0] / S[-1]) if S[-1] > 0 else math.inf
            tol = max(max(Jk.shape) * np.finfo(float).eps, RANK_RTOL) * S[0]
            rank = int(np.sum(S > tol))
            kn = [names[i] for i in keep]
            if rank < keep.size:
                dirs = [_direction_text(Vt[i], kn) for i in range(rank, keep.size)]
                reason = (f"Jacobian is rank deficient (rank {rank} of {keep.size}); "
                          f"not identifiable: {'; '.join(dirs)}")
                for j in range(rank, keep.size):
                    v = Vt[j]
                    for k in np.flatnonzero(np.abs(v) >= 0.1 * np.abs(v).max()):
                        ident[kn[k]] = {"status": "not_identifiable",
                                        "reason": "in the null space of the Jacobian: "
                                                  f"{dirs[j - rank]}",
                                        "day_kind": day_kind_for(kn[k])}
            else:
                if cond > CONDITION_WARN:
                    warn(f"Jacobian condition number {cond:.3g} (near-singular); weakest "
                         f"direction: {_direction_text(Vt[-1], kn)}", IdentifiabilityWarning)
                ck = s2 * (Vt.T / S**2) @ Vt / np.outer(cn[keep], cn[keep])
                cov = np.full((p, p), np.nan)
                cov[np.ix_(keep, keep)] = ck
        if reason is not None:
            warn(f"no interval could be computed: {reason}", IdentifiabilityWarning)
        # ---- intervals
        stderr = np.full(p, np.nan)
        ci = np.full((p, 2), np.nan)
        ci_method = self.ci_method
        no_ci = None  # why no parameter has an interval, when none has
        if ci_method == "ess":
            rng_txt = f"{min(rhos):.3f}..{max(rhos):.3f}" if rhos else "n/a"
            ci_note = (
                f"effective sample size n_eff = n (1 - rho1)/(1 + rho1) per channel per day "
                f"(lag-1 residual autocorrelation rho1 in {rng_txt}); covariance inflated by "
                f"n/n_eff = {n / max(n_eff_total, 1e-300):.3g}; t quantile with n_eff - p = "
                f"{dof:.1f} dof"
            )
            if cov is not None:
                if dof < 1:
                    no_ci = (f"n_eff = {n_eff_total:.1f} leaves < 1 degree of freedom for {p} "
                             "free parameters (strongly autocorrelated residuals: model error?)")
                    warn(f"no interval could be computed: {no_ci}", IdentifiabilityWarning)
                    cov = None
                elif chi2 == 0.0:
                    no_ci = "the residuals are exactly zero (noise-free data)"
                    warn(f"no interval could be computed: {no_ci}", IdentifiabilityWarning)
                    cov = None
                else:
                    var = np.diag(cov)
                    stderr = np.sqrt(np.where(var > 0.0, var, np.nan))
                    tq = float(stats.t.ppf(0.975, dof))
                    ci = np.column_stack([x - tq * stderr, x + tq * stderr])
        else:
            boot, n_fail, blen = self._bootstrap(L, problems, weights, res.x, preds, resid, rhos)
            ci_note = (
                f"moving-block bootstrap of residuals ({len(boot)} refits from the solution, "
                f"{n_fail} failed, block length {blen} samples), percentile 2.5/97.5 intervals"
            )
            if len(boot) >= 2:
                stderr = boot.std(axis=0, ddof=1)
                ci = np.percentile(boot, [2.5, 97.5], axis=0).T
                cov = np.cov(boot, rowvar=False).reshape(p, p)
                cov[at_bound, :] = np.nan
                cov[:, at_bound] = np.nan
            else:
                no_ci = "fewer than 2 bootstrap refits succeeded"
                warn(f"no interval could be computed: {no_ci}", IdentifiabilityWarning)
                cov = None
        # never a made-up interval: at a bound, or a zero/negative variance, gives none
        bad = at_bound | ~np.isfinite(stderr) | (stderr <= 0.0)
        stderr[bad] = np.nan
        ci[bad] = np.nan
        for i in range(p):
            if names[i] in ident:
                continue
            if np.isfinite(stderr[i]):
                ident[names[i]] = {"status": "ok", "reason": ""}
            else:
                why = no_ci or reason or "zero or negative variance estimate"
                ident[names[i]] = {"status": "no_interval", "reason": why}
        corr = None
        if cov is not None:
            sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
            with np.errstate(invalid="ignore", divide="ignore"):
                corr = cov / np.outer(sd, sd)
            corr = np.clip(np.where(np.isfinite(corr), corr, np.nan), -1.0, 1.0)
            np.fill_diagonal(corr, 1.0)
            for i in range(p):
                for j in range(i + 1, p):
                    if abs(corr[i, j]) > CORRELATION_WARN:
                        warn(f"{names[i]} and {names[j]} are {corr[i, j]:.2f} correlated",
                             IdentifiabilityWarning)
        # ---- width warnings
        for i, prm in enumerate(L.free_params):
            if np.all(np.isfinite(ci[i])) and prm.unit != "degC":
                if ci[i, 1] - ci[i, 0] > abs(x[i]):
                    warn(f"{names[i]}: 95 % interval [{ci[i, 0]:.4g}, {ci[i, 1]:.4g}] is wider "
                         f"than |value| = {abs(x[i]):.4g}", IdentifiabilityWarning)
        # ---- assemble
        def fitted(prm: Parameter, i: int) -> Parameter:
            se = float(stderr[i]) if np.isfinite(stderr[i]) else None
            c95 = (float(ci[i, 0]), float(ci[i, 1])) if np.all(np.isfinite(ci[i])) else None
            return prm.with_value(float(x[i]), stderr=se, ci95=c95, init_value=float(L.x0[i]))

        shared = list(self.parameters.items_)
        shared_out = []
        for prm in shared:
            if prm.per_day:
                continue
            if prm.vary:
                shared_out.append(fitted(prm, L.names.index(prm.name)))
            else:
                shared_out.append(prm)
        per_day_out = {}
        for d, day in enumerate(L.day_ids):
            items = []
            for prm in L.perday_all:
                if prm.vary:
                    items.append(fitted(prm, L.names.index(f"{prm.name}@{day}")))
                else:
                    items.append(prm.with_value(L.perday_values[d][prm.name]))
            per_day_out[day] = ParameterSet(tuple(items))
        metrics = {
            prob.day_id: {
                ch: channel_metrics(prob.measured[:, c], preds[prob.day_id][:, c], n_params=p)
                for c, ch in enumerate(prob.output_names)
            }
            for prob in problems
        }
        hashes = dict(day_hashes or {})
        ll = n * math.log(chi2 / n) if chi2 > 0 else -math.inf
        result = FitResult(
            parameters=ParameterSet(tuple(shared_out)),
            per_day_parameters=per_day_out,
            correlation_names=tuple(names),
            correlation=corr,
            covariance=cov,
            residuals=resid,
            predictions=preds,
            time_s={pr.day_id: np.asarray(pr.time_s, dtype=float) for pr in problems},
            output_names={pr.day_id: tuple(pr.output_names) for pr in problems},
            success=bool(res.success),
            message=str(res.message),
            nfev=obj.nfev,
            njev=obj.njev,
            cost=float(res.cost),
            chi2=chi2,
            redchi=chi2 / (n - p),
            aic=ll + 2 * p,
            bic=ll + math.log(n) * p,
            n_obs=n,
            n_eff=float(n_eff_total),
            n_free=p,
            dof=float(dof),
            condition_number=cond if cond is None or math.isfinite(cond) else None,
            warnings=found,
            identifiability={k: ident[k] for k in names if k in ident},
            ci_method=ci_method,
            ci_note=ci_note,
            model_structure=dict(model_structure or {}),
            days=[{"id": pr.day_id,
                   "hash": hashes.get(pr.day_id, getattr(pr, "data_hash", None))}
                  for pr in problems],
            settings=self.settings(),
            code_version=code_version(),
            metrics=metrics,
        )
        self.result_ = result
        return result

    # ---------------------------------------------------------------- bootstrap
    def _bootstrap(self, L: _Layout, problems: Sequence[Replayable], weights: Sequence[np.ndarray],
                   z_hat: np.ndarray, preds: Mapping[str, np.ndarray],
                   resid: Mapping[str, np.ndarray], rhos: Sequence[float]
                   ) -> tuple[np.ndarray, int, int]:
        rng = np.random.default_rng(self.random_state)
        rho = max(rhos) if rhos else 0.0
        blens = []
        for prob in problems:
            t = prob.measured.shape[0]
            if self.block_length_s is not None:
                dt = float(np.median(np.diff(prob.time_s)))
                b = int(round(self.block_length_s / dt))
            else:
                b = int(math.ceil(max(t ** (1.0 / 3.0), (1 + rho) / (1 - rho))))
            blens.append(int(min(max(b, 1), max(t // 4, 1))))
        out, n_fail = [], 0
        for _ in range(self.n_bootstrap):
            meas = []
            for prob, b in zip(problems, blens, strict=True):
                e = resid[prob.day_id]
                t = e.shape[0]
                starts = rng.integers(0, t - b + 1, size=int(math.ceil(t / b)))
                idx = (starts[:, None] + np.arange(b)[None, :]).ravel()[:t]
                m = preds[prob.day_id] - e[idx]  # measured = pred - residual
                m[~np.isfinite(prob.measured)] = np.nan
                meas.append(m)
            obj = _Objective(L, meas, weights, self.diff_step)
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rb = self._solve(obj, z_hat)
            except (FitError, ValueError, np.linalg.LinAlgError):
                n_fail += 1
                continue
            if rb.status <= 0:
                n_fail += 1
                continue
            out.append(rb.x * L.scale)
        arr = np.array(out).reshape(len(out), L.n_free)
        return arr, n_fail, int(max(blens))
