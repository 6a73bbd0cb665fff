"""Lascar EasyLog USB export writer (one temperature logger per file).

Byte layout, copied from the real exports in ``shared/realdata/easylog``::

    <logger name>,Time,Celsius(°C),Serial Number\\r\\n
    1,2026-01-15 09:00:07,21.3,010234567\\r\\n
    2,2026-01-15 09:00:17,21.4\\r\\n

- the first header cell is the logger's name, units sit inside the column names;
- the serial number (9 digits, leading zeros kept) is on data row 1 only (ragged rows);
- ``Time`` is the logger's local wall-clock time without zone, ``%Y-%m-%d %H:%M:%S``;
- Windows-1252 encoding (``°`` is byte 0xB0), CRLF line ends, no BOM, a final CRLF;
- temperatures with one decimal (more if the resolution is finer than 0.1 degC).
"""

from __future__ import annotations

import math
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from thermid.errors import ConfigError

__all__ = ["write_easylog", "easylog_text"]


def _decimals(resolution: float) -> int:
    return max(1, -math.floor(math.log10(resolution) + 1e-9))


def easylog_text(
    logger_name: str,
    serial: str,
    stamps_local: list[datetime],
    values_degC: np.ndarray,
    *,
    resolution_degC: float = 0.1,
) -> bytes:
    """Bytes of one EasyLog export.

    Parameters
    ----------
    logger_name : name given to the logger at launch (first header cell); no commas
    serial : serial number, written as given on data row 1
    stamps_local : logger wall-clock time of each sample (naive local time)
    values_degC : reading of each sample [degC]
    resolution_degC : resolution, sets the number of decimals written [degC]

    Returns
    -------
    bytes in Windows-1252 with CRLF line ends.
    """
    if "," in logger_name or "\n" in logger_name or "\r" in logger_name:
        raise ConfigError(f"EasyLog logger name {logger_name!r} must not contain commas or line breaks")
    if len(stamps_local) != len(values_degC):
        raise ConfigError("easylog_text: stamps and values differ in length")
    dec = _decimals(resolution_degC)
    lines = [f"{logger_name},Time,Celsius(\u00b0C),Serial Number"]
    for k, (stamp, value) in enumerate(zip(stamps_local, values_degC, strict=True), start=1):
        v = float(value) + 0.0
        cell = f"{v:.{dec}f}"
        if cell.startswith("-") and float(cell) == 0.0:
            cell = cell[1:]
        row = f"{k},{stamp:%Y-%m-%d %H:%M:%S},{cell}"
        if k == 1:
            row += f",{serial}"
        lines.append(row)
    text = "\r\n".join(lines) + "\r\n"
    try:
        return text.encode("cp1252")
    except UnicodeEncodeError as exc:
        raise ConfigError(
            f"EasyLog logger name {logger_name!r} has characters outside Windows-1252"
        ) from exc


def write_easylog(
    path: Path,
    logger_name: str,
    serial: str,
    start_local: datetime,
    logger_t_s: np.ndarray,
    values_degC: np.ndarray,
    *,
    resolution_degC: float = 0.1,
) -> Path:
    """Write one EasyLog export.

    Parameters
    ----------
    path : output ``.csv`` file
    logger_name : logger name (first header cell)
    serial : serial number string
    start_local : local wall time at ``logger_t_s = 0`` (the day start, naive)
    logger_t_s : logger clock reading of each sample, whole seconds since the day start [s]
    values_degC : readings [degC]
    resolution_degC : resolution [degC]

    Returns
    -------
    Path written.
    """
    stamps = [start_local + timedelta(seconds=int(round(s))) for s in np.asarray(logger_t_s, float)]
    data = easylog_text(logger_name, serial, stamps, values_degC, resolution_degC=resolution_degC)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path
