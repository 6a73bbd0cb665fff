"""GreyBoxFitter, FitResult and leave-one-day-out on the reference LinearRCProblem."""

import math
import time
import warnings

import numpy as np
import pytest

from thermid.errors import BoundWarning, IdentifiabilityWarning
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.problem import LinearRCProblem, linear_rc_parameters
from thermid.ident.results import FitResult
from thermid.ident.validate import leave_one_day_out
from thermid.sim.parameters import Parameter, ParameterSet
from thermid.testbench.synthetic_days import synthetic_linear_rc_day

TRUTH = dict(C_i=4.0e4, C_w=6.0e5, UA_iw=120.0, UA_we=35.0, T_i0=5.0, T_w0=5.0)
SHARED = ("C_i", "C_w", "UA_iw", "UA_we")


def _day(seed, **kw):
    return synthetic_linear_rc_day(f"V01/s{seed:02d}", TRUTH, seed=seed, **kw)


class Wrapped:
    """A replayable day built on another one with a parameter transformation."""

    def __init__(self, inner, transform, measured=None):
        self.inner, self.transform = inner, transform
        self.day_id, self.output_names = inner.day_id, inner.output_names
        self.time_s = inner.time_s
        self.measured = inner.measured if measured is None else measured

    def simulate(self, params):
        return self.inner.simulate(self.transform(dict(params)))

    def simulate_k_step(self, params, k):
        return None


def test_compiled_and_numpy_kernels_agree():
    d = _day(1)
    d2 = LinearRCProblem(d.day_id, d.time_s, d.ambient_temp_degC, d.heater_power_W,
                         d.measured, compiled=False)
    p = {k: np.array([v, 1.1 * v]) for k, v in TRUTH.items()}
    np.testing.assert_allclose(d.simulate(p), d2.simulate(p), rtol=1e-12)
    ks = d.simulate_k_step(p, 6)
    assert ks.shape == (2, d.time_s.size, 1)
    assert ks[0, 0, 0] == d.measured[0, 0]


@pytest.mark.stats
def test_interval_coverage_20_days_ar1_noise():
    """95 % intervals (ESS-corrected) cover the truth in >= 17 of 20 seeded days."""
    fitter = GreyBoxFitter(linear_rc_parameters())
    hits = dict.fromkeys((*SHARED, "T_i0"), 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in range(20):
            day = _day(seed, noise_rho=0.8)
            res = fitter.fit([day])
            assert res.success and res.ci_method == "ess"
            for k in SHARED:
                lo, hi = res[k].ci95
                hits[k] += lo <= TRUTH[k] <= hi
            lo, hi = res[f"T_i0@{day.day_id}"].ci95
            hits["T_i0"] += lo <= TRUTH["T_i0"] <= hi
    assert all(v >= 17 for v in hits.values()), hits


def test_non_identifiable_pair_is_named():
    day = _day(3)
    split = Wrapped(day, lambda p: {**p, "UA_we": p.pop("UA_a") + p.pop("UA_b")})
    ps = linear_rc_parameters()
    ps = ParameterSet(tuple(p for p in ps.items_ if p.name != "UA_we")).merged([
        Parameter("UA_a", 10.0, "W/K", 0.0, 1e3), Parameter("UA_b", 25.0, "W/K", 0.0, 1e3)])
    with pytest.warns(IdentifiabilityWarning) as rec:
        res = GreyBoxFitter(ps).fit([split])
    msgs = [str(w.message) for w in rec]
    assert any("UA_a and UA_b are" in m and "correlated" in m for m in msgs), msgs
    assert any("UA_a and UA_b" in w for w in res.warnings)
    assert "condition number" in " ".join(res.warnings)


def test_no_influence_parameter_gets_no_interval():
    day = _day(4)
    dummy = Wrapped(day, lambda p: {k: v for k, v in p.items() if k != "dummy"})
    ps = linear_rc_parameters().merged([Parameter("dummy", 1.0, "-", 0.0, 5.0)])
    with pytest.warns(IdentifiabilityWarning, match="no interval could be computed"):
        res = GreyBoxFitter(ps).fit([dummy])
    assert res["dummy"].stderr is None and res["dummy"].ci95 is None
    assert res.correlation is None and res.covariance is None
    assert "no interval could be computed" in res.report()
    assert "n/a" in res.report()


def test_bound_warning():
    ps = linear_rc_parameters().replaced(Parameter("UA_iw", 60.0, "W/K", 1.0, 80.0))
    with pytest.warns(BoundWarning, match="UA_iw .* upper bound"):
        res = GreyBoxFitter(ps).fit([_day(5)])
    assert res["UA_iw"].value == pytest.approx(80.0, rel=1e-4)
    assert any("upper bound" in w for w in res.warnings)


def test_json_deterministic_and_round_trip(tmp_path):
    days = [_day(6), _day(7)]
    out = []
    for i in range(2):
        fitter = GreyBoxFitter(linear_rc_parameters(), weights={"cabin_air_temp_degC": 10.0})
        res = fitter.fit(days, model_structure={"nodes": ["air", "wall"], "effects": []},
                         day_hashes={"V01/s06": "abc"})
        out.append(res.to_json(tmp_path / f"fit{i}.json").read_bytes())
    assert out[0] == out[1]
    text = out[0].decode()
    assert '"schema_version": 1' in text and "NaN" not in text
    back = FitResult.from_json(tmp_path / "fit0.json")
    assert back.to_dict() == res.to_dict()
    assert back.days == [{"id": "V01/s06", "hash": "abc"}, {"id": "V01/s07", "hash": None}]
    assert back["T_i0@V01/s07"].value == res["T_i0@V01/s07"].value
    assert back.settings["weights"] == {"cabin_air_temp_degC": 10.0}
    rep = res.report()
    for section in ("[[Fit Statistics]]", "[[Variables]]", "[[Correlations]]", "[[Warnings]]",
                    "CI correction (ess)"):
        assert section in rep
    assert "<table>" in res._repr_html_()


def test_warm_start_from_result():
    days = [_day(8)]
    fitter = GreyBoxFitter(linear_rc_parameters())
    first = fitter.fit(days)
    again = fitter.fit(days, warm_start=first)
    assert again.nfev <= first.nfev
    for k in SHARED:
        assert again[k].value == pytest.approx(first[k].value, rel=1e-4)


def test_robust_loss_with_outliers():
    day = _day(9, noise_rho=0.5)
    m = day.measured.copy()
    m[[100, 250, 400, 401, 600], 0] += 15.0  # logger glitches
    bad = LinearRCProblem(day.day_id, day.time_s, day.ambient_temp_degC, day.heater_power_W, m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lin = GreyBoxFitter(linear_rc_parameters()).fit([bad])
        rob = GreyBoxFitter(linear_rc_parameters(), loss="soft_l1", f_scale=0.2).fit([bad])
    err = {k: abs(rob[k].value / TRUTH[k] - 1) for k in SHARED}
    err_lin = {k: abs(lin[k].value / TRUTH[k] - 1) for k in SHARED}
    assert sum(err.values()) < 0.5 * sum(err_lin.values())
    assert max(err.values()) < 0.06
    assert rob.settings["loss"] == "soft_l1"


def test_block_bootstrap_intervals():
    day = _day(10)
    fitter = GreyBoxFitter(linear_rc_parameters(), ci_method="block_bootstrap", n_bootstrap=25,
                           block_length_s=200.0, random_state=3)
    res = fitter.fit([day])
    assert res.ci_method == "block_bootstrap"
    assert "moving-block bootstrap" in res.ci_note and "block length 20 samples" in res.ci_note
    for k in SHARED:
        lo, hi = res[k].ci95
        assert lo < res[k].value < hi and res[k].stderr > 0
    assert res.correlation is not None
    res2 = GreyBoxFitter(**fitter.get_params()).fit([day])
    assert res2[k].ci95 == res[k].ci95  # seeded


class Const:
    """Model y = b (shared) on a day of constant measurements: LOO by hand."""

    def __init__(self, day_id, value, n=10):
        self.day_id, self.output_names = day_id, ("y",)
        self.time_s = np.arange(n, dtype=float)
        self.measured = np.full((n, 1), float(value))
        self.measured[1::2] += 0.5  # y alternates c, c + 0.5: mean c + 0.25

    def simulate(self, params):
        b = np.asarray(params["b"])
        return np.broadcast_to(b[:, None, None], (b.size, self.time_s.size, 1)).copy()

    def simulate_k_step(self, params, k):
        return self.simulate(params)


def test_leave_one_day_out_hand_checkable():
    vals = [1.0, 2.0, 3.0, 6.0]
    days = [Const(f"V/d{i}", v) for i, v in enumerate(vals)]
    ps = ParameterSet.of([Parameter("b", 0.0, "-", -100.0, 100.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = leave_one_day_out(GreyBoxFitter(ps), days)
    assert v.fit["b"].value == pytest.approx(np.mean(vals) + 0.25, abs=1e-6)
    for i, c in enumerate(vals):
        b_fold = np.mean([x for j, x in enumerate(vals) if j != i]) + 0.25
        assert v.folds[f"V/d{i}"]["b"].value == pytest.approx(b_fold, abs=1e-6)
        m = v.heldout_metrics[f"V/d{i}"]["y"]
        # errors b_fold - c and b_fold - c - 0.5, alternating
        e1, e2 = b_fold - c, b_fold - c - 0.5
        assert m["bias"] == pytest.approx((e1 + e2) / 2, abs=1e-6)
        assert m["rmse"] == pytest.approx(math.sqrt((e1**2 + e2**2) / 2), abs=1e-6)
        assert m["max_abs_error"] == pytest.approx(max(abs(e1), abs(e2)), abs=1e-6)
        assert m["n"] == 10 and v.strategy[f"V/d{i}"] == "initial_guess"
    assert v.overall_metrics["y"]["n"] == 40
    assert v.fit.heldout_metrics == v.heldout_metrics
    assert "[[Held-out metrics]]" in v.fit.report()
    assert v.to_dict()["fit"]["metrics"]["heldout"]["V/d0"]["y"]["n"] == 10


def test_leave_one_day_out_calibrates_per_day_without_hook():
    days = [Wrapped(_day(s), lambda p: p) for s in (11, 12, 13)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = leave_one_day_out(GreyBoxFitter(linear_rc_parameters()), days)
    for d in days:
        assert v.strategy[d.day_id] == "calibrate_first_10pct"
        assert v.eval_start[d.day_id] == 72
        assert v.heldout_metrics[d.day_id]["cabin_air_temp_degC"]["n"] == 720 - 72
        assert v.heldout_metrics[d.day_id]["cabin_air_temp_degC"]["rmse"] < 0.5


def test_engine_overhead_small():
    """2 h at 10 s (one day) and an 8-day LOO: generous ceilings against regressions."""
    fitter = GreyBoxFitter(linear_rc_parameters())
    days = [_day(20 + i) for i in range(8)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitter.fit(days[:1])  # JIT warm-up
        t0 = time.perf_counter()
        fitter.fit(days[:1])
        t_one = time.perf_counter() - t0
        t0 = time.perf_counter()
        leave_one_day_out(fitter, days)
        t_loo = time.perf_counter() - t0
    assert t_one < 1.0 and t_loo < 10.0, (t_one, t_loo)


def test_leave_one_day_out_parallel_matches_serial():
    days = [Const(f"V/d{i}", v) for i, v in enumerate([1.0, 2.0, 4.0])]
    ps = ParameterSet.of([Parameter("b", 0.0, "-", -100.0, 100.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        serial = leave_one_day_out(GreyBoxFitter(ps), days)
        par = leave_one_day_out(GreyBoxFitter(ps), days, n_jobs=2)
    assert par.heldout_metrics == serial.heldout_metrics
    assert par.overall_metrics == serial.overall_metrics
