"""View (b)'s unknown heat flow explained by the logged channels, on a diagnosed fit.

:func:`explain_diagnosis` takes a :class:`~thermid.ident.diagnose.rank.Diagnosis` (its
disturbance estimate, linearisations and output sensitivities) and the days it was made
on and calls :func:`~thermid.ident.diagnose.explain.explain_heat_flow` with every logged
channel, the model's existing parameter directions and its fixed paths
(:func:`~thermid.ident.diagnose.explain.path_controls`) as controls, the library's shares and
the model's own output sensitivity to a heat flow on the node. :func:`joint_verdict`
ranks the library candidates and the data-driven proposals together by their predicted
drop of the squared output error; a candidate whose estimate has the wrong sign is never
the answer, and an empty result says why it is empty.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, EffectError, FitError
from thermid.ident.diagnose.candidates import candidate_from_effect
from thermid.ident.diagnose.explain import (
    Driver,
    EffectProposal,
    Explanation,
    explain_heat_flow,
    feature_values,
    linear_heat_response,
    path_controls,
    proposal_from_driver,
    verdict_text,
    write_effect_file,
)
from thermid.ident.diagnose.rank import Diagnosis
from thermid.ident.diagnose.score import REFIT_STEPS, refit_prediction
from thermid.sim.parameters import ParameterSet

MAX_POINTS_PER_DAY = 2000
"""Most samples per day of the heat-flow series stored for the report's figures [-]."""


@dataclass(frozen=True)
class DiagnosisExplanation:
    """The data-driven explanation of a diagnosis (:func:`explain_diagnosis`).

    Attributes
    ----------
    explanation : the ranked drivers and their verdict (``None`` if view (b) is missing)
    proposal : the effect proposed from the named driver (``None`` without one)
    channels : every logged channel over the concatenated days (for the effect file check)
    node_temp_degC : the measured node temperature over the concatenated days [degC]
    series : day id -> arrays for the figures (``time_s``, ``heat_flow_W``, ``std_W`` and
        the best driver's heat flow ``driver_W``, at most :data:`MAX_POINTS_PER_DAY` each)
    why_empty : why there is no explanation (empty when there is one)
    """

    explanation: Explanation | None
    proposal: EffectProposal | None
    channels: pd.DataFrame | None
    node_temp_degC: np.ndarray | None
    series: dict[str, dict[str, list[float]]]
    why_empty: str = ""


def _stride(n: int, most: int = MAX_POINTS_PER_DAY) -> int:
    """Step that keeps at most ``most`` of ``n`` samples [-]."""
    return max(1, -(-n // most))


def refine_data_prediction(problems: Sequence, values: Mapping[str, float],
                           template: ParameterSet, driver: Driver, node: str,
                           sse_before: float, *, n_steps: int = REFIT_STEPS) -> tuple[float, int]:
    """Predicted relative drop of the squared output error when the effect of ``driver``
    joins the model, refined as the library's (:mod:`thermid.ident.diagnose.score`).

    The driver is written as its plug-in effect (:func:`~.explain.write_effect_file`,
    under a probe name so that the file the user writes later registers its own name),
    loaded, and ``n_steps`` bounded Gauss-Newton steps of
    :func:`~thermid.ident.diagnose.score.refit_prediction` move its coefficient (from 0,
    the fit point) and every existing free parameter; the larger drop of the start at
    the fit and the start at the existing parameters' prior values is kept, as
    :func:`~thermid.ident.diagnose.score.refine_predictions` does.

    Parameters
    ----------
    problems, values, template : the fit (its days, values and parameter set)
    driver : the data-driven driver (physical sign)
    node : node its heat flow enters
    sse_before : SSE of the fit [output unit^2]
    n_steps : Gauss-Newton steps [-]

    Returns
    -------
    (drop, steps, k_refit)
        ``drop / sse_before`` [-] (0 when the steps do not lower the SSE), the steps taken
        and the coefficient where they end [the driver's k_unit] (NaN without a step that
        lowers the SSE).
    """
    prop = proposal_from_driver(driver, node=node)
    probe = replace(prop, name=f"{prop.name}_probe", parameter=f"k_{prop.name}_probe")
    with tempfile.TemporaryDirectory(prefix="thermid_probe_") as tmp:
        write_effect_file(probe, Path(tmp) / f"{probe.name}.py")
        cand = candidate_from_effect(probe.name)
        starts = [dict(values)]
        prior = {q.name: float(q.init_value) for q in template.items_
                 if q.vary and not q.per_day and q.init_value is not None}
        if prior:
            starts.append({**values, **prior})
        best = None
        for v in starts:
            pr = refit_prediction(problems, v, template, cand, n_steps=n_steps,
                                  sse_before=sse_before)
            if best is None or pr.sse_after < best.sse_after:
                best = pr
    drop = best.drop if best is not None and best.drop > 0 else 0.0
    k_refit = float(best.value) if drop > 0 else float("nan")
    return (drop / sse_before if sse_before > 0 else 0.0), (best.steps if best else 0), k_refit


def explain_diagnosis(problems: Sequence, dg: Diagnosis, values: Mapping[str, float] | None = None,
                      template: ParameterSet | None = None, *,
                      sunlit_area_m2: float | None = None) -> DiagnosisExplanation:
    """Explain view (b)'s unknown heat flow of ``dg`` by every logged channel.

    Parameters
    ----------
    problems : the days ``dg`` was computed on (their ``channels`` hold every logged
        channel on the fit grid, NaN where not logged)
    dg : the diagnosis, with view (b) computed (``extras["disturbance"]``)
    values, template : the fit's values and parameter set; with them the named driver's
        predicted drop is refined as the library's (:func:`refine_data_prediction`),
        without them it stays the one-step linear prediction
    sunlit_area_m2 : the fitted vehicle's glass and opaque exterior area [m^2], the bound
        of an irradiance driver's coefficient (default: the default vehicle's)
    """
    est = dg.extras.get("disturbance")
    if est is None:
        return DiagnosisExplanation(None, None, None, None, {},
                                    "no unknown heat flow was estimated: the model has no "
                                    "measured node of a family view (b) knows")
    fits = dg.extras.get("disturbance_fits", {})
    lins = dg.extras["linearisations"]
    c = int(dg.extras["measured_channel"])
    sens = dg.extras["sensitivities"]
    ch = pd.concat([p.channels.reset_index(drop=True) for p in problems], ignore_index=True)
    tn = np.concatenate([p.measured[:, c] for p in problems])
    pred = np.concatenate([sens.predictions[p.day_id][:, c] for p in problems])
    days = np.concatenate([[p.day_id] * p.time_s.size for p in problems])
    h2o = linear_heat_response([lin.A for lin in lins], float(lins[0].capacities[0]),
                               float(problems[0].dt_s))
    nu = np.asarray(est.nuisance_W, float)
    ex = explain_heat_flow(
        est.heat_flow_W, est.std_W ** 2, est.time_s, tn, ch,
        controls={**{f"nuisance_{i}": nu[:, i] for i in range(nu.shape[1])},
                  **path_controls(problems[0].model.effect_objects,
                                  {nm.partition("@")[0] for nm in sens.names},
                                  [(lin.params, lin.temps, lin.inputs) for lin in lins],
                                  est.node, float(problems[0].dt_s))},
        node=est.node, day=days,
        library_shares={n: f.r2 for n, f in fits.items()},
        library_sign_ok={n: f.sign_ok for n, f in fits.items()},
        residual_K=tn - pred, heat_to_output=h2o,
        output_nuisance=dg.extras.get("output_nuisance"), sunlit_area_m2=sunlit_area_m2)
    if ex.answer is not None and values is not None and template is not None:
        a = ex.answer
        sse = float(sens.r @ sens.r)
        try:
            share, steps, a.k_refit = refine_data_prediction(problems, values, template, a, est.node, sse)
        except (EffectError, ConfigError, FitError, ValueError) as exc:
            share, steps = None, 0
            a.drop_method += f" (the Gauss-Newton refinement could not run: {exc})"
        if share is not None:
            a.linear_drop, a.predicted_drop = a.predicted_drop, share
            a.drop_method = (f"gauss_newton_{steps}: the effect file's coefficient and the existing "
                             f"free parameters refitted, as the library's predictions")
            ex.verdict = verdict_text(ex)
    prop = proposal_from_driver(ex.answer, node=est.node) if ex.answer is not None else None
    lead = ex.answer or next((d for d in ex.drivers if d.admissible), None)
    drv = None
    if lead is not None:
        drv = lead.k * feature_values(lead.spec, {k: ch[k].to_numpy(float) for k in ch
                                                  if pd.api.types.is_numeric_dtype(ch[k])},
                                      tn, dt_s=float(problems[0].dt_s), day=days)
    series: dict[str, dict[str, list[float]]] = {}
    for p in problems:
        sl = est.day_slices[p.day_id]
        step = _stride(sl.stop - sl.start)
        s = {"time_s": est.time_s[sl][::step], "heat_flow_W": est.heat_flow_W[sl][::step],
             "std_W": est.std_W[sl][::step]}
        if drv is not None:
            s["driver_W"] = drv[sl][::step]
        series[p.day_id] = {k: [None if not np.isfinite(x) else float(x) for x in v]
                            for k, v in s.items()}
    return DiagnosisExplanation(ex, prop, ch, tn, series,
                                "" if ex.answer is not None else ex.verdict)


def joint_verdict(dg: Diagnosis, de: DiagnosisExplanation) -> dict[str, Any]:
    """Library candidates and data-driven drivers ranked together by predicted drop.

    Eligible as the answer: the library's best (:func:`~.rank.verdict`: significant,
    agreed, separable, physical sign) and the explanation's named driver (significant
    given the controls, physical sign, consistent across days); the one with the larger
    predicted relative drop of the squared output error wins. Every candidate is listed
    in ``ranked`` with its source, predicted drop, sign and eligibility.

    Returns
    -------
    dict
        ``answer`` (name or ``None``), ``source`` (``"library"``, ``"data"`` or ``None``),
        ``form``, ``predicted_drop`` [-], ``ranked`` and ``statement`` (the words,
        including why there is no answer).
    """
    ex = de.explanation
    ranked: list[dict[str, Any]] = []
    for r in dg.rows:
        ranked.append({"source": "library", "name": r["candidate"], "form": r.get("form", ""),
                       "predicted_drop": float(r["score_predicted_share"]),
                       "sign_ok": bool(r["score_sign_ok"]),
                       "significant": bool(r["score_significant"]),
                       "eligible": r["candidate"] == dg.best})
    if ex is not None:
        named = ex.answer.feature if ex.answer is not None else None
        for d in ex.drivers:
            ranked.append({"source": "data", "name": d.feature, "form": d.form,
                           "predicted_drop": float(d.predicted_drop), "sign_ok": bool(d.sign_ok),
                           "significant": bool(d.significant), "eligible": d.feature == named})
    ranked.sort(key=lambda e: (not e["eligible"], not e["sign_ok"], -e["predicted_drop"],
                               e["source"], e["name"]))
    top = ranked[0] if ranked and ranked[0]["eligible"] else None
    if top is None:
        why = []
        if not dg.rows:
            why.append("no library candidate applies to this model and these days (every "
                       "candidate the model lacks needs a signal the days do not log or "
                       "that never varies)")
        elif dg.best is None:
            why.append("no library candidate is supported by all the evidence: "
                       + "; ".join(dg.statements) + ".")
        why.append(de.why_empty or "no logged signal explains the unknown heat flow")
        statement = "No answer: " + " ".join(why)
    elif top["source"] == "data":
        statement = ex.verdict
        if dg.best is not None:
            lib = next(e for e in ranked if e["name"] == dg.best)
            statement += (f" It is predicted to remove more of the squared error than the "
                          f"library's best, {dg.best} ({lib['predicted_drop']:.0%}).")
    else:
        statement = "; ".join(dg.statements)
        if ex is not None:
            statement += ". Beyond the library: " + ex.verdict
    return {"answer": None if top is None else top["name"],
            "source": None if top is None else top["source"],
            "form": None if top is None else top["form"],
            "predicted_drop": None if top is None else top["predicted_drop"],
            "ranked": ranked, "statement": statement}
