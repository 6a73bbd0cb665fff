"""Readers on real third-party files (../shared/realdata) and on small synthetic files."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
from _daybuilder import write_flowbench, write_toa5

from thermid.errors import ReaderError
from thermid.pipelines.readers.anl import read_anl
from thermid.pipelines.readers.easylog import read_easylog
from thermid.pipelines.readers.flowbench import read_flowbench
from thermid.pipelines.readers.mapped import read_mapped
from thermid.pipelines.readers.registry import read_any, reader_for
from thermid.pipelines.readers.toa5 import read_toa5, weather_channels
from thermid.pipelines.units import convert

REAL = Path(__file__).resolve().parents[2] / "shared" / "realdata"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason=f"real data folder {REAL} absent "
                                "(fresh clone): real-file reader tests skipped")


@needs_real
def test_easylog_real_cp1252_export():
    p = REAL / "easylog" / "sumsarizer_lascar_EL-USB-TC_yyyymmdd_hhmmss.txt"
    df, meta = read_easylog(p, tz="America/Detroit")
    assert len(df) == 476 and meta["n_rows"] == 476
    assert df["temperature_degC"].iloc[0] == 34.5  # the first sample (ragged row) is kept
    assert df["time_local"].iloc[0] == pd.Timestamp("2017-10-26 08:35:29")
    assert df["time_utc"].iloc[0] == pd.Timestamp("2017-10-26 12:35:29", tz="UTC")  # EDT
    assert meta["serial"] == "040008941" and meta["logger"] == "RSUM_02"
    assert meta["encoding"] == "cp1252" and meta["time_label"] == "instant"
    assert df["index"].tolist()[:3] == [1, 2, 3]


@needs_real
def test_easylog_real_rh_logger_with_damaged_degree_sign():
    p = REAL / "easylog" / "grottocenter_rh-degC_ArmenaAIR_EL-USB-2_excerpt_as_retrieved.txt"
    df, meta = read_easylog(p)
    assert len(df) == 24 and "time_utc" not in df
    assert df[["temperature_degC", "humidity_pct", "dew_point_degC"]].iloc[0].tolist() == \
        [19.0, 38.5, 4.6]
    assert meta["serial"] == "010232498"


def test_easylog_utf16_index_variant_and_fahrenheit(tmp_path):
    text = "Cabin IP\r\nIndex, Timestamp, Thermocouple(°F)\r\n" + "".join(
        f"{i}, 2026-01-15 10:00:{i:02d}, {32 + 1.8 * i:.1f}\r\n" for i in range(1, 6))
    p = tmp_path / "ip.csv"
    p.write_bytes(text.encode("utf-16"))
    df, meta = read_easylog(p, tz="UTC")
    assert meta["logger"] == "Cabin IP" and meta["converted_from"] == "degF"
    np.testing.assert_allclose(df["temperature_degC"], [1, 2, 3, 4, 5], atol=1e-9)
    assert meta["encoding"] == "utf-16"


@needs_real
def test_toa5_real_files():
    df, meta = read_toa5(REAL / "toa5" / "csdf_Station_Daily.dat", tz="UTC")
    assert meta["time_label"] == "end" and meta["table"] == "Daily"
    assert meta["units"]["SlrkW_Max"] == "kW/m^2" and meta["processing"]["AirT_Max"] == "Max"
    assert len(df) == 57 and df.select_dtypes("number").isna().sum().sum() == 1  # one "NAN"
    assert meta["interval_s"] == 86400.0
    h, hm = read_toa5(REAL / "toa5" / "pytoa5_TestLogger_Hourly_1.dat",
                      columns=["AirT_C(42)", "RelHumid_Avg(3)"])
    assert h["AirT_C(42)"].iloc[0] == 26.29 and hm["units"]["RelHumid_Avg(3)"] == "%"
    with pytest.raises(ReaderError, match=r"line 2.*'GHI_Avg' is missing"):
        read_toa5(REAL / "toa5" / "pytoa5_TestLogger_Daily_1.dat", columns=["GHI_Avg"])


def test_toa5_weather_channels_and_missing_column(tmp_path):
    t = pd.date_range("2026-01-15 10:01", periods=5, freq="1min")
    p = write_toa5(tmp_path / "wx.dat", t, np.full(5, 500.0), np.full(5, -3.0),
                   np.array([0.5, np.nan, 0.5, 0.5, 0.5]))
    df, meta = read_toa5(p, tz="America/Detroit")
    w = weather_channels(df, meta, p)
    assert w["ghi_W_m2"].tolist() == [500.0] * 5 and np.isnan(w["albedo_frac"].iloc[1])
    assert w["time_utc"].iloc[0] == pd.Timestamp("2026-01-15 15:01", tz="UTC")
    with pytest.raises(ReaderError, match="ghi_W_m2"):
        weather_channels(df.drop(columns="GHI_Avg"), meta, p)


@needs_real
def test_anl_d3_through_mapping():
    df, meta = read_anl(REAL / "anl_dyno" / "61811011 Test Data.txt")
    assert list(df.columns) == ["time_s", "vehicle_speed_m_s", "fuel_rate_kg_s"]
    assert len(df) == 3378 and meta["mapping"] == "anl_d3"
    raw = pd.read_csv(REAL / "anl_dyno" / "61811011 Test Data.txt")
    np.testing.assert_allclose(df["vehicle_speed_m_s"], raw["Dyno_Spd[mph]"] * 0.44704)
    np.testing.assert_allclose(df["fuel_rate_kg_s"],
                               raw["Eng_FuelFlow_Direct_DI[ccps]"] * 1e-6 * 745.0)


MAPPING = {
    "name": "test", "time": {"column": "t_ms", "unit": "ms", "origin": "2026-01-15T15:00:00"},
    "columns": {
        "spd": {"channel": "vehicle_speed_m_s", "unit": "km/h"},
        "cab": {"channel": "cabin_ip_temp_degC", "unit": "degF"},
        "htr": {"channel": "heater_power_W", "unit": "kW"},
    },
}


def _table():
    return pd.DataFrame({"t_ms": [0.0, 1000.0, 2000.0], "spd": [36.0, 72.0, 0.0],
                         "cab": [32.0, 50.0, 212.0], "htr": [1.0, 2.5, 0.0]})


def _check(df):
    np.testing.assert_allclose(df["time_s"], [0, 1, 2])
    np.testing.assert_allclose(df["vehicle_speed_m_s"], [10, 20, 0])
    np.testing.assert_allclose(df["cabin_ip_temp_degC"], [0, 10, 100])
    np.testing.assert_allclose(df["heater_power_W"], [1000, 2500, 0])
    assert df["time_utc"].iloc[1] == pd.Timestamp("2026-01-15 15:00:01", tz="UTC")


def test_mapped_csv_parquet_mat_v5_and_v73(tmp_path):
    t = _table()
    t.to_csv(tmp_path / "a.csv", sep="\t", index=False)
    t.to_parquet(tmp_path / "a.parquet")
    scipy.io.savemat(tmp_path / "a5.mat", {c: t[c].to_numpy() for c in t})
    with h5py.File(tmp_path / "a73.mat", "w") as f:  # v7.3 is HDF5, vectors stored 1 x N
        for c in t:
            f[c] = t[c].to_numpy()[None, :]
    for name in ("a.csv", "a.parquet", "a5.mat", "a73.mat"):
        df, meta = read_mapped(tmp_path / name, MAPPING)
        _check(df)
        assert meta["source_units"]["spd"] == "km/h"
    with pytest.raises(ReaderError, match=r"'htr'.*missing"):
        read_mapped(_drop(tmp_path, t, "htr"), MAPPING)


def _drop(tmp_path, t, col):
    p = tmp_path / "drop.csv"
    t.drop(columns=col).to_csv(p, index=False)
    return p


def test_units_table():
    assert convert([212.0], "°F")[0] == pytest.approx(100.0)
    assert convert([1.0], "kW/m^2", to="W/m2")[0] == 1000.0
    assert convert([50.0], "%", to="%")[0] == 50.0
    from thermid.errors import ConfigError

    with pytest.raises(ConfigError, match="density"):
        convert([1.0], "ccps")
    with pytest.raises(ConfigError, match="unknown unit"):
        convert([1.0], "furlong")


def test_flowbench_reader(tmp_path):
    p = write_flowbench(tmp_path / "flowbench" / "plate.csv")
    df, meta = read_flowbench(p)
    assert meta["comments"]["orifice_bore_m"] == 0.05 and meta["comments"]["beta"] == 0.5
    assert df["vent_mode"].tolist() == [0, 1, 0, 1, 0, 1]
    assert df["fan_setting"].dtype == np.int64 and len(df) == 6
    bad = p.read_text().replace("defrost", "floor", 1)
    p.write_text(bad)
    with pytest.raises(ReaderError, match=r"line 6.*'floor' is not a vent mode"):
        read_flowbench(p)
    df, meta = read_flowbench(p, lenient=True)
    assert len(df) == 5 and meta["skipped"][0]["place"] == "line 6"


def test_registry_by_folder_suffix_and_content(tmp_path):
    fb = write_flowbench(tmp_path / "flowbench" / "x.csv")
    assert reader_for(fb).name == "flowbench"
    wx = write_toa5(tmp_path / "misc" / "w.dat", pd.date_range("2026-01-15", periods=2,
                    freq="1min"), [1.0, 2.0], [3.0, 4.0])
    assert reader_for(wx).name == "toa5"  # by content, outside weather/
    df, _ = read_any(wx)
    assert len(df) == 2
    odd = tmp_path / "misc" / "x.xyz"
    odd.write_text("hello")
    with pytest.raises(ReaderError, match=r"no reader.*tried: can"):
        read_any(odd)
