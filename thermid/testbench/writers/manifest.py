"""Deterministic ``testday.yaml`` and truth-JSON writers.

``testday.yaml`` keeps the field order of ``docs/architecture.md``; strings that a
YAML reader could take for a date, time, number or boolean are double-quoted
(``date: "2026-01-15"``), every other scalar is plain. The truth JSON (sorted keys,
2-space indent) goes to ``<out_root>/_truth/<vehicle_id>/<test_day>.json`` and is
never read by the pipeline.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from thermid.errors import ConfigError, ManifestError
from thermid.testbench.truth_layout import truth_path

__all__ = ["MANIFEST_FIELDS", "manifest_yaml", "write_manifest", "write_truth", "validate_manifest"]

#: Field order of ``testday.yaml`` (docs/architecture.md); other keys follow sorted.
MANIFEST_FIELDS = [
    "schema_version",
    "vehicle_id",
    "vehicle_model",
    "test_day",
    "date",
    "timezone",
    "site",
    "heading_deg",
    "occupants",
    "setpoint_degC",
    "scenario",
    "can_channels",
    "loggers",
    "clock_offsets_s",
    "test_heater",
    "notes",
]
_SITE_FIELDS = ["name", "latitude_deg", "longitude_deg", "altitude_m"]
_REQUIRED = ["schema_version", "vehicle_id", "vehicle_model", "test_day", "date", "timezone", "loggers"]
_DATE_LIKE = re.compile(r"^\s*\d{4}-\d{1,2}-\d{1,2}|\d{1,2}:\d{2}")


class _Dumper(yaml.SafeDumper):
    """SafeDumper that double-quotes date-, time- and number-like strings."""


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.Node:
    implicit = dumper.resolve(yaml.ScalarNode, value, (True, False))
    if implicit != "tag:yaml.org,2002:str" or _DATE_LIKE.search(value) or value == "":
        return dumper.represent_scalar("tag:yaml.org,2002:str", value, style='"')
    return dumper.represent_scalar("tag:yaml.org,2002:str", value)


_Dumper.add_representer(str, _represent_str)


def _plain(obj: Any) -> Any:
    """Convert numpy scalars/arrays and tuples to plain Python for YAML/JSON."""
    if isinstance(obj, dict):
        return {_plain(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _ordered(manifest: dict[str, Any]) -> dict[str, Any]:
    m = _plain(dict(manifest))
    out = {k: m[k] for k in MANIFEST_FIELDS if k in m}
    out.update({k: m[k] for k in sorted(m) if k not in out})
    if isinstance(out.get("site"), dict):
        site = out["site"]
        out["site"] = {k: site[k] for k in _SITE_FIELDS if k in site} | {
            k: site[k] for k in sorted(site) if k not in _SITE_FIELDS
        }
    if isinstance(out.get("can_channels"), dict):
        out["can_channels"] = {int(k): v for k, v in sorted(out["can_channels"].items(), key=lambda kv: int(kv[0]))}
    return out


def validate_manifest(manifest: dict[str, Any], path: str | Path = "testday.yaml") -> dict[str, Any]:
    """Check a manifest dict; with ``thermid.data_schema.manifest`` present, validate it.

    Parameters
    ----------
    manifest : manifest fields (docs/architecture.md)
    path : file name used in error messages

    Returns
    -------
    The manifest, key-ordered.

    Raises
    ------
    ManifestError
        If a required field is missing or the pydantic ``TestDayManifest`` rejects it.
    """
    missing = [k for k in _REQUIRED if k not in manifest]
    if missing:
        raise ManifestError(path, None, f"missing field(s) {missing}")
    ordered = _ordered(manifest)
    try:
        from thermid.data_schema.manifest import TestDayManifest  # type: ignore[import-not-found]
    except ImportError:
        return ordered
    try:
        TestDayManifest.model_validate(yaml.safe_load(yaml.dump(ordered, Dumper=_Dumper)))
    except Exception as exc:  # pydantic.ValidationError, kept generic so pydantic stays optional
        raise ManifestError(path, None, f"TestDayManifest rejects the manifest: {exc}") from exc
    return ordered


def manifest_yaml(manifest: dict[str, Any]) -> str:
    """YAML text of a manifest, deterministic (fixed field order, quoting rule above)."""
    return yaml.dump(
        _ordered(manifest), Dumper=_Dumper, sort_keys=False, allow_unicode=True,
        default_flow_style=False, width=100,
    )


def write_manifest(path: Path, manifest: dict[str, Any]) -> Path:
    """Validate and write ``testday.yaml``.

    Parameters
    ----------
    path : output file
    manifest : manifest fields

    Returns
    -------
    Path written.
    """
    validate_manifest(manifest, path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(manifest_yaml(manifest), encoding="utf-8", newline="\n")
    return path


def _json_default(obj: Any) -> Any:
    plain = _plain(obj)
    if plain is obj:
        raise TypeError(f"truth JSON: cannot serialise {type(obj).__name__}")
    return plain


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def write_truth(out_root: Path, vehicle_id: str, test_day: str, truth: dict[str, Any]) -> Path:
    """Write a day's testbench truth to ``<out_root>/_truth/<vehicle_id>/<test_day>.json``.

    Parameters
    ----------
    out_root : raw-data root (e.g. ``data/raw``)
    vehicle_id : e.g. ``"V01"``
    test_day : test-day id
    truth : JSON-ready dict (numpy scalars and arrays are converted; NaN/inf -> null)

    Returns
    -------
    Path written.
    """
    for name, value in (("vehicle_id", vehicle_id), ("test_day", test_day)):
        if not value or "/" in value or "\\" in value or value.startswith("."):
            raise ConfigError(f"write_truth: invalid {name} {value!r}")
    path = truth_path(out_root, vehicle_id, test_day)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_finite(_plain(truth)), sort_keys=True, indent=2, default=_json_default,
                      allow_nan=False)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(text + "\n", encoding="utf-8", newline="\n")
    tmp.replace(path)
    return path
