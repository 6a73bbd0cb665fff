"""The simulator's vehicle from the fit JSONs of a lake: Chapter 5 on the *identified* model.

:func:`fitted_parameters` reads ``results/fits/*.json`` (the files ``thermid fit ...``
writes) and returns the simulator parameter values they identify for one vehicle, with the
file each came from; :func:`fitted_vehicle_model` builds the
:class:`~thermid.sim.model.VehicleModel` from them (and the fitted blower curve), the
model the §5.1-§5.3 optimisers recommend calibrations with; :func:`fitted_uncertainty`
reads what the fits recorded about their own values (each fit's covariance), from which
:func:`thermid.sim.calibration.promised_vs_delivered` draws the promise's 95 % band.
``thermid.sim`` reads no files: this is where the results folder meets the simulator.

Files used (each optional; a missing one leaves those parameters at their defaults):

============== ============================= ==========================================
file           kind                          parameters
============== ============================= ==========================================
cabin.json     ``thermid.fit_result``        C_i, C_m, C_w, UA_* (Table 4.1, pooled)
coolant.json   ``thermid.vehicle_fits``      alpha_fuel, hA_cool_*, k_heater_loss, C_cool
catalyst.json  ``thermid.vehicle_fits``      hA_cat_*, k_cat_T, C_cat, C1..C8
heater.json    ``thermid.vehicle_fits``      P1/P2/P3 (the vehicle's own Table 5.1),
                                             heater powers, T_heater_alone_off
heater-core    ``thermid.heater_core_fit``   UA_core_W_K (Eq. (3.14)-(3.20))
blower.json    ``thermid.blower_fit``        the blower curve (when coolant.json
                                             records none for the vehicle)
============== ============================= ==========================================

The blower curve is the one the vehicle's coolant fit drew its heater-core heat with
(``settings["coolant"]["blower_curves"]`` of coolant.json, the car's own flow-bench
fit): that draw is the known heat flow fixing the scale of alpha, the loss table and
``C_cool`` (:mod:`thermid.ident.coolant`), so the model that replays them must blow the
same air. The pooled blower.json of the demo fleet blows 0.5-1.5 % more than V01's own
curve with the engine off; with every other parameter at the truth's, that alone moved
V01's last engine restart on the §5.2.1 baseline trip 60 s early and its promised vs
delivered gaps from +0.26 / +0.22 to +2.0 / +1.8 pp (issue 16).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from thermid.errors import ConfigError
from thermid.ident.coolant import coolant_blower
from thermid.ident.model_file import check_fit_vehicle
from thermid.ident.vehicle_fits import FLEET, vehicle_values
from thermid.ident.vehicle_fits import KIND as VEHICLE_FITS_KIND
from thermid.sim.blower import BlowerCurve
from thermid.sim.calibration import FitUncertainty, ParameterFamily
from thermid.sim.layout import ALL_PARAMETERS, PIDX
from thermid.sim.model import VehicleModel

FIT_FILES: tuple[str, ...] = ("cabin.json", "coolant.json", "catalyst.json", "heater.json", "heater-core.json")
"""Fit files read by :func:`fitted_parameters`, in the order their values are applied."""

HEATER_RULE_NAMES = ("P1_degC", "P2_degC", "P3_degC", "T_heater_alone_off_degC", "P_heater_max_W",
                     "P_heater_reduced_W")
"""Heater-rule parameters taken from ``heater.json`` (the ambient threshold is not: the
demo days do not bracket it and the fit reports its default)."""


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc}); rerun the fit that writes it") from exc


def _values_of(path: Path, d: dict, vehicle: str) -> dict[str, float]:
    kind = d.get("kind")
    if kind == "thermid.fit_result":
        return {p["name"]: float(p["value"]) for p in d.get("parameters") or []
                if not p.get("per_day") and p.get("value") is not None}
    if kind == VEHICLE_FITS_KIND:
        vals = vehicle_values(d, vehicle)
        if vals is None:
            have = sorted((d.get("vehicles") or {}).keys())
            raise ConfigError(f"{path}: no fit for vehicle {vehicle!r} (it has {have}); pass one of them")
        if d.get("model") == "heater":
            return {k: v for k, v in vals.items() if k in HEATER_RULE_NAMES}
        return vals
    if kind == "thermid.heater_core_fit":
        ua = (d.get("summary") or {}).get("ua_W_K")
        if ua is None:
            raise ConfigError(f"{path}: summary.ua_W_K missing; rerun `thermid fit heater-core`")
        return {"UA_core_W_K": float(ua)}
    raise ConfigError(f"{path}: kind {kind!r} is not a fit this builder reads ({FIT_FILES})")


def fitted_parameters(fits_dir: str | Path, vehicle: str = "V01",
                      files: Sequence[str] = FIT_FILES, *,
                      vehicles_dir: str | Path | None = None) -> dict[str, tuple[float, str]]:
    """Simulator parameter values identified for ``vehicle`` in ``fits_dir``.

    Parameters
    ----------
    fits_dir : the folder of fit JSONs (``results/fits``)
    vehicle : vehicle id of the per-vehicle fits (a pooled ``"fleet"`` fit serves any)
    files : which files to read (missing ones are skipped)
    vehicles_dir : user vehicle folder searched first for the vehicle file a fit records

    Returns
    -------
    {parameter: (value [its unit in ``ALL_PARAMETERS``], file name)} for the parameters
    the simulator knows.

    Raises
    ------
    ConfigError
        ``fits_dir`` is not a folder, a file is not JSON, or a per-vehicle file lacks
        the vehicle.
    VehicleSpecError
        A fit made with ``--vehicle`` whose vehicle file changed since (both sha256
        named, :func:`~thermid.ident.model_file.check_fit_vehicle`): its values belong to
        another model than the one the file describes now.
    """
    root = Path(fits_dir)
    if not root.is_dir():
        raise ConfigError(f"{root}: not a folder of fit JSONs (run `dvc repro` or `thermid fit ...` first)")
    out: dict[str, tuple[float, str]] = {}
    for name in files:
        p = root / name
        if not p.is_file():
            continue
        doc = _read(p)
        settings = doc.get("settings") if isinstance(doc.get("settings"), dict) else {}
        check_fit_vehicle(settings, str(p), vehicles_dir)
        for k, v in _values_of(p, doc, vehicle).items():
            if k in ALL_PARAMETERS:
                out[k] = (v, name)
    return out


def fitted_blower_curve(fits_dir: str | Path) -> BlowerCurve | None:
    """The fitted blower curve of ``fits_dir/blower.json`` [m^3 s^-1], or ``None``."""
    p = Path(fits_dir) / "blower.json"
    if not p.is_file():
        return None
    c = _read(p).get("curve") or {}
    try:
        return BlowerCurve(tuple(float(s) for s in c["fan_settings"]),
                           {k: tuple(float(x) for x in v) for k, v in c["flows_m3_s"].items()}, f"fit {p.name}")
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"{p}: curve.fan_settings / curve.flows_m3_s missing ({exc})") from exc


def coolant_fit_blower_curve(fits_dir: str | Path, vehicle: str) -> BlowerCurve | None:
    """The blower curve ``fits_dir/coolant.json`` drew ``vehicle``'s heater-core heat with
    [m^3 s^-1] (its entry, or the pooled ``"fleet"`` fit's), or ``None`` (no file, or a
    fit written before the curves were recorded)."""
    p = Path(fits_dir) / "coolant.json"
    if not p.is_file():
        return None
    fits = _read(p).get("vehicles") or {}
    for group in (vehicle, FLEET):
        curve = coolant_blower((fits.get(group) or {}).get("settings") or {}, vehicle)
        if curve is not None:
            return curve
    return None


def fitted_vehicle_model(fits_dir: str | Path, vehicle: str = "V01", *, base: VehicleModel | None = None,
                         use_blower: bool = True, vehicles_dir: str | Path | None = None) -> VehicleModel:
    """The :class:`VehicleModel` of ``vehicle`` with every identified value of ``fits_dir``
    (and, when ``use_blower``, the blower curve of its coolant fit, else the fitted
    blower.json curve: module docstring); the rest stays at ``base``'s. A fit whose
    vehicle file changed since is refused (:func:`fitted_parameters`; the file is
    searched in ``vehicles_dir`` first)."""
    model = base or VehicleModel()
    vals = {k: v for k, (v, _) in fitted_parameters(fits_dir, vehicle, vehicles_dir=vehicles_dir).items()}
    model = model.with_parameters(**vals) if vals else model
    curve = (coolant_fit_blower_curve(fits_dir, vehicle) or fitted_blower_curve(fits_dir)) if use_blower else None
    if curve is not None and "face/engine_off" in curve.flows_m3_s and "face/engine_on" in curve.flows_m3_s:
        model = replace(model, blower=curve)
    return model


def _bound(q: dict, key: str, default: float) -> float:
    v = q.get(key)
    return default if v is None else float(v)


def _covariance_family(path: Path, label: str, res: dict, used: dict[str, tuple[float, str]],
                       mine: Sequence[str]) -> tuple[ParameterFamily | None, list[str], str]:
    """The family of one fit result (``res``: a ``thermid.fit_result`` or one vehicle of a
    per-vehicle file) over the parameters ``mine`` the model takes from it, the fitted ones
    left out, and why."""
    cov = res.get("covariance") if isinstance(res.get("covariance"), dict) else {}
    names, mat = list(cov.get("names") or []), cov.get("matrix")
    pars = {q["name"]: q for q in res.get("parameters") or [] if not q.get("per_day")}
    fitted = [k for k in mine if pars.get(k, {}).get("vary", True) is not False]
    if not names or mat is None:
        return None, fitted, "no covariance"
    m = np.asarray(mat, dtype=float)
    if m.shape != (len(names), len(names)):
        raise ConfigError(f"{path}: covariance of {label} is {m.shape} for {len(names)} names; rerun the fit")
    drawn = [k for k in mine if k in names and k in PIDX]
    left = [k for k in fitted if k not in drawn]
    if not drawn:
        return None, left, "not in the fit's covariance"
    idx = [names.index(k) for k in drawn]
    fam = ParameterFamily(label, tuple(drawn), np.array([used[k][0] for k in drawn]), m[np.ix_(idx, idx)],
                          np.array([_bound(pars.get(k, {}), "min", -np.inf) for k in drawn]),
                          np.array([_bound(pars.get(k, {}), "max", np.inf) for k in drawn]))
    return fam, left, "not in the fit's covariance"


def fitted_uncertainty(fits_dir: str | Path, vehicle: str = "V01", files: Sequence[str] = FIT_FILES, *,
                       vehicles_dir: str | Path | None = None) -> FitUncertainty:
    """The fits' own uncertainty of the values :func:`fitted_vehicle_model` takes for
    ``vehicle``: one :class:`~thermid.sim.calibration.ParameterFamily` per fit that recorded
    a covariance (cabin.json's top level; the vehicle's, or the pooled ``"fleet"``, entry of
    coolant.json / catalyst.json; heater-core.json's one-parameter standard error), over
    the parameters whose value the model takes from that file; the fitted values without
    one (heater.json's rules, the catalyst heat-up C1..C8 with standard errors only) are
    named in ``held``. Parameters fixed in a fit (``vary: false``) are neither.

    Raises
    ------
    ConfigError
        as :func:`fitted_parameters`, or a covariance whose shape does not match its names.
    """
    used = fitted_parameters(fits_dir, vehicle, files, vehicles_dir=vehicles_dir)
    root = Path(fits_dir)
    families: list[ParameterFamily] = []
    held: list[str] = []
    for name in files:
        p = root / name
        mine = [k for k, (_, f) in used.items() if f == name]
        if not mine or not p.is_file():
            continue
        doc = _read(p)
        kind = doc.get("kind")
        if kind == "thermid.heater_core_fit":
            se = (doc.get("summary") or {}).get("ua_stderr_W_K")
            if se is None:
                held.append(f"{name}: {', '.join(mine)} (no standard error)")
                continue
            families.append(ParameterFamily(name, ("UA_core_W_K",), np.array([used["UA_core_W_K"][0]]),
                                            np.array([[float(se) ** 2]]), np.array([0.0]), np.array([np.inf])))
            continue
        if kind == VEHICLE_FITS_KIND:
            fits = doc.get("vehicles") or {}
            group = vehicle if vehicle in fits else FLEET
            label, res = f"{name} {group}", fits.get(group) or {}
        else:
            label, res = name, doc
        fam, left, why = _covariance_family(p, label, res, used, mine)
        if fam is not None:
            families.append(fam)
        if left:
            held.append(f"{label}: {', '.join(left)} ({why})")
    return FitUncertainty(tuple(families), tuple(held))


def vehicle_ids(fits_dir: str | Path) -> list[str]:
    """Vehicle ids of the per-vehicle fits in ``fits_dir`` (sorted; empty if none)."""
    ids: set[str] = set()
    for name in FIT_FILES:
        p = Path(fits_dir) / name
        if p.is_file():
            d = _read(p)
            if d.get("kind") == VEHICLE_FITS_KIND:
                ids.update(k for k in (d.get("vehicles") or {}) if k != "fleet")
    return sorted(ids)


__all__ = ["FIT_FILES", "coolant_fit_blower_curve", "fitted_blower_curve", "fitted_parameters", "fitted_uncertainty",
           "fitted_vehicle_model", "vehicle_ids"]
