"""View (b): the unknown heat flow [W], by an augmented-state Kalman filter and smoother.

Around the fitted model's trajectory the node temperatures of one family (cabin: air,
interior mass, shell; coolant; catalyst) deviate by ``dT`` with linearised dynamics

    d(dT)/dt = A(t) dT + e_j d(t) / C_j,       d(t) random walk [W],

where ``A(t)`` is the Jacobian of the node energy balances (every switched-on effect's
numpy heat flow, finite-differenced along the trajectory) and ``d`` an unknown heat flow
on node ``j``. The residual ``y - yhat`` of the measured node is the measurement. The
state is discretised exactly (matrix exponential per sample, :func:`expm_batch`); filterpy's
``KalmanFilter.batch_filter`` and ``rts_smoother`` give the smoothed ``d_hat(t)``. The
random-walk intensity is chosen by maximum likelihood over a short grid.

Each candidate's heat-flow signature (its heat flow with the nominal parameter along the
trajectory; for a sensor lag or a heat flow on an unmeasured node the equivalent
measured-node heat flow of its output shift ``delta``, in the same linear model the
smoother uses: ``C_0 (d delta/dt - A_00 delta - A_0u x_u)`` where the unmeasured nodes
``x_u`` respond to ``delta``, ``dx_u/dt = A_uu x_u + A_u0 delta``) is then regressed on
the ``d_hat`` of the measured node, with the existing parameters' directions (their output
sensitivities through the same linear smoother) as nuisance regressors:
``d_hat = b q_c + N g``; the partial R^2 of ``q_c``, the coefficient (``b`` times the
nominal value = estimated parameter) and the sign.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter

from thermid.errors import ConfigError
from thermid.ident.diagnose.candidates import FAMILIES, Candidate
from thermid.ident.diagnose.params import param_arrays
from thermid.ident.diagnose.score import Sensitivities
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
Q_GRID_W = (10.0, 30.0, 100.0)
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
    _cache: dict = field(default_factory=dict, repr=False, compare=False)


def expm_batch(M: np.ndarray, order: int = 14) -> np.ndarray:
    """Matrix exponentials of a stack of small matrices (T, n, n), vectorised.

    Scaling and squaring: every matrix is scaled by ``2^-s`` to a 1-norm <= 0.5, the
    Taylor series is summed to ``order`` terms (truncation error below
    ``0.5^15 / 15! ~ 2e-17`` relative) and the result squared ``s`` times. The per-sample
    loop over :func:`scipy.linalg.expm` cost ~1 ms a matrix; this is a few matmuls over
    the whole stack.
    """
    M = np.asarray(M, dtype=float)
    nrm = np.abs(M).sum(axis=-2).max(axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(nrm, 1e-300) / 0.5))).astype(int)
    X = M / np.exp2(s)[:, None, None]
    n = M.shape[-1]
    eye = np.broadcast_to(np.eye(n), M.shape)
    E = eye.copy()
    term = eye.copy()
    for k in range(1, order + 1):
        term = term @ X / k
        E = E + term
    for j in range(int(s.max()) if s.size else 0):
        sq = s > j
        E[sq] = E[sq] @ E[sq]
    return E


def _unmeasured_transitions(lin: Linearisation, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample exact (zero-order hold) discretisation of the unmeasured nodes driven by
    the measured node, ``dx_u/dt = A_uu x_u + A_u0 x_0``: (Phi_u, Gamma_u) (cached)."""
    key = ("unmeasured", float(dt))
    if key not in lin._cache:
        T, n, _ = lin.A.shape
        u = n - 1
        M = np.zeros((T, n, n))
        M[:, :u, :u] = lin.A[:, 1:, 1:] * dt
        M[:, :u, u] = lin.A[:, 1:, 0] * dt
        E = expm_batch(M)
        lin._cache[key] = (E[:, :u, :u].copy(), E[:, :u, u].copy())
    return lin._cache[key]


def equivalent_heat_flow(lin: Linearisation, delta: np.ndarray, dt_s: float) -> np.ndarray:
    """Heat flow [W] on the measured node that shifts its temperature by ``delta`` [K] in
    the linearised family model (the unmeasured nodes respond to the shift).

    ``q = C_0 (d delta/dt - A_00 delta - A_0u x_u)`` with
    ``dx_u/dt = A_uu x_u + A_u0 delta``, ``x_u(0) = 0``.

    Parameters
    ----------
    lin : the day's :class:`Linearisation`
    delta : (T,) shift of the measured node [K]
    dt_s : sample period [s]
    """
    delta = np.asarray(delta, dtype=float)
    T, n, _ = lin.A.shape
    coupling = np.zeros(T)
    if n > 1:
        Phi, Gam = _unmeasured_transitions(lin, dt_s)
        x = np.zeros(n - 1)
        X = np.zeros((T, n - 1))
        for k in range(T - 1):
            x = Phi[k] @ x + Gam[k] * delta[k]
            X[k + 1] = x
        coupling = np.einsum("tj,tj->t", lin.A[:, 0, 1:], X)
    return lin.capacities[0] * (np.gradient(delta, dt_s) - lin.A[:, 0, 0] * delta - coupling)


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
    problem : a :class:`~thermid.ident.replay.DayReplay`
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
    nuisance_W : (N, p) the existing parameters' directions through the same smoother [W]
    """

    node: str
    heat_flow_W: np.ndarray
    std_W: np.ndarray
    q_step_W: float
    log_likelihood: float
    day_slices: dict[str, slice]
    time_s: np.ndarray
    nuisance_W: np.ndarray


def _transitions(lin: Linearisation, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample (Phi, Gamma): exact discretisation of dT/dt = A T + w over ``dt``."""
    T, n, _ = lin.A.shape
    M = np.zeros((T, 2 * n, 2 * n))
    M[:, :n, n:] = np.eye(n) * dt
    M[:, :n, :n] = lin.A * dt
    E = expm_batch(M)
    return E[:, :n, :n].copy(), E[:, :n, n:].copy()


def _kf_day(lin: Linearisation, trans, node: str, r: np.ndarray, extra: np.ndarray, dt: float,
            q_step: float, r_var: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """filterpy filter + RTS smoother of the residual ``r``; the same (data-independent)
    linear smoother applied to the columns of ``extra`` (T, m)."""
    n = len(lin.nodes)
    j = lin.nodes.index(node)
    T = r.size
    m = n + 1
    Phi, Gam = trans
    F = np.zeros((T, m, m))
    F[:, :n, :n] = Phi
    F[:, :n, n] = Gam[:, :, j] / lin.capacities[j]
    F[:, n, n] = 1.0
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
    ok = np.isfinite(r)
    zs = [np.array([v]) if f else None for v, f in zip(r, ok, strict=True)]
    # filterpy predicts with Fs[k] before update k: Fs[k] is the transition k-1 -> k
    Fp = np.concatenate([np.eye(m)[None], F[:-1]], axis=0)
    mu, cov, mu_p, cov_p = kf.batch_filter(zs, Fs=Fp, Qs=Qs)
    S = cov_p[:, meas, meas] + r_var
    innov = np.where(ok, r - mu_p[:, meas], 0.0)
    ll = float(np.sum(np.where(ok, -0.5 * (np.log(2 * np.pi * S) + innov ** 2 / S), 0.0)))
    # rts_smoother propagates k -> k + 1 with Fs[k + 1]: the same array as the filter
    xs, ps, _, _ = kf.rts_smoother(mu, cov, Fs=Fp, Qs=Qs)
    # the same linear operator on the extra columns
    K = cov_p[:, :, meas] / S[:, None]
    ne = extra.shape[1]
    X = np.zeros((T, m, ne))
    x = np.zeros((m, ne))
    for k in range(T):
        x = Fp[k] @ x
        if ok[k]:
            x = x + np.outer(K[k], extra[k] - x[meas])
        X[k] = x
    if ne:
        for k in range(T - 2, -1, -1):
            Pp = Fp[k + 1] @ cov[k] @ Fp[k + 1].T + Qs[k + 1]
            C = np.linalg.solve(Pp.T, (cov[k] @ Fp[k + 1].T).T).T
            X[k] = X[k] + C @ (X[k + 1] - Fp[k + 1] @ X[k])
    return xs[:, n], np.sqrt(np.maximum(ps[:, n, n], 0.0)), ll, X[:, n, :]


def estimate_disturbance(problems: Sequence, values: Mapping[str, float], template,
                         family: str, node: str, channel: int = 0,
                         linearisations: Mapping[str, Linearisation] | None = None,
                         nuisance: Mapping[str, np.ndarray] | None = None,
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
    nuisance : day_id -> (T, p) output sensitivities to the existing free parameters; the
        same smoother maps them to heat-flow directions the refit could also take
    q_grid_W : random-walk step stds tried [W per 10 s]
    """
    lins = dict(linearisations or {})
    resid, trans = {}, {}
    for prob in problems:
        if prob.day_id not in lins:
            lins[prob.day_id] = linearise(prob, values, template, family)
        trans[prob.day_id] = _transitions(lins[prob.day_id], prob.dt_s)
        pred = prob.simulate(param_arrays(values, template, prob.day_id))[0]
        resid[prob.day_id] = prob.measured[:, channel] - pred[:, channel]
    rvar = {d: max(float(np.nanvar(np.diff(r))) / 2.0, 1e-8) for d, r in resid.items()}
    nz = {d: (np.zeros((resid[d].size, 0)) if nuisance is None else np.asarray(nuisance[d]))
          for d in resid}
    best = None
    for q in q_grid_W:
        runs = {}
        ll = 0.0
        for prob in problems:
            d = prob.day_id
            runs[d] = _kf_day(lins[d], trans[d], node, resid[d], nz[d][:, :0], prob.dt_s, q,
                              rvar[d])
            ll += runs[d][2]
        if best is None or ll > best[0]:
            best = (ll, q, runs)
    ll, q, runs = best
    if nuisance is not None:
        runs = {prob.day_id: _kf_day(lins[prob.day_id], trans[prob.day_id], node,
                                     resid[prob.day_id], nz[prob.day_id], prob.dt_s, q,
                                     rvar[prob.day_id]) for prob in problems}
    parts, sds, ts, nus, slices = [], [], [], [], {}
    row = 0
    for prob in problems:
        d, sd, _, nu = runs[prob.day_id]
        parts.append(d)
        sds.append(sd)
        nus.append(nu)
        ts.append(prob.time_s)
        slices[prob.day_id] = slice(row, row + d.size)
        row += d.size
    return DisturbanceEstimate(node, np.concatenate(parts), np.concatenate(sds), float(q),
                               float(ll), slices, np.concatenate(ts), np.vstack(nus))


@dataclass(frozen=True)
class DisturbanceFit:
    """Regression of the unknown heat flow on one candidate's signature.

    Attributes
    ----------
    candidate : candidate name
    node : node of the estimated heat flow (the measured node)
    r2 : partial R^2 of ``d_hat = b q_c + N g`` (N: the existing parameters' heat-flow
        directions, projected out) [-]
    coefficient : b, the multiple of the nominal candidate heat flow [-]
    parameter_estimate : b times the nominal parameter [candidate unit]
    sign_ok : b > 0 (the candidate's physical sign)
    rms_heat_flow_W : RMS of the estimated unknown heat flow [W]
    z : b over its standard error from the smoother's posterior std (pointwise,
        ignores the smoothing's autocorrelation: a ranking score, not a test) [-]
    """

    candidate: str
    node: str
    r2: float
    coefficient: float
    parameter_estimate: float
    sign_ok: bool
    rms_heat_flow_W: float
    z: float = 0.0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def candidate_signature(c: Candidate, lin: Linearisation, dt_s: float,
                        s_day: np.ndarray | None = None) -> tuple[str, np.ndarray]:
    """Heat-flow signature [W] of a candidate along one day's trajectory (nominal value).

    A heat flow on the measured node (cabin air, coolant, catalyst) is its physical heat
    flow. A heat flow on an unmeasured node (interior mass, shell) or a sensor effect is
    mapped to the measured node: the heat flow there that gives the same output shift
    ``delta = nominal * s`` in the linear model the smoother uses, the unmeasured nodes
    responding to the shift (:func:`equivalent_heat_flow`). The timing differs: shell heat
    reaches the air through the wall conductance, glass heat through the interior mass,
    and the smoother's air-node heat flow carries the same coupling.

    Parameters
    ----------
    c : the candidate
    lin : the day's :class:`Linearisation`
    dt_s : sample period [s]
    s_day : (T,) the candidate's output sensitivity (needed unless the candidate heats
        the measured node)

    Returns
    -------
    (node of the signature, (T,) signature [W])
    """
    T = lin.A.shape[0]
    measured = lin.nodes[0]
    if c.kind == "sensor" or c.node != measured:
        if s_day is None:
            raise ConfigError(f"candidate {c.name}: its signature needs its sensitivity")
        return measured, equivalent_heat_flow(lin, c.nominal() * np.asarray(s_day), dt_s)
    params = dict(lin.params)
    for p in c.effect_object.parameters:
        params.setdefault(p.name, np.full(T, float(p.value)))
    params[c.parameter] = np.full(T, c.nominal())
    return measured, np.broadcast_to(c.heat_flow(params, lin.temps, lin.inputs), (T,)).astype(float)


def regress_on_candidates(estimates: Mapping[str, DisturbanceEstimate],
                          signatures: Mapping[str, np.ndarray],
                          candidates: Sequence[Candidate]) -> dict[str, DisturbanceFit]:
    """R^2, coefficient and sign of ``d_hat(node) = b q_c`` for every candidate.

    Parameters
    ----------
    estimates : node -> :class:`DisturbanceEstimate`
    signatures : candidate name -> (node, (N,) signature over the same samples [W])
    candidates : the candidates
    """
    out = {}
    for c in candidates:
        if c.name not in signatures:
            continue
        node, sig = signatures[c.name]
        if node not in estimates:
            continue
        est = estimates[node]
        Q = _orth(est.nuisance_W)
        d = est.heat_flow_W - Q @ (Q.T @ est.heat_flow_W)
        q = sig - Q @ (Q.T @ sig)
        qq = float(q @ q)
        dd = float(d @ d)
        if qq == 0 or dd == 0:
            continue
        b = float(d @ q) / qq
        r2 = float(d @ q) ** 2 / (qq * dd)
        se = float(np.sqrt(np.sum(q * q * est.std_W ** 2))) / qq
        out[c.name] = DisturbanceFit(c.name, node, r2, b, b * c.nominal(), b > 0,
                                     float(np.sqrt(np.mean(est.heat_flow_W ** 2))),
                                     b / se if se > 0 else 0.0)
    return out


def _orth(A: np.ndarray) -> np.ndarray:
    if A.size == 0:
        return np.zeros((A.shape[0], 0))
    nrm = np.linalg.norm(A, axis=0)
    A = A[:, nrm > 0] / nrm[nrm > 0]
    if A.shape[1] == 0:
        return A
    Qm, R = np.linalg.qr(A)
    dg = np.abs(np.diag(R))
    return Qm[:, dg > 1e-8 * dg.max()]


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
