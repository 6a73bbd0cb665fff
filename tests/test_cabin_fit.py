"""Cabin identification (§4.1, Table 4.1; validation Fig. 4.4, 4.5): coverage of the
95 % intervals, flagging of non-identifiable parameters, held-out accuracy,
determinism, k-step prediction and the ``thermid fit cabin`` / ``validate`` CLI."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from thermid.errors import IdentifiabilityWarning
from thermid.ident.cabin import (
    THERMAL_MASS_FREE,
    THERMAL_MASS_FREE_ALL,
    ThermalMassFitter,
    validate_cabin,
)
from thermid.ident.days import DayProblem
from thermid.ident.problem import Replayable, ar1_noise
from thermid.ident.replay import DayReplay
from thermid.testbench.synthetic_days import SYNTH_TRUTH, synthetic_cabin_day

TRUTH = {k: np.array([v]) for k, v in SYNTH_TRUTH.items()}


def _structural_day(seed: int) -> DayProblem:
    """Characterisation day whose truth IS the fitted model at 10 s + AR(1) noise."""
    frame, rep = synthetic_cabin_day("thermal_mass", seed=seed, noise_std_K=1e-6)
    fitter = ThermalMassFitter()
    base = fitter.make_problem(frame, rep)
    y = fitter.replay(base).simulate(TRUTH)[0, :, 0]
    y = y + ar1_noise(y.size, 0.05, 0.6, np.random.default_rng(1000 + seed))
    return replace(base, measured=y, data_hash=f"seed{seed}")


def test_cabin_replay_is_replayable():
    frame, rep = synthetic_cabin_day("thermal_mass", seed=0)
    fitter = ThermalMassFitter()
    d = fitter.make_problem(frame, rep)
    assert isinstance(d, DayProblem) and not isinstance(d, Replayable)
    p = fitter.replay(d)
    assert isinstance(p, DayReplay) and isinstance(p, Replayable)
    assert p.day_id == f"V01/{rep['test_day']}"
    assert p.measured.shape == (p.time_s.size, 1)
    assert np.allclose(np.diff(p.time_s), 10.0)
    # batched simulate: B parameter sets in one call
    out = p.simulate({"C_i": np.array([3e4, 4e4, 5e4])})
    assert out.shape == (3, p.time_s.size, 1)
    assert not np.allclose(out[0], out[2])
    # k-step with k >= T is the free run; k = 1 follows the measurement closely
    free = p.simulate(TRUTH)
    assert np.allclose(p.simulate_k_step(TRUTH, p.time_s.size + 5), free)
    k1 = p.simulate_k_step(TRUTH, 1)
    assert np.nanmax(np.abs(k1 - p.measured[None])) < np.nanmax(np.abs(free - p.measured[None]))


@pytest.mark.stats
def test_intervals_cover_truth_and_flags_non_identifiable():
    cover = {k: 0 for k in THERMAL_MASS_FREE}
    days = [_structural_day(s) for s in range(20)]
    for prob in days:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = ThermalMassFitter().fit([prob]).result_
        for k in THERMAL_MASS_FREE:
            lo, hi = res[k].ci95
            cover[k] += int(lo <= SYNTH_TRUTH[k] <= hi)
    assert all(c >= 17 for c in cover.values()), cover
    # all six capacities/conductances free: the engine flags the non-identifiable ones
    with pytest.warns(IdentifiabilityWarning):
        res = ThermalMassFitter(free=THERMAL_MASS_FREE_ALL, max_nfev=60).fit(days[:1]).result_
    text = " ".join(res.warnings)
    for name in ("UA_im", "UA_iw", "C_w"):
        assert name in text
    assert res["C_i"].stderr / res["C_i"].value < 0.05  # the air capacity stays sharp


def test_heldout_mae_cold_drive_and_soak():
    frame, rep = synthetic_cabin_day("thermal_mass", seed=5)
    fitter = ThermalMassFitter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fitter.fit([fitter.make_problem(frame, rep)]).result_
    held = []
    for sc in ("cold_drive", "cool_down", "solar_soak"):
        f2, r2 = synthetic_cabin_day(sc, seed=7)
        held.append(fitter.make_problem(f2, r2, sky_temp="cloud"))  # the sky the GHI implies
    val = validate_cabin(None, fit, problems=held)
    for day, m in val.metrics.items():
        assert m["cabin_air_temp_degC"]["mae"] <= 0.6, (day, m)
    assert val.overall["cabin_air_temp_degC"]["n"] > 0


def test_fit_is_deterministic(tmp_path):
    frame, rep = synthetic_cabin_day("thermal_mass", seed=3)
    paths = []
    for i in range(2):
        fitter = ThermalMassFitter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fitter.fit([fitter.make_problem(frame.copy(), dict(rep))]).result_
        paths.append(res.to_json(tmp_path / f"fit{i}.json"))
    assert paths[0].read_bytes() == paths[1].read_bytes()


def _fused(frame: pd.DataFrame) -> pd.DataFrame:
    """Pad a synthetic frame to the fused-day schema (missing channels NaN)."""
    from thermid.data_schema.arrow import arrow_schema

    schema = arrow_schema("fused_day")
    out = pd.DataFrame(index=frame.index)
    for f in schema:
        if f.name in frame.columns:
            out[f.name] = frame[f.name]
        elif f.name == "time_utc":
            out[f.name] = frame["time_utc"]
        else:
            out[f.name] = pd.Series(np.nan, index=frame.index).astype(
                f.type.to_pandas_dtype() if not str(f.type).startswith("timestamp") else "float64")
    out["time_utc"] = pd.to_datetime(out["time_utc"], utc=True).astype("datetime64[ns, UTC]")
    return out


@pytest.fixture()
def tmp_lake(tmp_path):
    from thermid.pipelines.lake import write_day

    lake = tmp_path / "lake"
    for sc, seed in (("thermal_mass", 1), ("thermal_mass", 2), ("cold_drive", 4)):
        frame, rep = synthetic_cabin_day(sc, seed=seed)
        rep = {k: v for k, v in rep.items() if k != "truth"}
        rep["raw_sha256"] = f"sha-{sc}-{seed}"
        write_day(lake, rep["vehicle_id"], rep["test_day"], fused=_fused(frame), report=rep)
    return lake


def test_cli_fit_cabin_and_validate(tmp_lake, tmp_path):
    from typer.testing import CliRunner

    from thermid.cli import app

    out = tmp_path / "results" / "fits" / "cabin.json"
    r = CliRunner().invoke(app, ["fit", "cabin", "--lake", str(tmp_lake), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "[[Variables]]" in r.output and "C_i" in r.output
    assert "[[Held-out metrics]]" in r.output  # two characterisation days: leave-one-out
    d = json.loads(out.read_text())
    assert d["kind"] == "thermid.fit_result"
    assert len(d["days"]) == 2 and all(day["hash"].startswith("sha-") for day in d["days"])
    assert d["metrics"]["heldout"]
    vout = tmp_path / "results" / "validation" / "cabin.json"
    r = CliRunner().invoke(app, ["validate", "--lake", str(tmp_lake), "--fit", str(out),
                                 "--out", str(vout)])
    assert r.exit_code == 0, r.output
    v = json.loads(vout.read_text())
    assert v["kind"] == "thermid.cabin_validation"
    (day,) = v["metrics"]["heldout"]
    assert "cold_drive" in day
    assert v["metrics"]["heldout"][day]["cabin_air_temp_degC"]["mae"] <= 0.6


def test_cli_fit_cabin_without_days_fails_cleanly(tmp_path):
    from typer.testing import CliRunner

    from thermid.cli import app

    (tmp_path / "lake" / "fused").mkdir(parents=True)
    r = CliRunner().invoke(app, ["fit", "cabin", "--lake", str(tmp_path / "lake"),
                                 "--out", str(tmp_path / "x.json")])
    assert r.exit_code == 1
    assert not (tmp_path / "x.json").exists()


