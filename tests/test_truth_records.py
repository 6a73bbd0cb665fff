"""Chapter 5 delivers on a truth vehicle only for days the testbench wrote: the truth
records are found through the lake's day reports (:mod:`thermid.testbench.truth_records`),
and a lake of real days gets its promises and their bands alone, never a made-up car's
delivery."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from test_chapter5 import _write_fits
from typer.testing import CliRunner

from thermid.cli import app
from thermid.errors import ConfigError
from thermid.reports import chapter5 as rc5
from thermid.reports.inputs import ReportInputs
from thermid.testbench.truth import FleetVehicle
from thermid.testbench.truth_layout import truth_path
from thermid.testbench.truth_records import lake_truth_records, lake_truth_vehicle


def _lake(root, days: dict[str, dict | None]):
    """A lake of committed days ``"<vehicle>/<test_day>" -> truth record or None`` (a real
    day), each with its day report pointing at ``root/raw/<vehicle>/<test_day>``."""
    lake, raw = root / "lake", root / "raw"
    for key, rec in days.items():
        v, d = key.split("/")
        part = lake / "fused" / f"vehicle={v}" / f"test_day={d}"
        part.mkdir(parents=True)
        pd.DataFrame({"time_s": np.arange(3.0)}).to_parquet(part / "part-0.parquet")
        (lake / "days" / v).mkdir(parents=True, exist_ok=True)
        (raw / v / d).mkdir(parents=True)  # the raw day folder the ingest read
        (lake / "days" / v / f"{d}.json").write_text(json.dumps({"day_dir": str(raw / v / d), "manifest": {}}))
        if rec is not None:
            p = truth_path(raw, v, d)
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps(rec))
    return lake


def _rec(vehicle="V07", seed=3, effects=("occupants",), **extra):
    return {"vehicle": {"vehicle_id": vehicle, "fleet_seed": seed}, "hidden_effects": list(effects), **extra}


def test_truth_vehicle_from_the_lake_records(tmp_path):
    lake = _lake(tmp_path, {"V07/d1": _rec(), "V07/d2": _rec(), "V07/d3": _rec(effects=()),
                            "V08/d1": None, "E01/d1": {**_rec("E01", 0), "vehicle_model": "bev_compact"}})
    assert [r.day_id for r in lake_truth_records(lake, "V07")] == ["V07/d1", "V07/d2", "V07/d3"]
    tv, why = lake_truth_vehicle(lake, "V07")
    assert why == "" and (tv.vehicle_id, tv.fleet_seed, tv.hidden_effects) == ("V07", 3, ("occupants",))
    assert (tv.n_records, tv.n_other_effects, tv.rich_days) == (3, 1, 0)
    assert "1 of its days had other hidden effects" in tv.describe()
    # the model is that fleet vehicle's, with its hidden effects, not fleet seed 0's
    m = tv.model()
    assert m.parameters["C_i"].value == pytest.approx(FleetVehicle("V07", 3).parameters()["C_i"], rel=1e-12)
    assert m.parameters["C_i"].value != pytest.approx(FleetVehicle("V07", 0).parameters()["C_i"], rel=1e-6)
    assert "occupants" in m.effects
    tv, why = lake_truth_vehicle(lake, "V08")
    assert tv is None and "no testbench truth records for V08's days" in why and "(real data)" in why
    tv, why = lake_truth_vehicle(lake, "E01")
    assert tv is None and "another testbench car than the Volt fleet" in why
    assert lake_truth_vehicle(tmp_path / "absent", "V07")[0] is None


def test_records_found_after_the_project_moved(tmp_path, monkeypatch):
    """The day reports keep the raw folder's absolute path as it was at ingest; after the
    project moved, the same folder is found under the working directory."""
    old = tmp_path / "old" / "proj"
    lake = _lake(old / "data", {"V07/d1": _rec(), "V07/d2": _rec()})
    new = tmp_path / "new" / "proj"
    shutil.copytree(old, new)
    shutil.rmtree(old)
    monkeypatch.chdir(new)
    tv, why = lake_truth_vehicle(new / "data" / "lake", "V07")
    assert why == "" and tv.n_records == 2 and tv.folder == "data/raw/_truth/V07"
    # moved somewhere the raw folder cannot be found from: said so, not "real data" alone
    monkeypatch.chdir(tmp_path)
    tv, why = lake_truth_vehicle(new / "data" / "lake", "V07")
    assert tv is None and "their day reports name raw folders that are gone" in why, why
    assert f"{old / 'data' / 'raw' / 'V07' / 'd1'} and 1 more" in why
    del lake


def test_one_id_two_cars_and_a_broken_record_are_refused(tmp_path):
    lake = _lake(tmp_path, {"V07/d1": _rec(seed=1), "V07/d2": _rec(seed=2)})
    with pytest.raises(ConfigError, match=r"V07: its days' truth records name different fleet vehicles"):
        lake_truth_vehicle(lake, "V07")
    bad = _lake(tmp_path / "b", {"V07/d1": _rec()})
    truth_path(tmp_path / "b" / "raw", "V07", "d1").write_text('{"vehicle": ')
    with pytest.raises(ConfigError, match=r"_truth/V07/d1.json: line 1: testbench truth record is not valid JSON"):
        lake_truth_records(bad, "V07")


def _optimize(tmp_path, fits, lake, *extra):
    out = tmp_path / f"opt{len(list(tmp_path.glob('opt*.json')))}.json"
    r = CliRunner().invoke(app, ["optimize", "--fits", str(fits), "--lake", str(lake), "--grid-n", "3",
                                 "--promise-draws", "4", "--duration-s", "900", *extra, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return " ".join(r.output.split()), json.loads(out.read_text())


def test_optimize_delivers_on_the_recorded_vehicle_and_promises_alone_on_real_days(tmp_path):
    fits = _write_fits(tmp_path / "fits")
    cool = json.loads((fits / "coolant.json").read_text())
    cool["vehicles"]["V07"]["covariance"] = {"names": ["C_cool", "alpha_fuel"], "matrix": [[1e8, 0.0], [0.0, 1e-4]]}
    (fits / "coolant.json").write_text(json.dumps(cool))
    tb = _lake(tmp_path / "tb", {"V07/d1": _rec()})
    real = _lake(tmp_path / "real", {"V07/d1": None})

    text, doc = _optimize(tmp_path, fits, tb)
    assert "V07: truth vehicle = testbench vehicle V07 (fleet seed 3; hidden effects occupants), from 1 truth records" in text
    rows = doc["promised_vs_delivered"]
    assert len(rows) == 3 and all(isinstance(r["delivered_saving_percent"], float) for r in rows)
    assert doc["vehicles"][0]["truth_source"].startswith("testbench vehicle V07 (fleet seed 3")

    # the same fits on real days: each promise and its band, nothing delivered, nothing flagged
    text, doc = _optimize(tmp_path, fits, real)
    assert "V07: truth vehicle = none: no testbench truth records for V07's days" in text
    rows = doc["promised_vs_delivered"]
    assert [r["case"] for r in rows] == ["§5.1.1 integrated", "§5.2.1 integrated", "§5.2.1 Case B coordinated"]
    for r in rows:
        assert r["delivered_saving_percent"] is None and r["gap_pp"] is None and r["flagged"] is False
        assert r["within_fit_uncertainty"] is None and r["truth_baseline"] is None
        lo, hi = r["promised_band_percent"]
        assert lo <= hi and r["promise_n_draws"] == 4
    assert text.count("not delivered: no truth vehicle (real data)") == 3
    sec = rc5.section(ReportInputs(results=tmp_path, lake=real, extra={rc5.OPTIMIZE_JSON: doc}))
    assert all(p["delivered"] == "n/a" and not p["replayed"] and p["verdict"].startswith(
        "not replayed: no truth vehicle for real data; the promise's 95 % band") for p in sec["promise"])
    assert sec["truth_sources"][0]["source"].startswith("none: no testbench truth records")

    # --truth on real days: the demo fleet's vehicle of that id, said so; --no-truth: none
    text, doc = _optimize(tmp_path, fits, real, "--truth", "--fleet-seed", "5")
    assert "V07: truth vehicle = the demo fleet's testbench vehicle V07 (fleet seed 5" in text
    assert all(isinstance(r["delivered_saving_percent"], float) for r in doc["promised_vs_delivered"])
    text, doc = _optimize(tmp_path, fits, tb, "--no-truth")
    assert "truth vehicle =" not in text and all(r["delivered_saving_percent"] is None
                                             for r in doc["promised_vs_delivered"])
