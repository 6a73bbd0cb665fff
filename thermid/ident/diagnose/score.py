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
  ``LM = (r_w . s_w_perp)^2 / (sigma_w^2 s_w_perp . s_w_perp)`` ~ chi2(1) under the null.
  ``p_holm`` adjusts the p-values for testing several candidates (Holm).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from thermid.errors import ConfigError
from thermid.ident.diagnose.candidates import Candidate
from thermid.ident.diagnose.vehicle_problem import param_arrays
from thermid.sim.parameters import ParameterSet

RHO_MAX = 0.98
"""Cap of the lag-1 autocorrelation used to prewhiten [-]."""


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
    problems : :class:`~thermid.ident.diagnose.vehicle_problem.VehicleDayProblem` days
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
        stat = (float(rwp @ swp) ** 2 / (sigma2 * ss_w)) if ss_w > 0 and sigma2 > 0 else 0.0
        g = float(sens.r @ so)
        drop = g * g / ss_o if ss_o > 0 else 0.0
        beta = g / ss_o if ss_o > 0 else 0.0
        frac = float(np.sqrt(ss_o / max(float(sens.s[n] @ sens.s[n]), 1e-300)))
        raw.append((n, stat, float(stats.chi2.sf(stat, 1)), drop, beta, frac))
    adj = holm([x[2] for x in raw]) if raw else np.zeros(0)
    out = {}
    for (n, stat, pv, drop, beta, frac), pa in zip(raw, adj, strict=True):
        out[n] = ScoreResult(n, stat, pv, float(pa), drop, drop / sse if sse > 0 else 0.0,
                             beta, bool(np.sign(beta) == signs[n] or beta == 0.0), frac)
    return out


def projected_sensitivities(sens: Sensitivities) -> dict[str, np.ndarray]:
    """Candidate sensitivities with the existing parameters' directions removed (OLS)."""
    Qo = _orth_basis(sens.J)
    return {n: project_out(Qo, v) for n, v in sens.s.items()}
