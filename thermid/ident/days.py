"""One test day as data, for every model family: :class:`DayProblem` and its builders.

The flow of :mod:`thermid.ident` is *lake day -> DayProblem -> replay -> fitter or
diagnosis* (docs/architecture.md):

* a :class:`~thermid.ident.lake_day.Day` is one lake day (fused 1 Hz table, hash,
  manifest, held-out flag; :func:`read_days`, :func:`lake_days`, ... are the lake access,
  re-exported here);
* a :class:`DayProblem` is that day (or one segment of it) on a uniform grid as plain
  data: the model inputs, the measured outputs, every other logged channel, the source
  rows of a segment, the held-out flag, the hash and the local clock of the first sample.
  It carries no model structure;
* :class:`thermid.ident.replay.DayReplay` replays a DayProblem through
  :class:`~thermid.sim.model.VehicleModel` (prescribed control) with a given structure
  (effects, initial-state rules, sensor lag); the fitters and the diagnosis build it
  from their own structure or from a fit result's.

Builders (small pure functions):

* :func:`cabin_day` -- the cabin problem of §4.1 on a ``step_s`` grid
  (:func:`thermid.ident.sim_problem.day_inputs`, measurement windows centred on the grid);
* :func:`coolant_day` -- the coolant problem of Eq. (3.13) at the table's 1 Hz rate
  (:func:`thermid.ident.powertrain_inputs.prescribed_inputs`);
* :func:`catalyst_cooldowns` -- the engine-off cool-down segments of Eq. (3.21)
  (``"<day>#off<k>"``, ``rows`` = the table rows of the segment);
* :func:`catalyst_day` -- the whole catalyst day (heat-up and cool-down) for validation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.baselines import manifest_setpoint
from thermid.ident.lake_day import (
    Day,
    day_hash,
    day_vehicle,
    frame_days,
    lake_days,
    load_day,
    parse_days,
    read_days,
    report_scenario,
)
from thermid.ident.powertrain_inputs import day_time_s, engine_segments, prescribed_inputs
from thermid.ident.sim_problem import (
    CABIN_OUTPUT,
    CABIN_SENSOR_CHANNELS,
    day_inputs,
    frame_hash,
    grid_channels,
    manifest_dict,
    measured_outputs,
)
from thermid.sim.blower import BlowerCurve
from thermid.sim.geometry import CabinGeometry
from thermid.sim.layout import INPUT_NAMES

COOLANT_OUTPUT = "coolant_temp_degC"
CATALYST_OUTPUT = "catalyst_temp_degC"
MIN_COOLDOWN_RISE_K = 20.0
"""A cool-down segment is kept only if the catalyst starts this far above ambient [K]."""


@dataclass(frozen=True, eq=False)
class DayProblem:
    """One test day (or one segment of it) on a uniform grid, as data.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"`` (``"...#off<k>"`` for a catalyst segment)
    time_s : uniform grid, shape (T,) [s] since the first row of the day (or segment)
        table (a cabin grid starts at half a step: the centre of the first window)
    inputs : model input name -> (T,) values [units in the names]; the simulator inputs
        (:data:`thermid.sim.layout.INPUT_NAMES`) must be finite, ``ambient_temp_degC``
        is required
    measured : measured outputs, (T, n_out) (a (T,) array is stored as (T, 1)) [channel
        units]; NaN = missing, left out of the residuals
    output_names : measured channel names, one per column of ``measured``
    channels : every other logged channel of the day on the same grid (not the inputs,
        not the measured outputs), NaN spans kept; ``None`` = none logged
    rows : rows of the lake day table the problem covers (a catalyst cool-down);
        ``None`` = the whole day
    heldout : a validation day (not used to fit)
    data_hash : sha256 of the lake data behind the day, written to fit results
    time_utc : (T,) UTC times of the grid, optional
    start_hour : local clock time of the first sample [h], for segment labels; ``None``
        = unknown (elapsed hours are used)
    scenario : the manifest scenario (``""`` if not given)
    setpoint_degC : climate-control set-point of the day [degC] (the set-point baseline's
        level), ``None`` if it has none
    notes : assumptions made when the day was built that a fit result must repeat (e.g.
        a clear sky assumed on an outdoor day without GHI, so ``UA_ew`` absorbs the error)

    Derived: ``dt_s`` [s] (the grid step).
    """

    day_id: str
    time_s: np.ndarray
    inputs: Mapping[str, np.ndarray]
    measured: np.ndarray
    output_names: tuple[str, ...]
    channels: pd.DataFrame | None = None
    rows: slice | None = None
    heldout: bool = False
    data_hash: str | None = None
    time_utc: pd.DatetimeIndex | None = None
    start_hour: float | None = None
    scenario: str = ""
    setpoint_degC: float | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        day_id = str(self.day_id)
        t = np.ascontiguousarray(self.time_s, dtype=np.float64)
        n = t.size
        if n < 2:
            raise ConfigError(f"{day_id}: a day problem needs >= 2 samples, got {n}")
        dt = np.diff(t)
        dt_s = float(np.median(dt))
        if np.any(dt <= 0) or np.any(np.abs(dt - dt_s) > 1e-6 * max(dt_s, 1.0)):
            raise ConfigError(f"{day_id}: time_s must be a uniform increasing grid "
                              "(resample the day first)")
        names = tuple(self.output_names)
        m = np.asarray(self.measured, dtype=np.float64)
        measured = m.reshape(-1, 1) if m.ndim == 1 else m
        if measured.shape != (n, len(names)):
            raise ConfigError(f"{day_id}: measured has shape {measured.shape}, expected "
                              f"({n}, {len(names)}) for outputs {list(names)}")
        inputs = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in dict(self.inputs).items()}
        for k, v in inputs.items():
            if v.shape != (n,):
                raise ConfigError(f"{day_id}: input {k!r} has shape {v.shape}, expected ({n},)")
            if k in INPUT_NAMES and not np.isfinite(v).all():
                raise ConfigError(f"{day_id}: input {k!r} has non-finite values; fill them first")
        if "ambient_temp_degC" not in inputs:
            raise ConfigError(f"{day_id}: inputs need 'ambient_temp_degC' [degC]")
        ch = self.channels
        if ch is not None:
            ch = ch.reset_index(drop=True)
            if len(ch) != n:
                raise ConfigError(f"{day_id}: channels have {len(ch)} rows, the grid {n}")
        for k, v in {"day_id": day_id, "time_s": t, "measured": measured, "output_names": names,
                     "inputs": inputs, "channels": ch, "heldout": bool(self.heldout),
                     "notes": tuple(self.notes), "dt_s": dt_s}.items():
            object.__setattr__(self, k, v)

    @property
    def vehicle(self) -> str:
        """The vehicle id (the part of ``day_id`` before ``/``)."""
        return day_vehicle(self.day_id)

    def first_measured(self, channel: str) -> float | None:
        """First finite sample of a measured channel [channel unit], ``None`` if none."""
        y = self.measured[:, self.output_names.index(channel)]
        ok = np.flatnonzero(np.isfinite(y))
        return None if ok.size == 0 else float(y[ok[0]])


# ----------------------------------------------------------------------------- helpers
def _local_hour(t0: pd.Timestamp, timezone: str | None) -> float:
    if timezone and t0.tzinfo is not None:
        t0 = t0.tz_convert(timezone)
    return t0.hour + t0.minute / 60.0 + t0.second / 3600.0


def frame_start_hour(frame: pd.DataFrame, manifest: Mapping[str, Any] | None) -> float | None:
    """Local clock time of a table's first row [h] (the manifest's ``timezone``; UTC
    hours without one), ``None`` without a ``time_utc`` column."""
    if "time_utc" not in frame.columns or not len(frame):
        return None
    return _local_hour(pd.Timestamp(frame["time_utc"].iloc[0]), manifest_dict(manifest).get("timezone"))


def logged_channels(frame: pd.DataFrame, exclude: Sequence[str] = ()) -> pd.DataFrame:
    """Every numeric channel of a table as float (the time columns and ``exclude`` left
    out), rows re-indexed 0..T-1: the ``channels`` of a 1 Hz powertrain problem."""
    cols = [c for c in frame.columns if c not in ("time_s", "time_utc", *exclude)
            and pd.api.types.is_numeric_dtype(frame[c])]
    return frame[cols].astype(float).reset_index(drop=True)


def _day_of(day: Day | pd.DataFrame, manifest: Any, day_id: str | None) -> Day:
    """A :class:`Day` from a Day or a bare table (+ manifest or lake day report)."""
    if isinstance(day, Day):
        return day
    m = manifest_dict(manifest)
    if day_id is None:
        day_id = (f"{m['vehicle_id']}/{m['test_day']}" if "vehicle_id" in m and "test_day" in m
                  else "day")
    return Day(day_id, day, None, m)


# ----------------------------------------------------------------------------- builders
def cabin_day(
    day: Day | pd.DataFrame,
    manifest: Any = None,
    *,
    day_id: str | None = None,
    step_s: float = 10.0,
    outputs: Sequence[str] = (CABIN_OUTPUT,),
    blower: BlowerCurve | None = None,
    sky_temp: str = "swinbank",
    data_hash: str | None = None,
    supply_air: str = "measured",
    ua_core_nominal_W_K: float | None = None,
    coolant_mass_flow_kg_s: float | None = None,
    capacity_margin_K: float | None = None,
    geometry: CabinGeometry | None = None,
) -> DayProblem:
    """The cabin problem of a day on a ``step_s`` grid (§4.1).

    Inputs from :func:`thermid.ident.sim_problem.day_inputs` (interval means over
    ``[t_k, t_k + step)``), measurements centred step averages
    (:func:`~thermid.ident.sim_problem.measured_outputs`), every other channel on the
    same grid (:func:`~thermid.ident.sim_problem.grid_channels`, the outputs and the five
    EasyLog channels left out).

    Parameters
    ----------
    day : a lake :class:`Day`, or a fused table (then ``manifest`` is its manifest or
        lake day report)
    manifest : ignored for a :class:`Day` (its own manifest is used)
    day_id : for a table; default ``"<vehicle_id>/<test_day>"`` of the manifest, else
        ``"day"``
    step_s : fit step [s]
    outputs : measured channel names
    blower : blower curve for the supply mass flow (default curve if ``None``)
    sky_temp : ``"cloud"``, ``"swinbank"`` (outdoors) or ``"ambient"`` (indoors)
        (:data:`~thermid.ident.sim_problem.SKY_TEMP_MODES`)
    data_hash : default the day's hash, else the sha256 of the table
        (:func:`~thermid.ident.sim_problem.frame_hash`)
    supply_air, ua_core_nominal_W_K, coolant_mass_flow_kg_s, capacity_margin_K : the
        supply-air source (:func:`~thermid.ident.sim_problem.day_inputs`)
    geometry : the vehicle's cabin surfaces for the solar inputs; default the default
        vehicle's (:func:`~thermid.ident.sim_problem.day_inputs`)
    """
    d = _day_of(day, manifest, day_id)
    frame, m = d.frame, manifest_dict(d.manifest)
    names = tuple(outputs)
    t, tu, u = day_inputs(frame, m, step_s=step_s, blower=blower, sky_temp=sky_temp,
                          day_id=d.day_id, supply_air=supply_air,
                          ua_core_nominal_W_K=ua_core_nominal_W_K,
                          coolant_mass_flow_kg_s=coolant_mass_flow_kg_s,
                          capacity_margin_K=capacity_margin_K, geometry=geometry)
    y = measured_outputs(frame, names, step_s=step_s)
    logged = grid_channels(frame, step_s, exclude=names + CABIN_SENSOR_CHANNELS)
    logged = logged[[c for c in logged.columns if c not in u]]
    h = data_hash if data_hash is not None else d.data_hash
    start = None if tu is None or not len(tu) else _local_hour(pd.Timestamp(tu[0]), m.get("timezone"))
    return DayProblem(d.day_id, t, u, y, names, channels=logged, heldout=d.heldout,
                      data_hash=frame_hash(frame) if h is None else h, time_utc=tu,
                      start_hour=start, scenario=str(m.get("scenario", "")),
                      setpoint_degC=manifest_setpoint(m))


def coolant_day(day: Day, *, data_hash: str | None = None, **input_options: Any) -> DayProblem:
    """The coolant problem of a lake day at the table's rate (Eq. (3.13), §4.4).

    Parameters
    ----------
    day : lake day (needs ``coolant_temp_degC`` and ``ambient_temp_degC``)
    data_hash : default the day's hash
    input_options : passed to :func:`~thermid.ident.powertrain_inputs.prescribed_inputs`
    """
    frame = day.frame.reset_index(drop=True)
    if COOLANT_OUTPUT not in frame.columns:
        raise ConfigError(f"{day.day_id}: no {COOLANT_OUTPUT} channel")
    u = prescribed_inputs(frame, **input_options)
    return DayProblem(
        day.day_id, day_time_s(frame), u, frame[COOLANT_OUTPUT].to_numpy(float), (COOLANT_OUTPUT,),
        channels=logged_channels(frame, exclude=(COOLANT_OUTPUT,)), heldout=day.heldout,
        data_hash=day.data_hash if data_hash is None else data_hash,
        start_hour=frame_start_hour(frame, day.manifest), scenario=day.scenario)


def catalyst_cooldowns(day: Day, *, min_len_s: float = 300.0) -> list[DayProblem]:
    """The engine-off segments of a lake day with a catalyst cool-down, Eq. (3.21).

    A segment (``"<day>#off<k>"``, ``k`` counting every engine-off run of at least
    ``min_len_s``) is kept when it has a catalyst reading and starts more than
    :data:`MIN_COOLDOWN_RISE_K` above its mean ambient; its time axis starts at 0 and its
    ``rows`` are the rows of the day table it covers.

    Parameters
    ----------
    day : lake day with ``catalyst_temp_degC``
    min_len_s : shortest segment kept [s]
    """
    frame = day.frame.reset_index(drop=True)
    if CATALYST_OUTPUT not in frame.columns:
        raise ConfigError(f"{day.day_id}: no {CATALYST_OUTPUT} channel")
    t = day_time_s(frame)
    u = prescribed_inputs(frame)
    y = frame[CATALYST_OUTPUT].to_numpy(float)
    logged = logged_channels(frame, exclude=(CATALYST_OUTPUT,))
    dt = float(np.median(np.diff(t)))
    out = []
    for k, (a, b) in enumerate(engine_segments(u["engine_on"], 0, int(min_len_s / dt))):
        seg = slice(a, b)
        if (not np.isfinite(y[seg]).any()
                or np.nanmax(y[seg]) - np.nanmean(u["ambient_temp_degC"][seg]) < MIN_COOLDOWN_RISE_K):
            continue  # nothing to cool down
        out.append(DayProblem(
            f"{day.day_id}#off{k}", t[seg] - t[a], {n: v[seg] for n, v in u.items()}, y[seg],
            (CATALYST_OUTPUT,), channels=logged.iloc[seg], rows=seg, heldout=day.heldout,
            data_hash=day.data_hash, scenario=day.scenario))
    return out


def catalyst_day(day: Day) -> DayProblem:
    """The whole catalyst day (heat-up and cool-down) at the table's rate, for validation."""
    frame = day.frame.reset_index(drop=True)
    if CATALYST_OUTPUT not in frame.columns:
        raise ConfigError(f"{day.day_id}: no {CATALYST_OUTPUT} channel")
    return DayProblem(
        day.day_id, day_time_s(frame), prescribed_inputs(frame), frame[CATALYST_OUTPUT].to_numpy(float),
        (CATALYST_OUTPUT,), channels=logged_channels(frame, exclude=(CATALYST_OUTPUT,)),
        heldout=day.heldout, data_hash=day.data_hash,
        start_hour=frame_start_hour(frame, day.manifest), scenario=day.scenario)


__all__ = ["CATALYST_OUTPUT", "COOLANT_OUTPUT", "MIN_COOLDOWN_RISE_K", "Day", "DayProblem",
           "cabin_day", "catalyst_cooldowns", "catalyst_day", "coolant_day", "day_hash", "day_vehicle",
           "frame_days", "frame_start_hour", "lake_days", "load_day",
           "logged_channels", "parse_days", "read_days", "report_scenario"]
