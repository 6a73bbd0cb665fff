"""Vehicle definitions: one folder per vehicle model, a vehicle is data, not code.

A vehicle folder ``<model>/`` (shipped in ``thermid/vehicles/`` or a user's, found through
``--vehicles-dir`` / ``THERMID_VEHICLES``, see :mod:`thermid.vehicles.spec`) holds

- ``vehicle.yaml``: geometry, nodes, heaters, supply air, loads, parameter priors and
  channels (:class:`thermid.vehicles.spec.VehicleSpec`);
- optionally ``channels.yaml``: the CAN buses (DBC file, id mask), the transmission
  parameters of every message (period, single-wire priority and source address) and the
  map from each canonical channel to its DBC signal(s) with the linear conversion
  ``canonical = physical * scale + offset``, and one DBC per bus;
- ``README.md`` documenting the numbers and every project-defined message.

Examples
--------
>>> from thermid.vehicles import load_vehicle_dbc, load_channel_map
>>> dbs = load_vehicle_dbc("volt_gen2")
>>> sorted(dbs)
['hs', 'sw']
>>> load_channel_map("volt_gen2")["buses"]["sw"]["id_mask"] == 0x03FFE000
True
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from thermid.errors import ConfigError
from thermid.vehicles.spec import find_vehicle_dir, vehicle_search_path

if TYPE_CHECKING:
    import cantools

__all__ = ["vehicle_dir", "load_channel_map", "load_vehicle_dbc", "available_vehicles"]

_ROOT = Path(__file__).resolve().parent


def available_vehicles(vehicles_dir: str | Path | None = None) -> list[str]:
    """Names of the vehicles found (user folders first, then those shipped with thermid):
    folders with a ``vehicle.yaml`` or a ``channels.yaml``."""
    return sorted({d.name for root in vehicle_search_path(vehicles_dir) if root.is_dir()
                   for d in root.iterdir()
                   if (d / "vehicle.yaml").is_file() or (d / "channels.yaml").is_file()})


def vehicle_dir(model: str) -> Path:
    """Folder of one vehicle model.

    Parameters
    ----------
    model : vehicle model name, a folder name on the vehicle search path
        (:func:`thermid.vehicles.spec.vehicle_search_path`; e.g. ``"volt_gen2"``)

    Returns
    -------
    Path of the folder.

    Raises
    ------
    ConfigError
        If no such vehicle model exists; the message lists the available ones.
    """
    return find_vehicle_dir(model)


def _channels_file(model: str) -> Path:
    path = vehicle_dir(model) / "channels.yaml"
    if not path.is_file():
        raise ConfigError(f"vehicle {model!r} has no CAN channel map ({path} missing): its "
                          "data come through logger mappings, not CAN logs; remove the can/ "
                          "folder or add a channels.yaml with its DBCs")
    return path


@lru_cache(maxsize=16)
def _load_channel_map_cached(model: str, mtime_ns: int) -> dict[str, Any]:
    path = _channels_file(model)
    with path.open(encoding="utf-8") as fh:
        cmap = yaml.safe_load(fh)
    _check_channel_map(cmap, path)
    return cmap


def load_channel_map(model: str) -> dict[str, Any]:
    """Read and check a vehicle's ``channels.yaml``.

    Parameters
    ----------
    model : vehicle model name (e.g. ``"volt_gen2"``)

    Returns
    -------
    dict with keys ``buses`` ({bus: {dbc, id_mask, ...}}), ``messages``
    ({bus: {message: {period_s [s], priority, source}}}), ``channels``
    ({canonical channel: {preferred: bus, sources: [{bus, message, signal, scale,
    offset}]}}) and ``counters``. A fresh copy each call; edit it freely.

    Raises
    ------
    ConfigError
        If the map references a bus, message or signal that its DBC does not define.
    """
    import copy

    path = _channels_file(model)
    return copy.deepcopy(_load_channel_map_cached(model, path.stat().st_mtime_ns))


@lru_cache(maxsize=16)
def _load_dbc_cached(path: str, mtime_ns: int) -> cantools.database.Database:
    # deferred on purpose: cantools imports python-can, which imports asammdf and sympy
    # (~0.8 s CPU), and every command that reads this package's vehicle files (fit,
    # validate, diagnose, report) would pay it without decoding a CAN frame
    import cantools

    return cantools.database.load_file(path, strict=True)


def load_vehicle_dbc(model: str) -> dict[str, cantools.database.Database]:
    """Load the DBC of every bus of a vehicle (strict cantools load).

    Parameters
    ----------
    model : vehicle model name (e.g. ``"volt_gen2"``)

    Returns
    -------
    dict bus name (``"hs"``, ``"sw"``) -> ``cantools.database.Database``. The databases
    are cached (keyed on path and modification time); do not modify them.
    """
    folder = vehicle_dir(model)
    cmap = _load_channel_map_cached(model, _channels_file(model).stat().st_mtime_ns)
    out = {}
    for bus, spec in cmap["buses"].items():
        path = folder / spec["dbc"]
        out[bus] = _load_dbc_cached(str(path), path.stat().st_mtime_ns)
    return out


def _check_channel_map(cmap: dict[str, Any], path: Path) -> None:
    """Check that every reference in a channel map resolves in its DBCs."""
    for key in ("buses", "messages", "channels"):
        if key not in cmap:
            raise ConfigError(f"{path}: missing top-level key {key!r}")
    dbs = {}
    for bus, spec in cmap["buses"].items():
        dbc = path.parent / spec["dbc"]
        if not dbc.is_file():
            raise ConfigError(f"{path}: bus {bus!r} names DBC {spec['dbc']!r}, which does not exist")
        dbs[bus] = _load_dbc_cached(str(dbc), dbc.stat().st_mtime_ns)

    def _signal(bus: str, message: str, signal: str, where: str) -> None:
        if bus not in dbs:
            raise ConfigError(f"{path}: {where}: unknown bus {bus!r}; buses: {sorted(dbs)}")
        try:
            msg = dbs[bus].get_message_by_name(message)
        except KeyError:
            raise ConfigError(f"{path}: {where}: message {message!r} not in the {bus} DBC") from None
        if signal not in {s.name for s in msg.signals}:
            raise ConfigError(f"{path}: {where}: signal {signal!r} not in message {message!r}")

    for bus, msgs in cmap["messages"].items():
        for name, spec in msgs.items():
            if bus not in dbs:
                raise ConfigError(f"{path}: messages: unknown bus {bus!r}")
            try:
                dbs[bus].get_message_by_name(name)
            except KeyError:
                raise ConfigError(f"{path}: messages: {name!r} not in the {bus} DBC") from None
            if not float(spec.get("period_s", 0)) > 0:
                raise ConfigError(f"{path}: messages: {bus}.{name} needs period_s > 0")
    for channel, spec in cmap["channels"].items():
        if not spec.get("sources"):
            raise ConfigError(f"{path}: channel {channel!r} has no sources")
        if spec.get("preferred") not in {s["bus"] for s in spec["sources"]}:
            raise ConfigError(f"{path}: channel {channel!r}: preferred bus is not one of its sources")
        for src in spec["sources"]:
            _signal(src["bus"], src["message"], src["signal"], f"channel {channel!r}")
            for extra in src.get("also_writes", []):
                _signal(src["bus"], src["message"], extra, f"channel {channel!r}")
            if src["message"] not in cmap["messages"].get(src["bus"], {}):
                raise ConfigError(f"{path}: channel {channel!r}: message {src['message']!r} has no period")
    for name, spec in cmap.get("counters", {}).items():
        _signal(spec["bus"], spec["message"], spec["signal"], f"counter {name!r}")
