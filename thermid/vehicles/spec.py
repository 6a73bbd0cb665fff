"""A vehicle as data: the pydantic model of ``vehicle.yaml`` and where vehicles are found.

A vehicle folder ``<name>/`` holds ``vehicle.yaml`` (this model), optionally a CAN
``channels.yaml`` with its DBCs, and a ``README.md`` citing where the numbers come from.
Folders are searched in this order: the ``vehicles_dir`` argument (``--vehicles-dir``),
the folders of the environment variable ``THERMID_VEHICLES`` (``os.pathsep``-separated),
then the vehicles shipped in ``thermid/vehicles/``.

Every field states its unit; unknown keys are refused (``extra="forbid"``). A malformed
file raises :class:`thermid.errors.VehicleSpecError`, one line naming the file, the field
and the fix.

>>> spec = load_vehicle("volt_gen2")
>>> spec.cabin.shell_area_m2, spec.nodes.engine_coolant
(6.82, True)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from thermid.errors import ConfigError, VehicleSpecError

__all__ = [
    "BUILTIN_VEHICLES_DIR",
    "DEFAULT_VEHICLE",
    "ENV_VEHICLES",
    "BlowerSpec",
    "CabinSpec",
    "ChannelsSpec",
    "HeaterSpec",
    "LoadsSpec",
    "NodesSpec",
    "PriorSpec",
    "SurfaceSpec",
    "VehicleSpec",
    "find_vehicle_dir",
    "load_vehicle",
    "read_vehicle_file",
    "vehicle_search_path",
]

BUILTIN_VEHICLES_DIR = Path(__file__).resolve().parent
"""Folder of the vehicles shipped with thermid."""
DEFAULT_VEHICLE = "volt_gen2"
"""The vehicle a model gets when none is named (the thesis's Chevrolet Volt Gen II)."""
ENV_VEHICLES = "THERMID_VEHICLES"
"""Environment variable listing user vehicle folders (``os.pathsep``-separated)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SurfaceSpec(_Strict):
    """One exterior surface of the cabin (Eq. (3.9)-(3.12))."""

    name: str = Field(description="surface name, e.g. front_windshield")
    area_m2: float = Field(gt=0, description="area [m^2]")
    tilt_deg: float = Field(ge=0, le=180, description="tilt from horizontal [deg]: 0 roof, 90 wall")
    azimuth_offset_deg: float = Field(ge=0, lt=360, description="outward normal relative to the "
                                      "heading [deg]: 0 forward, 90 right, 180 rear, 270 left")
    glass: bool = Field(description="true for glazing (solar reaches the interior mass, Eq. (3.10))")


class CabinSpec(_Strict):
    """Cabin geometry (Table 2.1 for the Volt)."""

    air_volume_m3: float = Field(gt=0, description="cabin air volume [m^3]")
    shell_area_m2: float = Field(gt=0, description="shell (wall) area for radiation and "
                                 "speed-dependent convection, Eq. (3.5)-(3.7) [m^2]")
    interior_mass_area_m2: float = Field(gt=0, description="interior mass area for radiation, "
                                         "Eq. (3.6) [m^2]")
    surfaces: tuple[SurfaceSpec, ...] = Field(min_length=1, description="exterior surfaces with "
                                              "area [m^2], tilt [deg], azimuth [deg], glass")

    @property
    def glass_area_m2(self) -> float:
        """Total glazing area [m^2]."""
        return sum(s.area_m2 for s in self.surfaces if s.glass)


class NodesSpec(_Strict):
    """Which thermal nodes exist besides the three cabin nodes (air, interior mass, shell)."""

    engine_coolant: bool = Field(description="engine coolant loop (fuel heat, coolant loss, Eq. (3.13))")
    heater_loop: bool = Field(description="separate electric-heater coolant loop (§3.4)")
    catalyst: bool = Field(description="exhaust catalyst (Eq. (3.21)-(3.22))")
    battery: bool = Field(description="traction battery node (§3.5)")


class HeaterSpec(_Strict):
    """One cabin heater."""

    kind: Literal["coolant_heater_core", "electric_coolant_heater", "ptc_air", "heat_pump"] = Field(
        description="coolant_heater_core: eps-NTU core fed by a coolant loop (§3.6); "
        "electric_coolant_heater: electric heater into a coolant loop (§3.4); ptc_air: electric "
        "PTC heater in the air stream (eta_ptc P); heat_pump: heat = COP x electric power")
    max_power_W: float | None = Field(default=None, gt=0, description="rated electric power [W]")
    ua_W_K: float | None = Field(default=None, gt=0, description="heater-core UA [W/K] "
                                 "(coolant_heater_core)")
    cop: float | None = Field(default=None, gt=0, description="coefficient of performance [-] "
                              "(heat_pump)")
    power_channel: str = Field(default="heater_power_W", description="canonical channel of the "
                               "heater's electric power [W]")


class BlowerSpec(_Strict):
    """Where the supply-air mass flow comes from."""

    flow: Literal["curve", "measured", "none"] = Field(
        description="curve: fan setting (blower_pct) -> volume flow by the table below; "
        "measured: the channel supply_air_flow_kg_s [kg/s]; none: no supply-air path is modelled")
    fan_settings: tuple[float, ...] | None = Field(default=None, description="fan settings of the "
                                                   "curve, increasing [-]")
    flows_m3_s: dict[str, tuple[float, ...]] | None = Field(
        default=None, description="'face/engine_off' etc. -> volume flow at each setting [m^3/s]")

    @model_validator(mode="after")
    def _curve_given(self) -> BlowerSpec:
        if self.flow == "curve":
            if not self.fan_settings or not self.flows_m3_s:
                raise ValueError("flow 'curve' needs fan_settings and flows_m3_s")
            for need in ("face/engine_off", "face/engine_on"):
                if need not in self.flows_m3_s:
                    raise ValueError(f"flows_m3_s needs the key {need!r}")
            for k, v in self.flows_m3_s.items():
                if len(v) != len(self.fan_settings):
                    raise ValueError(f"flows_m3_s[{k!r}] has {len(v)} values for "
                                     f"{len(self.fan_settings)} fan_settings")
        return self


class LoadsSpec(_Strict):
    """Heat loads that are vehicle data, not fitted by default."""

    auxiliary_W: float = Field(ge=0, description="electrical auxiliaries heating the cabin "
                               "while the vehicle is on (§3.2.5) [W]")
    occupant_W: float = Field(ge=0, description="sensible + latent heat per occupant (Eq. (3.8)) [W]")


class PriorSpec(_Strict):
    """Prior value and bounds of one model parameter, in the parameter's unit."""

    value: float = Field(description="prior (start) value [parameter unit]")
    min: float | None = Field(default=None, description="lower bound [parameter unit]")
    max: float | None = Field(default=None, description="upper bound [parameter unit]")
    vary: bool | None = Field(default=None, description="free in a fit (default: the model's)")


class ChannelsSpec(_Strict):
    """How the vehicle's data reach thermid."""

    can_map: str | None = Field(default=None, description="CAN channel map beside vehicle.yaml "
                                "(channels.yaml, naming the DBCs), or null for no CAN")
    mappings: tuple[str, ...] = Field(default=(), description="logger mappings (files beside "
                                      "vehicle.yaml or built-in mapping names) for text exports")
    extra: tuple[str, ...] = Field(default=(), description="further canonical channels the "
                                   "vehicle's days carry (weather station, thermocouples, ...)")


class PowertrainParamsSpec(_Strict):
    """Road load and powertrain data of the vehicle (``thermid.sim.powertrain.VehicleParams``,
    field by field; each file cites its sources)."""

    test_mass_kg: float = Field(gt=0, description="mass driven on a test: curb + driver + equipment [kg]")
    curb_mass_kg: float = Field(gt=0, description="curb mass [kg]")
    rotating_mass_factor: float = Field(ge=1, description="equivalent-mass factor of wheels, tyres, motors [-]")
    drag_coefficient: float = Field(ge=0, description="aerodynamic drag coefficient Cd [-]")
    frontal_area_m2: float = Field(gt=0, description="frontal area [m^2]")
    air_density_kg_m3: float = Field(gt=0, description="air density for the drag force [kg m^-3]")
    rolling_resistance_coeff: float = Field(ge=0, description="rolling-resistance coefficient at low speed [-]")
    rolling_resistance_speed_coeff_s_m: float = Field(ge=0, description="speed term, c_rr = c0 + c1 v [s m^-1]")
    wheel_radius_m: float = Field(gt=0, description="tyre rolling radius [m]")
    drivetrain_efficiency: float = Field(gt=0, le=1, description="gearset and final drive, motor to wheels [-]")
    motor_inverter_efficiency: float = Field(gt=0, le=1, description="motors with inverter, cycle average [-]")
    regen_fraction: float = Field(ge=0, le=1, description="share of braking power regenerated [-]")
    max_regen_power_W: float = Field(ge=0, description="regenerative charging limit at the battery [W]")
    battery_capacity_kWh: float = Field(gt=0, description="nominal battery energy [kWh]")
    battery_nominal_voltage_V: float = Field(gt=0, description="nominal pack voltage [V]")
    soc_min: float = Field(ge=0, le=1, description="usable SOC window, low end [-]")
    soc_max: float = Field(ge=0, le=1, description="usable SOC window, high end [-]")
    aux_power_W: float = Field(ge=0, description="12 V accessory load [W]")
    engine_max_power_W: float = Field(ge=0, description="engine rating (0 without an engine) [W]")
    engine_displacement_L: float = Field(ge=0, description="engine displacement [L]")
    idle_fuel_flow_kg_s: float = Field(ge=0, description="warm-engine fuel flow at zero output [kg s^-1]")
    fuel_lhv_J_kg: float = Field(gt=0, description="fuel lower heating value [J kg^-1]")
    fuel_density_kg_L: float = Field(gt=0, description="fuel density [kg L^-1]")


class VehicleSpec(_Strict):
    """One vehicle: geometry, nodes, heaters, supply air, loads, priors and channels."""

    schema_version: Literal[1] = Field(description="format version of vehicle.yaml (1)")
    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="folder name of the vehicle")
    description: str = Field(description="make, model, years")
    powertrain: Literal["phev", "bev", "hev", "ice"] = Field(description="powertrain kind")
    cabin: CabinSpec
    nodes: NodesSpec
    heaters: tuple[HeaterSpec, ...] = Field(min_length=1, description="cabin heaters")
    blower: BlowerSpec
    loads: LoadsSpec
    parameters: dict[str, PriorSpec] = Field(default_factory=dict, description="parameter name "
                                             "-> prior value and bounds [parameter unit]")
    channels: ChannelsSpec = Field(default_factory=ChannelsSpec)
    powertrain_parameters: PowertrainParamsSpec | None = Field(
        default=None, description="road load and powertrain data (what a trip simulation drives with)")
    _folder: Path | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _consistent(self) -> VehicleSpec:
        kinds = {h.kind for h in self.heaters}
        if "coolant_heater_core" in kinds and not (self.nodes.engine_coolant or self.nodes.heater_loop):
            raise ValueError("heaters: a coolant_heater_core needs nodes.engine_coolant or "
                             "nodes.heater_loop")
        if "electric_coolant_heater" in kinds and not (self.nodes.engine_coolant or self.nodes.heater_loop):
            raise ValueError("heaters: an electric_coolant_heater needs a coolant node")
        if self.nodes.catalyst and not self.nodes.engine_coolant:
            raise ValueError("nodes: a catalyst needs an engine (engine_coolant true)")
        return self

    @property
    def folder(self) -> Path | None:
        """Folder the spec was read from (set by :func:`load_vehicle`)."""
        return self._folder

    def heater_kinds(self) -> tuple[str, ...]:
        """Kinds of the vehicle's heaters, in file order."""
        return tuple(h.kind for h in self.heaters)

    def parameter_values(self) -> dict[str, float]:
        """Parameter values the vehicle sets [parameter units]: the geometry areas, the
        loads and the priors (the compiled kernel reads them per member)."""
        out = {"A_shell_m2": self.cabin.shell_area_m2,
               "A_mass_m2": self.cabin.interior_mass_area_m2,
               "Q_aux_W": self.loads.auxiliary_W,
               "q_occupant_W": self.loads.occupant_W}
        out.update({k: v.value for k, v in self.parameters.items()})
        return out


def _field_path(loc: Sequence[Any]) -> str:
    return ".".join(str(x) for x in loc) or "(top level)"


def _problem_and_fix(err: dict[str, Any]) -> tuple[str, str]:
    """(problem, fix) of one pydantic error, for a one-line message."""
    kind = err.get("type", "")
    msg = str(err.get("msg", "")).removeprefix("Value error, ")
    if kind == "extra_forbidden":
        return "unknown field", "remove it or correct its spelling ('thermid vehicle new' writes every field)"
    if kind == "missing":
        return "missing", "add it ('thermid vehicle new' writes a template with every field)"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return f"{err.get('input')!r} out of range", "give a value " + msg.removeprefix("Input should be ")
    if kind.startswith("literal"):
        return f"{err.get('input')!r} not allowed", msg.replace("Input should be", "use")
    if kind.endswith(("_type", "_parsing")):
        return f"{err.get('input')!r} has the wrong type", msg.replace("Input should be", "give")
    return msg, "correct the value"


def read_vehicle_file(path: str | Path) -> VehicleSpec:
    """Validate one ``vehicle.yaml``.

    Raises
    ------
    VehicleSpecError
        One line: the file, the field (dotted path) and the fix.
    """
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise VehicleSpecError(f"{p}: no such vehicle file; create it with 'thermid vehicle new'") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "YAML"
        raise VehicleSpecError(f"{p}: {where}: not valid YAML ({getattr(exc, 'problem', exc)}); "
                               "fix: correct the indentation or quoting there") from None
    if not isinstance(data, dict):
        raise VehicleSpecError(f"{p}: (top level): not a mapping of fields; fix: start from "
                               "'thermid vehicle new'")
    try:
        spec = VehicleSpec.model_validate(data)
    except ValidationError as exc:
        e = exc.errors()[0]
        k = exc.error_count() - 1
        more = f" ({k} more problem{'s' if k > 1 else ''} after this one)" if k else ""
        problem, fix = _problem_and_fix(e)
        raise VehicleSpecError(f"{p}: field {_field_path(e['loc'])}: {problem}; fix: {fix}{more}") from None
    if spec.name != p.parent.name:
        raise VehicleSpecError(f"{p}: field name: {spec.name!r} differs from the folder name "
                               f"{p.parent.name!r}; fix: make them equal")
    spec._folder = p.parent
    return spec


def vehicle_search_path(vehicles_dir: str | Path | None = None) -> list[Path]:
    """Folders searched for vehicles, first match wins: ``vehicles_dir``, then
    ``$THERMID_VEHICLES`` (``os.pathsep``-separated), then the built-in folder."""
    out: list[Path] = []
    if vehicles_dir is not None:
        out.append(Path(vehicles_dir))
    out += [Path(s) for s in os.environ.get(ENV_VEHICLES, "").split(os.pathsep) if s]
    out.append(BUILTIN_VEHICLES_DIR)
    return out


def find_vehicle_dir(name: str, vehicles_dir: str | Path | None = None) -> Path:
    """Folder of vehicle ``name`` (one holding ``vehicle.yaml`` or a CAN ``channels.yaml``).

    Raises
    ------
    ConfigError
        No such vehicle; the message lists the folders searched and the vehicles found.
    """
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise ConfigError(f"vehicle name {name!r} must be a plain folder name")
    path = vehicle_search_path(vehicles_dir)
    for root in path:
        d = root / name
        if (d / "vehicle.yaml").is_file() or (d / "channels.yaml").is_file():
            return d
    found = sorted({d.name for root in path if root.is_dir() for d in root.iterdir()
                    if (d / "vehicle.yaml").is_file() or (d / "channels.yaml").is_file()})
    raise ConfigError(f"unknown vehicle {name!r}; searched {', '.join(str(p) for p in path)}; "
                      f"found: {', '.join(found) or 'none'} (create one with 'thermid vehicle new')")


@lru_cache(maxsize=32)
def _load_cached(path: str, mtime_ns: int) -> VehicleSpec:
    return read_vehicle_file(path)


def load_vehicle(name: str, vehicles_dir: str | Path | None = None) -> VehicleSpec:
    """The validated :class:`VehicleSpec` of vehicle ``name`` (cached on path and mtime)."""
    d = find_vehicle_dir(name, vehicles_dir)
    f = d / "vehicle.yaml"
    if not f.is_file():
        raise VehicleSpecError(f"{f}: missing; vehicle {name!r} has a CAN map but no vehicle.yaml "
                               "(write one with 'thermid vehicle new')")
    return _load_cached(str(f), f.stat().st_mtime_ns)
