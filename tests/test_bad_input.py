"""Bad raw input: each case gives a clear error (file, place, problem), the day is rejected
with ``lake/rejected/<vehicle>__<day>.json`` and the other days are still ingested."""

from __future__ import annotations

import json
from pathlib import Path

import can
import pytest
import yaml
from _daybuilder import T0_UTC, build_day

from thermid.errors import ReaderError
from thermid.pipelines.ingest import ingest_all
from thermid.pipelines.readers.easylog import read_easylog

DUR = 240


@pytest.fixture
def good(tmp_path) -> Path:
    return build_day(tmp_path / "raw", "V09", "good_day", duration_s=DUR, seed=9)


def _bad(tmp_path, name="bad_day", **kw) -> Path:
    return build_day(tmp_path / "raw", "V01", name, duration_s=DUR, seed=4, **kw)


def _run(tmp_path, good, bad, **kw):
    lake = tmp_path / "lake"
    s = ingest_all([bad, good], lake, **kw)
    bad_rep, good_rep = s.reports
    assert good_rep.status in ("ingested", "skipped"), good_rep.error
    return bad_rep, lake


def _rejected(tmp_path, good, bad, file_part, place_part, problem_part, **kw):
    rep, lake = _run(tmp_path, good, bad, **kw)
    assert rep.status == "rejected"
    rej = json.loads((lake / "rejected" / f"{rep.vehicle_id}__{rep.test_day}.json").read_text())
    err = rej["error"]
    assert file_part in (err["file"] or ""), err
    if place_part is not None:
        assert place_part in (err["place"] or ""), err
    assert problem_part in err["problem"], err
    assert not (lake / "fused" / f"vehicle={rep.vehicle_id}").exists()
    return rep, err


def test_empty_file(tmp_path, good):
    bad = _bad(tmp_path)
    (bad / "easylog" / "EL_RS.csv").write_bytes(b"")
    _rejected(tmp_path, good, bad, "easylog/EL_RS.csv", None, "empty")
    with pytest.raises(ReaderError, match=r"EL_RS.csv: file is empty"):
        read_easylog(bad / "easylog" / "EL_RS.csv")


@pytest.mark.parametrize("header,problem", [
    ("EL_IP,Time,Celsius(°F),Serial Number", "contradicts"),
    ("EL_IP,Time,Celsius(K),Serial Number", "'K' is not a temperature unit"),
    ("EL_IP,Time,Pressure(hPa),Serial Number", "unknown measurement"),
])
def test_easylog_wrong_or_unknown_unit(tmp_path, good, header, problem):
    bad = _bad(tmp_path)
    p = bad / "easylog" / "EL_IP.csv"
    lines = p.read_bytes().split(b"\r\n")
    lines[0] = header.encode("cp1252")
    p.write_bytes(b"\r\n".join(lines))
    _rejected(tmp_path, good, bad, "easylog/EL_IP.csv", "line 1", problem)


def test_toa5_missing_column(tmp_path, good):
    bad = _bad(tmp_path)
    p = next((bad / "weather").glob("*.dat"))
    p.write_text(p.read_text().replace('"GHI_Avg"', '"Batt_Volt"'), newline="")
    _rejected(tmp_path, good, bad, "weather/", "line 2", "ghi_W_m2 missing")


def test_manifest_bad_timezone_and_missing_field(tmp_path, good):
    bad = _bad(tmp_path)
    m = yaml.safe_load((bad / "testday.yaml").read_text())
    m["timezone"] = "America/Detroitt"
    (bad / "testday.yaml").write_text(yaml.safe_dump(m))
    _, err = _rejected(tmp_path, good, bad, "testday.yaml", "timezone", "IANA")
    del m["timezone"]
    m["occupants"] = "many"
    (bad / "testday.yaml").write_text(yaml.safe_dump(m))
    _rejected(tmp_path, good, bad, "testday.yaml", "timezone", "required field is missing")


def test_two_folders_same_vehicle_and_day(tmp_path, good):
    a = build_day(tmp_path / "raw", "V01", "dup_day", duration_s=DUR, seed=5)
    b = build_day(tmp_path / "raw2", "V01", "dup_day", duration_s=DUR, seed=6)
    lake = tmp_path / "lake"
    s = ingest_all([a, b, good], lake)
    assert [r.status for r in s.reports] == ["rejected", "rejected", "ingested"]
    rej = json.loads((lake / "rejected" / "V01__dup_day.json").read_text())
    assert str(a.resolve()) in rej["error"]["problem"] and str(b.resolve()) in rej["error"][
        "problem"]
    # a folder claiming an already-ingested day from another folder is rejected too
    ok = ingest_all([a], tmp_path / "lake2").reports[0]
    assert ok.status == "ingested"
    again = ingest_all([b], tmp_path / "lake2").reports[0]
    assert again.status == "rejected" and str(a.resolve()) in again.error["problem"]


def test_timestamps_going_backwards(tmp_path, good):
    bad = _bad(tmp_path)
    p = bad / "easylog" / "EL_FH.csv"
    lines = p.read_bytes().split(b"\r\n")
    cells = lines[5].split(b",")
    cells[1] = b"2026-01-15 09:00:00"
    lines[5] = b",".join(cells)
    p.write_bytes(b"\r\n".join(lines))
    _rejected(tmp_path, good, bad, "easylog/EL_FH.csv", "line 6", "time goes backwards")
    rep, _ = _run(tmp_path, good, bad, lenient=True)
    assert rep.status == "ingested"
    assert {"file": "easylog/EL_FH.csv", "place": "line 6"}.items() <= rep.skipped[0].items()


def test_garbage_asc_lines_strict_and_lenient(tmp_path, good):
    bad = _bad(tmp_path, can_format="asc")
    p = next((bad / "can").glob("*.asc"))
    lines = p.read_text().splitlines()
    lines.insert(30, "%%%% garbage from a dying laptop %%%%")
    p.write_text("\n".join(lines) + "\n")
    _rejected(tmp_path, good, bad, "can/", "line 31", "")
    rep, lake = _run(tmp_path, good, bad, lenient=True)
    assert rep.status == "ingested"
    assert any(s["place"] == "line 31" for s in rep.skipped)
    day_json = json.loads((lake / "days" / "V01" / "bad_day.json").read_text())
    assert day_json["skipped"] == rep.skipped  # listed in the day report


def test_truncated_blf(tmp_path, good):
    bad = _bad(tmp_path)
    p = next((bad / "can").glob("*.blf"))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) * 2 // 3])
    rep, err = _rejected(tmp_path, good, bad, "can/", "", "")
    assert err["place"] and err["problem"]


def test_trailing_nul_bytes(tmp_path, good):
    bad = _bad(tmp_path)
    p = bad / "easylog" / "EL_RH.csv"
    p.write_bytes(p.read_bytes() + b"\x00" * 512)
    _rejected(tmp_path, good, bad, "easylog/EL_RH.csv", "byte", "NUL bytes")
    rep, _ = _run(tmp_path, good, bad, lenient=True)
    assert rep.status == "ingested" and "NUL" in rep.skipped[0]["problem"]


def _msg(t, arb, data, ext=False, ch=0):
    return can.Message(timestamp=T0_UTC.value / 1e9 + t, arbitration_id=arb,
                       is_extended_id=ext, data=data, channel=ch)


def test_dlc_mismatch_strict_rejects_lenient_counts(tmp_path, good):
    short = [_msg(10.5 + i, 0xC9, bytes([0, 0, 0, 0])) for i in range(3)]  # ECMEngineStatus: 8
    bad = _bad(tmp_path, extra_messages=short)
    _rejected(tmp_path, good, bad, "can/", "t=", "shorter than its DBC length")
    rep, _ = _run(tmp_path, good, bad, lenient=True)
    assert rep.status == "ingested"
    assert rep.dlc_mismatch["can/bad_day.blf"]["hs"] == {"ECMEngineStatus": 3}
    assert any("ECMEngineStatus" in s["place"] for s in rep.skipped)


def test_unknown_ids_are_counted_not_fatal(tmp_path, good):
    extra = [_msg(1.0 + i, 0x123, bytes(8)) for i in range(4)]
    extra += [_msg(2.0, (3 << 26) | (0x1FFF << 13) | 0x11, bytes(8), ext=True, ch=1)]
    bad = _bad(tmp_path, extra_messages=extra)
    rep, _ = _run(tmp_path, good, bad)
    assert rep.status == "ingested"
    assert rep.unknown_ids["can/bad_day.blf"]["hs"] == {"0x123": 4}
    assert sum(rep.unknown_ids["can/bad_day.blf"]["sw"].values()) == 1
