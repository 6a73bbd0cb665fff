"""Identification of the lumped engine-coolant model (thesis §3.3, Eq. (3.13), §4.4).

.. math::

    C_{cool} \\frac{dT_c}{dt} = \\alpha \\dot m_f Q_{LHV} + hA(v, \\text{heater})
        (T_e - T_c) - \\dot Q_{core} + P_{h \\to c}

with ``hA`` a lookup table over vehicle speed (``hA_cool_0..3`` at 0/10/20/30 m/s),
scaled by ``1 - k_heater_loss`` while the electric heater runs (§3.4: the shared loop
lowers the loss) and, when the effect ``coolant_loss_blower`` is switched on, a term
``k_blower V_blower`` over blower volume flow. The fit uses the cruise tests at 20 and
55 mph (engine off: the loss table alone, §4.4 Figs. 4.6-4.7), the cold drives (fuel
heat, heater core draw, Fig. 4.8) and the catalyst days (§4.5: engine on, then off for
half an hour parked or cruising on battery, HVAC off): two cool down parked, the only long
engine-off stretches at standstill, so without them ``hA_cool_0`` rests on the few stops of a drive cycle
(7.55 W/K against the testbench truth of 14 W/K on the demo fleet, and the held-out drive's
temperature after an engine restart off by ~1 K, issue 17).

Every day becomes a :class:`~thermid.ident.days.DayProblem`
(:func:`~thermid.ident.days.coolant_day`: the prescribed inputs of
:func:`thermid.ident.powertrain_inputs.prescribed_inputs` at the table's 1 Hz rate), which
:func:`powertrain_replay` replays through :class:`thermid.sim.model.VehicleModel` in
``control="prescribed"`` mode (:class:`~thermid.ident.replay.DayReplay`), and
:class:`CoolantFitter` fits the replays with :class:`~thermid.ident.greybox.GreyBoxFitter`.
The derivation of the heater-core draw and of the heater power into the shared loop is in
:mod:`thermid.ident.powertrain_inputs`. The draw is the only known heat flow that fixes the
scale of alpha, the loss table and ``C_cool`` together, so it takes each car's own blower
curve (``blower``: its flow-bench fit, §2.4); the result records every fitted vehicle's
curve by value (``settings["coolant"]["blower_curves"]``, :func:`coolant_blower`) and
:func:`thermid.ident.diagnose.lakefit.fit_days` rebuilds its days with it.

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
from dataclasses import replace
from typing import Any

import numpy as np

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter
from thermid.ident.baselines import baselines_from_series
from thermid.ident.days import COOLANT_OUTPUT, Day, DayProblem, coolant_day, day_vehicle
from thermid.ident.greybox import GreyBoxFitter, predict_day
from thermid.ident.powertrain_inputs import (
    ENGINE_ON_RPM,
    HEATER_ON_W,
    day_time_s,
    prescribed_inputs,
)
from thermid.ident.replay import DayReplay
from thermid.ident.results import FitResult
from thermid.metrics import channel_metrics
from thermid.sim.blower import BlowerCurve, default_blower_curve
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import Parameter, ParameterSet

COOLANT_EFFECTS: tuple[str, ...] = ("fuel_heat", "coolant_loss", "heater_core_draw", "heater_to_coolant")
"""Effects of the thesis coolant model, Eq. (3.13)."""
COOLANT_OPTIONAL_EFFECTS: tuple[str, ...] = ("coolant_loss_blower",)
"""Extensions a diagnosis may switch on (the blower lookup of §4.4)."""

COOLANT_SCENARIOS: tuple[str, ...] = ("coolant_cruise", "cold_mtudc", "catalyst")
"""Manifest scenarios whose days feed the coolant fit: the cruises (loss table), the cold
drives (fuel heat, heater-core draw) and the catalyst days, whose engine-off cool-downs at
idle and at 30-80 km/h identify the loss at standstill ``hA_cool_0`` and across the speed
table (the held-out rule keeps holding out the last cold drive)."""

_STATE_PARAM = {"coolant_temp_degC": "T_cool0", "catalyst_temp_degC": "T_cat0"}

BlowerCurves = BlowerCurve | Mapping[str, BlowerCurve] | None
"""One blower curve for every vehicle, one per vehicle id, or ``None`` (the default curve)."""


# ----------------------------------------------------------------------------- blower curve
def curve_for(blower: BlowerCurves, vehicle: str) -> BlowerCurve:
    """The blower curve of ``vehicle``: ``blower`` itself, its entry for the vehicle, or the
    default curve (``None``, or a vehicle the mapping lacks)."""
    if isinstance(blower, BlowerCurve):
        return blower
    curve = (blower or {}).get(vehicle)
    return curve if curve is not None else default_blower_curve()


def blower_settings(blower: BlowerCurves, vehicles: Sequence[str]) -> dict[str, dict]:
    """vehicle -> the values of its blower curve (:meth:`BlowerCurve.to_dict`: fan settings
    [-], volume flows [m^3 s^-1] by ``"<vent mode>/<engine state>"``, source), recorded in
    a coolant fit's ``settings["coolant"]["blower_curves"]`` so that a rebuild of its
    heater-core draw uses the very curve of the fit (:func:`coolant_blower`)."""
    return {v: curve_for(blower, v).to_dict() for v in sorted(dict.fromkeys(vehicles))}


def coolant_blower(settings: Mapping[str, Any], vehicle: str) -> BlowerCurve | None:
    """The blower curve a coolant fit's settings record for ``vehicle``; ``None`` (the
    default curve) for a fit written before they recorded one, or a vehicle it did not fit."""
    curves = (settings.get("coolant") or {}).get("blower_curves") or {}
    d = curves.get(vehicle)
    return None if d is None else BlowerCurve.from_dict(d)


# ----------------------------------------------------------------------------- replay
def powertrain_replay(problem: DayProblem, effects: Sequence[str], *,
                      base_parameters: Mapping[str, float] | None = None,
                      sensor_tau_s: float = 0.0, k_step: str = "carried") -> DayReplay:
    """The replay of a coolant or catalyst :class:`~thermid.ident.days.DayProblem`.

    The per-day initial state of the output node (``T_cool0`` or ``T_cat0`` [degC]) is
    the one initial-state parameter; its first guess, and the start where it is not
    given, is the median of the first measured samples before the engine starts
    (:meth:`~thermid.ident.replay.DayReplay.initial_guess`, ``"before_engine"``); the
    other states start at ambient.

    Parameters
    ----------
    problem : the day or segment (output ``coolant_temp_degC`` or ``catalyst_temp_degC``)
    effects : effects switched on
    base_parameters : values of parameters held fixed (e.g. a previous fit) [their units];
        names the model does not know are dropped
    sensor_tau_s : time constant of the output sensor [s] (the catalyst thermocouple); 0 =
        none
    k_step : k-step rule of :class:`~thermid.ident.replay.DayReplay`
    """
    out = problem.output_names[0]
    if problem.output_names != (out,) or out not in _STATE_PARAM:
        raise ConfigError(f"{problem.day_id}: a powertrain replay has one output out of "
                          f"{sorted(_STATE_PARAM)}, got {list(problem.output_names)}")
    if problem.time_s.size < 3:
        raise ConfigError(f"{problem.day_id}: need >= 3 samples, got {problem.time_s.size}")
    model = VehicleModel(effects=tuple(effects), control="prescribed")
    base = {k: v for k, v in dict(base_parameters or {}).items() if k in model.parameters}
    return DayReplay(problem, model=model, base_parameters=base,
                     initial_parameters={_STATE_PARAM[out]: out}, start_from_measurement=False,
                     initial_guess_rule="before_engine", sensor_tau_s=sensor_tau_s, k_step=k_step)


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
def heldout_metrics(result: FitResult | ParameterSet, problems: Sequence[DayReplay],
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
    blower : blower curve turning a day's fan setting into the air flow of the heater-core
        draw, Eq. (3.16): one for every vehicle or one per vehicle id (the car's flow-bench
        fit, §2.4); default curve if ``None`` (a car blowing 2.7 % more than the default
        draws 2.7 % more heat, and every table value and ``C_cool`` come out as much low)
    fit_capacity : fit ``C_cool`` too
    loss : least-squares loss of the grey-box fitter
    max_nfev : residual evaluations of the grey-box fitter [-]

    ``fit``, ``validate``, ``predict`` and ``score`` take
    :class:`~thermid.ident.days.DayProblem`\\ s (:func:`~thermid.ident.days.coolant_day`)
    or :class:`~thermid.ident.days.Day`\\ s; :meth:`replay` builds their replay with this
    fitter's effects.

    Attributes
    ----------
    result_ : :class:`FitResult` of the last fit (held-out metrics and series filled by
        ``validate``); ``settings["coolant"]["blower_curves"]`` holds each fitted
        vehicle's blower curve by value (:func:`blower_settings`)
    parameters_ : the parameter template used
    """

    def __init__(self, *, extra_effects: Sequence[str] = (), blower: BlowerCurves = None,
                 fit_capacity: bool = True, loss: str = "linear", max_nfev: int = 60) -> None:
        self.extra_effects = extra_effects
        self.blower = blower
        self.fit_capacity = fit_capacity
        self.loss = loss
        self.max_nfev = max_nfev

    def effects(self) -> tuple[str, ...]:
        """The effects of this fitter's model: :data:`COOLANT_EFFECTS` and the extras."""
        return COOLANT_EFFECTS + tuple(self.extra_effects)

    def replay(self, day: DayProblem | Day) -> DayReplay:
        """The replay of a day (a :class:`~thermid.ident.days.Day` becomes its
        :func:`~thermid.ident.days.coolant_day` first, with its vehicle's blower curve; a
        :class:`~thermid.ident.days.DayProblem` keeps the inputs it was built with) with
        this fitter's effects."""
        problem = (coolant_day(day, blower=curve_for(self.blower, day_vehicle(day.day_id)))
                   if isinstance(day, Day) else day)
        return powertrain_replay(problem, self.effects())

    def fit(self, problems: Sequence[DayProblem | Day]) -> CoolantFitter:
        """Fit the shared coolant parameters (and one ``T_cool0`` per day) to ``problems``;
        returns ``self`` with ``result_`` and ``parameters_``."""
        unknown = [e for e in self.extra_effects if e not in COOLANT_OPTIONAL_EFFECTS]
        if unknown:
            raise ConfigError(f"unknown coolant effects {unknown}; optional: {COOLANT_OPTIONAL_EFFECTS}")
        replays = [self.replay(p) for p in problems]
        if not replays:
            raise FitError("CoolantFitter.fit needs at least one day")
        self.parameters_ = coolant_parameters(self.extra_effects, fit_capacity=self.fit_capacity)
        fitter = GreyBoxFitter(self.parameters_, loss=self.loss, max_nfev=self.max_nfev)
        structure = {"nodes": ["coolant"], "effects": list(self.effects()),
                     "control": "prescribed", "reference": "Eq. (3.13), §3.3, §4.4"}
        res = fitter.fit(replays, model_structure=structure)
        curves = blower_settings(self.blower, [day_vehicle(r.day_id) for r in replays])
        self.result_ = replace(res, settings={**res.settings, "coolant": {"blower_curves": curves}})
        return self

    def report(self) -> str:
        """Text report of the last fit, then the source of each vehicle's blower curve."""
        self._check_fitted("report")
        curves = (self.result_.settings.get("coolant") or {}).get("blower_curves") or {}
        return "\n".join([self.result_.report(), *(f"    blower curve of {v}: {c.get('source', '?')}"
                                                    for v, c in sorted(curves.items()))])

    def validate(self, problems: Sequence[DayProblem | Day]) -> CoolantFitter:
        """Predict held-out days with the fitted parameters (initial state from the first
        samples); fills ``result_.heldout_metrics``, ``result_.heldout_series`` and the
        naive baselines ``result_.heldout_baselines`` (no set-point for the coolant)."""
        self._check_fitted("validate")
        replays = [self.replay(p) for p in problems]
        m, preds = heldout_metrics(self.result_, replays, self.parameters_)
        series = {p.day_id: {"time_s": p.time_s, "measured": p.measured[:, 0],
                             "predicted": preds[p.day_id][:, 0]} for p in replays}
        self.result_ = replace(self.result_, heldout_metrics=m, heldout_series=series,
                               heldout_baselines=baselines_from_series(series, COOLANT_OUTPUT))
        return self

    def predict(self, problem: DayProblem | Day) -> np.ndarray:
        """Coolant temperature (T, 1) [degC] of a day with the fitted values (its initial
        state from the result if it was a fit day, else from its first samples)."""
        self._check_fitted("predict")
        return predict_day(self.result_, self.replay(problem), self.parameters_)

    def measured(self, problem: DayProblem | Day) -> np.ndarray:
        """Measured coolant temperature (T, 1) [degC]."""
        return (coolant_day(problem) if isinstance(problem, Day) else problem).measured


__all__ = ["COOLANT_EFFECTS", "COOLANT_OPTIONAL_EFFECTS", "COOLANT_OUTPUT", "COOLANT_SCENARIOS",
           "ENGINE_ON_RPM", "HEATER_ON_W", "BlowerCurves", "CoolantFitter", "blower_settings",
           "coolant_blower", "coolant_parameters", "curve_for", "day_time_s",
           "heldout_metrics", "pooled_mae", "powertrain_replay", "prescribed_inputs"]
