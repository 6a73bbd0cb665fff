"""Options shared by several commands, each declared once (``lake: Lake = Path("lake")``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

Lake = Annotated[Path, typer.Option(help="lake root folder")]
"""``--lake``: the lake root (``thermid ingest`` writes it)."""

Days = Annotated[str | None, typer.Option(help="comma-separated '<vehicle>/<test_day>'; "
                                          "default the fit's days")]
"""``--days`` of the commands that replay a fit's days."""

FitFile = Annotated[Path, typer.Option(exists=True, dir_okay=False, help="fit result JSON")]
"""``--fit``: a fit result file (``thermid fit ...``)."""

Vehicle = Annotated[str | None, typer.Option(help="vehicle of a per-vehicle fit file (`thermid "
                                             "fit coolant|catalyst`); default its first vehicle")]
"""``--vehicle`` of the commands that read a per-vehicle fit file."""

EffectFiles = Annotated[list[Path] | None, typer.Option(exists=True, dir_okay=False,
                                                        help="user effect file(s) the fit uses "
                                                        "or extra candidates")]
"""``--effect-file`` (repeatable): user Python files registering effects."""

Blower = Annotated[Path | None, typer.Option(exists=True, dir_okay=False,
                                             help="blower fit JSON (thermid fit blower); "
                                             "default curve")]
"""``--blower``: a blower fit file."""


def days_option(default: str) -> Any:
    """A ``--days`` option: comma-separated ``'<vehicle>/<test_day>'``, ``default`` saying
    which days are used without it."""
    return typer.Option(None, help=f"comma-separated '<vehicle>/<test_day>'; default: {default}")


def split_list(text: str | None) -> tuple[str, ...]:
    """``"a, b,,c"`` -> ``("a", "b", "c")``; ``None`` or ``""`` -> ``()``."""
    return tuple(s.strip() for s in (text or "").split(",") if s.strip())


VehicleName = Annotated[str | None, typer.Option(
    "--vehicle", help="vehicle model (thermid/vehicles/<name>/vehicle.yaml or a user folder): "
    "its effects by heater architecture, fixed values [their units], priors, bounds and "
    "free set; default none (the Volt defaults)")]
"""``--vehicle`` of the commands that build a model from a vehicle file."""

VehiclesDir = Annotated[Path | None, typer.Option(
    help="user vehicle folder searched before $THERMID_VEHICLES and the built-in vehicles")]
"""``--vehicles-dir``: where user vehicles live (:func:`thermid.vehicles.spec.vehicle_search_path`)."""


# ---------------------------------------------------------------- the cabin fit's structure
Free = Annotated[str | None, typer.Option(
    help="comma-separated free parameters; default the model file's, else the vehicle's, "
    "else C_i,C_m,C_w,UA_ew")]
"""``--free`` of ``thermid fit cabin``."""

SensorLag = Annotated[bool | None, typer.Option(
    "--sensor-lag/--no-sensor-lag", help="fit through a first-order sensor lag; default the "
    "model file's, else off")]
"""``--sensor-lag/--no-sensor-lag``."""

SensorTau = Annotated[float | None, typer.Option(
    help="time constant of that lag [s], held fixed (implies --sensor-lag; list tau_sensor_s "
    "in --free to fit it from this start); e.g. 20 for the EasyLog probes")]
"""``--sensor-tau-s`` [s]."""

VaryInitialStates = Annotated[bool, typer.Option(
    help="interior-mass and wall start temperatures [degC] free per day (a car that was not "
    "soaked); default T_m0 = T_w0 = T_i0")]
"""``--vary-initial-states``."""

FreeInitialStates = Annotated[bool, typer.Option(
    help="initial states not bounded to +-3 K [K] of the first measurement")]
"""``--free-initial-states``."""

UaCoreNominal = Annotated[float | None, typer.Option(
    help="nominal heater-core UA [W/K] for --supply-air heater-core; default the simulator's "
    "UA_core_W_K (260 W/K)")]
"""``--ua-core-nominal`` [W/K]."""

HeaterCoreFit = Annotated[Path | None, typer.Option(
    exists=True, dir_okay=False, help="heater-core fit JSON (thermid fit heater-core) whose "
    "UA [W/K] is the nominal one")]
"""``--heater-core-fit``: a heater-core fit file."""

CoolantFlow = Annotated[float | None, typer.Option(
    help="coolant mass flow through the heater core [kg/s] for --supply-air heater-core (fit "
    "cabin) and for the heater-core fit; default the simulator's m_coolant_core_kg_s")]
"""``--coolant-flow-kg-s`` [kg/s]."""

CapacityMargin = Annotated[float | None, typer.Option(
    help="core at capacity while the cabin is more than this below its set-point [K]; "
    "default 3")]
"""``--capacity-margin-k`` [K]."""

HeldOut = Annotated[str | None, typer.Option(
    help="comma-separated held-out '<vehicle>/<test_day>' days or patterns ('*cold_drive_0'): "
    "not fitted, their held-out metrics and baselines go into the fit (instead of "
    "leave-one-day-out) and thermid validate replays them")]
"""``--held-out`` of ``thermid fit cabin``."""

OutdoorSky = Annotated[str, typer.Option(
    help="sky of outdoor days: 'cloud' (Swinbank's clear sky corrected for the cloud cover "
    "the logged GHI implies) or 'swinbank' (always clear; UA_ew absorbs the error on "
    "overcast days)")]
"""``--outdoor-sky`` of ``thermid fit cabin``."""


# ---------------------------------------------------------------- the per-vehicle fits
FitVehicles = Annotated[str | None, typer.Option(
    "--vehicle", help="comma-separated vehicle ids to fit; default: each vehicle in the lake "
    "separately")]
"""``--vehicle`` of ``thermid fit coolant|catalyst|heater``."""

Pooled = Annotated[bool, typer.Option(
    "--pooled", help="fit every selected vehicle together as one parameter set (fleet average)")]
"""``--pooled``."""

HoldoutDays = Annotated[str | None, typer.Option(
    help="comma-separated held-out test days, '<test_day>' (every vehicle that has it) or "
    "'<vehicle>/<test_day>'; overrides --holdout")]
"""``--holdout-days``."""


def holdout_option(default: int, what: str) -> Any:
    """A ``--holdout N`` option: per vehicle, the last ``N`` days of ``what`` held out."""
    return typer.Option(default, help=f"per vehicle: the last N {what} held out")


def out_option(default: str, what: str) -> Any:
    """An ``--out`` option: the JSON (or file) ``what`` written at ``default``."""
    return typer.Option(Path(default), help=what)
