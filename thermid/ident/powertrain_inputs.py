"""Prescribed-mode inputs of a powertrain (coolant, catalyst) lake day, thesis §3.3-3.7.

The coolant fit (:mod:`thermid.ident.coolant`), the catalyst fit
(:mod:`thermid.ident.catalyst`) and the day builders of :mod:`thermid.ident.days` read a
fused 1 Hz lake day through :func:`prescribed_inputs`; :func:`engine_segments` finds the
engine-off runs the catalyst cool-downs are cut from.

``fuel_rate_kg_s``, ``vehicle_speed_m_s``, ``ambient_temp_degC``, ``engine_speed_rpm``
are taken as measured; ``engine_on = engine_speed_rpm > 400``; ``heater_on =
heater_power_W > 50 W``; the blower volume flow is the blower curve at the fan setting
``blower_pct / 100 * 8`` (engine-on curve while the engine runs). The heat the heater
core draws from the engine coolant is derived from the air side of the core, Eq. (3.16):

.. math::

    \\dot Q_{core} = \\rho \\dot V_{blower} c_{p,air} \\max(T_{sup} - T_{in}, 0), \\qquad
    T_{in} = r T_{cabin} + (1 - r) T_e

counted only while the heater-core inlet temperature stays within ``valve_tol_K`` of the
coolant temperature now and over the next ``valve_window_s`` samples (the heater valve is
open and the core is fed by engine coolant; otherwise it is fed by the isolated
electric-heater loop; the look-ahead rejects the seconds after a cold soak when both loops
still sit at ambient). The inlet thermocouple reads through a first-order lag
(``inlet_tau_s``, 5 s), so the gap is the smaller of that to the coolant temperature and
to the coolant temperature through the same lag: during an engine burst the coolant warms
~0.8 K/s, and the unlagged gap of rate x lag (3-4 K) rejected 15-20 s of open-valve draw
per burst (~40 kJ, ~0.35 K of coolant temperature the model then kept after the restart,
issue 17). The valve opening itself is the mirror case: the probe comes down from the
hotter electric-heater loop (70 degC against 60 degC on the demo's -10 degC drive) and
took ~8 s to come within the tolerance, so the gap also takes the de-lagged reading
``T + tau dT/dt`` (:func:`~thermid.ident.sensor_lag.delag`, slope of a 5 s moving mean,
:data:`INLET_DELAG_HALF_WINDOW_S`): the probe's input, which meets the coolant from the
first or second sample after the valve opens. The ~27 kJ of draw those 8 s carry had been
made up by a lower ``k_heater_loss`` (0.088 against the truth's 0.15, issue 16). ``r`` is the recirculated
fraction (``recirc_frac``, 0.5) and ``rho`` the inlet air density (ideal gas, as the model).
While the valve is open the electric heater power also goes into the shared loop:
``heater_to_coolant_W = heater_power_W`` (else 0).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.sensor_lag import delag, sensor_lag
from thermid.sim.blower import BlowerCurve, blower_pct_to_setting, default_blower_curve
from thermid.sim.geometry import CP_AIR_J_KG_K

ENGINE_ON_RPM = 400.0
"""Engine speed above which the engine counts as running [rpm] (channel catalogue)."""
HEATER_ON_W = 50.0
"""Heater power above which the electric heater counts as on [W]."""
INLET_TAU_S = 5.0
"""Time constant of the heater-core inlet thermocouple [s] (the project's CAN
thermocouples, as the catalyst's)."""
INLET_DELAG_HALF_WINDOW_S = 2.0
"""Half-width of the moving mean whose slope de-lags the inlet probe for the valve test
[s]: the exact inverse amplifies the probe's ~0.1-0.2 K noise ~5x, past the 2 K tolerance
within the 11-sample look-ahead on one demo drive in three; +-2 s keeps the settling seen
from the first or second sample on every cold drive of both fleets."""


def _col(day: pd.DataFrame, name: str, default: float | None = None) -> np.ndarray:
    if name in day.columns:
        v = pd.to_numeric(day[name], errors="coerce").astype(float)
        if v.notna().any():
            return v.interpolate(limit_direction="both").to_numpy(dtype=float)
    if default is None:
        raise ConfigError(f"the day table has no usable {name!r} column")
    return np.full(len(day), float(default))


def day_time_s(day: pd.DataFrame) -> np.ndarray:
    """Seconds since the first sample [s], from ``time_s`` or the UTC index/column."""
    if "time_s" in day.columns:
        return day["time_s"].to_numpy(dtype=float)
    idx = day["time_utc"] if "time_utc" in day.columns else day.index
    t = pd.DatetimeIndex(idx)
    return ((t - t[0]) / pd.Timedelta(seconds=1)).to_numpy(dtype=float)


def prescribed_inputs(
    day: pd.DataFrame,
    *,
    blower: BlowerCurve | None = None,
    recirc_frac: float = 0.5,
    air_density_kg_m3: float = 101325.0 / (287.058 * 293.15),
    valve_tol_K: float = 2.0,
    valve_window_s: int = 10,
    inlet_tau_s: float = INLET_TAU_S,
) -> dict[str, np.ndarray]:
    """Inputs of :class:`VehicleModel` prescribed mode from a fused lake day (§3.3-3.7).

    Parameters
    ----------
    day : fused day table with canonical channels (1 Hz grid)
    blower : blower curve turning the fan setting into volume flow; default curve if ``None``
    recirc_frac : recirculated fraction r of the HVAC inlet air [-]
    air_density_kg_m3 : air density at 20 degC [kg m^-3]; scaled by 293.15 K / T_inlet
    valve_tol_K : heater valve counted open when |T_core,in - T_coolant| < this [K]
        now and over the next ``valve_window_s`` samples
    valve_window_s : look-ahead of that test [samples of the 1 Hz grid]
    inlet_tau_s : time constant of the heater-core inlet probe [s]; the valve test also
        accepts the coolant temperature passed through the same lag and the probe reading
        de-lagged by it (0 = none)

    Returns
    -------
    inputs : channel name -> (T,) float array (no NaN); the derivation of
        ``coolant_heat_draw_W`` and ``heater_to_coolant_W`` is in the module docstring

    Raises
    ------
    ConfigError
        if ``ambient_temp_degC`` is missing.
    """
    blower = blower or default_blower_curve()
    n = len(day)
    amb = _col(day, "ambient_temp_degC")
    rpm = _col(day, "engine_speed_rpm", 0.0)
    eng = (rpm > ENGINE_ON_RPM).astype(float)
    if "engine_on" in day.columns and "engine_speed_rpm" not in day.columns:
        eng = (_col(day, "engine_on", 0.0) > 0.5).astype(float)
    p_heat = np.clip(_col(day, "heater_power_W", 0.0), 0.0, None)
    heater_on = (p_heat > HEATER_ON_W).astype(float)
    fan = blower_pct_to_setting(_col(day, "blower_pct", 0.0))
    v_off = blower.volume_flow_m3_s(fan, "face", False)
    v_on = blower.volume_flow_m3_s(fan, "face", True)
    vflow = np.where(eng > 0.5, v_on, v_off)
    t_cool = _col(day, "coolant_temp_degC", np.nan) if "coolant_temp_degC" in day.columns else np.full(n, np.nan)
    cab_name = "cabin_air_temp_degC" if "cabin_air_temp_degC" in day.columns else "can_cabin_air_temp_degC"
    t_cab = _col(day, cab_name, None) if cab_name in day.columns else amb.copy()
    t_in = recirc_frac * t_cab + (1.0 - recirc_frac) * amb
    # blower volume flow at the inlet air density (as the simulator's climate control)
    mdot = air_density_kg_m3 * (293.15 / (t_in + 273.15)) * vflow
    if "supply_air_temp_degC" in day.columns and "heater_core_inlet_temp_degC" in day.columns:
        t_sup = _col(day, "supply_air_temp_degC")
        t_hc = _col(day, "heater_core_inlet_temp_degC")
        t = day_time_s(day)
        dt = float(np.median(np.diff(t))) if n > 1 else 1.0
        # the nearest of three: an unlagged inlet channel (a simulator day) matches the
        # coolant reading, a thermocouple its lagged copy while the coolant ramps, and the
        # de-lagged thermocouple the coolant while the probe settles after the valve opens
        lagged = sensor_lag(t_cool, dt, inlet_tau_s)
        unlagged = delag(t_hc, inlet_tau_s, dt, half_window_s=INLET_DELAG_HALF_WINDOW_S)
        gap = np.nan_to_num(np.fmin.reduce([np.abs(t_hc - t_cool), np.abs(t_hc - lagged),
                                            np.abs(unlagged - t_cool)]), nan=np.inf)
        # forward-looking max: both at ambient after a cold soak is not an open valve
        ahead = pd.Series(gap[::-1]).rolling(valve_window_s + 1, min_periods=1).max()
        valve = ahead.to_numpy()[::-1] < valve_tol_K
        q_air = mdot * CP_AIR_J_KG_K * np.clip(t_sup - t_in, 0.0, None)
        draw = np.where(valve, q_air, 0.0)
    else:
        t_sup = t_in.copy()
        valve = np.zeros(n, dtype=bool)
        draw = np.zeros(n)
    return {
        "ambient_temp_degC": amb,
        "vehicle_speed_m_s": np.clip(_col(day, "vehicle_speed_m_s", 0.0), 0.0, None),
        "fuel_rate_kg_s": np.clip(_col(day, "fuel_rate_kg_s", 0.0), 0.0, None),
        "engine_on": eng,
        "engine_speed_rpm": rpm,
        "coolant_heat_draw_W": draw,
        "heater_to_coolant_W": np.where(valve, p_heat, 0.0),
        "heater_on": heater_on,
        "heater_power_W": p_heat,
        "blower_flow_m3_s": vflow,
        "supply_mass_flow_kg_s": mdot,
        "supply_air_temp_degC": t_sup,
        "lambda_afr": _col(day, "lambda_afr", 1.0),
    }


def engine_segments(engine_on: np.ndarray, value: int, min_len: int) -> list[tuple[int, int]]:
    """Runs ``[start, stop)`` where ``engine_on == value`` lasting >= ``min_len`` samples."""
    e = (np.asarray(engine_on) > 0.5).astype(int)
    edges = np.flatnonzero(np.diff(np.r_[-1, e, -1]) != 0)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if e[a] == value and b - a >= min_len:
            out.append((int(a), int(b)))
    return out


__all__ = ["ENGINE_ON_RPM", "HEATER_ON_W", "INLET_DELAG_HALF_WINDOW_S", "INLET_TAU_S", "day_time_s", "engine_segments", "prescribed_inputs"]
