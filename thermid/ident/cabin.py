"""Cabin thermal model identification: thermal masses, UA terms and their validation.

The three-node cabin of §3.2 (interior air ``i``, interior mass ``m``, walls ``w``),
Eq. (3.1)-(3.3)::

    C_i dT_i/dt = Q_sup + Q_aux + Q_occ + Q_heater - UA_im (T_i - T_m) - UA_iw (T_i - T_w)
    C_m dT_m/dt = UA_im (T_i - T_m) + alpha_m tau_g sum G' A_g - Q_(m-w)
    C_w dT_w/dt = UA_iw (T_i - T_w) + UA_ew (T_e - T_w) + alpha_w sum G' A_w + Q_(m-w)
                  - Q_(w-sky)

with the supply heat flow m_dot c_p (T_sup - T_i) (Eq. (3.4), prescribed from data), the
convective/conductive terms of Eq. (3.5), the radiation of Eq. (3.6)-(3.7), occupants
Eq. (3.8), auxiliaries §3.2.5 and the solar loads Eq. (3.9)-(3.10).

Which parameters are free
-------------------------
* Characterisation day (scenario ``thermal_mass``, §2.5, §4.1, Table 4.1, Fig. 4.1): the
  vehicle is off, indoors, closed, empty, and a known resistive heater runs 1 h then is
  off 1 h. Free (:data:`THERMAL_MASS_FREE`): ``C_i``, ``C_m``, ``C_w`` [J K^-1] (Table
  4.1, as in the thesis, which fits the thermal masses) and the envelope conductance
  ``UA_ew`` [W K^-1] (Eq. (3.5); it sets the heat-up plateau and the cool-down
  asymptote). ``UA_im`` and ``UA_iw`` stay at their prior (geometry-based U A_x) values:
  with one measured air temperature and a 2 h heat-up/cool-down, freeing all six
  (:data:`THERMAL_MASS_FREE_ALL`) leaves five of them with relative standard errors
  above 100 % (Jacobian condition ~1e5; only ``C_i`` stays sharp) and the grey-box fitter's
  correlation and width warnings name them. Per day: the car is soaked, so the initial
  interior-mass and wall temperatures equal the initial air temperature,
  ``T_m0 = T_w0 = T_i0``, and ``T_i0`` [degC] is a free per-day parameter started at
  the first (10 s averaged) measurement. Fixing ``T_i0`` at that noisy sample instead is
  an errors-in-variables bias: the fast air mode makes a 0.05 K start error look like a
  ``C_i`` change several standard errors wide (5 of 20 intervals covered ``C_i`` in
  ``tests/test_cabin_fit.py``). With ``vary_initial_states=True`` ``T_i0``, ``T_m0``,
  ``T_w0`` are all free, which a soaked day cannot identify (flagged). Fixed: the
  emissivities ``eps_m``, ``eps_w`` (they only enter through the linearised radiative
  conductances, confounded with ``UA_im``/``UA_ew``), the heater efficiency
  ``eta_test_heater = 1`` (a free heater efficiency scales every C and UA together: not
  identifiable, :func:`thermid.ident.greybox.GreyBoxFitter` flags it), ``tau_g`` (enters
  only as the product ``alpha_m tau_g``), and everything that is zero on this day
  (solar, occupants, auxiliaries: vehicle off). The sky is the room (``sky_temp =
  "ambient"``).
* Solar soak (``solar_soak``, §4.3, Fig. 4.5): validation only; optionally
  ``alpha_w``, ``alpha_m`` free (:data:`SOLAR_FREE`) with the thermal masses fixed.
* Cold drives (``cold_*``, Fig. 4.4) and heat-up/cool-down days: validation only, with
  the measured supply air, the blower curve (§2.4, Fig. 4.2), occupants and auxiliaries.

Validation
----------
:func:`fit_cabin` fits on the characterisation days and, with two or more days, runs
leave-one-day-out (:func:`thermid.ident.validate.leave_one_day_out`): the result's
``heldout_metrics`` are those of each day predicted by the fit on the others.
:func:`validate_cabin` runs a fitted model on held-out days (cold drives, soaks) with
their measured inputs; per-day initial states come from ``initial_guess`` (soaked car:
T_m0 = T_w0 = first cabin measurement).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter, clone
from thermid.ident.baselines import (
    baseline_metrics,
    baseline_text,
    channel_unit,
    pooled_baselines,
)
from thermid.ident.days import (
    Day,
    DayProblem,
    cabin_day,
    day_hash,
    day_vehicle,
    lake_days,
    load_day,
    parse_days,
    report_scenario,
)
from thermid.ident.greybox import GreyBoxFitter, predict_day
from thermid.ident.heater_core_fit import CAPACITY_MARGIN_K, random_effects_interval
from thermid.ident.replay import DayReplay, parameters_for
from thermid.ident.results import FitResult, to_jsonable, write_json_atomic
from thermid.ident.sim_problem import CABIN_OUTPUT, check_heater_path
from thermid.ident.validate import ValidationResult, leave_one_day_out
from thermid.metrics import channel_metrics
from thermid.sim.blower import BlowerCurve
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.geometry import CabinGeometry, Surface
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.parameters import ParameterSet
from thermid.sim.solar import UNKNOWN_CLOUD_NOTE

THERMAL_MASS_SCENARIO = "thermal_mass"
THERMAL_MASS_FREE: tuple[str, ...] = ("C_i", "C_m", "C_w", "UA_ew")
"""Free by default on the characterisation day: the Table 4.1 capacities and the
envelope conductance UA_ew of Eq. (3.5)."""
THERMAL_MASS_FREE_ALL: tuple[str, ...] = ("C_i", "C_m", "C_w", "UA_im", "UA_iw", "UA_ew")
"""All three capacities and all three conductances (practically not identifiable from
one characterisation day: the grey-box fitter flags it)."""
THERMAL_MASS_PER_DAY: tuple[str, ...] = ("T_i0",)
"""Per-day initial state [degC] on a soaked characterisation day: T_i0, starting at the
first measurement, with T_m0 = T_w0 = T_i0."""
THERMAL_MASS_PER_DAY_FREE: tuple[str, ...] = ("T_i0", "T_m0", "T_w0")
"""Per-day initial states with ``vary_initial_states=True`` [degC]."""
SOAKED_STATES: tuple[str, ...] = ("interior_mass_temp_degC", "walls_temp_degC")
INITIAL_STATE_BAND_K = 3.0
"""Default half-width [K] of the bounds of the free per-day initial states (``T_i0``, and
``T_m0``/``T_w0`` with ``vary_initial_states``) around their data-based start (the first
cabin measurement, which a soaked car's interior mass and walls share): a fit may not
explain a model error by starting the unmeasured nodes many kelvin away from the air."""
SOLAR_FREE: tuple[str, ...] = ("alpha_w", "alpha_m")
"""Free on a solar soak if it is fitted (Eq. (3.9)-(3.10)); T_m, T_w capacities fixed."""
CABIN_PARAMETERS: tuple[str, ...] = THERMAL_MASS_FREE_ALL + (
    "eps_m", "eps_w", "q_occupant_W", "Q_aux_W", "alpha_w", "alpha_m", "tau_g",
    "eta_test_heater", "tau_sensor_s",
)
"""Every cabin parameter carried from a fit to validation days."""
INDOOR_SCENARIOS: tuple[str, ...] = (THERMAL_MASS_SCENARIO,)
"""Scenarios run indoors (the radiative 'sky' is the room at ambient temperature)."""
NOT_CABIN_SCENARIOS: tuple[str, ...] = ("flow_bench",)


# ----------------------------------------------------------------------------- fitter
class ThermalMassFitter(Fitter):
    """Fit cabin capacities and UA terms to characterisation days (§4.1, Table 4.1).

    sklearn style: ``__init__`` only stores; :meth:`fit` does the work.

    Parameters
    ----------
    free : parameters left free (default :data:`THERMAL_MASS_FREE`)
    vary_initial_states : ``False`` (default): soaked car, per-day ``T_i0`` free and
        ``T_m0 = T_w0 = T_i0``; ``True``: ``T_i0``, ``T_m0``, ``T_w0`` all free per day
    initial_state_band_K : the free initial states stay within this many kelvin of
        their data-based start (default :data:`INITIAL_STATE_BAND_K`); ``None`` frees
        them to the -60..150 degC bounds (``thermid fit cabin --free-initial-states``)
    fixed_values : values of fixed (or start values of free) parameters [their units]
    bounds : name -> (lower, upper) replacing the simulator's bounds [their units]
        (e.g. from a model file, :mod:`thermid.ident.model_file`)
    step_s : fit step [s]; the 1 Hz data are averaged to it
    n_sub : Euler sub-steps per fit step; ``None`` = ceil(step_s / 2 s)
    sensor_lag : fit through a first-order sensor lag (``tau_sensor_s`` fixed unless
        listed in ``free``)
    effects : cabin effects switched on (default
        :data:`thermid.sim.builtin_effects.CABIN_EFFECTS_DEFAULT`)
    sky_temp : ``"ambient"`` (indoors, the default for characterisation), ``"cloud"`` or
        ``"swinbank"`` (:data:`~thermid.ident.sim_problem.SKY_TEMP_MODES`): the sky of
        :meth:`make_problem` when the caller gives none
    outdoor_sky_temp : sky of the outdoor lake days (:func:`lake_problems`; indoor ones get
        ``"ambient"``): ``"cloud"`` (default: Swinbank's clear sky corrected for the cloud
        cover the logged GHI implies, :func:`thermid.sim.solar.cloudy_sky_temperature_degC`)
        or ``"swinbank"`` (clear sky always; the exterior conductance ``UA_ew`` then
        absorbs the overestimated long-wave loss on overcast days, said in the result's
        ``warnings``)
    blower : blower curve for days with the blower on (default curve if ``None``)
    geometry : the vehicle's cabin surfaces (areas [m^2], tilts and azimuths [deg]) that
        turn the logged GHI into the solar inputs (:func:`thermid.sim.geometry.geometry_of`
        of a vehicle file; ``thermid fit cabin --vehicle`` passes it); default the default
        vehicle's. Recorded by value in :meth:`settings` (only when given)
    supply_air : ``"measured"`` (default): the model's supply air is the measured
        ``supply_air_temp_degC``; ``"heater_core"``: while the heater core runs at
        capacity (cabin more than ``capacity_margin_K`` below the set-point) it is the
        nominal heater core's eps-NTU supply temperature from the measured core inlet
        coolant temperature, Eq. (3.14)-(3.20), and the days get the input
        ``core_heat_nominal_W`` [W] that the ``heater_core_fouling`` candidate needs
        (:func:`thermid.ident.sim_problem.heater_core_supply`); the measured supply
        temperature elsewhere
    ua_core_nominal_W_K : nominal heater-core UA [W K^-1] for ``"heater_core"``; default
        the simulator's ``UA_core_W_K`` (260 W/K), or the ``ua_W_K`` of a heater-core fit
    coolant_mass_flow_kg_s : coolant flow through the core [kg s^-1] for
        ``"heater_core"``; default the simulator's ``m_coolant_core_kg_s``
    capacity_margin_K : at-capacity margin below the set-point [K] for ``"heater_core"``;
        default :data:`thermid.ident.heater_core_fit.CAPACITY_MARGIN_K`
    loss, f_scale, ci_method, n_bootstrap, max_nfev, diff_step, random_state : passed to
        :class:`~thermid.ident.greybox.GreyBoxFitter`

    Attributes
    ----------
    result_ : :class:`~thermid.ident.results.FitResult` of the last :meth:`fit`
    params_ : fitted parameter values by name (shared ones) [their units]
    fitter_ : the :class:`GreyBoxFitter` used
    problems_ : the day problems of the last fit
    """

    def __init__(
        self,
        *,
        free: Sequence[str] = THERMAL_MASS_FREE,
        vary_initial_states: bool = False,
        initial_state_band_K: float | None = INITIAL_STATE_BAND_K,
        fixed_values: Mapping[str, float] | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        step_s: float = 10.0,
        n_sub: int | None = None,
        sensor_lag: bool = False,
        effects: Sequence[str] = CABIN_EFFECTS_DEFAULT,
        sky_temp: str = "ambient",
        outdoor_sky_temp: str = "cloud",
        blower: BlowerCurve | None = None,
        supply_air: str = "measured",
        ua_core_nominal_W_K: float | None = None,
        coolant_mass_flow_kg_s: float | None = None,
        capacity_margin_K: float | None = None,
        geometry: CabinGeometry | None = None,
        loss: str = "linear",
        f_scale: float = 1.0,
        ci_method: str = "ess",
        n_bootstrap: int = 200,
        max_nfev: int = 200,
        diff_step: float = 1e-4,
        random_state: int = 0,
    ) -> None:
        self.free = free
        self.vary_initial_states = vary_initial_states
        self.initial_state_band_K = initial_state_band_K
        self.fixed_values = fixed_values
        self.bounds = bounds
        self.step_s = step_s
        self.n_sub = n_sub
        self.sensor_lag = sensor_lag
        self.effects = effects
        self.sky_temp = sky_temp
        self.outdoor_sky_temp = outdoor_sky_temp
        self.blower = blower
        self.supply_air = supply_air
        self.ua_core_nominal_W_K = ua_core_nominal_W_K
        self.coolant_mass_flow_kg_s = coolant_mass_flow_kg_s
        self.capacity_margin_K = capacity_margin_K
        self.geometry = geometry
        self.loss = loss
        self.f_scale = f_scale
        self.ci_method = ci_method
        self.n_bootstrap = n_bootstrap
        self.max_nfev = max_nfev
        self.diff_step = diff_step
        self.random_state = random_state

    # -------------------------------------------------------------- building blocks
    def make_problem(self, frame: pd.DataFrame | Day, manifest: Any = None, *,
                     day_id: str | None = None, data_hash: str | None = None,
                     sky_temp: str | None = None) -> DayProblem:
        """The cabin :class:`~thermid.ident.days.DayProblem` of one day with this fitter's
        step, blower curve and supply-air source (:func:`~thermid.ident.days.cabin_day`).

        Parameters
        ----------
        frame : fused day table (canonical channels), or a lake :class:`Day`
        manifest : the day's manifest or lake day report (for a table)
        day_id : default from the manifest
        data_hash : hash written to the result (default: the day's hash, else the hash
            of the table)
        sky_temp : override of the fitter's ``sky_temp``

        The problem's ``sky_note`` says where the sky is assumed clear on an outdoor day
        (``"swinbank"``, or ``"cloud"`` without GHI or site) and that ``UA_ew`` absorbs
        the error (``None`` otherwise); :meth:`fit` writes it into the result's warnings.
        """
        sky = sky_temp or self.sky_temp
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            prob = cabin_day(frame, manifest, day_id=day_id, step_s=self.step_s,
                             outputs=(CABIN_OUTPUT,), blower=self.blower, sky_temp=sky,
                             data_hash=data_hash, geometry=self.geometry,
                             **self.supply_air_options())
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        note = next((str(w.message) for w in caught if UNKNOWN_CLOUD_NOTE in str(w.message)),
                    None)
        if note is None and sky == "swinbank":
            note = f"{prob.day_id}: {UNKNOWN_CLOUD_NOTE} (sky_temp='swinbank')"
        return prob if note is None else replace(prob, notes=(*prob.notes, note))

    def model_effects(self) -> tuple[str, ...]:
        """The effects of this fitter's model (``sensor_lag`` added with ``sensor_lag=True``)."""
        effs = tuple(self.effects)
        return effs + ("sensor_lag",) if self.sensor_lag and "sensor_lag" not in effs else effs

    def replay(self, problem: DayProblem | DayReplay | Day, *, k_step: str = "carried"
               ) -> DayReplay:
        """The replay of a day with this fitter's structure: its effects, ``n_sub``
        (default ceil(step_s / 2 s)), the soaked interior mass and walls unless
        ``vary_initial_states``, the cabin air (and the sensor) from the first
        measurement. A :class:`DayReplay` is used as it is; a :class:`Day` becomes its
        :meth:`make_problem` first.

        Parameters
        ----------
        problem : the day
        k_step : k-step rule of :class:`~thermid.ident.replay.DayReplay` (``"carried"``,
            the fit's; the diagnosis uses ``"free_run"``)

        Raises
        ------
        ConfigError
            a logged heater power reaches no node of the model
            (:func:`~thermid.ident.sim_problem.check_heater_path`).
        """
        if isinstance(problem, DayReplay):
            return problem
        if isinstance(problem, Day):
            problem = self.make_problem(problem)
        effs = self.model_effects()
        check_heater_path(problem.inputs, effs, problem.day_id)
        n_sub = int(math.ceil(problem.dt_s / 2.0)) if self.n_sub is None else int(self.n_sub)
        return DayReplay(problem, effects=effs, n_sub=n_sub, k_step=k_step,
                         soaked_states=() if self.vary_initial_states else SOAKED_STATES)

    def supply_air_options(self) -> dict[str, Any]:
        """The supply-air keywords of :func:`~thermid.ident.days.cabin_day` (none with the
        default ``supply_air="measured"``)."""
        if self.supply_air == "measured":
            return {}
        return {"supply_air": self.supply_air, "ua_core_nominal_W_K": self.ua_core_nominal_W_K,
                "coolant_mass_flow_kg_s": self.coolant_mass_flow_kg_s,
                "capacity_margin_K": self.capacity_margin_K}

    def parameter_set(self, problem: DayProblem | DayReplay) -> ParameterSet:
        """The fit's :class:`ParameterSet` (free, fixed and per-day) for ``problem``'s effects."""
        problem = self.replay(problem)
        vals = dict(self.fixed_values or {})
        for name in CABIN_PARAMETERS:
            if name in problem.model.parameters:
                vals.setdefault(name, problem.model.parameters[name].value)
        per_day = THERMAL_MASS_PER_DAY_FREE if self.vary_initial_states else THERMAL_MASS_PER_DAY
        ps = parameters_for(problem, tuple(self.free), vals, per_day)
        if not self.bounds:
            return ps
        unknown = sorted(set(self.bounds) - set(ps))
        if unknown:
            raise ConfigError(f"bounds for {unknown}: not parameters of this fit (free or "
                              f"fixed: {sorted(ps)})")
        return ParameterSet(tuple(
            replace(p, min=float(self.bounds[p.name][0]), max=float(self.bounds[p.name][1]))
            if p.name in self.bounds else p for p in ps.items_))

    def _grey_box(self, params: ParameterSet) -> GreyBoxFitter:
        return GreyBoxFitter(params, loss=self.loss, f_scale=self.f_scale,
                             ci_method=self.ci_method, n_bootstrap=self.n_bootstrap,
                             random_state=self.random_state, max_nfev=self.max_nfev,
                             diff_step=self.diff_step,
                             initial_state_band=self.initial_state_band_K)

    def settings(self) -> dict[str, Any]:
        """JSON-ready settings of this fitter (``blower`` as its source). The supply-air
        keys (``supply_air``, ``ua_core_nominal_W_K`` [W K^-1],
        ``coolant_mass_flow_kg_s`` [kg s^-1], ``capacity_margin_K`` [K]) are written only
        when ``supply_air`` is not ``"measured"``, so results of the default fitter keep
        their bytes; :func:`supply_air_settings` reads them back."""
        extra: dict[str, Any] = {}
        if self.supply_air != "measured":
            def val(v, default):
                return float(default if v is None else v)

            extra = {"supply_air": self.supply_air,
                     "ua_core_nominal_W_K": val(self.ua_core_nominal_W_K,
                                                ALL_PARAMETERS["UA_core_W_K"].value),
                     "coolant_mass_flow_kg_s": val(self.coolant_mass_flow_kg_s,
                                                   ALL_PARAMETERS["m_coolant_core_kg_s"].value),
                     "capacity_margin_K": val(self.capacity_margin_K, CAPACITY_MARGIN_K)}
        return {
            "free": list(self.free),
            "vary_initial_states": bool(self.vary_initial_states),
            "initial_state_band_K": (None if self.initial_state_band_K is None
                                     else float(self.initial_state_band_K)),
            "fixed_values": {k: float(v) for k, v in sorted((self.fixed_values or {}).items())},
            "step_s": float(self.step_s), "n_sub": self.n_sub, "sensor_lag": bool(self.sensor_lag),
            "effects": list(self.effects), "sky_temp": self.sky_temp,
            "outdoor_sky_temp": self.outdoor_sky_temp,
            "blower": None if self.blower is None else self.blower.source,
            **({} if self.blower is None else {"blower_curve": blower_curve_settings(self.blower)}),
            **({"bounds": {k: [float(lo), float(hi)] for k, (lo, hi) in sorted(self.bounds.items())}}
               if self.bounds else {}),
            **({} if self.geometry is None else {"geometry": geometry_settings(self.geometry)}),
            **extra,
        }

    def model_structure(self, problem: DayProblem | DayReplay) -> dict[str, Any]:
        """Model structure written to the fit result."""
        problem = self.replay(problem)
        s = problem.model.structure()
        s.update({"model": "cabin_3node", "equations": "thesis Eq. (3.1)-(3.10)",
                  "outputs": dict(problem.model_outputs), "sensor_lag": bool(self.sensor_lag),
                  "step_s": float(self.step_s), "n_sub": int(problem.n_sub)})
        return s

    # -------------------------------------------------------------- fit
    def fit(self, problems: Sequence[DayProblem | DayReplay | Day]) -> ThermalMassFitter:
        """Fit the free parameters to the days (output error, §4.1).

        Parameters
        ----------
        problems : day problems (e.g. from :meth:`make_problem`), their replays, or lake
            days

        Returns
        -------
        self, with ``result_``, ``params_``, ``fitter_``, ``problems_``
        """
        problems = [self.replay(p) for p in problems]
        if not problems:
            raise FitError("ThermalMassFitter.fit needs at least one day")
        fitter = self._grey_box(self.parameter_set(problems[0]))
        res = fitter.fit(problems, model_structure=self.model_structure(problems[0]))
        self.result_ = replace(res, settings={**res.settings, "cabin": self.settings()},
                               warnings=list(res.warnings) + sky_notes(problems))
        self.fitter_ = fitter
        self.problems_ = problems
        self.params_ = {p.name: p.value for p in self.result_.parameters.items_}
        return self

    def leave_one_day_out(self, problems: Sequence[DayProblem | DayReplay | Day], *,
                          n_jobs: int = 1,
                          progress: Callable[[int, int], None] | None = None
                          ) -> ValidationResult:
        """Leave-one-day-out validation (:func:`thermid.ident.validate.leave_one_day_out`,
        ``progress(done, total)`` after each fit); also sets ``result_`` to the all-days
        fit with ``heldout_metrics`` filled in."""
        problems = [self.replay(p) for p in problems]
        fitter = self._grey_box(self.parameter_set(problems[0]))
        vr = leave_one_day_out(fitter, problems, n_jobs=n_jobs, progress=progress)
        full = replace(vr.fit, model_structure=self.model_structure(problems[0]),
                       settings={**vr.fit.settings, "cabin": self.settings(),
                                 "validation": "leave_one_day_out"},
                       warnings=list(vr.fit.warnings) + sky_notes(problems))
        vr = replace(vr, fit=full)
        self.result_ = full
        self.fitter_ = fitter
        self.problems_ = problems
        self.params_ = {p.name: p.value for p in full.parameters.items_}
        return vr

    def predict(self, problem: DayProblem | DayReplay | Day, k: int | None = None) -> np.ndarray:
        """Prediction (T, n_out) [degC] of a day with the fitted parameters (free run, or
        k-step-ahead)."""
        self._check_fitted("predict")
        return predict_day(self.result_, self.replay(problem), self.fitter_.parameters, k=k)

    def measured(self, problem: DayProblem | DayReplay) -> np.ndarray:
        """Measured outputs (T, n_out) of a day [degC] (NaN = missing)."""
        return problem.measured


def sky_notes(problems: Sequence[DayProblem | DayReplay]) -> list[str]:
    """The sky notes of the days (:attr:`DayProblem.notes` set by
    :meth:`ThermalMassFitter.make_problem`): where the sky was assumed clear and ``UA_ew``
    absorbs the error."""
    return [n for p in problems for n in getattr(p, "problem", p).notes
            if UNKNOWN_CLOUD_NOTE in n]


def day_sky_temp(outdoor_sky_temp: str, report: Mapping[str, Any]) -> str:
    """Sky mode of a lake day: ``"ambient"`` indoors (:func:`is_indoors`), else
    ``outdoor_sky_temp`` (a fit's ``settings.cabin.outdoor_sky_temp``; fits written before
    the option carry none and ran ``"swinbank"``)."""
    return "ambient" if is_indoors(report) else outdoor_sky_temp


def blower_curve_settings(curve: BlowerCurve) -> dict[str, Any]:
    """JSON-ready values of a blower curve (fan settings [-], volume flows [m^3 s^-1] by
    ``"<vent mode>/<engine state>"``, source), so that a fit rebuilds its supply flow
    exactly (:func:`blower_from_settings`)."""
    return {"source": curve.source, "fan_settings": [float(x) for x in curve.fan_settings],
            "flows_m3_s": {k: [float(x) for x in v] for k, v in sorted(curve.flows_m3_s.items())}}


def blower_from_settings(cab: Mapping[str, Any]) -> BlowerCurve | None:
    """The blower curve a fit's cabin settings record (``blower_curve``, written by
    :meth:`ThermalMassFitter.settings`); ``None`` for a fit made with the default curve."""
    bc = cab.get("blower_curve")
    if not bc:
        return None
    return BlowerCurve(tuple(float(x) for x in bc["fan_settings"]),
                       {k: tuple(float(x) for x in v) for k, v in bc["flows_m3_s"].items()},
                       source=str(bc.get("source", "fit")))


def geometry_settings(geometry: CabinGeometry) -> dict[str, Any]:
    """JSON-ready values of a cabin geometry (areas [m^2], tilt and azimuth offset [deg]
    per surface), so that a fit rebuilds its solar inputs without the vehicle file."""
    return {"shell_area_m2": float(geometry.shell_area_m2),
            "interior_mass_area_m2": float(geometry.interior_mass_area_m2),
            "surfaces": [{"name": x.name, "area_m2": float(x.area_m2), "tilt_deg": float(x.tilt_deg),
                          "azimuth_offset_deg": float(x.azimuth_offset_deg), "glass": bool(x.glass)}
                         for x in geometry.surfaces]}


def geometry_from_settings(cab: Mapping[str, Any]) -> CabinGeometry | None:
    """The cabin geometry a fit's cabin settings record (:func:`geometry_settings`);
    ``None`` for a fit made with the default vehicle's."""
    g = cab.get("geometry")
    if not g:
        return None
    return CabinGeometry(float(g["shell_area_m2"]), float(g["interior_mass_area_m2"]), tuple(
        Surface(str(x["name"]), float(x["area_m2"]), float(x["tilt_deg"]),
                float(x["azimuth_offset_deg"]), bool(x["glass"])) for x in g["surfaces"]))


def supply_air_settings(cab: Mapping[str, Any]) -> dict[str, Any]:
    """The supply-air keywords of :class:`ThermalMassFitter` stored in a fit's cabin
    settings (:meth:`ThermalMassFitter.settings`); ``{}`` for a measured-supply fit."""
    mode = str(cab.get("supply_air", "measured"))
    if mode == "measured":
        return {}

    def opt(k):
        return None if cab.get(k) is None else float(cab[k])

    return {"supply_air": mode, "ua_core_nominal_W_K": opt("ua_core_nominal_W_K"),
            "coolant_mass_flow_kg_s": opt("coolant_mass_flow_kg_s"),
            "capacity_margin_K": opt("capacity_margin_K")}


def ua_core_from_fit(path: str | Path) -> float:
    """The heater-core UA [W K^-1] of a ``thermid fit heater-core`` JSON
    (``summary.ua_W_K``), for ``ua_core_nominal_W_K``."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{p}: cannot read the heater-core fit ({exc})") from exc
    if d.get("kind") != "thermid.heater_core_fit":
        raise ConfigError(f"{p}: not a heater-core fit (kind {d.get('kind')!r}); write one "
                          "with 'thermid fit heater-core'")
    ua = (d.get("summary") or {}).get("ua_W_K")
    if ua is None or not float(ua) > 0:
        raise ConfigError(f"{p}: summary.ua_W_K missing or not > 0 ({ua!r})")
    return float(ua)


# ----------------------------------------------------------------------------- lake days


def is_indoors(report: Mapping[str, Any]) -> bool:
    """``True`` if the day ran indoors: the manifest's ``indoors`` flag, or a scenario that
    is always indoors (the thermal-mass characterisation)."""
    m = report.get("manifest", report)
    return bool(m.get("indoors", False)) or report_scenario(report) in INDOOR_SCENARIOS


def lake_problems(fitter: ThermalMassFitter, lake: str | Path,
                  days: Sequence[tuple[str, str]]) -> list[DayProblem]:
    """One cabin :class:`~thermid.ident.days.DayProblem` per lake day, built with
    ``fitter``'s settings (indoor scenarios get ``sky_temp="ambient"``, outdoor ones the
    fitter's ``outdoor_sky_temp``, :func:`day_sky_temp`; the manifest set-point is the
    set-point baseline's level)."""
    probs = []
    for v, t in days:
        frame, rep = load_day(lake, v, t)
        sky = day_sky_temp(fitter.outdoor_sky_temp, rep)
        probs.append(fitter.make_problem(frame, rep, day_id=f"{v}/{t}", data_hash=day_hash(rep),
                                         sky_temp=sky))
    return probs


def fit_cabin(
    lake: str | Path,
    days: str | Sequence[str] | None = None,
    *,
    fitter: ThermalMassFitter | None = None,
    validate: bool = True,
    n_jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> FitResult:
    """Fit the cabin thermal masses and UA terms on lake days (§4.1, Table 4.1).

    Parameters
    ----------
    lake : lake root
    days : ``"V01/<day>,V01/<day>"`` or a list of ``"<vehicle>/<test_day>"``; default
        every characterisation day (scenario ``thermal_mass``) in the lake
    fitter : configured :class:`ThermalMassFitter` (default settings if ``None``)
    validate : with >= 2 days, leave-one-day-out held-out metrics in the result
    n_jobs : worker processes of the leave-one-day-out folds
    progress : ``progress(done, total)`` after the all-days fit and each fold
        (:func:`thermid.ident.validate.leave_one_day_out`; not called without folds)

    Returns
    -------
    :class:`FitResult` (``heldout_metrics`` filled with >= 2 days and ``validate``)
    """
    keys = parse_days(days)
    if keys is None:
        keys = lake_days(lake, (THERMAL_MASS_SCENARIO,))
        if not keys:
            raise FitError(f"no characterisation day (scenario {THERMAL_MASS_SCENARIO!r}) in "
                           f"{lake}; pass --days explicitly")
    fitter = fitter or ThermalMassFitter()
    probs = lake_problems(fitter, lake, keys)
    if validate and len(probs) >= 2:
        res = fitter.leave_one_day_out(probs, n_jobs=n_jobs, progress=progress).fit
    else:
        res = fitter.fit(probs).result_
    return between_vehicle_intervals(res, fitter, probs)


def between_vehicle_intervals(result: FitResult, fitter: ThermalMassFitter,
                              problems: Sequence[DayProblem | DayReplay]) -> FitResult:
    """``result`` of a fit pooling the days of several cars, with an interval for each
    shared free parameter the pooled fit could give none.

    Cars of one model differ (each its own capacities and conductances, the fleet spread
    of the testbench, the build tolerances of real cars): one parameter set cannot fit
    them all, the residual of every day then follows its car's difference (lag-1
    autocorrelation at the cap), and the effective sample size leaves no degree of freedom
    for an interval. Each car's days are then fitted alone (``fitter``'s settings) and the
    pooled value gets the between-vehicle random-effects interval of those per-car
    estimates (:func:`~thermid.ident.heater_core_fit.random_effects_interval`: the car-to-car
    scatter is the error the pooled fit could not resolve). The per-car estimates are in
    ``settings["per_vehicle_parameters"]`` and a warning names the spread. A fit of one car,
    or one where every shared free parameter has its interval, is returned unchanged.

    Parameters
    ----------
    result : the pooled fit of ``problems``
    fitter : the fitter that made it (cloned for the per-car fits)
    problems : the fitted days, ids ``"<vehicle>/<test_day>"``
    """
    missing = [p.name for p in result.parameters.items_
               if p.vary and not p.per_day and p.stderr is None
               and result.identifiability.get(p.name, {}).get("status") == "no_interval"]
    cars: dict[str, list] = {}
    for prob in problems:
        cars.setdefault(day_vehicle(prob.day_id), []).append(prob)
    if len(cars) < 2 or not missing:
        return result
    per_car: dict[str, dict[str, tuple[float, float]]] = {}
    for car, probs in sorted(cars.items()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # each car's fit warnings are not this result's
            one = clone(fitter).fit(probs).result_
        per_car[car] = {p.name: (p.value, p.stderr) for p in one.parameters.items_
                        if p.name in missing and p.stderr is not None and p.stderr > 0}
    params, ident, notes, added = [], dict(result.identifiability), [], []
    for p in result.parameters.items_:
        est = {car: v[p.name] for car, v in per_car.items() if p.name in v}
        if p.name not in missing or len(est) < len(cars):
            params.append(p)
            continue
        se, ci, note = random_effects_interval(p.value, None, est, unit=p.unit, between="vehicle")
        params.append(replace(p, stderr=se, ci95=ci))
        ident[p.name] = {"status": "ok", "reason": note}
        added.append(p.name)
        notes.append(f"{p.name} " + ", ".join(f"{v:.5g} +/- {e:.2g} ({car})"
                                              for car, (v, e) in est.items()) + f" {p.unit}")
    if not notes:
        return result
    warn = (f"the {len(cars)} cars ({', '.join(sorted(cars))}) differ beyond one parameter set "
            f"({'; '.join(notes)}): the pooled parameters' intervals are the between-vehicle "
            "random-effects intervals of the per-car fits")
    return replace(
        result, parameters=ParameterSet.of(params), identifiability=ident,
        ci_note=(f"{result.ci_note}; between-vehicle random effects over the per-car fits for "
                 f"{', '.join(added)}"),
        warnings=[*result.warnings, warn],
        settings={**result.settings, "per_vehicle_parameters": {
            car: {k: {"value": float(v), "stderr": float(e)} for k, (v, e) in sorted(vals.items())}
            for car, vals in per_car.items()}})


# ----------------------------------------------------------------------------- validation
@dataclass
class CabinValidation:
    """Cabin model run on held-out days with measured inputs (Fig. 4.4, Fig. 4.5).

    Attributes
    ----------
    parameters : parameter values used, by name [their units]
    fit_source : where they come from (fit JSON path or ``"FitResult"``)
    days : ``[{"id", "hash", "scenario"}]``
    metrics : day_id -> channel -> metric dict (:func:`thermid.metrics.channel_metrics`)
    overall : channel -> metrics over all held-out samples pooled
    series : day_id -> ``{"time_s", "output_names", "measured", "predicted"}``
    initial_states : day_id -> per-day initial states used [degC]
    settings : step, effects, blower source
    baselines : day_id -> channel -> the naive baselines on the same samples
        (:func:`thermid.ident.baselines.baseline_metrics`)
    overall_baselines : channel -> the baselines pooled over the days
    """

    parameters: dict[str, float]
    fit_source: str
    days: list[dict[str, Any]]
    metrics: dict[str, dict[str, dict[str, float]]]
    overall: dict[str, dict[str, float]]
    series: dict[str, dict[str, Any]] = field(default_factory=dict)
    initial_states: dict[str, dict[str, float]] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    baselines: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    overall_baselines: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self, include_series: bool = True) -> dict[str, Any]:
        """JSON-ready dict (``kind = "thermid.cabin_validation"``); the baselines are under
        ``metrics.heldout_baselines`` (per day and channel) and ``metrics.overall_baselines``."""
        d = {"schema_version": 1, "kind": "thermid.cabin_validation",
             "fit_source": self.fit_source, "parameters": self.parameters, "days": self.days,
             "metrics": {"heldout": self.metrics, "overall": self.overall,
                         "heldout_baselines": self.baselines,
                         "overall_baselines": self.overall_baselines},
             "initial_states": self.initial_states, "settings": self.settings}
        if include_series:
            d["series"] = self.series
        return to_jsonable(d)

    def to_json(self, path: str | Path, include_series: bool = True) -> Path:
        """Write :meth:`to_dict` atomically (deterministic bytes)."""
        return write_json_atomic(path, self.to_dict(include_series))

    def report(self) -> str:
        """Readable report: parameters used, per-day and overall held-out metrics."""
        L = ["[[Cabin validation on held-out days]]", f"    parameters from {self.fit_source}"]
        for k, v in self.parameters.items():
            L.append(f"    {k:<16} = {v:.6g}")
        L.append("[[Held-out metrics]]")
        for d in self.days:
            for ch, m in self.metrics[d["id"]].items():
                L.append(f"    {d['id']} ({d.get('scenario') or '?'}) {ch}: "
                         f"mae = {m['mae']:.3f}, rmse = {m['rmse']:.3f}, bias = {m['bias']:+.3f}, "
                         f"max = {m['max_abs_error']:.3f}, n = {m['n']}")
                b = self.baselines.get(d["id"], {}).get(ch)
                if b is not None:
                    L.append(f"        MAE: {baseline_text(b, channel_unit(ch))}")
        L.append("[[Overall]]")
        for ch, m in self.overall.items():
            L.append(f"    {ch}: mae = {m['mae']:.3f}, rmse = {m['rmse']:.3f}, "
                     f"bias = {m['bias']:+.3f}, n = {m['n']}")
            if ch in self.overall_baselines:
                L.append(f"        MAE: {baseline_text(self.overall_baselines[ch], channel_unit(ch))}")
        return "\n".join(L)


def _fit_values(fit: FitResult | Mapping[str, Any] | str | Path) -> tuple[dict[str, float], str,
                                                                          dict[str, Any]]:
    if isinstance(fit, FitResult):
        return ({p.name: p.value for p in fit.parameters.items_}, "FitResult",
                dict(fit.settings.get("cabin", {})))
    if isinstance(fit, str | Path):
        d = json.loads(Path(fit).read_text(encoding="utf-8"))
        src = str(fit)
    else:
        d, src = dict(fit), "dict"
    if d.get("kind") != "thermid.fit_result":
        raise ConfigError(f"{src}: not a fit result (kind {d.get('kind')!r})")
    vals = {p["name"]: float(p["value"]) for p in d["parameters"]}
    return vals, src, dict(d.get("settings", {}).get("cabin", {}))


def validate_cabin(
    lake: str | Path,
    fit: FitResult | Mapping[str, Any] | str | Path,
    days: str | Sequence[str] | None = None,
    *,
    step_s: float | None = None,
    blower: BlowerCurve | None = None,
    problems: Sequence[DayProblem] | None = None,
) -> CabinValidation:
    """Run the fitted cabin model on held-out days with their measured inputs.

    Parameters
    ----------
    lake : lake root (unused when ``problems`` is given)
    fit : :class:`FitResult`, its JSON dict, or the path of its JSON
    days : ``"<vehicle>/<test_day>"`` list or comma-separated string; default every day
        that is neither a characterisation nor a flow-bench day (cold drives, soaks)
    step_s : fit step [s]; default the fit's
    blower : blower curve for the supply mass flow (default curve if ``None``)
    problems : ready-made day problems instead of lake days

    Returns
    -------
    :class:`CabinValidation`
    """
    vals, src, cab = _fit_values(fit)
    fitter = ThermalMassFitter(
        step_s=float(step_s or cab.get("step_s", 10.0)), n_sub=cab.get("n_sub"),
        sensor_lag=bool(cab.get("sensor_lag", False)),
        effects=tuple(cab.get("effects", CABIN_EFFECTS_DEFAULT)),
        blower=blower if blower is not None else blower_from_settings(cab),
        outdoor_sky_temp=str(cab.get("outdoor_sky_temp", "swinbank")),
        geometry=geometry_from_settings(cab), **supply_air_settings(cab))
    scen: dict[str, str] = {}
    if problems is None:
        keys = parse_days(days)
        if keys is None:
            keys = lake_days(lake, None, exclude=(THERMAL_MASS_SCENARIO,) + NOT_CABIN_SCENARIOS)
        if not keys:
            raise FitError(f"no held-out cabin days in {lake}; pass --days")
        problems = lake_problems(fitter, lake, keys)
        for v, t in keys:
            try:
                scen[f"{v}/{t}"] = report_scenario(load_day(lake, v, t)[1])
            except FileNotFoundError:
                scen[f"{v}/{t}"] = ""
    metrics, series, init, day_rows, base = {}, {}, {}, [], {}
    pooled: dict[str, tuple[list, list]] = {}
    used: dict[str, float] = {}
    for prob in (fitter.replay(p) for p in problems):
        params = {k: np.array([v]) for k, v in vals.items() if k in prob.model.parameters}
        used.update({k: float(v[0]) for k, v in params.items()})
        guesses = {}
        for name in THERMAL_MASS_PER_DAY_FREE:
            g = prob.initial_guess(name)
            if g is not None and math.isfinite(g):
                params[name] = np.array([g])
                guesses[name] = float(g)
        pred = np.asarray(prob.simulate(params))[0]
        d = prob.day_id
        metrics[d], base[d] = {}, {}
        for c, ch in enumerate(prob.output_names):
            metrics[d][ch] = channel_metrics(prob.measured[:, c], pred[:, c],
                                             n_params=len(THERMAL_MASS_FREE))
            base[d][ch] = baseline_metrics(prob.measured[:, c], pred[:, c], 0,
                                           prob.problem.setpoint_degC)
            acc = pooled.setdefault(ch, ([], []))
            acc[0].append(prob.measured[:, c])
            acc[1].append(pred[:, c])
        series[d] = {"time_s": prob.time_s, "output_names": list(prob.output_names),
                     "measured": prob.measured, "predicted": pred}
        init[d] = guesses
        day_rows.append({"id": d, "hash": prob.data_hash, "scenario": scen.get(d, "")})
    overall = {ch: channel_metrics(np.concatenate(a), np.concatenate(b),
                                   n_params=len(THERMAL_MASS_FREE))
               for ch, (a, b) in pooled.items()}
    return CabinValidation(
        parameters=dict(sorted(used.items())), fit_source=src, days=day_rows, metrics=metrics,
        overall=overall, series=series, initial_states=init, baselines=base,
        overall_baselines={ch: pooled_baselines(base, ch) for ch in pooled},
        settings={"step_s": float(fitter.step_s), "effects": list(fitter.effects),
                  "sensor_lag": bool(fitter.sensor_lag),
                  "blower": "default" if blower is None else blower.source})


__all__ = ["CABIN_PARAMETERS", "INITIAL_STATE_BAND_K", "SOLAR_FREE", "THERMAL_MASS_FREE", "THERMAL_MASS_FREE_ALL",
           "THERMAL_MASS_PER_DAY", "THERMAL_MASS_PER_DAY_FREE",
           "CabinValidation", "ThermalMassFitter", "between_vehicle_intervals", "day_sky_temp", "fit_cabin", "lake_days", "lake_problems",
           "load_day", "supply_air_settings", "ua_core_from_fit",
           "validate_cabin"]
