"""Synthetic test days for tests and benchmarks (not thesis data).

Seeded days simulated by :class:`thermid.sim.model.VehicleModel` (or, for the engine
tests, by the 2-node RC model of :mod:`thermid.ident.problem`): fused-like 1 Hz tables
with the canonical channels and noisy measurements, for the cabin (§4.1), the coolant
(§4.4), the catalyst (§4.5), the heater rules (§4.6) and the compressor (§4.7), and
the compressor training data at the thesis size with its timing
(:func:`train_benchmark`, §3.8). The
testbench fleet (:mod:`thermid.testbench.fleet`) writes raw test-day folders instead;
these skip the files and the lake.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.catalyst import CATALYST_EFFECTS, CATALYST_SENSOR_TAU_S
from thermid.ident.compressor_nn import fit_compressor_network
from thermid.ident.heater_core_fit import inlet_air_temp
from thermid.ident.problem import RC_PARAMETER_NAMES, LinearRCProblem, ar1_noise
from thermid.ident.sensor_lag import sensor_lag
from thermid.ident.sim_problem import supply_mass_flow_from_blower
from thermid.sim.blower import default_blower_curve
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.cycles import DriveCycle, mtudc_cycle
from thermid.sim.model import VehicleModel
from thermid.sim.solar import (
    cabin_solar_inputs,
    clear_sky_ghi,
    cloud_fraction_from_clearsky_index,
    sky_temperature_degC,
    sky_temperature_with_cloud_degC,
)
from thermid.sim.trip import TripConditions, initial_states, trip_inputs


def synthetic_linear_rc_day(
    day_id: str,
    truth: Mapping[str, float],
    *,
    seed: int,
    duration_s: float = 7200.0,
    dt_s: float = 10.0,
    heater_W: float = 1500.0,
    heater_on_s: float = 3600.0,
    ambient_degC: float = 5.0,
    noise_std_K: float = 0.1,
    noise_rho: float = 0.8,
    output_names: Sequence[str] = ("cabin_air_temp_degC",),
) -> LinearRCProblem:
    """A §4.1-style characterisation day (heater on, then cool-down) from the RC model.

    Parameters
    ----------
    day_id : day id
    truth : true values of ``C_i, C_w, UA_iw, UA_we, T_i0, T_w0`` [their units]
    seed : seed of the noise generator
    duration_s : length of the day [s]
    dt_s : sample period [s]
    heater_W : heater power while on [W]
    heater_on_s : heater on during [0, heater_on_s) [s]
    ambient_degC : mean ambient temperature (a slow +-1 K sine is added) [degC]
    noise_std_K : marginal std of the AR(1) measurement noise [K]
    noise_rho : lag-1 autocorrelation of the noise [-]
    output_names : measured node temperatures
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, dt_s)
    t_e = ambient_degC + np.sin(2 * np.pi * t / (2.5 * duration_s) + rng.uniform(0, 2 * np.pi))
    q = np.where(t < heater_on_s, heater_W, 0.0)
    clean = LinearRCProblem(day_id, t, t_e, q, np.zeros((t.size, len(output_names))),
                            output_names=output_names)
    y = clean.simulate({k: np.array([float(truth[k])]) for k in RC_PARAMETER_NAMES})[0]
    for j in range(y.shape[1]):
        y[:, j] += ar1_noise(t.size, noise_std_K, noise_rho, rng)
    return LinearRCProblem(day_id, t, t_e, q, y, output_names=output_names)


SYNTH_T0_UTC = pd.Timestamp("2026-01-15 14:00:00", tz="UTC")
SYNTH_SITE = {"name": "MTU APSRC", "latitude_deg": 47.11, "longitude_deg": -88.55,
              "altitude_m": 200.0}
SYNTH_TRUTH: dict[str, float] = {
    "C_i": 4.2e4, "C_m": 1.4e5, "C_w": 9.0e4, "UA_im": 60.0, "UA_iw": 40.0, "UA_ew": 45.0,
}
"""Truth values of the synthetic days [J K^-1, W K^-1]: the capacities and UA_ew differ
from the simulator defaults (a fit has to move them); UA_im, UA_iw equal their priors."""


def synthetic_cabin_day(
    scenario: str,
    *,
    seed: int = 0,
    truth: Mapping[str, float] | None = None,
    noise_std_K: float = 0.05,
    noise_rho: float = 0.9,
    vehicle: str = "V01",
    t0_utc: pd.Timestamp = SYNTH_T0_UTC,
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A 1 Hz fused-like day simulated by the cabin model (for tests and benchmarks).

    The truth is :class:`thermid.sim.model.VehicleModel` in prescribed mode at 1 s with
    the cabin effects; the measured ``cabin_air_temp_degC`` gets stationary AR(1) noise.

    Parameters
    ----------
    scenario : ``"thermal_mass"`` (2 h 5 min indoors: 5 min soaked, 1500 W heater for 1 h,
        1 h cool-down, §2.5/§4.1),
        ``"cold_drive"`` (1 h at about -10 degC, blower and heater on, one occupant,
        Fig. 4.4(a)), ``"cool_down"`` (1 h, warm cabin cooling with the blower on fresh
        ambient air, Fig. 4.4(b)) or ``"solar_soak"`` (24 h outdoors, clear sky, 8-22
        degC, vehicle off, Fig. 4.5)
    seed : seed of the noise and of the small random variations of the day
    truth : parameter values [their units]; default :data:`SYNTH_TRUTH`
    noise_std_K : marginal std of the AR(1) measurement noise at 1 Hz [K]
    noise_rho : lag-1 autocorrelation of the noise at 1 Hz [-]
    vehicle : vehicle id of the manifest
    t0_utc : start of the day (UTC)

    Returns
    -------
    (frame, report) : fused-like table and a lake-style day report ``{"manifest": ...}``
    """

    rng = np.random.default_rng(seed)
    tr = dict(SYNTH_TRUTH if truth is None else truth)
    day = f"{t0_utc:%Y-%m-%d}_{scenario}_s{seed}"
    man: dict[str, Any] = {"vehicle_id": vehicle, "test_day": day, "scenario": scenario,
                           "site": dict(SYNTH_SITE), "heading_deg": 180.0, "occupants": 0,
                           "setpoint_degC": 22.0, "timezone": "America/Detroit"}
    if scenario == "thermal_mass":
        n = 7500
        t = np.arange(n, dtype=float)
        amb = 20.0 + rng.uniform(-2, 2) + 0.5 * np.sin(2 * np.pi * t / 9000.0 + rng.uniform(0, 6))
        heater = np.where((t >= 300.0) & (t < 3900.0), 1500.0, 0.0)
        u = {"ambient_temp_degC": amb, "sky_temp_degC": amb, "test_heater_power_W": heater,
             "vehicle_on": np.zeros(n)}
        cols = {"weather_air_temp_degC": amb, "test_heater_power_W": heater}
        t_start = amb[0] + rng.uniform(-0.3, 0.3)
        init = {"cabin_air_temp_degC": t_start, "interior_mass_temp_degC": t_start,
                "walls_temp_degC": t_start}
    elif scenario in ("cold_drive", "cool_down"):
        n = 3600
        t = np.arange(n, dtype=float)
        amb = -10.0 + rng.uniform(-3, 3) + 0.3 * np.sin(2 * np.pi * t / 2000.0)
        speed = np.clip(12.0 + 6.0 * np.sin(2 * np.pi * t / 300.0 + rng.uniform(0, 6)), 0, None)
        speed[:60] = 0.0
        if scenario == "cold_drive":
            sup = amb + (55.0 - amb) * (1.0 - np.exp(-t / 240.0))
            blower = np.full(n, 62.5)
            occ = 1
            t_start = amb[0] + 1.0
            init = {"cabin_air_temp_degC": t_start, "interior_mass_temp_degC": t_start,
                    "walls_temp_degC": t_start}
        else:
            sup = amb + 2.0
            blower = np.full(n, 75.0)
            occ = 1
            t_start = 25.0 + rng.uniform(-1, 1)  # soaked warm (garage), then driven out
            init = {"cabin_air_temp_degC": t_start, "interior_mass_temp_degC": t_start,
                    "walls_temp_degC": t_start}
        man["occupants"] = occ

        mdot = supply_mass_flow_from_blower(blower, default_blower_curve(),
                                            inlet_air_temp_degC=amb)
        t_utc = t0_utc + pd.to_timedelta(t, unit="s")
        kc = 0.6  # GHI 60 % of clear sky: the sky follows that cloud cover (Crawford & Duchon)
        ghi = np.clip(clear_sky_ghi(pd.DatetimeIndex(t_utc), SYNTH_SITE["latitude_deg"],
                                    SYNTH_SITE["longitude_deg"]) * kc, 0, None)
        sol = cabin_solar_inputs(pd.DatetimeIndex(t_utc), ghi, SYNTH_SITE["latitude_deg"],
                                 SYNTH_SITE["longitude_deg"], 180.0, 0.2)
        u = {"ambient_temp_degC": amb, "supply_air_temp_degC": sup,
             "supply_mass_flow_kg_s": mdot, "vehicle_speed_m_s": speed,
             "occupants": np.full(n, float(occ)), "vehicle_on": np.ones(n),
             "solar_wall_W": sol["solar_wall_W"].to_numpy(),
             "solar_glass_W": sol["solar_glass_W"].to_numpy(),
             "sky_temp_degC": sky_temperature_with_cloud_degC(amb, cloud_fraction_from_clearsky_index(kc))}
        cols = {"ambient_temp_degC": amb, "supply_air_temp_degC": sup, "blower_pct": blower,
                "vehicle_speed_m_s": speed, "ghi_W_m2": ghi, "albedo_frac": np.full(n, 0.2)}
    elif scenario == "solar_soak":
        n = 86400
        t0_utc = pd.Timestamp(f"{t0_utc:%Y}-06-15 04:00:00", tz="UTC")  # midnight local
        day = f"{t0_utc:%Y-%m-%d}_{scenario}_s{seed}"
        man["test_day"] = day
        t = np.arange(n, dtype=float)
        t_utc = pd.DatetimeIndex(t0_utc + pd.to_timedelta(t, unit="s"))
        amb = 15.0 - 7.0 * np.cos(2 * np.pi * (t - 3600.0 * 3) / 86400.0) + rng.uniform(-1, 1)
        ghi = clear_sky_ghi(t_utc, SYNTH_SITE["latitude_deg"], SYNTH_SITE["longitude_deg"])
        sol = cabin_solar_inputs(t_utc, ghi, SYNTH_SITE["latitude_deg"],
                                 SYNTH_SITE["longitude_deg"], 180.0, 0.2)
        u = {"ambient_temp_degC": amb, "vehicle_on": np.zeros(n),
             "solar_wall_W": sol["solar_wall_W"].to_numpy(),
             "solar_glass_W": sol["solar_glass_W"].to_numpy(),
             "sky_temp_degC": sky_temperature_degC(amb)}
        cols = {"weather_air_temp_degC": amb, "ghi_W_m2": ghi, "albedo_frac": np.full(n, 0.2)}
        init = {"cabin_air_temp_degC": amb[0], "interior_mass_temp_degC": amb[0],
                "walls_temp_degC": amb[0] - 1.0}
    else:
        raise ConfigError(f"unknown synthetic scenario {scenario!r}; use thermal_mass, "
                          "cold_drive, cool_down or solar_soak")
    model = VehicleModel(effects=CABIN_EFFECTS_DEFAULT, control="prescribed")
    res = model.simulate(u, dt_s=1.0, n_sub=1, params={k: float(v) for k, v in tr.items()},
                         initial=init)
    cabin = res.output("cabin_air_temp_degC")[0]
    if "blower_pct" in cols:
        # the blower mass flow depends on the HVAC inlet air (recirculated cabin air mixed
        # with ambient, as in the simulator): iterate to the consistent truth

        for _ in range(3):
            u["supply_mass_flow_kg_s"] = supply_mass_flow_from_blower(
                cols["blower_pct"], default_blower_curve(),
                inlet_air_temp_degC=inlet_air_temp(amb, cabin))
            res = model.simulate(u, dt_s=1.0, n_sub=1, params={k: float(v) for k, v in tr.items()},
                                 initial=init)
            cabin = res.output("cabin_air_temp_degC")[0]
    meas = cabin + ar1_noise(n, noise_std_K, noise_rho, rng)
    man["test_day"] = day
    frame = pd.DataFrame({"time_utc": t0_utc + pd.to_timedelta(t, unit="s"), "time_s": t})
    for k, v in cols.items():
        frame[k] = np.asarray(v, dtype=float)
    frame["cabin_air_temp_degC"] = meas
    return frame, {"vehicle_id": vehicle, "test_day": day, "manifest": man,
                   "truth": {"parameters": tr, "initial": init}}


def synthetic_coolant_day(
    kind: str,
    *,
    seed: int = 0,
    ambient_degC: float = -4.0,
    speed_mph: float = 20.0,
    duration_s: float = 2400.0,
    truth: Mapping[str, float] | None = None,
    effects: Sequence[str] = (),
    noise_K: float = 0.2,
) -> pd.DataFrame:
    """A seeded lake-like day for tests and benchmarks (not thesis data).

    Parameters
    ----------
    kind : ``"cruise"`` (CD cruise at ``speed_mph`` with a warm coolant start and the
        electric heater only, §4.4 Figs. 4.6-4.7) or ``"cold_mtudc"`` (cold soak, MTUDC
        drive, engine-assisted heating, Fig. 4.8)
    seed : noise seed
    ambient_degC : ambient temperature [degC]
    speed_mph : cruise speed [mph]
    duration_s : length of a cruise day [s]
    truth : parameter values of the truth model [their units]
    effects : extra effects switched on in the truth model
    noise_K : std of the coolant/catalyst sensor noise [K]

    Returns
    -------
    day : canonical channels on a 1 s grid (``time_s`` column)
    """

    rng = np.random.default_rng(seed)
    if kind == "cruise":
        t = np.arange(0.0, duration_s, 1.0)
        v = np.minimum(t / 20.0, 1.0) * speed_mph * 0.44704
        v[-60:] = v[-60:] * np.linspace(1.0, 0.0, 60)
        cyc = DriveCycle(f"cruise{speed_mph:g}", t, v, "synthetic")
        cond = TripConditions(cycle=cyc, ambient_temp_degC=ambient_degC, warm_start=True)
        init = initial_states(cond)
        init["coolant_temp_degC"] = 75.0 + rng.uniform(-3, 3)
    elif kind == "cold_mtudc":
        cond = TripConditions(cycle=mtudc_cycle(seed), ambient_temp_degC=ambient_degC)
        init = initial_states(cond)
    else:
        raise ConfigError(f"kind must be 'cruise' or 'cold_mtudc', got {kind!r}")
    u = trip_inputs(cond)
    model = VehicleModel(effects=tuple(dict.fromkeys(
        VehicleModel().effects + tuple(effects))))
    if truth:
        model = model.with_parameters(**{k: float(v) for k, v in truth.items()})
    res = model.simulate(u, dt_s=1.0, initial=init)
    return day_from_sim(res.frame(0), u, rng, noise_K=noise_K)


def day_from_sim(f: pd.DataFrame, u: pd.DataFrame, rng: np.random.Generator, *,
                 noise_K: float = 0.2, noise_cat_K: float = 0.5) -> pd.DataFrame:
    """Canonical lake channels from an integrated simulation frame plus sensor noise.

    Parameters
    ----------
    f : :meth:`SimResult.frame` of the truth run
    u : the input table of the run
    rng : seeded generator
    noise_K : coolant sensor noise std [K]
    noise_cat_K : catalyst sensor noise std [K]
    """
    n = len(f)
    return pd.DataFrame({
        "time_s": f["time_s"].to_numpy(float),
        "ambient_temp_degC": u["ambient_temp_degC"].to_numpy(float),
        "vehicle_speed_m_s": u["vehicle_speed_m_s"].to_numpy(float),
        "coolant_temp_degC": f["coolant_temp_degC"].to_numpy() + rng.normal(0, noise_K, n),
        "catalyst_temp_degC": f["catalyst_temp_degC"].to_numpy() + rng.normal(0, noise_cat_K, n),
        "heater_power_W": f["heater_power_W"].to_numpy(),
        "compressor_power_W": f["compressor_power_W"].to_numpy(),
        "engine_speed_rpm": f["engine_speed_rpm"].to_numpy(),
        "fuel_rate_kg_s": f["fuel_rate_kg_s"].to_numpy(),
        "supply_air_temp_degC": f["supply_air_temp_degC"].to_numpy(),
        "heater_core_inlet_temp_degC": f["heater_core_inlet_temp_degC"].to_numpy(),
        "cabin_air_temp_degC": f["cabin_air_temp_degC"].to_numpy(),
        "blower_pct": f["fan_setting"].to_numpy() / 8.0 * 100.0,
        "soc_frac": f["soc_frac"].to_numpy(),
        "can_solar_W_m2": u["ghi_W_m2"].to_numpy(float) if "ghi_W_m2" in u else np.zeros(n),
        "lambda_afr": u["lambda_afr"].to_numpy(float) if "lambda_afr" in u else np.ones(n),
    })


def synthetic_catalyst_day(
    *,
    seed: int = 0,
    ambient_degC: float = 0.0,
    speed_m_s: float = 10.0,
    engine_on_s: float = 900.0,
    off_s: float = 2400.0,
    rpm: float = 1500.0,
    lam: float = 1.0,
    t_start_degC: float | None = None,
    truth: Mapping[str, float] | None = None,
    noise_K: float = 0.5,
    sensor_tau_s: float = CATALYST_SENSOR_TAU_S,
) -> pd.DataFrame:
    """A seeded heat-up + cool-down day from the simulator (tests/benchmarks, not thesis data).

    The engine runs from a cold soak for ``engine_on_s`` (engine speed stepping between
    ``rpm`` and ``rpm + 600``), then stays off for ``off_s`` while the vehicle drives at
    ``speed_m_s`` [m/s] in ``ambient_degC`` [degC]; lambda is ``lam`` [-] throughout.
    ``truth`` overrides parameter values; the catalyst reading is the brick temperature
    through a first-order thermocouple lag ``sensor_tau_s`` [s] plus white noise of std
    ``noise_K`` [K].
    """

    rng = np.random.default_rng(seed)
    n_on, n_off = int(engine_on_s), int(off_s)
    n = n_on + n_off
    t = np.arange(n, dtype=float)
    eng = (t < n_on).astype(float)
    r = np.where(eng > 0, rpm + 600.0 * ((t // 300) % 2), 0.0)
    v = np.where(eng > 0, np.minimum(t / 30.0, 1.0) * speed_m_s, speed_m_s)
    u = pd.DataFrame({
        "ambient_temp_degC": np.full(n, float(ambient_degC)), "vehicle_speed_m_s": v,
        "engine_on": eng, "engine_speed_rpm": r, "fuel_rate_kg_s": eng * (2e-4 + r * 2e-7),
        "lambda_afr": np.full(n, float(lam)),
    })
    model = VehicleModel(effects=CATALYST_EFFECTS + ("fuel_heat", "coolant_loss"), control="prescribed")
    if truth:
        model = model.with_parameters(**{k: float(x) for k, x in truth.items()})
    t0 = ambient_degC if t_start_degC is None else t_start_degC
    res = model.simulate(u, dt_s=1.0, initial={"catalyst_temp_degC": t0, "coolant_temp_degC": ambient_degC})
    f = res.frame(0)
    f["catalyst_temp_degC"] = sensor_lag(f["catalyst_temp_degC"].to_numpy(float), 1.0, sensor_tau_s)
    day = day_from_sim(f, u, rng, noise_cat_K=noise_K)
    return day.drop(columns=["heater_core_inlet_temp_degC", "supply_air_temp_degC"])


def synthetic_cd_drive(*, seed: int = 0, ambient_degC: float = -7.0, truth: Mapping[str, float] | None = None,
                       n_cycles: int = 2, noise_K: float = 0.2) -> pd.DataFrame:
    """A seeded charge-depleting cold drive (MTUDC repeated) from the integrated model.

    For tests and benchmarks (not thesis data); ``truth`` overrides parameter values.
    """

    rng = np.random.default_rng(seed)
    c = mtudc_cycle(seed)
    t = np.concatenate([c.time_s + i * (c.time_s[-1] + 1.0) for i in range(n_cycles)])
    cyc = DriveCycle("mtudc_x", t, np.tile(c.speed_m_s, n_cycles), "synthetic")
    cond = TripConditions(cycle=cyc, ambient_temp_degC=ambient_degC)
    u = trip_inputs(cond)
    model = VehicleModel()
    if truth:
        model = model.with_parameters(**{k: float(v) for k, v in truth.items()})
    res = model.simulate(u, dt_s=1.0, initial=initial_states(cond))
    return day_from_sim(res.frame(0), u, rng, noise_K=noise_K)


def synthetic_hot_day(*, seed: int = 0, ambient_degC: float = 32.0, ghi_W_m2: float = 800.0,
                      noise_W: float = 15.0, cycle: str = "mtudc") -> pd.DataFrame:
    """A seeded hot-weather drive from the integrated model (A/C on; tests, not thesis data)."""

    rng = np.random.default_rng(seed)
    cond = TripConditions(cycle=mtudc_cycle(seed) if cycle == "mtudc" else cycle,
                          ambient_temp_degC=ambient_degC, ghi_W_m2=ghi_W_m2,
                          start_utc="2026-07-15T17:00:00Z", heading_deg=float(rng.uniform(0, 360)))
    u = trip_inputs(cond)
    init = initial_states(cond)
    for k in ("cabin_air_temp_degC", "interior_mass_temp_degC", "walls_temp_degC"):
        init[k] = ambient_degC + float(rng.uniform(5.0, 15.0))
    res = VehicleModel().simulate(u, dt_s=1.0, initial=init)
    day = day_from_sim(res.frame(0), u, rng)
    day["compressor_power_W"] = day["compressor_power_W"] + rng.normal(0.0, noise_W, len(day))
    return day



def synthetic_compressor_data(
    n_points: int = 170_000, seed: int = 0, noise_W: float = 40.0
) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic hot-weather compressor data for benchmarks (not the thesis data).

    Ambient 22-41 degC (the ANL hot-weather range of §3.8), supply air 4-20 degC; power
    rises with the ambient-supply difference and with ambient temperature (condenser):

    .. math:: P = \\max(0, -150 + 95 (T_{amb} - T_{sup}) + 1.5 (T_{amb} - 22)^2) + \\varepsilon

    Parameters
    ----------
    n_points : number of rows [-]
    seed : seed of ``numpy.random.default_rng``
    noise_W : standard deviation of the Gaussian noise [W]

    Returns
    -------
    X : (n_points, 2) ambient and supply-air temperature [degC]
    y : (n_points,) compressor electric power [W]
    """
    rng = np.random.default_rng(seed)
    t_amb = rng.uniform(22.0, 41.0, n_points)
    t_sup = rng.uniform(4.0, 20.0, n_points)
    p = np.maximum(0.0, -150.0 + 95.0 * (t_amb - t_sup) + 1.5 * (t_amb - 22.0) ** 2)
    return np.column_stack([t_amb, t_sup]), p + rng.normal(0.0, noise_W, n_points)


def train_benchmark(n_points: int = 170_000, seed: int = 0) -> dict[str, Any]:
    """Time the compressor training at the thesis' data size (1.7e5 points, §3.8) on one core.

    Trains LM and Adam (same split and initial weights) on
    :func:`synthetic_compressor_data`.

    Parameters
    ----------
    n_points : number of rows [-]
    seed : seed of the data, split and initial weights

    Returns
    -------
    result : ``n_points``, ``threads`` (1), ``lm_seconds`` [s], ``lm_epochs``,
        ``lm_best_epoch``, ``lm_stop_reason``, ``lm_test_r``, ``lm_test_mse_W2`` [W^2],
        ``adam_seconds`` [s], ``adam_epochs``, ``adam_best_epoch``, ``adam_stop_reason``,
        ``adam_val_mse_W2`` [W^2], ``lm_epochs_to_adam_val_mse`` (first LM epoch at or
        below Adam's best validation MSE), ``lm_seconds_per_epoch`` [s],
        ``load_average_1min`` (machine load while timing; timings scale with it) [-]
    """
    X, y = synthetic_compressor_data(n_points, seed)
    lm = fit_compressor_network(X, y, method="lm", seed=seed)
    adam = fit_compressor_network(X, y, method="adam", seed=seed)
    return {
        "n_points": int(n_points),
        "threads": 1,
        "lm_seconds": lm.wall_time_s,
        "lm_epochs": lm.epochs,
        "lm_best_epoch": lm.best_epoch,
        "lm_stop_reason": lm.stop_reason,
        "lm_seconds_per_epoch": lm.wall_time_s / max(lm.epochs, 1),
        "lm_test_r": lm.regression["test"].r,
        "lm_test_mse_W2": lm.mse_W2["test"],
        "adam_seconds": adam.wall_time_s,
        "adam_epochs": adam.epochs,
        "adam_best_epoch": adam.best_epoch,
        "adam_stop_reason": adam.stop_reason,
        "adam_val_mse_W2": adam.mse_W2["val"],
        "adam_test_r": adam.regression["test"].r,
        "lm_epochs_to_adam_val_mse": lm.epochs_to_reach(adam.history["val"].min(), "val"),
        "load_average_1min": float(os.getloadavg()[0]) if hasattr(os, "getloadavg") else None,
    }


__all__ = ["SYNTH_SITE", "SYNTH_T0_UTC", "SYNTH_TRUTH", "day_from_sim", "synthetic_catalyst_day",
           "synthetic_cabin_day", "synthetic_cd_drive", "synthetic_compressor_data",
           "synthetic_coolant_day", "synthetic_hot_day", "synthetic_linear_rc_day",
           "train_benchmark"]
