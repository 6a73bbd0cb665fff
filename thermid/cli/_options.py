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
