"""Time alignment (UTC, clock offsets, gap-aware resampling) and the fused day table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _daybuilder import manifest_dict

from thermid.data_schema import FUSED_DAY, TestDayManifest
from thermid.errors import AlignmentError, SchemaError
from thermid.pipelines.align import (
    ClockOffset,
    epoch_to_utc,
    estimate_clock_offset,
    local_to_utc,
    make_grid,
    resample,
)
from thermid.pipelines.fuse import (
    Series,
    cabin_mean_degC,
    fuse_day,
    judge_clock_offset,
    overlap_problem,
    stuck_stretches,
)

T0 = pd.Timestamp("2026-01-15 15:00:00", tz="UTC")


def _t(seconds) -> pd.DatetimeIndex:
    return T0 + pd.to_timedelta(np.asarray(seconds, float), unit="s")


def test_local_to_utc_fixed_offset_and_dst():
    # logger clocks keep the offset they had when set: no jump at the DST change
    local = pd.DatetimeIndex(["2026-03-08 01:30", "2026-03-08 02:30", "2026-03-08 03:30"])
    fixed = local_to_utc(local, "America/Detroit")
    assert (np.diff(fixed.asi8) == 3600 * 10**9).all()
    with pytest.raises(Exception, match="02:30"):  # noqa: B017 - no such local time
        local_to_utc(local, "America/Detroit", follow_dst=True)
    assert local_to_utc(pd.DatetimeIndex(["2026-07-01 12:00"]), "Europe/Berlin")[0] == \
        pd.Timestamp("2026-07-01 10:00", tz="UTC")
    assert epoch_to_utc(np.array([T0.value / 1e9]))[0] == T0


def test_make_grid_on_whole_seconds():
    g = make_grid(T0 + pd.Timedelta("0.3s"), T0 + pd.Timedelta("10.7s"), 1.0)
    assert g[0] == T0 + pd.Timedelta("1s") and g[-1] == T0 + pd.Timedelta("10s")
    assert len(make_grid(T0, T0 + pd.Timedelta("10s"), 0.5)) == 21


def test_resample_never_bridges_long_gaps():
    t = np.r_[np.arange(0, 40), np.arange(80, 100)].astype(float)
    grid = make_grid(_t([0])[0], _t([99])[0])
    y, gaps = resample(_t(t), 2 * t, grid, channel="x", max_gap_s=30)
    assert np.isnan(y[40:80]).all() and np.isfinite(y[:40]).all() and np.isfinite(y[80:]).all()
    np.testing.assert_allclose(y[:40], 2 * np.arange(40))
    (gap,) = gaps
    assert gap.channel == "x" and gap.duration_s == 41.0
    assert gap.start == _t([39])[0].isoformat() and gap.end == _t([80])[0].isoformat()
    # a short hole is interpolated
    y, gaps = resample(_t(t), 2 * t, grid, channel="x", max_gap_s=60)
    assert not gaps and np.isfinite(y).all()


def test_resample_slow_logger_interval_is_not_a_gap_and_previous_kind():
    t = np.arange(0, 601, 60.0)  # a one-minute station
    grid = make_grid(_t([0])[0], _t([600])[0])
    y, gaps = resample(_t(t), t, grid, max_gap_s=30)
    assert not gaps and np.isfinite(y).all()
    y, _ = resample(_t([0, 10]), [0.0, 1.0], make_grid(T0, _t([10])[0]), kind="previous")
    assert y[:10].tolist() == [0.0] * 10 and y[10] == 1.0


@pytest.mark.parametrize("offset", [-41.0, 0.0, 17.0])
def test_clock_offset_estimate_recovers_known_offset(offset):
    rng = np.random.default_rng(1)
    n = 3600
    t = np.arange(n, dtype=float)
    x = np.convolve(np.cumsum(rng.normal(size=n)), np.ones(60) / 60, "same") * 0.2 + 20
    ref = np.round(x * 2) / 2  # CAN quantum 0.5 degC
    tl = t[::10]
    logger = np.round(np.interp(tl, t, x) + 0.7, 1)  # biased sensor, 0.1 degC, 10 s
    est = estimate_clock_offset(_t(tl + offset), logger, _t(t), ref, logger="EL_IP")
    assert est.source == "estimated" and est.peak_corr > 0.5
    assert est.offset_s == pytest.approx(offset, abs=1.5)


def test_clock_offset_without_overlap_is_none():
    est = estimate_clock_offset(_t([0, 10, 20, 30]), [1, 2, 3, 4.0], _t([1000, 1001, 1002,
                                1003]), [1, 2, 3, 4.0])
    assert est.source == "none" and est.offset_s == 0.0


def _manifest(**over) -> TestDayManifest:
    return TestDayManifest.model_validate(manifest_dict("V01", "d1", **over))


def test_fuse_day_builds_every_channel():
    t = np.arange(0, 600, 0.1)
    can = {
        "engine_speed_rpm": Series(_t(t), np.where(t > 300, 1500.0, 0.0), "CAN"),
        "can_cabin_air_temp_degC": Series(_t(t), 10 + t / 60, "CAN"),
        "vent_mode": Series(_t(t), (t > 200).astype(float), "CAN"),
    }
    tl = np.arange(0, 600, 10.0)
    easy = {name: Series(_t(tl), 10 + tl / 60 + k, "EasyLog") for k, name in
            enumerate(["EL_IP", "EL_FH", "EL_RH", "EL_FW", "EL_RS"])}
    m = _manifest(clock_offsets_s={"EL_IP": 0.0, "EL_FH": 0.0, "EL_RH": 0.0, "EL_FW": 0.0,
                                   "EL_RS": 0.0})
    wx = pd.DataFrame({"time_utc": _t(np.arange(60, 601, 60)), "ghi_W_m2": 300.0,
                       "weather_air_temp_degC": -2.0})
    df, rep = fuse_day(m, can=can, easylog=easy, weather=wx, weather_interval_s=60.0)
    assert list(df.columns) == FUSED_DAY.names
    assert (np.diff(df["time_utc"].astype("int64")) == 10**9).all()
    assert df["time_s"].iloc[0] == 0.0
    row = df.set_index("time_s").loc[100.0]
    assert row["cabin_air_temp_degC"] == pytest.approx(10 + 100 / 60 + 2)  # mean of biases
    assert row["engine_on"] == 0.0 and df.set_index("time_s").loc[400.0, "engine_on"] == 1.0
    assert set(df["vent_mode"].dropna().unique()) <= {0.0, 1.0}
    # heater 10:05-10:10 local = 15:05-15:10 UTC, 1000 W
    on = df["test_heater_power_W"] > 0
    assert on.sum() == 300 and df.loc[on, "test_heater_power_W"].eq(1000.0).all()
    assert df.loc[on, "time_utc"].iloc[0] == T0 + pd.Timedelta("5min")
    assert np.isnan(df["ghi_W_m2"].iloc[0])  # first record covers 15:00-15:01 -> centre 15:00:30
    assert rep.clock_offsets["EL_IP"].source == "manifest"
    assert "blower_pct" in rep.missing_channels and df["blower_pct"].isna().all()


def test_fuse_day_rejects_out_of_range_values():
    can = {"coolant_temp_degC": Series(_t(np.arange(100.0)), np.full(100, 400.0), "CAN")}
    with pytest.raises(SchemaError, match=r"coolant_temp_degC.*degC"):
        fuse_day(_manifest(), can=can, where="day d1")


def _wiggly_can(n: int = 1800) -> dict[str, Series]:
    rng = np.random.default_rng(3)
    t = np.arange(n, dtype=float)
    x = 5 + t / 120 + np.convolve(np.cumsum(rng.normal(size=n)), np.ones(60) / 60, "same") * 0.3
    return {"can_cabin_air_temp_degC": Series(_t(t), np.round(x * 2) / 2, "CAN")}, t, x


def test_estimated_offset_reports_its_evidence():
    can, t, x = _wiggly_can()
    tl = t[::10]
    easy = {"EL_IP": Series(_t(tl + 20), np.round(np.interp(tl, t, x) + 0.5, 1), "EasyLog",
                            "easylog/EL_IP.csv")}
    m = _manifest(loggers={"EL_IP": "instrument_panel"})
    _, rep = fuse_day(m, can=can, easylog=easy)
    off = rep.clock_offsets["EL_IP"]
    # (accuracy is tested above; here: the evidence that comes with the estimate)
    assert off.source == "estimated" and off.offset_s == pytest.approx(20, abs=6)
    assert off.estimate_s == off.offset_s and off.refused is None
    assert off.overlap_s == pytest.approx(1770, abs=15) and off.reference_span_s == 1799
    assert off.max_lag_s == pytest.approx(885, abs=10) and off.n_samples > 1500


def test_implausible_offsets_are_refused():
    est = dict(logger="EL_IP", source="estimated", peak_corr=0.9, n_samples=100,
               reference="can", overlap_s=1700.0, logger_span_s=1700.0,
               reference_span_s=1800.0, max_lag_s=850.0)
    assert judge_clock_offset(ClockOffset(offset_s=25.0, **est)) is None
    assert "outside the bound of ±600 s" in judge_clock_offset(ClockOffset(offset_s=700.0,
                                                                           **est))
    assert "outside the bound of ±60 s" in judge_clock_offset(
        ClockOffset(offset_s=61.0, **est), max_clock_offset_s=60.0)
    short = {**est, "overlap_s": 540.0, "logger_span_s": 540.0}
    assert judge_clock_offset(ClockOffset(offset_s=270.0, **short)) == (
        "it comes from a truncated series: the logger overlaps 540 s of the 1800 s CAN span "
        "(30%, under 50%)")
    assert judge_clock_offset(ClockOffset("EL_IP", 0.0, "manifest")) is None


def test_weak_implausible_estimate_is_listed_not_rejected(monkeypatch):
    # a soaked cabin with the HVAC off barely moves: a far estimate from a weak peak is no
    # evidence of a wrong clock, so 0 s is used and the refusal listed (strict mode too)
    import thermid.pipelines.fuse as fuse_mod

    can, t, x = _wiggly_can()
    easy = {"EL_IP": Series(_t(t[::10]), np.round(np.interp(t[::10], t, x), 1), "EasyLog",
                            "easylog/EL_IP.csv")}
    m = _manifest(loggers={"EL_IP": "instrument_panel"})
    base = dict(logger="EL_IP", source="estimated", n_samples=1767, reference="can",
                overlap_s=1777.0, logger_span_s=1777.0, reference_span_s=1799.0,
                max_lag_s=888.0)
    weak = ClockOffset(offset_s=747.1, peak_corr=0.34, estimate_s=747.1, **base)
    monkeypatch.setattr(fuse_mod, "estimate_clock_offset", lambda *a, **k: weak)
    df, rep = fuse_day(m, can=can, easylog=easy)
    off = rep.clock_offsets["EL_IP"]
    assert off.source == "refused" and off.offset_s == 0.0 and "±600 s" in off.refused
    assert rep.skipped[0]["place"] == "clock offset"
    assert "peak correlation 0.34" in rep.skipped[0]["problem"]
    assert rep.skipped[0]["problem"].endswith("0 s used")
    strong = ClockOffset(offset_s=747.1, peak_corr=0.9, estimate_s=747.1, **base)
    monkeypatch.setattr(fuse_mod, "estimate_clock_offset", lambda *a, **k: strong)
    with pytest.raises(AlignmentError, match=r"EL_IP.csv, clock offset: .*outside the bound"):
        fuse_day(m, can=can, easylog=easy)


def test_truncated_logger_offset_refused_strict_and_listed_lenient():
    can, t, x = _wiggly_can()
    tl = t[:600:10]  # the logger died after 10 of 30 minutes
    easy = {"EL_IP": Series(_t(tl), np.round(np.interp(tl, t, x), 1), "EasyLog",
                            "easylog/EL_IP.csv")}
    m = _manifest(loggers={"EL_IP": "instrument_panel"})
    with pytest.raises(AlignmentError, match=r"easylog/EL_IP.csv, clock offset: estimated "
                       r"clock offset .* refused: it comes from a truncated series.*peak "
                       r"correlation .* lags searched"):
        fuse_day(m, can=can, easylog=easy)
    df, rep = fuse_day(m, can=can, easylog=easy, lenient=True)
    off = rep.clock_offsets["EL_IP"]
    assert off.source == "refused" and off.offset_s == 0.0 and "truncated" in off.refused
    assert rep.skipped[0]["file"] == "easylog/EL_IP.csv"
    assert rep.skipped[0]["place"] == "clock offset" and "0 s used" in rep.skipped[0]["problem"]
    np.testing.assert_allclose(df["cabin_ip_temp_degC"].iloc[:590:10],
                               np.round(np.interp(tl[:59], t, x), 1), atol=1e-9)


def test_logger_outside_the_can_span_names_both_spans():
    can, t, x = _wiggly_can(600)
    day_before = T0 - pd.Timedelta("1D")
    msg = overlap_problem(day_before + pd.to_timedelta([0, 300], unit="s"),
                          _t([0])[0], _t([599])[0], "EL_FH")
    assert msg == ("logger 'EL_FH' does not overlap the CAN time span: logger 2026-01-14 "
                   "15:00:00 UTC to 2026-01-14 15:05:00 UTC, CAN 2026-01-15 15:00:00 UTC to "
                   "2026-01-15 15:09:59 UTC; check the logger's date and clock and the "
                   "manifest's timezone")
    assert overlap_problem(_t([500, 900]), _t([0])[0], _t([599])[0], "EL_FH") is None
    easy = {"EL_FH": Series(day_before + pd.to_timedelta(t[::10], unit="s"), x[::10],
                            "EasyLog", "easylog/EL_FH.csv")}
    m = _manifest(loggers={"EL_FH": "front_head"}, clock_offsets_s={"EL_FH": 0.0})
    with pytest.raises(AlignmentError, match=r"^easylog/EL_FH.csv, samples 2026-01-14 15:00:00 "
                       r"UTC to 2026-01-14 15:09:50 UTC: logger 'EL_FH' does not overlap"):
        fuse_day(m, can=can, easylog=easy)
    df, rep = fuse_day(m, can=can, easylog=easy, lenient=True)
    assert df["cabin_front_head_temp_degC"].isna().all() and "cabin_front_head_temp_degC" in rep.missing_channels
    assert rep.skipped == [{"file": "easylog/EL_FH.csv", "place": "whole file",
                            "problem": msg.replace("15:05:00", "15:09:50").replace(
                                "15:09:59 UTC;", "15:09:59 UTC;") + "; logger not fused"}]


def test_stuck_logger_flagged_only_while_the_cabin_moves():
    can, t, x = _wiggly_can()
    tl = t[::10]
    v = np.round(np.interp(tl, t, x), 1)
    v[60:] = v[60]  # dead battery from minute 10 on: the last value repeats
    (i, j, dv), = stuck_stretches(_t(tl), v, can["can_cabin_air_temp_degC"])
    assert (i, j) == (60, len(tl) - 1) and dv > 5
    flat_cabin = Series(_t(t), np.full(len(t), 20.0), "CAN")
    assert stuck_stretches(_t(tl), v, flat_cabin) == []  # a stable soak is not a fault
    assert stuck_stretches(_t(tl), v, None) == []
    easy = {"EL_IP": Series(_t(tl), v, "EasyLog", "easylog/EL_IP.csv")}
    m = _manifest(loggers={"EL_IP": "instrument_panel"}, clock_offsets_s={"EL_IP": 0.0})
    with pytest.raises(AlignmentError, match=r"easylog/EL_IP.csv, samples 61-180, 2026-01-15 "
                       r"15:10:00 UTC to 2026-01-15 15:29:50 UTC: logger 'EL_IP' reads "
                       r"[0-9.]+ degC for 1190 s while the CAN cabin estimate changes by "
                       r"[0-9.]+ degC: a stuck sensor or a dead battery"):
        fuse_day(m, can=can, easylog=easy)
    df, rep = fuse_day(m, can=can, easylog=easy, lenient=True)
    assert df["cabin_ip_temp_degC"].iloc[:591].notna().all() and df["cabin_ip_temp_degC"].iloc[600:].isna().all()
    assert rep.skipped[0]["place"].startswith("samples 61-180")
    assert rep.skipped[0]["problem"].endswith("stretch dropped")


def test_cabin_mean_does_not_step_when_a_position_drops_out():
    """Five positions 2 K apart, one stopping early and one with a gap: the mean follows
    the full set's (a plain mean over those present would step by the missing one's
    offset divided by the remaining count)."""
    t = np.arange(200.0)
    truth = 20.0 + 0.01 * t
    offsets = np.array([-4.0, -2.0, 0.0, 2.0, 4.0])
    stack = truth + offsets[:, None] + 0.05 * np.sin(t / 7.0 + np.arange(5)[:, None])
    stack[4, 150:] = np.nan        # the warmest position stops 50 samples early
    stack[0, 60:80] = np.nan       # the coldest one has a gap
    mean, used = cabin_mean_degC(stack)
    assert used.all()
    full = np.isfinite(stack).all(axis=0)
    np.testing.assert_array_equal(mean[full], np.nansum(stack[:, full], axis=0) / 5)
    assert np.max(np.abs(np.diff(mean))) < 0.05, np.max(np.abs(np.diff(mean)))
    np.testing.assert_allclose(mean, truth, atol=0.06)
    naive = np.nanmean(stack, axis=0)
    assert np.max(np.abs(naive - truth)) > 0.9  # what the plain mean would have done


def test_cabin_mean_leaves_out_a_position_never_logged_with_the_others():
    stack = np.full((3, 10), np.nan)
    stack[0, :6], stack[1, :6] = 20.0, 22.0
    stack[2, 6:] = 30.0             # logged only after the others stopped
    mean, used = cabin_mean_degC(stack)
    assert used.tolist() == [True, True, False]
    np.testing.assert_allclose(mean[:6], 21.0)
    assert np.isnan(mean[6:]).all()
    mean1, used1 = cabin_mean_degC(stack[2:])
    assert used1.tolist() == [True] and np.allclose(mean1[6:], 30.0) and np.isnan(mean1[:6]).all()
    assert np.isnan(cabin_mean_degC(np.full((2, 4), np.nan))[0]).all()


def test_fuse_day_cabin_mean_continuous_when_a_logger_ends_early():
    t = np.arange(0, 600, 0.1)
    can = {"can_cabin_air_temp_degC": Series(_t(t), 10 + t / 60, "CAN")}
    tl = np.arange(0, 600, 10.0)
    easy = {name: Series(_t(tl[: len(tl) - 3 * (k == 4)]), (10 + tl / 60 + 2 * k)[: len(tl) - 3 * (k == 4)],
                         "EasyLog")
            for k, name in enumerate(["EL_IP", "EL_FH", "EL_RH", "EL_FW", "EL_RS"])}
    m = _manifest(clock_offsets_s={n: 0.0 for n in easy})
    df, rep = fuse_day(m, can=can, easylog=easy)
    cab = df.set_index("time_s")["cabin_air_temp_degC"].dropna()
    np.testing.assert_allclose(cab.to_numpy(), 10 + cab.index.to_numpy() / 60 + 4, atol=1e-9)
    assert "offset to the mean" in rep.sources["cabin_air_temp_degC"]
