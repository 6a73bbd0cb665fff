"""Identification of the lumped engine-coolant model (thesis §3.3, Eq. (3.13), §4.4).

.. math::

    C_{cool} \\frac{dT_c}{dt} = \\alpha \\dot m_f Q_{LHV} + hA(v, \\text{heater})
        (T_e - T_c) - \\dot Q_{core} + P_{h \\to c}

with ``hA`` a lookup table over vehicle speed (``hA_cool_0..3`` at 0/10/20/30 m/s),
scaled by ``1 - k_heater_loss`` while the electric heater runs (§3.4: the shared loop
lowers the loss) and, when the effect ``coolant_loss_blower`` is switched on, a term
``k_blower V_blower`` over blower volume flow. The fit uses the cruise tests at 20 and
55 mph (engine off: the loss table alone, §4.4 Figs. 4.6-4.7) together with the cold
drives (fuel heat, heater core draw, Fig. 4.8).

Every day becomes a :class:`PowertrainDayProblem` -- a
:class:`~thermid.ident.problem.DayProblem` that replays the day through
:class:`thermid.sim.model.VehicleModel` in ``control="prescribed"`` mode -- and
:class:`CoolantFitter` fits them with :class:`~thermid.ident.greybox.GreyBoxFitter`.

Prescribed inputs from a lake day (:func:`prescribed_inputs`)
--------------------------------------------------------------
``fuel_rate_kg_s``, ``vehicle_speed_m_s``, ``ambient_temp_degC``, ``engine_speed_rpm``
are taken as measured; ``engine_on = engine_speed_rpm > 400``; ``heater_on =
heater_power_W > 50 W``; the blower volume flow is the blower curve at the fan setting
``blower_pct / 100 * 8`` (engine-on curve while the engine runs). The heat the heater
core draws from the engine coolant is derived from the air side of the core, Eq. (3.16):

.. math::

    \\dot Q_{core} = \\rho \\dot V_{blower} c_{p,air} \\max(T_{sup} - T_{in}, 0), \\qquad
    T_{in} = r T_{cabin} + (1 - r) T_e

counted only while the heater-core inlet temperature stays within ``valve_tol_K`` of the
coolant temperature now and over the next ``valve_window_s`` samples (the heater valve is open and the core is fed by engine coolant;
otherwise it is fed by the isolated electric-heater loop; the look-ahead rejects the
seconds after a cold soak when both loops still sit at ambient). ``r`` is the recirculated
fraction (``recirc_frac``, 0.5) and ``rho`` the inlet air density (ideal gas, as the model).
While the valve is open the electric heater power also goes into the shared loop:
``heater_to_coolant_W = heater_power_W`` (else 0).

Glossary
--------
``alpha_fuel`` [-] fuel energy fraction to coolant; ``hA_cool_i`` [W K^-1] loss
coefficient at the i-th speed breakpoint; ``k_heater_loss`` [-] relative loss reduction
with the heater on; ``C_cool`` [J K^-1] coolant + block heat capacity;
``T_cool0`` [degC] initial coolant temperature (one per day).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter
from thermid.ident.baselines import baselines_from_series
from thermid.ident.days import Day
from thermid.ident.greybox import GreyBoxFitter, predict_day
from thermid.ident.results import FitResult
from thermid.ident.sensor_lag import sensor_lag
from thermid.metrics import channel_metrics
from thermid.sim.blower import BlowerCurve, blower_pct_to_setting, default_blower_curve
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.sim.layout import ALL_PARAMETERS, SIDX
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import Parameter, ParameterSet

ENGINE_ON_RPM = 400.0
"""Engine speed above which the engine counts as running [rpm] (channel catalogue)."""
HEATER_ON_W = 50.0
"""Heater power above which the electric heater counts as on [W]."""

COOLANT_EFFECTS: tuple[str, ...] = ("fuel_heat", "coolant_loss", "heater_core_draw", "heater_to_coolant")
"""Effects of the thesis coolant model, Eq. (3.13)."""
COOLANT_OPTIONAL_EFFECTS: tuple[str, ...] = ("coolant_loss_blower",)
"""Extensions a diagnosis may switch on (the blower lookup of §4.4)."""
COOLANT_OUTPUT = "coolant_temp_degC"

COOLANT_SCENARIOS: tuple[str, ...] = ("coolant_cruise", "cold_mtudc")
"""Manifest scenarios whose days feed the coolant fit."""

_STATE_PARAM = {"coolant_temp_degC": "T_cool0", "catalyst_temp_degC": "T_cat0"}


# ----------------------------------------------------------------------------- inputs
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
        gap = np.nan_to_num(np.abs(t_hc - t_cool), nan=np.inf)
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


# ----------------------------------------------------------------------------- problem
@dataclass(frozen=True, eq=False)
class PowertrainDayProblem:
    """One day (or one segment of it) replayed through :class:`VehicleModel` prescribed
    mode (a DayProblem); frozen: built once, never changed.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"`` (or ``"...#off<k>"`` for a segment)
    time_s : sample times, uniform step, shape (T,) [s]
    inputs : prescribed-mode input channels, each (T,) [channel units]
    measured : measured output, shape (T,) or (T, 1) [degC] (stored as (T, 1)); NaN = missing
    output_name : ``"coolant_temp_degC"`` or ``"catalyst_temp_degC"``
    effects : effects switched on (registry names)
    base_parameters : values of parameters held fixed (e.g. a previous fit) [their units];
        names the model does not know are dropped
    initial : other initial states [degC]
    n_sub : Euler sub-steps per sample [-]
    data_hash : hash of the lake data of the day
    sensor_tau_s : time constant of the output sensor [s]: the model output is passed
        through the first-order lag of :func:`sensor_lag` before it is compared with the
        measurement (a thermocouple reads the catalyst brick with a delay); 0 = none
    source_rows : rows of the day table the problem covers (a catalyst cool-down
        segment; ``None`` = the whole day), so the diagnosis reads every channel of them

    Derived: ``output_names`` (``(output_name,)``), ``dt_s`` [s], ``state_parameter``
    (``T_cool0`` or ``T_cat0``, the per-day initial temperature of the output node [degC];
    :meth:`initial_guess` returns the first measured samples).
    """

    day_id: str
    time_s: np.ndarray
    inputs: Mapping[str, np.ndarray]
    measured: np.ndarray
    output_name: str = COOLANT_OUTPUT
    effects: Sequence[str] = COOLANT_EFFECTS
    base_parameters: Mapping[str, float] | None = None
    initial: Mapping[str, float] | None = None
    n_sub: int = 1
    data_hash: str | None = None
    sensor_tau_s: float = 0.0
    source_rows: slice | None = None

    def __post_init__(self) -> None:
        day_id, sensor_tau_s = self.day_id, self.sensor_tau_s
        if self.output_name not in _STATE_PARAM:
            raise ConfigError(f"output_name must be one of {sorted(_STATE_PARAM)}, got {self.output_name!r}")
        m = np.asarray(self.measured, dtype=np.float64)
        time_s = np.ascontiguousarray(self.time_s, dtype=np.float64)
        if not (math.isfinite(sensor_tau_s) and sensor_tau_s >= 0.0):
            raise ConfigError(f"{day_id}: sensor_tau_s must be >= 0 s, got {sensor_tau_s!r}")
        measured = m.reshape(-1, 1) if m.ndim == 1 else m
        n = time_s.size
        if n < 3 or measured.shape != (n, 1):
            raise ConfigError(f"{day_id}: need >= 3 samples and measured of shape ({n}, 1)")
        dt = np.diff(time_s)
        dt_s = float(np.median(dt))
        if np.any(np.abs(dt - dt_s) > 1e-6 * max(dt_s, 1.0)):
            raise ConfigError(f"{day_id}: the time axis must be uniform (resample the day first)")
        effects = tuple(self.effects)
        model = VehicleModel(effects=effects, control="prescribed")
        known = set(model.parameters)
        derived = {
            "time_s": time_s, "measured": measured, "effects": effects,
            "inputs": {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in self.inputs.items()},
            "base_parameters": {k: v for k, v in dict(self.base_parameters or {}).items() if k in known},
            "initial": dict(self.initial or {}), "n_sub": int(self.n_sub),
            "sensor_tau_s": float(sensor_tau_s), "output_names": (self.output_name,),
            "dt_s": dt_s, "state_parameter": _STATE_PARAM[self.output_name], "_model": model,
        }
        for k, v in derived.items():
            object.__setattr__(self, k, v)

    def simulate(self, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Free-run output (B, T, 1) [degC] for params name -> (B,) [parameter units]."""
        p = {k: np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in self.base_parameters.items()}
        p.update({k: np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in params.items()})
        x0 = p.pop(self.state_parameter, None)
        if x0 is None:
            g = self.initial_guess(self.state_parameter)
            x0 = np.array([g if g is not None else self.inputs["ambient_temp_degC"][0]])
        B = max(a.size for a in [*p.values(), x0])
        init = {k: np.full(B, float(v)) for k, v in self.initial.items()}
        init[self.output_names[0]] = np.broadcast_to(x0, (B,)).astype(np.float64)
        res = self._model.simulate(self.inputs, dt_s=self.dt_s, n_sub=self.n_sub,
                                   params={k: np.broadcast_to(v, (B,)) for k, v in p.items()},
                                   initial=init)
        y = res.outputs[:, :, [SIDX[self.output_names[0]]]]
        return sensor_lag(y, self.dt_s, self.sensor_tau_s, axis=1) if self.sensor_tau_s > 0 else y

    def simulate_k_step(self, params: Mapping[str, np.ndarray], k: int) -> None:
        """Not supported (the day is replayed in free run only): ``None``."""
        return None

    def initial_guess(self, name: str) -> float | None:
        """Median of the first (up to 5) measured samples before the engine starts, for the
        initial-state parameter [degC]; ``None`` for other names."""
        if name != self.state_parameter:
            return None
        y = self.measured[:, 0]
        eng = self.inputs.get("engine_on", np.zeros(y.size)) > 0.5
        # samples before the engine first runs (it heats the catalyst within seconds)
        n_pre = int(np.argmax(eng)) if eng.any() else y.size
        ok = np.flatnonzero(np.isfinite(y[: max(min(n_pre + 1, 5), 1)]))
        if ok.size == 0:
            ok = np.flatnonzero(np.isfinite(y))[:1]
        return None if ok.size == 0 else float(np.median(y[ok]))


def coolant_problem(
    day_id: str,
    day: pd.DataFrame,
    *,
    extra_effects: Sequence[str] = (),
    base_parameters: Mapping[str, float] | None = None,
    data_hash: str | None = None,
    **input_options: Any,
) -> PowertrainDayProblem:
    """The coolant DayProblem of one lake day (Eq. (3.13)).

    Parameters
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    day : fused day table (needs ``coolant_temp_degC`` and ``ambient_temp_degC``)
    extra_effects : effects switched on besides :data:`COOLANT_EFFECTS`
    base_parameters : values of fixed parameters [their units]
    data_hash : lake hash of the day
    input_options : passed to :func:`prescribed_inputs`
    """
    if "coolant_temp_degC" not in day.columns:
        raise ConfigError(f"{day_id}: no coolant_temp_degC channel")
    t = day_time_s(day)
    return PowertrainDayProblem(
        day_id, t, prescribed_inputs(day, **input_options), day["coolant_temp_degC"].to_numpy(float),
        output_name=COOLANT_OUTPUT, effects=COOLANT_EFFECTS + tuple(extra_effects),
        base_parameters=base_parameters, data_hash=data_hash,
    )


def coolant_parameters(extra_effects: Sequence[str] = (), *, fit_capacity: bool = True) -> ParameterSet:
    """Free parameters of the coolant fit, starting at the simulator defaults.

    Parameters
    ----------
    extra_effects : optional effects whose parameters are fitted too
    fit_capacity : also fit ``C_cool`` [J K^-1] (identifiable when the days hold known heat
        flows: fuel heat scale via alpha is not, but heater-core draw and heater power are)
    """
    names = ["alpha_fuel", "hA_cool_0", "hA_cool_1", "hA_cool_2", "hA_cool_3", "k_heater_loss"]
    if "coolant_loss_blower" in extra_effects:
        names.append("k_blower_W_K_s_m3")
    ps = [replace(ALL_PARAMETERS[n], vary=True) for n in names]
    ps.append(replace(ALL_PARAMETERS["C_cool"], vary=bool(fit_capacity)))
    ps.append(Parameter("T_cool0", 20.0, "degC", -50.0, 130.0, per_day=True,
                        description="initial coolant temperature"))
    return ParameterSet.of(ps)


# ----------------------------------------------------------------------------- fitter
def heldout_metrics(result: FitResult | ParameterSet, problems: Sequence[PowertrainDayProblem],
                    template: ParameterSet) -> tuple[dict[str, dict[str, dict[str, float]]], dict[str, np.ndarray]]:
    """Metrics and predictions of held-out days (initial state from the first sample).

    Returns
    -------
    metrics : day_id -> channel -> metric dict (``mae`` [degC], ``rmse`` [degC], ...)
    predictions : day_id -> (T, 1) predicted output [degC]
    """
    n_free = result.n_free if isinstance(result, FitResult) else 1
    out, preds = {}, {}
    for p in problems:
        pred = predict_day(result, p, template)
        preds[p.day_id] = pred
        out[p.day_id] = {ch: channel_metrics(p.measured[:, c], pred[:, c], n_params=n_free)
                         for c, ch in enumerate(p.output_names)}
    return out, preds


def pooled_mae(metrics: Mapping[str, Mapping[str, Mapping[str, float]]], channel: str) -> float:
    """Sample-weighted mean absolute error over days [channel unit] (NaN if none)."""
    num = den = 0.0
    for ch in metrics.values():
        m = ch.get(channel)
        if m and m.get("n") and math.isfinite(m.get("mae", math.nan)):
            num += m["mae"] * m["n"]
            den += m["n"]
    return num / den if den else math.nan


class CoolantFitter(Fitter):
    """Fit Eq. (3.13) to coolant days (the :mod:`thermid.ident.base` contract).

    Parameters
    ----------
    extra_effects : optional effects switched on (e.g. ``("coolant_loss_blower",)``)
    fit_capacity : fit ``C_cool`` too
    loss : least-squares loss of the grey-box fitter
    max_nfev : residual evaluations of the grey-box fitter [-]

    ``fit``, ``validate``, ``predict`` and ``score`` take
    :class:`PowertrainDayProblem`\\ s or :class:`~thermid.ident.days.Day`\\ s (whose
    replay problem :func:`coolant_problem` builds with ``extra_effects``).

    Attributes
    ----------
    result_ : :class:`FitResult` of the last fit (held-out metrics and series filled by
        ``validate``)
    parameters_ : the parameter template used
    """

    def __init__(self, *, extra_effects: Sequence[str] = (), fit_capacity: bool = True,
                 loss: str = "linear", max_nfev: int = 60) -> None:
        self.extra_effects = extra_effects
        self.fit_capacity = fit_capacity
        self.loss = loss
        self.max_nfev = max_nfev

    def problem(self, day: PowertrainDayProblem | Day) -> PowertrainDayProblem:
        """The replay problem of ``day`` (a :class:`PowertrainDayProblem` is used as it is)."""
        if isinstance(day, Day):
            return coolant_problem(day.day_id, day.frame, extra_effects=tuple(self.extra_effects),
                                   data_hash=day.data_hash)
        return day

    def fit(self, problems: Sequence[PowertrainDayProblem | Day]) -> CoolantFitter:
        """Fit the shared coolant parameters (and one ``T_cool0`` per day) to ``problems``;
        returns ``self`` with ``result_`` and ``parameters_``."""
        problems = [self.problem(p) for p in problems]
        if not problems:
            raise FitError("CoolantFitter.fit needs at least one day")
        unknown = [e for e in self.extra_effects if e not in COOLANT_OPTIONAL_EFFECTS]
        if unknown:
            raise ConfigError(f"unknown coolant effects {unknown}; optional: {COOLANT_OPTIONAL_EFFECTS}")
        self.parameters_ = coolant_parameters(self.extra_effects, fit_capacity=self.fit_capacity)
        fitter = GreyBoxFitter(self.parameters_, loss=self.loss, max_nfev=self.max_nfev)
        structure = {"nodes": ["coolant"], "effects": list(COOLANT_EFFECTS + tuple(self.extra_effects)),
                     "control": "prescribed", "reference": "Eq. (3.13), §3.3, §4.4"}
        self.result_ = fitter.fit(problems, model_structure=structure)
        return self

    def validate(self, problems: Sequence[PowertrainDayProblem | Day]) -> CoolantFitter:
        """Predict held-out days with the fitted parameters (initial state from the first
        samples); fills ``result_.heldout_metrics``, ``result_.heldout_series`` and the
        naive baselines ``result_.heldout_baselines`` (no set-point for the coolant)."""
        self._check_fitted("validate")
        problems = [self.problem(p) for p in problems]
        m, preds = heldout_metrics(self.result_, problems, self.parameters_)
        series = {p.day_id: {"time_s": p.time_s, "measured": p.measured[:, 0],
                             "predicted": preds[p.day_id][:, 0]} for p in problems}
        self.result_ = replace(self.result_, heldout_metrics=m, heldout_series=series,
                               heldout_baselines=baselines_from_series(series, COOLANT_OUTPUT))
        return self

    def predict(self, problem: PowertrainDayProblem | Day) -> np.ndarray:
        """Coolant temperature (T, 1) [degC] of a day with the fitted values (its initial
        state from the result if it was a fit day, else from its first samples)."""
        self._check_fitted("predict")
        return predict_day(self.result_, self.problem(problem), self.parameters_)

    def measured(self, problem: PowertrainDayProblem | Day) -> np.ndarray:
        """Measured coolant temperature (T, 1) [degC]."""
        return self.problem(problem).measured


