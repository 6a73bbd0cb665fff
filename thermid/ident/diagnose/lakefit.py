"""A fitted cabin model back on its lake days, as the problems the diagnosis works on.

:func:`fit_days` reads a fit result (``thermid fit cabin``), rebuilds the
:class:`~thermid.ident.sim_problem.SimDayProblem` of every lake day it names (or of the
days asked for) with the fit's settings - step, sub-steps, effects switched on, sky
model - and converts each to a
:class:`~thermid.ident.diagnose.vehicle_problem.VehicleDayProblem` (:func:`from_sim_problem`)
that can switch candidate effects on. Values and template are the fit's: shared
parameters with their ``vary`` flags, per-day initial states (``T_i0@<day>``); a day the
fit did not use starts from its first measurement.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.diagnose.vehicle_problem import VehicleDayProblem
from thermid.ident.results import FitResult
from thermid.ident.sim_problem import SimDayProblem
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.parameters import ParameterSet

SOAKED_WITH_AIR: tuple[str, ...] = ("cabin_sensor_temp_degC",)
"""States that start with the cabin air (the sensor sits in it)."""


def from_sim_problem(sp: SimDayProblem, *, timezone: str | None = None) -> VehicleDayProblem:
    """The same lake day as a :class:`VehicleDayProblem` (same inputs, measurements, step,
    sub-steps, initial states and effects).

    Parameters
    ----------
    sp : the lake day's fit problem
    timezone : IANA zone of the manifest, for the local clock labels of the segments
        (elapsed hours if ``None``)
    """
    from thermid.sim.model import VehicleModel

    _, init, _ = sp._split({})
    initial = {k: float(np.asarray(v).ravel()[0]) for k, v in init.items()}
    init_params: dict[str, tuple[str, ...]] = {}
    for name, state in sp.initial_parameters.items():
        states = [state]
        if state == "cabin_air_temp_degC":
            states += list(sp.soaked_states) + list(SOAKED_WITH_AIR)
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
        channels=inputs, start_hour=start_hour, initial_parameters=init_params,
        base_parameters=sp.base_parameters, data_hash=sp.data_hash)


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
    settings' ``effects``, else the cabin default."""
    eff = fit.model_structure.get("effects") or fit.settings.get("cabin", {}).get("effects")
    return tuple(eff) if eff else tuple(CABIN_EFFECTS_DEFAULT)


def load_fit(path: str | Path) -> FitResult:
    """Read a fit result JSON, with an error that names the file.

    Parameters
    ----------
    path : the JSON written by ``thermid fit cabin`` or ``thermid extend``
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such fit result; run 'thermid fit cabin --out {p}' first")
    try:
        return FitResult.from_json(p)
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
    """

    fit: FitResult
    template: ParameterSet
    values: dict[str, float]
    problems: list[VehicleDayProblem]
    effects: tuple[str, ...]
    scenarios: dict[str, str]


def _keys(days: str | Sequence[str] | None, fit: FitResult) -> list[tuple[str, str]]:
    from thermid.ident.cabin import _parse_days

    keys = _parse_days(days)
    if keys is None:
        ids = [str(d["id"]) for d in fit.days if "id" in d]
        if not ids:
            raise ConfigError("the fit result names no days; pass --days")
        keys = _parse_days(ids)
    return list(keys or [])


def fit_days(lake: str | Path, fit: FitResult | str | Path,
             days: str | Sequence[str] | None = None) -> FitDays:
    """Rebuild the lake days of a cabin fit with its structure and parameter values.

    Parameters
    ----------
    lake : lake root
    fit : a :class:`FitResult` or the path of its JSON
    days : ``"<vehicle>/<test_day>"`` list or comma-separated string; default the days
        the fit result lists

    Raises
    ------
    FitError : a day is not in the lake (every missing day is named)
    """
    from thermid.ident.cabin import (
        ThermalMassFitter,
        _scenario,
        day_hash,
        is_indoors,
        load_day,
    )
    from thermid.pipelines.lake import list_days

    res = fit if isinstance(fit, FitResult) else load_fit(fit)
    keys = _keys(days, res)
    have = {(k.vehicle, k.test_day) for k in list_days(lake)}
    missing = [f"{v}/{t}" for v, t in keys if (v, t) not in have]
    if missing:
        raise FitError(f"days not in the lake {lake}: {', '.join(missing)} "
                       "(ingest them, or pass --days)")
    cab = dict(res.settings.get("cabin", {}))
    effects = fit_effects(res)
    fitter = ThermalMassFitter(
        step_s=float(cab.get("step_s", res.model_structure.get("step_s", 10.0))),
        n_sub=cab.get("n_sub"), effects=effects,
        vary_initial_states=bool(cab.get("vary_initial_states", False)))
    template = fit_template(res)
    values = dict(res.values())
    probs, scen = [], {}
    for v, t in keys:
        frame, rep = load_day(lake, v, t)
        sc = _scenario(rep)
        sky = "ambient" if is_indoors(rep) else "swinbank"
        sp = fitter.make_problem(frame, rep, day_id=f"{v}/{t}", data_hash=day_hash(rep),
                                 sky_temp=sky)
        tz = (rep.get("manifest", rep) or {}).get("timezone")
        vp = from_sim_problem(sp, timezone=tz)
        for p in template.items_:
            key = f"{p.name}@{vp.day_id}"
            if p.per_day and key not in values:
                g = vp.initial_guess(p.name)
                values[key] = float(p.value if g is None else g)
        probs.append(vp)
        scen[vp.day_id] = sc
    return FitDays(res, template, values, probs, effects, scen)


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
