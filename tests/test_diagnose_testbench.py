"""Diagnose-and-extend on testbench days (issue 6 checks): each hidden effect is switched
on in the testbench truth, the days are written by the testbench writers (CAN logs,
EasyLog files, weather station), ingested into a lake, the base model
(:data:`~thermid.testbench.hidden_effects.BASE_FIT_EFFECTS`) is fitted from the lake and
the fit is diagnosed and extended through :func:`~thermid.ident.diagnose.lakefit.fit_days`.

Days are short and excite the effect: sun on parked soaks for the solar loads, cruises
in the cold for infiltration, the heater step of the characterisation day for the
thermocouple lag, fan settings at two speeds for the blower-dependent coolant loss. One
lake holds every case (one vehicle per case).

What the testbench days show (and the tests assert):

* ``solar_glass`` / ``solar_shell``: the testbench's cabin geometry is symmetric, so the
  glazing and the shell see the same irradiance course whatever the heading
  (``solar_glass_W / solar_wall_W`` stays 0.53-0.58 over a day); the diagnosis names
  both and states that these days cannot separate them (the issue's confounder clause),
  and adding the true one meets the prediction and held-out checks.
* ``occupants`` is not checked here: the only testbench days with a chosen occupant count
  and the HVAC off are the cruises, which start with the shell 5 K below the cabin air
  while the cabin fit assumes a soaked car (``T_m0 = T_w0 = T_i0``,
  :mod:`thermid.ident.cabin`); that start error is as large as the occupants' heat, so
  view (b) and the held-out error follow it (``tests/test_diagnose.py`` checks
  occupants on simulator days).
* ``heater_core_fouling`` is not checked here: with the default *measured* supply-air
  temperature, which already carries the fouling, the cabin model cannot miss it (the
  heater-core fit finds it, ``UA_core``). ``tests/test_diagnose_fouling_testbench.py``
  checks it on lake days with the cabin fit's ``supply_air="heater_core"`` (nominal
  heater core while it runs at capacity, :mod:`thermid.ident.sim_problem`).
* Control: the base structure on a characterisation day and a sunny soak with nothing
  hidden; the score test's Newey-West variance keeps the testbench's residual colour
  (non-uniform cabin, 20 s probe lag, 0.1 K logger resolution) from making candidates
  significant. Three day sets here; the 20-seed control runs on the cheap simulator
  days in ``tests/test_diagnose.py``.
* Catalyst: the cool-down fit's segments come back from the lake and are diagnosed.
"""

from __future__ import annotations

import json
import warnings

import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.cabin import ThermalMassFitter, fit_cabin
from thermid.ident.diagnose.extend import extend
from thermid.ident.diagnose.lakefit import fit_days
from thermid.ident.diagnose.lineage import read_lineage
from thermid.ident.diagnose.rank import diagnose
from thermid.pipelines.ingest import ingest_all
from thermid.testbench.fleet import make_day
from thermid.testbench.hidden_effects import BASE_FIT_EFFECTS

TM = {"lead_s": 60.0, "heat_s": 900.0, "cool_s": 600.0}
SOAK = {"hours": 4.0, "start_hour": 8}
CRUISE = {"duration_s": 1200.0, "fan_setting": 0.0, "ambient_degC": -5.0}
COOL = {"duration_s": 900.0}
CAT = {"heat_s": 300.0, "cool_s": 600.0}


def _soak(heading, date):
    return ("solar_soak", {**SOAK, "heading_deg": heading, "date": date})


def _cruise(mph, date, **kw):
    return ("coolant_cruise", {**CRUISE, "speed_mph": mph, "date": date, **kw})


SOLAR_DAYS = ([("thermal_mass", TM), _soak(180.0, "2026-05-20"), _soak(90.0, "2026-05-21")],
              [_soak(0.0, "2026-05-22")])
CASES = {
    # hidden effect: (vehicle, candidate, fit days, held-out days)
    "thermocouple_lag": ("V01", "sensor_lag",
                         [("thermal_mass", TM), ("thermal_mass", {**TM, "date": "2026-02-12"})],
                         [("thermal_mass", {**TM, "date": "2026-02-13"})]),
    "solar_glass": ("V02", "solar_glass", *SOLAR_DAYS),
    "solar_shell": ("V03", "solar_shell", *SOLAR_DAYS),
    "infiltration": ("V04", "infiltration",
                     [("thermal_mass", TM), _cruise(20.0, "2026-03-21"), _cruise(55.0, "2026-03-22")],
                     [_cruise(40.0, "2026-03-23")]),
}
CONTROL_SEEDS = (0, 1, 2)
CONTROL_DAYS = [("thermal_mass", TM), _soak(180.0, "2026-05-20")]
# coolant cruises, engine off: two fan settings at each speed; held out: the highest fan
COOLANT_FIT = [(20.0, 1.0), (20.0, 7.0), (55.0, 7.0), (55.0, 1.0)]
COOLANT_HELD = [(20.0, 8.0)]


def _key(path):
    return f"{path.parent.name}/{path.name}"


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    """Every case's raw days written by the testbench and ingested into one lake."""
    root = tmp_path_factory.mktemp("tbdiag")
    raw = root / "raw"
    written, keys = [], {}

    def add(group, vehicle, hidden, specs, seed0):
        out = []
        for i, (scenario, opts) in enumerate(specs):
            d = make_day(raw, scenario, hidden, seed=seed0 + i, vehicle=vehicle, **opts)
            written.append(d)
            out.append(_key(d))
        keys[group] = out

    for n, (hidden, (veh, _, fit, held)) in enumerate(CASES.items()):
        add((hidden, "fit"), veh, (hidden,), fit, 10 * n + 1)
        add((hidden, "held"), veh, (hidden,), held, 10 * n + 5)
    for s in CONTROL_SEEDS:
        add(("control", s), f"V{6 + s:02d}", (), CONTROL_DAYS, 100 + 10 * s)
    cool = [("coolant_cruise", {**COOL, "speed_mph": v, "fan_setting": f, "date": f"2026-04-{10 + i}"})
            for i, (v, f) in enumerate(COOLANT_FIT + COOLANT_HELD)]
    add(("coolant", "all"), "V09", ("coolant_loss_blower",), cool, 200)
    cat = [("catalyst", {**CAT, "ambient_degC": -5.0, "speed_kmh": 0.0}),
           ("catalyst", {**CAT, "ambient_degC": 20.0, "speed_kmh": 50.0})]
    add(("catalyst", "all"), "V10", (), cat, 300)
    ingest_all(written, root / "lake")
    return root, keys


def _fit(lake_root, keys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_cabin(lake_root / "lake", keys,
                         fitter=ThermalMassFitter(effects=BASE_FIT_EFFECTS["cabin"]), validate=False)


@pytest.mark.parametrize("hidden", list(CASES))
def test_hidden_effect_on_testbench_days(hidden, lake, tmp_path):
    root, keys = lake
    _, cand, _, _ = CASES[hidden]
    res = _fit(root, keys[(hidden, "fit")])
    fd = fit_days(root / "lake", res)
    assert fd.kind == "cabin" and set(fd.effects) == set(BASE_FIT_EFFECTS["cabin"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dg = diagnose(fd.problems, fd.values, fd.template)
        held = fit_days(root / "lake", res, keys[(hidden, "held")]).problems
        lin = tmp_path / "lineage.jsonl"
        pr = dg.extras["refit_predictions"][cand]
        ext = extend(fd.problems, fd.fit, fd.template, cand, heldout=held, lineage=lin,
                     why="; ".join(dg.statements), start_value=pr.value, warm_values=pr.values)
    row = dg.row(cand)
    if hidden in ("solar_glass", "solar_shell"):
        pair = {"solar_glass", "solar_shell"}
        top_b = next(r["candidate"] for r in dg.rows if r.get("rank_b") == 1)
        assert dg.ranking[0] in pair and top_b in pair, (dg.ranking, top_b)
        # the confounder clause: the true one is picked, or the report says that
        # these days cannot separate the two
        if frozenset(pair) in {frozenset(c[:2]) for c in dg.confounded}:
            assert dg.best is None
            assert any("cannot be separated" in s and "solar_glass" in s and "solar_shell" in s
                       for s in dg.statements), dg.statements
        else:
            assert dg.best == hidden, dg.statements
    else:
        assert dg.ranking[0] == cand, [(r["candidate"], r["score_predicted_drop"]) for r in dg.rows]
        assert row["rank_b"] == 1, [(r["candidate"], r.get("kf_r2")) for r in dg.rows]
    assert row["score_predicted_drop_method"].startswith("gauss_newton_")
    pred = row["score_predicted_drop"]
    assert abs(pred - ext.realised_drop) <= 0.25 * ext.realised_drop, (pred, ext.realised_drop)
    assert row["score_significant"], row["score_p_holm"]
    assert ext.after["heldout_rmse"] <= 0.5 * ext.before["heldout_rmse"], (
        ext.before["heldout_rmse"], ext.after["heldout_rmse"])
    rec = read_lineage(lin)
    assert len(rec) == 1 and rec[0]["what"] == f"add {cand}"
    assert rec[0]["accepted"] == ext.accepted


def test_control_days_no_false_alarm(lake):
    """Nothing hidden: no candidate significant at 5 % (Holm) in more than 1 of the day sets."""
    root, keys = lake
    hits = []
    for s in CONTROL_SEEDS:
        res = _fit(root, keys[("control", s)])
        fd = fit_days(root / "lake", res)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dg = diagnose(fd.problems, fd.values, fd.template, views=("a",))
        assert {r["candidate"] for r in dg.rows} == {"solar_glass", "solar_shell", "sensor_lag"}
        hits.append([r["candidate"] for r in dg.rows if r["score_significant"]])
    assert sum(bool(h) for h in hits) <= 1, hits


def _run(*args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    assert r.exit_code == 0, (r.output, r.exception)
    return r.output


def test_coolant_blower_loss_through_the_lake(lake):
    """``thermid fit coolant`` -> ``thermid diagnose`` -> ``thermid extend`` on cruise days
    with the hidden blower-dependent coolant loss."""
    root, keys = lake
    ids = keys[("coolant", "all")]
    fit_ids, held_ids = ids[:len(COOLANT_FIT)], ids[len(COOLANT_FIT):]
    out = root / "coolant_out"
    fit = out / "coolant.json"
    _run("fit", "coolant", "--lake", root / "lake", "--days", ",".join(ids), "--holdout-days",
         ",".join(held_ids), "--out", fit)
    _run("diagnose", "--lake", root / "lake", "--fit", fit, "--out", out / "d.json")
    dg = json.loads((out / "d.json").read_text())
    assert dg["model_kind"] == "coolant" and [d["id"] for d in dg["days"]] == fit_ids
    assert dg["ranking"][0] == "coolant_loss_blower", dg["ranking"]
    top = dg["rows"][0]
    assert top["rank_b"] == 1 and top["score_significant"] and top["family"] == "coolant"
    lin = out / "lineage.jsonl"
    _run("extend", "--lake", root / "lake", "--fit", fit, "--effect", "coolant_loss_blower",
         "--heldout", ",".join(held_ids), "--out", out / "coolant_ext.json", "--lineage", lin)
    rec = read_lineage(lin)[-1]
    before, after = rec["metrics_before"], rec["metrics_after"]
    assert rec["accepted"] and after["heldout_rmse"] <= 0.5 * before["heldout_rmse"], (before, after)
    pred = top["score_predicted_drop"]
    realised = before["sse"] - after["sse"]
    assert abs(pred - realised) <= 0.25 * realised, (pred, realised)
    ext = json.loads((out / "coolant_ext.json").read_text())
    assert "coolant_loss_blower" in ext["model_structure"]["effects"]
    assert "cabin" not in ext["settings"]
    # the extended coolant fit is read back as a coolant fit with the effect on
    fd = fit_days(root / "lake", out / "coolant_ext.json")
    assert fd.kind == "coolant" and "coolant_loss_blower" in fd.effects


def test_catalyst_fit_through_the_lake(lake):
    """``thermid fit catalyst`` -> ``thermid diagnose``: the cool-down segments come back as
    the fit's problems (``#off<k>``), simulate as the fit's problems did, and the
    speed-squared cool-down is the catalyst candidate tested."""
    import numpy as np

    from thermid.ident.cabin import load_day
    from thermid.ident.catalyst import cooldown_problems
    from thermid.ident.diagnose.vehicle_problem import param_arrays

    root, keys = lake
    ids = keys[("catalyst", "all")]
    out = root / "catalyst_out"
    fit = out / "catalyst.json"
    _run("fit", "catalyst", "--lake", root / "lake", "--days", ",".join(ids), "--holdout", 0,
         "--out", fit)
    fd = fit_days(root / "lake", fit)
    assert fd.kind == "catalyst" and fd.effects == ("catalyst_cooldown",)
    assert [p.day_id for p in fd.problems] == [f"{d}#off0" for d in ids]
    vehicle, test_day = ids[1].split("/")
    frame, _ = load_day(root / "lake", vehicle, test_day)
    (pp,) = cooldown_problems(ids[1], frame.reset_index(drop=True))
    vp = fd.problems[1]
    pa = param_arrays(fd.values, fd.template, vp.day_id)
    np.testing.assert_allclose(vp.simulate(pa), pp.simulate(pa), rtol=0, atol=1e-9)
    _run("diagnose", "--lake", root / "lake", "--fit", fit, "--out", out / "d.json")
    dg = json.loads((out / "d.json").read_text())
    assert dg["model_kind"] == "catalyst"
    assert [r["candidate"] for r in dg["rows"]] == ["catalyst_cooldown_speed_sq"]
    assert dg["rows"][0]["family"] == "catalyst" and "rank_b" in dg["rows"][0]
