"""Leave-one-day-out validation of a :class:`~thermid.ident.greybox.GreyBoxFitter`.

For each day: fit on all the other days (warm-started from the fit on all days), then
predict the held-out day by free-run simulation. The held-out day's per-day parameters
(initial states) are not fitted on its evaluation data:

* ``"initial_guess"``: every per-day parameter has a value from
  ``problem.initial_guess(name)`` (e.g. the first measured sample); metrics use all samples.
* ``"calibrate_first_10pct"``: otherwise, only the per-day parameters are fitted (shared
  parameters fixed at the fold's values) on the first 10 % of the day's samples; metrics
  use the remaining 90 %.

The strategy used is recorded per day in :attr:`ValidationResult.strategy`. Every
held-out metric has the two naive baselines of :mod:`thermid.ident.baselines` (first
measured value held, the day's set-point ``problem.setpoint_degC`` where it has one)
scored on the same samples beside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from thermid.errors import ConfigError
from thermid.ident.baselines import (
    baseline_metrics,
    baseline_text,
    channel_unit,
    pooled_baselines,
)
from thermid.ident.greybox import GreyBoxFitter, predict_day
from thermid.ident.problem import Replayable
from thermid.ident.results import FitResult, dumps_deterministic, to_jsonable, write_json_atomic
from thermid.metrics import channel_metrics
from thermid.sim.parameters import ParameterSet

CALIBRATION_FRACTION = 0.10


class _MaskedProblem:
    """A day whose measurements after ``n_keep`` samples are hidden (set to NaN)."""

    def __init__(self, problem: Replayable, n_keep: int) -> None:
        self._p = problem
        self.day_id = problem.day_id
        self.output_names = problem.output_names
        self.time_s = problem.time_s
        m = np.array(problem.measured, dtype=float, copy=True)
        m[n_keep:] = np.nan
        self.measured = m

    def simulate(self, params):  # noqa: D102 - forwards
        return self._p.simulate(params)

    def simulate_k_step(self, params, k):  # noqa: D102 - forwards
        return self._p.simulate_k_step(params, k)


@dataclass
class ValidationResult:
    """Outcome of :func:`leave_one_day_out`.

    Attributes
    ----------
    fit : fit on all days, with ``heldout_metrics`` filled in from the folds
    folds : held-out day -> fit on the other days
    predictions : held-out day -> (T, n_out) free-run prediction [channel units]
    eval_start : held-out day -> first sample index used in the metrics
    strategy : held-out day -> ``"initial_guess"`` or ``"calibrate_first_10pct"``
    heldout_metrics : held-out day -> channel -> metric dict
    overall_metrics : channel -> metric dict over all held-out evaluation samples pooled
    heldout_baselines : held-out day -> channel -> naive baselines on the same samples
        (:func:`thermid.ident.baselines.baseline_metrics`)
    overall_baselines : channel -> the baselines pooled over the held-out days
        (:func:`thermid.ident.baselines.pooled_baselines`)
    """

    fit: FitResult
    folds: dict[str, FitResult]
    predictions: dict[str, np.ndarray]
    eval_start: dict[str, int]
    strategy: dict[str, str]
    heldout_metrics: dict[str, dict[str, dict[str, float]]]
    overall_metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    heldout_baselines: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    overall_baselines: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the full fit, strategies, held-out and overall metrics)."""
        return to_jsonable({
            "schema_version": 1,
            "kind": "thermid.validation_result",
            "method": "leave_one_day_out",
            "fit": self.fit.to_dict(include_series=False),
            "strategy": self.strategy,
            "eval_start": self.eval_start,
            "heldout_metrics": self.heldout_metrics,
            "overall_metrics": self.overall_metrics,
            "heldout_baselines": self.heldout_baselines,
            "overall_baselines": self.overall_baselines,
        })

    def to_json(self, path) -> Any:
        """Write :meth:`to_dict` (deterministic bytes, atomic)."""
        return write_json_atomic(path, self.to_dict())

    def report(self) -> str:
        """Fit report of the all-days fit followed by the overall held-out metrics."""
        lines = [self.fit.report(), "[[Leave-one-day-out overall]]"]
        for ch, m in self.overall_metrics.items():
            lines.append(f"    {ch}: rmse = {m['rmse']:.4g}, mae = {m['mae']:.4g}, "
                         f"bias = {m['bias']:.3g}, fit = {m['nrmse_fit_percent']:.2f} %")
            if ch in self.overall_baselines:
                lines.append(f"    {ch} MAE: "
                             f"{baseline_text(self.overall_baselines[ch], channel_unit(ch))}")
        lines += [f"    {d}: per-day parameters by {s}" for d, s in self.strategy.items()]
        return "\n".join(lines)

    def __str__(self) -> str:  # pragma: no cover - convenience
        return dumps_deterministic(self.to_dict())


def _fold(fitter: GreyBoxFitter, problems: Sequence[Replayable], i: int,
          warm: FitResult) -> tuple[FitResult, np.ndarray, int, str]:
    held = problems[i]
    train = [p for j, p in enumerate(problems) if j != i]
    fold = fitter.fit(train, warm_start=warm)
    template = fitter.parameters
    perday = [p for p in template.items_ if p.per_day]
    guess = getattr(held, "initial_guess", None)
    guesses = {p.name: (guess(p.name) if callable(guess) else None) for p in perday}
    if all(g is not None and math.isfinite(g) for g in guesses.values()):
        # predict_day takes per-day values from initial_guess (the fold lacks this day)
        return fold, predict_day(fold, held, template), 0, "initial_guess"
    pred, n_cal = calibrate_per_day(fold, held, template, perday, fitter=fitter)
    if n_cal == 0:
        return fold, pred, 0, "initial_guess"
    return fold, pred, n_cal, "calibrate_first_10pct"


def calibrate_per_day(result: FitResult, held: Replayable, template: ParameterSet,
                      per_day: Sequence, *, fitter: GreyBoxFitter | None = None,
                      fraction: float = CALIBRATION_FRACTION) -> tuple[np.ndarray, int]:
    """Free-run prediction of a held-out day whose per-day parameters ``per_day`` (e.g.
    the initial wall and interior-mass temperatures of a car that was not soaked) are
    fitted on the first ``fraction`` of its samples with the shared parameters fixed at
    ``result``'s values (MATLAB ``compare`` with an estimated initial condition, but on a
    calibration window only).

    Parameters
    ----------
    result : the fit whose shared parameters are used
    held : the held-out day
    template : the fit's parameter set (for :func:`~thermid.ident.greybox.predict_day`)
    per_day : the per-day :class:`~thermid.sim.parameters.Parameter` objects to calibrate
        (free ones only are fitted)
    fitter : fitter whose settings the calibration fit copies (default
        :class:`GreyBoxFitter` defaults)
    fraction : share of the day's samples used for the calibration [-]

    Returns
    -------
    prediction (T, n_out) [channel units], and the first sample to score (``n_cal``; 0
    when nothing was calibrated: the prediction uses ``initial_guess``)
    """
    per_day = [p for p in per_day if p.per_day]
    if not any(p.vary for p in per_day):
        return predict_day(result, held, template), 0
    n = held.measured.shape[0]
    n_cal = max(int(math.ceil(fraction * n)), 2)
    cal_params = ParameterSet(tuple(replace(p, vary=False) for p in result.parameters.items_
                                    if not p.per_day) + tuple(per_day))
    settings = {} if fitter is None else fitter.get_params()
    settings.update(parameters=cal_params, ci_method="ess")
    cal_res = (GreyBoxFitter if fitter is None else type(fitter))(**settings).fit(
        [_MaskedProblem(held, n_cal)])
    return predict_day(cal_res, held, template), n_cal  # shared fixed at result's values


def _fold_star(args):
    return _fold(*args)


def leave_one_day_out(fitter: GreyBoxFitter, problems: Sequence[Replayable], *,
                      n_jobs: int = 1,
                      progress: Callable[[int, int], None] | None = None) -> ValidationResult:
    """Leave-one-day-out cross-validation.

    Parameters
    ----------
    fitter : configured fitter (its ``parameters`` are the template)
    problems : at least two days
    n_jobs : worker processes; 1 (default) runs serially. Results are identical and in
        day order either way (problems must be picklable for ``n_jobs > 1``).
    progress : called as ``progress(done, total)`` once before the first fit (``done =
        0``) and after the all-days fit and each fold (``total`` = number of days + 1),
        e.g. to draw a progress bar

    Returns
    -------
    :class:`ValidationResult`
    """
    problems = list(problems)
    if len(problems) < 2:
        raise ConfigError("leave_one_day_out needs at least two days")
    total = len(problems) + 1

    def tick(done: int) -> None:
        if progress is not None:
            progress(done, total)

    tick(0)
    full = fitter.fit(problems)
    tick(1)
    args = [(fitter, problems, i, full) for i in range(len(problems))]
    outs = []
    if n_jobs == 1:
        for a in args:
            outs.append(_fold_star(a))
            tick(1 + len(outs))
    else:
        with ProcessPoolExecutor(max_workers=n_jobs) as ex:
            for out in ex.map(_fold_star, args):  # in day order, as each fold finishes
                outs.append(out)
                tick(1 + len(outs))
    folds, preds, starts, strat, held_m, held_b = {}, {}, {}, {}, {}, {}
    pooled: dict[str, tuple[list, list]] = {}
    for prob, (fold, pred, start, how) in zip(problems, outs, strict=True):
        d = prob.day_id
        folds[d], preds[d], starts[d], strat[d] = fold, pred, start, how
        held_m[d], held_b[d] = {}, {}
        sp = getattr(prob, "setpoint_degC", None)
        for c, ch in enumerate(prob.output_names):
            y, yh = prob.measured[start:, c], pred[start:, c]
            held_m[d][ch] = channel_metrics(y, yh, n_params=fold.n_free)
            held_b[d][ch] = baseline_metrics(prob.measured[:, c], pred[:, c], start, sp)
            acc = pooled.setdefault(ch, ([], []))
            acc[0].append(y)
            acc[1].append(yh)
    p_free = full.n_free
    overall = {ch: channel_metrics(np.concatenate(a), np.concatenate(b), n_params=p_free)
               for ch, (a, b) in pooled.items()}
    full = replace(full, heldout_metrics=held_m, heldout_baselines=held_b)
    overall_b = {ch: pooled_baselines(held_b, ch) for ch in pooled}
    return ValidationResult(full, folds, preds, starts, strat, held_m, overall, held_b,
                            overall_b)
