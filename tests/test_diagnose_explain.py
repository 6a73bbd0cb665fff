"""``thermid diagnose`` explains the unknown heat flow by the logged channels: a rich-truth
testbench lake whose hidden rear-window defrost grid (on with ``vent_mode``) is outside
the candidate library."""

import hashlib
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.diagnose.explain_fit import MAX_POINTS_PER_DAY, joint_verdict
from thermid.ident.diagnose.rank import Diagnosis
from thermid.pipelines.ingest import ingest_all
from thermid.sim.effects import load_effect_file
from thermid.testbench.fleet import make_day


@pytest.fixture(scope="module")
def defrost(tmp_path_factory):
    root = tmp_path_factory.mktemp("dgexplain")
    days = [make_day(root / "raw", "cold_mtudc", ("defrost_grid",), seed=s, date=f"2026-01-1{s}",
                     truth="rich", ambient_degC=amb) for s, amb in ((1, -10.0), (2, -4.0))]
    ingest_all(days, root / "lake")
    fit = root / "cabin.json"
    ids = ",".join(f"V01/{d.name}" for d in days)
    r = CliRunner().invoke(app, ["fit", "cabin", "--lake", str(root / "lake"), "--days", ids,
                                 "--out", str(fit), "--no-validate"])
    assert r.exit_code == 0, r.output
    out = root / "out" / "diagnosis.json"
    eff = root / "out" / "defrost_effect.py"
    r = CliRunner().invoke(app, ["diagnose", "--lake", str(root / "lake"), "--fit", str(fit),
                                 "--out", str(out), "--effect-out", str(eff)])
    assert r.exit_code == 0, (r.output, r.exception)
    return json.loads(out.read_text()), eff, r.output, root


def test_verdict_names_vent_mode_first(defrost):
    doc, _eff, output, _root = defrost
    v = doc["verdict"]
    assert v["source"] == "data" and v["answer"] == "flag:vent_mode"
    assert v["ranked"][0]["name"] == "flag:vent_mode" and v["ranked"][0]["eligible"]
    assert v["form"] == "q = k [vent_mode on]"
    assert 0.1 < v["predicted_drop"] < 1.0
    # no library candidate is the answer, and none with the wrong sign is eligible
    assert not any(e["eligible"] for e in v["ranked"] if e["source"] == "library")
    assert all(e["sign_ok"] for e in v["ranked"] if e["eligible"])
    ex = doc["explanation"]
    assert ex["answer"]["channel"] == "vent_mode" and ex["answer"]["kind"] == "flag"
    # the grid's 400 W, 60 % of it into the rear air less what the glass keeps
    assert 0.3 * 400.0 < ex["answer"]["k"] < 400.0 and ex["answer"]["k_ci95"][0] > 0
    assert "It follows vent_mode" in v["statement"] and "verdict (data): flag:vent_mode" in output


def test_heat_flow_series_for_the_figures(defrost):
    doc, _eff, _out, _root = defrost
    ser = doc["heat_flow_series"]
    assert sorted(ser) == sorted(d["id"] for d in doc["days"])
    for s in ser.values():
        n = len(s["time_s"])
        assert 10 < n <= MAX_POINTS_PER_DAY
        assert {len(s[k]) for k in ("heat_flow_W", "std_W", "driver_W")} == {n}
        assert np.all(np.diff(s["time_s"]) > 0) and min(s["std_W"]) > 0
        # the best driver's heat flow is k while vent_mode is on, 0 otherwise
        k = doc["explanation"]["answer"]["k"]
        assert set(np.round(np.unique(s["driver_W"]), 6)) <= {0.0, round(k, 6)}


def test_effect_file_loads_with_vent_mode(defrost):
    doc, eff, output, _root = defrost
    assert f"wrote {eff}" in output
    effs = load_effect_file(eff)
    assert [e.name for e in effs] == [doc["proposal"]["name"]]
    assert effs[0].inputs == ("vent_mode",) and effs[0].node == "cabin_air"
    (p,) = effs[0].parameters
    assert p.value == pytest.approx(doc["explanation"]["answer"]["k"], rel=1e-12)


def _row(name, share, sign_ok=True, significant=True):
    return {"candidate": name, "form": "f", "score_predicted_share": share,
            "score_sign_ok": sign_ok, "score_significant": significant}


def test_empty_verdict_says_why():
    from thermid.ident.diagnose.explain_fit import DiagnosisExplanation

    dg = Diagnosis([], [], None, [], [], 1.0)
    de = DiagnosisExplanation(None, None, None, None, {}, "no unknown heat flow was estimated")
    v = joint_verdict(dg, de)
    assert v["answer"] is None and v["ranked"] == []
    assert v["statement"].startswith("No answer: no library candidate applies")
    assert "no unknown heat flow was estimated" in v["statement"]
    # a wrong-sign library candidate with the largest drop is listed but not the answer
    dg = Diagnosis([_row("a", 0.5, sign_ok=False), _row("b", 0.2)], ["a", "b"], "b", [],
                   ["b first"], 1.0)
    v = joint_verdict(dg, de)
    assert v["answer"] == "b" and v["source"] == "library"
    assert [e["name"] for e in v["ranked"]] == ["b", "a"]


def test_extend_with_the_effect_then_validate(defrost, tmp_path):
    doc, eff, _out, root = defrost
    lake, ext = root / "lake", tmp_path / "ext.json"
    r = CliRunner().invoke(app, ["extend", "--lake", str(lake), "--fit", str(root / "cabin.json"),
                                 "--effect-file", str(eff), "--out", str(ext),
                                 "--lineage", str(tmp_path / "lin.jsonl")])
    assert r.exit_code == 0, (r.output, r.exception)
    assert "accepted" in r.output
    res = json.loads(ext.read_text())
    (rec,) = res["settings"]["effect_files"]
    assert rec["path"] == str(eff.resolve()) and rec["effects"] == [doc["proposal"]["name"]]
    assert rec["sha256"] == hashlib.sha256(eff.read_bytes()).hexdigest()
    day = doc["days"][0]["id"]
    val = tmp_path / "val.json"
    r = CliRunner().invoke(app, ["validate", "--lake", str(lake), "--fit", str(ext), "--days", day,
                                 "--out", str(val)])
    assert r.exit_code == 0, (r.output, r.exception)
    assert 0 < json.loads(val.read_text())["metrics"]["overall"]["cabin_air_temp_degC"]["rmse"] < 2.0
    # the extended fit is diagnosed with its effect loaded from the record (one day: the
    # plug-in effect runs on the Python stepping model)
    r = CliRunner().invoke(app, ["compare", "--lake", str(lake), "--fit", str(ext), "--days", day,
                                 "--out", str(tmp_path / "c.json")])
    assert r.exit_code == 0, (r.output, r.exception)
    # a changed file is refused, naming both hashes
    old = rec["sha256"]
    eff.write_text(eff.read_text() + "\n# edited\n")
    new = hashlib.sha256(eff.read_bytes()).hexdigest()
    r = CliRunner().invoke(app, ["validate", "--lake", str(lake), "--fit", str(ext), "--days", day,
                                 "--out", str(val)])
    assert r.exit_code != 0
    assert f"changed since the fit (sha256 {old} at the fit, {new} now)" in r.output
