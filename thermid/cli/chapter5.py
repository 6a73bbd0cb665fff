"""``thermid optimize`` and ``thermid montecarlo``: thesis Chapter 5 on the fitted models
(thin over :mod:`thermid.sim.chapter5`, :mod:`thermid.sim.montecarlo` and
:mod:`thermid.ident.vehicle_model`)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from thermid.cli._options import Lake, VehiclesDir

console = Console()

TRUTH_HELP = ("replay each recommendation on the truth vehicle: default only for days the testbench "
              "wrote (their truth records, found through the lake's day reports); --truth also "
              "for others, on the demo fleet's vehicle of that id; --no-truth never")
FLEET_SEED_HELP = "fleet seed of the demo fleet's vehicle (--truth without truth records)"


def _models(fits: Path | None, vehicle: str | None, truth: bool | None, fleet_seed: int, lake: Path,
            vehicles_dir: Path | None = None):
    """[(vehicle, model, source, truth model or None, truth source)] from the fit folder (every vehicle
    of it unless ``vehicle``; a fit whose vehicle file changed is refused), or the nominal
    model when there are no fits; each truth's console line is printed
    (:func:`~thermid.testbench.truth_records.replay_truth`)."""
    from thermid.ident.vehicle_model import fitted_vehicle_model, vehicle_ids
    from thermid.sim.model import VehicleModel
    from thermid.testbench.truth_records import replay_truth

    def truth_of(v: str):
        tm, source = replay_truth(lake, v, truth, fleet_seed=fleet_seed)
        if truth is not False:
            console.print(f"{v}: truth vehicle = {source}")
        return tm, source

    if fits is None or not fits.is_dir():
        v = vehicle or "V01"
        return [(v, VehicleModel(), "nominal parameters", *truth_of(v))]
    vids = [vehicle] if vehicle else (vehicle_ids(fits) or ["V01"])
    return [(v, fitted_vehicle_model(fits, v, vehicles_dir=vehicles_dir), f"fits in {fits.as_posix()}",
             *truth_of(v)) for v in vids]


def _uncertainty(fits: Path | None, vehicle: str, vehicles_dir: Path | None = None):
    """The fits' covariances for ``vehicle`` (:func:`~thermid.ident.vehicle_model.fitted_uncertainty`),
    ``None`` for the nominal model (no fits)."""
    from thermid.ident.vehicle_model import fitted_uncertainty

    if fits is None or not fits.is_dir():
        return None
    return fitted_uncertainty(fits, vehicle, vehicles_dir=vehicles_dir)


def _promise_line(row: dict) -> str:
    """One console line of a promised-vs-delivered row, the promise's band beside it."""
    flag = " [red]FLAG[/red]" if row["flagged"] else ""
    band = row.get("promised_band_percent")
    delivered = ("not delivered: no truth vehicle (real data)" if row["delivered_saving_percent"] is None else
                 f"delivered {row['delivered_saving_percent']:.1f} % "
                 f"({'inside' if row['within_fit_uncertainty'] else 'outside'} the band; gap {row['gap_pp']:+.1f} pp){flag}")
    if band is None:
        return (f"  {row['vehicle']} {row['case']}: promised {row['promised_saving_percent']:.1f} %, "
                f"delivered {row['delivered_saving_percent']:.1f} % (gap {row['gap_pp']:+.1f} pp){flag}")
    ev = row["baseline_engine_on_events_draws"]
    kind = "expected " if row.get("recommendation") == "expected" else ""
    point = ("" if not kind else f"; the point optimum {row['point_P1_degC']:.1f}/{row['point_P2_degC']:.1f}/"
             f"{row['point_P3_degC']:.1f} degC promised {row['expected_point_saving_percent']:.1f} %, expected "
             f"{row['expected_point_expected_saving_percent']:.1f} %")
    chance = row["promise_driver_chance_correlation"]
    drivers = ", ".join([d["name"] for d in row["promise_drivers"] if d["quadratic_correlation"] > chance][:2])
    return (f"  {row['vehicle']} {row['case']}: promised {kind}{row['promised_saving_percent']:.1f} % "
            f"at {row['recommended_P1_degC']:.1f}/{row['recommended_P2_degC']:.1f}/{row['recommended_P3_degC']:.1f}"
            f" degC{point} (95 % band {band[0]:.1f} .. {band[1]:.1f} % over {row['promise_n_draws']} fit draws; baseline "
            f"engine-on events {min(ev)}..{max(ev)}; moved most by: {drivers or 'none beyond chance'}), {delivered}")


def _range(lo: float | None, hi: float | None, name: str) -> tuple[float, float] | None:
    if lo is None and hi is None:
        return None
    if lo is None or hi is None or hi < lo:
        raise typer.BadParameter(f"--{name}-min and --{name}-max go together, min <= max (got {lo}, {hi})")
    return (float(lo), float(hi))


def register(app: typer.Typer) -> None:
    """Add ``thermid optimize`` and ``thermid montecarlo`` to ``app``."""

    @app.command()
    def optimize(
        fits: Path = typer.Option(Path("results/fits"), help="folder of fit JSONs (absent: nominal model)"),
        vehicles_dir: VehiclesDir = None,
        vehicle: str = typer.Option("", help="vehicle id (default: every vehicle of the fits)"),
        optimiser: str = typer.Option("grid", help="grid (10x10x10, §5.1.1) or de (differential evolution)"),
        grid_n: int = typer.Option(10, "--grid-n", help="grid points per threshold"),
        seed: int = typer.Option(0, help="seed of the differential evolution"),
        ambient_c: float = typer.Option(-10.0, "--ambient-c", help="ambient temperature [degC]"),
        soc: float = typer.Option(0.91, help="initial state of charge [-]"),
        setpoint_c: float = typer.Option(22.0, "--setpoint-c", help="cabin set-point [degC]"),
        duration_s: float = typer.Option(0.0, "--duration-s", help="trip length [s]; 0 = 45-min MTUDC"),
        lake: Lake = Path("lake"),
        truth: bool = typer.Option(None, "--truth/--no-truth", help=TRUTH_HELP),
        fleet_seed: int = typer.Option(0, "--fleet-seed", help=FLEET_SEED_HELP),
        promise_draws: int = typer.Option(32, "--promise-draws", help="parameter sets drawn from the fits' "
                                          "covariances for the promise's 95 % band (0: no band)"),
        promise_seed: int = typer.Option(0, "--promise-seed", help="seed of those draws (SeedSequence)"),
        robust: bool = typer.Option(True, "--robust/--point", help="recommend the thresholds of the largest "
                                    "expected saving over those draws (kept comfortable on 95 % of them) "
                                    "and promise that, or the fitted model's own optimum and its saving "
                                    "(robust needs the grid optimiser and fits with a covariance)"),
        out: Path = typer.Option(Path("results/chapter5/optimize.json"), help="output JSON"),
    ) -> None:
        """§5.1 P1/P2/P3 optimum (Table 5.2), the §5.2 keep-warm example (Table 5.3, Fig. 5.6) and
        §5.2.1 Cases A/B (Table 5.4) per vehicle; each recommendation's promise with its 95 % band
        over the fits' own uncertainty, beside what the truth vehicle delivers."""
        from thermid.ident.results import write_json_atomic
        from thermid.sim.chapter5 import optimize_document, promise_rows
        from thermid.sim.trip import TripConditions

        base = {"ambient_temp_degC": ambient_c, "initial_soc": soc, "setpoint_degC": setpoint_c,
                "duration_s": duration_s or None}
        c51 = TripConditions(**base)
        c52 = TripConditions(**base, warm_start=True, warm_powertrain=False)
        if promise_draws < 0:
            raise typer.BadParameter(f"--promise-draws must be >= 0, got {promise_draws}")
        docs = []
        for vid, model, src, tm, tsrc in _models(fits, vehicle or None, truth, fleet_seed, lake, vehicles_dir):
            unc = _uncertainty(fits, vid, vehicles_dir) if tm is not None or robust else None
            d = optimize_document(model, vehicle=vid, model_source=src, truth_model=tm, cond_integrated=c51,
                                  cond_coordinated=c52, optimiser=optimiser, grid_n=grid_n, seed=seed,
                                  uncertainty=unc, promise_draws=promise_draws, promise_seed=promise_seed,
                                  robust=robust)
            d["truth_source"] = tsrc
            docs.append(d)
            if robust and "robust" not in d:
                why = ("the optimiser is 'de'" if optimiser != "grid" else
                       "--promise-draws < 2" if promise_draws < 2 else "no fit recorded a covariance")
                console.print(f"[yellow]{vid}: point optima recommended ({why}); a robust recommendation "
                              "needs the grid optimiser, fits with a covariance and --promise-draws >= 2[/yellow]")
            r = d["integrated"]["result"]
            console.print(
                f"[bold]{vid}[/bold] §5.1.1: P1/P2/P3 = {r['best_P_degC']['P1_degC']:.1f}/"
                f"{r['best_P_degC']['P2_degC']:.1f}/{r['best_P_degC']['P3_degC']:.1f} degC, HVAC "
                f"{r['hvac_saving_percent']:+.1f} % (thesis -14 %), events {r['baseline']['engine_on_events']} -> "
                f"{r['best']['engine_on_events']}; §5.2.1 Case B total "
                f"{d['coordinated']['table_5_4'][-1]['delta_total_percent']:+.1f} % (thesis -24.3 %)")
            w = d["warm_example"]["rows"]
            console.print(
                f"  §5.2 Table 5.3 (22 degC keep-warm example): fuel {w[0]['fuel_MJ']:.1f} -> {w[1]['fuel_MJ']:.1f} MJ "
                f"({w[1]['delta_fuel_percent']:+.1f} %; thesis 13.8 -> 12.2 MJ, -11.6 %), engine-on events "
                f"{w[0]['engine_on_events_thesis_count']} -> {w[1]['engine_on_events_thesis_count']} (thesis 3 -> 2), "
                f"CD cold-start penalties {w[1]['cd_cold_start_penalty_starts']} (thesis 1); pre-CS "
                f"{w[2]['fuel_MJ']:.1f} MJ")
        rows = promise_rows(docs)
        for row in rows:
            console.print(_promise_line(row))
        write_json_atomic(out, {"kind": "thermid.chapter5_optimize_set", "schema_version": 1,
                                "vehicles": docs, "promised_vs_delivered": rows})
        console.print(f"  wrote {out}")

    @app.command()
    def montecarlo(
        n: int = typer.Option(50, help="number of random trips (50 .. 100,000)"),
        seed: int = typer.Option(0, help="root seed (SeedSequence, one child per chunk)"),
        fits: Path = typer.Option(Path("results/fits"), help="folder of fit JSONs (absent: nominal model)"),
        vehicles_dir: VehiclesDir = None,
        vehicle: str = typer.Option("V01", help="vehicle whose fitted model recommends"),
        weather: Path = typer.Option(None, help="TMY3 file: ambient and GHI drawn from its winter months"),
        months: str = typer.Option("10,11,12,1,2,3,4,5", help="months of the weather file (§5.3: Oct-May)"),
        duration_min_s: float = typer.Option(None, "--duration-min-s", help="uniform trip duration, low [s]"),
        duration_max_s: float = typer.Option(None, "--duration-max-s", help="uniform trip duration, high [s]"),
        soc_min: float = typer.Option(None, "--soc-min", help="uniform initial SOC, low [-]"),
        soc_max: float = typer.Option(None, "--soc-max", help="uniform initial SOC, high [-]"),
        setpoint_min_c: float = typer.Option(None, "--setpoint-min-c", help="uniform set-point, low [degC]"),
        setpoint_max_c: float = typer.Option(None, "--setpoint-max-c", help="uniform set-point, high [degC]"),
        ghi_min: float = typer.Option(None, "--ghi-min", help="uniform irradiance, low [W/m2]"),
        ghi_max: float = typer.Option(None, "--ghi-max", help="uniform irradiance, high [W/m2]"),
        optimiser: str = typer.Option("grid", help="grid or de"),
        grid_n: int = typer.Option(10, "--grid-n", help="grid points per threshold"),
        strategies: str = typer.Option("integrated,coordinated", help="§5.3.1 integrated and/or §5.3.2 coordinated"),
        chunk_size: int = typer.Option(100, "--chunk-size", help="draws per task"),
        executor: str = typer.Option("serial", help="serial, process or dask"),
        address: str = typer.Option(None, help="Dask scheduler address (executor dask)"),
        max_workers: int = typer.Option(None, "--max-workers", help="processes / local Dask workers"),
        lake: Lake = Path("lake"),
        truth: bool = typer.Option(None, "--truth/--no-truth", help=TRUTH_HELP),
        fleet_seed: int = typer.Option(0, "--fleet-seed", help=FLEET_SEED_HELP),
        robust_draws: int = typer.Option(0, "--robust-draws", help="parameter sets drawn from the fits' "
                                         "covariances for a robust recommendation per trip (the largest "
                                         "expected saving, promised; grid only, ~N x the cost); 0: the "
                                         "fitted model's own optimum"),
        robust_seed: int = typer.Option(0, "--robust-seed", help="seed of those draws (SeedSequence)"),
        out: Path = typer.Option(Path("results/chapter5/montecarlo.json"), help="output JSON"),
    ) -> None:
        """§5.3 Monte Carlo: random trips, each optimised; savings distributions and their modes."""
        from thermid.ident.results import write_json_atomic
        from thermid.pipelines.weather import read_winter_weather
        from thermid.sim.chapter5 import montecarlo_document
        from thermid.sim.montecarlo import MonteCarloSpec
        from thermid.sim.montecarlo import montecarlo as run_mc

        (vid, model, src, tm, tsrc), = _models(fits, vehicle, truth, fleet_seed, lake, vehicles_dir)
        kw = {"duration_s": _range(duration_min_s, duration_max_s, "duration"),
              "initial_soc": _range(soc_min, soc_max, "soc"),
              "setpoint_degC": _range(setpoint_min_c, setpoint_max_c, "setpoint"),
              "ghi_W_m2": _range(ghi_min, ghi_max, "ghi")}
        amb = "normal(0.1, 6.5) degC (§5.3)"
        if weather is not None:
            mlist = tuple(int(m) for m in months.split(",") if m.strip())
            w, meta = read_winter_weather(weather, mlist)
            kw["weather"] = MonteCarloSpec.weather_records(w)
            amb = f"{weather.name}: {len(w)} records of months {list(mlist)} ({meta.get('Name', '')})"
        spec = MonteCarloSpec(**kw)
        if robust_draws < 0:
            raise typer.BadParameter(f"--robust-draws must be >= 0, got {robust_draws}")
        unc = _uncertainty(fits, vid, vehicles_dir) if robust_draws else None
        res = run_mc(n, spec=spec, model=model, truth_model=tm, optimiser=optimiser,
                     strategies=tuple(s.strip() for s in strategies.split(",") if s.strip()), grid_n=grid_n,
                     seed=seed, chunk_size=chunk_size, executor=executor, max_workers=max_workers, address=address,
                     uncertainty=unc, robust_draws=robust_draws, robust_seed=robust_seed)
        doc = montecarlo_document(res, vehicle=vid, model_source=src, ambient_source=amb)
        doc["truth_source"] = tsrc
        for s, st in doc["statistics"].items():
            modes = ", ".join(f"{m['regime']} {m['n']} ({m['mean_total_saving_percent']:.1f} %)" for m in st["modes"])
            kind = "expected" if doc.get("recommendation") == "expected" else "promised"
            extra = (f"; {kind} {st['mean_promised_total_saving_percent']:.1f} %, delivered "
                     f"{st['mean_delivered_total_saving_percent']:.1f} %, {st['n_flagged']} flagged"
                     if "n_flagged" in st else "")
            console.print(f"[bold]{s}[/bold]: mean total saving {st['mean_total_saving_percent']:.1f} %, "
                          f"max {st['max_total_saving_percent']:.1f} %{extra}; modes: {modes}")
        write_json_atomic(out, doc)
        console.print(f"  wrote {out}")
