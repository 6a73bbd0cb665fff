"""View (a): score (Lagrange-multiplier) test of each candidate, before any refit.

For a fitted model with residual ``r = y - yhat`` [channel unit] and the Jacobian ``J`` of
the outputs to the free parameters, a candidate term with parameter ``beta`` (``beta = 0``
= absent) has the output sensitivity ``s = d yhat / d beta`` (a finite difference, one
batched simulation per day). With the existing parameters' directions projected out
(QR), ``s_perp = (I - Q Q^T) s``:

* predicted drop in the sum of squared errors on refit: ``(r . s_perp)^2 / (s_perp . s_perp)``
  (Gauss-Newton, exact for a model linear in the parameters);
* predicted parameter: ``beta_hat = (r . s_perp) / (s_perp . s_perp)`` [parameter unit];
* LM statistic on AR(1)-prewhitened residuals and sensitivities (one AR(1) per day and
  channel, Prais-Winsten), so that coloured residuals do not inflate it:
  ``LM = (r_w . s_w_perp)^2 / V`` ~ chi2(1) under the null, with ``V`` the larger of
  ``sigma_w^2 s_w_perp . s_w_perp`` and the heteroscedasticity- and
  autocorrelation-consistent (Newey-West) variance of the score
  (:func:`score_hac_variance`): colour the AR(1) leaves does not make a candidate
  significant.
  ``p_holm`` adjusts the p-values for testing several candidates (Holm).

Predicted drop before a full refit (:func:`refit_prediction`). The one-step prediction
above is exact only if the outputs are linear in the parameters. When the new term
interacts with existing parameters that must move far (e.g. shell solar on a base fit
that has cut the shell off from the cabin, ``UA_iw`` or ``C_w`` at a bound), it is low.
For every candidate significant at 5 % (Holm), and for the three largest one-step
predictions, the prediction is therefore refined by a
few (at most :data:`REFIT_STEPS`) bounded Levenberg-Marquardt (damped Gauss-Newton)
steps on the new parameter and all existing free parameters, warm-started at the fit:
each step is one batched finite-difference Jacobian per day and one batched evaluation
of trial steps (four damping values and a half step); they stop when a step gains less
than 0.01 % of the SSE. The result is labelled ``predicted_drop_method = "gauss_newton_<k>"``;
the one-step value stays in ``linear_drop``. The steps start at the fit (candidate
absent), so the first one is the one-step prediction evaluated on the model, and - as
the refit of :func:`~thermid.ident.diagnose.extend.extend` - also at the existing
parameters' prior values (the better end point is kept): from a degenerate base fit the
path from the fit alone can stall at a bound. It is a prediction *before* the full refit
of :func:`~thermid.ident.diagnose.extend.extend` (which runs the engine to convergence
and may go further).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import stats
from scipy.optimize import lsq_linear

from thermid.errors import ConfigError
from thermid.ident.diagnose.candidates import Candidate
from thermid.ident.diagnose.params import param_arrays
from thermid.sim.parameters import ParameterSet

RHO_MAX = 0.98
"""Cap of the lag-1 autocorrelation used to prewhiten [-]."""
REFIT_STEPS = 8
"""Most Gauss-Newton steps of the predicted drop before a full refit [-]."""
REFIT_ALPHA = 0.05
"""Candidates with ``p_holm`` below this get the Gauss-Newton prediction [-]."""
REFIT_TOP = 3
"""So do the candidates with the largest one-step predictions, this many [-]."""


@dataclass
class Sensitivities:
    """Residuals and output sensitivities of a fitted model, stacked over days/channels.

    Attributes
    ----------
    r : (N,) residuals y - yhat of every valid sample [channel unit]
    J : (N, p) sensitivities to the existing free parameters [channel unit / unit]
    names : the p free-parameter names
    s : candidate name -> (N,) sensitivity d yhat / d beta [channel unit / unit]
    blocks : (day index, channel index, time indices, row slice) of each block
    predictions : day_id -> (T, n_out) free-run prediction
    residuals : day_id -> (T, n_out) measured - predicted (NaN where missing)
    skipped : candidate name -> why no sensitivity was computed
    """

    r: np.ndarray
    J: np.ndarray
    names: list[str]
    s: dict[str, np.ndarray]
    blocks: list[tuple[int, int, np.ndarray, slice]]
    predictions: dict[str, np.ndarray]
    residuals: dict[str, np.ndarray]
    skipped: dict[str, str] = field(default_factory=dict)


def _free_columns(template: ParameterSet, day_ids: Sequence[str]) -> list[tuple[str, str | None]]:
    cols: list[tuple[str, str | None]] = [(p.name, None) for p in template.items_
                                          if p.vary and not p.per_day]
    for d in day_ids:
        cols += [(p.name, d) for p in template.items_ if p.vary and p.per_day]
    return cols


def probe_value(candidate: Candidate, problem) -> float:
    """Finite-difference probe of the candidate parameter [parameter unit]: 10 % of the
    nominal value for heat flows (linear in the parameter); the nominal value itself for
    a sensor lag (a secant over a realistic lag, as the lag is not linear in tau), at
    least two Euler sub-steps."""
    nom = candidate.nominal()
    if candidate.kind == "sensor":
        return max(nom, 2.0 * problem.dt_s / problem.n_sub)
    if nom > 0:
        return 0.1 * nom
    hi = candidate.parameter_object().max
    return 0.01 * hi if np.isfinite(hi) else 1e-3


def compute_sensitivities(problems: Sequence, values: Mapping[str, float],
                          template: ParameterSet, candidates: Sequence[Candidate],
                          rel_step: float = 1e-3) -> Sensitivities:
    """Residuals, existing-parameter Jacobian and candidate sensitivities.

    Parameters
    ----------
    problems : :class:`~thermid.ident.replay.DayReplay` days
        (their model is the fitted structure)
    values : fitted values (``FitResult.values()``)
    template : the fitter's parameter set (which are free, per day)
    candidates : candidates to probe (not yet in the model)
    rel_step : relative finite-difference step of the existing parameters [-]
    """
    day_ids = [p.day_id for p in problems]
    cols = _free_columns(template, day_ids)
    col_index = {c: i for i, c in enumerate(cols)}
    by_name = {p.name: p for p in template.items_}
    r_parts, J_parts, blocks = [], [], []
    s_parts: dict[str, list[np.ndarray]] = {c.name: [] for c in candidates}
    preds, resid = {}, {}
    skipped: dict[str, str] = {}
    row = 0
    for d, prob in enumerate(problems):
        mine = [(n, dd) for (n, dd) in cols if dd is None or dd == prob.day_id]
        base = param_arrays(values, template, prob.day_id)
        B = 1 + len(mine)
        batch = {k: np.repeat(v, B) for k, v in base.items()}
        steps = []
        for j, (n, _) in enumerate(mine):
            x = float(base[n][0])
            p = by_name[n]
            h = rel_step * max(abs(x), 1e-6)
            if x + h > p.max:
                h = -h
            batch[n][1 + j] = x + h
            steps.append(batch[n][1 + j] - x)
        sim = np.asarray(prob.simulate(batch))
        pred = sim[0]
        preds[prob.day_id] = pred
        e = prob.measured - pred
        resid[prob.day_id] = e
        sens_c = {}
        for c in candidates:
            try:
                sens_c[c.name] = _candidate_sensitivity(prob, c, base, pred)
            except Exception as exc:  # noqa: BLE001 - a candidate may not run on a day
                skipped[c.name] = f"{prob.day_id}: {exc}"
        for ch in range(e.shape[1]):
            idx = np.flatnonzero(np.isfinite(e[:, ch]))
            n = idx.size
            sl = slice(row, row + n)
            blocks.append((d, ch, idx, sl))
            r_parts.append(e[idx, ch])
            Jb = np.zeros((n, len(cols)))
            for j, key in enumerate(mine):
                Jb[:, col_index[key]] = (sim[1 + j, idx, ch] - pred[idx, ch]) / steps[j]
            J_parts.append(Jb)
            for c in candidates:
                if c.name in sens_c:
                    s_parts[c.name].append(sens_c[c.name][idx, ch])
            row += n
    s = {k: np.concatenate(v) for k, v in s_parts.items() if k not in skipped and v}
    r = np.concatenate(r_parts) if r_parts else np.zeros(0)
    J = np.vstack(J_parts) if J_parts else np.zeros((0, len(cols)))
    names = [n if dd is None else f"{n}@{dd}" for n, dd in cols]
    return Sensitivities(r, J, names, s, blocks, preds, resid, skipped)


def _candidate_sensitivity(prob, c: Candidate, base: Mapping[str, np.ndarray],
                           pred: np.ndarray) -> np.ndarray:
    h = probe_value(c, prob)
    model = prob.model if c.effect in prob.model.effects else prob.model.with_effects(c.effect)
    pc = prob.with_model(model)
    if c.kind == "sensor":
        params = dict(base)
        params[c.parameter] = np.array([h])
        out = np.asarray(pc.simulate(params))[0]
        return (out - pred) / h
    params = {k: np.repeat(v, 2) for k, v in base.items()}
    params[c.parameter] = np.array([0.0, h])
    out = np.asarray(pc.simulate(params))
    return (out[1] - out[0]) / h


# ----------------------------------------------------------------------------- whitening
def lag1(e: np.ndarray) -> float:
    """Lag-1 autocorrelation of a series [-] (0 for < 3 samples)."""
    if e.size < 3:
        return 0.0
    c = e - e.mean()
    den = float(c @ c)
    return 0.0 if den == 0 else float(c[1:] @ c[:-1] / den)


def prais_winsten(x: np.ndarray, rho: float) -> np.ndarray:
    """AR(1) prewhitening along axis 0: x_0 sqrt(1 - rho^2), x_k - rho x_{k-1}."""
    out = np.empty_like(x, dtype=float)
    out[0] = x[0] * np.sqrt(1.0 - rho * rho)
    out[1:] = x[1:] - rho * x[:-1]
    return out


def _orth_basis(A: np.ndarray) -> np.ndarray:
    if A.shape[1] == 0:
        return np.zeros((A.shape[0], 0))
    nrm = np.linalg.norm(A, axis=0)
    keep = nrm > 0
    A = A[:, keep] / nrm[keep]
    if A.shape[1] == 0:
        return np.zeros((A.shape[0], 0))
    Q, R = np.linalg.qr(A)
    d = np.abs(np.diag(R))
    return Q[:, d > 1e-10 * max(d.max(), 1e-300)]


def project_out(Q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v with the span of the orthonormal columns Q removed."""
    return v - Q @ (Q.T @ v) if Q.shape[1] else v.copy()


@dataclass(frozen=True)
class ScoreResult:
    """Score test of one candidate.

    Attributes
    ----------
    candidate : candidate name
    statistic : LM statistic on prewhitened data [-], chi2(1) under the null
    p_value : chi2(1) upper tail [-]
    p_holm : Holm-adjusted p-value over the candidates tested [-]
    predicted_drop : predicted drop of the sum of squared errors [channel unit^2]
    predicted_share : predicted drop / current SSE [-]
    beta_hat : predicted parameter value [candidate unit]
    sign_ok : ``beta_hat`` has the expected sign
    unexplained_fraction : |s_perp| / |s|, share of the sensitivity the existing
        parameters cannot mimic [-]
    linear_drop : one-step (linearised) predicted drop [channel unit^2]
    predicted_drop_method : ``"linear"`` or ``"gauss_newton_<k>"`` (k steps of
        :func:`refit_prediction`)
    refit_value : the candidate parameter after those steps [candidate unit] (NaN if
        linear)
    """

    candidate: str
    statistic: float
    p_value: float
    p_holm: float
    predicted_drop: float
    predicted_share: float
    beta_hat: float
    sign_ok: bool
    unexplained_fraction: float
    linear_drop: float = float("nan")
    predicted_drop_method: str = "linear"
    refit_value: float = float("nan")

    @property
    def significant(self) -> bool:
        return self.p_holm < 0.05

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["significant"] = self.significant
        return d


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm step-down adjusted p-values."""
    p = np.asarray(p, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adj = np.empty(m)
    run = 0.0
    for i, k in enumerate(order):
        run = max(run, min(1.0, (m - i) * p[k]))
        adj[k] = run
    return adj


def hac_bandwidth(n: int) -> int:
    """Bartlett-kernel bandwidth of :func:`score_hac_variance` for a block of ``n``
    samples: ``floor(sqrt(n))`` lags [samples] (wide, as the residual of a slightly wrong
    model is correlated over the plant's time constants, not over a few samples)."""
    return int(np.sqrt(max(n, 0)))


def score_hac_variance(u: np.ndarray, blocks: Sequence[tuple]) -> float:
    """Long-run (Newey-West, Bartlett kernel) variance of the score ``sum u`` with
    ``u = r_w s_w_perp`` (prewhitened residual times prewhitened projected sensitivity),
    summed over independent blocks (day, channel).

    ``V = sum_blocks [g_0 + 2 sum_{k=1..L} (1 - k / (L + 1)) g_k]``,
    ``g_k = sum_t u_t u_{t-k}``, L = :func:`hac_bandwidth`. Under the null with white
    prewhitened residuals it equals ``sigma^2 |s_w_perp|^2``; when a small structural
    mismatch leaves residual colour that AR(1) does not remove (a non-uniform cabin, probe
    lags, logger resolution on testbench days), the score's variance is larger and the
    plain LM statistic would call almost any slow candidate significant.
    """
    total = 0.0
    for _, _, _, sl in blocks:
        ub = u[sl]
        n = ub.size
        if n == 0:
            continue
        L = min(hac_bandwidth(n), n - 1)
        v = float(ub @ ub)
        for k in range(1, L + 1):
            v += 2.0 * (1.0 - k / (L + 1.0)) * float(ub[k:] @ ub[:-k])
        total += max(v, 0.0)
    return total


def score_tests(sens: Sensitivities, candidates: Sequence[Candidate]) -> dict[str, ScoreResult]:
    """Score test of every candidate with a sensitivity (see module docstring).

    Returns
    -------
    candidate name -> :class:`ScoreResult`
    """
    if sens.r.size == 0:
        raise ConfigError("no valid residuals to test")
    names = [c.name for c in candidates if c.name in sens.s]
    signs = {c.name: c.expected_sign for c in candidates}
    N, p = sens.J.shape
    # prewhitening per block
    rw = np.empty(N)
    Jw = np.empty_like(sens.J)
    Sw = {n: np.empty(N) for n in names}
    for _, _, _, sl in sens.blocks:
        rb = sens.r[sl]
        if rb.size < 3:
            rho, sd = 0.0, 1.0
        else:
            rho = min(max(lag1(rb), 0.0), RHO_MAX)
        wr = prais_winsten(rb, rho) if rb.size else rb
        sd = float(np.sqrt(np.mean(wr * wr))) if rb.size else 1.0
        sd = sd if sd > 0 else 1.0
        rw[sl] = wr / sd
        Jw[sl] = prais_winsten(sens.J[sl], rho) / sd if rb.size else sens.J[sl]
        for n in names:
            Sw[n][sl] = prais_winsten(sens.s[n][sl], rho) / sd if rb.size else sens.s[n][sl]
    Qw = _orth_basis(Jw)
    Qo = _orth_basis(sens.J)
    rwp = project_out(Qw, rw)
    sigma2 = float(rwp @ rwp) / max(N - Qw.shape[1], 1)
    sse = float(sens.r @ sens.r)
    raw = []
    for n in names:
        swp = project_out(Qw, Sw[n])
        so = project_out(Qo, sens.s[n])
        ss_w = float(swp @ swp)
        ss_o = float(so @ so)
        var = max(sigma2 * ss_w, score_hac_variance(rwp * swp, sens.blocks))
        stat = (float(rwp @ swp) ** 2 / var) if ss_w > 0 and var > 0 else 0.0
        g = float(sens.r @ so)
        drop = g * g / ss_o if ss_o > 0 else 0.0
        beta = g / ss_o if ss_o > 0 else 0.0
        frac = float(np.sqrt(ss_o / max(float(sens.s[n] @ sens.s[n]), 1e-300)))
        raw.append((n, stat, float(stats.chi2.sf(stat, 1)), drop, beta, frac))
    adj = holm([x[2] for x in raw]) if raw else np.zeros(0)
    out = {}
    for (n, stat, pv, drop, beta, frac), pa in zip(raw, adj, strict=True):
        out[n] = ScoreResult(n, stat, pv, float(pa), drop, drop / sse if sse > 0 else 0.0,
                             beta, bool(np.sign(beta) == signs[n] or beta == 0.0), frac,
                             linear_drop=drop)
    return out


def projected_sensitivities(sens: Sensitivities) -> dict[str, np.ndarray]:
    """Candidate sensitivities with the existing parameters' directions removed (OLS)."""
    Qo = _orth_basis(sens.J)
    return {n: project_out(Qo, v) for n, v in sens.s.items()}


# ------------------------------------------------------------ prediction before a full refit
@dataclass(frozen=True)
class RefitPrediction:
    """Outcome of :func:`refit_prediction`.

    Attributes
    ----------
    candidate : candidate name
    sse_before : SSE of the fit without the candidate [channel unit^2]
    sse_after : SSE after the Gauss-Newton steps [channel unit^2]
    value : the candidate parameter there [candidate unit]
    steps : accepted steps [-]
    values : every free parameter there, by result name (per-day as ``"name@day"``)
    """

    candidate: str
    sse_before: float
    sse_after: float
    value: float
    steps: int
    values: dict[str, float]

    @property
    def drop(self) -> float:
        """Predicted drop of the SSE before a full refit [channel unit^2]."""
        return self.sse_before - self.sse_after


def candidate_bounds(candidate: Candidate, problem) -> tuple[float, float]:
    """Bounds of the candidate parameter when it is added [candidate unit]: its own
    bounds; a sensor lag is at least one Euler sub-step (as :func:`~.extend.extend`)."""
    p = candidate.parameter_object()
    lo = float(p.min)
    if candidate.kind == "sensor":
        lo = max(lo, problem.dt_s / problem.n_sub)
    return lo, float(p.max)


def refit_prediction(problems: Sequence, values: Mapping[str, float], template: ParameterSet,
                     candidate: Candidate, start: float | None = None, *,
                     n_steps: int = REFIT_STEPS,
                     rel_step: float = 1e-3, sse_before: float | None = None,
                     damping: Sequence[float] = (1e-8, 1e-5, 1e-2, 1.0), rtol: float = 1e-4
                     ) -> RefitPrediction:
    """Predicted drop before a full refit: ``n_steps`` bounded, damped Gauss-Newton steps on
    the candidate parameter and every existing free parameter (see the module docstring).

    Parameters
    ----------
    problems : the days (fitted structure, without the candidate)
    values : fitted values (``FitResult.values()``) [their units]
    template : the fitter's parameter set
    candidate : the candidate added
    start : start of its parameter [candidate unit]; default the fit point (absent: 0,
        a sensor lag at its lower bound), where the first step is the one-step
        prediction of :func:`score_tests` evaluated on the model
    n_steps : Gauss-Newton steps [-]
    rel_step : relative finite-difference step [-]
    sse_before : SSE of the fit without the candidate (computed if ``None``)
    damping : Levenberg damping values tried in each step, on the column-scaled
        problem (the best of them and of half the least-damped step is taken) [-]
    rtol : stop when a step lowers the SSE by less than this fraction [-]
    """
    day_ids = [p.day_id for p in problems]
    cols = _free_columns(template, day_ids)
    by_name = {p.name: p for p in template.items_}
    keys = [n if d is None else f"{n}@{d}" for n, d in cols]
    x = np.array([float(values.get(k, values.get(n, by_name[n].value)))
                  for k, (n, _) in zip(keys, cols, strict=True)])
    lo = np.array([float(by_name[n].min) for n, _ in cols])
    hi = np.array([float(by_name[n].max) for n, _ in cols])
    clo, chi = candidate_bounds(candidate, problems[0])
    absent = 0.0 if candidate.kind != "sensor" else clo
    x = np.append(np.clip(x, lo, hi), float(np.clip(absent if start is None else start, clo, chi)))
    lo, hi = np.append(lo, clo), np.append(hi, chi)
    cols = [*cols, (candidate.parameter, None)]
    models = [p if candidate.effect in p.model.effects else p.with_model(p.model.with_effects(candidate.effect))
              for p in problems]
    probe = probe_value(candidate, problems[0])

    def residuals(X: np.ndarray) -> np.ndarray:
        """(B, N) measured - predicted at every valid sample for the rows of X."""
        out = []
        for prob in models:
            params = param_arrays(values, template, prob.day_id, batch=X.shape[0])
            for j, (n, d) in enumerate(cols):
                if d is None or d == prob.day_id:
                    params[n] = X[:, j].copy()
            sim = np.asarray(prob.simulate(params))
            ok = np.isfinite(prob.measured)
            out.append((prob.measured[None] - sim)[:, ok])
        return np.concatenate(out, axis=1)

    if sse_before is None:
        base = x.copy()
        base[-1] = absent
        r_b = residuals(base[None])[0]
        sse_before = float(r_b @ r_b)
    steps = 0
    sse_x = None
    for _ in range(int(n_steps)):
        h = rel_step * np.maximum(np.abs(x), 1e-6)
        h[-1] = max(h[-1], 0.01 * abs(probe))
        h = np.where(x + h > hi, -h, h)
        X = np.repeat(x[None], 1 + x.size, axis=0)
        X[1:] += np.diag(h)
        with np.errstate(all="ignore"):
            R = residuals(X)
        ok_rows = np.isfinite(R).all(axis=1)
        if not ok_rows[0]:
            break
        r0 = R[0]
        sse_x = float(r0 @ r0)
        with np.errstate(all="ignore"):
            Jp = -(R[1:] - r0).T / h  # d prediction / d x, (N, p + 1)
        Jp[:, ~ok_rows[1:]] = 0.0  # a perturbation the simulator cannot run: no direction
        D = np.linalg.norm(Jp, axis=0)
        D = np.where(D > 0, D, 1.0)
        A = Jp / D
        k = A.shape[1]
        box = ((lo - x) * D, (hi - x) * D)
        # one batch of trial points: Levenberg damping over four decades, and a half step
        trials = []
        for mu in damping:
            sol = lsq_linear(np.vstack([A, np.sqrt(mu) * np.eye(k)]), np.r_[r0, np.zeros(k)],
                             bounds=box, method="trf")
            trials.append(sol.x / D)
        trials.append(0.5 * trials[0])
        T = np.clip(x[None] + np.array(trials), lo, hi)
        with np.errstate(all="ignore"):
            Rt = residuals(T)
            sse_t = np.einsum("bn,bn->b", Rt, Rt)
        sse_t = np.where(np.isfinite(sse_t), sse_t, np.inf)
        b = int(np.argmin(sse_t))
        if not sse_t[b] < sse_x:
            break
        gain = sse_x - float(sse_t[b])
        x, sse_x = T[b], float(sse_t[b])
        steps += 1
        if gain < rtol * sse_x:
            break
    if sse_x is None:
        r0 = residuals(x[None])[0]
        sse_x = float(r0 @ r0)
    names = [n if d is None else f"{n}@{d}" for n, d in cols]
    return RefitPrediction(candidate.name, float(sse_before), sse_x, float(x[-1]), steps,
                           dict(zip(names, map(float, x), strict=True)))


def refine_predictions(problems: Sequence, values: Mapping[str, float], template: ParameterSet,
                       candidates: Sequence[Candidate], scores: Mapping[str, ScoreResult],
                       sse: float, *, n_steps: int = REFIT_STEPS, alpha: float = REFIT_ALPHA,
                       top: int = REFIT_TOP, store: dict | None = None,
                       restart_from_prior: bool = True) -> dict[str, ScoreResult]:
    """Score results with the predicted drop of every candidate significant at ``alpha``
    (Holm) and of the ``top`` largest one-step predictions replaced by
    :func:`refit_prediction` (when the steps lower the SSE below the fit's); the others
    keep the one-step prediction (``predicted_drop_method="linear"``).

    Parameters
    ----------
    problems, values, template : the fit (see :func:`compute_sensitivities`)
    candidates : the candidates tested
    scores : :func:`score_tests` of them
    sse : SSE of the fit [channel unit^2]
    n_steps : Gauss-Newton steps [-] (0: keep the one-step predictions)
    alpha : significance level that selects the candidates [-]
    top : also refine this many of the largest one-step predictions [-] (the ranking of
        view (a) is by predicted drop, so a candidate the one-step prediction underrates
        still gets its chance)
    store : if given, candidate name -> :class:`RefitPrediction` of the refined ones
        (their parameter vectors can warm-start :func:`~.extend.extend`)
    restart_from_prior : also step from the existing shared parameters' values before the
        base fit (``init_value``), as :func:`~.extend.extend` does, and keep the lower SSE
    """
    out = dict(scores)
    if n_steps <= 0:
        return out
    prior = {q.name: float(q.init_value) for q in template.items_
             if q.vary and not q.per_day and q.init_value is not None} if restart_from_prior else {}
    lead = set(sorted((n for n in scores), key=lambda n: (-scores[n].linear_drop, n))[:max(top, 0)])
    for c in candidates:
        s = scores.get(c.name)
        if s is None or not (s.p_holm < alpha or c.name in lead):
            continue
        pr = refit_prediction(problems, values, template, c, n_steps=n_steps, sse_before=sse)
        if prior:  # the second start of extend(): the existing parameters' prior values
            pr2 = refit_prediction(problems, {**values, **prior}, template, c, n_steps=n_steps,
                                   sse_before=sse)
            pr = pr2 if pr2.sse_after < pr.sse_after else pr
        if not pr.drop > 0:
            continue
        if store is not None:
            store[c.name] = pr
        out[c.name] = replace(s, predicted_drop=pr.drop,
                              predicted_share=pr.drop / sse if sse > 0 else 0.0,
                              predicted_drop_method=f"gauss_newton_{pr.steps}",
                              refit_value=pr.value)
    return out
