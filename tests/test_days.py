"""One DayProblem (the day as data) and one DayReplay for every family: builders, checks
and the initial-state, output-map, sensor-lag and k-step rules of the replay."""

from __future__ import annotations

from dataclasses import FrozenInstanceError, replace

import numpy as np
import pytest

from thermid.errors import ConfigError
from thermid.ident.cabin import ThermalMassFitter
from thermid.ident.catalyst import CATALYST_EFFECTS, cooldown_replays
from thermid.ident.coolant import COOLANT_EFFECTS, powertrain_replay
from thermid.ident.days import Day, DayProblem, catalyst_cooldowns, coolant_day
from thermid.ident.problem import Replayable
from thermid.testbench.synthetic_days import (
    SYNTH_TRUTH,
    synthetic_cabin_day,
    synthetic_catalyst_day,
    synthetic_coolant_day,
)

TRUTH = {k: np.array([v]) for k, v in SYNTH_TRUTH.items()}


@pytest.fixture(scope="module")
def cabin():
    frame, rep = synthetic_cabin_day("thermal_mass", seed=3)
    fitter = ThermalMassFitter()
    return fitter, fitter.make_problem(frame, rep)


@pytest.fixture(scope="module")
def catalyst():
    return Day("V01/cat", synthetic_catalyst_day(seed=1, ambient_degC=0.0))


def test_day_problem_checks_its_data():
    t = np.arange(5) * 10.0
    u = {"ambient_temp_degC": np.zeros(5)}
    p = DayProblem("V01/d", t, u, np.ones(5), ("cabin_air_temp_degC",))
    assert p.measured.shape == (5, 1) and p.dt_s == 10.0 and p.vehicle == "V01"
    with pytest.raises(FrozenInstanceError):
        p.day_id = "x"
    with pytest.raises(ConfigError, match=r"V01/d: time_s must be a uniform increasing grid"):
        DayProblem("V01/d", np.r_[0.0, 10.0, 25.0, 30.0, 40.0], u, np.ones(5), ("y",))
    with pytest.raises(ConfigError, match=r"V01/d: measured has shape \(5, 1\), expected \(5, 2\)"):
        DayProblem("V01/d", t, u, np.ones(5), ("a", "b"))
    with pytest.raises(ConfigError, match=r"input 'ambient_temp_degC' has non-finite values"):
        DayProblem("V01/d", t, {"ambient_temp_degC": np.r_[0.0, np.nan, 0, 0, 0]}, np.ones(5), ("y",))
    with pytest.raises(ConfigError, match=r"inputs need 'ambient_temp_degC'"):
        DayProblem("V01/d", t, {"vehicle_on": np.ones(5)}, np.ones(5), ("y",))
    # a logged channel that is not a model input may keep its NaN spans
    q = DayProblem("V01/d", t, {**u, "my_flag": np.r_[np.nan, 1, 1, 1, 1]}, np.ones(5), ("y",))
    assert np.isnan(q.inputs["my_flag"][0])


def test_cabin_day_is_data_and_its_replay_follows_the_fit_structure(cabin):
    fitter, p = cabin
    assert isinstance(p, DayProblem) and not isinstance(p, Replayable)
    assert p.time_s[0] == 5.0 and p.dt_s == 10.0  # the centre of the first 10 s window
    assert p.channels is not None and len(p.channels) == p.time_s.size
    assert not set(p.channels.columns) & set(p.inputs) and "cabin_air_temp_degC" not in p.channels
    r = fitter.replay(p)
    assert r.n_sub == 5 and r.model_outputs == {"cabin_air_temp_degC": "cabin_air_temp_degC"}
    assert r.reset_states == {"cabin_air_temp_degC": "cabin_air_temp_degC"}
    # soaked car: T_m0 = T_w0 = T_i0 = the first cabin measurement
    first = p.first_measured("cabin_air_temp_degC")
    init = r.initial_states()
    for s in ("cabin_air_temp_degC", "interior_mass_temp_degC", "walls_temp_degC",
              "cabin_sensor_temp_degC"):
        assert init[s] == pytest.approx(first, abs=1e-12)
    assert r.unmeasured_initial_parameters[:2] == ("T_m0", "T_w0")
    # switching the sensor lag on makes the lagged sensor state the output
    lag = r.with_effects("sensor_lag")
    assert lag.model_outputs == {"cabin_air_temp_degC": "cabin_sensor_temp_degC"}
    assert lag.reset_states == {"cabin_sensor_temp_degC": "cabin_air_temp_degC",
                                "cabin_air_temp_degC": "cabin_air_temp_degC"}
    assert r.model_outputs == {"cabin_air_temp_degC": "cabin_air_temp_degC"}  # unchanged
    free = r.simulate(TRUTH)
    assert not np.allclose(lag.simulate({**TRUTH, "tau_sensor_s": np.array([300.0])}), free)


def test_k_step_rules(cabin):
    fitter, p = cabin
    carried = fitter.replay(p)
    from_free = fitter.replay(p, k_step="free_run")
    free = carried.simulate(TRUTH)
    n = p.time_s.size
    for r in (carried, from_free):
        np.testing.assert_allclose(r.simulate_k_step(TRUTH, n + 3), free, rtol=0, atol=1e-12)
        k1 = r.simulate_k_step(TRUTH, 1)[0, :, 0]
        y = p.measured[:, 0]
        ok = np.isfinite(y)
        np.testing.assert_allclose(k1[ok], y[ok], rtol=0, atol=1e-12)  # reset every sample
    a, b = carried.simulate_k_step(TRUTH, 30), from_free.simulate_k_step(TRUTH, 30)
    np.testing.assert_allclose(a[:, :30], b[:, :30], rtol=0, atol=1e-12)  # first window alike
    assert np.max(np.abs(a - b)) > 1e-6  # later windows start from different T_m, T_w
    with pytest.raises(ConfigError, match="k must be >= 1, got 0"):
        carried.simulate_k_step(TRUTH, 0)
    with pytest.raises(ConfigError, match="k_step must be one of"):
        fitter.replay(p, k_step="chain")


def test_coolant_replay_starts_from_the_samples_before_the_engine():
    day = Day("V01/c", synthetic_coolant_day("cold_mtudc", seed=2, ambient_degC=-7.0, noise_K=0.3))
    p = coolant_day(day)
    r = powertrain_replay(p, COOLANT_EFFECTS)
    eng = p.inputs["engine_on"] > 0.5
    n_pre = int(np.argmax(eng))
    y = p.measured[: max(min(n_pre + 1, 5), 1), 0]
    assert r.initial_guess("T_cool0") == pytest.approx(float(np.median(y[np.isfinite(y)])))
    assert r.initial_guess("T_m0") is None and r.initial_parameters == {"T_cool0": "coolant_temp_degC"}
    # without T_cool0 the day starts at that guess: the same as passing it
    g = np.array([r.initial_guess("T_cool0")])
    np.testing.assert_array_equal(r.simulate({}), r.simulate({"T_cool0": g}))
    assert p.start_hour is None or 0.0 <= p.start_hour < 24.0
    with pytest.raises(ConfigError, match="a powertrain replay has one output"):
        powertrain_replay(replace(p, output_names=("cabin_air_temp_degC",)), COOLANT_EFFECTS)


def test_catalyst_cooldowns_are_segments_with_their_rows(catalyst):
    segs = catalyst_cooldowns(catalyst)
    assert [s.day_id for s in segs] == ["V01/cat#off0"]
    (s,) = segs
    frame = catalyst.frame
    np.testing.assert_array_equal(s.measured[:, 0], frame["catalyst_temp_degC"].to_numpy(float)[s.rows])
    assert s.time_s[0] == 0.0 and len(s.channels) == s.rows.stop - s.rows.start
    assert (s.inputs["engine_on"] == 0).all()
    (r,) = cooldown_replays(catalyst)
    assert r.problem.rows == s.rows and r.effects == CATALYST_EFFECTS and r.sensor_tau_s == 5.0
    # the thermocouple lag: the lagged output trails the brick on a cool-down (reads warmer)
    brick = _with_tau(r, 0.0).simulate({})[0, :, 0]
    read = r.simulate({})[0, :, 0]
    assert read[0] == pytest.approx(brick[0]) and np.all(read[5:60] > brick[5:60])


def _with_tau(r, tau):
    """The replay with another output lag."""
    return powertrain_replay(r.problem, r.effects, sensor_tau_s=tau)
