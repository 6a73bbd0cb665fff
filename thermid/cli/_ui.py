"""What the commands print: consoles, progress bars and spinners, the written result.

Tables go to stdout on a console that does not wrap them into hundreds of lines when the
output is not a terminal (a fixed, generous width: :data:`PIPE_WIDTH` characters); progress
bars go to stderr and only when stderr is a terminal, so logs and pipes stay clean.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer

PIPE_WIDTH = 160
"""Console width [characters] when the output is not a terminal (logs, pipes, dvc repro)."""


def console(*, stderr: bool = False):
    """A rich console on stdout (or stderr): the terminal's width in a terminal, else
    :data:`PIPE_WIDTH` characters; no automatic highlighting of numbers and paths."""
    from rich.console import Console  # deferred: 0.1 s of the 0.5 s start budget of --help

    stream = sys.stderr if stderr else sys.stdout
    tty = stream.isatty()
    return Console(file=stream, width=None if tty else PIPE_WIDTH, highlight=False)


@contextmanager
def progress(description: str, total: int, *,
             enabled: bool = True) -> Iterator[Callable[..., None]]:
    """A progress bar on stderr for ``total`` steps (nothing when stderr is not a terminal,
    or if not ``enabled``).

    Yields
    ------
    advance(label=None)
        Call once per finished step; ``label`` (e.g. the day just done) is shown beside
        the bar.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn(f"{description}: {{task.description}}"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=console(stderr=True),
                  disable=not (enabled and sys.stderr.isatty()), transient=True) as bar:
        task = bar.add_task("", total=total)

        def advance(label: str | None = None) -> None:
            bar.update(task, advance=1, description=label or "")

        yield advance


@contextmanager
def progress_callback(description: str) -> Iterator[Callable[[int, int], None]]:
    """A progress bar on stderr (only in a terminal) driven by a library's
    ``progress(done, total)`` callback (:func:`thermid.ident.vehicle_fits.fit_per_vehicle`,
    the leave-one-day-out folds); a spinner with the elapsed time until the first call
    gives the total.

    Yields
    ------
    report(done, total)
        Pass it as the library's ``progress``.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console(stderr=True), disable=not sys.stderr.isatty(),
                  transient=True) as bar:
        task = bar.add_task(description, total=None)

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield report


@contextmanager
def working(description: str) -> Iterator[None]:
    """A spinner with the elapsed time on stderr while one long call runs (a fit, a
    diagnosis); nothing when stderr is not a terminal."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn(description), TimeElapsedColumn(),
                  console=console(stderr=True), disable=not sys.stderr.isatty(),
                  transient=True) as bar:
        bar.add_task(description, total=None)
        yield


def report_and_write(result: Any, out: Path) -> None:
    """Print ``result.report()``, write ``result.to_json(out)`` (atomic, deterministic) and
    say where."""
    typer.echo(result.report())
    result.to_json(out)
    typer.echo(f"wrote {out}")
