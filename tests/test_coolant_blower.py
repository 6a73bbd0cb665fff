"""The coolant fit's heater-core draw, Eq. (3.16): each car's own blower curve, recorded
by value in the result, and the heater-valve test through the inlet probe's lag (issue 17).
The fleet-level checks (V02's flow-bench curve, the rebuild to 1e-9 K) are in
test_refit_checks.py."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from thermid.ident.coolant import CoolantFitter, blower_settings, coolant_blower, curve_for
from thermid.ident.days import Day
from thermid.ident.powertrain_inputs import prescribed_inputs
from thermid.ident.sensor_lag import sensor_lag
from thermid.sim.blower import BlowerCurve, default_blower_curve
from thermid.testbench.synthetic_days import synthetic_coolant_day


def _scaled(curve: BlowerCurve, factor: float, source: str) -> BlowerCurve:
    return BlowerCurve(curve.fan_settings, {k: tuple(factor * x for x in v)
                                            for k, v in curve.flows_m3_s.items()}, source=source)


def test_curve_lookup_and_record_round_trip():
    own = _scaled(default_blower_curve(), 1.027, "V07/2026-02-11_flow_bench")
    assert curve_for(own, "V01") is own
    assert curve_for({"V07": own}, "V07") is own
    assert curve_for({"V07": own}, "V01").source == "default"
    assert curve_for(None, "V07").source == "default"
    rec = blower_settings({"V07": own}, ["V07", "V01", "V07"])
    assert sorted(rec) == ["V01", "V07"]
    back = coolant_blower({"coolant": {"blower_curves": rec}}, "V07")
    assert back == own
    assert coolant_blower({"coolant": {"blower_curves": rec}}, "V01") == default_blower_curve()
    # results written before the record, and vehicles a fit did not see: the default curve
    assert coolant_blower({}, "V07") is None
    assert coolant_blower({"coolant": {"blower_curves": rec}}, "V09") is None


def test_fitter_draws_with_the_vehicles_curve_and_records_it():
    frame = synthetic_coolant_day("cold_mtudc", seed=3, ambient_degC=-7, noise_K=0.0)
    day = Day("V07/cold", frame)
    own = _scaled(default_blower_curve(), 1.05, "bench V07")
    fitter = CoolantFitter(blower={"V07": own}, max_nfev=2)
    mine = fitter.replay(day).problem.inputs
    base = CoolantFitter().replay(day).problem.inputs
    on = base["blower_flow_m3_s"] > 0
    assert on.sum() > 100
    np.testing.assert_allclose(mine["blower_flow_m3_s"][on], 1.05 * base["blower_flow_m3_s"][on],
                               rtol=1e-12)
    drawn = base["coolant_heat_draw_W"] > 0
    assert drawn.sum() > 100
    np.testing.assert_allclose(mine["coolant_heat_draw_W"][drawn],
                               1.05 * base["coolant_heat_draw_W"][drawn], rtol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fitter.fit([day]).result_
    assert res.settings["coolant"]["blower_curves"] == {"V07": own.to_dict()}
    assert "blower curve of V07: bench V07" in fitter.report()
    # a result read back from its JSON gives the same curve
    from thermid.ident.results import FitResult

    again = FitResult.from_dict(res.to_dict(include_series=False))
    assert coolant_blower(again.settings, "V07") == own


def _ramp_day(inlet_tau_s: float) -> pd.DataFrame:
    """A coolant ramp of 0.8 K/s for 20 s (an engine burst) between two plateaus, the
    heater valve open throughout, the inlet thermocouple lagging by ``inlet_tau_s``."""
    n = 120
    t = np.arange(n, dtype=float)
    cool = 57.0 + 0.8 * np.clip(t - 40.0, 0.0, 20.0)
    return pd.DataFrame({
        "time_s": t, "ambient_temp_degC": np.full(n, -4.0), "coolant_temp_degC": cool,
        "heater_core_inlet_temp_degC": sensor_lag(cool, 1.0, inlet_tau_s) - 0.3,
        "supply_air_temp_degC": np.full(n, 30.0), "cabin_air_temp_degC": np.full(n, 18.0),
        "blower_pct": np.full(n, 50.0), "engine_speed_rpm": np.full(n, 3000.0),
        "fuel_rate_kg_s": np.full(n, 4e-3), "vehicle_speed_m_s": np.full(n, 20.0),
    })


def test_valve_test_follows_the_lagging_inlet_probe_through_an_engine_burst():
    lagged = _ramp_day(5.0)
    u = prescribed_inputs(lagged)
    assert np.all(u["coolant_heat_draw_W"] > 1000.0)  # open all through the burst
    # without the lag the 4 K gap of 0.8 K/s x 5 s closed the valve for the burst
    old = prescribed_inputs(lagged, inlet_tau_s=0.0)
    closed = np.flatnonzero(old["coolant_heat_draw_W"] == 0.0)
    assert closed.size >= 15 and closed.min() < 45 and closed.max() >= 55
    # an unlagged inlet channel (a simulator day) stays open too
    assert np.all(prescribed_inputs(_ramp_day(0.0))["coolant_heat_draw_W"] > 1000.0)
    # the electric-heater loop 20 K off the coolant: closed, lag or not
    loop = lagged.assign(heater_core_inlet_temp_degC=lagged["coolant_temp_degC"] - 20.0)
    assert np.all(prescribed_inputs(loop)["coolant_heat_draw_W"] == 0.0)


@pytest.mark.parametrize("tau", [2.0, 5.0, 8.0])
def test_valve_lag_only_widens_the_accepted_gap(tau):
    day = _ramp_day(tau)
    wide = prescribed_inputs(day, inlet_tau_s=tau)["coolant_heat_draw_W"] > 0
    narrow = prescribed_inputs(day, inlet_tau_s=0.0)["coolant_heat_draw_W"] > 0
    assert np.all(wide | ~narrow)  # every sample open without the lag stays open


def test_valve_opening_from_the_hotter_heater_loop_is_counted_from_its_first_samples():
    # the electric-heater loop at 70 degC feeds the core until sample 40, then the valve
    # opens to the 60 degC engine coolant: the 5 s inlet thermocouple takes ~8 s to come
    # within the 2 K tolerance, and every second of it is open-valve draw (~3.4 kW on the
    # demo's -10 degC drive, 27 kJ the coolant fit missed and made up with a lower
    # k_heater_loss: 0.088 against the truth's 0.15)
    n, t_open, tau = 120, 40, 5.0
    t = np.arange(n, dtype=float)
    cool = np.full(n, 60.0)
    inlet_true = np.where(t < t_open, 70.0, cool)
    noise = np.random.default_rng(0).normal(0.0, 0.1, n)  # the 0.01 degC probe's noise
    day = pd.DataFrame({
        "time_s": t, "ambient_temp_degC": np.full(n, -10.0), "coolant_temp_degC": cool,
        "heater_core_inlet_temp_degC": sensor_lag(inlet_true, 1.0, tau) + noise,
        "supply_air_temp_degC": np.full(n, 35.0), "cabin_air_temp_degC": np.full(n, 20.0),
        "blower_pct": np.full(n, 60.0), "engine_speed_rpm": np.full(n, 3000.0),
        "fuel_rate_kg_s": np.full(n, 4e-3), "vehicle_speed_m_s": np.full(n, 10.0),
    })
    open_ = prescribed_inputs(day, inlet_tau_s=tau)["coolant_heat_draw_W"] > 0
    assert not open_[:t_open].any()  # the loop 10 K above the coolant: closed
    assert open_[t_open + 2:].all()  # the de-lagged reading meets the coolant at once
    # the probe's reading alone (no de-lagging) reaches the coolant only after ~8 s
    raw = np.abs(day["heater_core_inlet_temp_degC"].to_numpy() - cool) < 2.0
    assert not raw[t_open:t_open + 7].any()
