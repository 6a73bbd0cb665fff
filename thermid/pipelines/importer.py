"""Build raw day folders (and their ``testday.yaml``) for trip files that come without one.

:func:`import_trips` takes logger exports (one per trip) and a column mapping, and lays
each trip out as ``<out>/<vehicle_id>/<test_day>/`` with the file (byte-identical copy)
in ``mapped/``, the mapping beside it (``mapped/<stem>.mapping.yaml``) and a
``testday.yaml`` naming it; :func:`thermid.pipelines.ingest.ingest_all` then ingests the
folders like any other day. Manifest fields a trip file cannot tell (site, heading,
set-point, occupants) are written when the caller gives them (``thermid import --site
--heading-deg --setpoint-c --occupants``) and left out otherwise; see
:mod:`thermid.data_schema.manifest` for what a fit must then leave out.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from thermid import atomic
from thermid.data_schema.manifest import TestDayManifest, load_manifest
from thermid.errors import ConfigError
from thermid.pipelines.readers.mapped import MAPPING_SUFFIX, load_mapping, read_mapped

__all__ = ["ImportedTrip", "import_trips", "parse_site", "trip_day_name"]


@dataclass(frozen=True)
class ImportedTrip:
    """One imported trip.

    Attributes
    ----------
    source : the trip file given
    day_dir : the day folder written
    test_day : its test-day id
    start_utc, end_utc : first and last sample (ISO, UTC)
    n_rows : rows of the file
    channels : canonical channels the mapping gives
    """

    source: str
    day_dir: Path
    test_day: str
    start_utc: str
    end_utc: str
    n_rows: int
    channels: tuple[str, ...]


def trip_day_name(start_local: pd.Timestamp, stem: str) -> str:
    """Test-day id of a trip: ``<local date>_<HHMM>_<file stem>`` with unsafe characters
    replaced by ``_`` (it names lake folders)."""
    safe = re.sub(r"[^A-Za-z0-9.+-]+", "_", stem).strip("_") or "trip"
    return f"{start_local:%Y-%m-%d_%H%M}_{safe}"


def parse_site(text: str) -> dict[str, Any]:
    """A site from ``"LAT,LON[,ALT_M[,NAME]]"`` (latitude and longitude [deg], north and
    east positive; altitude above sea level [m], default 0; name default
    ``"LAT,LON"``).

    >>> parse_site("52.52,13.40,34,Berlin")
    {'name': 'Berlin', 'latitude_deg': 52.52, 'longitude_deg': 13.4, 'altitude_m': 34.0}

    Raises
    ------
    ConfigError
        Not two to four comma-separated fields, or a number that does not parse.
    """
    parts = [x.strip() for x in str(text).split(",")]
    if not 2 <= len(parts) <= 4:
        raise ConfigError(f"--site {text!r}: give 'LAT,LON[,ALT_M[,NAME]]' (degrees, metres), "
                          "e.g. '52.52,13.40,34,Berlin'")
    try:
        lat, lon = float(parts[0]), float(parts[1])
        alt = float(parts[2]) if len(parts) > 2 and parts[2] else 0.0
    except ValueError:
        raise ConfigError(f"--site {text!r}: latitude, longitude and altitude must be numbers "
                          "(degrees, degrees, metres), e.g. '52.52,13.40,34,Berlin'") from None
    name = parts[3] if len(parts) > 3 and parts[3] else f"{parts[0]},{parts[1]}"
    return {"name": name, "latitude_deg": lat, "longitude_deg": lon, "altitude_m": alt}


def _atomic_text(path: Path, text: str) -> None:
    atomic.atomic_write_text(path, text)  # the user's umask, fsynced


def _atomic_copy(src: Path, dst: Path) -> None:
    def copy(fh) -> None:
        with open(src, "rb") as s:
            shutil.copyfileobj(s, fh)

    atomic.write_file(dst, copy)


def import_trips(files: Sequence[str | Path], mapping: str | Path, vehicle: str, out: str | Path,
                 *, vehicle_id: str | None = None, timezone: str | None = None,
                 start_local: str | None = None, scenario: str = "drive",
                 overwrite: bool = False, occupants: int | None = None,
                 setpoint_degC: float | None = None, site: str | Mapping[str, Any] | None = None,
                 heading_deg: float | None = None) -> list[ImportedTrip]:
    """Lay out trip files as raw day folders with a ``testday.yaml`` each.

    Parameters
    ----------
    files : trip files readable through ``mapping`` (one day folder per file)
    mapping : column mapping file (or built-in mapping name)
    vehicle : vehicle model (``vehicle_model`` of the manifest, e.g. ``"volt_gen2"``)
    out : raw-data root; days go to ``<out>/<vehicle_id>/<test_day>/``
    vehicle_id : vehicle id (default: ``vehicle``)
    timezone : IANA zone of the day (default: the mapping's ``time.tz``, else UTC)
    start_local : local start (``"YYYY-MM-DD HH:MM:SS"``) of files whose time column is
        elapsed seconds without an origin; written to the manifest's ``mappings`` entry
    scenario : the manifest's scenario
    overwrite : replace an existing day folder's files (else an existing folder whose
        ``testday.yaml`` differs is an error)
    occupants : number of occupants of every trip [-]; ``None`` (default): absent from
        the manifests (a fit leaves the occupant load out and says so)
    setpoint_degC : climate-control set-point of every trip [degC]; ``None``: absent (no
        set-point baseline)
    site : test site, ``"LAT,LON[,ALT_M[,NAME]]"`` [deg, deg, m] (:func:`parse_site`) or a
        mapping of :class:`~thermid.data_schema.manifest.Site` fields; ``None``: absent
        (no sun position)
    heading_deg : vehicle heading [deg], 0 = north, clockwise; ``None``: absent

    Returns
    -------
    list of :class:`ImportedTrip`, in input order

    Raises
    ------
    MappingError, ReaderError
        The mapping is invalid or a file does not fit it.
    ConfigError
        A file without absolute times and no ``start_local``; two files giving the same
        day; an existing different day folder without ``overwrite``.
    """
    m, msrc = load_mapping(mapping)
    vid = vehicle_id or vehicle
    known = {k: v for k, v in (("site", parse_site(site) if isinstance(site, str) else site),
                               ("heading_deg", heading_deg), ("occupants", occupants),
                               ("setpoint_degC", setpoint_degC)) if v is not None}
    if isinstance(known.get("site"), Mapping):
        known["site"] = dict(known["site"])
    unknown = [label for k, label in (("site", "site"), ("heading_deg", "heading"),
                                      ("setpoint_degC", "set-point"), ("occupants", "occupants"))
               if k not in known]
    tz = timezone or m.time.tz or "UTC"
    out = Path(out)
    plans: list[tuple[Path, dict[str, Any], ImportedTrip]] = []
    seen: dict[str, Path] = {}
    for f in files:
        p = Path(f)
        start = None
        if start_local is not None:
            t0 = pd.Timestamp(start_local)
            start = (t0.tz_localize(tz) if t0.tzinfo is None else t0).tz_convert("UTC")
        # by its file, so that an error in reading names the mapping file (a parsed
        # Mapping is only '<mapping>' to the reader)
        df, meta = read_mapped(p, msrc if Path(msrc).is_file() else m, tz=tz, start_utc=start)
        if "time_utc" not in df:
            raise ConfigError(f"{p}: its time column {m.time.label()} is elapsed time without "
                              "an origin; give start_local ('YYYY-MM-DD HH:MM:SS', --start) or "
                              f"time.origin in {msrc}")
        t_utc = pd.DatetimeIndex(df["time_utc"])
        first_local = t_utc[0].tz_convert(tz)
        test_day = trip_day_name(first_local, p.stem)
        if test_day in seen:
            raise ConfigError(f"{p} and {seen[test_day]} both give test day {test_day!r} "
                              "(same start minute and file name); rename one")
        seen[test_day] = p
        day_dir = out / vid / test_day
        rel_file = f"mapped/{p.name}"
        rel_map = f"mapped/{p.stem}{MAPPING_SUFFIX}"
        entry: Any = rel_map
        if start_local is not None:
            entry = {"mapping": rel_map, "start_local": first_local.strftime("%Y-%m-%d %H:%M:%S")}
        manifest = {
            "schema_version": 1, "vehicle_id": vid, "vehicle_model": vehicle,
            "test_day": test_day, "date": first_local.date().isoformat(), "timezone": tz,
            **known,
            "scenario": scenario, "mappings": {rel_file: entry},
            "notes": f"imported from {p.name} with mapping {Path(msrc).name}"
                     + (f"; {', '.join(unknown)} unknown" if unknown else ""),
        }
        TestDayManifest.model_validate(manifest)  # fails here, before anything is written
        chans = tuple(c for c in df.columns if c not in ("time_s", "time_utc"))
        plans.append((p, manifest, ImportedTrip(
            str(p), day_dir, test_day, t_utc[0].isoformat(), t_utc[-1].isoformat(),
            int(len(df)), chans)))
    mapping_text = (Path(msrc).read_text(encoding="utf-8-sig") if Path(msrc).is_file() else
                    yaml.safe_dump(m.model_dump(mode="json", by_alias=False), sort_keys=False,
                                   allow_unicode=True))
    for p, manifest, trip in plans:
        text = yaml.safe_dump(manifest, sort_keys=False, allow_unicode=True)
        mpath = trip.day_dir / "testday.yaml"
        if mpath.exists() and not overwrite:
            old = load_manifest(mpath).model_dump(mode="json")
            new = TestDayManifest.model_validate(manifest).model_dump(mode="json")
            if old != new:
                raise ConfigError(f"{trip.day_dir} exists with a different testday.yaml; pass "
                                  "overwrite=True (--overwrite) to replace it")
        _atomic_copy(p, trip.day_dir / "mapped" / p.name)
        _atomic_text(trip.day_dir / "mapped" / f"{p.stem}{MAPPING_SUFFIX}", mapping_text)
        _atomic_text(mpath, text)
    return [t for _p, _m, t in plans]
