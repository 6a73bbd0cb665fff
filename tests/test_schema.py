"""The channel catalogue, Arrow/pandera schemas, manifest model and data dictionary."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from _daybuilder import manifest_dict, write_manifest

from thermid.data_schema import (
    CANONICAL_CHANNELS,
    FUSED_DAY,
    SCHEMA_VERSION,
    TABLES,
    arrow_schema,
    load_manifest,
    pandera_schema,
    units_of,
    validate,
)
from thermid.data_schema.dictionary import data_dictionary
from thermid.errors import ManifestError, SchemaError

ROOT = Path(__file__).resolve().parents[1]


def test_catalogue_is_consistent():
    names = [c.name for c in CANONICAL_CHANNELS]
    assert len(names) == len(set(names))
    for c in CANONICAL_CHANNELS:
        assert c.unit and c.description and c.source
        if c.valid_min is not None and c.valid_max is not None:
            assert c.valid_min < c.valid_max
    for needed in ("time_utc", "time_s", "cabin_air_temp_degC", "engine_on",
                   "test_heater_power_W", "ghi_W_m2", "vehicle_speed_m_s"):
        assert needed in FUSED_DAY
    assert {"fused_day", "raw_signals", "day_manifest", "flowbench"} <= set(TABLES)


def test_arrow_schema_carries_units_and_version():
    s = arrow_schema("fused_day")
    units = units_of(s)
    assert units["ghi_W_m2"] == "W/m2"
    assert units["cabin_ip_temp_degC"] == "degC"
    assert s.metadata[b"thermid_schema_version"] == str(SCHEMA_VERSION).encode()
    assert str(s.field("time_utc").type) == "timestamp[ns, tz=UTC]"
    assert arrow_schema("fused_day").equals(s, check_metadata=True)


def _fused(n=5) -> pd.DataFrame:
    t = pd.date_range("2026-01-15 15:00", periods=n, freq="1s", tz="UTC")
    df = pd.DataFrame({"time_utc": t, "time_s": np.arange(n, dtype=float)})
    for c in FUSED_DAY.names[2:]:
        df[c] = np.nan
    df["cabin_ip_temp_degC"] = 20.0
    return df


def test_pandera_accepts_valid_and_names_bad_column_and_unit():
    validate(_fused(), FUSED_DAY)
    bad = _fused()
    bad.loc[2, "cabin_ip_temp_degC"] = 500.0
    with pytest.raises(SchemaError, match=r"cabin_ip_temp_degC.*degC.*500"):
        validate(bad, "fused_day", where="day X")
    missing = _fused().drop(columns="ghi_W_m2")
    with pytest.raises(SchemaError, match="ghi_W_m2"):
        validate(missing, FUSED_DAY)
    assert "cabin_ip_temp_degC" in pandera_schema("fused_day").columns


def test_manifest_loads(tmp_path):
    p = write_manifest(tmp_path, manifest_dict("V01", "d1"))
    m = load_manifest(p)
    assert m.vehicle_id == "V01" and m.date == dt.date(2026, 1, 15)
    assert m.can_channels == {1: "hs", 2: "sw"}
    (start, end, power), = m.heater_intervals_utc()
    assert start == dt.datetime(2026, 1, 15, 15, 5, tzinfo=dt.UTC)  # EST = UTC-5
    assert end - start == dt.timedelta(minutes=5) and power == 1000.0
    assert load_manifest(tmp_path) == m  # the folder works too


@pytest.mark.parametrize("field,value,match", [
    ("timezone", "Mars/Olympus", r"timezone.*IANA"),
    ("loggers", {"EL1": "roof"}, r"loggers"),
    ("can_channels", {1: "lin"}, r"can_channels"),
])
def test_manifest_bad_field_names_file_and_field(tmp_path, field, value, match):
    p = write_manifest(tmp_path, manifest_dict("V01", "d1", **{field: value}))
    with pytest.raises(ManifestError, match=match) as ei:
        load_manifest(p)
    assert str(p) in str(ei.value) and field in ei.value.place


def test_manifest_missing_field_and_bad_yaml(tmp_path):
    m = manifest_dict("V01", "d1")
    del m["timezone"]
    p = write_manifest(tmp_path, m)
    with pytest.raises(ManifestError, match="timezone.*required field is missing"):
        load_manifest(p)
    p.write_text("vehicle_id: V01\n  bad: [indent\n")
    with pytest.raises(ManifestError, match="line") as ei:
        load_manifest(p)
    assert ei.value.place.startswith("line")
    p.write_text("")
    with pytest.raises(ManifestError, match="empty"):
        load_manifest(p)
    m = manifest_dict("V01", "d1", clock_offsets_s={"nobody": 1.0})
    with pytest.raises(ManifestError, match="nobody"):
        load_manifest(write_manifest(tmp_path, m))


def test_manifest_round_trip_yaml(tmp_path):
    m = load_manifest(write_manifest(tmp_path, manifest_dict("V01", "d1")))
    again = yaml.safe_load(yaml.safe_dump(m.model_dump(mode="json")))
    assert type(m).model_validate(again) == m


def test_data_dictionary_lists_every_channel_and_doc_is_current():
    text = data_dictionary()
    for t in TABLES.values():
        for c in t.channels:
            assert f"`{c.name}`" in text
    doc = ROOT / "docs" / "data_dictionary.md"
    assert doc.read_text(encoding="utf-8") == text, \
        "regenerate with: python -m thermid.data_schema.dictionary"
