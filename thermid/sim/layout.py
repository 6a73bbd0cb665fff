"""Index layout shared by the compiled kernel and the Python model: parameters, inputs,
states, derived signals and outputs. One table each, in a fixed order."""

from __future__ import annotations

from thermid.sim.builtin_effects import BUILTIN_EFFECTS, NODE_CAPACITIES
from thermid.sim.controls import CATALYST_HEATUP_PARAMETERS, CONTROL_PARAMETERS
from thermid.sim.parameters import Parameter, ParameterSet

KEEP_WARM_OFF, KEEP_WARM_COOLANT, KEEP_WARM_CATALYST, KEEP_WARM_PRE_CS = 0.0, 1.0, 2.0, 3.0
KEEP_WARM_MODE_NAMES = ("off", "coolant", "catalyst", "pre_cs")
"""Values of ``engine_keep_warm_mode`` (§5.2 engine keep-warm command, kernel ``_keep_warm``):
off (the §3.4 rules alone); coolant (a run starts at the cold-start threshold
``T_cold_start_degC`` + ``keep_warm_band_K`` and ends at ``T_keep_warm_off_degC``: no cold start, Table 5.3
Baseline); catalyst (one run in the window before the charge-sustaining switch while the
catalyst is below light-off, ending once it is ``keep_warm_band_K`` above it: the coolant
may fall below the cold-start threshold, Table 5.3 Improved); pre_cs (one run in that
window ending with the coolant ``keep_warm_band_K`` above the cold-start threshold: the
coolant just above its threshold before CS starts)."""

KEEP_WARM_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("engine_keep_warm_mode", KEEP_WARM_OFF, "-", 0.0, 3.0, vary=False,
              description="engine keep-warm command (§5.2): 0 off, 1 coolant, 2 catalyst, 3 pre-CS coolant "
                          "(KEEP_WARM_MODE_NAMES); runs at any ambient, in CD mode, vehicle on"),
    Parameter("T_keep_warm_off_degC", 65.0, "degC", 20.0, 120.0, vary=False,
              description="coolant temperature ending a coolant-rule keep-warm run (mode 1; P1 of Table 5.1)"),
    Parameter("keep_warm_band_K", 2.0, "K", 0.0, 50.0, vary=False,
              description="margin above the cold-start threshold where a coolant-rule run starts (mode 1) "
                          "or a pre-CS run ends (mode 3), above light-off where a catalyst run ends (mode 2)"),
    Parameter("soc_keep_warm_window", 0.02, "-", 0.0, 1.0, vary=False,
              description="modes 2 and 3: the pre-CS run may start once SOC <= soc_cs + this"),
)
"""Parameters of the §5.2 engine keep-warm command (after every other slot: the existing
slot numbers do not move; the default mode 0 leaves every result bit-identical)."""

_all = list(NODE_CAPACITIES)
for _e in BUILTIN_EFFECTS:
    _all.extend(p for p in _e.parameters if p not in _all)  # an area may serve two effects
_all.extend(CONTROL_PARAMETERS)
_all.extend(CATALYST_HEATUP_PARAMETERS)
_all.extend(KEEP_WARM_PARAMETERS)
ALL_PARAMETERS = ParameterSet(tuple(_all))
"""Every built-in parameter with its default (truth-like) value, in kernel slot order."""
PARAM_NAMES: tuple[str, ...] = tuple(ALL_PARAMETERS)
PIDX = {n: i for i, n in enumerate(PARAM_NAMES)}

INPUT_NAMES: tuple[str, ...] = (
    "ambient_temp_degC",
    "sky_temp_degC",
    "solar_wall_W",
    "solar_glass_W",
    "vehicle_speed_m_s",
    "occupants",
    "vehicle_on",
    "test_heater_power_W",
    "setpoint_degC",
    "traction_battery_power_W",
    "lambda_afr",
    # prescribed-mode inputs (taken from data when control="prescribed")
    "supply_mass_flow_kg_s",
    "supply_air_temp_degC",
    "fuel_rate_kg_s",
    "engine_on",
    "engine_speed_rpm",
    "coolant_heat_draw_W",
    "heater_to_coolant_W",
    "heater_on",
    "blower_flow_m3_s",
    "battery_heater_W",
    "hv_battery_current_A",
    "heater_power_W",
    "compressor_power_W",
)
IIDX = {n: i for i, n in enumerate(INPUT_NAMES)}
N_EXOGENOUS = IIDX["supply_mass_flow_kg_s"]
"""Inputs before this index are always exogenous; the rest are computed by the
controller in integrated mode and taken from data in prescribed mode."""

DERIVED_NAMES: tuple[str, ...] = INPUT_NAMES[N_EXOGENOUS:] + (
    "engine_power_W",
    "battery_power_W",
    "heat_mode",
    "fan_setting",
    "heater_core_inlet_temp_degC",
    "fuel_penalty_factor",
    "catalyst_lit",
)
DIDX = {n: i for i, n in enumerate(DERIVED_NAMES)}

STATE_NAMES: tuple[str, ...] = (
    "cabin_air_temp_degC",
    "interior_mass_temp_degC",
    "walls_temp_degC",
    "coolant_temp_degC",
    "heater_loop_temp_degC",
    "catalyst_temp_degC",
    "hv_battery_temp_degC",
    "soc_frac",
    "cabin_sensor_temp_degC",
)
SIDX = {n: i for i, n in enumerate(STATE_NAMES)}
NODE_STATE = {
    "cabin_air": 0, "interior_mass": 1, "walls": 2, "coolant": 3, "heater_loop": 4,
    "catalyst": 5, "battery": 6,
}

# controller memory (per batch member)
MEMORY_NAMES: tuple[str, ...] = (
    "heat_mode", "engine_on_prev", "t_since_start_s", "catalyst_start_degC", "catalyst_lit",
    "cs_mode", "battery_heater_on", "tau_offset_s", "keep_warm_state",
)
"""``keep_warm_state``: 0 no keep-warm run, 1 a run is on, 2 the one pre-CS run is done
(modes 2 and 3 of ``engine_keep_warm_mode``)."""
MIDX = {n: i for i, n in enumerate(MEMORY_NAMES)}

OUTPUT_NAMES: tuple[str, ...] = STATE_NAMES + DERIVED_NAMES

SUMMARY_NAMES: tuple[str, ...] = (
    "heater_energy_J",
    "fuel_energy_J",
    "battery_energy_J",
    "compressor_energy_J",
    "battery_heater_energy_J",
    "engine_on_events",
    "engine_on_time_s",
    "cabin_min_after_warmup_degC",
    "cabin_max_after_warmup_degC",
    "final_soc_frac",
    "final_coolant_degC",
    "cold_start_penalty_s",
    "catalyst_penalty_s",
)
YIDX = {n: i for i, n in enumerate(SUMMARY_NAMES)}
