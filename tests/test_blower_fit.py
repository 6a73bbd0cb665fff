"""Blower curve from synthetic flow-bench readings (known curve -> manometer -> fit)."""

import json

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from thermid.errors import ConfigError
from thermid.ident.blower_fit import (
    DEFAULT_BORE_M,
    DEFAULT_PIPE_M,
    blower_curve_from_json,
    fit_blower_curve,
)
from thermid.ident.orifice import air_density_ideal_gas, orifice_mass_flow
from thermid.sim.blower import default_blower_curve

OIL = 826.0


def _reading_mm(q_m3_s, temp=20.0, baro=101325.0):
    """Manometer reading [mm of oil] that gives volume flow q (inverse of the solver)."""
    rho = float(air_density_ideal_gas(temp, baro))

    def f(h):
        qm, _, _ = orifice_mass_flow(h, DEFAULT_BORE_M, DEFAULT_PIPE_M, rho, None, baro,
                                     temp_degC=temp, dp_unit="mm_oil", oil_density_kg_m3=OIL)
        return float(qm) / rho - q_m3_s

    return brentq(f, 1e-9, 2000.0, xtol=1e-12)


def _bench(noise_mm=0.3, repeats=3, seed=0):
    truth = default_blower_curve()
    rng = np.random.default_rng(seed)
    rows = []
    for key, flows in truth.flows_m3_s.items():
        mode, eng = key.split("/")
        for s, q in zip(truth.fan_settings[1:], flows[1:], strict=True):
            h = _reading_mm(q)
            for r in range(repeats):
                rows.append({"fan_setting": s, "vent_mode": mode, "engine_on": eng == "engine_on",
                             "dp_mm_oil": h + rng.normal(0, noise_mm), "air_temp_degC": 20.0,
                             "baro_Pa": 101325.0, "repeat": r})
    return truth, pd.DataFrame(rows)


def test_recovers_known_curve_with_uncertainty():
    truth, df = _bench()
    res = fit_blower_curve(df, oil_density_kg_m3=OIL)
    assert res.curve.fan_settings == truth.fan_settings
    for key, flows in truth.flows_m3_s.items():
        got = np.array(res.curve.flows_m3_s[key])
        assert got[0] == 0.0
        assert np.all(np.diff(got) >= 0)
        mode, eng = key.split("/")
        pts = res.points[(res.points["vent_mode"] == mode)
                         & (res.points["engine_on"] == (eng == "engine_on"))
                         & (res.points["n_repeats"] == 3)].sort_values("fan_setting")
        err = np.abs(pts["volume_flow_m3_s"].to_numpy() - np.array(flows[1:]))
        assert np.all(err < 4 * pts["stderr_m3_s"].to_numpy() + 1e-5), key
        np.testing.assert_allclose(got[3:], flows[3:], rtol=0.02)
    pts = res.points[res.points["n_repeats"] == 3]
    assert np.all(pts["stderr_m3_s"] > 0)
    # scatter propagated through q ~ sqrt(h): u(q)/q ~ 0.5 u(h)/h, check the order
    for r in pts.itertuples():
        h = _reading_mm(r.volume_flow_m3_s)
        expect = 0.5 * 0.3 / np.sqrt(3) / h * r.volume_flow_m3_s
        assert 0.1 * expect < r.stderr_m3_s < 5 * expect
    assert "setting 0 added" in " ".join(res.notes)
    assert "[[Blower characterisation]]" in res.report()


def test_monotone_fix_and_single_reading():
    truth, df = _bench(repeats=1, noise_mm=0.0)
    sel = (df["vent_mode"] == "face") & (~df["engine_on"]) & (df["fan_setting"] == 5.0)
    df.loc[sel, "dp_mm_oil"] = df.loc[(df["vent_mode"] == "face") & (~df["engine_on"])
                                      & (df["fan_setting"] == 3.0), "dp_mm_oil"].values * 0.8
    res = fit_blower_curve(df, oil_density_kg_m3=OIL)
    face = np.array(res.curve.flows_m3_s["face/engine_off"])
    assert np.all(np.diff(face) >= 0)
    adj = res.points[(res.points["vent_mode"] == "face") & (~res.points["engine_on"])]
    assert adj["adjusted"].any()
    assert res.points["stderr_m3_s"].isna().all()
    assert "no uncertainty" in " ".join(res.notes) and "non-decreasing" in " ".join(res.notes)


def test_json_deterministic(tmp_path):
    _, df = _bench()
    a = fit_blower_curve(df, oil_density_kg_m3=OIL).to_json(tmp_path / "a.json").read_bytes()
    b = fit_blower_curve(df, oil_density_kg_m3=OIL).to_json(tmp_path / "b.json").read_bytes()
    assert a == b
    d = json.loads(a)
    assert d["schema_version"] == 1 and d["kind"] == "thermid.blower_fit"
    curve = blower_curve_from_json(tmp_path / "a.json")
    assert curve.volume_flow_m3_s(8.0) > curve.volume_flow_m3_s(1.0) > 0


def test_pa_column_and_errors():
    df = pd.DataFrame({"fan_setting": [1, 2], "vent_mode": [0, 0], "engine_on": [0, 0],
                       "dp_Pa": [20.0, 80.0]})
    res = fit_blower_curve(df)
    assert res.curve.flows_m3_s["face/engine_off"][2] == pytest.approx(
        2 * res.curve.flows_m3_s["face/engine_off"][1], rel=0.05)
    with pytest.raises(ConfigError, match="dp_Pa"):
        fit_blower_curve(df.drop(columns="dp_Pa"))
