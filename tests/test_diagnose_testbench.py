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
* ``occupants``: cruises with the HVAC off in a car that stood outdoors
  (``soaked_cabin``, so the fit's soaked start ``T_m0 = T_w0 = T_i0`` holds), four
  people on board at 20 mph and none at 55 mph (the count must not follow the speed, or
  occupants and the speed-dependent candidates are one signal), and a two-hour
  characterisation day that pins ``UA_ew`` (on a short one the base fit, missing 420 W,
  cuts the shell off at a bound instead). With the walls and mass 5 K off a soaked start
  (the default cruise) the per-day initial states of ``vary_initial_states`` absorb a
  constant heat flow over a 30-40 min day: the two cannot be told apart.
* ``heater_core_fouling`` is not checked here: with the default *measured* supply-air
  temperature, which already carries the fouling, the cabin model cannot miss it (the
  heater-core fit finds it, ``UA_core``). ``tests/test_diagnose_fouling_testbench.py``
  checks it on lake days with the cabin fit's ``supply_air="heater_core"`` (nominal
  heater core while it runs at capacity, :mod:`thermid.ident.sim_problem`).
* Control: the base structure on a characterisation day and a sunny soak with nothing
  hidden; the score test's Newey-West variance keeps the testbench's residual colour
  (non-uniform cabin, 20 s probe lag, 0.1 K logger resolution) from making candidates
  significant. Twenty day sets (seeds and fleet vehicles), as the issue's control asks;
  ``tests/test_diagnose.py`` repeats it on simulator days.
* Catalyst: the cool-down fit's segments come back from the lake and are diagnosed.
"""

from __future__ import annotations

import json
import warnings

import pytest
from _fleets import build_testbench_lake, view
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.cabin import ThermalMassFitter, fit_cabin
from thermid.ident.diagnose.extend import extend
from thermid.ident.diagnose.lakefit import fit_days
from thermid.ident.diagnose.lineage import read_lineage
from thermid.ident.diagnose.rank import diagnose
from thermid.testbench.hidden_effects import BASE_FIT_EFFECTS

TM = {"lead_s": 60.0, "heat_s": 900.0, "cool_s": 600.0}
TM_LONG = {"lead_s": 60.0, "heat_s": 3600.0, "cool_s": 3600.0}
SOAK = {"hours": 4.0, "start_hour": 8}
CRUISE = {"duration_s": 1200.0, "fan_setting": 0.0, "ambient_degC": -5.0}
COOL = {"duration_s": 900.0}
CAT = {"heat_s": 300.0, "cool_s": 600.0}


def _soak(heading, date):
    return ("solar_soak", {**SOAK, "heading_deg": heading, "date": date})


def _cruise(mph, date, **kw):
    return ("coolant_cruise", {**CRUISE, "speed_mph": mph, "date": date, **kw})


def _occupied(mph, n, date):
    return _cruise(mph, date, occupants=n, soaked_cabin=True, duration_s=1800.0)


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
    "occupants": ("V05", "occupants",
                  [("thermal_mass", TM_LONG), _occupied(20.0, 4, "2026-03-21"),
                   _occupied(55.0, 0, "2026-03-22")],
                  [_occupied(40.0, 2, "2026-03-23")]),
}
# The Newey-West score test is conservative when the base fit misses a large effect: its
# long-run variance is estimated from the residual, which is then mostly the effect itself.
# The occupants case was listed here while the 0-occupant cruise's rear-shelf logger was
# shifted by a spurious +747 s clock-offset estimate (weak correlation peak on a soaked
# cabin); with that estimate refused (0 s used, listed) its score test is significant too
# (Holm p ~ 0.002), so no case is expected to be insignificant before the refit.
NOT_SIGNIFICANT_BEFORE_REFIT: set[str] = set()
# The EasyLog probes' own 20 s lag (Table 2.2) is known and modelled where a case needs it:
# with it missing, the two-hour characterisation day's heater steps give view (b) a
# sensor-lag signature as strong as the occupants' heat.
FITTER = {"occupants": {"sensor_lag": True, "fixed_values": {"tau_sensor_s": 20.0}}}
CONTROL_SEEDS = tuple(range(20))
CONTROL_DAYS = [("thermal_mass", TM), _soak(180.0, "2026-05-20")]
# coolant cruises, engine off: two fan settings at each speed; held out: the highest fan
COOLANT_FIT = [(20.0, 1.0), (20.0, 7.0), (55.0, 7.0), (55.0, 1.0)]
COOLANT_HELD = [(20.0, 8.0)]


def _lake_days():
    """``[group, make_day keywords]`` of every case's raw days, in writing order."""
    days = []

    def add(group, vehicle, hidden, specs, seed0):
        for i, (scenario, opts) in enumerate(specs):
            days.append([list(group), {"scenario": scenario, "effects": list(hidden),
                                       "seed": seed0 + i, "vehicle": vehicle, **opts}])

    for n, (hidden, (veh, _, fit, held)) in enumerate(CASES.items()):
        add((hidden, "fit"), veh, (hidden,), fit, 10 * n + 1)
        add((hidden, "held"), veh, (hidden,), held, 10 * n + 5)
    for s in CONTROL_SEEDS:
        add(("control", s), f"V{40 + s}", (), CONTROL_DAYS, 1000 + 10 * s)
    add(("control", "held"), "V40", (), [_soak(0.0, "2026-05-22")], 1005)
    cool = [("coolant_cruise", {**COOL, "speed_mph": v, "fan_setting": f, "date": f"2026-04-{10 + i}"})
            for i, (v, f) in enumerate(COOLANT_FIT + COOLANT_HELD)]
    add(("coolant", "all"), "V09", ("coolant_loss_blower",), cool, 200)
    cat = [("catalyst", {**CAT, "ambient_degC": -5.0, "speed_kmh": 0.0}),
           ("catalyst", {**CAT, "ambient_degC": 20.0, "speed_kmh": 50.0})]
    add(("catalyst", "all"), "V10", (), cat, 300)
    return days


@pytest.fixture(scope="module")
def lake(shared_fleet, tmp_path_factory):
    """Every case's raw days written by the testbench and ingested into one lake (the
    shared fleet, read-only; ``root`` is this module's folder linking to it)."""
    entry, meta = shared_fleet("diagnose_testbench", build_testbench_lake, days=_lake_days())
    root = view(entry, tmp_path_factory.mktemp("tbdiag"))
    return root, {tuple(group): keys for group, keys in meta["groups"]}


def _fit(lake_root, keys, **fitter_kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_cabin(lake_root / "lake", keys, validate=False,
                         fitter=ThermalMassFitter(effects=BASE_FIT_EFFECTS["cabin"], **fitter_kw))


@pytest.mark.parametrize("hidden", list(CASES))
def test_hidden_effect_on_testbench_days(hidden, lake, tmp_path):
    root, keys = lake
    _, cand, _, _ = CASES[hidden]
    res = _fit(root, keys[(hidden, "fit")], **FITTER.get(hidden, {}))
    fd = fit_days(root / "lake", res)
    lag = ("sensor_lag",) if FITTER.get(hidden, {}).get("sensor_lag") else ()
    assert fd.kind == "cabin" and set(fd.effects) == set(BASE_FIT_EFFECTS["cabin"] + lag)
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
    if hidden in NOT_SIGNIFICANT_BEFORE_REFIT:
        assert not row["score_significant"], row["score_p_holm"]
    else:
        assert row["score_significant"], row["score_p_holm"]
    assert ext.after["heldout_rmse"] <= 0.5 * ext.before["heldout_rmse"], (
        ext.before["heldout_rmse"], ext.after["heldout_rmse"])
    # the true effect is accepted: the AR(1)-error likelihood-ratio test and the held-out days
    assert ext.accepted and ext.lr_p_value < 0.05, ext.reason
    rec = read_lineage(lin)
    assert len(rec) == 1 and rec[0]["what"] == f"add {cand}" and rec[0]["accepted"]


@pytest.mark.stats
def test_control_days_no_false_alarm(lake):
    """Nothing hidden: no candidate significant at 5 % (Holm) in more than 1 of the 20 day
    sets (the score test alone decides significance: no refit predictions needed)."""
    root, keys = lake
    hits = []
    for s in CONTROL_SEEDS:
        res = _fit(root, keys[("control", s)])
        fd = fit_days(root / "lake", res)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dg = diagnose(fd.problems, fd.values, fd.template, views=("a",), refit_steps=0)
        assert {r["candidate"] for r in dg.rows} == {"solar_glass", "solar_shell", "sensor_lag"}
        hits.append([r["candidate"] for r in dg.rows if r["score_significant"]])
    assert sum(bool(h) for h in hits) <= 1, hits


def _run(*args):
    r = CliRunner().invoke(app, [str(a) for a in args])
    assert r.exit_code == 0, (r.output, r.exception)
    return r.output


@pytest.mark.slow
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
    from thermid.ident.catalyst import cooldown_replays
    from thermid.ident.days import Day
    from thermid.ident.diagnose.params import param_arrays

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
    (pp,) = cooldown_replays(Day(ids[1], frame.reset_index(drop=True)))
    vp = fd.problems[1]
    pa = param_arrays(fd.values, fd.template, vp.day_id)
    np.testing.assert_allclose(vp.simulate(pa), pp.simulate(pa), rtol=0, atol=1e-9)
    _run("diagnose", "--lake", root / "lake", "--fit", fit, "--out", out / "d.json")
    dg = json.loads((out / "d.json").read_text())
    assert dg["model_kind"] == "catalyst"
    assert [r["candidate"] for r in dg["rows"]] == ["catalyst_cooldown_speed_sq"]
    assert dg["rows"][0]["family"] == "catalyst" and "rank_b" in dg["rows"][0]


def test_extension_with_nothing_hidden_is_rejected(lake, tmp_path):
    """Adding a candidate the truth lacks (shell solar on a sunny soak with nothing hidden)
    is rejected and recorded as rejected: the AR(1)-error likelihood-ratio test or the
    held-out day says no."""
    root, keys = lake
    res = _fit(root, keys[("control", 0)])
    fd = fit_days(root / "lake", res)
    held = fit_days(root / "lake", res, keys[("control", "held")]).problems
    lin = tmp_path / "lineage.jsonl"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ext = extend(fd.problems, fd.fit, fd.template, "solar_shell", heldout=held, lineage=lin)
    assert not ext.accepted, ext.reason
    assert ext.lr_p_value >= 0.05 or ext.after["heldout_rmse"] >= ext.before["heldout_rmse"]
    rec = read_lineage(lin)
    assert rec[-1]["what"] == "add solar_shell" and rec[-1]["accepted"] is False


def test_every_logged_channel_reaches_the_diagnosis(lake):
    """Cross-correlations and regime maps see every logged channel of a lake day, not only
    the model inputs: on the fit grid for a cabin day (the EasyLog sensors that make up
    the measured output left out), on the segment's own rows for a catalyst cool-down."""
    import numpy as np

    from thermid.ident.cabin import load_day
    from thermid.ident.days import Day, catalyst_cooldowns
    from thermid.ident.diagnose.localise import cross_correlations, regime_error_map
    from thermid.ident.sim_problem import CABIN_SENSOR_CHANNELS

    root, keys = lake
    res = _fit(root, keys[("thermocouple_lag", "fit")])
    fd = fit_days(root / "lake", res)
    p = fd.problems[0]
    logged = set(p.channels.columns) - set(p.inputs.columns)
    assert {"weather_air_temp_degC", "coolant_temp_degC", "can_cabin_air_temp_degC",
            "heater_on"} <= logged, sorted(logged)
    assert not set(CABIN_SENSOR_CHANNELS + p.output_names) & set(p.channels.columns)
    vehicle, day = p.day_id.split("/")
    frame, _ = load_day(root / "lake", vehicle, day)
    t = frame["time_s"].to_numpy(float)
    seen = [c for c in sorted(logged - {"heater_on"})
            if np.isfinite(frame[c].to_numpy(float)).sum() > len(frame) // 2]
    assert seen, sorted(logged)  # e.g. the hv battery / coolant channels of the parked car
    for c in seen:
        x = frame[c].to_numpy(float)
        got = p.channels[c].to_numpy()
        for j in range(0, len(got), 17):  # fit step j holds [t_j, t_j + 10 s)
            window = (t >= t[0] + 5.0 + 10.0 * j) & (t < t[0] + 15.0 + 10.0 * j)
            if np.isfinite(x[window]).any():
                assert got[j] == pytest.approx(float(np.nanmean(x[window])), abs=1e-9), c
    rows = cross_correlations(fd.problems, fd.fit.residuals)
    assert logged & {r["channel"] for r in rows}
    assert "heater_on" in regime_error_map(fd.problems, fd.fit.residuals)
    ids = keys[("catalyst", "all")]
    fit = root / "catalyst_out" / "catalyst.json"
    if not fit.exists():
        _run("fit", "catalyst", "--lake", root / "lake", "--days", ",".join(ids), "--holdout", 0,
             "--out", fit)
    cat = fit_days(root / "lake", fit).problems[1]
    vehicle, day = cat.day_id.partition("#")[0].split("/")
    frame, _ = load_day(root / "lake", vehicle, day)
    assert len(cat.channels) == len(cat.inputs) and "coolant_temp_degC" in cat.channels
    (seg,) = [q for q in catalyst_cooldowns(Day(cat.day_id.partition("#")[0],
                                                frame.reset_index(drop=True)))
              if q.day_id == cat.day_id]
    rows = seg.rows
    assert cat.problem.rows == rows
    assert rows.stop - rows.start == len(cat.channels)
    np.testing.assert_array_equal(cat.channels["coolant_temp_degC"].to_numpy(),
                                  frame["coolant_temp_degC"].to_numpy(float)[rows])
