"""Compiled (numba) kernel of the whole-vehicle model: controller + thermal network.

One time step is split into two compiled phases so that numpy-only effects can be
evaluated in between without changing the arithmetic:

1. :func:`_controller` computes the derived signals of the step (supply air, heater,
   engine, fuel, ...) from the states and the inputs (or copies them from the inputs
   in prescribed mode);
2. :func:`_integrate` sums the switched-on effects' heat flows, adds the externally
   computed heat flows ``q_extra`` and advances the states by forward Euler.

The fast path (:func:`run_batch`) runs both phases for every step inside numba, in
parallel over the batch; :func:`controller_step` and :func:`integrate_step` run one phase
for the whole batch and are used by the stepping path of :mod:`thermid.sim.model`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from thermid.sim.builtin_effects import A_MASS, A_SHELL, COOLANT_SPEED_BINS_M_S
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
from thermid.sim.layout import DIDX, IIDX, MIDX, PIDX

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
p_P1, p_P2, p_P3, p_Talone, p_Tassist = (
    PIDX[n] for n in ("P1_degC", "P2_degC", "P3_degC", "T_heater_alone_off_degC", "T_assist_threshold_degC")
)
p_Phmax, p_Phred, p_Thlset, p_tauhl, p_taumix = (
    PIDX[n] for n in ("P_heater_max_W", "P_heater_reduced_W", "T_heater_loop_set_degC", "tau_heater_loop_s", "tau_loop_mix_s")
)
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
m_mode, m_engprev, m_tstart, m_catstart, m_lit, m_cs, m_bhon, m_tauoff = (
    MIDX[n] for n in ("heat_mode", "engine_on_prev", "t_since_start_s", "catalyst_start_degC", "catalyst_lit",
                      "cs_mode", "battery_heater_on", "tau_offset_s")
)
# summaries
y_Eh, y_Ef, y_Eb, y_Ec, y_Ebh, y_nev, y_ton, y_cmin, y_cmax, y_soc, y_Tc, y_pcs, y_pcat = range(13)

# effect codes (see builtin_effects.BUILTIN_EFFECTS)
E_SUPPLY, E_IM, E_IW, E_EW, E_RMW, E_RWS, E_OCC, E_AUX, E_SSH, E_SGL, E_INF, E_EXTV, E_TH = range(13)
E_FUEL, E_CLOSS, E_CLBLOW, E_DRAW, E_H2C, E_CATCOOL, E_CATV2, E_BH, E_BAMB, E_BJ, E_LAG = range(13, 24)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _interp_uniform(x, xp, fp):
    """Linear interpolation on a uniform grid ``xp`` (O(1) lookup), clipped at the ends."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    pos = (x - xp[0]) / (xp[1] - xp[0])
    i = int(pos)
    if i > n - 2:
        i = n - 2
    w = pos - i
    return fp[i] + w * (fp[i + 1] - fp[i])


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _eps_counterflow(ntu, cr):
    if abs(1.0 - cr) < 1e-9:
        return ntu / (1.0 + ntu)
    e = math.exp(-ntu * (1.0 - cr))
    return (1.0 - e) / (1.0 - cr * e)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _controller(b, k, h, integrated, S, M, P, U, D, fan_grid, flow_off, flow_on, eng_pw, eng_eff):
    """Phase 1: derived signals of step k for batch member b (see module docstring)."""
    if not integrated:
        for j in range(N_PRESCRIBED):
            D[b, j] = U[k, u_first_prescribed + j]
        D[b, d_Peng] = 0.0
        D[b, d_Pbatt] = 0.0
        D[b, d_mode] = -1.0
        D[b, d_fan] = 0.0
        D[b, d_Thc] = S[b, s_Thl]
        D[b, d_pen] = 1.0
        D[b, d_lit] = M[b, m_lit]
        return
    tamb = U[k, u_Tamb]
    ti = S[b, s_Ti]
    tc = S[b, s_Tc]
    von = U[k, u_von]
    # heating mode (§3.4)
    mode = heat_mode_next(int(M[b, m_mode]), tc, tamb, P[b, p_P1], P[b, p_P2], P[b, p_P3], P[b, p_Talone], P[b, p_Tassist])
    M[b, m_mode] = mode
    # automatic blower and supply-temperature demand
    err = U[k, u_Tset] - ti
    fan = P[b, p_fanmin] + P[b, p_kfan] * abs(err)
    if fan > P[b, p_fanmax]:
        fan = P[b, p_fanmax]
    if von < 0.5:
        fan = 0.0
    eng_prev = M[b, m_engprev]
    if eng_prev > 0.5:
        vflow = _interp_uniform(fan, fan_grid, flow_on)
    else:
        vflow = _interp_uniform(fan, fan_grid, flow_off)
    t_in = P[b, p_recirc] * ti + (1.0 - P[b, p_recirc]) * tamb
    # blower volume flow at the inlet air density (ideal gas at p_rho's reference pressure)
    mdot = P[b, p_rho] * (293.15 / (t_in + K0)) * vflow
    t_des = U[k, u_Tset] + P[b, p_kpsup] * err
    if t_des > P[b, p_Tsupmax]:
        t_des = P[b, p_Tsupmax]
    if t_des < P[b, p_Tsupmin]:
        t_des = P[b, p_Tsupmin]
    q_need = mdot * CPA * (t_des - t_in)
    # heater core, eps-NTU (§3.6)
    valve_open = mode == MODE_ENGINE_HEAT or mode == MODE_COAST or mode == MODE_SUPPLEMENT
    t_hc = tc if valve_open else S[b, s_Thl]
    c_air = mdot * CPA
    c_cool = P[b, p_mcore] * CPC
    q_core = 0.0
    q_cool = 0.0
    p_comp = 0.0
    p_heat = 0.0
    if c_air > 0.0:
        c_min = min(c_air, c_cool)
        c_max = max(c_air, c_cool)
        eps = _eps_counterflow(P[b, p_UAcore] / c_min, c_min / c_max)
        q_max = eps * c_min * (t_hc - t_in)
        if q_need > 0.0:
            q_core = min(q_need, max(q_max, 0.0))
        elif tamb > 5.0:
            q_cool = min(-q_need, P[b, p_Qcoolmax])
    t_sup = t_in
    if c_air > 0.0:
        t_sup = t_in + (q_core - q_cool) / c_air
    if q_cool > 0.0:
        t_evap = t_sup - 8.0 + K0
        t_cond = tamb + 15.0 + K0
        cop = P[b, p_etaac] * t_evap / max(t_cond - t_evap, 1.0)
        cop = min(max(cop, 1.0), 6.0)
        p_comp = q_cool / cop
    # electric heater power (§3.4)
    if von > 0.5:
        if (mode == MODE_COLD_START or mode == MODE_ELECTRIC) and q_need > 0.0:
            p_heat = q_core + P[b, p_C_hl] * (P[b, p_Thlset] - S[b, s_Thl]) / P[b, p_tauhl]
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
    soc = S[b, s_soc]
    if soc <= P[b, p_soccs]:
        M[b, m_cs] = 1.0
    heat_req = (mode == MODE_COLD_START or mode == MODE_ENGINE_HEAT) and von > 0.5
    trac_req = p_trac > P[b, p_Pevmax] or (M[b, m_cs] > 0.5 and (p_trac > 3000.0 or soc < P[b, p_soccs] - 0.005))
    eng = 1.0 if (heat_req or trac_req) and von > 0.5 else 0.0
    p_eng = 0.0
    rpm = 0.0
    mf = 0.0
    pen = 1.0
    if eng > 0.5:
        p_eng = p_trac if p_trac > 0.0 else 0.0
        if M[b, m_cs] > 0.5:
            p_eng += p_heat + p_comp + P[b, p_Paux12]
        if p_eng < P[b, p_Pemin]:
            p_eng = P[b, p_Pemin]
        if p_eng > P[b, p_Pemax]:
            p_eng = P[b, p_Pemax]
        rpm = P[b, p_rpm0] + P[b, p_rpmkw] * p_eng / 1000.0
        eff = _interp_uniform(p_eng, eng_pw, eng_eff)
        mf = P[b, p_mfidle] + p_eng / (max(eff, 0.05) * LHV)
        if tc < P[b, p_Tcs]:
            pen += P[b, p_kcs]
        if S[b, s_Tcat] < P[b, p_Tlo]:
            pen += P[b, p_kcs] * P[b, p_kcat]
        mf *= pen
    # battery heater with hysteresis (§3.5)
    if S[b, s_Tb] < P[b, p_Tbh]:
        M[b, m_bhon] = 1.0
    elif S[b, s_Tb] >= P[b, p_Tbh] + P[b, p_bhband]:
        M[b, m_bhon] = 0.0
    p_bh = P[b, p_Pbh] if (M[b, m_bhon] > 0.5 and von > 0.5) else 0.0
    p_batt = p_trac + p_heat + p_bh + p_comp + P[b, p_Paux12] * von - p_eng * P[b, p_etagen]
    D[b, d_msup] = mdot
    D[b, d_Tsup] = t_sup
    D[b, d_mf] = mf
    D[b, d_eng] = eng
    D[b, d_rpm] = rpm
    D[b, d_draw] = draw
    D[b, d_h2c] = h2c
    D[b, d_hon] = 1.0 if p_heat > 0.0 else 0.0
    D[b, d_Vbl] = vflow
    D[b, d_Pbh] = p_bh
    D[b, d_Ibatt] = p_batt / P[b, p_Vbatt]
    D[b, d_Ph] = p_heat
    D[b, d_Pcomp] = p_comp
    D[b, d_Peng] = p_eng
    D[b, d_Pbatt] = p_batt
    D[b, d_mode] = mode
    D[b, d_fan] = fan
    D[b, d_Thc] = t_hc
    D[b, d_pen] = pen
    D[b, d_lit] = M[b, m_lit]


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _integrate(b, k, h, integrated, S, M, P, U, D, F, QX):
    """Phase 2: heat flows of the switched-on effects, plus QX, then a forward-Euler step."""
    ti = S[b, s_Ti]
    tm = S[b, s_Tm]
    tw = S[b, s_Tw]
    tc = S[b, s_Tc]
    tcat = S[b, s_Tcat]
    tb = S[b, s_Tb]
    tamb = U[k, u_Tamb]
    v = U[k, u_v]
    qa = QX[b, 0]
    qm = QX[b, 1]
    qw = QX[b, 2]
    qc = QX[b, 3]
    qcat = QX[b, 5]
    qb = QX[b, 6]
    if F[E_SUPPLY]:
        qa += D[b, d_msup] * CPA * (D[b, d_Tsup] - ti)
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
        q = SIGMA * P[b, p_eps_m] * A_MASS * (a4 * a4 - b4 * b4)
        qm -= q
        qw += q
    if F[E_RWS]:
        a4 = (tw + K0) * (tw + K0)
        b4 = (U[k, u_Tsky] + K0) * (U[k, u_Tsky] + K0)
        qw -= SIGMA * P[b, p_eps_w] * A_SHELL * (a4 * a4 - b4 * b4)
    if F[E_OCC]:
        qa += P[b, p_q_occ] * U[k, u_occ]
    if F[E_AUX]:
        qa += P[b, p_Q_aux] * U[k, u_von]
    if F[E_SSH]:
        qw += P[b, p_alpha_w] * U[k, u_Swall]
    if F[E_SGL]:
        qm += P[b, p_alpha_m] * P[b, p_tau_g] * U[k, u_Sglass]
    if F[E_INF]:
        qa += P[b, p_k_inf] * v * CPA * (tamb - ti)
    if F[E_EXTV]:
        qw += P[b, p_h_v] * A_SHELL * v * (tamb - tw)
    if F[E_TH]:
        qa += P[b, p_eta_th] * U[k, u_Pth]
    if F[E_FUEL]:
        qc += P[b, p_alpha_fuel] * D[b, d_mf] * LHV
    if F[E_CLOSS]:
        vv = min(max(v, V0), V3)
        if vv < V1:
            ha = P[b, p_hA0] + (vv - V0) / (V1 - V0) * (P[b, p_hA1] - P[b, p_hA0])
        elif vv < V2:
            ha = P[b, p_hA1] + (vv - V1) / (V2 - V1) * (P[b, p_hA2] - P[b, p_hA1])
        else:
            ha = P[b, p_hA2] + (vv - V2) / (V3 - V2) * (P[b, p_hA3] - P[b, p_hA2])
        ha = ha * (1.0 - P[b, p_k_hl] * D[b, d_hon])
        qc += ha * (tamb - tc)
    if F[E_CLBLOW]:
        qc += P[b, p_k_blower] * D[b, d_Vbl] * (tamb - tc)
    if F[E_DRAW]:
        qc -= D[b, d_draw]
    if F[E_H2C]:
        qc += D[b, d_h2c]
    eng = D[b, d_eng]
    if F[E_CATCOOL]:
        qcat += (1.0 - eng) * (P[b, p_hAc0] + P[b, p_hAcv] * v) * (1.0 + P[b, p_kcT] * (tamb - 20.0)) * (tamb - tcat)
    if F[E_CATV2]:
        qcat += (1.0 - eng) * P[b, p_hAcv2] * v * v * (tamb - tcat)
    if F[E_BH]:
        qb += D[b, d_Pbh]
    if F[E_BAMB]:
        qb += P[b, p_UA_b] * (tamb - tb)
    if F[E_BJ]:
        qb += P[b, p_R_b] * D[b, d_Ibatt] * D[b, d_Ibatt]
    # Euler step
    S[b, s_Ti] = ti + h * qa / P[b, p_C_i]
    S[b, s_Tm] = tm + h * qm / P[b, p_C_m]
    S[b, s_Tw] = tw + h * qw / P[b, p_C_w]
    S[b, s_Tc] = tc + h * qc / P[b, p_C_cool]
    S[b, s_Tb] = tb + h * qb / P[b, p_C_batt]
    if F[E_LAG]:
        S[b, s_Ts] = S[b, s_Ts] + h * (ti - S[b, s_Ts]) / P[b, p_tau_s]
    else:
        S[b, s_Ts] = S[b, s_Ti]
    # heater loop: isolated (heater heats it, core draws) or mixed with the engine coolant
    if integrated:
        mode = int(D[b, d_mode])
        if mode == MODE_COLD_START or mode == MODE_ELECTRIC:
            # the isolated loop loses only the heat the core gives to the air (none when cooling)
            q_core = D[b, d_msup] * CPA * (D[b, d_Tsup] - (P[b, p_recirc] * ti + (1.0 - P[b, p_recirc]) * tamb))
            if q_core < 0.0:
                q_core = 0.0
            S[b, s_Thl] = S[b, s_Thl] + h * (D[b, d_Ph] - q_core) / P[b, p_C_hl]
        else:
            S[b, s_Thl] = S[b, s_Thl] + h * (tc - S[b, s_Thl]) / P[b, p_taumix]
        S[b, s_soc] = S[b, s_soc] - h * D[b, d_Pbatt] / P[b, p_Ebatt]
    # catalyst: two-stage heat-up while the engine runs (Eq. (3.22)), else cool-down (3.21)
    if eng > 0.5:
        if M[b, m_engprev] < 0.5:
            M[b, m_tstart] = 0.0
            M[b, m_catstart] = tcat
            M[b, m_lit] = 1.0 if tcat > P[b, p_Tlo] else 0.0
            M[b, m_tauoff] = 0.0
            if M[b, m_lit] > 0.5:
                base = (tcat - P[b, p_C8] - P[b, p_C7] * U[k, u_lam]) / P[b, p_C3]
                if base > 0.0 and P[b, p_C4] > 0.0:
                    M[b, m_tauoff] = base ** (1.0 / P[b, p_C4])
        M[b, m_tstart] += h
        tau = M[b, m_tstart]
        if M[b, m_lit] < 0.5:
            tnew = P[b, p_C1] * tau ** P[b, p_C2] + M[b, m_catstart]
            if tnew > P[b, p_Tlo]:
                M[b, m_lit] = 1.0
            S[b, s_Tcat] = tnew
        else:
            te = tau + M[b, m_tauoff]
            tr = 0.0
            if M[b, m_catstart] <= P[b, p_Tlo]:
                # light-off transient only after a cold activation stage (Eq. (3.22))
                tr = P[b, p_C5] * math.exp(-P[b, p_C6] * te) * D[b, d_rpm]
            S[b, s_Tcat] = P[b, p_C3] * te ** P[b, p_C4] + tr + P[b, p_C7] * U[k, u_lam] + P[b, p_C8]
    else:
        S[b, s_Tcat] = tcat + h * qcat / P[b, p_C_cat]
    M[b, m_engprev] = eng


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _summarise(b, k, h, t_warm, S, P, D, Y):
    Y[b, y_Eh] += h * D[b, d_Ph]
    Y[b, y_Ef] += h * D[b, d_mf] * LHV
    Y[b, y_Eb] += h * D[b, d_Pbatt]
    Y[b, y_Ec] += h * D[b, d_Pcomp]
    Y[b, y_Ebh] += h * D[b, d_Pbh]
    if D[b, d_eng] > 0.5:
        Y[b, y_ton] += h
        if S[b, s_Tc] < P[b, p_Tcs]:
            Y[b, y_pcs] += h
        if S[b, s_Tcat] < P[b, p_Tlo]:
            Y[b, y_pcat] += h
    if k * h >= t_warm:
        ti = S[b, s_Ti]
        if ti < Y[b, y_cmin]:
            Y[b, y_cmin] = ti
        if ti > Y[b, y_cmax]:
            Y[b, y_cmax] = ti


def _run_batch_py(S, M, P, U, F, dt, n_sub, integrated, fan_grid, flow_off, flow_on, eng_pw, eng_eff,
                  record, OUT, Y, t_warm):
    """Fast path: all steps of all members (parallel over the batch).

    S (B, NS) states, M (B, NM) controller memory, P (B, NP) parameters, U (T, NI) inputs,
    F (NE,) effect flags; OUT (B, T, NS + ND) filled when ``record``; Y (B, NY) summaries.
    """
    B = S.shape[0]
    T = U.shape[0]
    NS = S.shape[1]
    ND = OUT.shape[2] - NS if record else 0
    h = dt / n_sub
    for b in prange(B):
        D = np.zeros((1, N_DERIVED))
        QX = np.zeros((1, 7))
        Sb = S[b:b + 1]
        Mb = M[b:b + 1]
        Pb = P[b:b + 1]
        Y[b, y_cmin] = 1e9
        Y[b, y_cmax] = -1e9
        Yb = Y[b:b + 1]
        prev_eng = M[b, m_engprev]
        for k in range(T):
            for j in range(n_sub):
                _controller(0, k, h, integrated, Sb, Mb, Pb, U, D, fan_grid, flow_off, flow_on, eng_pw, eng_eff)
                if j == 0 and record:
                    for i in range(NS):
                        OUT[b, k, i] = Sb[0, i]
                    for i in range(ND):
                        OUT[b, k, NS + i] = D[0, i]
                if D[0, d_eng] > 0.5 and prev_eng < 0.5:
                    Yb[0, y_nev] += 1.0
                prev_eng = D[0, d_eng]
                _summarise(0, k, h, t_warm, Sb, Pb, D, Yb)
                _integrate(0, k, h, integrated, Sb, Mb, Pb, U, D, F, QX)
        Yb[0, y_soc] = Sb[0, s_soc]
        Yb[0, y_Tc] = Sb[0, s_Tc]


# One compiled variant only: numba's cache keys on the function, so a serial and a
# parallel dispatcher of the same Python function would overwrite each other's cache
# entries. The parallel variant is also the faster one even for a single member (its
# gufunc arguments are known not to alias, so states stay in registers).
run_batch = numba.njit(cache=True, parallel=True, fastmath=True, error_model="numpy")(_run_batch_py)


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def controller_step(k, h, integrated, S, M, P, U, D, fan_grid, flow_off, flow_on, eng_pw, eng_eff):
    """Stepping path, phase 1, for the whole batch (serial: one step is too little work
    to share between threads)."""
    for b in range(S.shape[0]):
        _controller(b, k, h, integrated, S, M, P, U, D, fan_grid, flow_off, flow_on, eng_pw, eng_eff)


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def integrate_step(k, h, integrated, S, M, P, U, D, F, QX, t_warm, Y, prev_eng):
    """Stepping path, phase 2 (plus summaries), for the whole batch (serial)."""
    for b in range(S.shape[0]):
        if D[b, d_eng] > 0.5 and prev_eng[b] < 0.5:
            Y[b, y_nev] += 1.0
        prev_eng[b] = D[b, d_eng]
        _summarise(b, k, h, t_warm, S, P, D, Y)
        _integrate(b, k, h, integrated, S, M, P, U, D, F, QX)
