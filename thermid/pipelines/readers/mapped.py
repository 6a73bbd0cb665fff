"""Any CSV, parquet or MATLAB ``.mat`` file, imported through a YAML column mapping.

Mapping file
------------
.. code-block:: yaml

    name: anl_d3
    format: csv                 # csv | parquet | mat; default from the file suffix
    csv: {delimiter: null, skiprows: 0, encoding: null}   # delimiter null = sniffed
    time:
      column: "Time[s]"
      unit: s                   # s | ms | min | h (relative), or datetime (absolute)
      origin: null              # ISO date-time (UTC) added to relative times, optional
      tz: null                  # time zone of naive absolute times (default UTC)
    columns:
      "Dyno_Spd[mph]": {channel: vehicle_speed_m_s, unit: mph}
      "Eng_FuelFlow_Direct_DI[ccps]": {channel: fuel_rate_kg_s, unit: ccps, density_kg_m3: 745}
    optional: []                # source columns that may be absent

Each ``channel`` must be a canonical channel (:data:`thermid.data_schema.CHANNELS`) and
``unit`` must convert into that channel's unit (:mod:`thermid.pipelines.units`).

Returned columns: ``time_s`` (seconds, relative to the file's time base) and
``time_utc`` when the time base is absolute (or ``origin`` is given), then the canonical
channels in mapping order, float64 in their canonical unit.
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from thermid.data_schema.channels import CHANNELS
from thermid.errors import ConfigError, ReaderError
from thermid.pipelines.readers._text import read_text
from thermid.pipelines.units import convert

_SUFFIX_FORMAT = {".csv": "csv", ".txt": "csv", ".tsv": "csv", ".parquet": "parquet",
                  ".pq": "parquet", ".mat": "mat"}


def builtin_mapping(name: str) -> Path:
    """Path of a mapping shipped in ``thermid/pipelines/mappings/`` (e.g. ``"anl_d3"``)."""
    p = Path(str(resources.files("thermid.pipelines") / "mappings" / f"{name}.yaml"))
    if not p.exists():
        avail = sorted(q.stem for q in p.parent.glob("*.yaml"))
        raise ConfigError(f"no built-in mapping {name!r}; available: {avail}")
    return p


def load_mapping(mapping: str | Path | dict) -> dict[str, Any]:
    """Load and check a column mapping (path, built-in name, or an already-parsed dict).

    Raises
    ------
    ConfigError
        Naming the mapping file and the bad entry (unknown channel, unit not convertible).
    """
    if isinstance(mapping, dict):
        m, src = mapping, "<mapping dict>"
    else:
        p = Path(mapping)
        if not p.exists() and not p.suffix:
            p = builtin_mapping(str(mapping))
        src = str(p)
        try:
            m = yaml.safe_load(p.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"{src}: cannot read mapping: {exc}") from None
    if not isinstance(m, dict) or "time" not in m or "columns" not in m:
        raise ConfigError(f"{src}: a mapping needs 'time' and 'columns' sections")
    tcol = m["time"]
    if not isinstance(tcol, dict) or "column" not in tcol:
        raise ConfigError(f"{src}: time: needs 'column' and 'unit'")
    if tcol.get("unit", "s") not in ("s", "ms", "min", "h", "datetime"):
        raise ConfigError(f"{src}: time.unit {tcol.get('unit')!r} not one of s, ms, min, h, "
                          "datetime")
    for col, spec in m["columns"].items():
        if not isinstance(spec, dict) or "channel" not in spec or "unit" not in spec:
            raise ConfigError(f"{src}: columns.{col}: needs 'channel' and 'unit'")
        ch = spec["channel"]
        if ch not in CHANNELS:
            raise ConfigError(f"{src}: columns.{col}: {ch!r} is not a canonical channel")
        try:
            convert([1.0], spec["unit"], to=CHANNELS[ch].unit,
                    density_kg_m3=spec.get("density_kg_m3"))
        except ConfigError as exc:
            raise ConfigError(f"{src}: columns.{col}: {exc}") from None
    out = dict(m)
    out["_source"] = src
    return out


def _sniff_delimiter(text: str) -> str:
    head = "\n".join(text.splitlines()[:5])
    try:
        return csv.Sniffer().sniff(head, delimiters=",\t;").delimiter
    except csv.Error:
        return ","


def _read_table(path: Path, fmt: str, m: dict) -> pd.DataFrame:
    if fmt == "csv":
        opts = m.get("csv") or {}
        text, _ = read_text(path)
        delim = opts.get("delimiter") or _sniff_delimiter(text)
        from io import StringIO
        try:
            return pd.read_csv(StringIO(text), sep=delim, skiprows=opts.get("skiprows", 0))
        except (pd.errors.ParserError, ValueError) as exc:
            raise ReaderError(path, None, f"cannot parse as delimited text: {exc}") from None
    if fmt == "parquet":
        try:
            return pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises several types
            raise ReaderError(path, None, f"cannot read parquet: {exc}") from None
    if fmt == "mat":
        return _read_mat(path)
    raise ReaderError(path, None, f"unknown format {fmt!r} (csv, parquet, mat)")


def _read_mat(path: Path) -> pd.DataFrame:
    import h5py
    import scipy.io

    cols: dict[str, np.ndarray] = {}
    if h5py.is_hdf5(path):  # MATLAB v7.3
        with h5py.File(path, "r") as f:
            for k, v in f.items():
                if isinstance(v, h5py.Dataset) and v.dtype.kind in "fiu":
                    cols[k] = np.asarray(v[()], dtype=float).ravel()
    else:
        try:
            raw = scipy.io.loadmat(path, squeeze_me=True)
        except Exception as exc:  # scipy raises ValueError/TypeError/MatReadError
            raise ReaderError(path, None, f"cannot read MATLAB file: {exc}") from None
        for k, v in raw.items():
            if k.startswith("__"):
                continue
            a = np.asarray(v)
            if a.dtype.kind in "fiu" and a.ndim == 1:
                cols[k] = a.astype(float)
    lengths = {len(v) for v in cols.values()}
    if not cols:
        raise ReaderError(path, None, "no numeric vector variables in the MATLAB file")
    n = max(lengths)
    return pd.DataFrame({k: v for k, v in cols.items() if len(v) == n})


def read_mapped(path: str | Path, mapping: str | Path | dict,
                ) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a table file through a column mapping into canonical channels.

    Parameters
    ----------
    path : CSV/TXT, parquet or MATLAB ``.mat`` (v5 or v7.3) file (opened read-only)
    mapping : mapping YAML path, a built-in mapping name (``"anl_d3"``) or a parsed dict

    Returns
    -------
    data : DataFrame with ``time_s`` [s] (and ``time_utc`` for absolute times) and the
        mapped canonical channels (float64, canonical units)
    metadata : ``mapping`` (its name), ``mapping_file``, ``source_columns`` (source ->
        channel), ``source_units``, ``time_label`` (``"instant"``), ``n_rows``

    Raises
    ------
    ReaderError
        Unreadable file, missing mapped column (naming the columns found), non-numeric
        values, time going backwards.
    ConfigError
        Invalid mapping.
    """
    p = Path(path)
    m = load_mapping(mapping)
    fmt = m.get("format") or _SUFFIX_FORMAT.get(p.suffix.lower())
    if fmt is None:
        raise ReaderError(p, None, f"cannot tell the format from suffix {p.suffix!r}; "
                          f"set 'format' in the mapping ({sorted(set(_SUFFIX_FORMAT.values()))})")
    df = _read_table(p, fmt, m)
    if df.empty:
        raise ReaderError(p, None, "no data rows")
    optional = set(m.get("optional") or [])
    tspec = m["time"]
    missing = [c for c in [tspec["column"], *m["columns"]] if c not in df.columns
               and c not in optional]
    if missing:
        raise ReaderError(p, "header", f"mapped column(s) {missing} missing; columns found: "
                          f"{list(df.columns)}")
    out = pd.DataFrame(index=pd.RangeIndex(len(df)))
    tunit = tspec.get("unit", "s")
    traw = df[tspec["column"]]
    line_of = lambda i: f"row {int(i) + 1}"  # noqa: E731
    if tunit == "datetime":
        t = pd.to_datetime(traw, errors="coerce", format="ISO8601")
        if t.isna().any():
            i = int(np.flatnonzero(t.isna().to_numpy())[0])
            raise ReaderError(p, line_of(i), f"time {traw.iloc[i]!r} not understood")
        t = pd.DatetimeIndex(t).as_unit("ns")
        if t.tz is None:
            t = t.tz_localize(tspec.get("tz") or "UTC")
        t = t.tz_convert("UTC")
        out["time_s"] = (t.asi8 - t.asi8[0]) / 1e9
        out["time_utc"] = t
    else:
        num = pd.to_numeric(traw, errors="coerce")
        if num.isna().any():
            i = int(np.flatnonzero(num.isna().to_numpy())[0])
            raise ReaderError(p, line_of(i), f"time {traw.iloc[i]!r} is not a number")
        out["time_s"] = convert(num.to_numpy(), tunit, to="s")
        if tspec.get("origin"):
            origin = pd.Timestamp(tspec["origin"])
            origin = origin.tz_localize("UTC") if origin.tzinfo is None else origin
            out["time_utc"] = origin + pd.to_timedelta(out["time_s"], unit="s")
    back = np.flatnonzero(np.diff(out["time_s"].to_numpy()) < 0)
    if len(back):
        i = int(back[0]) + 1
        raise ReaderError(p, line_of(i), f"time goes backwards: {traw.iloc[i]!r} after "
                          f"{traw.iloc[i - 1]!r}")
    source_units = {}
    for col, spec in m["columns"].items():
        if col not in df.columns:
            continue
        ch = spec["channel"]
        num = pd.to_numeric(df[col], errors="coerce")
        bad = num.isna().to_numpy() & df[col].notna().to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ReaderError(p, line_of(i), f"column {col!r}: {df[col].iloc[i]!r} is not a "
                              "number")
        out[ch] = convert(num.to_numpy(), spec["unit"], to=CHANNELS[ch].unit,
                          density_kg_m3=spec.get("density_kg_m3"))
        source_units[col] = spec["unit"]
    meta = {
        "mapping": m.get("name"),
        "mapping_file": m["_source"],
        "source_columns": {c: s["channel"] for c, s in m["columns"].items() if c in df.columns},
        "source_units": source_units,
        "time_label": "instant",
        "n_rows": int(len(out)),
    }
    return out, meta
