"""``thermid compare | diagnose | extend | history``: thin shells over :mod:`thermid.ident.diagnose`.

Every command rebuilds the lake days of a fit result (:func:`~thermid.ident.diagnose.lakefit.fit_days`:
the fit's days unless ``--days``, its effects and parameter values), prints a readable
table and writes deterministic JSON (sorted keys, no timestamps). The fit may be a cabin
fit (``thermid fit cabin``), a coolant fit (``thermid fit coolant``, Eq. (3.13)) or a
catalyst cool-down fit (``thermid fit catalyst``, Eq. (3.21)); the candidates are those
of the measured node's family. A fit made on other data than the lake holds is refused
(:func:`~thermid.ident.provenance.check_fit_lake`).
"""

from __future__ import annotations

from pathlib import Path

import typer

from thermid.cli._checks import checked_lake
from thermid.cli._options import Days, EffectFiles, FitFile, Lake, Vehicle, VehiclesDir
from thermid.cli._ui import console, working
from thermid.errors import ConfigError

_FIT = Path("results/fits/cabin.json")


def _save_figures(figs: dict, folder: Path, prefix: str) -> None:
    from thermid.reports.style import save_figure

    for name, fig in figs.items():
        for p in save_figure(fig, Path(folder) / f"{prefix}{name}", formats=("svg",)):
            typer.echo(f"wrote {p}")


def compare_cmd(
    lake: Lake = Path("lake"),
    fit: FitFile = _FIT,
    vehicle: Vehicle = None,
    days: Days = None,
    k: int = typer.Option(6, help="k-step-ahead horizon [samples of the fit step]"),
    out: Path = typer.Option(Path("results/diagnosis/compare_cabin.json"), help="comparison JSON"),
    effect_file: EffectFiles = None,
    vehicles_dir: VehiclesDir = None,
) -> None:
    """Model against measurement: free-run and k-step fit %, RMSE, MAE, bias per channel."""
    from thermid.ident.diagnose.compare import compare
    from thermid.ident.diagnose.lakefit import fit_days
    from thermid.ident.diagnose.workflow import load_effect_files
    from thermid.ident.results import write_json_atomic

    load_effect_files(effect_file)
    with working("comparing"):
        fd = fit_days(checked_lake(lake, fit, vehicles_dir), fit, days, vehicle)
        cmp = compare(fd.problems, fd.values, fd.template, k=k)
    console().print(cmp.table())
    write_json_atomic(out, cmp.to_dict())
    typer.echo(f"wrote {out}")


def _diagnosis_table(dg):
    from rich.markup import escape
    from rich.table import Table

    t = Table(title="candidate effects: view (a) score test | (b) Kalman smoother | (c) xcorr")
    for col in ("#", "candidate", "(a) drop %", "(a) p Holm", "(a) beta", "(b) rank", "(b) R2",
                "(b) estimate", "(c) rank", "(c) |ccf|", "(c) lag"):
        t.add_column(col, justify="left" if col == "candidate" else "right")

    def f(x, spec):
        return "-" if x is None else format(x, spec)

    for r in dg.rows:
        t.add_row(str(r["rank_a"]), escape(r["candidate"]),
                  f(100 * r["score_predicted_share"], ".1f"), f(r["score_p_holm"], ".2g"),
                  escape(f"{r['score_beta_hat']:.3g} {r['unit']}".strip()),
                  f(r.get("rank_b"), "d"), f(r.get("kf_r2"), ".3f"),
                  f(r.get("kf_parameter_estimate"), ".3g"), f(r.get("rank_c"), "d"),
                  f(r.get("xcorr_max_abs_ccf"), ".3f"), f(r.get("xcorr_lag_samples"), "d"))
    return t


def diagnose_cmd(
    lake: Lake = Path("lake"),
    fit: FitFile = _FIT,
    vehicle: Vehicle = None,
    days: Days = None,
    out: Path = typer.Option(Path("results/diagnosis/cabin.json"), help="diagnosis JSON"),
    figures: Path = typer.Option(None, help="folder for the SVG figures (none if not given)"),
    window_s: float = typer.Option(1800.0, help="segment window [s]"),
    effect_file: EffectFiles = None,
    heldout: str = typer.Option(
        "auto", help="held-out '<vehicle>/<test_day>' days (comma-separated) whose error is "
                     "localised beside the fit days'; 'auto': every other lake day the model "
                     "runs on; 'none': fit days only"),
    also: list[Path] = typer.Option(
        None, exists=True, dir_okay=False,
        help="another model's fit file (e.g. results/fits/coolant.json) whose fit and held-out "
             "segments are ranked with this one's (repeatable)"),
    effect_out: Path = typer.Option(
        None, help="plug-in effect file of the data-driven proposal; default <out stem>_effect.py "
                   "beside --out (written only when a logged signal explains the unknown heat flow)"),
    vehicles_dir: VehiclesDir = None,
) -> None:
    """Localise the model error, rank the missing effects three ways and explain the unknown
    heat flow by every logged channel."""
    from thermid.ident.diagnose.workflow import diagnose_fit
    from thermid.ident.model_file import fit_settings, vehicle_scope_note
    from thermid.ident.results import write_json_atomic

    for other in also or ():  # each model ranked beside this one is rebuilt too
        checked_lake(lake, other, vehicles_dir)
    scope = vehicle_scope_note(fit_settings(fit))  # a BEV fit: the cabin only
    with working("diagnosing"):
        res = diagnose_fit(checked_lake(lake, fit, vehicles_dir), fit, days, vehicle, window_s=window_s,
                           effect_files=effect_file or (),
                           heldout=None if heldout == "none" else heldout, also=also or ())
    con = console()
    if scope is not None:
        con.print(scope, markup=False)
    con.print("worst segments (fit and held-out days, every model and vehicle looked at)",
              style="bold")
    for s in res.segments:
        con.print(f"  {s.sentence()}  (rmse {s.rmse:.3f})", markup=False)
    con.print(f"residual whiteness: Ljung-Box p = {res.whiteness.ljung_box_p:.2g}, "
              f"{100 * res.whiteness.fraction_outside:.0f} % of lags outside the white-noise bound")
    con.print(_diagnosis_table(res.diagnosis))
    for s in res.diagnosis.statements:
        con.print(f"- {s}", markup=False)
    v = res.verdict
    con.print("verdict" + (f" ({v['source']}): {v['answer']}" if v["answer"] else ": none"),
              style="bold", markup=False)
    con.print(v["statement"], markup=False)
    write_json_atomic(out, res.to_dict(fit, vehicle))
    typer.echo(f"wrote {out}")
    eff = res.write_effect(effect_out or out.with_name(f"{out.stem}_effect.py"))
    if eff is not None:
        typer.echo(f"wrote {eff} (thermid extend --effect-file {eff})")
    if figures is not None:
        _save_figures(res.figures(), figures, "diagnosis_")


def _before_after_table(ext):
    from rich.table import Table

    b, a = ext.before, ext.after
    t = Table(title=f"add {ext.candidate.name} ({ext.candidate.form})")
    for c in ("", "before", "after"):
        t.add_column(c, justify="right")
    t.add_row("SSE [K2]", f"{b['sse']:.4g}", f"{a['sse']:.4g}")
    t.add_row("RMSE [K]", f"{b['rmse']:.4f}", f"{a['rmse']:.4f}")
    if "heldout_rmse" in b:
        t.add_row("held-out RMSE [K]", f"{b['heldout_rmse']:.4f}", f"{a['heldout_rmse']:.4f}")
    t.add_row("AIC", f"{b['aic']:.2f}", f"{a['aic']:.2f}")
    t.add_row("BIC", f"{b['bic']:.2f}", f"{a['bic']:.2f}")
    t.add_row("Ljung-Box p", f"{b['whiteness']['ljung_box_p']:.2g}",
              f"{a['whiteness']['ljung_box_p']:.2g}")
    return t


def extend_cmd(
    lake: Lake = Path("lake"),
    fit: FitFile = _FIT,
    vehicle: Vehicle = None,
    effect: str = typer.Option(None, help="candidate or registered effect to add"),
    effect_file: Path = typer.Option(None, exists=True, dir_okay=False,
                                     help="user Python file registering the effect"),
    days: Days = None,
    heldout: str = typer.Option(None, help="comma-separated held-out '<vehicle>/<test_day>'"),
    start_value: float = typer.Option(None, help="start of the new parameter; default nominal"),
    out: Path = typer.Option(Path("results/fits/cabin_ext.json"), help="new fit result JSON"),
    lineage: Path = typer.Option(Path("results/lineage.jsonl"), help="lineage JSON Lines file"),
    why: str = typer.Option("", help="the diagnosis behind the change (for the lineage)"),
    figures: Path = typer.Option(None, help="folder for the before/after SVG (none if not given)"),
    accept: bool = typer.Option(False, help="write an accepted extension into the --model "
                                "file (effect on, its parameter free from the estimate, a "
                                "plug-in effect file copied beside it with its SHA-256)"),
    model: Path = typer.Option(Path("models/cabin.yaml"), dir_okay=False,
                               help="model file that --accept writes"),
    force: bool = typer.Option(False, help="with --accept: write a rejected extension too"),
    vehicles_dir: VehiclesDir = None,
) -> None:
    """Add one effect, refit warm-started, compare before and after, record the decision.

    With --accept an accepted extension is written into the model file, so that
    `dvc repro` refits the extended model; a rejected one only with --force."""
    from thermid.ident.diagnose.workflow import extend_fit
    from thermid.ident.model_file import read_model_file

    if accept:
        read_model_file(model)  # a bad model file fails before the refit, not after
        _check_cabin_fit(fit, model)

    if effect is None and effect_file is None:
        raise ConfigError("no effect to add — thermid extend — give --effect NAME or "
                          "--effect-file path.py")
    with working(f"adding {effect or effect_file} and refitting"):
        ext, res = extend_fit(checked_lake(lake, fit, vehicles_dir), fit, effect, effect_file=effect_file,
                              days=days, heldout=heldout, vehicle=vehicle,
                              start_value=start_value, lineage=lineage, why=why)
    con = console()
    con.print(_before_after_table(ext))
    p = res[ext.candidate.parameter]
    con.print(f"{p.name} = {p.value:.4g} {p.unit}; dAIC = {ext.delta_aic:.2f}, "
              f"dBIC = {ext.delta_bic:.2f}, LR = {ext.lr_statistic:.3g} (p = {ext.lr_p_value:.2g})",
              markup=False)
    con.print(f"{'accepted' if ext.accepted else 'rejected'}: {ext.reason}", markup=False)
    res.to_json(out)
    typer.echo(f"wrote {out}")
    typer.echo(f"lineage: {lineage}")
    if accept:
        _accept(ext, res, model, force, effect_file)
    if figures is not None:
        from thermid.ident.diagnose.figures import extension_figure

        _save_figures({ext.candidate.name: extension_figure(ext)}, figures, "extend_")


def _check_cabin_fit(fit: Path, model: Path) -> None:
    """ConfigError unless ``fit`` is a cabin fit (the model files are cabin models)."""
    from thermid.ident.results import FitResult

    if "cabin" not in FitResult.from_json(fit).settings:
        raise ConfigError(f"--accept writes the cabin model file {model}, but {fit} is not a "
                          "cabin fit (thermid fit cabin); leave out --accept")


def _accept(ext, res, model: Path, force: bool, effect_file: Path | None) -> None:
    """Write the extension into ``model`` if accepted (or forced); say what was done."""
    from thermid.ident.model_file import accept_extension

    if not ext.accepted and not force:
        typer.echo(f"not written to {model}: the extension was rejected ({ext.reason}); "
                   "--force writes it anyway")
        return
    name = ext.candidate.parameter
    accept_extension(model, ext.candidate.effect, {name: res[name].value},
                     effect_file=effect_file)
    how = "accepted" if ext.accepted else "rejected, written because of --force"
    typer.echo(f"wrote {model}: {ext.candidate.effect} on, {name} free from "
               f"{res[name].value:.4g} {res[name].unit} ({how}); run dvc repro, then "
               "dvc metrics diff")


def history_cmd(
    lineage: Path = typer.Option(Path("results/lineage.jsonl"), help="lineage JSON Lines file"),
) -> None:
    """Print the lineage: every accepted or rejected change of model structure."""
    from thermid.ident.diagnose.lineage import format_lineage, read_lineage

    recs = read_lineage(lineage)
    typer.echo(format_lineage(recs) if recs else f"{lineage}: no changes recorded yet")


def register(app: typer.Typer) -> None:
    """Add ``thermid compare``, ``diagnose``, ``extend`` and ``history``."""
    app.command("compare")(compare_cmd)
    app.command("diagnose")(diagnose_cmd)
    app.command("extend")(extend_cmd)
    app.command("history")(history_cmd)
