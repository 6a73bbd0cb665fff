"""``thermid fit coolant|catalyst|heater|compressor``: powertrain-side fits over lake days.

Days are picked by manifest scenario (``--days`` overrides); the last ``--holdout`` days
of the selection (two by default) are held out for validation. Each command prints a
readable report and writes its JSON atomically (FitResult JSON for the grey-box coolant
and catalyst cool-down fits, with held-out metrics).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import typer

from thermid.errors import FitError, ThermidError
from thermid.ident.cabin import day_hash


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(1)


def _select(lake: Path, days: str | None, scenarios: tuple[str, ...], holdout: int):
    from thermid.ident.cabin import _parse_days, lake_days, load_day

    keys = _parse_days(days)
    keys = keys if keys is not None else lake_days(lake, scenarios)
    if not keys:
        raise FitError(f"no day of scenarios {list(scenarios)} in {lake}; ingest some or pass --days")
    frames, reps = {}, {}
    for v, t in keys:
        df, rep = load_day(lake, v, t)
        frames[f"{v}/{t}"], reps[f"{v}/{t}"] = df.reset_index(drop=True), rep
    ids = list(frames)
    n_hold = min(max(holdout, 0), max(len(ids) - 1, 0))
    fit_ids, held_ids = ids[: len(ids) - n_hold], ids[len(ids) - n_hold:]
    return frames, reps, fit_ids, held_ids


def fit_coolant_cmd(
    lake: Path = typer.Option(Path("lake"), help="lake root folder"),
    days: str = typer.Option(None, help="comma-separated '<vehicle>/<test_day>'; default: every "
                             "coolant_cruise and cold_mtudc day"),
    out: Path = typer.Option(Path("results/fits/coolant.json"), help="fit result JSON"),
    holdout: int = typer.Option(2, help="last N selected days held out for validation"),
    effect: str = typer.Option(None, help="comma-separated optional effects, e.g. coolant_loss_blower"),
) -> None:
    """Coolant model, Eq. (3.13): alpha and the heat-loss lookup tables (§3.3, §4.4)."""
    from thermid.ident.coolant import COOLANT_SCENARIOS, CoolantFitter, coolant_problem, pooled_mae

    try:
        frames, reps, fit_ids, held_ids = _select(lake, days, COOLANT_SCENARIOS, holdout)
        extra = tuple(e.strip() for e in effect.split(",") if e.strip()) if effect else ()
        probs = {d: coolant_problem(d, frames[d], extra_effects=extra, data_hash=day_hash(reps[d]))
                 for d in frames}
        fitter = CoolantFitter(extra_effects=extra)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # they are in the report and the JSON
            fitter.fit([probs[d] for d in fit_ids])
            res = fitter.validate([probs[d] for d in held_ids]) if held_ids else fitter.result_
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    typer.echo(res.report())
    if held_ids:
        typer.echo(f"held-out MAE (pooled) = {pooled_mae(res.heldout_metrics, 'coolant_temp_degC'):.3f} degC")
    res.to_json(out)
    typer.echo(f"wrote {out}")


def fit_catalyst_cmd(
    lake: Path = typer.Option(Path("lake"), help="lake root folder"),
    days: str = typer.Option(None, help="comma-separated '<vehicle>/<test_day>'; default: every "
                             "catalyst day"),
    out: Path = typer.Option(Path("results/fits/catalyst.json"), help="fit result JSON"),
    holdout: int = typer.Option(2, help="last N selected days held out for validation"),
) -> None:
    """Catalyst model: h(ambient, speed) of Eq. (3.21) and C1-C8 of Eq. (3.22) (§3.7, §4.5)."""
    from dataclasses import replace

    from thermid.ident.catalyst import CATALYST_SCENARIOS, CatalystFitter

    try:
        frames, reps, fit_ids, held_ids = _select(lake, days, CATALYST_SCENARIOS, holdout)
        fitter = CatalystFitter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fitter.fit({d: frames[d] for d in fit_ids}, {d: day_hash(reps[d]) for d in fit_ids})
            if held_ids:
                fitter.validate({d: frames[d] for d in held_ids})
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    res = replace(fit.cooldown, heldout_metrics={d: {"catalyst_temp_degC": m["all"],
                                                     "catalyst_temp_degC_heatup": m["heatup"],
                                                     "catalyst_temp_degC_cooldown": m["cooldown"]}
                                                 for d, m in fit.heldout.items()})
    res.settings = {**res.settings, "heatup_fit": fit.heatup.to_dict()}
    res.parameters = res.parameters.merged(fit.heatup.parameters().items_)
    typer.echo(res.report())
    typer.echo("[[Heat-up, Eq. (3.22)]] " + ", ".join(f"{k} = {v:.5g}" for k, v in fit.heatup.values.items()))
    typer.echo(f"    stage RMSE: activation {fit.heatup.rmse_stage1_K:.3f} K, exothermic "
               f"{fit.heatup.rmse_stage2_K:.3f} K")
    for w in fit.heatup.warnings:
        typer.echo(f"    warning: {w}")
    if held_ids:
        typer.echo(f"held-out MAE (pooled): all {fit.heldout_mae('all'):.3f} degC, heat-up "
                   f"{fit.heldout_mae('heatup'):.3f} degC, cool-down {fit.heldout_mae('cooldown'):.3f} degC")
    res.to_json(out)
    typer.echo(f"wrote {out}")


def fit_heater_cmd(
    lake: Path = typer.Option(Path("lake"), help="lake root folder"),
    days: str = typer.Option(None, help="comma-separated '<vehicle>/<test_day>'; default: every "
                             "cold_mtudc day"),
    out: Path = typer.Option(Path("results/fits/heater.json"), help="heater rules JSON"),
    holdout: int = typer.Option(2, help="last N selected days held out for the energy check"),
) -> None:
    """Cabin heater rules (§3.4, Table 5.1) and cumulative heater energy (Fig. 4.11)."""
    from thermid.ident.heater_rules import (
        HEATER_SCENARIOS,
        recover_heater_rules,
        validate_heater_energy,
    )
    from thermid.ident.results import write_json_atomic

    try:
        frames, reps, fit_ids, held_ids = _select(lake, days, HEATER_SCENARIOS, holdout)
        rules = recover_heater_rules({d: frames[d] for d in fit_ids})
        sp = {d: float(reps[d].get("manifest", {}).get("setpoint_degC", 22.0)) for d in held_ids}
        validate_heater_energy(rules, {d: frames[d] for d in held_ids}, setpoints=sp)
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    typer.echo(rules.report())
    d = rules.to_dict()
    d["days"] = [{"id": i, "hash": day_hash(reps[i])} for i in fit_ids]
    write_json_atomic(out, d)
    typer.echo(f"wrote {out}")


def fit_compressor_cmd(
    lake: Path = typer.Option(Path("lake"), help="lake root folder"),
    days: str = typer.Option(None, help="comma-separated '<vehicle>/<test_day>'; default: every "
                             "hot_ac and anl_dyno day"),
    out: Path = typer.Option(Path("results/fits/compressor.json"), help="identification JSON"),
    network: Path = typer.Option(Path("results/fits/compressor_net.npz"),
                                 help="saved network (.npz + .json) for thermid.sim"),
    holdout: int = typer.Option(1, help="last N selected days held out for the energy check"),
    inputs: str = typer.Option(None, help="comma-separated network inputs; default: chosen by "
                               "residual correlation"),
    cv_runs: int = typer.Option(10, help="repeated trainings (Fig. 3.10)"),
    seed: int = typer.Option(0, help="seed of the split and initial weights"),
) -> None:
    """A/C compressor network (§3.8, §4.7): LM vs Adam, regression R, cross-validation."""
    from thermid.ident.compressor import COMPRESSOR_SCENARIOS, identify_compressor
    from thermid.ident.results import write_json_atomic

    try:
        frames, reps, fit_ids, held_ids = _select(lake, days, COMPRESSOR_SCENARIOS, holdout)
        names = [s.strip() for s in inputs.split(",") if s.strip()] if inputs else None
        ident = identify_compressor({d: frames[d] for d in fit_ids}, {d: frames[d] for d in held_ids},
                                    inputs=names, seed=seed, n_cv=cv_runs, save_to=network)
    except (ThermidError, FileNotFoundError) as exc:
        _fail(exc)
    typer.echo(ident.report())
    d = ident.to_dict()
    d["days"] = [{"id": i, "hash": day_hash(reps[i])} for i in fit_ids]
    write_json_atomic(out, d)
    typer.echo(f"wrote {out} and {network}")


def register(app: typer.Typer) -> None:
    """Add ``coolant``, ``catalyst``, ``heater`` and ``compressor`` to ``thermid fit``."""
    from thermid.cli_fit import fit_app

    fit_app.command("coolant")(fit_coolant_cmd)
    fit_app.command("catalyst")(fit_catalyst_cmd)
    fit_app.command("heater")(fit_heater_cmd)
    fit_app.command("compressor")(fit_compressor_cmd)
