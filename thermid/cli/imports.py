"""``thermid import`` (trip files -> day folders) and ``thermid decode`` (CAN log + DBC ->
parquet): thin shells over :func:`thermid.pipelines.importer.import_trips` and
:func:`thermid.pipelines.decode_log.decode_log`."""

from __future__ import annotations

from pathlib import Path

import typer

from thermid.errors import ThermidError


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    @app.command("import")
    def import_(
        files: list[Path] = typer.Argument(..., help="trip files (one day folder each)"),
        mapping: Path = typer.Option(..., help="column mapping YAML (or a built-in name)"),
        vehicle: str = typer.Option(..., help="vehicle model (testday.yaml vehicle_model)"),
        out: Path = typer.Option(Path("data/raw"), help="raw-data root for the day folders"),
        vehicle_id: str = typer.Option(None, help="vehicle id (default: the vehicle model)"),
        timezone: str = typer.Option(None, help="IANA zone (default: the mapping's time.tz)"),
        start: str = typer.Option(None, help="local start 'YYYY-MM-DD HH:MM:SS' of files "
                                  "with elapsed time only"),
        scenario: str = typer.Option("drive", help="scenario written to testday.yaml"),
        overwrite: bool = typer.Option(False, help="replace existing day folders"),
        occupants: int = typer.Option(None, min=0, max=10, help="occupants of every trip [-]; "
                                      "default absent (the fit leaves the occupant load out)"),
        setpoint_c: float = typer.Option(None, "--setpoint-c", help="climate-control set-point "
                                         "of every trip [degC]; default absent (no set-point "
                                         "baseline)"),
        site: str = typer.Option(None, help="test site 'LAT,LON[,ALT_M[,NAME]]' [deg, deg, m]; "
                                 "default absent (no sun position, no solar gain through "
                                 "the glass)"),
        heading_deg: float = typer.Option(None, min=0.0, max=360.0, help="vehicle heading "
                                          "[deg], 0 = north, clockwise; default absent"),
    ) -> None:
        """Lay out trip files as day folders with a testday.yaml (then: thermid ingest)."""
        # imported on use: keeps `thermid --help` fast
        from rich.console import Console

        from thermid.pipelines.importer import import_trips

        try:
            trips = import_trips(files, mapping, vehicle, out, vehicle_id=vehicle_id,
                                 timezone=timezone, start_local=start, scenario=scenario,
                                 overwrite=overwrite, occupants=occupants,
                                 setpoint_degC=setpoint_c, site=site, heading_deg=heading_deg)
        except (ThermidError, FileNotFoundError) as exc:
            _fail(exc)
        con = Console(soft_wrap=True)
        for t in trips:
            con.print(f"{t.source} -> {t.day_dir}  ({t.n_rows} rows, {t.start_utc} .. "
                      f"{t.end_utc}, {len(t.channels)} channels)")

    @app.command()
    def decode(
        log: Path = typer.Argument(..., help="CAN log (.blf .asc .log .mf4) or a folder of them"),
        dbc: Path = typer.Option(..., help="DBC file"),
        out: Path = typer.Option(..., help="output parquet file"),
        id_mask: str = typer.Option(None, help="29-bit id mask, hex (GMLAN single wire: "
                                    "0x03FFE000)"),
        lenient: bool = typer.Option(False, help="skip damaged parts, non-strict DBC, drop "
                                     "short frames"),
        wide: bool = typer.Option(False, help="one row per frame, a column per signal"),
        channel: int = typer.Option(None, help="decode only this 1-based bus channel"),
    ) -> None:
        """Decode a standalone CAN log with a DBC into a long (or wide) parquet table."""
        # imported on use: keeps `thermid --help` fast
        from rich.console import Console

        from thermid.pipelines.decode_log import decode_log, write_decoded

        mask = None
        if id_mask is not None:
            try:
                mask = int(id_mask, 16)
            except ValueError:
                _fail(ValueError(f"--id-mask {id_mask!r} is not a hex number (e.g. "
                                 "0x03FFE000)"))
        try:
            res = decode_log(log, dbc, id_mask=mask, lenient=lenient, wide=wide,
                             channel=channel)
        except (ThermidError, FileNotFoundError) as exc:
            _fail(exc)
        write_decoded(res, out)
        Console(soft_wrap=True).print(f"{out}: {res.summary()}")
