"""The issue-8 checks on testbench data: raw days written by :mod:`thermid.testbench`,
ingested into a lake, fitted per vehicle through the ``thermid fit`` commands.

One vehicle of the fleet (V02, whose parameters differ from the simulator defaults the
fits start from), realistic sensors (1 degC ECM coolant quantum, 5 s catalyst
thermocouple, noise) and the demo's hidden cabin effects:

- coolant: both cruises, the -10 degC cold drive and the five catalyst days fitted, the
  -4 degC cold drive held out: mean absolute error <= 0.9 degC (half the thesis's 1.8 degC, §6.1);
- catalyst: three conditions fitted (-10 degC / 80 km/h, -5 degC idle, 20 degC / 50 km/h),
  two held out (5 degC / 30 km/h, 12 degC idle): whole-day, heat-up and cool-down MAE
  <= 1.1 degC at each held-out condition (half of 2.2 degC);
- heater: rules from the -10 degC drive, cumulative energy of the held-out -4 degC drive
  within 2 %, predicted with the vehicle's coolant fit.

The catalyst days are shortened (10 min heat-up, 15 min cool-down) to keep the CPU cost
small; the fixture is built once per module.
"""

from __future__ import annotations

import json

import pytest
from _fleets import build_testbench_lake
from typer.testing import CliRunner

from thermid.cli import app
from thermid.testbench.fleet import DEMO_EFFECTS

VEHICLE = "V02"
COOLANT_DAYS = ("coolant_cruise_20mph", "coolant_cruise_55mph", "cold_mtudc_m10", "cold_mtudc_m4")
CATALYST_DAYS = ("catalyst_m10_80kmh", "catalyst_m5_idle", "catalyst_20_50kmh",
                 "catalyst_5_30kmh", "catalyst_12_idle")
SHORT_CATALYST = {"heat_s": 600.0, "cool_s": 900.0}


@pytest.fixture(scope="module")
def fitted(shared_fleet, tmp_path_factory):
    days = [[d, {"scenario": d, "effects": list(DEMO_EFFECTS), "seed": 3, "vehicle": VEHICLE}]
            for d in COOLANT_DAYS]
    days += [[d, {"scenario": d, "effects": list(DEMO_EFFECTS), "seed": 3, "vehicle": VEHICLE,
                  **SHORT_CATALYST}] for d in CATALYST_DAYS]
    entry, meta = shared_fleet("powertrain_testbench", build_testbench_lake, days=days)  # read-only
    lake, res = entry / "lake", tmp_path_factory.mktemp("pt_testbench") / "results"
    status = [r[1] for r in meta["reports"]]
    assert all(s == "ingested" for s in status), status
    runner = CliRunner()
    out = {}
    for model, extra in (("coolant", []), ("catalyst", []),
                         ("heater", ["--coolant-fit", str(res / "coolant.json")])):
        r = runner.invoke(app, ["fit", model, "--lake", str(lake), "--out", str(res / f"{model}.json"),
                                *extra])
        assert r.exit_code == 0, r.output
        out[model] = (json.loads((res / f"{model}.json").read_text()), r.output)
    out["lake"] = lake
    return out


def test_coolant_heldout_mae_on_testbench(fitted):
    d, text = fitted["coolant"]
    assert d["kind"] == "thermid.vehicle_fits" and list(d["vehicles"]) == [VEHICLE]
    split = d["split"]["vehicles"][VEHICLE]
    assert split["heldout"] == [f"{VEHICLE}/2026-01-16_cold_mtudc_m4"]
    assert len(split["fit"]) == 8  # both cruises, the -10 degC drive, five catalyst days
    mae = d["metrics"]["heldout_pooled"]["coolant_temp_degC"]["mae"]
    assert mae <= 0.9, mae
    assert d["metrics"]["heldout_by_vehicle"][VEHICLE]["coolant_temp_degC"]["mae"] == mae
    assert f"{VEHICLE}: MAE = {mae:.3f} degC over 1 day(s)" in text
    assert "pooled: MAE" in text
    # the held-out day's prediction is stored for the report (Fig. 4.8)
    assert split["heldout"][0] in d["series"]


def test_catalyst_heldout_mae_on_testbench(fitted):
    d, text = fitted["catalyst"]
    held = d["split"]["vehicles"][VEHICLE]["heldout"]
    assert [h.split("_catalyst_")[1] for h in held] == ["5_30kmh", "12_idle"]
    per_day = d["metrics"]["heldout"]
    for day in held:  # two held-out conditions, each part within the target
        for part in ("catalyst_temp_degC", "catalyst_temp_degC_heatup", "catalyst_temp_degC_cooldown"):
            assert per_day[day][part]["mae"] <= 1.1, (day, part, per_day[day][part]["mae"])
    pooled = d["metrics"]["heldout_pooled"]["catalyst_temp_degC"]
    assert pooled["mae"] <= 1.1 and pooled["days"] == 2
    assert "MAE (engine on)" in text and "MAE (engine off)" in text
    params = {p["name"]: p for p in d["vehicles"][VEHICLE]["parameters"]}
    assert {"hA_cat_0", "hA_cat_v", "k_cat_T", "C1", "C8"} <= set(params)
    assert d["vehicles"][VEHICLE]["settings"]["sensor_tau_s"] == 5.0


def test_heater_energy_on_testbench(fitted):
    d, text = fitted["heater"]
    res = d["vehicles"][VEHICLE]
    assert res["coolant_parameters"]["source"].endswith("coolant.json")
    assert "C_cool" in res["coolant_parameters"]["values"]
    held = d["metrics"]["heldout"]
    assert list(held) == [f"{VEHICLE}/2026-01-16_cold_mtudc_m4"]
    err = held[f"{VEHICLE}/2026-01-16_cold_mtudc_m4"]["error_percent"]
    assert abs(err) <= 2.0, err
    rules = {p["name"]: p["value"] for p in res["parameters"]}
    assert rules["P1_degC"] == pytest.approx(65.0, abs=0.6)
    assert rules["P3_degC"] == pytest.approx(49.0, abs=0.6)
    assert f"{VEHICLE}: worst {err:+.2f} %" in text



def test_heater_loss_interval_holds_the_testbench_truth(fitted):
    # issue 16: the loss reduction with the heater on rests on the cold drive's heater-on
    # seconds; the valve opening from the hotter heater loop, missed for ~8 s while the
    # inlet probe settled, had pulled it to 0.09-0.10 on the demo fleet (truth 0.15). A
    # ratio, it does not take the scale of the default blower curve this lake (no
    # flow-bench day) gives the draw, which moves alpha, the table and C_cool together
    from thermid.testbench.truth_records import lake_truth_vehicle

    d, _ = fitted["coolant"]
    tv, why = lake_truth_vehicle(fitted["lake"], VEHICLE)  # the vehicle the days' records name
    assert tv is not None, why
    truth = tv.model().parameters["k_heater_loss"].value
    k = {p["name"]: p for p in d["vehicles"][VEHICLE]["parameters"]}["k_heater_loss"]
    lo, hi = k["ci95"]
    assert lo <= truth <= hi, (k["value"], (lo, hi), truth)
    assert abs(k["value"] - truth) < 0.03, (k["value"], truth)
