"""``thermid fit coolant|catalyst|heater|compressor``: powertrain-side fits over lake days.

Days are picked by manifest scenario (``--days`` overrides). The coolant, catalyst and
heater fits run **per vehicle** (each vehicle's own parameters; ``--pooled`` fits the
fleet as one) and hold out, per vehicle, the last ``--holdout`` days of the validation
scenario (``--holdout-days`` names them instead); the rule is in
:mod:`thermid.ident.vehicle_fits`. Each command prints a readable report per vehicle,
the held-out metrics per vehicle and pooled, and writes one JSON
(``kind = thermid.vehicle_fits``: a per-vehicle mapping of results, merged metrics and
series) atomically. The compressor network keeps its fleet-wide split (last
``--holdout`` days).
"""

from __future__ import annotations

from pathlib import Path

import typer

from thermid.cli._deferred import CATALYST_SENSOR_TAU_S
from thermid.cli._options import (
    Blower,
    FitVehicles,
    HoldoutDays,
    Lake,
    Pooled,
    days_option,
    holdout_option,
    out_option,
)
from thermid.errors import ThermidError


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(1)


def _names(text: str | None) -> list[str]:
    return [h.strip() for h in (text or "").split(",") if h.strip()]


def _fit_vehicles(fitter, lake, days, scenarios, out, *, split, model, reference, channel,
                  summary, configure=None):
    """Split the lake days, run :func:`thermid.ident.vehicle_fits.fit_per_vehicle`, print
    each vehicle's report and ``summary(document, groups, rule)``'s lines, write ``out``."""
    from thermid.cli._ui import progress_callback
    from thermid.ident.results import write_json_atomic
    from thermid.ident.vehicle_fits import fit_per_vehicle, lake_split

    vehicle, pooled, holdout, holdout_days, holdout_scenarios = split
    try:
        sel, groups, rule = lake_split(lake, days, scenarios, vehicles=_names(vehicle) or None,
                                       pooled=pooled, holdout=holdout,
                                       holdout_days=_names(holdout_days),
                                       holdout_scenarios=holdout_scenarios)
        with progress_callback(f"fitting the {model} per vehicle") as tick:
            fits = fit_per_vehicle(fitter, sel, groups, model=model, reference=reference,
                                   rule=rule, channel=channel, configure=configure,
                                   progress=tick)
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    typer.echo("\n".join([*fits.texts.values(), *summary(fits.document, groups, rule)]))
    write_json_atomic(out, fits.document)
    typer.echo(f"wrote {out}")


def fit_coolant_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every coolant_cruise, cold_mtudc and catalyst day"),
    out: Path = out_option("results/fits/coolant.json", "per-vehicle fit JSON"),
    vehicle: FitVehicles = None,
    pooled: Pooled = False,
    holdout: int = holdout_option(1, "cold_mtudc days (test-day order), for validation"),
    holdout_days: HoldoutDays = None,
    effect: str = typer.Option(None, help="comma-separated optional effects, e.g. coolant_loss_blower"),
    blower: Blower = None,
) -> None:
    """Coolant model, Eq. (3.13): alpha and the heat-loss lookup tables (§3.3, §4.4), per vehicle.

    The heater-core draw of each vehicle's days takes that vehicle's blower curve, fitted
    on its flow-bench days in the lake (§2.4; the default curve for a vehicle without
    one), or the --blower fit for every vehicle; the fit result records it by value."""
    from thermid.cli.fit import blower_curve
    from thermid.ident.coolant import COOLANT_SCENARIOS, CoolantFitter
    from thermid.ident.days import day_vehicle
    from thermid.ident.lake_fits import vehicle_blower_curves
    from thermid.ident.vehicle_fits import heldout_lines

    given = blower_curve(blower)
    notes: list[str] = []

    def with_blower(fitter, group):
        cars = sorted({day_vehicle(d) for d in group.fit + group.heldout})
        if given is not None:
            return fitter.set_params(blower={v: given for v in cars})
        curves, rel = vehicle_blower_curves(lake, cars)
        notes.extend(f"blower curve of {v}: {curves[v].source} (relative stderr {rel[v]:.2%})"
                     for v in cars)
        return fitter.set_params(blower=curves)

    _fit_vehicles(CoolantFitter(extra_effects=tuple(_names(effect))), lake, days, COOLANT_SCENARIOS,
                  out, split=(vehicle, pooled, holdout, holdout_days, ("cold_mtudc",)),
                  model="coolant", reference="Eq. (3.13), §3.3, §4.4", channel="coolant_temp_degC",
                  summary=lambda d, g, r: [*notes, *heldout_lines(d, "coolant_temp_degC")],
                  configure=with_blower)


def fit_catalyst_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every catalyst day"),
    out: Path = out_option("results/fits/catalyst.json", "per-vehicle fit JSON"),
    vehicle: FitVehicles = None,
    pooled: Pooled = False,
    holdout: int = holdout_option(2, "catalyst days (test-day order; two operating "
                                  "conditions, §4.5)"),
    holdout_days: HoldoutDays = None,
    sensor_tau_s: float = typer.Option(CATALYST_SENSOR_TAU_S, help="catalyst thermocouple time constant [s] "
                                       "(the model predicts the lagged reading; 0 = no lag)"),
) -> None:
    """Catalyst model: h(ambient, speed) of Eq. (3.21) and C1-C8 of Eq. (3.22) (§3.7, §4.5), per vehicle."""
    from thermid.ident.catalyst import CATALYST_OUTPUT as CH
    from thermid.ident.catalyst import CATALYST_SCENARIOS, CatalystFitter
    from thermid.ident.vehicle_fits import heldout_lines

    def summary(d, groups, rule):
        return [line for c, what in ((CH, "whole day"), (f"{CH}_heatup", "engine on"),
                                     (f"{CH}_cooldown", "engine off"))
                for line in heldout_lines(d, c, label=f"MAE ({what})")]

    _fit_vehicles(CatalystFitter(sensor_tau_s=sensor_tau_s), lake, days, CATALYST_SCENARIOS, out,
                  split=(vehicle, pooled, holdout, holdout_days, CATALYST_SCENARIOS),
                  model="catalyst", reference="Eqs. (3.21)-(3.22), §3.7, §4.5", channel=CH,
                  summary=summary)


def fit_heater_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every cold_mtudc day"),
    out: Path = out_option("results/fits/heater.json", "per-vehicle heater rules JSON"),
    vehicle: FitVehicles = None,
    pooled: Pooled = False,
    holdout: int = holdout_option(1, "cold_mtudc days (test-day order), for the energy check"),
    holdout_days: HoldoutDays = None,
    coolant_fit: Path = typer.Option(None, help="per-vehicle coolant fit JSON (thermid fit coolant): "
                                     "each held-out drive is predicted with its vehicle's coolant "
                                     "parameters; default: the simulator defaults"),
) -> None:
    """Cabin heater rules (§3.4, Table 5.1) and cumulative heater energy (Fig. 4.11), per vehicle."""
    from thermid.ident.coolant import coolant_blower
    from thermid.ident.heater_rules import HEATER_SCENARIOS, HeaterRulesFitter, energy_error_lines
    from thermid.ident.vehicle_fits import FLEET, read_vehicle_fits, vehicle_values

    try:
        cool = read_vehicle_fits(coolant_fit) if coolant_fit is not None else None
    except ThermidError as exc:
        _fail(exc)

    def with_coolant(fitter, group):
        if cool is None:
            return fitter
        fits = cool.get("vehicles") or {}
        res = fits.get(group.group) or fits.get(FLEET) or {}
        return fitter.set_params(coolant_parameters=vehicle_values(cool, group.group),
                                 coolant_source=str(coolant_fit), vehicle=group.group,
                                 coolant_blower=coolant_blower(res.get("settings") or {}, group.group))

    _fit_vehicles(HeaterRulesFitter(), lake, days, HEATER_SCENARIOS, out,
                  split=(vehicle, pooled, holdout, holdout_days, HEATER_SCENARIOS), model="heater",
                  reference="§3.4, §4.6, Table 5.1, Fig. 4.11", channel="heater_power_W",
                  summary=lambda d, groups, rule: energy_error_lines(
                      d["metrics"]["heldout"], {g.group: g.heldout for g in groups}, rule),
                  configure=with_coolant)


def fit_compressor_cmd(
    lake: Lake = Path("lake"),
    days: str = days_option("every hot_ac and anl_dyno day"),
    out: Path = out_option("results/fits/compressor.json", "identification JSON"),
    network: Path = typer.Option(Path("results/fits/compressor_net.npz"),
                                 help="saved network (.npz + .json) for thermid.sim"),
    holdout: int = typer.Option(1, help="last N selected days held out for the energy check"),
    inputs: str = typer.Option(None, help="comma-separated network inputs; default: chosen by "
                               "residual correlation"),
    cv_runs: int = typer.Option(10, help="repeated trainings (Fig. 3.10)"),
    seed: int = typer.Option(0, help="seed of the split and initial weights"),
) -> None:
    """A/C compressor network (§3.8, §4.7): LM vs Adam, regression R, cross-validation."""
    from thermid.ident.compressor import COMPRESSOR_SCENARIOS, CompressorFitter
    from thermid.ident.results import write_json_atomic
    from thermid.ident.vehicle_fits import select_days

    try:
        sel = select_days(lake, days, COMPRESSOR_SCENARIOS)
        ids = list(sel)  # fleet-wide split: the last `holdout` selected days are held out
        n_hold = min(max(holdout, 0), max(len(ids) - 1, 0))
        fit_ids, held_ids = ids[: len(ids) - n_hold], ids[len(ids) - n_hold:]
        fitter = CompressorFitter(inputs=_names(inputs) or None, seed=seed, n_cv=cv_runs,
                                  save_to=network)
        fitter.fit([sel[d] for d in fit_ids]).validate([sel[d] for d in held_ids])
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    typer.echo(fitter.report())
    write_json_atomic(out, fitter.result_dict())
    typer.echo(f"wrote {out} and {network}")


def register(app: typer.Typer) -> None:
    """Add ``coolant``, ``catalyst``, ``heater`` and ``compressor`` to ``thermid fit``."""
    from thermid.cli.fit import fit_app

    fit_app.command("coolant")(fit_coolant_cmd)
    fit_app.command("catalyst")(fit_catalyst_cmd)
    fit_app.command("heater")(fit_heater_cmd)
    fit_app.command("compressor")(fit_compressor_cmd)
