"""Add a candidate effect, refit with a warm start, and compare before and after.

The refit starts from the fit (and the new parameter's start value) and, by default,
also from the existing parameters' prior values; the better of the two is kept.

Before/after: fit % and RMSE per day and channel, held-out RMSE, residual whiteness,
the segment waterfall (SSE of the worst segments before vs after), ΔAIC, ΔBIC and the
likelihood-ratio test of the two models with AR(1) errors (:func:`ar1_log_likelihood`:
each model's residual of each day and channel an AR(1) process with its own lag-1
coefficient, a common innovation variance; ``LR = 2 (l_1 - l_0) ~ chi2(k)``). The
residuals of a thermal model are strongly autocorrelated; the plain Gaussian LR with all
samples would call nearly any added term significant, and the one with the effective
sample size ``n (1 - rho)/(1 + rho)`` of the refit none (with ``rho`` near 1 the refit's
n_eff is a handful of samples even when the error fell fourfold). The change is
accepted if the LR p-value is < 0.05 and the held-out RMSE improves (when held-out days
are given).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats

from thermid.errors import FitError
from thermid.ident.diagnose.candidates import Candidate, candidate_from_effect
from thermid.ident.diagnose.lakefit import values_for
from thermid.ident.diagnose.lineage import append_lineage
from thermid.ident.diagnose.localise import acf_with_bounds, worst_segments
from thermid.ident.diagnose.params import param_arrays, template_with
from thermid.ident.diagnose.score import RHO_MAX, lag1, prais_winsten
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.results import FitResult
from thermid.ident.validate import calibrate_per_day
from thermid.metrics import channel_metrics
from thermid.sim.effects import load_effect_file, registered_effects


def day_metrics(problems: Sequence, values: Mapping[str, float], template) -> dict:
    """day -> channel -> metrics of the free-run prediction. A per-day parameter the
    values lack (a held-out day's initial state) starts from the day's first measurement
    (:func:`~thermid.ident.diagnose.lakefit.values_for`), not from the template's value."""
    values = values_for(values, template, problems)
    out = {}
    for p in problems:
        pred = np.asarray(p.simulate(param_arrays(values, template, p.day_id)))[0]
        out[p.day_id] = {ch: channel_metrics(p.measured[:, c], pred[:, c])
                         for c, ch in enumerate(p.output_names)}
    return out


def heldout_metrics(result: FitResult, heldout: Sequence, template) -> dict:
    """day -> channel -> metrics of the held-out days' free-run predictions.

    A held-out day has no fitted per-day values. Initial states that are measured (the
    cabin air, the coolant) start at the first measurement; free per-day initial states
    of unmeasured nodes (``T_m0``, ``T_w0`` of a fit with ``vary_initial_states``: a car
    that was not soaked) are calibrated on the first 10 % of the day with the shared
    parameters fixed (:func:`~thermid.ident.validate.calibrate_per_day`, as the
    leave-one-day-out validation does), and the metrics use the remaining samples.
    """
    out = {}
    for p in heldout:
        unmeasured = set(getattr(p, "unmeasured_initial_parameters", ()))
        cal = [q for q in template.items_ if q.per_day and q.vary and q.name in unmeasured]
        if not cal:
            out.update(day_metrics([p], result.values(), template))
            continue
        pred, n0 = calibrate_per_day(result, p, template, [q for q in template.items_ if q.per_day])
        out[p.day_id] = {ch: channel_metrics(p.measured[n0:, c], pred[n0:, c])
                         for c, ch in enumerate(p.output_names)}
    return out


def ar1_log_likelihood(residuals: Mapping[str, np.ndarray]) -> tuple[float, int]:
    """Concentrated Gaussian log-likelihood of residuals with AR(1) errors, and the
    number of samples.

    Each day's channel ``r`` is an AR(1) process with its own lag-1 coefficient
    ``rho`` (:func:`~thermid.ident.diagnose.score.lag1`, clipped to [0, RHO_MAX]); the
    Prais-Winsten innovations ``w`` share one variance ``sigma^2 = sum w^2 / n``:
    ``l = -n/2 (ln(2 pi sigma^2) + 1) + 1/2 sum_blocks ln(1 - rho^2)``.

    Parameters
    ----------
    residuals : day -> (T, n_out) measured - predicted [channel unit] (NaN skipped)
    """
    sse_w, n, jac = 0.0, 0, 0.0
    for r in residuals.values():
        r = np.asarray(r, dtype=float).reshape(len(r), -1)
        for c in range(r.shape[1]):
            e = r[np.isfinite(r[:, c]), c]
            if e.size == 0:
                continue
            rho = min(max(lag1(e), 0.0), RHO_MAX)
            w = prais_winsten(e, rho)
            sse_w += float(w @ w)
            n += e.size
            jac += 0.5 * math.log(1.0 - rho * rho)
    if n == 0 or sse_w <= 0.0:
        return math.inf, n
    return -0.5 * n * (math.log(2.0 * math.pi * sse_w / n) + 1.0) + jac, n


def _pooled_rmse(m: dict) -> float:
    num = sum(v["rmse"] ** 2 * v["n"] for d in m.values() for v in d.values())
    den = sum(v["n"] for d in m.values() for v in d.values())
    return math.sqrt(num / den) if den else float("nan")


def summary(result: FitResult, problems: Sequence, template, heldout: Sequence = ()) -> dict:
    """Metrics of one fit: SSE, AIC, BIC, fit %, RMSE, held-out RMSE, whiteness."""
    fitm = day_metrics(problems, result.values(), template)
    e = np.concatenate([np.asarray(r)[:, 0] for r in result.residuals.values()])
    w = acf_with_bounds(e[np.isfinite(e)], 30)
    out = {"sse": result.chi2, "aic": result.aic, "bic": result.bic, "n_eff": result.n_eff,
           "n_free": result.n_free, "rmse": _pooled_rmse(fitm),
           "fit_percent": {d: {c: v["nrmse_fit_percent"] for c, v in m.items()} for d, m in fitm.items()},
           "whiteness": {"ljung_box_p": w.ljung_box_p, "fraction_outside": w.fraction_outside}}
    if heldout:
        hm = heldout_metrics(result, heldout, template)
        out["heldout_rmse"] = _pooled_rmse(hm)
        out["heldout"] = hm
    return out


@dataclass
class Extension:
    """Outcome of :func:`extend`.

    Attributes
    ----------
    candidate : what was added
    before, after : :func:`summary` of the two fits
    result : the refit
    template : its parameter set
    problems, heldout : the days with the extended model
    delta_aic, delta_bic : after - before [-]
    lr_statistic, lr_p_value : likelihood-ratio test [-]
    realised_drop : SSE before - after [unit^2]
    waterfall : worst segments before with their SSE before and after
    accepted : the decision; ``reason`` says why
    previous : the fit before the change (for before/after figures)
    """

    candidate: Candidate
    before: dict
    after: dict
    result: FitResult
    template: object
    problems: list
    heldout: list
    delta_aic: float
    delta_bic: float
    lr_statistic: float
    lr_p_value: float
    realised_drop: float
    waterfall: list[dict]
    accepted: bool
    reason: str
    previous: FitResult | None = None

    def to_dict(self) -> dict:
        return {"candidate": self.candidate.describe(), "before": self.before, "after": self.after,
                "delta_aic": self.delta_aic, "delta_bic": self.delta_bic,
                "lr_statistic": self.lr_statistic, "lr_p_value": self.lr_p_value,
                "realised_drop": self.realised_drop, "waterfall": self.waterfall,
                "accepted": self.accepted, "reason": self.reason,
                "parameter": self.result[self.candidate.parameter].to_dict()}


def resolve_candidate(effect: str | Candidate | None = None, effect_file: str | Path | None = None
                      ) -> Candidate:
    """A candidate from a library name, a registered effect, or a user's effect file."""
    if isinstance(effect, Candidate):
        return effect
    if effect_file is not None:
        path = str(Path(effect_file).resolve())
        effs = [e for e in registered_effects().values() if e.origin == path]
        if not effs:  # not imported yet (importing twice would re-register)
            effs = load_effect_file(effect_file)
        name = effect or effs[0].name
        return candidate_from_effect(name)
    return candidate_from_effect(effect)


def extend(problems: Sequence, result: FitResult, template, effect: str | Candidate | None = None,
           *, effect_file: str | Path | None = None, heldout: Sequence = (),
           start_value: float | None = None, fitter_kwargs: Mapping | None = None,
           lineage: str | Path | None = None, why: str = "", model_name: str = "model",
           warm_values: Mapping[str, float] | None = None,
           restart_from_prior: bool = True) -> Extension:
    """Add ``effect`` to the model, refit warm-started from ``result``, compare.

    Parameters
    ----------
    problems : fit days with the current structure
    result : the current fit
    template : its parameter set
    effect : candidate/effect name (or a :class:`Candidate`)
    effect_file : a user's Python file registering the effect
    heldout : held-out days (current structure)
    start_value : start of the new parameter (e.g. the score test's prediction);
        default its nominal value
    fitter_kwargs : extra :class:`GreyBoxFitter` settings
    lineage : JSON Lines file to record the decision in (``None``: not recorded)
    why : the diagnosis behind the change, for the lineage
    model_name : model name in the lineage
    warm_values : start values by result name that replace the fit's (e.g. the
        parameter vector of the diagnosis's prediction before a full refit,
        ``Diagnosis.extras["refit_predictions"][name].values``) [their units]; without
        them the refit starts at the fit and ``start_value``
    restart_from_prior : also refit from the existing shared parameters' values before
        the base fit (their ``init_value``, the prior) and keep the fit with the lower
        SSE: from a degenerate base fit (e.g. the shell cut off from the cabin when the
        days carry sun the base model lacks) the warm start alone can stall
    """
    cand = resolve_candidate(effect, effect_file)
    p = cand.parameter_object()
    lo = p.min
    if cand.kind == "sensor":
        lo = max(lo, problems[0].dt_s / problems[0].n_sub)
    v0 = cand.nominal() if start_value is None else float(start_value)
    v0 = float(np.clip(v0, lo, p.max)) if v0 > lo else float(min(max(cand.nominal(), lo), p.max))
    newp = replace(p, value=v0, min=lo, vary=True)
    tmpl2 = template_with(template, newp)
    new = [d.with_model(d.model.with_effects(cand.effect)) for d in problems]
    new_h = [d.with_model(d.model.with_effects(cand.effect)) for d in heldout]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base_vals = {**result.values(), **dict(warm_values or {})}
        starts = [result if not warm_values else _WarmValues(base_vals)]
        prior = {q.name: float(q.init_value) for q in template.items_
                 if q.vary and not q.per_day and q.init_value is not None}
        if restart_from_prior and prior:
            starts.append(_WarmValues({**base_vals, **prior}))
        res2, err = None, None
        for warm in starts:
            try:
                r = GreyBoxFitter(tmpl2, **dict(fitter_kwargs or {})).fit(
                    new, warm_start=warm, model_structure={"effects": list(new[0].model.effects)})
            except (FitError, ValueError) as exc:  # a start the simulator cannot run
                err = exc
                continue
            if res2 is None or r.chi2 < res2.chi2:
                res2 = r
        if res2 is None:
            raise FitError(f"refit with {cand.name} failed from every start: {err}") from err
    before = summary(result, problems, template, heldout)
    after = summary(res2, new, tmpl2, new_h)
    k = res2.n_free - result.n_free
    ll0, _ = ar1_log_likelihood(result.residuals)
    ll1, _ = ar1_log_likelihood(res2.residuals)
    lr = max(2.0 * (ll1 - ll0), 0.0) if math.isfinite(ll1) else math.inf
    lr_p = float(stats.chi2.sf(lr, max(k, 1)))
    segs = worst_segments(problems, result.residuals, top=5)
    after_segs = {(s.day_id, s.channel, s.start_s): s.sse
                  for s in worst_segments(new, res2.residuals, top=0)}
    wf = [{**s.to_dict(), "sse_after": after_segs.get((s.day_id, s.channel, s.start_s), 0.0)}
          for s in segs]
    better_h = (not heldout) or after["heldout_rmse"] < before["heldout_rmse"]
    accepted = lr_p < 0.05 and better_h
    reason = (f"LR p = {lr_p:.2g}" + ("" if not heldout else
              f", held-out RMSE {before['heldout_rmse']:.3g} -> {after['heldout_rmse']:.3g}"))
    ext = Extension(cand, before, after, res2, tmpl2, new, new_h, res2.aic - result.aic,
                    res2.bic - result.bic, lr, lr_p, result.chi2 - res2.chi2, wf, accepted, reason, result)
    if lineage is not None:
        append_lineage({"model": model_name, "action": "add_effect", "what": f"add {cand.effect}",
                        "effect": cand.describe(), "why": why or f"candidate {cand.name}",
                        "metrics_before": _lean(before), "metrics_after": _lean(after),
                        "delta_aic": ext.delta_aic, "delta_bic": ext.delta_bic,
                        "lr_p_value": lr_p, "accepted": accepted, "reason": reason}, lineage)
    return ext


@dataclass(frozen=True)
class _WarmValues:
    """Start values by result name, in the shape :meth:`GreyBoxFitter.fit` reads."""

    data: Mapping[str, float]

    def values(self) -> dict[str, float]:
        return dict(self.data)


def _lean(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in ("heldout",)}
