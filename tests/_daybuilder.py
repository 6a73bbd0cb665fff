"""Small synthetic raw test-day folders for the pipeline tests (fixed seed, no data files)."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pandas as pd
import yaml

T0_UTC = pd.Timestamp("2026-01-15 15:00:00", tz="UTC")  # 10:00 in Detroit (EST)
TZ = "America/Detroit"
LOGGERS = {
    "EL_IP": "instrument_panel",
    "EL_FH": "front_head",
    "EL_RH": "rear_head",
    "EL_FW": "footwell",
    "EL_RS": "rear_shelf",
}
SW_MASKED = {"Alarm_2_Request_LS": (5, 0x40), "Outside_Air_Temperature_LS": (5, 0x40)}


def truth(duration_s: int, seed: int = 0) -> pd.DataFrame:
    """1 Hz truth: cabin warm-up with wiggles, ambient, engine speed, coolant."""
    rng = np.random.default_rng(seed)
    t = np.arange(duration_s, dtype=float)
    wig = np.convolve(np.cumsum(rng.normal(0, 0.15, duration_s)), np.ones(30) / 30, "same")
    cabin = -5 + 25 * (1 - np.exp(-t / 900.0)) + wig + 1.5 * np.sin(2 * np.pi * t / 317.0)
    rpm = np.where((t > 300) & (t < 900), 1200.0, 0.0)
    cool = 20 + 60 * (1 - np.exp(-np.clip(t - 300, 0, None) / 400))
    return pd.DataFrame({"t": t, "cabin": cabin, "ambient": -10 + 0 * t, "rpm": rpm,
                         "coolant": cool})


def _can_messages(tr: pd.DataFrame, rng) -> list[can.Message]:
    from thermid.vehicles import load_vehicle_dbc

    dbs = load_vehicle_dbc("volt_gen2")
    msgs = []
    sw_alarm = dbs["sw"].get_message_by_name("Alarm_2_Request_LS")
    sw_oat = dbs["sw"].get_message_by_name("Outside_Air_Temperature_LS")
    hs_eng = dbs["hs"].get_message_by_name("ECMEngineStatus")
    hs_cool = dbs["hs"].get_message_by_name("ECMEngineCoolantTemp")
    t0 = T0_UTC.value / 1e9
    for _, row in tr.iterrows():
        ts = t0 + row.t + 0.013
        for m, sig, val in ((sw_alarm, "EstBulkIntAirTmp", row.cabin),
                            (sw_oat, "OtsAirTmp", row.ambient)):
            prio, src = SW_MASKED[m.name]
            data = m.encode({s.name: 0 for s in m.signals} | {sig: round(val * 2) / 2},
                            strict=False)
            msgs.append(can.Message(timestamp=ts, arbitration_id=(prio << 26) | m.frame_id | src,
                                    is_extended_id=True, data=data, channel=1))
        data = hs_cool.encode({s.name: 0 for s in hs_cool.signals}
                              | {"EngineCoolantTemp": round(row.coolant)}, strict=False)
        msgs.append(can.Message(timestamp=ts + 0.002, arbitration_id=hs_cool.frame_id,
                                is_extended_id=False, data=data, channel=0))
        for k in range(10):
            data = hs_eng.encode({s.name: 0 for s in hs_eng.signals}
                                 | {"EngineRPM": row.rpm}, strict=False)
            msgs.append(can.Message(timestamp=ts + 0.1 * k + 0.005,
                                    arbitration_id=hs_eng.frame_id, is_extended_id=False,
                                    data=data, channel=0))
    msgs.sort(key=lambda m: m.timestamp)
    return msgs


def write_can(path: Path, msgs: list[can.Message], fmt: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "blf":
        with can.BLFWriter(str(path)) as w:
            for m in msgs:
                w.on_message_received(m)
    else:
        with can.ASCWriter(str(path)) as w:
            for m in msgs:
                w.on_message_received(m)
        # python-can stamps the header with the writing PC's clock; a Vector logger writes
        # the measurement start in local wall time: put that in, as the testbench does
        start = pd.Timestamp(msgs[0].timestamp, unit="s", tz="UTC").tz_convert(TZ)
        stamp = f"{start:%a %b %d %H:%M:%S}.{start.microsecond // 1000:03d} {start:%Y}"
        lines = path.read_text().splitlines()
        lines = [f"date {stamp}" if ln.startswith("date ") else
                 f"Begin Triggerblock {stamp}" if ln.startswith("Begin Triggerblock") else ln
                 for ln in lines]
        path.write_text("\n".join(lines) + "\n")
    return path


def write_easylog(path: Path, logger: str, times_local: pd.DatetimeIndex, temps: np.ndarray,
                  *, unit: str = "°C", serial: str = "010232498") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    name = "Fahrenheit" if unit == "°F" else "Celsius"
    lines = [f"{logger},Time,{name}({unit}),Serial Number"]
    for i, (t, v) in enumerate(zip(times_local, temps, strict=True), start=1):
        row = f"{i},{t:%Y-%m-%d %H:%M:%S},{v:.1f}"
        lines.append(row + (f",{serial}" if i == 1 else ""))
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode("cp1252"))
    return path


def write_toa5(path: Path, times_local: pd.DatetimeIndex, ghi, air, albedo=None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    names = ["TIMESTAMP", "RECORD", "GHI_Avg", "AirTC_Avg"] + (["Albedo_Avg"] if albedo is not None
                                                               else [])
    units = ["TS", "RN", "W/m^2", "Deg C"] + ([""] if albedo is not None else [])
    proc = ["", "", "Avg", "Avg"] + (["Avg"] if albedo is not None else [])
    q = lambda xs: ",".join(f'"{x}"' for x in xs)  # noqa: E731
    lines = ['"TOA5","WX1","CR1000X","1234","CR1000X.Std.04","CPU:wx.CR1X","4321","OneMin"',
             q(names), q(units), q(proc)]
    for i, t in enumerate(times_local):
        vals = [f'"{t:%Y-%m-%d %H:%M:%S}"', str(i), f"{ghi[i]:.2f}", f"{air[i]:.3f}"]
        if albedo is not None:
            vals.append("NAN" if np.isnan(albedo[i]) else f"{albedo[i]:.3f}")
        lines.append(",".join(vals))
    path.write_text("\r\n".join(lines) + "\r\n", encoding="ascii", newline="")
    return path


def manifest_dict(vehicle: str, test_day: str, **over) -> dict:
    m = {
        "schema_version": 1, "vehicle_id": vehicle, "vehicle_model": "volt_gen2",
        "test_day": test_day, "date": "2026-01-15", "timezone": TZ,
        "site": {"name": "MTU APS Lab", "latitude_deg": 47.11, "longitude_deg": -88.55,
                 "altitude_m": 200.0},
        "heading_deg": 180.0, "occupants": 1, "setpoint_degC": 22.0, "scenario": "cold_soak",
        "can_channels": {1: "hs", 2: "sw"}, "loggers": dict(LOGGERS),
        "clock_offsets_s": {}, "test_heater": [
            {"start_local": "10:05", "end_local": "10:10", "power_W": 1000.0}],
        "notes": "synthetic",
    }
    m.update(over)
    return m


def write_manifest(day: Path, m: dict) -> Path:
    day.mkdir(parents=True, exist_ok=True)
    p = day / "testday.yaml"
    txt = yaml.safe_dump(m, sort_keys=False)
    p.write_text(txt.replace("date: '2026-01-15'", 'date: "2026-01-15"'), encoding="utf-8")
    return p


def build_day(root: Path, vehicle: str = "V01", test_day: str = "2026-01-15_cold",
              *, seed: int = 0, duration_s: int = 1200, can_format: str = "blf",
              logger_offsets: dict[str, float] | None = None,
              manifest_offsets: dict[str, float] | None = None, weather: bool = True,
              easylog_interval_s: int = 10, extra_messages: list[can.Message] | None = None,
              **manifest_over) -> Path:
    """Write ``root/<vehicle>/<test_day>/`` and return the day folder."""
    rng = np.random.default_rng(seed)
    day = Path(root) / vehicle / test_day
    tr = truth(duration_s, seed)
    write_manifest(day, manifest_dict(vehicle, test_day,
                                      clock_offsets_s=manifest_offsets or {}, **manifest_over))
    msgs = _can_messages(tr, rng) + list(extra_messages or [])
    msgs.sort(key=lambda m: m.timestamp)
    write_can(day / "can" / f"{test_day}.{can_format}", msgs, can_format)
    offsets = logger_offsets or {}
    bias = {"EL_IP": 0.5, "EL_FH": 1.0, "EL_RH": 0.0, "EL_FW": -1.0, "EL_RS": 1.5}
    t_true = np.arange(0, duration_s, easylog_interval_s, dtype=float)
    for logger in LOGGERS:
        vals = np.interp(t_true, tr.t, tr.cabin) + bias[logger] + rng.normal(0, 0.03,
                                                                             len(t_true))
        t_logger = T0_UTC + pd.to_timedelta(t_true + offsets.get(logger, 0.0), unit="s")
        local = t_logger.tz_convert(TZ).tz_localize(None)
        write_easylog(day / "easylog" / f"{logger}.csv", logger, local, np.round(vals, 1))
    if weather:
        tw = T0_UTC + pd.to_timedelta(np.arange(60, duration_s + 1, 60), unit="s")
        n = len(tw)
        write_toa5(day / "weather" / "WX1_OneMin.dat", tw.tz_convert(TZ).tz_localize(None),
                   400 + 50 * rng.random(n), -10 + rng.normal(0, 0.2, n),
                   np.where(np.arange(n) == 3, np.nan, 0.6))
    return day


def write_flowbench(path: Path, n: int = 6, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = ["# plate: ISO 5167 corner taps", "# orifice_bore_m: 0.05", "# beta: 0.5",
            "fan_setting,vent_mode,engine_on,manometer_dp_Pa,orifice_bore_m,pipe_diameter_m,"
            "air_temp_degC,air_pressure_Pa"]
    for i in range(n):
        rows.append(f"{i % 8 + 1},{'face' if i % 2 == 0 else 'defrost'},{i % 2},"
                    f"{50 + 30 * i + rng.normal():.1f},0.05,0.1,21.5,98500")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path
