"""Powertrain-side identification on seeded simulator days (thesis §3.3-3.8, §4.4-4.7).

Truth parameters differ from the simulator defaults the fits start from; noise is added
to the measured temperatures and the compressor power.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from thermid.ident.catalyst import CatalystFitter
from thermid.ident.compressor import identify_compressor, select_inputs
from thermid.ident.coolant import CoolantFitter, pooled_mae
from thermid.ident.days import Day, DayProblem, coolant_day, frame_days
from thermid.ident.heater_rules import (
    HeaterRulesFitter,
    day_events,
    recover_heater_rules,
    validate_heater_energy,
)
from thermid.ident.problem import Replayable
from thermid.testbench.synthetic_days import (
    synthetic_catalyst_day,
    synthetic_cd_drive,
    synthetic_coolant_day,
    synthetic_hot_day,
)

COOLANT_TRUTH = dict(alpha_fuel=0.34, hA_cool_0=11.0, hA_cool_1=27.0, hA_cool_2=37.0,
                     hA_cool_3=46.0, k_heater_loss=0.25, C_cool=1.3e5)
CATALYST_TRUTH = dict(hA_cat_0=6.5, hA_cat_v=0.5, k_cat_T=0.006, C1=12.0, C2=0.85, C3=70.0,
                      C4=0.18, C5=-0.04, C6=0.008, C7=80.0, C8=140.0)
HEATER_TRUTH = dict(P1_degC=68.0, P2_degC=54.0, P3_degC=50.5, T_heater_alone_off_degC=58.0,
                    P_heater_max_W=5500.0, P_heater_reduced_W=1800.0)


@pytest.fixture(scope="module")
def coolant_days():
    spec = [("cruise20", "cruise", -4, 20, 1), ("cruise55", "cruise", -4, 55, 2),
            ("cruise55w", "cruise", 5, 55, 3), ("cold_m4", "cold_mtudc", -4, 20, 4),
            ("cold_m10", "cold_mtudc", -10, 20, 5), ("cold_m7", "cold_mtudc", -7, 20, 6),
            ("cold_m2", "cold_mtudc", -2, 20, 7)]
    return {f"V01/{n}": synthetic_coolant_day(k, seed=s, ambient_degC=a, speed_mph=v,
                                              truth=COOLANT_TRUTH, noise_K=0.3)
            for n, k, a, v, s in spec}


def test_coolant_fit_heldout_mae(coolant_days):
    probs = {d.day_id: coolant_day(d) for d in frame_days(coolant_days)}
    assert all(isinstance(p, DayProblem) for p in probs.values())
    assert all(isinstance(CoolantFitter().replay(p), Replayable) for p in probs.values())
    ids = list(probs)
    fitter = CoolantFitter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert fitter.fit([probs[d] for d in ids[:5]]) is fitter
    res = fitter.validate([probs[d] for d in ids[5:]]).result_
    mae = pooled_mae(res.heldout_metrics, "coolant_temp_degC")
    assert mae <= 0.9
    v = res.values()
    assert abs(v["alpha_fuel"] - COOLANT_TRUTH["alpha_fuel"]) < 0.02
    assert abs(v["hA_cool_2"] - COOLANT_TRUTH["hA_cool_2"]) < 2.0
    assert set(res.heldout_metrics) == {"V01/cold_m7", "V01/cold_m2"}


def test_coolant_draw_derivation_replays_truth():
    day = synthetic_coolant_day("cold_mtudc", seed=3, ambient_degC=-7, noise_K=0.0)
    p = CoolantFitter().replay(Day("V01/x", day))
    y = p.simulate({"T_cool0": np.array([-7.0])})[0, :, 0]
    assert np.max(np.abs(y - p.measured[:, 0])) < 0.05  # derived draw matches the truth


@pytest.fixture(scope="module")
def catalyst_days():
    spec = [(-10, 5, 1500, 1.0), (0, 15, 1800, 0.97), (10, 25, 1300, 1.03), (20, 0, 2000, 1.0),
            (-5, 20, 1600, 0.99), (5, 10, 1700, 1.02)]
    return {f"V01/cat{i}": synthetic_catalyst_day(seed=i, ambient_degC=a, speed_m_s=v, rpm=r,
                                                  lam=lam, truth=CATALYST_TRUTH)
            for i, (a, v, r, lam) in enumerate(spec)}


def test_catalyst_fit_heldout_mae(catalyst_days):
    days = frame_days(catalyst_days)
    fitter = CatalystFitter()
    fit = fitter.fit(days[:4]).validate(days[4:]).result_
    ch = "catalyst_temp_degC"
    assert len(fit.heldout_metrics) == 2
    assert pooled_mae(fit.heldout_metrics, ch) <= 1.1
    assert pooled_mae(fit.heldout_metrics, f"{ch}_heatup") <= 1.1
    assert pooled_mae(fit.heldout_metrics, f"{ch}_cooldown") <= 1.1
    assert abs(fit.values()["hA_cat_0"] - CATALYST_TRUTH["hA_cat_0"]) < 0.3
    assert all(isinstance(p, Replayable) and p.problem.rows is not None
               for p in fitter.problems(days[:1]))


@pytest.fixture(scope="module")
def cd_drives():
    return {f"V01/cd{i}": synthetic_cd_drive(seed=i, ambient_degC=a, truth=HEATER_TRUTH)
            for i, a in enumerate([-4, -10, -7, -2, -8, -5])}


def test_heater_rules_and_energy(cd_drives):
    ids = list(cd_drives)
    rules = recover_heater_rules({d: cd_drives[d] for d in ids[:4]})
    fitter = HeaterRulesFitter().fit(frame_days({d: cd_drives[d] for d in ids[:4]}))
    assert fitter.result_.values() == {k: e.value for k, e in rules.estimates.items()}
    v = rules.values()
    for k, tol in (("P1_degC", 0.1), ("P2_degC", 0.1), ("P3_degC", 0.1), ("T_heater_alone_off_degC", 0.5)):
        assert abs(v[k] - HEATER_TRUTH[k]) < tol, (k, v[k])
        lo, hi = rules.estimates[k].ci95
        assert lo <= v[k] <= hi
    assert abs(v["P_heater_reduced_W"] - 1800.0) < 50.0
    assert abs(v["P_heater_max_W"] - 5500.0) < 100.0
    validate_heater_energy(rules, {d: cd_drives[d] for d in ids[4:]})
    assert len(rules.heldout) == 2
    held = fitter.validate(frame_days({d: cd_drives[d] for d in ids[4:]})).result_.heldout_metrics
    assert held == rules.heldout
    errors = [abs(m["error_percent"]) for m in rules.heldout.values()]
    # the target on every held-out drive: the switch temperatures come from a line
    # fitted to the 20 s before each switch, so 0.2 K sensor noise moves a threshold by
    # only a few hundredths of a kelvin (a 0.06 K error in P3 used to drop a whole
    # supplement cycle from one drive: -4.2 %)
    assert max(errors) <= 2.0, errors
    assert "P1_degC" in rules.report()


def test_day_events_finds_the_cycle(cd_drives):
    ev = day_events(next(iter(cd_drives.values())))
    assert len(ev["alone_off"]) == 1 and len(ev["P1"]) >= 2 and len(ev["P3"]) >= 1


@pytest.fixture(scope="module")
def hot_days():
    spec = [(22, 300), (27, 600), (31, 900), (35, 700), (41, 850), (29, 800)]
    return {f"V01/hot{i}": synthetic_hot_day(seed=i, ambient_degC=a, ghi_W_m2=g)
            for i, (a, g) in enumerate(spec)}


def test_compressor_input_decision(hot_days):
    dec = select_inputs({d: hot_days[d] for d in list(hot_days)[:3]}, seed=0)
    assert dec.inputs[:2] == ("ambient_temp_degC", "supply_air_temp_degC")
    assert "cabin_air_temp_degC" in dec.inputs  # the recirculated load the pair misses
    assert abs(dec.residual_r["cabin_air_temp_degC"]) > 0.1


def test_compressor_network(hot_days, tmp_path):
    from thermid.ident.compressor_nn import TrainOptions
    from thermid.sim.compressor_net import CompressorNetwork

    ids = list(hot_days)
    ident = identify_compressor(
        {d: hot_days[d] for d in ids[:5]}, {ids[5]: hot_days[ids[5]]},
        inputs=("ambient_temp_degC", "supply_air_temp_degC", "cabin_air_temp_degC", "blower_pct"),
        n_cv=3, adam_options=TrainOptions(max_epochs=600), save_to=tmp_path / "compressor_net.npz")
    assert ident.lm.regression["test"].r >= 0.99
    err = ident.heldout[ids[5]]["error_percent"]
    assert abs(err) <= 3.0
    assert ident.cv is not None and math.isfinite(ident.cv.summary()["std"])
    assert ident.lm_epochs_to_adam is not None and ident.lm_epochs_to_adam < ident.adam.best_epoch
    print(f"LM epochs to Adam's val MSE: {ident.lm_epochs_to_adam}, Adam best epoch "
          f"{ident.adam.best_epoch}")
    net = CompressorNetwork.load(tmp_path / "compressor_net.npz")
    day = hot_days[ids[5]]
    p = net.power_W(day["ambient_temp_degC"], day["supply_air_temp_degC"],
                    day["cabin_air_temp_degC"], day["blower_pct"])
    assert np.allclose(p, ident.lm.network.power_W(day["ambient_temp_degC"], day["supply_air_temp_degC"],
                                                   day["cabin_air_temp_degC"], day["blower_pct"]))
    assert "Cross-validation" in ident.report()
    # Fig. 3.9's data points travel in the fit JSON and the report draws them
    from thermid.reports.inputs import ReportInputs
    from thermid.reports.powertrain import fig_3_9

    d = json.loads(json.dumps(ident.to_dict()))
    pts = d["lm"]["regression_points"]
    for split in ("test", "all"):
        t = ident.lm.regression_points(split)[0]
        np.testing.assert_allclose(pts[split]["target_W"], t[::-(-t.size // 2000)],
                                   rtol=2e-7, atol=1e-3)  # decimated, float32-rounded
    fig = fig_3_9(ReportInputs(tmp_path, tmp_path, fits={"compressor": d}))
    dots = [ln for ln in fig.fig.axes[-1].get_lines() if ln.get_marker() == "o"]
    assert len(dots) == 1 and dots[0].get_xdata().size == len(pts["all"]["target_W"])
    assert "data points of each split are drawn" in fig.caption


def test_switch_temperature_line_before_the_switch():
    from thermid.ident.heater_rules import switch_temperature

    t = np.arange(60.0)
    tc = 55.0 - 0.02 * t  # supplement: coolant falling 0.02 K/s
    state = np.where(t < 40, 1, 2)  # the engine starts at sample 40
    tc[40:] = tc[39] + 0.5 * (t[40:] - 39.0)  # then the coolant turns
    assert switch_temperature(tc, 40, state) == pytest.approx(55.0 - 0.02 * 39.5, abs=1e-9)
    assert switch_temperature(tc, 2, state) == pytest.approx(0.5 * (tc[1] + tc[2]))  # short run
    q = np.round(tc)  # a 1 degC quantum (ECM): the readings repeat, the midpoint is kept
    assert switch_temperature(q, 40, state) == pytest.approx(0.5 * (q[39] + q[40]))


def test_split_days_per_vehicle_rules_and_errors():
    from thermid.errors import ConfigError
    from thermid.ident.vehicle_fits import split_days

    days = ["V01/2026-01-15_cold_m10", "V01/2026-01-16_cold_m4", "V01/2026-03-25_cruise20",
            "V02/2026-01-15_cold_m10", "V02/2026-01-16_cold_m4", "V02/2026-03-25_cruise20"]
    scen = {d: "cold_mtudc" if "cold" in d else "coolant_cruise" for d in days}
    g = split_days(days, scen, holdout=1, holdout_scenarios=("cold_mtudc",))
    assert [x.group for x in g] == ["V01", "V02"]
    assert g[0].heldout == ["V01/2026-01-16_cold_m4"]
    assert g[0].fit == ["V01/2026-01-15_cold_m10", "V01/2026-03-25_cruise20"]
    g = split_days(days, scen, holdout_days=["2026-01-15_cold_m10"], vehicles=["V02"])
    assert [(x.group, x.heldout) for x in g] == [("V02", ["V02/2026-01-15_cold_m10"])]
    g = split_days(days, scen, holdout=1, holdout_scenarios=("cold_mtudc",), pooled=True)
    assert g[0].group == "fleet" and g[0].heldout == ["V02/2026-01-16_cold_m4"]
    with pytest.raises(ConfigError, match=r"vehicle\(s\) \['V03'\] have no day"):
        split_days(days, scen, vehicles=["V03"])
    with pytest.raises(ConfigError, match="not among the selected days"):
        split_days(days, scen, holdout_days=["2026-09-09_nope"])
    with pytest.raises(ConfigError, match="V01: every selected day is held out"):
        split_days(days[:1], scen, holdout_days=[days[0]])


def test_heater_rules_refuse_a_car_without_an_engine_and_spare_the_others(cd_drives):
    """A car whose drives log no engine speed (a BEV, or a bus that does not publish it)
    has no §3.4 rules: its fit is refused with the reason, and in a per-vehicle fit that
    vehicle alone is left out (``skipped``), the other fitted as if it were not there."""
    from thermid.errors import FitError
    from thermid.ident.vehicle_fits import fit_per_vehicle, split_days

    ids = list(cd_drives)[:3]
    frames = {f"V01/{d.split('/')[-1]}": cd_drives[d] for d in ids}
    for d in ids:
        f = cd_drives[d].copy()
        f["engine_speed_rpm"] = np.nan
        frames[f"E01/{d.split('/')[-1]}"] = f
    days = frame_days(frames)
    bev = [d for d in days if d.day_id.startswith("E01/")]
    with pytest.raises(FitError, match=r"no engine speed in any of the 3 drive\(s\) \(E01/.*plug-in hybrid's engine"):
        HeaterRulesFitter().fit(bev)
    groups = split_days(list(frames), {d: "cold_mtudc" for d in frames}, holdout=1,
                        holdout_scenarios=("cold_mtudc",))
    fits = fit_per_vehicle(HeaterRulesFitter(), {d.day_id: d for d in days}, groups, model="heater",
                           reference="§3.4", rule="test", channel="heater_power_W")
    assert list(fits.document["vehicles"]) == ["V01"]
    assert fits.document["skipped"]["E01"].startswith("no engine speed in any of the 2 drive(s)")
    assert fits.texts["E01"].startswith("==== E01: not fitted: no engine speed")
    alone = fit_per_vehicle(HeaterRulesFitter(), {d.day_id: d for d in days if d.day_id.startswith("V01/")},
                            [g for g in groups if g.group == "V01"], model="heater", reference="§3.4",
                            rule="test", channel="heater_power_W")
    assert fits.document["vehicles"]["V01"] == alone.document["vehicles"]["V01"]
    with pytest.raises(FitError, match=r"^no engine speed in any of the 2 drive"):
        fit_per_vehicle(HeaterRulesFitter(), {d.day_id: d for d in bev}, [g for g in groups if g.group == "E01"],
                        model="heater", reference="§3.4", rule="test", channel="heater_power_W")
