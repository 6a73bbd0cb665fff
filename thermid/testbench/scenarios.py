"""One synthetic test day per thesis test: manifest + 1 Hz truth + truth metadata.

Each scenario is a function ``(seed, vehicle, effects, **options) -> ScenarioDay``
(a named 4-tuple ``manifest, truth, truth_meta, flowbench``) that simulates the truth
vehicle (:mod:`thermid.testbench.truth`) under the conditions of a test in the thesis.
The day writer (:func:`thermid.testbench.writers.write_day`) turns it into raw files;
:func:`thermid.testbench.fleet.make_day` does both.

=================  =========================================  ==========  =====================
scenario           thesis test                                duration    control / bus
=================  =========================================  ==========  =====================
``thermal_mass``   indoor heater 1 h on / 1 h off, §2.5, §4.1  2 h 05 min  prescribed / off
``flow_bench``     blower on the orifice bench, §2.4, §4.2     (no series) - / none
``solar_soak``     24 h parked at KRC on a clear day, §4.3     24 h        integrated, off / off
``coolant_cruise`` 20 or 55 mph cruise, engine off, §4.4       40 min      prescribed / drive
``cold_mtudc``     MTUDC cold start at -4 / -10 degC, §4.4-5.1 45 min      integrated / drive
``catalyst``       catalyst heat-up then cool-down, §4.5       45 min      prescribed / drive
``hot_ac``         UDDS x2 in sun at 22-41 degC, §4.7          46 min      integrated / drive
``anl_dyno``       ANL UDDS+HWFET+US06, -7/24/38 degC, Tab 2.4 56 min      integrated / drive
=================  =========================================  ==========  =====================

Conventions
-----------
- Control ``prescribed`` (a replay of known HVAC and engine states) where the thesis
  test fixes them (heater schedule, engine off, engine on then off); ``integrated``
  (the §3.4 controller) where the car decided.
- Bus profiles (:data:`thermid.testbench.truth.BUS_PROFILES`): a parked, switched-off
  car logs only the body controller's single-wire messages (outside air, bulk cabin
  estimate, sun sensor); driving logs every channel.
- Indoors (lab, dyno cell) there is no sun, the sky temperature equals the air
  temperature and no weather-station file is written. Outdoors the site's station
  logs GHI (pvlib clear sky times a cloudiness factor), air temperature and albedo; the
  truth's sky follows the same cloud cover: the factor is the clear-sky index, its cloud
  fraction and the sky temperature those of Crawford & Duchon (clf = 1 - kc, cloudy
  emissivity) (:func:`thermid.sim.solar.sky_temperature_with_cloud_degC`). The model is not
  told the cloud cover: it estimates it from the logged GHI.
- The day seed only drives measurement noise (in the writer) and the small indoor
  temperature drift; vehicle parameters come from :class:`FleetVehicle`.
- The ANL dyno days carry ``America/Chicago`` (Lemont, IL); all others
  ``America/Detroit`` (Houghton, MI).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.orifice import orifice_mass_flow
from thermid.sim.blower import VENT_MODES, air_density_kg_m3
from thermid.sim.cycles import MPH_TO_M_S, load_cycle
from thermid.sim.geometry import GASOLINE_LHV_J_KG
from thermid.sim.model import VehicleModel
from thermid.sim.powertrain import (
    ENGINE_MAP_EFFICIENCY,
    ENGINE_MAP_POWER_W,
    battery_power_W,
    traction_power_W,
    vehicle_params,
)
from thermid.sim.solar import (
    cabin_solar_inputs,
    clear_sky_ghi,
    cloud_fraction_from_clearsky_index,
    sky_temperature_with_cloud_degC,
    sun_position,
)
from thermid.testbench.hidden_effects import apply_hidden_effects
from thermid.testbench.truth import (
    TRUTH_N_SUB,
    CabinNonUniformity,
    FleetVehicle,
    check_finite,
    simulate_truth,
    summarise_series,
    truth_table,
)
from thermid.testbench.writers.flowbench import ORIFICE_BORE_M, PIPE_DIAMETER_M

__all__ = [
    "SITES",
    "LOGGERS",
    "ScenarioDay",
    "SCENARIOS",
    "SCENARIO_NAMES",
    "DAYS",
    "DEFAULT_DAYS",
    "SAMPLE_DAYS",
    "thermal_mass",
    "flow_bench",
    "solar_soak",
    "coolant_cruise",
    "cold_mtudc",
    "catalyst",
    "hot_ac",
    "anl_dyno",
    "build_day",
    "true_orifice_dp_Pa",
]

SITES: Mapping[str, dict[str, Any]] = MappingProxyType({
    "apsrc": {"name": "MTU APSRC", "latitude_deg": 47.1211, "longitude_deg": -88.5694,
              "altitude_m": 200.0, "timezone": "America/Detroit"},
    "krc": {"name": "Keweenaw Research Center", "latitude_deg": 47.17, "longitude_deg": -88.49,
            "altitude_m": 335.0, "timezone": "America/Detroit"},
    "anl": {"name": "ANL APRF", "latitude_deg": 41.715, "longitude_deg": -87.982,
            "altitude_m": 220.0, "timezone": "America/Chicago"},
})
"""Test sites: MTU APS Research Center (Houghton, MI), Keweenaw Research Center
(Calumet, MI; §2.3, §4.3) and Argonne's Advanced Powertrain Research Facility (Lemont,
IL; §2.7). Latitude/longitude [deg], altitude [m]."""

LOGGERS: Mapping[str, str] = MappingProxyType({
    "EL-USB-TC_IP": "instrument_panel",
    "EL-USB-TC_FH": "front_head",
    "EL-USB-TC_RH": "rear_head",
    "EL-USB-TC_FW": "footwell",
    "EL-USB-TC_RS": "rear_shelf",
})
"""The five Lascar EasyLog cabin loggers (Table 2.2) and their positions (Fig. 4.3)."""


class ScenarioDay(NamedTuple):
    """A simulated test day before writing.

    Attributes
    ----------
    manifest : ``testday.yaml`` fields
    truth : 1 Hz truth table (:func:`thermid.testbench.truth.truth_table`)
    truth_meta : JSON-ready truth (parameters, effects, options, truth series)
    flowbench : true flow-bench operating points (``flow_bench`` only), else None
    """

    manifest: dict[str, Any]
    truth: pd.DataFrame
    truth_meta: dict[str, Any]
    flowbench: pd.DataFrame | None


# ------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------
def _tag(x: float) -> str:
    """-10 -> "m10", 24 -> "24", 2.5 -> "2p5"."""
    s = f"{abs(x):g}".replace(".", "p")
    return f"m{s}" if x < 0 else s


def _start_utc(date: str, local_time: str, tz: str) -> pd.Timestamp:
    return pd.Timestamp(f"{date} {local_time}").tz_localize(tz).tz_convert("UTC")


def _local_hms(start_utc: pd.Timestamp, offset_s: float, tz: str) -> str:
    return (start_utc + pd.Timedelta(seconds=offset_s)).tz_convert(tz).strftime("%H:%M:%S")


def _solar(index: pd.DatetimeIndex, ghi: np.ndarray, site: Mapping[str, Any], heading_deg: float,
           albedo: float) -> dict[str, np.ndarray]:
    sol = cabin_solar_inputs(index, ghi, site["latitude_deg"], site["longitude_deg"], heading_deg,
                             albedo, altitude_m=site["altitude_m"])
    return {"solar_wall_W": sol["solar_wall_W"].to_numpy(), "solar_glass_W": sol["solar_glass_W"].to_numpy(),
            "sun_elevation_deg": sol["sun_elevation_deg"].to_numpy()}


def _index(start: pd.Timestamp, n: int) -> pd.DatetimeIndex:
    return pd.DatetimeIndex(start + pd.to_timedelta(np.arange(n, dtype=float), unit="s"))


def _outdoor(start: pd.Timestamp, n: int, site: Mapping[str, Any], heading_deg: float,
             cloud_factor: float, ambient_degC: np.ndarray, albedo: float = 0.2,
             step_s: int = 60) -> dict[str, np.ndarray]:
    """Clear-sky GHI times ``cloud_factor``, the cabin solar inputs [W m^-2, W, deg] and
    the sky temperature ``sky_temp_degC`` [degC] under that cloud cover.

    ``cloud_factor`` is the clear-sky index; the truth's cloud fraction is
    :func:`~thermid.sim.solar.cloud_fraction_from_clearsky_index` of it, all day and night, and the sky temperature that of
    :func:`~thermid.sim.solar.sky_temperature_with_cloud_degC` at ``ambient_degC`` (1 s
    grid) [degC]. Sun position and irradiance are computed every ``step_s`` seconds and
    interpolated linearly to the 1 s grid (they are smooth; this keeps a 24 h day cheap)."""
    tc = np.arange(0.0, n + step_s, float(step_s))
    idx = _index(start, 1)[0] + pd.to_timedelta(tc, unit="s")
    idx = pd.DatetimeIndex(idx)
    ghi_c = np.clip(clear_sky_ghi(idx, site["latitude_deg"], site["longitude_deg"], site["altitude_m"]),
                    0.0, None) * float(cloud_factor)
    if np.any(ghi_c > 0):
        sol = _solar(idx, ghi_c, site, heading_deg, albedo)
    else:
        sp = sun_position(idx, site["latitude_deg"], site["longitude_deg"], site["altitude_m"])
        z = np.zeros(tc.size)
        sol = {"solar_wall_W": z, "solar_glass_W": z, "sun_elevation_deg": sp["elevation_deg"].to_numpy()}
    t = np.arange(n, dtype=float)
    out = {"ghi_W_m2": np.interp(t, tc, ghi_c), "albedo": np.full(n, albedo)}
    out.update({k: np.interp(t, tc, v) for k, v in sol.items()})
    out["sky_temp_degC"] = sky_temperature_with_cloud_degC(
        ambient_degC, cloud_fraction_from_clearsky_index(float(cloud_factor)))
    return out


def _speed_trace(cycles: Sequence[str], pause_s: float, duration_s: float | None) -> np.ndarray:
    parts: list[np.ndarray] = []
    for i, c in enumerate(cycles):
        cyc = load_cycle(c).resample(1.0)
        parts.append(np.asarray(cyc.speed_m_s, float))
        if i < len(cycles) - 1 and pause_s > 0:
            parts.append(np.zeros(int(pause_s)))
    v = np.concatenate(parts)
    if duration_s is not None:
        v = v[: int(duration_s)]
    return v


def _cruise(speed_m_s: float, duration_s: float, ramp_s: float = 30.0) -> np.ndarray:
    n = int(duration_s)
    t = np.arange(n, dtype=float)
    up = np.clip(t / ramp_s, 0.0, 1.0)
    down = np.clip((n - 1 - t) / ramp_s, 0.0, 1.0)
    return speed_m_s * np.minimum(up, down)


def _traction_W(v: np.ndarray) -> np.ndarray:
    a = np.gradient(v) if v.size > 1 else np.zeros_like(v)
    return battery_power_W(traction_power_W(v, a, 0.0, vehicle_params()), vehicle_params(), aux_W=0.0)


def _engine_for(p_trac_W: np.ndarray, engine_on: np.ndarray, model: VehicleModel) -> dict[str, np.ndarray]:
    """Engine speed [rpm] and fuel flow [kg s^-1] of a running engine, same map as the
    integrated controller (minimum output ``P_engine_min_W``; no cold-start penalty)."""
    p = model.parameters
    pe = np.clip(np.maximum(p_trac_W, 0.0), p["P_engine_min_W"].value, p["P_engine_max_W"].value)
    eff = np.interp(pe, np.asarray(ENGINE_MAP_POWER_W, float), np.asarray(ENGINE_MAP_EFFICIENCY, float))
    rpm = p["rpm_idle"].value + p["rpm_per_kW"].value * pe / 1000.0
    mf = p["m_fuel_idle_kg_s"].value + pe / (np.maximum(eff, 0.05) * GASOLINE_LHV_J_KG)
    on = engine_on > 0.5
    return {"engine_on": on.astype(float), "engine_speed_rpm": np.where(on, rpm, 0.0),
            "fuel_rate_kg_s": np.where(on, mf, 0.0), "engine_power_W": np.where(on, pe, 0.0)}


def _manifest(vehicle: str, test_day: str, date: str, site: Mapping[str, Any], scenario: str, *,
              heading_deg: float, occupants: int, setpoint_degC: float, notes: str,
              loggers: Mapping[str, str] | None = None, test_heater: list | None = None,
              indoors: bool = False) -> dict[str, Any]:
    m: dict[str, Any] = {
        "schema_version": 1,
        "vehicle_id": vehicle,
        "vehicle_model": "volt_gen2",
        "test_day": test_day,
        "date": date,
        "timezone": site["timezone"],
        "site": {k: site[k] for k in ("name", "latitude_deg", "longitude_deg", "altitude_m")},
        "heading_deg": float(heading_deg),
        "occupants": int(occupants),
        "setpoint_degC": float(setpoint_degC),
        "scenario": scenario,
        "can_channels": {1: "hs", 2: "sw"},
        "loggers": dict(LOGGERS if loggers is None else loggers),
        "clock_offsets_s": {},
        "indoors": bool(indoors),
        "notes": notes,
    }
    if test_heater:
        m["test_heater"] = test_heater
    return m


def _run(
    *, scenario: str, day_name: str, date: str, local_start: str, site: Mapping[str, Any],
    vehicle: str, effects: Sequence[str], fleet_seed: int, control: str,
    inputs: dict[str, np.ndarray], initial: Mapping[str, float], bus_profile: str,
    weather: bool, heading_deg: float, occupants: int, setpoint_degC: float, notes: str,
    options: Mapping[str, Any], vent_mode: float = 0.0, fan_setting: np.ndarray | None = None,
    test_heater: list | None = None, extra: Mapping[str, np.ndarray] | None = None,
    nonuniformity: CabinNonUniformity | None = None, indoors: bool | None = None,
) -> ScenarioDay:
    """Simulate the truth vehicle on ``inputs`` and assemble the day (``nonuniformity``:
    cabin position coefficients, default :class:`CabinNonUniformity`; ``indoors``:
    manifest flag, default ``not weather``)."""
    applied = apply_hidden_effects(effects)
    fv = FleetVehicle(vehicle, fleet_seed)
    model = fv.model(applied.sim_effects, control=control, parameters=applied.parameters,
                     parameter_scale=applied.parameter_scale)
    start = _start_utc(date, local_start, site["timezone"])
    n = len(inputs["ambient_temp_degC"])
    sim_in = {k: np.asarray(v, float) for k, v in inputs.items()
              if k not in ("ghi_W_m2", "albedo", "sun_elevation_deg")}
    sim, summary = simulate_truth(model, sim_in, initial=initial)
    inp = pd.DataFrame({k: np.broadcast_to(np.asarray(v, float), (n,)) for k, v in inputs.items()})
    truth = truth_table(
        sim, inp, start_utc=start, model=model, bus_profile=bus_profile, vent_mode=vent_mode,
        weather=weather, sun_elevation_deg=inputs.get("sun_elevation_deg", -90.0),
        fan_setting=fan_setting, truth_options=applied.truth_options, extra=extra,
        nonuniformity=nonuniformity,
    )
    check_finite(truth)
    test_day = f"{date}_{day_name}"
    manifest = _manifest(vehicle, test_day, date, site, scenario, heading_deg=heading_deg,
                         occupants=occupants, setpoint_degC=setpoint_degC, notes=notes,
                         test_heater=test_heater,
                         indoors=(not weather) if indoors is None else bool(indoors))
    pos_cols = [c for c in truth.columns if c.startswith("cabin_") and c.endswith("_temp_degC")]
    meta = {
        "scenario": scenario,
        "day": day_name,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()},
        "vehicle": {"vehicle_id": vehicle, "fleet_seed": fleet_seed, "factors": fv.factors(),
                    "blower_curve": fv.blower_curve().to_dict()},
        "hidden_effects": list(applied.names),
        "truth_options": dict(applied.truth_options),
        "model": {**model.structure(), "n_sub": TRUTH_N_SUB,
                  "parameters": {k: float(v) for k, v in model.parameters.values().items()}},
        "initial": {k: float(v) for k, v in initial.items()},
        "duration_s": float(n),
        "bus_profile": bus_profile,
        "summary": summary,
        "cabin_mean_minus_model_degC": float(np.mean(truth[pos_cols].mean(axis=1)
                                                     - truth["truth_cabin_air_temp_degC"])),
        "series_60s": summarise_series(truth, [
            "truth_cabin_air_temp_degC", "truth_interior_mass_temp_degC", "truth_walls_temp_degC",
            "truth_coolant_temp_degC", *pos_cols]),
    }
    return ScenarioDay(manifest, truth, meta, None)


def _prescribed_hvac_off(n: int) -> dict[str, np.ndarray]:
    z = np.zeros(n)
    return {k: z for k in ("supply_mass_flow_kg_s", "supply_air_temp_degC", "fuel_rate_kg_s",
                           "engine_on", "engine_speed_rpm", "coolant_heat_draw_W",
                           "heater_to_coolant_W", "heater_on", "blower_flow_m3_s",
                           "battery_heater_W", "hv_battery_current_A", "heater_power_W",
                           "compressor_power_W")}


def _fresh_air(n: int, ambient: np.ndarray, fan: float, fv: FleetVehicle, engine_on: np.ndarray
               ) -> dict[str, np.ndarray]:
    """Blower at ``fan`` on fresh air, heater and A/C off: supply = ambient air."""
    curve = fv.blower_curve()
    vol = np.where(engine_on > 0.5, curve.volume_flow_m3_s(fan, "face", True),
                   curve.volume_flow_m3_s(fan, "face", False)) * np.ones(n)
    return {"blower_flow_m3_s": vol, "supply_mass_flow_kg_s": air_density_kg_m3(ambient) * vol,
            "supply_air_temp_degC": ambient.copy()}


# ------------------------------------------------------------------------------------
# scenarios
# ------------------------------------------------------------------------------------
def thermal_mass(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    heater_W: float = 1000.0, lead_s: float = 300.0, heat_s: float = 3600.0, cool_s: float = 3600.0,
    ambient_degC: float = 20.0, drift_K: float = 0.3, date: str = "2026-02-10",
    fleet_seed: int = 0, uniform_cabin: bool = False, room_thermometer: bool = False,
) -> ScenarioDay:
    """Cabin thermal-mass characterisation (§2.5, §4.1): stationary, indoors, vehicle off,
    doors shut, no occupants; a known resistive heater 1 h on, then 1 h off.

    With ``uniform_cabin=True`` and no hidden effects the truth has exactly the structure
    of the fitted cabin model (Eq. (3.1)-(3.3), one well-mixed air node: every EasyLog
    position sees T_i, :meth:`CabinNonUniformity.uniform`); only the measurement chain
    (probe lag, noise, resolution, logger clocks, CAN quantisation) stays. The default
    ``False`` keeps the stratified cabin of :class:`CabinNonUniformity`.

    With ``room_thermometer=True`` the lab air temperature is also logged by a station
    file (TOA5, 1 min averages, the weather-station writer; GHI 0, albedo 0.2) while
    the manifest stays ``indoors``; the ingest then has a room temperature better than
    the car's outside-air sensor, whose CAN signal ``OtsAirTmp`` has a 0.5 K quantum
    (comparable to the whole lab drift). Default ``False``: no station file indoors.

    Parameters
    ----------
    seed : day seed (phase of the slow lab temperature drift)
    vehicle : fleet vehicle id
    effects : hidden effects (:data:`thermid.testbench.hidden_effects.HIDDEN_EFFECTS`)
    heater_W : heater power [W] (manifest ``test_heater``)
    lead_s, heat_s, cool_s : baseline before, heater on, after [s]
    ambient_degC : lab air temperature [degC]; drifts by +-``drift_K`` [K] over 4 h
    date : ISO date
    fleet_seed : seed of the fleet parameters
    uniform_cabin : well-mixed truth cabin (see above)
    room_thermometer : log the lab air temperature in a station file (see above)
    """
    n = int(lead_s + heat_s + cool_s)
    t = np.arange(n, dtype=float)
    phase = float(np.random.default_rng(np.random.SeedSequence([int(seed), 11])).uniform(0, 2 * np.pi))
    amb = ambient_degC + drift_K * np.sin(2 * np.pi * t / 14400.0 + phase)
    heater = np.where((t >= lead_s) & (t < lead_s + heat_s), float(heater_W), 0.0)
    inputs = {"ambient_temp_degC": amb, "sky_temp_degC": amb, "vehicle_on": np.zeros(n),
              "test_heater_power_W": heater, "occupants": np.zeros(n), **_prescribed_hvac_off(n)}
    site = SITES["apsrc"]
    start = _start_utc(date, "09:55:00", site["timezone"])
    sched = [{"start_local": _local_hms(start, lead_s, site["timezone"]),
              "end_local": _local_hms(start, lead_s + heat_s, site["timezone"]), "power_W": float(heater_W)}]
    a0 = float(amb[0])
    initial = {k: a0 for k in ("cabin_air_temp_degC", "interior_mass_temp_degC", "walls_temp_degC",
                               "coolant_temp_degC", "heater_loop_temp_degC", "catalyst_temp_degC",
                               "hv_battery_temp_degC")}
    return _run(
        scenario="thermal_mass", day_name="thermal_mass", date=date, local_start="09:55:00",
        site=site, vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, control="prescribed",
        inputs=inputs, initial=initial, bus_profile="vehicle_off", weather=bool(room_thermometer),
        indoors=True, heading_deg=0.0, occupants=0, setpoint_degC=22.0, test_heater=sched,
        notes=(f"Indoor cabin thermal-mass test (thesis 2.5, 4.1): vehicle off, doors shut, "
               f"{heater_W:g} W resistive heater {heat_s / 3600:g} h on then {cool_s / 3600:g} h off."),
        options={"heater_W": heater_W, "lead_s": lead_s, "heat_s": heat_s, "cool_s": cool_s,
                 "ambient_degC": ambient_degC, "drift_K": drift_K,
                 **({"uniform_cabin": True} if uniform_cabin else {}),
                 **({"room_thermometer": True} if room_thermometer else {})},
        nonuniformity=CabinNonUniformity.uniform() if uniform_cabin else None,
    )


def true_orifice_dp_Pa(mass_flow_kg_s: np.ndarray, *, air_temp_degC: float = 21.0,
                       pressure_Pa: float = 98900.0, bore_m: float = ORIFICE_BORE_M,
                       pipe_m: float = PIPE_DIAMETER_M) -> np.ndarray:
    """Orifice pressure drop that passes a given mass flow (ISO 5167, inverted).

    Bisection on log(dp) of :func:`thermid.ident.orifice.orifice_mass_flow` (monotone in
    dp) to a relative flow error below 1e-9.

    Parameters
    ----------
    mass_flow_kg_s : air mass flow through the plate [kg s^-1]
    air_temp_degC : upstream air temperature [degC]
    pressure_Pa : upstream absolute pressure [Pa]
    bore_m, pipe_m : orifice bore and pipe inside diameter [m]

    Returns
    -------
    numpy.ndarray of dp [Pa].
    """
    q = np.asarray(mass_flow_kg_s, float)
    lo = np.full(q.shape, np.log(1e-3))
    hi = np.full(q.shape, np.log(2e4))
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        qm, _, _ = orifice_mass_flow(np.exp(mid), bore_m, pipe_m, p1_Pa=pressure_Pa, temp_degC=air_temp_degC)
        high = qm > q
        hi = np.where(high, mid, hi)
        lo = np.where(high, lo, mid)
    return np.where(q > 0, np.exp(0.5 * (lo + hi)), 0.0)


def flow_bench(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    repeats: int = 3, air_temp_degC: float = 21.0, pressure_Pa: float = 98900.0,
    repeat_sigma: float = 0.005, date: str = "2026-02-11", fleet_seed: int = 0,
) -> ScenarioDay:
    """Blower flow bench (§2.4, §4.2): fan settings 1..8, face / defrost, engine off / on,
    ``repeats`` sweeps each; the true dp follows the vehicle's true blower curve through
    the ISO 5167 orifice (65 mm bore, 4 in PVC pipe).

    The truth table is a 2-row stub without channels (no CAN log, loggers or weather);
    each sweep's true flow varies by N(0, ``repeat_sigma``) relative (blower supply
    voltage), seeded by the day seed.

    Parameters
    ----------
    repeats : sweeps per (vent mode, engine state)
    air_temp_degC : lab air temperature [degC]
    pressure_Pa : barometric pressure at the lab (200 m) [Pa]
    repeat_sigma : relative flow spread between sweeps [-]
    """
    del effects  # no hidden effect acts on the bench
    fv = FleetVehicle(vehicle, fleet_seed)
    curve = fv.blower_curve()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 23]))
    rows = []
    for engine in (0, 1):
        for vent in VENT_MODES:
            for r in range(int(repeats)):
                k = 1.0 + repeat_sigma * rng.standard_normal()
                for s in range(1, 9):
                    vol = float(curve.volume_flow_m3_s(s, vent, bool(engine))) * k
                    rows.append({"fan_setting": s, "vent_mode": vent, "engine_on": engine, "repeat": r + 1,
                                 "true_volume_flow_m3_s": vol,
                                 "true_mass_flow_kg_s": float(air_density_kg_m3(air_temp_degC, pressure_Pa)) * vol,
                                 "air_temp_degC": air_temp_degC, "air_pressure_Pa": pressure_Pa})
    fb = pd.DataFrame(rows)
    fb["dp_Pa"] = true_orifice_dp_Pa(fb["true_mass_flow_kg_s"].to_numpy(), air_temp_degC=air_temp_degC,
                                     pressure_Pa=pressure_Pa)
    site = SITES["apsrc"]
    start = _start_utc(date, "13:00:00", site["timezone"])
    truth = pd.DataFrame({"time_s": [0.0, 1.0], "time_utc": start + pd.to_timedelta([0.0, 1.0], unit="s")})
    test_day = f"{date}_flow_bench"
    manifest = _manifest(vehicle, test_day, date, site, "flow_bench", heading_deg=0.0, occupants=0,
                         setpoint_degC=22.0, loggers={},
                         notes=("Blower flow bench (thesis 2.4, 4.2): flow box on the cowl inlet, "
                                "5 ft of 4 in PVC pipe, 65 mm orifice plate, oil manometer."))
    meta = {"scenario": "flow_bench", "day": "flow_bench",
            "options": {"repeats": repeats, "air_temp_degC": air_temp_degC, "pressure_Pa": pressure_Pa,
                        "repeat_sigma": repeat_sigma},
            "vehicle": {"vehicle_id": vehicle, "fleet_seed": fleet_seed, "factors": fv.factors(),
                        "blower_curve": curve.to_dict()},
            "hidden_effects": [], "bus_profile": "none",
            "points": fb.to_dict(orient="list")}
    return ScenarioDay(manifest, truth, meta, fb)


def solar_soak(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    hours: float = 24.0, start_hour: int = 0, t_min_degC: float = 8.0, t_max_degC: float = 22.0,
    cloud_factor: float = 1.0, heading_deg: float = 180.0, date: str = "2026-05-20",
    fleet_seed: int = 0,
) -> ScenarioDay:
    """24 h solar soak at KRC (§2.3, §4.3): parked, off, doors and windows shut, clear
    sunny day, ambient 8-22 degC (minimum 04:00, maximum 16:00 local).

    Parameters
    ----------
    hours : duration [h]
    start_hour : local start hour [h]
    t_min_degC, t_max_degC : diurnal ambient range [degC]
    cloud_factor : GHI = factor x pvlib clear sky [-]
    heading_deg : vehicle heading [deg from north]
    """
    site = SITES["krc"]
    local_start = f"{int(start_hour):02d}:00:00"
    start = _start_utc(date, local_start, site["timezone"])
    n = int(hours * 3600)
    h_local = start_hour + np.arange(n) / 3600.0
    mid, amp = 0.5 * (t_max_degC + t_min_degC), 0.5 * (t_max_degC - t_min_degC)
    amb = mid + amp * np.sin(2 * np.pi * (h_local - 10.0) / 24.0)
    out = _outdoor(start, n, site, heading_deg, cloud_factor, amb)
    inputs = {"ambient_temp_degC": amb, "vehicle_on": np.zeros(n), "occupants": np.zeros(n), **out}
    a0 = float(amb[0])
    initial = {k: a0 for k in ("cabin_air_temp_degC", "interior_mass_temp_degC", "walls_temp_degC",
                               "coolant_temp_degC", "heater_loop_temp_degC", "catalyst_temp_degC",
                               "hv_battery_temp_degC")}
    return _run(
        scenario="solar_soak", day_name="solar_soak", date=date, local_start=local_start, site=site,
        vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, control="integrated", inputs=inputs,
        initial=initial, bus_profile="vehicle_off", weather=True, heading_deg=heading_deg, occupants=0,
        setpoint_degC=22.0,
        notes=("Solar load soak at KRC next to the pyranometers (thesis 2.3, 4.3): vehicle off, "
               "doors and windows shut, clear day."),
        options={"hours": hours, "start_hour": start_hour, "t_min_degC": t_min_degC,
                 "t_max_degC": t_max_degC, "cloud_factor": cloud_factor},
    )


def coolant_cruise(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    speed_mph: float = 20.0, ambient_degC: float = 5.0, duration_s: float = 2400.0,
    fan_setting: float = 4.0, coolant_start_degC: float = 80.0, occupants: int = 1,
    cloud_factor: float = 0.3, heading_deg: float = 90.0, date: str = "2026-03-25",
    soaked_cabin: bool = False, fleet_seed: int = 0,
) -> ScenarioDay:
    """Constant-speed cruise in charge-depleting mode with the engine off (§4.4, Fig. 4.6,
    4.7): warm coolant (~80 degC) cools with the speed-dependent loss. Blower at
    ``fan_setting`` on fresh air, heater and A/C off (prescribed control).

    Parameters
    ----------
    speed_mph : cruise speed [mph] (30 s ramps at both ends)
    ambient_degC : ambient [degC]
    duration_s : duration [s]
    fan_setting : blower fan setting [-]
    coolant_start_degC : initial coolant temperature [degC]
    occupants : people on board
    soaked_cabin : the cabin air, interior and walls start at ambient (the car stood
        outdoors before the cruise); default: cabin air and interior 10 K, walls 5 K
        above ambient (a car just driven with the heater on)
    """
    site = SITES["apsrc"]
    n = int(duration_s)
    start = _start_utc(date, "10:00:00", site["timezone"])
    v = _cruise(float(speed_mph) * MPH_TO_M_S, n)
    amb = np.full(n, float(ambient_degC))
    fv = FleetVehicle(vehicle, fleet_seed)
    eng = np.zeros(n)
    p_trac = _traction_W(v)
    presc = {**_prescribed_hvac_off(n), **_fresh_air(n, amb, fan_setting, fv, eng),
             "hv_battery_current_A": p_trac / vehicle_params().battery_nominal_voltage_V}
    inputs = {"ambient_temp_degC": amb, "vehicle_speed_m_s": v, "occupants": np.full(n, float(occupants)),
              "traction_battery_power_W": p_trac, **_outdoor(start, n, site, heading_deg, cloud_factor, amb),
              **presc}
    rise_air, rise_wall = (0.0, 0.0) if soaked_cabin else (10.0, 5.0)
    initial = {"cabin_air_temp_degC": ambient_degC + rise_air, "interior_mass_temp_degC": ambient_degC + rise_air,
               "walls_temp_degC": ambient_degC + rise_wall, "coolant_temp_degC": coolant_start_degC,
               "heater_loop_temp_degC": ambient_degC, "catalyst_temp_degC": 150.0,
               "hv_battery_temp_degC": 15.0, "soc_frac": 0.85}
    name = f"coolant_cruise_{_tag(speed_mph)}mph"
    return _run(
        scenario="coolant_cruise", day_name=name, date=date, local_start="10:00:00", site=site,
        vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, control="prescribed", inputs=inputs,
        initial=initial, bus_profile="drive", weather=True, heading_deg=heading_deg, occupants=occupants,
        setpoint_degC=22.0, fan_setting=np.full(n, float(fan_setting)),
        notes=(f"Coolant cool-down at a {speed_mph:g} mph cruise in CD mode, engine off (thesis 4.4); "
               f"blower {fan_setting:g} fresh air, heater and A/C off."),
        options={"speed_mph": speed_mph, "ambient_degC": ambient_degC, "duration_s": duration_s,
                 "fan_setting": fan_setting, "coolant_start_degC": coolant_start_degC,
                 **({"soaked_cabin": True} if soaked_cabin else {})},
    )


def _integrated_drive(*, scenario: str, day_name: str, date: str, local_start: str, site_key: str,
                      vehicle: str, effects: Sequence[str], fleet_seed: int, v: np.ndarray,
                      ambient_degC: float, indoor: bool, cloud_factor: float, heading_deg: float,
                      occupants: int, setpoint_degC: float, initial: Mapping[str, float], notes: str,
                      options: Mapping[str, Any], vent_mode: float = 0.0) -> ScenarioDay:
    site = SITES[site_key]
    n = v.size
    start = _start_utc(date, local_start, site["timezone"])
    amb = np.full(n, float(ambient_degC))
    inputs: dict[str, np.ndarray] = {
        "ambient_temp_degC": amb, "vehicle_speed_m_s": v, "occupants": np.full(n, float(occupants)),
        "vehicle_on": np.ones(n), "setpoint_degC": np.full(n, float(setpoint_degC)),
        "traction_battery_power_W": _traction_W(v),
    }
    if indoor:
        inputs["sky_temp_degC"] = amb
    else:
        inputs.update(_outdoor(start, n, site, heading_deg, cloud_factor, amb))
    return _run(scenario=scenario, day_name=day_name, date=date, local_start=local_start, site=site,
                vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, control="integrated",
                inputs=inputs, initial=initial, bus_profile="drive", weather=not indoor,
                heading_deg=heading_deg, occupants=occupants, setpoint_degC=setpoint_degC, notes=notes,
                options=options, vent_mode=vent_mode)


def _soaked(ambient: float, soc: float = 0.91, cabin_rise: float = 0.0) -> dict[str, float]:
    return {"cabin_air_temp_degC": ambient + cabin_rise, "interior_mass_temp_degC": ambient + 1.3 * cabin_rise,
            "walls_temp_degC": ambient + 0.7 * cabin_rise, "coolant_temp_degC": ambient,
            "heater_loop_temp_degC": ambient, "catalyst_temp_degC": ambient,
            "hv_battery_temp_degC": ambient, "soc_frac": soc}


def cold_mtudc(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    ambient_degC: float = -10.0, cycle: str = "mtudc", duration_s: float | None = None,
    occupants: int = 1, setpoint_degC: float = 22.0, cloud_factor: float = 0.3,
    heading_deg: float = 180.0, date: str | None = None, fleet_seed: int = 0,
) -> ScenarioDay:
    """Cold-start MTUDC drive in CD mode with engine-assisted heating (§4.4, §4.6, §5.1.1):
    91 % SOC, cabin and powertrain soaked at ambient, set-point 22 degC, integrated
    control (§3.4 heater rules, P1/P2/P3 of Table 5.1).

    Parameters
    ----------
    ambient_degC : ambient [degC] (-4: Fig. 4.8; -10: §5.1.1)
    cycle : drive cycle name
    duration_s : truncate the cycle to this length [s] (tests)
    cloud_factor : GHI = factor x clear sky (overcast winter morning) [-]
    date : ISO date; default 2026-01-15 at -10 degC, 2026-01-16 otherwise
    """
    date = date or ("2026-01-15" if ambient_degC <= -10 else "2026-01-16")
    v = _speed_trace([cycle], 0.0, duration_s)
    return _integrated_drive(
        scenario="cold_mtudc", day_name=f"cold_mtudc_{_tag(ambient_degC)}", date=date,
        local_start="09:00:00", site_key="apsrc", vehicle=vehicle, effects=effects,
        fleet_seed=fleet_seed, v=v, ambient_degC=ambient_degC, indoor=False, cloud_factor=cloud_factor,
        heading_deg=heading_deg, occupants=occupants, setpoint_degC=setpoint_degC,
        initial=_soaked(ambient_degC),
        notes=(f"Cold-start {cycle.upper()} at {ambient_degC:g} degC, CD mode, engine-assisted cabin "
               f"heating (thesis 4.4, 4.6, 5.1)."),
        options={"ambient_degC": ambient_degC, "cycle": cycle, "duration_s": duration_s,
                 "cloud_factor": cloud_factor},
    )


def catalyst(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    ambient_degC: float = -5.0, speed_kmh: float = 0.0, heat_s: float = 900.0, cool_s: float = 1800.0,
    cloud_factor: float = 0.5, heading_deg: float = 0.0, date: str | None = None, fleet_seed: int = 0,
) -> ScenarioDay:
    """Catalyst heat-up from a cold start, then engine-off cool-down (§4.5, Fig. 4.9, 4.10).

    The engine runs ``heat_s`` (idle at ``P_engine_min_W`` when parked, traction when
    driving), then stops while the car stays parked or keeps cruising on battery.
    HVAC off (prescribed control).

    Parameters
    ----------
    ambient_degC : ambient [degC]
    speed_kmh : vehicle speed [km/h] (0 = idle, parked)
    heat_s, cool_s : engine on, engine off [s]
    date : ISO date; default 2026-01-22 below 5 degC, else 2026-04-22
    """
    site = SITES["apsrc"]
    date = date or ("2026-01-22" if ambient_degC < 5 else "2026-04-22")
    n = int(heat_s + cool_s)
    start = _start_utc(date, "11:00:00", site["timezone"])
    v = _cruise(speed_kmh / 3.6, n) if speed_kmh > 0 else np.zeros(n)
    amb = np.full(n, float(ambient_degC))
    fv = FleetVehicle(vehicle, fleet_seed)
    probe = fv.model(apply_hidden_effects(effects).sim_effects, control="prescribed")
    p_trac = _traction_W(v)
    on = (np.arange(n) < heat_s).astype(float)
    eng = _engine_for(p_trac, on, probe)
    batt_W = np.where(on > 0.5, 0.0, p_trac)
    inputs = {"ambient_temp_degC": amb, "vehicle_speed_m_s": v, "occupants": np.ones(n),
              "traction_battery_power_W": p_trac, **_outdoor(start, n, site, heading_deg, cloud_factor, amb),
              **_prescribed_hvac_off(n),
              **{k: eng[k] for k in ("engine_on", "engine_speed_rpm", "fuel_rate_kg_s")},
              "hv_battery_current_A": batt_W / vehicle_params().battery_nominal_voltage_V}
    name = f"catalyst_{_tag(ambient_degC)}_" + ("idle" if speed_kmh <= 0 else f"{_tag(speed_kmh)}kmh")
    return _run(
        scenario="catalyst", day_name=name, date=date, local_start="11:00:00", site=site,
        vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, control="prescribed", inputs=inputs,
        initial=_soaked(ambient_degC, soc=0.3), bus_profile="drive", weather=True,
        heading_deg=heading_deg, occupants=1, setpoint_degC=22.0, fan_setting=np.zeros(n),
        notes=(f"Catalyst heat-up from a cold start then engine-off cool-down at {ambient_degC:g} degC, "
               f"{'idle' if speed_kmh <= 0 else f'{speed_kmh:g} km/h'} (thesis 4.5)."),
        options={"ambient_degC": ambient_degC, "speed_kmh": speed_kmh, "heat_s": heat_s, "cool_s": cool_s},
    )


def hot_ac(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    ambient_degC: float = 35.0, cycle: str = "udds", repeats: int = 2, duration_s: float | None = None,
    occupants: int = 1, setpoint_degC: float = 22.0, soak_rise_K: float = 15.0, cloud_factor: float = 1.0,
    heading_deg: float = 90.0, date: str = "2026-07-15", fleet_seed: int = 0,
) -> ScenarioDay:
    """Hot-weather drive with the A/C compressor cooling a sun-soaked cabin (§4.7, the
    22-41 degC data behind the compressor network): noon start, clear sky.

    Parameters
    ----------
    ambient_degC : ambient [degC]
    cycle, repeats : drive cycle driven ``repeats`` times back to back
    duration_s : truncate [s]
    soak_rise_K : initial cabin air above ambient after the sun soak [K]
    """
    v = _speed_trace([cycle] * int(repeats), 0.0, duration_s)
    return _integrated_drive(
        scenario="hot_ac", day_name=f"hot_ac_{_tag(ambient_degC)}", date=date, local_start="12:00:00",
        site_key="apsrc", vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, v=v,
        ambient_degC=ambient_degC, indoor=False, cloud_factor=cloud_factor, heading_deg=heading_deg,
        occupants=occupants, setpoint_degC=setpoint_degC,
        initial=_soaked(ambient_degC, soc=0.8, cabin_rise=soak_rise_K),
        notes=f"Hot-weather A/C drive, {repeats} x {cycle.upper()} at {ambient_degC:g} degC in sun (thesis 4.7).",
        options={"ambient_degC": ambient_degC, "cycle": cycle, "repeats": repeats,
                 "duration_s": duration_s, "soak_rise_K": soak_rise_K},
    )


def anl_dyno(
    seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (), *,
    ambient_degC: float = -7.0, cycles: Sequence[str] = ("udds", "hwfet", "us06"), pause_s: float = 300.0,
    duration_s: float | None = None, setpoint_degC: float = 22.0, date: str = "2026-03-03",
    fleet_seed: int = 0,
) -> ScenarioDay:
    """Chassis-dynamometer day at ANL (§2.7, Table 2.4): UDDS, HWFET and US06 back to back
    with ``pause_s`` idle between, cold start, set-point 72 degF, test cell at
    ``ambient_degC`` (-7, 22-26 or 35-41 degC), no sun.

    Parameters
    ----------
    ambient_degC : test-cell temperature [degC]
    cycles : cycles in order
    pause_s : parked, vehicle on, between cycles [s]
    duration_s : truncate [s]
    """
    v = _speed_trace(list(cycles), pause_s, duration_s)
    return _integrated_drive(
        scenario="anl_dyno", day_name=f"anl_dyno_{_tag(ambient_degC)}", date=date, local_start="08:00:00",
        site_key="anl", vehicle=vehicle, effects=effects, fleet_seed=fleet_seed, v=v,
        ambient_degC=ambient_degC, indoor=True, cloud_factor=0.0, heading_deg=0.0, occupants=1,
        setpoint_degC=setpoint_degC, initial=_soaked(ambient_degC),
        notes=(f"ANL chassis dynamometer (thesis 2.7, Table 2.4): {'+'.join(c.upper() for c in cycles)} "
               f"at {ambient_degC:g} degC, cold start."),
        options={"ambient_degC": ambient_degC, "cycles": tuple(cycles), "pause_s": pause_s,
                 "duration_s": duration_s},
    )


SCENARIOS: Mapping[str, Callable[..., ScenarioDay]] = MappingProxyType({
    "thermal_mass": thermal_mass, "flow_bench": flow_bench, "solar_soak": solar_soak,
    "coolant_cruise": coolant_cruise, "cold_mtudc": cold_mtudc, "catalyst": catalyst,
    "hot_ac": hot_ac, "anl_dyno": anl_dyno,
})
"""Scenario name -> function."""

SCENARIO_NAMES: tuple[str, ...] = tuple(SCENARIOS)

DAYS: Mapping[str, tuple[str, Mapping[str, Any]]] = MappingProxyType({
    "thermal_mass": ("thermal_mass", {}),
    "flow_bench": ("flow_bench", {}),
    "solar_soak": ("solar_soak", {}),
    "coolant_cruise_20mph": ("coolant_cruise", {"speed_mph": 20.0}),
    "coolant_cruise_55mph": ("coolant_cruise", {"speed_mph": 55.0}),
    "cold_mtudc_m4": ("cold_mtudc", {"ambient_degC": -4.0}),
    "cold_mtudc_m10": ("cold_mtudc", {"ambient_degC": -10.0}),
    "catalyst_m5_idle": ("catalyst", {"ambient_degC": -5.0, "speed_kmh": 0.0}),
    "catalyst_20_50kmh": ("catalyst", {"ambient_degC": 20.0, "speed_kmh": 50.0}),
    "catalyst_m10_80kmh": ("catalyst", {"ambient_degC": -10.0, "speed_kmh": 80.0}),
    "catalyst_5_30kmh": ("catalyst", {"ambient_degC": 5.0, "speed_kmh": 30.0, "date": "2026-04-23"}),
    "catalyst_12_idle": ("catalyst", {"ambient_degC": 12.0, "speed_kmh": 0.0, "date": "2026-04-24"}),
    "hot_ac_25": ("hot_ac", {"ambient_degC": 25.0}),
    "hot_ac_35": ("hot_ac", {"ambient_degC": 35.0}),
    "hot_ac_41": ("hot_ac", {"ambient_degC": 41.0}),
    "anl_dyno_m7": ("anl_dyno", {"ambient_degC": -7.0}),
    "anl_dyno_24": ("anl_dyno", {"ambient_degC": 24.0}),
    "anl_dyno_38": ("anl_dyno", {"ambient_degC": 38.0}),
})
"""Named day variants (the thesis's conditions): day name -> (scenario, options)."""

DEFAULT_DAYS: Mapping[str, str] = MappingProxyType({
    "thermal_mass": "thermal_mass", "flow_bench": "flow_bench", "solar_soak": "solar_soak",
    "coolant_cruise": "coolant_cruise_55mph", "cold_mtudc": "cold_mtudc_m10",
    "catalyst": "catalyst_m5_idle", "hot_ac": "hot_ac_35", "anl_dyno": "anl_dyno_m7",
})
"""The first (main) day of each scenario."""
SAMPLE_DAYS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "thermal_mass": ("thermal_mass",), "flow_bench": ("flow_bench",), "solar_soak": ("solar_soak",),
    "coolant_cruise": ("coolant_cruise_20mph", "coolant_cruise_55mph"),
    "cold_mtudc": ("cold_mtudc_m4", "cold_mtudc_m10"),
    "catalyst": ("catalyst_m5_idle", "catalyst_20_50kmh", "catalyst_m10_80kmh",
                 "catalyst_5_30kmh", "catalyst_12_idle"),
    "hot_ac": ("hot_ac_35",), "anl_dyno": ("anl_dyno_m7",),
})
"""The days of each scenario in the demo fleet (:func:`thermid.testbench.fleet.make_sample`).

Every vehicle gets what its own fits need (the fits run per vehicle, on that vehicle's
parameters): the thesis's two cruise speeds (§4.4) and two cold drives (§4.4, §4.6) --
the coolant fit on both cruises and the -10 degC drive, validated on the held-out
-4 degC drive (Fig. 4.8) -- and five catalyst conditions (§4.5): h(ambient, speed) of
Eq. (3.21) has three parameters, so three conditions spanning ambient -10..20 degC and
speed 0..80 km/h are fitted, and two conditions inside that range (5 degC at 30 km/h,
12 degC idling; dated last, so the fits' default rule holds them out) are held out for
cool-down and heat-up validation (Figs. 4.9, 4.10)."""


def build_day(name: str, seed: int = 0, vehicle: str = "V01", effects: Sequence[str] = (),
              **options: Any) -> ScenarioDay:
    """Build a day by scenario name (its default options) or day-variant name (:data:`DAYS`).

    Parameters
    ----------
    name : a key of :data:`SCENARIOS` or :data:`DAYS`
    seed, vehicle, effects : as for every scenario
    options : scenario options, overriding the variant's

    Raises
    ------
    ConfigError
        For an unknown name or option.
    """
    if name in DAYS:
        scen, base = DAYS[name]
    elif name in SCENARIOS:
        scen, base = name, {}
    else:
        raise ConfigError(f"unknown scenario or day {name!r}; scenarios: {list(SCENARIOS)}, "
                          f"days: {list(DAYS)}")
    fn = SCENARIOS[scen]
    try:
        return fn(seed, vehicle, tuple(effects), **{**base, **options})
    except TypeError as exc:
        raise ConfigError(f"scenario {scen!r}: {exc}") from exc
