"""Fit benchmarks, one core: ``python bench/fit.py``.

Each benchmark is a function returning ``[(name, value), ...]``; :data:`BENCHMARKS` lists
them in order and :func:`main` runs them all, printing a readable line per benchmark and
then every ``name=value`` line at the end, in order. Add a benchmark by appending a
function to :data:`BENCHMARKS`.

Cabin (§4.1, Table 4.1): the thermal-mass fit of one 2 h characterisation day at 10 s
steps (target <= 0.2 s), a leave-one-day-out over 8 such days (target <= 3 s), and the
same fit done the usual way (scipy ``solve_ivp`` inside ``least_squares`` on the same
3-node model and data) for the ratio ``vs_solve_ivp_fit`` (= usual time / our time).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

Result = list[tuple[str, float | str]]


def _best_of(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _cabin_days(n: int):
    from thermid.ident.cabin import ThermalMassFitter
    from thermid.testbench.synthetic_days import synthetic_cabin_day

    fitter = ThermalMassFitter()
    probs = []
    for seed in range(n):
        frame, rep = synthetic_cabin_day("thermal_mass", seed=seed)
        probs.append(fitter.make_problem(frame, rep))
    return fitter, probs


def _solve_ivp_fit(prob) -> dict[str, float]:
    """The usual way: RK45 solve_ivp per residual evaluation, least_squares 2-point
    Jacobian; same 3-node equations (Eq. (3.1)-(3.3), (3.5)-(3.7)) and data."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import least_squares

    from thermid.sim.geometry import KELVIN, STEFAN_BOLTZMANN_W_M2_K4
    from thermid.sim.layout import ALL_PARAMETERS

    A_MASS, A_SHELL = ALL_PARAMETERS["A_mass_m2"].value, ALL_PARAMETERS["A_shell_m2"].value

    u = prob.inputs
    dt = prob.dt_s
    t_e, t_sky, q_h = u["ambient_temp_degC"], u["sky_temp_degC"], u["test_heater_power_W"]
    ua_im, ua_iw = ALL_PARAMETERS["UA_im"].value, ALL_PARAMETERS["UA_iw"].value
    eps_m, eps_w = ALL_PARAMETERS["eps_m"].value, ALL_PARAMETERS["eps_w"].value
    y = prob.measured[:, 0]
    t_eval = prob.time_s - prob.time_s[0]
    n = t_eval.size
    x0 = np.array([3.0e4, 8.0e4, 6.0e4, 50.0, y[0]])
    scale = np.abs(x0)

    def rhs(t, s, c_i, c_m, c_w, ua_ew):
        k = min(int(t / dt), n - 1)
        ti, tm, tw = s
        q_im = ua_im * (ti - tm)
        q_iw = ua_iw * (ti - tw)
        q_mw = STEFAN_BOLTZMANN_W_M2_K4 * eps_m * A_MASS * ((tm + KELVIN) ** 4 - (tw + KELVIN) ** 4)
        q_sky = STEFAN_BOLTZMANN_W_M2_K4 * eps_w * A_SHELL * ((tw + KELVIN) ** 4 - (t_sky[k] + KELVIN) ** 4)
        return [(q_h[k] - q_im - q_iw) / c_i, (q_im - q_mw) / c_m,
                (q_iw + ua_ew * (t_e[k] - tw) + q_mw - q_sky) / c_w]

    def resid(z):
        c_i, c_m, c_w, ua_ew, t0 = z * scale
        sol = solve_ivp(rhs, (0.0, t_eval[-1]), [t0, t0, t0], t_eval=t_eval,
                        args=(c_i, c_m, c_w, ua_ew), rtol=1e-6, atol=1e-6, max_step=dt)
        return sol.y[0] - y

    res = least_squares(resid, np.ones(5), bounds=(1e-3, 1e3), method="trf")
    return dict(zip(("C_i", "C_m", "C_w", "UA_ew", "T_i0"), res.x * scale, strict=True))


def bench_cabin() -> Result:
    """Thermal-mass fit, 8-day leave-one-day-out and the solve_ivp comparison."""
    fitter, probs = _cabin_days(8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitter.fit(probs[:1])  # compile / warm caches
        t_fit = _best_of(lambda: fitter.fit(probs[:1]), 5)
        ours = dict(fitter.params_)
        t_loo = _best_of(lambda: fitter.leave_one_day_out(probs), 2)
        t0 = time.perf_counter()
        usual = _solve_ivp_fit(probs[0])
        t_ivp = time.perf_counter() - t0
    print(f"cabin thermal-mass fit (2 h at 10 s, {len(fitter.free)} shared + T_i0 free): "
          f"{t_fit:.3f} s (target <= 0.2 s)")
    print(f"cabin leave-one-day-out over 8 days: {t_loo:.3f} s (target <= 3 s)")
    print(f"same fit with solve_ivp inside least_squares: {t_ivp:.3f} s "
          f"({t_ivp / t_fit:.1f}x slower)")
    for k in ("C_i", "C_m", "C_w", "UA_ew"):
        print(f"    {k}: ours {ours[k]:.6g}, solve_ivp {usual[k]:.6g}")
    return [("thermal_mass_fit_s", round(t_fit, 4)), ("loo8_s", round(t_loo, 4)),
            ("vs_solve_ivp_fit", round(t_ivp / t_fit, 1))]


BENCHMARKS: list[Callable[[], Result]] = [bench_cabin]
"""Benchmarks run by :func:`main`, in order (append yours)."""


# ---------------------------------------------------------------- powertrain (§3.3-3.8)
def bench_coolant() -> Result:
    """Coolant fit, Eq. (3.13): 3 cruise + 2 cold drives (1 Hz), 7 shared + 5 T_cool0 free."""
    from thermid.ident.coolant import CoolantFitter
    from thermid.ident.days import coolant_day, frame_days
    from thermid.testbench.synthetic_days import synthetic_coolant_day

    truth = dict(alpha_fuel=0.34, hA_cool_0=11.0, hA_cool_1=27.0, hA_cool_2=37.0, hA_cool_3=46.0,
                 k_heater_loss=0.25, C_cool=1.3e5)
    spec = [("cruise", -4, 20, 1), ("cruise", -4, 55, 2), ("cruise", 5, 55, 3),
            ("cold_mtudc", -4, 20, 4), ("cold_mtudc", -10, 20, 5)]
    probs = [coolant_day(d) for d in frame_days(
        {f"V01/d{i}": synthetic_coolant_day(k, seed=s, ambient_degC=a, speed_mph=v, truth=truth)
         for i, (k, a, v, s) in enumerate(spec)})]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        CoolantFitter(max_nfev=2).fit(probs[:1])  # compile / warm caches
        t = _best_of(lambda: CoolantFitter().fit(probs), 2)
    print(f"coolant fit ({len(probs)} days, {sum(p.time_s.size for p in probs)} samples): "
          f"{t:.3f} s (target <= 5 s)")
    return [("coolant_fit_s", round(t, 3))]


def bench_catalyst() -> Result:
    """Catalyst fit, Eqs. (3.21)-(3.22): cool-down engine fit + direct heat-up fit, 4 days."""
    from thermid.ident.catalyst import CatalystFitter
    from thermid.ident.days import frame_days
    from thermid.testbench.synthetic_days import synthetic_catalyst_day

    spec = [(-10, 5, 1500, 1.0), (0, 15, 1800, 0.97), (10, 25, 1300, 1.03), (20, 0, 2000, 1.0)]
    days = frame_days({f"V01/cat{i}": synthetic_catalyst_day(seed=i, ambient_degC=a, speed_m_s=v,
                                                             rpm=r, lam=lam)
                       for i, (a, v, r, lam) in enumerate(spec)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        CatalystFitter(max_nfev=2).fit(days)
        t = _best_of(lambda: CatalystFitter().fit(days), 2)
    print(f"catalyst fit (4 days, cool-down + heat-up): {t:.3f} s (target <= 5 s)")
    return [("catalyst_fit_s", round(t, 3))]


def bench_compressor() -> Result:
    """Compressor network training (LM, 2-10-1, 1.7e5 points as §3.8) on one core."""
    from thermid.ident.compressor_nn import fit_compressor_network
    from thermid.testbench.synthetic_days import synthetic_compressor_data

    X, y = synthetic_compressor_data(170_000, 0)
    fit = fit_compressor_network(X, y, method="lm", seed=0)
    print(f"compressor LM training (1.7e5 points): {fit.wall_time_s:.2f} s, {fit.epochs} epochs, "
          f"test R = {fit.regression['test'].r:.5f} (target <= 60 s)")
    return [("compressor_train_s", round(fit.wall_time_s, 2))]


BENCHMARKS += [bench_coolant, bench_catalyst, bench_compressor]


def main() -> None:
    lines: Result = []
    for bench in BENCHMARKS:
        lines += bench()
    for name, value in lines:
        print(f"{name}={value}")


if __name__ == "__main__":
    main()
