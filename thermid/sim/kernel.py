"""Compiled (numba) kernel of the whole-vehicle model: controller + thermal network.

One time step is split into two compiled phases so that numpy-only effects can be
evaluated in between without changing the arithmetic:

1. :func:`_controller` computes the derived signals of the step (supply air, heater,
   engine, fuel, ...) from the states and the inputs (or copies them from the inputs
   in prescribed mode);
2. :func:`_integrate` sums the switched-on effects' heat flows, adds the externally
   computed heat flows ``qx`` and advances the states by forward Euler.

Both work on one member: states, memory and derived signals are tuples in layout order
(local variables, no arrays written inside a step), parameters are read from the member's
row of ``P`` and its constants ``c`` (:func:`_member`: reciprocals and products of
parameters, computed once per trajectory), inputs from the step's row of ``U`` and of
``X``, the input-only terms (:func:`input_terms`, computed once per trip). The fast path
(:func:`run_batch`) keeps a member's tuples in locals for the whole trip;
:func:`controller_step` and :func:`integrate_step` run one phase for the whole batch (the
stepping path of :mod:`thermid.sim.model`) by calling the same two functions per member.

Trajectory sharing (exact): members whose parameters, initial states and memory are
bit-identical except in the parameters read only by the §3.4 mode rules
(``MODE_RULE_SLOTS``: P1, P2, P3 of Table 5.1 and the two mode temperatures) are
simulated as one trajectory for as long as the rules give them the same mode, and fork
where they do not. A §5.1 calibration grid thus shares the cold start and, above the
engine-assist ambient, the whole trip, while each member gets exactly the numbers of a
run of its own. A multi-trip batch (inputs stacked per trip, a trip index per member)
runs the units of all its trips in one parallel region.

Lane blocks (members that share nothing, e.g. a §5.3 Monte Carlo whose draws differ in
heat capacities, UA values, ambient, sun and P-sets; integrated control, summaries only):
the lone members of a batch are packed, trip by trip, into blocks of ``LANES`` members
whose parameters, constants, states, memory, summaries and step temporaries are rows of
one scratch array (structure of arrays, members contiguous). A step is a sequence of
loops over the block's members (:func:`_run_lanes`): the arithmetic phases written as
selects with unconditional loads and stores, so the compiler turns them into SIMD
instructions; the table lookups, the heater core's exp and the catalyst's heat-up in
short scalar loops of their own, the catalyst's powers of the time since the engine start
from a table built once per batch (:func:`catalyst_tables`). The operations are those of
:func:`_controller`, :func:`_summarise` and :func:`_integrate` in the same order; the
compiler's reassociation (``fastmath``) of the two loop forms may differ in the last bits
(tests/test_kernel_reference.py: 1e-12 against the per-member path, 1e-9 against the numpy
stepping path). A physics change in those three functions must be made in the lane
phases (``_lane_*``) too; the tests compare them.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange
from numba.core import types
from numba.extending import intrinsic

from thermid.sim.builtin_effects import COOLANT_SPEED_BINS_M_S, N_KERNEL_EFFECTS
from thermid.sim.controls import (
    MODE_COAST,
    MODE_COLD_START,
    MODE_ELECTRIC,
    MODE_ENGINE_HEAT,
    MODE_SUPPLEMENT,
    heat_mode_next,
)
from thermid.sim.geometry import (
    CP_AIR_J_KG_K,
    CP_COOLANT_J_KG_K,
    GASOLINE_LHV_J_KG,
    KELVIN,
    STEFAN_BOLTZMANN_W_M2_K4,
)
from thermid.sim.layout import (
    DIDX,
    IIDX,
    MEMORY_NAMES,
    MIDX,
    NODE_STATE,
    PIDX,
    STATE_NAMES,
    SUMMARY_NAMES,
)


@intrinsic
def _borrowed(typingctx, arr):
    """A view of ``arr`` that is not reference counted (valid while the caller holds ``arr``).

    Arrays handed to an inlined function are reference counted at every call (two atomic
    operations on a counter the threads share); inside the step loop the kernel uses
    borrowed views instead."""
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, value=args[0])
        a.meminfo = context.get_constant_null(types.MemInfoPointer(sig.args[0].dtype))
        return a._getvalue()
    return arr(arr), codegen


@intrinsic
def _take_next(typingctx, counter):
    """Atomically ``counter[0] += 1``; returns the value before (a work queue shared by the
    threads of a parallel region: each takes the next unit when it is done with one)."""
    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, value=args[0])
        ptr = builder.bitcast(a.data, context.get_value_type(types.int64).as_pointer())
        return builder.atomic_rmw("add", ptr, context.get_constant(types.int64, 1), "monotonic")
    return types.int64(counter), codegen


if (len(STATE_NAMES), len(MEMORY_NAMES), len(SUMMARY_NAMES), len(DIDX), len(NODE_STATE), N_KERNEL_EFFECTS) != (
        9, 9, 13, 20, 7, 25):
    raise ImportError(
        "thermid/sim/kernel.py: the tuple helpers (_row9, _row13, _flags, integrate_step) assume 9 states, "
        "9 memory slots, 13 summaries, 20 derived signals, 7 nodes and 25 kernel effects; thermid/sim/layout.py "
        f"and builtin_effects.py have {len(STATE_NAMES)}, {len(MEMORY_NAMES)}, {len(SUMMARY_NAMES)}, {len(DIDX)}, "
        f"{len(NODE_STATE)}, {N_KERNEL_EFFECTS}"
    )

SIGMA = STEFAN_BOLTZMANN_W_M2_K4
CPA = CP_AIR_J_KG_K
CPC = CP_COOLANT_J_KG_K
LHV = GASOLINE_LHV_J_KG
K0 = KELVIN
V_BINS = np.array(COOLANT_SPEED_BINS_M_S)
V0, V1, V2, V3 = COOLANT_SPEED_BINS_M_S

# parameter slots
p_C_i, p_C_m, p_C_w, p_C_cool, p_C_hl, p_C_cat, p_C_batt = (
    PIDX[n] for n in ("C_i", "C_m", "C_w", "C_cool", "C_hl", "C_cat", "C_batt")
)
p_UA_im, p_UA_iw, p_UA_ew, p_eps_m, p_eps_w = (PIDX[n] for n in ("UA_im", "UA_iw", "UA_ew", "eps_m", "eps_w"))
p_q_occ, p_Q_aux, p_alpha_w, p_alpha_m, p_tau_g = (
    PIDX[n] for n in ("q_occupant_W", "Q_aux_W", "alpha_w", "alpha_m", "tau_g")
)
p_k_inf, p_h_v, p_eta_th, p_alpha_fuel = (PIDX[n] for n in ("k_inf_kg_m", "h_v_W_s_m3_K", "eta_test_heater", "alpha_fuel"))
p_hA0, p_hA1, p_hA2, p_hA3, p_k_hl = (PIDX[n] for n in ("hA_cool_0", "hA_cool_1", "hA_cool_2", "hA_cool_3", "k_heater_loss"))
p_k_blower = PIDX["k_blower_W_K_s_m3"]
p_hAc0, p_hAcv, p_kcT, p_hAcv2 = (PIDX[n] for n in ("hA_cat_0", "hA_cat_v", "k_cat_T", "hA_cat_v2"))
p_UA_b, p_R_b, p_tau_s = (PIDX[n] for n in ("UA_batt", "R_batt_ohm", "tau_sensor_s"))
p_A_shell, p_A_mass, p_eta_ptc = (PIDX[n] for n in ("A_shell_m2", "A_mass_m2", "eta_ptc"))
p_P1, p_P2, p_P3, p_Talone, p_Tassist = (
    PIDX[n] for n in ("P1_degC", "P2_degC", "P3_degC", "T_heater_alone_off_degC", "T_assist_threshold_degC")
)
p_Phmax, p_Phred, p_Thlset, p_tauhl, p_taumix = (
    PIDX[n] for n in ("P_heater_max_W", "P_heater_reduced_W", "T_heater_loop_set_degC", "tau_heater_loop_s", "tau_loop_mix_s")
)
MODE_RULE_SLOTS = (p_P1, p_P2, p_P3, p_Talone, p_Tassist)
"""Parameter slots read only by the §3.4 mode rules (:func:`_mode_next`): members that differ
only in these follow the same trajectory for as long as the rules give them the same mode."""
_MODE_RULE_COLUMNS = np.array(MODE_RULE_SLOTS)
p_UAcore, p_mcore, p_kpsup, p_Tsupmax, p_Tsupmin, p_recirc = (
    PIDX[n] for n in ("UA_core_W_K", "m_coolant_core_kg_s", "kp_supply", "T_supply_max_degC", "T_supply_min_degC", "recirc_frac")
)
p_fanmin, p_fanmax, p_kfan, p_Qcoolmax, p_etaac = (
    PIDX[n] for n in ("fan_min", "fan_max", "k_fan_per_K", "Q_cool_max_W", "eta_carnot_ac")
)
p_Pemin, p_Pemax, p_rpm0, p_rpmkw, p_mfidle = (
    PIDX[n] for n in ("P_engine_min_W", "P_engine_max_W", "rpm_idle", "rpm_per_kW", "m_fuel_idle_kg_s")
)
p_kcs, p_Tcs, p_kcat, p_Tlo, p_etagen = (
    PIDX[n] for n in ("k_cold_start_penalty", "T_cold_start_degC", "k_catalyst_penalty_ratio", "T_light_off_degC", "eta_generator")
)
p_Ebatt, p_Vbatt, p_soccs, p_Pevmax, p_Paux12 = (
    PIDX[n] for n in ("E_battery_J", "V_battery_V", "soc_cs", "P_ev_max_W", "P_aux_12V_W")
)
p_Pbh, p_Tbh, p_bhband, p_rho = (
    PIDX[n] for n in ("P_battery_heater_W", "T_battery_heater_on_degC", "battery_heater_band_K", "air_density_kg_m3")
)
p_C1, p_C2, p_C3, p_C4, p_C5, p_C6, p_C7, p_C8 = (PIDX[f"C{i}"] for i in range(1, 9))
p_kwmode, p_kwoff, p_kwband, p_kwwin = (
    PIDX[n] for n in ("engine_keep_warm_mode", "T_keep_warm_off_degC", "keep_warm_band_K", "soc_keep_warm_window")
)

# inputs
u_Tamb, u_Tsky, u_Swall, u_Sglass, u_v, u_occ, u_von, u_Pth, u_Tset, u_Ptrac, u_lam = (
    IIDX[n] for n in ("ambient_temp_degC", "sky_temp_degC", "solar_wall_W", "solar_glass_W", "vehicle_speed_m_s",
                      "occupants", "vehicle_on", "test_heater_power_W", "setpoint_degC", "traction_battery_power_W", "lambda_afr")
)
u_first_prescribed = IIDX["supply_mass_flow_kg_s"]
# derived (the first block mirrors the prescribed inputs one to one)
d_msup, d_Tsup, d_mf, d_eng, d_rpm, d_draw, d_h2c, d_hon, d_Vbl, d_Pbh, d_Ibatt, d_Ph, d_Pcomp = range(13)
d_Peng, d_Pbatt, d_mode, d_fan, d_Thc, d_pen, d_lit = (
    DIDX[n] for n in ("engine_power_W", "battery_power_W", "heat_mode", "fan_setting", "heater_core_inlet_temp_degC",
                      "fuel_penalty_factor", "catalyst_lit")
)
N_PRESCRIBED = 13
N_DERIVED = len(DIDX)
# states
s_Ti, s_Tm, s_Tw, s_Tc, s_Thl, s_Tcat, s_Tb, s_soc, s_Ts = range(9)
# memory
m_mode, m_engprev, m_tstart, m_catstart, m_lit, m_cs, m_bhon, m_tauoff, m_kw = (
    MIDX[n] for n in ("heat_mode", "engine_on_prev", "t_since_start_s", "catalyst_start_degC", "catalyst_lit",
                      "cs_mode", "battery_heater_on", "tau_offset_s", "keep_warm_state")
)
# summaries
y_Eh, y_Ef, y_Eb, y_Ec, y_Ebh, y_nev, y_ton, y_cmin, y_cmax, y_soc, y_Tc, y_pcs, y_pcat = range(13)

# effect codes (see builtin_effects.BUILTIN_EFFECTS)
E_SUPPLY, E_IM, E_IW, E_EW, E_RMW, E_RWS, E_OCC, E_AUX, E_SSH, E_SGL, E_INF, E_EXTV, E_TH = range(13)
E_FUEL, E_CLOSS, E_CLBLOW, E_DRAW, E_H2C, E_CATCOOL, E_CATV2, E_BH, E_BAMB, E_BJ, E_PTC, E_LAG = range(13, 25)


# input-only terms (see :func:`input_terms`)
w_sky4, w_v2, w_hb0, w_hb1, w_hb2, w_hb3 = range(6)
N_INPUT_TERMS = 6
"""Columns of the input-only terms ``X``: the sky temperature to the fourth power [K^4]
(Eq. (3.7)), the speed squared [m^2/s^2] (Eq. (3.21), extension) and the four hat-function
weights of the speed bins of the coolant-loss table hA(v) (Eq. (3.13); their sum is 1)."""

# member constants (see :func:`_member`)
(c_iCi, c_iCm, c_iCw, c_iCc, c_iCb, c_iChl, c_iCcat, c_itaus, c_itaumix, c_iEb, c_iVb, c_hlgain, c_ccool,
 c_iccool, c_rpmW, c_rho, c_icair, c_pencat, c_bhoff, c_radm, c_radw, c_solm, c_inf, c_extv) = range(24)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _input_terms(U, k):
    """Input-only terms of step k (the same for every member): ``(T_sky + 273.15)^4``, ``v^2``
    and the hat weights of the coolant-loss speed bins (``v`` clipped to the bins)."""
    a = (U[k, u_Tsky] + K0) * (U[k, u_Tsky] + K0)
    v = U[k, u_v]
    vv = min(max(v, V0), V3)
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    w3 = 0.0
    if vv < V1:
        t = (vv - V0) / (V1 - V0)
        w0 = 1.0 - t
        w1 = t
    elif vv < V2:
        t = (vv - V1) / (V2 - V1)
        w1 = 1.0 - t
        w2 = t
    else:
        t = (vv - V2) / (V3 - V2)
        w2 = 1.0 - t
        w3 = t
    return (a * a, v * v, w0, w1, w2, w3)


@numba.njit(cache=True, error_model="numpy")
def input_terms(U):
    """(T, N_INPUT_TERMS) input-only terms of every step of the inputs ``U`` (T, NI)
    (:func:`_input_terms`), computed once per trip instead of once per member and step;
    both paths read them as ``X``."""
    T = U.shape[0]
    X = np.empty((T, N_INPUT_TERMS))
    for k in range(T):
        t = _input_terms(U, k)
        for i in range(N_INPUT_TERMS):
            X[k, i] = t[i]
    return X


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _member(P, b):
    """Constants of member b's step, computed once per trajectory: the reciprocals of the
    parameters the step divides by and products of parameters (a step divides only by
    quantities of the step)."""
    ccool = P[b, p_mcore] * CPC
    rho = P[b, p_rho] * 293.15
    return (1.0 / P[b, p_C_i], 1.0 / P[b, p_C_m], 1.0 / P[b, p_C_w], 1.0 / P[b, p_C_cool], 1.0 / P[b, p_C_batt],
            1.0 / P[b, p_C_hl], 1.0 / P[b, p_C_cat], 1.0 / P[b, p_tau_s], 1.0 / P[b, p_taumix],
            1.0 / P[b, p_Ebatt], 1.0 / P[b, p_Vbatt], P[b, p_C_hl] / P[b, p_tauhl], ccool, 1.0 / ccool,
            P[b, p_rpmkw] / 1000.0, rho, 1.0 / (rho * CPA), P[b, p_kcs] * P[b, p_kcat], P[b, p_Tbh] + P[b, p_bhband],
            SIGMA * P[b, p_eps_m] * P[b, p_A_mass], SIGMA * P[b, p_eps_w] * P[b, p_A_shell], P[b, p_alpha_m] * P[b, p_tau_g],
            P[b, p_k_inf] * CPA, P[b, p_h_v] * P[b, p_A_shell])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _flags(F):
    """The effect switches as a tuple (read once per trajectory, not once per step)."""
    return (F[0], F[1], F[2], F[3], F[4], F[5], F[6], F[7], F[8], F[9], F[10], F[11], F[12], F[13], F[14],
            F[15], F[16], F[17], F[18], F[19], F[20], F[21], F[22], F[23], F[24])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _interp_uniform(x, xp, fp):
    """Linear interpolation on a uniform grid ``xp`` (O(1) lookup), clipped at the ends
    (the reciprocal spacing does not depend on ``x``: no division after ``x`` is known)."""
    n = xp.shape[0]
    return _interp_lane(x, xp[0], xp[n - 1], 1.0 / (xp[1] - xp[0]), fp, n)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _compressor_W(q_cool, t_sup, tamb, eta_carnot):
    """A/C compressor electric power [W] for the evaporator load ``q_cool`` [W] (0 when not
    cooling): COP = eta T_evap / (T_cond - T_evap), T_evap = supply - 8 K, T_cond = ambient
    + 15 K, clipped to [1, 6] (:func:`thermid.sim.controls.compressor_power_map_W`)."""
    t_evap = t_sup - 8.0 + K0
    t_cond = tamb + 15.0 + K0
    cop = eta_carnot * t_evap / max(t_cond - t_evap, 1.0)
    cop = min(max(cop, 1.0), 6.0)
    return q_cool / cop if q_cool > 0.0 else 0.0


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _fuel_penalty(tc, t_cs, k_cs, tcat, t_lo, k_cat):
    """Fuel penalty factor of a running engine (§5.2): 1, plus ``k_cs`` with the coolant
    ``tc`` below the cold-start threshold ``t_cs``, plus ``k_cat`` (10x the cold-start
    penalty) with the catalyst ``tcat`` below light-off ``t_lo`` [degC]."""
    pen = 1.0
    pen = pen + k_cs if tc < t_cs else pen
    return pen + k_cat if tcat < t_lo else pen


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _battery_heater_next(on, tb, t_on, t_off):
    """Battery heater switch with hysteresis (§3.5): on below ``t_on``, off at ``t_off`` [degC]."""
    return 1.0 if tb < t_on else (0.0 if tb >= t_off else on)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _mode_next(mode0, tc, tamb, P, b):
    """Heating mode of member b for this step (§3.4); the only reader of MODE_RULE_SLOTS
    in a step."""
    return heat_mode_next(int(mode0), tc, tamb, P[b, p_P1], P[b, p_P2], P[b, p_P3], P[b, p_Talone], P[b, p_Tassist])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _keep_warm(kw_mode, state, tc, tcat, soc, cs, von, t_cs, t_off, t_lo, band, soc_cs, window):
    """§5.2 engine keep-warm command of one member (both paths; selects, no branches):
    ``(request, state)``, the request as a bool and the new ``keep_warm_state``.

    Acts in charge-depleting operation with the vehicle on, at any ambient (the §3.4
    assist rules act only below 35 degF). ``kw_mode`` (``engine_keep_warm_mode``): 1
    coolant: a run starts when the coolant ``tc`` [degC] comes down to ``band`` [K] above
    the cold-start threshold ``t_cs`` and lasts until ``t_off`` (no engine start sees a
    coolant below ``t_cs``); 2
    catalyst: one run once ``soc`` <= ``soc_cs`` + ``window`` while the catalyst ``tcat``
    is below light-off ``t_lo``, until ``t_lo`` + ``band`` (the coolant may go cold: a
    cold-start penalty); 3 pre-CS: one run in the same window until the coolant is
    ``band`` [K] above ``t_cs``; 0 off (no request, state kept). ``state`` 0 idle, 1 run
    on, 2 the pre-CS run done; a run also ends at the CS switch (``cs``) or key-off.
    """
    cd = (von > 0.5) & (cs < 0.5)
    running = state == 1.0
    idle = state == 0.0
    pre = soc <= soc_cs + window
    on1 = (tc < t_off) if running else (tc <= t_cs + band)
    on2 = (tcat < t_lo + band) if running else (idle & pre & (tcat < t_lo))
    on3 = (tc < t_cs + band) if running else (idle & pre & (tc < t_cs + band))
    on = on1 if kw_mode == 1.0 else (on2 if kw_mode == 2.0 else (on3 & (kw_mode == 3.0)))
    on = on & cd
    ended = 2.0 if kw_mode >= 2.0 else 0.0
    new = 1.0 if on else (ended if running else state)
    return on, new


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _controller(integrated, x, m, P, b, c, U, X, k, fan_grid, flow_off, flow_on, eng_pw, eng_eff):
    """Phase 1 for one member: derived signals ``d`` of the step and the updated memory.

    ``x`` states, ``m`` memory (tuples in layout order), ``P[b]`` the member's parameters
    and ``c`` its constants (:func:`_member`), ``U[k]`` the step's inputs and ``X[k]`` its
    input-only terms (:func:`input_terms`); returns ``(d, m)``, ``d`` in ``DERIVED_NAMES`` order.
    """
    ti, tm, tw, tc, thl, tcat, tb, soc, ts = x
    mode0, eng_prev, tstart, catstart, lit, cs, bhon, tauoff, kw = m
    if not integrated:
        d = (U[k, u_first_prescribed + 0], U[k, u_first_prescribed + 1], U[k, u_first_prescribed + 2],
             U[k, u_first_prescribed + 3], U[k, u_first_prescribed + 4], U[k, u_first_prescribed + 5],
             U[k, u_first_prescribed + 6], U[k, u_first_prescribed + 7], U[k, u_first_prescribed + 8],
             U[k, u_first_prescribed + 9], U[k, u_first_prescribed + 10], U[k, u_first_prescribed + 11],
             U[k, u_first_prescribed + 12], 0.0, 0.0, -1.0, 0.0, thl, 1.0, lit)
        return d, m
    tamb = U[k, u_Tamb]
    von = U[k, u_von]
    # heating mode (§3.4)
    mode = _mode_next(mode0, tc, tamb, P, b)
    # automatic blower and supply-temperature demand
    err = U[k, u_Tset] - ti
    fan = P[b, p_fanmin] + P[b, p_kfan] * abs(err)
    if fan > P[b, p_fanmax]:
        fan = P[b, p_fanmax]
    if von < 0.5:
        fan = 0.0
    if eng_prev > 0.5:
        vflow = _interp_uniform(fan, fan_grid, flow_on)
    else:
        vflow = _interp_uniform(fan, fan_grid, flow_off)
    t_in = P[b, p_recirc] * ti + (1.0 - P[b, p_recirc]) * tamb
    # blower volume flow at the inlet air density (ideal gas at p_rho's reference pressure)
    mdot = c[c_rho] * vflow / (t_in + K0)
    t_des = U[k, u_Tset] + P[b, p_kpsup] * err
    if t_des > P[b, p_Tsupmax]:
        t_des = P[b, p_Tsupmax]
    if t_des < P[b, p_Tsupmin]:
        t_des = P[b, p_Tsupmin]
    c_air = mdot * CPA
    q_need = c_air * (t_des - t_in)
    # heater core, eps-NTU counterflow (§3.6)
    valve_open = mode == MODE_ENGINE_HEAT or mode == MODE_COAST or mode == MODE_SUPPLEMENT
    t_hc = tc if valve_open else thl
    q_core = 0.0
    q_cool = 0.0
    p_heat = 0.0
    t_sup = t_in
    if c_air > 0.0:
        # 1 / c_air from the volume flow (the division runs beside the one of mdot)
        inv_cair = (t_in + K0) * c[c_icair] / vflow
        if c_air <= c[c_ccool]:
            c_min = c_air
            ntu = P[b, p_UAcore] * inv_cair
            cr = c_air * c[c_iccool]
        else:
            c_min = c[c_ccool]
            ntu = P[b, p_UAcore] * c[c_iccool]
            cr = c[c_ccool] * inv_cair
        q_ideal = c_min * (t_hc - t_in)
        x_ntu = ntu * (1.0 - cr)
        eps_low = ntu / (1.0 + ntu)  # eps at cr = 1: the counterflow eps falls with cr
        if q_need > 0.0 and x_ntu >= 1e-6 and q_need <= eps_low * q_ideal * (1.0 - 1e-9):
            # the demand is below the core's least capacity, so min(q_need, q_max) is
            # q_need (the formula below is within 1e-9 of eps for ntu (1 - cr) >= 1e-6):
            # the step's longest chain of operations does not wait for the exp
            q_core = q_need
        else:
            if abs(1.0 - cr) < 1e-9:
                eps = eps_low
            else:
                e = math.exp(-x_ntu)
                eps = (1.0 - e) / (1.0 - cr * e)
            q_max = eps * q_ideal
            if q_need > 0.0:
                q_core = min(q_need, max(q_max, 0.0))
            elif tamb > 5.0:
                q_cool = min(-q_need, P[b, p_Qcoolmax])
        t_sup = t_in + (q_core - q_cool) * inv_cair
    p_comp = _compressor_W(q_cool, t_sup, tamb, P[b, p_etaac]) if q_cool > 0.0 else 0.0  # (no divisions when not cooling)
    # electric heater power (§3.4)
    if von > 0.5:
        if (mode == MODE_COLD_START or mode == MODE_ELECTRIC) and q_need > 0.0:
            p_heat = q_core + c[c_hlgain] * (P[b, p_Thlset] - thl)
            if p_heat < 0.0:
                p_heat = 0.0
            if p_heat > P[b, p_Phmax]:
                p_heat = P[b, p_Phmax]
        elif mode == MODE_SUPPLEMENT:
            p_heat = P[b, p_Phred]
    h2c = p_heat if valve_open else 0.0
    draw = q_core if valve_open else 0.0
    # engine on for heat or traction (§5.1)
    p_trac = U[k, u_Ptrac]
    if soc <= P[b, p_soccs]:
        cs = 1.0
    heat_req = (mode == MODE_COLD_START or mode == MODE_ENGINE_HEAT) and von > 0.5
    trac_req = p_trac > P[b, p_Pevmax] or (cs > 0.5 and (p_trac > 3000.0 or soc < P[b, p_soccs] - 0.005))
    kw_req = False
    if P[b, p_kwmode] != 0.0:  # (the default: no keep-warm command, nothing to evaluate)
        kw_req, kw = _keep_warm(P[b, p_kwmode], kw, tc, tcat, soc, cs, von, P[b, p_Tcs], P[b, p_kwoff], P[b, p_Tlo],
                                P[b, p_kwband], P[b, p_soccs], P[b, p_kwwin])
    eng = 1.0 if (heat_req or trac_req or kw_req) and von > 0.5 else 0.0
    p_eng = 0.0
    rpm = 0.0
    mf = 0.0
    pen = 1.0
    if eng > 0.5:
        p_eng = p_trac if p_trac > 0.0 else 0.0
        if cs > 0.5:
            p_eng += p_heat + p_comp + P[b, p_Paux12]
        if p_eng < P[b, p_Pemin]:
            p_eng = P[b, p_Pemin]
        if p_eng > P[b, p_Pemax]:
            p_eng = P[b, p_Pemax]
        rpm = P[b, p_rpm0] + c[c_rpmW] * p_eng
        eff = _interp_uniform(p_eng, eng_pw, eng_eff)
        mf = P[b, p_mfidle] + p_eng / (max(eff, 0.05) * LHV)
        pen = _fuel_penalty(tc, P[b, p_Tcs], P[b, p_kcs], tcat, P[b, p_Tlo], c[c_pencat])
        mf *= pen
    # battery heater with hysteresis (§3.5)
    bhon = _battery_heater_next(bhon, tb, P[b, p_Tbh], c[c_bhoff])
    p_bh = P[b, p_Pbh] if (bhon > 0.5 and von > 0.5) else 0.0
    p_batt = p_trac + p_heat + p_bh + p_comp + P[b, p_Paux12] * von - p_eng * P[b, p_etagen]
    d = (mdot, t_sup, mf, eng, rpm, draw, h2c, 1.0 if p_heat > 0.0 else 0.0, vflow, p_bh,
         p_batt * c[c_iVb], p_heat, p_comp, p_eng, p_batt, float(mode), fan, t_hc, pen, lit)
    return d, (float(mode), eng_prev, tstart, catstart, lit, cs, bhon, tauoff, kw)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _integrate(h, integrated, x, m, d, P, b, c, U, X, k, F, qx):
    """Phase 2 for one member: heat flows of the switched-on effects ``F`` (a tuple, see
    :func:`_flags`) plus the external heat flows ``qx`` (per node), then a forward-Euler
    step; returns ``(x, m)``."""
    ti, tm, tw, tc, thl, tcat, tb, soc, ts = x
    eng_prev, tstart, catstart, lit, tauoff = m[1], m[2], m[3], m[4], m[7]
    tamb = U[k, u_Tamb]
    v = U[k, u_v]
    qa = qx[0]
    qm = qx[1]
    qw = qx[2]
    qc = qx[3]
    qcat = qx[5]
    qb = qx[6]
    if F[E_IM]:
        q = P[b, p_UA_im] * (ti - tm)
        qa -= q
        qm += q
    if F[E_IW]:
        q = P[b, p_UA_iw] * (ti - tw)
        qa -= q
        qw += q
    if F[E_EW]:
        qw += P[b, p_UA_ew] * (tamb - tw)
    if F[E_RMW]:
        a4 = (tm + K0) * (tm + K0)
        b4 = (tw + K0) * (tw + K0)
        q = c[c_radm] * (a4 * a4 - b4 * b4)
        qm -= q
        qw += q
    if F[E_RWS]:
        a4 = (tw + K0) * (tw + K0)
        qw -= c[c_radw] * (a4 * a4 - X[k, w_sky4])
    if F[E_OCC]:
        qa += P[b, p_q_occ] * U[k, u_occ]
    if F[E_AUX]:
        qa += P[b, p_Q_aux] * U[k, u_von]
    if F[E_SSH]:
        qw += P[b, p_alpha_w] * U[k, u_Swall]
    if F[E_SGL]:
        qm += c[c_solm] * U[k, u_Sglass]
    if F[E_INF]:
        qa += c[c_inf] * v * (tamb - ti)
    if F[E_EXTV]:
        qw += c[c_extv] * v * (tamb - tw)
    if F[E_TH]:
        qa += P[b, p_eta_th] * U[k, u_Pth]
    if F[E_PTC]:
        qa += P[b, p_eta_ptc] * d[d_Ph]
    if F[E_SUPPLY]:  # last: the supply air is the end of the step's longest chain of operations
        qa += d[d_msup] * CPA * (d[d_Tsup] - ti)
    if F[E_FUEL]:
        qc += P[b, p_alpha_fuel] * d[d_mf] * LHV
    if F[E_CLOSS]:
        ha = (X[k, w_hb0] * P[b, p_hA0] + X[k, w_hb1] * P[b, p_hA1] + X[k, w_hb2] * P[b, p_hA2]
              + X[k, w_hb3] * P[b, p_hA3])
        ha = ha * (1.0 - P[b, p_k_hl] * d[d_hon])
        qc += ha * (tamb - tc)
    if F[E_CLBLOW]:
        qc += P[b, p_k_blower] * d[d_Vbl] * (tamb - tc)
    if F[E_DRAW]:
        qc -= d[d_draw]
    if F[E_H2C]:
        qc += d[d_h2c]
    eng = d[d_eng]
    if F[E_CATCOOL]:
        qcat += (1.0 - eng) * (P[b, p_hAc0] + P[b, p_hAcv] * v) * (1.0 + P[b, p_kcT] * (tamb - 20.0)) * (tamb - tcat)
    if F[E_CATV2]:
        qcat += (1.0 - eng) * P[b, p_hAcv2] * X[k, w_v2] * (tamb - tcat)
    if F[E_BH]:
        qb += d[d_Pbh]
    if F[E_BAMB]:
        qb += P[b, p_UA_b] * (tamb - tb)
    if F[E_BJ]:
        qb += P[b, p_R_b] * d[d_Ibatt] * d[d_Ibatt]
    # Euler step
    ti1 = ti + qa * (h * c[c_iCi])
    tm1 = tm + qm * (h * c[c_iCm])
    tw1 = tw + qw * (h * c[c_iCw])
    tc1 = tc + qc * (h * c[c_iCc])
    tb1 = tb + qb * (h * c[c_iCb])
    if F[E_LAG]:
        ts1 = ts + h * (ti - ts) * c[c_itaus]
    else:
        ts1 = ti1
    thl1 = thl
    soc1 = soc
    # heater loop: isolated (heater heats it, core draws) or mixed with the engine coolant
    if integrated:
        mode = int(d[d_mode])
        if mode == MODE_COLD_START or mode == MODE_ELECTRIC:
            # the isolated loop loses only the heat the core gives to the air (none when cooling)
            q_core = d[d_msup] * CPA * (d[d_Tsup] - (P[b, p_recirc] * ti + (1.0 - P[b, p_recirc]) * tamb))
            if q_core < 0.0:
                q_core = 0.0
            thl1 = thl + h * (d[d_Ph] - q_core) * c[c_iChl]
        else:
            thl1 = thl + h * (tc - thl) * c[c_itaumix]
        soc1 = soc - h * d[d_Pbatt] * c[c_iEb]
    # catalyst: two-stage heat-up while the engine runs (Eq. (3.22)), else cool-down (3.21)
    if eng > 0.5:
        if eng_prev < 0.5:
            tstart = 0.0
            catstart = tcat
            lit = 1.0 if tcat > P[b, p_Tlo] else 0.0
            tauoff = 0.0
            if lit > 0.5:
                base = (tcat - P[b, p_C8] - P[b, p_C7] * U[k, u_lam]) / P[b, p_C3]
                if base > 0.0 and P[b, p_C4] > 0.0:
                    tauoff = base ** (1.0 / P[b, p_C4])
        tstart += h
        tau = tstart
        if lit < 0.5:
            tcat1 = P[b, p_C1] * tau ** P[b, p_C2] + catstart
            if tcat1 > P[b, p_Tlo]:
                lit = 1.0
        else:
            te = tau + tauoff
            tr = 0.0
            if catstart <= P[b, p_Tlo]:
                # light-off transient only after a cold activation stage (Eq. (3.22))
                tr = P[b, p_C5] * math.exp(-P[b, p_C6] * te) * d[d_rpm]
            tcat1 = P[b, p_C3] * te ** P[b, p_C4] + tr + P[b, p_C7] * U[k, u_lam] + P[b, p_C8]
    else:
        tcat1 = tcat + h * qcat * c[c_iCcat]
    return ((ti1, tm1, tw1, tc1, thl1, tcat1, tb1, soc1, ts1),
            (m[0], eng, tstart, catstart, lit, m[5], m[6], tauoff, m[8]))


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _summarise(y, k, h, t_warm, x, m, P, b, d):
    """Trip summaries after step k (``x`` the states the step started from, ``m`` the
    memory before the step's integration: an engine start counts one event)."""
    eh, ef, eb, ec, ebh, nev, ton, cmin, cmax, soc_end, tc_end, pcs, pcat = y
    eh += h * d[d_Ph]
    ef += h * d[d_mf] * LHV
    eb += h * d[d_Pbatt]
    ec += h * d[d_Pcomp]
    ebh += h * d[d_Pbh]
    if d[d_eng] > 0.5:
        if m[m_engprev] < 0.5:
            nev += 1.0
        ton += h
        if x[s_Tc] < P[b, p_Tcs]:
            pcs += h
        if x[s_Tcat] < P[b, p_Tlo]:
            pcat += h
    if k * h >= t_warm:
        ti = x[s_Ti]
        if ti < cmin:
            cmin = ti
        if ti > cmax:
            cmax = ti
    return (eh, ef, eb, ec, ebh, nev, ton, cmin, cmax, soc_end, tc_end, pcs, pcat)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _row9(A, b):
    return (A[b, 0], A[b, 1], A[b, 2], A[b, 3], A[b, 4], A[b, 5], A[b, 6], A[b, 7], A[b, 8])




@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _row13(A, b):
    return (A[b, 0], A[b, 1], A[b, 2], A[b, 3], A[b, 4], A[b, 5], A[b, 6], A[b, 7], A[b, 8], A[b, 9],
            A[b, 10], A[b, 11], A[b, 12])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _put(A, b, t):
    for i in range(len(t)):
        A[b, i] = t[i]


@numba.njit(cache=True, error_model="numpy")
def _sharing_units(S, M, P, Y, trip, n_threads):
    """Members that can share a trajectory, as work units.

    Members of the same trip (``trip`` (B,) index into the stacked inputs) whose states,
    memory, summaries and parameters are bit-identical except in ``MODE_RULE_SLOTS`` form
    a group; a group is cut into ``n_threads`` units of consecutive members (so one big
    group still uses every thread), fewer if it has fewer members. Returns ``order``
    (members, unit by unit) and ``bounds`` (unit u is ``order[bounds[u]:bounds[u + 1]]``).
    """
    B = S.shape[0]
    NP = P.shape[1]
    Pi = np.ascontiguousarray(P).view(np.int64)
    Si = np.ascontiguousarray(S).view(np.int64)
    Mi = np.ascontiguousarray(M).view(np.int64)
    Yi = np.ascontiguousarray(Y).view(np.int64)
    skip = np.zeros(NP, dtype=np.bool_)
    for q in MODE_RULE_SLOTS:
        skip[q] = True
    key = np.empty(B, dtype=np.int64)
    for b in range(B):
        hh = (np.int64(1469598103934665603) ^ trip[b]) * np.int64(1099511628211)
        for q in range(NP):
            if not skip[q]:
                hh = (hh ^ Pi[b, q]) * np.int64(1099511628211)
        for q in range(Si.shape[1]):
            hh = (hh ^ Si[b, q]) * np.int64(1099511628211)
        for q in range(Mi.shape[1]):
            hh = (hh ^ Mi[b, q]) * np.int64(1099511628211)
        for q in range(Yi.shape[1]):
            hh = (hh ^ Yi[b, q]) * np.int64(1099511628211)
        key[b] = hh
    srt = np.argsort(key, kind="mergesort")
    order = np.empty(B, dtype=np.int64)
    bounds = np.empty(B + 1, dtype=np.int64)
    nu = 0
    pos = 0
    i = 0
    used = np.zeros(B, dtype=np.bool_)
    while i < B:
        r = srt[i]
        if used[r]:
            i += 1
            continue
        # the group of r: later members with the same key and bit-identical rows
        start = pos
        for t in range(i, B):
            c = srt[t]
            if key[c] != key[r]:
                break
            if used[c]:
                continue
            same = trip[c] == trip[r]
            for q in range(NP):
                if not skip[q] and Pi[c, q] != Pi[r, q]:
                    same = False
            for q in range(Si.shape[1]):
                if Si[c, q] != Si[r, q]:
                    same = False
            for q in range(Mi.shape[1]):
                if Mi[c, q] != Mi[r, q]:
                    same = False
            for q in range(Yi.shape[1]):
                if Yi[c, q] != Yi[r, q]:
                    same = False
            if same:
                used[c] = True
                order[pos] = c
                pos += 1
        g = pos - start
        n_cut = min(g, n_threads)
        for u in range(n_cut):
            bounds[nu] = start + (u * g) // n_cut
            nu += 1
        i += 1
    bounds[nu] = B
    return order, bounds[:nu + 1]


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _rule_mode(mode0, tc, tamb, R, b):
    """:func:`_mode_next` of member b from its row of ``R`` (the ``MODE_RULE_SLOTS`` columns
    of ``P``, contiguous: the sharing checks read nothing else of a member)."""
    return heat_mode_next(int(mode0), tc, tamb, R[b, 0], R[b, 1], R[b, 2], R[b, 3], R[b, 4])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _rule_bounds(R, perm, lo, hi):
    """Smallest and largest value of each mode-rule parameter over the members perm[lo:hi]:
    ``(min_0..min_4, max_0..max_4)``."""
    a0 = b0 = R[perm[lo], 0]
    a1 = b1 = R[perm[lo], 1]
    a2 = b2 = R[perm[lo], 2]
    a3 = b3 = R[perm[lo], 3]
    a4 = b4 = R[perm[lo], 4]
    for q in range(lo + 1, hi):
        r = perm[q]
        a0 = min(a0, R[r, 0])
        b0 = max(b0, R[r, 0])
        a1 = min(a1, R[r, 1])
        b1 = max(b1, R[r, 1])
        a2 = min(a2, R[r, 2])
        b2 = max(b2, R[r, 2])
        a3 = min(a3, R[r, 3])
        b3 = max(b3, R[r, 3])
        a4 = min(a4, R[r, 4])
        b4 = max(b4, R[r, 4])
    return (a0, a1, a2, a3, a4, b0, b1, b2, b3, b4)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _rules_agree(tc, tamb, bnd):
    """True when the §3.4 rules surely give every member of a branch the same mode: the
    rules read their thresholds only through comparisons with the coolant temperature
    ``tc`` (P1, P2, P3, heater-alone end) and the ambient ``tamb`` (assist threshold), so
    members agree when, for every threshold, ``tc`` (or ``tamb``) lies strictly on one side
    of all the members' values (``bnd`` from :func:`_rule_bounds`). False means "check
    member by member" (:func:`_diverges`)."""
    if tamb >= bnd[9]:
        return True  # ambient at or above every assist threshold: electric only, for all
    if tamb >= bnd[4]:
        return False
    return not (bnd[0] <= tc <= bnd[5] or bnd[1] <= tc <= bnd[6] or bnd[2] <= tc <= bnd[7]
                or bnd[3] <= tc <= bnd[8])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _diverges(perm, lo, hi, mode0, tc, tamb, R):
    """Whether the §3.4 rules give the members perm[lo:hi] different modes at this step."""
    mode_b = _rule_mode(mode0, tc, tamb, R, perm[lo])
    for q in range(lo + 1, hi):
        if _rule_mode(mode0, tc, tamb, R, perm[q]) != mode_b:
            return True
    return False


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def _fork(perm, tmp, modes, lo, hi, s, x, m, y, mode0, tc, tamb, R, st_lo, st_hi, st_s, st_x, st_m, st_y, top):
    """Split the branch perm[lo:hi] by the mode each member gets at step s: the members in
    the mode of perm[lo] stay (returned new ``hi``), every other mode's members are pushed
    on the branch stack with a copy of the step's states ``x``, memory ``m`` and summaries
    ``y``; returns ``(top, hi)``."""
    for q in range(lo, hi):
        modes[q] = _rule_mode(mode0, tc, tamb, R, perm[q])
    mode_b = modes[lo]
    pos = lo
    for q in range(lo, hi):
        if modes[q] == mode_b:
            tmp[pos] = perm[q]
            pos += 1
    mid = pos
    for mv in range(-1, MODE_ELECTRIC + 1):
        if mv == mode_b:
            continue
        start = pos
        for q in range(lo, hi):
            if modes[q] == mv:
                tmp[pos] = perm[q]
                pos += 1
        if pos > start:
            st_lo[top] = start
            st_hi[top] = pos
            st_s[top] = s
            _put(st_x, top, x)
            _put(st_m, top, m)
            _put(st_y, top, y)
            top += 1
    for q in range(lo, hi):
        perm[q] = tmp[q]
    return top, mid


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _record(OUT, c, k, x, d):
    """Store step k's states ``x`` and derived signals ``d`` of member c."""
    NS = len(x)
    for i in range(NS):
        OUT[c, k, i] = x[i]
    for i in range(N_DERIVED):
        OUT[c, k, NS + i] = d[i]


@numba.njit(cache=True, inline="always")
def _borrowed_tables(P, U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff, OUT):
    """:func:`_borrowed` views of the arrays the step loop reads (their null reference
    counters make the tuple free of reference counting too)."""
    return (_borrowed(P), _borrowed(U), _borrowed(X), _borrowed(fan_grid), _borrowed(flow_off),
            _borrowed(flow_on), _borrowed(eng_pw), _borrowed(eng_eff), _borrowed(OUT))


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def _run_alone(b, c, k0, j0, x, m, y, P, U, X, F, h, n_sub, integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff,
               record, OUT, t_warm):
    """Member b (constants ``c``) from sub-step j0 of step k0 to the end of the trip (states
    ``x``, memory ``m`` and summaries ``y`` in local variables); returns the final ``(x, m, y)``."""
    P, U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff, OUT = _borrowed_tables(
        P, U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff, OUT)
    Fl = _flags(F)
    qx0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(k0, U.shape[0]):
        for j in range(j0, n_sub):
            d, m = _controller(integrated, x, m, P, b, c, U, X, k, fan_grid, flow_off, flow_on, eng_pw, eng_eff)
            if j == 0 and record:
                _record(OUT, b, k, x, d)
            y = _summarise(y, k, h, t_warm, x, m, P, b, d)
            x, m = _integrate(h, integrated, x, m, d, P, b, c, U, X, k, Fl, qx0)
        j0 = 0
    return x, m, y


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def _run_unit(members, S, M, P, R, U, X, F, h, n_sub, integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff,
              record, OUT, Y, t_warm):
    """All steps of a unit of members that start identical (see :func:`_sharing_units`).

    The unit is simulated as one trajectory, held in local variables; at a step where the
    §3.4 mode rules give its members different modes, it forks into one branch per mode
    (the others wait on a stack with a copy of the current state and resume from this
    step). Every branch is computed with the parameters of its first member, which equal
    those of the others outside ``MODE_RULE_SLOTS`` (so do the constants :func:`_member`),
    so each member gets exactly the numbers of a run of its own.
    """
    P, U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff, OUT = _borrowed_tables(
        P, U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff, OUT)
    R = _borrowed(R)
    Fl = _flags(F)
    n = members.shape[0]
    T = U.shape[0]
    NS = S.shape[1]
    qx0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    perm = members.copy()
    tmp = np.empty(n, dtype=np.int64)
    modes = np.empty(n, dtype=np.int64)
    # branch stack: member segment [lo, hi) of perm, first step, states, memory, summaries
    st_lo = np.empty(n, dtype=np.int64)
    st_hi = np.empty(n, dtype=np.int64)
    st_s = np.empty(n, dtype=np.int64)
    st_x = np.empty((n, NS))
    st_m = np.empty((n, M.shape[1]))
    st_y = np.empty((n, Y.shape[1]))
    r = perm[0]
    c = _member(P, r)
    Y[r, y_cmin] = 1e9
    Y[r, y_cmax] = -1e9
    st_lo[0] = 0
    st_hi[0] = n
    st_s[0] = 0
    _put(st_x, 0, _row9(S, r))
    _put(st_m, 0, _row9(M, r))
    _put(st_y, 0, _row13(Y, r))
    top = 1
    n_steps = T * n_sub
    while top > 0:
        top -= 1
        lo = st_lo[top]
        hi = st_hi[top]
        x = _row9(st_x, top)
        m = _row9(st_m, top)
        y = _row13(st_y, top)
        s = st_s[top]
        k = s // n_sub
        j = s - k * n_sub
        bnd = _rule_bounds(R, perm, lo, hi)
        # shared steps: one trajectory for perm[lo:hi], computed with perm[lo]'s parameters
        while s < n_steps and hi - lo > 1:
            tamb = U[k, u_Tamb]
            if (integrated and not _rules_agree(x[s_Tc], tamb, bnd)
                    and _diverges(perm, lo, hi, m[m_mode], x[s_Tc], tamb, R)):
                top, hi = _fork(perm, tmp, modes, lo, hi, s, x, m, y, m[m_mode], x[s_Tc], tamb, R,
                                st_lo, st_hi, st_s, st_x, st_m, st_y, top)
                if hi - lo == 1:
                    break
                bnd = _rule_bounds(R, perm, lo, hi)
            b = perm[lo]
            d, m = _controller(integrated, x, m, P, b, c, U, X, k, fan_grid, flow_off, flow_on, eng_pw, eng_eff)
            if j == 0 and record:
                for q in range(lo, hi):
                    _record(OUT, perm[q], k, x, d)
            y = _summarise(y, k, h, t_warm, x, m, P, b, d)
            x, m = _integrate(h, integrated, x, m, d, P, b, c, U, X, k, Fl, qx0)
            s += 1
            j += 1
            if j == n_sub:
                j = 0
                k += 1
        if s < n_steps:  # a lone member: the rest of its trip without checks
            x, m, y = _run_alone(perm[lo], c, k, j, x, m, y, P, U, X, F, h, n_sub, integrated, fan_grid, flow_off,
                                 flow_on, eng_pw, eng_eff, record, OUT, t_warm)
        for q in range(lo, hi):
            cq = perm[q]
            _put(S, cq, x)
            _put(M, cq, m)
            _put(Y, cq, y)
            Y[cq, y_soc] = x[s_soc]
            Y[cq, y_Tc] = x[s_Tc]


# --------------------------------------------------------------------------------------
# Lane blocks: members that share nothing, LANES at a time, structure of arrays
# --------------------------------------------------------------------------------------
LANES = 64
"""Members per lane block (:func:`_run_lanes`): every per-member quantity of the block is a
row of LANES contiguous values of one scratch array, so each phase of a step is a loop
over the members that the compiler turns into SIMD instructions. 64 members spread each
phase's fixed cost per step (the step's inputs broadcast, the effect switches tested, the
loop entered) over four times the members of 16 (about 10 % less CPU per member-step,
measured; the same numbers), while the block's scratch array (~100 kB) stays in the L2
cache (128 members: slower again)."""
N_PARAM = len(PIDX)
# rows of the block's scratch array W (row r holds W[r * LANES : (r + 1) * LANES])
R_P = 0  # parameters, N_PARAM rows in PIDX order
R_C = N_PARAM  # member constants (:func:`_member`), 24 rows
R_X = R_C + 24  # states, 9 rows
R_M = R_X + 9  # memory, 9 rows
R_Y = R_M + 9  # summaries, 13 rows
R_T = R_Y + 13  # step temporaries, from here on
(t_fan, t_vflow, t_tin, t_mdot, t_qneed, t_thc, t_icair, t_cr, t_qideal, t_xntu, t_epslow, t_case, t_exp,
 t_tsup, t_pcomp, t_pheat, t_h2c, t_draw, t_eng, t_peng, t_eff, t_rpm, t_tcool, t_ncat) = range(R_T, R_T + 24)
N_ROWS = R_T + 24


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _w(r, i):
    """Offset of member i of row r in a lane block's scratch array."""
    return r * LANES + i


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _mode_lane(mode0, tc, tamb, p1, p2, p3, t_off, t_assist):
    """:func:`heat_mode_next` with the mode as a float, written as selects (no branches):
    the same mode for every input."""
    fresh = 0.0 if ((tc < t_off) & (tc < p3)) else (
        2.0 if tc >= p1 else ((2.0 if mode0 == 4.0 else 1.0) if tc > p2 else (
            3.0 if tc > p3 else (0.0 if tc < t_off else 1.0))))
    r = mode0
    r = (1.0 if tc <= p3 else 3.0) if mode0 == 3.0 else r
    r = (3.0 if tc <= p2 else 2.0) if mode0 == 2.0 else r
    r = (2.0 if tc >= p1 else 1.0) if mode0 == 1.0 else r
    r = (1.0 if tc >= t_off else 0.0) if mode0 == 0.0 else r
    r = fresh if ((mode0 == -1.0) | (mode0 == 4.0)) else r
    return 4.0 if tamb >= t_assist else r


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_controller_a(W, n, tamb, von, tset):
    """Phase 1a of a step for the block's n members: heating mode (into the memory row)
    and fan setting."""
    for i in range(n):
        ti = W[_w(R_X + s_Ti, i)]
        tc = W[_w(R_X + s_Tc, i)]
        mode = _mode_lane(W[_w(R_M + m_mode, i)], tc, tamb, W[_w(R_P + p_P1, i)], W[_w(R_P + p_P2, i)],
                          W[_w(R_P + p_P3, i)], W[_w(R_P + p_Talone, i)], W[_w(R_P + p_Tassist, i)])
        err = tset - ti
        fan = W[_w(R_P + p_fanmin, i)] + W[_w(R_P + p_kfan, i)] * abs(err)
        fmax = W[_w(R_P + p_fanmax, i)]
        fan = fmax if fan > fmax else fan
        fan = 0.0 if von < 0.5 else fan
        W[_w(R_M + m_mode, i)] = mode
        W[_w(t_fan, i)] = fan


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _interp_lane(x, xp0, xpn, inv_dx, fp, n):
    """:func:`_interp_uniform` with the grid's ends ``xp0``, ``xpn``, its reciprocal spacing
    ``inv_dx`` and its size ``n`` read once per block (the same value)."""
    if x <= xp0:
        return fp[0]
    if x >= xpn:
        return fp[n - 1]
    pos = (x - xp0) * inv_dx
    i = int(pos)
    if i > n - 2:
        i = n - 2
    w = pos - i
    return fp[i] + w * (fp[i + 1] - fp[i])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_blower(W, n, fan_grid, flow_off, flow_on):
    """Phase 1b (table lookups, scalar): blower volume flow of each member."""
    nf = fan_grid.shape[0]
    x0 = fan_grid[0]
    xn = fan_grid[nf - 1]
    inv_dx = 1.0 / (fan_grid[1] - fan_grid[0])
    for i in range(n):
        fan = W[_w(t_fan, i)]
        if W[_w(R_M + m_engprev, i)] > 0.5:
            W[_w(t_vflow, i)] = _interp_lane(fan, x0, xn, inv_dx, flow_on, nf)
        else:
            W[_w(t_vflow, i)] = _interp_lane(fan, x0, xn, inv_dx, flow_off, nf)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_controller_b(W, n, tamb, tset):
    """Phase 1c: supply-air demand and the heater core's eps-NTU up to its exp (§3.6); the
    case of each member: 0 no air flow, 1 demand below the core's least capacity, 2 exp
    needed, 3 equal capacity rates."""
    for i in range(n):
        ti = W[_w(R_X + s_Ti, i)]
        tc = W[_w(R_X + s_Tc, i)]
        thl = W[_w(R_X + s_Thl, i)]
        mode = W[_w(R_M + m_mode, i)]
        vflow = W[_w(t_vflow, i)]
        recirc = W[_w(R_P + p_recirc, i)]
        err = tset - ti
        t_in = recirc * ti + (1.0 - recirc) * tamb
        mdot = W[_w(R_C + c_rho, i)] * vflow / (t_in + K0)
        t_des = tset + W[_w(R_P + p_kpsup, i)] * err
        tmax = W[_w(R_P + p_Tsupmax, i)]
        tmin = W[_w(R_P + p_Tsupmin, i)]
        t_des = tmax if t_des > tmax else t_des
        t_des = tmin if t_des < tmin else t_des
        c_air = mdot * CPA
        q_need = c_air * (t_des - t_in)
        valve_open = (mode == 1.0) | (mode == 2.0) | (mode == 3.0)
        t_hc = tc if valve_open else thl
        vsafe = vflow if c_air > 0.0 else 1.0
        inv_cair = (t_in + K0) * W[_w(R_C + c_icair, i)] / vsafe
        ccool = W[_w(R_C + c_ccool, i)]
        iccool = W[_w(R_C + c_iccool, i)]
        ua = W[_w(R_P + p_UAcore, i)]
        low = c_air <= ccool
        c_min = c_air if low else ccool
        ntu = ua * inv_cair if low else ua * iccool
        cr = c_air * iccool if low else ccool * inv_cair
        q_ideal = c_min * (t_hc - t_in)
        x_ntu = ntu * (1.0 - cr)
        eps_low = ntu / (1.0 + ntu)
        short = (q_need > 0.0) & (x_ntu >= 1e-6) & (q_need <= eps_low * q_ideal * (1.0 - 1e-9))
        case = 0.0 if c_air <= 0.0 else (1.0 if short else (3.0 if abs(1.0 - cr) < 1e-9 else 2.0))
        W[_w(t_tin, i)] = t_in
        W[_w(t_mdot, i)] = mdot
        W[_w(t_qneed, i)] = q_need
        W[_w(t_icair, i)] = inv_cair
        W[_w(t_cr, i)] = cr
        W[_w(t_qideal, i)] = q_ideal
        W[_w(t_xntu, i)] = x_ntu
        W[_w(t_epslow, i)] = eps_low
        W[_w(t_case, i)] = case


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_exp(W, n):
    """Phase 1d (scalar): the eps-NTU exp of the members that need it."""
    for i in range(n):
        if W[_w(t_case, i)] == 2.0:
            W[_w(t_exp, i)] = math.exp(-W[_w(t_xntu, i)])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_controller_c(W, n, tamb, von, p_trac):
    """Phase 1e: heater-core and A/C heat flows, supply temperature, compressor, cabin
    heater (§3.4), charge-sustaining switch and engine request (§5.1) with its power."""
    for i in range(n):
        case = W[_w(t_case, i)]
        q_need = W[_w(t_qneed, i)]
        q_ideal = W[_w(t_qideal, i)]
        t_in = W[_w(t_tin, i)]
        cr = W[_w(t_cr, i)]
        e_w = W[_w(t_exp, i)]
        eps_low = W[_w(t_epslow, i)]
        e = e_w if case == 2.0 else 0.0
        eps = eps_low if case == 3.0 else (1.0 - e) / (1.0 - cr * e)
        q_max = eps * q_ideal
        qcm = W[_w(R_P + p_Qcoolmax, i)]
        q_core = min(q_need, max(q_max, 0.0)) if q_need > 0.0 else 0.0
        q_cool = min(-q_need, qcm) if ((q_need <= 0.0) & (tamb > 5.0)) else 0.0
        q_core = q_need if case == 1.0 else q_core
        q_core = 0.0 if case == 0.0 else q_core
        q_cool = 0.0 if ((case == 0.0) | (case == 1.0)) else q_cool
        inv_cair = W[_w(t_icair, i)]
        t_sup = t_in + (q_core - q_cool) * inv_cair if case != 0.0 else t_in
        p_comp = _compressor_W(q_cool, t_sup, tamb, W[_w(R_P + p_etaac, i)])
        mode = W[_w(R_M + m_mode, i)]
        thl = W[_w(R_X + s_Thl, i)]
        p_h = q_core + W[_w(R_C + c_hlgain, i)] * (W[_w(R_P + p_Thlset, i)] - thl)
        p_h = 0.0 if p_h < 0.0 else p_h
        phmax = W[_w(R_P + p_Phmax, i)]
        p_h = phmax if p_h > phmax else p_h
        elec = ((mode == 0.0) | (mode == 4.0)) & (q_need > 0.0)
        phred = W[_w(R_P + p_Phred, i)]
        p_heat = p_h if elec else (phred if mode == 3.0 else 0.0)
        p_heat = p_heat if von > 0.5 else 0.0
        valve_open = (mode == 1.0) | (mode == 2.0) | (mode == 3.0)
        soc = W[_w(R_X + s_soc, i)]
        soccs = W[_w(R_P + p_soccs, i)]
        cs0 = W[_w(R_M + m_cs, i)]
        cs = 1.0 if soc <= soccs else cs0
        heat_req = ((mode == 0.0) | (mode == 1.0)) & (von > 0.5)
        trac_req = (p_trac > W[_w(R_P + p_Pevmax, i)]) | ((cs > 0.5) & ((p_trac > 3000.0) | (soc < soccs - 0.005)))
        kw_req, kw = _keep_warm(W[_w(R_P + p_kwmode, i)], W[_w(R_M + m_kw, i)], W[_w(R_X + s_Tc, i)],
                                W[_w(R_X + s_Tcat, i)], soc, cs, von, W[_w(R_P + p_Tcs, i)], W[_w(R_P + p_kwoff, i)],
                                W[_w(R_P + p_Tlo, i)], W[_w(R_P + p_kwband, i)], soccs, W[_w(R_P + p_kwwin, i)])
        eng = 1.0 if (heat_req | trac_req | kw_req) & (von > 0.5) else 0.0
        p_eng = p_trac if p_trac > 0.0 else 0.0
        paux = W[_w(R_P + p_Paux12, i)]
        p_eng = p_eng + (p_heat + p_comp + paux) if cs > 0.5 else p_eng
        pemin = W[_w(R_P + p_Pemin, i)]
        pemax = W[_w(R_P + p_Pemax, i)]
        p_eng = pemin if p_eng < pemin else p_eng
        p_eng = pemax if p_eng > pemax else p_eng
        p_eng = p_eng if eng > 0.5 else 0.0
        W[_w(t_tsup, i)] = t_sup
        W[_w(t_pcomp, i)] = p_comp
        W[_w(t_pheat, i)] = p_heat
        W[_w(t_h2c, i)] = p_heat if valve_open else 0.0
        W[_w(t_draw, i)] = q_core if valve_open else 0.0
        W[_w(R_M + m_cs, i)] = cs
        W[_w(R_M + m_kw, i)] = kw
        W[_w(t_eng, i)] = eng
        W[_w(t_peng, i)] = p_eng


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_engine_map(W, n, eng_pw, eng_eff):
    """Phase 1f (table lookups, scalar): engine efficiency at each member's engine power."""
    ne = eng_pw.shape[0]
    x0 = eng_pw[0]
    xn = eng_pw[ne - 1]
    inv_dx = 1.0 / (eng_pw[1] - eng_pw[0])
    for i in range(n):
        W[_w(t_eff, i)] = _interp_lane(W[_w(t_peng, i)], x0, xn, inv_dx, eng_eff, ne)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_step(W, n, h, k, t_warm, tamb, von, p_trac, u, xk, F):
    """Phase 1g + 2 for the block: fuel with its penalties, battery heater (§3.5),
    battery power, the trip summaries (:func:`_summarise`), the heat flows of the
    switched-on effects and the forward-Euler step of every state but the catalyst's
    heat-up (:func:`_lane_catalyst`); the same arithmetic as :func:`_controller`,
    :func:`_summarise` and :func:`_integrate`."""
    v, occ, swall, sglass, pth = u
    sky4, v2, hb0, hb1, hb2, hb3 = xk
    warm = k * h >= t_warm
    for i in range(n):
        ti = W[_w(R_X + s_Ti, i)]
        tm = W[_w(R_X + s_Tm, i)]
        tw = W[_w(R_X + s_Tw, i)]
        tc = W[_w(R_X + s_Tc, i)]
        thl = W[_w(R_X + s_Thl, i)]
        tcat = W[_w(R_X + s_Tcat, i)]
        tb = W[_w(R_X + s_Tb, i)]
        soc = W[_w(R_X + s_soc, i)]
        ts = W[_w(R_X + s_Ts, i)]
        eng = W[_w(t_eng, i)]
        p_eng = W[_w(t_peng, i)]
        on = eng > 0.5
        # fuel and penalties (§5.2)
        rpm = W[_w(R_P + p_rpm0, i)] + W[_w(R_C + c_rpmW, i)] * p_eng
        eff = W[_w(t_eff, i)]
        mf = W[_w(R_P + p_mfidle, i)] + p_eng / (max(eff, 0.05) * LHV)
        tcs = W[_w(R_P + p_Tcs, i)]
        tlo = W[_w(R_P + p_Tlo, i)]
        kcs = W[_w(R_P + p_kcs, i)]
        pencat = W[_w(R_C + c_pencat, i)]
        pen = _fuel_penalty(tc, tcs, kcs, tcat, tlo, pencat)
        mf = mf * pen
        rpm = rpm if on else 0.0
        mf = mf if on else 0.0
        pen = pen if on else 1.0
        # battery heater with hysteresis (§3.5)
        bhon = W[_w(R_M + m_bhon, i)]
        tbh = W[_w(R_P + p_Tbh, i)]
        bhoff = W[_w(R_C + c_bhoff, i)]
        pbh = W[_w(R_P + p_Pbh, i)]
        bhon = _battery_heater_next(bhon, tb, tbh, bhoff)
        p_bh = pbh if ((bhon > 0.5) & (von > 0.5)) else 0.0
        p_heat = W[_w(t_pheat, i)]
        p_comp = W[_w(t_pcomp, i)]
        p_batt = p_trac + p_heat + p_bh + p_comp + W[_w(R_P + p_Paux12, i)] * von - p_eng * W[_w(R_P + p_etagen, i)]
        i_batt = p_batt * W[_w(R_C + c_iVb, i)]
        hon = 1.0 if p_heat > 0.0 else 0.0
        msup = W[_w(t_mdot, i)]
        t_sup = W[_w(t_tsup, i)]
        # summaries
        eng_prev = W[_w(R_M + m_engprev, i)]
        W[_w(R_Y + y_Eh, i)] += h * p_heat
        W[_w(R_Y + y_Ef, i)] += h * mf * LHV
        W[_w(R_Y + y_Eb, i)] += h * p_batt
        W[_w(R_Y + y_Ec, i)] += h * p_comp
        W[_w(R_Y + y_Ebh, i)] += h * p_bh
        nev = W[_w(R_Y + y_nev, i)]
        W[_w(R_Y + y_nev, i)] = nev + 1.0 if (on & (eng_prev < 0.5)) else nev
        ton = W[_w(R_Y + y_ton, i)]
        W[_w(R_Y + y_ton, i)] = ton + h if on else ton
        pcs = W[_w(R_Y + y_pcs, i)]
        W[_w(R_Y + y_pcs, i)] = pcs + h if (on & (tc < tcs)) else pcs
        pcat = W[_w(R_Y + y_pcat, i)]
        W[_w(R_Y + y_pcat, i)] = pcat + h if (on & (tcat < tlo)) else pcat
        # (every load and store below is unconditional: the switches only select arithmetic,
        # so the loop stays free of masked memory operations)
        cmin = W[_w(R_Y + y_cmin, i)]
        cmax = W[_w(R_Y + y_cmax, i)]
        W[_w(R_Y + y_cmin, i)] = ti if (warm & (ti < cmin)) else cmin
        W[_w(R_Y + y_cmax, i)] = ti if (warm & (ti > cmax)) else cmax
        ua_im = W[_w(R_P + p_UA_im, i)]
        ua_iw = W[_w(R_P + p_UA_iw, i)]
        ua_ew = W[_w(R_P + p_UA_ew, i)]
        radm = W[_w(R_C + c_radm, i)]
        radw = W[_w(R_C + c_radw, i)]
        q_occ = W[_w(R_P + p_q_occ, i)]
        q_aux = W[_w(R_P + p_Q_aux, i)]
        alpha_w = W[_w(R_P + p_alpha_w, i)]
        solm = W[_w(R_C + c_solm, i)]
        k_inf = W[_w(R_C + c_inf, i)]
        extv = W[_w(R_C + c_extv, i)]
        eta_th = W[_w(R_P + p_eta_th, i)]
        eta_ptc = W[_w(R_P + p_eta_ptc, i)]
        alpha_fuel = W[_w(R_P + p_alpha_fuel, i)]
        ha0 = W[_w(R_P + p_hA0, i)]
        ha1 = W[_w(R_P + p_hA1, i)]
        ha2 = W[_w(R_P + p_hA2, i)]
        ha3 = W[_w(R_P + p_hA3, i)]
        k_hl = W[_w(R_P + p_k_hl, i)]
        k_blower = W[_w(R_P + p_k_blower, i)]
        vflow = W[_w(t_vflow, i)]
        draw = W[_w(t_draw, i)]
        h2c = W[_w(t_h2c, i)]
        hac0 = W[_w(R_P + p_hAc0, i)]
        hacv = W[_w(R_P + p_hAcv, i)]
        kct = W[_w(R_P + p_kcT, i)]
        hacv2 = W[_w(R_P + p_hAcv2, i)]
        ua_b = W[_w(R_P + p_UA_b, i)]
        r_b = W[_w(R_P + p_R_b, i)]
        # heat flows
        qa = 0.0
        qm = 0.0
        qw = 0.0
        qc = 0.0
        qcat = 0.0
        qb = 0.0
        if F[E_IM]:
            q = ua_im * (ti - tm)
            qa -= q
            qm += q
        if F[E_IW]:
            q = ua_iw * (ti - tw)
            qa -= q
            qw += q
        if F[E_EW]:
            qw += ua_ew * (tamb - tw)
        if F[E_RMW]:
            a4 = (tm + K0) * (tm + K0)
            b4 = (tw + K0) * (tw + K0)
            q = radm * (a4 * a4 - b4 * b4)
            qm -= q
            qw += q
        if F[E_RWS]:
            a4 = (tw + K0) * (tw + K0)
            qw -= radw * (a4 * a4 - sky4)
        if F[E_OCC]:
            qa += q_occ * occ
        if F[E_AUX]:
            qa += q_aux * von
        if F[E_SSH]:
            qw += alpha_w * swall
        if F[E_SGL]:
            qm += solm * sglass
        if F[E_INF]:
            qa += k_inf * v * (tamb - ti)
        if F[E_EXTV]:
            qw += extv * v * (tamb - tw)
        if F[E_TH]:
            qa += eta_th * pth
        if F[E_PTC]:
            qa += eta_ptc * p_heat
        if F[E_SUPPLY]:
            qa += msup * CPA * (t_sup - ti)
        if F[E_FUEL]:
            qc += alpha_fuel * mf * LHV
        if F[E_CLOSS]:
            ha = hb0 * ha0 + hb1 * ha1 + hb2 * ha2 + hb3 * ha3
            ha = ha * (1.0 - k_hl * hon)
            qc += ha * (tamb - tc)
        if F[E_CLBLOW]:
            qc += k_blower * vflow * (tamb - tc)
        if F[E_DRAW]:
            qc -= draw
        if F[E_H2C]:
            qc += h2c
        if F[E_CATCOOL]:
            qcat += (1.0 - eng) * (hac0 + hacv * v) * (1.0 + kct * (tamb - 20.0)) * (tamb - tcat)
        if F[E_CATV2]:
            qcat += (1.0 - eng) * hacv2 * v2 * (tamb - tcat)
        if F[E_BH]:
            qb += p_bh
        if F[E_BAMB]:
            qb += ua_b * (tamb - tb)
        if F[E_BJ]:
            qb += r_b * i_batt * i_batt
        ti1 = ti + qa * (h * W[_w(R_C + c_iCi, i)])
        W[_w(R_X + s_Ti, i)] = ti1
        W[_w(R_X + s_Tm, i)] = tm + qm * (h * W[_w(R_C + c_iCm, i)])
        W[_w(R_X + s_Tw, i)] = tw + qw * (h * W[_w(R_C + c_iCw, i)])
        W[_w(R_X + s_Tc, i)] = tc + qc * (h * W[_w(R_C + c_iCc, i)])
        W[_w(R_X + s_Tb, i)] = tb + qb * (h * W[_w(R_C + c_iCb, i)])
        ts_lag = ts + h * (ti - ts) * W[_w(R_C + c_itaus, i)]  # (computed either way: no branch)
        W[_w(R_X + s_Ts, i)] = ts_lag if F[E_LAG] else ti1
        mode = W[_w(R_M + m_mode, i)]
        recirc = W[_w(R_P + p_recirc, i)]
        q_core = msup * CPA * (t_sup - (recirc * ti + (1.0 - recirc) * tamb))
        q_core = 0.0 if q_core < 0.0 else q_core
        iso = (mode == 0.0) | (mode == 4.0)
        ichl = W[_w(R_C + c_iChl, i)]
        itaumix = W[_w(R_C + c_itaumix, i)]
        W[_w(R_X + s_Thl, i)] = thl + h * (p_heat - q_core) * ichl if iso else thl + h * (tc - thl) * itaumix
        W[_w(R_X + s_soc, i)] = soc - h * p_batt * W[_w(R_C + c_iEb, i)]
        W[_w(R_M + m_bhon, i)] = bhon
        W[_w(t_rpm, i)] = rpm
        W[_w(t_tcool, i)] = tcat + h * qcat * W[_w(R_C + c_iCcat, i)]


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def catalyst_tables(P, members, n_steps, h):
    """Powers and exps of the catalyst heat-up (Eq. (3.22)) at the times since an engine
    start, ``tau_n`` = h + h + ... (n terms, the sum the step accumulates), n = 0..n_steps:
    rows ``tau_n ** C2``, ``tau_n ** C4``, ``exp(-C6 tau_n)``, when every member has the same
    C2, C4 and C6 (else an empty table); the same values the step would compute."""
    if members.shape[0] == 0:
        return np.zeros((3, 0))
    b0 = members[0]
    for q in range(members.shape[0]):
        b = members[q]
        if P[b, p_C2] != P[b0, p_C2] or P[b, p_C4] != P[b0, p_C4] or P[b, p_C6] != P[b0, p_C6]:
            return np.zeros((3, 0))
    c2 = P[b0, p_C2]
    c4 = P[b0, p_C4]
    c6 = P[b0, p_C6]
    CT = np.zeros((3, n_steps + 1))
    tau = 0.0
    for q in range(1, n_steps + 1):
        tau += h
        CT[0, q] = tau ** c2
        CT[1, q] = tau ** c4
        CT[2, q] = math.exp(-c6 * tau)
    return CT


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _lane_catalyst(W, n, h, lam, CT):
    """Phase 2b (scalar: powers and exps of the running engines): the catalyst's two-stage
    heat-up while the engine runs (Eq. (3.22)), else its cool-down (Eq. (3.21)) from
    :func:`_lane_step`; the engine state into the memory. The powers and exps of the time
    since the start come from :func:`catalyst_tables` ``CT`` when it has them (the count of
    steps since the start in a row of its own, -1 when not known)."""
    n_ct = CT.shape[1]
    for i in range(n):
        eng = W[_w(t_eng, i)]
        if eng > 0.5:
            tcat = W[_w(R_X + s_Tcat, i)]
            tstart = W[_w(R_M + m_tstart, i)]
            catstart = W[_w(R_M + m_catstart, i)]
            lit = W[_w(R_M + m_lit, i)]
            tauoff = W[_w(R_M + m_tauoff, i)]
            cnt = W[_w(t_ncat, i)]
            tlo = W[_w(R_P + p_Tlo, i)]
            if W[_w(R_M + m_engprev, i)] < 0.5:
                tstart = 0.0
                cnt = 0.0
                catstart = tcat
                lit = 1.0 if tcat > tlo else 0.0
                tauoff = 0.0
                if lit > 0.5:
                    base = (tcat - W[_w(R_P + p_C8, i)] - W[_w(R_P + p_C7, i)] * lam) / W[_w(R_P + p_C3, i)]
                    if base > 0.0 and W[_w(R_P + p_C4, i)] > 0.0:
                        tauoff = base ** (1.0 / W[_w(R_P + p_C4, i)])
            tstart += h
            tau = tstart
            if cnt >= 0.0:
                cnt += 1.0
            q = int(cnt)
            tab = q >= 1 and q < n_ct
            if lit < 0.5:
                pw2 = CT[0, q] if tab else tau ** W[_w(R_P + p_C2, i)]
                tcat1 = W[_w(R_P + p_C1, i)] * pw2 + catstart
                if tcat1 > tlo:
                    lit = 1.0
            else:
                te = tau + tauoff
                tab = tab and tauoff == 0.0
                tr = 0.0
                if catstart <= tlo:
                    ex = CT[2, q] if tab else math.exp(-W[_w(R_P + p_C6, i)] * te)
                    tr = W[_w(R_P + p_C5, i)] * ex * W[_w(t_rpm, i)]
                pw4 = CT[1, q] if tab else te ** W[_w(R_P + p_C4, i)]
                tcat1 = W[_w(R_P + p_C3, i)] * pw4 + tr + W[_w(R_P + p_C7, i)] * lam + W[_w(R_P + p_C8, i)]
            W[_w(R_X + s_Tcat, i)] = tcat1
            W[_w(R_M + m_tstart, i)] = tstart
            W[_w(R_M + m_catstart, i)] = catstart
            W[_w(R_M + m_lit, i)] = lit
            W[_w(R_M + m_tauoff, i)] = tauoff
            W[_w(t_ncat, i)] = cnt
        else:
            W[_w(R_X + s_Tcat, i)] = W[_w(t_tcool, i)]
        W[_w(R_M + m_engprev, i)] = eng


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def _run_lanes(mem, S, M, P, U, X, F, h, n_sub, fan_grid, flow_off, flow_on, eng_pw, eng_eff, Y, t_warm, CT):
    """All steps of up to LANES members ``mem`` of one trip (inputs ``U``, ``X``) that share
    nothing, integrated control, summaries only: their parameters, constants, states,
    memory and summaries are rows of one scratch array (members contiguous), and each
    phase of a step is one loop over the members (SIMD; the table lookups, the heater
    core's exp and the catalyst's powers in scalar loops of their own). Every member gets
    the numbers of :func:`_run_alone`: the same operations in the same order (``CT``: the
    catalyst's powers, :func:`catalyst_tables`)."""
    U, X, fan_grid, flow_off, flow_on, eng_pw, eng_eff = (
        _borrowed(U), _borrowed(X), _borrowed(fan_grid), _borrowed(flow_off), _borrowed(flow_on),
        _borrowed(eng_pw), _borrowed(eng_eff))
    n = mem.shape[0]
    W = np.zeros(N_ROWS * LANES)
    for i in range(n):
        b = mem[i]
        for q in range(N_PARAM):
            W[_w(R_P + q, i)] = P[b, q]
        c = _member(P, b)
        for q in range(24):
            W[_w(R_C + q, i)] = c[q]
        for q in range(9):
            W[_w(R_X + q, i)] = S[b, q]
        for q in range(9):
            W[_w(R_M + q, i)] = M[b, q]
        for q in range(13):
            W[_w(R_Y + q, i)] = Y[b, q]
        W[_w(R_Y + y_cmin, i)] = 1e9
        W[_w(R_Y + y_cmax, i)] = -1e9
        W[_w(t_ncat, i)] = -1.0  # steps since the engine start: not known
    CT = _borrowed(CT)
    Fl = _flags(F)
    for k in range(U.shape[0]):
        tamb = U[k, u_Tamb]
        von = U[k, u_von]
        tset = U[k, u_Tset]
        p_trac = U[k, u_Ptrac]
        lam = U[k, u_lam]
        u = (U[k, u_v], U[k, u_occ], U[k, u_Swall], U[k, u_Sglass], U[k, u_Pth])
        xk = (X[k, w_sky4], X[k, w_v2], X[k, w_hb0], X[k, w_hb1], X[k, w_hb2], X[k, w_hb3])
        for _j in range(n_sub):
            _lane_controller_a(W, n, tamb, von, tset)
            _lane_blower(W, n, fan_grid, flow_off, flow_on)
            _lane_controller_b(W, n, tamb, tset)
            _lane_exp(W, n)
            _lane_controller_c(W, n, tamb, von, p_trac)
            _lane_engine_map(W, n, eng_pw, eng_eff)
            _lane_step(W, n, h, k, t_warm, tamb, von, p_trac, u, xk, Fl)
            _lane_catalyst(W, n, h, lam, CT)
    for i in range(n):
        b = mem[i]
        for q in range(9):
            S[b, q] = W[_w(R_X + q, i)]
        for q in range(9):
            M[b, q] = W[_w(R_M + q, i)]
        for q in range(13):
            Y[b, q] = W[_w(R_Y + q, i)]
        Y[b, y_soc] = S[b, s_soc]
        Y[b, y_Tc] = S[b, s_Tc]


def _run_units_py(order, bounds, lane_mem, lane_bounds, CT, trip, n_workers, S, M, P, R, U, X, F, h, n_sub,
                  integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff, record, OUT, Y, t_warm):
    """All work units of :func:`_sharing_units` and all lane blocks (:func:`_lane_blocks`),
    in parallel: ``n_workers`` workers (one per thread) take the items one at a time from a
    shared counter (the units first, then the blocks), so a thread that finishes early
    takes more (units differ in cost by an order of magnitude: a cold ambient forks, a
    warm one does not). A unit's or block's members share one trip, whose inputs are
    ``U[trip[member]]`` and ``X[trip[member]]``; items write disjoint rows, so the result
    does not depend on which thread ran what."""
    n_units = bounds.shape[0] - 1
    n_items = n_units + lane_bounds.shape[0] - 1
    counter = np.zeros(1, dtype=np.int64)
    for _w in prange(n_workers):
        u = _take_next(counter)
        while u < n_items:
            if u < n_units:
                t = trip[order[bounds[u]]]
                _run_unit(order[bounds[u]:bounds[u + 1]], S, M, P, R, U[t], X[t], F, h, n_sub,
                          integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff, record, OUT, Y, t_warm)
            else:
                q = u - n_units
                mem = lane_mem[lane_bounds[q]:lane_bounds[q + 1]]
                t = trip[mem[0]]
                _run_lanes(mem, S, M, P, U[t], X[t], F, h, n_sub, fan_grid, flow_off, flow_on, eng_pw, eng_eff, Y,
                           t_warm, CT)
            u = _take_next(counter)


# One compiled variant only: numba's cache keys on the function, so a serial and a
# parallel dispatcher of the same Python function would overwrite each other's cache
# entries (a single unit calls the serial _run_unit directly instead).
_run_units = numba.njit(cache=True, parallel=True, fastmath=True, error_model="numpy")(_run_units_py)


def _lane_blocks(order, bounds, trip):
    """Split the work units into those run as shared trajectories (more than one member)
    and the lone members, packed trip by trip into lane blocks of at most LANES members.
    Returns ``(order, bounds)`` of the shared units and ``(lane_mem, lane_bounds)``."""
    sizes = np.diff(bounds)
    keep = np.repeat(sizes > 1, sizes)
    shared = order[keep]
    shared_bounds = np.concatenate([[0], np.cumsum(sizes[sizes > 1])]).astype(np.int64)
    lone = order[~keep]
    lone = lone[np.argsort(trip[lone], kind="stable")]
    cuts = [0]
    if lone.size:
        starts = np.flatnonzero(np.r_[True, trip[lone][1:] != trip[lone][:-1]])
        ends = np.r_[starts[1:], lone.size]
        for s, e in zip(starts, ends, strict=True):
            cuts.extend(range(int(s) + LANES, int(e), LANES))
            cuts.append(int(e))
    return shared, shared_bounds, lone.astype(np.int64), np.asarray(cuts, dtype=np.int64)


def run_batch(S, M, P, U, F, dt, n_sub, integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff,
              record, OUT, Y, t_warm, trip=None, lanes=True):
    """Fast path: all steps of all members, in place.

    S (B, NS) states, M (B, NM) controller memory, P (B, NP) parameters, F (NE,) effect
    flags, dt step [s] split into n_sub Euler sub-steps; OUT (B, T, NS + ND) filled when
    ``record``; Y (B, NY) summaries, comfort extremes from ``t_warm`` [s] on.

    Inputs: U (T, NI), one trip for every member; or a stack of trips U (n_trips, T, NI)
    (same length T) with ``trip`` (B,) the trip index of each member (a multi-trip batch,
    e.g. the §5.3 sweep: every P-set at every ambient in one call). Members that can share
    a trajectory are simulated once (:func:`_sharing_units`); the work units of all trips
    run in one parallel region, taken by the threads one at a time (a thread that is done
    takes the next unit), a lone unit in this thread (no thread start-up to wait for).

    ``lanes=False`` runs the lone members one by one on the per-member path (the kernel
    before lane blocks, for the benchmark's same-run peer and the reference tests); the
    results agree to the reference tolerances (tests/test_kernel_reference.py).
    """
    U = np.ascontiguousarray(U, dtype=np.float64)
    B = S.shape[0]
    if F.shape != (N_KERNEL_EFFECTS,):
        raise ValueError(f"run_batch: F must hold the {N_KERNEL_EFFECTS} kernel effect switches, got shape {F.shape}")
    if U.ndim == 2:
        if trip is not None:
            raise ValueError("run_batch: trip is only for stacked inputs U (n_trips, T, NI); U is (T, NI)")
        U = U[None]
        trip = np.zeros(B, dtype=np.int64)
    elif U.ndim == 3:
        if trip is None:
            raise ValueError(f"run_batch: stacked inputs U {U.shape} need trip, the (B,) trip index of each member")
        trip = np.asarray(trip)
        if trip.shape != (B,) or trip.dtype.kind not in "iu":
            raise ValueError(f"run_batch: trip must be a ({B},) integer array, got shape {trip.shape} dtype {trip.dtype}")
        if B and (trip.min() < 0 or trip.max() >= U.shape[0]):
            raise ValueError(f"run_batch: trip indices must be in [0, {U.shape[0]}), got {trip.min()}..{trip.max()}")
        trip = trip.astype(np.int64)
    else:
        raise ValueError(f"run_batch: U must be (T, NI) or (n_trips, T, NI), got shape {U.shape}")
    n_threads = numba.get_num_threads() if B > 1 else 1  # (the call takes ~0.2 ms: not for one member)
    order, bounds = _sharing_units(S, M, P, Y, trip, n_threads)
    h = float(dt) / int(n_sub)
    # the kernels compare k * h (k the sample, h the sub-step) with the warm-up time, so
    # they take it in units of h per sample: t_warm / n_sub (with n_sub = 2 the comfort
    # window opened at 2 t_warm before)
    t_warm = float(t_warm) / int(n_sub)
    if U.shape[0] == 1:
        X = input_terms(U[0])[None]
    else:
        X = np.empty((U.shape[0], U.shape[1], N_INPUT_TERMS))
        for t in range(U.shape[0]):
            X[t] = input_terms(U[t])
    R = P.take(_MODE_RULE_COLUMNS, axis=1)
    args = (S, M, P, R, U, X, F, h, int(n_sub), bool(integrated), fan_grid, flow_off, flow_on, eng_pw, eng_eff,
            bool(record), OUT, Y, float(t_warm))
    if integrated and not record and lanes:  # lone members in lane blocks (SIMD over the members)
        order, bounds, lane_mem, lane_bounds = _lane_blocks(order, bounds, trip)
    else:
        lane_mem, lane_bounds = order[:0], np.zeros(1, dtype=np.int64)
    CT = catalyst_tables(P, lane_mem, U.shape[1] * int(n_sub), h)
    n_items = bounds.shape[0] - 1 + lane_bounds.shape[0] - 1
    if n_items == 1 and bounds.shape[0] == 2:
        t = trip[order[0]]
        _run_unit(order, *args[:4], U[t], X[t], *args[6:])
    elif n_items == 1:
        t = trip[lane_mem[0]]
        _run_lanes(lane_mem, S, M, P, U[t], X[t], F, h, int(n_sub), fan_grid, flow_off, flow_on, eng_pw, eng_eff, Y,
                   float(t_warm), CT)
    else:
        _run_units(order, bounds, lane_mem, lane_bounds, CT, trip, min(n_threads, n_items), *args)


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def controller_step(k, h, integrated, S, M, P, U, X, D, fan_grid, flow_off, flow_on, eng_pw, eng_eff):
    """Stepping path, phase 1, for the whole batch (serial: one step is too little work
    to share between threads): the same :func:`_controller` as the fast path; ``X`` is
    :func:`input_terms` of the inputs ``U``."""
    for b in range(S.shape[0]):
        c = _member(P, b)
        d, m = _controller(integrated, _row9(S, b), _row9(M, b), P, b, c, U, X, k, fan_grid, flow_off, flow_on,
                           eng_pw, eng_eff)
        _put(D, b, d)
        _put(M, b, m)


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def integrate_step(k, h, integrated, S, M, P, U, X, D, F, QX, t_warm, Y):
    """Stepping path, phase 2 (plus summaries), for the whole batch (serial): the same
    :func:`_summarise` and :func:`_integrate` as the fast path, with the external heat
    flows ``QX`` (B, 7) of the numpy effects; ``X`` is :func:`input_terms` of the inputs ``U``."""
    Fl = _flags(F)
    for b in range(S.shape[0]):
        c = _member(P, b)
        x = _row9(S, b)
        m = _row9(M, b)
        d = (D[b, 0], D[b, 1], D[b, 2], D[b, 3], D[b, 4], D[b, 5], D[b, 6], D[b, 7], D[b, 8], D[b, 9],
             D[b, 10], D[b, 11], D[b, 12], D[b, 13], D[b, 14], D[b, 15], D[b, 16], D[b, 17], D[b, 18], D[b, 19])
        qx = (QX[b, 0], QX[b, 1], QX[b, 2], QX[b, 3], QX[b, 4], QX[b, 5], QX[b, 6])
        _put(Y, b, _summarise(_row13(Y, b), k, h, t_warm, x, m, P, b, d))
        x, m = _integrate(h, integrated, x, m, d, P, b, c, U, X, k, Fl, qx)
        _put(S, b, x)
        _put(M, b, m)
