"""Heater-core effectiveness and UA (§3.6) on synthetic data with known UA."""

import numpy as np
import pandas as pd
import pytest
from _fleets import build_testbench_lake

from thermid.errors import IdentifiabilityWarning
from thermid.ident.heater_core_fit import (
    fit_heater_core_from_frame,
    fit_heater_core_ua,
    measured_effectiveness,
)
from thermid.ident.problem import ar1_noise
from thermid.sim.blower import default_blower_curve
from thermid.sim.geometry import CP_AIR_J_KG_K, CP_COOLANT_J_KG_K
from thermid.sim.heater_core import heater_core

UA = 250.0
M_COOL = 0.10


def _data(n=600, seed=0, noise=0.2):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    m_air = 0.03 + 0.07 * (0.5 + 0.5 * np.sin(t / 60.0))
    t_in = -5.0 + 0.5 * np.sin(t / 200.0)
    t_c = -4.0 + 74.0 * (1 - np.exp(-t / 150.0))  # coolant warming up from cold
    out = heater_core(m_air, M_COOL, t_in, t_c, UA)["air_out_temp_degC"]
    return t, m_air, t_in, t_c, out + ar1_noise(n, noise, 0.7, rng)


def test_measured_effectiveness_by_hand():
    # C_air = 0.05 * 1006 = 50.3 W/K < C_cool = 350 W/K: eps = (30 - 0) / (60 - 0)
    eps = measured_effectiveness(np.array([0.0, 0.0]), np.array([30.0, 1.0]),
                                 np.array([60.0, 3.0]), 0.05, M_COOL)
    assert eps[0] == pytest.approx(0.5)
    assert np.isnan(eps[1])  # driving difference 3 K < 5 K


def test_fit_recovers_ua():
    t, m_air, t_in, t_c, out = _data()
    res = fit_heater_core_ua(t_in, out, t_c, m_air, M_COOL, time_s=t)
    lo, hi = res.ua.ci95
    assert lo <= UA <= hi
    assert res.ua.value == pytest.approx(UA, rel=0.03)
    assert res.fit.ci_method == "ess"
    used = res.used
    assert used.sum() < t.size  # the first seconds (coolant near air temperature) dropped
    np.testing.assert_allclose(np.nanmedian(res.effectiveness_measured[used]),
                               np.median(res.effectiveness_model[used]), rtol=0.05)
    c_min = np.minimum(m_air * CP_AIR_J_KG_K, M_COOL * CP_COOLANT_J_KG_K)
    np.testing.assert_allclose(res.ntu, res.ua.value / c_min)
    assert "[[Heater core" in res.report()
    assert res.to_dict()["summary"]["n_used"] == int(used.sum())


def test_from_frame_with_blower_curve():
    curve = default_blower_curve()
    n = 400
    t = np.arange(n, dtype=float)
    pct = np.where(t < 200, 50.0, 100.0)
    t_in = np.full(n, -10.0)
    m_air = curve.mass_flow_kg_s(pct / 100 * 8, "face", False, t_in)
    t_c = np.full(n, 60.0)
    out = heater_core(m_air, M_COOL, t_in, t_c, UA)["air_out_temp_degC"]
    df = pd.DataFrame({"time_s": t, "blower_pct": pct, "ambient_temp_degC": t_in,
                       "heater_core_inlet_temp_degC": t_c, "supply_air_temp_degC": out,
                       "vent_mode": 0, "engine_on": 0})
    with pytest.warns(IdentifiabilityWarning, match="no interval could be computed"):
        # noise-free, lag-free data: no de-lag, no interval
        res = fit_heater_core_from_frame(df, curve, M_COOL, sensor_tau_s={})
    assert res.ua.value == pytest.approx(UA, rel=1e-4)
    assert res.ua.stderr is None and res.ua.ci95 is None


def test_regulated_samples_are_left_out():
    """Only samples with the blend door open (cabin well below set-point) carry the core's
    capacity; regulated samples (lower supply temperature) would bias UA low (§3.6)."""
    import pandas as pd

    from thermid.ident.heater_core_fit import fit_heater_core_from_frame, inlet_air_temp
    from thermid.sim.blower import default_blower_curve
    from thermid.sim.heater_core import heater_core

    n = 2000
    rng = np.random.default_rng(5)
    cabin = np.linspace(-5.0, 22.0, n)
    amb = np.full(n, -8.0)
    t_in = inlet_air_temp(amb, cabin)
    pct = np.full(n, 75.0)
    curve = default_blower_curve()
    m_air = curve.mass_flow_kg_s(np.full(n, 6.0), "face", True, t_in)
    t_cool = np.full(n, 70.0)
    out = heater_core(m_air, 0.12, t_in, t_cool, 260.0)["air_out_temp_degC"]
    regulated = cabin > 22.0 - 3.0
    sup = np.where(regulated, t_in + 0.5 * (out - t_in), out) + rng.normal(0, 0.1, n)
    df = pd.DataFrame({"time_s": np.arange(n, dtype=float), "ambient_temp_degC": amb,
                       "cabin_air_temp_degC": cabin, "supply_air_temp_degC": sup,
                       "heater_core_inlet_temp_degC": t_cool, "blower_pct": pct,
                       "engine_on": np.ones(n), "setpoint_degC": np.full(n, 22.0)})
    good = fit_heater_core_from_frame(df, curve, 0.12, sensor_tau_s={})  # lag-free data
    assert good.ua.value == pytest.approx(260.0, rel=0.02)
    assert int(good.used.sum()) < int((~regulated).sum()) + 1
    biased = fit_heater_core_from_frame(df.drop(columns=["setpoint_degC"]), curve, 0.12,
                                        sensor_tau_s={})
    assert biased.ua.value < 0.9 * 260.0


def test_delag_inverts_a_first_order_lag():
    from thermid.ident.sensor_lag import delag
    from thermid.testbench.sensors import first_order_lag

    t = np.arange(900, dtype=float)
    x = 20.0 + 30.0 * (1.0 - np.exp(-t / 200.0))  # a warm-up
    y = first_order_lag(x, 1.0, 5.0)
    lag_err = np.abs(y - x)[60:-60].max()
    rec = delag(y, 5.0, 1.0, half_window_s=10.0)
    assert lag_err > 0.5  # the lagged reading is ~0.7 K low early in the warm-up
    # >= 85 % of the lag undone; the rest is the half-sample delay of the sampled lag
    assert np.nanmax(np.abs(rec - x)[60:-60]) < 0.15 * lag_err
    assert np.isnan(rec[:20]).all() and np.isfinite(rec[20:-20]).all()
    with pytest.raises(Exception, match="tau_s >= 0"):
        delag(y, -1.0, 1.0)


def test_between_day_interval_widens_for_scatter():
    from thermid.ident.heater_core_fit import _between_day_interval

    agree = {"a": (250.0, 1.0), "b": (250.5, 1.0), "c": (249.8, 1.0)}
    se, ci, note = _between_day_interval(250.1, 0.6, agree)
    assert se == 0.6 and ci == pytest.approx((250.1 - 1.959964 * 0.6, 250.1 + 1.959964 * 0.6))
    assert "pooled interval kept" in note
    scatter = {"a": (240.0, 1.0), "b": (250.0, 1.0), "c": (260.0, 1.0)}
    se, ci, note = _between_day_interval(250.0, 0.6, scatter)
    # tau^2 = (Q - 2) / (3 - 1) with Q = 200: tau ~ 9.95, se = sqrt((1 + tau^2) / 3)
    assert se == pytest.approx(np.sqrt((1.0 + 99.0) / 3.0), rel=1e-6)
    from scipy import stats

    assert ci[1] - 250.0 == pytest.approx(stats.t.ppf(0.975, 2) * se)
    assert "DerSimonian-Laird" in note


@pytest.fixture(scope="module")
def heating_days(shared_fleet):
    """Two cold MTUDC drives and a cold dyno day of one fleet vehicle with the demo
    fleet's hidden effects and default sensors (5 s thermocouples, 20 s EasyLogs),
    written by the testbench writers and ingested (the shared fleet, read-only)."""
    from thermid.ident.cabin import load_day
    from thermid.pipelines.lake import list_days
    from thermid.testbench import fleet

    root, meta = shared_fleet("heater_core_days", build_testbench_lake, days=[
        [n, {"scenario": n, "effects": list(fleet.DEMO_EFFECTS), "seed": 5, "vehicle": "V03"}]
        for n in ("cold_mtudc_m10", "cold_mtudc_m4", "anl_dyno_m7", "flow_bench")])
    paths = [root / "raw" / key for _, (key,) in meta["groups"]]
    assert not [r for r in meta["reports"] if r[1] == "rejected"]
    frames = []
    for k in list_days(root / "lake"):
        if k.test_day.endswith("flow_bench"):
            continue
        df, rep = load_day(root / "lake", k.vehicle, k.test_day)
        df = df.copy()
        df["setpoint_degC"] = float(rep["manifest"]["setpoint_degC"])
        df["day_id"] = f"{k.vehicle}/{k.test_day}"
        frames.append(df)
    import json

    truth = json.loads((root / "raw" / "_truth" / "V03" / f"{paths[0].name}.json").read_text())
    return (pd.concat(frames, ignore_index=True), truth["model"]["parameters"]["UA_core_W_K"],
            root / "lake")


def test_interval_covers_truth_on_testbench_days(heating_days):
    """The supply-air, core-inlet and cabin probes lag the warm-up; de-lagged (default)
    the 95 % interval covers the truth UA, the raw readings bias UA low by > 3 %. The
    vehicle's own blower curve gives the air mass flow (the truth the testbench used).
    Samples whose supply air reaches the climate control's demand are regulated although
    the cabin is more than the 3 K margin below the set-point (hot coolant): kept, they
    bias UA low, below the interval."""
    import warnings

    from thermid.testbench.truth import FleetVehicle

    df, ua_true, _ = heating_days
    curve = FleetVehicle("V03").blower_curve()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fit_heater_core_from_frame(df, curve, 0.12)
        raw = fit_heater_core_from_frame(df, curve, 0.12, sensor_tau_s={})
    lo, hi = res.ua.ci95
    assert lo <= ua_true <= hi, (res.ua.value, res.ua.ci95, ua_true)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        margin_only = fit_heater_core_from_frame(df, curve, 0.12, demand_tol_K=None)
    assert margin_only.ua.value < res.ua.value and margin_only.ua.ci95[1] < ua_true
    assert int(margin_only.used.sum()) > int(res.used.sum())
    assert res.ua.value == pytest.approx(ua_true, rel=0.015)
    assert raw.ua.value < 0.97 * ua_true
    per_day = res.fit.settings["per_day_UA_hc_W_K"]
    assert len(per_day) == 3 and "between-day" in res.fit.ci_note
    # a flow-bench calibration error of the air flows widens the interval
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wide = fit_heater_core_from_frame(df, curve, 0.12, air_flow_rel_stderr=0.01)
    assert wide.ua.value == res.ua.value and wide.ua.stderr > 2 * res.ua.stderr
    assert "blower-curve calibration error added" in wide.fit.ci_note


def test_cli_fit_heater_core_uses_the_vehicles_flow_bench(heating_days, tmp_path):
    import json

    from typer.testing import CliRunner

    from thermid.cli import app

    _, ua_true, lake = heating_days
    out = tmp_path / "hc.json"
    r = CliRunner().invoke(app, ["fit", "heater-core", "--lake", str(lake), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "blower curve of V03: V03/2026-02-11_flow_bench" in r.output
    d = json.loads(out.read_text())
    assert d["kind"] == "thermid.heater_core_fit"
    assert d["summary"]["ua_W_K"] == pytest.approx(ua_true, rel=0.02)
    assert "blower-curve calibration error added" in d["fit"]["ci_note"]
