"""Lake days as the fitters receive them, and the lake access they need.

A :class:`Day` is one lake day: its fused table (every logged channel on the day's 1 Hz
grid), the sha256 of its raw files, its manifest and whether it is held out.
:func:`lake_days`, :func:`load_day`, :func:`day_hash` and :func:`parse_days` are the lake
access, :func:`read_days` builds the days of a list of lake keys. The model-ready form of
a day, :class:`thermid.ident.days.DayProblem`, and its builders live in
:mod:`thermid.ident.days` (which re-exports everything here); this module is kept free of
model code so that every fitter can import :class:`Day` without an import cycle.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from thermid.errors import ConfigError
from thermid.pipelines.lake import list_days, read_day, read_day_report


def day_vehicle(day_id: str) -> str:
    """The vehicle id of a day id ``"<vehicle>/<test_day>"`` (the part before ``/``)."""
    return day_id.split("/", 1)[0]


@dataclass(frozen=True)
class Day:
    """One test day of the lake.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    frame : fused day table, canonical channels on the day's grid (index 0..T-1)
        [channel units]
    data_hash : sha256 of the day's raw files (day report ``raw_sha256``), ``None`` if
        unknown
    manifest : the day's ``testday.yaml`` fields (e.g. ``setpoint_degC`` [degC],
        ``scenario``)
    heldout : ``True`` for a validation day (not used to fit)
    """

    day_id: str
    frame: pd.DataFrame
    data_hash: str | None = None
    manifest: Mapping[str, Any] = field(default_factory=dict)
    heldout: bool = False

    @property
    def vehicle(self) -> str:
        """The vehicle id (the part of ``day_id`` before ``/``)."""
        return day_vehicle(self.day_id)

    @property
    def scenario(self) -> str:
        """The manifest scenario (``""`` if not given)."""
        return str(self.manifest.get("scenario", ""))


def parse_days(days: str | Sequence[str] | None) -> list[tuple[str, str]] | None:
    """``"V01/d1,V01/d2"`` (or a list of such ids) as ``[(vehicle, test_day), ...]``;
    ``None`` stays ``None`` (every day).

    Raises
    ------
    ConfigError
        for an id without ``/``.
    """
    if days is None:
        return None
    items = [d.strip() for d in days.split(",")] if isinstance(days, str) else list(days)
    out = []
    for d in items:
        if not d:
            continue
        if "/" not in d:
            raise ConfigError(f"day {d!r} must be written '<vehicle>/<test_day>'")
        v, t = d.split("/", 1)
        out.append((v, t))
    return out


def report_scenario(report: Mapping[str, Any]) -> str:
    """The scenario of a day report (or of a bare manifest), ``""`` if not given."""
    m = report.get("manifest", report)
    return str(m.get("scenario", ""))


def lake_days(lake: str | Path, scenarios: Sequence[str] | None = None,
              exclude: Sequence[str] = ()) -> list[tuple[str, str]]:
    """Days of the lake whose manifest scenario is in ``scenarios`` (all if ``None``)
    and not in ``exclude``, sorted.

    Parameters
    ----------
    lake : lake root
    scenarios : scenario names to keep
    exclude : scenario names to drop
    """
    out = []
    for key in list_days(lake):
        try:
            sc = report_scenario(read_day_report(lake, key.vehicle, key.test_day))
        except FileNotFoundError:
            sc = ""
        if (scenarios is None or sc in scenarios) and sc not in exclude:
            out.append((key.vehicle, key.test_day))
    return out


def load_day(lake: str | Path, vehicle: str, test_day: str) -> tuple[pd.DataFrame, dict[str, Any]]:
    """(fused table, day report) of one lake day (a report with only the manifest's ids
    if the day has none)."""
    try:
        report = read_day_report(lake, vehicle, test_day)
    except FileNotFoundError:
        report = {"manifest": {"vehicle_id": vehicle, "test_day": test_day}}
    return read_day(lake, vehicle, test_day), report


def day_hash(report: Mapping[str, Any]) -> str | None:
    """The sha256 of a lake day's raw files (from its day report), ``None`` if absent."""
    h = report.get("raw_sha256")
    return str(h) if h else None


def read_days(lake: str | Path, keys: Sequence[tuple[str, str]]) -> dict[str, Day]:
    """day_id -> :class:`Day` of each ``(vehicle, test_day)`` key, in the keys' order
    (tables re-indexed 0..T-1)."""
    out = {}
    for v, t in keys:
        df, rep = load_day(lake, v, t)
        out[f"{v}/{t}"] = Day(f"{v}/{t}", df.reset_index(drop=True), day_hash(rep),
                              dict(rep.get("manifest") or {}))
    return out


def frame_days(frames: Mapping[str, pd.DataFrame], hashes: Mapping[str, str | None] | None = None,
               manifests: Mapping[str, Mapping[str, Any]] | None = None) -> list[Day]:
    """:class:`Day` objects of in-memory tables (day_id -> fused table), e.g. synthetic
    days of the testbench."""
    hashes = hashes or {}
    manifests = manifests or {}
    return [Day(d, df, hashes.get(d), dict(manifests.get(d) or {})) for d, df in frames.items()]


__all__ = ["Day", "day_hash", "day_vehicle", "frame_days", "lake_days", "load_day", "parse_days", "read_days",
           "report_scenario"]
