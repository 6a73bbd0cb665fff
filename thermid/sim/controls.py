"""Controller and hardware parameters of the integrated model (§3.4, §3.5, §5.1, §5.2).

The cabin electric heater follows the rule-based controller of §3.4 with the three
configurable coolant thresholds P1/P2/P3 of Table 5.1; the battery heater follows §3.5.
The rules are implemented once, in :func:`heat_mode_next` (compiled with numba, callable
from Python), and used by the kernel.
"""

from __future__ import annotations

import numba
import numpy as np

from thermid.sim.parameters import Parameter

# heating modes of the §3.4 state machine
MODE_COLD_START = 0  # engine on, electric heater alone heats the cabin (isolated loop)
MODE_ENGINE_HEAT = 1  # engine on, heater off, engine coolant feeds the heater core
MODE_COAST = 2  # engine off, coolant heat alone heats the cabin (P1 -> P2)
MODE_SUPPLEMENT = 3  # engine off, heater at reduced power supplements the coolant (P2 -> P3)
MODE_ELECTRIC = 4  # ambient above the engine-assist threshold: electric heater only
MODE_NAMES = ("cold_start", "engine_heat", "coast", "supplement", "electric_only")

F35_DEGC = (35.0 - 32.0) / 1.8
F15_DEGC = (15.0 - 32.0) / 1.8


def _P(name, value, unit, lo, hi, desc, vary=False):
    return Parameter(name, value, unit, lo, hi, vary=vary, description=desc)


CONTROL_PARAMETERS: tuple[Parameter, ...] = (
    _P("P1_degC", 65.0, "degC", 30.0, 110.0, "P1: coolant upper threshold, engine turns off (Table 5.1)"),
    _P("P2_degC", 52.0, "degC", 30.0, 110.0, "P2: heater supplements the coolant below this (Table 5.1)"),
    _P("P3_degC", 49.0, "degC", 20.0, 110.0, "P3: coolant lower threshold, engine restarts (Table 5.1)"),
    _P("T_heater_alone_off_degC", 60.0, "degC", 20.0, 110.0, "coolant temperature ending heater-alone cold start (§3.4)"),
    _P("T_assist_threshold_degC", F35_DEGC, "degC", -40.0, 20.0, "ambient below which the engine assists heating: 35 degF or 15 degF (§3.4)"),
    _P("P_heater_max_W", 6000.0, "W", 0.0, 12000.0, "cabin electric heater maximum power"),
    _P("P_heater_reduced_W", 1500.0, "W", 0.0, 12000.0, "reduced heater power when supplementing (§3.4)"),
    _P("T_heater_loop_set_degC", 70.0, "degC", 20.0, 100.0, "heater-loop coolant target when heating alone"),
    _P("tau_heater_loop_s", 60.0, "s", 1.0, 1000.0, "heater-loop temperature controller time constant"),
    _P("tau_loop_mix_s", 30.0, "s", 1.0, 1000.0, "mixing time of the heater loop with engine coolant (valve open)"),
    _P("UA_core_W_K", 260.0, "W/K", 1.0, 5000.0, "heater core UA (eps-NTU, §3.6)"),
    _P("m_coolant_core_kg_s", 0.12, "kg/s", 0.001, 2.0, "coolant mass flow through the heater core"),
    _P("kp_supply", 8.0, "-", 0.0, 20.0, "climate control: supply temperature gain on the cabin error"),
    _P("T_supply_max_degC", 70.0, "degC", 20.0, 90.0, "highest supply air temperature requested"),
    _P("T_supply_min_degC", 8.0, "degC", -5.0, 20.0, "lowest supply air temperature requested"),
    _P("recirc_frac", 0.5, "-", 0.0, 1.0, "recirculated fraction of the HVAC inlet air"),
    _P("fan_min", 4.0, "-", 0.0, 8.0, "automatic blower: lowest fan setting"),
    _P("fan_max", 8.0, "-", 0.0, 8.0, "automatic blower: highest fan setting"),
    _P("k_fan_per_K", 0.8, "1/K", 0.0, 5.0, "automatic blower: fan setting per K of cabin error"),
    _P("Q_cool_max_W", 6000.0, "W", 0.0, 20000.0, "A/C evaporator capacity"),
    _P("eta_carnot_ac", 0.35, "-", 0.05, 1.0, "A/C second-law efficiency (compressor map)"),
    _P("P_engine_min_W", 4000.0, "W", 0.0, 80000.0, "engine output when running for heat at low demand"),
    _P("P_engine_max_W", 75000.0, "W", 1000.0, 200000.0, "engine maximum output"),
    _P("rpm_idle", 1100.0, "rpm", 500.0, 3000.0, "engine speed at zero output"),
    _P("rpm_per_kW", 35.0, "rpm/kW", 0.0, 200.0, "engine speed rise per kW of output (fixed gear)"),
    _P("m_fuel_idle_kg_s", 1.5e-4, "kg/s", 0.0, 0.01, "fuel flow at zero output"),
    _P("k_cold_start_penalty", 0.08, "-", 0.0, 2.0, "fuel penalty fraction below the cold-start threshold (§5.2)"),
    _P("T_cold_start_degC", 49.0, "degC", 0.0, 100.0, "cold-start coolant threshold (§5.2)"),
    _P("k_catalyst_penalty_ratio", 10.0, "-", 0.0, 100.0, "catalyst penalty / cold-start penalty (§5.2: 10x)"),
    _P("T_light_off_degC", 300.0, "degC", 100.0, 600.0, "catalyst light-off temperature (§4.5)"),
    _P("eta_generator", 0.9, "-", 0.1, 1.0, "engine-to-battery conversion efficiency"),
    _P("E_battery_J", 18.4 * 3.6e6, "J", 1e6, 1e9, "battery energy capacity (18.4 kWh)"),
    _P("V_battery_V", 350.0, "V", 100.0, 1000.0, "battery nominal voltage"),
    _P("soc_cs", 0.17, "-", 0.0, 1.0, "charge-sustaining SOC: CD -> CS switch"),
    _P("P_ev_max_W", 110000.0, "W", 1000.0, 500000.0, "highest battery power in EV (CD) operation"),
    _P("P_aux_12V_W", 300.0, "W", 0.0, 3000.0, "12 V auxiliary electrical load"),
    _P("P_battery_heater_W", 2500.0, "W", 0.0, 10000.0, "battery heater power (§3.5: 2.5 kW)"),
    _P("T_battery_heater_on_degC", 3.0, "degC", -40.0, 40.0, "battery heater on below this (§3.5: 3 degC)"),
    _P("battery_heater_band_K", 1.0, "K", 0.0, 10.0, "battery heater hysteresis band"),
    _P("air_density_kg_m3", 101325.0 / (287.058 * 293.15), "kg/m3", 0.5, 2.0, "air density at 20 degC; scaled by 293.15 K / T_inlet for the blower mass flow"),
)

CATALYST_HEATUP_PARAMETERS: tuple[Parameter, ...] = (
    _P("C1", 13.5, "K/s^C2", 0.0, 1000.0, "stage 1 (activation) gain, Eq. (3.22)", True),
    _P("C2", 0.8, "-", 0.05, 2.0, "stage 1 exponent, Eq. (3.22)", True),
    _P("C3", 60.0, "K/s^C4", 0.0, 2000.0, "stage 2 (exothermic) gain, Eq. (3.22)", True),
    _P("C4", 0.2, "-", 0.0, 1.5, "stage 2 exponent, Eq. (3.22)", True),
    _P("C5", -0.05, "K/rpm", -5.0, 5.0, "stage 2 engine-speed transient gain, Eq. (3.22)", True),
    _P("C6", 0.01, "1/s", 0.0, 1.0, "stage 2 transient decay rate, Eq. (3.22)", True),
    _P("C7", 100.0, "K", -1000.0, 1000.0, "stage 2 lambda gain, Eq. (3.22)", True),
    _P("C8", 150.0, "degC", -500.0, 1000.0, "stage 2 offset, Eq. (3.22)", True),
)


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def heat_mode_next(
    mode: int,
    coolant_temp_degC: float,
    ambient_temp_degC: float,
    p1: float,
    p2: float,
    p3: float,
    t_alone_off: float,
    t_assist: float,
) -> int:
    """Next heating mode of the §3.4 rules from the current one (-1 = not yet decided).

    Cold ambient (below ``t_assist``): heater alone with the engine on until the coolant
    reaches ``t_alone_off`` (60 degC); engine heats until ``p1``; coast on coolant heat
    to ``p2``; heater supplements at reduced power to ``p3``; engine restarts at ``p3``.
    Warm ambient: electric heater only.

    The thresholds are read only through comparisons with the coolant temperature (and
    ``t_assist`` with the ambient): the batch kernel relies on this to skip comparing a
    branch's members while all their thresholds lie on one side of the temperatures.
    """
    if ambient_temp_degC >= t_assist:
        return MODE_ELECTRIC
    tc = coolant_temp_degC
    if mode == -1 or mode == MODE_ELECTRIC:
        if tc < t_alone_off and tc < p3:
            return MODE_COLD_START
        if tc >= p1:
            return MODE_COAST
        if tc > p2:
            return MODE_COAST if mode == MODE_ELECTRIC else MODE_ENGINE_HEAT
        if tc > p3:
            return MODE_SUPPLEMENT
        return MODE_COLD_START if tc < t_alone_off else MODE_ENGINE_HEAT
    if mode == MODE_COLD_START:
        return MODE_ENGINE_HEAT if tc >= t_alone_off else MODE_COLD_START
    if mode == MODE_ENGINE_HEAT:
        return MODE_COAST if tc >= p1 else MODE_ENGINE_HEAT
    if mode == MODE_COAST:
        return MODE_SUPPLEMENT if tc <= p2 else MODE_COAST
    if mode == MODE_SUPPLEMENT:
        return MODE_ENGINE_HEAT if tc <= p3 else MODE_SUPPLEMENT
    return mode


def compressor_power_map_W(
    ambient_temp_degC: np.ndarray, supply_air_temp_degC: np.ndarray, cooling_load_W: np.ndarray,
    eta_carnot: float = 0.35,
) -> np.ndarray:
    """Plausible A/C compressor electric power [W] from ambient, supply temperature and load.

    COP = eta_c T_evap / (T_cond - T_evap) with T_evap = T_sup - 8 K and T_cond =
    T_amb + 15 K (Carnot with a second-law efficiency), clipped to [1, 6];
    P = Q_cool / COP. The fitted neural network of §3.8 replaces this map
    (:mod:`thermid.sim.compressor_net`).
    """
    t_evap = np.asarray(supply_air_temp_degC, dtype=float) - 8.0 + 273.15
    t_cond = np.asarray(ambient_temp_degC, dtype=float) + 15.0 + 273.15
    cop = np.clip(eta_carnot * t_evap / np.maximum(t_cond - t_evap, 1.0), 1.0, 6.0)
    return np.clip(np.asarray(cooling_load_W, dtype=float), 0.0, None) / cop
