"""§5.1 integrated HVAC-powertrain calibration: the P1/P2/P3 coolant thresholds of
Table 5.1 that minimise the total vehicle energy of a known trip under the ASHRAE 55
comfort band (cabin 19-27 degC after warm-up, §5.1.1).

Two optimisers on the batch simulator (:meth:`thermid.sim.model.VehicleModel.simulate_trips`):

- :func:`optimise_grid` — the thesis's 10 x 10 x 10 grid, all 1,000 sets (and the baseline)
  in one batched kernel call;
- :func:`optimise_continuous` — scipy's ``differential_evolution`` with a fixed seed,
  ``vectorized=True``: each generation is one batched call.

Both return a :class:`CalibrationResult` (best set, its energies and engine-on events,
the baseline's, feasibility, and for the grid the whole domain as a table).

The §5.2 coordinated thermal management (:func:`coordinated_cases`) widens the domain so
that the engine restart may fall below the cold-start threshold or after the catalyst
cooled below light-off: the kernel charges the fuel penalties (cold start ``k_cs``,
light-off ``10 k_cs``) and counts their seconds, so the optimiser weighs them.

:func:`promised_vs_delivered` replays a recommendation on a second model (the testbench
truth) and, given the fits' covariances (:class:`FitUncertainty`), re-makes the promise
on parameter sets drawn from them (:func:`promise_band`): the promise's own 95 % band,
so a flagged gap can be told apart from what the fit days do not pin.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import differential_evolution

from thermid.errors import ConfigError
from thermid.sim.layout import PIDX, SUMMARY_NAMES, YIDX
from thermid.sim.model import VehicleModel
from thermid.sim.trip import TripConditions, kernel_trip, p_grid

BASELINE_P: dict[str, float] = {"P1_degC": 65.0, "P2_degC": 52.0, "P3_degC": 49.0}
"""Table 5.1: the test vehicle's thresholds [degC]."""

ASHRAE55_DEGC: tuple[float, float] = (19.0, 27.0)
"""Comfort band of ASHRAE Standard 55 as §5.1.1 states it: 67-82 degF [degC]."""

P_NAMES = ("P1_degC", "P2_degC", "P3_degC")

INTEGRATED_DOMAIN: dict[str, tuple[float, float]] = {
    "P1_degC": (60.0, 85.0), "P2_degC": (45.0, 60.0), "P3_degC": (40.0, 50.0),
}
"""§5.1 search domain [degC]: P3 stays near the cold-start threshold (49 degC)."""

COORDINATED_DOMAIN: dict[str, tuple[float, float]] = {
    "P1_degC": (60.0, 85.0), "P2_degC": (35.0, 60.0), "P3_degC": (25.0, 50.0),
}
"""§5.2 search domain [degC]: the restart may fall well below the cold-start threshold,
so the engine-on decision trades the cold-start and light-off penalties (§5.2)."""


def hvac_energy_J(y: np.ndarray) -> np.ndarray:
    """HVAC energy of Table 5.2 [J]: cabin heater + fuel (in CD mode the engine runs for
    heat; §1.4 counts its fuel as 'HVAC-Fuel (engine assist)'). ``y``: (..., n_summary)."""
    return y[..., YIDX["heater_energy_J"]] + y[..., YIDX["fuel_energy_J"]]


def total_vehicle_energy_J(y: np.ndarray) -> np.ndarray:
    """Total vehicle energy [J]: fuel + net battery energy, the §5.1 objective."""
    return y[..., YIDX["fuel_energy_J"]] + y[..., YIDX["battery_energy_J"]]


def feasible(y: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray,
             comfort_degC: tuple[float, float] = ASHRAE55_DEGC) -> np.ndarray:
    """ASHRAE 55 feasibility of each trip: cabin within ``comfort_degC`` after warm-up
    and the thresholds ordered P1 > P2 > P3 (the §3.4 stages in their order) [bool]."""
    lo, hi = comfort_degC
    ok = (y[..., YIDX["cabin_min_after_warmup_degC"]] >= lo) & (y[..., YIDX["cabin_max_after_warmup_degC"]] <= hi)
    return ok & (p1 > p2) & (p2 > p3)


@dataclass(frozen=True)
class TripEnergy:
    """Energies of one trip [MJ], its engine-on events and comfort [degC]."""

    heater_MJ: float
    fuel_MJ: float
    hvac_MJ: float
    battery_MJ: float
    total_MJ: float
    engine_on_events: int
    cold_start_penalty_s: float
    catalyst_penalty_s: float
    cabin_min_degC: float
    cabin_max_degC: float

    @classmethod
    def from_summary(cls, y: np.ndarray) -> TripEnergy:
        """From one row of kernel summaries (:data:`SUMMARY_NAMES` order)."""
        y = np.asarray(y, dtype=float)
        return cls(
            heater_MJ=float(y[YIDX["heater_energy_J"]] / 1e6), fuel_MJ=float(y[YIDX["fuel_energy_J"]] / 1e6),
            hvac_MJ=float(hvac_energy_J(y) / 1e6), battery_MJ=float(y[YIDX["battery_energy_J"]] / 1e6),
            total_MJ=float(total_vehicle_energy_J(y) / 1e6), engine_on_events=int(round(y[YIDX["engine_on_events"]])),
            cold_start_penalty_s=float(y[YIDX["cold_start_penalty_s"]]),
            catalyst_penalty_s=float(y[YIDX["catalyst_penalty_s"]]),
            cabin_min_degC=float(y[YIDX["cabin_min_after_warmup_degC"]]),
            cabin_max_degC=float(y[YIDX["cabin_max_after_warmup_degC"]]),
        )

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of a P1/P2/P3 optimisation.

    Attributes
    ----------
    method : ``"grid"`` or ``"differential_evolution"``
    best_P : the recommended thresholds [degC]
    best : energies of the recommended set; ``baseline`` those of Table 5.1's set
    feasible : whether the recommended set meets the comfort band (``False``: no set
        did; ``best`` is then the baseline)
    n_evaluated : trips simulated (baseline included)
    grid : the grid domain, one row per set (``P*_degC``, energies [MJ], events,
        ``feasible``); empty for the continuous optimiser
    comfort_degC : the comfort band used [degC]
    """

    method: str
    best_P: dict[str, float]
    best: TripEnergy
    baseline: TripEnergy
    feasible: bool
    n_evaluated: int
    grid: pd.DataFrame = field(default_factory=pd.DataFrame)
    comfort_degC: tuple[float, float] = ASHRAE55_DEGC
    expected: ExpectedSaving | None = None

    @property
    def promised_saving_percent(self) -> float:
        """The saving this recommendation promises [%]: the expected one over the fits'
        uncertainty for a robust choice (:func:`optimise_grid_robust`), else the point
        model's :attr:`total_saving_percent`."""
        return self.expected.saving_percent if self.expected is not None else self.total_saving_percent

    @property
    def hvac_saving_percent(self) -> float:
        """Δ HVAC energy of Table 5.2 (negative = saving) [%]."""
        return 100.0 * (self.best.hvac_MJ - self.baseline.hvac_MJ) / self.baseline.hvac_MJ

    @property
    def total_saving_percent(self) -> float:
        """Total vehicle energy saved against the baseline (positive = saving) [%]."""
        return 100.0 * (self.baseline.total_MJ - self.best.total_MJ) / self.baseline.total_MJ

    def table(self) -> pd.DataFrame:
        """Table 5.2 layout: heater, fuel, HVAC [MJ], Δ HVAC [%], plus events and total."""
        rows = []
        for name, e in (("Baseline", self.baseline), ("Optimal", self.best)):
            rows.append({"case": name, "heater_MJ": e.heater_MJ, "fuel_MJ": e.fuel_MJ, "hvac_MJ": e.hvac_MJ,
                         "delta_hvac_percent": 0.0 if name == "Baseline" else self.hvac_saving_percent,
                         "total_MJ": e.total_MJ, "engine_on_events": e.engine_on_events})
        return pd.DataFrame(rows).set_index("case")

    def as_dict(self) -> dict:
        """JSON-ready summary (the grid as columns of lists)."""
        d = {
            "method": self.method, "best_P_degC": dict(self.best_P), "feasible": self.feasible,
            "n_evaluated": self.n_evaluated, "comfort_degC": list(self.comfort_degC),
            "best": self.best.as_dict(), "baseline": self.baseline.as_dict(),
            "hvac_saving_percent": self.hvac_saving_percent, "total_saving_percent": self.total_saving_percent,
        }
        if self.expected is not None:
            d["expected"] = self.expected.as_dict()
        return d


@dataclass(frozen=True)
class ExpectedSaving:
    """A recommendation chosen for the saving it is expected to make over the fits' own
    uncertainty (:func:`optimise_grid_robust`).

    Attributes
    ----------
    saving_percent : the recommendation's mean saving over ``n_draws`` parameter sets drawn
        afresh (not those that chose it, whose best mean is biased upwards by the choice) [%]
    selection_saving_percent : its mean saving over the draws that chose it [%]
    feasible_fraction : share of the choosing draws on which it keeps the comfort band [-]
    min_feasible_fraction : the share a set needed to be chosen [-]
    point_P : the point model's own optimum (:func:`optimise_grid`) [degC]
    point_saving_percent : the saving the point model promises for ``point_P`` [%]
    point_expected_saving_percent : ``point_P``'s mean saving over the fresh draws [%]
    n_draws, seed : the draws (selection: ``draw_parameter_sets(seed)``, fresh: its
        :func:`fresh_seed`)
    """

    saving_percent: float
    selection_saving_percent: float
    feasible_fraction: float
    min_feasible_fraction: float
    point_P: dict[str, float]
    point_saving_percent: float
    point_expected_saving_percent: float
    n_draws: int
    seed: int

    def as_dict(self) -> dict:
        return {**self.__dict__, "point_P": dict(self.point_P)}


def _summaries(model: VehicleModel, cond: TripConditions, params: Mapping[str, np.ndarray],
               t_warmup_s: float) -> np.ndarray:
    """(B, n_summary) kernel summaries of the parameter sets on one trip (one batched call)."""
    inp, init = kernel_trip(cond)
    return model.simulate_trips([inp], dt_s=cond.dt_s, params=params, initial=[init], t_warmup_s=t_warmup_s)[0]


def grid_params(n: int = 10, domain: Mapping[str, tuple[float, float]] = INTEGRATED_DOMAIN) -> dict[str, np.ndarray]:
    """The n x n x n equally spaced grid of §5.1.1 over ``domain`` [degC]."""
    if n < 2:
        raise ConfigError(f"grid needs n >= 2 points per threshold, got {n}")
    return p_grid(domain["P1_degC"], domain["P2_degC"], domain["P3_degC"], n=n)


def select_best(y: np.ndarray, P: Mapping[str, np.ndarray], comfort_degC: tuple[float, float] = ASHRAE55_DEGC
                ) -> tuple[int, np.ndarray]:
    """Index of the feasible set of least total vehicle energy in (..., B, n_summary)
    summaries (-1 where none is feasible) and the feasibility mask."""
    ok = feasible(y, P["P1_degC"], P["P2_degC"], P["P3_degC"], comfort_degC)
    e = np.where(ok, total_vehicle_energy_J(y), np.inf)
    i = np.argmin(e, axis=-1)
    i = np.where(np.take_along_axis(ok, i[..., None], axis=-1)[..., 0], i, -1)
    return i, ok


def optimise_grid(
    cond: TripConditions | None = None,
    *,
    model: VehicleModel | None = None,
    n: int = 10,
    domain: Mapping[str, tuple[float, float]] = INTEGRATED_DOMAIN,
    baseline: Mapping[str, float] = BASELINE_P,
    comfort_degC: tuple[float, float] = ASHRAE55_DEGC,
    t_warmup_s: float = 900.0,
) -> CalibrationResult:
    """The §5.1.1 grid search: ``n**3`` threshold sets (and the baseline) in one batched
    simulator call; the feasible set of least total vehicle energy wins.

    Parameters
    ----------
    cond : trip conditions (default: the §5.1.1 case)
    model : vehicle model (default nominal; pass a fitted one, :mod:`thermid.ident.vehicle_model`)
    n : points per threshold [-]
    domain : (low, high) per threshold [degC]
    baseline : the thresholds the savings are measured against [degC]
    comfort_degC : cabin band after warm-up [degC]
    t_warmup_s : comfort is judged after this time [s]
    """
    cond = cond or TripConditions()
    model = model or VehicleModel()
    g = grid_params(n, domain)
    P = {k: np.concatenate([[float(baseline[k])], g[k]]) for k in P_NAMES}
    y = _summaries(model, cond, P, t_warmup_s)
    i, ok = select_best(y[1:], g, comfort_degC)
    base = TripEnergy.from_summary(y[0])
    best_i = int(i)
    best = TripEnergy.from_summary(y[1 + best_i]) if best_i >= 0 else base
    best_P = {k: float(g[k][best_i]) for k in P_NAMES} if best_i >= 0 else {k: float(baseline[k]) for k in P_NAMES}
    tab = pd.DataFrame({k: g[k] for k in P_NAMES})
    yy = y[1:]
    tab["heater_MJ"] = yy[:, YIDX["heater_energy_J"]] / 1e6
    tab["fuel_MJ"] = yy[:, YIDX["fuel_energy_J"]] / 1e6
    tab["hvac_MJ"] = hvac_energy_J(yy) / 1e6
    tab["total_MJ"] = total_vehicle_energy_J(yy) / 1e6
    tab["engine_on_events"] = yy[:, YIDX["engine_on_events"]].astype(int)
    tab["cabin_min_degC"] = yy[:, YIDX["cabin_min_after_warmup_degC"]]
    tab["cabin_max_degC"] = yy[:, YIDX["cabin_max_after_warmup_degC"]]
    tab["feasible"] = ok
    return CalibrationResult("grid", best_P, best, base, best_i >= 0, int(y.shape[0]), tab, tuple(comfort_degC))


ROBUST_FEASIBLE_FRACTION = 0.95
"""Share of the drawn parameter sets on which a robust recommendation must keep the
comfort band [-]."""


def fresh_seed(seed: int) -> int:
    """The seed of the draws that measure a robust choice, independent of ``seed``'s that
    made it (``SeedSequence([seed, 1])``)."""
    return int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0])


def optimise_grid_robust(
    cond: TripConditions | None = None,
    *,
    model: VehicleModel,
    uncertainty: FitUncertainty,
    n: int = 10,
    domain: Mapping[str, tuple[float, float]] = INTEGRATED_DOMAIN,
    n_draws: int = 32,
    seed: int = 0,
    min_feasible_fraction: float = ROBUST_FEASIBLE_FRACTION,
    baseline: Mapping[str, float] = BASELINE_P,
    comfort_degC: tuple[float, float] = ASHRAE55_DEGC,
    t_warmup_s: float = 900.0,
) -> CalibrationResult:
    """The grid search of :func:`optimise_grid` on the fits' uncertainty: every grid set and
    the baseline on ``n_draws`` parameter sets drawn from the fits' covariances
    (:func:`draw_parameter_sets`), and the set of the largest *mean* saving among those that
    keep the comfort band on at least ``min_feasible_fraction`` of the draws wins.

    The point optimum exploits the fitted values: where the saving steps with the
    parameters (an engine start more or less), a set on the edge of a step promises the
    step's good side, which the car delivers only if the fit is right to within that
    edge. The expected saving weighs the step by how likely the fit's own uncertainty puts
    the car on either side. The chosen set is then measured on as many fresh draws
    (:func:`fresh_seed`): its :class:`ExpectedSaving` is the promise. ``best`` holds the
    point model's energies for the chosen set (tables and series read as for the grid).

    Parameters
    ----------
    model : the fitted model (the draws replace its parameters of each family)
    uncertainty : the fits' covariances (:func:`thermid.ident.vehicle_model.fitted_uncertainty`)
    n_draws : parameter sets drawn [-]
    seed : seed of the choosing draws [-]
    min_feasible_fraction : share of draws a set must keep the comfort band on [-]
    cond, n, domain, baseline, comfort_degC, t_warmup_s : as :func:`optimise_grid`

    Raises
    ------
    ConfigError
        ``uncertainty`` has no family (nothing to draw: use :func:`optimise_grid`),
        ``n_draws < 2`` or ``min_feasible_fraction`` outside (0, 1].
    """
    if not uncertainty.families:
        raise ConfigError("a robust recommendation needs fits with a covariance: none was given "
                          "(optimise_grid gives the point optimum)")
    if n_draws < 2:
        raise ConfigError(f"a robust recommendation needs n_draws >= 2, got {n_draws}")
    if not 0.0 < min_feasible_fraction <= 1.0:
        raise ConfigError(f"min_feasible_fraction must lie in (0, 1], got {min_feasible_fraction}")
    cond = cond or TripConditions()
    point = optimise_grid(cond, model=model, n=n, domain=domain, baseline=baseline, comfort_degC=comfort_degC,
                          t_warmup_s=t_warmup_s)
    g = grid_params(n, domain)
    G = len(g["P1_degC"])
    draws = draw_parameter_sets(uncertainty, n_draws, seed)
    check_kernel_parameters(draws)
    P = {k: np.tile(np.concatenate([[float(baseline[k])], g[k]]), n_draws) for k in P_NAMES}
    y = _summaries(model, cond, {**P, **{k: np.repeat(v, G + 1) for k, v in draws.items()}},
                   t_warmup_s).reshape(n_draws, G + 1, -1)
    e = total_vehicle_energy_J(y)
    saving = 100.0 * (e[:, :1] - e[:, 1:]) / e[:, :1]
    ok = feasible(y[:, 1:], g["P1_degC"][None], g["P2_degC"][None], g["P3_degC"][None], comfort_degC)
    i, frac, mean = robust_pick(saving, ok, min_feasible_fraction)
    i = int(i)
    if i < 0:
        return point
    best_P = {k: float(g[k][i]) for k in P_NAMES}
    measured = {}  # the chosen set's and the point optimum's mean saving on the fresh draws [%]
    for key, sets in (("chosen", best_P), ("point", point.best_P)):
        b = promise_band(CalibrationResult("grid", sets, point.best, point.baseline, True, 0),
                         cond, model, uncertainty, n_draws=n_draws, seed=fresh_seed(seed), baseline=baseline,
                         comfort_degC=comfort_degC, t_warmup_s=t_warmup_s)
        measured[key] = float(np.mean(b.promised_percent))
    tab = point.grid.copy()
    tab["expected_saving_percent"] = mean
    tab["feasible_fraction"] = frac
    best = TripEnergy.from_summary(_summaries(model, cond, {k: np.array([v]) for k, v in best_P.items()},
                                              t_warmup_s)[0])
    exp = ExpectedSaving(measured["chosen"], float(mean[i]), float(frac[i]), float(min_feasible_fraction),
                         dict(point.best_P), point.total_saving_percent, measured["point"], int(n_draws), int(seed))
    return CalibrationResult("grid_robust", best_P, best, point.baseline, True,
                             point.n_evaluated + int(y.shape[0] * y.shape[1]) + 4 * n_draws + 1, tab,
                             tuple(comfort_degC), exp)


def robust_pick(saving_percent: np.ndarray, ok: np.ndarray, min_feasible_fraction: float = ROBUST_FEASIBLE_FRACTION
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The robust choice among grid sets from their savings on drawn parameter sets.

    Parameters
    ----------
    saving_percent : (..., n_draws, n_sets) saving of each set on each draw [%]
    ok : (..., n_draws, n_sets) the set keeps the comfort band on that draw [bool]
    min_feasible_fraction : share of draws a set must be comfortable on [-]

    Returns
    -------
    (index (...,) of the set of the largest mean saving among those comfortable on enough
    draws, -1 where none is; comfortable share (..., n_sets) [-]; mean saving (..., n_sets) [%])
    """
    frac = ok.mean(axis=-2)
    mean = saving_percent.mean(axis=-2)
    score = np.where(frac >= min_feasible_fraction - 1e-12, mean, -np.inf)
    i = np.argmax(score, axis=-1)
    good = np.isfinite(np.take_along_axis(score, i[..., None], axis=-1)[..., 0])
    return np.where(good, i, -1), frac, mean


def check_kernel_parameters(draws: Mapping[str, np.ndarray]) -> None:
    """Refuse drawn parameters the batched kernel does not take (numpy-path effects' own)."""
    unbatched = sorted(set(draws) - set(PIDX))
    if unbatched:
        raise ConfigError(f"parameters {unbatched} are not kernel parameters and cannot be drawn in the batch")


def optimise_continuous(
    cond: TripConditions | None = None,
    *,
    model: VehicleModel | None = None,
    domain: Mapping[str, tuple[float, float]] = INTEGRATED_DOMAIN,
    baseline: Mapping[str, float] = BASELINE_P,
    comfort_degC: tuple[float, float] = ASHRAE55_DEGC,
    seed: int = 0,
    popsize: int = 15,
    maxiter: int = 30,
    t_warmup_s: float = 900.0,
) -> CalibrationResult:
    """Continuous P1/P2/P3 optimum: scipy ``differential_evolution`` (fixed ``seed``,
    ``vectorized=True``, ``polish=False``), each generation one batched simulator call.

    Infeasible sets (comfort band or ordering) cost their total energy plus 1 GJ, so the
    search prefers any feasible set; the result is feasible only if the optimum is.
    Parameters as :func:`optimise_grid`; ``popsize``, ``maxiter`` as scipy's [-].
    """
    cond = cond or TripConditions()
    model = model or VehicleModel()
    inp, init = kernel_trip(cond)
    n_eval = [0]

    def run(P: Mapping[str, np.ndarray]) -> np.ndarray:
        n_eval[0] += int(np.size(P["P1_degC"]))
        return model.simulate_trips([inp], dt_s=cond.dt_s, params=P, initial=[init], t_warmup_s=t_warmup_s)[0]

    def cost(x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x.T).T  # (3, S)
        P = {k: np.asarray(x[j], dtype=float) for j, k in enumerate(P_NAMES)}
        y = run(P)
        ok = feasible(y, P["P1_degC"], P["P2_degC"], P["P3_degC"], comfort_degC)
        return total_vehicle_energy_J(y) + np.where(ok, 0.0, 1e9)

    bounds = [tuple(map(float, domain[k])) for k in P_NAMES]
    res = differential_evolution(cost, bounds, seed=seed, popsize=popsize, maxiter=maxiter, tol=1e-8,
                                 vectorized=True, updating="deferred", polish=False)
    Pb = {k: np.array([float(baseline[k]), float(res.x[j])]) for j, k in enumerate(P_NAMES)}
    y = run(Pb)
    ok = bool(feasible(y[1], Pb["P1_degC"][1], Pb["P2_degC"][1], Pb["P3_degC"][1], comfort_degC))
    base = TripEnergy.from_summary(y[0])
    best = TripEnergy.from_summary(y[1]) if ok else base
    best_P = {k: float(res.x[j]) for j, k in enumerate(P_NAMES)} if ok else {k: float(baseline[k]) for k in P_NAMES}
    return CalibrationResult("differential_evolution", best_P, best, base, ok, n_eval[0], pd.DataFrame(),
                             tuple(comfort_degC))


def optimise(cond: TripConditions | None = None, *, optimiser: str = "grid", **kwargs) -> CalibrationResult:
    """Dispatch to :func:`optimise_grid` (``"grid"``) or :func:`optimise_continuous` (``"de"``)."""
    if optimiser == "grid":
        return optimise_grid(cond, **kwargs)
    if optimiser in ("de", "differential_evolution"):
        return optimise_continuous(cond, **kwargs)
    raise ConfigError(f"optimiser must be 'grid' or 'de', got {optimiser!r}")


@dataclass(frozen=True)
class CoordinatedCases:
    """§5.2.1: Case A (baseline, engine status from the cold-start threshold P3 = 49 degC)
    and Case B (coordinated: the P-set chosen over :data:`COORDINATED_DOMAIN`, engine
    restart allowed below the cold-start and light-off thresholds with their penalties).

    ``integrated`` is the §5.1 optimum on the same trip (restart at or above 40 degC), so
    the table shows what the penalty-aware domain adds."""

    case_a: TripEnergy
    integrated: CalibrationResult
    case_b: CalibrationResult

    def table(self) -> pd.DataFrame:
        """Table 5.4 layout: fuel, battery, total [MJ], Δ total [%], events, penalty seconds."""
        rows = []
        for name, e, p in (("Case A (baseline)", self.case_a, BASELINE_P),
                           ("Integrated (§5.1)", self.integrated.best, self.integrated.best_P),
                           ("Case B (coordinated)", self.case_b.best, self.case_b.best_P)):
            rows.append({"case": name, **{k: p[k] for k in P_NAMES}, "fuel_MJ": e.fuel_MJ,
                         "battery_MJ": e.battery_MJ, "total_MJ": e.total_MJ,
                         "delta_total_percent": 100.0 * (e.total_MJ - self.case_a.total_MJ) / self.case_a.total_MJ,
                         "engine_on_events": e.engine_on_events, "cold_start_penalty_s": e.cold_start_penalty_s,
                         "catalyst_penalty_s": e.catalyst_penalty_s})
        return pd.DataFrame(rows).set_index("case")


def coordinated_cases(cond: TripConditions | None = None, *, model: VehicleModel | None = None, n: int = 10,
                      comfort_degC: tuple[float, float] = ASHRAE55_DEGC, t_warmup_s: float = 900.0
                      ) -> CoordinatedCases:
    """Cases A and B of §5.2.1 (default trip: the §5.2.1 warm start, cabin pre-conditioned,
    powertrain at ambient). The cold-start penalty ``k_cold_start_penalty`` applies while the
    coolant is below ``T_cold_start_degC`` (49 degC) and ten times it
    (``k_catalyst_penalty_ratio``) while the catalyst is below ``T_light_off_degC`` (300 degC)."""
    cond = cond or TripConditions(warm_start=True, warm_powertrain=False)
    model = model or VehicleModel()
    integ = optimise_grid(cond, model=model, n=n, comfort_degC=comfort_degC, t_warmup_s=t_warmup_s)
    coord = optimise_grid(cond, model=model, n=n, domain=COORDINATED_DOMAIN, comfort_degC=comfort_degC,
                          t_warmup_s=t_warmup_s)
    if coord.best.total_MJ > integ.best.total_MJ:
        coord = CalibrationResult(coord.method, integ.best_P, integ.best, coord.baseline, integ.feasible,
                                  coord.n_evaluated + integ.n_evaluated, coord.grid, coord.comfort_degC)
    return CoordinatedCases(integ.baseline, integ, coord)


def coordinated_cases_robust(cond: TripConditions | None = None, *, model: VehicleModel,
                             uncertainty: FitUncertainty, n: int = 10, n_draws: int = 32, seed: int = 0,
                             comfort_degC: tuple[float, float] = ASHRAE55_DEGC, t_warmup_s: float = 900.0
                             ) -> CoordinatedCases:
    """:func:`coordinated_cases` with robust recommendations (:func:`optimise_grid_robust`):
    Case A's thresholds on the integrated domain, Case B's on the coordinated one, Case B
    falling back to Case A's when that is expected to save more."""
    cond = cond or TripConditions(warm_start=True, warm_powertrain=False)
    kw = {"model": model, "uncertainty": uncertainty, "n": n, "n_draws": n_draws, "seed": seed,
          "comfort_degC": comfort_degC, "t_warmup_s": t_warmup_s}
    integ = optimise_grid_robust(cond, **kw)
    coord = optimise_grid_robust(cond, domain=COORDINATED_DOMAIN, **kw)
    if integ.promised_saving_percent > coord.promised_saving_percent:
        coord = CalibrationResult(coord.method, integ.best_P, integ.best, coord.baseline, integ.feasible,
                                  coord.n_evaluated + integ.n_evaluated, coord.grid, coord.comfort_degC,
                                  integ.expected)
    return CoordinatedCases(integ.baseline, integ, coord)


PROMISE_TOLERANCE_PP = 2.0
"""Promised and delivered savings differing by more than this are flagged [percentage points]."""


PROMISE_DRAWS = 32
"""Default number of parameter sets drawn from the fits' covariances for the promise's band [-]."""

PROMISE_BAND_PERCENTILES: tuple[float, float] = (2.5, 97.5)
"""Percentiles of the drawn promises that bound the promise's 95 % band [%]."""


@dataclass(frozen=True, eq=False)
class ParameterFamily:
    """One fit's estimates of the simulator parameters it identified and their covariance:
    the Gaussian approximation its 95 % intervals come from (the fit's Jacobian,
    inflated for autocorrelated residuals), so the draws carry the fit's correlations
    (e.g. the cabin's C_m and C_w, -0.98 on the thermal-mass days).

    Attributes
    ----------
    source : the fit it comes from (e.g. ``"coolant.json V01"``)
    names : simulator parameter names (units as :data:`thermid.sim.layout.ALL_PARAMETERS`)
    values : (k,) the estimates [units of ``names``]
    covariance : (k, k) covariance of the estimates [unit_i unit_j]
    lower, upper : (k,) the fit's bounds [units of ``names``]; draws outside are redrawn
    """

    source: str
    names: tuple[str, ...]
    values: np.ndarray
    covariance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        k = len(self.names)
        for attr, shape in (("values", (k,)), ("covariance", (k, k)), ("lower", (k,)), ("upper", (k,))):
            a = np.array(getattr(self, attr), dtype=float)
            if a.shape != shape:
                raise ConfigError(f"{self.source}: {attr} has shape {a.shape}, expected {shape} for {list(self.names)}")
            object.__setattr__(self, attr, a)
        if not (np.all(np.isfinite(self.values)) and np.all(np.isfinite(self.covariance))):
            raise ConfigError(f"{self.source}: estimates or covariance not finite; rerun the fit")
        out = (self.values < self.lower) | (self.values > self.upper)
        if out.any():
            raise ConfigError(f"{self.source}: estimates of {[n for n, o in zip(self.names, out, strict=True) if o]} lie "
                              "outside their bounds")


@dataclass(frozen=True)
class FitUncertainty:
    """What the fits recorded about their own values: ``families`` drawn together (one
    :class:`ParameterFamily` per fit with a covariance) and ``held``, the fitted values
    without one (kept at their values; each entry names the file and parameters)."""

    families: tuple[ParameterFamily, ...] = ()
    held: tuple[str, ...] = ()


def _square_root(fam: ParameterFamily) -> np.ndarray:
    """L with L L^T = the family's covariance: Cholesky, or the eigen square root when the
    covariance is only semi-definite (a zero covariance gives L = 0: every draw is the estimate)."""
    c = 0.5 * (fam.covariance + fam.covariance.T)
    try:
        return np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(c)
        if w.size and w.min() < -1e-9 * max(float(np.abs(w).max()), np.finfo(float).tiny):
            raise ConfigError(f"{fam.source}: covariance is not positive semi-definite (eigenvalue "
                              f"{w.min():.3g}); rerun the fit") from None
        return v * np.sqrt(np.clip(w, 0.0, None))


def draw_family(fam: ParameterFamily, n: int, rng: np.random.Generator, max_rounds: int = 1000) -> np.ndarray:
    """(n, k) draws of the multivariate normal N(values, covariance) truncated to the fit's
    bounds (rows outside are redrawn, so the correlations hold inside the box) [units of
    ``fam.names``].

    Raises
    ------
    ConfigError
        fewer than ``n`` of ``n * max_rounds`` draws fell inside the bounds.
    """
    L = _square_root(fam)
    kept: list[np.ndarray] = []
    got = 0
    for _ in range(max_rounds):
        x = fam.values + rng.standard_normal((n, len(fam.names))) @ L.T
        ok = np.all((x >= fam.lower) & (x <= fam.upper), axis=1)
        kept.append(x[ok])
        got += int(ok.sum())
        if got >= n:
            return np.concatenate(kept)[:n]
    raise ConfigError(f"{fam.source}: only {got} of {n * max_rounds} draws fell inside the bounds of "
                      f"{list(fam.names)}; the covariance is far wider than the bounds")


def draw_parameter_sets(uncertainty: FitUncertainty, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """``n`` parameter sets drawn family by family (:func:`draw_family`; family ``i`` from
    the ``i``-th child of ``SeedSequence(seed)``, so the draws are the same bytes for a seed)
    as {parameter: (n,) values [its unit]}. Parameters of no family are not in the result."""
    if n < 1:
        raise ConfigError(f"the promise's band needs n >= 1 draws, got {n}")
    kids = np.random.SeedSequence(int(seed)).spawn(len(uncertainty.families))
    out: dict[str, np.ndarray] = {}
    for fam, ss in zip(uncertainty.families, kids, strict=True):
        x = draw_family(fam, n, np.random.default_rng(ss))
        for j, name in enumerate(fam.names):
            if name in out:
                raise ConfigError(f"parameter {name!r} is drawn by two fits ({fam.source} and an earlier one)")
            out[name] = x[:, j]
    return out


def quadratic_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Multiple correlation of ``y`` with ``x`` and ``x**2`` [-]: the square root of the R^2
    of the least-squares fit y ~ a + b x + c x^2; |Pearson r| when ``y`` is linear in ``x``,
    and it also sees a promise that peaks inside the draws (non-monotone), which r misses."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    z = (x - x.mean()) / x.std()
    a = np.column_stack([np.ones_like(z), z, z * z])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    res, tot = y - a @ coef, y - y.mean()
    return float(np.sqrt(max(0.0, 1.0 - float(res @ res) / float(tot @ tot))))


def chance_correlation(n: int, level: float = 0.05) -> float:
    """The :func:`quadratic_correlation` a parameter without effect exceeds by chance in
    ``level`` of ``n`` independent normal draws [-]: R^2 ~ Beta(1, (n - 3) / 2) under
    the null (two regressors), so R^2 = 1 - level ** (2 / (n - 3)). 1 for n <= 3."""
    return 1.0 if n <= 3 else float(np.sqrt(1.0 - level ** (2.0 / (n - 3))))


def promise_drivers(promised_percent: np.ndarray, draws: Mapping[str, np.ndarray],
                    sources: Mapping[str, str]) -> list[dict]:
    """The drawn parameters ranked by how strongly the drawn promise follows them:
    [{"name", "source", "correlation" (Pearson r [-]), "quadratic_correlation" [-]}],
    largest :func:`quadratic_correlation` first. Parameters (or a promise) that do not vary
    across the draws have none and are left out."""
    p = np.asarray(promised_percent, dtype=float)
    rows: list[dict] = []
    if np.ptp(p) == 0.0:
        return rows
    for name, x in draws.items():
        x = np.asarray(x, dtype=float)
        if np.ptp(x) == 0.0:
            continue
        rows.append({"name": name, "source": sources.get(name, ""), "correlation": float(np.corrcoef(x, p)[0, 1]),
                     "quadratic_correlation": quadratic_correlation(x, p)})
    rows.sort(key=lambda r: (-r["quadratic_correlation"], r["name"]))
    return rows


@dataclass(frozen=True)
class PromiseBand:
    """The promise re-made on ``n_draws`` parameter sets drawn from the fits' covariances
    (:func:`draw_parameter_sets`), baseline and recommendation on each.

    Attributes
    ----------
    band_percent : (low, high) the 2.5 and 97.5 percentiles of the drawn promises [%]
    promised_percent : the promised saving of each draw [%]
    baseline_events, recommended_events : engine-on events of each draw [-]
    recommended_feasible : draws on which the recommendation keeps the comfort band [-]
    drivers : :func:`promise_drivers` of the draws
    chance_correlation : :func:`chance_correlation` of ``n_draws``: drivers below it are noise
    drawn : the families drawn (their ``source``); ``held`` the fitted values kept
    n_draws, seed : the draws [-]
    """

    band_percent: tuple[float, float]
    promised_percent: tuple[float, ...]
    baseline_events: tuple[int, ...]
    recommended_events: tuple[int, ...]
    recommended_feasible: int
    drivers: tuple[dict, ...]
    chance_correlation: float
    drawn: tuple[str, ...]
    held: tuple[str, ...]
    n_draws: int
    seed: int


def paired_draw_params(baseline: Mapping[str, float], chosen: Mapping[str, float],
                       draws: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Kernel parameters of the baseline and one chosen threshold set [degC] on each of the
    ``n`` parameter draws: the ``n`` baseline runs first, then the ``n`` chosen ones (the
    draws tiled twice), as :func:`paired_saving_percent` reads them."""
    n = len(next(iter(draws.values())))
    P = {k: np.repeat([float(baseline[k]), float(chosen[k])], n) for k in P_NAMES}
    return {**P, **{k: np.tile(v, 2) for k, v in draws.items()}}


def paired_saving_percent(energy_J: np.ndarray) -> np.ndarray:
    """The chosen set's total energy saving against the baseline on each draw [%], from the
    ``2 n`` total energies [J] of :func:`paired_draw_params`' runs."""
    n = energy_J.shape[0] // 2
    eb, er = energy_J[:n], energy_J[n:]
    return 100.0 * (eb - er) / eb


def promise_band(
    result: CalibrationResult,
    cond: TripConditions,
    model: VehicleModel,
    uncertainty: FitUncertainty,
    *,
    n_draws: int = PROMISE_DRAWS,
    seed: int = 0,
    baseline: Mapping[str, float] = BASELINE_P,
    comfort_degC: tuple[float, float] = ASHRAE55_DEGC,
    t_warmup_s: float = 900.0,
) -> PromiseBand:
    """The recommending ``model``'s promise for ``result.best_P`` against ``baseline`` on
    the trip ``cond``, re-made on ``n_draws`` parameter sets of the fits' own uncertainty:
    baseline and recommendation of every draw in one batched simulator call."""
    draws = draw_parameter_sets(uncertainty, n_draws, seed)
    check_kernel_parameters(draws)
    P = paired_draw_params(baseline, result.best_P, draws)
    y = _summaries(model, cond, P, t_warmup_s)
    yb, yr = y[:n_draws], y[n_draws:]
    promised = paired_saving_percent(total_vehicle_energy_J(y))
    ok = feasible(yr, P["P1_degC"][n_draws:], P["P2_degC"][n_draws:], P["P3_degC"][n_draws:], comfort_degC)
    lo, hi = np.percentile(promised, PROMISE_BAND_PERCENTILES)
    sources = {name: fam.source for fam in uncertainty.families for name in fam.names}
    ev = YIDX["engine_on_events"]
    return PromiseBand(
        (float(lo), float(hi)), tuple(float(x) for x in promised),
        tuple(int(round(x)) for x in yb[:, ev]), tuple(int(round(x)) for x in yr[:, ev]), int(ok.sum()),
        tuple(promise_drivers(promised, draws, sources)), chance_correlation(n_draws),
        tuple(f.source for f in uncertainty.families),
        tuple(uncertainty.held), int(n_draws), int(seed))


@dataclass(frozen=True)
class PromiseCheck:
    """A calibration recommended by one model (the fitted one) replayed on another (the
    truth vehicle): the savings promised and delivered [%], their gap [pp] and the flag,
    and, when the fits' covariances are given, the promise's own 95 % band.

    Attributes
    ----------
    case : label of the trip
    recommended_P : the recommendation [degC]
    promised_saving_percent : total vehicle energy saving the recommending model predicts [%]
    delivered_saving_percent : the saving on the truth model, same trip and sets [%]
        (``None`` without a truth model: real data, the promise alone)
    gap_pp : promised minus delivered [percentage points] (``None`` without a truth)
    flagged : ``|gap_pp| > tolerance_pp`` (the band does not change it; ``False`` without
        a truth)
    truth_baseline, truth_recommended : truth-model energies of both sets (``None``
        without a truth)
    promised_band_percent : (low, high) 95 % band of the promise over the fits' own
        uncertainty [%] (:func:`promise_band`), ``None`` without covariances
    within_fit_uncertainty : the delivered saving lies inside that band (``None`` without it)
    band : the draws behind the band (``None`` without it)
    recommendation : ``"point"`` (the fitted model's optimum, promising its own saving) or
        ``"expected"`` (:func:`optimise_grid_robust`: promising the expected saving)
    expected : the robust choice's :meth:`ExpectedSaving.as_dict` (``None`` for a point one)
    """

    case: str
    recommended_P: dict[str, float]
    promised_saving_percent: float
    delivered_saving_percent: float | None
    gap_pp: float | None
    flagged: bool
    tolerance_pp: float
    truth_baseline: TripEnergy | None
    truth_recommended: TripEnergy | None
    promised_band_percent: tuple[float, float] | None = None
    within_fit_uncertainty: bool | None = None
    band: PromiseBand | None = None
    recommendation: str = "point"
    expected: dict | None = None

    def as_dict(self) -> dict:
        """JSON-ready, the band's draws flat beside the check (module :mod:`thermid.sim.chapter5`
        documents the keys)."""
        d = {k: v for k, v in self.__dict__.items() if k != "band"}
        d["truth_baseline"] = None if self.truth_baseline is None else self.truth_baseline.as_dict()
        d["truth_recommended"] = None if self.truth_recommended is None else self.truth_recommended.as_dict()
        d["promised_band_percent"] = list(self.promised_band_percent) if self.promised_band_percent else None
        b = self.band
        if b is not None:
            d.update({"promise_n_draws": b.n_draws, "promise_seed": b.seed,
                      "promised_draws_percent": list(b.promised_percent),
                      "baseline_engine_on_events_draws": list(b.baseline_events),
                      "recommended_engine_on_events_draws": list(b.recommended_events),
                      "recommended_feasible_draws": b.recommended_feasible,
                      "promise_drivers": [dict(r) for r in b.drivers],
                      "promise_driver_chance_correlation": b.chance_correlation, "promise_drawn_fits": list(b.drawn),
                      "promise_held_fits": list(b.held)})
        return d


def promised_vs_delivered(
    result: CalibrationResult,
    cond: TripConditions,
    truth_model: VehicleModel | None,
    *,
    case: str = "",
    model: VehicleModel | None = None,
    uncertainty: FitUncertainty | None = None,
    n_draws: int = PROMISE_DRAWS,
    seed: int = 0,
    baseline: Mapping[str, float] = BASELINE_P,
    tolerance_pp: float = PROMISE_TOLERANCE_PP,
    t_warmup_s: float = 900.0,
) -> PromiseCheck:
    """Replay ``result``'s recommendation and the baseline on ``truth_model`` (e.g.
    :meth:`thermid.testbench.truth.FleetVehicle.model`) over the same trip ``cond``.

    With ``uncertainty`` (the fits' covariances, :func:`thermid.ident.vehicle_model.fitted_uncertainty`)
    and ``n_draws > 0`` the promise is re-made on ``n_draws`` draws of the recommending
    ``model`` (:func:`promise_band`, seeded by ``seed``): its 95 % band [%] and whether the
    delivered saving lies inside. Fits without any covariance give no band (``None``), not
    a zero-width one. ``flagged`` stays ``|gap| > tolerance_pp`` either way.

    ``truth_model=None`` (real data: no vehicle to deliver on) gives the promise and its
    band alone: delivered, gap, truth energies and ``within_fit_uncertainty`` are ``None``,
    ``flagged`` is ``False``."""
    promised = result.promised_saving_percent
    tb = tr = delivered = gap = None
    if truth_model is not None:
        P = {k: np.array([float(baseline[k]), float(result.best_P[k])]) for k in P_NAMES}
        y = _summaries(truth_model, cond, P, t_warmup_s)
        tb, tr = TripEnergy.from_summary(y[0]), TripEnergy.from_summary(y[1])
        delivered = 100.0 * (tb.total_MJ - tr.total_MJ) / tb.total_MJ
        gap = promised - delivered
    band = within = b = None
    if uncertainty is not None and uncertainty.families and n_draws > 0:
        if model is None:
            raise ConfigError("the promise's band needs the recommending model: pass model= beside uncertainty=")
        b = promise_band(result, cond, model, uncertainty, n_draws=n_draws, seed=seed, baseline=baseline,
                         comfort_degC=result.comfort_degC, t_warmup_s=t_warmup_s)
        band = b.band_percent
        within = None if delivered is None else bool(band[0] <= delivered <= band[1])
    exp = result.expected
    return PromiseCheck(case, dict(result.best_P), promised, delivered, gap,
                        gap is not None and bool(abs(gap) > tolerance_pp),
                        float(tolerance_pp), tb, tr, band, within, b, "point" if exp is None else "expected",
                        None if exp is None else exp.as_dict())


__all__ = [
    "ASHRAE55_DEGC", "BASELINE_P", "COORDINATED_DOMAIN", "CalibrationResult", "CoordinatedCases", "ExpectedSaving",
    "ROBUST_FEASIBLE_FRACTION", "check_kernel_parameters", "robust_pick", "fresh_seed", "optimise_grid_robust", "coordinated_cases_robust",
    "FitUncertainty", "INTEGRATED_DOMAIN", "chance_correlation", "PROMISE_BAND_PERCENTILES", "PROMISE_DRAWS", "PROMISE_TOLERANCE_PP",
    "P_NAMES", "ParameterFamily", "PromiseBand", "PromiseCheck", "SUMMARY_NAMES", "TripEnergy", "coordinated_cases", "draw_family",
    "draw_parameter_sets", "feasible", "grid_params", "hvac_energy_J", "optimise", "optimise_continuous",
    "optimise_grid", "paired_draw_params", "paired_saving_percent", "promise_band", "promise_drivers", "promised_vs_delivered", "quadratic_correlation", "select_best", "total_vehicle_energy_J",
]
