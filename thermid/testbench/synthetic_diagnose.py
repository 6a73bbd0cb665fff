"""Simulator-generated days with a hidden effect, for checking the diagnosis.

The truth is a :class:`~thermid.sim.model.VehicleModel` (prescribed control) with the
hidden effect switched on; the model to be diagnosed is the same structure without it.
Measurements get seeded AR(1) noise. Inputs are piecewise-constant random schedules
(drive/park, sun and cloud, heading, occupants, HVAC supply) so that candidate effects are
excited differently.

Heater-core fouling: the model's supply temperature is the coolant-based prediction with
the nominal core, ``T_sup,nom``; the truth's supply air is cooler,
``T_in + r (T_sup,nom - T_in)`` with ``r`` = fouled / nominal effectiveness (a fouled
``UA_core``). The column ``core_heat_nominal_W`` = ``m_dot c_p (T_sup,nom - T_in)`` [W].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.days import DayProblem
from thermid.ident.problem import ar1_noise
from thermid.ident.replay import DayReplay
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.sim.model import VehicleModel

CABIN_BASE_EFFECTS: tuple[str, ...] = (
    "supply_air", "conv_air_mass", "conv_air_wall", "conv_ext_wall", "rad_mass_wall", "rad_wall_sky",
)
"""Cabin structure the synthetic checks start from (no solar, occupants, auxiliary)."""
COOLANT_BASE_EFFECTS: tuple[str, ...] = ("fuel_heat", "coolant_loss", "heater_core_draw")
"""Coolant structure the synthetic checks start from."""
FOULING_RATIO = 0.7
"""Fouled / nominal heater-core effectiveness of the heater-core fouling truth [-]."""


def _steps(rng, n, dt, lo_s, hi_s, draw) -> np.ndarray:
    out = np.empty(n)
    k = 0
    while k < n:
        m = int(rng.uniform(lo_s, hi_s) / dt)
        out[k:k + max(m, 1)] = draw()
        k += max(m, 1)
    return out


def cabin_inputs(seed: int, *, duration_s: float = 3 * 3600.0, dt_s: float = 10.0,
                 confounded: bool = False) -> pd.DataFrame:
    """Random but physical cabin inputs for one day.

    Parameters
    ----------
    seed : generator seed
    duration_s : day length [s]
    dt_s : sample period [s]
    confounded : sun and ambient rise together, parked, fixed heading (glass and shell
        solar gains then have the same time course)
    """
    rng = np.random.default_rng(seed)
    n = int(duration_s / dt_s)
    t = np.arange(n) * dt_s
    if confounded:
        ramp = np.clip(t / duration_s, 0, 1)
        ghi = 100 + 650 * ramp
        amb = -2.0 + 8.0 * ramp
        fg = np.full(n, 1.0)
        fw = np.full(n, 1.0)
        speed = np.zeros(n)
    else:
        cloud = _steps(rng, n, dt_s, 600, 1800, lambda: rng.uniform(0.1, 1.0))
        ghi = 700.0 * cloud * (0.6 + 0.4 * np.sin(np.pi * (t / duration_s * 0.8 + 0.1)))
        amb = rng.uniform(-5, 8) + 2.5 * np.sin(2 * np.pi * t / (2.2 * duration_s) + rng.uniform(0, 6))
        fg = _steps(rng, n, dt_s, 600, 1500, lambda: rng.uniform(0.3, 1.4))
        fw = _steps(rng, n, dt_s, 700, 1700, lambda: rng.uniform(0.3, 1.4))
        speed = _steps(rng, n, dt_s, 600, 1500,
                       lambda: 0.0 if rng.uniform() < 0.4 else rng.uniform(8, 28))
    occ = _steps(rng, n, dt_s, 1200, 3000, lambda: float(rng.integers(1, 5)))
    mdot = _steps(rng, n, dt_s, 400, 1200, lambda: rng.uniform(0.02, 0.08))
    tsup = _steps(rng, n, dt_s, 300, 900, lambda: rng.uniform(28, 50))
    t_in = amb
    return pd.DataFrame({
        "ambient_temp_degC": amb,
        "solar_glass_W": 1.6 * ghi * fg,
        "solar_wall_W": 4.0 * ghi * fw,
        "ghi_W_m2": ghi,
        "vehicle_speed_m_s": speed,
        "occupants": occ,
        "vehicle_on": np.ones(n),
        "supply_mass_flow_kg_s": mdot,
        "supply_air_temp_degC": tsup,
        "core_heat_nominal_W": mdot * CP_AIR_J_KG_K * (tsup - t_in),
        "blower_pct": 100 * mdot / 0.1,
    })


def coolant_inputs(seed: int, *, duration_s: float = 3 * 3600.0, dt_s: float = 10.0) -> pd.DataFrame:
    """Random coolant-side inputs: engine on/off with fuel, speed, blower, heater draw.

    Parameters
    ----------
    seed : generator seed
    duration_s : day length [s]
    dt_s : sample period [s]
    """
    rng = np.random.default_rng(seed)
    n = int(duration_s / dt_s)
    amb = rng.uniform(-10, 5) + np.zeros(n)
    eng = _steps(rng, n, dt_s, 600, 1500, lambda: float(rng.uniform() < 0.6))
    fuel = eng * _steps(rng, n, dt_s, 300, 900, lambda: rng.uniform(0.4e-3, 1.4e-3))
    speed = _steps(rng, n, dt_s, 500, 1400, lambda: 0.0 if rng.uniform() < 0.3 else rng.uniform(5, 30))
    blow = _steps(rng, n, dt_s, 400, 1100, lambda: rng.uniform(0.01, 0.12))
    draw = _steps(rng, n, dt_s, 600, 1600, lambda: rng.uniform(0.0, 2500.0))
    return pd.DataFrame({
        "ambient_temp_degC": amb, "engine_on": eng, "fuel_rate_kg_s": fuel,
        "vehicle_speed_m_s": speed, "blower_flow_m3_s": blow, "coolant_heat_draw_W": draw,
        "engine_speed_rpm": 1200 * eng, "heater_on": np.zeros(n),
    })


def make_day(day_id: str, seed: int, *, family: str = "cabin", hidden: Sequence[str] = (),
             base_effects: Sequence[str] | None = None, truth_params: Mapping[str, float] | None = None,
             noise_std: float | None = None, noise_rho: float = 0.6, duration_s: float = 3 * 3600.0,
             dt_s: float = 10.0, n_sub: int = 1, confounded: bool = False,
             fouling: bool = False, extra_inputs: Mapping[str, np.ndarray] | None = None
             ) -> DayReplay:
    """One synthetic day as a :class:`~thermid.ident.replay.DayReplay` of the model
    *without* the hidden effects (every state starts at ambient, no per-day initial-state
    parameter, k-step windows from the free run as in the lake diagnosis).

    Parameters
    ----------
    day_id : day id
    seed : seed of inputs and noise
    family : ``"cabin"`` (measured cabin temperature) or ``"coolant"`` (coolant temperature)
    hidden : effects on in the truth only
    base_effects : the structure both share (default :data:`CABIN_BASE_EFFECTS` or
        :data:`COOLANT_BASE_EFFECTS`)
    truth_params : true parameter values [their units]
    noise_std : AR(1) noise std [K]; default 0.1 (cabin), 0.3 (coolant)
    noise_rho : AR(1) noise lag-1 autocorrelation [-]
    duration_s : day length [s]
    dt_s : sample period [s]
    n_sub : Euler sub-steps per sample [-]
    confounded : see :func:`cabin_inputs`
    fouling : the truth's heater core is fouled (:data:`FOULING_RATIO`)
    extra_inputs : more input columns (e.g. for a user's effect)
    """
    if family == "cabin":
        u = cabin_inputs(seed, duration_s=duration_s, dt_s=dt_s, confounded=confounded)
        out = "cabin_air_temp_degC"
        base = CABIN_BASE_EFFECTS if base_effects is None else tuple(base_effects)
        std = 0.1 if noise_std is None else noise_std
    elif family == "coolant":
        u = coolant_inputs(seed, duration_s=duration_s, dt_s=dt_s)
        out = "coolant_temp_degC"
        base = COOLANT_BASE_EFFECTS if base_effects is None else tuple(base_effects)
        std = 0.3 if noise_std is None else noise_std
    else:
        raise ConfigError(f"family must be 'cabin' or 'coolant', got {family!r}")
    for k, v in dict(extra_inputs or {}).items():
        u[k] = np.asarray(v, dtype=float)
    model = VehicleModel(effects=base, control="prescribed")
    truth = model.with_effects(*hidden)
    u_truth = u.copy()
    if fouling:
        u_truth["supply_air_temp_degC"] = u["ambient_temp_degC"] + FOULING_RATIO * (
            u["supply_air_temp_degC"] - u["ambient_temp_degC"])
    tp = {k: np.array([float(v)]) for k, v in dict(truth_params or {}).items()}
    res = truth.simulate(u_truth, params=tp, dt_s=dt_s, n_sub=n_sub)
    col = "cabin_sensor_temp_degC" if out == "cabin_air_temp_degC" else out
    y = res.output(col)[0]
    rng = np.random.default_rng(10_000 + seed)
    y = y + ar1_noise(y.size, std, noise_rho, rng)
    problem = DayProblem(day_id, np.arange(len(u)) * float(dt_s),
                         {c: u[c].to_numpy(float) for c in u.columns}, y[:, None], (out,),
                         start_hour=8.0)
    return DayReplay(problem, model=model, initial_parameters={}, start_from_measurement=False,
                     n_sub=n_sub, k_step="free_run")
