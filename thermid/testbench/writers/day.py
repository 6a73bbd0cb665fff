"""Write a whole raw test-day folder from a truth table (see docs/architecture.md)."""

from __future__ import annotations

import math
import os
import re
import shutil
from datetime import datetime
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.testbench import sensors
from thermid.testbench.writers.can import build_can_frames, child_rng, write_can_log
from thermid.testbench.writers.easylog import write_easylog
from thermid.testbench.writers.flowbench import write_flowbench
from thermid.testbench.writers.manifest import validate_manifest, write_manifest, write_truth
from thermid.testbench.writers.toa5 import TOA5_COLUMNS, interval_averages, write_toa5

__all__ = ["POSITION_COLUMNS", "CAN_FORMATS", "write_day", "resolve_start_utc"]

#: EasyLog sensor position (manifest ``loggers``) -> truth column [degC].
POSITION_COLUMNS = {
    "instrument_panel": "cabin_ip_temp_degC",
    "front_head": "cabin_front_head_temp_degC",
    "rear_head": "cabin_rear_head_temp_degC",
    "footwell": "cabin_footwell_temp_degC",
    "rear_shelf": "cabin_rear_shelf_temp_degC",
}

#: Accepted ``can_format`` values of :func:`write_day`.
CAN_FORMATS = ("blf", "asc", "both")

_WEATHER_INTERVAL_S = 60.0


def resolve_start_utc(
    truth: pd.DataFrame, start_utc: Any | None = None
) -> pd.Timestamp:
    """UTC time of ``time_s = 0``.

    Parameters
    ----------
    truth : truth table; used when it has a ``time_utc`` column (tz-aware or UTC)
    start_utc : explicit start (anything ``pandas.Timestamp`` accepts; naive = UTC)

    Returns
    -------
    pandas.Timestamp in UTC.

    Raises
    ------
    ConfigError
        If neither ``start_utc`` nor a ``time_utc`` column is given.
    """
    if start_utc is None and "time_utc" in truth.columns:
        first = pd.Timestamp(truth["time_utc"].iloc[0])
        start_utc = first - pd.Timedelta(seconds=float(truth["time_s"].iloc[0]))
    if start_utc is None:
        raise ConfigError(
            "write_day needs the day's start time: pass start_utc= or a time_utc column in truth"
        )
    ts = pd.Timestamp(start_utc)
    return ts.tz_localize("UTC") if ts.tzinfo is None else ts.tz_convert("UTC")


def _check_truth(truth: pd.DataFrame) -> np.ndarray:
    if "time_s" not in truth.columns:
        raise ConfigError("truth table needs a time_s column [s since the day start]")
    ts = truth["time_s"].to_numpy(dtype=float)
    if ts.size < 2:
        raise ConfigError("truth table needs at least two rows")
    step = np.diff(ts)
    if not np.allclose(step, 1.0, atol=1e-9):
        raise ConfigError("truth table must be on a uniform 1 s grid (time_s step 1)")
    return ts


def _present(truth: pd.DataFrame, column: str) -> bool:
    return column in truth.columns and bool(truth[column].notna().any())


def _station_name(manifest: dict[str, Any]) -> str:
    site = (manifest.get("site") or {}).get("name") or "site"
    return re.sub(r"[^A-Za-z0-9]+", "_", str(site)).strip("_") + "_Met"


def write_day(
    out_root: Path,
    manifest: dict[str, Any],
    truth: pd.DataFrame,
    *,
    seed: int,
    sensor_config: sensors.SensorConfig | None = None,
    can_format: str = "blf",
    flowbench: pd.DataFrame | None = None,
    start_utc: Any | None = None,
    station: str | None = None,
    truth_meta: dict[str, Any] | None = None,
    overwrite: bool = False,
    record_clock_offsets: bool = False,
) -> Path:
    """Write one raw test-day folder atomically and its truth JSON.

    Writes ``<out_root>/<vehicle_id>/<test_day>/`` with ``testday.yaml``,
    ``can/<vehicle_id>_<test_day>.blf|.asc`` (both buses), ``easylog/<logger>.csv``
    (one per manifest logger whose position column is in ``truth``),
    ``weather/<station>.dat`` (if any weather column is present) and
    ``flowbench/orifice_plate.csv`` (if ``flowbench`` is given). The folder is built
    under a temporary name and renamed at the end. The truth JSON
    ``<out_root>/_truth/<vehicle_id>/<test_day>.json`` holds ``truth_meta`` plus a
    ``testbench`` section (seed, start, sensor settings, logger clocks and serials,
    frame and drop counts).

    Parameters
    ----------
    out_root : raw-data root (e.g. ``data/raw``)
    manifest : ``testday.yaml`` fields (docs/architecture.md)
    truth : 1 Hz table: ``time_s`` [s since day start], canonical channels in
        canonical units, the five cabin position temperatures [degC], weather columns
        ``ghi_W_m2`` [W/m^2], ``weather_air_temp_degC`` [degC], ``albedo_frac`` [-];
        any may be absent; optional ``time_utc``
    seed : day seed; the same seed and inputs give byte-identical files
    sensor_config : measurement settings; ``None`` = :class:`SensorConfig` defaults
    can_format : ``"blf"`` (default), ``"asc"`` or ``"both"``
    flowbench : true flow-bench operating points (see
        :func:`~thermid.testbench.writers.flowbench.write_flowbench`)
    start_utc : UTC start of the day (``time_s = 0``); default from ``truth.time_utc``
    station : weather station name; default ``<site name>_Met``
    truth_meta : extra truth (e.g. simulator parameters) for the truth JSON
    overwrite : replace an existing day folder instead of raising
    record_clock_offsets : write each EasyLog's clock offset at the day start (logger
        clock minus CAN clock [s], as drawn or configured) into the manifest's
        ``clock_offsets_s``, as a lab that synchronised and noted its loggers would;
        the ingest then uses them instead of estimating them. Default ``False``: the
        manifest's own ``clock_offsets_s`` are written unchanged

    Returns
    -------
    Path of the day folder.
    """
    if can_format not in CAN_FORMATS:
        raise ConfigError(f"can_format {can_format!r} is not one of {CAN_FORMATS}")
    config = sensor_config or sensors.SensorConfig()
    m = validate_manifest(manifest)
    vehicle_id, test_day, model, tz = m["vehicle_id"], m["test_day"], m["vehicle_model"], m["timezone"]
    for name, value in (("vehicle_id", vehicle_id), ("test_day", test_day)):
        if not value or "/" in value or "\\" in value or value.startswith("."):
            raise ConfigError(f"manifest {name} {value!r} is not a valid folder name")
    ts = _check_truth(truth)
    start = resolve_start_utc(truth, start_utc)
    start_epoch = start.value / 1e9
    zone = ZoneInfo(tz)
    start_local = datetime.fromtimestamp(start_epoch, tz=zone).replace(tzinfo=None)

    out_root = Path(out_root)
    final = out_root / vehicle_id / test_day
    if final.exists() and not overwrite:
        raise ConfigError(f"{final} exists; pass overwrite=True to replace it")
    tmp = out_root / vehicle_id / f".{test_day}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    record: dict[str, Any] = {
        "seed": int(seed),
        "start_utc": start.isoformat(),
        "start_epoch_s": start_epoch,
        "sensor_config": config.to_dict(),
        "files": [],
    }
    try:
        # CAN
        frames = build_can_frames(truth, model, seed=seed, sensor_config=config)
        record["can"] = {"frames": len(frames), "dropped": frames.dropped}
        if len(frames):
            fmts = ("blf", "asc") if can_format == "both" else (can_format,)
            for fmt in fmts:
                p = write_can_log(tmp / "can" / f"{vehicle_id}_{test_day}", frames,
                                  start_epoch_s=start_epoch, tz=tz, fmt=fmt)
                record["files"].append(p.relative_to(tmp).as_posix())

        # EasyLog
        loggers: dict[str, Any] = {}
        t_end = float(ts[-1])
        for name, position in sorted(m.get("loggers", {}).items()):
            if position not in POSITION_COLUMNS:
                raise ConfigError(
                    f"logger {name!r}: position {position!r} is not one of {sorted(POSITION_COLUMNS)}"
                )
            column = POSITION_COLUMNS[position]
            if not _present(truth, column):
                continue
            rng_clock = child_rng(seed, "clock", name)
            offset = config.logger_clock_offset_s.get(name)
            if offset is None:
                offset = float(rng_clock.uniform(-1.0, 1.0) * config.logger_clock_offset_max_s)
            drift = config.logger_drift_ppm.get(name)
            if drift is None:
                drift = float(rng_clock.normal(0.0, config.logger_drift_sigma_ppm)) \
                    if config.logger_drift_sigma_ppm > 0 else 0.0
            first = math.ceil(offset - 1e-9)  # first whole second on the logger clock
            n = int(math.floor((sensors.logger_clock(t_end, offset, drift) - first)
                               / config.easylog_interval_s)) + 1
            logger_t = first + config.easylog_interval_s * np.arange(max(n, 0))
            true_t = sensors.logger_clock_inverse(logger_t, offset, drift)
            keep = (true_t >= ts[0] - 1e-9) & (true_t <= t_end + 1e-9)
            logger_t, true_t = logger_t[keep], np.clip(true_t[keep], ts[0], t_end)
            x = truth[column].to_numpy(float)
            if column in config.miscalibration:
                x = sensors.miscalibrate(x, *config.miscalibration[column])
            values = sensors.easylog_measure(
                ts, true_t, x, child_rng(seed, "easylog", name),
                tau_s=config.easylog_tau_s, sigma_degC=config.easylog_sigma_degC,
                resolution_degC=config.easylog_resolution_degC,
            )
            serial = config.easylog_serials.get(name) or f"{_crc(name) % 10**9:09d}"
            p = write_easylog(tmp / "easylog" / f"{name}.csv", name, serial, start_local,
                              logger_t, values, resolution_degC=config.easylog_resolution_degC)
            record["files"].append(p.relative_to(tmp).as_posix())
            loggers[name] = {"position": position, "serial": serial, "clock_offset_s": offset,
                             "clock_drift_ppm": drift, "samples": int(logger_t.size)}
        record["loggers"] = loggers

        # weather station
        wx_cols = [c for c in TOA5_COLUMNS if _present(truth, c)]
        if wx_cols:
            rng = child_rng(seed, "weather")
            averaged: dict[str, np.ndarray] = {}
            ends = None
            for c in wx_cols:
                x = truth[c].to_numpy(float)
                if c in config.miscalibration:
                    x = sensors.miscalibrate(x, *config.miscalibration[c])
                if c == "ghi_W_m2":
                    x = np.maximum(x * (1.0 + sensors.gaussian_noise(np.zeros_like(x),
                                   config.weather_ghi_rel_sigma, rng)), 0.0)
                elif c == "weather_air_temp_degC":
                    x = sensors.gaussian_noise(x, config.weather_air_temp_sigma_degC, rng)
                else:
                    x = sensors.gaussian_noise(x, config.weather_albedo_sigma, rng)
                ends, averaged[c] = interval_averages(ts, start_epoch, x, _WEATHER_INTERVAL_S)
            st = station or _station_name(m)
            p = write_toa5(tmp / "weather" / f"{st}.dat", station=st, table="OneMin",
                           end_epoch_s=ends, columns=averaged, tz=tz)
            record["files"].append(p.relative_to(tmp).as_posix())

        # flow bench
        if flowbench is not None:
            p = write_flowbench(tmp / "flowbench" / "orifice_plate.csv", flowbench,
                                child_rng(seed, "flowbench"),
                                manometer_sigma_Pa=config.manometer_sigma_Pa,
                                manometer_resolution_Pa=config.manometer_resolution_Pa)
            record["files"].append(p.relative_to(tmp).as_posix())

        if record_clock_offsets and loggers:
            m = {**m, "clock_offsets_s": {**dict(m.get("clock_offsets_s") or {}),
                                          **{k: float(v["clock_offset_s"])
                                             for k, v in sorted(loggers.items())}}}
        write_manifest(tmp / "testday.yaml", m)
        record["files"] = sorted(record["files"] + ["testday.yaml"])
        if final.exists():
            shutil.rmtree(final)
        tmp.replace(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_truth(out_root, vehicle_id, test_day, {**(truth_meta or {}), "testbench": record})
    return final


def _crc(text: str) -> int:
    import zlib

    return zlib.crc32(text.encode("utf-8"))
