"""A small unit table: convert source units into the canonical units of the catalogue.

Each entry maps a (normalised) source unit to ``(canonical unit, function)``. Fuel
volume flows need a density, passed as ``density_kg_m3``.

=============  ===========  ==========================================
source unit    canonical    conversion
=============  ===========  ==========================================
degC, C, °C    degC         x
degF, F, °F    degC         (x - 32) * 5/9
K              degC         x - 273.15
m/s            m/s          x
km/h, kph      m/s          x / 3.6
mph            m/s          x * 0.44704
W, kW          W            x, x * 1000
W/m2, kW/m2    W/m2         x, x * 1000
Pa, kPa, hPa,  Pa           x, *1e3, *1e2, *1e2, *133.322, *6894.76
mbar, mmHg,
psi, inH2O                  inH2O: *249.089
%, frac        -            x / 100, x
kg/s, g/s      kg/s         x, x / 1000
ccps, cc/s,    kg/s         x * 1e-6 * density, /1000/3600*density
L/h, mL/s                   mL/s: x * 1e-6 * density
s, ms, min, h  s            x, /1000, *60, *3600
rpm, V, A      (same)       x
=============  ===========  ==========================================
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from thermid.errors import ConfigError

_DEG = ("°", "\ufffd", "º", "deg ", "deg")


def normalise_unit(unit: str) -> str:
    """Canonical spelling of a unit string (``"Deg C"`` -> ``"degC"``, ``"kW/m^2"`` -> ``"kW/m2"``)."""
    u = unit.strip()
    for d in ("°", "\ufffd", "º"):
        u = u.replace(d, "deg")
    u = u.replace("^", "").replace("²", "2").replace(" ", "")
    low = u.lower()
    aliases = {
        "degc": "degC", "c": "degC", "celsius": "degC", "oc": "degC",
        "degf": "degF", "f": "degF", "fahrenheit": "degF", "of": "degF",
        "k": "K", "kelvin": "K",
        "m/s": "m/s", "mps": "m/s", "km/h": "km/h", "kph": "km/h", "kmh": "km/h", "mph": "mph",
        "w": "W", "kw": "kW", "w/m2": "W/m2", "kw/m2": "kW/m2",
        "pa": "Pa", "kpa": "kPa", "hpa": "hPa", "mbar": "mbar", "mmhg": "mmHg", "psi": "psi",
        "inh2o": "inH2O",
        "%": "%", "pct": "%", "percent": "%", "frac": "-", "-": "-", "": "-", "1": "-",
        "kg/s": "kg/s", "g/s": "g/s", "ccps": "ccps", "cc/s": "ccps", "ml/s": "ccps",
        "l/h": "L/h", "lph": "L/h",
        "s": "s", "sec": "s", "ms": "ms", "min": "min", "h": "h", "hr": "h",
        "rpm": "rpm", "v": "V", "a": "A", "m": "m", "mm": "mm",
    }
    return aliases.get(low, u)


_TABLE: dict[str, tuple[str, Callable[..., np.ndarray]]] = {
    "degC": ("degC", lambda x, **k: x),
    "degF": ("degC", lambda x, **k: (x - 32.0) * 5.0 / 9.0),
    "K": ("degC", lambda x, **k: x - 273.15),
    "m/s": ("m/s", lambda x, **k: x),
    "km/h": ("m/s", lambda x, **k: x / 3.6),
    "mph": ("m/s", lambda x, **k: x * 0.44704),
    "W": ("W", lambda x, **k: x),
    "kW": ("W", lambda x, **k: x * 1000.0),
    "W/m2": ("W/m2", lambda x, **k: x),
    "kW/m2": ("W/m2", lambda x, **k: x * 1000.0),
    "Pa": ("Pa", lambda x, **k: x),
    "kPa": ("Pa", lambda x, **k: x * 1e3),
    "hPa": ("Pa", lambda x, **k: x * 1e2),
    "mbar": ("Pa", lambda x, **k: x * 1e2),
    "mmHg": ("Pa", lambda x, **k: x * 133.322387415),
    "psi": ("Pa", lambda x, **k: x * 6894.757293168),
    "inH2O": ("Pa", lambda x, **k: x * 249.08891),
    "%": ("-", lambda x, **k: x / 100.0),
    "-": ("-", lambda x, **k: x),
    "kg/s": ("kg/s", lambda x, **k: x),
    "g/s": ("kg/s", lambda x, **k: x / 1000.0),
    "ccps": ("kg/s", lambda x, *, density_kg_m3, **k: x * 1e-6 * density_kg_m3),
    "L/h": ("kg/s", lambda x, *, density_kg_m3, **k: x * 1e-3 / 3600.0 * density_kg_m3),
    "s": ("s", lambda x, **k: x),
    "ms": ("s", lambda x, **k: x / 1000.0),
    "min": ("s", lambda x, **k: x * 60.0),
    "h": ("s", lambda x, **k: x * 3600.0),
    "rpm": ("rpm", lambda x, **k: x),
    "V": ("V", lambda x, **k: x),
    "A": ("A", lambda x, **k: x),
    "m": ("m", lambda x, **k: x),
    "mm": ("m", lambda x, **k: x / 1000.0),
}

VOLUME_FLOW_UNITS = frozenset({"ccps", "L/h"})
"""Units that need ``density_kg_m3`` to become a mass flow."""


def known_units() -> list[str]:
    """Every source unit the table converts."""
    return sorted(_TABLE)


def canonical_unit(unit: str) -> str:
    """Canonical unit a source unit converts into (``"mph"`` -> ``"m/s"``)."""
    u = normalise_unit(unit)
    if u not in _TABLE:
        raise ConfigError(f"unknown unit {unit!r}; known: {known_units()}")
    return _TABLE[u][0]


def convert(values, unit: str, *, to: str | None = None,
            density_kg_m3: float | None = None) -> np.ndarray:
    """Convert ``values`` from ``unit`` into the canonical unit.

    Parameters
    ----------
    values : array-like in ``unit``
    unit : source unit (any spelling :func:`normalise_unit` knows)
    to : expected canonical unit; a mismatch raises (``"degF"`` cannot become ``"W"``)
    density_kg_m3 : fluid density [kg m⁻³], required for volume flows (``ccps``, ``L/h``)

    Returns
    -------
    ndarray of float64 in the canonical unit

    Raises
    ------
    ConfigError
        Unknown unit, impossible target, or missing density.
    """
    u = normalise_unit(unit)
    if to is not None and u == normalise_unit(to) and u not in VOLUME_FLOW_UNITS:
        return np.asarray(values, dtype=float)
    if u not in _TABLE:
        raise ConfigError(f"unknown unit {unit!r}; known: {known_units()}")
    target, fn = _TABLE[u]
    if to is not None and normalise_unit(to) != target and to != target:
        raise ConfigError(f"unit {unit!r} converts to {target!r}, not to {to!r}")
    if u in VOLUME_FLOW_UNITS and density_kg_m3 is None:
        raise ConfigError(f"unit {unit!r} is a volume flow: give density_kg_m3 to get kg/s")
    x = np.asarray(values, dtype=float)
    return fn(x, density_kg_m3=density_kg_m3)
