"""Campbell Scientific TOA5 writer for the weather station.

Layout, as in the real files in ``shared/realdata/toa5``::

    "TOA5","<station>","CR1000X","<serial>","CR1000X.Std.03.02","CPU:<program>","<sig>","<table>"
    "TIMESTAMP","RECORD","GHI_Avg","AirTC_Avg","Albedo_Avg"
    "TS","RN","W/m^2","Deg C",""
    "","","Avg","Avg","Avg"
    "2026-01-15 09:01:00",0,412.3,-9.87,0.7512

- strings quoted, numbers bare, ``"NAN"`` for missing values;
- ``TIMESTAMP`` labels the END of each averaging interval (1 min); the interval is
  ``(TIMESTAMP - 60 s, TIMESTAMP]``; local wall time of the site without zone;
- ``RECORD`` counts from 0;
- CRLF line ends (LoggerNet writes CRLF; the copies in ``shared/realdata`` have LF,
  so readers should accept both).

Columns: ``GHI_Avg`` global horizontal irradiance [W/m^2], ``AirTC_Avg`` air
temperature [Deg C], ``Albedo_Avg`` albedo [-] (unit cell empty). Only present
columns are written.
"""

from __future__ import annotations

import math
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from thermid.errors import ConfigError

__all__ = ["TOA5_COLUMNS", "interval_averages", "write_toa5"]

#: canonical truth column -> (TOA5 field name, unit, processing, decimals)
TOA5_COLUMNS = {
    "ghi_W_m2": ("GHI_Avg", "W/m^2", "Avg", 2),
    "weather_air_temp_degC": ("AirTC_Avg", "Deg C", "Avg", 3),
    "albedo_frac": ("Albedo_Avg", "", "Avg", 4),
}


def interval_averages(
    t_s: np.ndarray, start_epoch_s: float, values: np.ndarray, interval_s: float = 60.0
) -> tuple[np.ndarray, np.ndarray]:
    """Clock-aligned interval means, stamped at the interval end.

    Parameters
    ----------
    t_s : sample times since the day start [s], uniform
    start_epoch_s : Unix time of the day start [s]
    values : samples; NaN makes its interval NaN (Campbell ``Average`` of a NAN is NAN)
    interval_s : averaging interval [s]

    Returns
    -------
    (end_epoch_s, means): only intervals fully covered by samples.
    """
    t_s = np.asarray(t_s, float)
    values = np.asarray(values, float)
    epoch = start_epoch_s + t_s
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else interval_s
    per = int(round(interval_s / dt))
    ends = np.ceil(np.round(epoch, 6) / interval_s) * interval_s
    uniq, inverse, counts = np.unique(ends, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=np.nan_to_num(values, nan=0.0), minlength=uniq.size)
    nans = np.bincount(inverse, weights=np.isnan(values).astype(float), minlength=uniq.size)
    means = np.where(nans > 0, np.nan, sums / np.maximum(counts, 1))
    full = counts >= per
    return uniq[full], means[full]


def _number(x: float, decimals: int) -> str:
    if not math.isfinite(x):
        return '"NAN"'
    cell = format(round(float(x), decimals) + 0.0, ".7g")
    return "0" if cell in ("-0", "0") else cell


def write_toa5(
    path: Path,
    *,
    station: str,
    table: str,
    end_epoch_s: np.ndarray,
    columns: dict[str, np.ndarray],
    tz: str,
    logger_model: str = "CR1000X",
    serial: str = "10452",
    os_version: str = "CR1000X.Std.03.02",
    program: str = "CPU:thermid_met.CR1X",
    signature: str = "27811",
) -> Path:
    """Write one TOA5 table.

    Parameters
    ----------
    path : output ``.dat`` file
    station, table : station name and table name (header line 1)
    end_epoch_s : Unix time of each interval end [s]
    columns : {canonical column (keys of ``TOA5_COLUMNS``): interval averages}
    tz : IANA time zone of the station clock (local wall time, no zone written)
    logger_model, serial, os_version, program, signature : header line 1 fields

    Returns
    -------
    Path written.
    """
    from zoneinfo import ZoneInfo

    unknown = set(columns) - set(TOA5_COLUMNS)
    if unknown:
        raise ConfigError(f"write_toa5: unknown columns {sorted(unknown)}; known: {sorted(TOA5_COLUMNS)}")
    cols = [c for c in TOA5_COLUMNS if c in columns]

    def q(cells: list[str]) -> str:
        return ",".join(f'"{c}"' for c in cells)

    lines = [
        q(["TOA5", station, logger_model, serial, os_version, program, signature, table]),
        q(["TIMESTAMP", "RECORD", *[TOA5_COLUMNS[c][0] for c in cols]]),
        q(["TS", "RN", *[TOA5_COLUMNS[c][1] for c in cols]]),
        q(["", "", *[TOA5_COLUMNS[c][2] for c in cols]]),
    ]
    zone = ZoneInfo(tz)
    start = datetime.fromtimestamp(float(end_epoch_s[0]), tz=zone) if len(end_epoch_s) else None
    for k, end in enumerate(np.asarray(end_epoch_s, float)):
        # station clock is set once to local time and does not follow DST changes
        stamp = start.replace(tzinfo=None) + timedelta(seconds=float(end - end_epoch_s[0]))
        cells = [f'"{stamp:%Y-%m-%d %H:%M:%S}"', str(k)]
        cells += [_number(columns[c][k], TOA5_COLUMNS[c][3]) for c in cols]
        lines.append(",".join(cells))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode("ascii"))
    return path
