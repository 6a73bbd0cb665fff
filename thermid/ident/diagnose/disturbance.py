"""View (b): the unknown heat flow [W], by an augmented-state Kalman filter and smoother.

Around the fitted model's trajectory the node temperatures of one family (cabin: air,
interior mass, shell; coolant; catalyst) deviate by ``dT`` with linearised dynamics

    d(dT)/dt = A(t) dT + e_j d(t) / C_j,       d(t) random walk [W],

where ``A(t)`` is the Jacobian of the node energy balances (every switched-on effect's
numpy heat flow, finite-differenced along the trajectory) and ``d`` an unknown heat flow
on node ``j``. The residual ``y - yhat`` of the measured node is the measurement. The
state is discretised exactly (matrix exponential per sample); filterpy's
``KalmanFilter.batch_filter`` and ``rts_smoother`` give the smoothed ``d_hat(t)``. The
random-walk intensity is chosen by maximum likelihood over a short grid.

Each candidate's heat-flow signature (its heat flow with the nominal parameter along the
trajectory; for a sensor lag the equivalent air-node heat flow
``C_i (d delta/dt - A_00 delta)`` of its output shift ``delta``) is then regressed on the
``d_hat`` of its node: ``d_hat = b q_c``; R^2 (uncentred), the coefficient (``b`` times
the nominal value = estimated parameter) and the sign.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.linalg import expm

from thermid.errors import ConfigError
from thermid.ident.diagnose.candidates import FAMILIES, Candidate
from thermid.ident.diagnose.score import Sensitivities
from thermid.ident.diagnose.vehicle_problem import param_arrays
from thermid.sim.effects import NODES
from thermid.sim.layout import DERIVED_NAMES, IIDX, NODE_STATE, STATE_NAMES

CAPACITY_OF_NODE = {"cabin_air": "C_i", "interior_mass": "C_m", "walls": "C_w",
                    "coolant": "C_cool", "heater_loop": "C_hl", "catalyst": "C_cat",
                    "battery": "C_batt"}
"""Node -> its heat-capacity parameter [J K^-1]."""
MEASURED_NODE = {"cabin_air_temp_degC": "cabin_air", "can_cabin_air_temp_degC": "cabin_air",
                 "coolant_temp_degC": "coolant", "catalyst_temp_degC": "catalyst",
                 "hv_battery_temp_degC": "battery"}
"""Measured channel -> the node it observes."""
Q_GRID_W = (3.0, 10.0, 30.0, 100.0, 300.0)
"""Random-walk step std of the unknown heat flow tried, per 10 s [W]."""


@dataclass
class Linearisation:
    """One day's trajectory and node model around it.

    Attributes
    ----------
    temps : node -> (T,) temperature [degC]
    inputs : name -> (T,) every input and derived signal
    params : name -> (T,) every parameter value
    A : (T, n, n) Jacobian of dT/dt of the family nodes [1/s]
    nodes : the family nodes, in order
    capacities : (n,) heat capacities [J/K]
    """

    temps: dict[str, np.ndarray]
    inputs: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    A: np.ndarray
    nodes: tuple[str, ...]
    capacities: np.ndarray


def _node_heat(model, params, temps, u) -> dict[str, np.ndarray]:
    q = {n: 0.0 for n in NODES}
    for e in model.effect_objects:
        if e.kind != "heat":
            continue
        for node, v in e.evaluate(params, temps, u).items():
            q[node] = q[node] + v
    return q


def linearise(problem, values: Mapping[str, float], template, family: str) -> Linearisation:
    """Trajectory + Jacobian of the family's node energy balances for one day.

    Parameters
    ----------
    problem : a :class:`~thermid.ident.diagnose.vehicle_problem.VehicleDayProblem`
    values : fitted values [their units]
    template : the fitter's parameter set
    family : ``"cabin"``, ``"coolant"`` or ``"catalyst"``
    """
    if family not in FAMILIES:
        raise ConfigError(f"family must be one of {sorted(FAMILIES)}, got {family!r}")
    model = problem.model
    pa = param_arrays(values, template, problem.day_id)
    res = problem.simulate_full(pa)
    T = res.outputs.shape[1]
    temps = {n: res.output(STATE_NAMES[i])[0].copy() for n, i in NODE_STATE.items()}
    U, cols = model._input_matrix(problem.inputs)
    u = {n: U[:, i].copy() for n, i in IIDX.items()}
    for n in DERIVED_NAMES:
        if n not in u:
            u[n] = res.output(n)[0].copy()
    for n, v in cols.items():
        if n not in u:
            u[n] = np.asarray(v, dtype=float)
    params = {n: np.full(T, float(p.value)) for n, p in model.parameters.items()}
    for n, v in pa.items():
        params[n] = np.full(T, float(v[0]))
    nodes = FAMILIES[family]
    caps = np.array([params[CAPACITY_OF_NODE[n]][0] for n in nodes])
    q0 = _node_heat(model, params, temps, u)
    A = np.zeros((T, len(nodes), len(nodes)))
    dx = 0.01
    for j, nj in enumerate(nodes):
        tp = dict(temps)
        tp[nj] = temps[nj] + dx
        q1 = _node_heat(model, params, tp, u)
        for i, ni in enumerate(nodes):
            A[:, i, j] = (np.broadcast_to(q1[ni], (T,)) - np.broadcast_to(q0[ni], (T,))) / dx / caps[i]
    return Linearisation(temps, u, params, A, nodes, caps)


@dataclass
class DisturbanceEstimate:
    """Smoothed unknown heat flow on one node, over the days (concatenated).

    Attributes
    ----------
    node : node the heat flow enters
    heat_flow_W : (N,) smoothed unknown heat flow at the valid samples [W]
    std_W : (N,) its posterior standard deviation [W]
    q_step_W : random-walk step std chosen [W per 10 s]
    log_likelihood : innovation log-likelihood at that intensity [-]
    day_slices : day_id -> slice into the arrays
    time_s : (N,) sample times within each day [s]
    """

    node: str
    heat_flow_W: np.ndarray
    std_W: np.ndarray
    q_step_W: float
    log_likelihood: float
    day_slices: dict[str, slice]
    time_s: np.ndarray


def _kf_day(lin: Linearisation, node: str, r: np.ndarray, dt: float, q_step: float,
            r_var: float) -> tuple[np.ndarray, np.ndarray, float]:
    n = len(lin.nodes)
    j = lin.nodes.index(node)
    T = r.size
    m = n + 1
    Fs = np.empty((T, m, m))
    M = np.zeros((m, m))
    for k in range(T):
        M[:n, :n] = lin.A[k]
        M[j, n] = 1.0 / lin.capacities[j]
        Fs[k] = expm(M * dt)
    qs = q_step * np.sqrt(dt / 10.0)
    Q = np.diag([1e-6] * n + [qs * qs])
    Qs = np.repeat(Q[None], T, axis=0)
    kf = KalmanFilter(dim_x=m, dim_z=1)
    meas = 0  # the measured node is the family's first (cabin air, coolant, catalyst)
    H = np.zeros((1, m))
    H[0, meas] = 1.0
    kf.H = H
    kf.R = np.array([[r_var]])
    kf.x = np.zeros(m)
    kf.P = np.diag([0.2 ** 2] * n + [(30.0 * q_step) ** 2])
    zs = [None if not np.isfinite(v) else np.array([v]) for v in r]
    # filterpy applies F of step k in the predict before update k
    Fp = np.concatenate([np.eye(m)[None], Fs[:-1]], axis=0)
    mu, cov, mu_p, cov_p = kf.batch_filter(zs, Fs=Fp, Qs=Qs)
    ll = 0.0
    for k in range(T):
        if zs[k] is None:
            continue
        s = float(cov_p[k][meas, meas]) + r_var
        v = r[k] - float(mu_p[k][meas])
        ll += -0.5 * (np.log(2 * np.pi * s) + v * v / s)
    # rts_smoother propagates k -> k + 1 with Fs[k + 1]: the same array as the filter
    xs, ps, _, _ = kf.rts_smoother(mu, cov, Fs=Fp, Qs=Qs)
    return xs[:, n], np.sqrt(np.maximum(ps[:, n, n], 0.0)), ll


def estimate_disturbance(problems: Sequence, values: Mapping[str, float], template,
                         family: str, node: str, channel: int = 0,
                         linearisations: Mapping[str, Linearisation] | None = None,
                         q_grid_W: Sequence[float] = Q_GRID_W) -> DisturbanceEstimate:
    """Smoothed unknown heat flow on ``node`` over the days.

    Parameters
    ----------
    problems : the days (fitted structure)
    values : fitted values
    template : the fitter's parameter set
    family : node family of ``node``
    node : node the unknown heat flow enters
    channel : output column that measures the family's first node
    linearisations : day_id -> :class:`Linearisation` (computed if not given)
    q_grid_W : random-walk step stds tried [W per 10 s]
    """
    lins = dict(linearisations or {})
    resid = {}
    for prob in problems:
        if prob.day_id not in lins:
            lins[prob.day_id] = linearise(prob, values, template, family)
        pred = prob.simulate(param_arrays(values, template, prob.day_id))[0]
        resid[prob.day_id] = prob.measured[:, channel] - pred[:, channel]
    rvar = {d: max(float(np.nanvar(np.diff(r))) / 2.0, 1e-8) for d, r in resid.items()}
    best = None
    for q in q_grid_W:
        runs = {}
        ll = 0.0
        for prob in problems:
            d, sd, lld = _kf_day(lins[prob.day_id], node, resid[prob.day_id], prob.dt_s, q,
                                 rvar[prob.day_id])
            runs[prob.day_id] = (d, sd)
            ll += lld
        if best is None or ll > best[0]:
            best = (ll, q, runs)
    ll, q, runs = best
    parts, sds, ts, slices = [], [], [], {}
    row = 0
    for prob in problems:
        d, sd = runs[prob.day_id]
        parts.append(d)
        sds.append(sd)
        ts.append(prob.time_s)
        slices[prob.day_id] = slice(row, row + d.size)
        row += d.size
    return DisturbanceEstimate(node, np.concatenate(parts), np.concatenate(sds), float(q),
                               float(ll), slices, np.concatenate(ts))


@dataclass(frozen=True)
class DisturbanceFit:
    """Regression of the unknown heat flow on one candidate's signature.

    Attributes
    ----------
    candidate : candidate name
    node : node of the heat flow
    r2 : uncentred R^2 of ``d_hat = b q_c`` [-]
    coefficient : b, the multiple of the nominal candidate heat flow [-]
    parameter_estimate : b times the nominal parameter [candidate unit]
    sign_ok : b > 0 (the candidate's physical sign)
    rms_heat_flow_W : RMS of the estimated unknown heat flow [W]
    """

    candidate: str
    node: str
    r2: float
    coefficient: float
    parameter_estimate: float
    sign_ok: bool
    rms_heat_flow_W: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def candidate_signature(c: Candidate, lin: Linearisation, dt_s: float,
                        s_day: np.ndarray | None = None) -> np.ndarray:
    """Heat-flow signature [W] of a candidate along one day's trajectory (nominal value).

    Parameters
    ----------
    c : the candidate
    lin : the day's :class:`Linearisation`
    dt_s : sample period [s]
    s_day : (T,) the candidate's output sensitivity (needed for a sensor candidate)
    """
    T = lin.A.shape[0]
    if c.kind == "sensor":
        if s_day is None:
            raise ConfigError(f"candidate {c.name}: a sensor signature needs its sensitivity")
        delta = c.nominal() * s_day
        j = lin.nodes.index(c.node)
        return lin.capacities[j] * (np.gradient(delta, dt_s) - lin.A[:, j, j] * delta)
    params = dict(lin.params)
    for p in c.effect_object.parameters:
        params.setdefault(p.name, np.full(T, float(p.value)))
    params[c.parameter] = np.full(T, c.nominal())
    return np.broadcast_to(c.heat_flow(params, lin.temps, lin.inputs), (T,)).astype(float)


def regress_on_candidates(estimates: Mapping[str, DisturbanceEstimate],
                          signatures: Mapping[str, np.ndarray],
                          candidates: Sequence[Candidate]) -> dict[str, DisturbanceFit]:
    """R^2, coefficient and sign of ``d_hat(node) = b q_c`` for every candidate.

    Parameters
    ----------
    estimates : node -> :class:`DisturbanceEstimate`
    signatures : candidate name -> (N,) signature over the same samples [W]
    candidates : the candidates
    """
    out = {}
    for c in candidates:
        if c.name not in signatures or c.node not in estimates:
            continue
        d = estimates[c.node].heat_flow_W
        q = signatures[c.name]
        qq = float(q @ q)
        dd = float(d @ d)
        if qq == 0 or dd == 0:
            continue
        b = float(d @ q) / qq
        r2 = 1.0 - float(np.sum((d - b * q) ** 2)) / dd
        out[c.name] = DisturbanceFit(c.name, c.node, r2, b, b * c.nominal(), b > 0,
                                     float(np.sqrt(dd / d.size)))
    return out


def sensitivity_by_day(sens: Sensitivities, name: str, problems: Sequence, channel: int = 0
                       ) -> dict[str, np.ndarray]:
    """The stacked sensitivity of candidate ``name`` back on each day's time axis."""
    out = {}
    for d, ch, idx, sl in sens.blocks:
        if ch != channel:
            continue
        prob = problems[d]
        v = np.zeros(prob.time_s.size)
        v[idx] = sens.s[name][sl]
        out[prob.day_id] = v
    return out
