"""Every family's held-out metrics beside the two naive baselines, and the progress the
long fits report: the coolant and catalyst ``validate`` (one ``baselines_from_series``
call each), the per-vehicle JSON and summary lines, and the ``progress(done, total)``
callbacks of :func:`thermid.ident.vehicle_fits.fit_per_vehicle` and the leave-one-day-out
folds."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from thermid.ident.baselines import baseline_metrics, pooled_baselines
from thermid.ident.catalyst import CATALYST_OUTPUT, CatalystFitter
from thermid.ident.coolant import COOLANT_OUTPUT, CoolantFitter
from thermid.ident.days import frame_days
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.validate import leave_one_day_out
from thermid.ident.vehicle_fits import VehicleSplit, fit_per_vehicle, heldout_lines
from thermid.sim.parameters import Parameter, ParameterSet
from thermid.testbench.synthetic_days import synthetic_catalyst_day, synthetic_coolant_day


@pytest.fixture(scope="module")
def coolant_days():
    spec = [("V01/cruise20", "cruise", -4, 20, 1), ("V01/cold_m4", "cold_mtudc", -4, 20, 4),
            ("V01/cold_m7", "cold_mtudc", -7, 20, 6), ("V02/cruise55", "cruise", -4, 55, 2),
            ("V02/cold_m10", "cold_mtudc", -10, 20, 5), ("V02/cold_m2", "cold_mtudc", -2, 20, 7)]
    frames = {d: synthetic_coolant_day(k, seed=s, ambient_degC=a, speed_mph=v, noise_K=0.3)
              for d, k, a, v, s in spec}
    return {d.day_id: d for d in frame_days(frames)}


@pytest.fixture(scope="module")
def coolant_fits(coolant_days):
    groups = [VehicleSplit("V01", ["V01/cruise20", "V01/cold_m4"], ["V01/cold_m7"]),
              VehicleSplit("V02", ["V02/cruise55", "V02/cold_m10"], ["V02/cold_m2"])]
    calls = []
    fits = fit_per_vehicle(CoolantFitter(), coolant_days, groups, model="coolant",
                           reference="Eq. (3.13)", rule="test split", channel=COOLANT_OUTPUT,
                           progress=lambda done, total: calls.append((done, total)))
    return fits, calls


def test_coolant_validate_scores_the_baselines_on_its_heldout_replay(coolant_fits):
    fits, _ = coolant_fits
    res = fits.fitters["V01"].result_
    s = res.heldout_series["V01/cold_m7"]
    b = res.heldout_baselines["V01/cold_m7"][COOLANT_OUTPUT]
    assert b == baseline_metrics(s["measured"], s["predicted"], 0, None)
    assert b["model_mae"] == pytest.approx(res.heldout_metrics["V01/cold_m7"][COOLANT_OUTPUT]["mae"],
                                           rel=1e-12)
    first = s["measured"][np.isfinite(s["measured"])][0]
    assert b["hold_first_mae"] == pytest.approx(np.nanmean(np.abs(s["measured"] - first)), rel=1e-12)
    assert b["setpoint_mae"] is None and b["skill"] > 5.0  # a warming coolant is far from its start
    assert res.to_dict()["metrics"]["heldout_baselines"]["V01/cold_m7"][COOLANT_OUTPUT] == b


def test_per_vehicle_document_pools_and_prints_the_baselines(coolant_fits):
    fits, _ = coolant_fits
    m = fits.document["metrics"]
    assert sorted(m["heldout_baselines"]) == ["V01/cold_m7", "V02/cold_m2"]
    for g, day in (("V01", "V01/cold_m7"), ("V02", "V02/cold_m2")):
        assert m["heldout_baselines_by_vehicle"][g][COOLANT_OUTPUT] == pooled_baselines(
            {day: m["heldout_baselines"][day]}, COOLANT_OUTPUT)
    pooled = m["heldout_baselines_pooled"][COOLANT_OUTPUT]
    assert pooled == pooled_baselines(m["heldout_baselines"], COOLANT_OUTPUT)
    assert pooled["model_mae"] == pytest.approx(m["heldout_pooled"][COOLANT_OUTPUT]["mae"], rel=1e-9)
    lines = heldout_lines(fits.document, COOLANT_OUTPUT)
    hf = m["heldout_baselines_by_vehicle"]["V01"][COOLANT_OUTPUT]["hold_first_mae"]
    i = next(i for i, x in enumerate(lines) if x.startswith("    V01: MAE = "))
    assert lines[i + 1] == (f"        MAE: model {m['heldout_by_vehicle']['V01'][COOLANT_OUTPUT]['mae']:.2f}"
                            f" degC | hold-first {hf:.2g} | set-point none | skill "
                            f"x{m['heldout_baselines_by_vehicle']['V01'][COOLANT_OUTPUT]['skill']:.1f}")
    assert lines[-1].startswith("        MAE: model ") and lines[-2].startswith("    pooled: MAE = ")


def test_fit_per_vehicle_reports_progress(coolant_fits):
    _, calls = coolant_fits
    assert calls == [(0, 2), (1, 2), (2, 2)]


def test_catalyst_validate_scores_the_baselines_of_the_whole_day():
    days = frame_days({f"V01/cat{i}": synthetic_catalyst_day(seed=i, ambient_degC=a, speed_m_s=v,
                                                               rpm=r)
                       for i, (a, v, r) in enumerate([(-10, 5, 1500), (0, 15, 1800), (10, 25, 1300)])})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = CatalystFitter().fit(days[:2]).validate(days[2:]).result_
    s = res.heldout_series["V01/cat2"]
    b = res.heldout_baselines["V01/cat2"]
    assert list(b) == [CATALYST_OUTPUT]  # the heat-up and cool-down parts have no replay of their own
    assert b[CATALYST_OUTPUT] == baseline_metrics(s["measured"], s["predicted"], 0, None)
    assert b[CATALYST_OUTPUT]["model_mae"] == pytest.approx(
        res.heldout_metrics["V01/cat2"][CATALYST_OUTPUT]["mae"], rel=1e-12)
    assert b[CATALYST_OUTPUT]["skill"] > 2.0


class _Const:
    """y = b (shared) on a day of constant measurements (``tests/test_greybox.py``)."""

    def __init__(self, day_id: str, value: float, n: int = 10) -> None:
        self.day_id, self.output_names = day_id, ("y",)
        self.time_s = np.arange(n, dtype=float)
        self.measured = np.full((n, 1), float(value))

    def simulate(self, params):
        b = np.asarray(params["b"])
        return np.broadcast_to(b[:, None, None], (b.size, self.time_s.size, 1)).copy()

    def simulate_k_step(self, params, k):
        return self.simulate(params)


def test_leave_one_day_out_reports_progress():
    days = [_Const(f"V/d{i}", v) for i, v in enumerate((1.0, 2.0, 6.0))]
    calls = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vr = leave_one_day_out(GreyBoxFitter(ParameterSet.of([Parameter("b", 0.0, "-", -100.0, 100.0)])),
                               days, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]  # the all-days fit, then 3 folds
    assert vr.fit["b"].value == pytest.approx(3.0, abs=1e-6)
    assert vr.folds["V/d2"]["b"].value == pytest.approx(1.5, abs=1e-6)
