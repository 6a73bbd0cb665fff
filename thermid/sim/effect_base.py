"""The effect type and its registry (docs/architecture.md, contract 1).

:class:`Effect` and :func:`register_effect` live here, below both
:mod:`thermid.sim.builtin_effects` (which registers the built-in effects) and
:mod:`thermid.sim.effects` (the public entry: lookup and user files, with the built-ins
registered), so neither imports the other's importer.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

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
        self.check_inputs(inputs)
        return self.heat_flows(params, temps_degC, inputs)

    def check_inputs(self, inputs: Mapping[str, np.ndarray]) -> None:
        """Raise :class:`EffectError` naming the input channels ``inputs`` lacks."""
        missing = [c for c in self.inputs if c not in inputs]
        if missing:
            raise EffectError(
                f"effect {self.name} needs input channels {missing}; available: {sorted(inputs)}"
            )

    def heat_flows(
        self,
        params: Mapping[str, np.ndarray],
        temps_degC: Mapping[str, np.ndarray],
        inputs: Mapping[str, np.ndarray],
    ) -> dict[str, np.ndarray]:
        """The numpy heat flow {node: W} for inputs already checked (:meth:`check_inputs`;
        a stepping loop whose input keys never change checks them once)."""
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

    Usable as a decorator on a factory. A user effect cannot shadow a built-in (nor a
    built-in a user effect). A user effect file may replace an effect of the same name from
    another user file: the file loaded last is the one in use (a fit records its plug-in
    files by content hash and reloads them when it is rebuilt,
    :mod:`thermid.ident.provenance`), so one process can diagnose two lakes whose
    proposals share a name.
    """
    eff = obj() if callable(obj) and not isinstance(obj, Effect) else obj
    if not isinstance(eff, Effect):
        raise EffectError(f"register_effect expects an Effect, got {type(eff).__name__}")
    if eff.origin == "thermid" and _CURRENT_ORIGIN[-1] != "thermid":
        object.__setattr__(eff, "origin", _CURRENT_ORIGIN[-1])
    old = _REGISTRY.get(eff.name)
    if old is not None and old.origin != eff.origin and "thermid" in (old.origin, eff.origin):
        raise EffectError(
            f"effect {eff.name!r} already registered by {old.origin}; choose another name"
        )
    _REGISTRY[eff.name] = eff
    return obj
