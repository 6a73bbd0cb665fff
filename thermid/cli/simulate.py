"""``thermid simulate``: one trip through the simulator (thin over :mod:`thermid.sim.trip`)."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import typer


class KeepWarm(StrEnum):
    """§5.2 engine keep-warm command (``engine_keep_warm_mode``, :data:`thermid.sim.layout.KEEP_WARM_MODE_NAMES`)."""

    off = "off"
    coolant = "coolant"
    catalyst = "catalyst"
    pre_cs = "pre-cs"


def register(app: typer.Typer) -> None:
    """Add ``thermid simulate`` to ``app``."""

    @app.command()
    def simulate(
        cycle: str = typer.Option("mtudc", help="drive cycle: mtudc, udds, hwfet, us06, or a speed-trace file"),
        ambient_c: float = typer.Option(-10.0, "--ambient-c", help="ambient temperature [degC]"),
        ghi: float = typer.Option(0.0, help="global horizontal irradiance [W/m2]"),
        heading: float = typer.Option(0.0, help="vehicle heading [deg from north]"),
        occupants: int = typer.Option(1, help="number of occupants"),
        setpoint_c: float = typer.Option(22.0, "--setpoint-c", help="cabin set-point [degC]"),
        soc: float = typer.Option(0.91, help="initial state of charge [-]"),
        warm_start: bool = typer.Option(False, help="cabin pre-conditioned to the set-point (§5.2.1)"),
        warm_powertrain: bool = typer.Option(
            True, "--warm-powertrain/--cold-powertrain",
            help="with --warm-start: engine and catalyst warm, or soaked at ambient (§5.2.1 Case A: 4 engine-on events)"),
        duration_s: float = typer.Option(0.0, "--duration-s", help="trip length [s]; 0 = the whole cycle"),
        p1: float = typer.Option(65.0, help="P1: coolant temperature, engine off [degC]"),
        p2: float = typer.Option(52.0, help="P2: heater supplements below [degC]"),
        p3: float = typer.Option(49.0, help="P3: engine restart [degC]"),
        keep_warm: KeepWarm = typer.Option(
            KeepWarm.off, "--keep-warm", case_sensitive=False,
            help="§5.2 engine keep-warm command (charge-depleting, vehicle on, any ambient): off (the §3.4 rules "
                 "alone); coolant (engine on when the coolant comes down to the cold-start threshold + band, until "
                 "--keep-warm-off-c; Table 5.3 Baseline); catalyst (one run once SOC <= soc_cs + window while the "
                 "catalyst is below light-off, until light-off + band; Table 5.3 Improved); pre-cs (one run in that "
                 "window until the coolant is band above the cold-start threshold)"),
        keep_warm_off_c: float | None = typer.Option(
            None, "--keep-warm-off-c",
            help="coolant temperature ending a coolant keep-warm run [degC] (default: the model's "
                 "T_keep_warm_off_degC, 65)"),
        keep_warm_band_k: float | None = typer.Option(
            None, "--keep-warm-band-k",
            help="keep-warm margin [K]: above the cold-start threshold (coolant start, pre-cs end), above "
                 "light-off (catalyst end) (default: the model's keep_warm_band_K, 2)"),
        keep_warm_soc_window: float | None = typer.Option(
            None, "--keep-warm-soc-window",
            help="catalyst and pre-cs: the run may start once SOC <= soc_cs + this [-] (default: the model's "
                 "soc_keep_warm_window, 0.02)"),
        start_utc: str = typer.Option("2026-01-15T14:00:00Z", help="trip start, UTC"),
        out: Path = typer.Option(Path("runs/trip"), help="output folder"),
    ) -> None:
        """Simulate one trip; write trip.parquet, energy.json and a Fig. 5.7-like figure."""
        from thermid.reports.trip_outputs import write_trip_outputs
        from thermid.sim.cycles import load_speed_trace
        from thermid.sim.layout import KEEP_WARM_MODE_NAMES
        from thermid.sim.trip import TripConditions, simulate_trip

        cyc: object = cycle
        if Path(cycle).is_file():
            cyc = load_speed_trace(Path(cycle))
        cond = TripConditions(
            cycle=cyc, ambient_temp_degC=ambient_c, ghi_W_m2=ghi, heading_deg=heading,
            occupants=occupants, setpoint_degC=setpoint_c, initial_soc=soc, warm_start=warm_start,
            warm_powertrain=warm_powertrain, duration_s=duration_s or None, start_utc=start_utc,
        )
        mode = float(KEEP_WARM_MODE_NAMES.index(keep_warm.value.replace("-", "_")))  # its kernel code
        params = {"P1_degC": p1, "P2_degC": p2, "P3_degC": p3, "engine_keep_warm_mode": mode}
        given = {"T_keep_warm_off_degC": keep_warm_off_c, "keep_warm_band_K": keep_warm_band_k,
                 "soc_keep_warm_window": keep_warm_soc_window}
        params.update({k: v for k, v in given.items() if v is not None})  # (unset: the model's values)
        res = simulate_trip(cond, params=params)
        paths = write_trip_outputs(res, out)
        e = res.energy
        typer.echo(
            f"trip {cond.cycle if isinstance(cond.cycle, str) else 'trace'} at {ambient_c:g} degC: "
            f"heater {e['heater_MJ']:.2f} MJ, fuel {e['fuel_MJ']:.2f} MJ, HVAC {e['hvac_MJ']:.2f} MJ, "
            f"total {e['total_MJ']:.2f} MJ, {int(e['engine_on_events'])} engine-on events "
            f"(keep-warm {keep_warm.value}), cabin {e['cabin_min_after_warmup_degC']:.1f}-"
            f"{e['cabin_max_after_warmup_degC']:.1f} degC after warm-up"
        )
        for p in paths:
            typer.echo(f"  wrote {p}")
