"""A fitted model back on its lake days, as the problems the diagnosis works on.

:func:`fit_days` reads a fit result and rebuilds every lake day it names (or the days
asked for) with the fit's settings, as a
:class:`~thermid.ident.diagnose.vehicle_problem.VehicleDayProblem` that can switch
candidate effects on. Three kinds of fit (:func:`fit_kind`):

``cabin`` (``thermid fit cabin``, ``thermid extend``)
    the :class:`~thermid.ident.sim_problem.SimDayProblem` of each day with the fit's
    step, sub-steps, effects, sky model and supply-air source (``supply_air``: the
    measured supply air, or the nominal heater core at capacity with the input
    ``core_heat_nominal_W`` of the ``heater_core_fouling`` candidate,
    :func:`~thermid.ident.cabin.supply_air_settings`), converted by
    :func:`from_sim_problem`;
``coolant`` (``thermid fit coolant``, Eq. (3.13))
    the :class:`~thermid.ident.coolant.PowertrainDayProblem` of
    :func:`~thermid.ident.coolant.coolant_problem` (1 Hz, prescribed inputs of
    :func:`~thermid.ident.coolant.prescribed_inputs`), converted by
    :func:`from_powertrain_problem`;
``catalyst`` (``thermid fit catalyst``, cool-down of Eq. (3.21))
    the engine-off segments of :func:`~thermid.ident.catalyst.cooldown_problems`; a fit
    lists them as ``"<vehicle>/<test_day>#off<k>"``, a day without ``#`` gives all its
    segments.

The structure is the fit's ``model_structure["effects"]`` (so a fit extended by
``thermid extend`` comes back with the added effect). Values and template are the
fit's: shared parameters with their ``vary`` flags, per-day initial states
(``T_i0@<day>``, ``T_cool0@<day>``, ``T_cat0@<day>#off<k>``); a day the fit did not use
starts from its first measurement.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.cabin import (
    ThermalMassFitter,
    blower_from_settings,
    day_sky_temp,
    supply_air_settings,
)
from thermid.ident.catalyst import CATALYST_EFFECTS, CATALYST_SENSOR_TAU_S, cooldown_problems
from thermid.ident.coolant import COOLANT_EFFECTS, HEATER_ON_W, coolant_problem
from thermid.ident.days import day_hash, load_day, parse_days, report_scenario
from thermid.ident.diagnose.vehicle_problem import VehicleDayProblem, param_arrays
from thermid.ident.provenance import load_fit_effect_files
from thermid.ident.results import FitResult
from thermid.ident.sim_problem import CABIN_SENSOR_CHANNELS, SimDayProblem, grid_channels
from thermid.ident.vehicle_fits import KIND as VEHICLE_FITS
from thermid.pipelines.lake import list_days
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import ParameterSet

SOAKED_WITH_AIR: tuple[str, ...] = ("cabin_sensor_temp_degC",)
"""States that start with the cabin air (the sensor sits in it)."""


def _with_logged(inputs: pd.DataFrame, logged: pd.DataFrame | None) -> pd.DataFrame:
    """The model inputs plus every other logged channel on the same rows (diagnosis), and
    the heater state (``heater_power_W`` above :data:`~thermid.ident.coolant.HEATER_ON_W`)
    for the regime maps where no input carries it."""
    out = inputs.reset_index(drop=True)
    if logged is not None:
        extra = logged[[c for c in logged.columns if c not in inputs.columns]].reset_index(drop=True)
        if len(extra) != len(inputs):
            raise FitError(f"logged channels have {len(extra)} rows, the problem {len(inputs)}")
        out = pd.concat([out, extra], axis=1)
    if "heater_on" not in out.columns and "heater_power_W" in out.columns:
        out["heater_on"] = (np.nan_to_num(out["heater_power_W"].to_numpy(float)) > HEATER_ON_W
                            ).astype(float)
    return out


def from_sim_problem(sp: SimDayProblem, *, timezone: str | None = None,
                     logged: pd.DataFrame | None = None) -> VehicleDayProblem:
    """The same lake day as a :class:`VehicleDayProblem` (same inputs, measurements, step,
    sub-steps, initial states and effects).

    Parameters
    ----------
    sp : the lake day's fit problem
    timezone : IANA zone of the manifest, for the local clock labels of the segments
        (elapsed hours if ``None``)
    logged : every other logged channel on the problem's grid
        (:func:`~thermid.ident.sim_problem.grid_channels`), for cross-correlations and
        regime maps; default the inputs only
    """
    initial = sp.initial_states()
    init_params: dict[str, tuple[str, ...]] = {}
    for name, state in sp.initial_parameters.items():
        states = [state]
        if state == "cabin_air_temp_degC":
            # as SimDayProblem._split: a state reset from a measurement (the lagged
            # sensor with --sensor-lag) starts at its first reading, not with the air
            states += [x for x in list(sp.soaked_states) + list(SOAKED_WITH_AIR)
                       if x not in sp.reset_states
                       or sp._first.get(sp.reset_states[x]) is None]
        init_params[name] = tuple(dict.fromkeys(states))
    start_hour = None
    if sp.time_utc is not None and len(sp.time_utc):
        t0 = pd.Timestamp(sp.time_utc[0])
        if timezone:
            t0 = t0.tz_convert(timezone)
        start_hour = t0.hour + t0.minute / 60.0 + t0.second / 3600.0
    inputs = pd.DataFrame(sp.inputs)
    return VehicleDayProblem(
        sp.day_id, inputs, sp.measured,
        model=VehicleModel(effects=sp.effects, control="prescribed"),
        output_names=sp.output_names, dt_s=sp.dt_s, n_sub=sp.n_sub, initial=initial,
        channels=_with_logged(inputs, logged), start_hour=start_hour,
        initial_parameters=init_params, base_parameters=sp.base_parameters,
        data_hash=sp.data_hash)


def from_powertrain_problem(pp, effects: Sequence[str] | None = None, *,
                            start_hour: float | None = None,
                            logged: pd.DataFrame | None = None) -> VehicleDayProblem:
    """A coolant or catalyst lake day (:class:`~thermid.ident.coolant.PowertrainDayProblem`)
    as a :class:`VehicleDayProblem`: same inputs, measurement, step and sub-steps; the
    per-day initial state (``T_cool0`` / ``T_cat0`` [degC]) sets the output node, the
    other states start at the model default (ambient), as in the powertrain problem.

    Parameters
    ----------
    pp : the powertrain day problem
    effects : effects of the model (default the problem's)
    start_hour : local clock time of the first sample [h], for segment labels
    logged : every other logged channel on the problem's rows, for cross-correlations
        and regime maps; default the inputs only
    """
    out = pp.output_names[0]
    initial = {k: float(v) for k, v in pp.initial.items()}
    g = pp.initial_guess(pp.state_parameter)
    if g is not None:
        initial[out] = float(g)
    inputs = pd.DataFrame(pp.inputs)
    return VehicleDayProblem(
        pp.day_id, inputs, pp.measured,
        model=VehicleModel(effects=tuple(effects or pp.effects), control="prescribed"),
        output_names=pp.output_names, dt_s=pp.dt_s, n_sub=pp.n_sub, initial=initial,
        channels=_with_logged(inputs, logged), start_hour=start_hour,
        initial_parameters={pp.state_parameter: (out,)},
        base_parameters=pp.base_parameters, data_hash=pp.data_hash,
        output_tau_s=float(getattr(pp, "sensor_tau_s", 0.0)))


FIT_KINDS: tuple[str, ...] = ("cabin", "coolant", "catalyst")
"""Fit results :func:`fit_days` can rebuild."""


def fit_kind(fit: FitResult) -> str:
    """``"cabin"``, ``"coolant"`` or ``"catalyst"``: the cabin settings or model name mark a
    cabin fit; otherwise ``model_structure["nodes"]`` (``["coolant"]`` from ``thermid fit
    coolant``, ``["catalyst"]`` from ``thermid fit catalyst``); a result with neither is
    read as a cabin fit."""
    ms = fit.model_structure or {}
    if "cabin" in (fit.settings or {}) or ms.get("model") == "cabin_3node":
        return "cabin"
    nodes = list(ms.get("nodes") or [])
    if nodes == ["coolant"]:
        return "coolant"
    if nodes == ["catalyst"]:
        return "catalyst"
    return "cabin"


def fit_template(fit: FitResult) -> ParameterSet:
    """The fitter's parameter set of a fit result: the shared parameters (values, bounds,
    ``vary``) and one entry per per-day parameter (``per_day=True``)."""
    per_day: dict[str, Any] = {}
    for ps in fit.per_day_parameters.values():
        for p in ps.items_:
            per_day.setdefault(p.name, p)
    return ParameterSet(tuple(fit.parameters.items_) + tuple(per_day.values()))


def fit_effects(fit: FitResult) -> tuple[str, ...]:
    """Effects switched on in a fit: ``model_structure["effects"]``, else the cabin
    settings' ``effects``, else the default of the fit's kind (cabin: the thesis cabin;
    coolant: Eq. (3.13); catalyst: Eq. (3.21))."""
    eff = fit.model_structure.get("effects") or fit.settings.get("cabin", {}).get("effects")
    if eff:
        return tuple(eff)
    kind = fit_kind(fit)
    if kind == "coolant":
        return tuple(COOLANT_EFFECTS)
    if kind == "catalyst":
        return tuple(CATALYST_EFFECTS)
    return tuple(CABIN_EFFECTS_DEFAULT)


def load_fit(path: str | Path, vehicle: str | None = None) -> FitResult:
    """Read a fit result JSON, with an error that names the file.

    Parameters
    ----------
    path : the JSON written by ``thermid fit cabin`` or ``thermid extend`` (one result),
        or by ``thermid fit coolant|catalyst`` (one result per vehicle,
        :mod:`thermid.ident.vehicle_fits`)
    vehicle : for a per-vehicle file, the vehicle whose result is read; default the
        first vehicle in sorted order (the pooled ``"fleet"`` result if the fit was pooled)

    Raises
    ------
    ConfigError
        The file is missing or unreadable, or ``vehicle`` is not in a per-vehicle file
        (the vehicles it holds are named).
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such fit result; run 'thermid fit cabin --out {p}' first")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        if d.get("kind") == VEHICLE_FITS:
            results = d.get("vehicles") or {}
            if not results:
                raise ConfigError(f"{p}: a per-vehicle fit file with no vehicle in it")
            name = vehicle if vehicle is not None else sorted(results)[0]
            if name not in results:
                raise ConfigError(f"{p}: no fit of vehicle {name!r}; the file holds "
                                  f"{', '.join(sorted(results))}")
            return FitResult.from_dict(results[name])
        if vehicle is not None:
            vs = sorted({str(day.get("id", "")).split("/", 1)[0] for day in d.get("days") or []})
            if vehicle not in vs:
                raise ConfigError(f"{p}: a single fit of vehicle(s) {', '.join(vs) or '?'}, "
                                  f"not of {vehicle!r}")
        return FitResult.from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{p}: not a readable fit result ({exc})") from exc


@dataclass
class FitDays:
    """A fit and its days ready for :func:`~thermid.ident.diagnose.rank.diagnose`.

    Attributes
    ----------
    fit : the fit result
    template : :func:`fit_template` of it
    values : fitted values by result name (per-day as ``"name@day"``) [their units]
    problems : one :class:`VehicleDayProblem` per day, in the order asked for
    effects : effects switched on
    scenarios : day_id -> manifest scenario
    kind : :func:`fit_kind` of the fit
    """

    fit: FitResult
    template: ParameterSet
    values: dict[str, float]
    problems: list[VehicleDayProblem]
    effects: tuple[str, ...]
    scenarios: dict[str, str]
    kind: str = "cabin"


def _keys(days: str | Sequence[str] | None, fit: FitResult) -> list[tuple[str, str]]:
    keys = parse_days(days)
    if keys is None:
        ids = [str(d["id"]) for d in fit.days if "id" in d]
        if not ids:
            raise ConfigError("the fit result names no days; pass --days")
        keys = parse_days(ids)
    return list(keys or [])


def _start_hour(frame: pd.DataFrame, rep: Mapping[str, Any]) -> float | None:
    if "time_utc" not in frame.columns or not len(frame):
        return None
    t0 = pd.Timestamp(frame["time_utc"].iloc[0])
    tz = (rep.get("manifest", rep) or {}).get("timezone")
    if tz and t0.tzinfo is not None:
        t0 = t0.tz_convert(tz)
    return t0.hour + t0.minute / 60.0 + t0.second / 3600.0


def _powertrain_days(lake: str | Path, res: FitResult, keys: Sequence[tuple[str, str]],
                     kind: str, effects: tuple[str, ...]
                     ) -> tuple[list[VehicleDayProblem], dict[str, str]]:
    """Coolant days or catalyst cool-down segments of ``keys`` (test days may carry a
    ``#off<k>`` segment suffix)."""
    probs, scen = [], {}
    for v, t in keys:
        test_day, _, seg = t.partition("#")
        frame, rep = load_day(lake, v, test_day)
        frame = frame.reset_index(drop=True)
        day_id = f"{v}/{test_day}"
        if kind == "coolant":
            pps = [coolant_problem(day_id, frame, data_hash=day_hash(rep))]
        else:
            min_len = float(res.settings.get("min_cooldown_s", 300.0))
            tau = float(res.settings.get("sensor_tau_s", CATALYST_SENSOR_TAU_S))
            pps = cooldown_problems(day_id, frame, min_len_s=min_len, data_hash=day_hash(rep),
                                    sensor_tau_s=tau)
            if seg:
                pps = [p for p in pps if p.day_id == f"{day_id}#{seg}"]
            if not pps:
                raise FitError(f"{day_id}: no engine-off catalyst cool-down segment"
                               + (f" {seg!r}" if seg else "") + " in the lake day")
        # clock labels for whole days; a segment's own clock is not kept by the problem
        h0 = _start_hour(frame, rep) if kind == "coolant" else None
        numeric = frame[[c for c in frame.columns if c not in ("time_s", "time_utc")
                         and pd.api.types.is_numeric_dtype(frame[c])
                         and c not in pps[0].output_names]].astype(float)
        for pp in pps:
            rows = pp.source_rows if pp.source_rows is not None else slice(0, len(frame))
            vp = from_powertrain_problem(pp, effects, start_hour=h0, logged=numeric.iloc[rows])
            probs.append(vp)
            scen[vp.day_id] = report_scenario(rep)
    return probs, scen


def _simulated_residuals(problems: Sequence[VehicleDayProblem], values: Mapping[str, float],
                         template: ParameterSet) -> dict[str, np.ndarray]:
    """day_id -> (T, n_out) predicted - measured [channel units] of the fitted values, for
    results stored without their series (the per-vehicle files of ``thermid fit coolant``)."""
    return {p.day_id: np.asarray(p.simulate(param_arrays(values, template, p.day_id)))[0] - p.measured
            for p in problems}


def fit_days(lake: str | Path, fit: FitResult | str | Path,
             days: str | Sequence[str] | None = None, vehicle: str | None = None) -> FitDays:
    """Rebuild the lake days of a cabin, coolant or catalyst fit with its structure and
    parameter values (see the module docstring).

    Parameters
    ----------
    lake : lake root
    fit : a :class:`FitResult` or the path of its JSON
    days : ``"<vehicle>/<test_day>"`` list or comma-separated string; default the days
        the fit result lists
    vehicle : which vehicle's result of a per-vehicle fit file (see :func:`load_fit`)

    Raises
    ------
    FitError : a day is not in the lake (every missing day is named), or a catalyst day
        has no cool-down segment
    """
    res = fit if isinstance(fit, FitResult) else load_fit(fit, vehicle)
    load_fit_effect_files(res.settings, "the fit" if isinstance(fit, FitResult) else str(fit))
    kind = fit_kind(res)
    keys = _keys(days, res)
    have = {(k.vehicle, k.test_day) for k in list_days(lake)}
    missing = [f"{v}/{t}" for v, t in keys if (v, t.partition("#")[0]) not in have]
    if missing:
        raise FitError(f"days not in the lake {lake}: {', '.join(missing)} "
                       "(ingest them, or pass --days)")
    effects = fit_effects(res)
    template = fit_template(res)
    values = dict(res.values())
    if kind in ("coolant", "catalyst"):
        probs, scen = _powertrain_days(lake, res, keys, kind, effects)
        vals = values_for(values, template, probs)
        if not res.residuals:
            res = replace(res, residuals=_simulated_residuals(probs, vals, template))
        return FitDays(res, template, vals, probs, effects, scen, kind)
    cab = dict(res.settings.get("cabin", {}))
    fitter = ThermalMassFitter(
        step_s=float(cab.get("step_s", res.model_structure.get("step_s", 10.0))),
        n_sub=cab.get("n_sub"), effects=effects,
        vary_initial_states=bool(cab.get("vary_initial_states", False)),
        blower=blower_from_settings(cab), **supply_air_settings(cab),
        outdoor_sky_temp=str(cab.get("outdoor_sky_temp", "swinbank")))
    probs, scen = [], {}
    for v, t in keys:
        frame, rep = load_day(lake, v, t)
        sc = report_scenario(rep)
        sky = day_sky_temp(fitter.outdoor_sky_temp, rep)
        sp = fitter.make_problem(frame, rep, day_id=f"{v}/{t}", data_hash=day_hash(rep),
                                 sky_temp=sky)
        tz = (rep.get("manifest", rep) or {}).get("timezone")
        vp = from_sim_problem(sp, timezone=tz, logged=grid_channels(
            frame, fitter.step_s, exclude=sp.output_names + CABIN_SENSOR_CHANNELS))
        probs.append(vp)
        scen[vp.day_id] = sc
    return FitDays(res, template, values_for(values, template, probs), probs, effects, scen,
                   kind)


def values_for(values: Mapping[str, float], template: ParameterSet,
               problems: Sequence[VehicleDayProblem]) -> dict[str, float]:
    """``values`` with every per-day parameter of every day filled (first measurement)."""
    out = dict(values)
    for prob in problems:
        for p in template.items_:
            key = f"{p.name}@{prob.day_id}"
            if p.per_day and key not in out:
                g = prob.initial_guess(p.name)
                out[key] = float(p.value if g is None else g)
    return out
