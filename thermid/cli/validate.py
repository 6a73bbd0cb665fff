"""``thermid validate``: held-out cabin metrics (thin over :func:`thermid.ident.cabin.validate_cabin`)."""

from __future__ import annotations

from pathlib import Path

import typer

from thermid.cli._checks import checked_lake
from thermid.cli._options import Blower, Lake, VehiclesDir, days_option
from thermid.cli._ui import report_and_write, working
from thermid.cli.fit import blower_curve


def validate_cmd(
    lake: Lake = Path("lake"),
    fit: Path = typer.Option(Path("results/fits/cabin.json"), exists=True, dir_okay=False,
                             help="cabin fit result JSON"),
    days: str = days_option("the fit's held-out days (thermid fit cabin --held-out), else "
                            "every cold-drive and soak day (not thermal_mass, not flow_bench)"),
    out: Path = typer.Option(Path("results/validation/cabin.json"), help="validation JSON"),
    blower: Blower = None,
    vehicles_dir: VehiclesDir = None,
) -> None:
    """Held-out cabin metrics: the fitted model run on days with their measured inputs
    (Fig. 4.4 heat-up/cool-down, Fig. 4.5 solar soak)."""
    from thermid.ident.cabin import validate_cabin
    from thermid.ident.model_file import fit_heldout_days, fit_settings
    from thermid.ident.provenance import load_fit_file_effects

    settings = fit_settings(fit)
    lake = checked_lake(lake, fit, vehicles_dir)  # the vehicle file too is the fit's
    with working("validating the cabin fit"):
        load_fit_file_effects(fit)  # the fit's plug-in effect files, content hash checked
        res = validate_cabin(lake, fit, days or fit_heldout_days(settings) or None,
                             blower=blower_curve(blower))
    report_and_write(res, out)


def register(app: typer.Typer) -> None:
    """Add ``thermid validate``."""
    app.command("validate")(validate_cmd)
