"""The model structure as a tracked file per model (``models/cabin.yaml``).

A model file says which effects are on, which parameters are free or fixed (with their
start or fixed values [their units] and optional bounds), whether the output is read
through the first-order sensor lag, and which plug-in effect files (path + SHA-256) the
model needs. ``thermid fit cabin --model models/cabin.yaml`` reads it and ``dvc.yaml``'s
``fit-cabin`` stage depends on it; ``thermid extend ... --accept`` writes an accepted
extension into it (:func:`accept_extension`), so ``dvc repro`` refits the extended model.

Precedence when fitting: an option given on the command line (``--free``,
``--sensor-lag/--no-sensor-lag``, ``--sensor-tau-s``) overrides the model file, which
overrides the vehicle file (``--vehicle``: :func:`vehicle_fitter_keywords`, the heat paths
of its heater architecture, its geometry, loads and priors as fixed values, its bounds and
free set), which overrides the fitter's defaults. Fit settings (step, held-out days,
starts) stay in ``params.yaml``.

A fit with a vehicle (``thermid fit cabin --vehicle``, :func:`cabin_fit_plan`,
:func:`record_cabin_fit`) records it (name, ``vehicle.yaml`` path and sha256) and its
held-out days in its settings, and leaves out the effects whose manifest field (site,
occupants) no fitted day gives, saying so in its warnings (:func:`absent_field_effects`).

File layout (YAML; unknown keys are errors)::

    schema_version: 1
    model: cabin
    effects: [supply_air, conv_air_mass, ...]
    sensor_lag: false
    parameters:
      C_i: {free: true}
      tau_sensor_s: {free: true, value: 13.2, bounds: [0.5, 1000.0]}
    effect_files:
      - {path: effects/engine_heat.py, sha256: 3f2a...}

``effect_files`` paths are relative to the model file's folder.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from thermid.atomic import atomic_write_text, makedirs
from thermid.data_schema.manifest import OPTIONAL_FIELD_CONSEQUENCES
from thermid.errors import ConfigError, FitError, ModelFileError, VehicleSpecError
from thermid.ident.cabin import THERMAL_MASS_FREE, THERMAL_MASS_SCENARIO, CabinValidation
from thermid.ident.days import lake_days, parse_days, report_scenario
from thermid.ident.results import FitResult
from thermid.pipelines.lake import list_days, read_day_report
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.effects import load_effect_file
from thermid.sim.geometry import geometry_of
from thermid.sim.model import vehicle_effects
from thermid.vehicles.spec import VehicleSpec, load_vehicle

SENSOR_LAG_EFFECT = "sensor_lag"
"""The effect ``sensor_lag`` is carried by the ``sensor_lag`` key, not in ``effects``."""
SENSOR_TAU = "tau_sensor_s"
"""The sensor-lag time constant [s] (thesis §4.1's probe lag)."""

_HEADER = ("# thermid model structure (read by `thermid fit --model`, written by "
           "`thermid extend --accept`).\n"
           "# parameters: free (start value) or fixed (value) [their units]; "
           "bounds [lower, upper].\n"
           "# effect_files: plug-in effects, paths relative to this folder, checked by "
           "SHA-256.\n")


class ParameterSpec(BaseModel):
    """One parameter: free (``value`` is its start) or fixed at ``value`` [its unit]."""

    model_config = ConfigDict(extra="forbid")
    free: bool = True
    value: float | None = None
    bounds: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ParameterSpec:
        if not self.free and self.value is None:
            raise ValueError("a fixed parameter needs a value")
        if self.bounds is not None:
            lo, hi = self.bounds
            if not lo < hi:
                raise ValueError(f"bounds must be [lower, upper] with lower < upper, got "
                                 f"[{lo}, {hi}]")
            if self.value is not None and not lo <= self.value <= hi:
                raise ValueError(f"value {self.value} is outside bounds [{lo}, {hi}]")
        return self


class EffectFileSpec(BaseModel):
    """A plug-in effect file, relative to the model file's folder, and its SHA-256."""

    model_config = ConfigDict(extra="forbid")
    path: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class ModelFile(BaseModel):
    """The structure of one model (:mod:`thermid.ident.model_file`)."""

    model_config = ConfigDict(extra="forbid")
    schema_version: Literal[1] = 1
    model: Literal["cabin"]
    effects: list[str]
    sensor_lag: bool = False
    parameters: dict[str, ParameterSpec] = Field(default_factory=dict)
    effect_files: list[EffectFileSpec] = Field(default_factory=list)

    @field_validator("effects")
    @classmethod
    def _no_lag_effect(cls, v: list[str]) -> list[str]:
        if SENSOR_LAG_EFFECT in v:
            raise ValueError("sensor_lag is switched by the key `sensor_lag: true`, not "
                             "listed in effects")
        if len(set(v)) != len(v):
            raise ValueError(f"an effect is listed twice: {v}")
        return v

    @model_validator(mode="after")
    def _lag_start(self) -> ModelFile:
        if self.sensor_lag and (self.parameters.get(SENSOR_TAU) is None
                                or self.parameters[SENSOR_TAU].value is None):
            raise ValueError("sensor_lag: true needs parameters.tau_sensor_s.value [s] (the "
                             "diagnosis's estimate; `thermid extend --effect sensor_lag "
                             "--accept` writes it) instead of the 45 s default")
        return self

    # ------------------------------------------------------------ fitter keywords
    def free(self) -> tuple[str, ...]:
        """The free parameters in file order."""
        return tuple(n for n, p in self.parameters.items() if p.free)

    def values(self) -> dict[str, float]:
        """Start values of free and values of fixed parameters [their units]."""
        return {n: float(p.value) for n, p in self.parameters.items() if p.value is not None}

    def bounds(self) -> dict[str, tuple[float, float]]:
        """Bounds [lower, upper] of the parameters that set them [their units]."""
        return {n: p.bounds for n, p in self.parameters.items() if p.bounds is not None}


def _where(err: dict) -> str:
    return ".".join(str(x) for x in err["loc"]) or "(top level)"


def file_sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_model_file(path: str | Path) -> ModelFile:
    """Read and validate a model file.

    Raises
    ------
    ModelFileError
        Missing or unreadable file, bad YAML, an unknown or ill-typed key (the message
        names the file and the key), or a plug-in effect file that is missing or whose
        SHA-256 differs from the recorded one.
    """
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelFileError(f"{p}: no such model file — write one (see models/cabin.yaml) "
                             "or leave out --model") from None
    except (OSError, yaml.YAMLError) as exc:
        raise ModelFileError(f"{p}: not readable YAML ({exc})") from exc
    if not isinstance(doc, dict):
        raise ModelFileError(f"{p}: expected a mapping of keys (model, effects, ...), got "
                             f"{type(doc).__name__}")
    try:
        mf = ModelFile.model_validate(doc)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise ModelFileError(f"{p}: key {_where(e)}: {e['msg']}") from None
    for i, ef in enumerate(mf.effect_files):
        f = p.parent / ef.path
        if not f.is_file():
            raise ModelFileError(f"{p}: key effect_files.{i}.path: {f} does not exist")
        h = file_sha256(f)
        if h != ef.sha256:
            raise ModelFileError(f"{p}: key effect_files.{i}.sha256: {f} has SHA-256 {h}, the "
                                 f"file records {ef.sha256} — the effect file changed; "
                                 "re-accept it with thermid extend --accept")
    return mf


def effect_file_paths(mf: ModelFile, path: str | Path) -> list[Path]:
    """The plug-in effect files of ``mf`` (read from ``path``) as paths."""
    return [Path(path).parent / ef.path for ef in mf.effect_files]


def dump_model_file(mf: ModelFile) -> str:
    """The YAML text of a model file (deterministic: file order, no timestamps)."""
    doc = mf.model_dump(mode="json", exclude_none=True)
    doc["parameters"] = {n: {k: (list(v) if isinstance(v, tuple) else v) for k, v in p.items()}
                         for n, p in doc["parameters"].items()}
    return _HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)


def write_model_file(path: str | Path, mf: ModelFile) -> Path:
    """Write ``mf`` to ``path`` atomically."""
    return atomic_write_text(path, dump_model_file(mf))


def cabin_model_file(effects: Sequence[str], free: Sequence[str], *, sensor_lag: bool = False,
                     values: Mapping[str, float] | None = None) -> ModelFile:
    """A cabin model file from fitter settings (effects on, free parameters, values)."""
    vals = dict(values or {})
    params = {n: ParameterSpec(free=True, value=vals.pop(n, None)) for n in free}
    params.update({n: ParameterSpec(free=False, value=v) for n, v in vals.items()})
    return ModelFile(model="cabin", effects=[e for e in effects if e != SENSOR_LAG_EFFECT],
                     sensor_lag=sensor_lag, parameters=params)


def accept_extension(path: str | Path, effect: str, estimates: Mapping[str, float], *,
                     effect_file: str | Path | None = None) -> ModelFile:
    """Write an accepted extension into the model file at ``path``.

    The effect is switched on (``sensor_lag`` sets ``sensor_lag: true``), each parameter of
    ``estimates`` becomes free with the estimate as its start value [its unit] (for the
    sensor lag: ``tau_sensor_s`` starts at the estimated tau, not at the 45 s default), and
    a plug-in ``effect_file`` is copied to ``effects/<name>`` beside the model file and
    recorded with its SHA-256.

    Parameters
    ----------
    path : model file, read and rewritten atomically
    effect : the simulator effect added (the candidate's ``effect``)
    estimates : parameter name -> estimate of the extension [its unit]
    effect_file : the user's effect file registering ``effect`` (``None`` for a library
        effect)

    Returns
    -------
    the model file as written
    """
    p = Path(path)
    mf = read_model_file(p)
    if effect == SENSOR_LAG_EFFECT:
        sensor_lag, effects = True, list(mf.effects)
    else:
        sensor_lag = mf.sensor_lag
        effects = list(mf.effects) + ([] if effect in mf.effects else [effect])
    params = dict(mf.parameters)
    for name, v in estimates.items():
        old = params.get(name)
        bounds = old.bounds if old is not None else None
        if bounds is not None and not bounds[0] <= v <= bounds[1]:
            bounds = None  # the fit left the recorded box; keep the simulator's own bounds
        params[name] = ParameterSpec(free=True, value=float(v), bounds=bounds)
    files = list(mf.effect_files)
    if effect_file is not None:
        src = Path(effect_file)
        rel = Path("effects") / src.name
        dst = p.parent / rel
        if src.resolve() != dst.resolve():
            makedirs(dst.parent)
            tmp = dst.with_name(f".{dst.name}.tmp")
            shutil.copyfile(src, tmp)
            tmp.replace(dst)
        h = file_sha256(dst)
        files = [f for f in files if f.path != rel.as_posix()]
        files.append(EffectFileSpec(path=rel.as_posix(), sha256=h))
    new = ModelFile(model=mf.model, effects=effects, sensor_lag=sensor_lag, parameters=params,
                    effect_files=files)
    write_model_file(p, new)
    return new


def fitter_keywords(mf: ModelFile) -> dict[str, Any]:
    """The :class:`~thermid.ident.cabin.ThermalMassFitter` keywords of a cabin model file
    (``effects``, ``free``, ``fixed_values``, ``sensor_lag``, ``bounds``)."""
    return {"effects": tuple(mf.effects), "free": mf.free(), "fixed_values": mf.values() or None,
            "sensor_lag": mf.sensor_lag, "bounds": mf.bounds() or None}


def load_model_effects(mf: ModelFile, path: str | Path) -> None:
    """Register the plug-in effects of ``mf`` (:func:`thermid.sim.effects.load_effect_file`
    imports each file once; the hashes were checked by :func:`read_model_file`)."""
    for f in effect_file_paths(mf, path):
        load_effect_file(f)


AIR_HEATER_EFFICIENCY: dict[str, str] = {"ptc_air": "eta_ptc", "heat_pump": "eta_ptc"}
"""Heater kind -> the efficiency parameter [-] a vehicle's cabin fit frees by default (the
fraction of the logged electric power that reaches the cabin air, ``ptc_air`` effect)."""
VEHICLE_SETTINGS = "vehicle"
"""Key of a fit's settings that records its vehicle (name, file, sha256)."""
HELDOUT_SETTINGS = "heldout_days"
"""Key of a fit's settings that lists the days it held out (``--held-out``)."""


def vehicle_free(spec: VehicleSpec) -> tuple[str, ...]:
    """The default free set of a vehicle's cabin fit.

    :data:`~thermid.ident.cabin.THERMAL_MASS_FREE` (``C_i``, ``C_m``, ``C_w`` [J/K],
    ``UA_ew`` [W/K], Eq. (3.1)-(3.5)), then the efficiency of each heater that heats the
    air directly (:data:`AIR_HEATER_EFFICIENCY`: ``eta_ptc`` [-] for a PTC air heater or
    a heat pump), then every prior with ``vary: true``; a prior with ``vary: false`` is
    taken out.
    """
    out = list(THERMAL_MASS_FREE)
    for kind in spec.heater_kinds():
        name = AIR_HEATER_EFFICIENCY.get(kind)
        if name is not None and name not in out:
            out.append(name)
    for name, prior in spec.parameters.items():
        if prior.vary is True and name not in out:
            out.append(name)
    return tuple(n for n in out if spec.parameters.get(n) is None
                 or spec.parameters[n].vary is not False)


def vehicle_bounds(spec: VehicleSpec) -> dict[str, tuple[float, float]]:
    """Bounds (lower, upper) [parameter units] of the priors that give both ``min`` and
    ``max``; the others keep the simulator's."""
    return {n: (float(p.min), float(p.max)) for n, p in spec.parameters.items()
            if p.min is not None and p.max is not None}


def vehicle_record(spec: VehicleSpec) -> dict[str, Any]:
    """What a fit records of its vehicle: ``{"name", "path", "sha256"}`` of its
    ``vehicle.yaml`` (``path`` and ``sha256`` ``None`` for a spec not read from a file)."""
    f = spec.folder / "vehicle.yaml" if spec.folder is not None else None
    return {"name": spec.name, "path": None if f is None else str(f),
            "sha256": None if f is None else file_sha256(f)}


def check_fit_vehicle(settings: Mapping[str, Any], fit_name: str = "the fit",
                      vehicles_dir: str | Path | None = None) -> VehicleSpec | None:
    """The vehicle a fit records (:data:`VEHICLE_SETTINGS` of its settings), checked.

    Returns
    -------
    the :class:`VehicleSpec`, ``None`` for a fit made without ``--vehicle``

    Raises
    ------
    VehicleSpecError
        The vehicle file changed since the fit (both sha256 named): the rebuilt model
        would not be the fitted one.
    """
    rec = settings.get(VEHICLE_SETTINGS)
    if not rec:
        return None
    spec = load_vehicle(str(rec["name"]), vehicles_dir)
    have = vehicle_record(spec)
    if rec.get("sha256") and have["sha256"] != rec["sha256"]:
        raise VehicleSpecError(f"{fit_name}, settings.{VEHICLE_SETTINGS}: vehicle "
                               f"{rec['name']!r} ({have['path']}) changed since the fit (sha256 "
                               f"{rec['sha256']} at the fit, {have['sha256']} now) — restore "
                               "the file or refit with --vehicle")
    return spec


def vehicle_fitter_keywords(spec: VehicleSpec) -> dict[str, Any]:
    """The :class:`~thermid.ident.cabin.ThermalMassFitter` structure keywords of a
    vehicle: its cabin effects (heat paths by heater architecture,
    :func:`thermid.sim.model.vehicle_effects`), its fixed values (geometry areas, loads and
    priors, :meth:`VehicleSpec.parameter_values`, also the start values of the free ones),
    its bounds (:func:`vehicle_bounds`), its default free set (:func:`vehicle_free`) and
    its cabin surfaces for the solar inputs (:func:`thermid.sim.geometry.geometry_of`)."""
    return {"effects": vehicle_effects(spec, cabin_only=True), "free": vehicle_free(spec),
            "fixed_values": dict(spec.parameter_values()),
            "bounds": vehicle_bounds(spec) or None, "sensor_lag": False,
            "geometry": geometry_of(spec)}


def cabin_fitter_keywords(path: str | Path | None, *, free: Sequence[str] = (),
                          sensor_lag: bool | None = None,
                          sensor_tau_s: float | None = None,
                          vehicle: str | VehicleSpec | None = None,
                          vehicles_dir: str | Path | None = None) -> dict[str, Any]:
    """The structure keywords of :class:`~thermid.ident.cabin.ThermalMassFitter` from a
    vehicle, a model file and the command line (``thermid fit cabin``).

    Precedence: an option given (``free`` non-empty, ``sensor_lag`` not ``None``,
    ``sensor_tau_s`` not ``None``) overrides the model file at ``path``, which overrides
    the vehicle (:func:`vehicle_fitter_keywords`; the model file's values and bounds are
    laid over the vehicle's), which overrides the fitter's defaults
    (:data:`~thermid.ident.cabin.THERMAL_MASS_FREE`, no sensor lag). A ``sensor_tau_s``
    [s] switches the lag on and holds tau at that value unless ``tau_sensor_s`` is free.
    The model file's plug-in effects are registered.

    Parameters
    ----------
    path : model file, ``None`` for none
    free : free parameters given on the command line (empty: not given)
    sensor_lag : ``--sensor-lag/--no-sensor-lag`` (``None``: not given)
    sensor_tau_s : ``--sensor-tau-s`` [s] (``None``: not given)
    vehicle : vehicle name (``--vehicle``) or its spec, ``None`` for none
    vehicles_dir : user vehicle folder (``--vehicles-dir``) searched before
        ``$THERMID_VEHICLES`` and the built-in vehicles

    Examples
    --------
    >>> kw = cabin_fitter_keywords(None, vehicle="bev_compact")
    >>> kw["free"], "ptc_air" in kw["effects"], kw["bounds"]["eta_ptc"]
    (('C_i', 'C_m', 'C_w', 'UA_ew', 'eta_ptc'), True, (0.3, 1.2))
    """
    kw: dict[str, Any] = {"free": THERMAL_MASS_FREE, "sensor_lag": False}
    if vehicle is not None:
        spec = vehicle if isinstance(vehicle, VehicleSpec) else load_vehicle(vehicle, vehicles_dir)
        kw = vehicle_fitter_keywords(spec)
    if path is not None:
        mf = read_model_file(path)
        load_model_effects(mf, path)
        file_kw = fitter_keywords(mf)
        if vehicle is not None:
            file_kw["fixed_values"] = {**(kw.get("fixed_values") or {}),
                                       **(file_kw.get("fixed_values") or {})} or None
            file_kw["bounds"] = {**(kw.get("bounds") or {}), **(file_kw.get("bounds") or {})} or None
            if not file_kw["free"]:
                file_kw["free"] = kw["free"]
            file_kw["geometry"] = kw["geometry"]  # the car's surfaces whatever the model
        kw = file_kw
    if free:
        kw["free"] = tuple(free)
    if sensor_lag is not None:
        kw["sensor_lag"] = bool(sensor_lag)
    if sensor_tau_s is not None:
        kw["sensor_lag"] = True
        kw["fixed_values"] = {**(kw.get("fixed_values") or {}), SENSOR_TAU: float(sensor_tau_s)}
    return {k: v for k, v in kw.items() if v is not None}


# ----------------------------------------------------------------------------- fit days
FIELD_EFFECTS: dict[str, tuple[str, ...]] = {
    "occupants": ("occupants",),
    "site": ("solar_glass",),
}
"""Optional manifest field -> the cabin effects that need it (Eq. (3.8) occupant load;
Eq. (3.10) solar gain through the glass needs the sun position). Left out of a fit when
no fitted day gives the field (:func:`absent_field_effects`)."""


IMPORT_OPTIONS: dict[str, str] = {"site": "--site", "heading_deg": "--heading-deg",
                                  "occupants": "--occupants", "setpoint_degC": "--setpoint-c"}
"""Optional manifest field -> the ``thermid import`` option that writes it."""


def _manifest(report: Mapping[str, Any]) -> Mapping[str, Any]:
    m = report.get("manifest", report)
    return m if isinstance(m, Mapping) else {}


def vehicle_days(reports: Mapping[str, Mapping[str, Any]], vehicle: str,
                 held_out: Sequence[str] = ()) -> tuple[list[str], list[str]]:
    """The fit and held-out days of a vehicle model's cars.

    Parameters
    ----------
    reports : day id ``"<vehicle>/<test_day>"`` -> its lake day report (or manifest)
    vehicle : vehicle model (the manifests' ``vehicle_model``)
    held_out : day ids or ``fnmatch`` patterns of them (``"*cold_drive_0"``) held out

    Returns
    -------
    (fit days, held-out days), each sorted: every day of a car of that model that is
    not a flow-bench day, split by ``held_out``

    Raises
    ------
    ConfigError
        No day of that vehicle model, or a held-out pattern that matches none of them.
    """
    mine = sorted(d for d, r in reports.items()
                  if _manifest(r).get("vehicle_model") == vehicle
                  and _manifest(r).get("scenario") != "flow_bench")
    if not mine:
        models = sorted({str(_manifest(r).get("vehicle_model")) for r in reports.values()})
        raise ConfigError(f"no lake day of vehicle model {vehicle!r} (the lake's days are of "
                          f"{', '.join(models) or 'no vehicle'}); ingest its days or pass --days")
    held: list[str] = []
    for pat in held_out:
        got = [d for d in mine if fnmatchcase(d, pat)]
        if not got:
            raise ConfigError(f"--held-out {pat!r} matches no day of vehicle model {vehicle!r} "
                              f"(days: {', '.join(mine)})")
        held += [d for d in got if d not in held]
    return [d for d in mine if d not in held], sorted(held)


def absent_field_effects(reports: Mapping[str, Mapping[str, Any]], effects: Sequence[str]
                         ) -> tuple[tuple[str, ...], list[str]]:
    """Leave out the effects whose manifest field no fitted day gives, and say so.

    Parameters
    ----------
    reports : fitted day id -> lake day report (or manifest)
    effects : the model's cabin effects

    Returns
    -------
    (effects kept, notes): nothing without a report; one note per optional field (``site``, ``heading_deg``,
    ``occupants``, ``setpoint_degC``, :data:`~thermid.data_schema.manifest.OPTIONAL_FIELD_CONSEQUENCES`)
    that some fitted day lacks, naming the days and what the fit leaves out for it. An
    effect of :data:`FIELD_EFFECTS` is taken out only when every fitted day lacks its
    field (on the other days the effect's input is zero there).
    """
    kept = list(effects)
    notes: list[str] = []
    days = sorted(reports)
    if not days:
        return tuple(kept), notes
    for field, consequence in OPTIONAL_FIELD_CONSEQUENCES.items():
        lack = [d for d in days if _manifest(reports[d]).get(field) is None]
        if not lack:
            continue
        where = "every fitted day" if len(lack) == len(days) else ", ".join(lack)
        drop = [e for e in FIELD_EFFECTS.get(field, ()) if e in kept] if len(lack) == len(days) else []
        kept = [e for e in kept if e not in drop]
        off = f" (effect{'s' if len(drop) > 1 else ''} {', '.join(drop)} off)" if drop else ""
        notes.append(f"testday.yaml {field} missing on {where}: {consequence}{off}; "
                     f"give it with thermid import {IMPORT_OPTIONS[field]}")
    return tuple(kept), notes


@dataclass(frozen=True)
class CabinFitPlan:
    """Which days a cabin fit uses and holds out, and the effects it keeps.

    Attributes
    ----------
    days : fit days ``"<vehicle>/<test_day>"``
    held_out : held-out days (validated, not fitted)
    effects : the cabin effects after :func:`absent_field_effects`
    notes : what the fit leaves out for missing manifest fields (one line each)
    """

    days: tuple[str, ...]
    held_out: tuple[str, ...]
    effects: tuple[str, ...]
    notes: tuple[str, ...]


def cabin_fit_plan(lake: str | Path, days: str | Sequence[str] | None,
                   effects: Sequence[str] | None = None,
                   *, vehicle: VehicleSpec | None = None,
                   held_out: Sequence[str] = ()) -> CabinFitPlan:
    """The days and effects of ``thermid fit cabin`` (see :class:`CabinFitPlan`).

    Days: ``days`` if given, in the order given (minus the held-out ones); else, with a ``vehicle``, its
    model's characterisation (``thermal_mass``) days if the lake has any, otherwise every
    day of that vehicle model's cars (:func:`vehicle_days`); without a vehicle, every
    characterisation day. ``effects``: the model's cabin effects (default
    :data:`~thermid.sim.builtin_effects.CABIN_EFFECTS_DEFAULT`). ``held_out`` are day ids or ``fnmatch`` patterns
    (``"*cold_drive_0"``).

    Raises
    ------
    FitError
        No day to fit.
    ConfigError
        See :func:`vehicle_days`.
    """
    reports: dict[str, Mapping[str, Any]] = {}
    for key in list_days(lake):
        try:
            reports[f"{key.vehicle}/{key.test_day}"] = read_day_report(lake, key.vehicle, key.test_day)
        except FileNotFoundError:
            reports[f"{key.vehicle}/{key.test_day}"] = {}
    keys = parse_days(days)
    if keys is not None:
        pool = list(dict.fromkeys(f"{v}/{t}" for v, t in keys))  # the order given
        held = sorted({d for p in held_out for d in reports if fnmatchcase(d, p)})
        fit = [d for d in pool if d not in held]
    elif vehicle is not None:
        char = {d: r for d, r in reports.items() if report_scenario(r) == THERMAL_MASS_SCENARIO
                and _manifest(r).get("vehicle_model") == vehicle.name}
        fit, held = vehicle_days(char or reports, vehicle.name, held_out)
    else:
        fit = [f"{v}/{t}" for v, t in lake_days(lake, (THERMAL_MASS_SCENARIO,))]
        held = sorted({d for p in held_out for d in reports if fnmatchcase(d, p)})
        fit = [d for d in fit if d not in held]
    if not fit:
        raise FitError(f"no day to fit in {lake} (no characterisation day "
                       f"{'of ' + vehicle.name + ' ' if vehicle else ''}and no --days, or every "
                       "day held out); pass --days or --vehicle")
    kept, notes = absent_field_effects({d: reports[d] for d in fit if d in reports},
                                       CABIN_EFFECTS_DEFAULT if effects is None else effects)
    return CabinFitPlan(tuple(fit), tuple(held), kept, tuple(notes))


def record_cabin_fit(res: FitResult, plan: CabinFitPlan, *, vehicle: VehicleSpec | None = None,
                     validation: CabinValidation | None = None) -> FitResult:
    """The fit result with its plan recorded, so that ``validate``, ``diagnose``,
    ``compare``, ``extend`` and the report rebuild the same model.

    Adds (only when there is something to add, so other fits keep their bytes): the
    vehicle under ``settings["vehicle"]`` (:func:`vehicle_record`), the held-out days
    under ``settings["heldout_days"]``, the notes of :func:`absent_field_effects` to the
    warnings, and the held-out days' metrics and naive baselines
    (:func:`~thermid.ident.cabin.validate_cabin`) as ``heldout_metrics`` and
    ``heldout_baselines``.
    """
    settings = dict(res.settings)
    if vehicle is not None:
        settings[VEHICLE_SETTINGS] = vehicle_record(vehicle)
    if plan.held_out:
        settings[HELDOUT_SETTINGS] = list(plan.held_out)
    out = replace(res, settings=settings,
                  warnings=list(res.warnings) + [n for n in plan.notes if n not in res.warnings])
    if validation is not None:
        out = replace(out, heldout_metrics=validation.metrics,
                      heldout_baselines=validation.baselines)
    return out


def fit_heldout_days(settings: Mapping[str, Any]) -> list[str]:
    """The held-out days a cabin fit recorded (``thermid fit cabin --held-out``), ``[]``
    if none (``thermid validate`` replays them by default)."""
    return [str(d) for d in settings.get(HELDOUT_SETTINGS) or ()]


def vehicle_scope_note(settings: Mapping[str, Any]) -> str | None:
    """One line saying which model families a fit's vehicle has no nodes for (``None``
    for a fit without a vehicle, or a vehicle with an engine coolant loop and a
    catalyst): a diagnosis of a battery-electric car looks at the cabin only.

    >>> vehicle_scope_note({"vehicle": {"name": "bev_compact"}})
    'vehicle bev_compact (bev) has no engine coolant loop and no catalyst: no coolant or catalyst model to diagnose, the diagnosis looks at the cabin only'
    """
    rec = settings.get(VEHICLE_SETTINGS)
    if not rec:
        return None
    try:
        spec = load_vehicle(str(rec["name"]))
    except ConfigError:
        return None
    missing = [(what, fam) for what, fam, has in (
        ("engine coolant loop", "coolant", spec.nodes.engine_coolant),
        ("catalyst", "catalyst", spec.nodes.catalyst)) if not has]
    if not missing:
        return None
    return (f"vehicle {spec.name} ({spec.powertrain}) has "
            + " and ".join(f"no {w}" for w, _ in missing)
            + ": no " + " or ".join(f for _, f in missing)
            + " model to diagnose, the diagnosis looks at the cabin only")


def fit_settings(fit: str | Path) -> dict[str, Any]:
    """The top-level ``settings`` of a fit result file (``{}`` for a per-vehicle file or
    a file without them).

    Raises
    ------
    ConfigError
        The file is not JSON (names the file and the line).
    """
    p = Path(fit)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}, line {exc.lineno}: not a fit result (invalid JSON: {exc.msg}) "
                          "— give a file written by thermid fit") from None
    s = doc.get("settings") if isinstance(doc, Mapping) else None
    return dict(s) if isinstance(s, Mapping) else {}
