"""``thermid fit cabin|blower|heater-core``: thin shells over :mod:`thermid.ident`.

``fit_app`` is the typer sub-app behind ``thermid fit``; other areas add their commands
to it (``from thermid.cli.fit import fit_app`` then ``@fit_app.command("coolant")``).
Every command prints the fit's readable report and writes its JSON atomically
(deterministic bytes).
"""

from __future__ import annotations

from pathlib import Path

import typer

from thermid.cli._checks import checked_lake
from thermid.cli._errors import thermid_typer
from thermid.cli._options import (
    Blower,
    CapacityMargin,
    CoolantFlow,
    Free,
    FreeInitialStates,
    HeaterCoreFit,
    HeldOut,
    Lake,
    OutdoorSky,
    SensorLag,
    SensorTau,
    UaCoreNominal,
    VaryInitialStates,
    VehicleName,
    VehiclesDir,
    days_option,
    out_option,
    split_list,
)
from thermid.cli._ui import progress_callback, report_and_write, working
from thermid.errors import ConfigError

fit_app = thermid_typer(
    "fit", "Fit model parameters to lake days (cabin, blower, heater core, ...).")


def blower_curve(path: Path | None):
    """The blower curve of a blower fit file (``thermid fit blower``), ``None`` without one."""
    if path is None:
        return None
    from thermid.ident.blower_fit import blower_curve_from_json

    return blower_curve_from_json(path)


def _supply_air_mode(supply_air: str, ua_core_nominal: float | None, heater_core_fit: Path | None,
                     coolant_flow_kg_s: float | None, capacity_margin_k: float | None,
                     sensor_tau_s: float | None) -> str:
    """``"measured"`` or ``"heater_core"``; ConfigError for an inconsistent set of options."""
    mode = supply_air.replace("-", "_")
    if mode not in ("measured", "heater_core"):
        raise ConfigError(f"--supply-air must be 'measured' or 'heater-core', got {supply_air!r}")
    if ua_core_nominal is not None and heater_core_fit is not None:
        raise ConfigError("give --ua-core-nominal or --heater-core-fit, not both")
    if mode == "measured" and any(v is not None for v in (
            ua_core_nominal, heater_core_fit, coolant_flow_kg_s, capacity_margin_k)):
        raise ConfigError("--ua-core-nominal, --heater-core-fit, --coolant-flow-kg-s and "
                          "--capacity-margin-k need --supply-air heater-core")
    if sensor_tau_s is not None and not sensor_tau_s > 0:
        raise ConfigError(f"--sensor-tau-s must be > 0 s, got {sensor_tau_s}")
    return mode


def _outdoor_sky(outdoor_sky: str) -> str:
    """``"cloud"`` or ``"swinbank"``; ConfigError naming the option otherwise."""
    if outdoor_sky not in ("cloud", "swinbank"):
        raise ConfigError(f"--outdoor-sky must be 'cloud' or 'swinbank', got {outdoor_sky!r}")
    return outdoor_sky


@fit_app.command("cabin")
def fit_cabin_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every characterisation (thermal_mass) day in the lake"),
    out: Path = out_option("results/fits/cabin.json", "fit result JSON"),
    step_s: float = typer.Option(10.0, help="fit step [s] (1 Hz data averaged to it)"),
    model: Path = typer.Option(None, dir_okay=False,
                               help="model file (models/cabin.yaml): effects on, parameters "
                               "free or fixed with values and bounds, sensor lag, plug-in "
                               "effect files; the options below override it"),
    free: Free = None,
    sensor_lag: SensorLag = None,
    sensor_tau_s: SensorTau = None,
    vary_initial_states: VaryInitialStates = False,
    free_initial_states: FreeInitialStates = False,
    blower: Blower = None,
    validate: bool = typer.Option(True, "--validate/--no-validate", help="leave-one-day-out "
                                  "held-out metrics when fitting several days"),
    jobs: int = typer.Option(1, help="worker processes for the leave-one-day-out folds"),
    supply_air: str = typer.Option("measured", help="supply-air temperature the cabin model "
                                   "sees: 'measured', or 'heater-core' (the nominal heater "
                                   "core's eps-NTU supply temperature, Eq. (3.14)-(3.20), "
                                   "while the core runs at capacity, and the input "
                                   "core_heat_nominal_W [W] of the heater_core_fouling "
                                   "candidate)"),
    ua_core_nominal: UaCoreNominal = None,
    heater_core_fit: HeaterCoreFit = None,
    coolant_flow_kg_s: CoolantFlow = None,
    capacity_margin_k: CapacityMargin = None,
    vehicle: VehicleName = None,
    vehicles_dir: VehiclesDir = None,
    held_out: HeldOut = None,
    outdoor_sky: OutdoorSky = "cloud",
) -> None:
    """Cabin thermal masses and UA terms from characterisation days (§4.1, Table 4.1), or
    from every day of a --vehicle's cars.

    Precedence: an option given here overrides the --model file, which overrides the
    --vehicle file (effects by heater architecture, fixed values, priors, bounds, free
    set), which overrides the defaults."""
    from thermid.ident.cabin import ThermalMassFitter, fit_cabin, ua_core_from_fit, validate_cabin
    from thermid.ident.model_file import cabin_fit_plan, cabin_fitter_keywords, record_cabin_fit
    from thermid.vehicles.spec import load_vehicle

    mode = _supply_air_mode(supply_air, ua_core_nominal, heater_core_fit, coolant_flow_kg_s,
                            capacity_margin_k, sensor_tau_s)
    spec = None if vehicle is None else load_vehicle(vehicle, vehicles_dir)
    structure = cabin_fitter_keywords(model, free=split_list(free), sensor_lag=sensor_lag,
                                      sensor_tau_s=sensor_tau_s, vehicle=spec)
    plan = cabin_fit_plan(checked_lake(lake), days, structure.pop("effects", None),
                          vehicle=spec, held_out=split_list(held_out))
    fitter = ThermalMassFitter(
        **structure, effects=plan.effects, step_s=step_s,
        vary_initial_states=vary_initial_states, blower=blower_curve(blower), supply_air=mode,
        **({"initial_state_band_K": None} if free_initial_states else {}),
        ua_core_nominal_W_K=(ua_core_from_fit(heater_core_fit) if heater_core_fit is not None
                             else ua_core_nominal),
        coolant_mass_flow_kg_s=coolant_flow_kg_s, capacity_margin_K=capacity_margin_k,
        outdoor_sky_temp=_outdoor_sky(outdoor_sky))
    with progress_callback("fitting the cabin (all days, then one fold per day)") as tick:
        res = fit_cabin(lake, list(plan.days), fitter=fitter,
                        validate=validate and not plan.held_out, n_jobs=jobs, progress=tick)
        val = validate_cabin(lake, res, list(plan.held_out)) if plan.held_out else None
    report_and_write(record_cabin_fit(res, plan, vehicle=spec, validation=val), out)


@fit_app.command("blower")
def fit_blower_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every flow-bench day (a day with a flow-bench table)"),
    out: Path = out_option("results/fits/blower.json", "blower fit JSON"),
) -> None:
    """Blower volume flow per fan setting from flow-bench days (§2.4, §4.2, Fig. 4.2)."""
    from thermid.ident.lake_fits import fit_blower_from_lake

    with working("fitting the blower curve"):
        res = fit_blower_from_lake(checked_lake(lake), days)
    report_and_write(res, out)


@fit_app.command("heater-core")
def fit_heater_core_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every day with supply-air and heater-core inlet temperatures"),
    out: Path = out_option("results/fits/heater_core.json", "heater-core fit JSON"),
    blower: Path = typer.Option(None, exists=True, dir_okay=False,
                                help="blower fit JSON for every vehicle; default: each "
                                "vehicle's flow-bench days in the lake, else the default curve"),
    coolant_flow_kg_s: CoolantFlow = None,
) -> None:
    """Heater-core UA and effectiveness from supply-air and coolant temperatures (§3.6)."""
    from thermid.ident.lake_fits import fit_heater_core_from_lake

    with working("fitting the heater core"):
        res, notes = fit_heater_core_from_lake(checked_lake(lake), days,
                                               blower=blower_curve(blower),
                                               coolant_flow_kg_s=coolant_flow_kg_s)
    for line in notes:
        typer.echo(line)
    report_and_write(res, out)


def register(app: typer.Typer) -> None:
    """Add ``thermid fit ...`` (the :data:`fit_app` sub-app)."""
    app.add_typer(fit_app, name="fit")
