"""Sky radiation that follows the cloud cover the logged GHI implies (issue 17, item 5).

The pure functions of :mod:`thermid.sim.solar` on values; the testbench truth's sky under
its cloud factor; the model's estimate of it from the logged GHI; and the cabin fit on
overcast outdoor days: with ``outdoor_sky_temp="cloud"`` the exterior conductance UA_ew is
inside its bounds and its interval covers the truth, with ``"swinbank"`` (always clear)
it sits at its lower bound and the result's warnings say why.
"""

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from _fleets import build_testbench_lake

from thermid.errors import ConfigError, DataQualityWarning
from thermid.ident.cabin import CABIN_PARAMETERS, ThermalMassFitter, fit_cabin
from thermid.ident.days import load_day
from thermid.ident.sim_problem import day_inputs
from thermid.sim.solar import (
    UNKNOWN_CLOUD_NOTE,
    carry_through_night,
    clear_sky_emissivity_swinbank,
    clear_sky_ghi,
    clearsky_index_daylight,
    clearsky_index_kasten_czeplak,
    cloud_fraction_crawford_duchon,
    cloud_fraction_from_clearsky_index,
    cloud_fraction_from_ghi,
    cloud_fraction_kasten_czeplak,
    cloudy_sky_emissivity,
    cloudy_sky_temperature_degC,
    sky_temperature_degC,
    sky_temperature_from_emissivity_degC,
    sky_temperature_with_cloud_degC,
    smooth_in_time,
)
from thermid.testbench.scenarios import SITES

KRC = SITES["krc"]
CLOUD_FACTOR = 0.3
"""Overcast: GHI 30 % of clear sky (cloud fraction 0.7 by Crawford & Duchon)."""


# ----------------------------------------------------------------------------- pure functions
def test_kasten_czeplak_inverse_on_values():
    # 1 - 0.75 N^3.4: N = 0.5 -> 0.9285; inverse gives 0.5 back
    assert clearsky_index_kasten_czeplak(0.5) == pytest.approx(1.0 - 0.75 * 0.5**3.4, abs=1e-12)
    np.testing.assert_allclose(cloud_fraction_kasten_czeplak(clearsky_index_kasten_czeplak(
        np.array([0.0, 0.2, 0.5, 0.9, 1.0]))), [0.0, 0.2, 0.5, 0.9, 1.0], atol=1e-12)
    # clear or enhanced -> 0, below 0.25 -> overcast, NaN stays unknown
    np.testing.assert_allclose(cloud_fraction_kasten_czeplak(np.array([1.3, 1.0, 0.25, 0.05])),
                               [0.0, 0.0, 1.0, 1.0], atol=1e-12)
    assert np.isnan(cloud_fraction_kasten_czeplak(np.nan))
    assert float(cloud_fraction_kasten_czeplak(CLOUD_FACTOR)) == pytest.approx(
        (0.7 / 0.75) ** (1 / 3.4), rel=1e-12)
    # Crawford & Duchon: clf = 1 - s, linear, clipped; the default
    np.testing.assert_allclose(cloud_fraction_crawford_duchon(np.array([1.2, 1.0, 0.3, -0.1])),
                               [0.0, 0.0, 0.7, 1.0], atol=1e-12)
    np.testing.assert_allclose(cloud_fraction_from_clearsky_index(0.3), 0.7, atol=1e-12)
    with pytest.raises(ConfigError, match="cloud fraction method must be one of"):
        cloud_fraction_from_clearsky_index(0.3, "okta")


def test_crawford_duchon_emissivity_and_sky_temperature():
    amb = np.array([-10.0, 5.0, 30.0])
    eps_clr = clear_sky_emissivity_swinbank(amb)
    np.testing.assert_allclose(eps_clr, 0.0552**4 * (amb + 273.15) ** 2, rtol=1e-12)
    # clear sky reproduces Swinbank, overcast the air temperature
    np.testing.assert_allclose(sky_temperature_with_cloud_degC(amb, 0.0), sky_temperature_degC(amb),
                               atol=1e-9)
    np.testing.assert_allclose(sky_temperature_with_cloud_degC(amb, 1.0), amb, atol=1e-9)
    # half cloud: eps = 0.5 + 0.5 eps_clr, T_sky = eps^0.25 T_a
    eps = cloudy_sky_emissivity(eps_clr, 0.5)
    np.testing.assert_allclose(eps, 0.5 + 0.5 * eps_clr, rtol=1e-12)
    np.testing.assert_allclose(sky_temperature_from_emissivity_degC(amb, eps),
                               eps**0.25 * (amb + 273.15) - 273.15, atol=1e-9)
    # at 5 degC: clear sky -17.1 degC; the overcast test day's sky (clf 0.7) 6.1 K below the air
    assert float(sky_temperature_degC(5.0)) == pytest.approx(-17.08, abs=0.01)
    eps = 0.7 + 0.3 * 0.0552**4 * 278.15**2
    assert float(sky_temperature_with_cloud_degC(5.0, cloud_fraction_from_clearsky_index(
        CLOUD_FACTOR))) == pytest.approx(eps**0.25 * 278.15 - 273.15, abs=1e-9)
    assert eps**0.25 * 278.15 - 273.15 == pytest.approx(-1.07, abs=0.01)


def test_carry_through_night_interpolates_and_holds():
    t = np.arange(6.0) * 3600.0
    v = np.array([np.nan, 0.2, np.nan, np.nan, 0.8, np.nan])
    np.testing.assert_allclose(carry_through_night(t, v), [0.2, 0.2, 0.4, 0.6, 0.8, 0.8], atol=1e-12)
    assert np.isnan(carry_through_night(t, np.full(6, np.nan))).all()


def test_smooth_in_time_averages_finite_neighbours():
    t = np.arange(7.0) * 600.0
    v = np.array([1.0, np.nan, 0.97, 1.03, 1.0, np.nan, np.nan])
    # 30 min window: +-15 min, i.e. the sample and its neighbours 600 s away
    np.testing.assert_allclose(smooth_in_time(t, v, 1800.0),
                               [1.0, np.nan, 1.0, 1.0, 1.015, np.nan, np.nan], atol=1e-12)
    # noise of 1 % around a clear sky reads as clear once averaged; Kasten & Czeplak's
    # steep inverse would read it as broken cloud (why Crawford & Duchon is the default)
    rng = np.random.default_rng(0)
    kc = smooth_in_time(np.arange(3600.0), 1.0 + 0.01 * rng.standard_normal(3600), 1800.0)
    assert np.max(cloud_fraction_crawford_duchon(kc)) < 0.001
    assert np.mean(cloud_fraction_kasten_czeplak(kc)) > 0.05


def test_clearsky_index_only_with_the_sun_up():
    ghi = np.array([0.0, 5.0, 300.0, 900.0, np.nan])
    clear = np.array([0.0, 20.0, 600.0, 800.0, 800.0])
    el = np.array([-5.0, 3.0, 30.0, 50.0, 50.0])
    kc = clearsky_index_daylight(ghi, clear, el)
    assert np.isnan(kc[[0, 1, 4]]).all()
    np.testing.assert_allclose(kc[2:4], [0.5, 900.0 / 800.0], rtol=1e-12)


def test_cloud_fraction_from_ghi_recovers_a_known_cloud_cover():
    t = pd.date_range("2026-04-11 16:00", periods=48 * 6, freq="10min", tz="UTC")
    lat, lon, alt = KRC["latitude_deg"], KRC["longitude_deg"], KRC["altitude_m"]
    clear = clear_sky_ghi(t, lat, lon, alt)
    # day and night (carried): the cloud fraction the GHI was made with, by either method
    np.testing.assert_allclose(cloud_fraction_from_ghi(t, clear * 0.4, lat, lon, alt), 0.6,
                               atol=1e-9)
    np.testing.assert_allclose(cloud_fraction_from_ghi(
        t, clear * clearsky_index_kasten_czeplak(0.6), lat, lon, alt, method="kasten_czeplak"),
        0.6, atol=1e-9)


def test_unknown_cloud_cover_keeps_clear_sky_and_names_UA_ew():
    amb = np.full(10, 5.0)
    with pytest.warns(DataQualityWarning, match=r"V01/d: no GHI logged; sky assumed clear .*UA_ew"):
        sky = cloudy_sky_temperature_degC(amb, None, None, None, where="V01/d")
    np.testing.assert_allclose(sky, sky_temperature_degC(amb))
    night = pd.date_range("2026-04-12 04:00", periods=10, freq="10min", tz="UTC")  # 00:00 local
    with pytest.warns(DataQualityWarning, match="night-only day"):
        sky = cloudy_sky_temperature_degC(amb, np.zeros(10), night, KRC, where="V01/n")
    np.testing.assert_allclose(sky, sky_temperature_degC(amb))


# ----------------------------------------------------------------------------- testbench + fit
@pytest.fixture(scope="module")
def overcast(shared_fleet):
    """Two overcast 14 h soaks (noon to 02:00) at KRC with the sun in the truth."""
    entry, meta = shared_fleet("sky_overcast_soak", build_testbench_lake, days=[
        [s, {"scenario": "solar_soak", "effects": ["solar_glass", "solar_shell"], "seed": s,
             "vehicle": "V01", "date": f"2026-04-1{s}", "hours": 14.0, "start_hour": 12,
             "cloud_factor": CLOUD_FACTOR}] for s in (1, 2)])
    keys = [k for _, ks in meta["groups"] for k in ks]
    v, t = keys[0].split("/")
    truth = json.loads((entry / "raw" / "_truth" / v / f"{t}.json").read_text())
    return entry / "lake", keys, truth["model"]["parameters"], truth


def test_truth_sky_follows_the_cloud_factor_and_the_model_estimates_it(overcast):
    lake, keys, _, _ = overcast
    frame, rep = load_day(lake, *keys[0].split("/"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)  # GHI gaps of the logger
        _, _, cloud = day_inputs(frame, rep, sky_temp="cloud")
        _, _, clear = day_inputs(frame, rep, sky_temp="swinbank")
    amb = cloud["ambient_temp_degC"]
    truth_sky = sky_temperature_with_cloud_degC(amb, cloud_fraction_from_clearsky_index(CLOUD_FACTOR))
    # estimated from the logged GHI (1 % noise), day and night: within 0.3 K of the truth's
    assert np.max(np.abs(cloud["sky_temp_degC"] - truth_sky)) < 0.3
    # the clear sky the old model assumed is 10-20 K colder
    gap = truth_sky - clear["sky_temp_degC"]
    assert 10.0 < gap.min() and gap.max() < 20.0


def _fit(lake, keys, params, sky):
    fixed = {k: params[k] for k in CABIN_PARAMETERS if k in params}
    fixed["tau_sensor_s"] = 20.0  # the EasyLog probes' lag, as logged in the truth
    fitter = ThermalMassFitter(free=("C_i", "C_m", "C_w", "UA_ew"), sensor_lag=True,
                               fixed_values=fixed, outdoor_sky_temp=sky)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_cabin(lake, keys, fitter=fitter, validate=False)


def test_overcast_UA_ew_is_identified_with_the_cloudy_sky(overcast):
    lake, keys, params, _ = overcast
    res = _fit(lake, keys, params, "cloud")
    ua = res["UA_ew"]
    assert res.identifiability["UA_ew"]["status"] == "ok"
    assert ua.ci95[0] <= params["UA_ew"] <= ua.ci95[1]
    assert ua.value == pytest.approx(params["UA_ew"], rel=0.01)
    assert res.settings["cabin"]["outdoor_sky_temp"] == "cloud"
    assert not [w for w in res.warnings if UNKNOWN_CLOUD_NOTE in w]


def test_clear_sky_option_puts_UA_ew_at_its_bound_and_says_why(overcast):
    lake, keys, params, _ = overcast
    res = _fit(lake, keys, params, "swinbank")
    idf = res.identifiability["UA_ew"]
    assert idf["status"] == "at_bound" and idf["side"] == "lower"
    notes = [w for w in res.warnings if UNKNOWN_CLOUD_NOTE in w]
    assert len(notes) == len(keys)
    assert all("UA_ew absorbs" in n and "sky_temp='swinbank'" in n for n in notes)
    assert res.settings["cabin"]["outdoor_sky_temp"] == "swinbank"
