"""Fuse one test day's sources into the canonical day table on a regular UTC grid.

Steps (:func:`fuse_day`):

1. the grid spans the CAN data (else the EasyLog data, else the weather data), points on
   whole multiples of ``grid_s``;
2. CAN channels (already in canonical units, see :func:`can_channel_series`) are
   resampled linearly (``vent_mode``: previous value);
3. each EasyLog logger's clock offset comes from the manifest or is estimated against
   the CAN cabin-air estimate (:func:`thermid.pipelines.align.estimate_clock_offset`);
   its times are corrected and it fills the channel of its position; the mean of the
   available sensors is ``cabin_air_temp_degC``;
4. TOA5 weather records (stamped at interval end) are moved to their interval centre;
5. ``engine_on`` = ``engine_speed_rpm > 400``; ``test_heater_power_W`` from the
   manifest schedule (0 outside it);
6. the table is validated by the pandera schema of :data:`thermid.data_schema.FUSED_DAY`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from thermid.data_schema.channels import CABIN_POSITIONS, FUSED_DAY
from thermid.data_schema.manifest import TestDayManifest
from thermid.data_schema.validation import validate
from thermid.pipelines.align import ClockOffset, Gap, estimate_clock_offset, make_grid, resample

ENGINE_ON_RPM = 400.0
"""Engine speed above which the engine counts as running [rpm]."""

DISCRETE_CHANNELS = frozenset({"vent_mode"})
"""Channels resampled by holding the previous value instead of linear interpolation."""

CLOCK_REFERENCE = "can_cabin_air_temp_degC"
"""CAN channel the EasyLog clocks are cross-correlated against."""


@dataclass
class Series:
    """Samples of one channel: aware UTC ``times`` and float ``values`` in canonical units."""

    times: pd.DatetimeIndex
    values: np.ndarray
    source: str = ""


@dataclass
class FuseReport:
    """What :func:`fuse_day` did.

    Attributes
    ----------
    gaps : NaN stretches longer than ``max_gap_s`` (channel, start, end)
    clock_offsets : logger -> :class:`ClockOffset`
    sources : canonical channel -> where it came from
    missing_channels : canonical channels with no source on this day (all NaN)
    """

    gaps: list[Gap] = field(default_factory=list)
    clock_offsets: dict[str, ClockOffset] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    missing_channels: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "gaps": [g.to_dict() for g in self.gaps],
            "clock_offsets": {k: v.to_dict() for k, v in self.clock_offsets.items()},
            "sources": dict(self.sources),
            "missing_channels": list(self.missing_channels),
        }


def can_channel_series(messages: dict[str, dict[str, pd.DataFrame]],
                       channel_map: dict[str, Any]) -> dict[str, Series]:
    """Canonical CAN channels from decoded messages, through the vehicle channel map.

    Parameters
    ----------
    messages : bus -> message name -> DataFrame with ``time_utc`` and signal columns
        (DBC physical units)
    channel_map : the vehicle's ``channels.yaml`` (:func:`thermid.vehicles.load_channel_map`)

    Returns
    -------
    canonical channel -> :class:`Series` (``canonical = physical * scale + offset``), from
    the preferred bus's source if it has data, else the next source that does.
    """
    out: dict[str, Series] = {}
    for ch, spec in channel_map.get("channels", {}).items():
        sources = sorted(spec.get("sources", []),
                         key=lambda s: s["bus"] != spec.get("preferred"))
        for src in sources:
            df = messages.get(src["bus"], {}).get(src["message"])
            if df is None or src["signal"] not in df.columns or len(df) == 0:
                continue
            vals = df[src["signal"]].to_numpy(dtype=float) * float(src.get("scale", 1.0)) \
                + float(src.get("offset", 0.0))
            if not np.isfinite(vals).any():
                continue
            out[ch] = Series(pd.DatetimeIndex(df["time_utc"]), vals,
                             f"CAN {src['bus']} {src['message']}.{src['signal']}")
            break
    return out


def fuse_day(manifest: TestDayManifest, *, can: dict[str, Series] | None = None,
             easylog: dict[str, Series] | None = None, weather: pd.DataFrame | None = None,
             weather_interval_s: float | None = None, grid_s: float = 1.0,
             max_gap_s: float = 30.0, where: str = "",
             ) -> tuple[pd.DataFrame, FuseReport]:
    """Build the fused day table.

    Parameters
    ----------
    manifest : the day's manifest (time zone, logger positions, clock offsets, heater)
    can : canonical channel -> CAN :class:`Series` (CAN clock, UTC)
    easylog : logger name -> :class:`Series` of its temperature [degC], times on the
        logger's own clock converted to UTC
    weather : TOA5 weather channels with ``time_utc`` at interval end
        (:func:`thermid.pipelines.readers.toa5.weather_channels`)
    weather_interval_s : TOA5 record interval [s]; records are moved back by half of it
    grid_s : grid step [s]
    max_gap_s : longest gap bridged by interpolation [s]
    where : day name for error messages

    Returns
    -------
    table : DataFrame with every :data:`FUSED_DAY` column, validated
    report : :class:`FuseReport`

    Raises
    ------
    SchemaError
        A value outside its channel's valid range.
    ValueError
        No data at all to build a grid from.
    """
    can = can or {}
    easylog = easylog or {}
    rep = FuseReport()
    spans = [(s.times.min(), s.times.max()) for s in can.values() if len(s.times)]
    if not spans:
        spans = [(s.times.min(), s.times.max()) for s in easylog.values() if len(s.times)]
    if not spans and weather is not None and len(weather):
        spans = [(weather["time_utc"].min(), weather["time_utc"].max())]
    if not spans:
        raise ValueError(f"{where}: no CAN, EasyLog or weather samples to build a grid from")
    grid = make_grid(min(a for a, _ in spans), max(b for _, b in spans), grid_s)
    cols: dict[str, np.ndarray] = {}

    def put(ch: str, s: Series) -> None:
        kind = "previous" if ch in DISCRETE_CHANNELS else "linear"
        vals, gaps = resample(s.times, s.values, grid, channel=ch, max_gap_s=max_gap_s,
                              kind=kind)
        cols[ch] = vals
        rep.gaps.extend(gaps)
        rep.sources[ch] = s.source

    for ch in sorted(can):
        if ch in FUSED_DAY:
            put(ch, can[ch])

    ref = can.get(CLOCK_REFERENCE)
    cabin = []
    for logger, s in sorted(easylog.items()):
        pos = manifest.loggers.get(logger)
        if logger in manifest.clock_offsets_s:
            off = ClockOffset(logger, float(manifest.clock_offsets_s[logger]), "manifest")
        elif ref is not None:
            off = estimate_clock_offset(s.times, s.values, ref.times, ref.values,
                                        logger=logger, reference=CLOCK_REFERENCE)
        else:
            off = ClockOffset(logger, 0.0, "none")
        rep.clock_offsets[logger] = off
        if pos is None:
            continue
        shifted = Series(s.times - pd.Timedelta(seconds=off.offset_s), s.values,
                         f"{s.source} (clock offset {off.offset_s:+.2f} s, {off.source})")
        put(CABIN_POSITIONS[pos], shifted)
        cabin.append(CABIN_POSITIONS[pos])
    if cabin:
        stack = np.vstack([cols[c] for c in cabin])
        n_ok = np.isfinite(stack).sum(axis=0)
        with np.errstate(invalid="ignore"):
            cols["cabin_air_temp_degC"] = np.where(
                n_ok > 0, np.nansum(stack, axis=0) / np.maximum(n_ok, 1), np.nan)
        rep.sources["cabin_air_temp_degC"] = "mean of " + ", ".join(cabin)

    if weather is not None and len(weather):
        shift = pd.Timedelta(seconds=(weather_interval_s or 0.0) / 2)
        t = pd.DatetimeIndex(weather["time_utc"]) - shift
        for ch in ("ghi_W_m2", "weather_air_temp_degC", "albedo_frac"):
            if ch in weather.columns:
                put(ch, Series(t, weather[ch].to_numpy(dtype=float),
                               f"TOA5 (interval centre, -{shift.total_seconds():g} s)"))

    if "engine_speed_rpm" in cols:
        rpm = cols["engine_speed_rpm"]
        cols["engine_on"] = np.where(np.isfinite(rpm), (rpm > ENGINE_ON_RPM).astype(float),
                                     np.nan)
        rep.sources["engine_on"] = f"engine_speed_rpm > {ENGINE_ON_RPM:g}"

    heater = np.zeros(len(grid))
    g_ns = grid.asi8
    for start, end, power in manifest.heater_intervals_utc():
        on = (g_ns >= pd.Timestamp(start).value) & (g_ns < pd.Timestamp(end).value)
        heater[on] += power
    cols["test_heater_power_W"] = heater
    rep.sources["test_heater_power_W"] = "manifest test_heater"

    n = len(grid)
    data: dict[str, Any] = {"time_utc": grid,
                            "time_s": (g_ns - g_ns[0]) / 1e9 if n else np.zeros(0)}
    for c in FUSED_DAY.names[2:]:
        if c in cols:
            data[c] = cols[c]
        else:
            data[c] = np.full(n, np.nan)
            rep.missing_channels.append(c)
    table = pd.DataFrame(data)
    table = validate(table, FUSED_DAY, where=where)
    return table, rep
