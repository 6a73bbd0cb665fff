"""A small synthetic project (lake + result JSONs) for the report tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

SENSORS = ("cabin_ip_temp_degC", "cabin_front_head_temp_degC", "cabin_rear_head_temp_degC",
           "cabin_footwell_temp_degC", "cabin_rear_shelf_temp_degC")

DAYS = {  # test_day -> (scenario, n samples, dt [s], ambient [degC], speed [m/s])
    "2026-01-10_thermal_mass": ("thermal_mass", 720, 10.0, 5.0, 0.0),
    "2026-01-11_heatup": ("cabin_heatup", 360, 10.0, -5.0, 0.0),
    "2026-01-12_cooldown": ("cabin_cooldown", 360, 10.0, 2.0, 0.0),
    "2026-05-23_solar_soak": ("solar_soak", 1440, 60.0, 15.0, 0.0),
    "2026-02-01_cruise20": ("cruise_20mph", 360, 10.0, -2.0, 8.94),
    "2026-02-02_cruise55": ("cruise_55mph", 360, 10.0, -2.0, 24.6),
    "2026-02-03_cold_m4": ("mtudc_cold", 480, 10.0, -4.0, 12.0),
}


def _write_parquet(df: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), path)


def _series(t: np.ndarray, meas: np.ndarray, offset: float, names=("x",)) -> dict:
    pred = meas + offset * np.sin(t / (t[-1] + 1.0) * 6.0)
    return {"time_s": t.tolist(), "output_names": list(names),
            "predicted": pred[:, None].tolist(), "residual": (pred - meas)[:, None].tolist()}


def _fit(params: list[dict], series: dict, channel: str, heldout: dict | None = None) -> dict:
    metrics = {d: {channel: {"n": len(s["time_s"]), "rmse": 0.5, "mae": 0.4, "bias": 0.1,
                             "nrmse_fit_percent": 90.0}} for d, s in series.items()}
    names = [p["name"] for p in params]
    k = len(names)
    corr = np.eye(k)
    if k > 1:
        corr[0, 1] = corr[1, 0] = 0.95
    return {"schema_version": 1, "kind": "thermid.fit_result", "code_version": "0.1.0",
            "success": True, "message": "ok", "nfev": 10, "njev": 5,
            "statistics": {"cost": 1.0, "chi2": 2.0, "redchi": 0.01, "aic": -5.0, "bic": -3.0,
                           "n_obs": 1000, "n_eff": 100.0, "n_free": k, "dof": 97.0,
                           "condition_number": 12.0},
            "ci_method": "ess", "ci_note": "AR(1) effective sample size",
            "parameters": params, "per_day_parameters": {},
            "correlation": {"names": names, "matrix": corr.tolist()}, "covariance": None,
            "warnings": ["C_i and C_m are 0.95 correlated"], "model_structure": {},
            "days": [{"id": d, "hash": "0" * 64} for d in series], "settings": {},
            "metrics": {"fit": metrics, "heldout": heldout or {}}, "series": series}


def _p(name, value, unit, lo=None, hi=None):
    return {"name": name, "value": value, "unit": unit, "min": None, "max": None, "vary": True,
            "per_day": False, "description": f"{name} test parameter", "stderr": value * 0.05,
            "ci95": [lo if lo is not None else value * 0.9, hi if hi is not None else value * 1.1],
            "init_value": value * 0.8}


TRUE_PARAMETERS = {"C_i": 3.0e4, "C_m": 8.0e4, "C_w": 6.0e4, "UA_we": 42.0, "UA_cool": 11.0,
                   "tau_sensor_s": 45.0}
"""The synthetic testbench's true parameters (written to ``_truth`` with ``testbench=True``)."""

HELD_OFFSET = {"2026-01-11_heatup": 0.4, "2026-01-12_cooldown": 1.6, "2026-05-23_solar_soak": 0.9}
"""Held-out cabin days -> amplitude of the model error [K]: the cool-down is the worst."""


def _diagnosis() -> dict:
    """A cabin diagnosis in the layout ``thermid diagnose`` writes (plus the unknown heat
    flow arrays the report draws)."""
    lags = np.arange(31)
    acf = np.exp(-lags / 6.0)
    ccf_lags = np.arange(-20, 21) * 10.0
    t = np.arange(0, 3600.0, 10.0)
    drv = 10.0 + 5.0 * np.sin(t / 900.0)
    return {
        "kind": "thermid.diagnosis", "schema_version": 1, "model_kind": "cabin",
        "best": "solar_glazing", "ranking": ["solar_glazing", "occupant"], "vehicle": None,
        "statements": ["all views rank solar_glazing first (predicted drop 31 % of the "
                       "squared error)"],
        "days": [{"id": "V01/2026-01-10_thermal_mass", "scenario": "thermal_mass"},
                 {"id": "V01/2026-01-12_cooldown", "scenario": "cabin_cooldown"}],
        "rows": [{"name": "solar_glazing", "form": "q = a_g A G", "node": "cabin_air",
                  "unit": "-", "parameter": "a_g", "score_refit_value": 0.31,
                  "score_predicted_share": 0.31, "score_p_holm": 0.001, "score_sign_ok": True,
                  "rank_a": 1, "rank_b": 1, "rank_c": 2, "kf_r2": 0.42},
                 {"name": "occupant", "form": "q = n q_occ", "node": "cabin_air", "unit": "W",
                  "parameter": "q_occ", "score_refit_value": -12.0,
                  "score_predicted_share": 0.02, "score_p_holm": 0.4, "score_sign_ok": False,
                  "rank_a": 2, "rank_b": 2, "rank_c": 1, "kf_r2": 0.01}],
        "localise": {
            "whiteness": {"acf": acf.tolist(), "white_bound": 0.05,
                          "bartlett_bound": (0.05 * np.sqrt(1 + 2 * np.cumsum(acf[:-1] ** 2)))
                          .tolist(), "fraction_outside": 0.9, "ljung_box_p": 0.0,
                          "white": False},
            "cross_correlations": [
                {"channel": "ghi_W_m2", "bound": 0.05, "lag_s": 60.0, "max_abs_ccf": 0.4,
                 "significant": True, "lags_s": ccf_lags.tolist(),
                 "ccf": (0.4 * np.exp(-((ccf_lags - 60) / 80.0) ** 2)).tolist()},
                {"channel": "ambient_temp_degC", "bound": 0.05, "lag_s": 0.0,
                 "max_abs_ccf": 0.03, "significant": False, "lags_s": ccf_lags.tolist(),
                 "ccf": (0.03 * np.cos(ccf_lags / 50.0)).tolist()}],
            "regimes": {"ghi_W_m2": [{"bin": "(-1, 50]", "n": 300, "rmse": 0.2, "bias": 0.0,
                                      "sse_share": 0.2},
                                     {"bin": "(50, 800]", "n": 300, "rmse": 0.9, "bias": 0.5,
                                      "sse_share": 0.8}],
                        "engine_on": [{"bin": "(-0.5, 0.5]", "n": 600, "rmse": 0.6,
                                       "bias": 0.2, "sse_share": 1.0}]},
            "worst_segments": [
                {"day_id": "V01/2026-01-12_cooldown", "channel": "cabin_air_temp_degC",
                 "start_s": 600.0, "end_s": 1200.0, "label": "10:10-10:20",
                 "regime": "cool-down, parked", "rmse": 1.9, "share": 0.41, "sse": 10.0},
                {"day_id": "V01/2026-01-10_thermal_mass", "channel": "cabin_air_temp_degC",
                 "start_s": 0.0, "end_s": 1800.0, "label": "09:00-09:30",
                 "regime": "heater on, parked", "rmse": 0.3, "share": 0.05, "sse": 1.0}]},
        "heat_flow_series": {"V01/2026-01-12_cooldown": {
            "time_s": t.tolist(), "heat_flow_W": (8.0 * drv).tolist(),
            "std_W": np.full(t.size, 5.0).tolist(), "driver_W": (8.0 * drv).tolist()}},
        "explanation": {"node": "cabin_air",
                        "verdict": "most of the unexplained heat follows coolant_temp_degC - "
                                   "T_air: q = k (T_coolant - T_air), k = 8 W/K",
                        "answer": None,
                        "drivers": [{"feature": "dT_coolant_air",
                                     "form": "q = k (T_coolant - T_air)",
                                     "lag_s": 30.0, "partial_r": 0.83, "p_value": 1e-6,
                                     "share": 0.6, "k": 8.0, "k_unit": "W/K",
                                     "k_ci95": [7.0, 9.0], "sign_ok": True,
                                     "predicted_drop": 0.55}]},
    }


def make_project(root: Path, *, testbench: bool = False) -> tuple[Path, Path]:
    """Write ``root/lake`` and ``root/results``; returns (results, lake).

    ``testbench``: also write ``root/raw/_truth/<vehicle>/<test_day>.json`` (the layout of
    ``thermid testbench``) with :data:`TRUE_PARAMETERS`, found through the day reports'
    ``day_dir``.
    """
    lake, results = root / "lake", root / "results"
    manifest = {"code_version": "0.1.0", "schema_version": 1, "days": {}}
    frames = {}
    for i, (day, (scen, n, dt, amb, spd)) in enumerate(DAYS.items()):
        t = np.arange(n) * dt
        rng = np.random.default_rng(i)
        df = pd.DataFrame({"time_s": t, "ambient_temp_degC": amb + np.sin(t / t[-1] * 3.0)})
        df["ghi_W_m2"] = np.clip(800 * np.sin(np.pi * t / t[-1]), 0, None) if "solar" in scen \
            else 0.0
        df["vehicle_speed_m_s"] = spd
        df["engine_speed_rpm"] = 1200.0 if "mtudc" in scen else 0.0
        df["heater_power_W"] = np.where(t < t[-1] / 2, 3000.0, 500.0)
        df["test_heater_power_W"] = np.where(t < t[-1] / 2, 1500.0, 0.0) if "thermal" in scen \
            else 0.0
        base = 20 + 15 * np.tanh(t / 1500.0) if "cool" not in scen else 35 - 15 * np.tanh(t / 1500)
        for j, c in enumerate(SENSORS):
            df[c] = base + 0.5 * j + 0.05 * rng.standard_normal(n)
        df["cabin_air_temp_degC"] = df[list(SENSORS)].mean(axis=1)
        df["coolant_temp_degC"] = np.round(70 - 30 * (1 - np.exp(-t / 2000.0)))  # 1 degC CAN
        df["catalyst_temp_degC"] = (20 + 400 * (1 - np.exp(-t / 300.0))) if "mtudc" in scen \
            else 300 * np.exp(-t / 900.0) + amb
        vid = "V01"
        frames[f"{vid}/{day}"] = df
        _write_parquet(df, lake / "fused" / f"vehicle={vid}" / f"test_day={day}" / "part-0.parquet")
        rep = {"vehicle_id": vid, "test_day": day, "n_rows": n,
               "day_dir": (root / "raw" / vid / day).as_posix(),
               "manifest": {"scenario": scen, "date": day[:10], "vehicle_model": "volt_gen2",
                            "test_heater": [{"power_W": 1500}] if "thermal" in scen else []},
               "gaps": [{"channel": "ghi_W_m2", "start": "t=100 s", "end": "t=160 s",
                         "duration_s": 60.0}] if "heatup" in scen else []}
        (lake / "days" / vid).mkdir(parents=True, exist_ok=True)
        (lake / "days" / vid / f"{day}.json").write_text(json.dumps(rep, sort_keys=True))
        if testbench:
            tp = root / "raw" / "_truth" / vid / f"{day}.json"
            tp.parent.mkdir(parents=True, exist_ok=True)
            tp.write_text(json.dumps({"hidden_effects": ["occupants"], "model": {
                "parameters": TRUE_PARAMETERS}}, sort_keys=True))
        manifest["days"][f"{vid}/{day}"] = {"files": {"can/hs.blf": f"{i:064x}"},
                                            "code_version": "0.1.0", "schema_version": 1}
    (lake / "rejected").mkdir(parents=True)
    (lake / "rejected" / "V01__2026-03-01_bad.json").write_text(json.dumps(
        {"vehicle_id": "V01", "test_day": "2026-03-01_bad", "error": {
            "type": "ReaderError", "file": "easylog/ip.csv", "place": "line 12",
            "problem": "timestamp goes backwards"}}))
    (lake / "manifest.json").write_text(json.dumps(manifest, sort_keys=True))

    def ser(day, ch, offset):
        df = frames[day]
        return _series(df["time_s"].to_numpy(float), df[ch].to_numpy(float), offset, (ch,))

    cabin_days = [d for d in frames if "cruise" not in d and "cold" not in d]
    cabin_fit = {d: ser(d, "cabin_air_temp_degC", 0.6) for d in cabin_days}
    held = {d: ser(d, "cabin_air_temp_degC", HELD_OFFSET[d.split("/", 1)[1]])
            for d in cabin_days if "thermal" not in d}
    fit_days = [d for d in cabin_days if "thermal" in d]
    fits = results / "fits"
    fits.mkdir(parents=True)
    (fits / "cabin.json").write_text(json.dumps(_fit(
        [_p("C_i", 3.1e4, "J/K"), _p("C_m", 8.2e4, "J/K"), _p("C_w", 5.9e4, "J/K"),
         _p("UA_we", 40.0, "W/K")], {d: cabin_fit[d] for d in fit_days}, "cabin_air_temp_degC",
        # leave-one-day-out errors of the fit day (as thermid fit cabin writes them): the
        # day's series is still the fit on all days, never a held-out prediction
        heldout={d: {"cabin_air_temp_degC": {"n": 100, "mae": 0.2, "rmse": 0.25}}
                 for d in fit_days})))
    val = {"schema_version": 1, "kind": "thermid.validation_result",
           "heldout_series": held,
           "heldout_metrics": {d: {"cabin_air_temp_degC": {"n": 100, "mae": 0.9, "rmse": 1.1,
                                                          "bias": 0.2}} for d in held},
           "overall_metrics": {"cabin_air_temp_degC": {"n": 300, "mae": 0.9, "rmse": 1.1}}}
    (results / "validation").mkdir()
    (results / "validation" / "cabin.json").write_text(json.dumps(val))
    pts = [{"vent_mode": m, "engine_on": e, "fan_setting": s, "volume_flow_m3_s": 0.002 * s
            * (0.8 if m == "defrost" else 1.0), "stderr_m3_s": 0.001, "curve_m3_s": 0.002 * s}
           for m in ("face", "defrost") for e in (False, True) for s in (10, 30, 50, 70, 100)]
    (fits / "blower.json").write_text(json.dumps({"schema_version": 1, "kind":
                                                  "thermid.blower_fit", "points": pts}))
    cool_days = [d for d in frames if "cruise" in d or "cold" in d]
    (fits / "coolant.json").write_text(json.dumps(_fit(
        [_p("UA_cool", 12.0, "W/K"), _p("C_cool", 1.1e5, "J/K")],
        {d: ser(d, "coolant_temp_degC", 1.5) for d in cool_days}, "coolant_temp_degC",
        heldout={d: {"coolant_temp_degC": {"n": 100, "mae": 1.5}} for d in cool_days})))
    (fits / "catalyst.json").write_text(json.dumps(_fit(
        [_p("C_cat", 9e3, "J/K")],
        {d: ser(d, "catalyst_temp_degC", 3.0) for d in cool_days}, "catalyst_temp_degC")))
    (fits / "heater.json").write_text(json.dumps(_fit(
        [_p("P1_degC", 65.0, "degC")],
        {d: ser(d, "heater_power_W", 100.0) for d in cool_days[:2]}, "heater_power_W")))
    reg = {s: {"r": 0.98, "slope": 0.97, "intercept": 12.0, "n": 100}
           for s in ("train", "val", "test", "all")}
    (fits / "compressor.json").write_text(json.dumps({
        "schema_version": 1, "kind": "thermid.compressor_fit", "regression": reg,
        "output": {"name": "compressor_power_W", "unit": "W", "min": 0.0, "max": 3000.0},
        "cross_validation": {"kind": "thermid.compressor_cross_validation",
                             "train_mse_W2": [100.0, 110.0, 95.0], "val_mse_W2": [120, 125, 118],
                             "test_mse_W2": [130.0, 128.0, 135.0],
                             "test_mse_summary_W2": {"cv": 0.03}}}))
    (results / "diagnosis").mkdir()
    (results / "diagnosis" / "cabin.json").write_text(json.dumps(_diagnosis()))
    (results / "lineage.jsonl").write_text("".join(json.dumps(r) + "\n" for r in (
        {"seq": 1, "model": "cabin", "action": "add_effect", "what": "add solar_glazing",
         "why": "residual at boarding", "accepted": True, "lr_p_value": 0.003,
         "delta_aic": -40.0, "metrics_before": {"rmse": 0.5, "heldout_rmse": 1.2},
         "metrics_after": {"rmse": 0.3, "heldout_rmse": 0.7}, "reason": "LR p = 0.003"},
        {"seq": 2, "model": "cabin", "action": "add_effect", "what": "add sensor_lag",
         "why": "candidate sensor_lag", "accepted": False, "lr_p_value": 0.2,
         "delta_aic": 1.5, "metrics_before": {"rmse": 0.3, "heldout_rmse": 0.7},
         "metrics_after": {"rmse": 0.29, "heldout_rmse": 0.75}, "reason": "LR p = 0.2"})))
    return results, lake
