"""Cabin heater core: counter-flow epsilon-NTU heat exchanger (§3.6, Eq. (3.14)-(3.20))."""

from __future__ import annotations

import numpy as np

from thermid.sim.geometry import CP_AIR_J_KG_K, CP_COOLANT_J_KG_K


def effectiveness_counterflow(ntu: np.ndarray | float, cr: np.ndarray | float) -> np.ndarray:
    """Counter-flow effectiveness epsilon(NTU, C_r) [-] (Incropera Table 11.3).

    epsilon = (1 - exp(-NTU (1 - C_r))) / (1 - C_r exp(-NTU (1 - C_r))), and
    NTU / (1 + NTU) when C_r = 1. Limits: NTU -> 0 gives 0; NTU -> inf gives 1 for C_r < 1.
    """
    ntu = np.asarray(ntu, dtype=float)
    cr = np.asarray(cr, dtype=float)
    near1 = np.abs(1.0 - cr) < 1e-9
    e = np.exp(-ntu * (1.0 - cr))
    general = (1.0 - e) / np.where(near1, 1.0, 1.0 - cr * e)
    return np.where(near1, ntu / (1.0 + ntu), general)


def heater_core(
    air_mass_flow_kg_s: np.ndarray | float,
    coolant_mass_flow_kg_s: np.ndarray | float,
    air_in_temp_degC: np.ndarray | float,
    coolant_in_temp_degC: np.ndarray | float,
    ua_W_K: np.ndarray | float,
) -> dict[str, np.ndarray]:
    """Heater-core outlet states, Eq. (3.14)-(3.19).

    Returns ``effectiveness``, ``q_max_W`` (3.17), ``q_W`` (heat to the air),
    ``air_out_temp_degC`` and ``coolant_out_temp_degC`` (3.19).

    Notes
    -----
    Eq. (3.20) as printed has a minus sign; the air *gains* heat, so
    T_air,out = T_air,in + epsilon C_min / C_air (T_coolant,in - T_air,in), which reduces to
    the printed form (with +) when the air is the minimum-capacity stream.
    """
    c_air = np.asarray(air_mass_flow_kg_s, dtype=float) * CP_AIR_J_KG_K  # (3.14)
    c_cool = np.asarray(coolant_mass_flow_kg_s, dtype=float) * CP_COOLANT_J_KG_K
    c_min = np.minimum(c_air, c_cool)  # (3.15)
    c_max = np.maximum(c_air, c_cool)
    safe_min = np.where(c_min > 0, c_min, 1.0)
    ntu = np.asarray(ua_W_K, dtype=float) / safe_min
    cr = np.where(c_max > 0, c_min / np.where(c_max > 0, c_max, 1.0), 0.0)
    eps = np.where(c_min > 0, effectiveness_counterflow(ntu, cr), 0.0)
    dt_in = np.asarray(coolant_in_temp_degC, dtype=float) - np.asarray(air_in_temp_degC, dtype=float)
    q_max = c_min * dt_in  # (3.17)
    q = eps * q_max  # (3.18)
    t_air_out = np.asarray(air_in_temp_degC, dtype=float) + np.where(c_air > 0, q / np.where(c_air > 0, c_air, 1.0), 0.0)
    t_cool_out = np.asarray(coolant_in_temp_degC, dtype=float) - np.where(
        c_cool > 0, q / np.where(c_cool > 0, c_cool, 1.0), 0.0
    )  # (3.19)
    return {
        "effectiveness": eps,
        "q_max_W": q_max,
        "q_W": q,
        "air_out_temp_degC": t_air_out,
        "coolant_out_temp_degC": t_cool_out,
    }
