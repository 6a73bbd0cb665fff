"""Beyond the library, through the real pipeline: each out-of-library hidden effect of the
rich truth (:mod:`thermid.testbench.hidden_effects`, kind ``rich``) on testbench days
written as BLF + EasyLog + TOA5, ingested, fitted (``thermid fit cabin``) and diagnosed
(``thermid diagnose``) as a user runs it; the written effect file is then taken by
``thermid extend`` as it is. A control with nothing hidden stays quiet.

Every case is three cold-start MTUDC days of the rich truth (4 air zones, 3-layer shell,
thermal bridge, lagging heater): two fit days (-10 and -4 degC) and one held-out day
(-7 degC), the same seeds with and without the effect, so that the held-out error the
effect causes is the base fit's held-out squared error with it less without it. The
powertrain case also fits an indoor thermal-mass day (:data:`THERMAL_MASS_FIT_DAY`).
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from _fleets import build_testbench_lake
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.diagnose.explain import PREDICTION_TOLERANCE, REFIT_K_RATIO
from thermid.ident.diagnose.workflow import extend_fit, replay_days
from thermid.testbench.hidden_effects import HIDDEN_EFFECTS

OUT_OF_LIBRARY = ("powertrain_heat", "defrost_grid", "ram_air_leak")
"""The rich hidden effects, each driven by a different kind of logged signal."""
VERDICT_CASES = OUT_OF_LIBRARY
"""The verdict check's cases."""
DAYS = (("fit", 1, -10.0, "2026-01-11"), ("fit", 2, -4.0, "2026-01-12"),
        ("heldout", 3, -7.0, "2026-01-13"))
"""(role, seed, ambient [degC], date) of a case's days."""
THERMAL_MASS_FIT_DAY = {"powertrain_heat": 4}
"""Case -> seed of an indoor thermal-mass day (engine asleep, test heater) added to its fit
days. The firewall heat follows the coolant's warm-up, which on cold-start drives alone
rises with the cabin's own warm-up: the capacities and the shell conductance take it (the
extension's refit then moves its k to 0). The indoor day pins them without it, as the
thesis identifies the thermal masses (§3.2) before the drives."""

EXPECTED_FORM = {
    "powertrain_heat": ("diff", "coolant_temp_degC"),
    "defrost_grid": ("flag", "vent_mode"),
    "ram_air_leak": ("speed_ambient", "vehicle_speed_m_s"),
}
"""The driver's kind and channel each effect must be named by (the channel is the
registry's ``driver``)."""


def _days(effects: tuple[str, ...]) -> list:
    days = [[role, {"scenario": "cold_mtudc", "effects": list(effects), "seed": seed,
                    "date": date, "truth": "rich", "ambient_degC": amb}]
            for role, seed, amb, date in DAYS]
    seeds = [THERMAL_MASS_FIT_DAY[e] for e in effects if e in THERMAL_MASS_FIT_DAY]
    return [["fit", {"scenario": "thermal_mass", "effects": list(effects), "seed": seed,
                     "truth": "rich"}] for seed in seeds] + days


def _invoke(args: list[str]) -> str:
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, (r.output, r.exception)
    return r.output


def _heldout_rmse(lake, fit, day: str, out) -> float:
    _invoke(["validate", "--lake", str(lake), "--fit", str(fit), "--days", day, "--out", str(out)])
    return float(json.loads(out.read_text())["metrics"]["overall"]["cabin_air_temp_degC"]["rmse"])


def run_case(shared_fleet, tmp, name: str) -> dict:
    """Fleet ``ool_<name>`` (cached), then fit cabin, diagnose, extend with the written
    effect file and the held-out RMSEs before and after."""
    effects = () if name == "none" else (name,)
    entry, meta = shared_fleet(f"ool_{name}", build_testbench_lake, days=_days(effects))
    lake = entry / "lake"
    assert not [r for r in meta["reports"] if r[1] == "rejected"]
    groups = dict((g, keys) for g, keys in meta["groups"])
    fit_ids, (held,) = groups["fit"], groups["heldout"]
    fit = tmp / "cabin.json"
    _invoke(["fit", "cabin", "--lake", str(lake), "--days", ",".join(fit_ids), "--out", str(fit),
             "--no-validate"])
    out, eff = tmp / "diagnosis.json", tmp / "effect.py"
    output = _invoke(["diagnose", "--lake", str(lake), "--fit", str(fit), "--out", str(out),
                      "--effect-out", str(eff), "--heldout", "none"])
    doc = json.loads(out.read_text())
    case = {"name": name, "lake": lake, "fit": fit, "held": held, "doc": doc, "output": output,
            "rmse_base": _heldout_rmse(lake, fit, held, tmp / "val_base.json"),
            "effect_file": eff if eff.exists() else None}
    if case["effect_file"] is not None:
        ext, res = extend_fit(lake, fit, effect_file=eff, heldout=held,
                              lineage=tmp / "lineage.jsonl")
        res.to_json(tmp / "ext.json")
        case.update(extension=ext, ext=tmp / "ext.json", rmse_ext=_heldout_rmse(lake, tmp / "ext.json", held,
                                                          tmp / "val_ext.json"))
    return case


@pytest.fixture(scope="module")
def cases(shared_fleet, tmp_path_factory):
    """Case name -> :func:`run_case`, computed once per module on first use."""
    done: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in done:
            done[name] = run_case(shared_fleet, tmp_path_factory.mktemp(f"ool_{name}"), name)
        return done[name]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("name", VERDICT_CASES)
def test_verdict_names_the_driver_first(cases, name):
    case = cases(name)
    v, ex = case["doc"]["verdict"], case["doc"]["explanation"]
    kind, channel = EXPECTED_FORM[name]
    assert channel == HIDDEN_EFFECTS[name].driver
    # the data-driven driver is the answer, first among every channel and derived feature
    assert v["source"] == "data", v["statement"]
    assert ex["answer"]["channel"] == channel and ex["answer"]["kind"] == kind
    assert v["ranked"][0]["source"] == "data" and v["ranked"][0]["eligible"]
    assert v["answer"] == ex["answer"]["feature"] == v["ranked"][0]["name"]
    # no library candidate is named instead: one that the library's own verdict supports
    # (infiltration on the ram-air days) is ranked below the answer by its predicted drop;
    # nothing with the wrong sign is eligible
    lib = [e for e in v["ranked"] if e["source"] == "library" and e["eligible"]]
    assert all(e["predicted_drop"] < v["ranked"][0]["predicted_drop"] for e in lib), lib
    assert all(e["sign_ok"] for e in v["ranked"] if e["eligible"])
    assert f"It follows {channel}" in v["statement"]
    assert f"verdict (data): {v['answer']}" in case["output"]
    assert ex["answer"]["k_ci95"][0] * ex["answer"]["k"] > 0  # the interval excludes 0


def _cabin_residual(lake, fit, day: str) -> np.ndarray:
    """Measured - predicted cabin air temperature of ``fit`` replayed on ``day`` [K]."""
    probs, resid, skipped = replay_days(lake, fit, [day])
    assert not skipped, skipped
    return resid[day][:, list(probs[0].output_names).index("cabin_air_temp_degC")]


REMOVES_HALF = OUT_OF_LIBRARY
"""The cases of the held-out check."""
PREDICTED_DROP = OUT_OF_LIBRARY
"""The cases of the predicted-vs-realised check."""


@pytest.mark.slow
@pytest.mark.parametrize("name", REMOVES_HALF)
def test_effect_file_removes_half_the_heldout_error(cases, name):
    """The held-out error the hidden effect causes is its own signature: the base fit
    replayed on the held-out day of the truth with the effect less the same fit replayed
    on the same day without it (same seeds; the rest of the residual is the rich
    structure the 3-node model lumps, which no effect file should be credited with). The
    extended fit must leave at most half of it. (The held-out RMSE of the base fits with
    vs without the effect, kept in the report, is no measure here: the effects that add
    heat offset the rich truth's cold bias, so they lower it.)"""
    case, clean = cases(name), cases("none")
    assert case["extension"].accepted, case["extension"].reason
    r_with = _cabin_residual(case["lake"], case["fit"], case["held"])
    r_without = _cabin_residual(clean["lake"], case["fit"], case["held"])
    r_ext = _cabin_residual(case["lake"], case["ext"], case["held"])
    caused = float(np.nansum((r_with - r_without) ** 2))
    left = float(np.nansum((r_ext - r_without) ** 2))
    assert caused > 0
    assert left <= 0.5 * caused, (name, left / caused, case["rmse_base"], case["rmse_ext"])
    assert case["rmse_ext"] < case["rmse_base"]


@pytest.mark.slow
@pytest.mark.parametrize("name", PREDICTED_DROP)
def test_predicted_drop_close_to_the_realised_one(cases, name):
    """The proposal's predicted drop of the squared error (the one the effect file was
    written from) against the drop ``thermid extend`` realises with that file."""
    case = cases(name)
    v, ext = case["doc"]["verdict"], case["extension"]
    ans = case["doc"]["explanation"]["answer"]
    realised = ext.realised_drop / ext.before["sse"]
    assert realised > 0
    assert abs(ans["predicted_drop"] - realised) <= PREDICTION_TOLERANCE * realised, (
        name, ans["predicted_drop"], realised)
    assert next(e for e in v["ranked"] if e["name"] == ans["feature"])["predicted_drop"] == \
        pytest.approx(ans["predicted_drop"], rel=1e-12)
    assert ans["drop_method"].startswith("gauss_newton")
    assert np.isfinite(ans["linear_drop"]) and "Gauss-Newton refit" in v["statement"]
    # the prediction's refit ends at the k the full refit realises, and the verdict says
    # when that k leaves the driver's interval (the model's own error follows the driver)
    k_ext = ext.result[ext.candidate.parameter].value
    assert ans["k_refit"] == pytest.approx(k_ext, rel=PREDICTION_TOLERANCE), (name, ans["k_refit"], k_ext)
    ratio = ans["k_refit"] / ans["k"]
    assert ans["refit_confounded"] == (not 1 / REFIT_K_RATIO <= ratio <= REFIT_K_RATIO)
    assert (f"That refit takes k to {ans['k_refit']:.4g}" in v["statement"]) == ans["refit_confounded"]
    # no refit leaves the driver's interval by the factor; the cold drives' own error
    # follows the coolant too, so the powertrain refit ends below the diagnosed k (by
    # about 5 W/K at every strength of the effect, docs/diagnosis.md)
    assert not ans["refit_confounded"], (name, ratio)
    if name == "powertrain_heat":
        assert ans["k_refit"] < ans["k"]


@pytest.mark.slow
def test_nothing_hidden_names_no_missing_effect(cases):
    case = cases("none")
    v = case["doc"]["verdict"]
    assert v["source"] != "data", v["statement"]
    assert case["effect_file"] is None


CONTROL_SETS = 20
"""Day sets of the control with nothing hidden [-]."""
CONTROL_DURATION_S = 1800.0
"""Length of the control's drives (the first 30 min of the cold MTUDC) [s]."""


@pytest.fixture(scope="module")
def control(shared_fleet, tmp_path_factory):
    """20 day sets of the rich truth with nothing hidden (two short cold-start drives each,
    -10 and -4 degC, their own seeds), each fitted and diagnosed: set -> verdict."""
    days = []
    for i in range(CONTROL_SETS):
        for j, (amb, month) in enumerate(((-10.0, "02"), (-4.0, "03"))):
            days.append([i, {"scenario": "cold_mtudc", "seed": 100 + 2 * i + j, "truth": "rich",
                             "ambient_degC": amb, "date": f"2026-{month}-{i + 1:02d}",
                             "duration_s": CONTROL_DURATION_S}])
    entry, meta = shared_fleet("ool_control", build_testbench_lake, days=days)
    lake, tmp = entry / "lake", tmp_path_factory.mktemp("ool_control")
    verdicts = {}
    for i, keys in meta["groups"]:
        fit, out = tmp / f"cabin_{i}.json", tmp / f"diagnosis_{i}.json"
        _invoke(["fit", "cabin", "--lake", str(lake), "--days", ",".join(keys), "--out", str(fit),
                 "--no-validate"])
        _invoke(["diagnose", "--lake", str(lake), "--fit", str(fit), "--out", str(out),
                 "--effect-out", str(tmp / f"effect_{i}.py"), "--heldout", "none"])
        doc = json.loads(out.read_text())
        verdicts[i] = {**doc["verdict"], "structural": [d["feature"] for d in
                                                        (doc["explanation"] or {}).get("structural", [])],
                       "effect_file": (tmp / f"effect_{i}.py").exists()}
    return verdicts


LONG_CONTROLS = os.environ.get("THERMID_LONG_CONTROLS") == "1"
"""The 20-set control fits and diagnoses 40 rich-truth days (about 7 CPU minutes quiet,
more than the rest of ``make test`` can spare): it runs with ``THERMID_LONG_CONTROLS=1``
(``make test-controls``)."""


@pytest.mark.stats
@pytest.mark.slow
@pytest.mark.skipif(not LONG_CONTROLS, reason="20-set rich-truth control: make test-controls "
                    "(THERMID_LONG_CONTROLS=1)")
def test_control_nothing_hidden_at_most_one_false_alarm(control):
    """A false alarm names a missing effect or driver (library or data); a finding of the
    model's own shell or supply-air path ("mis-sized") is structure, reported, not an
    alarm."""
    assert len(control) == CONTROL_SETS
    alarms = {i: v["answer"] for i, v in control.items() if v["answer"] is not None}
    assert len(alarms) <= 1, alarms
    for i, v in control.items():
        assert v["effect_file"] == (v["source"] == "data"), i
        if v["structural"]:
            assert "path is mis-sized" in v["statement"], (i, v["statement"])
            assert v["answer"] not in v["structural"], i
