"""The checks every command makes before it reads the lake or the results.

Each returns its argument so a command reads ``fit_cabin(checked_lake(lake), ...)``; each
imports the library when called (see :mod:`thermid.cli`).
"""

from __future__ import annotations

from pathlib import Path


def checked_fit_vehicle(fit: Path, vehicles_dir: Path | None = None) -> Path:
    """``fit``, checked to have been made with the vehicle file that is there now
    (:func:`~thermid.ident.model_file.check_fit_vehicle`: the one refusal, naming the file
    and both sha256); a fit made without ``--vehicle`` passes.

    Every command that rebuilds a fitted model runs it (through :func:`checked_lake`):
    a changed vehicle file would rebuild another model than the one fitted.

    Parameters
    ----------
    fit : fit result JSON
    vehicles_dir : user vehicle folder (``--vehicles-dir``) searched first
    """
    from thermid.ident.model_file import check_fit_vehicle, fit_settings

    check_fit_vehicle(fit_settings(fit), str(fit), vehicles_dir)
    return fit


def checked_lake(lake: Path, fit: Path | None = None, vehicles_dir: Path | None = None) -> Path:
    """``lake``, checked to hold ingested days (:func:`~thermid.pipelines.lake.require_lake`)
    and, with ``fit``, the fit's vehicle file unchanged (:func:`checked_fit_vehicle`, first:
    it needs no lake) and the fit's days with the fit's raw-file hashes
    (:func:`~thermid.ident.provenance.check_fit_lake`)."""
    from thermid.ident.provenance import check_fit_lake
    from thermid.pipelines.lake import require_lake

    if fit is not None:
        checked_fit_vehicle(fit, vehicles_dir)
    require_lake(lake)
    if fit is not None:
        check_fit_lake(fit, lake)
    return lake


def checked_results(results: Path, lake: Path) -> Path:
    """``results``, checked to hold result files made on ``lake``'s data
    (:func:`~thermid.reports.inputs.require_results`,
    :func:`~thermid.ident.provenance.check_results_lake`)."""
    from thermid.ident.provenance import check_results_lake
    from thermid.reports.inputs import require_results

    check_results_lake(require_results(results), lake)
    return results
