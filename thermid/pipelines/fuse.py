"""Fuse one test day's sources into the canonical day table on a regular UTC grid.

Steps (:func:`fuse_day`):

1. the grid spans the CAN data (else the EasyLog data, else the weather data), points on
   whole multiples of ``grid_s``;
2. CAN channels (already in canonical units, see :func:`can_channel_series`) are
   resampled linearly (``vent_mode``: previous value);
3. each EasyLog logger is checked against the CAN time base (:func:`check_logger`): it
   must overlap the CAN time span, its estimated clock offset must be plausible
   (:func:`judge_clock_offset`: inside ``±max_clock_offset_s`` and not from a series
   covering under half the CAN span) and it must not read one value for
   ``STUCK_MIN_S`` while the CAN cabin estimate moves (:func:`stuck_stretches`: a dead
   battery, a stuck sensor). Strict: :class:`thermid.errors.AlignmentError` naming the file,
   the times and the evidence; ``lenient``: the logger (or stretch) is dropped and listed.
   The clock offset comes from the manifest or is estimated against the CAN cabin-air
   estimate (:func:`thermid.pipelines.align.estimate_clock_offset`); its times are
   corrected and it fills the channel of its position; the mean of the available sensors
   is ``cabin_air_temp_degC``;
4. TOA5 weather records (stamped at interval end) are moved to their interval centre;
5. ``engine_on`` = ``engine_speed_rpm > 400``; ``test_heater_power_W`` from the
   manifest schedule (0 outside it);
6. the table is validated by the pandera schema of :data:`thermid.data_schema.FUSED_DAY`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from thermid.data_schema.channels import CABIN_POSITIONS, FUSED_DAY
from thermid.data_schema.manifest import TestDayManifest
from thermid.data_schema.validation import validate
from thermid.errors import AlignmentError
from thermid.pipelines.align import ClockOffset, Gap, estimate_clock_offset, make_grid, resample

ENGINE_ON_RPM = 400.0
"""Engine speed above which the engine counts as running [rpm]."""

DISCRETE_CHANNELS = frozenset({"vent_mode"})
"""Channels resampled by holding the previous value instead of linear interpolation."""

CLOCK_REFERENCE = "can_cabin_air_temp_degC"
"""CAN channel the EasyLog clocks are cross-correlated against."""

MAX_CLOCK_OFFSET_S = 600.0
"""Largest plausible estimated logger clock offset [s] (loggers are set from a PC clock)."""

MIN_OFFSET_OVERLAP_FRAC = 0.5
"""An estimate from a logger covering less of the CAN span than this is refused [-]."""

CONCLUSIVE_PEAK_CORR = 0.6
"""An implausible estimate whose correlation peak is below this is inconclusive rather
than evidence of a wrong clock (a soaked cabin with the HVAC off barely moves): 0 s is
used and the refusal is listed, the day is not rejected [-]."""

STUCK_MIN_S = 300.0
"""A logger reading exactly one value for at least this long is checked for being stuck [s]."""

STUCK_REF_CHANGE_DEGC = 2.0
"""... and flagged if the CAN cabin estimate moves by more than this meanwhile [degC]."""


@dataclass
class Series:
    """Samples of one channel: aware UTC ``times`` and float ``values`` in canonical units."""

    times: pd.DatetimeIndex
    values: np.ndarray
    source: str = ""
    file: str = ""
    """raw file the samples come from (relative to the day folder), for error messages"""


@dataclass
class FuseReport:
    """What :func:`fuse_day` did.

    Attributes
    ----------
    gaps : NaN stretches longer than ``max_gap_s`` (channel, start, end)
    clock_offsets : logger -> :class:`ClockOffset`
    sources : canonical channel -> where it came from
    missing_channels : canonical channels with no source on this day (all NaN)
    skipped : loggers or stretches dropped in lenient mode: ``{file, place, problem}``
    """

    gaps: list[Gap] = field(default_factory=list)
    clock_offsets: dict[str, ClockOffset] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    missing_channels: list[str] = field(default_factory=list)
    skipped: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "gaps": [g.to_dict() for g in self.gaps],
            "clock_offsets": {k: v.to_dict() for k, v in self.clock_offsets.items()},
            "sources": dict(self.sources),
            "missing_channels": list(self.missing_channels),
            "skipped": [dict(s) for s in self.skipped],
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


def _when(t: pd.Timestamp) -> str:
    return f"{pd.Timestamp(t).tz_convert('UTC'):%Y-%m-%d %H:%M:%S} UTC"


def cabin_mean_degC(stack_degC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean cabin air temperature from several sensor positions with gaps [degC].

    The positions differ by several kelvin (stratification: head level against footwell),
    so a plain mean over the positions present steps whenever one drops out (a logger that
    stops a few seconds before the others, a sensor gap) -- by up to ~1.5 K at the end of
    a cold drive. Here every position present estimates the mean of the full set as its
    reading minus its offset to that mean; the offset is taken at the samples where all
    positions read, linearly interpolated between them and held beyond them. Where all
    positions read, the result is their plain mean.

    Parameters
    ----------
    stack_degC : (positions, T) readings [degC], NaN where a position has no reading

    Returns
    -------
    mean_degC : (T,) mean cabin air temperature [degC], NaN where no position reads
    used : (positions,) bool, the positions that enter the mean. The full set is every
        position with a reading; while no sample has all of them, the position with the
        fewest readings is left out (it cannot be referred to the others' mean).
    """
    x = np.asarray(stack_degC, float)
    ok = np.isfinite(x)
    used = ok.any(axis=1)
    while used.sum() > 1 and not ok[used].all(axis=0).any():
        counts = np.where(used, ok.sum(axis=1), np.iinfo(np.int64).max)
        used[int(np.argmin(counts))] = False
    if not used.any():
        return np.full(x.shape[1], np.nan), used
    xs, oks = x[used], ok[used]
    full = oks.all(axis=0)
    idx = np.arange(x.shape[1])
    plain = xs[:, full].mean(axis=0)
    offset = np.vstack([np.interp(idx, idx[full], row[full] - plain) for row in xs])
    n = oks.sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(oks, xs - offset, 0.0).sum(axis=0) / np.maximum(n, 1)
    # where every position reads, the plain mean itself (the offset form equals it only to
    # rounding), with the summation the mean had before gaps were handled
    mean[full] = np.nansum(xs[:, full], axis=0) / xs.shape[0]
    return np.where(n > 0, mean, np.nan), used


def _span(a: pd.Timestamp, b: pd.Timestamp) -> str:
    return f"{_when(a)} to {_when(b)}"


def overlap_problem(times: pd.DatetimeIndex, can_start: pd.Timestamp, can_end: pd.Timestamp,
                    logger: str) -> str | None:
    """Why a logger's samples cannot be fused with the CAN data, or ``None``.

    Parameters
    ----------
    times : the logger's UTC sample times (clock offset from the manifest applied)
    can_start, can_end : first and last CAN sample (UTC)
    logger : logger name, for the message

    Returns
    -------
    ``None`` if the logger overlaps the CAN span, else a message naming both spans.
    """
    if len(times) == 0:
        return None
    a, b = times.min(), times.max()
    if b >= can_start and a <= can_end:
        return None
    return (f"logger {logger!r} does not overlap the CAN time span: logger {_span(a, b)}, CAN "
            f"{_span(can_start, can_end)}; check the logger's date and clock and the "
            "manifest's timezone")


def judge_clock_offset(off: ClockOffset, *, max_clock_offset_s: float = MAX_CLOCK_OFFSET_S,
                       min_overlap_frac: float = MIN_OFFSET_OVERLAP_FRAC) -> str | None:
    """Why an estimated clock offset is implausible, or ``None`` (accepted / not estimated).

    Refused are estimates outside ``±max_clock_offset_s`` and estimates from a logger
    whose overlap with the CAN reference is under ``min_overlap_frac`` of the CAN span (a
    truncated series: its correlation peak is not trustworthy).
    """
    if off.source != "estimated":
        return None
    if abs(off.offset_s) > max_clock_offset_s:
        return f"{off.offset_s:+.1f} s is outside the bound of ±{max_clock_offset_s:g} s"
    if off.reference_span_s > 0 and off.overlap_s < min_overlap_frac * off.reference_span_s:
        return (f"it comes from a truncated series: the logger overlaps {off.overlap_s:.0f} s "
                f"of the {off.reference_span_s:.0f} s CAN span "
                f"({off.overlap_s / off.reference_span_s:.0%}, under {min_overlap_frac:.0%})")
    return None


def offset_evidence(off: ClockOffset) -> str:
    """One line of evidence for an estimated clock offset (peak, overlap, lags searched)."""
    peak = "n/a" if off.peak_corr is None else f"{off.peak_corr:.2f}"
    return (f"peak correlation {peak} against {off.reference} over {off.overlap_s:.0f} s "
            f"({off.n_samples} samples), lags searched ±{off.max_lag_s:.0f} s")


def stuck_stretches(times: pd.DatetimeIndex, values: np.ndarray, ref: Series | None, *,
                    min_s: float = STUCK_MIN_S,
                    ref_change_degC: float = STUCK_REF_CHANGE_DEGC) -> list[tuple[int, int, float]]:
    """Stretches where a logger reads one exact value while the reference moves.

    A dead battery or a stuck sensor repeats its last value; a real sensor in a changing
    cabin does not. A run of identical finite values lasting at least ``min_s`` during which
    the reference spans more than ``ref_change_degC`` is flagged.

    Parameters
    ----------
    times : logger UTC times (clock offset applied)
    values : logger values [degC]
    ref : the CAN cabin estimate (``None``: no check)
    min_s : shortest flagged stretch [s]
    ref_change_degC : reference range that a live sensor would have followed [degC]

    Returns
    -------
    list of ``(first index, last index, reference range [degC])``
    """
    v = np.asarray(values, float)
    if ref is None or len(v) < 2:
        return []
    t = pd.DatetimeIndex(times).as_unit("ns").asi8
    rt = pd.DatetimeIndex(ref.times).as_unit("ns").asi8
    rv = np.asarray(ref.values, float)
    change = np.flatnonzero(np.diff(v) != 0)
    out = []
    for i, j in zip(np.r_[0, change + 1], np.r_[change, len(v) - 1], strict=True):
        if not np.isfinite(v[i]) or (t[j] - t[i]) / 1e9 < min_s:
            continue
        m = (rt >= t[i]) & (rt <= t[j]) & np.isfinite(rv)
        if m.sum() < 2:
            continue
        dv = float(rv[m].max() - rv[m].min())
        if dv > ref_change_degC:
            out.append((int(i), int(j), dv))
    return out


def _logger_offset(manifest: TestDayManifest, logger: str, s: Series, ref: Series | None,
                   can_span: tuple[pd.Timestamp, pd.Timestamp] | None, fused: bool,
                   lenient: bool, max_clock_offset_s: float,
                   rep: FuseReport) -> ClockOffset | None:
    """The clock offset applied to one logger after the time-base checks; ``None``: drop it."""
    where = s.file or s.source
    if logger in manifest.clock_offsets_s:
        off = ClockOffset(logger, float(manifest.clock_offsets_s[logger]), "manifest")
    elif ref is not None:
        off = estimate_clock_offset(s.times, s.values, ref.times, ref.values,
                                    logger=logger, reference=CLOCK_REFERENCE)
    else:
        off = ClockOffset(logger, 0.0, "none")
    if not fused:
        rep.clock_offsets[logger] = off
        return off
    if can_span is not None:
        own = s.times - pd.Timedelta(seconds=off.offset_s if off.source == "manifest" else 0.0)
        problem = overlap_problem(own, *can_span, logger)
        if problem is not None:
            if not lenient:
                raise AlignmentError(where, f"samples {_span(own.min(), own.max())}", problem)
            rep.skipped.append({"file": s.file, "place": "whole file",
                                "problem": problem + "; logger not fused"})
            return None
    why = judge_clock_offset(off, max_clock_offset_s=max_clock_offset_s)
    if why is not None:
        problem = (f"estimated clock offset {off.offset_s:+.1f} s of logger {logger!r} refused: "
                   f"{why} ({offset_evidence(off)})")
        inconclusive = (off.peak_corr is not None and off.peak_corr < CONCLUSIVE_PEAK_CORR
                        and abs(off.offset_s) > max_clock_offset_s)
        if not lenient and not inconclusive:
            raise AlignmentError(where, "clock offset", problem + "; put the logger's offset "
                                "in testday.yaml clock_offsets_s, or use lenient to use 0 s")
        rep.skipped.append({"file": s.file, "place": "clock offset", "problem": problem +
                            "; 0 s used"})
        off = replace(off, offset_s=0.0, source="refused", refused=why)
    return off


def fuse_day(manifest: TestDayManifest, *, can: dict[str, Series] | None = None,
             easylog: dict[str, Series] | None = None, weather: pd.DataFrame | None = None,
             weather_interval_s: float | None = None, grid_s: float = 1.0,
             max_gap_s: float = 30.0, where: str = "", lenient: bool = False,
             max_clock_offset_s: float = MAX_CLOCK_OFFSET_S,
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
    lenient : drop a logger that fails a time-base check (or its stuck stretch) and list it
        in ``report.skipped`` instead of raising
    max_clock_offset_s : largest plausible estimated clock offset [s]

    Returns
    -------
    table : DataFrame with every :data:`FUSED_DAY` column, validated
    report : :class:`FuseReport`

    Raises
    ------
    SchemaError
        A value outside its channel's valid range.
    AlignmentError
        (strict) a logger does not overlap the CAN span, its estimated clock offset is
        refused, or it is stuck; the message names the file, the times and the evidence.
    ValueError
        No data at all to build a grid from.
    """
    can = can or {}
    easylog = easylog or {}
    rep = FuseReport()
    spans = [(s.times.min(), s.times.max()) for s in can.values() if len(s.times)]
    can_span = (min(a for a, _ in spans), max(b for _, b in spans)) if spans else None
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
        off = _logger_offset(manifest, logger, s, ref, can_span, pos is not None, lenient,
                             max_clock_offset_s, rep)
        if off is None or pos is None:
            continue
        rep.clock_offsets[logger] = off
        times = s.times - pd.Timedelta(seconds=off.offset_s)
        values = np.asarray(s.values, float)
        for i, j, dv in stuck_stretches(times, values, ref):
            problem = (f"logger {logger!r} reads {values[i]:g} degC for "
                       f"{(times[j] - times[i]).total_seconds():.0f} s while the CAN cabin "
                       f"estimate changes by {dv:.1f} degC: a stuck sensor or a dead battery")
            place = f"samples {i + 1}-{j + 1}, {_span(times[i], times[j])}"
            if not lenient:
                raise AlignmentError(s.file or s.source, place, problem + "; remove the file "
                                    "or use lenient to drop the stretch")
            values = values.copy() if values is s.values else values
            values[i:j + 1] = np.nan
            rep.skipped.append({"file": s.file, "place": place,
                                "problem": problem + "; stretch dropped"})
        shifted = Series(times, values,
                         f"{s.source} (clock offset {off.offset_s:+.2f} s, {off.source})", s.file)
        put(CABIN_POSITIONS[pos], shifted)
        cabin.append(CABIN_POSITIONS[pos])
    if cabin:
        mean, used = cabin_mean_degC(np.vstack([cols[c] for c in cabin]))
        cols["cabin_air_temp_degC"] = mean
        names = [c for c, u in zip(cabin, used, strict=True) if u]
        text = "mean of " + ", ".join(names)
        if len(names) > 1:
            text += (" (where a position is missing, each remaining one counts with its offset "
                     "to the mean at the nearest samples that have all of them)")
        left = [c for c, u in zip(cabin, used, strict=True) if not u]
        if left:
            text += f"; left out (never logged together with the others): {', '.join(left)}"
        rep.sources["cabin_air_temp_degC"] = text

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
