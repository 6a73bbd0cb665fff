"""Where the testbench keeps each day's truth: ``<raw>/_truth/<vehicle>/<test_day>.json``,
beside the raw files a real test day would have (the one rule the writer and the readers
share; a leaf module, so that reading records pulls in no writer)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["TRUTH_FOLDER", "day_truth_path", "truth_path"]

TRUTH_FOLDER = "_truth"
"""Folder beside the vehicles' raw data where the testbench writes each day's truth."""


def truth_path(out_root: str | Path, vehicle_id: str, test_day: str) -> Path:
    """Where a day's testbench truth lives: ``<out_root>/_truth/<vehicle_id>/<test_day>.json``."""
    return Path(out_root) / TRUTH_FOLDER / vehicle_id / f"{test_day}.json"


def day_truth_path(day_dir: str | Path, vehicle_id: str, test_day: str) -> Path | None:
    """The truth record of the day ingested from ``day_dir`` (``<raw>/<vehicle>/<test_day>``,
    as its day report records it), ``None`` if there is none.

    A lake keeps the raw folder's path as it was at ingest; when the project has moved
    since (a clone, another machine), the same folder is looked for under the working
    directory by the path's trailing parts, longest first (``/old/proj/data/raw`` ->
    ``proj/data/raw``, ``data/raw``, ``raw``)."""
    raw = Path(day_dir).parent.parent
    candidates = [raw] + ([Path(*raw.parts[i:]) for i in range(1, len(raw.parts))] if raw.is_absolute() else [])
    for root in candidates:
        p = truth_path(root, vehicle_id, test_day)
        if p.is_file():
            return p
    return None
