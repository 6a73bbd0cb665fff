"""Report tables: summary metrics against the thesis and the last run, Table 4.1,
parameters with intervals, correlations and data coverage.

Every function returns plain lists of dicts (rows) that the Jinja2 template renders;
numbers are formatted here so the HTML bytes depend on the values only.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thermid.ident.results import dumps_deterministic, write_json_atomic
from thermid.metrics import cumulative_energy_error_percent
from thermid.reports.figures import unit_of
from thermid.reports.inputs import (
    MODEL_CHANNEL,
    ReportInputs,
    fit_core,
    measured_of,
    read_json,
    vehicle_results,
)
from thermid.reports.provenance import git_show

LAST_METRICS = "last_metrics.json"
"""Copy of the previous ``metrics.json`` kept under ``results/`` by :func:`write_metrics`."""


@dataclass(frozen=True)
class ThesisTarget:
    """One of the thesis's headline numbers.

    Attributes
    ----------
    key : ``metrics.json`` key compared with it
    label : what is measured
    value : the thesis number, ``None`` where the text gives none
    unit : its unit
    source : where in the thesis it is stated
    kind : ``"max_abs"`` (pass when ``|metric| <= value``) or ``"info"``
    """

    key: str
    label: str
    value: float | None
    unit: str
    source: str
    kind: str = "max_abs"


THESIS_TARGETS = (
    ThesisTarget("cabin_mae_heldout_degC", "cabin air temperature, mean abs. error (held-out)",
                 1.2, "degC", "§6.1: average error 1.2 °C (Figs. 4.4, 4.5)"),
    ThesisTarget("coolant_mae_heldout_degC", "coolant temperature, mean abs. error (held-out)",
                 1.8, "degC", "§6.1: average error 1.8 °C (Fig. 4.8)"),
    ThesisTarget("catalyst_mae_heldout_degC",
                 "catalyst temperature, mean abs. error (held-out)", 2.2, "degC",
                 "§6.1: average error 2.2 °C (Figs. 4.9, 4.10)"),
    ThesisTarget("heater_energy_error_pct",
                 "heater cumulative energy error, worst day (held-out)", 4.0, "%",
                 "§6.1: within 4 % (Fig. 4.11; §4.6 says 5 %)"),
    ThesisTarget("compressor_r", "compressor network regression R (all points)", None, "-",
                 "Fig. 3.9 (R-values plotted, no number in the text)", "info"),
)


# ----------------------------------------------------------------------------- formatting
def fmt(x: Any, spec: str = ".4g") -> str:
    """Number as text; ``n/a`` for ``None``/NaN; other values via ``str``."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float | np.floating | np.integer):
        f = float(x)
        return "n/a" if not math.isfinite(f) else format(f, spec)
    return str(x)


# ----------------------------------------------------------------------------- metrics
def _pooled_mae(per_day: dict[str, dict[str, dict[str, float]]], channel: str) -> float | None:
    num = den = 0.0
    for chans in per_day.values():
        m = chans.get(channel)
        if not m or m.get("mae") is None or not m.get("n"):
            continue
        num += float(m["mae"]) * float(m["n"])
        den += float(m["n"])
    return num / den if den else None


def model_mae(inp: ReportInputs, model: str) -> tuple[float | None, float | None]:
    """(held-out MAE, fit-day MAE) of ``model``'s main channel [channel unit]."""
    ch = MODEL_CHANNEL.get(model)
    if ch is None:
        return None, None
    held = None
    overall = inp.overall_heldout(model).get(ch)
    if overall and overall.get("mae") is not None:
        held = float(overall["mae"])
    if held is None:
        held = _pooled_mae(inp.heldout_metrics(model), ch)
    mets = (inp.core(model) or inp.fits.get(model) or {}).get("metrics") or {}
    return held, _pooled_mae(mets.get("fit") or {}, ch)


def energy_errors(inp: ReportInputs, model: str = "heater",
                  channel: str = "heater_power_W") -> dict[str, float]:
    """Day -> cumulative energy error 100 (E_model - E_meas) / E_meas [%] of ``model``.

    Held-out days are used when there are any, else the fit days.
    """
    held_e = ((inp.fits.get(model) or {}).get("metrics") or {}).get("heldout") or {}
    given = {d: float(v["error_percent"]) for d, v in sorted(held_e.items())
             if isinstance(v, dict) and v.get("error_percent") is not None}
    if given:
        return given
    series = inp.series(model)
    held = {d: s for d, s in series.items() if s["heldout"]}
    out = {}
    for day, s in sorted((held or series).items()):
        names = list(s["output_names"])
        if channel not in names:
            continue
        c = names.index(channel)
        t = np.asarray(s["time_s"], dtype=float)
        if t.size < 2:
            continue
        dt = np.gradient(t)
        pred = np.array(s["predicted"], dtype=float)[:, c]
        meas = measured_of(s)[:, c]
        e = cumulative_energy_error_percent(meas, pred, dt)
        if math.isfinite(e):
            out[day] = e
    return out


def compressor_r(inp: ReportInputs) -> float | None:
    """Regression R of the compressor network on all points (else test, else val)."""
    d = inp.fits.get("compressor") or {}
    reg = (d.get("regression") or (d.get("lm") or {}).get("regression")
           or (d.get("fit") or {}).get("regression") or {})
    for split in ("all", "test", "val", "train"):
        r = (reg.get(split) or {}).get("r")
        if r is not None and math.isfinite(float(r)):
            return float(r)
    return None


def compute_metrics(inp: ReportInputs) -> dict[str, float]:
    """The ``metrics.json`` values (keys only for what could be computed), sorted keys.

    ``<model>_mae_heldout_degC`` and ``<model>_mae_fit_degC`` for cabin, coolant and
    catalyst; ``heater_energy_error_pct`` (worst day, signed) and ``compressor_r``.
    """
    out: dict[str, float] = {}
    for model in ("cabin", "coolant", "catalyst"):
        held, fit = model_mae(inp, model)
        if held is not None:
            out[f"{model}_mae_heldout_degC"] = round(held, 6)
        if fit is not None:
            out[f"{model}_mae_fit_degC"] = round(fit, 6)
    errs = energy_errors(inp)
    if errs:
        worst = max(errs.values(), key=abs)
        out["heater_energy_error_pct"] = round(worst, 6)
    r = compressor_r(inp)
    if r is not None:
        out["compressor_r"] = round(r, 6)
    return dict(sorted(out.items()))


def vehicle_heldout_rows(inp: ReportInputs) -> list[dict[str, str]]:
    """Held-out errors of the per-vehicle fits, one row per model and vehicle plus a
    ``pooled`` row: MAE of the main channel [degC] (coolant, catalyst) or the worst
    cumulative energy error [%] (heater), with the number of held-out days; a vehicle the
    fit left out (``skipped``) gets a row saying why."""
    rows = []
    for model in sorted(inp.fits):
        d = inp.fits[model]
        if d.get("kind") != "thermid.vehicle_fits":
            continue
        rows.extend({"model": model, "vehicle": g, "what": "not fitted", "value": why, "days": "0"}
                    for g, why in sorted((d.get("skipped") or {}).items()))
        m = d.get("metrics") or {}
        ch = MODEL_CHANNEL.get(model)
        if model == "heater":
            split = (d.get("split") or {}).get("vehicles") or {}
            held = m.get("heldout") or {}
            groups = [(g, [held[x]["error_percent"] for x in (v.get("heldout") or []) if x in held])
                      for g, v in sorted(split.items())]
            groups.append(("pooled", [v["error_percent"] for v in held.values()]))
            for g, errs in groups:
                if errs:
                    rows.append({"model": model, "vehicle": g, "what": "worst energy error",
                                 "value": f"{fmt(max(errs, key=abs), '+.3g')} %",
                                 "days": str(len(errs))})
            continue
        per = dict(sorted((m.get("heldout_by_vehicle") or {}).items()))
        per["pooled"] = m.get("heldout_pooled") or {}
        for g, chans in per.items():
            x = chans.get(ch) if ch else None
            if x:
                rows.append({"model": model, "vehicle": g, "what": f"MAE {ch}",
                             "value": f"{fmt(x.get('mae'), '.4g')} {unit_of(ch)}",
                             "days": str(x.get("days", ""))})
    return rows


def write_metrics(inp: ReportInputs, out: str | Path = "metrics.json") -> tuple[Path, bool]:
    """Write ``metrics.json``; keep the previous one as ``results/last_metrics.json``.

    The previous file is copied only when the new metrics differ from it, so rerunning an
    unchanged pipeline leaves the comparison (and the report) unchanged.

    Returns
    -------
    (path written, whether the previous metrics were kept as the last run)
    """
    out = Path(out)
    new = compute_metrics(inp)
    kept = False
    if out.is_file() and out.read_text(encoding="utf-8") != dumps_deterministic(new):
        inp.results.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out, inp.results / LAST_METRICS)
        kept = True
    write_json_atomic(out, new)
    return out, kept


def baseline_metrics(inp: ReportInputs, root: str | Path = ".") -> tuple[dict | None, str]:
    """The last run's metrics and where they came from.

    ``results/last_metrics.json`` (kept by :func:`write_metrics`) if present, else the
    ``metrics.json`` committed at git ``HEAD`` (what ``dvc metrics diff`` compares with).
    """
    d = read_json(inp.results / LAST_METRICS)
    if d is not None:
        return d, f"results/{LAST_METRICS} (previous run)"
    text = git_show(root, "metrics.json")
    if text:
        try:
            return json.loads(text), "metrics.json at git HEAD"
        except json.JSONDecodeError:
            pass
    return None, "none (first run)"


TESTBENCH_VERDICTS = ("testbench: within the thesis's error (model vs its own simulator)",
                      "testbench: above the thesis's error (model vs its own simulator)")
"""Verdicts on testbench data: a fitted model against its own simulator's truth is not a
validation against the thesis's measurements, so it never "meets thesis"."""


def summary_rows(metrics: dict[str, float], last: dict | None, *,
                 testbench: bool = False) -> list[dict[str, str]]:
    """Rows of the summary table: metric, this run, thesis, verdict, last run, change.

    ``testbench``: the lake is thermid's own testbench; the verdict then says so
    (:data:`TESTBENCH_VERDICTS`) instead of "meets thesis" / "worse than thesis".
    """
    rows = []
    for t in THESIS_TARGETS:
        v = metrics.get(t.key)
        if t.key.endswith("_mae_heldout_degC") and v is None:
            fit_key = t.key.replace("_heldout_", "_fit_")
            v_fit = metrics.get(fit_key)
        else:
            v_fit = None
        if v is None:
            verdict = "not computed" if v_fit is None else "fit days only"
        elif t.kind == "info" or t.value is None:
            verdict = "reported"
        else:
            ok = abs(v) <= t.value
            verdict = (TESTBENCH_VERDICTS[0 if ok else 1] if testbench
                       else "meets thesis" if ok else "worse than thesis")
        lv = None if last is None else last.get(t.key)
        change = (fmt(v - lv, "+.3g") if v is not None and lv is not None else "n/a")
        rows.append({
            "metric": t.label, "key": t.key, "unit": t.unit,
            "value": fmt(v) if v is not None else (f"{fmt(v_fit)} (fit days)" if v_fit
                                                   is not None else "n/a"),
            "thesis": "none given" if t.value is None else f"{fmt(t.value)} {t.unit}",
            "source": t.source, "verdict": verdict,
            "cls": "ok" if verdict == "meets thesis" else "bad" if verdict ==
            "worse than thesis" else "na",
            "last": fmt(lv), "change": change,
        })
    return rows


# ----------------------------------------------------------------------------- parameters
TABLE_4_1 = (("C_i", "cabin air"), ("C_m", "interior mass"), ("C_w", "walls (shell)"))


def _param_map(core: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    return {p["name"]: p for p in (core or {}).get("parameters") or []}


def table_4_1(inp: ReportInputs) -> list[dict[str, str]]:
    """Table 4.1 rows: the cabin's three node heat capacities with 95 % intervals [kJ/K]."""
    params = _param_map(inp.core("cabin"))
    rows = []
    for name, node in TABLE_4_1:
        p = params.get(name)
        if p is None:
            continue
        ci = p.get("ci95")
        rows.append({
            "node": node, "name": name, "value_kJ_K": fmt(p["value"] / 1e3),
            "stderr_kJ_K": fmt(None if p.get("stderr") is None else p["stderr"] / 1e3),
            "ci95_kJ_K": "n/a (no interval could be computed)" if ci is None
            else f"[{fmt(ci[0] / 1e3)}, {fmt(ci[1] / 1e3)}]",
            "init_kJ_K": fmt(None if p.get("init_value") is None else p["init_value"] / 1e3),
            "vary": "free" if p.get("vary", True) else "fixed",
        })
    return rows


def parameter_rows(core: dict[str, Any] | None) -> list[dict[str, str]]:
    """Shared parameters of a fit: name, value, stderr (%), 95 % CI, init, unit, bounds."""
    rows = []
    for p in (core or {}).get("parameters") or []:
        v, se = p.get("value"), p.get("stderr")
        rel = (abs(se / v) * 100 if se is not None and v not in (None, 0) else None)
        ci = p.get("ci95")
        rows.append({
            "name": p["name"], "value": fmt(v), "unit": p.get("unit", "-"),
            "stderr": "n/a" if se is None else f"{fmt(se)} ({fmt(rel, '.2f')} %)",
            "ci95": "n/a" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]",
            "init": fmt(p.get("init_value")),
            "bounds": f"[{fmt(p.get('min'))}, {fmt(p.get('max'))}]",
            "vary": "free" if p.get("vary", True) else "fixed",
            "description": p.get("description", ""),
        })
    return rows


def correlation_table(core: dict[str, Any] | None,
                      max_names: int = 12) -> dict[str, Any] | None:
    """Correlation matrix of the shared free parameters (per-day ones left out).

    Returns ``{"names": [...], "rows": [[name, cells...]], "strong": [(a, b, r)]}`` with
    cells as text and ``strong`` the pairs with ``|r| > 0.9``; ``None`` if not available.
    """
    corr = (core or {}).get("correlation")
    if not corr or not corr.get("names"):
        return None
    names = list(corr["names"])
    keep = [i for i, n in enumerate(names) if "@" not in n][:max_names]
    if not keep:
        return None
    m = np.array([[np.nan if x is None else x for x in row] for row in corr["matrix"]], float)
    rows, strong = [], []
    for a in keep:
        cells = []
        for b in keep:
            r = m[a, b]
            cells.append({"text": fmt(r, ".2f"),
                          "strong": bool(a != b and math.isfinite(r) and abs(r) > 0.9)})
            if b > a and math.isfinite(r) and abs(r) > 0.9:
                strong.append((names[a], names[b], fmt(r, ".3f")))
        rows.append({"name": names[a], "cells": cells})
    return {"names": [names[i] for i in keep], "rows": rows, "strong": strong}


def fit_statistics(core: dict[str, Any] | None) -> list[tuple[str, str]]:
    """(label, value) pairs of the fit statistics."""
    if not core:
        return []
    st = core.get("statistics") or {}
    pairs = [("success", fmt(core.get("success"))), ("message", str(core.get("message", "")))]
    for k in ("n_obs", "n_eff", "n_free", "chi2", "redchi", "aic", "bic", "condition_number"):
        if k in st:
            pairs.append((k, fmt(st[k])))
    pairs.append(("interval method", f"{core.get('ci_method', '')}: {core.get('ci_note', '')}"))
    return pairs


def metric_rows(core: dict[str, Any] | None, held: dict[str, Any] | None
                ) -> list[dict[str, str]]:
    """Per day and channel: kind (fit / held-out), RMSE, MAE, bias, fit %."""
    rows = []
    mets = (core or {}).get("metrics") or {}
    held = held or {}
    for kind, per_day in (("fit", mets.get("fit") or {}), ("held-out", held)):
        for day, chans in sorted(per_day.items()):
            for ch, m in sorted(chans.items()):
                rows.append({"day": day, "kind": kind, "channel": ch,
                             "n": fmt(m.get("n"), ".0f"),
                             "rmse": fmt(m.get("rmse")), "mae": fmt(m.get("mae")),
                             "bias": fmt(m.get("bias")),
                             "fit_pct": fmt(m.get("nrmse_fit_percent"), ".1f")})
    return rows


# ----------------------------------------------------------------------------- truth
def _truth_by_vehicle(inp: ReportInputs) -> dict[str, dict[str, float]]:
    """Vehicle -> the testbench's true parameters (its first truth day) [SI]."""
    out: dict[str, dict[str, float]] = {}
    for day_id, t in sorted(inp.truth.items()):
        out.setdefault(day_id.split("/", 1)[0], t["parameters"])
    return out


def _truth_row(model: str, p: dict[str, Any], true: dict[str, float]) -> dict[str, str]:
    v = float(p["value"])
    tv = list(true.values())
    mean = float(np.mean(tv))
    ci = p.get("ci95")
    inside = ("n/a" if ci is None or None in ci else
              "yes" if all(ci[0] <= x <= ci[1] for x in tv) else
              "some" if any(ci[0] <= x <= ci[1] for x in tv) else "no")
    return {"model": model, "name": p["name"], "unit": p.get("unit", "-"), "fitted": fmt(v),
            "ci95": "n/a" if ci is None or None in ci else f"[{fmt(ci[0])}, {fmt(ci[1])}]",
            "true": "; ".join(f"{k} {fmt(x)}" for k, x in true.items()),
            "error": fmt(100.0 * (v - mean) / mean, "+.3g") + " %" if mean else "n/a",
            "inside": inside, "vary": "free" if p.get("vary", True) else "fixed"}


def truth_rows(inp: ReportInputs) -> list[dict[str, str]]:
    """Fitted beside true parameters on a testbench lake (empty for real data).

    Every fitted parameter whose name the testbench truth also has (cabin capacities and
    conductances, coolant and catalyst coefficients, heater thresholds, ...): fitted value
    with its 95 % interval, the true value of each vehicle the fit covers, the error of the
    fit against their mean [%] and whether the interval holds the truth.
    """
    if not inp.testbench:
        return []
    truth = _truth_by_vehicle(inp)
    rows = []
    for model in sorted(inp.fits):
        d = inp.fits[model]
        per = vehicle_results(d)
        if per:
            for veh, res in per.items():
                core = fit_core(res) or res
                tv = truth.get(veh) or {}
                for p in core.get("parameters") or []:
                    if isinstance(p, dict) and p.get("name") in tv and p.get("value") is not None:
                        rows.append(_truth_row(f"{model} ({veh})", p, {veh: tv[p["name"]]}))
            continue
        core = inp.core(model)
        if not core:
            continue
        vehs = sorted({x.get("id", "").split("/", 1)[0] for x in core.get("days") or []
                       if isinstance(x, dict)} & set(truth)) or sorted(truth)
        for p in core.get("parameters") or []:
            if not isinstance(p, dict) or p.get("value") is None or p.get("per_day"):
                continue
            true = {v: truth[v][p["name"]] for v in vehs if p["name"] in truth[v]}
            if true:
                rows.append(_truth_row(model, p, true))
    return rows


# ----------------------------------------------------------------------------- coverage
_RANGE_LABELS = (("ambient_temp_degC", "ambient temperature", "degC"),
                 ("ghi_W_m2", "irradiance (GHI, pyranometer)", "W/m2"),
                 ("can_solar_W_m2", "irradiance (CAN solar sensor)", "W/m2"),
                 ("vehicle_speed_m_s", "vehicle speed", "m/s"))


def coverage(inp: ReportInputs) -> dict[str, Any]:
    """Data coverage: counts, per-channel ranges, per-day rows, gaps and rejected days."""
    vehicles = sorted({d.vehicle for d in inp.days})
    ranges = []
    for ch, label, unit in _RANGE_LABELS:
        vals = [d.ranges[ch] for d in inp.days if ch in d.ranges]
        if vals:
            ranges.append({"label": label, "channel": ch, "unit": unit,
                           "min": fmt(min(v[0] for v in vals), ".3g"),
                           "max": fmt(max(v[1] for v in vals), ".3g"),
                           "days": str(len(vals))})
    days = []
    gaps = []
    for d in inp.days:
        amb = d.ranges.get("ambient_temp_degC")
        spd = d.ranges.get("vehicle_speed_m_s")
        days.append({"day": d.day_id, "scenario": d.scenario, "date": d.date,
                     "rows": str(d.n_rows), "gaps": str(len(d.gaps)),
                     "ambient": "n/a" if amb is None else f"{fmt(amb[0], '.3g')} to "
                     f"{fmt(amb[1], '.3g')}",
                     "speed": "n/a" if spd is None else f"0 to {fmt(spd[1], '.3g')}"
                     if spd[0] >= 0 else f"{fmt(spd[0], '.3g')} to {fmt(spd[1], '.3g')}"})
        for g in d.gaps:
            gaps.append({"day": d.day_id, "channel": str(g.get("channel", "")),
                         "start": str(g.get("start", g.get("start_utc", ""))),
                         "end": str(g.get("end", g.get("end_utc", ""))),
                         "duration_s": fmt(g.get("duration_s"), ".4g")})
    return {"n_days": len(inp.days), "n_vehicles": len(vehicles), "vehicles": vehicles,
            "ranges": ranges, "days": days, "gaps": gaps, "rejected": inp.rejected}


__all__ = ["THESIS_TARGETS", "ThesisTarget", "baseline_metrics", "compute_metrics",
           "correlation_table", "coverage", "energy_errors", "fit_core", "fit_statistics",
           "fmt", "metric_rows", "model_mae", "parameter_rows", "summary_rows", "table_4_1",
           "truth_rows", "vehicle_heldout_rows", "write_metrics"]
