"""Integrated trip simulation: a drive cycle, weather and settings in; every state and
power out, with the energy summary of Table 5.2 (§5.1, §5.2).

:func:`simulate_trip` runs one trip; :func:`simulate_trip_batch` runs many parameter
sets (e.g. the 10x10x10 P1/P2/P3 grid of §5.1) for many ambient temperatures (the Monte
Carlo of §5.3) in the compiled kernel, all ambients in one multi-trip call
(:meth:`thermid.sim.model.VehicleModel.simulate_trips`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.sim.cycles import DriveCycle, load_cycle
from thermid.sim.layout import SUMMARY_NAMES, YIDX
from thermid.sim.model import VehicleModel
from thermid.sim.powertrain import VehicleParams, battery_power_W, traction_power_W, vehicle_params
from thermid.sim.solar import cabin_solar_inputs, sky_temperature_degC

HOUGHTON = (47.1211, -88.5694)  # MTU APSRC, Houghton MI [deg]


@dataclass(frozen=True)
class TripConditions:
    """Everything about a trip that is not a model parameter.

    Attributes
    ----------
    cycle : drive cycle name ("mtudc", "udds", "hwfet", "us06") or a DriveCycle
    ambient_temp_degC : ambient air temperature [degC]
    ghi_W_m2 : global horizontal irradiance [W m^-2] (scalar or per-sample array)
    start_utc : trip start (ISO string or Timestamp, UTC)
    latitude_deg, longitude_deg : site [deg]
    heading_deg : vehicle heading, 0 = north, clockwise [deg]
    albedo : ground reflectance [-]
    occupants : number of occupants [-]
    setpoint_degC : cabin set-point [degC] (22 degC = 72 degF, §5.1.1)
    initial_soc : battery state of charge at start [-] (0.91 in §5.1.1)
    warm_start : ``True`` for a cabin pre-conditioned to the set-point (§5.2.1), ``False``
        for a cold soak at ambient (§5.1.1)
    warm_powertrain : with ``warm_start``: ``True`` for a warm engine and catalyst too
        (coolant 70 degC, catalyst 350 degC), ``False`` for the cabin pre-conditioned
        electrically while the powertrain is soaked at ambient (the reading of §5.2.1 that
        gives Fig. 5.7's four engine-on events; ``docs/thesis_reconciliation.md``)
    duration_s : trip length [s]: the cycle is cut or repeated to it
        (:meth:`~thermid.sim.cycles.DriveCycle.with_duration`); ``None`` = the whole cycle
    dt_s : time step [s]
    vehicle : the vehicle driven: a vehicle name (folder of ``thermid/vehicles/`` or the
        vehicle search path) whose ``vehicle.yaml`` gives the road load and powertrain
        (``powertrain_parameters:``), or a :class:`~thermid.sim.powertrain.VehicleParams`
    """

    cycle: str | DriveCycle = "mtudc"
    ambient_temp_degC: float = -10.0
    ghi_W_m2: float | Sequence[float] = 0.0
    start_utc: str = "2026-01-15T14:00:00Z"
    latitude_deg: float = HOUGHTON[0]
    longitude_deg: float = HOUGHTON[1]
    heading_deg: float = 0.0
    albedo: float = 0.2
    occupants: int = 1
    setpoint_degC: float = 22.0
    initial_soc: float = 0.91
    warm_start: bool = False
    warm_powertrain: bool = True
    duration_s: float | None = None
    dt_s: float = 1.0
    vehicle: str | VehicleParams = "volt_gen2"

    def powertrain(self) -> VehicleParams:
        """Road load and powertrain parameters of :attr:`vehicle` (from its vehicle file when
        it is a name, :func:`thermid.sim.powertrain.vehicle_params`)."""
        return self.vehicle if isinstance(self.vehicle, VehicleParams) else vehicle_params(self.vehicle)

    def drive_cycle(self) -> DriveCycle:
        if isinstance(self.cycle, str):
            return _named_cycle(self.cycle, float(self.dt_s), _duration(self.duration_s))
        return _on_step(_with_duration(self.cycle, _duration(self.duration_s)), self.dt_s)


def _duration(duration_s: float | None) -> float | None:
    return None if duration_s is None else float(duration_s)


def _with_duration(c: DriveCycle, duration_s: float | None) -> DriveCycle:
    """The cycle cut or repeated to ``duration_s`` [s] (unchanged for None or its own length)."""
    if duration_s is not None and abs(c.duration_s - duration_s) > 1e-9:
        return c.with_duration(duration_s)
    return c


def _on_step(c: DriveCycle, dt_s: float) -> DriveCycle:
    """The cycle resampled to ``dt_s`` [s] unless its median step already is ``dt_s``."""
    return c.resample(dt_s) if abs(float(np.median(np.diff(c.time_s))) - dt_s) > 1e-9 else c


@lru_cache(maxsize=64)
def _named_cycle(name: str, dt_s: float, duration_s: float | None = None) -> DriveCycle:
    """A bundled cycle on the step ``dt_s`` [s], cut or repeated to ``duration_s`` [s],
    loaded once per (name, step, duration): a cycle is pure, deterministic and immutable
    (read-only arrays)."""
    return _on_step(_with_duration(load_cycle(name), duration_s), dt_s)


@lru_cache(maxsize=64)
def _named_cycle_drive(name: str, dt_s: float, vehicle: VehicleParams,
                       duration_s: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [s], speed [m/s] and traction demand at the battery [W] of a bundled cycle,
    computed once per (name, step, vehicle, duration) (read-only arrays)."""
    return _drive_arrays(_named_cycle(name, dt_s, duration_s), vehicle)


def _drive_arrays(cyc: DriveCycle, vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [s], speed [m/s] and the traction demand at the battery [W] (road load of the
    speed trace, :mod:`thermid.sim.powertrain`) of a cycle, as read-only arrays."""
    t = np.asarray(cyc.time_s, dtype=float)
    v = np.asarray(cyc.speed_m_s, dtype=float)
    a = np.asarray(cyc.accel_m_s2, dtype=float)
    p_trac = np.asarray(battery_power_W(traction_power_W(v, a, 0.0, vehicle), vehicle, aux_W=0.0), dtype=float)
    p_trac.setflags(write=False)
    return t, v, p_trac


def _time_index(cond: TripConditions, t: np.ndarray) -> pd.DatetimeIndex:
    """UTC time of each sample ``t`` [s] after the trip start (an immutable index, cached
    per (start, cycle name, step) for a bundled cycle)."""
    if isinstance(cond.cycle, str) and isinstance(cond.start_utc, str):
        return _named_cycle_index(cond.start_utc, cond.cycle, float(cond.dt_s),
                                  _duration(cond.duration_s))
    return _index_from(cond.start_utc, t)


@lru_cache(maxsize=64)
def _named_cycle_index(start_utc: str, name: str, dt_s: float,
                       duration_s: float | None = None) -> pd.DatetimeIndex:
    """:func:`_time_index` of a bundled cycle, built once per (start, name, step, duration)."""
    return _index_from(start_utc, np.asarray(_named_cycle(name, dt_s, duration_s).time_s,
                                             dtype=float))


def _index_from(start_utc, t: np.ndarray) -> pd.DatetimeIndex:
    """``start_utc`` (ISO string or Timestamp; naive means UTC) plus ``t`` [s]."""
    start = pd.Timestamp(start_utc)
    start = start.tz_localize("UTC") if start.tzinfo is None else start.tz_convert("UTC")
    return pd.DatetimeIndex(start + pd.to_timedelta(t, unit="s"), name="time_utc")


def trip_input_arrays(cond: TripConditions) -> dict[str, np.ndarray]:
    """The columns of :func:`trip_inputs` as a dict of (T,) arrays (no table built): what
    :meth:`VehicleModel.simulate` takes, for a caller that runs many trips.

    Loaded cycles and their traction demand are cached per (cycle name, step, vehicle);
    solar loads need the UTC times and are computed only when ``ghi_W_m2`` has sun.

    Returns
    -------
    column name -> (T,) float array, units in the names (``time_s`` [s], temperatures
    [degC], powers [W], speed [m/s]); new, writeable arrays on every call
    """
    if isinstance(cond.cycle, str):
        t, v, p_trac = _named_cycle_drive(cond.cycle, float(cond.dt_s), cond.powertrain(),
                                          _duration(cond.duration_s))
    else:
        t, v, p_trac = _drive_arrays(cond.drive_cycle(), cond.powertrain())
    ghi = np.broadcast_to(np.asarray(cond.ghi_W_m2, dtype=float), t.shape).copy()
    if np.any(ghi > 0):
        sol = cabin_solar_inputs(_time_index(cond, t), ghi, cond.latitude_deg, cond.longitude_deg,
                                 cond.heading_deg, cond.albedo)
        wall = np.array(sol["solar_wall_W"], dtype=float)
        glass = np.array(sol["solar_glass_W"], dtype=float)
    else:
        wall, glass = np.zeros_like(t), np.zeros_like(t)
    amb = np.full_like(t, float(cond.ambient_temp_degC))
    return {
        "time_s": t.copy(),
        "ambient_temp_degC": amb,
        "sky_temp_degC": sky_temperature_degC(amb),
        "ghi_W_m2": ghi,
        "solar_wall_W": wall,
        "solar_glass_W": glass,
        "vehicle_speed_m_s": v.copy(),
        "occupants": np.full_like(t, float(cond.occupants)),
        "vehicle_on": np.ones_like(t),
        "setpoint_degC": np.full_like(t, float(cond.setpoint_degC)),
        "traction_battery_power_W": p_trac.copy(),
    }


def trip_inputs(cond: TripConditions) -> pd.DataFrame:
    """Input table of a trip (one row per step), indexed by UTC time.

    The traction demand at the battery comes from the road load of the speed trace
    (:mod:`thermid.sim.powertrain`); solar loads from pvlib's sun position and the
    Reindl/transposition model (:mod:`thermid.sim.solar`).
    """
    cols = trip_input_arrays(cond)
    return pd.DataFrame(cols, index=_time_index(cond, cols["time_s"]))


def initial_states(cond: TripConditions) -> dict[str, float]:
    """Cold soak at ambient (§5.1.1) or pre-conditioned warm start (§5.2.1), with the
    powertrain warm or (``warm_powertrain=False``) soaked at ambient."""
    ta = float(cond.ambient_temp_degC)
    if cond.warm_start and not cond.warm_powertrain:
        sp = float(cond.setpoint_degC)
        return {
            "cabin_air_temp_degC": sp, "interior_mass_temp_degC": sp, "walls_temp_degC": (sp + ta) / 2,
            "coolant_temp_degC": ta, "heater_loop_temp_degC": sp, "catalyst_temp_degC": ta,
            "hv_battery_temp_degC": ta, "soc_frac": cond.initial_soc,
        }
    if cond.warm_start:
        sp = float(cond.setpoint_degC)
        return {
            "cabin_air_temp_degC": sp, "interior_mass_temp_degC": sp, "walls_temp_degC": (sp + ta) / 2,
            "coolant_temp_degC": 70.0, "heater_loop_temp_degC": 70.0, "catalyst_temp_degC": 350.0,
            "hv_battery_temp_degC": 20.0, "soc_frac": cond.initial_soc,
        }
    return {
        "cabin_air_temp_degC": ta, "interior_mass_temp_degC": ta, "walls_temp_degC": ta,
        "coolant_temp_degC": ta, "heater_loop_temp_degC": ta, "catalyst_temp_degC": ta,
        "hv_battery_temp_degC": ta, "soc_frac": cond.initial_soc,
    }


def kernel_trip(cond: TripConditions) -> tuple[pd.DataFrame, dict[str, float]]:
    """The input table and initial states of a trip as :meth:`VehicleModel.simulate_trips`
    takes them (one element of its ``inputs`` and ``initial`` lists)."""
    return trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]), initial_states(cond)


def total_energy_J(summary: Mapping[str, float] | np.ndarray) -> float | np.ndarray:
    """Total vehicle energy of a trip [J]: fuel (LHV) plus the net battery energy (traction,
    heaters, A/C, 12 V, less what the engine charged), the objective of §5.1.

    ``summary`` is a summary dict or an (..., len(SUMMARY_NAMES)) array."""
    if isinstance(summary, Mapping):
        return summary["fuel_energy_J"] + summary["battery_energy_J"]
    y = np.asarray(summary)
    return y[..., YIDX["fuel_energy_J"]] + y[..., YIDX["battery_energy_J"]]


def energy_summary_MJ(summary: Mapping[str, float]) -> dict[str, float]:
    """Energies of Table 5.2 in MJ: cabin heater, fuel (LHV), HVAC = heater + fuel, battery."""
    heater = summary["heater_energy_J"] / 1e6
    fuel = summary["fuel_energy_J"] / 1e6
    return {
        "heater_MJ": heater,
        "fuel_MJ": fuel,
        "hvac_MJ": heater + fuel,
        "battery_MJ": summary["battery_energy_J"] / 1e6,
        "total_MJ": (summary["fuel_energy_J"] + summary["battery_energy_J"]) / 1e6,
        "battery_heater_MJ": summary["battery_heater_energy_J"] / 1e6,
        "compressor_MJ": summary["compressor_energy_J"] / 1e6,
        "engine_on_events": summary["engine_on_events"],
        "engine_on_time_s": summary["engine_on_time_s"],
        "cabin_min_after_warmup_degC": summary["cabin_min_after_warmup_degC"],
        "cabin_max_after_warmup_degC": summary["cabin_max_after_warmup_degC"],
        "final_soc_frac": summary["final_soc_frac"],
    }


@dataclass(frozen=True)
class TripResult:
    """One simulated trip: ``table`` (UTC-indexed states, powers and inputs) and ``energy``."""

    table: pd.DataFrame
    energy: dict[str, float]
    conditions: TripConditions
    model_structure: dict


@lru_cache(maxsize=1)
def _default_model() -> VehicleModel:
    """The default :class:`VehicleModel` (immutable, built-in effects only), built once."""
    return VehicleModel()


def simulate_trip(
    cond: TripConditions | None = None,
    *,
    model: VehicleModel | None = None,
    params: Mapping[str, float] | None = None,
    t_warmup_s: float = 900.0,
) -> TripResult:
    """Simulate one trip of the integrated HVAC + powertrain model.

    Parameters
    ----------
    cond : trip conditions (default: the §5.1.1 case, MTUDC at -10 degC, cold start)
    model : the vehicle model (default :class:`VehicleModel` with the thesis's effects)
    params : parameter overrides, e.g. ``{"P1_degC": 70}``
    t_warmup_s : cabin comfort summary starts after this time [s]
    """
    cond = cond or TripConditions()
    model = model or _default_model()
    cols = trip_input_arrays(cond)
    res = model.simulate(
        {k: v for k, v in cols.items() if k not in ("time_s", "ghi_W_m2")}, dt_s=cond.dt_s, params=params,
        initial=initial_states(cond), t_warmup_s=t_warmup_s,
    )
    # the inputs, then every output that is not an input column, as one float block
    keep = [j for j, n in enumerate(res.output_names) if n not in cols]
    names = list(cols) + [res.output_names[j] for j in keep]
    block = np.empty((res.time_s.shape[0], len(names)))
    for j, v in enumerate(cols.values()):
        block[:, j] = v
    block[:, len(cols):] = res.outputs[0][:, keep]
    table = pd.DataFrame(block, index=_time_index(cond, cols["time_s"]), columns=names)
    return TripResult(table, energy_summary_MJ(res.summary_dict()), cond, model.structure())


def simulate_trip_batch(
    cond: TripConditions | None = None,
    *,
    params: Mapping[str, np.ndarray],
    ambient_temps_degC: Sequence[float] | None = None,
    model: VehicleModel | None = None,
    t_warmup_s: float = 900.0,
) -> pd.DataFrame:
    """Trip summaries for a batch of parameter sets at each ambient temperature.

    Parameters
    ----------
    params : name -> (N,) arrays of parameter values (N trips per ambient)
    ambient_temps_degC : ambient temperatures [degC]; default the one of ``cond``

    Returns
    -------
    DataFrame with one row per (ambient, set): ``ambient_temp_degC``, ``set``, the
    parameters and every :data:`SUMMARY_NAMES` column (J, s, degC).
    """
    cond = cond or TripConditions()
    model = model or VehicleModel()
    temps = [cond.ambient_temp_degC] if ambient_temps_degC is None else list(ambient_temps_degC)
    sizes = {np.size(v) for v in params.values()}
    if len(sizes) != 1:
        raise ConfigError(f"all batched parameters need the same length, got {sorted(sizes)}")
    n = sizes.pop()
    rows = []
    base = trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"])
    tables, inits = [], []
    for ta in temps:
        inp = base.copy()
        inp["ambient_temp_degC"] = float(ta)
        inp["sky_temp_degC"] = sky_temperature_degC(inp["ambient_temp_degC"].to_numpy())
        tables.append(inp)
        inits.append(initial_states(TripConditions(**{**cond.__dict__, "ambient_temp_degC": float(ta)})))
    # one multi-trip kernel call: the threads share the work of every ambient
    summaries = model.simulate_trips(tables, dt_s=cond.dt_s, params=params, initial=inits,
                                     t_warmup_s=t_warmup_s)
    for ta, summ in zip(temps, summaries, strict=True):
        df = pd.DataFrame(summ, columns=list(SUMMARY_NAMES))
        df.insert(0, "set", np.arange(n))
        df.insert(0, "ambient_temp_degC", float(ta))
        for k, v in params.items():
            df[k] = np.asarray(v, dtype=float)
        rows.append(df)
    return pd.concat(rows, ignore_index=True)


def p_grid(p1=(60.0, 80.0), p2=(45.0, 60.0), p3=(35.0, 50.0), n: int = 10) -> dict[str, np.ndarray]:
    """The n x n x n P1/P2/P3 calibration grid of §5.1.1 (equally spaced), keeping only
    P1 > P2 > P3 ordering meaningful (all combinations are returned, as in the thesis)."""
    a, b, c = np.meshgrid(np.linspace(*p1, n), np.linspace(*p2, n), np.linspace(*p3, n), indexing="ij")
    return {"P1_degC": a.ravel(), "P2_degC": b.ravel(), "P3_degC": c.ravel()}


__all__ = [
    "TripConditions", "TripResult", "simulate_trip", "simulate_trip_batch", "trip_inputs",
    "trip_input_arrays", "initial_states", "energy_summary_MJ", "p_grid", "YIDX", "kernel_trip",
    "total_energy_J",
]
