"""The solar inputs of a cabin fit use the fitted car's surfaces (its vehicle file), and the
fit records them by value so that a rebuilt model sees the same sun."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from thermid.ident.cabin import ThermalMassFitter, geometry_from_settings, geometry_settings
from thermid.ident.model_file import cabin_fitter_keywords
from thermid.sim.geometry import geometry_of, vehicle_geometry
from thermid.vehicles.spec import load_vehicle

SITE = {"latitude_deg": 42.3, "longitude_deg": -83.0, "altitude_m": 190.0}


def _sunny_day(n: int = 1800) -> tuple[pd.DataFrame, dict]:
    t = np.arange(n, dtype=float)
    frame = pd.DataFrame({
        "time_s": t,
        "time_utc": pd.date_range("2026-06-20 16:00", periods=n, freq="1s", tz="UTC"),
        "ambient_temp_degC": np.full(n, 25.0), "cabin_air_temp_degC": 25.0 + t / 600.0,
        "ghi_W_m2": np.full(n, 800.0)})
    return frame, {"vehicle_id": "E01", "test_day": "sun", "site": SITE, "heading_deg": 90.0}


def test_solar_inputs_follow_the_vehicle_surfaces():
    frame, m = _sunny_day()
    bev = geometry_of(load_vehicle("bev_compact"))
    volt = vehicle_geometry("volt_gen2")
    assert bev != volt
    a = ThermalMassFitter(sky_temp="swinbank").make_problem(frame, m)
    b = ThermalMassFitter(sky_temp="swinbank", geometry=bev).make_problem(frame, m)
    ga, gb = a.inputs["solar_glass_W"], b.inputs["solar_glass_W"]
    assert ga.min() > 100.0 and gb.min() > 100.0
    # the same sun on other glass: the irradiance-area sums differ, and the default is the Volt's
    assert not np.allclose(ga, gb, rtol=1e-3)
    c = ThermalMassFitter(sky_temp="swinbank", geometry=volt).make_problem(frame, m)
    np.testing.assert_array_equal(c.inputs["solar_glass_W"], ga)


def test_geometry_recorded_by_value_and_read_back():
    bev = geometry_of(load_vehicle("bev_compact"))
    kw = cabin_fitter_keywords(None, vehicle="bev_compact")
    assert kw["geometry"] == bev  # `thermid fit cabin --vehicle` passes the car's surfaces
    f = ThermalMassFitter(**kw)
    cab = f.settings()
    assert geometry_from_settings(cab) == bev
    assert cab["geometry"] == geometry_settings(bev)
    assert "geometry" not in ThermalMassFitter().settings()  # other fits keep their bytes
    assert geometry_from_settings({}) is None
    assert sum(s["area_m2"] for s in cab["geometry"]["surfaces"] if s["glass"]) == pytest.approx(
        bev.glass_area_m2)
