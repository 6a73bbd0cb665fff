"""Compare: model against measurement for one or many days, per channel.

Two predictions, never mixed:

* ``free_run`` - the model simulated over the whole day from its initial states, driven
  only by the measured inputs (what a simulation study sees);
* ``k_step`` - every ``k`` samples the measured states are reset to the measurement and
  the model predicts ``k`` samples ahead (``problem.simulate_k_step``); with ``k``
  samples of ``dt`` this is a ``k dt`` [s] ahead prediction.

Metrics per day, channel and mode come from
:func:`thermid.metrics.channel_metrics`: fit % (MATLAB ``compare``:
``100 (1 - ||y - yhat|| / ||y - mean(y)||)``), RMSE, MAE, bias (``mean(yhat - y)``,
positive = the model over-predicts), in the channel's unit. ``overall`` pools every
sample of every day per mode and channel.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.table import Table

from thermid.errors import ConfigError
from thermid.ident.diagnose.params import param_arrays
from thermid.ident.results import to_jsonable
from thermid.metrics import channel_metrics

MODES: tuple[str, ...] = ("free_run", "k_step")
"""Prediction modes, in table order."""
MODE_LABEL = {"free_run": "free run", "k_step": "{k}-step ahead"}
METRIC_KEYS: tuple[str, ...] = ("n", "nrmse_fit_percent", "rmse", "mae", "bias", "max_abs_error")
"""Metrics kept per day, channel and mode."""


def _unit(channel: str) -> str:
    for suffix, unit in (("_degC", "K"), ("_W_m2", "W/m2"), ("_W", "W"), ("_m_s", "m/s"),
                         ("_kg_s", "kg/s"), ("_pct", "%"), ("_frac", "-")):
        if channel.endswith(suffix):
            return unit
    return "-"


@dataclass
class Comparison:
    """Model against measurement (:func:`compare`).

    Attributes
    ----------
    k : k-step horizon [samples]
    horizon_s : k times the sample period [s]
    rows : one dict per day, channel and mode: ``day``, ``channel``, ``unit`` (of rmse,
        mae, bias), ``mode`` (``"free_run"`` or ``"k_step"``), ``n``,
        ``nrmse_fit_percent`` [%], ``rmse``, ``mae``, ``bias``, ``max_abs_error``
    overall : mode -> channel -> the same metrics over every day pooled
    series : day_id -> ``{"time_s", "measured", "free_run", "k_step"}`` (T, n_out) arrays
        [channel units]; not written by :meth:`to_dict`
    """

    k: int
    horizon_s: float
    rows: list[dict[str, Any]]
    overall: dict[str, dict[str, dict[str, float]]]
    series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``kind = "thermid.comparison"``), no series."""
        return to_jsonable({"schema_version": 1, "kind": "thermid.comparison", "k": self.k,
                            "horizon_s": self.horizon_s, "modes": list(MODES),
                            "rows": self.rows, "overall": self.overall})

    def metric(self, day: str, channel: str, mode: str) -> dict[str, Any]:
        """The row of one day, channel and mode."""
        for r in self.rows:
            if r["day"] == day and r["channel"] == channel and r["mode"] == mode:
                return r
        raise KeyError(f"no comparison row for {day}, {channel}, {mode}")

    def label(self, mode: str) -> str:
        """Readable mode label, e.g. ``"6-step ahead (60 s)"``."""
        if mode == "k_step":
            return f"{self.k}-step ahead ({self.horizon_s:g} s)"
        return MODE_LABEL[mode]

    def table(self):
        """A :class:`rich.table.Table`: one line per day and channel, the free-run and
        k-step columns side by side under their own headers."""
        t = Table(title=f"model vs measurement: free run | {self.label('k_step')}")
        t.add_column("day")
        t.add_column("channel")
        for mode in MODES:
            tag = "free" if mode == "free_run" else f"k={self.k}"
            for name in ("fit %", "RMSE", "MAE", "bias"):
                t.add_column(f"{tag} {name}", justify="right")
        keys = sorted({(r["day"], r["channel"]) for r in self.rows})
        for day, ch in keys + [("(all days)", c) for c in sorted(self.overall.get("free_run", {}))]:
            cells = [day, f"{ch} [{_unit(ch)}]"]
            for mode in MODES:
                m = (self.overall[mode][ch] if day == "(all days)"
                     else self.metric(day, ch, mode))
                cells += [_f(m["nrmse_fit_percent"], ".1f"), _f(m["rmse"], ".3f"),
                          _f(m["mae"], ".3f"), _f(m["bias"], "+.3f")]
            t.add_row(*cells)
        return t

    def __rich__(self):
        return self.table()


def _f(x: float, spec: str) -> str:
    return "n/a" if x is None or not np.isfinite(x) else format(x, spec)


def _keep(m: Mapping[str, Any]) -> dict[str, Any]:
    return {k: m[k] for k in METRIC_KEYS}


def compare(problems: Sequence, values: Mapping[str, float], template, *, k: int = 6
            ) -> Comparison:
    """Free-run and k-step-ahead metrics of a fitted model on one or many days.

    Parameters
    ----------
    problems : day problems with ``simulate`` and ``simulate_k_step`` (e.g.
        :class:`~thermid.ident.replay.DayReplay`)
    values : fitted values by result name (``FitResult.values()``; per-day as
        ``"name@day"``) [their units]
    template : the fitter's parameter set (which parameters are per day)
    k : k-step horizon [samples], >= 1

    Returns
    -------
    :class:`Comparison`
    """
    k = int(k)
    if k < 1:
        raise ConfigError(f"k must be >= 1 sample, got {k}")
    problems = list(problems)
    if not problems:
        raise ConfigError("compare needs at least one day")
    rows: list[dict[str, Any]] = []
    pooled: dict[str, dict[str, tuple[list, list]]] = {m: {} for m in MODES}
    series = {}
    for prob in problems:
        pa = param_arrays(values, template, prob.day_id)
        pred = {"free_run": np.asarray(prob.simulate(pa))[0],
                "k_step": np.asarray(prob.simulate_k_step(pa, k))[0]}
        series[prob.day_id] = {"time_s": np.asarray(prob.time_s), "measured": prob.measured,
                               **pred}
        for c, ch in enumerate(prob.output_names):
            for mode in MODES:
                m = channel_metrics(prob.measured[:, c], pred[mode][:, c])
                rows.append({"day": prob.day_id, "channel": ch, "unit": _unit(ch),
                             "mode": mode, **_keep(m)})
                acc = pooled[mode].setdefault(ch, ([], []))
                acc[0].append(prob.measured[:, c])
                acc[1].append(pred[mode][:, c])
    overall = {mode: {ch: _keep(channel_metrics(np.concatenate(a), np.concatenate(b)))
                      for ch, (a, b) in sorted(d.items())} for mode, d in pooled.items()}
    return Comparison(k, float(k * problems[0].dt_s), rows, overall, series)
