"""Where the testbench keeps each day's truth: ``<raw>/_truth/<vehicle>/<test_day>.json``,
beside the raw files a real test day would have (the one rule the writer and the readers
share; a leaf module, so that reading records pulls in no writer)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["TRUTH_FOLDER", "truth_path"]

TRUTH_FOLDER = "_truth"
"""Folder beside the vehicles' raw data where the testbench writes each day's truth."""


def truth_path(out_root: str | Path, vehicle_id: str, test_day: str) -> Path:
    """Where a day's testbench truth lives: ``<out_root>/_truth/<vehicle_id>/<test_day>.json``."""
    return Path(out_root) / TRUTH_FOLDER / vehicle_id / f"{test_day}.json"
