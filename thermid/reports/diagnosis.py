"""The report's diagnosis section: pictures and fitted tables of ``results/diagnosis/*.json``.

The report reads the diagnosis JSON and computes nothing in :mod:`thermid.ident`. Each
figure function takes the arrays the diagnosis writes and returns a matplotlib figure:

* :func:`acf_figure` - residual autocorrelation with its confidence band (as MATLAB's
  ``resid``): ``localise.whiteness.acf`` (lags 0..L [-]), ``white_bound`` (the
  +-1.96/sqrt(N) band of a white residual [-]), ``bartlett_bound`` (lags 1..L [-]),
  optional ``lag_step_s`` (seconds per lag) or ``dt_s``;
* :func:`ccf_figure` - residual-input cross-correlations with their band:
  ``localise.cross_correlations[]`` with ``channel``, ``bound`` [-], and either the curves
  ``lags_s`` [s] + ``ccf`` [-] or only ``max_abs_ccf`` [-] at ``lag_s`` [s] (then one bar
  per channel);
* :func:`heat_flow_figure` - the estimated unknown heat flow over time with its best driver
  overlaid and a scatter against it, read by :func:`heat_flow_view` from the diagnosis
  JSON as ``thermid diagnose`` writes it: :data:`~thermid.ident.results.DIAGNOSIS_HEAT_FLOW_SERIES`
  (per day the arrays of :data:`~thermid.ident.results.HEAT_FLOW_SERIES_FIELDS`) and the
  lead driver of :data:`~thermid.ident.results.DIAGNOSIS_EXPLANATION`;
* :func:`regime_figure` - the regime map as a heat map: ``localise.regimes`` =
  ``{channel: [{"bin", "n", "rmse", "bias", "sse_share"}]}``.

Tables: :func:`ranking_rows` (``rows``: the candidates), :func:`driver_rows`
(``explanation.drivers``: data-driven drivers of the unknown heat flow), :func:`segment_rows`
(``localise.worst_segments``), :func:`day_rows` (``days``, each marked fit or held-out) and
:func:`lineage_rows` (``results/lineage.jsonl``: each extension accepted or rejected, its
test and the held-out error before and after).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from thermid.ident.results import (
    DIAGNOSIS_EXPLANATION,
    DIAGNOSIS_HEAT_FLOW_SERIES,
    DIAGNOSIS_KIND,
    HEAT_FLOW_SERIES_FIELDS,
)
from thermid.plotstyle import plt
from thermid.reports.figures import ReportFigure, decimate, physical_limits, time_axis
from thermid.reports.inputs import ReportInputs
from thermid.reports.tables import fmt

MAX_CCF_PANELS = 8
"""Cross-correlation curves drawn per figure (the strongest by max |ccf|)."""


def _key(*parts: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", "-".join(parts)).strip("-")


def _floats(x: Any) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in (x or [])], dtype=float)


# ----------------------------------------------------------------------------- figures
def acf_figure(acf: Sequence[float], white_bound: float,
               bartlett_bound: Sequence[float] | None = None, *, lag_step_s: float | None = None,
               title: str = "Residual autocorrelation"):
    """Residual autocorrelation r(k), k = 0..L, with the white-noise band +-1.96/sqrt(N)
    and (where given) Bartlett's band for an MA process (as MATLAB's ``resid``).

    Parameters
    ----------
    acf : (L + 1,) autocorrelation at lags 0..L [-]
    white_bound : half-width of the 95 % band of a white residual [-]
    bartlett_bound : (L,) Bartlett half-widths at lags 1..L [-], or ``None``
    lag_step_s : seconds per lag (x axis in s), ``None``: lags in samples
    title : figure title
    """
    r = _floats(acf)
    k = np.arange(r.size, dtype=float)
    x = k * lag_step_s if lag_step_s else k
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    ax.vlines(x, 0.0, r, color="tab:blue", lw=1.4)
    ax.plot(x, r, "o", color="tab:blue", ms=3.5, label="residual autocorrelation r(k)")
    ax.axhspan(-white_bound, white_bound, color="tab:green", alpha=0.18,
               label=f"95 % band of a white residual (\u00b1{white_bound:.3g})")
    if bartlett_bound is not None and len(bartlett_bound):
        b = _floats(bartlett_bound)
        ax.plot(x[1:b.size + 1], b, color="tab:red", ls="--", lw=0.9,
                label="Bartlett 95 % band (MA process)")
        ax.plot(x[1:b.size + 1], -b, color="tab:red", ls="--", lw=0.9)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(-1.05, 1.05)
    ax.set_xlabel("lag [s]" if lag_step_s else "lag [samples]")
    ax.set_ylabel("autocorrelation [-]")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    return fig


def ccf_figure(entries: Sequence[Mapping[str, Any]], *,
               title: str = "Residual-input cross-correlation"):
    """Cross-correlation of the residual with each input, with its 95 % band.

    With curves (``lags_s``, ``ccf`` per entry) one panel per input (the
    :data:`MAX_CCF_PANELS` strongest); with only the peak (``max_abs_ccf`` at ``lag_s``)
    one horizontal bar per input against its band ``bound``. ``None`` if no entries.
    """
    ents = [e for e in entries if e.get("channel")]
    if not ents:
        return None
    curves = [e for e in ents if e.get("ccf") and e.get("lags_s")]
    if curves:
        curves = sorted(curves, key=lambda e: (-float(np.nanmax(np.abs(_floats(e["ccf"])))),
                                               str(e["channel"])))[:MAX_CCF_PANELS]
        n = len(curves)
        ncol = 2 if n > 1 else 1
        nrow = math.ceil(n / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(8.0, 2.1 * nrow + 0.6), squeeze=False,
                                sharey=True)
        for i, e in enumerate(curves):
            a = axs[i // ncol, i % ncol]
            lag, c = _floats(e["lags_s"]), _floats(e["ccf"])
            b = float(e.get("bound") or 0.0)
            a.plot(lag, c, color="tab:blue", lw=1.0, label=f"ccf with {e['channel']}")
            a.axhspan(-b, b, color="tab:green", alpha=0.18, label=f"95 % band (\u00b1{b:.3g})")
            a.axhline(0.0, color="k", lw=0.5)
            a.set_xlabel("lag (input leads) [s]")
            a.set_ylabel("cross-correlation [-]")
            a.legend(loc="upper right", fontsize=6)
        for j in range(n, nrow * ncol):
            axs[j // ncol, j % ncol].set_visible(False)
        fig.suptitle(title)
        fig.tight_layout()
        return fig
    ents = sorted(ents, key=lambda e: (-float(e.get("max_abs_ccf") or 0.0), str(e["channel"])))
    names = [str(e["channel"]) for e in ents]
    val = np.array([float(e.get("max_abs_ccf") or 0.0) for e in ents])
    bnd = np.array([float(e.get("bound") or 0.0) for e in ents])
    y = np.arange(len(ents))[::-1]
    fig, ax = plt.subplots(figsize=(8.0, 0.32 * len(ents) + 1.4))
    colors = ["tab:red" if v > b else "tab:blue" for v, b in zip(val, bnd, strict=True)]
    ax.barh(y, val, color=colors, height=0.6, label="max |ccf| over the lags (red: outside band)")
    ax.plot(bnd, y, "k|", ms=12, mew=1.5, label="95 % band of the input")
    for yi, e, v in zip(y, ents, val, strict=True):
        if e.get("lag_s") is not None:
            ax.annotate(f"{float(e['lag_s']):.0f} s", (v, yi), xytext=(3, -3),
                        textcoords="offset points", fontsize=6)
    ax.set_yticks(y, names, fontsize=7)
    ax.set_xlim(0.0, max(1.1 * float(np.nanmax(np.r_[val, bnd])), 0.1))
    ax.set_xlabel("max |cross-correlation| residual-input [-]")
    ax.set_ylabel("input channel [-]")
    ax.set_title(title + " (peak per input, lag at which it occurs)")
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return fig


def heat_flow_figure(days: Mapping[str, Mapping[str, Any]], driver_name: str,
                     driver_unit: str, *, k: float | None = None, k_unit: str = "",
                     node: str = "", title: str = ""):
    """Estimated unknown heat flow over time with its best driver overlaid, and a scatter
    of the heat flow against the driver with the fitted line ``q = k x``.

    Parameters
    ----------
    days : day_id -> ``{"time_s", "heat_flow_W", "std_W", "driver"}`` arrays ([s], [W],
        [W], [driver unit]); the first day (sorted) is drawn over time, all in the scatter
    driver_name, driver_unit : the best driver and its unit
    k : fitted coefficient [W per driver unit], or ``None``
    k_unit : its unit
    node : model node of the heat flow
    title : figure title
    """
    ids = sorted(d for d, v in days.items() if v.get("heat_flow_W"))
    if not ids:
        return None
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10.0, 3.8),
                                 gridspec_kw={"width_ratios": [2.0, 1.0]})
    first = days[ids[0]]
    t = _floats(first.get("time_s"))
    q = _floats(first.get("heat_flow_W"))
    x, xlabel = time_axis(t)
    sl = decimate(t.size)
    h = a0.plot(x[sl], q[sl], color="tab:red", lw=1.0, label=f"unknown heat flow q, {ids[0]}")
    sd = _floats(first.get("std_W"))
    if sd.size == q.size:
        a0.fill_between(x[sl], (q - 2 * sd)[sl], (q + 2 * sd)[sl], color="tab:red", alpha=0.15,
                        lw=0)
    a0.axhline(0.0, color="k", lw=0.5)
    a0.set_xlabel(xlabel)
    a0.set_ylabel(f"heat flow on {node or 'the node'} [W]")
    drv = _floats(first.get("driver"))
    if drv.size == q.size:
        b = a0.twinx()
        h += b.plot(x[sl], drv[sl], color="tab:green", lw=0.9, label=f"{driver_name}")
        b.set_ylabel(f"{driver_name} [{driver_unit}]")
        b.grid(False)
        lim = physical_limits(drv, driver_unit)
        if lim is not None:
            b.set_ylim(*lim)
    a0.legend(h, [ln.get_label() for ln in h], loc="upper right", fontsize=7)
    a0.set_title(title or "Estimated unknown heat flow (+-2 sigma) and its best driver")
    xs, qs = [], []
    for d in ids:
        dv, qv = _floats(days[d].get("driver")), _floats(days[d].get("heat_flow_W"))
        if dv.size == qv.size:
            xs.append(dv)
            qs.append(qv)
    if xs:
        xa, qa = np.concatenate(xs), np.concatenate(qs)
        ok = np.isfinite(xa) & np.isfinite(qa)
        ssl = decimate(int(ok.sum()), 3000)
        a1.plot(xa[ok][ssl], qa[ok][ssl], ".", ms=2, color="0.35", alpha=0.5,
                label=f"samples ({len(ids)} day(s))")
        if k is not None and math.isfinite(k) and ok.any():
            xx = np.linspace(float(xa[ok].min()), float(xa[ok].max()), 2)
            a1.plot(xx, k * xx, color="tab:red", lw=1.4, label=f"q = k x, k = {k:.3g} {k_unit}")
    a1.set_xlabel(f"{driver_name} [{driver_unit}]")
    a1.set_ylabel("unknown heat flow [W]")
    a1.legend(loc="best", fontsize=7)
    a1.set_title("heat flow against the driver")
    fig.tight_layout()
    return fig


def regime_figure(regimes: Mapping[str, Sequence[Mapping[str, Any]]], *, unit: str = "K",
                  title: str = "Regime map"):
    """The regime map as a heat map: one row per regime variable, one cell per bin, colour
    = RMSE of the residual in the bin [unit], text = bin, RMSE and share of the squared
    error. ``None`` if no bins."""
    rows = [(c, list(b)) for c, b in sorted(regimes.items()) if b]
    if not rows:
        return None
    ncol = max(len(b) for _, b in rows)
    grid = np.full((len(rows), ncol), np.nan)
    for i, (_, bins) in enumerate(rows):
        for j, b in enumerate(bins):
            grid[i, j] = np.nan if b.get("rmse") is None else float(b["rmse"])
    fin = grid[np.isfinite(grid)]
    vmin, vmax = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
    if vmax - vmin < 1e-12:
        vmin, vmax = 0.0, max(vmax, 1e-12)
    fig, ax = plt.subplots(figsize=(min(3.5 + 1.45 * ncol, 10.5), 0.45 * len(rows) + 1.5))
    im = ax.imshow(np.ma.masked_invalid(grid), aspect="auto", cmap="Reds", vmin=vmin, vmax=vmax)
    for i, (_, bins) in enumerate(rows):
        for j, b in enumerate(bins):
            share = b.get("sse_share")
            txt = (f"{b.get('bin', '')}\n{fmt(b.get('rmse'), '.2g')} {unit}, "
                   f"{fmt(None if share is None else 100 * share, '.0f')} %")
            ax.text(j, i, txt, ha="center", va="center", fontsize=6,
                    color="white" if grid[i, j] > vmin + 0.6 * (vmax - vmin) else "black")
    ax.set_yticks(range(len(rows)), [c for c, _ in rows], fontsize=7)
    ax.set_xticks(range(ncol), [f"bin {j + 1}" for j in range(ncol)], fontsize=7)
    ax.set_xlabel("bin of the regime variable (label in the cell) [-]")
    ax.set_ylabel("regime variable [-]")
    ax.grid(False)
    cb = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label(f"residual RMSE [{unit}]")
    ax.set_title(title + ": RMSE per bin (colour from the lowest to the highest bin)\n"
                 "text: bin, RMSE, share of the squared error", fontsize=8)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- tables
def day_kind(inp: ReportInputs, model: str, day_id: str, given: str = "") -> str:
    """``"held-out"`` or ``"fit"`` for a day the diagnosis examined (the diagnosis's own
    mark first, else the fit's split)."""
    g = given.lower()
    if g in ("heldout", "held-out", "held_out", "validation"):
        return "held-out"
    if g == "fit":
        return "fit"
    day = day_id.split("#", 1)[0]
    if day in inp.fitted_days(model):
        return "fit"
    s = inp.series(model).get(day)
    if s is not None and s["heldout"] or day in inp.heldout_metrics(model):
        return "held-out"
    return "fit" if inp.fits.get(model) else "n/a"


def day_rows(d: Mapping[str, Any], inp: ReportInputs, model: str) -> list[dict[str, str]]:
    """Days the diagnosis examined: id, vehicle, scenario, fit or held-out."""
    rows = []
    for x in d.get("days") or []:
        if not isinstance(x, dict):
            continue
        did = str(x.get("id", ""))
        rows.append({"day": did, "vehicle": did.split("/", 1)[0],
                     "scenario": str(x.get("scenario", "")),
                     "kind": day_kind(inp, model, did, str(x.get("kind") or x.get("role") or ""))})
    return rows


def ranking_rows(d: Mapping[str, Any]) -> list[dict[str, str]]:
    """The ranked candidates: rank per view, form, estimate with unit, predicted drop
    (share of the squared error), Holm p, sign check and the disturbance R^2."""
    out = []
    rank = {n: i + 1 for i, n in enumerate(d.get("ranking") or [])}
    for r in d.get("rows") or []:
        if not isinstance(r, dict):
            continue
        name = str(r.get("name") or r.get("candidate") or r.get("effect", ""))
        est = r.get("score_refit_value", r.get("kf_parameter_estimate"))
        share = r.get("score_predicted_share")
        out.append({
            "rank": str(rank.get(name, "")), "name": name, "form": str(r.get("form", "")),
            "node": str(r.get("node", "")),
            "estimate": f"{fmt(est)} {'' if r.get('unit') in (None, '-') else r['unit']}".strip(),
            "parameter": str(r.get("parameter", "")),
            "drop": "n/a" if share is None else f"{100 * float(share):.3g} %",
            "p": fmt(r.get("score_p_holm", r.get("score_p_value")), ".2g"),
            "sign": "ok" if r.get("score_sign_ok", r.get("kf_sign_ok")) else "wrong sign",
            "views": "/".join(str(r.get(f"rank_{v}", "-")) for v in "abc"),
            "kf_r2": fmt(r.get("kf_r2"), ".2g"),
        })
    return sorted(out, key=lambda x: (int(x["rank"]) if x["rank"] else 10**6, x["name"]))


def explanation(d: Mapping[str, Any]) -> dict[str, Any] | None:
    """The data-driven explanation of the unknown heat flow
    (:data:`~thermid.ident.results.DIAGNOSIS_EXPLANATION` of the diagnosis JSON), one dict,
    ``None`` if absent."""
    e = d.get(DIAGNOSIS_EXPLANATION)
    if isinstance(e, dict) and "verdict" not in e and len(e) and all(
            isinstance(v, dict) for v in e.values()):
        e = e[sorted(e)[0]]  # one per node: the first node
    return e if isinstance(e, dict) else None


@dataclass(frozen=True)
class HeatFlowView:
    """The unknown heat flow of a diagnosis JSON, ready for :func:`heat_flow_figure`.

    Attributes
    ----------
    node : model node the heat flow enters
    driver_name : the lead driver's feature (``"driver"`` without one)
    driver_unit : its unit (from ``k_unit``: ``W/K`` -> ``K``; ``W`` -> on/off)
    k : its coefficient [k_unit], ``None`` without a driver
    k_unit : unit of ``k``
    form : its heat-flow form, e.g. ``q = k (coolant_temp_degC - T_node)``
    days : day_id -> ``{"time_s" [s], "heat_flow_W" [W], "std_W" [W], "driver"
        [driver_unit]}`` (``driver`` = ``driver_W / k``, only with a driver)
    """

    node: str
    driver_name: str
    driver_unit: str
    k: float | None
    k_unit: str
    form: str
    days: dict[str, dict[str, list[float | None]]]


def feature_unit(k_unit: str) -> str:
    """Unit of a driver feature x from the unit of its ``k`` in ``q = k x`` [W]:
    ``"W/K"`` -> ``"K"``, ``"W/(kg/s K)"`` -> ``"kg/s K"``, ``"W"`` (a flag) -> ``"on/off"``,
    else ``"W/(<k_unit>)"``."""
    u = (k_unit or "").strip()
    if u == "W":
        return "on/off"
    if u.startswith("W/"):
        rest = u[2:].strip()
        return rest[1:-1] if rest.startswith("(") and rest.endswith(")") else rest
    return f"W/({u})" if u else "-"


def lead_driver(e: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The driver whose ``k x`` the diagnosis writes beside the heat flow: the explanation's
    ``answer``, else its first driver of physical sign (the writer's rule), else ``None``."""
    e = e or {}
    if isinstance(e.get("answer"), dict):
        return e["answer"]
    return next((x for x in e.get("drivers") or [] if isinstance(x, dict) and x.get("sign_ok")),
                None)


def heat_flow_view(d: Mapping[str, Any]) -> HeatFlowView | None:
    """Read the unknown heat flow of a diagnosis JSON as ``thermid diagnose`` writes it
    (:data:`~thermid.ident.results.DIAGNOSIS_HEAT_FLOW_SERIES` and the lead driver of
    :data:`~thermid.ident.results.DIAGNOSIS_EXPLANATION`); ``None`` without a series.

    The driver's values are ``driver_W / k`` [driver unit] (``driver_W`` = ``k x`` [W]);
    with ``k`` 0 or missing the driver is not drawn.
    """
    series = d.get(DIAGNOSIS_HEAT_FLOW_SERIES)
    if not isinstance(series, Mapping) or not series:
        return None
    e = explanation(d) or {}
    drv = lead_driver(e) or {}
    k = drv.get("k")
    k = float(k) if isinstance(k, int | float) and math.isfinite(k) and k != 0.0 else None
    time_s, heat, std, driver_w = HEAT_FLOW_SERIES_FIELDS
    days: dict[str, dict[str, list[float | None]]] = {}
    for day_id, s in sorted(series.items()):
        if not isinstance(s, Mapping):
            continue
        out = {time_s: list(s.get(time_s) or []), heat: list(s.get(heat) or []),
               std: list(s.get(std) or [])}
        if k is not None and s.get(driver_w):
            out["driver"] = [None if v is None else float(v) / k for v in s[driver_w]]
        days[str(day_id)] = out
    return HeatFlowView(
        node=str(e.get("node") or ""), driver_name=str(drv.get("feature") or "driver"),
        driver_unit=feature_unit(str(drv.get("k_unit") or "")), k=k,
        k_unit=str(drv.get("k_unit") or ""), form=str(drv.get("form") or ""), days=days)


def driver_rows(e: Mapping[str, Any] | None, top: int = 10) -> list[dict[str, str]]:
    """Data-driven drivers of the unknown heat flow: form, partial r, Holm p, share, k."""
    rows = []
    for x in ((e or {}).get("drivers") or [])[:top]:
        ci = x.get("k_ci95") or [None, None]
        rows.append({
            "feature": str(x.get("feature", "")), "form": str(x.get("form", "")),
            "lag": fmt(x.get("lag_s"), ".0f"), "partial_r": fmt(x.get("partial_r"), ".2f"),
            "p": fmt(x.get("p_value"), ".2g"),
            "share": "n/a" if x.get("share") is None else f"{100 * float(x['share']):.3g} %",
            "k": f"{fmt(x.get('k'), '.3g')} [{fmt(ci[0], '.3g')}, {fmt(ci[1], '.3g')}] "
                 f"{x.get('k_unit', '')}".strip(),
            "sign": "ok" if x.get("sign_ok") else "wrong sign",
            "drop": "n/a" if x.get("predicted_drop") is None
            else f"{100 * float(x['predicted_drop']):.3g} %"})
    return rows


def segment_rows(d: Mapping[str, Any], inp: ReportInputs, model: str
                 ) -> list[dict[str, str]]:
    """Worst segments: day (fit or held-out), window, regime, RMSE and share of the
    squared error."""
    rows = []
    for s in (d.get("localise") or {}).get("worst_segments") or []:
        did = str(s.get("day_id", ""))
        rows.append({
            "day": did, "kind": day_kind(inp, model, did, str(s.get("kind") or "")),
            "window": f"{s.get('label', '')} ({fmt(s.get('start_s'), '.0f')}-"
                      f"{fmt(s.get('end_s'), '.0f')} s)",
            "regime": str(s.get("regime", "")), "channel": str(s.get("channel", "")),
            "rmse": fmt(s.get("rmse"), ".3g"),
            "share": "n/a" if s.get("share") is None else f"{100 * float(s['share']):.3g} %",
            "anchor": _key("heldout", model, did)})
    return rows


def segments_by_day(diagnoses: Mapping[str, Mapping[str, Any]]
                    ) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """(model, day_id) -> worst-segment windows ``(start_s, end_s)`` [s] of the diagnoses."""
    out: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for name, d in diagnoses.items():
        if not is_diagnosis(d):
            continue
        model = str(d.get("model_kind") or name)
        for s in (d.get("localise") or {}).get("worst_segments") or []:
            if s.get("start_s") is None or s.get("end_s") is None:
                continue
            out.setdefault((model, str(s.get("day_id", ""))), []).append(
                (float(s["start_s"]), float(s["end_s"])))
    return out


def is_diagnosis(d: Any) -> bool:
    """A ``thermid diagnose`` result (not e.g. a comparison written beside it)."""
    return isinstance(d, dict) and (d.get("kind") == DIAGNOSIS_KIND or (
        not d.get("kind") and ("rows" in d or "localise" in d)))


def lineage_rows(records: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """Each recorded extension: model, change, accepted or rejected, the test and its p,
    AIC change, held-out RMSE before and after."""
    rows = []
    for r in records:
        if not isinstance(r, dict):
            continue
        mb, ma = r.get("metrics_before") or {}, r.get("metrics_after") or {}
        acc = r.get("accepted")
        test = []
        if r.get("lr_p_value") is not None:
            test.append(f"likelihood ratio p = {fmt(r['lr_p_value'], '.2g')}")
        if r.get("delta_aic") is not None:
            test.append(f"dAIC {fmt(r['delta_aic'], '+.3g')}")
        rows.append({
            "seq": fmt(r.get("seq", r.get("step")), ".0f") if isinstance(
                r.get("seq", r.get("step")), int | float) else str(r.get("seq", "")),
            "model": str(r.get("model", "")),
            "change": str(r.get("what") or r.get("edit") or r.get("effect") or r.get(
                "action", "")) if not isinstance(r.get("what") or r.get("edit"), dict) else "",
            "decision": "n/a" if acc is None else ("accepted" if acc else "rejected"),
            "test": "; ".join(test) or str(r.get("reason", "")) or "n/a",
            "before": fmt(mb.get("heldout_rmse"), ".3g"),
            "after": fmt(ma.get("heldout_rmse"), ".3g"),
            "fit_before": fmt(mb.get("rmse"), ".3g"), "fit_after": fmt(ma.get("rmse"), ".3g"),
            "why": str(r.get("why") or r.get("reason") or ""),
        })
    return rows


# ----------------------------------------------------------------------------- section
def _unit(model: str) -> str:
    return "W" if model in ("heater", "compressor") else "K"


def section(inp: ReportInputs) -> tuple[list[dict[str, Any]], list[ReportFigure]]:
    """One entry per diagnosis (statements, tables) and its figures (section
    ``"diagnosis"``, keyed ``diag-<model>-<what>``)."""
    entries, figs = [], []
    for name, d in sorted(inp.diagnoses.items()):
        if not is_diagnosis(d):
            continue
        model = str(d.get("model_kind") or name)
        loc = d.get("localise") or {}
        mine = []
        w = loc.get("whiteness") or {}
        if w.get("acf") and w.get("white_bound") is not None:
            step = w.get("lag_step_s") or w.get("dt_s")
            f = acf_figure(w["acf"], float(w["white_bound"]), w.get("bartlett_bound"),
                           lag_step_s=step, title=f"{model}: residual autocorrelation")
            white = "white" if w.get("white") else "not white"
            mine.append(ReportFigure(
                _key("diag", name, "acf"), "diagnosis", f"{model}: residual autocorrelation",
                f"Autocorrelation of the {model} residual (as MATLAB's resid): {white}; "
                f"{fmt(100 * float(w.get('fraction_outside') or 0), '.0f')} % of the lags "
                f"outside the white band, Ljung-Box p = {fmt(w.get('ljung_box_p'), '.2g')}. "
                "Lags outside the band mean the model leaves structure in time.",
                "diagnosis", f))
        cc = loc.get("cross_correlations") or []
        f = ccf_figure(cc, title=f"{model}: residual-input cross-correlation")
        if f is not None:
            sig = [str(e["channel"]) for e in cc if e.get("significant")]
            mine.append(ReportFigure(
                _key("diag", name, "ccf"), "diagnosis", f"{model}: residual-input "
                "cross-correlation", f"Cross-correlation of the {model} residual with each "
                f"input against its 95 % band; outside the band: {', '.join(sig) or 'none'}. "
                "An input outside its band drives error the model does not explain.",
                "diagnosis", f))
        hf = heat_flow_view(d)
        if hf is not None:
            f = heat_flow_figure(hf.days, hf.driver_name, hf.driver_unit, k=hf.k,
                                 k_unit=hf.k_unit, node=hf.node,
                                 title=f"{model}: estimated unknown heat flow")
            if f is not None:
                lead = (f"with its best driver {hf.driver_name} overlaid; right: heat flow "
                        "against the driver" + (f" and the fitted {hf.form}" if hf.form else "")
                        if hf.k is not None else
                        "no driver of physical sign was found to overlay")
                mine.append(ReportFigure(
                    _key("diag", name, "heat-flow"), "diagnosis",
                    f"{model}: unknown heat flow and its best driver",
                    f"Unknown heat flow on {hf.node or 'the node'} estimated by the "
                    f"Kalman smoother (+-2 sigma band), {lead}.", "diagnosis", f))
        f = regime_figure(loc.get("regimes") or {}, unit=_unit(model),
                          title=f"{model}: regime map")
        if f is not None:
            mine.append(ReportFigure(
                _key("diag", name, "regimes"), "diagnosis", f"{model}: regime map",
                f"Residual RMSE of the {model} model per regime bin (cold start, engine, "
                "sun, speed, ...); the share is of the total squared error.",
                "diagnosis", f))
        figs += mine
        e = explanation(d)
        entries.append({
            "name": name if name == model else f"{name} ({model})",
            "best": str(d.get("best") or ""),
            "vehicle": str(d.get("vehicle") or "all vehicles"),
            "statements": [str(s) for s in d.get("statements") or []],
            "verdict": str((e or {}).get("verdict") or d.get("verdict") or ""),
            "days": day_rows(d, inp, model), "ranking": ranking_rows(d),
            "drivers": driver_rows(e), "segments": segment_rows(d, inp, model),
            "figure_keys": [x.key for x in mine],
            "empty_reason": str(d.get("empty_reason") or d.get("why_empty") or ""),
        })
    return entries, figs


__all__ = ["HeatFlowView", "acf_figure", "ccf_figure", "day_kind", "day_rows", "driver_rows",
           "explanation", "feature_unit", "heat_flow_figure", "heat_flow_view", "is_diagnosis",
           "lead_driver", "lineage_rows", "ranking_rows", "regime_figure", "section",
           "segment_rows", "segments_by_day"]
