"""A fitted model back on its lake days, as the replays the diagnosis works on.

:func:`fit_days` reads a fit result and rebuilds every lake day it names (or the days
asked for) as the fit itself replayed it: the day's
:class:`~thermid.ident.days.DayProblem` (same builder as the fit) replayed by a
:class:`~thermid.ident.replay.DayReplay` with the fit's structure, which can switch
candidate effects on (``with_model``). Three kinds of fit (:func:`fit_kind`):

``cabin`` (``thermid fit cabin``, ``thermid extend``)
    :func:`~thermid.ident.days.cabin_day` and the replay of
    :meth:`~thermid.ident.cabin.ThermalMassFitter.replay` with the fit's step,
    sub-steps, effects, sky model and supply-air source (``supply_air``: the measured
    supply air, or the nominal heater core at capacity with the input
    ``core_heat_nominal_W`` of the ``heater_core_fouling`` candidate,
    :func:`~thermid.ident.cabin.supply_air_settings`);
``coolant`` (``thermid fit coolant``, Eq. (3.13))
    :func:`~thermid.ident.days.coolant_day` (1 Hz, prescribed inputs of
    :func:`~thermid.ident.powertrain_inputs.prescribed_inputs`, with the blower curve the
    fit recorded for the day's vehicle, :func:`~thermid.ident.coolant.coolant_blower`)
    replayed by :func:`~thermid.ident.coolant.powertrain_replay`;
``catalyst`` (``thermid fit catalyst``, cool-down of Eq. (3.21))
    the engine-off segments of :func:`~thermid.ident.days.catalyst_cooldowns` with the
    fit's ``sensor_tau_s``; a fit lists them as ``"<vehicle>/<test_day>#off<k>"``, a day
    without ``#`` gives all its segments.

The k-step prediction of the diagnosis starts every window from the free run
(``k_step="free_run"`` of :class:`~thermid.ident.replay.DayReplay`).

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

from thermid.errors import ConfigError, FitError
from thermid.ident.cabin import (
    ThermalMassFitter,
    blower_from_settings,
    day_sky_temp,
    geometry_from_settings,
    supply_air_settings,
)
from thermid.ident.catalyst import CATALYST_EFFECTS, CATALYST_SENSOR_TAU_S
from thermid.ident.coolant import COOLANT_EFFECTS, coolant_blower, powertrain_replay
from thermid.ident.days import catalyst_cooldowns, coolant_day, parse_days, read_days
from thermid.ident.diagnose.params import param_arrays
from thermid.ident.provenance import load_fit_effect_files
from thermid.ident.replay import DayReplay
from thermid.ident.results import FitResult
from thermid.ident.vehicle_fits import KIND as VEHICLE_FITS
from thermid.pipelines.lake import list_days
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.parameters import ParameterSet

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
    problems : one :class:`~thermid.ident.replay.DayReplay` per day (or catalyst
        segment), in the order asked for
    effects : effects switched on
    scenarios : day_id -> manifest scenario
    kind : :func:`fit_kind` of the fit
    """

    fit: FitResult
    template: ParameterSet
    values: dict[str, float]
    problems: list[DayReplay]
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


def _powertrain_days(lake: str | Path, res: FitResult, keys: Sequence[tuple[str, str]],
                     kind: str, effects: tuple[str, ...]) -> tuple[list[DayReplay], dict[str, str]]:
    """Coolant days or catalyst cool-down segments of ``keys`` (test days may carry a
    ``#off<k>`` segment suffix), replayed with the fit's effects."""
    probs, scen = [], {}
    for v, t in keys:
        test_day, _, seg = t.partition("#")
        day = read_days(lake, [(v, test_day)])[f"{v}/{test_day}"]
        if kind == "coolant":
            dps = [coolant_day(day, blower=coolant_blower(res.settings, v))]
            tau = 0.0
        else:
            min_len = float(res.settings.get("min_cooldown_s", 300.0))
            tau = float(res.settings.get("sensor_tau_s", CATALYST_SENSOR_TAU_S))
            dps = catalyst_cooldowns(day, min_len_s=min_len)
            if seg:
                dps = [p for p in dps if p.day_id == f"{day.day_id}#{seg}"]
            if not dps:
                raise FitError(f"{day.day_id}: no engine-off catalyst cool-down segment"
                               + (f" {seg!r}" if seg else "") + " in the lake day")
        for dp in dps:
            probs.append(powertrain_replay(dp, effects, sensor_tau_s=tau, k_step="free_run"))
            scen[dp.day_id] = day.scenario
    return probs, scen


def _simulated_residuals(problems: Sequence[DayReplay], values: Mapping[str, float],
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
        blower=blower_from_settings(cab), geometry=geometry_from_settings(cab),
        **supply_air_settings(cab),
        outdoor_sky_temp=str(cab.get("outdoor_sky_temp", "swinbank")))
    days = read_days(lake, keys)
    probs = []
    for day in days.values():
        sky = day_sky_temp(fitter.outdoor_sky_temp, {"manifest": day.manifest})
        dp = fitter.make_problem(day, sky_temp=sky)
        probs.append(fitter.replay(dp, k_step="free_run"))
    scen = {d.day_id: d.scenario for d in days.values()}
    return FitDays(res, template, values_for(values, template, probs), probs, effects, scen,
                   kind)


def values_for(values: Mapping[str, float], template: ParameterSet,
               problems: Sequence[DayReplay]) -> dict[str, float]:
    """``values`` with every per-day parameter of every day filled (first measurement)."""
    out = dict(values)
    for prob in problems:
        for p in template.items_:
            key = f"{p.name}@{prob.day_id}"
            if p.per_day and key not in out:
                g = prob.initial_guess(p.name)
                out[key] = float(p.value if g is None else g)
    return out
