"""``thermid testbench``: write synthetic test days (thin over :mod:`thermid.testbench.fleet`)."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from thermid.cli._errors import thermid_typer
from thermid.cli._options import split_list as _split
from thermid.cli._ui import console, progress


def register(app: typer.Typer) -> None:
    """Add the ``testbench`` sub-app (``make-sample``, ``day``, ``list``) to ``app``."""
    tb = thermid_typer("testbench", "Synthetic test days from the truth vehicle (raw formats "
                       "of a real day).")

    @tb.command("make-sample")
    def make_sample_cmd(
        out: Path = typer.Option(Path("data/raw"), help="raw-data root"),
        seed: int = typer.Option(0, help="seed; the same seed gives byte-identical files"),
        vehicle: str = typer.Option("volt_gen2", "--vehicle", help="vehicle model: volt_gen2 "
                                    "(raw CAN/EasyLog/weather days) or bev_compact (logger CSVs)"),
        vehicles: str = typer.Option(None, help="comma-separated vehicle ids (default: V01,V02 "
                                     "for the Volt, E01,E02 for the BEV)"),
        scenarios: str = typer.Option("", help="comma-separated scenarios (BEV: days) (default: all)"),
        effects: str = typer.Option(None, "--effects", "--hidden", help="comma-separated "
                                    "hidden effects (default: solar_shell,solar_glass,occupants "
                                    "for the Volt, none for the BEV, e.g. infiltration)"),
        all_variants: bool = typer.Option(False, help="every day variant of each scenario"),
        truth: str = typer.Option(None, help="truth structure: model (thermid.sim) or rich "
                                  "(multi-zone cabin; default: rich only for rich hidden effects)"),
    ) -> None:
        """Write the demo fleet: one day per scenario for each vehicle (with --vehicle
        bev_compact: the battery-electric fleet as data-logger exports)."""
        from rich.markup import escape
        from rich.table import Table

        from thermid.errors import ConfigError
        from thermid.testbench.bev import BEV_FLEET_IDS, BEV_MODEL, make_bev_sample
        from thermid.testbench.fleet import ALL, DEMO_EFFECTS, make_sample, sample_day_names

        t0 = time.perf_counter()
        if vehicle == BEV_MODEL:
            trips = make_bev_sample(out, seed=seed, vehicles=_split(vehicles) or BEV_FLEET_IDS,
                                    days=_split(scenarios) or None, hidden=_split(effects))
            table = Table(title=f"{BEV_MODEL} logger exports in {out}")
            for col in ("vehicle", "day", "export", "duration [h]", "held out"):
                table.add_column(escape(col), no_wrap=True)
            for t in trips:
                table.add_row(t.vehicle_id, t.day, t.csv_path.name, f"{t.duration_s / 3600:.2f}",
                              "yes" if t.held_out else "")
            con = console()
            con.print(table)
            con.print(f"{len(trips)} trips written in {time.perf_counter() - t0:.1f} s; next: thermid "
                      f"import {out}/<vehicle>/*.csv --mapping <its .mapping.yaml> --vehicle {BEV_MODEL} "
                      "--vehicle-id <vehicle>")
            return
        if vehicle != "volt_gen2":
            raise ConfigError(f"--vehicle {vehicle!r}: the testbench simulates volt_gen2 or {BEV_MODEL}")
        veh, scen = _split(vehicles or "V01,V02"), _split(scenarios) or ALL
        with progress("testbench", len(veh) * len(sample_day_names(scen, all_variants=all_variants))
                      ) as tick:
            days = make_sample(out, seed=seed, vehicles=veh, scenarios=scen,
                               effects=DEMO_EFFECTS if effects is None else _split(effects),
                               all_variants=all_variants, on_day=tick, truth=truth)
        table = Table(title=f"testbench sample in {out}")
        for col in ("vehicle", "test day", "scenario", "duration [h]", "files"):
            table.add_column(escape(col), no_wrap=True)
        for d in days:
            table.add_row(d.vehicle_id, d.test_day, d.scenario, f"{d.duration_s / 3600:.2f}", str(d.files))
        con = console()
        con.print(table)
        con.print(f"{len(days)} days written in {time.perf_counter() - t0:.1f} s")

    @tb.command("day")
    def day_cmd(
        scenario: str = typer.Option(..., help="scenario or day-variant name (thermid testbench list)"),
        effects: str = typer.Option("", help="comma-separated hidden effects, e.g. solar_glass,occupants"),
        seed: int = typer.Option(0, help="seed"),
        out: Path = typer.Option(Path("data/raw"), help="raw-data root"),
        vehicle: str = typer.Option("V01", help="vehicle id"),
        can_format: str = typer.Option("blf", help="blf, asc or both"),
        truth: str = typer.Option(None, help="truth structure: model or rich (default: rich only "
                                  "for rich hidden effects)"),
    ) -> None:
        """Write one test day of one vehicle."""
        from thermid.testbench.fleet import make_day

        path = make_day(out, scenario, _split(effects), seed=seed, vehicle=vehicle, can_format=can_format,
                        truth=truth)
        typer.echo(f"wrote {path}")
        for p in sorted(q for q in path.rglob("*") if q.is_file()):
            typer.echo(f"  {p.relative_to(path).as_posix()}  ({p.stat().st_size} B)")

    @tb.command("list")
    def list_cmd() -> None:
        """List scenarios, day variants and hidden effects."""
        from rich.markup import escape
        from rich.table import Table

        from thermid.testbench.hidden_effects import HIDDEN_EFFECTS
        from thermid.testbench.scenarios import DAYS

        con = console()
        t = Table(title="day variants")
        t.add_column("day")
        t.add_column("scenario")
        t.add_column("options")
        for d, (s, o) in DAYS.items():
            t.add_row(d, s, escape(", ".join(f"{k}={v}" for k, v in o.items())))
        con.print(t)
        h = Table(title="hidden effects")
        h.add_column("name")
        h.add_column("kind")
        h.add_column("description")
        for e in HIDDEN_EFFECTS.values():
            h.add_row(e.name, "+".join(e.kinds), escape(e.description))
        con.print(h)

    app.add_typer(tb, name="testbench")
