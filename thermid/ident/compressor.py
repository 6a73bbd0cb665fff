"""A/C compressor network from hot-weather lake days (thesis §3.8, §4.7, Figs. 3.9-3.10).

Builds the training table from hot days (ambient 22-41 degC), decides which inputs the
network needs beyond the thesis pair (ambient and supply-air temperature, Fig. 3.8),
trains it with :func:`thermid.ident.compressor_nn.fit_compressor_network` (70/15/15 split,
Levenberg-Marquardt, compared with Adam), repeats the training over seeds and splits
(:func:`~thermid.ident.compressor_nn.cross_validate`, Fig. 3.10), saves the network for
:class:`thermid.sim.compressor_net.CompressorNetwork` and checks the compressor energy
over held-out hot drives (Fig. 4.12).

Input selection (:func:`select_inputs`): train the 2-input network, correlate its
residuals with each candidate channel (Pearson r on the training rows); candidates with
|r| >= ``min_abs_r`` are tried one at a time in order of |r| (forward selection) and each
is kept only if it lowers the validation MSE by at least ``min_gain`` (relative). Every number of the decision
goes to the JSON. Physically the power is ``m_air c_p (T_in - T_sup) / COP``: the air
flow (``blower_pct``) and the recirculated cabin air (``cabin_air_temp_degC``) carry the
load the thesis pair cannot see.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter
from thermid.ident.compressor_nn import (
    CompressorFit,
    CrossValidation,
    TrainOptions,
    cross_validate,
    fit_compressor_network,
)
from thermid.ident.coolant import day_time_s
from thermid.ident.days import Day
from thermid.ident.results import SCHEMA_VERSION, FitResult, code_version
from thermid.sim.compressor_net import REQUIRED_INPUTS, CompressorNetwork
from thermid.sim.parameters import ParameterSet

COMPRESSOR_SCENARIOS: tuple[str, ...] = ("hot_ac", "anl_dyno")
"""Manifest scenarios of hot-weather days used for the network."""
CANDIDATE_INPUTS: tuple[str, ...] = ("blower_pct", "cabin_air_temp_degC", "can_solar_W_m2",
                                     "vehicle_speed_m_s")
"""Channels tested as extra network inputs."""
TARGET = "compressor_power_W"


def training_table(days: Mapping[str, pd.DataFrame], columns: Sequence[str]) -> pd.DataFrame:
    """Rows of the hot days with every needed channel finite, labelled by ``day_id``.

    Parameters
    ----------
    days : day_id -> fused day table
    columns : input channels [their units]; ``compressor_power_W`` [W] is added
    """
    parts = []
    for d, df in days.items():
        cols = [c for c in (*columns, TARGET) if c not in df.columns]
        if cols:
            raise ConfigError(f"{d}: compressor data need channels {cols}")
        sub = df[list(columns) + [TARGET]].apply(pd.to_numeric, errors="coerce").astype(float)
        sub = sub[np.isfinite(sub.to_numpy()).all(axis=1)].copy()
        sub["day_id"] = d
        parts.append(sub)
    if not parts:
        raise FitError("no hot-weather days given")
    out = pd.concat(parts, ignore_index=True)
    if len(out) < 50:
        raise FitError(f"only {len(out)} usable compressor rows in the days")
    return out


@dataclass
class InputDecision:
    """Why the network has the inputs it has.

    Attributes
    ----------
    inputs : chosen input channels (the thesis pair first)
    residual_r : candidate -> Pearson r of the 2-input network residual with it [-]
    baseline_val_mse_W2 : validation MSE of the 2-input network [W^2]
    extended_val_mse_W2 : validation MSE of the chosen network [W^2] (NaN if none tried)
    tested : candidates tried, in order
    reason : one sentence
    """

    inputs: tuple[str, ...]
    residual_r: dict[str, float]
    baseline_val_mse_W2: float
    extended_val_mse_W2: float
    tested: tuple[str, ...]
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"inputs": list(self.inputs), "residual_r": self.residual_r,
                "baseline_val_mse_W2": self.baseline_val_mse_W2,
                "extended_val_mse_W2": self.extended_val_mse_W2, "tested": list(self.tested),
                "reason": self.reason}


def select_inputs(days: Mapping[str, pd.DataFrame], *, candidates: Sequence[str] = CANDIDATE_INPUTS,
                  min_abs_r: float = 0.1, min_gain: float = 0.1, seed: int = 0,
                  options: TrainOptions | None = None) -> InputDecision:
    """Decide the network inputs from the residual correlation of the thesis network.

    Parameters
    ----------
    days : hot days
    candidates : channels to test (those missing in any day are skipped)
    min_abs_r : residual |r| above which a candidate is tried [-]
    min_gain : relative fall of the validation MSE needed to keep the extras [-]
    seed : split and weight seed
    options : training options of the trial networks (default: at most 200 epochs)
    """
    options = options or TrainOptions(max_epochs=200)
    avail = [c for c in candidates if all(c in df.columns for df in days.values())]
    tab = training_table(days, list(REQUIRED_INPUTS) + avail)
    y = tab[TARGET].to_numpy(float)
    base = fit_compressor_network(tab[list(REQUIRED_INPUTS)].to_numpy(float), y, seed=seed,
                                  options=options)
    res = y - base.outputs_W
    tr = base.indices["train"]
    r = {}
    for c in avail:
        x = tab[c].to_numpy(float)[tr]
        r[c] = float(np.corrcoef(x, res[tr])[0, 1]) if np.ptp(x) > 0 else 0.0
    tested = tuple(sorted((c for c in avail if math.isfinite(r[c]) and abs(r[c]) >= min_abs_r),
                          key=lambda c: -abs(r[c])))
    if not tested:
        return InputDecision(tuple(REQUIRED_INPUTS), r, base.mse_W2["val"], math.nan, (),
                             f"no candidate residual |r| >= {min_abs_r}: the thesis inputs suffice")
    # forward selection in order of |r|: keep a candidate if it lowers the validation MSE
    names, best, steps = list(REQUIRED_INPUTS), base.mse_W2["val"], []
    for c in tested:
        trial = [*names, c]
        fit = fit_compressor_network(tab[trial].to_numpy(float), y, input_names=trial, seed=seed,
                                     options=options)
        gain = 1.0 - fit.mse_W2["val"] / best
        steps.append(f"{c} (r {r[c]:+.2f}): val MSE {-100 * gain:+.1f} %")
        if gain >= min_gain:
            names, best = trial, fit.mse_W2["val"]
    kept = names[len(REQUIRED_INPUTS):]
    reason = (f"forward selection by residual |r| >= {min_abs_r}, keep if the validation MSE falls "
              f">= {100 * min_gain:.0f} %: " + "; ".join(steps)
              + (f" -> added {kept}" if kept else " -> kept the thesis inputs"))
    return InputDecision(tuple(names), r, base.mse_W2["val"], best, tested, reason)


def energy_comparison(network: CompressorNetwork, day: pd.DataFrame) -> dict[str, float]:
    """Compressor energy of a drive: network vs measured (Fig. 4.12).

    Returns
    -------
    ``measured_J``, ``predicted_J`` [J], ``error_percent`` [%]
    """
    t = day_time_s(day)
    dt = float(np.median(np.diff(t)))
    cols = list(network.input_names)
    X = day[cols].apply(pd.to_numeric, errors="coerce").interpolate(limit_direction="both").to_numpy(float)
    p_pred = network.predict(X)
    p_meas = pd.to_numeric(day[TARGET], errors="coerce").fillna(0).to_numpy(float)
    e_m = float(np.sum(p_meas) * dt)
    e_p = float(np.sum(p_pred) * dt)
    if e_m <= 0:
        raise FitError("the drive has no measured compressor energy to compare with")
    return {"measured_J": e_m, "predicted_J": e_p, "error_percent": 100.0 * (e_p - e_m) / e_m}


@dataclass
class CompressorIdentification:
    """Everything of the compressor identification.

    Attributes
    ----------
    decision : :class:`InputDecision`
    lm : the saved Levenberg-Marquardt fit
    adam : the Adam fit on the same split and initial weights (``None`` if not run)
    cv : :class:`CrossValidation` over seeds and splits (``None`` if not run)
    heldout : day_id -> energy comparison
    lm_epochs_to_adam : first LM epoch whose validation MSE reaches Adam's best
    saved : paths written
    """

    decision: InputDecision
    lm: CompressorFit
    adam: CompressorFit | None
    cv: CrossValidation | None
    heldout: dict[str, dict[str, float]] = field(default_factory=dict)
    lm_epochs_to_adam: int | None = None
    saved: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (``kind = thermid.compressor_identification``)."""
        d = {"schema_version": SCHEMA_VERSION, "kind": "thermid.compressor_identification",
             "reference": "thesis §3.8, §4.7, Figs. 3.8-3.10, 4.12", "code_version": code_version(),
             "input_decision": self.decision.to_dict(),
             "lm": self.lm.to_json_dict(include_history=False, include_points=True),
             "adam": None if self.adam is None else self.adam.to_json_dict(include_history=False),
             "lm_epochs_to_adam_val_mse": self.lm_epochs_to_adam,
             "cross_validation": None if self.cv is None else self.cv.to_json_dict(),
             "metrics": {"heldout": self.heldout}, "saved": list(self.saved)}
        return d

    def report(self) -> str:
        """Readable summary (regression R per split, LM vs Adam, CV spread, held-out energy)."""
        L = ["[[Compressor network]] (thesis §3.8, Fig. 3.8)",
             f"    inputs = {list(self.decision.inputs)}",
             f"    decision: {self.decision.reason}",
             "    residual r of the 2-input network: " + ", ".join(
                 f"{k} {v:+.3f}" for k, v in self.decision.residual_r.items()),
             "[[Regression R]] (Fig. 3.9)"]
        L += [f"    {s:5s}: R = {self.lm.regression[s].r:.5f}, RMSE = {math.sqrt(self.lm.mse_W2[s]):.1f} W"
              for s in ("train", "val", "test", "all")]
        L.append("[[LM vs Adam]]")
        L.append(f"    LM  : {self.lm.epochs} epochs (best {self.lm.best_epoch}), val MSE "
                 f"{self.lm.mse_W2['val']:.4g} W^2, {self.lm.wall_time_s:.2f} s")
        if self.adam is not None:
            L.append(f"    Adam: {self.adam.epochs} epochs (best {self.adam.best_epoch}), val MSE "
                     f"{self.adam.mse_W2['val']:.4g} W^2, {self.adam.wall_time_s:.2f} s")
            L.append(f"    LM reaches Adam's best validation MSE at epoch {self.lm_epochs_to_adam}")
        if self.cv is not None:
            s = self.cv.summary()
            L.append(f"[[Cross-validation]] (Fig. 3.10) {self.cv.n_runs} trainings: test MSE mean "
                     f"{s['mean']:.4g} W^2, std {s['std']:.3g}, min {s['min']:.4g}, max {s['max']:.4g}, "
                     f"cv {100 * s['cv']:.1f} %")
        if self.heldout:
            L.append("[[Held-out compressor energy]] (Fig. 4.12)")
            L += [f"    {d}: measured {m['measured_J'] / 3.6e6:.4f} kWh, predicted "
                  f"{m['predicted_J'] / 3.6e6:.4f} kWh, error {m['error_percent']:+.2f} %"
                  for d, m in self.heldout.items()]
        return "\n".join(L)


def identify_compressor(
    days: Mapping[str, pd.DataFrame],
    heldout_days: Mapping[str, pd.DataFrame] | None = None,
    *,
    inputs: Sequence[str] | None = None,
    seed: int = 0,
    n_cv: int = 10,
    compare_adam: bool = True,
    options: TrainOptions | None = None,
    adam_options: TrainOptions | None = None,
    save_to: str | Path | None = None,
) -> CompressorIdentification:
    """Train, compare, cross-validate, save and check the compressor network.

    Parameters
    ----------
    days : hot training days (split 70/15/15 by row)
    heldout_days : hot drives for the energy check (not used in training)
    inputs : network inputs; ``None`` = decide with :func:`select_inputs`
    seed : seed of the saved network's split and initial weights
    n_cv : trainings of the cross-validation (0 = skip) [-]
    compare_adam : also train with Adam from the same start
    options : LM training options
    adam_options : Adam training options (default 2000 epochs, learning rate 0.01)
    save_to : ``.npz`` path of the saved network (with its ``.json``), or ``None``
    """
    if inputs is None:
        decision = select_inputs(days, seed=seed, options=options)
    else:
        names = tuple(inputs)
        if names[:2] != tuple(REQUIRED_INPUTS):
            raise ConfigError(f"inputs must start with {list(REQUIRED_INPUTS)}, got {list(names)}")
        decision = InputDecision(names, {}, math.nan, math.nan, (), "inputs given by the caller")
    names = list(decision.inputs)
    tab = training_table(days, names)
    X, y = tab[names].to_numpy(float), tab[TARGET].to_numpy(float)
    lm = fit_compressor_network(X, y, input_names=names, seed=seed, options=options)
    adam = None
    to_adam = None
    if compare_adam:
        adam = fit_compressor_network(X, y, input_names=names, method="adam", seed=seed,
                                      options=adam_options or TrainOptions(max_epochs=2000))
        to_adam = lm.epochs_to_reach(float(adam.history["val"].min()), "val")
    cv = cross_validate(X, y, n_cv, input_names=names, options=options) if n_cv > 0 else None
    ident = CompressorIdentification(decision, lm, adam, cv, lm_epochs_to_adam=to_adam)
    for d, df in (heldout_days or {}).items():
        ident.heldout[d] = energy_comparison(lm.network, df)
    if save_to is not None:
        npz = lm.save(save_to)
        ident.saved = [str(npz), str(Path(npz).with_suffix(".json"))]
    return ident


class CompressorFitter(Fitter):
    """The compressor network of §3.8 under the :mod:`thermid.ident.base` contract (over
    :func:`identify_compressor`).

    Parameters
    ----------
    inputs : network inputs; ``None`` = decide with :func:`select_inputs`
    seed : seed of the saved network's split and initial weights
    n_cv : trainings of the cross-validation (0 = skip) [-]
    compare_adam : also train with Adam from the same start
    options : LM training options
    adam_options : Adam training options
    save_to : ``.npz`` path of the saved network (with its ``.json``), or ``None``

    ``fit``, ``validate``, ``predict`` and ``score`` take :class:`~thermid.ident.days.Day`\\ s
    (hot-weather days with ``compressor_power_W``).

    Attributes
    ----------
    result_ : :class:`~thermid.ident.results.FitResult` without parameters (the network's
        weights are no physical parameters) whose ``n_obs``/``chi2`` are the training
        rows and squared error [W^2] of the LM network; ``extras["identification"]`` is
        the :class:`CompressorIdentification` (network, input decision, Adam, CV, and in
        ``saved`` the weight files); ``validate`` fills ``heldout_metrics`` (day ->
        ``measured_J``, ``predicted_J`` [J], ``error_percent`` [%])
    """

    def __init__(self, *, inputs: Sequence[str] | None = None, seed: int = 0, n_cv: int = 10,
                 compare_adam: bool = True, options: TrainOptions | None = None,
                 adam_options: TrainOptions | None = None, save_to: str | Path | None = None) -> None:
        self.inputs = inputs
        self.seed = seed
        self.n_cv = n_cv
        self.compare_adam = compare_adam
        self.options = options
        self.adam_options = adam_options
        self.save_to = save_to

    def fit(self, problems: Sequence[Day]) -> CompressorFitter:
        """Train (and compare, cross-validate, save) the network; returns ``self``."""
        days = list(problems)
        if not days:
            raise FitError("CompressorFitter.fit needs at least one hot day")
        ident = identify_compressor({d.day_id: d.frame for d in days}, None, inputs=self.inputs,
                                    seed=self.seed, n_cv=self.n_cv, compare_adam=self.compare_adam,
                                    options=self.options, adam_options=self.adam_options,
                                    save_to=self.save_to)
        n = int(training_table({d.day_id: d.frame for d in days}, list(ident.decision.inputs)).shape[0])
        self.result_ = FitResult.without_optimiser(
            ParameterSet.of([]), message=f"Levenberg-Marquardt network, inputs {list(ident.decision.inputs)}",
            n_obs=n, chi2=float(ident.lm.mse_W2["all"]) * n,
            model_structure={"model": "compressor_network", "inputs": list(ident.decision.inputs),
                             "reference": "thesis §3.8, §4.7"},
            days=[{"id": d.day_id, "hash": d.data_hash} for d in days],
            settings={"seed": self.seed, "n_cv": self.n_cv, "compare_adam": self.compare_adam},
            extras={"identification": ident})
        return self

    def _ident(self) -> CompressorIdentification:
        return self.result_.extras["identification"]

    def predict(self, problem: Day) -> np.ndarray:
        """Compressor power (T, 1) [W] of a day from the network."""
        self._check_fitted("predict")
        net = self._ident().lm.network
        X = problem.frame[list(net.input_names)].apply(pd.to_numeric, errors="coerce")
        return np.asarray(net.predict(X.interpolate(limit_direction="both").to_numpy(float))).reshape(-1, 1)

    def measured(self, problem: Day) -> np.ndarray:
        """Measured compressor power (T, 1) [W]."""
        return pd.to_numeric(problem.frame[TARGET], errors="coerce").to_numpy(float).reshape(-1, 1)

    def validate(self, problems: Sequence[Day]) -> CompressorFitter:
        """Compressor energy of held-out drives, network vs CAN (Fig. 4.12); fills
        ``result_.heldout_metrics`` and the identification's ``heldout``."""
        self._check_fitted("validate")
        ident = self._ident()
        for d in problems:
            ident.heldout[d.day_id] = energy_comparison(ident.lm.network, d.frame)
        self.result_ = replace(self.result_, heldout_metrics=dict(ident.heldout))
        return self

    def result_dict(self) -> dict[str, Any]:
        """JSON-ready result (``kind = thermid.compressor_identification``) with the fit days."""
        self._check_fitted("result_dict")
        d = self._ident().to_dict()
        d["days"] = [dict(x) for x in self.result_.days]
        return d

    def report(self) -> str:
        """:meth:`CompressorIdentification.report`."""
        self._check_fitted("report")
        return self._ident().report()


