"""Diagnose-and-extend on simulator days with a hidden effect (thermid.ident.diagnose)."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

from thermid.ident.diagnose.candidates import CANDIDATES
from thermid.ident.diagnose.extend import extend
from thermid.ident.diagnose.lineage import read_lineage
from thermid.ident.diagnose.localise import acf_with_bounds, cross_correlations, worst_segments
from thermid.ident.diagnose.rank import diagnose
from thermid.ident.greybox import GreyBoxFitter
from thermid.sim.parameters import ParameterSet
from thermid.testbench.synthetic_diagnose import make_day

CABIN_FREE = ("C_i", "C_m", "C_w", "UA_im", "UA_iw", "UA_ew")
COOLANT_FREE = ("C_cool", "alpha_fuel", "hA_cool_1", "hA_cool_2")


def _fit(days, free):
    m = days[0].model
    tmpl = ParameterSet.of([m.parameters[n].with_value(1.1 * m.parameters[n].value) for n in free])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GreyBoxFitter(tmpl).fit(days), tmpl


def _case(hidden, family="cabin", n_days=3, **kw):
    hid = () if hidden == "heater_core_fouling" else (hidden,)
    if hidden == "heater_core_fouling":
        kw["fouling"] = True
    days = [make_day(f"V01/d{i}", 100 * len(hidden) + i, family=family, hidden=hid, **kw)
            for i in range(n_days + 1)]
    fit, tmpl = _fit(days[:-1], CABIN_FREE if family == "cabin" else COOLANT_FREE)
    return days[:-1], days[-1:], fit, tmpl


TRUTH = {"sensor_lag": {"tau_sensor_s": 60.0, "n_sub": 5}, "infiltration": {"k_inf_kg_m": 0.002}}


@pytest.mark.parametrize("hidden", ["solar_glass", "solar_shell", "infiltration", "occupants",
                                    "sensor_lag", "heater_core_fouling"])
def test_hidden_cabin_effect_found_and_fixed(hidden, tmp_path):
    t = dict(TRUTH.get(hidden, {}))
    n_sub = t.pop("n_sub", 1)
    days, held, fit, tmpl = _case(hidden, truth_params=t, n_sub=n_sub)
    dg = diagnose(days, fit.values(), tmpl)
    row = dg.row(hidden)
    assert dg.ranking[0] == hidden, dg.rows
    assert row["rank_b"] == 1, [(r["candidate"], r.get("kf_r2")) for r in dg.rows]
    assert row["score_significant"]
    assert dg.best == hidden, dg.statements
    lin = tmp_path / "lineage.jsonl"
    ext = extend(days, fit, tmpl, hidden, heldout=held, start_value=row["score_beta_hat"],
                 lineage=lin, why="; ".join(dg.statements))
    pred = row["score_predicted_drop"]
    # the predicted drop before a full refit (Gauss-Newton steps from the fit, score.py)
    assert row["score_predicted_drop_method"].startswith("gauss_newton_")
    assert abs(pred - ext.realised_drop) <= 0.25 * ext.realised_drop, (pred, ext.realised_drop)
    assert ext.after["heldout_rmse"] <= 0.5 * ext.before["heldout_rmse"]
    assert ext.accepted and ext.delta_aic < 0 and ext.lr_p_value < 0.05
    rec = read_lineage(lin)
    assert len(rec) == 1 and rec[0]["accepted"] and rec[0]["seq"] == 1


def test_coolant_blower_loss():
    days, held, fit, tmpl = _case("coolant_loss_blower", family="coolant")
    dg = diagnose(days, fit.values(), tmpl)
    assert dg.ranking[0] == "coolant_loss_blower", dg.rows
    assert dg.row("coolant_loss_blower")["rank_b"] == 1
    ext = extend(days, fit, tmpl, "coolant_loss_blower", heldout=held,
                 start_value=dg.row("coolant_loss_blower")["score_beta_hat"])
    pred = dg.row("coolant_loss_blower")["score_predicted_drop"]
    assert abs(pred - ext.realised_drop) <= 0.25 * ext.realised_drop
    assert ext.after["heldout_rmse"] <= 0.5 * ext.before["heldout_rmse"]


def test_confounded_sun_and_ambient():
    """Parked, fixed heading, sun and ambient rising together: glass and shell gains have
    one time course; the report names both and says the days cannot separate them."""
    days, held, fit, tmpl = _case("solar_glass", confounded=True)
    dg = diagnose(days, fit.values(), tmpl, views=("a",))
    pair = {frozenset(c[:2]) for c in dg.confounded}
    assert frozenset({"solar_glass", "solar_shell"}) in pair
    assert dg.best is None
    assert any("solar_glass" in s and "solar_shell" in s and "cannot be separated" in s
               for s in dg.statements)


@pytest.mark.stats
def test_control_no_false_alarms():
    """Nothing hidden: no candidate significant at 5 % (Holm) in more than 1 of 20 seeds."""
    hits = 0
    for seed in range(20):
        day = make_day(f"V01/c{seed}", 500 + seed, duration_s=2 * 3600.0)
        fit, tmpl = _fit([day], ("C_i", "UA_im", "UA_ew"))
        dg = diagnose([day], fit.values(), tmpl, views=("a",))
        hits += any(r["score_significant"] for r in dg.rows)
    assert hits <= 1


def test_localise_and_custom_effect_file(tmp_path):
    f = tmp_path / "my_effects.py"
    f.write_text(
        "from thermid.sim.effects import Effect, register_effect\n"
        "from thermid.sim.parameters import Parameter\n\n"
        "@register_effect\n"
        "def dash_electronics():\n"
        "    def q(p, x, u):\n"
        "        return {'cabin_air': p['P_dash_W'] * u['dash_on']}\n"
        "    return Effect('dash_electronics', 'dashboard electronics heat the cabin air',\n"
        "                  'cabin_air', inputs=('dash_on',), parameters=(\n"
        "                      Parameter('P_dash_W', 150.0, 'W', 0.0, 2000.0),),\n"
        "                  heat_flow=q, sign=+1, form='P_dash on')\n")
    from thermid.sim.effects import load_effect_file

    load_effect_file(f)
    n = 1080
    on = (np.arange(n) // 150 % 2).astype(float)
    days = [make_day(f"V01/u{i}", 900 + i, hidden=("dash_electronics",),
                     truth_params={"P_dash_W": 300.0}, extra_inputs={"dash_on": on})
            for i in range(3)]
    fit, tmpl = _fit(days[:2], CABIN_FREE)
    segs = worst_segments(days[:2], fit.residuals, window_s=1800.0)
    assert segs[0].share > 0 and ":" in segs[0].label
    w = acf_with_bounds(fit.residuals[days[0].day_id][:, 0])
    assert w.ljung_box_p < 0.05  # the missing effect colours the residual
    xc = cross_correlations(days[:2], fit.residuals)
    assert xc[0]["channel"] == "dash_on"
    lin = tmp_path / "lineage.jsonl"
    ext = extend(days[:2], fit, tmpl, effect_file=f, heldout=days[2:], lineage=lin)
    assert ext.accepted
    assert abs(ext.result["P_dash_W"].value - 300.0) < 30.0
    rec = read_lineage(lin)
    assert rec[-1]["what"] == "add dash_electronics" and rec[-1]["accepted"]
    assert "dash_electronics" not in CANDIDATES


def _score(name, p_holm, share, beta=1.0):
    from thermid.ident.diagnose.score import ScoreResult

    return ScoreResult(name, 10.0, p_holm, p_holm, 100.0 * share, share, beta, beta > 0, 0.5)


def test_verdict_statements():
    """The verdict names what decides: significance, agreement, confounding, size, sign."""
    from thermid.ident.diagnose.rank import verdict

    sc = {"a": _score("a", 0.001, 0.4), "b": _score("b", 0.5, 0.1)}
    best, st = verdict(["a", "b"], ["a", "b"], ["a", "b"], sc, [])
    assert best == "a" and st == ["all views rank a first (predicted drop 40 % of the squared error)"]
    # the top one not significant, another one is: say both, pick none
    sc = {"a": _score("a", 0.3, 0.4), "b": _score("b", 0.01, 0.1)}
    best, st = verdict(["a", "b"], ["a"], [], sc, [])
    assert best is None and "a, is not significant" in st[0] and "b (p = 0.01)" in st[0]
    # significant but removing 0.1 % of the squared error: reported as small, still the best
    sc = {"a": _score("a", 0.001, 0.001), "b": _score("b", 0.9, 0.0)}
    best, st = verdict(["a", "b"], ["b", "a"], [], sc, [])
    assert best == "a" and st[0].startswith("the views disagree: view (a) ranks a first, view (b)")
    assert "a is significant but small: it would remove 0.1 % of the squared error" in st[1]
    # confounded with another candidate: both named, none picked; a wrong sign is said
    sc = {"a": _score("a", 0.001, 0.4), "b": _score("b", 0.002, 0.3)}
    best, st = verdict(["a", "b"], ["a"], ["a"], sc, [("a", "b", 0.95)])
    assert best is None and "a and b cannot be separated on these days" in st[-1]
    # refined, a significant candidate still predicted one-step is one whose Gauss-Newton
    # steps lowered nothing: not named; refined (or no refinement asked), it is
    sc = {"a": _score("a", 0.001, 0.3), "b": _score("b", 0.5, 0.1)}
    best, st = verdict(["a", "b"], ["a"], ["a"], sc, [], refined=True)
    assert best is None and st[-1] == ("a: a Gauss-Newton refit with the existing parameters lowers "
                                       "nothing, from the fit or from their priors (one-step "
                                       "prediction 30 %); it is not named as the answer")
    assert verdict(["a", "b"], ["a"], ["a"], sc, [])[0] == "a"
    sc["a"] = replace(sc["a"], predicted_drop_method="gauss_newton_3")
    assert verdict(["a", "b"], ["a"], ["a"], sc, [], refined=True)[0] == "a"
    sc = {"a": _score("a", 0.001, 0.4, beta=-2.0)}
    best, st = verdict(["a"], ["a"], ["a"], sc, [])
    assert best is None and st[-1] == ("a: the predicted parameter -2 has the wrong sign; it is not "
                                       "named as the answer")
