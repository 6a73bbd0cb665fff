"""Model parameters as objects: value, unit, bounds, free or fixed (lmfit style).

A :class:`Parameter` is immutable; fitting returns new ones with ``stderr`` and the
95 % interval filled in. A :class:`ParameterSet` is an ordered, name-keyed collection
with helpers to move between objects and the flat vectors optimisers work on.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from thermid.errors import ConfigError


@dataclass(frozen=True)
class Parameter:
    """One model parameter.

    Attributes
    ----------
    name : unique name, e.g. ``"C_i"``
    value : current value, in ``unit``
    unit : SI unit string, e.g. ``"J/K"``, ``"W/K"``, ``"-"``
    min, max : bounds the physics requires (``C > 0``) or the user sets
    vary : ``True`` if free in a fit, ``False`` if held fixed
    per_day : ``True`` if the parameter takes one value per test day (initial states)
    description : one line saying what it is
    stderr : standard error after a fit, ``None`` if none could be computed
    ci95 : (low, high) 95 % interval after a fit, ``None`` if none could be computed
    init_value : value before the fit, ``None`` if never fitted
    """

    name: str
    value: float
    unit: str
    min: float = -math.inf
    max: float = math.inf
    vary: bool = True
    per_day: bool = False
    description: str = ""
    stderr: float | None = None
    ci95: tuple[float, float] | None = None
    init_value: float | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ConfigError(f"parameter name {self.name!r} must be a Python identifier")
        if self.min > self.max:
            raise ConfigError(f"parameter {self.name}: min {self.min} > max {self.max}")
        if not (self.min <= self.value <= self.max):
            raise ConfigError(
                f"parameter {self.name}: value {self.value} {self.unit} outside bounds "
                f"[{self.min}, {self.max}]"
            )

    def with_value(self, value: float, **changes: Any) -> Parameter:
        """Return a copy holding ``value`` (clipped to the bounds) and any other changes."""
        v = float(min(max(value, self.min), self.max))
        return replace(self, value=v, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (infinite bounds become ``None``)."""
        def fin(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "name": self.name,
            "value": float(self.value),
            "unit": self.unit,
            "min": fin(self.min),
            "max": fin(self.max),
            "vary": self.vary,
            "per_day": self.per_day,
            "description": self.description,
            "stderr": fin(self.stderr),
            "ci95": None if self.ci95 is None else [float(self.ci95[0]), float(self.ci95[1])],
            "init_value": fin(self.init_value),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Parameter:
        """Inverse of :meth:`to_dict`."""
        return cls(
            name=d["name"],
            value=float(d["value"]),
            unit=d.get("unit", "-"),
            min=-math.inf if d.get("min") is None else float(d["min"]),
            max=math.inf if d.get("max") is None else float(d["max"]),
            vary=bool(d.get("vary", True)),
            per_day=bool(d.get("per_day", False)),
            description=d.get("description", ""),
            stderr=d.get("stderr"),
            ci95=None if d.get("ci95") is None else (float(d["ci95"][0]), float(d["ci95"][1])),
            init_value=d.get("init_value"),
        )


@dataclass(frozen=True)
class ParameterSet(Mapping[str, Parameter]):
    """Ordered, immutable mapping name -> :class:`Parameter`."""

    items_: tuple[Parameter, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        names = [p.name for p in self.items_]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ConfigError(f"duplicate parameter names: {sorted(dup)}")

    @classmethod
    def of(cls, params: Iterable[Parameter]) -> ParameterSet:
        return cls(tuple(params))

    def __getitem__(self, name: str) -> Parameter:
        for p in self.items_:
            if p.name == name:
                return p
        raise KeyError(f"no parameter {name!r}; known: {[p.name for p in self.items_]}")

    def __iter__(self) -> Iterator[str]:
        return (p.name for p in self.items_)

    def __len__(self) -> int:
        return len(self.items_)

    @property
    def free(self) -> tuple[Parameter, ...]:
        """The parameters with ``vary=True``, in order."""
        return tuple(p for p in self.items_ if p.vary)

    def values(self) -> dict[str, float]:  # type: ignore[override]
        """Name -> value of every parameter."""
        return {p.name: p.value for p in self.items_}

    def free_vector(self) -> np.ndarray:
        """Values of the free parameters as a float64 vector."""
        return np.array([p.value for p in self.free], dtype=np.float64)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bounds of the free parameters."""
        lo = np.array([p.min for p in self.free], dtype=np.float64)
        hi = np.array([p.max for p in self.free], dtype=np.float64)
        return lo, hi

    def with_free_vector(self, x: np.ndarray) -> ParameterSet:
        """New set whose free parameters take the values of ``x`` (order of :attr:`free`)."""
        it = iter(np.asarray(x, dtype=np.float64).tolist())
        return ParameterSet(tuple(p.with_value(next(it)) if p.vary else p for p in self.items_))

    def updated(self, **values: float) -> ParameterSet:
        """New set with the named parameters' values replaced."""
        unknown = set(values) - set(self)
        if unknown:
            raise ConfigError(f"unknown parameters {sorted(unknown)}; known: {list(self)}")
        return ParameterSet(
            tuple(p.with_value(values[p.name]) if p.name in values else p for p in self.items_)
        )

    def replaced(self, *params: Parameter) -> ParameterSet:
        """New set with whole Parameter objects replaced (matched by name)."""
        by = {p.name: p for p in params}
        return ParameterSet(tuple(by.get(p.name, p) for p in self.items_))

    def merged(self, other: Iterable[Parameter]) -> ParameterSet:
        """New set with ``other``'s parameters appended (names must not clash)."""
        return ParameterSet(self.items_ + tuple(other))

    def to_list(self) -> list[dict[str, Any]]:
        return [p.to_dict() for p in self.items_]

    @classmethod
    def from_list(cls, rows: Iterable[Mapping[str, Any]]) -> ParameterSet:
        return cls(tuple(Parameter.from_dict(r) for r in rows))
