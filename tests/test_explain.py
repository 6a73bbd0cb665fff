"""Explaining the unknown heat flow by logged channels (thermid.ident.diagnose.explain):
synthetic drivers among distractors, missing channels, the verdict against the library,
rich-truth testbench days with each out-of-library effect, and the plug-in effect file."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from thermid.errors import ConfigError, EffectError
from thermid.ident.diagnose.explain import (
    REFIT_K_RATIO,
    FeatureSpec,
    check_effect_file,
    effect_file_text,
    effective_sample_size,
    explain_heat_flow,
    feature_values,
    path_controls,
    proposal_from_driver,
    verdict_text,
    write_effect_file,
)
from thermid.sim.effects import get_effect
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.testbench.hidden_effects import HIDDEN_EFFECTS
from thermid.testbench.rich_truth import TruthStructure, lumped_air_residual_W, rich_day
from thermid.testbench.scenarios import build_day
from thermid.testbench.sensors import first_order_lag
from thermid.testbench.truth import BUS_PROFILES, POSITION_COLUMNS, FleetVehicle

SIGMA_W = 40.0


def _noise(n: int, seed: int, sigma: float = SIGMA_W, tau_s: float = 20.0) -> np.ndarray:
    """Coloured noise of std ~sigma, as a smoothed heat-flow estimate's error (the lag's
    start-up transient dropped)."""
    rng = np.random.default_rng(seed)
    burn = int(10 * tau_s)
    return first_order_lag(rng.normal(0.0, sigma * np.sqrt(2 * tau_s), n + burn), 1.0, tau_s)[burn:]


def _schedule(n: int, rng: np.random.Generator, levels: tuple[float, ...], lo_s: int, hi_s: int) -> np.ndarray:
    """A piecewise-constant schedule: random levels held for random durations."""
    out = np.empty(n)
    i = 0
    k = 0
    while i < n:
        d = int(rng.integers(lo_s, hi_s))
        out[i:i + d] = levels[k % len(levels)] if len(levels) == 2 else rng.choice(levels)
        i += d
        k += 1
    return out


def _synthetic(n: int = 3000, seed: int = 0):
    """Two days of channels: a warming coolant, a heater-core inlet that follows it late,
    speed, blower steps, a flag, supply air; the cabin warming up."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    amb = -5.0 + 8.0 * np.sin(t / 500.0)
    tair = 15.0 + 5.0 * np.tanh(t / 600.0) + np.sin(t / 110.0) + np.cumsum(rng.normal(0, 0.01, n))
    engine = _schedule(n, rng, (1.0, 0.0), 250, 600) > 0.5  # engine on and off
    cool = np.empty(n)
    cool[0] = -5.0
    for i in range(1, n):  # warms towards 90 degC with the engine on, cools towards ambient off
        target, tau = (90.0, 300.0) if engine[i] else (amb[i], 900.0)
        cool[i] = cool[i - 1] + (target - cool[i - 1]) / tau
    ch = {
        "ambient_temp_degC": amb, "coolant_temp_degC": cool,
        "heater_core_inlet_temp_degC": first_order_lag(cool, 1.0, 60.0) + 2.0,
        "vehicle_speed_m_s": np.clip(first_order_lag(_schedule(n, rng, (0.0, 8.0, 14.0, 20.0, 27.0), 40, 200),
                                                     1.0, 8.0) + rng.normal(0, 0.3, n), 0, None),
        "blower_pct": _schedule(n, rng, (37.5, 50.0, 75.0), 200, 700),
        "vent_mode": _schedule(n, rng, (0.0, 1.0), 150, 500),
        "engine_speed_rpm": np.where(engine, 1200.0, 0.0),
        "supply_air_temp_degC": 40.0 + 10.0 * np.sin(t / 300.0),
        "cabin_air_temp_degC": tair,
    }
    day = np.repeat(["2026-01-15_a", "2026-01-16_b"], n // 2)
    return t, tair, ch, day, {"ambient_K": amb - tair}


def test_known_driver_first_among_distractors():
    t, tair, ch, day, ctrl = _synthetic()
    k_true = 5.0
    q = k_true * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 1)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    first = ex.drivers[0]
    assert first.feature == "diff:coolant_temp_degC"
    assert first.k_ci95[0] < k_true < first.k_ci95[1]
    assert abs(first.k - k_true) < 0.3 and first.sign_ok and first.k_unit == "W/K"
    assert ex.answer is not None and ex.answer.channel == "coolant_temp_degC"
    assert ex.answer.form == "q = k (coolant_temp_degC - T_cabin_air)"
    assert "It follows coolant_temp_degC" in ex.verdict
    assert ex.answer.days_used == ["2026-01-15_a", "2026-01-16_b"] and ex.answer.days_missing == []
    # JSON-ready
    back = json.loads(json.dumps(ex.to_dict()))
    assert back["answer"]["feature"] == "diff:coolant_temp_degC"


def test_speed_form_and_flag_found_with_their_units():
    t, tair, ch, day, ctrl = _synthetic(seed=3)
    v = ch["vehicle_speed_m_s"]
    q = 0.2 * v ** 1.5 * (ch["ambient_temp_degC"] - tair) + 300.0 * ch["vent_mode"] + _noise(t.size, 4)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    names = [d.feature for d in ex.selected]
    assert names[:2] == ["speed_ambient:vehicle_speed_m_s^1.5", "flag:vent_mode"] or \
        names[:2] == ["flag:vent_mode", "speed_ambient:vehicle_speed_m_s^1.5"]
    by = {d.feature: d for d in ex.drivers}
    sp = by["speed_ambient:vehicle_speed_m_s^1.5"]
    assert sp.k_unit == "W s^1.5/(m^1.5 K)" and 0.15 < sp.k < 0.25
    fl = by["flag:vent_mode"]
    assert fl.k_unit == "W" and fl.k_ci95[0] < 300.0 < fl.k_ci95[1] or abs(fl.k - 300.0) < 60.0


def test_a_step_in_the_last_readings_of_a_day_is_left_out():
    """The smoother turns a step in a day's last readings into a large heat flow over its
    last samples; those 90 s (EDGE_S) are not evidence for or against a driver."""
    t, tair, ch, day, ctrl = _synthetic(seed=0)
    k_true = 5.0
    clean = k_true * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 1)
    q = clean.copy()
    for d in np.unique(day):
        last = np.flatnonzero(day == d)[-60:]
        q[last] += np.linspace(0.0, 3000.0, last.size)  # the day end's spike
    var = np.full(t.size, SIGMA_W ** 2)
    ex = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day)
    assert ex.n_samples == t.size - 2 * 90
    assert ex.answer is not None and ex.answer.feature == "diff:coolant_temp_degC"
    assert abs(ex.answer.k - k_true) < 0.3
    # the spike's samples are out: the same answer as without the spike
    ref = explain_heat_flow(clean, var, t, tair, ch, ctrl, day=day)
    assert ex.answer.k == pytest.approx(ref.answer.k, rel=1e-12)
    assert ex.answer.partial_r == pytest.approx(ref.answer.partial_r, rel=1e-12)
    # kept in, it hides the driver
    kept = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day, edge_s=0.0)
    assert kept.n_samples == t.size and kept.answer is None
    d0 = next(d for d in kept.drivers if d.feature.startswith("diff:coolant_temp_degC"))
    assert abs(d0.partial_r) < 0.5 * abs(ex.answer.partial_r)


def test_a_channels_difference_to_the_node_is_preferred_to_its_difference_to_the_ambient():
    """A node that follows the ambient closely makes ``T_x - T_node`` and ``T_x - T_amb`` the
    same regressor to within noise: the form the heat-flow physics prescribes is named
    unless the other leaves 5 % less unexplained variance."""
    t, _tair, ch, day, _ctrl = _synthetic(seed=15)
    amb = ch["ambient_temp_degC"]
    node = amb + 0.3 * np.sin(t / 37.0)
    ch = {**ch, "cabin_air_temp_degC": node}
    q = 5.0 * (ch["coolant_temp_degC"] - amb) + _noise(t.size, 16)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, node, ch, {}, day=day)
    by = {d.feature: d for d in ex.drivers}
    r_node, r_amb = by["diff:coolant_temp_degC"].partial_r, by["diff_ambient:coolant_temp_degC"].partial_r
    assert r_amb > r_node and 1.0 - r_amb ** 2 > 0.95 * (1.0 - r_node ** 2)
    assert ex.answer is not None and ex.answer.feature == "diff:coolant_temp_degC"
    # a node far from the ambient: the ambient form is the better regressor by far and named
    tair = 18.0 + 4.0 * np.sin(t / 90.0)
    ch = {**ch, "cabin_air_temp_degC": tair}
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, {}, day=day)
    assert ex.answer is not None and ex.answer.feature == "diff_ambient:coolant_temp_degC"


def test_path_controls_are_the_fixed_paths_heat_flows_and_their_rates():
    n, dt = 50, 10.0
    rng = np.random.default_rng(17)
    days = []
    for _ in range(2):
        temps = {"cabin_air": 10.0 + rng.normal(0, 1, n), "interior_mass": 5.0 + rng.normal(0, 1, n),
                 "walls": np.zeros(n)}
        inputs = {"supply_mass_flow_kg_s": 0.1 + 0.01 * rng.random(n),
                  "supply_air_temp_degC": 40.0 + rng.normal(0, 2, n), "vehicle_on": np.ones(n),
                  "ambient_temp_degC": rng.normal(0, 1, n)}
        days.append(({"UA_im": np.full(n, 60.0), "Q_aux_W": np.full(n, 400.0), "UA_ew": np.full(n, 50.0)},
                     temps, inputs))
    effects = [get_effect(e) for e in ("supply_air", "conv_air_mass", "conv_ext_wall", "auxiliary")]
    got = path_controls(effects, {"UA_ew"}, days, "cabin_air", dt)
    # conv_ext_wall has a free parameter (and heats the walls only); the auxiliaries, on all
    # the time, are a constant the controls hold anyway
    assert sorted(got) == ["path:conv_air_mass", "path:supply_air", "path_rate:conv_air_mass",
                           "path_rate:supply_air"]
    sup = [u["supply_mass_flow_kg_s"] * CP_AIR_J_KG_K * (u["supply_air_temp_degC"] - x["cabin_air"])
           for _p, x, u in days]
    np.testing.assert_allclose(got["path:supply_air"], np.concatenate(sup), rtol=1e-12)
    # the rate restarts per day (no difference across the day boundary)
    np.testing.assert_allclose(got["path_rate:supply_air"], np.concatenate([np.gradient(v, dt) for v in sup]),
                               rtol=1e-12)
    conv = np.concatenate([-60.0 * (x["cabin_air"] - x["interior_mass"]) for _p, x, _u in days])
    np.testing.assert_allclose(got["path:conv_air_mass"], conv, rtol=1e-12)
    # a free conductance is view (b)'s direction already: no path control for it
    assert "path:conv_air_mass" not in path_controls(effects, {"UA_im", "UA_ew"}, days, "cabin_air", dt)


def test_no_driver_on_noise():
    t, tair, ch, day, ctrl = _synthetic(seed=5)
    for seed in range(5):
        ex = explain_heat_flow(_noise(t.size, 10 + seed), np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl,
                               day=day)
        assert ex.answer is None and not any(d.significant for d in ex.drivers)
        assert ex.verdict.startswith("No logged signal explains the unknown heat flow on cabin_air")


def test_wrong_sign_is_never_the_answer():
    t, tair, ch, day, ctrl = _synthetic(seed=6)
    # heat *leaving* the cabin in proportion to how much warmer the coolant is: unphysical
    q = -5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 7)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    diff = next(d for d in ex.drivers if d.feature.startswith("diff:coolant_temp_degC"))
    assert diff.k < 0 and not diff.sign_ok and not diff.significant
    assert ex.answer is None or ex.answer.kind != "diff"
    assert "q = k (coolant_temp_degC - T_cabin_air)" not in ex.verdict.split("closest")[0]
    with pytest.raises(EffectError, match="wrong sign"):
        proposal_from_driver(diff)


def test_channel_missing_on_a_day_is_used_where_logged():
    t, tair, ch, day, ctrl = _synthetic(seed=8)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 9)
    cool = ch["coolant_temp_degC"].copy()
    cool[day == "2026-01-15_a"] = np.nan  # engine controller asleep on the first day
    ch = {**ch, "coolant_temp_degC": cool}
    ch["heater_core_inlet_temp_degC"] = np.where(np.isnan(cool), np.nan, ch["heater_core_inlet_temp_degC"])
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    assert ex.answer is not None and ex.answer.channel == "coolant_temp_degC"
    assert ex.answer.days_used == ["2026-01-16_b"] and ex.answer.days_missing == ["2026-01-15_a"]
    assert ex.answer.n_samples < t.size
    assert "logged on 1 of 2 days; missing on 2026-01-15_a" in ex.verdict
    assert ex.channel_coverage["coolant_temp_degC"]["days_missing"] == ["2026-01-15_a"]


def test_verdict_against_the_library():
    t, tair, ch, day, ctrl = _synthetic(seed=11)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 12)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day,
                           library_shares={"sensor_lag": 0.2, "infiltration": 0.6},
                           library_sign_ok={"sensor_lag": True, "infiltration": False})
    # the wrong-sign library candidate is not "best", and the verdict says the library explains little
    assert ex.library_best == ("sensor_lag", 0.2)
    assert "The library's best candidate, sensor_lag, explains only 20%" in ex.verdict
    assert "most of it is unexplained by the library" in ex.verdict
    assert "wrong sign are not an answer: infiltration" in ex.verdict
    assert ex.combined[0]["source"] == "data" and ex.combined[0]["name"] == "diff:coolant_temp_degC"
    i = [e["name"] for e in ex.combined].index("infiltration")
    assert all(not e["sign_ok"] for e in ex.combined[i:])
    # a library candidate that explains most keeps its place in the verdict
    ex2 = explain_heat_flow(_noise(t.size, 13), np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day,
                            library_shares={"solar_glass": 0.8})
    assert ex2.answer is None and "The library's best, solar_glass, explains 80%." in ex2.verdict


def test_verdict_says_when_the_refit_moves_k_far():
    """The refined prediction's refit coefficient (``k_refit``) off the diagnosed ``k`` by
    more than :data:`REFIT_K_RATIO` either way is reported as the model's own error
    following the driver; closer, or not refined, it is not."""
    t, tair, ch, day, ctrl = _synthetic(seed=11)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 12)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    a = ex.answer
    assert a is not None and np.isnan(a.k_refit) and not a.refit_confounded
    a.drop_method, a.linear_drop, a.predicted_drop = "gauss_newton_8: refitted", 0.5, 0.2
    for ratio, far in ((1.0, False), (1.9, False), (0.55, False), (2.1, True), (0.25, True)):
        a.k_refit = ratio * a.k
        text = verdict_text(ex)
        assert a.refit_confounded == far == (not 1 / REFIT_K_RATIO <= ratio <= REFIT_K_RATIO), ratio
        assert a.to_dict()["refit_confounded"] == far
        said = f"That refit takes k to {a.k_refit:.4g} W/K ({ratio:.0%} of it)"
        assert (said in text) == far, (ratio, text)
        assert ("the model's own error follows coolant_temp_degC too" in text) == far


def test_predicted_drop_uses_the_output_sensitivity():
    t, tair, ch, day, ctrl = _synthetic(seed=14)
    qd = 5.0 * (ch["coolant_temp_degC"] - tair)
    C, tau = 30000.0, 400.0
    a = np.exp(-1.0 / tau)
    resid = np.zeros(t.size)  # the output error the missing heat causes (first-order node)
    for i in range(1, t.size):
        resid[i] = 0.0 if day[i] != day[i - 1] else a * resid[i - 1] + (1 - a) * tau / C * qd[i - 1]
    q = qd + _noise(t.size, 15)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day, residual_K=resid,
                           capacity_J_K=C, time_constant_s=tau)
    assert ex.answer.drop_method == "output sensitivity to a unit heat flow"
    assert 0.95 < ex.answer.predicted_drop <= 1.0


def test_effective_sample_size_of_smooth_series():
    rng = np.random.default_rng(0)
    white = rng.normal(size=4000)
    assert effective_sample_size(white, rng.normal(size=4000)) > 3000
    slow = first_order_lag(rng.normal(size=4000), 1.0, 50.0)
    n = effective_sample_size(slow, first_order_lag(rng.normal(size=4000), 1.0, 50.0))
    assert 20 < n < 400  # ~ N / (2 tau)


def test_shape_errors_name_the_argument():
    t, tair, ch, day, ctrl = _synthetic()
    with pytest.raises(ConfigError, match=r"heat_flow_var_W2 has shape \(10,\)"):
        explain_heat_flow(np.zeros(t.size), np.ones(10), t, tair, ch, ctrl)
    with pytest.raises(ConfigError, match="node 'cabin' is not one of"):
        explain_heat_flow(np.zeros(t.size), np.ones(t.size), t, tair, ch, ctrl, node="cabin")


# --------------------------------------------------------------------------- effect files
@pytest.mark.parametrize("spec,k", [
    (FeatureSpec("diff", "coolant_temp_degC"), 5.0),
    (FeatureSpec("speed_ambient", "vehicle_speed_m_s", 1.5), 0.2),
    (FeatureSpec("flag", "vent_mode"), 300.0),
    (FeatureSpec("flag", "engine_on"), 120.0),
])
def test_written_effect_file_reproduces_the_proposal(tmp_path, spec, k):
    t, tair, ch, day, ctrl = _synthetic(seed=20)
    ch = dict(ch)
    ch["coolant_temp_degC"] = ch["coolant_temp_degC"].copy()
    ch["coolant_temp_degC"][:100] = np.nan  # a NaN span: no heat there
    q = k * feature_values(spec, ch, tair, nan_to_zero=True) + _noise(t.size, 21)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    drv = next(d for d in ex.drivers if d.kind == spec.kind and d.channel == spec.channel
               and d.power == spec.power)
    prop = proposal_from_driver(drv)
    path = write_effect_file(prop, tmp_path / f"{prop.name}.py", channels=ch, node_temp_degC=tair)
    eff = get_effect(prop.name)
    assert eff.origin == str(path.resolve())
    par = eff.parameters[0]
    assert par.name == prop.parameter and par.vary and par.value == pytest.approx(drv.k, rel=1e-12)
    assert par.unit == drv.k_unit and par.min <= drv.k <= par.max
    if spec.expected_sign() > 0:
        assert par.min == 0.0
    want = prop.heat_flow_W(ch, tair)
    u = {c: np.asarray(ch[c], float) for c in eff.inputs}
    got = eff.evaluate({par.name: np.full(t.size, par.value)}, {"cabin_air": tair}, u)["cabin_air"]
    assert np.all(np.isfinite(got))
    assert float(np.max(np.abs(got - want))) < 1e-9
    assert abs(drv.k - k) < 0.2 * abs(k)
    # deterministic text
    assert effect_file_text(prop) == path.read_text()


def test_effect_file_check_catches_a_mismatch(tmp_path):
    t, tair, ch, day, ctrl = _synthetic(seed=22)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 23)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    prop = proposal_from_driver(ex.answer, name="explained_mismatch_check")
    path = tmp_path / "a.py"
    # a file edited by hand after writing: twice the coefficient
    text = effect_file_text(prop).replace(f"{prop.k!r}, {prop.k_unit!r}", f"{2 * prop.k!r}, {prop.k_unit!r}")
    path.write_text(text)
    with pytest.raises(EffectError, match="heat flow differs from the proposal"):
        check_effect_file(prop, path, channels=ch, node_temp_degC=tair)


# --------------------------------------------------------------------------- rich truth days
def _rich_case(hidden: tuple[str, ...], seed: int, vehicle: str = "V01"):
    """q_hat from the truth: what the three-node air node misses with the rich truth's
    lumped states (hidden effects + the zones', glass' and bridge's share), plus coloured
    noise at a smoothed estimate's level; every logged CAN and EasyLog channel. The
    controls are the directions of the cabin fit's free parameters on the air node, as
    the pipeline's (``THERMAL_MASS_FREE``): the shell's ``UA_ew`` (the ambient
    difference) and the air capacity ``C_i`` (the storage ``dT/dt``)."""
    day = build_day("cold_mtudc", vehicle=vehicle)
    st = TruthStructure().with_effects({k: v for h in hidden for k, v in HIDDEN_EFFECTS[h].rich.items()})
    rich = rich_day(day, st, FleetVehicle(vehicle).blower_curve())
    tr = rich.truth
    pos = list(POSITION_COLUMNS.values())
    tn = tr[pos].mean(axis=1).to_numpy()
    ch = tr[[c for c in BUS_PROFILES["drive"] if c in tr] + pos]
    q = lumped_air_residual_W(tr, rich.truth_meta) + _noise(len(tr), seed)
    t = tr["time_s"].to_numpy()
    ctrl = {"ambient_K": tr["ambient_temp_degC"].to_numpy() - tn, "storage_K_s": np.gradient(tn, t)}
    return explain_heat_flow(q, np.full(len(tr), SIGMA_W ** 2), t, tn, ch, ctrl,
                             library_shares={"infiltration": 0.1})


@pytest.mark.parametrize("hidden,kind", [
    ("powertrain_heat", "diff"), ("defrost_grid", "flag"), ("ram_air_leak", "speed_ambient")])
def test_rich_truth_effect_explained_by_its_driver(hidden, kind):
    driver = HIDDEN_EFFECTS[hidden].driver
    ex = _rich_case((hidden,), seed=1)
    assert ex.answer is not None
    assert ex.answer.channel == driver and ex.answer.kind == kind
    assert ex.drivers[0].channel == driver
    assert ex.answer.k > 0 and ex.answer.k_ci95[0] > 0
    assert f"It follows {driver}" in ex.verdict
    assert "most of it is unexplained by the library" in ex.verdict
    true = HIDDEN_EFFECTS[hidden].rich
    if hidden == "powertrain_heat":
        assert 0.5 * true["powertrain_W_K"] < ex.answer.k < 1.3 * true["powertrain_W_K"]
    elif hidden == "ram_air_leak":
        # the leak opens at highway speed: the form found opens between the 45 mph and the
        # 65 mph plateaus of the cycle (20.1, 29.1 m/s), where the truth's 22 m/s lies; on
        # one open-speed plateau the power is not identifiable, the conductance there is
        v_hi = 29.0576
        assert 20.1168 < ex.answer.threshold < v_hi
        g_true = true["ram_air_W"] * v_hi ** true["ram_air_power"]
        assert abs(ex.answer.k * v_hi ** ex.answer.power - g_true) < 0.15 * g_true
    else:  # the air's 60 % share of the grid, less what the glass keeps
        assert 0.3 * true["defrost_grid_W"] < ex.answer.k < true["defrost_grid_W"]


@pytest.mark.parametrize("seed,vehicle", [(2, "V01"), (3, "V02")])
def test_rich_truth_control_names_no_driver(seed, vehicle):
    ex = _rich_case((), seed=seed, vehicle=vehicle)
    assert ex.answer is None and not any(d.significant for d in ex.drivers)
    assert "most of the unknown heat flow is unexplained" in ex.verdict


def test_resampled_flag_is_still_a_flag():
    t, tair, ch, day, ctrl = _synthetic(seed=30)
    vm = ch["vent_mode"].copy()
    edges = np.flatnonzero(np.diff(vm) != 0) + 1
    vm[edges] = 0.5  # a grid cell that averages the switch
    ch = {**ch, "vent_mode": vm}
    q = 300.0 * (vm > 0.5) + _noise(t.size, 31)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day)
    assert ex.answer is not None and ex.answer.feature == "flag:vent_mode"
    assert abs(ex.answer.k - 300.0) < 30.0


def test_linear_heat_response_matches_a_first_order_node():
    from thermid.ident.diagnose.explain import linear_heat_response

    C, tau, n = 30000.0, 400.0, 1200
    A = np.full((n, 1, 1), -1.0 / tau)
    q = np.where(np.arange(n) > 100, 200.0, 0.0)
    y = linear_heat_response([A[:600], A[600:]], C, 1.0)(q)
    # step response of C dy/dt = q - C y / tau, restarted at the second day
    t1 = np.arange(600) - 101.0
    want = np.where(t1 >= 0, 200.0 * tau / C * (1.0 - np.exp(-(t1 + 1.0) / tau)), 0.0)
    assert np.allclose(y[:600], np.r_[0.0, want[:-1]], atol=1e-9)
    assert y[600] == 0.0 and y[-1] > 0.5 * 200.0 * tau / C * (1 - np.exp(-599 / tau))


def test_verdict_when_library_and_data_both_explain_much():
    t, tair, ch, day, ctrl = _synthetic(seed=40)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + _noise(t.size, 41)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day,
                           library_shares={"infiltration": 0.4})
    assert ex.answer.share > 0.4
    assert ("The library candidate infiltration explains 40% of the unknown heat flow on cabin_air; "
            "a form outside the library explains more.") in ex.verdict
    assert "unexplained" not in ex.verdict


# --------------------------------------------------------------------------- admissibility, trend, cost
def _with_irradiance(seed: int):
    """The synthetic days with a global horizontal irradiance under passing clouds [W m^-2]."""
    t, tair, ch, day, ctrl = _synthetic(seed=seed)
    rng = np.random.default_rng(seed + 100)
    ghi = first_order_lag(_schedule(t.size, rng, (150.0, 400.0, 700.0), 60, 300), 1.0, 30.0)
    return t, tair, {**ch, "ghi_W_m2": ghi}, day, ctrl


def test_irradiance_driver_within_the_sunlit_area_is_named_in_m2():
    t, tair, ch, day, ctrl = _with_irradiance(50)
    q = 2.0 * ch["ghi_W_m2"] + _noise(t.size, 51)  # 2 m^2: glazing area times absorptance
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day, sunlit_area_m2=9.0)
    assert ex.answer is not None and ex.answer.feature == "raw:ghi_W_m2"
    assert ex.answer.k_unit == "m^2" and abs(ex.answer.k - 2.0) < 0.1
    assert ex.answer.admissible and ex.answer.inadmissible_reason == ""
    assert proposal_from_driver(ex.answer).k_bounds[0] == 0.0


@pytest.mark.parametrize("k,area,reason", [
    (20.0, 9.0, "k = 2.* m\\^2 exceeds the vehicle's sunlit area 9 m\\^2"),
    (2.0, 1.5, "k = 2.* m\\^2 exceeds the vehicle's sunlit area 1.5 m\\^2"),
    (-2.0, 9.0, "has the wrong sign: q = k ghi_W_m2 needs k > 0"),
])
def test_irradiance_driver_beyond_its_physics_is_reported_never_named(k, area, reason):
    t, tair, ch, day, ctrl = _with_irradiance(52)
    q = k * ch["ghi_W_m2"] + _noise(t.size, 53)
    ex = explain_heat_flow(q, np.full(t.size, SIGMA_W ** 2), t, tair, ch, ctrl, day=day, sunlit_area_m2=area)
    ghi = next(d for d in ex.drivers if d.feature.startswith("raw:ghi_W_m2"))
    assert abs(ghi.k - k) < 0.05 * abs(k)
    assert not ghi.admissible and not ghi.significant
    assert re.search(reason, ghi.inadmissible_reason), ghi.inadmissible_reason
    assert ex.answer is None or ex.answer.channel != "ghi_W_m2"
    assert all(d.channel != "ghi_W_m2" for d in ex.selected)
    entry = next(e for e in ex.combined if e["name"] == ghi.feature)
    assert not entry["admissible"] and entry["inadmissible_reason"] == ghi.inadmissible_reason
    assert ex.to_dict()["drivers"][ex.drivers.index(ghi)]["inadmissible_reason"] == ghi.inadmissible_reason
    with pytest.raises(EffectError, match=reason):
        proposal_from_driver(ghi)


def test_slowly_rising_channel_is_not_credited_with_a_drift():
    """The heat flow drifts linearly over each day (the model's own slow error); a channel
    that only rises over the day follows it. Without the time-trend control (the default)
    it is named; with it, nothing is."""
    t, tair, ch, day, ctrl = _synthetic(seed=60)
    ramp = np.zeros(t.size)
    for d in np.unique(day):
        sel = day == d
        ramp[sel] = np.linspace(0.0, 1.0, sel.sum())
    rng = np.random.default_rng(61)
    ch = {**ch, "ghi_W_m2": 7.0 + 14.0 * ramp + rng.normal(0.0, 0.05, t.size)}  # a dawn's slow rise
    q = 150.0 * (ramp - 0.5) + _noise(t.size, 62)
    var = np.full(t.size, SIGMA_W ** 2)
    without = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day, time_trend=False, sunlit_area_m2=1e3)
    assert without.answer is not None and without.answer.channel == "ghi_W_m2"
    ex = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day, time_trend=True, sunlit_area_m2=1e3)
    assert ex.answer is None and not any(d.significant for d in ex.drivers)


def _lstsq_residual(y: np.ndarray, Z: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares residual of ``y`` on ``Z`` by one ``np.linalg.lstsq`` (the
    reference the cached projection must equal)."""
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(Z * sw[:, None], y * sw, rcond=None)
    return y - Z @ coef


def test_cached_projection_equals_the_least_squares_residual():
    from thermid.ident.diagnose.explain import _output_drop, _Projector

    rng = np.random.default_rng(70)
    n = 600
    Z = np.column_stack([np.ones(n), rng.normal(0, 1e-3, n), rng.normal(0, 1e3, n),
                         np.linspace(-0.5, 0.5, n)])
    Z = np.column_stack([Z, 2.0 * Z[:, 1] - Z[:, 3]])  # rank-deficient, as collinear controls are
    w = rng.uniform(1e-4, 1e-2, n)
    Y = np.column_stack([rng.normal(0, 50, n), np.cumsum(rng.normal(0, 1, n)), Z[:, 2] + rng.normal(0, 1, n)])
    P = _Projector(Z, w)
    for j in range(Y.shape[1]):
        ref = _lstsq_residual(Y[:, j], Z, w)
        assert float(np.max(np.abs(P(Y[:, j]) - ref))) <= 1e-10 * float(np.max(np.abs(Y[:, j])))
    # the predicted drop: one factorisation of the sensitivities shared by the terms
    r, cache = Y[:, 0], {}
    for dy in (Y[:, 1], Y[:, 2]):
        pr, pd_ = _lstsq_residual(r, Z, np.ones(n)), _lstsq_residual(dy, Z, np.ones(n))
        want = (pr @ pd_) ** 2 / (pd_ @ pd_) / (r @ r)
        assert abs(_output_drop(r, dy, Z, cache) - want) <= 1e-10 * want
    assert len(cache) == 1
    # the residual is orthogonal to the controls in the weighted inner product
    assert float(np.max(np.abs(Z.T @ (w * P(Y[:, 0]))))) <= 1e-10 * float(np.abs(Z).max() * np.abs(Y[:, 0]).max())


def test_explanation_with_the_cached_projection_equals_one_lstsq_per_feature(monkeypatch):
    """The cached projector gives the drivers the per-feature least squares gave."""
    from thermid.ident.diagnose import explain as ex_mod

    class _Lstsq:
        def __init__(self, Z: np.ndarray, w: np.ndarray) -> None:
            self.Z, self.w, self.sw = Z, w, np.sqrt(w)

        def __call__(self, y: np.ndarray) -> np.ndarray:
            return _lstsq_residual(y, self.Z, self.w)

    t, tair, ch, day, ctrl = _synthetic(seed=80)
    q = 5.0 * (ch["coolant_temp_degC"] - tair) + 300.0 * ch["vent_mode"] + _noise(t.size, 81)
    var = np.full(t.size, SIGMA_W ** 2)
    fast = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day, max_report=100)
    monkeypatch.setattr(ex_mod, "_Projector", _Lstsq)
    ref = explain_heat_flow(q, var, t, tair, ch, ctrl, day=day, max_report=100)
    got = {d.feature: d for d in fast.drivers}
    assert sorted(got) == sorted(d.feature for d in ref.drivers)
    for d in ref.drivers:
        g = got[d.feature]
        assert abs(g.partial_r - d.partial_r) <= 1e-10
        assert abs(g.k - d.k) <= 1e-10 * max(abs(d.k), 1.0)
    assert [d.feature for d in fast.selected] == [d.feature for d in ref.selected]


@pytest.mark.parametrize("spec,k,reason", [
    (FeatureSpec("raw", "solar_glass_W"), 0.4, ""),
    (FeatureSpec("raw", "solar_glass_W", lag_s=15.0), 1.5, "k = 1.5 exceeds 1: a surface absorbs at most"),
    (FeatureSpec("raw", "solar_wall_W"), -203.0, "k = -203 has the wrong sign: q = k solar_wall_W needs k > 0"),
    (FeatureSpec("raw", "ghi_W_m2"), 8.0, ""),
    (FeatureSpec("raw", "ghi_W_m2"), 824.0, "k = 824 m^2 exceeds the vehicle's sunlit area 9.08 m^2"),
    (FeatureSpec("diff", "coolant_temp_degC"), -1.0, "k = -1 W/K has the wrong sign"),
    (FeatureSpec("raw", "heater_power_W"), -0.3, ""),
    (FeatureSpec("flag", "vent_mode"), -100.0, ""),
])
def test_admissibility_one_rule_per_kind(spec, k, reason):
    from thermid.ident.diagnose.explain import admissibility

    got = admissibility(spec, k, sunlit_area_m2=9.08)
    assert got.startswith(reason) if reason else got == ""


def test_default_sunlit_area_is_the_default_vehicles_exterior():
    from thermid.ident.diagnose.explain import default_sunlit_area_m2
    from thermid.sim.geometry import vehicle_geometry

    g = vehicle_geometry()
    assert default_sunlit_area_m2() == pytest.approx(sum(s.area_m2 for s in g.surfaces), rel=1e-12)
    assert FeatureSpec("raw", "solar_glass_W").unit_of_k("W") == "-"
    assert FeatureSpec("raw", "ghi_W_m2").unit_of_k("W/m2") == "m^2"
