"""Identification of the three-way-catalyst temperature model (thesis §3.7, §4.5).

Cool-down (engine off), Eq. (3.21), with the ``catalyst_cooldown`` effect of
:mod:`thermid.sim.builtin_effects`:

.. math::

    C_{cat} \\frac{dT}{dt} = (h_0 + h_v v)(1 + k_T (T_e - 20)) (T_e - T)

Only ``hA / C_cat`` is identifiable from a cool-down (no known heat input), so ``C_cat``
stays at its default and ``hA_cat_0``, ``hA_cat_v``, ``k_cat_T`` are fitted with
:class:`~thermid.ident.greybox.GreyBoxFitter` on the engine-off segments of the days, each
segment a :class:`~thermid.ident.days.DayProblem` of
:func:`~thermid.ident.days.catalyst_cooldowns` replayed by
:func:`~thermid.ident.coolant.powertrain_replay` from its first measured samples.

Heat-up (engine on), Eq. (3.22), with t the time since engine start [s]:

.. math::

    T = \\begin{cases} C_1 t^{C_2} + T_{start}, & T \\le T_{light-off} \\\\
    C_3 t^{C_4} + C_5 e^{-C_6 t} \\omega_e + C_7 \\lambda + C_8, & T > T_{light-off}
    \\end{cases}

is algebraic in t, so :func:`fit_heatup` fits it directly on engine-on segments that
start below light-off: stage 1 by nonlinear least squares of ``T - T_start`` on
``C1 t^C2`` (start from the log-log line), stage 2 by variable projection (C3, C5, C7, C8
enter linearly; ``C4`` and ``C6`` are found by bounded least squares from a grid start).
``C7`` is held at its start value when lambda does not vary in the data (it is then
collinear with ``C8``). The kernel's sample alignment is kept: the state at sample
``k0 + j`` (engine on since sample ``k0``) uses ``t = j dt`` and the engine speed and
lambda of sample ``k0 + j - 1``.

Validation replays whole held-out days through the simulator with the fitted
parameters (:meth:`CatalystFitter.validate`).

Sensor lag
----------
The brick temperature is read by a type-K thermocouple with a time constant of a few
seconds (``sensor_tau_s``, :data:`CATALYST_SENSOR_TAU_S` = 5 s by default; a setting,
not fitted). In the first minute of a cold start the brick heats by 3-10 K s^-1 and after
engine stop it cools by ~0.3 K s^-1, so a 5 s lag alone puts the reading 15-25 K and
~1.5 K behind the brick. Both models therefore compare the *sensor reading* with the
data: the cool-down and the whole-day replays pass the model output through the
first-order lag (:func:`~thermid.ident.sensor_lag.sensor_lag`), and the algebraic heat-up
fit is done on the brick temperature recovered from the reading
(:func:`~thermid.ident.sensor_lag.sensor_unlag`). ``sensor_tau_s = 0`` switches this off.

Glossary
--------
``hA_cat_0`` [W K^-1]; ``hA_cat_v`` [W s K^-1 m^-1]; ``k_cat_T`` [K^-1]; ``C1`` [K s^-C2];
``C2`` [-]; ``C3`` [K s^-C4]; ``C4`` [-]; ``C5`` [K rpm^-1]; ``C6`` [s^-1]; ``C7`` [K];
``C8`` [degC]; ``T_cat0`` [degC] initial catalyst temperature (per day/segment).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize

from thermid.errors import ConfigError, FitError, IdentifiabilityWarning
from thermid.ident.base import Fitter
from thermid.ident.baselines import baselines_from_series
from thermid.ident.coolant import heldout_metrics, powertrain_replay
from thermid.ident.days import CATALYST_OUTPUT, Day, catalyst_cooldowns, catalyst_day
from thermid.ident.greybox import GreyBoxFitter
from thermid.ident.powertrain_inputs import day_time_s, engine_segments, prescribed_inputs
from thermid.ident.replay import DayReplay
from thermid.ident.sensor_lag import sensor_unlag
from thermid.metrics import channel_metrics
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.parameters import Parameter, ParameterSet

CATALYST_EFFECTS: tuple[str, ...] = ("catalyst_cooldown",)
"""Effects of the thesis cool-down model, Eq. (3.21)."""
CATALYST_OPTIONAL_EFFECTS: tuple[str, ...] = ("catalyst_cooldown_speed_sq",)
CATALYST_SCENARIOS: tuple[str, ...] = ("catalyst",)
"""Manifest scenarios whose days feed the catalyst fit."""
HEATUP_NAMES = ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8")
T_LIGHT_OFF_DEGC = float(ALL_PARAMETERS["T_light_off_degC"].value)
"""Light-off temperature of §4.5 [degC] (300 degC)."""
CATALYST_SENSOR_TAU_S = 5.0
"""Time constant of the catalyst thermocouple [s] (type-K at the brick mid-plane; a
datasheet value for a sheathed probe in exhaust gas, used as given, not fitted)."""


# ----------------------------------------------------------------------------- replays
def cooldown_replays(day: Day, *, min_len_s: float = 300.0, extra_effects: Sequence[str] = (),
                     sensor_tau_s: float = CATALYST_SENSOR_TAU_S) -> list[DayReplay]:
    """The engine-off cool-down segments of a day (:func:`~thermid.ident.days.catalyst_cooldowns`,
    ``"<day>#off<k>"``) as replays of Eq. (3.21).

    Parameters
    ----------
    day : lake day with ``catalyst_temp_degC``
    min_len_s : shortest segment kept [s]
    extra_effects : optional effects (e.g. ``catalyst_cooldown_speed_sq``)
    sensor_tau_s : thermocouple time constant [s] (module docstring)
    """
    return [powertrain_replay(p, CATALYST_EFFECTS + tuple(extra_effects), sensor_tau_s=sensor_tau_s)
            for p in catalyst_cooldowns(day, min_len_s=min_len_s)]


def catalyst_day_replay(day: Day, *, extra_effects: Sequence[str] = (),
                        base_parameters: Mapping[str, float] | None = None,
                        sensor_tau_s: float = CATALYST_SENSOR_TAU_S) -> DayReplay:
    """The whole day (heat-up and cool-down) replayed with ``base_parameters`` (for
    validation); the output is the thermocouple reading (lag ``sensor_tau_s`` [s])."""
    return powertrain_replay(catalyst_day(day), CATALYST_EFFECTS + tuple(extra_effects),
                             base_parameters=base_parameters, sensor_tau_s=sensor_tau_s)


def cooldown_parameters(extra_effects: Sequence[str] = ()) -> ParameterSet:
    """Free cool-down parameters (Eq. (3.21)) plus the per-segment initial temperature."""
    names = ["hA_cat_0", "hA_cat_v", "k_cat_T"]
    if "catalyst_cooldown_speed_sq" in extra_effects:
        names.append("hA_cat_v2")
    ps = [replace(ALL_PARAMETERS[n], vary=True) for n in names]
    ps.append(replace(ALL_PARAMETERS["C_cat"], vary=False))
    ps.append(Parameter("T_cat0", 300.0, "degC", -50.0, 1200.0, per_day=True,
                        description="initial catalyst temperature"))
    return ParameterSet.of(ps)


# ----------------------------------------------------------------------------- heat-up
@dataclass
class HeatupSegment:
    """One engine-on segment starting below light-off, aligned as the kernel steps.

    Attributes
    ----------
    day_id : source day (and segment)
    t_s : time since engine start of each sample, ``j dt`` for j = 1..n [s]
    temp_degC : measured catalyst temperature at those samples [degC]
    rpm : engine speed of the previous sample [rpm]
    lam : lambda of the previous sample [-]
    t_start_degC : catalyst temperature at engine start [degC]
    """

    day_id: str
    t_s: np.ndarray
    temp_degC: np.ndarray
    rpm: np.ndarray
    lam: np.ndarray
    t_start_degC: float


def heatup_segments(day_id: str, day: pd.DataFrame, *, min_len_s: float = 60.0,
                    t_light_off_degC: float = T_LIGHT_OFF_DEGC,
                    sensor_tau_s: float = CATALYST_SENSOR_TAU_S) -> list[HeatupSegment]:
    """Engine-on segments of a day that start below light-off (cold catalyst).

    ``temp_degC`` is the brick temperature recovered from the thermocouple reading
    (:func:`~thermid.ident.sensor_lag.sensor_unlag` with ``sensor_tau_s`` [s]).
    """
    t = day_time_s(day)
    u = prescribed_inputs(day)
    dt = float(np.median(np.diff(t)))
    y = sensor_unlag(day[CATALYST_OUTPUT].to_numpy(float), dt, sensor_tau_s)
    out = []
    for k, (a, b) in enumerate(engine_segments(u["engine_on"], 1, int(min_len_s / dt))):
        pre = y[max(a - 4, 0):a + 1]
        pre = pre[np.isfinite(pre)]
        if pre.size == 0:
            continue
        t0 = float(np.median(pre))
        if t0 > t_light_off_degC:
            continue  # warm restart: stage 2 with a time offset, not used for the fit
        j = np.arange(1, b - a + 1)
        idx = a + j
        keep = idx < len(y)
        idx, j = idx[keep], j[keep]
        out.append(HeatupSegment(f"{day_id}#on{k}", j * dt, y[idx], u["engine_speed_rpm"][idx - 1],
                                 u["lambda_afr"][idx - 1], t0))
    return out


def _stage2_columns(t, rpm, lam, c4, c6, with_lambda):
    cols = [t ** c4, np.exp(-c6 * t) * rpm]
    if with_lambda:
        cols.append(lam)
    cols.append(np.ones_like(t))
    return np.column_stack(cols)


@dataclass
class HeatupFit:
    """Fitted Eq. (3.22) coefficients.

    Attributes
    ----------
    values : ``C1..C8`` [their units]
    stderr : standard errors (``None`` where not computable) [their units]
    n_stage1, n_stage2 : samples used per stage [-]
    rmse_stage1_K, rmse_stage2_K : fit residual RMS per stage [K]
    lambda_fixed : ``True`` when C7 was held (lambda constant in the data)
    warnings : text of the warnings raised
    """

    values: dict[str, float]
    stderr: dict[str, float | None]
    n_stage1: int
    n_stage2: int
    rmse_stage1_K: float
    rmse_stage2_K: float
    lambda_fixed: bool
    warnings: list[str] = field(default_factory=list)

    def parameters(self) -> ParameterSet:
        """The eight coefficients as a :class:`ParameterSet` with stderr filled in."""
        ps = []
        for n in HEATUP_NAMES:
            p = ALL_PARAMETERS[n]
            s = self.stderr.get(n)
            ci = None if s is None else (self.values[n] - 1.96 * s, self.values[n] + 1.96 * s)
            v = self.values[n]  # an out-of-bounds value (named in warnings) widens the bounds
            ps.append(replace(p, value=v, min=min(p.min, v), max=max(p.max, v),
                              vary=not (n == "C7" and self.lambda_fixed),
                              stderr=s, ci95=ci, init_value=p.value))
        return ParameterSet.of(ps)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"values": self.values, "stderr": self.stderr, "n_stage1": self.n_stage1,
                "n_stage2": self.n_stage2, "rmse_stage1_K": self.rmse_stage1_K,
                "rmse_stage2_K": self.rmse_stage2_K, "lambda_fixed": self.lambda_fixed,
                "warnings": list(self.warnings), "reference": "Eq. (3.22)"}


def _stderr(res: optimize.OptimizeResult, n: int) -> np.ndarray | None:
    J = res.jac
    dof = max(n - J.shape[1], 1)
    s2 = 2.0 * res.cost / dof
    try:
        cov = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        return None
    d = np.diag(cov)
    return np.where(d >= 0, np.sqrt(np.abs(d)), np.nan)


def fit_heatup(segments: Sequence[HeatupSegment], *, t_light_off_degC: float = T_LIGHT_OFF_DEGC,
               start: Mapping[str, float] | None = None, margin_K: float = 5.0) -> HeatupFit:
    """Fit C1..C8 of Eq. (3.22) on cold-start engine-on segments (direct least squares).

    Parameters
    ----------
    segments : from :func:`heatup_segments`
    t_light_off_degC : light-off temperature separating the stages [degC]
    start : start values of C1..C8 (default: the simulator defaults)
    margin_K : samples within this of light-off are left out of both stages [K]

    Returns
    -------
    :class:`HeatupFit`

    Raises
    ------
    FitError
        if a stage has fewer than 5 usable samples.
    """
    start = {n: float(ALL_PARAMETERS[n].value) for n in HEATUP_NAMES} | dict(start or {})
    msgs: list[str] = []
    s1t, s1y, s2t, s2y, s2r, s2l = [], [], [], [], [], []
    for s in segments:
        ok = np.isfinite(s.temp_degC)
        above = np.flatnonzero(ok & (s.temp_degC > t_light_off_degC + margin_K))
        first_lit = above[0] if above.size else s.t_s.size
        pre = np.arange(s.t_s.size) < first_lit
        m1 = ok & pre & (s.temp_degC < t_light_off_degC - margin_K)
        s1t.append(s.t_s[m1])
        s1y.append(s.temp_degC[m1] - s.t_start_degC)
        m2 = ok & ~pre
        s2t.append(s.t_s[m2])
        s2y.append(s.temp_degC[m2])
        s2r.append(s.rpm[m2])
        s2l.append(s.lam[m2])
    t1, y1 = np.concatenate(s1t or [np.zeros(0)]), np.concatenate(s1y or [np.zeros(0)])
    t2, y2 = np.concatenate(s2t or [np.zeros(0)]), np.concatenate(s2y or [np.zeros(0)])
    r2, l2 = np.concatenate(s2r or [np.zeros(0)]), np.concatenate(s2l or [np.zeros(0)])
    if t1.size < 5 or t2.size < 5:
        raise FitError(f"heat-up fit needs >= 5 samples per stage, got {t1.size} (activation) "
                       f"and {t2.size} (exothermic); add cold-start engine-on segments")
    # stage 1: T - T_start,i = C1 t^C2 with one start offset per segment (the measured
    # start is a single noisy sample); start from the log-log line
    seg1 = np.concatenate([np.full(a.size, i) for i, a in enumerate(s1t)])
    pos = y1 > 1.0
    if pos.sum() >= 2:
        c2_0, lc1 = np.polyfit(np.log(t1[pos]), np.log(y1[pos]), 1)
        c1_0 = math.exp(lc1)
    else:
        c1_0, c2_0 = start["C1"], start["C2"]
    b1 = ALL_PARAMETERS["C1"], ALL_PARAMETERS["C2"]
    m_seg = len(s1t)
    lo1 = [b1[0].min, b1[1].min] + [-20.0] * m_seg
    hi1 = [b1[0].max, b1[1].max] + [20.0] * m_seg
    x0 = np.r_[np.clip([c1_0, c2_0], [lo1[0] + 1e-9, lo1[1] + 1e-9], [hi1[0], hi1[1]]), np.zeros(m_seg)]
    r1 = optimize.least_squares(lambda x: x[0] * t1 ** x[1] + x[2:][seg1] - y1, x0,
                                bounds=(lo1, hi1))
    se1 = _stderr(r1, t1.size)
    # stage 2: variable projection over (C4, C6)
    with_lambda = float(np.ptp(l2)) > 1e-3
    if not with_lambda:
        msgs.append("lambda is constant in the exothermic-stage data: C7 held at "
                    f"{start['C7']:g} K (collinear with C8)")
        warnings.warn(msgs[-1], IdentifiabilityWarning, stacklevel=2)
    y2p = y2 - (0.0 if with_lambda else start["C7"] * l2)

    def lin(c4, c6):
        A = _stage2_columns(t2, r2, l2, c4, c6, with_lambda)
        coef, *_ = np.linalg.lstsq(A, y2p, rcond=None)
        return A, coef

    def proj(x):
        A, coef = lin(*x)
        return A @ coef - y2p

    b4, b6 = ALL_PARAMETERS["C4"], ALL_PARAMETERS["C6"]
    lo, hi = [max(b4.min, 1e-3), max(b6.min, 1e-5)], [b4.max, b6.max]
    grid = [(c4, c6) for c4 in (0.1, 0.2, 0.35, 0.5, 0.8) for c6 in (0.001, 0.005, 0.02, 0.1)]
    x0 = min(grid, key=lambda x: float(np.sum(proj(x) ** 2)))
    r2_ = optimize.least_squares(proj, x0, bounds=(lo, hi), x_scale=[0.1, 0.01])
    c4, c6 = r2_.x
    A, coef = lin(c4, c6)
    vals = {"C1": float(r1.x[0]), "C2": float(r1.x[1]), "C4": float(c4), "C6": float(c6)}
    vals["C3"], vals["C5"] = float(coef[0]), float(coef[1])
    if with_lambda:
        vals["C7"], vals["C8"] = float(coef[2]), float(coef[3])
    else:
        vals["C7"], vals["C8"] = start["C7"], float(coef[2])
    # joint standard errors of stage 2 from the full nonlinear Jacobian at the solution
    names2 = ["C3", "C4", "C5", "C6"] + (["C7"] if with_lambda else []) + ["C8"]

    def full(x):
        d = dict(zip(names2, x, strict=True))
        c7 = d.get("C7", start["C7"])
        return (d["C3"] * t2 ** d["C4"] + d["C5"] * np.exp(-d["C6"] * t2) * r2 + c7 * l2
                + d["C8"] - y2)

    xs = np.array([vals[n] for n in names2])
    rf = optimize.least_squares(full, xs, max_nfev=1)
    se2 = _stderr(rf, t2.size)
    stderr: dict[str, float | None] = {n: None for n in HEATUP_NAMES}
    if se1 is not None:
        stderr["C1"], stderr["C2"] = float(se1[0]), float(se1[1])
    if se2 is not None:
        for n, s in zip(names2, se2, strict=True):
            stderr[n] = float(s) if math.isfinite(s) else None
    for n in HEATUP_NAMES:
        p = ALL_PARAMETERS[n]
        if not (p.min <= vals[n] <= p.max):
            msgs.append(f"{n} = {vals[n]:.4g} is outside its bounds [{p.min:g}, {p.max:g}]")
    return HeatupFit(vals, stderr, int(t1.size), int(t2.size),
                     float(np.sqrt(np.mean(r1.fun ** 2))), float(np.sqrt(np.mean(proj((c4, c6)) ** 2))),
                     not with_lambda, msgs)


# ----------------------------------------------------------------------------- fitter
class CatalystFitter(Fitter):
    """Fit Eqs. (3.21)-(3.22) to catalyst days (the :mod:`thermid.ident.base` contract).

    Parameters
    ----------
    extra_effects : optional cool-down effects (``catalyst_cooldown_speed_sq``)
    min_cooldown_s : shortest engine-off segment used [s]
    max_nfev : residual evaluations of the cool-down fit [-]
    sensor_tau_s : catalyst thermocouple time constant [s] (module docstring); 0 = none

    ``fit``, ``validate``, ``predict`` and ``score`` take :class:`~thermid.ident.days.Day`\\ s.

    Attributes
    ----------
    result_ : :class:`~thermid.ident.results.FitResult` of the cool-down fit (Eq. (3.21), engine-off segments
        ``"<day>#off<k>"``) whose ``parameters`` also hold C1..C8 of the heat-up fit and
        whose ``settings["heatup_fit"]`` summarises it; ``extras["heatup"]`` is the
        :class:`HeatupFit`. ``validate`` fills ``heldout_metrics`` (day ->
        ``catalyst_temp_degC``, ``..._heatup`` (engine on), ``..._cooldown`` (engine off)
        -> metric dict [degC]) and ``heldout_series`` of whole-day replays.
    parameters_ : the cool-down parameter template
    """

    def __init__(self, *, extra_effects: Sequence[str] = (), min_cooldown_s: float = 300.0,
                 max_nfev: int = 60, sensor_tau_s: float = CATALYST_SENSOR_TAU_S) -> None:
        self.extra_effects = extra_effects
        self.min_cooldown_s = min_cooldown_s
        self.max_nfev = max_nfev
        self.sensor_tau_s = sensor_tau_s

    def problems(self, days: Sequence[Day]) -> list[DayReplay]:
        """Cool-down replays of the days (for the grey-box fitter and the diagnosis loop)."""
        return [p for d in days for p in cooldown_replays(
            d, min_len_s=self.min_cooldown_s, extra_effects=self.extra_effects,
            sensor_tau_s=self.sensor_tau_s)]

    def fit(self, problems: Sequence[Day]) -> CatalystFitter:
        """Fit the cool-down on engine-off segments and the heat-up on cold starts;
        returns ``self`` with ``result_``."""
        days = list(problems)
        unknown = [e for e in self.extra_effects if e not in CATALYST_OPTIONAL_EFFECTS]
        if unknown:
            raise ConfigError(f"unknown catalyst effects {unknown}; optional: {CATALYST_OPTIONAL_EFFECTS}")
        probs = self.problems(days)
        if not probs:
            raise FitError("no engine-off segment with a catalyst cool-down in the days")
        self.parameters_ = cooldown_parameters(self.extra_effects)
        fitter = GreyBoxFitter(self.parameters_, max_nfev=self.max_nfev)
        structure = {"nodes": ["catalyst"], "effects": list(CATALYST_EFFECTS + tuple(self.extra_effects)),
                     "control": "prescribed", "reference": "Eqs. (3.21)-(3.22), §3.7, §4.5"}
        cool = fitter.fit(probs, model_structure=structure)
        segs = [s for d in days for s in heatup_segments(d.day_id, d.frame, sensor_tau_s=self.sensor_tau_s)]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            heat = fit_heatup(segs)
        heat.warnings.extend(str(w.message) for w in caught if str(w.message) not in heat.warnings)
        self.result_ = replace(
            cool, parameters=cool.parameters.merged(heat.parameters().items_),
            settings={**cool.settings, "sensor_tau_s": float(self.sensor_tau_s),
                      "heatup_fit": heat.to_dict()},
            extras={"heatup": heat})
        return self

    def _day_problem(self, day: Day) -> DayReplay:
        return catalyst_day_replay(day, extra_effects=self.extra_effects,
                                   base_parameters=self._values(), sensor_tau_s=self.sensor_tau_s)

    def _values(self) -> dict[str, float]:
        return {p.name: float(p.value) for p in self.result_.parameters.items_}

    def predict(self, problem: Day) -> np.ndarray:
        """The thermocouple reading (T, 1) [degC] of a whole day (heat-up and cool-down)
        replayed with every fitted parameter, the initial state from its first samples."""
        self._check_fitted("predict")
        return _replay(self._day_problem(problem))

    def measured(self, problem: Day) -> np.ndarray:
        """Measured catalyst temperature (T, 1) [degC]."""
        if CATALYST_OUTPUT not in problem.frame.columns:
            raise ConfigError(f"{problem.day_id}: no {CATALYST_OUTPUT} channel")
        return problem.frame[CATALYST_OUTPUT].to_numpy(float).reshape(-1, 1)

    def validate(self, problems: Sequence[Day]) -> CatalystFitter:
        """Replay held-out days with every fitted parameter; fills
        ``result_.heldout_metrics``, ``result_.heldout_series`` and the naive baselines of
        the whole-day replays ``result_.heldout_baselines`` (no set-point)."""
        self._check_fitted("validate")
        ch = CATALYST_OUTPUT
        metrics, series = {}, {}
        for d in problems:
            prob = self._day_problem(d)
            yh, y = _replay(prob)[:, 0], prob.measured[:, 0]
            on = prob.problem.inputs["engine_on"] > 0.5
            metrics[d.day_id] = {ch: channel_metrics(y, yh),
                                 f"{ch}_heatup": channel_metrics(y[on], yh[on]),
                                 f"{ch}_cooldown": channel_metrics(y[~on], yh[~on])}
            series[d.day_id] = {"time_s": prob.time_s, "measured": y, "predicted": yh,
                                "engine_on": on.astype(float)}
        self.result_ = replace(self.result_, heldout_metrics=metrics, heldout_series=series,
                               heldout_baselines=baselines_from_series(series, ch))
        return self

    def report(self) -> str:
        """The cool-down fit report and the heat-up coefficients with their stage RMSE."""
        self._check_fitted("report")
        heat: HeatupFit = self.result_.extras["heatup"]
        lines = [self.result_.report(),
                 "[[Heat-up, Eq. (3.22)]] " + ", ".join(f"{k} = {v:.5g}" for k, v in heat.values.items()),
                 f"    stage RMSE: activation {heat.rmse_stage1_K:.3f} K, exothermic "
                 f"{heat.rmse_stage2_K:.3f} K"]
        lines += [f"    warning: {w}" for w in heat.warnings]
        return "\n".join(lines)


_REPLAY_TEMPLATE = ParameterSet.of([replace(ALL_PARAMETERS["C_cat"], vary=False),
                                    Parameter("T_cat0", 20.0, "degC", -50.0, 1200.0, per_day=True)])


def _replay(prob: DayReplay) -> np.ndarray:
    """Free run (T, 1) [degC] of a whole-day catalyst problem whose base parameters hold
    the fit, the initial state from its first samples."""
    return heldout_metrics(ParameterSet.of([]), [prob], _REPLAY_TEMPLATE)[1][prob.day_id]


