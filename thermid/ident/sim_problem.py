"""The cabin inputs of a lake day on a fit grid, for the whole-vehicle simulator.

:func:`day_inputs` turns a fused day table into the prescribed-mode inputs of
:class:`thermid.sim.model.VehicleModel`: the measured HVAC supply air (temperature and
mass flow), the test heater, ambient, speed, occupants and the solar loads that drive the
node equations, Eq. (3.1)-(3.3) with the heat flows of Eq. (3.4)-(3.10);
:func:`measured_outputs` and :func:`grid_channels` put the measurements and every other
logged channel on the same grid. :func:`thermid.ident.days.cabin_day` assembles them into
a :class:`~thermid.ident.days.DayProblem`, which
:class:`thermid.ident.replay.DayReplay` replays. The cabin defaults of that replay are:

* output ``cabin_air_temp_degC`` (mean of the five EasyLog sensors, Fig. 4.3) compared
  with the air-node state ``cabin_air_temp_degC``, or with ``cabin_sensor_temp_degC``
  when the ``sensor_lag`` effect is on;
* ``T_i`` (and the sensor state) start at the first measurement;
* ``T_m0`` [degC], ``T_w0`` [degC], the initial interior-mass and wall temperatures,
  are per-day parameters (:data:`INITIAL_STATE_PARAMETERS`; their first guess is the
  first cabin measurement: a soaked car).

Resampling
----------
The 1 Hz fused table is averaged onto a grid of ``step_s`` (e.g. 10 s). The simulator
holds an input over a step (zero-order hold from ``t_k`` to ``t_k + step``), so inputs
are averaged over ``[t_k, t_k + step)``; the model output at ``t_k`` is a state at that
instant, so measurements are averaged over the centred window
``[t_k - step/2, t_k + step/2)``. Missing inputs are linearly interpolated (with a
:class:`~thermid.errors.DataQualityWarning` naming the channel); missing measurements
stay NaN and are left out of the residuals.

Inputs derived from the table
-----------------------------
=========================  ==============================================================
model input                from
=========================  ==============================================================
ambient_temp_degC          ``ambient_temp_degC`` (CAN), else ``weather_air_temp_degC``;
                           on an ``indoors`` day (manifest) a station file is the room
                           thermometer and is preferred (the CAN outside-air signal has
                           a 0.5 K quantum), CAN filling its gaps
supply_air_temp_degC       ``supply_air_temp_degC`` (``supply_air="measured"``, the
                           default); with ``supply_air="heater_core"`` the nominal heater
                           core's T_sup,nom where the core runs at capacity (below)
core_heat_nominal_W        only with ``supply_air="heater_core"``: m_dot c_p (T_sup,nom -
                           T_in) [W] at capacity, 0 where the supply is regulated (the
                           input of the ``heater_core_fouling`` candidate)
supply_mass_flow_kg_s      the measured flow ``supply_air_flow_kg_s`` (or a column
                           ``supply_mass_flow_kg_s``) if present, else blower curve (§2.4,
                           Fig. 4.2) at the fan setting of ``blower_pct``, the vent mode and
                           the engine state, times the inlet-air density at ambient
solar_wall_W, solar_glass_W  :func:`thermid.sim.solar.cabin_solar_inputs` from ``ghi_W_m2``,
                           the site and heading of the manifest (Eq. (3.9)-(3.12))
sky_temp_degC              Swinbank clear sky from ambient corrected for the cloud cover
                           the logged GHI implies (``sky_temp="cloud"``), Swinbank clear
                           sky (``"swinbank"``), or ambient (``"ambient"``: indoors, the
                           room walls are the "sky")
occupants                  manifest ``occupants`` while the vehicle is on, else 0
vehicle_on                 ``vehicle_on`` column, else 1 where any of the CAN channels
                           ``blower_pct``, ``vehicle_speed_m_s``, ``hv_battery_voltage_V``,
                           ``engine_speed_rpm`` is present (the bus is awake), else 0
others                     a column of the same name (``test_heater_power_W``,
                           ``vehicle_speed_m_s``, ``fuel_rate_kg_s``, ``engine_on``, ...)
=========================  ==============================================================

Supply air from the nominal heater core
---------------------------------------
The measured supply-air temperature already carries a fouled heater core, so a cabin
model driven by it cannot miss the fouling. With ``supply_air="heater_core"``
(:func:`heater_core_supply`) the supply air the model sees is, while the core runs at
capacity, the counter-flow eps-NTU outlet of the *nominal* core, Eq. (3.14)-(3.20):
``T_sup,nom = T_in + eps(NTU, C_r) C_min / C_air (T_c,in - T_in)`` with the measured
core inlet coolant ``heater_core_inlet_temp_degC`` (de-lagged, 5 s probe), the inlet air
``T_in`` (recirculation mix of cabin and ambient), the blower-curve air mass flow and the
coolant flow through the core (``coolant_mass_flow_kg_s``, default the simulator's
``m_coolant_core_kg_s``), at the nominal ``ua_core_nominal_W_K`` [W K^-1] (default the
simulator's ``UA_core_W_K``, or a heater-core fit's UA). "At capacity" is the heater-core
fit's rule (:func:`~thermid.ident.heater_core_fit.supply_regulated`): the cabin reading,
de-lagged (20 s probe), more than ``capacity_margin_K`` below the day's
``setpoint_degC``; elsewhere the climate control regulates the supply temperature and the
measurement is used. The de-lags matter on testbench cold drives (measured on three
drives without fouling, T_sup,nom against the de-lagged supply-air reading on the
at-capacity steps): with the raw cabin reading the 3 K rule keeps the last 2-3 steps of
the warm-up "at capacity" although the control already regulates, and T_sup,nom there is
up to 9-14 K too high; with the raw core reading (and a 4-5 K margin that avoids those
steps) T_sup,nom is 0.4-0.7 K low on average, the lagging core probe; with both
de-lagged the mean is +0.3 K and the largest +0.7 to +1.3 K, against the 8-9 K a
UA_core lowered by 40 % takes off the supply air.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, DataQualityWarning
from thermid.ident.heater_core_fit import (
    CAPACITY_MARGIN_K,
    SENSOR_TAU_S,
    inlet_air_temp,
    supply_regulated,
)
from thermid.ident.sensor_lag import delag
from thermid.sim.blower import (
    BlowerCurve,
    air_density_kg_m3,
    blower_pct_to_setting,
    default_blower_curve,
)
from thermid.sim.geometry import CP_AIR_J_KG_K, CabinGeometry
from thermid.sim.heater_core import heater_core
from thermid.sim.layout import ALL_PARAMETERS, INPUT_NAMES
from thermid.sim.parameters import Parameter
from thermid.sim.solar import cabin_solar_inputs, cloudy_sky_temperature_degC, sky_temperature_degC

CABIN_OUTPUT = "cabin_air_temp_degC"
CABIN_SENSOR_CHANNELS: tuple[str, ...] = (
    "cabin_ip_temp_degC", "cabin_front_head_temp_degC", "cabin_rear_head_temp_degC",
    "cabin_footwell_temp_degC", "cabin_rear_shelf_temp_degC",
)
"""The five EasyLog cabin channels whose mean is ``cabin_air_temp_degC``."""

INITIAL_STATE_PARAMETERS: dict[str, str] = {
    "T_i0": "cabin_air_temp_degC",
    "T_m0": "interior_mass_temp_degC",
    "T_w0": "walls_temp_degC",
    "T_s0": "cabin_sensor_temp_degC",
    "T_c0": "coolant_temp_degC",
    "T_hl0": "heater_loop_temp_degC",
    "T_cat0": "catalyst_temp_degC",
    "T_b0": "hv_battery_temp_degC",
}
"""Initial-state parameter name -> simulator state it sets [degC]."""

CAN_AWAKE_CHANNELS: tuple[str, ...] = (
    "blower_pct", "vehicle_speed_m_s", "hv_battery_voltage_V", "engine_speed_rpm",
)
DEFAULT_ALBEDO = 0.2


def initial_state_parameter(name: str, value: float = 20.0, *, vary: bool = True,
                            description: str | None = None) -> Parameter:
    """A per-day initial-state :class:`Parameter` [degC] (bounds -60..150 degC).

    Parameters
    ----------
    name : key of :data:`INITIAL_STATE_PARAMETERS`, e.g. ``"T_m0"``
    value : start value [degC]
    vary : free in the fit
    description : one line; default names the state
    """
    if name not in INITIAL_STATE_PARAMETERS:
        raise ConfigError(f"unknown initial-state parameter {name!r}; known: "
                          f"{sorted(INITIAL_STATE_PARAMETERS)}")
    return Parameter(name, float(value), "degC", -60.0, 150.0, vary=vary, per_day=True,
                     description=description or f"initial {INITIAL_STATE_PARAMETERS[name]}")


# ----------------------------------------------------------------------------- resampling
def _interval_means(t: np.ndarray, x: np.ndarray, edges: np.ndarray, *,
                    instantaneous: bool = False) -> np.ndarray:
    """Mean of the finite samples of x in each interval [edges[j], edges[j+1]); NaN if none.

    ``instantaneous=False`` (inputs held over a sample, zero-order hold): a sample at t
    stands for [t, t + dt) and belongs to the interval with edges[j] <= t < edges[j+1].
    ``instantaneous=True`` (measured states, e.g. a temperature at t): a sample lying on
    an edge counts half in each neighbouring interval (trapezoidal weights), so the
    weighted mean time of a window of regular samples is its centre. Without this a
    window of 10 one-second samples t_k - 5 .. t_k + 4 centres on t_k - 0.5 s, a timing
    error that a fast air mode turns into a C_i bias of several standard errors.
    """
    n = edges.size - 1
    fin = np.isfinite(x)
    idx = np.searchsorted(edges, t, side="right") - 1
    w = np.ones(t.size)
    extra_idx = np.empty(0, dtype=int)
    extra_w = np.empty(0)
    extra_x = np.empty(0)
    if instantaneous and t.size > 1:
        tol = 1e-6 * float(np.median(np.diff(t)))
        pos = np.clip(idx, 0, edges.size - 1)
        on_edge = np.abs(t - edges[pos]) <= tol
        on_edge &= (idx >= 0) & (idx <= n)
        w = np.where(on_edge, 0.5, 1.0)
        # the other half goes to the interval on the left of the edge
        left = on_edge & (idx >= 1) & fin
        extra_idx, extra_w, extra_x = idx[left] - 1, np.full(int(left.sum()), 0.5), x[left]
    ok = fin & (idx >= 0) & (idx < n)
    ii = np.r_[idx[ok], extra_idx]
    ww = np.r_[w[ok], extra_w]
    xx = np.r_[x[ok], extra_x]
    s = np.bincount(ii, weights=ww * xx, minlength=n)[:n]
    c = np.bincount(ii, weights=ww, minlength=n)[:n]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, s / np.where(c > 0, c, 1.0), np.nan)


def _fill_input(name: str, x: np.ndarray, day_id: str, default: float | None = None) -> np.ndarray:
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    if bad.all():
        if default is None:
            raise ConfigError(f"{day_id}: input {name!r} has no valid sample")
        return np.full_like(x, default)
    warnings.warn(
        f"{day_id}: input {name!r} missing in {int(bad.sum())} of {x.size} fit steps; "
        "interpolated linearly (inspect the day's ingest report for gaps)",
        DataQualityWarning, stacklevel=4)
    i = np.arange(x.size)
    return np.interp(i, i[~bad], x[~bad])


def manifest_dict(manifest: Any) -> dict[str, Any]:
    """A manifest (pydantic model, mapping or lake day report) as a plain dict of its
    fields (``{}`` for ``None``)."""
    if manifest is None:
        return {}
    if hasattr(manifest, "model_dump"):
        manifest = manifest.model_dump()
    m = dict(manifest)
    if "manifest" in m and isinstance(m["manifest"], Mapping):  # a lake day report
        m = dict(m["manifest"])
    return m


def supply_mass_flow_from_blower(
    blower_pct: np.ndarray,
    curve: BlowerCurve,
    *,
    vent_mode: np.ndarray | None = None,
    engine_on: np.ndarray | None = None,
    inlet_air_temp_degC: np.ndarray | float = 20.0,
) -> np.ndarray:
    """HVAC supply air mass flow [kg s^-1] from the CAN fan command (§2.4, Fig. 4.2).

    Parameters
    ----------
    blower_pct : fan command 0..100 [%]; NaN (bus asleep) counts as off
    curve : blower curve, fan setting -> volume flow [m^3 s^-1]; the setting scale is
        0..max(curve.fan_settings)
    vent_mode : 0 face, 1 defrost, per sample [-]; default face
    engine_on : 0/1 per sample [-]; default off
    inlet_air_temp_degC : air temperature at the blower inlet, for the density [degC]
    """
    pct = np.nan_to_num(np.asarray(blower_pct, dtype=float), nan=0.0)
    n_set = int(round(max(curve.fan_settings)))
    setting = blower_pct_to_setting(pct, n_set)
    vent = np.zeros(pct.shape) if vent_mode is None else np.nan_to_num(np.asarray(vent_mode, float))
    eng = np.zeros(pct.shape) if engine_on is None else np.nan_to_num(np.asarray(engine_on, float))
    rho = air_density_kg_m3(np.broadcast_to(np.asarray(inlet_air_temp_degC, float), pct.shape))
    out = np.zeros(pct.shape)
    for v, mode in ((0, "face"), (1, "defrost")):
        for e in (0, 1):
            sel = ((vent >= 0.5) == bool(v)) & ((eng >= 0.5) == bool(e))
            if sel.any():
                out[sel] = rho[sel] * curve.volume_flow_m3_s(setting[sel], mode, bool(e))
    return out


SUPPLY_AIR_MODES: tuple[str, ...] = ("measured", "heater_core")
"""Where the cabin problem's supply-air temperature comes from (module docstring)."""


def _cabin_reading(frame: pd.DataFrame) -> np.ndarray | None:
    """The measured cabin air temperature at the table's rate [degC]: the column
    ``cabin_air_temp_degC``, else the mean of the EasyLog channels present, else ``None``."""
    if CABIN_OUTPUT in frame.columns:
        return frame[CABIN_OUTPUT].to_numpy(dtype=float)
    present = [c for c in CABIN_SENSOR_CHANNELS if c in frame.columns]
    if not present:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.column_stack([frame[c].to_numpy(float) for c in present]), axis=1)


def _setpoint(frame: pd.DataFrame, m: Mapping[str, Any], day_id: str) -> np.ndarray | float:
    if "setpoint_degC" in frame.columns:
        return frame["setpoint_degC"].to_numpy(dtype=float)
    if m.get("setpoint_degC") is not None:
        return float(m["setpoint_degC"])
    raise ConfigError(f"{day_id}: supply_air='heater_core' needs the climate-control "
                      "set-point: a 'setpoint_degC' column or the manifest's setpoint_degC")


def heater_core_supply(
    frame: pd.DataFrame,
    edges: np.ndarray,
    ambient_degC: np.ndarray,
    supply_mass_flow_kg_s: np.ndarray,
    setpoint_degC: np.ndarray | float,
    *,
    ua_core_W_K: float | None = None,
    coolant_mass_flow_kg_s: float | None = None,
    capacity_margin_K: float | None = None,
    sensor_tau_s: Mapping[str, float] | None = None,
    day_id: str = "day",
) -> dict[str, np.ndarray]:
    """Supply air of the nominal heater core on the fit grid, Eq. (3.14)-(3.20).

    On each fit step ``[edges[k], edges[k+1])``: the core inlet coolant temperature
    ``T_c,in`` (``heater_core_inlet_temp_degC``) and the cabin reading are de-lagged at
    the table's rate (``x = y + tau dy/dt``, :func:`thermid.ident.sensor_lag.delag`; the
    raw reading where the de-lag is undefined, at the ends of the day) and averaged; the
    inlet air ``T_in`` is the recirculation mix of the cabin and ambient air
    (:func:`~thermid.ident.heater_core_fit.inlet_air_temp`); with ``C_air = m_dot c_p``
    (blower-curve mass flow) and
    ``C_c = m_dot,c c_p,c`` the counter-flow effectiveness at ``NTU = UA / C_min`` gives
    ``T_sup,nom = T_in + eps C_min / C_air (T_c,in - T_in)``
    (:func:`thermid.sim.heater_core.heater_core`).

    Parameters
    ----------
    frame : fused day table with ``time_s`` (or ``time_utc``),
        ``heater_core_inlet_temp_degC`` and the cabin reading
    edges : (T + 1,) fit-step edges [s], on the table's time axis
    ambient_degC : (T,) ambient on the grid [degC]
    supply_mass_flow_kg_s : (T,) supply-air mass flow on the grid [kg s^-1]
    setpoint_degC : climate-control set-point, per table row or one value [degC]
    ua_core_W_K : nominal heater-core conductance [W K^-1]; default the simulator's
        ``UA_core_W_K``
    coolant_mass_flow_kg_s : coolant flow through the core [kg s^-1]; default the
        simulator's ``m_coolant_core_kg_s``
    capacity_margin_K : :func:`~thermid.ident.heater_core_fit.supply_regulated` margin
        [K]; default :data:`~thermid.ident.heater_core_fit.CAPACITY_MARGIN_K`
    sensor_tau_s : probe time constants per channel [s] (default
        :data:`~thermid.ident.heater_core_fit.SENSOR_TAU_S`: core inlet 5 s, cabin 20 s);
        ``{}`` uses the raw readings
    day_id : used in messages

    Returns
    -------
    ``supply_air_temp_degC`` (T_sup,nom) [degC], ``at_capacity`` (bool: the cabin,
    de-lagged, more than the margin below the set-point, the core reading present and
    the blower on), ``core_heat_nominal_W`` = ``m_dot c_p (T_sup,nom - T_in)`` [W],
    ``inlet_air_temp_degC`` [degC] and ``core_inlet_temp_degC`` [degC], all (T,)
    """
    if "heater_core_inlet_temp_degC" not in frame.columns:
        raise ConfigError(f"{day_id}: supply_air='heater_core' needs the core inlet coolant "
                          "temperature 'heater_core_inlet_temp_degC'")
    cabin = _cabin_reading(frame)
    if cabin is None:
        raise ConfigError(f"{day_id}: supply_air='heater_core' needs the cabin reading "
                          f"{CABIN_OUTPUT!r} (or the EasyLog channels)")
    ua = float(ALL_PARAMETERS["UA_core_W_K"].value if ua_core_W_K is None else ua_core_W_K)
    m_cool = float(ALL_PARAMETERS["m_coolant_core_kg_s"].value if coolant_mass_flow_kg_s is None
                   else coolant_mass_flow_kg_s)
    if not (ua > 0 and m_cool > 0):
        raise ConfigError(f"{day_id}: nominal UA_core ({ua} W/K) and the core coolant flow "
                          f"({m_cool} kg/s) must be > 0")
    margin = CAPACITY_MARGIN_K if capacity_margin_K is None else float(capacity_margin_K)
    taus = dict(SENSOR_TAU_S if sensor_tau_s is None else sensor_tau_s)
    t = _time_s(frame)
    dt = float(np.median(np.diff(t)))

    def dl(x: np.ndarray, col: str) -> np.ndarray:
        tau = float(taus.get(col, 0.0))
        if tau <= 0:
            return x
        y = delag(x, tau, dt, half_window_s=max(10.0, dt))
        return np.where(np.isfinite(y), y, x)

    t_core = _interval_means(t, dl(frame["heater_core_inlet_temp_degC"].to_numpy(float),
                                   "heater_core_inlet_temp_degC"), edges)
    cab_raw = dl(cabin, CABIN_OUTPUT)
    cab = _interval_means(t, cab_raw, edges)
    sp = np.asarray(setpoint_degC, dtype=float)
    sp_grid = _interval_means(t, sp, edges) if sp.ndim == 1 else np.full(cab.shape, float(sp))
    t_in = inlet_air_temp(ambient_degC, cab)
    mdot = np.asarray(supply_mass_flow_kg_s, dtype=float)
    at_cap = (np.isfinite(cab) & ~supply_regulated(cab, sp_grid, margin) & np.isfinite(t_core)
              & (mdot > 0))
    hc = heater_core(mdot, m_cool, t_in, np.where(np.isfinite(t_core), t_core, t_in), ua)
    t_nom = hc["air_out_temp_degC"]
    return {"supply_air_temp_degC": t_nom, "at_capacity": at_cap,
            "core_heat_nominal_W": np.where(at_cap, mdot * CP_AIR_J_KG_K * (t_nom - t_in), 0.0),
            "inlet_air_temp_degC": t_in, "core_inlet_temp_degC": t_core}


SKY_TEMP_MODES: tuple[str, ...] = ("cloud", "swinbank", "ambient")
"""Sky temperature of :func:`day_inputs`: cloud-corrected from the logged GHI, Swinbank's
clear sky, or the ambient air (indoors)."""


def day_inputs(
    frame: pd.DataFrame,
    manifest: Any = None,
    *,
    step_s: float = 10.0,
    blower: BlowerCurve | None = None,
    sky_temp: str = "swinbank",
    day_id: str = "day",
    supply_air: str = "measured",
    ua_core_nominal_W_K: float | None = None,
    coolant_mass_flow_kg_s: float | None = None,
    capacity_margin_K: float | None = None,
    geometry: CabinGeometry | None = None,
) -> tuple[np.ndarray, pd.DatetimeIndex | None, dict[str, np.ndarray]]:
    """Model inputs of a fused day on the fit grid (table in the module docstring).

    Parameters
    ----------
    frame : fused day (canonical channels), with ``time_s`` [s] (or ``time_utc``)
    manifest : the day's manifest or lake day report (site, heading, occupants)
    step_s : fit step [s]
    blower : blower curve for the supply mass flow; default
        :func:`thermid.sim.blower.default_blower_curve`
    sky_temp : ``"cloud"`` (outdoors: Swinbank's clear sky corrected for the cloud cover
        the logged GHI implies, :func:`thermid.sim.solar.cloudy_sky_temperature_degC`;
        clear sky with a warning where GHI or the site is missing), ``"swinbank"``
        (outdoors, clear sky) or ``"ambient"`` (indoors)
    day_id : used in messages
    supply_air : ``"measured"`` (default): the supply-air input is the measured
        ``supply_air_temp_degC``; ``"heater_core"``: where the core runs at capacity it
        is the nominal heater core's ``T_sup,nom`` (:func:`heater_core_supply`), and the
        input ``core_heat_nominal_W`` [W] is added (0 where the supply is regulated)
    ua_core_nominal_W_K : nominal heater-core UA [W K^-1] (``"heater_core"``); default
        the simulator's ``UA_core_W_K``
    coolant_mass_flow_kg_s : coolant flow through the core [kg s^-1] (``"heater_core"``);
        default the simulator's ``m_coolant_core_kg_s``
    capacity_margin_K : at-capacity margin below the set-point [K] (``"heater_core"``);
        default :data:`~thermid.ident.heater_core_fit.CAPACITY_MARGIN_K`
    geometry : the vehicle's cabin surfaces for the solar inputs (areas [m^2], tilts and
        azimuths [deg], :func:`thermid.sim.geometry.geometry_of` of its vehicle file);
        default the default vehicle's

    Returns
    -------
    time_s : (T,) grid [s] (starting at 0)
    time_utc : (T,) UTC grid times, or ``None`` without a ``time_utc`` column
    inputs : input name -> (T,) values on the grid [channel units]
    """
    if sky_temp not in SKY_TEMP_MODES:
        raise ConfigError(f"sky_temp must be one of {list(SKY_TEMP_MODES)}, got {sky_temp!r}")
    if supply_air not in SUPPLY_AIR_MODES:
        raise ConfigError(f"supply_air must be one of {list(SUPPLY_AIR_MODES)}, got {supply_air!r}")
    if not step_s > 0:
        raise ConfigError(f"step_s must be > 0, got {step_s}")
    m = manifest_dict(manifest)
    t = _time_s(frame)
    grid = _grid(t, step_s)
    if grid.size < 2:
        raise ConfigError(f"{day_id}: day shorter than two fit steps of {step_s} s")
    edges = np.r_[grid, grid[-1] + step_s]
    n = grid.size

    def mean(col: str) -> np.ndarray:
        return _interval_means(t, frame[col].to_numpy(dtype=float), edges)

    cols = set(frame.columns)
    u: dict[str, np.ndarray] = {}
    has_station = ("weather_air_temp_degC" in cols
                   and np.isfinite(frame["weather_air_temp_degC"].to_numpy(float)).any())
    if has_station and bool(m.get("indoors", False)):
        # indoors the station is the room thermometer: better than the car's outside-air
        # sensor (CAN OtsAirTmp, 0.5 K quantum); the CAN value fills its gaps
        amb = mean("weather_air_temp_degC")
        if "ambient_temp_degC" in cols:
            amb = np.where(np.isfinite(amb), amb, mean("ambient_temp_degC"))
    elif "ambient_temp_degC" in cols and np.isfinite(frame["ambient_temp_degC"].to_numpy(float)).any():
        amb = mean("ambient_temp_degC")
        if "weather_air_temp_degC" in cols:  # bus asleep: the weather station fills in
            w = mean("weather_air_temp_degC")
            amb = np.where(np.isfinite(amb), amb, w)
    elif "weather_air_temp_degC" in cols:
        amb = mean("weather_air_temp_degC")
    else:
        raise ConfigError(f"{day_id}: needs 'ambient_temp_degC' or 'weather_air_temp_degC'")
    u["ambient_temp_degC"] = _fill_input("ambient_temp_degC", amb, day_id)
    # vehicle on: explicit column, else the CAN bus is awake
    if "vehicle_on" in cols:
        von = np.nan_to_num(mean("vehicle_on"), nan=0.0)
    else:
        awake = np.zeros(len(frame), dtype=bool)
        for c in CAN_AWAKE_CHANNELS:
            if c in cols:
                awake |= np.isfinite(frame[c].to_numpy(float))
        von = np.nan_to_num(_interval_means(t, awake.astype(float), edges), nan=0.0)
    u["vehicle_on"] = von
    u["occupants"] = float(m.get("occupants", 0) or 0) * (von > 0.5)
    # every other model input carried by a column of the same name
    skip = {"ambient_temp_degC", "vehicle_on", "occupants", "sky_temp_degC", "solar_wall_W",
            "solar_glass_W", "supply_mass_flow_kg_s"}
    zero_default = {"test_heater_power_W", "vehicle_speed_m_s", "fuel_rate_kg_s", "engine_on",
                    "engine_speed_rpm", "heater_power_W", "compressor_power_W", "heater_on",
                    "hv_battery_current_A", "battery_heater_W"}
    for name in INPUT_NAMES:
        if name in skip or name not in cols:
            continue
        x = mean(name)
        if name in zero_default:
            x = np.nan_to_num(x, nan=0.0)  # bus asleep: no speed, no fuel, heater off
        u[name] = x
    if "supply_air_temp_degC" in u:
        sup = u["supply_air_temp_degC"]
    else:
        sup = np.full(n, np.nan)
    # supply mass flow (measured: the canonical supply_air_flow_kg_s or a model-input column;
    # else blower curve x fan setting)
    flow_col = next((c for c in ("supply_air_flow_kg_s", "supply_mass_flow_kg_s")
                     if c in cols and np.isfinite(frame[c].to_numpy(float)).any()), None)
    if flow_col is not None:
        mdot = np.nan_to_num(mean(flow_col), nan=0.0)
    elif "blower_pct" in cols:
        mdot = supply_mass_flow_from_blower(
            mean("blower_pct"), blower or default_blower_curve(),
            vent_mode=np.round(mean("vent_mode")) if "vent_mode" in cols else None,
            engine_on=np.round(mean("engine_on")) if "engine_on" in cols else None,
            inlet_air_temp_degC=inlet_air_temp(u["ambient_temp_degC"],
                                                mean("cabin_air_temp_degC") if "cabin_air_temp_degC" in cols else None))
    else:
        mdot = np.zeros(n)
    no_sup = ~np.isfinite(sup) & (mdot > 0)
    if no_sup.any():
        warnings.warn(
            f"{day_id}: blower on but no supply_air_temp_degC in {int(no_sup.sum())} fit "
            "steps; supply flow set to 0 there (log the supply-air message)",
            DataQualityWarning, stacklevel=3)
        mdot = np.where(no_sup, 0.0, mdot)
    u["supply_mass_flow_kg_s"] = mdot
    u["supply_air_temp_degC"] = np.where(np.isfinite(sup), sup, u["ambient_temp_degC"]) \
        if np.isfinite(sup).any() else u["ambient_temp_degC"].copy()
    if supply_air == "heater_core":
        hc = heater_core_supply(
            frame, edges, u["ambient_temp_degC"], mdot, _setpoint(frame, m, day_id),
            ua_core_W_K=ua_core_nominal_W_K, coolant_mass_flow_kg_s=coolant_mass_flow_kg_s,
            capacity_margin_K=capacity_margin_K, day_id=day_id)
        cap = hc["at_capacity"]
        u["supply_air_temp_degC"] = np.where(cap, hc["supply_air_temp_degC"],
                                             u["supply_air_temp_degC"])
        u["core_heat_nominal_W"] = hc["core_heat_nominal_W"]
    # solar loads, Eq. (3.9)-(3.12), at the step midpoints
    time_utc = None
    if "time_utc" in cols:
        t0 = pd.Timestamp(frame["time_utc"].iloc[0])
        t0 = t0.tz_localize("UTC") if t0.tzinfo is None else t0.tz_convert("UTC")
        time_utc = pd.DatetimeIndex(t0 + pd.to_timedelta(grid - t[0], unit="s"))
    site = m.get("site") or {}
    if hasattr(site, "model_dump"):
        site = site.model_dump()
    if "ghi_W_m2" in cols and np.isfinite(frame["ghi_W_m2"].to_numpy(float)).any():
        if time_utc is None or not site:
            raise ConfigError(f"{day_id}: ghi_W_m2 present but no time_utc column or no "
                              "manifest site; the solar loads need both")
        ghi = _fill_input("ghi_W_m2", mean("ghi_W_m2"), day_id, 0.0)
        alb = mean("albedo_frac") if "albedo_frac" in cols else np.full(n, np.nan)
        alb = np.where(np.isfinite(alb), alb, DEFAULT_ALBEDO)
        mid = time_utc + pd.to_timedelta(step_s / 2.0, unit="s")
        sol = cabin_solar_inputs(mid, np.clip(ghi, 0.0, None), float(site["latitude_deg"]),
                                 float(site["longitude_deg"]), float(m.get("heading_deg", 0.0) or 0.0),
                                 alb, geometry=geometry,
                                 altitude_m=float(site.get("altitude_m", 0.0) or 0.0))
        u["solar_wall_W"] = sol["solar_wall_W"].to_numpy()
        u["solar_glass_W"] = sol["solar_glass_W"].to_numpy()
    else:
        u["solar_wall_W"] = np.zeros(n)
        u["solar_glass_W"] = np.zeros(n)
    u["sky_temp_degC"] = (
        u["ambient_temp_degC"].copy() if sky_temp == "ambient"
        else sky_temperature_degC(u["ambient_temp_degC"]) if sky_temp == "swinbank"
        else cloudy_sky_temperature_degC(
            u["ambient_temp_degC"], mean("ghi_W_m2") if "ghi_W_m2" in cols else None,
            None if time_utc is None else time_utc + pd.to_timedelta(step_s / 2.0, unit="s"),
            site, where=day_id))
    for k, v in u.items():
        if k not in ("supply_air_temp_degC",):
            u[k] = _fill_input(k, np.asarray(v, dtype=float), day_id, 0.0)
    return grid - t[0], time_utc, u


HEATER_POWER_EFFECTS: tuple[str, ...] = ("ptc_air", "heater_to_coolant")
"""Effects through which a logged ``heater_power_W`` reaches a node."""


def check_heater_path(inputs: Mapping[str, np.ndarray], effects: Sequence[str], day_id: str, *,
                      max_unreached_frac: float = 0.1) -> None:
    """Refuse a model in which a logged heater power reaches no node.

    The heater's heat reaches the cabin through an effect reading ``heater_power_W``
    (``ptc_air``; ``heater_to_coolant`` into a coolant node) or, for a heater behind a
    heater core, as supply air (``supply_air`` with a nonzero supply mass flow). Where the
    heater runs (> 50 W) and neither path carries heat, its energy is lost to the model.

    Parameters
    ----------
    inputs : model inputs on the fit grid (:func:`day_inputs`) [channel units]
    effects : effects switched on
    day_id : used in the message
    max_unreached_frac : largest tolerated fraction of the heater energy with no path [-]

    Raises
    ------
    ConfigError
        More than ``max_unreached_frac`` of the logged heater energy reaches no node; the
        message names the channel and the fix.
    """
    p = np.asarray(inputs.get("heater_power_W", np.zeros(1)), dtype=float)
    on = p > 50.0
    if not on.any() or any(e in effects for e in HEATER_POWER_EFFECTS):
        return
    mdot = np.asarray(inputs.get("supply_mass_flow_kg_s", np.zeros_like(p)), dtype=float)
    carried = (mdot > 0.0) if "supply_air" in effects else np.zeros_like(on)
    lost = float(p[on & ~carried].sum()) / float(p[on].sum())
    if lost > max_unreached_frac:
        raise ConfigError(
            f"{day_id}: channel heater_power_W logs {float(p[on].mean()):.0f} W on average while "
            f"on, but {lost:.0%} of that heat reaches no node of the model (no ptc_air or "
            "heater_to_coolant effect, no supply-air flow there); switch on ptc_air (vehicle "
            "heater kind ptc_air) or map supply_air_flow_kg_s / blower_pct")


def _grid(t: np.ndarray, step_s: float) -> np.ndarray:
    """Fit grid t0 + step/2, t0 + 3 step/2, ... [s]: every centred measurement window
    [t_k - step/2, t_k + step/2) lies inside the data (the first one too, so the
    initial air temperature is a full-window average)."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    n = int(math.floor((t[-1] + dt - t[0]) / step_s + 1e-9))
    return t[0] + step_s * (np.arange(n) + 0.5)


def _time_s(frame: pd.DataFrame) -> np.ndarray:
    if "time_s" in frame.columns:
        t = frame["time_s"].to_numpy(dtype=float)
    elif "time_utc" in frame.columns:
        tu = pd.to_datetime(frame["time_utc"], utc=True)
        t = (tu - tu.iloc[0]).dt.total_seconds().to_numpy()
    else:
        raise ConfigError("the day table needs a 'time_s' or a 'time_utc' column")
    if t.size < 2 or np.any(np.diff(t) <= 0) or not np.isfinite(t).all():
        raise ConfigError("the day table's time axis must be finite and strictly increasing")
    return t


def grid_channels(frame: pd.DataFrame, step_s: float = 10.0,
                  exclude: Sequence[str] = ()) -> pd.DataFrame:
    """Every numeric channel of a fused day averaged onto the fit grid of
    :func:`day_inputs` (interval means over ``[t_k, t_k + step)``), for the diagnosis's
    cross-correlations and regime maps: all the logged channels, not only the model's
    inputs.

    Parameters
    ----------
    frame : fused day table with ``time_s`` [s] (or ``time_utc``)
    step_s : fit step [s]
    exclude : columns left out (e.g. the measured outputs) besides the time columns
    """
    t = _time_s(frame)
    grid = _grid(t, step_s)
    edges = np.r_[grid, grid[-1] + step_s]
    skip = {"time_s", "time_utc", *exclude}
    cols = {c: _interval_means(t, frame[c].to_numpy(dtype=float), edges)
            for c in frame.columns if c not in skip and pd.api.types.is_numeric_dtype(frame[c])}
    return pd.DataFrame(cols)


def measured_outputs(frame: pd.DataFrame, names: Sequence[str], *, step_s: float = 10.0
                     ) -> np.ndarray:
    """Measured channels on the fit grid, (T, n_out), centred ``step_s`` averages.

    ``cabin_air_temp_degC`` missing from the table is the mean of the five EasyLog
    channels (:data:`CABIN_SENSOR_CHANNELS`) that are present.

    Parameters
    ----------
    frame : fused day with ``time_s`` or ``time_utc``
    names : measured channels [channel units]
    step_s : fit step [s]
    """
    t = _time_s(frame)
    grid = _grid(t, step_s)
    centred = np.r_[grid - step_s / 2.0, grid[-1] + step_s / 2.0]
    out = np.empty((grid.size, len(names)))
    for j, name in enumerate(names):
        if name in frame.columns:
            x = frame[name].to_numpy(dtype=float)
        elif name == CABIN_OUTPUT and any(c in frame.columns for c in CABIN_SENSOR_CHANNELS):
            x = _cabin_reading(frame)
        else:
            raise ConfigError(f"measured channel {name!r} not in the day table")
        out[:, j] = _interval_means(t, x, centred, instantaneous=True)
    return out


def frame_hash(frame: pd.DataFrame) -> str:
    """sha256 of a table's values and column names (stable across runs)."""
    h = hashlib.sha256()
    for c in frame.columns:
        h.update(str(c).encode())
        v = frame[c]
        if isinstance(v.dtype, pd.DatetimeTZDtype) or np.issubdtype(v.dtype, np.datetime64):
            h.update(pd.to_datetime(v, utc=True).astype("int64").to_numpy().tobytes())
        else:
            h.update(np.ascontiguousarray(pd.to_numeric(v, errors="coerce").to_numpy(float)).tobytes())
    return h.hexdigest()


__all__ = ["CABIN_OUTPUT", "CABIN_SENSOR_CHANNELS", "INITIAL_STATE_PARAMETERS",
           "SUPPLY_AIR_MODES", "day_inputs", "frame_hash", "heater_core_supply",
           "initial_state_parameter", "grid_channels", "manifest_dict", "measured_outputs",
           "supply_mass_flow_from_blower", "check_heater_path", "HEATER_POWER_EFFECTS"]
