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
The type and the registry are in :mod:`thermid.sim.effect_base`; importing this module
registers the built-ins (:mod:`thermid.sim.builtin_effects`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

from thermid.errors import EffectError
from thermid.sim import builtin_effects  # noqa: F401 - registers the built-in effects on import
from thermid.sim.effect_base import (
    _CURRENT_ORIGIN,
    _REGISTRY,
    NODES,
    Effect,
    HeatFlowFn,
    register_effect,
)


def get_effect(name: str) -> Effect:
    """Look up a registered effect by name; the error lists the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise EffectError(f"unknown effect {name!r}; registered: {sorted(_REGISTRY)}") from None


def registered_effects() -> dict[str, Effect]:
    """All registered effects, by name (sorted)."""
    return dict(sorted(_REGISTRY.items()))


def load_effect_file(path: str | Path) -> list[Effect]:
    """Import a user's Python file and return the effects it registered.

    The file is imported under a private module name derived from its path, so it can
    live anywhere; effects it registers are tagged with their origin (the file path).
    """
    p = Path(path).resolve()
    if not p.is_file():
        raise EffectError(f"effect file {p} does not exist")
    digest = hashlib.sha256(str(p).encode() + p.read_bytes()).hexdigest()[:12]
    modname = f"thermid_user_effects_{digest}"
    if modname in sys.modules:  # same file, same content: already loaded
        effs = list(getattr(sys.modules[modname], "_thermid_effects", ()))
        for e in effs:  # in use again if another file of the same name was loaded since
            _REGISTRY[e.name] = e
        return effs
    # a changed file replaces the effects it registered before
    for name in [n for n, e in _REGISTRY.items() if e.origin == str(p)]:
        del _REGISTRY[name]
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
    new = [e for e in _REGISTRY.values() if e.origin == str(p)]
    if not new:
        sys.modules.pop(modname, None)
        raise EffectError(f"effect file {p} registered no effect (use @register_effect)")
    module._thermid_effects = tuple(new)
    return new


__all__ = ["NODES", "Effect", "HeatFlowFn", "get_effect", "load_effect_file", "register_effect",
           "registered_effects"]
