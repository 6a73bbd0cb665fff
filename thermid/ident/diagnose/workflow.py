"""A fit file and a lake in, a diagnosis or an extension out: the bodies of
``thermid diagnose`` and ``thermid extend``, callable from Python.

:func:`diagnose_fit` replays the fit's days (:func:`~thermid.ident.diagnose.lakefit.fit_days`),
ranks the candidate effects three ways (:func:`~thermid.ident.diagnose.rank.diagnose`) and
localises the error (worst segments, regime map, cross-correlations, residual whiteness,
:mod:`~thermid.ident.diagnose.localise`). :func:`extend_fit` adds one effect, refits and
returns the new fit result with its structure and settings recorded.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from thermid.errors import ConfigError, EffectError, FitError, LakeError
from thermid.ident.cabin import NOT_CABIN_SCENARIOS, geometry_from_settings
from thermid.ident.days import lake_days, parse_days
from thermid.ident.diagnose.explain import write_effect_file
from thermid.ident.diagnose.explain_fit import (
    DiagnosisExplanation,
    explain_diagnosis,
    joint_verdict,
)
from thermid.ident.diagnose.extend import Extension, extend, resolve_candidate
from thermid.ident.diagnose.lakefit import FitDays, fit_days
from thermid.ident.diagnose.localise import (
    Segment,
    Whiteness,
    acf_with_bounds,
    cross_correlations,
    rank_segments,
    regime_error_map,
    segments_by_regime,
    worst_segments,
)
from thermid.ident.diagnose.params import param_arrays
from thermid.ident.diagnose.rank import Diagnosis, diagnose
from thermid.ident.provenance import EFFECT_FILES, effect_file_records
from thermid.ident.results import (
    DIAGNOSIS_EXPLANATION,
    DIAGNOSIS_HEAT_FLOW_SERIES,
    DIAGNOSIS_KIND,
    FitResult,
    to_jsonable,
)
from thermid.ident.vehicle_fits import KIND as VEHICLE_FITS


def load_effect_files(files: Sequence[str | Path] | None) -> None:
    """Register the effects of the users' effect files (each imported once)."""
    for f in files or ():
        resolve_candidate(effect_file=f)


@dataclass(frozen=True)
class FitDiagnosis:
    """A fit's diagnosis on its lake days (:func:`diagnose_fit`).

    Attributes
    ----------
    fit_days : the replayed fit and its days
    diagnosis : the three-way ranking of the candidate effects
    residuals : day id -> residual array (samples x outputs) [output units]
    segments : the worst segments (:func:`~.localise.worst_segments`)
    regimes : error by operating regime (:func:`~.localise.regime_error_map`)
    cross_correlations : residual cross-correlation with each input
    whiteness : ACF of the pooled first-output residual with its white-noise bounds
    explained : view (b)'s unknown heat flow explained by the logged channels
    verdict : library candidates and data-driven drivers ranked together
        (:func:`~.explain_fit.joint_verdict`)
    """

    fit_days: FitDays
    diagnosis: Diagnosis
    residuals: dict[str, np.ndarray]
    segments: list
    regimes: dict
    cross_correlations: dict
    whiteness: Whiteness
    explained: DiagnosisExplanation
    verdict: dict
    everywhere: dict

    def write_effect(self, path: str | Path) -> Path | None:
        """Write the proposed plug-in effect file (checked to load and to give the
        proposal's heat flow on the days); ``None`` (nothing written) without a proposal."""
        ex = self.explained
        if ex.proposal is None:
            return None
        return write_effect_file(ex.proposal, path, channels=ex.channels,
                                 node_temp_degC=ex.node_temp_degC)

    def to_dict(self, fit: str | Path, vehicle: str | None = None) -> dict[str, Any]:
        """JSON-ready document (``kind = thermid.diagnosis``; deterministic: no timestamps).

        Parameters
        ----------
        fit : the fit file, recorded as given
        vehicle : the vehicle of a per-vehicle fit file, recorded as given
        """
        fd = self.fit_days
        doc = {"schema_version": 1, "kind": DIAGNOSIS_KIND, "fit": str(fit),
               "vehicle": vehicle,
               "days": [{"id": p.day_id, "hash": p.data_hash,
                         "scenario": fd.scenarios.get(p.day_id, "")} for p in fd.problems],
               "model_kind": fd.kind, "effects": list(fd.effects), **self.diagnosis.to_dict(),
               "everywhere": self.everywhere,
               "localise": {"worst_segments": [s.to_dict() for s in self.segments],
                            "regimes": self.regimes,
                            "cross_correlations": self.cross_correlations,
                            "whiteness": self.whiteness.to_dict()},
               "verdict": self.verdict,
               DIAGNOSIS_EXPLANATION: (None if self.explained.explanation is None
                                       else self.explained.explanation.to_dict()),
               "proposal": (None if self.explained.proposal is None
                            else self.explained.proposal.to_dict()),
               DIAGNOSIS_HEAT_FLOW_SERIES: self.explained.series}
        return to_jsonable(doc)

    def figures(self) -> dict[str, Any]:
        """The diagnosis figures by name: ``residuals``, ``regimes`` and, with candidates,
        ``ranking`` and (with disturbance fits) ``heat_flow`` (matplotlib figures)."""
        from thermid.ident.diagnose import figures as F  # deferred: matplotlib only to draw

        probs, dg = self.fit_days.problems, self.diagnosis
        figs = {"residuals": F.residual_figure(probs, self.residuals, self.segments),
                "regimes": F.regime_map_figure(self.regimes, channel=probs[0].output_names[0])}
        if dg.rows:
            figs["ranking"] = F.ranking_figure(dg)
            if dg.extras.get("disturbance_fits"):
                figs["heat_flow"] = F.heat_flow_figure(dg)
        return figs


def fit_vehicles(fit: str | Path) -> list[str | None]:
    """The vehicles of a per-vehicle fit file (sorted), ``[None]`` for a one-result file."""
    try:
        doc = json.loads(Path(fit).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return [None]
    if isinstance(doc, dict) and doc.get("kind") == VEHICLE_FITS:
        return sorted(doc.get("vehicles") or {}) or [None]
    return [None]


def heldout_day_ids(lake: str | Path, fd: FitDays, vehicle: str | None = None) -> list[str]:
    """Every lake day the fit was not made on that its model can run on: for a cabin
    fit every vehicle's days but the non-cabin scenarios (flow bench); for a
    per-vehicle fit (``vehicle`` given) that vehicle's days."""
    fit_ids = {p.day_id.partition("#")[0] for p in fd.problems}
    excl = NOT_CABIN_SCENARIOS if fd.kind == "cabin" else ()
    return [f"{v}/{t}" for v, t in lake_days(lake, None, exclude=excl)
            if f"{v}/{t}" not in fit_ids and (vehicle is None or v == vehicle)]


def replay_days(lake: str | Path, fit: FitResult, day_ids: Sequence[str]
                ) -> tuple[list, dict[str, np.ndarray], dict[str, str]]:
    """The fitted model run on other days with their measured inputs.

    Returns
    -------
    (problems, residuals, skipped)
        The day problems, day id -> (T, n_out) measured - predicted, and day id -> why a
        day could not be replayed (no measured output of the model, no segment, ...).
    """
    probs, resid, skipped = [], {}, {}
    for d in day_ids:
        try:
            fdd = fit_days(lake, fit, [d])
        except (FitError, ConfigError, EffectError, LakeError, KeyError, ValueError) as exc:
            skipped[d] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        for p in fdd.problems:
            pred = p.simulate(param_arrays(fdd.values, fdd.template, p.day_id))[0]
            resid[p.day_id] = p.measured - pred
            probs.append(p)
    return probs, resid, skipped


def model_segments(lake: str | Path, fd: FitDays, resid: dict[str, np.ndarray], *,
                   vehicle: str | None, heldout: str | Sequence[str] | None, window_s: float
                   ) -> tuple[list[Segment], dict]:
    """Every segment of one model's fit days and held-out days (``heldout``: ``"auto"``
    for :func:`heldout_day_ids`, a list, or ``None``), and what was looked at."""
    if heldout == "auto":
        ids = heldout_day_ids(lake, fd, vehicle)
    else:
        ids = [f"{v}/{t}" for v, t in (parse_days(heldout) or [])]
    hp, hres, skipped = replay_days(lake, fd.fit, ids)
    segs = (worst_segments(fd.problems, resid, window_s=window_s, top=0, model=fd.kind)
            + worst_segments(hp, hres, window_s=window_s, top=0, model=fd.kind,
                             heldout=[p.day_id for p in hp]))
    info = {"model": fd.kind, "vehicle": vehicle,
            "days": [{"id": p.day_id, "heldout": False} for p in fd.problems]
            + [{"id": p.day_id, "heldout": True} for p in hp],
            "skipped_days": skipped}
    return segs, info


def diagnose_fit(lake: str | Path, fit: str | Path, days: str | Sequence[str] | None = None,
                 vehicle: str | None = None, *, window_s: float = 1800.0,
                 effect_files: Sequence[str | Path] = (), top: int = 5,
                 heldout: str | Sequence[str] | None = "auto",
                 also: Sequence[str | Path] = ()) -> FitDiagnosis:
    """Localise the model error of ``fit`` on its lake days and rank the missing effects.

    Parameters
    ----------
    lake : lake root
    fit : fit result file (cabin, coolant or catalyst fit)
    days : ``"<vehicle>/<test_day>"`` list or comma-separated string; default the fit's days
    vehicle : vehicle of a per-vehicle fit file; default its first vehicle
    window_s : segment window of the worst-segment search [s]
    effect_files : users' effect files (the fit's, or extra candidates)
    top : number of worst segments kept
    heldout : held-out days whose error is localised beside the fit days' (``"auto"``:
        every other lake day the model runs on, :func:`heldout_day_ids`; ``None``: none)
    also : other fit files (e.g. the coolant fit) whose fit and held-out days' segments
        are ranked together with this fit's, every vehicle of a per-vehicle file
    """
    load_effect_files(effect_files)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # they are in the diagnosis rows and statements
        fd = fit_days(lake, fit, days, vehicle)
        dg = diagnose(fd.problems, fd.values, fd.template)
        resid = dg.extras["sensitivities"].residuals
        all_segs, info = model_segments(lake, fd, resid, vehicle=vehicle, heldout=heldout,
                                        window_s=window_s)
        looked = [info]
        others = [(fit, v) for v in fit_vehicles(fit) if v is not None and v != vehicle
                  and vehicle is None and v != fd.problems[0].day_id.partition("/")[0]]
        others += [(f, v) for f in also for v in fit_vehicles(f)]
        for f, v in others:
            fo = fit_days(lake, f, None, v)
            ro = {p.day_id: p.measured - p.simulate(param_arrays(fo.values, fo.template,
                                                                 p.day_id))[0]
                  for p in fo.problems}
            sg, inf = model_segments(lake, fo, ro, vehicle=v, heldout=heldout, window_s=window_s)
            all_segs += sg
            looked.append({**inf, "fit": str(f)})
        ranked = rank_segments(all_segs)
        segs = ranked[:top]
        everywhere = {"looked_at": looked,
                      "worst_segments": [s_.to_dict() for s_ in ranked[:max(top, 20)]],
                      "by_regime": segments_by_regime(ranked),
                      "worst_by_model": {
                          m: [s_.to_dict() for s_ in rank_segments(
                              [x for x in ranked if x.model == m], max(top, 10))]
                          for m in sorted({x.model for x in ranked})}}
        regimes = regime_error_map(fd.problems, resid)
        xc = cross_correlations(fd.problems, resid)
        e = np.concatenate([resid[p.day_id][:, 0] for p in fd.problems])
        e = e[np.isfinite(e)]
        white = acf_with_bounds(e, min(30, max(e.size // 3 - 2, 1)))
        geom = geometry_from_settings((fd.fit.settings or {}).get("cabin") or {})
        de = explain_diagnosis(fd.problems, dg, fd.values, fd.template, sunlit_area_m2=(
            None if geom is None else geom.glass_area_m2 + geom.opaque_area_m2))
    return FitDiagnosis(fd, dg, resid, segs, regimes, xc, white, de, joint_verdict(dg, de),
                        everywhere)


def extend_fit(lake: str | Path, fit: str | Path, effect: str | None = None, *,
               effect_file: str | Path | None = None, days: str | Sequence[str] | None = None,
               heldout: str | Sequence[str] | None = None, vehicle: str | None = None,
               start_value: float | None = None, lineage: str | Path | None = None,
               why: str = "") -> tuple[Extension, FitResult]:
    """Add one effect to ``fit``, refit warm-started, compare before and after.

    Parameters
    ----------
    lake : lake root
    fit : fit result file
    effect : candidate or registered effect name (or the first effect of ``effect_file``)
    effect_file : a user's Python file registering the effect
    days : fit days; default the fit's
    heldout : held-out ``"<vehicle>/<test_day>"`` days for the before/after check
    vehicle : vehicle of a per-vehicle fit file
    start_value : start of the new parameter [its unit]; default nominal
    lineage : JSON Lines file recording the decision (``None``: not recorded)
    why : the diagnosis behind the change (for the lineage); default names the fit

    Returns
    -------
    (extension, result)
        The :class:`~thermid.ident.diagnose.extend.Extension` (before/after statistics,
        decision) and the new fit result, its settings recording ``extended_from`` and
        ``added_effect`` and its model structure the new effects.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # they are in the result's warnings
        if effect_file is not None:
            resolve_candidate(effect, effect_file)
        fd = fit_days(lake, fit, days, vehicle)
        held = fit_days(lake, fd.fit, heldout).problems if heldout else []
        ext = extend(fd.problems, fd.fit, fd.template, effect, effect_file=effect_file,
                     heldout=held, start_value=start_value, lineage=lineage,
                     why=why or f"thermid extend on {fit}", model_name=Path(fit).stem)
    effs = list(ext.problems[0].model.effects)
    old = fd.fit
    settings = {**old.settings, **ext.result.settings, "extended_from": str(fit),
                "added_effect": ext.candidate.effect, EFFECT_FILES: effect_file_records(effs)}
    structure = {**old.model_structure, "effects": effs}
    if fd.kind == "cabin":
        settings["cabin"] = {**old.settings.get("cabin", {}), "effects": effs,
                             "sensor_lag": "sensor_lag" in effs}
        structure["sensor_lag"] = "sensor_lag" in effs
    return ext, replace(ext.result, model_structure=structure, settings=settings)
