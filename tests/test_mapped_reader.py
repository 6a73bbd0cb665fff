"""The column-mapping reader: encodings, layout, selection, corrections, derived channels,
time origin, mapping lookup in a day folder, and one-line errors naming file, key and fix."""

from __future__ import annotations

import codecs
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from thermid.data_schema.manifest import TestDayManifest
from thermid.errors import MappingError, ReaderError
from thermid.pipelines.readers import read_mapped
from thermid.pipelines.readers.mapped import load_mapping, mapping_for

HEADER = "Zeit;Geschw. [km/h];Temp. Innen [°C];Temp. Innen [°C];T_cabin;T_cabin ;I [A]"
ROWS = [
    "15.01.2026 10:00:00;36,0;10,50;11,50;20,25;21,75;-12,5",
    "15.01.2026 10:00:01;72,0;10,60;11,70;20,50;22,00;-13,0",
    "15.01.2026 10:00:02;1.080,0;10,70;11,90;20,75;22,25;-13,5",
]


def _mapping(**over) -> dict:
    m = {
        "name": "t",
        "csv": {"separator": ";", "decimal": ",", "thousands": ".", "encoding": "latin-1"},
        "time": {"name": "Zeit", "unit": "datetime", "format": "%d.%m.%Y %H:%M:%S",
                 "tz": "Europe/Berlin"},
        "columns": [
            {"name": "Geschw. [km/h]", "channel": "vehicle_speed_m_s", "unit": "km/h"},
            {"name": "Temp. Innen [°C]", "occurrence": 2, "channel": "cabin_rear_head_temp_degC",
             "unit": "degC"},
            {"name": "T_cabin", "channel": "cabin_ip_temp_degC", "unit": "degC"},
            {"name": "T_cabin ", "channel": "cabin_footwell_temp_degC", "unit": "degC"},
            {"column": 7, "channel": "hv_battery_current_A", "unit": "A", "sign": -1},
        ],
    }
    m.update(over)
    return m


def _write(tmp_path: Path, mapping: dict, *, encoding="latin-1", bom=b"", name="trip.csv",
           lines=None) -> tuple[Path, Path]:
    data = tmp_path / name
    text = "\r\n".join([HEADER, *(lines or ROWS)]) + "\r\n"
    data.write_bytes(bom + text.encode(encoding))
    mp = tmp_path / "trip.mapping.yaml"
    mp.write_text(yaml.safe_dump(mapping, allow_unicode=True, sort_keys=False), encoding="utf-8")
    return data, mp


def _one_line_naming(exc: BaseException, mapping_file: Path | str, *words: str) -> str:
    msg = str(exc)
    assert "\n" not in msg, msg
    assert str(mapping_file) in msg, msg
    assert "fix:" in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# ----------------------------------------------------------------------------- layout
def test_latin1_semicolon_decimal_comma_thousands_and_selection(tmp_path):
    data, mp = _write(tmp_path, _mapping())
    df, meta = read_mapped(data, mp)
    np.testing.assert_allclose(df["vehicle_speed_m_s"], [10.0, 20.0, 300.0])
    np.testing.assert_allclose(df["cabin_rear_head_temp_degC"], [11.5, 11.7, 11.9])  # 2nd
    np.testing.assert_allclose(df["cabin_ip_temp_degC"], [20.25, 20.5, 20.75])  # "T_cabin"
    np.testing.assert_allclose(df["cabin_footwell_temp_degC"], [21.75, 22.0, 22.25])  # "T_cabin "
    np.testing.assert_allclose(df["hv_battery_current_A"], [12.5, 13.0, 13.5])  # sign -1
    assert df["time_utc"].iloc[0] == pd.Timestamp("2026-01-15 09:00:00", tz="UTC")
    np.testing.assert_allclose(df["time_s"], [0.0, 1.0, 2.0])
    assert meta["delimiter"] == ";" and meta["encoding"] == "iso8859-1"
    assert meta["source_columns"]["T_cabin "] == "cabin_footwell_temp_degC"
    assert meta["source_columns"]["#4 'Temp. Innen [°C]'"] == "cabin_rear_head_temp_degC"


@pytest.mark.parametrize("bom,encoding", [(codecs.BOM_UTF8, "utf-8"),
                                          (codecs.BOM_UTF16_LE, "utf-16-le"),
                                          (codecs.BOM_UTF16_BE, "utf-16-be")])
def test_byte_order_mark_wins_over_the_declared_encoding(tmp_path, bom, encoding):
    data, mp = _write(tmp_path, _mapping(), encoding=encoding, bom=bom)
    df, meta = read_mapped(data, mp)
    assert meta["encoding"] == f"{encoding} (BOM)"
    np.testing.assert_allclose(df["cabin_rear_head_temp_degC"], [11.5, 11.7, 11.9])


def test_wrong_encoding_is_one_line_naming_key_and_fix(tmp_path):
    m = _mapping(csv={"separator": ";", "decimal": ",", "encoding": "utf-8"})
    data, mp = _write(tmp_path, m)  # Latin-1 bytes (° = 0xB0), declared UTF-8
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    msg = _one_line_naming(ei.value, mp, "'csv.encoding'", "0xB0", "line 1", "latin-1")
    assert "trip.csv is not 'utf-8'" in msg
    m = _mapping(csv={"separator": ";", "decimal": ",", "encoding": "latin-1"})
    data, mp = _write(tmp_path, m, encoding="utf-8")  # UTF-8 bytes, declared Latin-1
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    _one_line_naming(ei.value, mp, "'csv.encoding'", "is UTF-8", "csv.encoding: utf-8")
    mp.write_text(yaml.safe_dump(_mapping(csv={"encoding": "latin-9x"}), allow_unicode=True),
                  encoding="utf-8")
    with pytest.raises(MappingError) as ei:
        load_mapping(mp)
    _one_line_naming(ei.value, mp, "key 'csv.encoding'", "unknown encoding 'latin-9x'")


def test_scale_offset_sign(tmp_path):
    m = _mapping(columns=[
        {"name": "T_cabin", "channel": "cabin_ip_temp_degC", "unit": "degF", "scale": 2.0,
         "offset": 32.0},
        {"column": 7, "channel": "heater_power_W", "unit": "kW", "scale": 0.1, "sign": -1},
    ])
    data, mp = _write(tmp_path, m)
    df, _ = read_mapped(data, mp)
    # sign * (scale * raw + offset) in the mapped unit, then to the canonical unit
    np.testing.assert_allclose(df["cabin_ip_temp_degC"],
                               (2.0 * np.array([20.25, 20.5, 20.75]) + 32.0 - 32.0) * 5 / 9)
    np.testing.assert_allclose(df["heater_power_W"], [1250.0, 1300.0, 1350.0])


def test_derived_mean_difference_product_and_quantities(tmp_path):
    m = _mapping(columns=[
        {"name": "T_cabin", "channel": "cabin_ip_temp_degC", "unit": "degC"},
        {"name": "T_cabin ", "channel": "cabin_footwell_temp_degC", "unit": "degC"},
        {"name": "Temp. Innen [°C]", "occurrence": 1, "quantity": "t_in", "unit": "degC"},
        {"column": 7, "quantity": "amps", "unit": "A", "sign": -1},
        {"name": "Geschw. [km/h]", "quantity": "volts", "unit": "V", "scale": 10.0},
    ], derived=[
        {"channel": "cabin_air_temp_degC", "op": "mean",
         "of": ["cabin_ip_temp_degC", "cabin_footwell_temp_degC"]},
        {"channel": "supply_air_temp_degC", "op": "difference", "of": ["cabin_ip_temp_degC",
                                                                       "t_in"]},
        {"channel": "heater_power_W", "op": "product", "of": ["volts", "amps"], "unit": "W"},
    ])
    data, mp = _write(tmp_path, m)
    df, meta = read_mapped(data, mp)
    np.testing.assert_allclose(df["cabin_air_temp_degC"], [21.0, 21.25, 21.5])
    np.testing.assert_allclose(df["supply_air_temp_degC"], [9.75, 9.9, 10.05])
    np.testing.assert_allclose(df["heater_power_W"], [360 * 12.5, 720 * 13.0, 10800 * 13.5])
    assert "t_in" not in df and "amps" not in df  # quantities are intermediates only
    assert meta["derived"]["heater_power_W"] == "product of volts, amps"
    assert list(df.columns)[-3:] == ["cabin_air_temp_degC", "supply_air_temp_degC",
                                     "heater_power_W"]


def test_mean_uses_the_available_sensors(tmp_path):
    lines = [r.replace(";20,50;", ";;") for r in ROWS]  # T_cabin empty on row 2
    m = _mapping(derived=[{"channel": "cabin_air_temp_degC", "op": "mean",
                           "of": ["cabin_ip_temp_degC", "cabin_footwell_temp_degC"]}])
    data, mp = _write(tmp_path, m, lines=lines)
    df, _ = read_mapped(data, mp)
    assert np.isnan(df["cabin_ip_temp_degC"].iloc[1])
    np.testing.assert_allclose(df["cabin_air_temp_degC"], [21.0, 22.0, 21.5])


# ----------------------------------------------------------------------------- time
def test_elapsed_time_with_start_from_argument_or_mapping_origin(tmp_path):
    lines = [f"{k * 0.5:.1f};".replace(".", ",") + r.split(";", 1)[1]
             for k, r in enumerate(ROWS)]
    m = _mapping(time={"name": "Zeit", "unit": "s"})
    data, mp = _write(tmp_path, m, lines=lines)
    df, _ = read_mapped(data, mp)
    assert "time_utc" not in df
    np.testing.assert_allclose(df["time_s"], [0.0, 0.5, 1.0])
    for start in ("2026-01-15T09:00:00Z", "2026-01-15 09:00:00"):  # naive = UTC
        df, _ = read_mapped(data, mp, start_utc=start)
        assert df["time_utc"].iloc[2] == pd.Timestamp("2026-01-15 09:00:01", tz="UTC")
    m = _mapping(time={"name": "Zeit", "unit": "s", "origin": "2026-07-01 12:00:00",
                       "tz": "Europe/Berlin"})
    data, mp = _write(tmp_path, m, lines=lines)
    df, _ = read_mapped(data, mp)
    assert df["time_utc"].iloc[0] == pd.Timestamp("2026-07-01 10:00:00", tz="UTC")  # CEST


def test_naive_times_take_the_day_zone_when_the_mapping_has_none(tmp_path):
    m = _mapping(time={"name": "Zeit", "unit": "datetime", "format": "%d.%m.%Y %H:%M:%S"})
    data, mp = _write(tmp_path, m)
    df, _ = read_mapped(data, mp, tz="America/Detroit")
    assert df["time_utc"].iloc[0] == pd.Timestamp("2026-01-15 15:00:00", tz="UTC")


def test_bad_time_value_names_the_line(tmp_path):
    lines = list(ROWS)
    lines[1] = lines[1].replace("15.01.2026 10:00:01", "15.01.2026 25:00:01")
    data, mp = _write(tmp_path, _mapping(), lines=lines)
    with pytest.raises(ReaderError, match=r"trip.csv, line 3: time '15.01.2026 25:00:01' does "
                                          r"not match format"):
        read_mapped(data, mp)


def test_non_number_names_line_and_column(tmp_path):
    lines = list(ROWS)
    lines[2] = lines[2].replace("20,75", "n.v.")
    data, mp = _write(tmp_path, _mapping(), lines=lines)
    with pytest.raises(ReaderError, match=r"line 4: column #5 'T_cabin': 'n.v.' is not a number"):
        read_mapped(data, mp)


# ----------------------------------------------------------------------------- errors
def test_unknown_key_is_rejected_by_name_with_the_allowed_keys(tmp_path):
    m = _mapping()
    m["columns"][4] = {"column": 7, "channel": "hv_battery_current_A", "unit": "A",
                       "scael": -1}
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    msg = _one_line_naming(ei.value, mp, "key 'columns[4].scael'", "unknown key 'scael'",
                           "'scale'", "'sign'", "'offset'", "did you mean 'scale'?")
    assert "allowed keys: ['name', 'column', 'occurrence', 'channel'" in msg
    for section, key in (("csv", "sepparator"), ("time", "zone")):
        m = _mapping()
        m[section] = {**m[section], key: 1}
        with pytest.raises(MappingError) as ei:
            load_mapping(m)
        assert f"key '{section}.{key}': unknown key {key!r}" in str(ei.value)
    with pytest.raises(MappingError) as ei:
        load_mapping({**_mapping(), "colums": []})
    assert "key 'colums': unknown key 'colums'; allowed keys: ['name'," in str(ei.value)


def test_missing_column_names_close_matches_and_fix(tmp_path):
    m = _mapping(columns=[{"name": "T_cabin  ", "channel": "cabin_ip_temp_degC",
                           "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    msg = _one_line_naming(ei.value, mp, "column 'T_cabin  '", "missing from trip.csv",
                           "'T_cabin' (#5)", "'T_cabin ' (#6)", "whitespace counts")
    assert "7 columns found" in msg
    m = _mapping(columns=[{"name": "Druck [bar]", "channel": "cabin_ip_temp_degC",
                           "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError, match=r"close matches: none;.*fix: use an exact header "
                                           r"name or a 1-based 'column:' position"):
        read_mapped(data, mp)
    m = _mapping(columns=[{"name": "Druck [bar]", "channel": "cabin_ip_temp_degC",
                           "unit": "degC", "optional": True},
                          {"name": "T_cabin", "channel": "cabin_air_temp_degC", "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    df, _ = read_mapped(data, mp)  # an optional column may be absent
    assert "cabin_ip_temp_degC" not in df and len(df) == 3


def test_ambiguous_column_and_bad_occurrence_or_position(tmp_path):
    m = _mapping(columns=[{"name": "Temp. Innen [°C]", "channel": "cabin_ip_temp_degC",
                           "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    _one_line_naming(ei.value, mp, "column 'Temp. Innen [°C]'", "ambiguous", "occurs 2 times",
                     "positions [3, 4]", "occurrence: 1..2", "column: 3")
    m["columns"][0]["occurrence"] = 3
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    _one_line_naming(ei.value, mp, "occurrence 3 asked", "occurrence: 1..2")
    m = _mapping(columns=[{"column": 9, "channel": "cabin_ip_temp_degC", "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    with pytest.raises(MappingError) as ei:
        read_mapped(data, mp)
    _one_line_naming(ei.value, mp, "column #9", "past the last column", "7 columns")
    m = _mapping(columns=[{"column": 3, "channel": "cabin_ip_temp_degC", "unit": "degC"}])
    data, mp = _write(tmp_path, m)
    df, _ = read_mapped(data, mp)  # a position picks the first of the duplicates
    np.testing.assert_allclose(df["cabin_ip_temp_degC"], [10.5, 10.6, 10.7])


@pytest.mark.parametrize("spec,words", [
    ({"name": "T_cabin", "channel": "cabin_temp_degC", "unit": "degC"},
     ["'cabin_temp_degC' is not a canonical channel", "close:"]),
    ({"name": "T_cabin", "channel": "cabin_ip_temp_degC", "unit": "kW"},
     ["unit 'kW' converts to 'W'", "fix: give a unit that converts to 'degC'"]),
    ({"name": "T_cabin", "channel": "cabin_ip_temp_degC", "unit": "degC", "sign": 2},
     ["key 'columns[0].sign'"]),
    ({"name": "T_cabin", "column": 3, "channel": "cabin_ip_temp_degC", "unit": "degC"},
     ["either 'name' or 'column'"]),
    ({"name": "T_cabin", "channel": "cabin_ip_temp_degC", "quantity": "x", "unit": "degC"},
     ["exactly one of 'channel'"]),
    ({"name": "T_cabin", "channel": "cabin_ip_temp_degC"}, ["key 'columns[0].unit'",
                                                            "required key is missing"]),
])
def test_invalid_column_specs(tmp_path, spec, words):
    m = _mapping(columns=[spec])
    mp = tmp_path / "m.mapping.yaml"
    mp.write_text(yaml.safe_dump(m, allow_unicode=True), encoding="utf-8")
    with pytest.raises(MappingError) as ei:
        load_mapping(mp)
    _one_line_naming(ei.value, mp, *words)


def test_derived_inputs_must_be_mapped_and_yaml_errors_name_the_line(tmp_path):
    m = _mapping(derived=[{"channel": "cabin_air_temp_degC", "op": "mean",
                           "of": ["cabin_ip_temp_degC", "rear"]}])
    with pytest.raises(MappingError, match=r"derived\[0\].*inputs \['rear'\] are not mapped"):
        load_mapping(m)
    with pytest.raises(MappingError, match=r"needs exactly two inputs"):
        load_mapping(_mapping(derived=[{"channel": "cabin_air_temp_degC", "op": "difference",
                                        "of": ["cabin_ip_temp_degC"]}]))
    bad = tmp_path / "bad.mapping.yaml"
    bad.write_text("name: x\ntime: {name: t\ncolumns: []\n", encoding="utf-8")
    with pytest.raises(MappingError) as ei:
        load_mapping(bad)
    _one_line_naming(ei.value, bad, "not valid YAML", "line")


def test_legacy_dict_columns_and_builtin_mapping(tmp_path):
    p = tmp_path / "d3.txt"
    p.write_text("Time[s],Eng_FuelFlow_Direct_DI[ccps],Dyno_Spd[mph]\n0,1.0,0\n1,2.0,10\n")
    df, meta = read_mapped(p, "anl_d3")
    np.testing.assert_allclose(df["vehicle_speed_m_s"], [0.0, 4.4704])
    np.testing.assert_allclose(df["fuel_rate_kg_s"], [745e-6, 2 * 745e-6])
    assert meta["mapping"] == "anl_d3"
    with pytest.raises(MappingError, match=r"columns\.3: the key already selects"):
        load_mapping({"time": "Time[s]", "columns": {3: {"column": 2, "channel":
                                                          "heater_power_W", "unit": "W"}}})


# ----------------------------------------------------------------------------- day folder
def _manifest(**over) -> TestDayManifest:
    d = {"schema_version": 1, "vehicle_id": "B1", "vehicle_model": "volt_gen2",
         "test_day": "d1", "date": "2026-01-15", "timezone": "Europe/Berlin",
         "scenario": "drive"}
    d.update(over)
    return TestDayManifest.model_validate(d)


def test_mapping_lookup_in_a_day_folder(tmp_path):
    day = tmp_path / "day"
    (day / "mapped").mkdir(parents=True)
    f = day / "mapped" / "trip.csv"
    f.write_text("x")
    with pytest.raises(ReaderError, match=r"no column mapping for mapped/trip.csv.*fix: name it "
                                          r"in testday.yaml"):
        mapping_for(f, day, _manifest())
    assert mapping_for(f, day, _manifest(), default="anl_d3") == ("anl_d3", None)
    (day / "mapped" / "any.mapping.yaml").write_text("x")
    assert mapping_for(f, day, _manifest())[0] == day / "mapped" / "any.mapping.yaml"
    (day / "mapped" / "trip.mapping.yaml").write_text("x")
    assert mapping_for(f, day, _manifest())[0] == day / "mapped" / "trip.mapping.yaml"
    (day / "logger.yaml").write_text("x")
    man = _manifest(mappings={"mapped/*.csv": {"mapping": "logger.yaml",
                                                "start_local": "10:30"}})
    mp, start = mapping_for(f, day, man)
    assert mp == day / "logger.yaml"
    assert start.isoformat() == "2026-01-15T09:30:00+00:00"
    with pytest.raises(ReaderError, match=r"mapping 'nope.yaml' not found"):
        mapping_for(f, day, _manifest(mappings={"mapped/*": "nope.yaml"}))
    assert mapping_for(f, day, _manifest(mappings={"mapped/*": "anl_d3"}))[0] == "anl_d3"


def test_manifest_optional_fields_and_their_consequences():
    m = _manifest()
    assert m.site is None and m.heading_deg is None and m.occupants is None
    assert m.setpoint_degC is None
    absent = m.absent_fields()
    assert set(absent) == {"site", "heading_deg", "occupants", "setpoint_degC"}
    assert "solar gain" in absent["site"] and "occupant heat load" in absent["occupants"]
    assert _manifest(occupants=1, setpoint_degC=22.0).absent_fields().keys() == {
        "site", "heading_deg"}


def test_shipped_logger_mapping_matches_the_testbench_writer():
    from thermid.testbench.writers.logger_csv import logger_mapping

    shipped, _ = load_mapping("tb_logger")
    written, _ = load_mapping(logger_mapping())
    assert shipped == written


# ----------------------------------------------------------------------------- through the CLI
@pytest.mark.parametrize("case,words", [
    ("unknown key", ["key 'columns[4].scael'", "unknown key 'scael'", "did you mean 'scale'?"]),
    ("wrong encoding", ["'csv.encoding'", "trip.csv is not 'utf-8'", "latin-1"]),
    ("missing column", ["column 'T_cabin  '", "missing from trip.csv", "whitespace counts"]),
    ("ambiguous column", ["column 'Temp. Innen [°C]'", "ambiguous", "occurrence: 1..2"]),
])
def test_thermid_import_gives_one_line_naming_the_mapping_the_key_and_the_fix(tmp_path, case, words):
    from typer.testing import CliRunner

    from thermid.cli import app

    m = _mapping()
    if case == "unknown key":
        m["columns"][4] = {"column": 7, "channel": "hv_battery_current_A", "unit": "A", "scael": -1}
    elif case == "wrong encoding":
        m["csv"] = {**m["csv"], "encoding": "utf-8"}
    elif case == "missing column":
        m["columns"] = [{"name": "T_cabin  ", "channel": "cabin_ip_temp_degC", "unit": "degC"}]
    else:
        m["columns"] = [{"name": "Temp. Innen [°C]", "channel": "cabin_ip_temp_degC",
                         "unit": "degC"}]
    data, mp = _write(tmp_path, m)
    r = CliRunner().invoke(app, ["import", str(data), "--mapping", str(mp), "--vehicle",
                                 "bev_compact", "--out", str(tmp_path / "raw")])
    assert r.exit_code == 1, (r.output, r.exception)
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    _one_line_naming(lines[0], mp, *words)
    assert not (tmp_path / "raw").exists()  # nothing is written before the mapping is right
