"""§5.3 Monte Carlo: random trips, each optimised, and the distribution of the savings.

The thesis draws 50 ambient temperatures from normal(0.1 degC, 6.5 degC) (Houghton MI,
October-May 2017, NSRDB) and optimises each trip; the savings are bimodal because the test
vehicle's engine assists the cabin heating only below 35 degF (2 degC, §5.3.2). Here:

- ambient from the thesis's normal, or resampled from a user's weather records
  (``weather=``: a table of ``temp_air`` [degC] and ``ghi`` [W m^-2], e.g. a TMY3 file's
  winter months read by :func:`thermid.pipelines.weather.read_winter_weather`);
- further random variables: trip duration, initial SOC, cabin set-point, irradiance
  (:class:`MonteCarloSpec`, each a (low, high) uniform range or fixed);
- every draw optimised (``optimiser="grid"``: the 10 x 10 x 10 grid; all draws of a chunk
  and all grid sets in **one** batched simulator call per trip length; ``"de"``:
  differential evolution per draw);
- each draw classified into its regime (:func:`classify_regime`) from the runs: the
  engine-on events of the baseline and of the optimum, so the modes of the savings are
  explained by what the vehicle did (:func:`regime_summary`);
- optionally each recommendation replayed on a second model (``truth_model=``, e.g. the
  testbench truth vehicle): the savings it promised against those it delivers;
- optionally robust recommendations (``robust_draws=``, grid only): each trip's grid on
  parameter sets drawn from the fits' covariances, the set of the largest mean saving
  among those comfortable on 95 % of them, promising that mean as measured on fresh draws
  (as :func:`thermid.sim.calibration.optimise_grid_robust` for one trip).

Chunks of draws are independent tasks run serially, in processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or on Dask (``executor="dask"``,
``address=``); each chunk draws its trips from its own child of
``numpy.random.SeedSequence(seed)`` (``spawn``), so every executor gives identical results.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.sim.calibration import (
    BASELINE_P,
    COORDINATED_DOMAIN,
    INTEGRATED_DOMAIN,
    P_NAMES,
    PROMISE_TOLERANCE_PP,
    ROBUST_FEASIBLE_FRACTION,
    CalibrationResult,
    FitUncertainty,
    check_kernel_parameters,
    draw_parameter_sets,
    feasible,
    fresh_seed,
    grid_params,
    hvac_energy_J,
    optimise_continuous,
    optimise_grid,
    paired_draw_params,
    paired_saving_percent,
    robust_pick,
    select_best,
    total_vehicle_energy_J,
)
from thermid.sim.layout import YIDX
from thermid.sim.model import VehicleModel
from thermid.sim.solar import sky_temperature_degC
from thermid.sim.trip import TripConditions, initial_states, kernel_trip

THESIS_AMBIENT_DEGC = (0.1, 6.5)
"""§5.3: mean and standard deviation of the ambient sample [degC]."""

EXECUTORS = ("serial", "process", "dask")
STRATEGY_DOMAINS: Mapping[str, Mapping[str, tuple[float, float]]] = {
    "integrated": INTEGRATED_DOMAIN, "coordinated": COORDINATED_DOMAIN,
}
"""§5.3.1 integrated HVAC-powertrain (Fig. 5.11) and §5.3.2 coordinated (Fig. 5.12) domains."""

@dataclass(frozen=True)
class MonteCarloSpec:
    """The random trip of §5.3.

    Attributes
    ----------
    base : the fixed conditions (cycle, site, start, ...); default the §5.1.1 trip
    ambient_mean_degC, ambient_sd_degC : normal ambient [degC] (thesis: 0.1, 6.5)
    weather : optional (M, 2) records ``temp_air`` [degC], ``ghi`` [W m^-2]; each draw
        takes one record uniformly (ambient and irradiance together) instead of the normal;
        the sun's position stays that of ``base.start_utc``
    duration_s : (low, high) uniform trip duration [s], rounded to ``duration_step_s``;
        ``None`` = the base trip's
    duration_step_s : rounding of the duration [s]: draws of one length share a batch
    initial_soc : (low, high) uniform initial SOC [-] or ``None`` (base)
    setpoint_degC : (low, high) uniform cabin set-point [degC] or ``None`` (base)
    ghi_W_m2 : (low, high) uniform irradiance [W m^-2] or ``None`` (base; ignored with
        ``weather``)
    """

    base: TripConditions = field(default_factory=TripConditions)
    ambient_mean_degC: float = THESIS_AMBIENT_DEGC[0]
    ambient_sd_degC: float = THESIS_AMBIENT_DEGC[1]
    weather: tuple[tuple[float, float], ...] | None = None
    duration_s: tuple[float, float] | None = None
    duration_step_s: float = 60.0
    initial_soc: tuple[float, float] | None = None
    setpoint_degC: tuple[float, float] | None = None
    ghi_W_m2: tuple[float, float] | None = None

    @staticmethod
    def weather_records(table: pd.DataFrame) -> tuple[tuple[float, float], ...]:
        """``weather`` from a table with ``temp_air`` [degC] and ``ghi`` [W m^-2] columns."""
        missing = [c for c in ("temp_air", "ghi") if c not in table.columns]
        if missing:
            raise ConfigError(f"weather table needs columns temp_air [degC] and ghi [W/m2]; missing {missing}")
        t = table[["temp_air", "ghi"]].dropna()
        if t.empty:
            raise ConfigError("weather table has no complete temp_air/ghi rows")
        return tuple((float(a), float(g)) for a, g in t.to_numpy())


def draw_conditions(spec: MonteCarloSpec, n: int, seed: np.random.SeedSequence | int) -> pd.DataFrame:
    """``n`` random trips of ``spec`` from one seed: columns ``ambient_temp_degC``,
    ``ghi_W_m2``, ``duration_s``, ``initial_soc``, ``setpoint_degC``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    rng = np.random.default_rng(ss)
    base = spec.base
    if spec.weather is not None:
        w = np.asarray(spec.weather, dtype=float)
        rec = w[rng.integers(0, w.shape[0], size=n)]
        amb, ghi = rec[:, 0], rec[:, 1]
    else:
        amb = rng.normal(spec.ambient_mean_degC, spec.ambient_sd_degC, size=n)
        ghi = (rng.uniform(*spec.ghi_W_m2, size=n) if spec.ghi_W_m2 is not None
               else np.full(n, float(np.max(np.asarray(base.ghi_W_m2, dtype=float)))))
    base_dur = base.duration_s if base.duration_s is not None else base.drive_cycle().duration_s
    if spec.duration_s is not None:
        step = float(spec.duration_step_s)
        dur = np.round(rng.uniform(*spec.duration_s, size=n) / step) * step
        dur = np.maximum(dur, step)
    else:
        dur = np.full(n, float(base_dur))
    soc = rng.uniform(*spec.initial_soc, size=n) if spec.initial_soc is not None else np.full(n, base.initial_soc)
    sp = (rng.uniform(*spec.setpoint_degC, size=n) if spec.setpoint_degC is not None
          else np.full(n, base.setpoint_degC))
    return pd.DataFrame({"ambient_temp_degC": amb, "ghi_W_m2": ghi, "duration_s": dur,
                         "initial_soc": soc, "setpoint_degC": sp})


def classify_regime(ambient_degC: float, assist_threshold_degC: float, feasible_found: bool,
                    events_baseline: int, events_optimal: int) -> str:
    """Regime of one draw, from its runs: ``"electric_only"`` (ambient at or above the
    engine-assist threshold, §5.3.1: the P-set does nothing), ``"no_feasible_set"``, or
    ``"assist_<b>to<o>"`` (engine-on events of baseline and optimum)."""
    if ambient_degC >= assist_threshold_degC:
        return "electric_only"
    if not feasible_found:
        return "no_feasible_set"
    return f"assist_{int(events_baseline)}to{int(events_optimal)}"


@dataclass(frozen=True)
class _Task:
    index: int
    n: int
    seed: np.random.SeedSequence
    spec: MonteCarloSpec
    model: VehicleModel
    truth_model: VehicleModel | None
    optimiser: str
    strategies: tuple[str, ...]
    grid_n: int
    baseline: tuple[float, float, float]
    comfort_degC: tuple[float, float]
    t_warmup_s: float
    de_maxiter: int
    de_popsize: int
    robust: tuple[dict[str, np.ndarray], dict[str, np.ndarray]] | None = None


ROBUST_TRIPS_PER_CALL = 4
"""Trips per kernel call of the robust grid [-]: its members are trips x draws x grid sets,
and the kernel's parameter matrix of 4 trips x 32 draws x 2001 sets is ~0.25 GB (the
demo's 8 trips took 0.98 GB of memory at the peak with 8 per call, 0.75 GB with 4, the
same results and time)."""


def _trip_tables(spec: MonteCarloSpec, draws: pd.DataFrame) -> tuple[list[dict[str, np.ndarray]], list[dict]]:
    """Kernel input columns (name -> array) and initial states of each draw; draws without
    sun share the base columns of their trip length (only ambient, sky and set-point
    change), so building a chunk's inputs costs little beside the kernel."""
    tables, inits, cache = [], [], {}
    for r in draws.itertuples(index=False):
        cond = replace(spec.base, ambient_temp_degC=float(r.ambient_temp_degC), ghi_W_m2=float(r.ghi_W_m2),
                       duration_s=float(r.duration_s), initial_soc=float(r.initial_soc),
                       setpoint_degC=float(r.setpoint_degC))
        if r.ghi_W_m2 > 0.0:
            inp = {k: v.to_numpy(dtype=float) for k, v in kernel_trip(cond)[0].items()}
        else:
            key = float(r.duration_s)
            if key not in cache:
                cache[key] = {k: v.to_numpy(dtype=float) for k, v in kernel_trip(replace(cond, ghi_W_m2=0.0))[0].items()}
            base = cache[key]
            amb = np.full(base["ambient_temp_degC"].shape, float(r.ambient_temp_degC))
            inp = {**base, "ambient_temp_degC": amb, "sky_temp_degC": sky_temperature_degC(amb),
                   "setpoint_degC": np.full(amb.shape, float(r.setpoint_degC))}
        tables.append(inp)
        inits.append(initial_states(cond))
    return tables, inits


def _energies(y: np.ndarray) -> dict[str, np.ndarray]:
    return {"total_MJ": total_vehicle_energy_J(y) / 1e6, "hvac_MJ": hvac_energy_J(y) / 1e6,
            "heater_MJ": y[..., YIDX["heater_energy_J"]] / 1e6, "fuel_MJ": y[..., YIDX["fuel_energy_J"]] / 1e6,
            "events": y[..., YIDX["engine_on_events"]]}


def _run_task(task: _Task) -> pd.DataFrame:
    """One chunk of draws: draw, simulate (one batched call per trip length for the grid),
    pick each draw's optimum per strategy, replay on the truth model."""
    spec, model = task.spec, task.model
    draws = draw_conditions(spec, task.n, task.seed)
    draws.insert(0, "draw", task.index + np.arange(task.n))
    base_P = dict(zip(P_NAMES, task.baseline, strict=True))
    assist = float(model.parameters["T_assist_threshold_degC"].value)
    dt = spec.base.dt_s
    out = draws.copy()
    tables, inits = _trip_tables(spec, draws)
    best_P: dict[str, np.ndarray] = {}
    if task.optimiser == "grid":
        grids = {s: grid_params(task.grid_n, STRATEGY_DOMAINS[s]) for s in task.strategies}
        P = {k: np.concatenate([[base_P[k]]] + [grids[s][k] for s in task.strategies]) for k in P_NAMES}
        y = np.empty((task.n, P["P1_degC"].size, len(YIDX)))
        lengths = np.array([t["ambient_temp_degC"].size for t in tables])
        for L in np.unique(lengths):
            idx = np.flatnonzero(lengths == L)
            y[idx] = model.simulate_trips([tables[i] for i in idx], dt_s=dt, params=P,
                                          initial=[inits[i] for i in idx], t_warmup_s=task.t_warmup_s)
        yb = y[:, 0]
        robust = None if task.robust is None else _robust_choice(task, tables, inits, lengths, P, grids)
        off = 1
        for s in task.strategies:
            g = grids[s]
            m = g["P1_degC"].size
            i, _ = select_best(y[:, off:off + m], g, task.comfort_degC)
            if robust is not None:  # the robust choice where a set is comfortable on enough draws
                i = np.where(robust[s][0] >= 0, robust[s][0], i)
            ys = np.where((i >= 0)[:, None], y[np.arange(task.n), off + np.maximum(i, 0)], yb)
            for k in P_NAMES:
                best_P[f"{s}_{k}"] = np.where(i >= 0, g[k][np.maximum(i, 0)], base_P[k])
            _fill(out, s, yb, ys, i >= 0)
            if robust is not None:
                out[f"{s}_feasible_fraction"] = robust[s][1]
            off += m
        if robust is not None:
            for s in task.strategies:
                out[f"{s}_expected_saving_percent"] = _fresh_saving(
                    task, tables, inits, base_P, {k: best_P[f"{s}_{k}"] for k in P_NAMES})
    else:
        yb_rows, ys_rows = {s: [] for s in task.strategies}, {s: [] for s in task.strategies}
        kids = task.seed.spawn(task.n)
        for j in range(task.n):
            cond = replace(spec.base, ambient_temp_degC=float(draws.ambient_temp_degC.iloc[j]),
                           ghi_W_m2=float(draws.ghi_W_m2.iloc[j]), duration_s=float(draws.duration_s.iloc[j]),
                           initial_soc=float(draws.initial_soc.iloc[j]),
                           setpoint_degC=float(draws.setpoint_degC.iloc[j]))
            for s in task.strategies:
                r = optimise_continuous(cond, model=model, domain=STRATEGY_DOMAINS[s], baseline=base_P,
                                        comfort_degC=task.comfort_degC, seed=int(kids[j].generate_state(1)[0]),
                                        maxiter=task.de_maxiter, popsize=task.de_popsize,
                                        t_warmup_s=task.t_warmup_s)
                for k in P_NAMES:
                    best_P.setdefault(f"{s}_{k}", np.empty(task.n))[j] = r.best_P[k]
                yb_rows[s].append(r.baseline)
                ys_rows[s].append((r.best, r.feasible))
        for s in task.strategies:
            _fill_de(out, s, yb_rows[s], ys_rows[s])
    for k, v in best_P.items():
        out[k] = v
    for s in task.strategies:
        out[f"{s}_regime"] = [classify_regime(a, assist, bool(f), int(b), int(o)) for a, f, b, o in zip(
            out.ambient_temp_degC, out[f"{s}_feasible"], out["baseline_events"], out[f"{s}_events"], strict=True)]
    if task.truth_model is not None:
        _replay(out, task, tables, inits, base_P)
    return out


def _robust_choice(task: _Task, tables, inits, lengths: np.ndarray, P: Mapping[str, np.ndarray],
                   grids: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per strategy: each trip's grid index of the largest mean saving over the choosing
    parameter draws among the sets comfortable on ``ROBUST_FEASIBLE_FRACTION`` of them (-1
    where none is), and the chosen set's comfortable share [-] (as
    :func:`~thermid.sim.calibration.optimise_grid_robust`)."""
    draws = task.robust[0]
    nd = len(next(iter(draws.values())))
    S = P["P1_degC"].size
    params = {**{k: np.tile(v, nd) for k, v in P.items()}, **{k: np.repeat(v, S) for k, v in draws.items()}}
    saving = np.empty((task.n, nd, S - 1))
    ok = np.empty((task.n, nd, S - 1), dtype=bool)
    for L in np.unique(lengths):
        idx = np.flatnonzero(lengths == L)
        for lo in range(0, idx.size, ROBUST_TRIPS_PER_CALL):
            sub = idx[lo:lo + ROBUST_TRIPS_PER_CALL]
            y = task.model.simulate_trips([tables[i] for i in sub], dt_s=task.spec.base.dt_s, params=params,
                                          initial=[inits[i] for i in sub], t_warmup_s=task.t_warmup_s)
            y = y.reshape(sub.size, nd, S, -1)
            e = total_vehicle_energy_J(y)
            saving[sub] = 100.0 * (e[..., :1] - e[..., 1:]) / e[..., :1]
            ok[sub] = feasible(y[..., 1:, :], P["P1_degC"][1:], P["P2_degC"][1:], P["P3_degC"][1:],
                               task.comfort_degC)
    out, off = {}, 0
    for s in task.strategies:
        m = grids[s]["P1_degC"].size
        i, frac, _ = robust_pick(saving[..., off:off + m], ok[..., off:off + m], ROBUST_FEASIBLE_FRACTION)
        out[s] = (i, np.where(i >= 0, frac[np.arange(task.n), np.maximum(i, 0)], np.nan))
        off += m
    return out


def _fresh_saving(task: _Task, tables, inits, base_P: Mapping[str, float],
                  chosen: Mapping[str, np.ndarray]) -> np.ndarray:
    """Each trip's mean saving of its chosen set over the fresh parameter draws [%]: the
    robust promise (the choosing draws' best mean is biased up by the choice)."""
    draws = task.robust[1]
    out = np.empty(task.n)
    for j in range(task.n):
        P = paired_draw_params(base_P, {k: chosen[k][j] for k in P_NAMES}, draws)
        y = task.model.simulate_trips([tables[j]], dt_s=task.spec.base.dt_s, params=P,
                                      initial=[inits[j]], t_warmup_s=task.t_warmup_s)[0]
        out[j] = float(np.mean(paired_saving_percent(total_vehicle_energy_J(y))))
    return out


def _fill(out: pd.DataFrame, s: str, yb: np.ndarray, ys: np.ndarray, ok: np.ndarray) -> None:
    eb, es = _energies(yb), _energies(ys)
    for k in ("total_MJ", "hvac_MJ", "heater_MJ", "fuel_MJ"):
        out[f"baseline_{k}"] = eb[k]
        out[f"{s}_{k}"] = es[k]
    out["baseline_events"] = eb["events"].astype(int)
    out[f"{s}_events"] = es["events"].astype(int)
    out[f"{s}_feasible"] = ok
    out[f"{s}_total_saving_percent"] = 100.0 * (eb["total_MJ"] - es["total_MJ"]) / eb["total_MJ"]
    out[f"{s}_hvac_saving_percent"] = 100.0 * (eb["hvac_MJ"] - es["hvac_MJ"]) / eb["hvac_MJ"]


def _fill_de(out: pd.DataFrame, s: str, base: Sequence, best: Sequence) -> None:
    def col(rows, attr):
        return np.array([getattr(r, attr) for r in rows], dtype=float)

    bs = [b for b, _ in best]
    for k in ("total_MJ", "hvac_MJ", "heater_MJ", "fuel_MJ"):
        out[f"baseline_{k}"] = col(base, k)
        out[f"{s}_{k}"] = col(bs, k)
    out["baseline_events"] = col(base, "engine_on_events").astype(int)
    out[f"{s}_events"] = col(bs, "engine_on_events").astype(int)
    out[f"{s}_feasible"] = np.array([f for _, f in best], dtype=bool)
    out[f"{s}_total_saving_percent"] = 100.0 * (out["baseline_total_MJ"] - out[f"{s}_total_MJ"]) / out["baseline_total_MJ"]
    out[f"{s}_hvac_saving_percent"] = 100.0 * (out["baseline_hvac_MJ"] - out[f"{s}_hvac_MJ"]) / out["baseline_hvac_MJ"]


def _replay(out: pd.DataFrame, task: _Task, tables, inits, base_P) -> None:
    """Each draw's baseline and recommended sets on the truth model: delivered savings."""
    truth = task.truth_model
    for s in task.strategies:
        delivered = np.empty(task.n)
        for j in range(task.n):
            P = {k: np.array([base_P[k], float(out[f"{s}_{k}"].iloc[j])]) for k in P_NAMES}
            y = truth.simulate_trips([tables[j]], dt_s=task.spec.base.dt_s, params=P, initial=[inits[j]],
                                     t_warmup_s=task.t_warmup_s)[0]
            e = total_vehicle_energy_J(y)
            delivered[j] = 100.0 * (e[0] - e[1]) / e[0]
        out[f"{s}_delivered_total_saving_percent"] = delivered
        promised = out.get(f"{s}_expected_saving_percent", out[f"{s}_total_saving_percent"])
        out[f"{s}_promised_saving_percent"] = promised
        gap = promised - delivered
        out[f"{s}_promise_gap_pp"] = gap
        out[f"{s}_promise_flag"] = np.abs(gap) > PROMISE_TOLERANCE_PP


def run_tasks(fn: Callable, tasks: Sequence, executor: str = "serial", *, max_workers: int | None = None,
              address: str | None = None) -> list:
    """``[fn(t) for t in tasks]`` serially, in processes or on a Dask cluster, in task order.

    Parameters
    ----------
    executor : ``"serial"``, ``"process"`` (ProcessPoolExecutor with spawned workers,
        ``max_workers``) or
        ``"dask"`` (a ``distributed.Client`` on ``address``, e.g. ``"tcp://10.0.0.5:8786"``;
        ``None`` starts a local cluster)
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if executor == "serial":
        return [fn(t) for t in tasks]
    if executor == "process":
        # spawn, not fork: the compiled kernel's thread pool (OpenMP) must not be forked
        with ProcessPoolExecutor(max_workers=max_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            return list(pool.map(fn, tasks))
    try:  # optional dependency (thermid[dask]), imported only when asked for
        from distributed import Client
    except ImportError as exc:
        raise ConfigError("executor='dask' needs the 'distributed' package: pip install 'thermid[dask]'") from exc
    client = Client(address) if address else Client(processes=False, n_workers=max_workers or 1)
    try:
        return client.gather(client.map(fn, list(tasks), pure=False))
    finally:
        client.close()


@dataclass(frozen=True)
class _SweepTask:
    cond: TripConditions
    model: VehicleModel
    grid_n: int
    domain: Mapping[str, tuple[float, float]]
    comfort_degC: tuple[float, float]


def _run_sweep_task(task: _SweepTask) -> CalibrationResult:
    return optimise_grid(task.cond, model=task.model, n=task.grid_n, domain=task.domain,
                         comfort_degC=task.comfort_degC)


def sweep(
    conditions: Sequence[TripConditions],
    *,
    model: VehicleModel | None = None,
    grid_n: int = 10,
    strategy: str = "integrated",
    comfort_degC: tuple[float, float] = (19.0, 27.0),
    executor: str = "serial",
    max_workers: int | None = None,
    address: str | None = None,
) -> list[CalibrationResult]:
    """The §5.1 grid optimum of each trip in ``conditions`` (one task each; one batched
    kernel call per trip), serially, in processes or on Dask (:func:`run_tasks`), in order.
    Deterministic: no random numbers are involved."""
    if strategy not in STRATEGY_DOMAINS:
        raise ConfigError(f"strategy must be one of {tuple(STRATEGY_DOMAINS)}, got {strategy!r}")
    model = model or VehicleModel()
    tasks = [_SweepTask(c, model, int(grid_n), STRATEGY_DOMAINS[strategy], tuple(comfort_degC)) for c in conditions]
    return run_tasks(_run_sweep_task, tasks, executor, max_workers=max_workers, address=address)


@dataclass(frozen=True)
class MonteCarloResult:
    """Per-draw table (conditions, baseline, optimum per strategy, savings [%], regime,
    and with a truth model the delivered savings and flags) and the run settings."""

    draws: pd.DataFrame
    strategies: tuple[str, ...]
    seed: int
    optimiser: str
    n: int
    robust_draws: int = 0
    robust_seed: int = 0

    def savings(self, strategy: str = "integrated", kind: str = "total") -> np.ndarray:
        """Savings per draw [%] (``kind``: ``"total"`` vehicle or ``"hvac"``)."""
        return self.draws[f"{strategy}_{kind}_saving_percent"].to_numpy()

    def regime_summary(self, strategy: str = "integrated") -> pd.DataFrame:
        """The modes of the savings: per regime the count, share, ambient range [degC] and
        the mean/min/max total and HVAC savings [%]."""
        return regime_summary(self.draws, strategy)

    def as_dict(self) -> dict:
        """JSON-ready: settings, per-strategy statistics and modes, and the draws."""
        stats = {}
        for s in self.strategies:
            t, h = self.savings(s, "total"), self.savings(s, "hvac")
            st = {"mean_total_saving_percent": float(np.mean(t)), "max_total_saving_percent": float(np.max(t)),
                  "mean_hvac_saving_percent": float(np.mean(h)), "max_hvac_saving_percent": float(np.max(h)),
                  "modes": regime_summary(self.draws, s).reset_index().to_dict(orient="records")}
            gap = f"{s}_promise_gap_pp"
            if gap in self.draws:
                st["mean_promised_total_saving_percent"] = float(self.draws[f"{s}_promised_saving_percent"].mean())
                st["mean_delivered_total_saving_percent"] = float(self.draws[f"{s}_delivered_total_saving_percent"].mean())
                st["n_flagged"] = int(self.draws[f"{s}_promise_flag"].sum())
                st["max_abs_promise_gap_pp"] = float(self.draws[gap].abs().max())
            stats[s] = st
        return {"n": self.n, "seed": self.seed, "optimiser": self.optimiser, "strategies": list(self.strategies),
                "recommendation": "expected" if self.robust_draws else "point",
                "robust_draws": self.robust_draws, "robust_seed": self.robust_seed,
                "statistics": stats, "draws": {c: self.draws[c].tolist() for c in self.draws.columns}}


def regime_summary(draws: pd.DataFrame, strategy: str = "integrated") -> pd.DataFrame:
    """Per regime of ``strategy``: ``n``, ``share``, ambient min/max [degC], mean/min/max
    total saving [%], mean HVAC saving [%] (sorted by count, largest first)."""
    g = draws.groupby(f"{strategy}_regime")
    t = f"{strategy}_total_saving_percent"
    tab = pd.DataFrame({
        "n": g.size(), "ambient_min_degC": g["ambient_temp_degC"].min(),
        "ambient_max_degC": g["ambient_temp_degC"].max(), "mean_total_saving_percent": g[t].mean(),
        "min_total_saving_percent": g[t].min(), "max_total_saving_percent": g[t].max(),
        "mean_hvac_saving_percent": g[f"{strategy}_hvac_saving_percent"].mean(),
    })
    tab.insert(1, "share", tab["n"] / len(draws))
    tab.index.name = "regime"
    return tab.sort_values(["n"], ascending=False, kind="stable")


def montecarlo(
    n: int = 50,
    *,
    spec: MonteCarloSpec | None = None,
    model: VehicleModel | None = None,
    truth_model: VehicleModel | None = None,
    optimiser: str = "grid",
    strategies: Sequence[str] = ("integrated",),
    grid_n: int = 10,
    seed: int = 0,
    chunk_size: int = 100,
    executor: str = "serial",
    max_workers: int | None = None,
    address: str | None = None,
    baseline: Mapping[str, float] = BASELINE_P,
    comfort_degC: tuple[float, float] = (19.0, 27.0),
    t_warmup_s: float = 900.0,
    de_maxiter: int = 20,
    de_popsize: int = 10,
    uncertainty: FitUncertainty | None = None,
    robust_draws: int = 0,
    robust_seed: int = 0,
) -> MonteCarloResult:
    """The §5.3 Monte Carlo: ``n`` random trips, each optimised.

    Parameters
    ----------
    n : number of draws, 1 .. 100,000 [-]
    spec : the random trip (default: thesis ambient normal, the §5.1.1 trip otherwise)
    model : the model that recommends (nominal, or fitted: :mod:`thermid.ident.vehicle_model`)
    truth_model : optional model the recommendations are replayed on (delivered savings)
    optimiser : ``"grid"`` (``grid_n``^3 sets; one batched call per chunk and trip length)
        or ``"de"`` (differential evolution per draw, seeds from the chunk's SeedSequence)
    strategies : ``"integrated"`` (§5.3.1) and/or ``"coordinated"`` (§5.3.2)
    seed : root of the ``SeedSequence``; chunk ``c`` draws from its ``c``-th spawned child
    chunk_size : draws per task [-] (results depend on it only through the draw order)
    executor, max_workers, address : see :func:`run_tasks`
    baseline : the thresholds savings are measured against [degC]
    comfort_degC : ASHRAE 55 band [degC]
    uncertainty, robust_draws, robust_seed : with ``robust_draws > 0`` (grid only) each
        trip's recommendation is robust, as :func:`~thermid.sim.calibration.optimise_grid_robust`:
        the grid on ``robust_draws`` parameter sets drawn from the fits' covariances
        (``draw_parameter_sets(uncertainty, robust_draws, robust_seed)``, the same sets for
        every trip and chunk), the set of the largest mean saving among those comfortable on
        95 % of them; its promise (``<strategy>_expected_saving_percent``) is its mean saving
        on as many fresh draws (``fresh_seed(robust_seed)``); the savings columns stay the
        fitted model's own at that set. 32 draws cost ~32x the point grid.
    """
    if not 1 <= int(n) <= 100_000:
        raise ConfigError(f"n must be between 1 and 100,000 draws, got {n}")
    if optimiser not in ("grid", "de"):
        raise ConfigError(f"optimiser must be 'grid' or 'de', got {optimiser!r}")
    bad = [s for s in strategies if s not in STRATEGY_DOMAINS]
    if bad or not strategies:
        raise ConfigError(f"strategies must be among {tuple(STRATEGY_DOMAINS)}, got {tuple(strategies)}")
    if chunk_size < 1:
        raise ConfigError(f"chunk_size must be >= 1, got {chunk_size}")
    spec = spec or MonteCarloSpec()
    model = model or VehicleModel()
    robust = None
    if robust_draws:
        if optimiser != "grid":
            raise ConfigError("robust recommendations (robust_draws > 0) need optimiser='grid'")
        if robust_draws < 2:
            raise ConfigError(f"robust_draws must be 0 (point recommendations) or >= 2, got {robust_draws}")
        if uncertainty is None or not uncertainty.families:
            raise ConfigError("robust recommendations need fits with a covariance (uncertainty=): none was given")
        robust = (draw_parameter_sets(uncertainty, int(robust_draws), int(robust_seed)),
                  draw_parameter_sets(uncertainty, int(robust_draws), fresh_seed(int(robust_seed))))
        check_kernel_parameters(robust[0])
    n_chunks = math.ceil(int(n) / int(chunk_size))
    kids = np.random.SeedSequence(int(seed)).spawn(n_chunks)
    tasks = [
        _Task(c * chunk_size, min(chunk_size, int(n) - c * chunk_size), kids[c], spec, model, truth_model,
              optimiser, tuple(strategies), int(grid_n), tuple(float(baseline[k]) for k in P_NAMES),
              tuple(comfort_degC), float(t_warmup_s), int(de_maxiter), int(de_popsize), robust)
        for c in range(n_chunks)
    ]
    parts = run_tasks(_run_task, tasks, executor, max_workers=max_workers, address=address)
    draws = pd.concat(parts, ignore_index=True)
    return MonteCarloResult(draws, tuple(strategies), int(seed), optimiser, int(n), int(robust_draws),
                            int(robust_seed))


__all__ = [
    "EXECUTORS", "MonteCarloResult", "MonteCarloSpec", "PROMISE_TOLERANCE_PP", "STRATEGY_DOMAINS",
    "THESIS_AMBIENT_DEGC", "classify_regime", "draw_conditions", "montecarlo", "regime_summary",
    "run_tasks", "sweep",
]
