"""Which testbench vehicle a lake's days came from, read back from their truth records.

The testbench writes each day's truth to ``<raw>/_truth/<vehicle>/<test_day>.json``
(:func:`thermid.testbench.writers.manifest.write_truth`) beside the raw files a real test
day would have. A lake's day report records the raw folder it was ingested from
(``day_dir``), so the records of a lake's days are found without any other setting. A
day without one is a real day (or one whose truth was not kept): nothing downstream may
then invent a truth for it. Chapter 5 replays its recommendations on the truth vehicle
only for days that have records (:func:`lake_truth_vehicle`).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermid.errors import ConfigError
from thermid.testbench.truth_layout import day_truth_path

if TYPE_CHECKING:
    from thermid.pipelines.lake import DayKey

__all__ = ["TruthRecord", "TruthVehicle", "lake_truth_records", "lake_truth_vehicle", "replay_truth"]


@dataclass(frozen=True)
class TruthRecord:
    """One day's testbench truth record.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    path : the record file
    record : its JSON content
    """

    day_id: str
    path: Path
    record: dict[str, Any]


def lake_truth_records(lake: str | Path, vehicle: str | None = None) -> list[TruthRecord]:
    """The truth records of the lake's days (of ``vehicle`` only, when given), found
    beside each day's raw data (``<day_dir>/../../_truth``, also under the working
    directory when the project has moved: :func:`~thermid.testbench.truth_layout.day_truth_path`);
    days without one are left out, so a lake of real days gives ``[]``. A missing lake
    gives ``[]``.

    Raises
    ------
    ConfigError
        A record that is not valid JSON (names the file).
    """
    out = []
    for key, day_dir in _day_dirs(lake, vehicle):
        p = day_truth_path(day_dir, key.vehicle, key.test_day)
        if p is None:
            continue
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise ConfigError(f"{p}: line {e.lineno}: testbench truth record is not valid JSON ({e.msg})") from e
        out.append(TruthRecord(f"{key.vehicle}/{key.test_day}", p, rec))
    return out


@dataclass(frozen=True)
class TruthVehicle:
    """The testbench vehicle a set of truth records describes (one fleet vehicle).

    Attributes
    ----------
    vehicle_id : fleet vehicle id
    fleet_seed : seed of its fleet [-]
    hidden_effects : the hidden effects of most of its days (sorted names)
    n_records : records read
    n_other_effects : records whose hidden effects differ from ``hidden_effects``
    rich_days : records of days whose cabin is the rich truth (:mod:`thermid.testbench.rich_truth`)
    folder : the records' folder
    """

    vehicle_id: str
    fleet_seed: int
    hidden_effects: tuple[str, ...]
    n_records: int
    n_other_effects: int
    rich_days: int
    folder: str

    def model(self):
        """The truth vehicle as a :class:`~thermid.sim.model.VehicleModel`: the fleet
        vehicle's parameters with the :mod:`thermid.sim` part of its hidden effects (the
        rich cabin's structure and effects are not in :mod:`thermid.sim`)."""
        from thermid.testbench.hidden_effects import apply_hidden_effects
        from thermid.testbench.truth import FleetVehicle

        a = apply_hidden_effects(self.hidden_effects)
        return FleetVehicle(self.vehicle_id, self.fleet_seed).model(
            a.sim_effects, parameters=a.parameters, parameter_scale=a.parameter_scale)

    def describe(self) -> str:
        """One line: which vehicle, which effects, from how many records where."""
        eff = ", ".join(self.hidden_effects) or "none"
        notes = []
        if self.n_other_effects:
            notes.append(f"{self.n_other_effects} of its days had other hidden effects")
        if self.rich_days:
            notes.append(f"{self.rich_days} rich-truth days: their cabin structure is not replayed")
        extra = f"; {'; '.join(notes)}" if notes else ""
        return (f"testbench vehicle {self.vehicle_id} (fleet seed {self.fleet_seed}; hidden effects {eff}), "
                f"from {self.n_records} truth records in {self.folder}{extra}")


def _day_dirs(lake: str | Path, vehicle: str | None) -> list[tuple[DayKey, str]]:
    """``(day key, raw day folder)`` of the lake's committed days (of ``vehicle`` only, when
    given) whose day report names the folder it was ingested from."""
    from thermid.pipelines.lake import list_days, read_day_report

    root = Path(lake)
    if not root.is_dir():
        return []
    out = []
    for key in list_days(root):
        if vehicle is not None and key.vehicle != vehicle:
            continue
        try:
            day_dir = read_day_report(root, key.vehicle, key.test_day).get("day_dir")
        except (FileNotFoundError, json.JSONDecodeError):
            continue
        if day_dir:
            out.append((key, str(day_dir)))
    return out


def _vehicle_of(rec: TruthRecord) -> tuple[str, int] | None:
    v = rec.record.get("vehicle")
    if not isinstance(v, dict) or "fleet_seed" not in v or rec.record.get("vehicle_model"):
        return None  # another testbench car (the BEV records its own vehicle model)
    return str(v.get("vehicle_id", rec.day_id.split("/")[0])), int(v["fleet_seed"])


def lake_truth_vehicle(lake: str | Path, vehicle: str) -> tuple[TruthVehicle | None, str]:
    """The Volt fleet vehicle ``vehicle``'s lake days were simulated from, and why not.

    Returns
    -------
    ``(TruthVehicle, "")`` when the vehicle's days carry Volt fleet truth records, else
    ``(None, reason)``: no records (real days, or a missing lake), records of another
    testbench car, or records of more than one fleet vehicle under this id.
    """
    recs = lake_truth_records(lake, vehicle)
    if not recs:
        gone = sorted(d for _, d in _day_dirs(lake, vehicle) if not Path(d).is_dir())
        where = (f"; their day reports name raw folders that are gone ({gone[0]}"
                 f"{f' and {len(gone) - 1} more' if len(gone) > 1 else ''}): if the project moved, "
                 "re-ingest the days" if gone else "")
        return None, f"no testbench truth records for {vehicle}'s days in {Path(lake).as_posix()} (real data{where})"
    cars = {_vehicle_of(r) for r in recs}
    if None in cars:
        return None, (f"{vehicle}'s truth records describe another testbench car than the Volt fleet "
                      f"({recs[0].path.as_posix()})")
    if len(cars) > 1:
        raise ConfigError(f"{vehicle}: its days' truth records name different fleet vehicles {sorted(cars)} "
                          f"({recs[0].path.parent.as_posix()}); one id must be one car")
    (vid, seed), = cars
    sets = Counter(tuple(sorted(str(x) for x in r.record.get("hidden_effects") or [])) for r in recs)
    effects, n = sorted(sets.items(), key=lambda kv: (-kv[1], kv[0]))[0]
    rich = sum(1 for r in recs if "truth_structure" in r.record)
    return TruthVehicle(vid, seed, effects, len(recs), len(recs) - n, rich,
                        _shown(recs[0].path.parent)), ""


def _shown(folder: Path) -> str:
    """``folder`` relative to the working directory when inside it (outputs that name it
    stay the same bytes wherever the project is cloned), else absolute."""
    try:
        return folder.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return folder.as_posix()


def replay_truth(lake: str | Path, vehicle: str, truth: bool | None = None, *, fleet_seed: int = 0):
    """``(truth model or None, where it comes from)`` to replay ``vehicle``'s Chapter 5
    recommendations on (``thermid optimize`` / ``montecarlo --truth/--no-truth``).

    ``truth`` ``None`` (the default): the testbench vehicle the lake's truth records of
    ``vehicle``'s days describe (:func:`lake_truth_vehicle`), none for real days. ``True``:
    those records' vehicle if there are any, else the demo fleet's vehicle of that id
    (``fleet_seed``, the demo's hidden effects). ``False``: none."""
    from thermid.testbench.fleet import DEMO_EFFECTS

    if truth is False:
        return None, "none (--no-truth)"
    tv, why = lake_truth_vehicle(lake, vehicle)
    if tv is not None:
        return tv.model(), tv.describe()
    if truth is None:
        return None, (f"none: {why}; the promises stand alone (--truth replays on the demo fleet's "
                      "vehicle of that id)")
    tv = TruthVehicle(vehicle, fleet_seed, tuple(DEMO_EFFECTS), 0, 0, 0, "")
    return tv.model(), (f"the demo fleet's testbench vehicle {vehicle} (fleet seed {fleet_seed}; hidden "
                        f"effects {', '.join(DEMO_EFFECTS)}), as --truth asks; {why}")
