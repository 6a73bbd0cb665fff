"""Simulator benchmark (issue 16, `bench/sim.py`): what a user runs, through the public API.

Each figure is the best of ``--repeat`` runs in this process, wall time (``perf_counter``)
with CPU time (``process_time``, all threads) beside it and the spread (slowest run); a
figure that rests on a special case says so on its line. Measured in one run:

- ``mc50k_s``: 50,000 trips whose members all differ: 50 trips (ambient from the §5.3
  normal N(0.1 degC, 6.5 degC), irradiance uniform 0-500 W/m^2 at local noon) x 1000
  parameter sets (cabin and coolant heat capacities, UA values, catalyst capacity, P1/P2/P3,
  seeded draws), one ``VehicleModel.simulate_trips`` call (input tables built beforehand,
  as the §5.3 user builds them once); no two members share a trajectory (checked). The
  peer, in the same run on the same arrays: the same kernel without lane blocks
  (``run_batch(..., lanes=False)``: every member on the per-member path, the kernel as it
  was before lane blocks), its answer compared first (1e-9 relative), before either is timed;
- ``sweep50k_s``: the shared sweep, 1000 P1/P2/P3 sets x 50 ambients, one
  ``simulate_trips`` call; rests on trajectory sharing (grid members follow one trajectory
  until the §3.4 rules fork them; lane blocks play no part);
- ``trip_api_ms``: one 45-minute MTUDC trip at -10 degC from ``TripConditions``:
  ``trip_input_arrays`` + ``VehicleModel.simulate`` (recorded time series), inputs built
  included; rests on the cycle cache (a bundled cycle is loaded once per process);
  ``simulate_trip`` (the UTC-indexed table built too) and the DataFrame route
  (``trip_inputs`` + ``simulate``) on informational lines;
- ``vs_solve_ivp``: the same trip integrated by scipy ``solve_ivp`` (RK45, default
  tolerances) on the same model: the controller (heat-mode rules, engine on/off memory,
  battery heater) updated once per 1 s step from the state at the step start, the heat
  flows integrated continuously over the step, the energies as integrated states, the
  catalyst's heat-up (algebraic in the time since the engine start, Eq. (3.22)) at the
  step end. Its answer is checked against the kernel (final temperatures within 0.5 K,
  SOC within 0.005, energies within 2 %) before it is timed; the script fails if not.
  Ratio = peer time / kernel time for the recorded trip, both best of the same count;
- ``mc1000_grid_s``: §5.3 with N = 1,000 Monte Carlo ambients, each optimised on the
  1,000-point P1/P2/P3 grid (a million trips: 20 ``simulate_trips`` calls of 50 draws x
  1000 sets, argmin of the vehicle energy, fuel + battery, under the 19-27 degC comfort
  band), input building included; rests on trajectory sharing (the grid);
- ``robust_grid_s``: the robust recommendation ``thermid optimize`` makes by default
  (``calibration.optimise_grid_robust``: the §5.2.1 trip's 1000-point grid and baseline on
  32 parameter sets drawn from a coolant fit's covariance, one batched call, then its
  fresh-draw promise), against the peer a user writes without it: the fitted model re-made
  per draw (``with_parameters``) and ``optimise_grid`` on each, its per-draw savings checked
  against the batch's first; ``robust_vs_loop=`` is the peer's time over it.

Run from the checkout whose ``thermid`` is measured (``PYTHONPATH=.`` in a worktree; the
header prints which one); ``--only mc50k`` (or sweep50k, trip_api, vs_solve_ivp, mc1000_grid,
robust_grid, comma-separated) runs just those lines. The machine is shared: the header and footer print ``uptime``.
Ends with ``mc50k_s=``, ``sweep50k_s=``, ``trip_api_ms=``, ``vs_solve_ivp=``, ``mc1000_grid_s=``,
``robust_grid_s=``, ``robust_vs_loop=``.
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

import thermid
from thermid.sim import kernel as K
from thermid.sim.layout import DERIVED_NAMES, DIDX, MIDX, SIDX, STATE_NAMES, SUMMARY_NAMES, YIDX
from thermid.sim.model import VehicleModel
from thermid.sim.montecarlo import montecarlo
from thermid.sim.trip import (
    TripConditions,
    initial_states,
    p_grid,
    simulate_trip,
    trip_input_arrays,
    trip_inputs,
)

MC_SEED = 20260116
N_TRIPS, N_SETS = 50, 1000
COMFORT_DEGC = (19.0, 27.0)


def load() -> str:
    """The 1, 5 and 15 minute load averages (the machine is shared)."""
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def timed(fn, n: int) -> tuple[float, float, float, object]:
    """Best wall time, the CPU time of that run, the slowest wall time, the last result."""
    best, cpu, worst, out = np.inf, np.nan, 0.0, None
    for _ in range(n):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        t, c = time.perf_counter() - t0, time.process_time() - c0
        if t < best:
            best, cpu = t, c
        worst = max(worst, t)
    return best, cpu, worst, out


def line(label: str, best: float, cpu: float, worst: float, unit: str = "s", note: str = "") -> None:
    """One figure: best wall time, its CPU time (all threads), the slowest run and the
    1-minute load average when it was printed (the machine is shared)."""
    f = 1e3 if unit == "ms" else 1.0
    print(f"{label:<58}{best * f:>10.3f} {unit:<2} cpu {cpu * f:>9.3f} {unit:<2} (slowest {worst * f:.3f}; "
          f"load {os.getloadavg()[0]:.1f}){note}")


def inputs_of(cond: TripConditions) -> dict[str, np.ndarray]:
    cols = trip_input_arrays(cond)
    del cols["time_s"], cols["ghi_W_m2"]
    return cols


def mc_draws(model: VehicleModel) -> tuple[list, list, dict[str, np.ndarray]]:
    """The 50 trips and 1000 parameter sets of ``mc50k_s`` (seeded)."""
    rng = np.random.default_rng(MC_SEED)
    tables, inits = [], []
    for ta, ghi in zip(rng.normal(0.1, 6.5, N_TRIPS), rng.uniform(0.0, 500.0, N_TRIPS), strict=True):
        cond = TripConditions(ambient_temp_degC=float(ta), ghi_W_m2=float(ghi), start_utc="2026-01-15T17:00:00Z")
        tables.append(inputs_of(cond))
        inits.append(initial_states(cond))
    params = {n: model.parameters[n].value * rng.uniform(0.8, 1.2, N_SETS)
              for n in ("C_i", "C_m", "C_w", "C_cool", "C_cat", "UA_im", "UA_iw", "UA_ew")}
    params["P1_degC"] = rng.uniform(60.0, 80.0, N_SETS)
    params["P2_degC"] = rng.uniform(45.0, 60.0, N_SETS)
    params["P3_degC"] = rng.uniform(35.0, 50.0, N_SETS)
    return tables, inits, params


def kernel_arrays(model: VehicleModel, tables, inits, params) -> dict:
    """The arrays ``simulate_trips`` hands the kernel (for the previous kernel's run)."""
    Us = [model._input_matrix(u)[0] for u in tables]
    P = model.parameter_matrix(params)
    B, n = P.shape[0], len(Us)
    _, F, tabs = model._kernel_setup()
    return {"U": np.stack(Us), "P": np.tile(P, (n, 1)), "trip": np.repeat(np.arange(n), B), "F": F, "tabs": tabs,
            "S": np.concatenate([model.initial_state(U, i, B) for U, i in zip(Us, inits, strict=True)])}


def run_kernel(a: dict, lanes: bool = True) -> np.ndarray:
    """Summaries of a multi-trip batch by ``run_batch`` (summaries only; ``lanes=False``: the
    per-member path for every member, the kernel before lane blocks)."""
    B = a["P"].shape[0]
    S = a["S"].copy()
    M = np.zeros((B, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    Y = np.zeros((B, len(SUMMARY_NAMES)))
    K.run_batch(S, M, a["P"], a["U"], a["F"], 1.0, 1, True, *a["tabs"], False,
                np.zeros((1, 1, len(STATE_NAMES) + len(DERIVED_NAMES))), Y, 900.0, trip=a["trip"], lanes=lanes)
    return Y


def check_close(name: str, new: np.ndarray, ref: np.ndarray, rtol: float = 1e-9) -> float:
    """Largest relative difference; raises when above ``rtol``."""
    rel = float(np.max(np.abs(new - ref) / np.maximum(np.abs(ref), 1e-6)))
    if not rel <= rtol:
        raise SystemExit(f"bench/sim.py: {name}: the lane blocks and the per-member path differ by {rel:.3g} "
                         f"relative (> {rtol:g}); fix the kernel before timing it")
    return rel


def distinct_members(model: VehicleModel, a: dict) -> int:
    """Number of work units the kernel forms from the batch (= members when none share)."""
    B = a["P"].shape[0]
    M = np.zeros((B, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    _, bounds = K._sharing_units(a["S"], M, a["P"], np.zeros((B, len(SUMMARY_NAMES))), a["trip"], 1)
    return bounds.size - 1


# ----------------------------------------------------------------------------------- solve_ivp peer
ENERGY_RATES = (("heater_energy_J", DIDX["heater_power_W"], 1.0),
                ("fuel_energy_J", DIDX["fuel_rate_kg_s"], K.LHV),
                ("battery_energy_J", DIDX["battery_power_W"], 1.0),
                ("compressor_energy_J", DIDX["compressor_power_W"], 1.0),
                ("battery_heater_energy_J", DIDX["battery_heater_W"], 1.0))


def solve_ivp_trip(model: VehicleModel, cols: dict, init: dict) -> tuple[np.ndarray, dict[str, float]]:
    """The trip by ``solve_ivp`` (RK45, default tolerances) on the kernel's model.

    Per 1 s step: the controller (kernel phase 1, ``controller_step``) once from the state
    at the step start; the heat flows (kernel phase 2, ``integrate_step`` with h = 1 s gives
    x + f(x)) integrated by RK45 over the step with the controller's signals held, the five
    energies as integrated states; the catalyst while the engine runs (algebraic in the time
    since the start, Eq. (3.22)), the controller memory and the event counts at the step end.
    Returns the final states and the energies [J] with the engine-on event count."""
    U, _ = model._input_matrix(cols)
    P = model.parameter_matrix(None)
    _, F, (fg, fo, fn, pw, ef) = model._kernel_setup()
    X = K.input_terms(U)
    S = model.initial_state(U, init, 1)
    M = np.zeros((1, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    Y = np.zeros((1, len(SUMMARY_NAMES)))
    Y[0, YIDX["cabin_min_after_warmup_degC"]] = 1e9
    Y[0, YIDX["cabin_max_after_warmup_degC"]] = -1e9
    D = np.zeros((1, len(DERIVED_NAMES)))
    QX = np.zeros((1, 7))
    NS = len(STATE_NAMES)
    lag = bool(F[K.E_LAG])
    z = np.concatenate([S[0], np.zeros(len(ENERGY_RATES))])
    Sw = np.empty_like(S)
    for k in range(U.shape[0]):
        K.controller_step(k, 1.0, True, S, M, P, U, X, D, fg, fo, fn, pw, ef)
        rates = np.array([D[0, j] * f for _, j, f in ENERGY_RATES])
        engine_on = D[0, DIDX["engine_on"]] > 0.5
        S_end, M_end, Y_end = S.copy(), M.copy(), Y.copy()  # discrete part: memory, events, catalyst heat-up
        K.integrate_step(k, 1.0, True, S_end, M_end, P, U, X, D, F, QX, 900.0, Y_end)

        def rhs(_t, zz, k=k, rates=rates, engine_on=engine_on):
            Sw[0] = zz[:NS]
            Mw, Yw = M.copy(), Y.copy()
            K.integrate_step(k, 1.0, True, Sw, Mw, P, U, X, D, F, QX, 900.0, Yw)
            dz = np.empty_like(zz)
            dz[:NS] = Sw[0] - zz[:NS]
            if not lag:
                dz[SIDX["cabin_sensor_temp_degC"]] = dz[SIDX["cabin_air_temp_degC"]]
            if engine_on:
                dz[SIDX["catalyst_temp_degC"]] = 0.0
            dz[NS:] = rates
            return dz

        z = solve_ivp(rhs, (float(k), float(k + 1)), z, method="RK45").y[:, -1]
        if engine_on:
            z[SIDX["catalyst_temp_degC"]] = S_end[0, SIDX["catalyst_temp_degC"]]
        S[0] = z[:NS]
        M[:] = M_end
        Y[:] = Y_end
    energies = {name: float(z[NS + i]) for i, (name, _, _) in enumerate(ENERGY_RATES)}
    energies["engine_on_events"] = float(Y[0, YIDX["engine_on_events"]])
    return S[0].copy(), energies


def kernel_trip_final(model: VehicleModel, cols: dict, init: dict) -> tuple[np.ndarray, np.ndarray]:
    """Final states and summary of the trip by the kernel (as ``simulate`` runs it)."""
    U, _ = model._input_matrix(cols)
    P = model.parameter_matrix(None)
    S = model.initial_state(U, init, 1)
    M = np.zeros((1, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    Y = np.zeros((1, len(SUMMARY_NAMES)))
    _, F, tabs = model._kernel_setup()
    OUT = np.zeros((1, U.shape[0], len(STATE_NAMES) + len(DERIVED_NAMES)))
    K.run_batch(S, M, P, U, F, 1.0, 1, True, *tabs, True, OUT, Y, 900.0)
    return S[0], Y[0]


def check_peer(x_ivp: np.ndarray, e_ivp: dict, x_k: np.ndarray, y_k: np.ndarray) -> str:
    """The peer's answer against the kernel's: temperatures within 0.5 K, SOC within 0.005,
    heater, fuel and battery energy within 2 %; raises otherwise."""
    soc = SIDX["soc_frac"]
    temps = [i for i in range(len(STATE_NAMES)) if i != soc]
    dT = float(np.max(np.abs(x_ivp[temps] - x_k[temps])))
    dsoc = abs(float(x_ivp[soc] - x_k[soc]))
    rel = {n: abs(e_ivp[n] - y_k[YIDX[n]]) / max(abs(y_k[YIDX[n]]), 1e3)  # (1 kJ floor: a zero energy)
           for n in ("heater_energy_J", "fuel_energy_J", "battery_energy_J")}
    msg = (f"max |dT| {dT:.3f} K, |dSOC| {dsoc:.5f}, energies " + ", ".join(f"{n} {100 * r:.2f} %" for n, r in rel.items())
           + f", engine-on events {e_ivp['engine_on_events']:.0f} vs {y_k[YIDX['engine_on_events']]:.0f}")
    if not (dT <= 0.5 and dsoc <= 0.005 and max(rel.values()) <= 0.02):
        raise SystemExit(f"bench/sim.py: the solve_ivp peer does not integrate the kernel's model: {msg}")
    return msg


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure (best is reported)")
    ap.add_argument("--no-reference", action="store_true", help="skip the per-member peer of mc50k")
    ap.add_argument("--no-mc-grid", action="store_true", help="skip mc1000_grid_s (about 20-60 s)")
    ap.add_argument("--only", default="", help="comma-separated lines to run: " + ", ".join(LINES))
    args = ap.parse_args(argv)
    only = {x.strip() for x in args.only.split(",") if x.strip()} or set(LINES)
    if only - set(LINES):
        ap.error(f"--only: unknown {sorted(only - set(LINES))}; choose from {', '.join(LINES)}")
    if args.no_mc_grid:
        only.discard("mc1000_grid")
    n = args.repeat
    print(f"thermid from {os.path.dirname(thermid.__file__)}; {numba.get_num_threads()} numba threads; {load()}")
    model = VehicleModel()
    cond = TripConditions(cycle="mtudc", ambient_temp_degC=-10.0)
    cols = inputs_of(cond)
    init = initial_states(cond)

    # compile / load the kernels (both paths, both kernels) outside the timings
    tables, inits, params = mc_draws(model)
    small = {k: v[:40] for k, v in params.items()}
    model.simulate_trips(tables[:2], params=small, initial=inits[:2])
    model.simulate(cols, initial=init)
    mc = kernel_arrays(model, tables, inits, params)
    mc_small = kernel_arrays(model, tables[:2], inits[:2], small)
    run_kernel(mc_small)
    if not args.no_reference:
        run_kernel(mc_small, lanes=False)
    print(f"{'case':<58}{'best':>13} {'cpu (all threads)':>18}")
    out: dict[str, str] = {}

    # mc50k_s: members that share nothing
    if "mc50k" in only:
        units = distinct_members(model, mc)
        if units != mc["P"].shape[0]:
            raise SystemExit(f"bench/sim.py: mc50k batch has {units} work units for {mc['P'].shape[0]} members")
        if not args.no_reference:  # the peer's answer checked before either is timed
            Y_mc = model.simulate_trips(tables, params=params, initial=inits)
            rel = check_close("mc50k", Y_mc.reshape(-1, len(SUMMARY_NAMES)), run_kernel(mc, lanes=False))
        t_mc, c_mc, w_mc, _ = timed(lambda: model.simulate_trips(tables, params=params, initial=inits), n)
        line(f"mc50k: {N_TRIPS} trips x {N_SETS} sets, all distinct (simulate_trips)", t_mc, c_mc, w_mc)
        out["mc50k_s"] = f"{t_mc:.3f}"
        if not args.no_reference:
            t_mo, c_mo, w_mo, _ = timed(lambda: run_kernel(mc, lanes=False), n)
            line("mc50k, per-member path (lanes=False, same arrays)", t_mo, c_mo, w_mo,
                 note=f"  -> {t_mo / t_mc:.2f}x wall, {c_mo / c_mc:.2f}x cpu; max rel. diff {rel:.1e}")
    if "sweep50k" in only:
        t_sw = sweep_line(model, n)
        out["sweep50k_s"] = f"{t_sw:.3f}"
    if "trip_api" in only:
        out["trip_api_ms"] = f"{api_lines(model, cond, n) * 1e3:.3f}"
    if "vs_solve_ivp" in only:
        t_member = t_mc / (N_TRIPS * N_SETS) if "mc50k" in only else None
        out["vs_solve_ivp"] = f"{ivp_lines(model, cols, init, n, t_member):.1f}"
    if "mc1000_grid" in only:
        out["mc1000_grid_s"] = f"{grid_line(model):.2f}"
    if "robust_grid" in only:
        t_rb, ratio = robust_lines(model)
        out["robust_grid_s"] = f"{t_rb:.3f}"
        out["robust_vs_loop"] = f"{ratio:.1f}"
    print(f"end: {load()}")
    for k, v in out.items():
        print(f"{k}={v}")


LINES = ("mc50k", "sweep50k", "trip_api", "vs_solve_ivp", "mc1000_grid", "robust_grid")
"""The benchmark's lines (``--only``)."""


def sweep_line(model: VehicleModel, n: int) -> float:
    """``sweep50k_s``: the shared P-grid sweep (best wall time [s])."""
    grid = p_grid(n=10)
    ambients = np.random.default_rng(0).normal(0.1, 6.5, 50)  # §5.3: N(0.1 degC, 6.5 degC), 50 samples
    conds = [TripConditions(cycle="mtudc", ambient_temp_degC=float(ta)) for ta in ambients]
    s_tables, s_inits = [inputs_of(c) for c in conds], [initial_states(c) for c in conds]
    t_sw, c_sw, w_sw, _ = timed(lambda: model.simulate_trips(s_tables, params=grid, initial=s_inits), n)
    line("sweep50k: 1000 P-sets x 50 ambients (simulate_trips)", t_sw, c_sw, w_sw, note="  [shared trajectories]")
    return t_sw


def api_lines(model: VehicleModel, cond: TripConditions, n: int) -> float:
    """``trip_api_ms``: one trip from ``TripConditions`` through the public API (best wall [s])."""
    n_api = max(20, 10 * n)
    t_api, c_api, w_api, _ = timed(lambda: model.simulate(inputs_of(cond), initial=initial_states(cond)), n_api)
    line("one MTUDC trip: trip_input_arrays + VehicleModel.simulate", t_api, c_api, w_api, unit="ms",
         note="  [cycle cached after the first call]")
    t_st, c_st, w_st, _ = timed(lambda: simulate_trip(cond), n_api)
    line("one MTUDC trip: simulate_trip (UTC table built)", t_st, c_st, w_st, unit="ms")
    t_df, c_df, w_df, _ = timed(lambda: model.simulate(trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]),
                                                       initial=initial_states(cond)), n_api)
    line("one MTUDC trip: DataFrame route (trip_inputs + simulate)", t_df, c_df, w_df, unit="ms")
    return t_api


def ivp_lines(model: VehicleModel, cols: dict, init: dict, n: int, t_member: float | None) -> float:
    """``vs_solve_ivp``: the same model by solve_ivp, checked, then timed; the ratio."""
    x_ivp, e_ivp = solve_ivp_trip(model, cols, init)
    x_k, y_k = kernel_trip_final(model, cols, init)
    print(f"solve_ivp peer check: {check_peer(x_ivp, e_ivp, x_k, y_k)}")
    n_ivp = max(2, min(n, 3))
    t_ivp, c_ivp, w_ivp, _ = timed(lambda: solve_ivp_trip(model, cols, init), n_ivp)
    t_kr, c_kr, w_kr, _ = timed(lambda: model.simulate(cols, initial=init), n_ivp)
    line("scipy solve_ivp RK45, same model, same trip", t_ivp, c_ivp, w_ivp)
    line("kernel, same trip recorded (simulate), same count", t_kr, c_kr, w_kr, unit="ms")
    if t_member:
        print(f"{'solve_ivp / kernel per trip in mc50k (informational)':<58}{t_ivp / t_member:>10.0f} x")
    return t_ivp / t_kr


def grid_line(model: VehicleModel) -> float:
    """``mc1000_grid_s``: §5.3 N = 1000, each draw optimised on the 1000-point grid, by the
    public §5.3 API that ``thermid montecarlo`` runs; a short run first so that compilation
    is not timed (one run [s])."""
    montecarlo(20, model=model, optimiser="grid", grid_n=10, seed=5)
    t_g, c_g, w_g, res = timed(lambda: montecarlo(1000, model=model, optimiser="grid", grid_n=10, seed=5), 1)
    line("mc1000 x grid 1000 (montecarlo(1000, optimiser='grid'))", t_g, c_g, w_g,
         note="  [shared trajectories; one run]")
    print(f"{'  mean integrated saving [%]':<58}{float(np.mean(res.savings())):>10.2f}")
    return t_g


def robust_lines(model: VehicleModel, n_draws: int = 32) -> tuple[float, float]:
    """``robust_grid_s`` (best of 2 [s]) and ``robust_vs_loop`` (the per-draw loop's time over it)."""
    from thermid.sim.calibration import (
        BASELINE_P,
        P_NAMES,
        FitUncertainty,
        ParameterFamily,
        _summaries,
        draw_parameter_sets,
        grid_params,
        optimise_grid,
        optimise_grid_robust,
        total_vehicle_energy_J,
    )

    cond = TripConditions(warm_start=True, warm_powertrain=False)
    names = ("C_cool", "alpha_fuel", "k_heater_loss")
    v = np.array([model.parameters[k].value for k in names])
    sd = v * np.array([0.02, 0.02, 0.15])
    unc = FitUncertainty((ParameterFamily("coolant (bench)", names, v, np.diag(sd ** 2), v * 0.5, v * 1.5),))
    draws = draw_parameter_sets(unc, n_draws, 0)
    # the peer's answer: each draw's own grid savings, against the batch's (its choosing draws)
    g = grid_params(10)
    P = {k: np.tile(np.concatenate([[BASELINE_P[k]], g[k]]), n_draws) for k in P_NAMES}
    y = _summaries(model, cond, {**P, **{k: np.repeat(x, g["P1_degC"].size + 1) for k, x in draws.items()}},
                   900.0).reshape(n_draws, g["P1_degC"].size + 1, -1)
    e = total_vehicle_energy_J(y)
    batch = 100.0 * (e[:, :1] - e[:, 1:]) / e[:, :1]

    def loop():
        out = []
        for j in range(n_draws):
            m = model.with_parameters(**{k: float(x[j]) for k, x in draws.items()})
            r = optimise_grid(cond, model=m, n=10)
            out.append(100.0 * (r.baseline.total_MJ - r.grid["total_MJ"].to_numpy()) / r.baseline.total_MJ)
        return np.array(out)

    peer = loop()
    worst = float(np.max(np.abs(peer - batch)))
    if worst > 1e-9:
        raise SystemExit(f"bench/sim.py: robust_grid peer disagrees with the batch by {worst:.3g} pp")
    print(f"robust_grid peer check: {n_draws} draws x 1000 sets, savings within {worst:.1e} pp")
    optimise_grid_robust(cond, model=model, uncertainty=unc, n=10, n_draws=4)  # compile outside the timing
    t_rb, c_rb, w_rb, _ = timed(lambda: optimise_grid_robust(cond, model=model, uncertainty=unc, n=10,
                                                             n_draws=n_draws), 2)
    line(f"robust grid: {n_draws} draws x 1001 sets + fresh promise", t_rb, c_rb, w_rb,
         note="  [optimise_grid_robust; shared trajectories within a draw]")
    t_lp, c_lp, w_lp, _ = timed(loop, 2)
    line(f"peer: optimise_grid per drawn model, {n_draws} calls", t_lp, c_lp, w_lp,
         note=f"  -> {t_lp / t_rb:.1f}x wall, {c_lp / c_rb:.1f}x cpu")
    return t_rb, t_lp / t_rb


if __name__ == "__main__":
    main()
