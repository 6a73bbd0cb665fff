"""Heater-core effectiveness and UA from supply-air and coolant temperatures (§3.6).

Per sample, Eq. (3.14)-(3.18):
``eps = C_air (T_air,out - T_air,in) / (C_min (T_coolant,in - T_air,in))`` with
``C = m_dot c_p`` and ``C_min = min(C_air, C_coolant)``.

The heater-core conductance UA [W K^-1] is then fitted so that the counter-flow
epsilon-NTU relation (:func:`thermid.sim.heater_core.effectiveness_counterflow`,
NTU = UA / C_min) reproduces the measured supply-air temperature
T_air,out = T_air,in + eps C_min / C_air (T_coolant,in - T_air,in) (Eq. (3.20), printed
with a minus sign in the thesis; the air gains heat). The fit is a one-parameter
:class:`~thermid.ident.greybox.GreyBoxFitter` problem, so it gets the same intervals
(with the autocorrelation correction), warnings and JSON as every other fit.

Sensor lag
----------
The map is static, but the samples used come from warm-ups, where the coolant, the
supply air and the cabin all rise. Each probe is a first-order lag ``tau dy/dt = x - y``
(project CAN thermocouples at the supply vent and the core inlet ~5 s, EasyLog cabin
probes ~20 s; :data:`SENSOR_TAU_S`), so during a warm-up every reading is low by about
``tau dy/dt``. The errors do not cancel: on the demo fleet's drives the lagging
supply-air reading alone lowered UA by ~4 %, the lagging cabin reading (inlet air) by
up to ~6 %, and the fitted UA came out 244 W/K [230, 258] against a true 260 W/K.
:func:`fit_heater_core_from_frame` therefore de-lags each channel with the inverse of
the lag, ``x = y + tau dy/dt`` (:func:`delag`, derivative from a centred moving mean),
before Eq. (3.18). The air mass flow needs the vehicle's own blower curve (§2.4): the
default curve of a car whose blower moves 2 % more air biases UA by about 2 %.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from thermid.errors import ConfigError
from thermid.ident.base import Fitter
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.lake_day import Day
from thermid.ident.results import FitResult, to_jsonable, write_json_atomic
from thermid.ident.sensor_lag import delag
from thermid.sim.blower import BlowerCurve, blower_pct_to_setting
from thermid.sim.geometry import CP_AIR_J_KG_K, CP_COOLANT_J_KG_K
from thermid.sim.heater_core import effectiveness_counterflow, heater_core
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.parameters import Parameter, ParameterSet

OUTPUT = "supply_air_temp_degC"
HEATER_CORE_CHANNELS: tuple[str, ...] = ("supply_air_temp_degC", "heater_core_inlet_temp_degC",
                                         "blower_pct")
"""Channels a day must log to enter the heater-core fit."""
SENSOR_TAU_S: Mapping[str, float] = MappingProxyType({
    "supply_air_temp_degC": 5.0, "heater_core_inlet_temp_degC": 5.0,
    "cabin_air_temp_degC": 20.0,
})
"""First-order time constants of the probes behind the heater-core channels [s]: the
project's CAN thermocouples (supply vent, core inlet) and the EasyLog cabin probes
(the air-temperature loggers of Table 2.2)."""


def inlet_air_temp(ambient_degC: np.ndarray, cabin_degC: np.ndarray | None) -> np.ndarray:
    """HVAC inlet air temperature [degC]: the recirculated fraction of cabin air mixed with
    fresh ambient air (``recirc_frac`` of :data:`thermid.sim.layout.ALL_PARAMETERS`, the
    same mixing the simulator's climate control uses).

    Parameters
    ----------
    ambient_degC : fresh-air (ambient) temperature [degC]
    cabin_degC : cabin air temperature [degC], ``None`` for fresh air only; NaN samples
        take the ambient
    """
    r = ALL_PARAMETERS["recirc_frac"].value
    amb = np.asarray(ambient_degC, float)
    if cabin_degC is None:
        return amb
    cab = np.asarray(cabin_degC, float)
    return np.where(np.isfinite(cab), r * cab + (1.0 - r) * amb, amb)


CAPACITY_MARGIN_K = 3.0
"""Default margin of :func:`supply_regulated` [K]: the cabin more than this below its
set-point counts as "climate control asking for the hottest air"."""


def supply_regulated(cabin_temp_degC: np.ndarray, setpoint_degC: np.ndarray | float,
                     margin_K: float = CAPACITY_MARGIN_K) -> np.ndarray:
    """Samples whose supply-air temperature the climate control regulates [bool]; the
    others have the heater core at its eps-NTU capacity (§3.6).

    The climate control asks for a supply heat ``q_need`` and the core delivers
    ``min(q_need, q_max)`` with ``q_max = eps C_min (T_coolant,in - T_air,in)``
    (Eq. (3.17)-(3.18)); only while the cabin is well below its set-point is ``q_need``
    above ``q_max`` (blend door open, hottest air). A sample is regulated when the cabin
    is less than ``margin_K`` below the set-point (or above it). A NaN cabin reading is
    not "regulated": the caller decides (the heater-core fit keeps such samples, the
    cabin problem's ``supply_air="heater_core"`` does not treat them as at capacity).

    Parameters
    ----------
    cabin_temp_degC : cabin air temperature per sample [degC] (de-lag it first: a
        lagging probe reads low during a warm-up and leaves samples "at capacity" that
        the control already regulates)
    setpoint_degC : climate-control set-point, per sample or one value [degC]
    margin_K : margin below the set-point [K], >= 0
    """
    if not margin_K >= 0:
        raise ConfigError(f"capacity margin must be >= 0 K, got {margin_K}")
    cab = np.asarray(cabin_temp_degC, dtype=float)
    with np.errstate(invalid="ignore"):
        return cab > np.asarray(setpoint_degC, dtype=float) - margin_K


SUPPLY_DEMAND_TOL_K = 2.0
"""Default tolerance of :func:`supply_at_demand` [K]: the demand moves by ``kp_supply`` (8)
times the cabin reading's error, so a 0.25 K error of the de-lagged cabin probe moves it
by 2 K."""


def supply_demand_temp(cabin_temp_degC: np.ndarray, setpoint_degC: np.ndarray | float
                       ) -> np.ndarray:
    """Supply-air temperature the climate control asks for [degC]:
    ``T_set + kp_supply (T_set - T_cabin)``, at most ``T_supply_max_degC`` (the
    simulator's climate-control law and values, :data:`thermid.sim.layout.ALL_PARAMETERS`,
    as :func:`inlet_air_temp` takes its recirculated fraction).

    Parameters
    ----------
    cabin_temp_degC : cabin air temperature per sample [degC]
    setpoint_degC : set-point, per sample or one value [degC]
    """
    kp = ALL_PARAMETERS["kp_supply"].value
    t_max = ALL_PARAMETERS["T_supply_max_degC"].value
    tset = np.asarray(setpoint_degC, dtype=float)
    return np.minimum(tset + kp * (tset - np.asarray(cabin_temp_degC, dtype=float)), t_max)


def supply_at_demand(supply_temp_degC: np.ndarray, cabin_temp_degC: np.ndarray,
                     setpoint_degC: np.ndarray | float, tol_K: float = SUPPLY_DEMAND_TOL_K
                     ) -> np.ndarray:
    """Samples whose supply air reaches what the climate control asks for
    (:func:`supply_demand_temp`) within ``tol_K`` [bool]: the blend door regulates them,
    the core is not at its capacity there, whatever the cabin's distance to the set-point.

    The core runs at capacity only while the demand exceeds what it can give,
    ``q_need = C_air (T_demand - T_in) > q_max`` (Eq. (3.17)-(3.18)); the demand falls with
    the cabin error (``kp_supply`` per kelvin) and the capacity rises with the coolant, so
    with hot coolant the control regulates from well before the cabin is
    :data:`CAPACITY_MARGIN_K` below its set-point (on the testbench drives from about 4 K
    below). A sample at capacity reads below the demand; NaN readings are not "at
    demand".

    Parameters
    ----------
    supply_temp_degC : measured (de-lagged) supply-air temperature [degC]
    cabin_temp_degC : cabin air temperature [degC] (de-lagged)
    setpoint_degC : set-point, per sample or one value [degC]
    tol_K : tolerance below the demand [K], >= 0
    """
    if not tol_K >= 0:
        raise ConfigError(f"supply demand tolerance must be >= 0 K, got {tol_K}")
    demand = supply_demand_temp(cabin_temp_degC, setpoint_degC)
    with np.errstate(invalid="ignore"):
        return np.asarray(supply_temp_degC, dtype=float) > demand - tol_K


def _delag_segments(values: np.ndarray, time_s: np.ndarray, tau_s: float,
                    half_window_s: float, day: np.ndarray | None = None) -> np.ndarray:
    """:func:`delag` on each stretch of uniform time steps and of one ``day`` label
    (days concatenated: a derivative across a day boundary would be meaningless)."""
    out = np.full(values.shape, np.nan)
    if values.size < 2:
        return out
    step = np.diff(time_s)
    dt = float(np.median(step))
    brk = np.abs(step - dt) > 1e-6 * dt
    if day is not None:
        brk |= np.asarray(day)[1:] != np.asarray(day)[:-1]
    breaks = np.flatnonzero(brk) + 1
    for a, b in zip(np.r_[0, breaks], np.r_[breaks, values.size], strict=True):
        out[a:b] = delag(values[a:b], tau_s, dt, half_window_s=half_window_s)
    return out


def measured_effectiveness(
    air_in_temp_degC: np.ndarray,
    air_out_temp_degC: np.ndarray,
    coolant_in_temp_degC: np.ndarray,
    air_mass_flow_kg_s: np.ndarray | float,
    coolant_mass_flow_kg_s: np.ndarray | float,
    *,
    cp_air_J_kg_K: float = CP_AIR_J_KG_K,
    cp_coolant_J_kg_K: float = CP_COOLANT_J_KG_K,
    min_delta_K: float = 5.0,
) -> np.ndarray:
    """Per-sample heater-core effectiveness, Eq. (3.14)-(3.18) [-].

    Parameters
    ----------
    air_in_temp_degC : air temperature entering the core T_air,in [degC]
    air_out_temp_degC : supply-air temperature T_air,out [degC]
    coolant_in_temp_degC : coolant temperature at the core inlet T_coolant,in [degC]
    air_mass_flow_kg_s : air mass flow [kg s^-1]
    coolant_mass_flow_kg_s : coolant mass flow [kg s^-1]
    cp_air_J_kg_K, cp_coolant_J_kg_K : specific heats [J kg^-1 K^-1]
    min_delta_K : samples with T_coolant,in - T_air,in below this are NaN [K]

    Returns
    -------
    eps per sample, NaN where undefined (no flow, small driving difference, missing data)
    """
    t_in = np.asarray(air_in_temp_degC, dtype=float)
    t_out = np.asarray(air_out_temp_degC, dtype=float)
    t_c = np.asarray(coolant_in_temp_degC, dtype=float)
    c_air = np.broadcast_to(np.asarray(air_mass_flow_kg_s, float), t_in.shape) * cp_air_J_kg_K
    c_cool = np.broadcast_to(np.asarray(coolant_mass_flow_kg_s, float), t_in.shape) * \
        cp_coolant_J_kg_K
    c_min = np.minimum(c_air, c_cool)
    dt = t_c - t_in
    ok = (c_min > 0) & (dt >= min_delta_K) & np.isfinite(t_out)
    with np.errstate(invalid="ignore", divide="ignore"):
        eps = c_air * (t_out - t_in) / (c_min * dt)
    return np.where(ok, eps, np.nan)


class HeaterCoreProblem:
    """Static heater-core map as a :class:`~thermid.ident.problem.Replayable` (one output,
    ``supply_air_temp_degC``; parameter ``UA_hc`` [W K^-1])."""

    def __init__(self, day_id: str, time_s: np.ndarray, air_in_temp_degC: np.ndarray,
                 coolant_in_temp_degC: np.ndarray, air_mass_flow_kg_s: np.ndarray,
                 coolant_mass_flow_kg_s: float | np.ndarray, measured: np.ndarray) -> None:
        self.day_id = day_id
        self.output_names = (OUTPUT,)
        self.time_s = np.asarray(time_s, dtype=float)
        self.t_in = np.asarray(air_in_temp_degC, dtype=float)
        self.t_c = np.asarray(coolant_in_temp_degC, dtype=float)
        self.m_air = np.broadcast_to(np.asarray(air_mass_flow_kg_s, float), self.t_in.shape)
        self.m_cool = np.broadcast_to(np.asarray(coolant_mass_flow_kg_s, float), self.t_in.shape)
        self.measured = np.asarray(measured, dtype=float).reshape(-1, 1)

    def simulate(self, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Supply-air temperature (B, T, 1) [degC] for ``UA_hc`` (B,) [W K^-1]."""
        ua = np.asarray(params["UA_hc"], dtype=float)[:, None]
        out = heater_core(self.m_air, self.m_cool, self.t_in, self.t_c, ua)
        return np.broadcast_to(out["air_out_temp_degC"], (ua.shape[0], self.t_in.size))[..., None]

    def simulate_k_step(self, params: Mapping[str, np.ndarray], k: int) -> np.ndarray:
        """Static map: identical to :meth:`simulate`."""
        return self.simulate(params)


@dataclass
class HeaterCoreFitResult:
    """Outcome of :func:`fit_heater_core_ua`.

    Attributes
    ----------
    ua : fitted ``UA_hc`` parameter (value, stderr, ci95) [W K^-1]
    fit : the underlying :class:`FitResult`
    effectiveness_measured : per-sample eps from Eq. (3.18), NaN where unused [-]
    effectiveness_model : eps(NTU, C_r) at the fitted UA [-]
    ntu : UA / C_min per sample [-]
    used : mask of the samples in the fit
    """

    ua: Parameter
    fit: FitResult
    effectiveness_measured: np.ndarray
    effectiveness_model: np.ndarray
    ntu: np.ndarray
    used: np.ndarray

    def summary(self) -> dict[str, Any]:
        em, ef = self.effectiveness_measured[self.used], self.effectiveness_model[self.used]
        return {
            "ua_W_K": self.ua.value, "ua_stderr_W_K": self.ua.stderr,
            "ua_ci95_W_K": None if self.ua.ci95 is None else list(self.ua.ci95),
            "n_used": int(self.used.sum()),
            "effectiveness_measured_median": float(np.nanmedian(em)) if em.size else None,
            "effectiveness_model_median": float(np.median(ef)) if ef.size else None,
            "ntu_median": float(np.median(self.ntu[self.used])) if em.size else None,
        }

    def report(self) -> str:
        s = self.summary()
        head = ["[[Heater core (counter-flow eps-NTU, §3.6)]]",
                f"    samples used         = {s['n_used']}",
                f"    median eps measured  = {s['effectiveness_measured_median']}",
                f"    median eps model     = {s['effectiveness_model_median']}",
                f"    median NTU           = {s['ntu_median']}"]
        return "\n".join(head) + "\n" + self.fit.report()

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable({"schema_version": 1, "kind": "thermid.heater_core_fit",
                            "summary": self.summary(),
                            "fit": self.fit.to_dict(include_series=False)})

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` (deterministic bytes, atomic replace)."""
        return write_json_atomic(path, self.to_dict())


def fit_heater_core_ua(
    air_in_temp_degC: np.ndarray,
    air_out_temp_degC: np.ndarray,
    coolant_in_temp_degC: np.ndarray,
    air_mass_flow_kg_s: np.ndarray | float,
    coolant_mass_flow_kg_s: float,
    *,
    time_s: np.ndarray | None = None,
    ua_init_W_K: float = 150.0,
    ua_bounds_W_K: tuple[float, float] = (1.0, 1.0e4),
    min_delta_K: float = 5.0,
    loss: str = "linear",
    f_scale_K: float = 1.0,
    day_id: str = "heater_core",
    day: np.ndarray | None = None,
) -> HeaterCoreFitResult:
    """Fit the heater-core UA [W K^-1] to supply-air temperatures.

    Parameters
    ----------
    air_in_temp_degC : T_air,in per sample [degC]
    air_out_temp_degC : measured supply-air temperature T_air,out [degC]
    coolant_in_temp_degC : T_coolant,in per sample [degC]
    air_mass_flow_kg_s : air mass flow per sample or constant (from the blower curve) [kg s^-1]
    coolant_mass_flow_kg_s : coolant mass flow through the core [kg s^-1]
    time_s : sample times [s]; default 0, 1, 2, ...
    ua_init_W_K : start value [W K^-1]
    ua_bounds_W_K : (min, max) of UA [W K^-1]
    min_delta_K : samples with T_coolant,in - T_air,in below this are left out [K]
    loss : least_squares loss (``"soft_l1"`` for outlier-robust)
    f_scale_K : inlier scale of a robust loss [K]
    day_id : id written to the fit result
    day : day label per sample; with two or more days the interval also holds the
        scatter between the per-day UA estimates (:func:`_between_day_interval`)

    Returns
    -------
    :class:`HeaterCoreFitResult`
    """
    t_in = np.asarray(air_in_temp_degC, dtype=float)
    t_out = np.asarray(air_out_temp_degC, dtype=float)
    t_c = np.asarray(coolant_in_temp_degC, dtype=float)
    if not (t_in.shape == t_out.shape == t_c.shape) or t_in.ndim != 1:
        raise ConfigError("heater-core temperatures must be 1-D arrays of one length")
    m_air = np.broadcast_to(np.asarray(air_mass_flow_kg_s, float), t_in.shape)
    eps_meas = measured_effectiveness(t_in, t_out, t_c, m_air, coolant_mass_flow_kg_s,
                                      min_delta_K=min_delta_K)
    used = np.isfinite(eps_meas) & np.isfinite(t_in) & np.isfinite(t_c) & np.isfinite(m_air)
    if used.sum() < 3:
        raise ConfigError(
            f"only {int(used.sum())} usable heater-core samples (need coolant - air >= "
            f"{min_delta_K} K, air flow > 0 and all temperatures present)"
        )
    t = np.arange(t_in.size, dtype=float) if time_s is None else np.asarray(time_s, float)
    # unused samples get harmless finite inputs; their measurement is NaN (no residual)
    prob = HeaterCoreProblem(
        day_id, t, np.where(used, t_in, 0.0), np.where(used, t_c, 10.0),
        np.where(used, m_air, 0.1), coolant_mass_flow_kg_s, np.where(used, t_out, np.nan))
    params = ParameterSet.of([Parameter("UA_hc", ua_init_W_K, "W/K", *ua_bounds_W_K,
                                        description="heater-core conductance")])
    fitter = GreyBoxFitter(params, loss=loss, f_scale=f_scale_K)
    res = fitter.fit([prob], model_structure={"model": "heater_core_counterflow_eps_ntu",
                                              "equations": "thesis Eq. (3.14)-(3.20)"})
    ua = res.parameters["UA_hc"]
    if day is not None:
        labels = np.asarray(day, dtype=object)
        per_day = {}
        for lab in sorted(set(labels[used].tolist()), key=str):
            sel = labels == lab
            if (used & sel).sum() < 3:
                continue
            r = fit_heater_core_ua(t_in[sel], t_out[sel], t_c[sel], m_air[sel],
                                   coolant_mass_flow_kg_s, time_s=t[sel], ua_init_W_K=ua.value,
                                   ua_bounds_W_K=ua_bounds_W_K, min_delta_K=min_delta_K,
                                   loss=loss, f_scale_K=f_scale_K, day_id=str(lab))
            if r.ua.stderr is not None and r.ua.stderr > 0:
                per_day[str(lab)] = (r.ua.value, r.ua.stderr)
        if len(per_day) >= 2:
            se, ci, note = _between_day_interval(ua.value, ua.stderr, per_day)
            ua = replace(ua, stderr=se, ci95=ci)
            res = replace(res, parameters=ParameterSet.of([ua]),
                          ci_note=f"{res.ci_note}; {note}",
                          settings={**res.settings, "per_day_UA_hc_W_K": {
                              k: {"value": v, "stderr": e} for k, (v, e) in per_day.items()}})
    c_air = m_air * CP_AIR_J_KG_K
    c_cool = np.broadcast_to(np.asarray(coolant_mass_flow_kg_s, float), t_in.shape) * \
        CP_COOLANT_J_KG_K
    c_min, c_max = np.minimum(c_air, c_cool), np.maximum(c_air, c_cool)
    with np.errstate(invalid="ignore", divide="ignore"):
        ntu = np.where(c_min > 0, ua.value / c_min, np.nan)
        cr = np.where(c_max > 0, c_min / c_max, np.nan)
    eps_model = effectiveness_counterflow(ntu, cr)
    return HeaterCoreFitResult(ua, res, eps_meas, eps_model, ntu, used)


def random_effects_interval(value: float, stderr: float | None,
                            estimates: Mapping[str, tuple[float, float]], *,
                            unit: str = "W/K", between: str = "day"
                            ) -> tuple[float, tuple[float, float], str]:
    """Standard error and 95 % interval of a pooled estimate that also hold the scatter
    between groups (DerSimonian-Laird random effects over the per-group estimates).

    The pooled least-squares interval only knows the residual noise of each sample; an
    error specific to one group (a day: a lagging or stratified cabin reading, a
    blower-curve error, a clock offset; a car: its own capacities and conductances) shifts
    all samples of that group together and shows only as scatter between the groups.
    With per-group estimates y_i +- s_i (k groups), w_i = 1/s_i^2,
    Q = sum w_i (y_i - y_w)^2 and the between-group variance
    tau^2 = max(0, (Q - (k - 1)) / (sum w - sum w^2 / sum w)); the standard error is
    the larger of the pooled one (``None``: the pooled fit has none) and
    (sum 1/(s_i^2 + tau^2))^-1/2, and with tau^2 > 0 the interval uses the t quantile with
    k - 1 degrees of freedom.

    Parameters
    ----------
    value : pooled estimate [unit]
    stderr : its standard error [unit], ``None`` if it has none
    estimates : group -> (estimate, standard error) [unit], two or more
    unit : unit of the estimates, for the note
    between : what a group is (``"day"``, ``"vehicle"``), for the note
    """
    y = np.array([v for v, _ in estimates.values()])
    s2 = np.array([e for _, e in estimates.values()]) ** 2
    k = y.size
    w = 1.0 / s2
    yw = float(np.sum(w * y) / np.sum(w))
    q = float(np.sum(w * (y - yw) ** 2))
    tau2 = max(0.0, (q - (k - 1)) / (np.sum(w) - np.sum(w * w) / np.sum(w)))
    se_re = float(np.sqrt(1.0 / np.sum(1.0 / (s2 + tau2))))
    se0 = float(stderr) if stderr is not None else 0.0
    se = max(se0, se_re)
    if tau2 > 0:
        half = float(stats.t.ppf(0.975, k - 1)) * se
        how = f"t quantile with {k - 1} dof"
    else:
        half = 1.959964 * se if se > se0 else None
        how = "normal quantile"
    if half is None:  # the pooled interval already covers the between-group scatter
        return se0, (value - 1.959964 * se0, value + 1.959964 * se0), (
            f"between-{between} check over {k} {between}s: scatter within the per-{between} "
            f"errors (Q = {q:.2f}), pooled interval kept")
    was = f"{se0:.3g}" if stderr is not None else "none"
    return se, (value - half, value + half), (
        f"between-{between} random effects over {k} {between}s (DerSimonian-Laird, "
        f"Q = {q:.2f}, tau = {np.sqrt(tau2):.3g} {unit}): stderr {was} -> {se:.3g} {unit}, {how}")


def _between_day_interval(value: float, stderr: float | None,
                          per_day: Mapping[str, tuple[float, float]]
                          ) -> tuple[float, tuple[float, float], str]:
    """:func:`random_effects_interval` of a pooled UA [W K^-1] over its per-day estimates."""
    return random_effects_interval(value, stderr, per_day, unit="W/K", between="day")


def heater_core_inputs(
    df: pd.DataFrame,
    blower_curve: BlowerCurve | Mapping[str, BlowerCurve],
    *,
    air_in_column: str = "ambient_temp_degC",
    n_fan_settings: int = 8,
    capacity_margin_K: float = CAPACITY_MARGIN_K,
    sensor_tau_s: Mapping[str, float] | None = None,
    derivative_half_window_s: float = 10.0,
    day_column: str = "day_id",
    vehicle_column: str = "vehicle_id",
    demand_tol_K: float | None = SUPPLY_DEMAND_TOL_K,
) -> dict[str, np.ndarray | None]:
    """The heater-core map's per-sample inputs and measured output of a fused table
    (settings as :func:`fit_heater_core_from_frame`).

    Returns
    -------
    dict with ``air_in_temp_degC``, ``supply_air_temp_degC`` (NaN where the supply is
    regulated), ``coolant_in_temp_degC`` [degC], ``air_mass_flow_kg_s`` [kg s^-1] (T,),
    ``time_s`` [s] and ``day`` (labels) or ``None``, ``vehicle`` (T,) vehicle ids (``None``
    entries with one curve)
    """
    need = ["supply_air_temp_degC", "heater_core_inlet_temp_degC", air_in_column, "blower_pct"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise ConfigError(f"heater-core fit needs columns {missing}")
    taus = dict(SENSOR_TAU_S if sensor_tau_s is None else sensor_tau_s)
    if any(v > 0 for v in taus.values()):
        t_axis = (df["time_s"].to_numpy(float) if "time_s" in df
                  else np.arange(len(df), dtype=float))
        df = df.copy()
        for col, tau in taus.items():
            if col in df.columns and tau > 0:
                df[col] = _delag_segments(
                    df[col].to_numpy(float), t_axis, float(tau), derivative_half_window_s,
                    df[day_column].to_numpy() if day_column in df.columns else None)
    setting = blower_pct_to_setting(df["blower_pct"].to_numpy(float), n_fan_settings)
    t_in = df[air_in_column].to_numpy(float)
    t_sup = df["supply_air_temp_degC"].to_numpy(float).copy()
    if "cabin_air_temp_degC" in df.columns and air_in_column == "ambient_temp_degC":
        # the HVAC inlet mixes recirculated cabin air with fresh air (as the simulator does)
        t_in = inlet_air_temp(t_in, df["cabin_air_temp_degC"].to_numpy(float))
        if "setpoint_degC" in df.columns:
            # only while the cabin is well below its set-point does the climate control ask
            # for the hottest air, so the blend door is open and the core runs at its
            # eps-NTU capacity; elsewhere the supply temperature is regulated (§3.6)
            cab, tset = df["cabin_air_temp_degC"].to_numpy(float), df["setpoint_degC"].to_numpy(float)
            regulated = supply_regulated(cab, tset, capacity_margin_K)
            if demand_tol_K is not None:
                # with hot coolant the control regulates before the cabin is within the
                # margin: such samples would bias UA low
                regulated |= supply_at_demand(t_sup, cab, tset, demand_tol_K)
            t_sup[regulated] = np.nan
    vent = df["vent_mode"].to_numpy(float) if "vent_mode" in df else np.zeros(len(df))
    eng = df["engine_on"].to_numpy(float) if "engine_on" in df else np.zeros(len(df))
    if isinstance(blower_curve, BlowerCurve):
        curves = {None: blower_curve}
        row_vehicle = np.full(len(df), None, dtype=object)
    else:
        if vehicle_column not in df.columns:
            raise ConfigError(f"per-vehicle blower curves need a {vehicle_column!r} column")
        row_vehicle = df[vehicle_column].to_numpy(dtype=object)
        missing = sorted(set(row_vehicle) - set(blower_curve))
        if missing:
            raise ConfigError(f"no blower curve for vehicle(s) {missing}; have "
                              f"{sorted(blower_curve)}")
        curves = dict(blower_curve)
    m_air = np.full(len(df), np.nan)
    for veh, curve in curves.items():
        this = row_vehicle == veh if veh is not None else np.ones(len(df), dtype=bool)
        for v in (0, 1):
            for e in (0, 1):
                sel = this & (np.nan_to_num(vent, nan=0) == v) & (np.nan_to_num(eng, nan=0) == e)
                if sel.any():
                    m_air[sel] = curve.mass_flow_kg_s(
                        setting[sel], "face" if v == 0 else "defrost", bool(e),
                        np.nan_to_num(t_in[sel], nan=20.0))
    return {"air_in_temp_degC": t_in, "supply_air_temp_degC": t_sup,
            "coolant_in_temp_degC": df["heater_core_inlet_temp_degC"].to_numpy(float),
            "air_mass_flow_kg_s": m_air,
            "time_s": df["time_s"].to_numpy(float) if "time_s" in df else None,
            "day": df[day_column].to_numpy(dtype=object) if day_column in df.columns else None,
            "vehicle": row_vehicle}


def fit_heater_core_from_frame(
    df: pd.DataFrame,
    blower_curve: BlowerCurve | Mapping[str, BlowerCurve],
    coolant_mass_flow_kg_s: float,
    *,
    air_in_column: str = "ambient_temp_degC",
    n_fan_settings: int = 8,
    capacity_margin_K: float = CAPACITY_MARGIN_K,
    sensor_tau_s: Mapping[str, float] | None = None,
    derivative_half_window_s: float = 10.0,
    day_column: str = "day_id",
    vehicle_column: str = "vehicle_id",
    air_flow_rel_stderr: float | Mapping[str, float] = 0.0,
    demand_tol_K: float | None = SUPPLY_DEMAND_TOL_K,
    **kwargs: Any,
) -> HeaterCoreFitResult:
    """:func:`fit_heater_core_ua` on a fused lake table.

    Uses ``supply_air_temp_degC``, ``heater_core_inlet_temp_degC``, ``air_in_column``
    (fresh-air mode: ambient), ``blower_pct`` and, if present, ``vent_mode`` (0 face,
    1 defrost) and ``engine_on``; air mass flow = blower curve at the inlet-air density.

    Parameters
    ----------
    df : fused table (canonical channels)
    blower_curve : fan setting -> volume flow; or one curve per vehicle id (each
        vehicle's own flow-bench fit, §2.4), looked up by the ``vehicle_column``
    coolant_mass_flow_kg_s : coolant flow through the core [kg s^-1]
    air_in_column : column holding T_air,in [degC]
    n_fan_settings : fan settings spanned by ``blower_pct`` 0..100 % [-]
    capacity_margin_K : with ``cabin_air_temp_degC`` and ``setpoint_degC`` columns, only
        samples with the cabin more than this below the set-point are used (blend door
        open, core at capacity, :func:`supply_regulated`) [K]
    demand_tol_K : with those columns, samples whose supply air reaches the climate
        control's demand within this are left out too (:func:`supply_at_demand`) [K];
        ``None``: the margin rule alone
    sensor_tau_s : probe time constant per channel [s] (default :data:`SENSOR_TAU_S`);
        each listed column is de-lagged (:func:`delag`) before use; ``{}`` uses the raw
        readings
    derivative_half_window_s : smoothing half-window of the de-lag derivative [s]
    day_column : column labelling the day of each row, if present
    vehicle_column : column of the vehicle id (per-vehicle blower curves)
    air_flow_rel_stderr : relative standard error of the blower curve's flows [-] (one
        value, or one per vehicle id): a flow-bench calibration error scales every air
        mass flow of that vehicle together, so it is added to the UA variance as
        (f_v UA S sigma_v)^2 per vehicle, with S = d ln UA / d ln m_air (a refit with the
        flows 1 % higher) and f_v the vehicle's share of the samples used
    kwargs : passed to :func:`fit_heater_core_ua`

    The table may hold several days one after the other; the de-lag restarts wherever
    the ``day_column`` label or the time step changes.
    """
    x = heater_core_inputs(df, blower_curve, air_in_column=air_in_column,
                           n_fan_settings=n_fan_settings, capacity_margin_K=capacity_margin_K,
                           sensor_tau_s=sensor_tau_s,
                           derivative_half_window_s=derivative_half_window_s,
                           day_column=day_column, vehicle_column=vehicle_column,
                           demand_tol_K=demand_tol_K)
    t_in, t_sup, t_core = x["air_in_temp_degC"], x["supply_air_temp_degC"], x["coolant_in_temp_degC"]
    m_air, t, days, row_vehicle = x["air_mass_flow_kg_s"], x["time_s"], x["day"], x["vehicle"]
    res = fit_heater_core_ua(t_in, t_sup, t_core, m_air, coolant_mass_flow_kg_s, time_s=t,
                             day=days, **kwargs)
    rel = (air_flow_rel_stderr if isinstance(air_flow_rel_stderr, Mapping)
           else {None: float(air_flow_rel_stderr)})
    if any(float(v) > 0 for v in rel.values()) and res.ua.stderr is not None:
        bumped = fit_heater_core_ua(t_in, t_sup, t_core, m_air * 1.01, coolant_mass_flow_kg_s,
                                    time_s=t, **kwargs)
        sens = float(np.log(bumped.ua.value / res.ua.value) / np.log(1.01))
        n_used = max(int(res.used.sum()), 1)
        var_add = 0.0
        for veh, r in rel.items():
            share = (1.0 if veh is None
                     else float((res.used & (row_vehicle == veh)).sum()) / n_used)
            var_add += (share * res.ua.value * sens * float(r)) ** 2
        se0 = float(res.ua.stderr)
        se = float(np.sqrt(se0 ** 2 + var_add))
        q = (res.ua.ci95[1] - res.ua.value) / se0 if se0 > 0 else 1.959964
        ua = replace(res.ua, stderr=se, ci95=(res.ua.value - q * se, res.ua.value + q * se))
        fit = replace(res.fit, parameters=ParameterSet.of([ua]), ci_note=(
            f"{res.fit.ci_note}; blower-curve calibration error added (S = {sens:.3f}, "
            f"stderr {se0:.3g} -> {se:.3g} W/K)"))
        res = replace(res, ua=ua, fit=fit)
    return res


def heater_core_table(days: Sequence[Day], need: Sequence[str] = HEATER_CORE_CHANNELS) -> pd.DataFrame:
    """The days that log every channel of ``need`` as one table for
    :func:`fit_heater_core_from_frame`: each day's ``setpoint_degC`` [degC] from its
    manifest (default 22), ``day_id`` and ``vehicle_id`` columns, and ``time_s`` [s]
    running on from day to day (1 s gap), so the de-lag restarts at each day.

    Raises
    ------
    ConfigError
        if no day logs every channel of ``need``.
    """
    frames = []
    offset = 0.0
    for d in days:
        df = d.frame
        if not all(c in df.columns and np.isfinite(df[c].to_numpy(float)).any() for c in need):
            continue
        df = df.copy()
        df["setpoint_degC"] = float(d.manifest.get("setpoint_degC", 22.0))
        df["day_id"] = d.day_id
        df["vehicle_id"] = d.vehicle
        df["time_s"] = df["time_s"].to_numpy(float) + offset
        offset = float(df["time_s"].iloc[-1]) + 1.0
        frames.append(df)
    if not frames:
        raise ConfigError(f"no day of {[d.day_id for d in days]} logs {', '.join(need)}")
    return pd.concat(frames, ignore_index=True)


class HeaterCoreFitter(Fitter):
    """Heater-core UA from lake days (the :mod:`thermid.ident.base` contract over
    :func:`fit_heater_core_from_frame`).

    Parameters
    ----------
    blower_curve : fan setting -> volume flow, or one curve per vehicle id
    coolant_mass_flow_kg_s : coolant flow through the core [kg s^-1]
    air_in_column, n_fan_settings, capacity_margin_K, sensor_tau_s,
    derivative_half_window_s, air_flow_rel_stderr, demand_tol_K : as
    :func:`fit_heater_core_from_frame`
    ua_init_W_K : start value [W K^-1]
    ua_bounds_W_K : (min, max) of UA [W K^-1]
    min_delta_K : samples with T_coolant,in - T_air,in below this are left out [K]
    loss : least_squares loss
    f_scale_K : inlier scale of a robust loss [K]

    ``fit``, ``predict`` and ``score`` take :class:`~thermid.ident.days.Day`\\ s (days
    without the heater-core channels are skipped by ``fit``, :func:`heater_core_table`).

    Attributes
    ----------
    result_ : the UA fit's :class:`~thermid.ident.results.FitResult` (parameter ``UA_hc``
        [W K^-1]) with ``extras["heater_core"]`` the :class:`HeaterCoreFitResult`
        (effectiveness, NTU, samples used)
    """

    def __init__(self, *, blower_curve: BlowerCurve | Mapping[str, BlowerCurve],
                 coolant_mass_flow_kg_s: float, air_in_column: str = "ambient_temp_degC",
                 n_fan_settings: int = 8, capacity_margin_K: float = CAPACITY_MARGIN_K,
                 sensor_tau_s: Mapping[str, float] | None = None,
                 derivative_half_window_s: float = 10.0,
                 air_flow_rel_stderr: float | Mapping[str, float] = 0.0,
                 ua_init_W_K: float = 150.0, ua_bounds_W_K: tuple[float, float] = (1.0, 1.0e4),
                 min_delta_K: float = 5.0, loss: str = "linear", f_scale_K: float = 1.0,
                 demand_tol_K: float | None = SUPPLY_DEMAND_TOL_K) -> None:
        self.blower_curve = blower_curve
        self.coolant_mass_flow_kg_s = coolant_mass_flow_kg_s
        self.air_in_column = air_in_column
        self.n_fan_settings = n_fan_settings
        self.capacity_margin_K = capacity_margin_K
        self.sensor_tau_s = sensor_tau_s
        self.derivative_half_window_s = derivative_half_window_s
        self.air_flow_rel_stderr = air_flow_rel_stderr
        self.ua_init_W_K = ua_init_W_K
        self.ua_bounds_W_K = ua_bounds_W_K
        self.min_delta_K = min_delta_K
        self.loss = loss
        self.f_scale_K = f_scale_K
        self.demand_tol_K = demand_tol_K

    def _input_options(self) -> dict[str, Any]:
        return {"air_in_column": self.air_in_column, "n_fan_settings": self.n_fan_settings,
                "capacity_margin_K": self.capacity_margin_K, "sensor_tau_s": self.sensor_tau_s,
                "derivative_half_window_s": self.derivative_half_window_s,
                "demand_tol_K": self.demand_tol_K}

    def fit(self, problems: Sequence[Day]) -> HeaterCoreFitter:
        """Fit UA to every day with the heater-core channels; returns ``self``."""
        days = list(problems)
        table = heater_core_table(days)
        used = list(dict.fromkeys(table["day_id"].tolist()))
        res = fit_heater_core_from_frame(
            table, self.blower_curve, self.coolant_mass_flow_kg_s, day_id=",".join(used),
            air_flow_rel_stderr=self.air_flow_rel_stderr, ua_init_W_K=self.ua_init_W_K,
            ua_bounds_W_K=self.ua_bounds_W_K, min_delta_K=self.min_delta_K, loss=self.loss,
            f_scale_K=self.f_scale_K, **self._input_options())
        hashes = {d.day_id: d.data_hash for d in days}
        self.result_ = replace(res.fit, days=[{"id": i, "hash": hashes[i]} for i in used],
                               extras={"heater_core": res})
        return self

    def _inputs(self, problem: Day) -> dict[str, np.ndarray | None]:
        return heater_core_inputs(heater_core_table([problem]), self.blower_curve,
                                  **self._input_options())

    def predict(self, problem: Day) -> np.ndarray:
        """Supply-air temperature (T, 1) [degC] of the counter-flow eps-NTU core at the
        fitted UA (NaN where an input is missing)."""
        self._check_fitted("predict")
        x = self._inputs(problem)
        ua = np.array([self.result_.parameters["UA_hc"].value])[:, None]
        out = heater_core(x["air_mass_flow_kg_s"], np.broadcast_to(
            float(self.coolant_mass_flow_kg_s), x["air_in_temp_degC"].shape),
            x["air_in_temp_degC"], x["coolant_in_temp_degC"], ua)
        return np.asarray(out["air_out_temp_degC"], dtype=float).reshape(-1, 1)

    def measured(self, problem: Day) -> np.ndarray:
        """De-lagged supply-air temperature (T, 1) [degC], NaN where the supply is
        regulated (not at capacity)."""
        return np.asarray(self._inputs(problem)["supply_air_temp_degC"], float).reshape(-1, 1)

    def result_dict(self) -> dict[str, Any]:
        """JSON-ready result (``kind = thermid.heater_core_fit``, :meth:`HeaterCoreFitResult.to_dict`)."""
        self._check_fitted("result_dict")
        return self.result_.extras["heater_core"].to_dict()

    def report(self) -> str:
        """:meth:`HeaterCoreFitResult.report`."""
        self._check_fitted("report")
        return self.result_.extras["heater_core"].report()
