"""Heater-core effectiveness and UA (§3.6) on synthetic data with known UA."""

import numpy as np
import pandas as pd
import pytest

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
        res = fit_heater_core_from_frame(df, curve, M_COOL)  # noise-free: no interval
    assert res.ua.value == pytest.approx(UA, rel=1e-4)
    assert res.ua.stderr is None and res.ua.ci95 is None


def test_regulated_samples_are_left_out():
    """Only samples with the blend door open (cabin well below set-point) carry the core's
    capacity; regulated samples (lower supply temperature) would bias UA low (§3.6)."""
    import pandas as pd

    from thermid.ident.heater_core_fit import fit_heater_core_from_frame
    from thermid.ident.sim_problem import _inlet_air_temp
    from thermid.sim.blower import default_blower_curve
    from thermid.sim.heater_core import heater_core

    n = 2000
    rng = np.random.default_rng(5)
    cabin = np.linspace(-5.0, 22.0, n)
    amb = np.full(n, -8.0)
    t_in = _inlet_air_temp(amb, cabin)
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
    good = fit_heater_core_from_frame(df, curve, 0.12)
    assert good.ua.value == pytest.approx(260.0, rel=0.02)
    assert int(good.used.sum()) < int((~regulated).sum()) + 1
    biased = fit_heater_core_from_frame(df.drop(columns=["setpoint_degC"]), curve, 0.12)
    assert biased.ua.value < 0.9 * 260.0
