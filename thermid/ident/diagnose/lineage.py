"""Lineage: every accepted or rejected change of model structure, append-only.

One JSON object per line in ``results/lineage.jsonl``: ``seq`` (1, 2, ... - no
timestamps, so reruns give the same bytes), ``model``, ``action``, ``what``, ``why``,
``metrics_before``, ``metrics_after``, ``accepted``, ``reason``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from thermid.errors import ConfigError
from thermid.ident.results import to_jsonable

DEFAULT_LINEAGE = Path("results/lineage.jsonl")


def read_lineage(path: str | Path = DEFAULT_LINEAGE) -> list[dict[str, Any]]:
    """All records, oldest first (empty if the file does not exist)."""
    p = Path(path)
    if not p.exists():
        return []
    out = []
    for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{p}, line {i}: not JSON ({exc})") from exc
    return out


def append_lineage(record: Mapping[str, Any], path: str | Path = DEFAULT_LINEAGE) -> dict:
    """Append one record with the next sequence number; returns what was written.

    Parameters
    ----------
    record : at least ``what``, ``why``, ``accepted``
    path : the JSON Lines file
    """
    for k in ("what", "why", "accepted"):
        if k not in record:
            raise ConfigError(f"lineage record needs {k!r}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    rec = {"seq": len(read_lineage(p)) + 1, **to_jsonable(dict(record))}
    with p.open("a", encoding="utf-8", newline="\n") as fh:
        fh.write(json.dumps(rec, sort_keys=True, allow_nan=False) + "\n")
    return rec


def format_lineage(records: list[dict[str, Any]]) -> str:
    """Plain-text table of the records."""
    lines = [f"{'seq':>3}  {'decision':8}  {'what':40}  why"]
    for r in records:
        dec = "accepted" if r.get("accepted") else "rejected"
        lines.append(f"{r['seq']:>3}  {dec:8}  {str(r['what'])[:40]:40}  {r['why']}")
    return "\n".join(lines)
