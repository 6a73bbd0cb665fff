"""Per-vehicle fits of the powertrain models: day split, pooled metrics, one JSON.

The coolant (Eq. (3.13)), catalyst (Eqs. (3.21)-(3.22)) and heater-rule (§3.4) fits run
on each vehicle separately: a fleet's vehicles differ by a few percent in their heat
capacities and fuel-heat fraction, more than the thesis's error targets allow, so a fit
on one vehicle does not predict another. Each vehicle is fitted on its own days and
validated on its own held-out days (other conditions of the same vehicle).

Day split (:func:`split_days`)
------------------------------
Per vehicle, the days are sorted by test day (date first). Held out are

* the test days named in ``holdout_days`` (``"<test_day>"`` for every vehicle that has
  it, or ``"<vehicle>/<test_day>"``), else
* the last ``holdout`` days whose scenario is one of ``holdout_scenarios`` (the
  validation tests: the cold drives for the coolant and heater, the catalyst days for
  the catalyst), always leaving at least one day to fit.

``pooled=True`` puts every vehicle into one group ``"fleet"`` (one parameter set for the
fleet, the behaviour before per-vehicle fits).

JSON layout (``kind = "thermid.vehicle_fits"``, :func:`vehicle_fits_dict`)::

    {
      "schema_version": 1, "kind": "thermid.vehicle_fits", "model": "coolant",
      "reference": "Eq. (3.13), §4.4", "code_version": "...",
      "split": {"rule": "...", "vehicles": {"V01": {"fit": [...], "heldout": [...]}}},
      "vehicles": {"V01": <that vehicle's result, e.g. a thermid.fit_result without series>},
      "metrics": {"fit": {day: {channel: {...}}}, "heldout": {day: {...}},
                  "heldout_by_vehicle": {"V01": {channel: {"mae", "rmse", "n", "days"}}},
                  "heldout_pooled": {channel: {"mae", "rmse", "n", "days"}},
                  "heldout_baselines": {day: {channel: {hold_first_mae, setpoint_mae, skill, ...}}},
                  "heldout_baselines_by_vehicle": {"V01": {channel: <pooled baselines>}},
                  "heldout_baselines_pooled": {channel: <pooled baselines>}},
      "series": {day: {"time_s", "output_names", "predicted", "residual"}},  # fit + held-out
      "skipped": {"E01": "why it could not be fitted"}  # only when a vehicle was skipped
    }

A vehicle whose fit raises :class:`~thermid.errors.FitError` (e.g. a car without an engine
in the heater-rule fit) is left out with its reason under ``skipped``; the others are
fitted as if it were not there. If no vehicle can be fitted, the error names each reason.

The baselines (:mod:`thermid.ident.baselines`: the first measured value held, the
set-point) are those each family's ``validate`` scores beside its held-out metrics
(``FitResult.heldout_baselines``), pooled per vehicle and over the fleet
(:func:`~thermid.ident.baselines.pooled_baselines`); the heater rules have none.

Day ids are ``"<vehicle>/<test_day>"`` (segments ``"...#off<k>"``) everywhere, so the
merged ``metrics`` and ``series`` keep every vehicle's days apart.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter, clone
from thermid.ident.baselines import baseline_text, pooled_baselines
from thermid.ident.days import Day, lake_days, parse_days, read_days
from thermid.ident.results import SCHEMA_VERSION, code_version, to_jsonable

KIND = "thermid.vehicle_fits"
FLEET = "fleet"
"""Group name of a pooled fit (every vehicle together)."""


@dataclass
class VehicleSplit:
    """Fit and held-out day ids of one vehicle (or of the pooled fleet).

    Attributes
    ----------
    group : vehicle id, or ``"fleet"`` for a pooled fit
    fit : day ids fitted, ``"<vehicle>/<test_day>"``
    heldout : day ids held out
    """

    group: str
    fit: list[str] = field(default_factory=list)
    heldout: list[str] = field(default_factory=list)


def split_rule(holdout: int, holdout_scenarios: Sequence[str], holdout_days: Sequence[str],
               pooled: bool) -> str:
    """One sentence saying how the days were split (stored in the JSON and printed)."""
    who = "all vehicles pooled into one fit" if pooled else "each vehicle fitted on its own days"
    if holdout_days:
        return f"{who}; held out: the test days {', '.join(holdout_days)}"
    return (f"{who}; held out per {'fleet' if pooled else 'vehicle'}: the last {holdout} "
            f"day(s) in test-day order of scenario {'/'.join(holdout_scenarios)}")


def split_days(
    days: Sequence[str],
    scenarios: Mapping[str, str],
    *,
    holdout: int = 1,
    holdout_scenarios: Sequence[str] = (),
    holdout_days: Sequence[str] = (),
    vehicles: Sequence[str] | None = None,
    pooled: bool = False,
) -> list[VehicleSplit]:
    """Split day ids into per-vehicle fit and held-out days (rule in the module docstring).

    Parameters
    ----------
    days : ``"<vehicle>/<test_day>"`` ids
    scenarios : day id -> manifest scenario
    holdout : held-out days per vehicle (default rule) [-]
    holdout_scenarios : scenarios the default rule holds out from (empty: any)
    holdout_days : explicit held-out test days (``"<test_day>"`` or ``"<vehicle>/<test_day>"``)
    vehicles : keep only these vehicles (``None``: every vehicle of ``days``)
    pooled : one group ``"fleet"`` with every vehicle

    Returns
    -------
    list of :class:`VehicleSplit`, sorted by group

    Raises
    ------
    ConfigError
        A vehicle asked for has no day, an explicit held-out day is not among the days,
        or a vehicle would have no day left to fit.
    """
    ids = sorted(dict.fromkeys(days), key=lambda d: (d.split("/", 1)[0], d.split("/", 1)[-1]))
    if vehicles is not None:
        want = list(dict.fromkeys(vehicles))
        have = {d.split("/", 1)[0] for d in ids}
        missing = [v for v in want if v not in have]
        if missing:
            raise ConfigError(f"vehicle(s) {missing} have no day of this model in the selection; "
                              f"vehicles present: {sorted(have)}")
        ids = [d for d in ids if d.split("/", 1)[0] in want]
    groups: dict[str, list[str]] = {}
    for d in ids:
        groups.setdefault(FLEET if pooled else d.split("/", 1)[0], []).append(d)
    named = list(dict.fromkeys(h.strip() for h in holdout_days if h.strip()))
    if named:
        found = {h: False for h in named}
        for d in ids:
            for h in named:
                if d == h or d.split("/", 1)[-1] == h:
                    found[h] = True
        absent = [h for h, ok in found.items() if not ok]
        if absent:
            raise ConfigError(f"held-out day(s) {absent} are not among the selected days "
                              f"{ids}; write '<test_day>' or '<vehicle>/<test_day>'")
    out = []
    for g, gids in sorted(groups.items()):
        if named:
            held = [d for d in gids if d in named or d.split("/", 1)[-1] in named]
        else:
            cand = [d for d in gids if not holdout_scenarios or scenarios.get(d) in holdout_scenarios]
            n = min(max(int(holdout), 0), len(cand), max(len(gids) - 1, 0))
            held = cand[len(cand) - n:] if n else []
        fit = [d for d in gids if d not in held]
        if not fit:
            raise ConfigError(f"{g}: every selected day is held out ({held}); keep at least one to fit")
        out.append(VehicleSplit(g, fit, held))
    return out


def _pool(per_day: Mapping[str, Mapping[str, Mapping[str, float]]]) -> dict[str, dict[str, float]]:
    """Channel -> sample-weighted MAE and RMSE over days, with ``n`` and ``days``."""
    acc: dict[str, list[float]] = {}
    for chans in per_day.values():
        for ch, m in chans.items():
            n = m.get("n") if isinstance(m, Mapping) else None
            mae, rmse = (m.get("mae"), m.get("rmse")) if isinstance(m, Mapping) else (None, None)
            if not n or mae is None or not math.isfinite(float(mae)):
                continue
            a = acc.setdefault(ch, [0.0, 0.0, 0.0, 0.0])
            a[0] += float(mae) * n
            a[1] += (float(rmse) ** 2) * n if rmse is not None and math.isfinite(float(rmse)) else 0.0
            a[2] += n
            a[3] += 1
    return {ch: {"mae": a[0] / a[2], "rmse": math.sqrt(a[1] / a[2]), "n": int(a[2]), "days": int(a[3])}
            for ch, a in sorted(acc.items())}


def pooled_metrics(heldout: Mapping[str, Mapping[str, Mapping[str, float]]],
                   groups: Sequence[VehicleSplit]) -> tuple[dict, dict]:
    """(per-group pooled held-out metrics, fleet-pooled held-out metrics).

    Returns
    -------
    by_vehicle : group -> channel -> ``{mae, rmse [channel unit], n, days}``
    pooled : channel -> the same over every group's held-out days
    """
    by = {}
    for g in groups:
        by[g.group] = _pool({d: m for d, m in heldout.items() if d.split("#", 1)[0] in g.heldout})
    return by, _pool(heldout)


def vehicle_fits_dict(
    model: str,
    reference: str,
    groups: Sequence[VehicleSplit],
    results: Mapping[str, Mapping[str, Any]],
    *,
    rule: str,
    fit_metrics: Mapping[str, Any] | None = None,
    heldout_metrics: Mapping[str, Any] | None = None,
    series: Mapping[str, Mapping[str, Any]] | None = None,
    heldout_baselines: Mapping[str, Mapping[str, Mapping[str, Any]]] | None = None,
) -> dict[str, Any]:
    """The per-vehicle JSON (layout in the module docstring).

    Parameters
    ----------
    model : ``"coolant"``, ``"catalyst"`` or ``"heater"``
    reference : thesis equations/sections
    groups : the split
    results : group -> JSON-ready result of that vehicle's fit
    rule : :func:`split_rule` text
    fit_metrics, heldout_metrics : day -> channel -> metric dict, every group merged
    series : day -> ``{time_s, output_names, predicted, residual}``, fit and held-out days
    heldout_baselines : day -> channel -> naive baselines
        (:func:`~thermid.ident.baselines.baseline_metrics`), every group merged; the
        ``heldout_baselines*`` keys are written only when given
    """
    held = dict(heldout_metrics or {})
    by, pooled = pooled_metrics(held, groups)
    base = dict(heldout_baselines or {})
    extra = {}
    if base:
        chans = sorted({c for m in base.values() for c in m})
        extra = {"heldout_baselines": base,
                 "heldout_baselines_by_vehicle": {
                     g.group: {c: pooled_baselines({d: m for d, m in base.items()
                                                    if d.split("#", 1)[0] in g.heldout}, c)
                               for c in chans} for g in groups},
                 "heldout_baselines_pooled": {c: pooled_baselines(base, c) for c in chans}}
    return to_jsonable({
        "schema_version": SCHEMA_VERSION, "kind": KIND, "model": model, "reference": reference,
        "code_version": code_version(),
        "split": {"rule": rule, "vehicles": {g.group: {"fit": g.fit, "heldout": g.heldout}
                                             for g in groups}},
        "vehicles": {g.group: results[g.group] for g in groups},
        "metrics": {"fit": dict(fit_metrics or {}), "heldout": held,
                    "heldout_by_vehicle": by, "heldout_pooled": pooled, **extra},
        "series": dict(series or {}),
    })


def series_entry(time_s: np.ndarray, measured: np.ndarray, predicted: np.ndarray,
                 channel: str) -> dict[str, Any]:
    """One day's report series: ``residual = predicted - measured`` (NaN where missing)."""
    t = np.asarray(time_s, float)
    y = np.asarray(measured, float).reshape(-1)
    yh = np.asarray(predicted, float).reshape(-1)
    return {"time_s": t, "output_names": [channel], "predicted": yh[:, None], "residual": (yh - y)[:, None]}


def heldout_lines(d: Mapping[str, Any], channel: str, unit: str = "degC", key: str = "mae",
                  label: str = "MAE") -> list[str]:
    """Text lines: the held-out ``label`` of each vehicle and pooled over the fleet, each
    followed by the naive baselines of the same samples (``MAE: model 0.39 degC |
    hold-first 12 | set-point none | skill x31``, :func:`~thermid.ident.baselines.baseline_text`)
    when the document has them for ``channel``."""
    m = d.get("metrics") or {}
    by_b = m.get("heldout_baselines_by_vehicle") or {}

    def baselines(b: Mapping[str, Any] | None) -> list[str]:
        return [f"        MAE: {baseline_text(b, unit)}"] if b and b.get("n") else []

    out = [f"[[Held-out {label}, {channel}]] ({(d.get('split') or {}).get('rule', '')})"]
    for g, chans in sorted((m.get("heldout_by_vehicle") or {}).items()):
        x = chans.get(channel)
        held = ((d.get("split") or {}).get("vehicles") or {}).get(g, {}).get("heldout", [])
        if x:
            out.append(f"    {g}: {label} = {x[key]:.3f} {unit} over {x['days']} day(s) "
                       f"({', '.join(held)})")
            out += baselines((by_b.get(g) or {}).get(channel))
        else:
            out.append(f"    {g}: no held-out day")
    x = (m.get("heldout_pooled") or {}).get(channel)
    if x:
        out.append(f"    pooled: {label} = {x[key]:.3f} {unit} over {x['days']} day(s), "
                   f"sample-weighted")
        out += baselines((m.get("heldout_baselines_pooled") or {}).get(channel))
    return out


def read_vehicle_fits(path: str | Path) -> dict[str, Any]:
    """A per-vehicle JSON as a dict.

    Raises
    ------
    ConfigError
        The file is missing, not JSON or not a ``thermid.vehicle_fits`` file.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: not found (write it with `thermid fit coolant ...` first)")
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from exc
    if d.get("kind") != KIND:
        raise ConfigError(f"{p}: kind {d.get('kind')!r}, expected {KIND!r} (a per-vehicle fit)")
    return d


def vehicle_values(d: Mapping[str, Any], group: str) -> dict[str, float] | None:
    """Shared parameter values [their units] of one vehicle of a per-vehicle JSON
    (``None`` if the vehicle is not in it; the pooled ``"fleet"`` group serves any)."""
    res = (d.get("vehicles") or {}).get(group) or (d.get("vehicles") or {}).get(FLEET)
    if not res:
        return None
    return {p["name"]: float(p["value"]) for p in res.get("parameters") or []
            if not p.get("per_day") and p.get("value") is not None}


# ----------------------------------------------------------------------------- the loop
def select_days(lake: str | Path, days: str | Sequence[str] | None,
                scenarios: Sequence[str]) -> dict[str, Day]:
    """day_id -> :class:`~thermid.ident.days.Day` of the named days (``"V01/d1,V01/d2"``),
    or of every lake day of ``scenarios``.

    Raises
    ------
    FitError
        if no day is selected (the message names the scenarios and the lake).
    """
    keys = parse_days(days)
    keys = keys if keys is not None else lake_days(lake, scenarios)
    if not keys:
        raise FitError(f"no day of scenarios {list(scenarios)} in {lake}; ingest some or pass --days")
    return read_days(lake, keys)


def lake_split(lake: str | Path, days: str | Sequence[str] | None, scenarios: Sequence[str], *,
               vehicles: Sequence[str] | None = None, pooled: bool = False, holdout: int = 1,
               holdout_days: Sequence[str] = (), holdout_scenarios: Sequence[str] = ()
               ) -> tuple[dict[str, Day], list[VehicleSplit], str]:
    """The selected lake days (:func:`select_days`), their per-vehicle split
    (:func:`split_days`) and the split's rule text (:func:`split_rule`).

    Parameters
    ----------
    lake : lake root
    days : named days, or ``None`` for every day of ``scenarios``
    scenarios : manifest scenarios of the model's days
    vehicles, pooled, holdout, holdout_days, holdout_scenarios : as :func:`split_days`
    """
    sel = select_days(lake, days, scenarios)
    named = [h.strip() for h in holdout_days if h.strip()]
    groups = split_days(list(sel), {d: day.scenario for d, day in sel.items()}, holdout=holdout,
                        holdout_scenarios=holdout_scenarios, holdout_days=named,
                        vehicles=vehicles, pooled=pooled)
    return sel, groups, split_rule(holdout, holdout_scenarios, named, pooled)


@dataclass
class VehicleFits:
    """Outcome of :func:`fit_per_vehicle`.

    Attributes
    ----------
    document : the ``thermid.vehicle_fits`` JSON-ready dict (module docstring)
    fitters : group -> its fitted fitter
    texts : group -> its text report (``"==== <group>: fit on ..."`` and the report)
    """

    document: dict[str, Any]
    fitters: dict[str, Fitter]
    texts: dict[str, str]


def fit_per_vehicle(
    fitter: Fitter,
    days: Mapping[str, Day],
    groups: Sequence[VehicleSplit],
    *,
    model: str,
    reference: str,
    rule: str,
    channel: str,
    configure: Callable[[Fitter, VehicleSplit], Fitter] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> VehicleFits:
    """Split -> fit -> validate -> series for every vehicle, one JSON for the fleet.

    For each group a clone of ``fitter`` (:func:`thermid.ident.base.clone`; passed
    through ``configure(fitter, group)`` if given, e.g. to set that vehicle's coolant
    parameters) is fitted on the group's fit days and validated on its held-out days
    (fit warnings are silenced here: they are in each result and its report). The
    results (:meth:`Fitter.result_dict`), fit and held-out metrics and the series of the
    fit days (``result_.predictions``) and held-out days (``result_.heldout_series``) go
    into one :func:`vehicle_fits_dict`.

    Parameters
    ----------
    fitter : unfitted template fitter
    days : day_id -> day, holding every day of ``groups``
    groups : the split (:func:`split_days`)
    model : ``"coolant"``, ``"catalyst"`` or ``"heater"``
    reference : thesis equations/sections
    rule : :func:`split_rule` text
    channel : the series' channel (``"coolant_temp_degC"``, ...)
    configure : per-group settings hook
    progress : called as ``progress(done, total)`` with ``done = 0`` first and after
        each group's fit and validation (``total`` = number of groups), e.g. to draw a
        progress bar
    """
    results: dict[str, Any] = {}
    fit_m: dict[str, Any] = {}
    held_m: dict[str, Any] = {}
    series: dict[str, Any] = {}
    base: dict[str, Any] = {}
    fitters: dict[str, Fitter] = {}
    texts: dict[str, str] = {}
    if progress is not None:
        progress(0, len(groups))
    skipped: dict[str, str] = {}
    for i, g in enumerate(groups, 1):
        f = clone(fitter)
        if configure is not None:
            f = configure(f, g)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # they are in the report and the JSON
                f.fit([days[d] for d in g.fit])
                if g.heldout:
                    f.validate([days[d] for d in g.heldout])
        except FitError as exc:  # one vehicle that cannot be fitted does not stop the others
            if len(groups) == 1:
                raise
            skipped[g.group] = str(exc)
            texts[g.group] = f"==== {g.group}: not fitted: {exc}"
            if progress is not None:
                progress(i, len(groups))
            continue
        res = f.result_
        results[g.group] = f.result_dict()
        fit_m.update(res.metrics)
        held_m.update(res.heldout_metrics)
        base.update(res.heldout_baselines)
        for d in res.predictions:
            series[d] = series_entry(res.time_s[d], res.predictions[d] - res.residuals[d],
                                     res.predictions[d], channel)
        for d, s in res.heldout_series.items():
            series[d] = series_entry(s["time_s"], s["measured"], s["predicted"], channel)
        fitters[g.group] = f
        texts[g.group] = f"==== {g.group}: fit on {', '.join(g.fit)}\n{f.report()}"
        if progress is not None:
            progress(i, len(groups))
    if len(skipped) == len(groups):
        raise FitError("no vehicle could be fitted: " + "; ".join(f"{k}: {v}" for k, v in skipped.items()))
    kept = [g for g in groups if g.group not in skipped]
    doc = vehicle_fits_dict(model, reference, kept, results, rule=rule, fit_metrics=fit_m,
                            heldout_metrics=held_m, series=series, heldout_baselines=base)
    if skipped:
        doc["skipped"] = dict(sorted(skipped.items()))
    return VehicleFits(doc, fitters, texts)


__all__ = ["FLEET", "KIND", "VehicleFits", "VehicleSplit", "fit_per_vehicle", "heldout_lines",
           "lake_split", "pooled_metrics", "read_vehicle_fits", "select_days", "series_entry",
           "split_days", "split_rule", "vehicle_fits_dict", "vehicle_values"]
