"""Report section for thesis Chapter 5: Tables 5.2, 5.3 and 5.4, Figs. 5.4-5.8,
5.11 and 5.12, promised vs delivered savings and the Monte Carlo modes.

Also Fig. 5.10 (the ambient sample). Reads the JSONs ``thermid optimize`` (``results/chapter5/optimize.json``) and ``thermid
montecarlo`` (``results/chapter5/montecarlo.json``) write; draws and formats, computes
nothing. Each figure function also takes the document directly, so a user can draw it
from their own run.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from thermid.plotstyle import plt
from thermid.reports.figures import ReportFigure
from thermid.reports.inputs import ReportInputs
from thermid.reports.tables import fmt

OPTIMIZE_JSON = "chapter5/optimize.json"
MONTECARLO_JSON = "chapter5/montecarlo.json"
COMFORT_DEGC = (19.0, 27.0)


def _first_vehicle(doc: Mapping[str, Any]) -> Mapping[str, Any] | None:
    v = doc.get("vehicles") or []
    return v[0] if v else None


def _minutes(series: Mapping[str, Any]) -> np.ndarray:
    return np.asarray(series["time_s"], dtype=float) / 60.0


def fig_5_4(vdoc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.4: cabin air temperature, baseline against the optimum, with the ASHRAE 55 band."""
    s = vdoc["integrated"]["series"]
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    ax.axhspan(*COMFORT_DEGC, color="tab:green", alpha=0.12, label="ASHRAE 55 (19-27 °C)")
    for key, style in (("baseline", "-"), ("optimal", "--")):
        ax.plot(_minutes(s[key]), s[key]["cabin_air_temp_degC"], style, label=key)
    ax.set_xlabel("time [min]")
    ax.set_ylabel("cabin air temperature [°C]")
    ax.legend(loc="lower right", fontsize=8)
    return ReportFigure("fig-5-4", "Fig. 5.4", f"cabin air temperature, {vdoc['vehicle']}",
                        "Regenerates Fig. 5.4: cabin air temperature of the baseline (P1/P2/P3 = 65/52/49 °C) "
                        "and of the §5.1 optimum on the §5.1.1 trip (45-min MTUDC, −10 °C, cold start), "
                        f"model: {vdoc['model_source']}.", "chapter5", fig)


def fig_5_5(vdoc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.5: cabin heater power and engine coolant temperature, baseline vs optimum."""
    s = vdoc["integrated"]["series"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.0, 4.6), sharex=True)
    for key, style in (("baseline", "-"), ("optimal", "--")):
        a1.plot(_minutes(s[key]), np.asarray(s[key]["heater_power_W"]) / 1e3, style, label=key)
        a2.plot(_minutes(s[key]), s[key]["coolant_temp_degC"], style, label=key)
    a1.set_ylabel("cabin heater power [kW]")
    a2.set_ylabel("coolant temperature [°C]")
    a2.set_xlabel("time [min]")
    a1.legend(fontsize=8)
    P = vdoc["integrated"]["result"]["best_P_degC"]
    return ReportFigure("fig-5-5", "Fig. 5.5", f"cabin heating operation, {vdoc['vehicle']}",
                        "Regenerates Fig. 5.5: cabin electric heater power and engine coolant temperature of the "
                        f"baseline and of the optimum P1/P2/P3 = {P['P1_degC']:.1f}/{P['P2_degC']:.1f}/"
                        f"{P['P3_degC']:.1f} °C.", "chapter5", fig)


def fig_5_6(vdoc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.6: the §5.2 warm-ambient example, engine status, coolant and catalyst
    temperatures and SOC (CD -> CS switch) under each keep-warm command of Table 5.3."""
    w = vdoc["warm_example"]
    fig, axs = plt.subplots(4, 1, figsize=(7.0, 7.0), sharex=True)
    for j, r in enumerate(w["rows"]):
        s = w["series"][r["case"]]
        t = _minutes(s)
        lab = f"{r['case']} ({r['keep_warm_mode']})"
        axs[0].step(t, np.asarray(s["engine_on"]) + 1.2 * j, where="post", label=lab)
        axs[1].plot(t, s["coolant_temp_degC"], label=lab)
        axs[2].plot(t, s["catalyst_temp_degC"], label=lab)
        axs[3].plot(t, s["soc_frac"], label=lab)
        if r["cs_start_s"] is not None:
            for a in axs:
                a.axvline(r["cs_start_s"] / 60.0, color=f"C{j}", lw=0.6, ls="--")
    axs[0].set_ylabel("engine on [-]\n(offset per case)")
    axs[0].legend(fontsize=7, loc="upper left")
    axs[1].axhline(49.0, color="grey", lw=0.8, ls=":")
    axs[1].set_ylabel("coolant [°C]")
    axs[2].axhline(300.0, color="grey", lw=0.8, ls=":")
    axs[2].set_ylabel("catalyst [°C]")
    axs[3].axhline(w["soc_cs"], color="grey", lw=0.8, ls=":")
    axs[3].set_ylabel("SOC [-]")
    axs[3].set_xlabel("time [min]")
    c = w["case"]
    return ReportFigure("fig-5-6", "Fig. 5.6", f"coordinated thermal management at {c['ambient_temp_degC']:.0f} °C, "
                        f"{vdoc['vehicle']}",
                        f"Regenerates Fig. 5.6: warm ambient {c['ambient_temp_degC']:.0f} °C, warmed-up vehicle, "
                        f"SOC {c['initial_soc']:.2f}, {c['duration_s']:.0f} s of MTUDC; dashed lines: CD -> CS switch; "
                        "dotted: cold-start threshold 49 °C, light-off 300 °C, CS SOC.", "chapter5", fig)


def _case_fig(vdoc: Mapping[str, Any], key: str, num: str, title: str) -> ReportFigure:
    s = vdoc["coordinated"]["series"][key]
    t = _minutes(s)
    fig, axs = plt.subplots(3, 1, figsize=(7.0, 5.6), sharex=True)
    axs[0].plot(t, s["coolant_temp_degC"], label="coolant")
    axs[0].axhline(49.0, color="grey", lw=0.8, ls=":", label="cold-start threshold 49 °C")
    axs[0].set_ylabel("coolant [°C]")
    axs[0].legend(fontsize=8)
    axs[1].plot(t, s["catalyst_temp_degC"], color="tab:red", label="catalyst")
    axs[1].axhline(300.0, color="grey", lw=0.8, ls=":", label="light-off 300 °C")
    axs[1].set_ylabel("catalyst [°C]")
    axs[1].legend(fontsize=8)
    axs[2].step(t, s["engine_on"], where="post", label="engine on")
    axs[2].plot(t, np.asarray(s["cabin_air_temp_degC"]) / 25.0, label="cabin air / 25 °C")
    axs[2].set_ylabel("engine status [-]")
    axs[2].set_xlabel("time [min]")
    axs[2].legend(fontsize=8)
    row = [r for r in vdoc["coordinated"]["table_5_4"] if r["case"].startswith(title.split(":")[0])]
    ev = f", {row[0]['engine_on_events']} engine-on events" if row else ""
    return ReportFigure(f"fig-{num.replace('.', '-')}", f"Fig. {num}", f"{title}, {vdoc['vehicle']}",
                        f"Regenerates Fig. {num} ({title}) on the §5.2.1 trip (warm start, cabin pre-conditioned "
                        f"to 22 °C, powertrain at −10 °C){ev}.", "chapter5", fig)


def fig_5_7(vdoc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.7: Case A, engine status from the cold-start threshold (baseline)."""
    return _case_fig(vdoc, "case_a", "5.7", "Case A: baseline")


def fig_5_8(vdoc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.8: Case B, coordinated thermal management."""
    return _case_fig(vdoc, "case_b", "5.8", "Case B: coordinated")


def _hist_fig(mc: Mapping[str, Any], strategy: str, num: str) -> ReportFigure:
    d = mc["draws"]
    sav = np.asarray(d[f"{strategy}_total_saving_percent"], dtype=float)
    reg = np.asarray(d[f"{strategy}_regime"])
    bins = np.linspace(min(0.0, float(sav.min())) - 0.5, float(sav.max()) + 0.5, 26)
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    names = sorted(set(reg.tolist()))
    ax.hist([sav[reg == r] for r in names], bins=bins, stacked=True, label=names)
    ax.set_xlabel("total vehicle energy saving [%]")
    ax.set_ylabel("draws [-]")
    ax.legend(fontsize=8)
    st = mc["statistics"][strategy]
    return ReportFigure(f"fig-{num.replace('.', '-')}", f"Fig. {num}", f"{strategy} savings distribution",
                        f"Regenerates Fig. {num}: total vehicle energy savings of {mc['n']} Monte Carlo trips "
                        f"(ambient {mc['ambient_source']}), each optimised; mean {st['mean_total_saving_percent']:.1f} %. "
                        "Stacked by regime (engine-on events baseline→optimum; electric_only = ambient above 35 °F, "
                        "where the thresholds do nothing): the two modes of the distribution.", "chapter5", fig)


def fig_5_10(mc: Mapping[str, Any]) -> ReportFigure:
    """Fig. 5.10: the sample of ambient temperatures the Monte Carlo drew, with the
    engine-assist threshold (35 degF) that splits the two modes of Figs. 5.11-5.12."""
    amb = np.asarray(mc["draws"]["ambient_temp_degC"], dtype=float)
    fig, ax = plt.subplots(figsize=(7.0, 3.0))
    ax.hist(amb, bins=min(30, max(5, amb.size // 3)), color="tab:blue", alpha=0.8)
    ax.axvline((35.0 - 32.0) / 1.8, color="tab:red", ls="--", label="engine-assist threshold 35 °F")
    ax.set_xlabel("ambient temperature [°C]")
    ax.set_ylabel("draws [-]")
    ax.legend(fontsize=8)
    return ReportFigure("fig-5-10", "Fig. 5.10", "ambient temperature sample",
                        f"Regenerates Fig. 5.10: the {mc['n']} ambient temperatures of the Monte Carlo "
                        f"({mc['ambient_source']}); draws right of the threshold heat electrically only.",
                        "chapter5", fig)


def figures(inp: ReportInputs) -> list[ReportFigure]:
    """Every Chapter 5 figure the results allow (none without the JSONs)."""
    out: list[ReportFigure] = []
    opt = inp.extra.get(OPTIMIZE_JSON)
    v = _first_vehicle(opt) if opt else None
    if v is not None:
        out += [fig_5_4(v), fig_5_5(v)] + ([fig_5_6(v)] if "warm_example" in v else []) + [fig_5_7(v), fig_5_8(v)]
    mc = inp.extra.get(MONTECARLO_JSON)
    if mc:
        out.append(fig_5_10(mc))
        for s, num in (("integrated", "5.11"), ("coordinated", "5.12")):
            if s in mc.get("strategies", []):
                out.append(_hist_fig(mc, s, num))
    return out


def _f(x: Any, spec: str = ".2f") -> str:
    return fmt(x, spec)


def promise_drivers_text(row: Mapping[str, Any], most: int = 3) -> str:
    """The drawn parameters the promise moves with most: those of ``promise_drivers`` whose
    ``quadratic_correlation`` exceeds what no effect reaches by chance in 5 % of the draws
    (``promise_driver_chance_correlation``), at most ``most``, as ``"C_w / k_heater_loss"``;
    ``""`` when none does."""
    chance = float(row.get("promise_driver_chance_correlation") or 0.0)
    d = list(row.get("promise_drivers") or [])
    return " / ".join([x["name"] for x in d if x["quadratic_correlation"] > chance][:most])


def promise_verdict(row: Mapping[str, Any]) -> str:
    """The sentence of one promised-vs-delivered row: the flag (|gap| > tolerance, kept as
    it is) and, with the promise's band, whether the delivered saving lies within the
    fitted model's own uncertainty and which parameters move the promise most; without
    a truth vehicle (real data) the promise's band alone."""
    band = row.get("promised_band_percent")
    if row.get("delivered_saving_percent") is None:
        drivers = promise_drivers_text(row)
        moved = f"; it moves most with {drivers}" if drivers else ""
        return ("not replayed: no truth vehicle for real data; the promise's 95 % band over the fit's own "
                f"uncertainty is {band[0]:.1f} .. {band[1]:.1f} %{moved}" if band else
                "not replayed: no truth vehicle for real data, and no fit covariance for a band")
    gap, tol = float(row["gap_pp"]), float(row.get("tolerance_pp", 2.0))
    head = f"flagged: the gap {abs(gap):.1f} pp" if row["flagged"] else f"ok: the gap {abs(gap):.1f} pp <= {tol:g} pp"
    if not band:
        return f"{head}; no fit covariance recorded, so the promise has no band"
    b = f"the fitted model's 95 % band {band[0]:.1f} .. {band[1]:.1f} %"
    drivers = promise_drivers_text(row)
    d = list(row.get("promise_drivers") or [])
    none_alone = (f"no drawn parameter moves the promise beyond chance, the largest correlation being "
                  f"{d[0]['quadratic_correlation']:.2f} ({d[0]['name']})" if d else "the draws do not move the promise")
    if row.get("within_fit_uncertainty"):
        if not row["flagged"]:
            return f"{head}; the delivered saving lies within {b}"
        why = f": the fit days do not pin {drivers}" if drivers else f"; {none_alone}"
        return f"{head} is within {b}{why}"
    moves = f"the promise moves most with {drivers}" if drivers else none_alone
    return (f"{head}{'; yet' if not row['flagged'] else ';'} the delivered "
            f"{float(row['delivered_saving_percent']):.1f} % lies outside {b}: the gap is "
            f"more than the fit's own uncertainty; {moves}")


def _event_counts(events: Any) -> str:
    """Baseline engine-on events over the draws as ``"4 ×28, 5 ×4"`` ("n/a" without draws)."""
    if not events:
        return "n/a"
    vals, counts = np.unique(np.asarray(events, dtype=int), return_counts=True)
    return ", ".join(f"{v} ×{c}" for v, c in zip(vals.tolist(), counts.tolist(), strict=True))


def _point_note(row: Mapping[str, Any]) -> str:
    """Under a robust recommendation's expected promise: the point optimum and its own
    promise ("" for a point recommendation)."""
    if row.get("recommendation") != "expected":
        return ""
    same = all(abs(row[f"point_P{i}_degC"] - row[f"recommended_P{i}_degC"]) < 1e-9 for i in (1, 2, 3))
    where = "the same thresholds" if same else (f"{row['point_P1_degC']:.1f}/{row['point_P2_degC']:.1f}/"
                                                f"{row['point_P3_degC']:.1f} °C")
    return (f"expected over the draws; the point optimum ({where}) promised "
            f"{row['expected_point_saving_percent']:.1f}")


def _promise_fits(rows: Any) -> list[dict]:
    """Per vehicle: the fits drawn for the promise's band and the fitted values held."""
    seen: dict[str, dict] = {}
    for r in rows:
        if r.get("promised_band_percent") and r["vehicle"] not in seen:
            seen[r["vehicle"]] = {"vehicle": r["vehicle"], "n": r.get("promise_n_draws"),
                                  "seed": (f"fresh draws of the choice's seed {r['expected_seed']}"
                                           if r.get("recommendation") == "expected" and "expected_seed" in r
                                           else f"seed {r.get('promise_seed')}"),
                                  "drawn": ", ".join(r.get("promise_drawn_fits") or []) or "none",
                                  "held": "; ".join(r.get("promise_held_fits") or []) or "none"}
    return list(seen.values())


def section(inp: ReportInputs) -> dict[str, Any]:
    """Template data of the Chapter 5 section: formatted rows, no computation."""
    opt = inp.extra.get(OPTIMIZE_JSON)
    mc = inp.extra.get(MONTECARLO_JSON)
    out: dict[str, Any] = {"present": bool(opt or mc), "table52": [], "table53": [], "table54": [], "promise": [],
                           "mc": [], "promise_fits": [], "truth_sources": [], "mc_truth": ""}
    if opt:
        for v in opt.get("vehicles", []):
            ref = v["thesis"]["table_5_2"]
            for r in v["integrated"]["table_5_2"]:
                t = ref[r["case"]]
                out["table52"].append({
                    "vehicle": v["vehicle"], "case": r["case"], "heater": _f(r["heater_MJ"]), "heater_t": _f(t["heater_MJ"], ".1f"),
                    "fuel": _f(r["fuel_MJ"]), "fuel_t": _f(t["fuel_MJ"], ".1f"), "hvac": _f(r["hvac_MJ"]),
                    "hvac_t": _f(t["hvac_MJ"], ".1f"), "dhvac": _f(r["delta_hvac_percent"], ".1f"),
                    "dhvac_t": _f(t.get("delta_hvac_percent", 0.0), ".0f"), "events": r["engine_on_events"],
                    "events_t": t["engine_on_events"], "total": _f(r["total_MJ"])})
            w = v.get("warm_example")
            for r in (w or {}).get("rows", []):
                t = w["thesis"].get(r["case"], {})
                out["table53"].append({
                    "vehicle": v["vehicle"], "case": r["case"], "desc": r["description"],
                    "fuel": _f(r["fuel_MJ"]), "fuel_t": _f(t.get("fuel_MJ"), ".1f"),
                    "dfuel": _f(r["delta_fuel_percent"], ".1f"),
                    "dfuel_t": _f(t["delta_fuel_percent_from_MJ"], ".1f") if "delta_fuel_percent_from_MJ" in t else "–",
                    "events": r["engine_on_events_thesis_count"], "events_t": t.get("engine_on_events", "–"),
                    "cd": r["cd_engine_starts"], "pen": r["cd_cold_start_penalty_starts"],
                    "pen_t": t.get("fuel_penalties", "–"), "cs": _f(r["cs_start_s"], ".0f"),
                    "pcs": _f(r["cold_start_penalty_s"], ".0f"), "pcat": _f(r["light_off_penalty_s"], ".0f")})
            for r in v["coordinated"]["table_5_4"]:
                out["table54"].append({
                    "vehicle": v["vehicle"], "case": r["case"],
                    "P": f"{r['P1_degC']:.1f}/{r['P2_degC']:.1f}/{r['P3_degC']:.1f}", "fuel": _f(r["fuel_MJ"]),
                    "battery": _f(r["battery_MJ"]), "total": _f(r["total_MJ"]),
                    "dtotal": _f(r["delta_total_percent"], ".1f"), "events": r["engine_on_events"],
                    "pcs": _f(r["cold_start_penalty_s"], ".0f"), "pcat": _f(r["catalyst_penalty_s"], ".0f")})
        for r in opt.get("promised_vs_delivered", []):
            band = r.get("promised_band_percent")
            out["promise"].append({
                "vehicle": r["vehicle"], "case": r["case"],
                "P": f"{r['recommended_P1_degC']:.1f}/{r['recommended_P2_degC']:.1f}/{r['recommended_P3_degC']:.1f}",
                "promised": _f(r["promised_saving_percent"], ".1f"), "delivered": _f(r["delivered_saving_percent"], ".1f"),
                "promise_note": _point_note(r),
                "gap": _f(r["gap_pp"], "+.1f"), "flagged": bool(r["flagged"]),
                "replayed": r["delivered_saving_percent"] is not None,
                "band": f"{band[0]:.1f} .. {band[1]:.1f}" if band else "n/a",
                "within": r.get("within_fit_uncertainty"),
                "events": _event_counts(r.get("baseline_engine_on_events_draws")),
                "comfort": (f"{r['recommended_feasible_draws']}/{r['promise_n_draws']}"
                            if r.get("recommended_feasible_draws") is not None else "n/a"),
                "verdict": promise_verdict(r)})
        out["promise_fits"] = _promise_fits(opt.get("promised_vs_delivered", []))
        out["truth_sources"] = [{"vehicle": v["vehicle"], "source": v["truth_source"]}
                                for v in opt.get("vehicles", []) if v.get("truth_source")]
        out["table54_thesis"] = _f(opt["vehicles"][0]["thesis"]["table_5_4"]["delta_total_percent"], ".1f") \
            if opt.get("vehicles") else "n/a"
    if mc:
        out["mc_n"], out["mc_seed"], out["mc_ambient"] = mc["n"], mc["seed"], mc["ambient_source"]
        out["mc_recommendation"] = (
            f"each trip's robust recommendation over {mc['robust_draws']} fit draws (seed {mc['robust_seed']}), "
            "promising its expected saving" if mc.get("recommendation") == "expected"
            else "each trip's optimum of the fitted model, promising its own saving")
        out["mc_model"] = f"{mc['vehicle']} ({mc['model_source']})"
        out["mc_truth"] = mc.get("truth_source", "")
        for s in mc.get("strategies") or sorted(mc["statistics"]):
            st = mc["statistics"][s]
            out["mc"].append({
                "strategy": s, "mean": _f(st["mean_total_saving_percent"], ".1f"),
                "max": _f(st["max_total_saving_percent"], ".1f"),
                "mean_hvac": _f(st["mean_hvac_saving_percent"], ".1f"),
                "thesis_mean": _f(mc["thesis"].get(f"{s}_mean_total_saving_percent"), ".0f"),
                "promised": _f(st.get("mean_promised_total_saving_percent"), ".1f"),
                "delivered": _f(st.get("mean_delivered_total_saving_percent"), ".1f"),
                "flagged": st.get("n_flagged", "n/a"), "max_gap": _f(st.get("max_abs_promise_gap_pp"), ".1f"),
                "modes": [{"regime": m["regime"], "n": m["n"], "share": _f(100 * m["share"], ".0f"),
                           "amb": f"{m['ambient_min_degC']:.1f} to {m['ambient_max_degC']:.1f}",
                           "mean": _f(m["mean_total_saving_percent"], ".1f"),
                           "range": f"{m['min_total_saving_percent']:.1f} to {m['max_total_saving_percent']:.1f}"}
                          for m in st["modes"]]})
    return out


__all__ = ["MONTECARLO_JSON", "OPTIMIZE_JSON", "fig_5_4", "fig_5_5", "fig_5_6", "fig_5_7", "fig_5_8", "fig_5_10", "figures",
           "promise_drivers_text", "promise_verdict", "section"]
