"""Chapter 5 tools: fitted vehicle from fit JSONs, Monte Carlo (draws, regimes, weather
files, executors), promised vs delivered savings, trips of any duration."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from thermid.errors import ConfigError, ReaderError
from thermid.ident.vehicle_model import fitted_parameters, fitted_vehicle_model, vehicle_ids
from thermid.pipelines.weather import read_winter_weather
from thermid.sim.builtin_effects import DEFAULT_EFFECTS
from thermid.sim.calibration import optimise_grid, promised_vs_delivered
from thermid.sim.cycles import load_cycle
from thermid.sim.model import VehicleModel
from thermid.sim.montecarlo import (
    MonteCarloSpec,
    classify_regime,
    draw_conditions,
    montecarlo,
    run_tasks,
)
from thermid.sim.trip import TripConditions, simulate_trip
from thermid.testbench.truth import FleetVehicle

SMALL = {"grid_n": 3, "chunk_size": 3}


def _write_fits(root, c_cool=105000.0, alpha=0.39):
    root.mkdir(parents=True, exist_ok=True)
    cabin = {"kind": "thermid.fit_result", "parameters": [
        {"name": "C_i", "value": 31000.0, "per_day": False}, {"name": "C_m", "value": 79000.0, "per_day": False},
        {"name": "day_offset", "value": 1.0, "per_day": True}]}
    coolant = {"kind": "thermid.vehicle_fits", "model": "coolant", "vehicles": {"V07": {"parameters": [
        {"name": "C_cool", "value": c_cool, "per_day": False}, {"name": "alpha_fuel", "value": alpha, "per_day": False}]}}}
    heater = {"kind": "thermid.vehicle_fits", "model": "heater", "vehicles": {"V07": {"parameters": [
        {"name": "P1_degC", "value": 64.0}, {"name": "T_assist_threshold_degC", "value": 1.6}]}}}
    core = {"kind": "thermid.heater_core_fit", "summary": {"ua_W_K": 250.0}}
    for name, d in (("cabin", cabin), ("coolant", coolant), ("heater", heater), ("heater-core", core)):
        (root / f"{name}.json").write_text(json.dumps(d))
    return root


def test_fitted_parameters_from_fit_jsons(tmp_path):
    root = _write_fits(tmp_path / "fits")
    vals = fitted_parameters(root, "V07")
    assert vals["C_cool"] == (105000.0, "coolant.json")
    assert vals["alpha_fuel"] == (0.39, "coolant.json")
    assert vals["C_i"] == (31000.0, "cabin.json")
    assert vals["P1_degC"] == (64.0, "heater.json")
    assert vals["UA_core_W_K"] == (250.0, "heater-core.json")
    assert "day_offset" not in vals and "T_assist_threshold_degC" not in vals
    m = fitted_vehicle_model(root, "V07")
    assert m.parameters["C_cool"].value == 105000.0 and m.parameters["C_w"].value == VehicleModel().parameters["C_w"].value
    assert vehicle_ids(root) == ["V07"]
    with pytest.raises(ConfigError, match=r"coolant.json: no fit for vehicle 'V01' \(it has \['V07'\]\)"):
        fitted_parameters(root, "V01")
    with pytest.raises(ConfigError, match="not a folder of fit JSONs"):
        fitted_parameters(tmp_path / "nope")



def test_fitted_model_blows_the_air_its_coolant_fit_drew_heat_with(tmp_path):
    # issue 16: the coolant fit's draw fixes the scale of alpha, the loss table and C_cool
    # with the vehicle's own flow-bench curve; the model replaying them takes that curve,
    # not the fleet's pooled blower.json (0.5-1.5 % more air than the demo V01's own curve
    # with the engine off: its last §5.2.1 restart 60 s early)
    from thermid.ident.coolant import blower_settings
    from thermid.ident.vehicle_model import coolant_fit_blower_curve
    from thermid.sim.blower import BlowerCurve, default_blower_curve

    def scaled(f: float, source: str) -> BlowerCurve:
        base = default_blower_curve()
        return BlowerCurve(base.fan_settings, {k: tuple(f * x for x in v) for k, v in base.flows_m3_s.items()},
                           source=source)

    root = _write_fits(tmp_path / "fits")
    pooled, own = scaled(1.02, "pooled bench"), scaled(1.01, "V07 bench")
    c = pooled.to_dict()
    (root / "blower.json").write_text(json.dumps({"kind": "thermid.blower_fit", "curve": {
        "fan_settings": c["fan_settings"], "flows_m3_s": c["flows_m3_s"]}}))
    # a coolant fit written before the curves were recorded: the pooled curve
    assert coolant_fit_blower_curve(root, "V07") is None
    assert fitted_vehicle_model(root, "V07").blower.flows_m3_s == pooled.flows_m3_s
    d = json.loads((root / "coolant.json").read_text())
    d["vehicles"]["V07"]["settings"] = {"coolant": {"blower_curves": blower_settings({"V07": own}, ["V07"])}}
    (root / "coolant.json").write_text(json.dumps(d))
    m = fitted_vehicle_model(root, "V07")
    assert m.blower == own and m.blower.source == "V07 bench"
    assert fitted_vehicle_model(root, "V07", use_blower=False).blower == VehicleModel().blower
    # a pooled coolant fit records every vehicle's curve under "fleet"
    d["vehicles"] = {"fleet": d["vehicles"]["V07"]}
    (root / "coolant.json").write_text(json.dumps(d))
    assert coolant_fit_blower_curve(root, "V07") == own

def test_cycle_with_duration_cuts_and_repeats():
    c = load_cycle("mtudc")
    short = c.with_duration(600.0)
    assert short.duration_s == 600.0 and np.array_equal(short.speed_m_s, c.speed_m_s[:601])
    long = c.with_duration(3000.0)
    assert long.duration_s == 3000.0 and long.time_s.size == 3001
    assert np.array_equal(long.speed_m_s[2701:], c.speed_m_s[1:301])
    e = simulate_trip(TripConditions(duration_s=1200.0)).table
    assert len(e) == 1201
    with pytest.raises(ConfigError, match="duration_s must be a positive number"):
        c.with_duration(-1.0)


def test_draws_follow_the_thesis_normal_and_are_seeded():
    d = draw_conditions(MonteCarloSpec(), 20000, 7)
    assert d.ambient_temp_degC.mean() == pytest.approx(0.1, abs=0.15)
    assert d.ambient_temp_degC.std() == pytest.approx(6.5, rel=0.02)
    pd.testing.assert_frame_equal(d, draw_conditions(MonteCarloSpec(), 20000, 7))
    spec = MonteCarloSpec(duration_s=(1200.0, 3000.0), initial_soc=(0.5, 0.9), setpoint_degC=(20.0, 24.0),
                          ghi_W_m2=(0.0, 400.0))
    d = draw_conditions(spec, 500, 1)
    assert np.all(d.duration_s % 60.0 == 0) and d.duration_s.between(1200, 3000).all()
    assert d.initial_soc.between(0.5, 0.9).all() and d.setpoint_degC.between(20, 24).all()
    assert d.ghi_W_m2.between(0, 400).all() and d.ghi_W_m2.std() > 50


def _tiny_tmy3(path):
    rows = ["Date (MM/DD/YYYY),Time (HH:MM),GHI (W/m^2),Dry-bulb (C)"]
    temps = {1: -12.0, 4: 3.0, 7: 24.0, 11: -4.0}
    for month, t in temps.items():
        for h in range(1, 4):
            rows.append(f"{month:02d}/15/2017,{h:02d}:00,{100 * h},{t + h}")
    path.write_text('727440,HOUGHTON,MI,-5.0,47.167,-88.483,329\n' + "\n".join(rows) + "\n")
    return path


def test_weather_file_winter_months(tmp_path):
    w, meta = read_winter_weather(_tiny_tmy3(tmp_path / "h.csv"))
    assert meta["latitude"] == pytest.approx(47.167)
    assert sorted(set(w.index.month)) == [1, 4, 11]  # July dropped
    assert w.temp_air.tolist()[:3] == [-11.0, -10.0, -9.0] and w.ghi.tolist()[:3] == [100.0, 200.0, 300.0]
    spec = MonteCarloSpec(weather=MonteCarloSpec.weather_records(w))
    d = draw_conditions(spec, 200, 0)
    pairs = set(zip(w.temp_air, w.ghi, strict=True))
    assert set(zip(d.ambient_temp_degC, d.ghi_W_m2, strict=True)) <= pairs
    with pytest.raises(ReaderError, match="weather file not found"):
        read_winter_weather(tmp_path / "missing.csv")
    with pytest.raises(ReaderError, match="no record in months"):
        read_winter_weather(tmp_path / "h.csv", months=(8,))


def test_regimes_explain_the_modes():
    assert classify_regime(5.0, 1.67, True, 0, 0) == "electric_only"
    assert classify_regime(-10.0, 1.67, True, 4, 2) == "assist_4to2"
    assert classify_regime(-10.0, 1.67, False, 4, 4) == "no_feasible_set"
    spec = MonteCarloSpec(ambient_mean_degC=-3.0, ambient_sd_degC=8.0)
    r = montecarlo(8, spec=spec, seed=2, **SMALL)
    d = r.draws
    el = d.integrated_regime == "electric_only"
    assert el.any() and (~el).any()
    assert (d.loc[el, "integrated_total_saving_percent"] == 0.0).all()  # P-sets do nothing above 35 degF
    assert (d.loc[~el, "integrated_total_saving_percent"] > 3.0).all()
    modes = r.regime_summary()
    assert modes["n"].sum() == 8 and modes.loc["electric_only", "ambient_min_degC"] >= 1.66
    js = r.as_dict()
    assert js["statistics"]["integrated"]["mean_total_saving_percent"] == pytest.approx(
        d.integrated_total_saving_percent.mean())


def test_grid_optimum_per_draw_matches_optimise_grid():
    spec = MonteCarloSpec(ambient_mean_degC=-10.0, ambient_sd_degC=1e-9)
    r = montecarlo(1, spec=spec, grid_n=4, seed=0)
    row = r.draws.iloc[0]
    cond = TripConditions(ambient_temp_degC=float(row.ambient_temp_degC))
    g = optimise_grid(cond, n=4)
    assert row.integrated_P1_degC == g.best_P["P1_degC"] and row.integrated_P3_degC == g.best_P["P3_degC"]
    assert row.integrated_total_MJ == pytest.approx(g.best.total_MJ, rel=1e-12)
    assert row.baseline_total_MJ == pytest.approx(g.baseline.total_MJ, rel=1e-12)


def test_mc_serial_process_dask_identical():
    distributed = pytest.importorskip("distributed")
    kw = {"n": 6, "seed": 11, "strategies": ("integrated", "coordinated"), **SMALL}
    serial = montecarlo(**kw).draws
    proc = montecarlo(**kw, executor="process", max_workers=2).draws
    pd.testing.assert_frame_equal(serial, proc, check_exact=True)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        dask = montecarlo(**kw, executor="dask", address=cl.scheduler_address).draws
    pd.testing.assert_frame_equal(serial, dask, check_exact=True)
    # another chunking draws other trips (per-chunk seeds), yet is itself reproducible
    other = montecarlo(**{**kw, "chunk_size": 2}).draws
    pd.testing.assert_frame_equal(other, montecarlo(**{**kw, "chunk_size": 2}).draws)


def test_run_tasks_rejects_unknown_executor():
    with pytest.raises(ConfigError, match=r"executor must be one of \('serial', 'process', 'dask'\), got 'mpi'"):
        run_tasks(abs, [1], "mpi")
    with pytest.raises(ConfigError, match="n must be between 1 and 100,000"):
        montecarlo(0)


def _truth_and_bad_fit() -> tuple[VehicleModel, VehicleModel]:
    """The testbench's V01 and a fit on too little data: coolant capacity 40 % low, fuel-heat
    fraction 25 % high."""
    truth = FleetVehicle("V01", 0).model(DEFAULT_EFFECTS)
    return truth, truth.with_parameters(C_cool=truth.parameters["C_cool"].value * 0.6, alpha_fuel=0.5)


def test_promised_equals_delivered_on_the_same_model_and_flags_a_bad_fit():
    truth, bad = _truth_and_bad_fit()
    cond = TripConditions()
    same = promised_vs_delivered(optimise_grid(cond, model=truth, n=5), cond, truth, case="exact")
    assert same.gap_pp == pytest.approx(0.0, abs=1e-9) and not same.flagged
    chk = promised_vs_delivered(optimise_grid(cond, model=bad, n=10), cond, truth, case="bad fit")
    assert chk.flagged and abs(chk.gap_pp) > 2.0
    assert chk.delivered_saving_percent == pytest.approx(
        100 * (chk.truth_baseline.total_MJ - chk.truth_recommended.total_MJ) / chk.truth_baseline.total_MJ)


def test_mc_promised_vs_delivered_columns():
    truth, bad = _truth_and_bad_fit()
    spec = MonteCarloSpec(ambient_mean_degC=-8.0, ambient_sd_degC=2.0)
    r = montecarlo(3, spec=spec, model=bad, truth_model=truth, seed=0, **SMALL)
    d = r.draws
    assert np.allclose(d.integrated_promise_gap_pp,
                       d.integrated_total_saving_percent - d.integrated_delivered_total_saving_percent)
    assert d.integrated_promise_flag.tolist() == (d.integrated_promise_gap_pp.abs() > 2.0).tolist()
    assert d.integrated_promise_flag.any()
    assert r.as_dict()["statistics"]["integrated"]["n_flagged"] == int(d.integrated_promise_flag.sum())


def test_cli_optimize_montecarlo_and_report_section(tmp_path):
    from typer.testing import CliRunner

    from thermid.cli import app
    from thermid.reports import chapter5 as rc5
    from thermid.reports.inputs import ReportInputs

    fits = _write_fits(tmp_path / "fits")
    cool = json.loads((fits / "coolant.json").read_text())
    cool["vehicles"]["V07"]["covariance"] = {"names": ["C_cool", "alpha_fuel"], "matrix": [[1e8, 0.0], [0.0, 1e-4]]}
    (fits / "coolant.json").write_text(json.dumps(cool))
    run = CliRunner()
    r = run.invoke(app, ["optimize", "--fits", str(fits), "--grid-n", "3", "--promise-draws", "4", "--truth",
                         "--lake", str(tmp_path / "no_lake"), "--out", str(tmp_path / "c5" / "optimize.json")])
    assert r.exit_code == 0, r.output
    assert "V07 §5.1.1: P1/P2/P3" in r.output and "(thesis -14 %)" in r.output
    assert "V07: truth vehicle = the demo fleet's testbench vehicle V07 (fleet seed 0" in " ".join(r.output.split())
    flat = " ".join(r.output.split())  # rich wraps the console lines
    assert "(95 % band " in flat and " % over 4 fit draws; baseline engine-on events " in flat
    out_opt = r.output
    r = run.invoke(app, ["montecarlo", "--n", "4", "--grid-n", "3", "--truth", "--lake", str(tmp_path / "no_lake"), "--fits", str(fits), "--vehicle", "V07",
                         "--chunk-size", "2", "--out", str(tmp_path / "c5" / "montecarlo.json")])
    assert r.exit_code == 0, r.output
    assert "integrated: mean total saving" in r.output and "flagged" in r.output
    opt = json.loads((tmp_path / "c5" / "optimize.json").read_text())
    mc = json.loads((tmp_path / "c5" / "montecarlo.json").read_text())
    v = opt["vehicles"][0]
    assert v["vehicle"] == "V07" and [row["case"] for row in v["integrated"]["table_5_2"]] == ["Baseline", "Optimal"]
    assert {row["case"] for row in opt["promised_vs_delivered"]} == {
        "§5.1.1 integrated", "§5.2.1 integrated", "§5.2.1 Case B coordinated"}
    for row in opt["promised_vs_delivered"]:
        lo, hi = row["promised_band_percent"]
        assert lo <= hi and row["promise_n_draws"] == 4 and len(row["baseline_engine_on_events_draws"]) == 4
        assert row["within_fit_uncertainty"] is (lo <= row["delivered_saving_percent"] <= hi)
        assert row["promise_drawn_fits"] == ["coolant.json V07"]
        # robust by default: the expected saving is promised, the point optimum's beside it
        assert row["recommendation"] == "expected"
        assert row["promised_saving_percent"] == row["expected_saving_percent"]
        assert {"point_P1_degC", "expected_point_saving_percent", "expected_feasible_fraction"} <= set(row)
    assert set(v["robust"]) == {"§5.1.1 integrated", "§5.2.1 integrated", "§5.2.1 Case B coordinated"}
    assert "promised expected " in flat
    r = run.invoke(app, ["optimize", "--fits", str(fits), "--grid-n", "3", "--truth", "--lake", str(tmp_path / "no_lake"), "--promise-draws", "4", "--point",
                         "--out", str(tmp_path / "point.json")])
    assert r.exit_code == 0, r.output
    assert "point optima recommended" not in r.output
    r = run.invoke(app, ["optimize", "--fits", str(fits), "--grid-n", "3", "--truth", "--lake", str(tmp_path / "no_lake"), "--promise-draws", "0",
                         "--out", str(tmp_path / "nodraws.json")])
    assert r.exit_code == 0, r.output
    assert "V07: point optima recommended (--promise-draws < 2)" in " ".join(r.output.split())
    pt = json.loads((tmp_path / "point.json").read_text())
    assert all(row["recommendation"] == "point" for row in pt["promised_vs_delivered"]) and "robust" not in pt["vehicles"][0]
    assert pt["promised_vs_delivered"][0]["promised_saving_percent"] == pytest.approx(
        pt["vehicles"][0]["integrated"]["result"]["total_saving_percent"], abs=1e-12)
    assert mc["n"] == 4 and len(mc["draws"]["draw"]) == 4 and mc["thesis"]["integrated_mean_total_saving_percent"] == 3.0
    inp = ReportInputs(results=tmp_path, lake=tmp_path, extra={rc5.OPTIMIZE_JSON: opt, rc5.MONTECARLO_JSON: mc})
    sec = rc5.section(inp)
    assert sec["present"] and sec["table52"][0]["fuel_t"] == "29.9" and sec["table52"][1]["dhvac_t"] == "-14"
    assert sec["table54_thesis"] == "-24.3" and len(sec["promise"]) == 3
    assert all(" .. " in row["band"] and "95 % band" in row["verdict"] for row in sec["promise"])
    assert sec["promise_fits"][0]["drawn"] == "coolant.json V07"
    assert [m["strategy"] for m in sec["mc"]] == ["integrated", "coordinated"]
    assert sec["mc_recommendation"] == "each trip's optimum of the fitted model, promising its own saving"
    r = run.invoke(app, ["montecarlo", "--n", "2", "--grid-n", "3", "--truth", "--lake", str(tmp_path / "no_lake"), "--fits", str(fits), "--vehicle", "V07",
                         "--robust-draws", "2", "--out", str(tmp_path / "c5" / "mc_robust.json")])
    assert r.exit_code == 0, r.output
    assert "integrated: mean total saving" in r.output and "; expected " in " ".join(r.output.split())
    mcr = json.loads((tmp_path / "c5" / "mc_robust.json").read_text())
    assert mcr["recommendation"] == "expected" and "integrated_expected_saving_percent" in mcr["draws"]
    secr = rc5.section(ReportInputs(results=tmp_path, lake=tmp_path,
                                    extra={rc5.OPTIMIZE_JSON: opt, rc5.MONTECARLO_JSON: mcr}))
    assert secr["mc_recommendation"].startswith("each trip's robust recommendation over 2 fit draws (seed 0)")
    figs = rc5.figures(inp)
    assert [f.thesis for f in figs] == ["Fig. 5.4", "Fig. 5.5", "Fig. 5.6", "Fig. 5.7", "Fig. 5.8", "Fig. 5.10",
                                        "Fig. 5.11", "Fig. 5.12"]
    assert [r["case"] for r in sec["table53"]] == ["Baseline", "Improved", "Pre-CS"]
    assert sec["table53"][0]["fuel_t"] == "13.8" and sec["table53"][1]["dfuel_t"] == "-11.6"
    assert "§5.2 Table 5.3 (22 degC keep-warm example): fuel" in out_opt and "(thesis 3 -> 2)" in out_opt
    assert all(f.caption.startswith("Regenerates Fig. 5.") for f in figs)
    assert figs[0].svg() == rc5.fig_5_4(v).svg()  # deterministic
    assert rc5.section(ReportInputs(results=tmp_path, lake=tmp_path))["present"] is False


def test_sweep_executors_identical():
    distributed = pytest.importorskip("distributed")
    from thermid.sim.montecarlo import sweep

    conds = [TripConditions(ambient_temp_degC=t) for t in (-15.0, -5.0)]
    serial = sweep(conds, grid_n=3)
    assert [r.best_P for r in serial] == [optimise_grid(c, n=3).best_P for c in conds]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        dask = sweep(conds, grid_n=3, executor="dask", address=cl.scheduler_address)
    for a, b in zip(serial, dask, strict=True):
        assert a.best_P == b.best_P and a.best == b.best
        pd.testing.assert_frame_equal(a.grid, b.grid, check_exact=True)


def test_mc_with_differential_evolution_is_seeded():
    spec = MonteCarloSpec(ambient_mean_degC=-8.0, ambient_sd_degC=1.0)
    kw = {"spec": spec, "optimiser": "de", "de_maxiter": 3, "de_popsize": 4, "seed": 5, "chunk_size": 1}
    a = montecarlo(2, **kw).draws
    pd.testing.assert_frame_equal(a, montecarlo(2, **kw).draws, check_exact=True)
    assert a.integrated_feasible.all() and (a.integrated_total_saving_percent > 0).all()
    assert (a.integrated_P1_degC > a.integrated_P2_degC).all()


# ----------------------------------------------------------------------------- the promise's band
def _coolant_family(model, sd_c_cool_frac: float, sd_alpha: float, rho: float = 0.0, source: str = "coolant"):
    from thermid.sim.calibration import ParameterFamily

    v = np.array([model.parameters["C_cool"].value, model.parameters["alpha_fuel"].value])
    s = np.array([sd_c_cool_frac * v[0], sd_alpha])
    cov = np.outer(s, s) * np.array([[1.0, rho], [rho, 1.0]])
    return ParameterFamily(source, ("C_cool", "alpha_fuel"), v, cov, np.array([1e3, 0.0]), np.array([1e7, 1.0]))


def test_fitted_uncertainty_reads_each_fits_covariance(tmp_path):
    from thermid.ident.vehicle_model import fitted_uncertainty

    root = _write_fits(tmp_path / "fits")
    cabin = json.loads((root / "cabin.json").read_text())
    cabin["parameters"][0].update(min=1000.0, max=2e6)
    cabin["parameters"] += [{"name": "UA_im", "value": 60.0, "per_day": False, "vary": False}]
    # a per-day start value inside the covariance: the shared parameters' block is kept
    cabin["covariance"] = {"names": ["C_i", "T_i0@V07/d1", "C_m"],
                           "matrix": [[4.0, 1.0, -2.0], [1.0, 9.0, 0.5], [-2.0, 0.5, 16.0]]}
    (root / "cabin.json").write_text(json.dumps(cabin))
    cool = json.loads((root / "coolant.json").read_text())
    cool["vehicles"]["V07"]["covariance"] = {"names": ["alpha_fuel", "C_cool"], "matrix": [[1e-4, 0.1], [0.1, 1e4]]}
    (root / "coolant.json").write_text(json.dumps(cool))
    core = {"kind": "thermid.heater_core_fit", "summary": {"ua_W_K": 250.0, "ua_stderr_W_K": 2.0}}
    (root / "heater-core.json").write_text(json.dumps(core))
    u = fitted_uncertainty(root, "V07")
    fam = {f.source: f for f in u.families}
    assert list(fam) == ["cabin.json", "coolant.json V07", "heater-core.json"]
    c = fam["cabin.json"]
    assert c.names == ("C_i", "C_m") and c.values.tolist() == [31000.0, 79000.0]
    assert c.covariance.tolist() == [[4.0, -2.0], [-2.0, 16.0]]
    assert c.lower.tolist() == [1000.0, -np.inf] and c.upper.tolist() == [2e6, np.inf]
    assert fam["coolant.json V07"].names == ("C_cool", "alpha_fuel")
    assert fam["coolant.json V07"].covariance.tolist() == [[1e4, 0.1], [0.1, 1e-4]]
    assert fam["heater-core.json"].covariance.tolist() == [[4.0]]
    # fixed in the fit (UA_im) is neither drawn nor held; heater.json has no covariance
    assert u.held == ("heater.json V07: P1_degC (no covariance)",)
    cool["vehicles"] = {"fleet": cool["vehicles"]["V07"]}
    (root / "coolant.json").write_text(json.dumps(cool))
    assert "coolant.json fleet" in [f.source for f in fitted_uncertainty(root, "V07").families]
    cabin["covariance"]["matrix"] = [[4.0]]
    (root / "cabin.json").write_text(json.dumps(cabin))
    with pytest.raises(ConfigError, match=r"cabin.json: covariance of cabin.json is \(1, 1\) for 3 names"):
        fitted_uncertainty(root, "V07")


def test_draws_are_correlated_truncated_and_seeded():
    from thermid.sim.calibration import (
        FitUncertainty,
        ParameterFamily,
        draw_family,
        draw_parameter_sets,
    )

    cov = np.array([[1.0, 0.9], [0.9, 1.0]])
    fam = ParameterFamily("f", ("C_cool", "alpha_fuel"), np.array([10.0, 0.5]), cov, np.array([10.0, -np.inf]),
                          np.array([np.inf, np.inf]))
    d = draw_parameter_sets(FitUncertainty((fam,)), 2000, seed=3)
    assert d["C_cool"].min() >= 10.0  # truncated at the estimate: half the rows redrawn
    assert np.corrcoef(d["C_cool"], d["alpha_fuel"])[0, 1] > 0.6
    # the half-normal above the estimate: mean sd sqrt(2/pi), and alpha_fuel follows it
    assert d["C_cool"].mean() - 10.0 == pytest.approx(np.sqrt(2 / np.pi), abs=0.06)
    assert d["alpha_fuel"].mean() - 0.5 == pytest.approx(0.9 * np.sqrt(2 / np.pi), abs=0.08)
    again = draw_parameter_sets(FitUncertainty((fam,)), 2000, seed=3)
    assert all(again[k].tobytes() == d[k].tobytes() for k in d)
    assert not np.array_equal(draw_parameter_sets(FitUncertainty((fam,)), 2000, seed=4)["C_cool"], d["C_cool"])
    zero = ParameterFamily("z", ("C_cool",), np.array([10.0]), np.zeros((1, 1)), np.array([0.0]), np.array([20.0]))
    assert draw_parameter_sets(FitUncertainty((zero,)), 5)["C_cool"].tolist() == [10.0] * 5
    narrow = ParameterFamily("n", ("C_cool",), np.array([10.0]), np.array([[1e6]]), np.array([9.999]),
                             np.array([10.001]))
    with pytest.raises(ConfigError, match=r"n: only \d+ of 20 draws fell inside the bounds of \['C_cool'\]"):
        draw_family(narrow, 10, np.random.default_rng(0), max_rounds=2)
    bad = ParameterFamily("b", ("C_cool", "alpha_fuel"), np.array([10.0, 0.5]), np.array([[1.0, 2.0], [2.0, 1.0]]),
                          np.array([-np.inf] * 2), np.array([np.inf] * 2))
    with pytest.raises(ConfigError, match="b: covariance is not positive semi-definite"):
        draw_family(bad, 3, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"estimates of \['C_cool'\] lie outside their bounds"):
        ParameterFamily("o", ("C_cool",), np.array([30.0]), np.zeros((1, 1)), np.array([0.0]), np.array([20.0]))


def test_promise_band_from_the_fit_covariance():
    from thermid.sim.calibration import (
        BASELINE_P,
        P_NAMES,
        FitUncertainty,
        _summaries,
        draw_parameter_sets,
        total_vehicle_energy_J,
    )

    truth, fit = _truth_and_bad_fit()
    cond = TripConditions()
    res = optimise_grid(cond, model=fit, n=4)
    plain = promised_vs_delivered(res, cond, truth)
    assert plain.promised_band_percent is None and plain.within_fit_uncertainty is None
    # a fit with zero covariance: every draw is the estimate, the band is the promise
    zero = promised_vs_delivered(res, cond, truth, model=fit, n_draws=8,
                                 uncertainty=FitUncertainty((_coolant_family(fit, 0.0, 0.0),)))
    lo, hi = zero.promised_band_percent
    assert lo == pytest.approx(zero.promised_saving_percent, abs=1e-12)
    assert hi == pytest.approx(zero.promised_saving_percent, abs=1e-12)
    assert zero.flagged == plain.flagged and zero.gap_pp == plain.gap_pp
    assert zero.band.drivers == () and zero.within_fit_uncertainty is (lo <= zero.delivered_saving_percent <= hi)
    # a wide one: 20 % on C_cool, 0.05 on alpha_fuel
    wide_u = FitUncertainty((_coolant_family(fit, 0.2, 0.05, rho=0.5),), ("heater.json: P1_degC (no covariance)",))
    wide = promised_vs_delivered(res, cond, truth, model=fit, uncertainty=wide_u, n_draws=16, seed=7)
    lo, hi = wide.promised_band_percent
    assert lo < wide.promised_saving_percent < hi and hi - lo > 1.0
    assert wide.within_fit_uncertainty is (lo <= wide.delivered_saving_percent <= hi)
    d = wide.as_dict()
    assert d["promise_n_draws"] == 16 and d["promise_seed"] == 7 and len(d["promised_draws_percent"]) == 16
    assert d["promise_drawn_fits"] == ["coolant"] and d["promise_held_fits"] == ["heater.json: P1_degC (no covariance)"]
    assert len(d["baseline_engine_on_events_draws"]) == 16 and 0 <= d["recommended_feasible_draws"] <= 16
    # each draw's promise is the drawn model's, replayed alone
    draws = draw_parameter_sets(wide_u, 16, seed=7)
    for j in (0, 9):
        m = fit.with_parameters(**{k: float(v[j]) for k, v in draws.items()})
        y = _summaries(m, cond, {k: np.array([BASELINE_P[k], res.best_P[k]]) for k in P_NAMES}, 900.0)
        e = total_vehicle_energy_J(y)
        assert d["promised_draws_percent"][j] == pytest.approx(100 * (e[0] - e[1]) / e[0], abs=1e-9)
    # deterministic for a seed
    again = promised_vs_delivered(res, cond, truth, model=fit, uncertainty=wide_u, n_draws=16, seed=7)
    assert json.dumps(again.as_dict(), sort_keys=True) == json.dumps(d, sort_keys=True)
    other = promised_vs_delivered(res, cond, truth, model=fit, uncertainty=wide_u, n_draws=16, seed=8)
    assert other.as_dict()["promised_draws_percent"] != d["promised_draws_percent"]
    assert promised_vs_delivered(res, cond, truth, model=fit, uncertainty=FitUncertainty()).promised_band_percent is None
    with pytest.raises(ConfigError, match="the promise's band needs the recommending model"):
        promised_vs_delivered(res, cond, truth, uncertainty=wide_u)


def test_promise_names_the_parameters_with_the_widest_effect():
    from thermid.reports.chapter5 import promise_drivers_text
    from thermid.sim.calibration import (
        FitUncertainty,
        ParameterFamily,
        chance_correlation,
        promise_drivers,
        quadratic_correlation,
    )

    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 64))
    ranked = promise_drivers(3.0 * a + 0.3 * b, {"b": b, "a": a, "c": np.zeros(64)}, {"a": "fa", "b": "fb"})
    assert [r["name"] for r in ranked] == ["a", "b"] and ranked[0]["source"] == "fa"
    assert ranked[0]["correlation"] == pytest.approx(np.corrcoef(a, 3.0 * a + 0.3 * b)[0, 1])
    assert promise_drivers(np.ones(64), {"a": a}, {}) == []
    # a promise peaking inside the draws: no linear correlation, the quadratic one sees it
    assert abs(np.corrcoef(a, a * a)[0, 1]) < 0.3 and quadratic_correlation(a, a * a) == pytest.approx(1.0)
    assert quadratic_correlation(a, 2.0 * a + 1.0) == pytest.approx(1.0)
    # no effect: above the chance level in about 5 % of 32 draws
    noise = np.random.default_rng(1).normal(size=(2000, 2, 32))
    hits = np.mean([quadratic_correlation(x, y) > chance_correlation(32) for x, y in noise])
    assert hits == pytest.approx(0.05, abs=0.015)
    # on the simulator: of the shell conductance and the heater's loss-table reduction, the
    # one drawn wide leads and alone beats chance; the other, drawn 0.01 % wide, has no say
    # beyond the chance correlation of its draws with the promise
    model = FleetVehicle("V01", 0).model(DEFAULT_EFFECTS)
    cond = TripConditions()
    res = optimise_grid(cond, model=model, n=4)

    def one(name: str, rel: float, source: str) -> ParameterFamily:
        p = model.parameters[name]
        return ParameterFamily(source, (name,), np.array([p.value]), np.array([[(rel * p.value) ** 2]]),
                               np.array([p.min]), np.array([p.max]))

    for wide, rel, narrow, n in (("UA_ew", 0.3, "k_heater_loss", 32), ("k_heater_loss", 0.1, "UA_ew", 24)):
        u = FitUncertainty((one(narrow, 1e-4, "narrow fit"), one(wide, rel, "wide fit")))
        chk = promised_vs_delivered(res, cond, model, model=model, uncertainty=u, n_draws=n)
        top, other = chk.band.drivers
        assert top["name"] == wide and top["source"] == "wide fit"
        assert top["quadratic_correlation"] > chk.band.chance_correlation > other["quadratic_correlation"]
        assert promise_drivers_text(chk.as_dict()) == wide


def _promise_row(**kw) -> dict:
    row = {"vehicle": "V01", "case": "§5.2.1 integrated", "recommended_P1_degC": 62.8, "recommended_P2_degC": 60.0,
           "recommended_P3_degC": 40.0, "promised_saving_percent": 14.94, "delivered_saving_percent": 11.94,
           "gap_pp": 3.0, "flagged": True, "tolerance_pp": 2.0, "promised_band_percent": [11.5, 15.6],
           "within_fit_uncertainty": True, "promise_n_draws": 32, "promise_seed": 0,
           "baseline_engine_on_events_draws": [4] * 28 + [5] * 4, "recommended_feasible_draws": 30,
           "promise_drivers": [{"name": "C_w", "source": "cabin.json", "correlation": -0.71,
                                "quadratic_correlation": 0.74},
                               {"name": "k_heater_loss", "source": "coolant.json V01", "correlation": 0.55,
                                "quadratic_correlation": 0.56},
                               {"name": "C_i", "source": "cabin.json", "correlation": 0.1,
                                "quadratic_correlation": 0.3}],
           "promise_driver_chance_correlation": 0.43,
           "promise_drawn_fits": ["cabin.json", "coolant.json V01"],
           "promise_held_fits": ["heater.json V01: P1_degC (no covariance)"]}
    return {**row, **kw}


def test_report_says_whether_a_flagged_gap_is_within_the_fit_uncertainty(tmp_path):
    from thermid.reports import chapter5 as rc5
    from thermid.reports.inputs import ReportInputs

    assert rc5.promise_verdict(_promise_row()) == (
        "flagged: the gap 3.0 pp is within the fitted model's 95 % band 11.5 .. 15.6 %: "
        "the fit days do not pin C_w / k_heater_loss")
    out = rc5.promise_verdict(_promise_row(promised_band_percent=[13.1, 15.0], within_fit_uncertainty=False))
    assert out == ("flagged: the gap 3.0 pp; the delivered 11.9 % lies outside the fitted model's 95 % band "
                   "13.1 .. 15.0 %: the gap is more than the fit's own uncertainty; the promise moves most with "
                   "C_w / k_heater_loss")
    weak = [{"name": "C_i", "source": "cabin.json", "correlation": -0.19, "quadratic_correlation": 0.35}]
    assert rc5.promise_verdict(_promise_row(promise_drivers=weak)).endswith(
        "; no drawn parameter moves the promise beyond chance, the largest correlation being 0.35 (C_i)")
    assert rc5.promise_verdict(_promise_row(gap_pp=0.4, flagged=False)) == (
        "ok: the gap 0.4 pp <= 2 pp; the delivered saving lies within the fitted model's 95 % band 11.5 .. 15.6 %")
    assert rc5.promise_verdict(_promise_row(promised_band_percent=None, within_fit_uncertainty=None)) == (
        "flagged: the gap 3.0 pp; no fit covariance recorded, so the promise has no band")
    opt = {"vehicles": [], "promised_vs_delivered": [_promise_row(), _promise_row(
        case="§5.1.1 integrated", promised_band_percent=None, within_fit_uncertainty=None, flagged=False,
        gap_pp=-0.04, baseline_engine_on_events_draws=None, recommended_feasible_draws=None)]}
    sec = rc5.section(ReportInputs(results=tmp_path, lake=tmp_path, extra={rc5.OPTIMIZE_JSON: opt}))
    first, second = sec["promise"]
    assert first["band"] == "11.5 .. 15.6" and first["events"] == "4 ×28, 5 ×4" and first["flagged"]
    assert first["comfort"] == "30/32"
    assert first["verdict"].startswith("flagged: the gap 3.0 pp is within")
    assert second["band"] == "n/a" and second["events"] == "n/a" and second["gap"] == "-0.0"
    assert second["comfort"] == "n/a" and second["verdict"] == (
        "ok: the gap 0.0 pp <= 2 pp; no fit covariance recorded, so the promise has no band")
    assert sec["promise_fits"] == [{"vehicle": "V01", "n": 32, "seed": "seed 0", "drawn": "cabin.json, coolant.json V01",
                                    "held": "heater.json V01: P1_degC (no covariance)"}]
    robust = rc5._promise_fits([_promise_row(recommendation="expected", expected_seed=0, promise_seed=3964924996)])
    assert robust[0]["seed"] == "fresh draws of the choice's seed 0"


# ----------------------------------------------------------------------------- robust recommendation
def test_robust_recommendation_maximises_the_expected_saving():
    from thermid.sim.calibration import (
        FitUncertainty,
        fresh_seed,
        optimise_grid_robust,
        promise_band,
    )

    truth, fit = _truth_and_bad_fit()
    cond = TripConditions()
    point = optimise_grid(cond, model=fit, n=4)
    # no uncertainty: every draw is the estimate, the robust choice is the point optimum
    zero = FitUncertainty((_coolant_family(fit, 0.0, 0.0),))
    r0 = optimise_grid_robust(cond, model=fit, uncertainty=zero, n=4, n_draws=4)
    assert r0.best_P == point.best_P and r0.method == "grid_robust"
    assert r0.expected.saving_percent == pytest.approx(point.total_saving_percent, abs=1e-9)
    assert r0.promised_saving_percent == r0.expected.saving_percent and r0.expected.feasible_fraction == 1.0
    # a wide one: the choice has the largest mean saving over its draws among the sets kept
    # comfortable on 95 % of them, the point optimum's included
    wide = FitUncertainty((_coolant_family(fit, 0.2, 0.05, rho=0.5),))
    r = optimise_grid_robust(cond, model=fit, uncertainty=wide, n=4, n_draws=12, seed=3)
    tab = r.grid
    kept = tab[tab["feasible_fraction"] >= 0.95]
    assert r.expected.selection_saving_percent == pytest.approx(kept["expected_saving_percent"].max(), abs=1e-12)
    i = tab.index[(tab[list(r.best_P)] == pd.Series(r.best_P)).all(axis=1)][0]
    assert tab.loc[i, "expected_saving_percent"] == pytest.approx(r.expected.selection_saving_percent, abs=1e-12)
    # the promise is measured on fresh draws, the choosing ones' best mean being biased up
    fresh = promise_band(r, cond, fit, wide, n_draws=12, seed=fresh_seed(3))
    assert r.expected.saving_percent == pytest.approx(np.mean(fresh.promised_percent), abs=1e-12)
    pb = promise_band(point, cond, fit, wide, n_draws=12, seed=fresh_seed(3))
    assert r.expected.point_expected_saving_percent == pytest.approx(np.mean(pb.promised_percent), abs=1e-12)
    assert r.expected.point_P == point.best_P and fresh_seed(3) != 3
    # the promise's check promises the expected saving
    chk = promised_vs_delivered(r, cond, truth, case="robust")
    assert chk.recommendation == "expected" and chk.promised_saving_percent == r.expected.saving_percent
    assert chk.as_dict()["expected"]["point_P"] == point.best_P
    again = optimise_grid_robust(cond, model=fit, uncertainty=wide, n=4, n_draws=12, seed=3)
    assert json.dumps(again.as_dict(), sort_keys=True) == json.dumps(r.as_dict(), sort_keys=True)
    with pytest.raises(ConfigError, match="a robust recommendation needs fits with a covariance"):
        optimise_grid_robust(cond, model=fit, uncertainty=FitUncertainty(), n=4)
    with pytest.raises(ConfigError, match="n_draws >= 2"):
        optimise_grid_robust(cond, model=fit, uncertainty=wide, n=4, n_draws=1)


def test_report_notes_the_point_optimum_under_a_robust_promise():
    from thermid.reports import chapter5 as rc5

    assert rc5._point_note(_promise_row()) == ""
    row = _promise_row(recommendation="expected", point_P1_degC=60.0, point_P2_degC=55.0, point_P3_degC=41.1,
                       expected_point_saving_percent=14.26)
    row.update(recommended_P1_degC=60.0, recommended_P2_degC=55.0, recommended_P3_degC=41.1)
    assert rc5._point_note(row) == "expected over the draws; the point optimum (the same thresholds) promised 14.3"
    row.update(recommended_P2_degC=57.2)
    assert rc5._point_note(row) == "expected over the draws; the point optimum (60.0/55.0/41.1 °C) promised 14.3"


def test_mc_robust_recommendation_is_each_trips_optimise_grid_robust():
    from thermid.sim.calibration import COORDINATED_DOMAIN, FitUncertainty, optimise_grid_robust

    truth, fit = _truth_and_bad_fit()
    wide = FitUncertainty((_coolant_family(fit, 0.2, 0.05, rho=0.5),))
    spec = MonteCarloSpec(ambient_mean_degC=-6.0, ambient_sd_degC=3.0)
    kw = {"spec": spec, "model": fit, "truth_model": truth, "grid_n": 3, "seed": 2, "uncertainty": wide,
          "robust_draws": 4, "robust_seed": 5, "strategies": ("integrated", "coordinated")}
    r = montecarlo(3, **kw)
    d = r.draws
    for j in range(3):
        row = d.iloc[j]
        cond = TripConditions(ambient_temp_degC=float(row.ambient_temp_degC))
        for s, dom in (("integrated", None), ("coordinated", COORDINATED_DOMAIN)):
            one = optimise_grid_robust(cond, model=fit, uncertainty=wide, n=3, n_draws=4, seed=5,
                                       **({"domain": dom} if dom else {}))
            assert {k: row[f"{s}_{k}"] for k in one.best_P} == one.best_P, (j, s)
            assert row[f"{s}_expected_saving_percent"] == pytest.approx(one.expected.saving_percent, abs=1e-9)
            assert row[f"{s}_feasible_fraction"] == pytest.approx(one.expected.feasible_fraction, abs=1e-12)
            assert row[f"{s}_total_MJ"] == pytest.approx(one.best.total_MJ, rel=1e-9)  # the fitted model's
            # the promise is the expected saving
            assert row[f"{s}_promise_gap_pp"] == pytest.approx(
                row[f"{s}_expected_saving_percent"] - row[f"{s}_delivered_total_saving_percent"], abs=1e-12)
    doc = r.as_dict()
    assert doc["recommendation"] == "expected" and doc["robust_draws"] == 4 and doc["robust_seed"] == 5
    assert doc["statistics"]["integrated"]["mean_promised_total_saving_percent"] == pytest.approx(
        d.integrated_expected_saving_percent.mean(), abs=1e-12)
    with pytest.raises(ConfigError, match="need optimiser='grid'"):
        montecarlo(2, **{**kw, "truth_model": None}, optimiser="de")
    with pytest.raises(ConfigError, match="need fits with a covariance"):
        montecarlo(2, **{**kw, "uncertainty": FitUncertainty()})
    assert montecarlo(2, **{**kw, "robust_draws": 0}).as_dict()["recommendation"] == "point"
