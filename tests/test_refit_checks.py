"""Follow-ups of issues 14 and 17: every command that rebuilds a fitted model refuses a
changed vehicle file; the BEV cabin fit runs to convergence without
``--vary-initial-states``; the coolant fit identifies the idle loss from catalyst days."""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.errors import VehicleSpecError
from thermid.ident.model_file import vehicle_record
from thermid.vehicles.spec import load_vehicle


def _run(*args) -> tuple[int, str]:
    r = CliRunner().invoke(app, [str(a) for a in args])
    return r.exit_code, " ".join(r.output.split())


@pytest.fixture
def user_vehicle_fit(tmp_path):
    """A user vehicle (the BEV's file renamed, one value changed) and a fit file that
    records it, as ``thermid fit cabin --vehicle my_bev --vehicles-dir ...`` would."""
    src = load_vehicle("bev_compact").folder / "vehicle.yaml"
    vdir = tmp_path / "vehicles"
    mine = vdir / "my_bev" / "vehicle.yaml"
    mine.parent.mkdir(parents=True)
    mine.write_text(src.read_text().replace("name: bev_compact", "name: my_bev")
                    .replace("auxiliary_W: 250.0", "auxiliary_W: 180.0"))
    rec = vehicle_record(load_vehicle("my_bev", vdir))
    fit = tmp_path / "cabin.json"
    fit.write_text(json.dumps({"schema_version": 1, "settings": {"vehicle": rec}}))
    return fit, vdir, mine, rec["sha256"]


COMMANDS = {
    "validate": ("validate", "--out", "val.json"),
    "compare": ("compare", "--out", "cmp.json"),
    "diagnose": ("diagnose", "--out", "dg.json"),
    "extend": ("extend", "--effect", "infiltration", "--out", "ext.json", "--lineage", "lin.jsonl"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_refit_command_refuses_a_changed_vehicle_file(user_vehicle_fit, tmp_path, command):
    fit, vdir, mine, old = user_vehicle_fit
    name, *rest = COMMANDS[command]
    args = (name, "--lake", tmp_path / "no_lake", "--fit", fit, "--vehicles-dir", vdir,
            *[tmp_path / a if a.endswith(("json", "jsonl")) else a for a in rest])
    # unchanged: the vehicle check passes and the command goes on to the lake check
    code, out = _run(*args)
    assert code == 1 and f"no lake at {tmp_path / 'no_lake'}" in out, out
    assert "changed since the fit" not in out
    mine.write_text(mine.read_text().replace("auxiliary_W: 180.0", "auxiliary_W: 190.0"))
    new = hashlib.sha256(mine.read_bytes()).hexdigest()
    code, out = _run(*args)
    assert code == VehicleSpecError.exit_code, out
    assert (f"{fit}, settings.vehicle: vehicle 'my_bev' ({mine}) changed since the fit "
            f"(sha256 {old} at the fit, {new} now) — restore the file or refit with "
            "--vehicle") in out
    assert "no lake" not in out  # refused before anything is read


@pytest.fixture(scope="module")
def bev_default_fit(tmp_path_factory):
    """``thermid fit cabin --vehicle bev_compact`` on test_bev_cli's two-car BEV fleet
    (shared, read-only) without ``--vary-initial-states``: soaked cars, one T_i0 per day."""
    from _fleets import fleet
    from test_bev_cli import HELD_OUT, build_bev_lake

    root, _ = fleet("bev_cli", build_bev_lake, vehicles=("E01", "E02"), hidden=())
    out = tmp_path_factory.mktemp("bev_default") / "cabin.json"
    code, text = _run("fit", "cabin", "--lake", root / "lake", "--vehicle", "bev_compact",
                      "--held-out", HELD_OUT, "--out", out)
    assert code == 0, text
    truths = {v: json.loads((root / "export" / "_truth" / v / "cold_drive_m10.json").read_text())
              ["truth_parameters"] for v in ("E01", "E02")}
    return json.loads(out.read_text()), text, truths


@pytest.mark.slow  # the shared BEV fleet and one pooled + two per-car cabin fits
def test_bev_fit_of_two_cars_has_between_vehicle_intervals(bev_default_fit):
    """The optimiser converges (the same optimum from the truth), but one parameter set
    cannot fit two cars whose capacities differ: every day's residual follows its car
    (lag-1 autocorrelation at the cap), n_eff < the free parameters, no interval. The
    per-car fits give the between-vehicle interval, which holds both cars' truths."""
    fit, text, truths = bev_default_fit
    shared = [p for p in fit["parameters"] if p["vary"] and not p["per_day"]]
    assert [p["name"] for p in shared] == ["C_i", "C_m", "C_w", "UA_ew", "eta_ptc"]
    assert fit["statistics"]["n_eff"] < fit["statistics"]["n_free"]  # the pooled fit alone: none
    per_car = fit["settings"]["per_vehicle_parameters"]
    assert sorted(per_car) == ["E01", "E02"]
    for p in shared:
        assert fit["identifiability"][p["name"]]["status"] == "ok"
        assert "between-vehicle random effects over 2 vehicles" in \
            fit["identifiability"][p["name"]]["reason"]
        lo, hi = p["ci95"]
        assert p["min"] < lo < p["value"] < hi < p["max"], p
        for car, truth in truths.items():
            assert lo < truth[p["name"]] < hi, (p["name"], car, truth[p["name"]], lo, hi)
        assert p["value"] != p["init_value"]
        # each car's own fit is sharp and sits within 3 % of that car's truth
        for car, truth in truths.items():
            est = per_car[car][p["name"]]
            assert est["stderr"] < 0.01 * abs(est["value"])
            assert est["value"] == pytest.approx(truth[p["name"]], rel=0.03)
    # the cars' difference is found with its sign: E01's walls hold more heat than E02's
    assert truths["E01"]["C_w"] > 1.05 * truths["E02"]["C_w"]
    assert per_car["E01"]["C_w"]["value"] > 1.05 * per_car["E02"]["C_w"]["value"]
    assert "the 2 cars (E01, E02) differ beyond one parameter set" in text
    # the start moved: capacities and the heater efficiency off their vehicle-file values
    start = {p["name"]: p["init_value"] for p in shared}
    assert (start["C_m"], start["eta_ptc"]) == (70000.0, 0.92)
    got = {p["name"]: p["value"] for p in shared}
    assert got["C_m"] < 0.98 * start["C_m"] and got["eta_ptc"] < 0.995 * start["eta_ptc"]


@pytest.fixture(scope="module")
def coolant_fits(shared_fleet, tmp_path_factory):
    """``thermid fit coolant`` on test_powertrain_testbench's one-car fleet (V02: both
    cruises, both cold drives, five shortened catalyst days; shared, read-only), with
    the default day selection and with the catalyst days left out (``--days``); and on a
    copy of its lake with V02's flow-bench day ingested (``"flow_bench"``: the fit takes
    V02's own blower curve; its lake, path and JSON in ``fits["flow_bench_lake"]``,
    ``["flow_bench_path"]`` and ``["flow_bench_doc"]``; the shared lake and the default fit's JSON in ``fits["lake"]``, ``["default_path"]``; the truth's vehicle record in
    ``fits["truth_vehicle"]``)."""
    from _fleets import build_testbench_lake
    from test_powertrain_testbench import CATALYST_DAYS, COOLANT_DAYS, SHORT_CATALYST, VEHICLE

    from thermid.testbench.fleet import DEMO_EFFECTS, make_day

    days = [[d, {"scenario": d, "effects": list(DEMO_EFFECTS), "seed": 3, "vehicle": VEHICLE}]
            for d in COOLANT_DAYS]
    days += [[d, {"scenario": d, "effects": list(DEMO_EFFECTS), "seed": 3, "vehicle": VEHICLE,
                  **SHORT_CATALYST}] for d in CATALYST_DAYS]
    entry, meta = shared_fleet("powertrain_testbench", build_testbench_lake, days=days)
    out = tmp_path_factory.mktemp("coolant_idle")
    no_catalyst = ",".join(k for _, keys in meta["groups"] for k in keys if "_catalyst_" not in k)
    fits = {}
    for name, extra in (("default", []), ("no_catalyst", ["--days", no_catalyst])):
        code, text = _run("fit", "coolant", "--lake", entry / "lake", "--out", out / f"{name}.json",
                          *extra)
        assert code == 0, text
        fits[name] = json.loads((out / f"{name}.json").read_text())["vehicles"][VEHICLE]
    lake = out / "bench" / "lake"
    shutil.copytree(entry / "lake", lake)
    bench_day = make_day(out / "bench" / "raw", "flow_bench", effects=list(DEMO_EFFECTS), seed=3,
                         vehicle=VEHICLE)
    code, text = _run("ingest", bench_day, "--lake", lake)
    assert code == 0, text
    code, text = _run("fit", "coolant", "--lake", lake, "--out", out / "flow_bench.json")
    assert code == 0, text
    assert f"blower curve of {VEHICLE}: {VEHICLE}/{bench_day.name} (relative stderr" in text
    doc = json.loads((out / "flow_bench.json").read_text())
    fits.update(lake=entry / "lake", default_path=out / "default.json")
    fits.update(flow_bench=doc["vehicles"][VEHICLE], flow_bench_doc=doc, flow_bench_lake=lake,
                flow_bench_path=out / "flow_bench.json")
    record = json.loads(next((entry / "raw" / "_truth" / VEHICLE).glob("*cold_mtudc_m10.json"))
                        .read_text())
    fits["truth_vehicle"] = record["vehicle"]
    truth = record["model"]["parameters"]
    return fits, truth, json.loads((out / "default.json").read_text())["split"]["vehicles"][VEHICLE]


@pytest.mark.slow  # the shared powertrain fleet, a coolant fit and two optimisations
def test_a_coolant_fit_on_one_cruise_day_breaks_its_promises_and_is_flagged(coolant_fits, tmp_path):
    """Issue 16's check of the flag on a fit from too few days: the coolant fitted on the
    55 mph cruise alone (no heater valve opening, no cold start, no standstill) against
    the fit of its eight days, each recommending §5.1.1 / §5.2.1 thresholds for V02 that
    the truth vehicle then drives. The cabin, heater and catalyst stay nominal in both."""
    from test_powertrain_testbench import VEHICLE

    fits, _truth, split = coolant_fits
    (one,) = [d for d in split["fit"] if d.endswith("_coolant_cruise_55mph")]
    gaps = {}
    for name, extra in (("one_day", ["--days", one, "--holdout", "0"]), ("all_days", [])):
        d = tmp_path / name
        d.mkdir()
        if name == "all_days":
            (d / "coolant.json").write_text(fits["default_path"].read_text())
        else:
            code, text = _run("fit", "coolant", "--lake", fits["lake"], "--out", d / "coolant.json", *extra)
            assert code == 0, text
        code, text = _run("optimize", "--fits", d, "--lake", fits["lake"], "--vehicle", VEHICLE, "--grid-n", "5",
                          "--promise-draws", "8", "--out", d / "optimize.json")
        assert code == 0, text
        rows = json.loads((d / "optimize.json").read_text())["promised_vs_delivered"]
        assert [r["case"] for r in rows] == ["§5.1.1 integrated", "§5.2.1 integrated", "§5.2.1 Case B coordinated"]
        gaps[name] = rows
        if name == "one_day":
            assert "FLAG" in text
    for few, full in zip(gaps["one_day"], gaps["all_days"], strict=True):
        assert few["flagged"] == (abs(few["gap_pp"]) > few["tolerance_pp"])
        # the eight days' fit keeps every promise within 2 pp
        assert not full["flagged"] and abs(full["gap_pp"]) <= 2.0, full["case"]
        # nor does the one-day fit know what it does not know: it records no covariance
        # (hA_cool_3 at its bound, nothing else identified), so no band covers the delivery
        assert few["within_fit_uncertainty"] is not True and few["recommendation"] == "point"
    # the one-day fit's §5.1.1 promise (its cold start) is broken and flagged
    few = gaps["one_day"][0]
    assert few["flagged"] and few["gap_pp"] > 2.0 and abs(gaps["all_days"][0]["gap_pp"]) < few["gap_pp"] / 3
    from thermid.reports.chapter5 import promise_verdict

    assert promise_verdict(few) == (f"flagged: the gap {few['gap_pp']:.1f} pp; no fit covariance recorded, "
                                    "so the promise has no band")


def _value_and_ratio(fit: dict) -> tuple[dict, float, float]:
    """Parameter values, and the standstill cool-down rate hA_cool_0 / C_cool [s^-1] with
    its delta-method standard error from the fit's covariance."""
    import numpy as np

    vals = {p["name"]: p["value"] for p in fit["parameters"] if not p["per_day"]}
    names, cov = fit["covariance"]["names"], np.asarray(fit["covariance"]["matrix"], float)
    i, j = names.index("hA_cool_0"), names.index("C_cool")
    ratio = vals["hA_cool_0"] / vals["C_cool"]
    grad = np.array([1.0 / vals["C_cool"], -ratio / vals["C_cool"]])
    sub = cov[np.ix_([i, j], [i, j])]
    return vals, ratio, float(np.sqrt(grad @ sub @ grad))


@pytest.mark.slow  # the shared powertrain fleet and two coolant fits
def test_coolant_fit_learns_the_standstill_loss_from_the_catalyst_days(coolant_fits):
    fits, truth, split = coolant_fits
    assert split["heldout"] == ["V02/2026-01-16_cold_mtudc_m4"]  # the held-out rule kept
    assert sum("_catalyst_" in d for d in split["fit"]) == 5 and len(split["fit"]) == 8
    true_rate = truth["hA_cool_0"] / truth["C_cool"]
    vals, rate, se = _value_and_ratio(fits["default"])
    old, old_rate, old_se = _value_and_ratio(fits["no_catalyst"])
    # the cool-down rate at standstill is what the idle days measure: within its interval,
    # nearer the truth and known far better than without them
    assert abs(rate - true_rate) < 1.96 * se, (rate, se, true_rate)
    assert abs(old_rate - true_rate) > abs(rate - true_rate)
    assert old_se > 3 * se, (old_se, se)
    # hA_cool_0 itself carries the table's common scale (checked below: the draw that fixes
    # it comes through the default blower curve), so its interval is what the idle days
    # narrow; without the catalyst days and with the fuel rate logged as its mean over each
    # second, its value was nearer the truth by chance (-2.0 % against -3.1 %)
    p = next(p for p in fits["default"]["parameters"] if p["name"] == "hA_cool_0")
    q = next(p for p in fits["no_catalyst"]["parameters"] if p["name"] == "hA_cool_0")
    assert (p["ci95"][1] - p["ci95"][0]) < 0.25 * (q["ci95"][1] - q["ci95"][0])
    # every table value and C_cool carry the same few-percent scale as the heater-core
    # draw they are fixed by (here the default blower curve: this lake has no flow bench)
    for name in ("hA_cool_0", "hA_cool_1", "hA_cool_2", "hA_cool_3", "C_cool"):
        assert vals[name] / truth[name] == pytest.approx(vals["C_cool"] / truth["C_cool"], rel=0.01)


@pytest.mark.slow  # the shared powertrain fleet and three coolant fits
def test_coolant_fit_takes_the_cars_blower_curve(coolant_fits):
    """The heater-core draw, Eq. (3.16), on V02's flow-bench curve (it blows 2.7 % more than
    the default curve): the known heat flow the whole scale of Eq. (3.13) hangs on grows
    by that factor, and so do alpha, every table value and C_cool (issue 17)."""
    import numpy as np

    from thermid.ident.coolant import coolant_blower
    from thermid.sim.blower import BlowerCurve

    fits, truth, _ = coolant_fits
    car = fits["truth_vehicle"]
    new, old = fits["flow_bench"], fits["default"]
    curve = coolant_blower(new["settings"], "V02")
    assert curve is not None and curve.source.endswith("_flow_bench")
    assert coolant_blower(old["settings"], "V02").source == "default"
    # the flow-bench fit of the curve sits within 1 % of the car's true curve
    true_curve = BlowerCurve.from_dict(car["blower_curve"])
    fan = np.arange(1.0, 9.0)
    for mode in ("face", "defrost"):
        for on in (False, True):
            np.testing.assert_allclose(curve.volume_flow_m3_s(fan, mode, on),
                                       true_curve.volume_flow_m3_s(fan, mode, on), rtol=0.01)
    vals = {p["name"]: p for p in new["parameters"] if not p["per_day"]}
    before = {p["name"]: p["value"] for p in old["parameters"] if not p["per_day"]}
    for name in ("alpha_fuel", "hA_cool_0", "hA_cool_1", "hA_cool_2", "hA_cool_3", "C_cool"):
        p = vals[name]
        # the whole scale moves by the car's blower factor over the default curve ...
        assert p["value"] / before[name] == pytest.approx(car["factors"]["blower"], rel=0.004), name
        # ... toward the truth, by more than the interval's half-width
        half = 0.5 * (p["ci95"][1] - p["ci95"][0])
        assert abs(p["value"] - truth[name]) < abs(before[name] - truth[name]) - half, name
        # and lands within 1.5 % of it
        assert abs(p["value"] / truth[name] - 1.0) < 0.015, (name, p["value"], truth[name])
    # the fuel fraction and C_cool within their intervals
    for name in ("alpha_fuel", "C_cool"):
        assert vals[name]["ci95"][0] < truth[name] < vals[name]["ci95"][1], (name, vals[name], truth[name])


@pytest.mark.slow  # the shared powertrain fleet and three coolant fits
def test_coolant_rebuild_uses_the_recorded_blower_curve(coolant_fits):
    """``fit_days`` (the diagnosis's rebuild) predicts every fit and held-out day of the
    flow-bench fit to 1e-9 K of the fit's own series, from the curve the result records;
    without the record (the default curve) the cold drives move by > 0.01 K."""
    from dataclasses import replace

    import numpy as np

    from thermid.ident.diagnose.lakefit import fit_days, load_fit
    from thermid.ident.diagnose.params import param_arrays

    fits, _, _ = coolant_fits
    lake, doc = fits["flow_bench_lake"], fits["flow_bench_doc"]
    res = load_fit(fits["flow_bench_path"], "V02")
    days = list(doc["split"]["vehicles"]["V02"]["fit"]) + list(doc["split"]["vehicles"]["V02"]["heldout"])
    fd = fit_days(lake, res, days)
    bare = fit_days(lake, replace(res, settings={k: v for k, v in res.settings.items() if k != "coolant"}),
                    days)
    for p, q in zip(fd.problems, bare.problems, strict=True):
        got = np.asarray(p.simulate(param_arrays(fd.values, fd.template, p.day_id)))[0][:, 0]
        want = np.asarray(doc["series"][p.day_id]["predicted"], float)[:, 0]
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9, err_msg=p.day_id)
        other = np.asarray(q.simulate(param_arrays(bare.values, bare.template, q.day_id)))[0][:, 0]
        if "cold_mtudc" in p.day_id:
            assert np.max(np.abs(other - got)) > 0.01, p.day_id


@pytest.mark.parametrize("command", ["optimize", "montecarlo"])
def test_chapter5_commands_refuse_a_fit_whose_vehicle_file_changed(user_vehicle_fit, tmp_path,
                                                                    command):
    """``optimize`` and ``montecarlo`` build the fitted model of a fit folder
    (:func:`~thermid.ident.vehicle_model.fitted_vehicle_model`): a cabin fit made with a
    vehicle file that changed since is refused with both sha256, before any simulation."""
    fit, vdir, mine, old = user_vehicle_fit
    fits = tmp_path / "fits"
    fits.mkdir()
    shutil.copy(fit, fits / "cabin.json")
    mine.write_text(mine.read_text().replace("auxiliary_W: 180.0", "auxiliary_W: 190.0"))
    new = hashlib.sha256(mine.read_bytes()).hexdigest()
    code, out = _run(command, "--fits", fits, "--vehicles-dir", vdir, "--no-truth",
                     "--out", tmp_path / "out.json")
    assert code == VehicleSpecError.exit_code, out
    assert (f"{fits / 'cabin.json'}, settings.vehicle: vehicle 'my_bev' ({mine}) changed since "
            f"the fit (sha256 {old} at the fit, {new} now)") in out
    assert not (tmp_path / "out.json").exists()


def test_fitted_vehicle_model_checks_the_recorded_vehicle(user_vehicle_fit, tmp_path):
    """The API does the same check; an unchanged file passes and the fit's values apply."""
    from thermid.ident.vehicle_model import fitted_parameters

    fit, vdir, mine, _ = user_vehicle_fit
    fits = tmp_path / "fits"
    fits.mkdir()
    doc = {**json.loads(fit.read_text()), "kind": "thermid.fit_result",
           "parameters": [{"name": "C_w", "value": 51234.0}]}
    (fits / "cabin.json").write_text(json.dumps(doc))
    assert fitted_parameters(fits, vehicles_dir=vdir) == {"C_w": (51234.0, "cabin.json")}
    mine.write_text(mine.read_text() + "\n# edited\n")
    with pytest.raises(VehicleSpecError, match=f"sha256 {doc['settings']['vehicle']['sha256']} at the fit"):
        fitted_parameters(fits, vehicles_dir=vdir)
