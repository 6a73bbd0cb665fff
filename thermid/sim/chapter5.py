"""The Chapter 5 result documents that ``thermid optimize`` and ``thermid montecarlo`` write
and the report reads (it computes nothing): Tables 5.2, 5.3 and 5.4, the series of Figs.
5.4-5.8, promised vs delivered savings, and the §5.3 distributions.

Every number a document holds comes from :mod:`thermid.sim.calibration` and
:mod:`thermid.sim.montecarlo`; the thesis's own figures sit beside them under
``"thesis"`` (reference values quoted from the text).

Promised vs delivered (``optimize.json``: each vehicle's ``"promised_vs_delivered"``
list, and the flat top-level list of ``thermid optimize`` with ``vehicle`` and
``recommended_P*_degC`` added), one entry per case:

=================================== ==========================================================
key                                 meaning
=================================== ==========================================================
case, recommended_P                 the trip, the fitted model's recommendation [degC]
promised_saving_percent             total vehicle energy saving the fitted model predicts [%]:
                                    the point model's, or for a robust recommendation the
                                    mean over the band's (fresh) draws
recommendation                      ``"point"`` or ``"expected"`` (robust, ``--robust``)
expected                            the robust choice (``ExpectedSaving``: its mean saving on
                                    the choosing and the fresh draws, feasible share, the point
                                    optimum ``point_P`` and its promise); ``null`` for a point
                                    one (flat rows: ``expected_*``, ``point_P*_degC``)
delivered_saving_percent            the saving on the testbench truth vehicle [%] (``null``
                                    without one: real data, the promise and its band alone)
gap_pp, flagged, tolerance_pp       promised - delivered [pp]; ``|gap_pp| > tolerance_pp``
                                    (``null`` / ``false`` without a truth vehicle)
truth_baseline, truth_recommended   the truth's energies [MJ], events, penalties [s] (``null``)
promised_band_percent               [low, high]: 2.5 / 97.5 percentiles of the promise
                                    re-made on draws of the fits' covariances [%]
                                    (``null`` without covariances or with 0 draws)
within_fit_uncertainty              delivered inside that band (``null`` without it)
promise_n_draws, promise_seed       the draws (``SeedSequence(promise_seed)``, one child per fit;
                                    robust: ``fresh_seed`` of the ``--promise-seed``)
promised_draws_percent              the promise of each draw [%]
baseline_engine_on_events_draws     the baseline's engine-on events of each draw [-]
recommended_engine_on_events_draws  the recommendation's engine-on events of each draw [-]
recommended_feasible_draws          draws on which the recommendation keeps 19-27 degC [-]
promise_drivers                     [{name, source, correlation [-]}]: drawn parameters by
                                    |correlation| of the drawn promise with them, largest first
promise_drawn_fits, promise_held_fits  the fits drawn; the fitted values kept at their values
=================================== ==========================================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from thermid.sim.calibration import (
    BASELINE_P,
    PROMISE_DRAWS,
    CalibrationResult,
    FitUncertainty,
    coordinated_cases,
    coordinated_cases_robust,
    fresh_seed,
    optimise,
    optimise_grid_robust,
    promised_vs_delivered,
)
from thermid.sim.layout import (
    KEEP_WARM_CATALYST,
    KEEP_WARM_COOLANT,
    KEEP_WARM_MODE_NAMES,
    KEEP_WARM_PRE_CS,
)
from thermid.sim.model import VehicleModel
from thermid.sim.montecarlo import MonteCarloResult
from thermid.sim.trip import TripConditions, simulate_trip

KIND_OPTIMIZE = "thermid.chapter5_optimize"
KIND_MONTECARLO = "thermid.chapter5_montecarlo"

THESIS_REFERENCE: dict = {
    "table_5_2": {"Baseline": {"heater_MJ": 3.8, "fuel_MJ": 29.9, "hvac_MJ": 33.7, "engine_on_events": 4},
                  "Optimal": {"heater_MJ": 4.2, "fuel_MJ": 24.8, "hvac_MJ": 29.0, "engine_on_events": 1,
                              "delta_hvac_percent": -14.0}},
    "table_5_3": {"Baseline": {"fuel_MJ": 13.8, "engine_on_events": 3, "fuel_penalties": 0},
                  "Improved": {"fuel_MJ": 12.2, "engine_on_events": 2, "fuel_penalties": 1,
                               "delta_fuel_percent_printed": -1.2, "delta_fuel_percent_from_MJ": -11.6}},
    "table_5_4": {"delta_total_percent": -24.3},
    "section_5_3": {"integrated_mean_total_saving_percent": 3.0, "integrated_max_total_saving_percent": 9.0,
                    "integrated_mean_hvac_saving_percent": 6.0, "integrated_max_hvac_saving_percent": 16.0,
                    "coordinated_mean_total_saving_percent": 14.0},
}
"""Numbers quoted from the thesis text (Tables 5.2-5.4 and §5.3) [MJ, %, events]. Table 5.3
prints -1.2 % beside 13.8 -> 12.2 MJ; the MJ give (12.2 - 13.8) / 13.8 = -11.6 %, so the
printed figure has lost a digit (``delta_fuel_percent_from_MJ`` is the reference)."""

TABLE_5_3_CONDITIONS = TripConditions(ambient_temp_degC=22.0, warm_start=True, warm_powertrain=True,
                                      initial_soc=0.91, duration_s=7800.0)
"""The §5.2 example of Fig. 5.6 / Table 5.3: warm ambient 22 degC, warmed-up vehicle (cabin at
the set-point, coolant 70 degC, catalyst 350 degC), full battery (SOC 0.91, the thesis's
full charge of §5.2.1), repeated MTUDC of 7,800 s: charge-depleting until the SOC reaches
``soc_cs`` at about 7,100 s, charge-sustaining for the rest (CS before the trip ends)."""

TABLE_5_3_CASES: tuple[tuple[str, float, str], ...] = (
    ("Baseline", KEEP_WARM_COOLANT, "engine on as the coolant comes down to the cold-start threshold "
                 "(49 degC + 2 K) until 65 degC: no cold start"),
    ("Improved", KEEP_WARM_CATALYST, "catalyst light-off primary: one run before CS, coolant allowed below 49 degC"),
    ("Pre-CS", KEEP_WARM_PRE_CS, "one run before CS leaving the coolant just above 49 degC"),
)
"""Cases of Table 5.3: name, ``engine_keep_warm_mode`` and description (the third is the
thesis's closing remark, "engine coolant just above its lower temperature threshold before
the start of CS mode")."""

FIG_5_6_CHANNELS = ("engine_on", "coolant_temp_degC", "catalyst_temp_degC", "soc_frac", "fuel_penalty_factor")
"""Channels of Fig. 5.6 (engine status, coolant and catalyst temperatures, SOC)."""

SERIES_CHANNELS = ("cabin_air_temp_degC", "coolant_temp_degC", "catalyst_temp_degC", "heater_power_W",
                   "engine_on", "fuel_penalty_factor")
"""Channels kept for the trip figures (Figs. 5.4, 5.5, 5.7, 5.8)."""


def trip_series(model: VehicleModel, cond: TripConditions, P: Mapping[str, float], every_s: float = 10.0
                ) -> dict[str, list[float]]:
    """Decimated time series of one trip with thresholds ``P`` [degC]: ``time_s`` [s] and
    :data:`SERIES_CHANNELS` (units in the names; ``engine_on`` 0/1)."""
    tab = simulate_trip(cond, model=model, params=dict(P)).table
    return _decimate(tab, SERIES_CHANNELS, max(1, int(round(every_s / cond.dt_s))))


def _decimate(tab, channels: Sequence[str], step: int) -> dict[str, list[float]]:
    """Every ``step``-th row of ``time_s`` and ``channels`` of a trip table, as lists."""
    out = {"time_s": [float(x) for x in tab["time_s"].to_numpy()[::step]]}
    for c in channels:
        out[c] = [float(x) for x in np.asarray(tab[c].to_numpy()[::step], dtype=float)]
    return out


def engine_starts(engine_on: np.ndarray) -> np.ndarray:
    """Sample indices where the engine starts (0/1 status ``engine_on``; a trip that begins
    with the engine on starts at 0)."""
    e = np.asarray(engine_on, dtype=float) > 0.5
    return np.flatnonzero(e & ~np.r_[False, e[:-1]])


def keep_warm_case(model: VehicleModel, cond: TripConditions, mode: float, P: Mapping[str, float] = BASELINE_P,
                   every_s: float = 10.0) -> tuple[dict, dict[str, list[float]]]:
    """One Table 5.3 row and its Fig. 5.6 series: the trip ``cond`` with the §5.2 keep-warm
    command ``mode`` (``engine_keep_warm_mode``) and thresholds ``P`` [degC].

    The row counts engine starts before the CD -> CS switch (the first sample with SOC at
    or below ``soc_cs``; thermal conditioning, since CD needs no engine for traction here),
    the thesis-style count (those plus one for the CS operation, which the thesis counts
    as one engine-on), and the starts that incur the cold-start (coolant below
    ``T_cold_start_degC``) or light-off (catalyst below ``T_light_off_degC``) penalty.
    Fuel [MJ] (LHV), total vehicle energy [MJ], penalty times [s]."""
    res = simulate_trip(cond, model=model, params={**dict(P), "engine_keep_warm_mode": float(mode)})
    tab = res.table
    par = model.parameters
    soc = tab["soc_frac"].to_numpy()
    below = np.flatnonzero(soc <= par["soc_cs"].value)
    k_cs = int(below[0]) if below.size else len(soc)
    on = tab["engine_on"].to_numpy() > 0.5
    tc = tab["coolant_temp_degC"].to_numpy()
    tcat = tab["catalyst_temp_degC"].to_numpy()
    starts = engine_starts(on)
    cold = tc[starts] < par["T_cold_start_degC"].value
    unlit = tcat[starts] < par["T_light_off_degC"].value
    cd = starts < k_cs
    cs_reached = k_cs < len(soc)
    e = res.energy
    row = {"keep_warm_mode": KEEP_WARM_MODE_NAMES[int(mode)], "fuel_MJ": e["fuel_MJ"], "total_MJ": e["total_MJ"],
           "cd_engine_starts": int(cd.sum()), "engine_on_events_thesis_count": int(cd.sum()) + int(cs_reached),
           "engine_on_events": int(e["engine_on_events"]), "cs_start_s": float(tab["time_s"].to_numpy()[k_cs])
           if cs_reached else None,
           "cold_start_penalty_starts": int(cold.sum()), "cd_cold_start_penalty_starts": int((cold & cd).sum()),
           "light_off_penalty_starts": int(unlit.sum()),
           "cold_start_penalty_s": float(cond.dt_s * np.sum(on & (tc < par["T_cold_start_degC"].value))),
           "light_off_penalty_s": float(cond.dt_s * np.sum(on & (tcat < par["T_light_off_degC"].value))),
           "engine_on_time_s": e["engine_on_time_s"], "cabin_min_after_warmup_degC": e["cabin_min_after_warmup_degC"],
           "cabin_max_after_warmup_degC": e["cabin_max_after_warmup_degC"]}
    return row, _decimate(tab, FIG_5_6_CHANNELS, max(1, int(round(every_s / cond.dt_s))))


def table_5_3(model: VehicleModel | None = None, cond: TripConditions | None = None,
              P: Mapping[str, float] = BASELINE_P, every_s: float = 10.0) -> dict:
    """Table 5.3 and the series of Fig. 5.6 (§5.2): the warm-ambient example run with each
    keep-warm command of :data:`TABLE_5_3_CASES` on ``cond`` (default
    :data:`TABLE_5_3_CONDITIONS`). Returns ``{"case", "rows", "series", "thesis"}``; each
    row has the case's :func:`keep_warm_case` figures and ``delta_fuel_percent`` against the
    Baseline [%]."""
    model = model or VehicleModel()
    cond = cond or TABLE_5_3_CONDITIONS
    rows, series = [], {}
    for name, mode, desc in TABLE_5_3_CASES:
        row, ser = keep_warm_case(model, cond, mode, P, every_s)
        rows.append({"case": name, "description": desc, **row})
        series[name] = ser
    base = rows[0]["fuel_MJ"]
    for r in rows:
        r["delta_fuel_percent"] = 100.0 * (r["fuel_MJ"] - base) / base
    return {"case": _case(cond), "rows": rows, "series": series, "thesis": THESIS_REFERENCE["table_5_3"],
            "soc_cs": model.parameters["soc_cs"].value}


def _case(cond: TripConditions) -> dict:
    return {"ambient_temp_degC": cond.ambient_temp_degC, "initial_soc": cond.initial_soc,
            "setpoint_degC": cond.setpoint_degC, "warm_start": cond.warm_start,
            "warm_powertrain": cond.warm_powertrain,
            "duration_s": cond.duration_s if cond.duration_s is not None else cond.drive_cycle().duration_s,
            "cycle": cond.cycle if isinstance(cond.cycle, str) else cond.cycle.name}


def _table_rows(res: CalibrationResult) -> list[dict]:
    tab = res.table().reset_index()
    return [{k: (v.item() if hasattr(v, "item") else v) for k, v in r.items()} for r in tab.to_dict(orient="records")]


PROMISE_CASES: tuple[str, ...] = ("§5.1.1 integrated", "§5.2.1 integrated", "§5.2.1 Case B coordinated")
"""The recommendations whose promise is replayed on the truth vehicle, in document order."""


def optimize_document(
    model: VehicleModel,
    *,
    vehicle: str = "nominal",
    model_source: str = "nominal parameters",
    truth_model: VehicleModel | None = None,
    cond_integrated: TripConditions | None = None,
    cond_coordinated: TripConditions | None = None,
    optimiser: str = "grid",
    grid_n: int = 10,
    seed: int = 0,
    uncertainty: FitUncertainty | None = None,
    promise_draws: int = PROMISE_DRAWS,
    promise_seed: int = 0,
    robust: bool = False,
) -> dict:
    """§5.1 and §5.2 on one vehicle model: Table 5.2 (§5.1.1 trip), Table 5.3 and Fig. 5.6
    (the §5.2 warm-ambient keep-warm example, :func:`table_5_3`), Table 5.4 (§5.2.1
    Cases A/B), the series of Figs. 5.4/5.5/5.7/5.8, and with ``truth_model`` the
    promised vs delivered savings of each recommendation (module docstring; without a
    truth model but with ``uncertainty``, real data, the promises and their bands alone,
    delivered ``null``), with ``uncertainty`` (the fits' covariances) the promise's 95 % band over
    ``promise_draws`` draws seeded by ``promise_seed``. With ``robust`` (the grid optimiser,
    covariances and at least 2 draws; otherwise the point optimum is promised)
    the promises are those of the robust recommendations (:func:`optimise_grid_robust`,
    the same draws' count and seed; ``doc["robust"]``), the tables and series staying the
    point model's optimum, as the thesis's. JSON-ready."""
    c51 = cond_integrated or TripConditions()
    c52 = cond_coordinated or TripConditions(warm_start=True, warm_powertrain=False)
    kw = {"model": model, **({"n": grid_n} if optimiser == "grid" else {"seed": seed})}
    r51 = optimise(c51, optimiser=optimiser, **kw)
    cc = coordinated_cases(c52, model=model, n=grid_n)
    t54 = cc.table().reset_index()
    doc: dict = {
        "kind": KIND_OPTIMIZE, "schema_version": 1, "vehicle": vehicle, "model_source": model_source,
        "optimiser": optimiser, "grid_n": grid_n, "seed": seed, "thesis": THESIS_REFERENCE,
        "integrated": {"case": _case(c51), "result": r51.as_dict(), "table_5_2": _table_rows(r51),
                       "series": {"baseline": trip_series(model, c51, BASELINE_P),
                                  "optimal": trip_series(model, c51, r51.best_P)}},
        "coordinated": {"case": _case(c52),
                        "table_5_4": [{k: (v.item() if hasattr(v, "item") else v) for k, v in r.items()}
                                      for r in t54.to_dict(orient="records")],
                        "series": {"case_a": trip_series(model, c52, BASELINE_P),
                                   "case_b": trip_series(model, c52, cc.case_b.best_P)}},
    }
    doc["warm_example"] = table_5_3(model)
    recs = (r51, cc.integrated, cc.case_b)
    band_seed = promise_seed
    if robust and optimiser == "grid" and uncertainty is not None and uncertainty.families and promise_draws >= 2:
        rk = {"model": model, "uncertainty": uncertainty, "n": grid_n, "n_draws": promise_draws,
              "seed": promise_seed}
        rc = coordinated_cases_robust(c52, **rk)
        recs = (optimise_grid_robust(c51, **rk), rc.integrated, rc.case_b)
        doc["robust"] = {name: r.as_dict() for name, r in zip(PROMISE_CASES, recs, strict=True)}
        band_seed = fresh_seed(promise_seed)  # the draws that measured the choice: the band's mean is the promise
    if truth_model is not None or (uncertainty is not None and uncertainty.families and promise_draws > 0):
        pk = {"model": model, "uncertainty": uncertainty, "n_draws": promise_draws, "seed": band_seed}
        checks = [promised_vs_delivered(r, c, truth_model, case=name, **pk)
                  for name, r, c in zip(PROMISE_CASES, recs, (c51, c52, c52), strict=True)]
        doc["promised_vs_delivered"] = [c.as_dict() for c in checks]
    return doc


def montecarlo_document(result: MonteCarloResult, *, vehicle: str = "nominal",
                        model_source: str = "nominal parameters", ambient_source: str = "normal(0.1, 6.5) degC",
                        extra: Mapping[str, object] | None = None) -> dict:
    """§5.3 document: settings, statistics and modes per strategy, the thesis's figures, and
    the per-draw table (conditions, savings, regime, delivered savings if replayed)."""
    d = result.as_dict()
    return {"kind": KIND_MONTECARLO, "schema_version": 1, "vehicle": vehicle, "model_source": model_source,
            "ambient_source": ambient_source, "thesis": THESIS_REFERENCE["section_5_3"], **dict(extra or {}), **d}


def promise_rows(docs: Sequence[Mapping]) -> list[dict]:
    """Flat promised-vs-delivered rows over several optimise documents (one per vehicle)."""
    rows = []
    for d in docs:
        for c in d.get("promised_vs_delivered") or []:
            exp = c.get("expected") or {}
            rows.append({"vehicle": d["vehicle"], **{k: v for k, v in c.items() if not isinstance(v, dict)},
                         **{f"recommended_{k}": v for k, v in c["recommended_P"].items()},
                         **{f"expected_{k}": v for k, v in exp.items() if not isinstance(v, dict)},
                         **{f"point_{k}": v for k, v in (exp.get("point_P") or {}).items()}})
    return rows


def spec_conditions(base: TripConditions, **changes) -> TripConditions:
    """``base`` with fields replaced (for the CLI's trip options)."""
    return replace(base, **{k: v for k, v in changes.items() if v is not None})


__all__ = ["FIG_5_6_CHANNELS", "KIND_MONTECARLO", "KIND_OPTIMIZE", "SERIES_CHANNELS", "TABLE_5_3_CASES",
           "TABLE_5_3_CONDITIONS", "THESIS_REFERENCE", "engine_starts", "keep_warm_case", "montecarlo_document",
           "optimize_document", "promise_rows", "spec_conditions", "table_5_3", "trip_series"]
