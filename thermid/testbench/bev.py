"""The battery-electric testbench fleet: a compact BEV with a PTC air heater, its drives
written as a data logger's text exports.

The vehicle is data (``thermid/vehicles/bev_compact/vehicle.yaml``): no engine, no coolant
loop, no catalyst; the heater's electric power ``P`` heats the cabin air through the
``ptc_air`` effect, ``eta_ptc P`` (there is no blower channel, so the supply-air path is
not modelled, and the truth recirculates the cabin air through the heater). The climate
control is a discrete PI controller on the cabin air temperature that sets the heater
power every ``CONTROL_PERIOD_S`` in ``PTC_STAGE_W`` stages (:func:`heater_schedule`); the
truth of a day is then one prescribed-mode run of the vehicle model with that power, so
the logged heater power is exactly the power the truth applied.

Days (:data:`BEV_DAYS`): cold evening drives at -10, -5 and 0 degC (the 0 degC drive is
held out of fits, :data:`BEV_HELD_OUT`), and a soak in ready mode (car on and occupied,
climate control off, the cabin cooling at -5 degC after leaving a 24 degC garage: every cabin
node starts at 24 degC). Each is written by
:func:`thermid.testbench.writers.logger_csv.write_logger_csv` (semicolon separator,
Latin-1, units in column names, a duplicated and a whitespace-different header, a cabin
sensor with a 10 degC floor, spikes). The heater power is a signal of the vehicle bus that
the logger's CAN input decodes and writes as the column ``Heizleistung [kW]`` (the vehicle
has no DBC of its own).

Library hidden effects of the simulator kinds (:data:`BEV_HIDDEN_KINDS`, e.g.
``infiltration``) can be switched on in the truth (``hidden=``, ``thermid testbench
make-sample --vehicle bev_compact --hidden infiltration``): the vehicle file's model does
not have them, so a fit misses them and the diagnosis should name them.

Units: temperatures [degC], powers [W], time [s].
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.atomic import atomic_write_bytes
from thermid.errors import ConfigError
from thermid.sim.cycles import load_cycle
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.sim.model import VehicleModel, vehicle_effects
from thermid.testbench.hidden_effects import HIDDEN_EFFECTS, get_hidden_effect
from thermid.testbench.truth import FleetVehicle
from thermid.testbench.writers.logger_csv import write_logger_csv
from thermid.testbench.writers.manifest import write_truth
from thermid.vehicles.spec import VehicleSpec, load_vehicle

__all__ = ["BEV_DAYS", "BEV_FLEET_IDS", "BEV_HELD_OUT", "BEV_HIDDEN_KINDS", "BEV_MODEL", "BevDay",
           "BevTrip", "bev_day", "bev_hidden_truth", "bev_truth_parameters", "heater_schedule", "make_bev_sample"]

BEV_MODEL = "bev_compact"
"""The built-in battery-electric vehicle."""
BEV_FLEET_IDS: tuple[str, ...] = ("E01", "E02")
"""Vehicle ids of the battery-electric fleet."""
CONTROL_PERIOD_S = 30
"""Period of the climate controller's heater-power decision [s]."""
PTC_STAGE_W = 250.0
"""Resolution of the heater power the controller sets [W] (PTC stages)."""
KP_W_K = 900.0
"""Proportional gain of the cabin temperature controller [W/K]."""
KI_W_K_S = 3.0
"""Integral gain of the cabin temperature controller [W/(K s)]."""
HEATER_START_S = 60
"""The climate control starts heating this long after the logger [s]."""
BEV_SPREAD_PARAMETERS: tuple[str, ...] = ("C_i", "C_m", "C_w", "UA_ew")
"""Parameters that differ between fleet vehicles (by the factors of
:class:`~thermid.testbench.truth.FleetVehicle`, :data:`~thermid.testbench.truth.FLEET_SPREAD`)."""
ETA_PTC_SPREAD = 0.04
"""Half-width of the uniform relative spread of each vehicle's true eta_ptc [-]."""
HV_NOMINAL_V = 360.0
"""Nominal pack voltage for the logged HV current [V] (Leaf/e-Golf class, estimate)."""
LV_LOAD_W = 300.0
"""12 V load the DC/DC draws from the pack while the car is on [W] (estimate)."""
BLOWER_MASS_FLOW_KG_S = 0.09
"""Air mass flow through the heater for the logged vent temperature [kg/s] (estimate;
not a model input: the vehicle has no blower channel)."""

BEV_DAYS: Mapping[str, Mapping[str, Any]] = {
    "cold_drive_m10": {"kind": "drive", "ambient_degC": -10.0, "cycles": ("udds", "udds"),
                       "duration_s": 2400, "date": "2026-01-20", "local_start": "17:30:00"},
    "cold_drive_m5": {"kind": "drive", "ambient_degC": -5.0, "cycles": ("udds", "hwfet"),
                      "duration_s": 2100, "date": "2026-01-21", "local_start": "17:40:00"},
    "cold_drive_0": {"kind": "drive", "ambient_degC": 0.0, "cycles": ("udds",),
                     "duration_s": 1369, "date": "2026-01-22", "local_start": "17:20:00"},
    "ready_soak_m5": {"kind": "soak", "ambient_degC": -5.0, "duration_s": 2400,
                      "date": "2026-01-23", "local_start": "18:00:00", "cabin_start_degC": 24.0},
}
"""The fleet's days: name -> kind (``drive`` or ``soak``), ambient [degC], drive cycles,
length [s], local date and start time (Europe/Berlin, after dark: no sun)."""
BEV_HELD_OUT: tuple[str, ...] = ("cold_drive_0",)
"""Days held out of the fits (validation)."""


def _rng(seed: int, *names: str) -> np.random.Generator:
    key = zlib.crc32("/".join(names).encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))


def bev_truth_parameters(vehicle_id: str, fleet_seed: int = 0,
                         spec: VehicleSpec | None = None) -> dict[str, float]:
    """True parameter values of one fleet vehicle [their units]: the vehicle's priors
    (``vehicle.yaml``) times the fleet factors of :class:`~thermid.testbench.truth.FleetVehicle`
    (+-5 %) on :data:`BEV_SPREAD_PARAMETERS` and eta_ptc within +-:data:`ETA_PTC_SPREAD`;
    the geometry-based conductances ``UA_im``, ``UA_iw`` stay at their priors."""
    spec = spec or load_vehicle(BEV_MODEL)
    values = dict(spec.parameter_values())
    f = FleetVehicle(vehicle_id, fleet_seed).factors()
    for k in BEV_SPREAD_PARAMETERS:
        values[k] = values[k] * f[k]
    u = _rng(fleet_seed, "bev", vehicle_id, "eta_ptc").uniform(-1.0, 1.0)
    values["eta_ptc"] = values["eta_ptc"] * (1.0 + ETA_PTC_SPREAD * u)
    return values


def _speed(cycles: Sequence[str], duration_s: int) -> np.ndarray:
    v = np.concatenate([np.asarray(load_cycle(c).resample(1.0).speed_m_s, float) for c in cycles])
    if v.size < duration_s:
        v = np.concatenate([v, np.zeros(duration_s - v.size)])
    return v[:duration_s]


def _traction_W(v: np.ndarray) -> np.ndarray:
    """Pack power for traction [W] of a 1600 kg compact BEV (estimates: C_d A 0.70 m^2,
    rolling resistance 0.010, drive efficiency 0.85, 60 % of braking power recovered)."""
    a = np.gradient(v) if v.size > 1 else np.zeros_like(v)
    force = 1600.0 * a + 0.5 * 1.25 * 0.70 * v**2 + 1600.0 * 9.81 * 0.010 * (v > 0.1)
    p = force * v
    return np.where(p >= 0.0, p / 0.85, 0.6 * p)


def heater_schedule(model: VehicleModel, inputs: Mapping[str, np.ndarray],
                    initial: Mapping[str, float], setpoint_degC: float, p_max_W: float, *,
                    start_s: int = HEATER_START_S, n_sub: int = 2) -> np.ndarray:
    """Heater power [W] per 1 s sample from a discrete PI controller on the cabin air.

    Every :data:`CONTROL_PERIOD_S` the controller reads the cabin air temperature and sets
    ``P = clip(KP (T_set - T_i) + I, 0, p_max)`` rounded to :data:`PTC_STAGE_W` (the
    integral ``I`` is clamped to ``[0, p_max]``: no wind-up); the model runs the period
    with that power held, in prescribed mode. Zero before ``start_s`` [s] (the climate
    control starts after the logger) and wherever ``vehicle_on`` is 0.
    """
    n = len(inputs["ambient_temp_degC"])
    power = np.zeros(n)
    von = np.asarray(inputs.get("vehicle_on", np.ones(n)), float)
    state = dict(initial)
    integral = 0.0
    for k0 in range(0, n, CONTROL_PERIOD_S):
        k1 = min(k0 + CONTROL_PERIOD_S, n)
        err = setpoint_degC - state["cabin_air_temp_degC"] if k0 >= start_s else 0.0
        integral = float(np.clip(integral + KI_W_K_S * err * (k1 - k0), 0.0, p_max_W))
        p = float(np.clip(KP_W_K * err + integral, 0.0, p_max_W))
        power[k0:k1] = np.round(p / PTC_STAGE_W) * PTC_STAGE_W * (von[k0:k1] > 0.5)
        rows = slice(k0, min(k1 + 1, n))
        chunk = {k: np.asarray(v, float)[rows] for k, v in inputs.items()}
        chunk["heater_power_W"] = np.r_[power[k0:k1], power[k1 - 1:k1]][: rows.stop - rows.start]
        res = model.simulate(chunk, dt_s=1.0, n_sub=n_sub, initial=state)
        last = res.outputs[0, -1]
        if k1 < n:
            state = {s: float(last[res.output_names.index(s)]) for s in state}
    return power


@dataclass(frozen=True)
class BevDay:
    """One simulated BEV day.

    Attributes
    ----------
    name : day name (a key of :data:`BEV_DAYS`)
    vehicle_id : fleet vehicle id
    truth : 1 Hz truth table: ``time_s`` [s], ``time_utc``, the logged channels
        (canonical names and units) and the model states ``truth_*_temp_degC``
    meta : JSON-ready truth (parameters, effects, options)
    """

    name: str
    vehicle_id: str
    truth: pd.DataFrame
    meta: dict[str, Any]


BEV_HIDDEN_KINDS: tuple[str, ...] = ("sim", "parameter")
"""Kinds of library hidden effects (:data:`~thermid.testbench.hidden_effects.HIDDEN_EFFECTS`)
the battery-electric truth can carry: extra simulator effects and scaled parameters (the
logger's sensors and the rich multi-zone truth are the Volt fleet's)."""


def bev_hidden_truth(hidden: Sequence[str]) -> tuple[tuple[str, ...], dict[str, float],
                                                     dict[str, float]]:
    """(extra truth effects, truth parameter values [their units], parameter multipliers
    [-]) of library hidden effects on the BEV truth.

    Raises
    ------
    ConfigError
        An unknown hidden effect, or one of a kind the BEV truth cannot carry
        (:data:`BEV_HIDDEN_KINDS`), named with the ones it can.
    """
    effs: list[str] = []
    values: dict[str, float] = {}
    scale: dict[str, float] = {}
    for n in dict.fromkeys(hidden):
        h = get_hidden_effect(n)
        if not set(h.kinds) <= set(BEV_HIDDEN_KINDS):
            ok = sorted(e.name for e in HIDDEN_EFFECTS.values()
                        if set(e.kinds) <= set(BEV_HIDDEN_KINDS) and e.family == "cabin")
            raise ConfigError(f"hidden effect {n!r} is of kind {'+'.join(h.kinds)}, which the "
                              f"{BEV_MODEL} truth cannot carry; use one of {', '.join(ok)}")
        effs += [e for e in h.sim_effects if e not in effs]
        values.update(h.parameters)
        for k, f in h.parameter_scale.items():
            scale[k] = scale.get(k, 1.0) * f
    return tuple(effs), values, scale


def bev_day(name: str, vehicle_id: str = "E01", *, fleet_seed: int = 0, seed: int = 0,
            duration_s: int | None = None, tz: str = "Europe/Berlin",
            hidden: Sequence[str] = ()) -> BevDay:
    """Simulate one day of the battery-electric fleet.

    Parameters
    ----------
    name : a key of :data:`BEV_DAYS`
    vehicle_id : fleet vehicle id (seeds its parameters)
    fleet_seed : seed of the fleet's parameters [-]
    seed : seed of the sensor-position deviations [-]
    duration_s : truncate the day to this length [s] (tests)
    tz : zone of the local start time
    hidden : library hidden effects in the truth (:func:`bev_hidden_truth`, e.g.
        ``("infiltration",)``); the fitted vehicle model does not have them
    """
    if name not in BEV_DAYS:
        raise ConfigError(f"unknown BEV day {name!r}; known: {list(BEV_DAYS)}")
    opt = dict(BEV_DAYS[name])
    spec = load_vehicle(BEV_MODEL)
    n = int(duration_s or opt["duration_s"])
    amb = np.full(n, float(opt["ambient_degC"]))
    drive = opt["kind"] == "drive"
    v = _speed(opt["cycles"], n) if drive else np.zeros(n)
    inputs = {"ambient_temp_degC": amb, "vehicle_speed_m_s": v, "occupants": np.ones(n),
              "vehicle_on": np.ones(n)}
    t0 = float(opt.get("cabin_start_degC", opt["ambient_degC"]))  # soaked: every cabin node at t0
    initial = {"cabin_air_temp_degC": t0, "interior_mass_temp_degC": t0, "walls_temp_degC": t0,
               "hv_battery_temp_degC": float(amb[0]) + 8.0}
    params = bev_truth_parameters(vehicle_id, fleet_seed, spec)
    extra, hidden_values, hidden_scale = bev_hidden_truth(hidden)
    params.update(hidden_values)
    effects = vehicle_effects(spec, cabin_only=True)
    effects = effects + tuple(e for e in extra if e not in effects)
    model = VehicleModel.for_vehicle(spec, effects=effects, control="prescribed").with_parameters(**params)
    if hidden_scale:
        base = model.parameters.values()
        params.update({k: float(base[k]) * f for k, f in hidden_scale.items()})
        model = model.with_parameters(**params)
    p_max = float(next(h.max_power_W for h in spec.heaters if h.kind == "ptc_air") or 5500.0)
    setpoint = 22.0
    if drive:
        power = heater_schedule(model, inputs, initial, setpoint, p_max)
    else:
        power = np.zeros(n)
    res = model.simulate({**inputs, "heater_power_W": power}, dt_s=1.0, n_sub=2, initial=initial)
    out = res.frame()
    ti = out["cabin_air_temp_degC"].to_numpy()
    start = pd.Timestamp(f"{opt['date']} {opt['local_start']}").tz_localize(tz).tz_convert("UTC")
    rng = _rng(seed, "bev", vehicle_id, name, "positions")
    strat = power / 1000.0  # head-to-foot stratification ~1 K per kW of heating
    d_ip = 0.15 * strat + rng.normal(0.0, 0.02)
    p_trac = _traction_W(v)
    heat_in = params["eta_ptc"] * power
    truth = pd.DataFrame({
        "time_s": np.arange(n, dtype=float),
        "time_utc": start + pd.to_timedelta(np.arange(n), unit="s"),
        "vehicle_speed_m_s": v,
        "ambient_temp_degC": amb,
        "heater_power_W": power,
        "cabin_front_head_temp_degC": ti + 0.6 * strat,
        "cabin_rear_head_temp_degC": ti + 0.3 * strat,
        "cabin_ip_temp_degC": ti + d_ip,
        "cabin_footwell_temp_degC": ti - d_ip,
        "supply_air_temp_degC": ti + heat_in / (BLOWER_MASS_FLOW_KG_S * CP_AIR_J_KG_K),
        "hv_battery_current_A": (p_trac + power + LV_LOAD_W) / HV_NOMINAL_V,
        "vehicle_on": np.ones(n),
        "occupants": np.ones(n),
        "truth_cabin_air_temp_degC": ti,
        "truth_interior_mass_temp_degC": out["interior_mass_temp_degC"].to_numpy(),
        "truth_walls_temp_degC": out["walls_temp_degC"].to_numpy(),
    })
    meta = {
        "scenario": f"bev_{opt['kind']}", "day": name, "vehicle_model": BEV_MODEL,
        "vehicle": {"vehicle_id": vehicle_id, "fleet_seed": fleet_seed},
        "options": {k: (list(x) if isinstance(x, tuple) else x) for k, x in opt.items()},
        "model": {**model.structure(), "n_sub": 2,
                  "parameters": {k: float(x) for k, x in model.parameters.values().items()}},
        "truth_parameters": params, "initial": initial, "setpoint_degC": setpoint,
        "duration_s": float(n), "held_out": name in BEV_HELD_OUT,
        "hidden_effects": list(dict.fromkeys(hidden)),
        "heater_energy_J": float(power.sum()),
    }
    return BevDay(name, vehicle_id, truth, meta)


@dataclass(frozen=True)
class BevTrip:
    """One trip written by :func:`make_bev_sample`.

    Attributes
    ----------
    vehicle_id, day : identifiers
    csv_path, mapping_path : the logger export and its mapping
    truth_path : the truth parquet (``<out>/_truth/<vehicle_id>/<day>.parquet``)
    duration_s : length [s]
    held_out : held out of fits
    """

    vehicle_id: str
    day: str
    csv_path: Path
    mapping_path: Path
    truth_path: Path
    duration_s: float
    held_out: bool


def make_bev_sample(out: str | Path, seed: int = 0, vehicles: Sequence[str] = BEV_FLEET_IDS,
                    days: Sequence[str] | None = None, *, duration_s: int | None = None,
                    fleet_seed: int = 0, hidden: Sequence[str] = ()) -> list[BevTrip]:
    """Write the battery-electric fleet as logger exports, one per trip.

    Layout: ``<out>/<vehicle_id>/Fahrt_<day>.csv`` with ``Fahrt_<day>.mapping.yaml`` beside
    it (import them with ``thermid import <csv>... --mapping <mapping> --vehicle
    bev_compact --vehicle-id <vehicle_id>``), the truth in
    ``<out>/_truth/<vehicle_id>/<day>.parquet`` and ``.json``. The same seed gives
    byte-identical files.

    Parameters
    ----------
    out : output root
    seed : seed of the logger noise, floor and spikes and of the sensor positions [-]
    vehicles : fleet vehicle ids
    days : day names (default all of :data:`BEV_DAYS`)
    duration_s : truncate every day to this length [s] (tests)
    fleet_seed : seed of the vehicles' parameters [-]
    hidden : library hidden effects on every day's truth (:func:`bev_day`)
    """
    out = Path(out)
    bev_hidden_truth(hidden)  # an unknown or unsupported effect fails before any file
    names = list(days) if days is not None else list(BEV_DAYS)
    unknown = [d for d in names if d not in BEV_DAYS]
    if unknown:
        raise ConfigError(f"unknown BEV days {unknown}; known: {list(BEV_DAYS)}")
    trips = []
    for vid in vehicles:
        for name in names:
            day = bev_day(name, vid, fleet_seed=fleet_seed, seed=seed, duration_s=duration_s,
                          hidden=hidden)
            s = (int(seed) * 1_000_003 + zlib.crc32(f"{vid}/{name}".encode())) % (2**31 - 1)
            w = write_logger_csv(out / vid / f"Fahrt_{name}.csv", day.truth, seed=s)
            tp = out / "_truth" / vid / f"{name}.parquet"
            tp.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(tp, day.truth.to_parquet(index=False))
            write_truth(out, vid, name, {**day.meta, "logger": {
                "floor_degC": w.floor_degC, "floor_rows": int(w.floor_rows.size),
                "spikes": [list(x) for x in w.spikes]}})
            trips.append(BevTrip(vid, name, w.csv_path, w.mapping_path, tp,
                                 float(len(day.truth)), name in BEV_HELD_OUT))
    return trips
