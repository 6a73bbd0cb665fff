"""Issue 14's check from the command line alone: the battery-electric testbench fleet written
as logger CSVs -> ``thermid import`` -> ``ingest`` -> ``fit cabin --vehicle bev_compact
--held-out`` -> ``validate`` -> ``diagnose``.

The fleet (``thermid testbench make-sample --vehicle bev_compact``: E01 and E02, four trips
each, ``cold_drive_0`` held out, :data:`thermid.testbench.bev.BEV_HELD_OUT`) is imported
with what the user knows of the trips (one occupant, a 22 degC set-point) and is cached
as a shared fleet (:mod:`tests._fleets`); every command after ingest writes outside it.
A second fleet (E01 only) carries the library hidden effect ``infiltration`` in its truth,
which the vehicle file's model lacks: the diagnosis must name it first.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import yaml
from _fleets import fleet
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.baselines import baselines_from_series, pooled_baselines
from thermid.ident.model_file import absent_field_effects, cabin_fitter_keywords
from thermid.testbench.bev import BEV_HELD_OUT, BEV_MODEL, make_bev_sample
from thermid.vehicles.spec import load_vehicle

HELD_OUT = ",".join(f"*{d}" for d in BEV_HELD_OUT)


def _cli(*args, code: int = 0) -> str:
    r = CliRunner().invoke(app, [str(a) for a in args])
    assert r.exit_code == code, (r.output, r.exception)
    return " ".join(r.output.split())


def build_bev_lake(root: Path, vehicles: tuple[str, ...], hidden: tuple[str, ...]) -> dict:
    """``make-sample`` -> ``import`` (one occupant, 22 degC) -> ``ingest``, all by the CLI."""
    export = root / "export"
    args = ["testbench", "make-sample", "--vehicle", BEV_MODEL, "--vehicles", ",".join(vehicles),
            "--out", export]
    out = _cli(*args, *(["--hidden", ",".join(hidden)] if hidden else []))
    assert f"{4 * len(vehicles)} trips written" in out
    for v in vehicles:
        csvs = sorted((export / v).glob("*.csv"))
        out = _cli("import", *csvs, "--mapping", export / v / "Fahrt_cold_drive_0.mapping.yaml",
                   "--vehicle", BEV_MODEL, "--vehicle-id", v, "--out", root / "raw",
                   "--occupants", 1, "--setpoint-c", 22)
        assert out.count(" rows, ") == 4
    out = _cli("ingest", root / "raw", "--all", "--lake", root / "lake")
    assert f"{4 * len(vehicles)} ingested, 0 skipped, 0 rejected" in out
    return {"vehicles": list(vehicles), "hidden": list(hidden)}


def _fit_validate_diagnose(lake: Path, out: Path) -> dict:
    fit = out / "cabin.json"
    texts = {"fit": _cli("fit", "cabin", "--lake", lake, "--vehicle", BEV_MODEL, "--held-out",
                         HELD_OUT, "--vary-initial-states", "--out", fit)}
    texts["validate"] = _cli("validate", "--lake", lake, "--fit", fit, "--out", out / "val.json")
    texts["diagnose"] = _cli("diagnose", "--lake", lake, "--fit", fit,
                             "--out", out / "diagnosis.json")
    return {"texts": texts, "path": fit, "fit": json.loads(fit.read_text()),
            "validation": json.loads((out / "val.json").read_text()),
            "diagnosis": json.loads((out / "diagnosis.json").read_text())}


@pytest.fixture(scope="module")
def bev_run(tmp_path_factory):
    root, _ = fleet("bev_cli", build_bev_lake, vehicles=("E01", "E02"), hidden=())
    return root, _fit_validate_diagnose(root / "lake", tmp_path_factory.mktemp("bev_cli"))


@pytest.fixture(scope="module")
def bev_hidden_run(tmp_path_factory):
    root, _ = fleet("bev_cli_infiltration", build_bev_lake, vehicles=("E01",),
                    hidden=("infiltration",))
    return root, _fit_validate_diagnose(root / "lake", tmp_path_factory.mktemp("bev_hidden"))


def _free_shared(fit: dict) -> list[dict]:
    return [p for p in fit["parameters"] if p["vary"] and not p.get("per_day")]


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_import_writes_what_the_user_knows(bev_run):
    root, _ = bev_run
    m = yaml.safe_load(next((root / "raw" / "E01").glob("*cold_drive_m10/testday.yaml")).read_text())
    assert (m["occupants"], m["setpoint_degC"], m["vehicle_model"]) == (1, 22.0, BEV_MODEL)
    assert "site" not in m and "heading_deg" not in m
    assert m["notes"].endswith("; site, heading unknown")


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_fit_records_the_vehicle_and_its_structure(bev_run):
    _, run = bev_run
    fit = run["fit"]
    sha = hashlib.sha256((load_vehicle(BEV_MODEL).folder / "vehicle.yaml").read_bytes()).hexdigest()
    assert fit["settings"]["vehicle"]["name"] == BEV_MODEL
    assert fit["settings"]["vehicle"]["sha256"] == sha
    assert fit["settings"]["heldout_days"] == [f"{v}/2026-01-22_1720_Fahrt_cold_drive_0"
                                               for v in ("E01", "E02")]
    cab = fit["settings"]["cabin"]
    assert [p["name"] for p in _free_shared(fit)] == ["C_i", "C_m", "C_w", "UA_ew", "eta_ptc"]
    assert "ptc_air" in cab["effects"] and "occupants" in cab["effects"]
    assert "supply_air" not in cab["effects"] and "solar_glass" not in cab["effects"]  # no site
    assert cab["fixed_values"]["A_shell_m2"] == 6.7 and cab["fixed_values"]["Q_aux_W"] == 250.0
    assert cab["bounds"]["eta_ptc"] == [0.3, 1.2]
    assert "site missing on every fitted day" in run["texts"]["fit"]
    assert len(fit["days"]) == 6  # every non-held-out trip of both cars


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_every_free_parameter_has_an_interval_and_none_is_at_a_bound(bev_run):
    _, run = bev_run
    fit = run["fit"]
    assert {v["status"] for v in fit["identifiability"].values()} == {"ok"}
    for p in _free_shared(fit):
        lo, hi = p["ci95"]
        assert p["min"] < lo < p["value"] < hi < p["max"], p
        assert (hi - lo) / p["value"] < 0.1, p
    truths = [json.loads((bev_run[0] / "export" / "_truth" / v / "cold_drive_m10.json").read_text())
              ["truth_parameters"] for v in ("E01", "E02")]
    eta = next(p["value"] for p in fit["parameters"] if p["name"] == "eta_ptc")
    assert min(t["eta_ptc"] for t in truths) * 0.98 < eta < max(t["eta_ptc"] for t in truths) * 1.02


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_heldout_mae_beats_both_baselines_twice(bev_run):
    _, run = bev_run
    held = run["fit"]["metrics"]["heldout"]
    base = run["fit"]["metrics"]["heldout_baselines"]
    assert sorted(held) == run["fit"]["settings"]["heldout_days"]
    for d, chans in held.items():
        m, b = chans["cabin_air_temp_degC"]["mae"], base[d]["cabin_air_temp_degC"]
        assert m <= 0.8
        assert b["model_mae"] == pytest.approx(m, rel=1e-9)
        assert 2 * m <= b["hold_first_mae"] and 2 * m <= b["setpoint_mae"]
        assert b["setpoint_degC"] == 22.0
    # measured numbers of the README section "Your own car" (seed 0)
    maes = sorted(round(c["cabin_air_temp_degC"]["mae"], 3) for c in held.values())
    assert maes == [0.025, 0.048]


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_validate_replays_the_heldout_trips_with_baselines(bev_run):
    _, run = bev_run
    val = run["validation"]
    assert [d["id"] for d in val["days"]] == run["fit"]["settings"]["heldout_days"]
    for d in val["days"]:
        assert val["metrics"]["heldout"][d["id"]]["cabin_air_temp_degC"]["mae"] == pytest.approx(
            run["fit"]["metrics"]["heldout"][d["id"]]["cabin_air_temp_degC"]["mae"], rel=1e-9)
    pooled = val["metrics"]["overall_baselines"]["cabin_air_temp_degC"]
    assert pooled == pooled_baselines(val["metrics"]["heldout_baselines"], "cabin_air_temp_degC")
    assert pooled["skill"] > 2.0
    assert "hold-first 21 | set-point 2.8" in run["texts"]["validate"]


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_diagnose_rebuilds_the_fitted_vehicle_model_exactly(bev_run):
    import numpy as np

    from thermid.ident.diagnose.lakefit import fit_days, load_fit
    from thermid.ident.diagnose.params import param_arrays

    root, run = bev_run
    res = load_fit(run["path"])
    fd = fit_days(root / "lake", run["path"])
    assert sorted(res.residuals) == sorted(p.day_id for p in fd.problems)
    assert "ptc_air" in fd.effects and "supply_air" not in fd.effects
    for p in fd.problems:
        pred = p.simulate(param_arrays(fd.values, fd.template, p.day_id))[0]
        fitted = p.measured + np.asarray(res.residuals[p.day_id], float)
        ok = np.isfinite(fitted)
        assert ok.sum() > 100
        np.testing.assert_allclose(pred[ok], fitted[ok], rtol=0, atol=1e-9)


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_diagnosis_of_the_clean_fleet_looks_at_the_cabin_only_and_finds_nothing(bev_run):
    _, run = bev_run
    out = run["texts"]["diagnose"]
    assert ("vehicle bev_compact (bev) has no engine coolant loop and no catalyst: no coolant or "
            "catalyst model to diagnose, the diagnosis looks at the cabin only") in out
    assert "no candidate is significant at 5 % (Holm)" in out
    assert not run["diagnosis"]["verdict"]["answer"]
    # an irradiance driver is bounded by this car's sunlit area (its vehicle file's
    # surfaces), not the default vehicle's
    from thermid.sim.geometry import geometry_of
    from thermid.vehicles.spec import load_vehicle

    g = geometry_of(load_vehicle(BEV_MODEL))
    area = run["diagnosis"]["explanation"]["sunlit_area_m2"]
    assert area == pytest.approx(g.glass_area_m2 + g.opaque_area_m2, rel=1e-12)
    assert area == pytest.approx(8.55, abs=1e-9)  # 5.6 m^2 opaque + 2.95 m^2 glass


@pytest.mark.slow  # the module fleet: make-sample, import, ingest, fit, diagnose
def test_diagnosis_names_the_hidden_infiltration_first(bev_hidden_run):
    _, run = bev_hidden_run
    dg = run["diagnosis"]
    assert dg["verdict"]["answer"] == "infiltration"
    first = min(dg["rows"], key=lambda r: r["rank_a"])
    assert first["candidate"] == "infiltration" and first["score_p_holm"] < 1e-3
    assert first["score_beta_hat"] == pytest.approx(0.002, rel=0.2)  # the truth's k_inf [kg/m]
    # the model without infiltration is worse on the held-out drive: the check says so
    held = run["fit"]["metrics"]["heldout"]
    assert min(c["cabin_air_temp_degC"]["mae"] for c in held.values()) > 0.3


# ----------------------------------------------------------------------------- fast checks
def test_missing_occupants_and_setpoint_leave_out_their_effects_and_say_so(tmp_path):
    trips = make_bev_sample(tmp_path / "export", seed=3, vehicles=("E01",), days=("cold_drive_0",),
                            duration_s=600)
    _cli("import", trips[0].csv_path, "--mapping", trips[0].mapping_path, "--vehicle", BEV_MODEL,
         "--vehicle-id", "E01", "--out", tmp_path / "raw")
    day = next((tmp_path / "raw" / "E01").iterdir())
    m = yaml.safe_load((day / "testday.yaml").read_text())
    assert not {"occupants", "setpoint_degC", "site", "heading_deg"} & set(m)
    assert m["notes"].endswith("site, heading, set-point, occupants unknown")
    _cli("ingest", day, "--lake", tmp_path / "lake")
    out = _cli("fit", "cabin", "--lake", tmp_path / "lake", "--vehicle", BEV_MODEL,
               "--free", "C_i,eta_ptc", "--out", tmp_path / "cabin.json")
    assert ("testday.yaml occupants missing on every fitted day: occupants unknown: the occupant "
            "heat load is left out (effect occupants off); give it with thermid import "
            "--occupants") in out
    assert ("testday.yaml setpoint_degC missing on every fitted day: set-point unknown: "
            "climate-control regulation and the set-point baseline are left out (supply air must "
            "be measured); give it with thermid import --setpoint-c") in out
    fit = json.loads((tmp_path / "cabin.json").read_text())
    assert "occupants" not in fit["settings"]["cabin"]["effects"]
    assert any("occupants missing" in w for w in fit["warnings"])


def test_absent_fields_drop_an_effect_only_when_every_day_lacks_them():
    effects = ("occupants", "solar_glass", "ptc_air")
    kept, notes = absent_field_effects(
        {"E01/a": {"manifest": {"occupants": 2, "setpoint_degC": 21.0}},
         "E01/b": {"manifest": {"setpoint_degC": 21.0}}}, effects)
    assert kept == ("occupants", "ptc_air")  # no day has a site: solar_glass off
    assert [n.split(":")[0] for n in notes] == [
        "testday.yaml site missing on every fitted day",
        "testday.yaml heading_deg missing on every fitted day",
        "testday.yaml occupants missing on E01/b"]
    assert not any("effect occupants off" in n for n in notes)


def test_vehicle_keywords_layer_under_the_model_file_and_the_options(tmp_path):
    kw = cabin_fitter_keywords(None, vehicle=BEV_MODEL)
    assert kw["free"] == ("C_i", "C_m", "C_w", "UA_ew", "eta_ptc")
    assert kw["fixed_values"]["A_mass_m2"] == 8.0 and kw["bounds"]["C_i"] == (1.0e3, 2.0e6)
    mf = tmp_path / "cabin.yaml"
    mf.write_text("model: cabin\neffects: [conv_air_mass, ptc_air]\nparameters:\n"
                  "  eta_ptc: {free: true, value: 0.9, bounds: [0.5, 1.0]}\n")
    kw = cabin_fitter_keywords(mf, vehicle=BEV_MODEL, sensor_tau_s=20.0)
    assert kw["effects"] == ("conv_air_mass", "ptc_air") and kw["free"] == ("eta_ptc",)
    assert kw["fixed_values"]["eta_ptc"] == 0.9 and kw["fixed_values"]["Q_aux_W"] == 250.0
    assert kw["bounds"]["eta_ptc"] == (0.5, 1.0) and kw["bounds"]["UA_ew"] == (1.0, 2000.0)
    assert kw["sensor_lag"] and kw["fixed_values"]["tau_sensor_s"] == 20.0
    assert cabin_fitter_keywords(None, vehicle=BEV_MODEL, free=("C_i",))["free"] == ("C_i",)


def test_baselines_from_series_is_one_call_per_family():
    import numpy as np

    series = {"V01/b": {"time_s": np.arange(4.0), "measured": np.array([80.0, 82.0, 84.0, 86.0]),
                        "predicted": np.array([80.0, 81.0, 85.0, 86.0])}}
    b = baselines_from_series(series, "coolant_temp_degC")["V01/b"]["coolant_temp_degC"]
    assert (b["hold_first_mae"], b["model_mae"], b["setpoint_mae"], b["n"]) == (3.0, 0.5, None, 4)
    assert b["skill"] == 6.0


def test_a_user_vehicle_is_found_recorded_and_checked(tmp_path, monkeypatch):
    from thermid.errors import VehicleSpecError
    from thermid.ident.model_file import check_fit_vehicle, vehicle_record

    src = load_vehicle(BEV_MODEL).folder / "vehicle.yaml"
    mine = tmp_path / "vehicles" / "my_bev" / "vehicle.yaml"
    mine.parent.mkdir(parents=True)
    mine.write_text(src.read_text().replace("name: bev_compact", "name: my_bev")
                    .replace("auxiliary_W: 250.0", "auxiliary_W: 180.0"))
    kw = cabin_fitter_keywords(None, vehicle="my_bev", vehicles_dir=tmp_path / "vehicles")
    assert kw["fixed_values"]["Q_aux_W"] == 180.0
    monkeypatch.setenv("THERMID_VEHICLES", str(tmp_path / "vehicles"))
    spec = load_vehicle("my_bev")
    rec = vehicle_record(spec)
    assert rec == {"name": "my_bev", "path": str(mine),
                   "sha256": hashlib.sha256(mine.read_bytes()).hexdigest()}
    assert check_fit_vehicle({"vehicle": rec}) == spec
    mine.write_text(mine.read_text().replace("auxiliary_W: 180.0", "auxiliary_W: 190.0"))
    with pytest.raises(VehicleSpecError, match=r"the fit, settings.vehicle: vehicle 'my_bev' .* "
                                               r"changed since the fit \(sha256 [0-9a-f]{64} at the "
                                               r"fit, [0-9a-f]{64} now\) — restore the file or "
                                               r"refit with --vehicle"):
        check_fit_vehicle({"vehicle": rec})
    assert check_fit_vehicle({}) is None
