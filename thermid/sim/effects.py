"""Effects: the unit of model structure (docs/architecture.md, contract 1).

An :class:`Effect` is one named heat-flow term of a node energy balance, Eq. (3.1)-(3.3),
(3.13), (3.21): which node it heats, the input channels and node temperatures it reads,
its parameters, and a numpy function evaluating the heat flow [W] for a *batch* of
parameter sets at once. Built-in effects also carry ``kernel_code``: the index of their
compiled implementation in :mod:`thermid.sim.kernel`; the numpy function must give the
same result (tested for every built-in).

A user adds physics without editing the package::

    # my_effects.py
    from thermid.sim.effects import Effect, register_effect
    from thermid.sim.parameters import Parameter

    @register_effect
    def seat_heater() -> Effect:
        def q(p, x, u):
            return {"interior_mass": p["P_seat_W"] * u["seat_heater_on"]}
        return Effect("seat_heater", "electric seat heaters heat the seats",
                      "interior_mass", inputs=("seat_heater_on",), parameters=(
                          Parameter("P_seat_W", 100.0, "W", 0.0, 500.0),),
                      heat_flow=q, sign=+1, form="P_seat * on")

and ``load_effect_file("my_effects.py")`` (or ``thermid extend --effect-file``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from thermid.errors import EffectError
from thermid.sim.parameters import Parameter

NODES: tuple[str, ...] = (
    "cabin_air",
    "interior_mass",
    "walls",
    "coolant",
    "heater_loop",
    "catalyst",
    "battery",
)
"""Thermal nodes of the whole-vehicle model, in state order."""

HeatFlowFn = Callable[
    [Mapping[str, np.ndarray], Mapping[str, np.ndarray], Mapping[str, np.ndarray]],
    Mapping[str, np.ndarray],
]
"""``heat_flow(params, temps_degC, inputs) -> {node: W}``; every array has shape (B,)."""


@dataclass(frozen=True)
class Effect:
    """One heat-flow term.

    Attributes
    ----------
    name : registry key, e.g. ``"solar_glass"``
    description : one line of physics
    node : node the effect heats (positive flow = into this node); an effect that moves
        heat between two nodes returns both entries from ``heat_flow``
    inputs : input channels it reads (canonical names or model-derived inputs)
    parameters : its parameters (value, unit, bounds, vary)
    heat_flow : numpy implementation on a batch; returns {node: W (B,)}
    sign : expected sign of the flow into ``node`` (+1 gain, -1 loss, 0 either)
    form : formula in words, e.g. ``"alpha_m tau_g sum(G' A_g)"``
    equation : thesis equation, e.g. ``"Eq. (3.10)"``
    kernel_code : index of the compiled fast path, ``None`` for numpy-only effects
    kind : ``"heat"`` for a heat flow, ``"sensor"`` for a measurement effect (lag)
    """

    name: str
    description: str
    node: str
    inputs: tuple[str, ...] = ()
    parameters: tuple[Parameter, ...] = ()
    heat_flow: HeatFlowFn | None = None
    sign: int = 0
    form: str = ""
    equation: str = ""
    kernel_code: int | None = None
    kind: str = "heat"
    origin: str = field(default="thermid", compare=False)

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise EffectError(f"effect name {self.name!r} must be an identifier")
        if self.node not in NODES:
            raise EffectError(f"effect {self.name}: node {self.node!r} not one of {NODES}")
        if self.kind not in ("heat", "sensor"):
            raise EffectError(f"effect {self.name}: kind must be 'heat' or 'sensor'")
        if self.kind == "heat" and self.heat_flow is None:
            raise EffectError(f"effect {self.name}: a heat effect needs a heat_flow function")

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def evaluate(
        self,
        params: Mapping[str, np.ndarray],
        temps_degC: Mapping[str, np.ndarray],
        inputs: Mapping[str, np.ndarray],
    ) -> dict[str, np.ndarray]:
        """Evaluate the numpy heat flow, checking inputs; returns {node: W (B,)}."""
        missing = [c for c in self.inputs if c not in inputs]
        if missing:
            raise EffectError(
                f"effect {self.name} needs input channels {missing}; available: {sorted(inputs)}"
            )
        assert self.heat_flow is not None
        out = self.heat_flow(params, temps_degC, inputs)
        bad = set(out) - set(NODES)
        if bad:
            raise EffectError(f"effect {self.name} returned heat for unknown nodes {sorted(bad)}")
        return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}

    def describe(self) -> dict:
        """JSON-ready description (no function objects)."""
        return {
            "name": self.name,
            "description": self.description,
            "node": self.node,
            "inputs": list(self.inputs),
            "parameters": [p.to_dict() for p in self.parameters],
            "sign": self.sign,
            "form": self.form,
            "equation": self.equation,
            "compiled": self.kernel_code is not None,
            "kind": self.kind,
            "origin": self.origin,
        }


_REGISTRY: dict[str, Effect] = {}
_CURRENT_ORIGIN = ["thermid"]  # origin given to effects registered right now (a user file path)


def register_effect(obj: Effect | Callable[[], Effect]) -> Effect | Callable[[], Effect]:
    """Add an effect (or a zero-argument factory returning one) to the registry.

    Usable as a decorator on a factory. Re-registering a name replaces the earlier entry
    only if it comes from the same origin; a user effect cannot shadow a built-in.
    """
    eff = obj() if callable(obj) and not isinstance(obj, Effect) else obj
    if not isinstance(eff, Effect):
        raise EffectError(f"register_effect expects an Effect, got {type(eff).__name__}")
    if eff.origin == "thermid" and _CURRENT_ORIGIN[-1] != "thermid":
        object.__setattr__(eff, "origin", _CURRENT_ORIGIN[-1])
    old = _REGISTRY.get(eff.name)
    if old is not None and old.origin != eff.origin:
        raise EffectError(
            f"effect {eff.name!r} already registered by {old.origin}; choose another name"
        )
    _REGISTRY[eff.name] = eff
    return obj


def get_effect(name: str) -> Effect:
    """Look up a registered effect by name; the error lists the known ones."""
    _ensure_builtins()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise EffectError(f"unknown effect {name!r}; registered: {sorted(_REGISTRY)}") from None


def registered_effects() -> dict[str, Effect]:
    """All registered effects, by name (sorted)."""
    _ensure_builtins()
    return dict(sorted(_REGISTRY.items()))


def load_effect_file(path: str | Path) -> list[Effect]:
    """Import a user's Python file and return the effects it registered.

    The file is imported under a private module name derived from its path, so it can
    live anywhere; effects it registers are tagged with their origin (the file path).
    """
    _ensure_builtins()
    p = Path(path).resolve()
    if not p.is_file():
        raise EffectError(f"effect file {p} does not exist")
    digest = hashlib.sha256(str(p).encode() + p.read_bytes()).hexdigest()[:12]
    modname = f"thermid_user_effects_{digest}"
    if modname in sys.modules:  # same file, same content: already loaded
        return [e for e in _REGISTRY.values() if e.origin == str(p)]
    # a changed file replaces the effects it registered before
    for name in [n for n, e in _REGISTRY.items() if e.origin == str(p)]:
        del _REGISTRY[name]
    before = set(_REGISTRY)
    spec = importlib.util.spec_from_file_location(modname, p)
    if spec is None or spec.loader is None:
        raise EffectError(f"cannot import effect file {p}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    _CURRENT_ORIGIN.append(str(p))
    try:
        spec.loader.exec_module(module)
    except EffectError:
        sys.modules.pop(modname, None)
        raise
    except Exception as exc:  # a user's file may fail in any way; say where
        sys.modules.pop(modname, None)
        raise EffectError(f"effect file {p} failed to import: {exc!r}") from exc
    finally:
        _CURRENT_ORIGIN.pop()
    new = [n for n in _REGISTRY if n not in before]
    if not new:
        raise EffectError(f"effect file {p} registered no effect (use @register_effect)")
    return [_REGISTRY[n] for n in new]


def _ensure_builtins() -> None:
    if "supply_air" not in _REGISTRY:
        from thermid.sim import builtin_effects  # noqa: F401  (registers on import)
