"""Drive cycles: EPA schedules, the MTUDC-like cycle, measured traces, repetition."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from thermid.errors import ConfigError, DataQualityWarning, ReaderError
from thermid.sim.cycles import (
    CYCLE_NAMES,
    MPH_TO_M_S,
    DriveCycle,
    load_cycle,
    load_speed_trace,
    mtudc_cycle,
    repeat_to_duration,
)

MILE_M = 1609.344
REALDATA = Path(
    os.environ.get("THERMID_REALDATA", Path(__file__).resolve().parents[2] / "shared" / "realdata")
)
ANL_DYNO = REALDATA / "anl_dyno" / "61811011 Test Data.txt"
TSDC_TRIP = REALDATA / "anl_dyno" / "TSDC_tripno_42648_cycle.csv"


# ---- EPA schedules ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "duration_s", "distance_mi", "max_mph"),
    [("udds", 1369, 7.45, 56.7), ("hwfet", 765, 10.26, 59.9), ("us06", 600, 8.01, 80.3)],
)
def test_epa_cycle_published_figures(name, duration_s, distance_mi, max_mph):
    c = load_cycle(name)
    assert c.name == name
    assert c.duration_s == duration_s
    assert c.time_s.size == duration_s + 1
    np.testing.assert_array_equal(c.time_s, np.arange(duration_s + 1.0))
    assert c.distance_m / MILE_M == pytest.approx(distance_mi, rel=0.01)
    assert c.distance_m / MILE_M == pytest.approx(distance_mi, abs=0.006)  # to the EPA digits
    assert c.max_speed_m_s / MPH_TO_M_S == pytest.approx(max_mph, abs=0.01)
    assert c.speed_m_s[0] == 0.0 and c.speed_m_s[-1] == 0.0


def test_epa_cycles_sit_on_the_tenth_mph_grid():
    for name in ("udds", "hwfet", "us06"):
        tenths = load_cycle(name).speed_m_s / (0.1 * MPH_TO_M_S)
        np.testing.assert_allclose(tenths, np.round(tenths), atol=1e-6)


def test_epa_distances_to_the_metre():
    # 1 Hz sums of the official schedules (cross-checked against independent copies)
    assert load_cycle("udds").distance_m == pytest.approx(11990.24, abs=0.05)
    assert load_cycle("hwfet").distance_m == pytest.approx(16506.55, abs=0.05)
    assert load_cycle("us06").distance_m == pytest.approx(12887.58, abs=0.05)


def test_udds_spot_values_mph():
    v = load_cycle("udds").speed_m_s / MPH_TO_M_S
    assert v[20] == pytest.approx(0.0)
    assert v[21] == pytest.approx(3.0)
    assert v[240] == pytest.approx(56.7)
    assert v[1218] == pytest.approx(21.5)
    assert v[1351] == pytest.approx(22.4)


def test_load_cycle_unknown_name_lists_choices():
    with pytest.raises(ConfigError, match="udds"):
        load_cycle("nedc")
    assert load_cycle(" UDDS ").name == "udds"
    assert set(CYCLE_NAMES) == {"udds", "hwfet", "us06", "mtudc"}


# ---- DriveCycle ---------------------------------------------------------------------------
def test_drivecycle_is_read_only_and_validated():
    c = DriveCycle("x", [0, 1, 2], [0, 1, 0])
    with pytest.raises(ValueError):
        c.speed_m_s[1] = 3.0
    with pytest.raises(ConfigError):
        DriveCycle("x", [0, 1, 1], [0, 1, 0])
    with pytest.raises(ConfigError):
        DriveCycle("x", [0, 1, 2], [0, -1, 0])
    with pytest.raises(ConfigError):
        DriveCycle("x", [0, 1], [0, 1, 2])


def test_accel_is_centered_difference():
    c = load_cycle("udds")
    a = c.accel_m_s2
    v = c.speed_m_s
    np.testing.assert_allclose(a[1:-1], (v[2:] - v[:-2]) / 2.0)
    assert a.shape == v.shape


def test_summary_numbers_and_resample():
    c = DriveCycle("tri", [0, 10, 20], [0, 10, 0])
    assert c.distance_m == pytest.approx(100.0)
    assert c.mean_speed_m_s == pytest.approx(5.0)
    assert c.max_speed_m_s == 10.0
    r = c.resample(0.5)
    assert r.time_s.size == 41 and r.time_s[-1] == 20.0
    assert r.distance_m == pytest.approx(100.0)
    u = load_cycle("udds").resample(0.1)
    assert u.distance_m == pytest.approx(load_cycle("udds").distance_m, rel=1e-9)
    with pytest.raises(ConfigError):
        c.resample(0.0)


def test_stop_intervals():
    c = DriveCycle("s", np.arange(8.0), [0, 0, 3, 4, 0, 0, 2, 0])
    np.testing.assert_array_equal(c.stop_intervals(), [[0, 1], [4, 5], [7, 7]])


# ---- MTUDC ---------------------------------------------------------------------------------
def test_mtudc_properties():
    c = load_cycle("mtudc")
    v, a = c.speed_m_s, c.accel_m_s2
    assert c.duration_s == 2700.0 and c.time_s.size == 2701
    assert v[0] == 0.0 and v[-1] == 0.0  # starts and ends at rest
    assert a.max() >= 2.5  # hard acceleration
    assert a.min() <= -2.5  # hard braking
    assert 30e3 <= c.distance_m <= 35e3
    stops = c.stop_intervals()
    assert len(stops) >= 10  # city stop-and-go
    # highway cruise: at least 5 min above 60 mph, top near 65 mph
    assert np.sum(v >= 60 * MPH_TO_M_S) >= 300
    assert 60 * MPH_TO_M_S <= c.max_speed_m_s <= 66 * MPH_TO_M_S
    # smooth: jerk-limited ramps keep 1 Hz acceleration steps small
    assert np.abs(np.diff(a)).max() < 4.0


def test_mtudc_deterministic_and_seeded_variants():
    a, b = mtudc_cycle(), mtudc_cycle()
    np.testing.assert_array_equal(a.speed_m_s, b.speed_m_s)
    s1, s1b, s2 = mtudc_cycle(1), mtudc_cycle(1), mtudc_cycle(2)
    np.testing.assert_array_equal(s1.speed_m_s, s1b.speed_m_s)
    assert not np.array_equal(s1.speed_m_s, s2.speed_m_s)
    for seed in range(6):
        c = mtudc_cycle(seed)
        assert c.duration_s == 2700.0
        assert c.speed_m_s[-1] == 0.0
        assert c.accel_m_s2.max() >= 2.5
        assert 28e3 <= c.distance_m <= 38e3


# ---- repetition ---------------------------------------------------------------------------
def test_repeat_to_duration():
    u = load_cycle("udds")
    r = repeat_to_duration(u, 3000.0)
    assert r.duration_s == 3000.0
    np.testing.assert_array_equal(r.time_s, np.arange(3001.0))
    np.testing.assert_array_equal(r.speed_m_s[:1370], u.speed_m_s)
    np.testing.assert_array_equal(r.speed_m_s[1370:2740], u.speed_m_s)
    short = repeat_to_duration(u, 100.5)
    assert short.time_s[-1] == 100.5
    assert short.speed_m_s[-1] == pytest.approx(np.interp(100.5, u.time_s, u.speed_m_s))
    with pytest.raises(ConfigError, match="jump"):
        repeat_to_duration(DriveCycle("ramp", [0, 1, 2], [0, 1, 2]), 10.0)
    with pytest.raises(ConfigError):
        repeat_to_duration(u, -1.0)


# ---- measured traces -----------------------------------------------------------------------
def _need(path: Path) -> None:
    if not path.is_file():
        pytest.skip(f"real data file {path} not available (shared/realdata is outside the repo)")


def test_load_anl_dyno_trace():
    _need(ANL_DYNO)
    c = load_speed_trace(ANL_DYNO)
    assert c.name == "61811011 Test Data"
    assert c.time_s[0] == 0.0 and np.all(np.diff(c.time_s) == 1.0)
    assert c.duration_s == pytest.approx(3377.0)
    assert 20e3 < c.distance_m < 30e3  # ~24 km
    assert 20.0 < c.max_speed_m_s < 30.0  # ~56.6 mph
    assert c.speed_m_s.min() >= 0.0
    # 20 s idle at the start, then the first launch
    assert c.speed_m_s[:20].max() < 0.01
    assert c.speed_m_s[21] == pytest.approx(5.181 * MPH_TO_M_S, rel=1e-6)


def test_load_tsdc_gps_trace():
    _need(TSDC_TRIP)
    c = load_speed_trace(TSDC_TRIP)
    assert c.duration_s == pytest.approx(300.0)
    assert 2e3 < c.distance_m < 5e3
    assert 10.0 < c.max_speed_m_s < 30.0
    assert c.speed_m_s[1] == pytest.approx(0.6515381083168895)  # column mps is m/s


def test_load_speed_trace_quirks_and_errors(tmp_path):
    # tab-separated, repeated header row, km/h, half-second samples, duplicated column names
    p = tmp_path / "trip.txt"
    p.write_text(
        "Time[s]\tVeh_Spd[km/h]\tVeh_Spd[km/h]\n0\t0\t0\n0.5\t1.8\t1.8\n"
        "Time[s]\tVeh_Spd[km/h]\tVeh_Spd[km/h]\n1\t3.6\t3.6\n1.5\t5.4\t5.4\n2\t7.2\t7.2\n"
    )
    c = load_speed_trace(p)
    np.testing.assert_allclose(c.time_s, [0, 1, 2])
    np.testing.assert_allclose(c.speed_m_s, [0, 1, 2])

    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_mph\n0,0\n1,abc\n")
    with pytest.raises(ReaderError, match=r"line 3.*speed_mph"):
        load_speed_trace(bad)

    back = tmp_path / "back.csv"
    back.write_text("time_s,mps\n0,0\n2,1\n1,2\n")
    with pytest.raises(ReaderError, match="backwards"):
        load_speed_trace(back)

    nounit = tmp_path / "nounit.csv"
    nounit.write_text("time,speed\n0,0\n1,1\n")
    with pytest.raises(ReaderError, match="speed_unit"):
        load_speed_trace(nounit)
    assert load_speed_trace(nounit, speed_unit="mph").speed_m_s[1] == pytest.approx(MPH_TO_M_S)

    two = tmp_path / "two.csv"
    two.write_text("time_s,Dyno_Spd_Front[mph],Dyno_Spd_Rear[mph]\n0,0,0\n1,1,1\n")
    with pytest.raises(ReaderError, match="speed_col"):
        load_speed_trace(two)
    c2 = load_speed_trace(two, speed_col="Dyno_Spd_Rear[mph]")
    assert c2.speed_m_s[1] == pytest.approx(MPH_TO_M_S)

    with pytest.raises(ReaderError, match="not found"):
        load_speed_trace(tmp_path / "missing.csv")

    gap = tmp_path / "gap.csv"
    gap.write_text("time_s,mps\n0,0\n1,1\n1,1\n10,1\n")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        g = load_speed_trace(gap)
    assert {type(x.message) for x in w} == {DataQualityWarning}
    assert len(w) == 2
    assert g.duration_s == 10.0
