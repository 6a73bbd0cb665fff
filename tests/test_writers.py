"""Testbench sensor models and raw-file writers: determinism, readability, fidelity."""

from __future__ import annotations

import filecmp
import re
from datetime import datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import can
import numpy as np
import pandas as pd
import pytest
import yaml

from thermid.errors import ConfigError, ManifestError
from thermid.testbench import sensors
from thermid.testbench.writers import encode_raw, write_day, write_truth
from thermid.testbench.writers.manifest import manifest_yaml
from thermid.vehicles import load_channel_map, load_vehicle_dbc

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
START = "2026-01-15T14:00:00Z"  # 09:00 EST
TZ = "America/Detroit"
N_S = 240


# ----------------------------------------------------------------------------- fixtures


def make_truth(n: int = N_S) -> pd.DataFrame:
    t = np.arange(n, dtype=float)
    s = np.sin(2 * np.pi * t / 97.0)
    return pd.DataFrame(
        {
            "time_s": t,
            "ambient_temp_degC": -10.0 + 0.01 * t,
            "can_cabin_air_temp_degC": -5.0 + 0.05 * t,
            "can_solar_W_m2": 200.0 + 50 * s,
            "blower_pct": 40.0 + 20 * s,
            "heater_power_W": 3000.0 + 5.0 * t,
            "compressor_power_W": 0.0 * t,
            "coolant_temp_degC": 20.0 + 0.1 * t,
            "engine_speed_rpm": np.where(t > 60, 1250.0 + 100 * s, 0.0),
            "vehicle_speed_m_s": 10.0 + 3 * s,
            "fuel_rate_kg_s": np.where(t > 60, 0.0021 + 0.0005 * s, 0.0),
            "hv_battery_voltage_V": 360.0 - 0.01 * t,
            "hv_battery_current_A": -20.0 + 40 * s,
            "hv_battery_temp_degC": 5.0 + 0.001 * t,
            "soc_frac": 0.8 - 1e-4 * t,
            "catalyst_temp_degC": 300.0 + t,
            "heater_core_inlet_temp_degC": 30.0 + 0.1 * t,
            "supply_air_temp_degC": 25.0 + 0.05 * t,
            "vent_mode": (t > n / 2).astype(float),
            "cabin_ip_temp_degC": -5.0 + 0.05 * t,
            "cabin_front_head_temp_degC": -5.0 + 0.06 * t,
            "cabin_rear_head_temp_degC": -5.0 + 0.04 * t,
            "cabin_footwell_temp_degC": -5.0 + 0.03 * t,
            "cabin_rear_shelf_temp_degC": -5.0 + 0.05 * t,
            "ghi_W_m2": 300.0 + 10 * s,
            "weather_air_temp_degC": -10.0 + 0.002 * t,
            "albedo_frac": 0.7 + 0 * t,
        }
    )


def make_manifest(test_day: str = "2026-01-15_cold_test") -> dict:
    return {
        "schema_version": 1,
        "vehicle_id": "V01",
        "vehicle_model": "volt_gen2",
        "test_day": test_day,
        "date": "2026-01-15",
        "timezone": TZ,
        "site": {"name": "MTU APS Labs", "latitude_deg": 47.11, "longitude_deg": -88.55, "altitude_m": 200.0},
        "heading_deg": 180.0,
        "occupants": 1,
        "setpoint_degC": 22.0,
        "scenario": "cold soak then heat-up",
        "can_channels": {1: "hs", 2: "sw"},
        "loggers": {
            "EL-IP": "instrument_panel",
            "EL-FH": "front_head",
            "EL-RH": "rear_head",
            "EL-FW": "footwell",
            "EL-RS": "rear_shelf",
        },
        "clock_offsets_s": {},
        "test_heater": [{"start_local": "2026-01-15T09:01:00", "end_local": "2026-01-15T09:03:00", "power_W": 1500.0}],
        "notes": "unit-test day",
    }


FLOWBENCH = pd.DataFrame(
    {
        "fan_setting": [1, 2, 3, 1],
        "vent_mode": ["face", "face", "face", "defrost"],
        "engine_on": [0, 0, 1, 0],
        "dp_Pa": [12.0, 35.0, 80.0, 10.0],
    }
)


@pytest.fixture(scope="module")
def days(tmp_path_factory):
    """Two writes with the same seed, one with another seed, one ideal (noise off)."""
    truth = make_truth()
    out = {}
    for key, seed, cfg in (("a", 7, None), ("b", 7, None), ("c", 8, None), ("ideal", 7, sensors.SensorConfig.ideal())):
        root = tmp_path_factory.mktemp(f"raw_{key}")
        out[key] = write_day(
            root, make_manifest(), truth, seed=seed, sensor_config=cfg, can_format="both",
            flowbench=FLOWBENCH, start_utc=START, truth_meta={"model": {"ua_W_K": 55.0}},
        )
    return out


# ------------------------------------------------- the same code reads real and generated files


def read_easylog(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, encoding="cp1252", dtype={"Serial Number": str})


def read_toa5(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, skiprows=[0, 2, 3], na_values="NAN", parse_dates=["TIMESTAMP"])


def read_can(path: Path, *, data_frames_only: bool = True) -> list[can.Message]:
    reader = can.BLFReader(path) if path.suffix.lower() == ".blf" else can.ASCReader(path)
    with reader:
        return [m for m in reader if not (data_frames_only and m.is_error_frame)]


def _real(sub: str, pattern: str) -> list[Path]:
    folder = REALDATA / sub
    if not folder.is_dir():
        pytest.skip(f"real third-party files not found at {folder} (absent in a fresh clone)")
    return sorted(folder.glob(pattern))


def test_same_reader_real_and_generated_easylog(days):
    files = _real("easylog", "sumsarizer_*.txt") + sorted((days["a"] / "easylog").glob("*.csv"))
    assert len(files) == 6
    for f in files:
        df = read_easylog(f)
        assert list(df.columns[1:]) == ["Time", "Celsius(°C)", "Serial Number"]
        assert df["Serial Number"].notna().sum() == 1 and re.fullmatch(r"\d{9}", df["Serial Number"][0])
        assert pd.to_datetime(df["Time"], format="%Y-%m-%d %H:%M:%S").is_monotonic_increasing
        assert df.iloc[:, 0].tolist() == list(range(1, len(df) + 1))
        raw = f.read_bytes()
        assert b"\r\n" in raw and b"\n" not in raw.replace(b"\r\n", b"") and b"\xb0C" in raw


def test_same_reader_real_and_generated_toa5(days):
    files = _real("toa5", "*.dat") + sorted((days["a"] / "weather").glob("*.dat"))
    assert len(files) == 4
    for f in files:
        df = read_toa5(f)
        assert df.columns[:2].tolist() == ["TIMESTAMP", "RECORD"]
        assert pd.api.types.is_datetime64_any_dtype(df["TIMESTAMP"])
        assert df["RECORD"].diff().dropna().eq(1).all()
        header = f.read_text().splitlines()[0]
        assert header.startswith('"TOA5",')
    nan_file = REALDATA / "toa5" / "csdf_Station_Daily.dat"
    assert read_toa5(nan_file).isna().any().any()  # "NAN" is parsed as missing


def test_same_reader_real_and_generated_can(days):
    files = _real("can_logs/vector_asc_blf", "*") + sorted((days["a"] / "can").glob("*"))
    files = [f for f in files if f.suffix.lower() in (".asc", ".blf")]
    generated = 0
    for f in files:
        msgs = read_can(f, data_frames_only=False)
        assert msgs, f
        if f.parent.name == "can":
            generated += 1
            assert {m.channel for m in msgs} == {0, 1}
            assert all(m.is_extended_id == (m.channel == 1) for m in msgs)
    assert generated == 2


# ---------------------------------------------------------------------------- determinism


def test_same_seed_byte_identical(days):
    a, b = days["a"], days["b"]
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    suffixes = {p.suffix for p in files}
    assert {".blf", ".asc", ".csv", ".dat", ".yaml"} <= suffixes
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        assert filecmp.cmp(a / rel, b / rel, shallow=False), rel
    ta = a.parents[1] / "_truth" / "V01" / f"{a.name}.json"
    tb = b.parents[1] / "_truth" / "V01" / f"{b.name}.json"
    assert ta.read_bytes() == tb.read_bytes()


def test_other_seed_differs(days):
    a, c = days["a"], days["c"]
    name = "can/V01_2026-01-15_cold_test.blf"
    assert (a / name).read_bytes() != (c / name).read_bytes()
    assert (a / "easylog/EL-IP.csv").read_bytes() != (c / "easylog/EL-IP.csv").read_bytes()


def test_blf_header_pinned_to_data(days):
    msgs = read_can(days["a"] / "can/V01_2026-01-15_cold_test.blf")
    with can.BLFReader(days["a"] / "can/V01_2026-01-15_cold_test.blf") as r:
        start = r.start_timestamp
    assert start == pd.Timestamp(START).timestamp()
    assert msgs[0].timestamp >= start and msgs[-1].timestamp <= start + N_S


def test_asc_header_is_day_start_local(days):
    text = (days["a"] / "can/V01_2026-01-15_cold_test.asc").read_text()
    first = text.splitlines()[0]
    assert first == "date Thu Jan 15 09:00:00.000 2026"
    assert "Begin Triggerblock Thu Jan 15 09:00:00.000 2026" in text
    local = datetime(2026, 1, 15, 9, tzinfo=ZoneInfo(TZ))
    assert local.timestamp() == pd.Timestamp(START).timestamp()
    blf = read_can(days["a"] / "can/V01_2026-01-15_cold_test.blf")
    asc = read_can(days["a"] / "can/V01_2026-01-15_cold_test.asc")
    assert len(blf) == len(asc)
    start = pd.Timestamp(START).timestamp()
    for mb, ma in zip(blf[:500], asc[:500], strict=True):
        assert mb.arbitration_id == ma.arbitration_id and bytes(mb.data) == bytes(ma.data)
        assert mb.channel == ma.channel
        assert mb.timestamp - start == pytest.approx(ma.timestamp, abs=1e-6)


# ------------------------------------------------------------------------ CAN content


def test_vectorised_encoding_equals_cantools():
    rng = np.random.default_rng(0)
    for db in load_vehicle_dbc("volt_gen2").values():
        for msg in db.messages:
            n = 50
            raw = {}
            for sig in msg.signals:
                lo, hi = sensors.dbc_raw_limits(sig)
                raw[sig.name] = rng.integers(lo, hi + 1, size=n)
            mux = [s for s in msg.signals if s.is_multiplexer]
            if mux:
                raw[mux[0].name] = rng.integers(0, 2, size=n)
            packed = encode_raw(msg, raw, n)
            for i in range(n):
                values = {k: int(v[i]) for k, v in raw.items()}
                if mux:
                    m = values[mux[0].name]
                    values = {
                        s.name: values[s.name]
                        for s in msg.signals
                        if not s.multiplexer_ids or m in s.multiplexer_ids
                    }
                expected = msg.encode(values, scaling=False, strict=True)
                assert bytes(packed[i]) == expected, (msg.name, i)


def _decoded(days_key, days) -> pd.DataFrame:
    dbs = load_vehicle_dbc("volt_gen2")
    cmap = load_channel_map("volt_gen2")
    mask = cmap["buses"]["sw"]["id_mask"]
    start = pd.Timestamp(START).timestamp()
    rows = []
    for m in read_can(days[days_key] / "can/V01_2026-01-15_cold_test.blf"):
        bus = "hs" if m.channel == 0 else "sw"
        fid = m.arbitration_id & mask if bus == "sw" else m.arbitration_id
        msg = dbs[bus].get_message_by_frame_id(fid)
        for name, value in msg.decode(bytes(m.data), decode_choices=False).items():
            rows.append((m.timestamp - start, bus, msg.name, name, float(value)))
    return pd.DataFrame(rows, columns=["t_s", "bus", "message", "signal", "value"])


def test_decoded_can_matches_truth_within_one_quantum(days):
    truth = make_truth()
    dec = _decoded("ideal", days)
    dbs = load_vehicle_dbc("volt_gen2")
    cmap = load_channel_map("volt_gen2")
    checked = 0
    for channel, spec in cmap["channels"].items():
        for src in spec["sources"]:
            sel = dec[(dec.bus == src["bus"]) & (dec.message == src["message"]) & (dec.signal == src["signal"])]
            assert len(sel) > 0, (channel, src)
            sig = dbs[src["bus"]].get_message_by_name(src["message"]).get_signal_by_name(src["signal"])
            canonical = sel["value"].to_numpy() * src["scale"] + src["offset"]
            if channel == "vent_mode":
                idx = np.searchsorted(truth.time_s, sel.t_s, side="right") - 1
                expected = truth[channel].to_numpy()[idx]
            else:
                expected = np.interp(sel.t_s, truth.time_s, truth[channel])
            quantum = abs(sig.scale * src["scale"])
            lo, hi = sensors.dbc_raw_limits(sig)
            expected = np.clip(expected, (lo * sig.scale + sig.offset) * src["scale"],
                               (hi * sig.scale + sig.offset) * src["scale"])
            assert np.max(np.abs(canonical - expected)) <= quantum * (1 + 1e-9), (channel, src["bus"])
            checked += 1
    assert checked == 21
    # the nine battery-module temperatures all carry the channel
    temps = dec[(dec.message == "Battery_temp") & dec.signal.str.startswith("Temp_")]
    assert set(temps.signal) == {f"Temp_{c}" for c in "ABCDEFGHI"}


def test_fuel_rolling_count_integrates_fuel_rate(days):
    truth = make_truth()
    dec = _decoded("ideal", days)
    sel = dec[dec.signal == "FlInjRlCt"].sort_values("t_s")
    litres = np.unwrap(sel.value.to_numpy(), period=2.0)
    t = sel.t_s.to_numpy()
    rate = truth.fuel_rate_kg_s.to_numpy()
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]))]) / 0.745
    expected = np.interp(t, truth.time_s, cum)
    assert np.max(np.abs(litres - expected)) < 3.1e-5


def test_single_wire_ids_have_priority_and_source(days):
    cmap = load_channel_map("volt_gen2")
    dbs = load_vehicle_dbc("volt_gen2")
    sw = [m for m in read_can(days["a"] / "can/V01_2026-01-15_cold_test.blf") if m.channel == 1]
    for m in sw[:200]:
        msg = dbs["sw"].get_message_by_frame_id(m.arbitration_id & 0x03FFE000)
        spec = cmap["messages"]["sw"][msg.name]
        assert m.arbitration_id >> 26 == spec["priority"]
        assert m.arbitration_id & 0x1FFF == spec["source"]


def test_soak_day_without_engine_channels(tmp_path):
    truth = make_truth()[["time_s", "ambient_temp_degC", "cabin_ip_temp_degC", "ghi_W_m2"]]
    manifest = make_manifest("2026-01-16_soak")
    day = write_day(tmp_path, manifest, truth, seed=1, start_utc=START)
    names = {m.arbitration_id & 0x03FFE000 for m in read_can(day / "can/V01_2026-01-16_soak.blf")}
    assert names == {load_vehicle_dbc("volt_gen2")["sw"].get_message_by_name("Outside_Air_Temperature_LS").frame_id}
    assert sorted(p.name for p in (day / "easylog").iterdir()) == ["EL-IP.csv"]
    df = read_toa5(next((day / "weather").glob("*.dat")))
    assert df.columns.tolist() == ["TIMESTAMP", "RECORD", "GHI_Avg"]
    assert not (day / "flowbench").exists()


# ------------------------------------------------------------------ EasyLog / TOA5 content


def test_easylog_ideal_values_and_clock(days):
    truth = make_truth()
    df = read_easylog(days["ideal"] / "easylog/EL-FH.csv")
    assert df.columns[0] == "EL-FH"
    t_local = pd.to_datetime(df["Time"]).dt.tz_localize(TZ)
    t_s = (t_local - pd.Timestamp(START)).dt.total_seconds().to_numpy()
    assert np.allclose(np.diff(t_s), 10.0)
    expected = np.round(np.interp(t_s, truth.time_s, truth.cabin_front_head_temp_degC), 1)
    assert np.max(np.abs(df["Celsius(°C)"].to_numpy() - expected)) <= 0.05 + 1e-9


def test_easylog_clock_offset_in_truth(days):
    import json

    a = days["a"]
    rec = json.loads((a.parents[1] / "_truth" / "V01" / f"{a.name}.json").read_text())
    assert rec["model"] == {"ua_W_K": 55.0}
    info = rec["testbench"]["loggers"]["EL-RS"]
    df = read_easylog(a / "easylog/EL-RS.csv")
    first = pd.Timestamp(df["Time"][0]).tz_localize(TZ)
    logger_t0 = (first - pd.Timestamp(START)).total_seconds()
    # first sample at the first whole logger second after the day start
    assert logger_t0 == np.ceil(info["clock_offset_s"] - 1e-9)
    assert df["Serial Number"][0] == info["serial"]


def test_toa5_ideal_interval_end_means(days):
    truth = make_truth()
    df = read_toa5(next((days["ideal"] / "weather").glob("*.dat")))
    assert len(df) == N_S // 60 - 1 or len(df) == N_S // 60
    end_s = (df.TIMESTAMP.dt.tz_localize(TZ) - pd.Timestamp(START)).dt.total_seconds()
    assert end_s.iloc[0] == 60.0
    for end, ghi in zip(end_s, df.GHI_Avg, strict=True):
        win = truth[(truth.time_s > end - 60) & (truth.time_s <= end)]
        assert ghi == pytest.approx(win.ghi_W_m2.mean(), abs=0.006)


def test_flowbench_file(days):
    df = pd.read_csv(days["a"] / "flowbench/orifice_plate.csv", comment="#")
    assert df.columns.tolist() == [
        "fan_setting", "vent_mode", "engine_on", "manometer_dp_Pa", "orifice_bore_m",
        "pipe_diameter_m", "air_temp_degC", "air_pressure_Pa",
    ]
    assert (df.orifice_bore_m == 0.065).all() and (df.pipe_diameter_m == 0.1023).all()
    assert set(df.vent_mode) == {"face", "defrost"}
    ideal = pd.read_csv(days["ideal"] / "flowbench/orifice_plate.csv", comment="#")
    assert np.allclose(ideal.manometer_dp_Pa, np.round(FLOWBENCH.dp_Pa / 2.5) * 2.5)
    head = (days["a"] / "flowbench/orifice_plate.csv").read_text().splitlines()[:5]
    assert "# orifice_bore_m: 0.065" in head and "# pipe_diameter_m: 0.1023" in head


# ----------------------------------------------------------------------------- manifest


def test_manifest_yaml_round_trip(days):
    text = (days["a"] / "testday.yaml").read_text()
    assert 'date: "2026-01-15"' in text
    assert 'test_day: "2026-01-15_cold_test"' in text
    back = yaml.safe_load(text)
    assert back == {**make_manifest()}
    assert isinstance(back["date"], str) and isinstance(back["test_heater"][0]["start_local"], str)
    assert list(back)[:5] == ["schema_version", "vehicle_id", "vehicle_model", "test_day", "date"]
    assert manifest_yaml(make_manifest()) == text


def test_manifest_validates_with_schema_when_available(days):
    mod = pytest.importorskip("thermid.data_schema.manifest", reason="TestDayManifest not written yet")
    mod.TestDayManifest.model_validate(yaml.safe_load((days["a"] / "testday.yaml").read_text()))


def test_write_day_refuses_existing_and_cleans_up(tmp_path):
    truth = make_truth(30)
    write_day(tmp_path, make_manifest(), truth, seed=1, start_utc=START)
    with pytest.raises(ConfigError, match="exists"):
        write_day(tmp_path, make_manifest(), truth, seed=1, start_utc=START)
    write_day(tmp_path, make_manifest(), truth, seed=2, start_utc=START, overwrite=True)
    bad = make_manifest("2026-01-17_bad")
    bad["loggers"] = {"EL-X": "glovebox"}
    with pytest.raises((ConfigError, ManifestError), match="glovebox"):
        write_day(tmp_path, bad, truth, seed=1, start_utc=START)
    assert sorted(p.name for p in (tmp_path / "V01").iterdir()) == ["2026-01-15_cold_test"]
    with pytest.raises(ConfigError, match="start"):
        write_day(tmp_path, make_manifest("x"), truth, seed=1)


def test_write_truth_path(tmp_path):
    p = write_truth(tmp_path, "V02", "day1", {"a": np.float64(1.5), "b": np.arange(3), "c": float("nan")})
    assert p == tmp_path / "_truth" / "V02" / "day1.json"
    assert p.read_text() == '{\n  "a": 1.5,\n  "b": [\n    0,\n    1,\n    2\n  ],\n  "c": null\n}\n'


# ------------------------------------------------------------------------- sensor models


def test_first_order_lag_step():
    u = np.r_[0.0, np.ones(400)]
    y = sensors.first_order_lag(u, 1.0, 20.0)
    assert y[0] == 0.0
    assert y[20] == pytest.approx(1 - np.exp(-1), rel=1e-12)
    assert np.array_equal(sensors.first_order_lag(u, 1.0, 0.0), u)


def test_easylog_noise_meets_accuracy():
    rng = np.random.default_rng(3)
    t = np.arange(20000.0)
    truth = np.full(t.size, 21.0)
    cfg = sensors.SensorConfig()
    y = sensors.easylog_measure(t, t, truth, rng, tau_s=cfg.easylog_tau_s,
                                sigma_degC=cfg.easylog_sigma_degC,
                                resolution_degC=cfg.easylog_resolution_degC)
    err = y - truth
    assert np.mean(np.abs(err) <= sensors.EASYLOG_ACCURACY_DEGC + 1e-9) > 0.95
    assert np.allclose(y * 10, np.round(y * 10))


def test_quantise_and_dbc_quantise():
    assert sensors.quantise(np.array([21.04, 21.06, -0.04]), 0.1).tolist() == [21.0, 21.1, 0.0]
    sig = load_vehicle_dbc("volt_gen2")["sw"].get_message_by_name("Outside_Air_Temperature_LS").get_signal_by_name("OtsAirTmp")
    raw = sensors.dbc_quantise(np.array([-50.0, -40.0, 21.26, 100.0]), sig)
    assert raw.tolist() == [0, 0, 123, 255]
    assert sensors.dbc_physical(raw, sig).tolist() == [-40.0, -40.0, 21.5, 87.5]


def test_can_frame_times_jitter_and_drops():
    rng = np.random.default_rng(5)
    t = sensors.can_frame_times(0.0, 10000.0, 0.1, rng, jitter_frac=0.01, drop_prob=0.05, phase_s=0.0)
    assert np.all(np.diff(t) > 0)
    assert 0.04 < 1 - t.size / 100001 < 0.06
    d = np.diff(t)
    d = d[d < 0.15]
    assert np.std(d) == pytest.approx(0.1 * 0.01 * np.sqrt(2), rel=0.1)


def test_logger_clock_round_trip_and_miscalibration():
    t = np.array([0.0, 3600.0, 7200.0])
    c = sensors.logger_clock(t, 12.5, 20.0)
    assert c.tolist() == pytest.approx([12.5, 3612.572, 7212.644])
    assert sensors.logger_clock_inverse(c, 12.5, 20.0) == pytest.approx(t)
    assert sensors.miscalibrate(np.array([10.0]), 0.5, 1.02).tolist() == pytest.approx([10.7])


def test_sensor_config_ideal_is_noise_free():
    cfg = sensors.SensorConfig.ideal()
    assert cfg.easylog_sigma_degC == 0 and cfg.can_drop_prob == 0 and cfg.can_jitter_frac == 0
    assert cfg.easylog_resolution_degC == 0.1
    assert sensors.SensorConfig().easylog_sigma_degC == pytest.approx(0.1)
