"""Honest identification: intervals or the reason there are none, bound suggestions,
bounded initial states, naive baselines beside held-out metrics (issue 14, item 6)."""

import json
import math
import warnings

import numpy as np
import pytest

from thermid.errors import BoundWarning, IdentifiabilityWarning
from thermid.ident.baselines import (
    baseline_metrics,
    baseline_text,
    baselines_from_series,
    pooled_baselines,
)
from thermid.ident.cabin import INITIAL_STATE_BAND_K, CabinValidation, ThermalMassFitter
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.problem import linear_rc_parameters
from thermid.ident.results import FitResult
from thermid.ident.validate import leave_one_day_out
from thermid.sim.parameters import Parameter, ParameterSet
from thermid.testbench.synthetic_days import synthetic_linear_rc_day

TRUTH = dict(C_i=4.0e4, C_w=6.0e5, UA_iw=120.0, UA_we=35.0, T_i0=5.0, T_w0=5.0)


def _day(seed):
    return synthetic_linear_rc_day(f"V01/s{seed:02d}", TRUTH, seed=seed)


class Wrapped:
    """A replayable day over another one with a parameter transformation and, optionally, a
    different data-based start of the per-day states."""

    def __init__(self, inner, transform, guess_offset=0.0):
        self.inner, self.transform, self.guess_offset = inner, transform, guess_offset
        self.day_id, self.output_names = inner.day_id, inner.output_names
        self.time_s, self.measured = inner.time_s, inner.measured

    def simulate(self, params):
        return self.inner.simulate(self.transform(dict(params)))

    def simulate_k_step(self, params, k):
        return None

    def initial_guess(self, name):
        g = self.inner.initial_guess(name)
        return None if g is None else g + self.guess_offset


def test_parameter_at_bound_warns_with_suggestion_and_no_stderr():
    ps = linear_rc_parameters().replaced(Parameter("UA_we", 20.0, "W/K", 1.0, 25.0))
    with pytest.warns(BoundWarning, match=r"UA_we = .* upper bound 25; no interval; "
                      r"suggestion: fix it to its prior UA_we = 20 W/K, or add a cold soak"):
        res = GreyBoxFitter(ps).fit([_day(5)])
    p = res["UA_we"]
    assert p.value == pytest.approx(25.0, rel=1e-3)
    assert p.stderr is None and p.ci95 is None  # no fabricated (zero) uncertainty
    info = res.identifiability["UA_we"]
    assert info["status"] == "at_bound" and info["side"] == "upper"
    assert info["bound"] == 25.0 and info["prior"] == 20.0
    assert info["day_kind"].startswith("a cold soak / cool-down day")
    # the others still get intervals (computed with UA_we held at its bound)
    for name in ("C_i", "C_w", "UA_iw"):
        assert res[name].stderr is not None and res[name].stderr > 0
        assert res.identifiability[name]["status"] == "ok"
    rep = res.report()
    assert "(at upper bound 25 W/K)" in rep
    assert "[[No error bars]]" in rep
    assert "UA_we: at bound -- at upper bound 25 W/K; suggestion: fix it to its prior" in rep
    back = FitResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.identifiability == res.identifiability


def test_rank_deficient_product_names_both():
    day = _day(3)
    prod = Wrapped(day, lambda p: {**p, "UA_we": p.pop("UA_a") * p.pop("UA_b")})
    ps = ParameterSet(tuple(p for p in linear_rc_parameters().items_ if p.name != "UA_we")
                      ).merged([Parameter("UA_a", 5.0, "W/K", 0.01, 1e3),
                                Parameter("UA_b", 6.0, "-", 0.01, 1e3)])
    with pytest.warns(IdentifiabilityWarning, match="rank deficient") as rec:
        res = GreyBoxFitter(ps).fit([prod])
    msg = next(str(w.message) for w in rec if "rank deficient" in str(w.message))
    assert "UA_a" in msg and "UA_b" in msg
    for name in ("UA_a", "UA_b"):
        assert res[name].stderr is None and res[name].ci95 is None
        assert res.identifiability[name]["status"] == "not_identifiable"
        assert "UA_a" in res.identifiability[name]["reason"]
        assert "UA_b" in res.identifiability[name]["reason"]
    assert res["UA_a"].value * res["UA_b"].value == pytest.approx(35.0, rel=0.05)
    assert res.identifiability["C_i"]["status"] == "no_interval"
    rep = res.report()
    assert "UA_a: not identifiable -- in the null space of the Jacobian" in rep
    assert "0.00" not in rep.split("[[Variables]]")[1].split("[[")[0].split("+/-")[0]


def test_initial_states_bounded_by_default_free_when_freed():
    # the data-based start is 4 K above the truth (a sensor that is not on the node)
    day = Wrapped(_day(7), lambda p: p, guess_offset=4.0)
    ps = linear_rc_parameters()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        banded = GreyBoxFitter(ps, initial_state_band=3.0).fit([day])
        free = GreyBoxFitter(ps, initial_state_band=None).fit([day])
    guess = day.initial_guess("T_i0")
    t_b = banded[f"T_i0@{day.day_id}"].value
    assert guess - 3.0 - 1e-9 <= t_b <= guess + 3.0 + 1e-9
    assert t_b == pytest.approx(guess - 3.0, abs=1e-3)
    assert banded.identifiability[f"T_i0@{day.day_id}"]["status"] == "at_bound"
    assert "a day that starts from a soaked car" in " ".join(banded.warnings)
    assert free[f"T_i0@{day.day_id}"].value == pytest.approx(TRUTH["T_i0"], abs=0.3)
    # the cabin fitter bounds them by default and frees them on request
    assert INITIAL_STATE_BAND_K == 3.0
    tm = ThermalMassFitter()
    assert tm.initial_state_band_K == 3.0
    assert tm._grey_box(ps).initial_state_band == 3.0
    assert tm.settings()["initial_state_band_K"] == 3.0
    assert ThermalMassFitter(initial_state_band_K=None)._grey_box(ps).initial_state_band is None
    with pytest.raises(ValueError, match="initial_state_band must be > 0 K"):
        GreyBoxFitter(ps, initial_state_band=0.0).fit([day])


def test_baselines_hand_computed():
    y = np.array([20.0, 21.0, 23.0, np.nan, 22.0])
    yh = np.array([20.0, 21.5, 22.5, 22.0, 22.0])
    b = baseline_metrics(y, yh, start=1, setpoint_degC=22.0)
    # scored samples 21, 23, 22; hold-first level 20; set-point 22
    assert b["n"] == 3
    assert b["hold_first_mae"] == pytest.approx(2.0)
    assert b["hold_first_rmse"] == pytest.approx(math.sqrt(14.0 / 3.0))
    assert b["setpoint_mae"] == pytest.approx(2.0 / 3.0)
    assert b["setpoint_rmse"] == pytest.approx(math.sqrt(2.0 / 3.0))
    assert b["model_mae"] == pytest.approx(1.0 / 3.0)
    assert b["skill"] == pytest.approx(2.0)
    assert baseline_text(b) == "model 0.33 degC | hold-first 2 | set-point 0.67 | skill x2.0"
    nb = baseline_metrics(y, yh, start=1)
    assert nb["setpoint_mae"] is None and nb["setpoint_degC"] is None
    assert nb["skill"] == pytest.approx(6.0)
    assert "set-point none" in baseline_text(nb)
    ser = baselines_from_series({"d": {"time_s": np.arange(4.0), "measured": y[1:],
                                       "predicted": yh[1:]}}, "T", {"d": 22.0})
    assert ser["d"]["T"]["hold_first_mae"] == pytest.approx(1.0)  # level 21: |0|,|2|,|1|
    assert ser["d"]["T"]["setpoint_mae"] == pytest.approx(2.0 / 3.0)
    pooled = pooled_baselines({"a": {"T": b}, "b": {"T": nb}}, "T")
    assert pooled["n"] == 6 and pooled["hold_first_mae"] == pytest.approx(2.0)
    assert pooled["setpoint_mae"] == pytest.approx(2.0 / 3.0)  # only the day with one


def test_json_carries_the_new_keys():
    days = [_day(1), _day(2)]
    days[0].setpoint_degC = 22.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vr = leave_one_day_out(GreyBoxFitter(linear_rc_parameters()), days)
    d = json.loads(json.dumps(vr.to_dict()))
    for day in ("V01/s01", "V01/s02"):
        b = d["heldout_baselines"][day]["cabin_air_temp_degC"]
        m = d["heldout_metrics"][day]["cabin_air_temp_degC"]
        assert b["model_mae"] == pytest.approx(m["mae"], rel=1e-12)
        assert b["n"] == m["n"]
        assert b["hold_first_mae"] > 0
    assert d["heldout_baselines"]["V01/s01"]["cabin_air_temp_degC"]["setpoint_degC"] == 22.0
    assert d["heldout_baselines"]["V01/s02"]["cabin_air_temp_degC"]["setpoint_mae"] is None
    assert d["overall_baselines"]["cabin_air_temp_degC"]["n"] == sum(
        d["heldout_metrics"][k]["cabin_air_temp_degC"]["n"] for k in ("V01/s01", "V01/s02"))
    fit = d["fit"]
    assert set(fit["identifiability"]) == set(vr.fit.correlation_names)
    assert fit["metrics"]["heldout_baselines"] == d["heldout_baselines"]
    assert "[[Held-out MAE beside naive baselines]]" in vr.fit.report()
    assert "hold-first" in vr.report()
    back = FitResult.from_dict(fit)
    assert back.heldout_baselines == fit["metrics"]["heldout_baselines"]
    cv = CabinValidation(parameters={}, fit_source="x", days=[], metrics={}, overall={},
                         baselines={"d": {"T": {"n": 1}}}, overall_baselines={"T": {"n": 1}})
    cm = cv.to_dict()["metrics"]
    assert cm["heldout_baselines"] == {"d": {"T": {"n": 1}}}
    assert cm["overall_baselines"] == {"T": {"n": 1}}
