"""Parameter batches of a fit for the diagnosis: fitted values as (B,) arrays per day and
templates with candidate parameters added.

The diagnosis replays its days with :class:`thermid.ident.replay.DayReplay` (the same
replay the fitters use); these helpers turn a fit result's values (per-day ones as
``"name@day"``) into the parameter batches of :meth:`~thermid.ident.replay.DayReplay.simulate`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np


def param_arrays(values: Mapping[str, float], template, day_id: str,
                 overrides: Mapping[str, np.ndarray] | None = None, batch: int = 1
                 ) -> dict[str, np.ndarray]:
    """Parameter batch name -> (B,) for one day from fitted values.

    Parameters
    ----------
    values : result name -> value (``FitResult.values()``; per-day as ``"name@day"``)
    template : the fitter's :class:`~thermid.sim.parameters.ParameterSet`
    day_id : the day
    overrides : name -> (B,) replacing values
    batch : B [-]
    """
    out = {}
    for p in template.items_:
        key = f"{p.name}@{day_id}" if p.per_day else p.name
        out[p.name] = np.full(batch, float(values.get(key, values.get(p.name, p.value))))
    for k, v in dict(overrides or {}).items():
        out[k] = np.broadcast_to(np.asarray(v, dtype=float), (batch,)).copy()
    return out


def template_with(template, *params) -> object:
    """Template with parameters appended or (same name) replaced."""
    names = set(template)
    new = [p for p in params if p.name not in names]
    rep = [p for p in params if p.name in names]
    t = template.replaced(*rep) if rep else template
    return t.merged(new) if new else t


def fixed(p):
    """Copy of a parameter with ``vary=False``."""
    return replace(p, vary=False)


__all__ = ["fixed", "param_arrays", "template_with"]
