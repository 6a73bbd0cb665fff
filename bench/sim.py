"""Simulator benchmark (issue: foundation, `bench/sim.py`).

Measures, in one run on this machine:
- one 45-minute MTUDC trip of the full integrated model at 1 s steps (compiled kernel,
  inputs prepared once, as a batch user would);
- the §5.1 x §5.3 sweep: 1000 P1/P2/P3 sets x 50 ambient temperatures = 50,000 trips,
  one multi-trip kernel call (inputs of the 50 ambients stacked), best of 3;
- the same single trip integrated by scipy ``solve_ivp`` (RK45, default tolerances) with
  the same right-hand side (the kernel's two phases called per evaluation).
Ends with ``trip_ms=…``, ``sweep50k_s=…``, ``vs_solve_ivp=…``.

``vs_solve_ivp`` is per trip, as a user runs thousands of trips: the solve_ivp time of
one trip divided by the kernel's time per trip in the 50,000-trip sweep. The ratio to
the single recorded trip is printed on an informational line above (not name=value).
Other work on the machine slows both; run it a few times and keep the best.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from thermid.sim import kernel as K
from thermid.sim.layout import DERIVED_NAMES, MIDX, STATE_NAMES, SUMMARY_NAMES
from thermid.sim.model import VehicleModel, _default_engine_map
from thermid.sim.trip import TripConditions, initial_states, p_grid, trip_inputs


class PreparedTrip:
    """Kernel arrays of one trip, built once (what ``VehicleModel.simulate`` does per call)."""

    def __init__(self, model: VehicleModel, cond: TripConditions, params=None):
        inp = trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"])
        self.U, _ = model._input_matrix(inp)
        self.P = model.parameter_matrix(params)
        self.B = self.P.shape[0]
        self.S0 = model.initial_state(self.U, initial_states(cond), self.B)
        self.F = np.zeros(K.E_LAG + 1, dtype=np.bool_)
        for e in model.effect_objects:
            self.F[e.kernel_code] = True
        s = np.asarray(model.blower.fan_settings, float)
        self.fg = np.linspace(s[0], s[-1], 8 * int(round(s[-1] - s[0])) + 1)
        self.fo = np.interp(self.fg, s, model.blower.flows_m3_s["face/engine_off"])
        self.fn = np.interp(self.fg, s, model.blower.flows_m3_s["face/engine_on"])
        self.pw, self.ef = _default_engine_map()

    def run(self, record: bool = False):
        S = self.S0.copy()
        M = np.zeros((self.B, len(MIDX)))
        M[:, MIDX["heat_mode"]] = -1.0
        Y = np.zeros((self.B, len(SUMMARY_NAMES)))
        nout = len(STATE_NAMES) + len(DERIVED_NAMES)
        OUT = np.zeros((self.B, self.U.shape[0], nout) if record else (1, 1, nout))
        K.run_batch(S, M, self.P, self.U, self.F, 1.0, 1, True, self.fg, self.fo, self.fn,
                    self.pw, self.ef, record, OUT, Y, 900.0)
        return Y, OUT


class PreparedSweep:
    """Many prepared trips as one multi-trip batch: inputs stacked (n_trips, T, NI), members
    stacked trip after trip, ``trip`` the trip index of each member (one kernel call)."""

    def __init__(self, trips: list[PreparedTrip]):
        self.trips = trips
        self.U = np.stack([t.U for t in trips])
        self.P = np.concatenate([t.P for t in trips])
        self.S0 = np.concatenate([t.S0 for t in trips])
        self.trip = np.repeat(np.arange(len(trips)), [t.B for t in trips])
        self.B = self.P.shape[0]

    def run(self):
        t0 = self.trips[0]
        S = self.S0.copy()
        M = np.zeros((self.B, len(MIDX)))
        M[:, MIDX["heat_mode"]] = -1.0
        Y = np.zeros((self.B, len(SUMMARY_NAMES)))
        OUT = np.zeros((1, 1, len(STATE_NAMES) + len(DERIVED_NAMES)))
        K.run_batch(S, M, self.P, self.U, t0.F, 1.0, 1, True, t0.fg, t0.fo, t0.fn, t0.pw, t0.ef, False, OUT, Y,
                    900.0, trip=self.trip)
        return Y


def best_of(fn, n):
    best = np.inf
    for _ in range(n):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def solve_ivp_trip(pt: PreparedTrip) -> float:
    """The usual way: RK45 on x' = f(t, x) with the same physics, returns wall time [s]."""
    S = pt.S0[:1].copy()
    M = np.zeros((1, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    D = np.zeros((1, len(DERIVED_NAMES)))
    QX = np.zeros((1, 7))
    Y = np.zeros((1, len(SUMMARY_NAMES)))
    T = pt.U.shape[0]
    X = K.input_terms(pt.U)

    def rhs(t, x):
        k = min(int(t), T - 1)
        S[0, :] = x
        K.controller_step(k, 1.0, True, S, M, pt.P[:1], pt.U, X, D, pt.fg, pt.fo, pt.fn, pt.pw, pt.ef)
        S1 = S.copy()
        M1 = M.copy()
        K.integrate_step(k, 1.0, True, S1, M1, pt.P[:1], pt.U, X, D, pt.F, QX, 900.0, Y)
        return S1[0] - x

    rhs(0.0, pt.S0[0].copy())  # compile / load the stepping path outside the timing
    M[:] = 0.0
    M[:, MIDX["heat_mode"]] = -1.0
    Y[:] = 0.0
    t0 = time.perf_counter()
    solve_ivp(rhs, (0.0, float(T - 1)), pt.S0[0].copy(), method="RK45", max_step=10.0)
    return time.perf_counter() - t0


def main() -> None:
    model = VehicleModel()
    cond = TripConditions(cycle="mtudc", ambient_temp_degC=-10.0)
    single = PreparedTrip(model, cond)
    single.run(record=True)  # compile
    t_trip = best_of(lambda: single.run(record=True), 20)
    t_trip_sim = best_of(lambda: model.simulate(trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]),
                                                 initial=initial_states(cond)), 5)

    grid = p_grid(n=10)  # 1000 sets
    rng = np.random.default_rng(0)
    ambients = rng.normal(0.1, 6.5, 50)  # §5.3: N(0.1 degC, 6.5 degC), 50 samples
    sweep = PreparedSweep([PreparedTrip(model, TripConditions(cycle="mtudc", ambient_temp_degC=float(ta)), grid)
                           for ta in ambients])
    sweep.trips[0].run()  # compile / load the kernel outside the timing
    t_sweep = best_of(sweep.run, 3)
    t_ivp = solve_ivp_trip(single)
    print(f"{'case':<48}{'time':>14}")
    print(f"{'one MTUDC trip, kernel, 1 s steps, recorded':<48}{t_trip * 1e3:>11.3f} ms")
    print(f"{'one MTUDC trip via VehicleModel.simulate':<48}{t_trip_sim * 1e3:>11.3f} ms")
    print(f"{'sweep 1000 P-sets x 50 ambients (50k trips)':<48}{t_sweep:>12.3f} s")
    print(f"{'per trip in the sweep':<48}{t_sweep / 50000 * 1e3:>11.4f} ms")
    print(f"{'scipy solve_ivp RK45, same trip':<48}{t_ivp * 1e3:>11.1f} ms")
    print(f"{'solve_ivp / single recorded trip (informational)':<48}{t_ivp / t_trip:>12.1f} x")
    print(f"trip_ms={t_trip * 1e3:.4f}")
    print(f"sweep50k_s={t_sweep:.3f}")
    print(f"vs_solve_ivp={t_ivp / (t_sweep / 50000):.1f}")


if __name__ == "__main__":
    main()
