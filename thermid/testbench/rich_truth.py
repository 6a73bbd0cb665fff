"""A truth richer than the model: a multi-zone, multi-layer cabin re-simulated in numpy.

The default testbench truth is :mod:`thermid.sim` itself (one well-mixed air node, one
lumped shell, one interior mass, §3.2) plus hidden effects, so a fitted three-node model
that matches it proves little. :class:`TruthStructure` describes a cabin with structure
the three-node model does not have; :func:`simulate_rich_cabin` integrates it and
:func:`rich_day` replaces the cabin part of a scenario day with it
(``make_day(..., truth="rich")``, ``thermid testbench make-sample --truth rich``).

Open loop. The truth simulator (:mod:`thermid.sim`) still decides the HVAC actuators,
the engine and the powertrain temperatures; those are logged (blower command, heater
power, supply air, coolant), so the rich cabin is driven by them open-loop: supply
mass flow and supply air temperature, blower setting, ambient, sky, sun, speed, coolant,
occupants, auxiliaries and the test heater. The thermid.sim cabin states are discarded;
the logged cabin readings (five EasyLog positions, the car's bulk estimate, the vent
thermocouple) come from the rich cabin.

Nodes (9)
---------
Four air zones ``front_upper``, ``front_lower``, ``rear_upper``, ``rear_lower``
(capacities ``zone_capacity_share`` x C_i), the interior mass (C_m), the shell as three
layers ``shell_inner``, ``shell_middle``, ``shell_outer`` (``shell_layer_share`` x C_w)
and the glazing ``glass`` (``glass_capacity_J_K``). Each node obeys

.. math::

    C_i \\frac{dT_i}{dt} = \\sum_j G_{ij}(t)\\,(T_j - T_i) + g_i(t)\\,(T^{ext}_i(t) - T_i) + p_i(t)

with symmetric internal conductances G (the heat they move cancels in the sum over
nodes) and boundary terms (g, T_ext, p) that exchange heat with the outside:

- zone mixing: front-rear ``mixing_W_K`` per level; upper-lower ``vertical_mixing_W_K``
  plus buoyancy ``buoyancy_W_K2 * max(T_lower - T_upper, 0)`` (warm air below rises;
  stable stratification mixes weakly) plus ``jet_mixing_frac * m_dot c_p`` (the supply
  jet stirs); all scaled by ``coupling_scale`` (very large: a well-mixed cabin);
- supply air: zone z receives ``s_z m_dot c_p (T_del - T_z)`` with the face or defrost
  shares ``supply_share_*``; the air that entered a front zone flows on to the rear zone
  of its level, ``s_front m_dot c_p (T_front - T_rear)`` into the rear zone, and all
  air leaves through the rear extractors at the rear zones' temperatures (the net
  enthalpy the air brings is ``m_dot c_p (T_del - T_exit)``); ``T_del`` is the heater's
  delivered air temperature, the supply temperature of the truth simulator lagged to
  first order, ``tau_heater_s dT_del/dt = T_sup - T_del`` (heater core and ducts);
- zone-mass and zone-shell: ``UA_im`` and ``UA_iw`` split over the zones
  (``mass_share``, ``wall_share``); zone-glass ``glass_inner_W_K`` split by
  ``glass_share``; mass-inner layer radiation, linearised at the current step,
  ``4 sigma eps_m A_m T^3``;
- shell: inner-middle and middle-outer conductances ``layer_conductance_factor * UA_ew``
  each; outer layer to ambient ``UA_ew`` and to the sky ``sigma eps_w A_shell
  (T_out^4 - T_sky^4)``; sun on the shell ``alpha_w G_shell`` on the outer layer;
- glass: to ambient ``glass_outer_W_K``, to the sky ``sigma eps_g A_glass (T^4 -
  T_sky^4)``, absorbed sun ``glass_solar_absorptance * G_glass``; the sun through the
  glass ``alpha_m tau_g G_glass`` heats the interior mass (Eq. (3.10));
- thermal bridge: door seals and pillars, ambient to the front-lower zone,
  ``bridge_ambient_W_K``;
- occupants, auxiliaries and the test heater split over the zones (``load_share``).

Hidden effects outside the candidate library (``kind="rich"`` in
:mod:`thermid.testbench.hidden_effects`; zero by default):

- ``powertrain_W_K``: heat from the warm powertrain (firewall, heater hoses, the
  heater-core case in the dash) into the front-lower zone, ``k (T_coolant - T_fl)``
  while the coolant is warmer. The hidden effect sets 20 W/K: on cold MTUDC days it
  raises the three-node fit's held-out cabin RMSE about fourfold (1.76 vs 0.43 K), the
  severity of the independent fleet that issue 17 reports (2.66 vs 0.65 K);
- ``defrost_grid_W``: a rear-window defrost grid of known power switched with the
  logged defrost vent mode (``vent_mode`` = 1 in ``defrost_periods_frac`` of the day;
  only on days whose bus logs the HVAC module, i.e. not on a parked, switched-off car):
  ``defrost_grid_air_share`` into the rear-upper zone, the rest into the glass; the
  supply flow follows the defrost blower curve and the defrost shares then;
- ``ram_air_W``: a ram-air leak at the firewall seal, a flap the dynamic pressure pushes
  open against its spring only at highway speed, above ``ram_air_threshold_m_s`` (22 m/s,
  80 km/h), its flow then rising with the dynamic pressure ``rho v^2 / 2``:
  ``k v^a [v > v0] (T_amb - T_fl)`` with ``a = ram_air_power`` (2) into the front-lower
  zone. It is physically distinct from the library's infiltration (``k_inf v c_p (T_amb -
  T_air)`` at every speed): on a cold MTUDC day infiltration's form explains about 57 %
  of the leak's heat flow, the leak's own form all of it.

Solar switches. The day's truth model decides whether the sun heats the cabin: without
its ``solar_glass`` effect the sun through the glazing (``alpha_m``) and the glass's own
absorption (``glass_solar_absorptance``) are both off, without ``solar_shell`` the sun on
the shell (``alpha_w``); "solar effects off" means no solar heat anywhere in the cabin.

Integration: backward Euler on the sample grid (``dt_s``), the conductances and the
radiation evaluated at the start of the step; the nine-node linear system is solved
each step. The boundary heat of the step is recorded with the state the step ends in,
so ``sum_i C_i (T_i^{n+1} - T_i^n) = dt sum_i q_boundary,i`` holds to rounding
(:func:`energy_balance_error`).

Sensor positions (Fig. 4.3) read their zones: instrument panel 0.6 front-upper + 0.4
front-lower, front head front-upper, rear head rear-upper, footwell front-lower, rear
shelf 0.85 rear-upper + 0.15 glass (``position_weights``).

Units: temperatures [degC], heat flows [W], capacities [J K^-1], conductances [W K^-1].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, EffectError
from thermid.sim.blower import BlowerCurve
from thermid.sim.effects import get_effect
from thermid.sim.geometry import CP_AIR_J_KG_K, KELVIN, STEFAN_BOLTZMANN_W_M2_K4
from thermid.sim.layout import ALL_PARAMETERS
from thermid.testbench.sensors import first_order_lag
from thermid.testbench.truth import POSITION_COLUMNS, can_side_quantities, summarise_series

__all__ = [
    "ZONES",
    "LAYERS",
    "NODES",
    "RICH_EFFECT_FIELDS",
    "SUPPORTED_SIM_EFFECTS",
    "TruthStructure",
    "RichInputs",
    "RichCabinResult",
    "simulate_rich_cabin",
    "energy_balance_error",
    "rich_inputs_from_truth",
    "rich_day",
    "lumped_air_residual_W",
]

ZONES: tuple[str, ...] = ("front_upper", "front_lower", "rear_upper", "rear_lower")
"""The four air zones."""
LAYERS: tuple[str, ...] = ("shell_inner", "shell_middle", "shell_outer")
"""The three shell layers, inside to outside."""
NODES: tuple[str, ...] = ZONES + ("interior_mass",) + LAYERS + ("glass",)
"""All nodes of the rich cabin, in state order."""

_Z = {z: i for i, z in enumerate(ZONES)}
_IM, _LI, _LM, _LO, _GL = 4, 5, 6, 7, 8

RICH_EFFECT_FIELDS: tuple[str, ...] = ("powertrain_W_K", "defrost_grid_W", "ram_air_W")
"""The :class:`TruthStructure` fields that switch on the out-of-library hidden effects."""

SUPPORTED_SIM_EFFECTS: frozenset[str] = frozenset({
    "supply_air", "conv_air_mass", "conv_air_wall", "conv_ext_wall", "rad_mass_wall",
    "rad_wall_sky", "auxiliary", "test_heater", "occupants", "solar_shell", "solar_glass",
})
"""Cabin effects of the truth model that the rich cabin carries in its own form; a
truth model with another cabin effect (e.g. ``infiltration``) cannot be made rich."""

_CABIN_NODES = {"cabin_air", "interior_mass", "walls"}


@dataclass(frozen=True)
class TruthStructure:
    """Coefficients of the rich cabin (see the module docstring for the equations).

    Shares are over :data:`ZONES` (four values summing to 1) unless said otherwise.

    Attributes
    ----------
    zone_capacity_share : zone share of the air capacity C_i [-]
    mixing_W_K : front-rear mixing conductance per level [W K^-1]
    vertical_mixing_W_K : upper-lower mixing conductance per side, stable [W K^-1]
    buoyancy_W_K2 : extra upper-lower conductance per K of unstable stratification
        (lower zone warmer) [W K^-2]
    jet_mixing_frac : extra conductance between all adjacent zones per unit supply
        capacity flow m_dot c_p [-]
    coupling_scale : multiplier of every zone-zone conductance [-]
    supply_share_face, supply_share_defrost : where the supply air goes [-]
    mass_share, wall_share, glass_share, load_share : zone shares of UA_im, UA_iw, the
        glass inner conductance and of occupants/auxiliaries/test heater [-]
    shell_layer_share : share of C_w per layer (inner, middle, outer) [-]
    layer_conductance_factor : inner-middle and middle-outer conductance / UA_ew [-]
    glass_capacity_J_K : glazing heat capacity [J K^-1]
    glass_inner_W_K, glass_outer_W_K : glass to the zones and to ambient [W K^-1]
    glass_area_m2 : glazing area for sky radiation [m^2]
    eps_glass : glass emissivity [-]
    glass_solar_absorptance : fraction of the glazing irradiance absorbed by the glass [-]
    bridge_ambient_W_K : door-seal/pillar bridge, ambient to front-lower [W K^-1]
    tau_heater_s : heater/duct lag of the delivered supply air [s]
    powertrain_W_K : firewall conductance, coolant to front-lower (hidden) [W K^-1]
    defrost_grid_W : rear defrost grid power while ``vent_mode`` = 1 (hidden) [W]
    defrost_grid_air_share : fraction of the grid power into the rear-upper air [-]
    defrost_periods_frac : defrost-on periods as fractions of the day [-]
    ram_air_W : ram-air leak coefficient k in ``k v^a [v > v0] (T_amb - T_fl)`` (hidden)
        [W s^a m^-a K^-1]
    ram_air_threshold_m_s : speed v0 above which the leak opens [m s^-1]
    ram_air_power : speed power a of the open leak (2: the dynamic pressure) [-]
    position_weights : sensor position -> {node: weight} [-]
    """

    zone_capacity_share: tuple[float, ...] = (0.3, 0.2, 0.3, 0.2)
    mixing_W_K: float = 60.0
    vertical_mixing_W_K: float = 20.0
    buoyancy_W_K2: float = 20.0
    jet_mixing_frac: float = 0.5
    coupling_scale: float = 1.0
    supply_share_face: tuple[float, ...] = (0.55, 0.25, 0.12, 0.08)
    supply_share_defrost: tuple[float, ...] = (0.8, 0.05, 0.1, 0.05)
    mass_share: tuple[float, ...] = (0.2, 0.35, 0.15, 0.3)
    wall_share: tuple[float, ...] = (0.3, 0.15, 0.35, 0.2)
    glass_share: tuple[float, ...] = (0.5, 0.0, 0.5, 0.0)
    load_share: tuple[float, ...] = (0.35, 0.25, 0.25, 0.15)
    shell_layer_share: tuple[float, ...] = (0.3, 0.4, 0.3)
    layer_conductance_factor: float = 4.0
    glass_capacity_J_K: float = 12000.0
    glass_inner_W_K: float = 25.0
    glass_outer_W_K: float = 30.0
    glass_area_m2: float = 3.5
    eps_glass: float = 0.85
    glass_solar_absorptance: float = 0.1
    bridge_ambient_W_K: float = 3.0
    tau_heater_s: float = 40.0
    powertrain_W_K: float = 0.0
    defrost_grid_W: float = 0.0
    defrost_grid_air_share: float = 0.6
    defrost_periods_frac: tuple[tuple[float, float], ...] = ((0.2, 0.4), (0.6, 0.75))
    ram_air_W: float = 0.0
    ram_air_threshold_m_s: float = 22.0
    ram_air_power: float = 2.0
    position_weights: Mapping[str, Mapping[str, float]] = field(default_factory=lambda: {
        "instrument_panel": {"front_upper": 0.6, "front_lower": 0.4},
        "front_head": {"front_upper": 1.0},
        "rear_head": {"rear_upper": 1.0},
        "footwell": {"front_lower": 1.0},
        "rear_shelf": {"rear_upper": 0.85, "glass": 0.15},
    })

    def __post_init__(self) -> None:
        for name in ("zone_capacity_share", "supply_share_face", "supply_share_defrost", "mass_share",
                     "wall_share", "glass_share", "load_share"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (len(ZONES),) or np.any(v < 0) or abs(v.sum() - 1.0) > 1e-9:
                raise ConfigError(f"TruthStructure.{name} must be {len(ZONES)} shares >= 0 summing to 1, "
                                  f"got {getattr(self, name)}")
        if min(self.zone_capacity_share) <= 0:
            raise ConfigError("TruthStructure.zone_capacity_share: every zone needs a capacity > 0")
        ls = np.asarray(self.shell_layer_share, float)
        if ls.shape != (3,) or np.any(ls <= 0) or abs(ls.sum() - 1.0) > 1e-9:
            raise ConfigError(f"TruthStructure.shell_layer_share must be 3 shares > 0 summing to 1, "
                              f"got {self.shell_layer_share}")
        for p, w in self.position_weights.items():
            bad = set(w) - set(NODES)
            if p not in POSITION_COLUMNS or bad:
                raise ConfigError(f"TruthStructure.position_weights[{p!r}]: unknown position or nodes {sorted(bad)}")

    def with_effects(self, coefficients: Mapping[str, Any]) -> TruthStructure:
        """A copy with hidden-effect coefficients set (field names of this class)."""
        unknown = set(coefficients) - set(self.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"TruthStructure has no fields {sorted(unknown)}")
        return replace(self, **dict(coefficients))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready coefficients (for the truth file)."""
        d = asdict(self)
        d["defrost_periods_frac"] = [list(p) for p in self.defrost_periods_frac]
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        d["position_weights"] = {p: dict(w) for p, w in self.position_weights.items()}
        return d


@dataclass(frozen=True)
class RichInputs:
    """Open-loop drive of the rich cabin, one value per sample (shape (T,)).

    Attributes
    ----------
    ambient_degC, sky_degC : outside air and effective sky temperature [degC]
    supply_mass_flow_kg_s : supply air mass flow (face-mode blower curve) [kg s^-1]
    supply_air_temp_degC : supply air leaving the heater core, before the lag [degC]
    speed_m_s : vehicle speed [m s^-1]
    coolant_degC : engine coolant temperature [degC]
    solar_glass_W, solar_wall_W : irradiance on glazing and shell times area [W]
    internal_W : occupants + auxiliaries + test heater into the air [W]
    vent_mode : 0 face, 1 defrost [-]
    defrost_flow_ratio : defrost / face blower-curve volume flow at the fan setting [-]
    """

    ambient_degC: np.ndarray
    sky_degC: np.ndarray
    supply_mass_flow_kg_s: np.ndarray
    supply_air_temp_degC: np.ndarray
    speed_m_s: np.ndarray
    coolant_degC: np.ndarray
    solar_glass_W: np.ndarray
    solar_wall_W: np.ndarray
    internal_W: np.ndarray
    vent_mode: np.ndarray
    defrost_flow_ratio: np.ndarray


@dataclass(frozen=True)
class RichCabinResult:
    """A rich-cabin run.

    Attributes
    ----------
    temps : node -> (T,) temperature [degC]
    boundary_W : (T, 9) heat from outside the cabin into each node over the step ending
        at sample k (row 0 zero), the supply air's through-flow included (its sum over
        the zones is the net enthalpy ``m_dot c_p (T_del - T_exit)``) [W]
    hidden_W : hidden effect field name -> (T,) its heat flow into the cabin [W]
    delivered_supply_degC : (T,) supply air after the heater lag [degC]
    supply_mass_flow_kg_s : (T,) supply flow actually delivered (defrost curve while
        defrost) [kg s^-1]
    capacities : (9,) node capacities [J K^-1]
    positions : DataFrame of the five position temperatures [degC]
    air_mean_degC : (T,) capacity-weighted mean air temperature [degC]
    dt_s : sample period [s]
    """

    temps: dict[str, np.ndarray]
    boundary_W: np.ndarray
    hidden_W: dict[str, np.ndarray]
    delivered_supply_degC: np.ndarray
    supply_mass_flow_kg_s: np.ndarray
    capacities: np.ndarray
    positions: pd.DataFrame
    air_mean_degC: np.ndarray
    dt_s: float


def _k4(t: np.ndarray | float) -> np.ndarray:
    return (np.asarray(t, float) + KELVIN) ** 4


def defrost_schedule(n: int, periods_frac: tuple[tuple[float, float], ...]) -> np.ndarray:
    """0/1 defrost vent mode on ``n`` samples, on within each (start, end) fraction [-]."""
    t = np.arange(n) / max(n, 1)
    on = np.zeros(n)
    for a, b in periods_frac:
        on[(t >= a) & (t < b)] = 1.0
    return on


def simulate_rich_cabin(
    inputs: RichInputs,
    parameters: Mapping[str, float],
    initial: Mapping[str, float],
    structure: TruthStructure | None = None,
    *,
    dt_s: float = 1.0,
) -> RichCabinResult:
    """Integrate the rich cabin (module docstring) on the sample grid.

    Parameters
    ----------
    inputs : open-loop drive, :class:`RichInputs`
    parameters : truth-model values ``C_i``, ``C_m``, ``C_w`` [J K^-1], ``UA_im``,
        ``UA_iw``, ``UA_ew`` [W K^-1], ``eps_m``, ``eps_w``, ``alpha_w``, ``alpha_m``,
        ``tau_g`` [-]; ``alpha_w`` / ``alpha_m`` at 0 switch the sun terms off
    initial : ``cabin_air_temp_degC``, ``interior_mass_temp_degC``,
        ``walls_temp_degC`` [degC]; every zone starts at the air, every layer and the
        glass at the walls temperature
    structure : coefficients; default :class:`TruthStructure`
    dt_s : sample period [s]

    Returns
    -------
    RichCabinResult
    """
    s = structure or TruthStructure()
    p = dict(parameters)
    # the vehicle's areas (fixed parameters of the model; the default vehicle's if not given)
    a_mass = float(p.get("A_mass_m2", ALL_PARAMETERS["A_mass_m2"].value))
    a_shell = float(p.get("A_shell_m2", ALL_PARAMETERS["A_shell_m2"].value))
    need = ("C_i", "C_m", "C_w", "UA_im", "UA_iw", "UA_ew", "eps_m", "eps_w", "alpha_w", "alpha_m",
            "tau_g")
    miss = [k for k in need if k not in p]
    if miss:
        raise ConfigError(f"simulate_rich_cabin: parameters {miss} missing")
    n = inputs.ambient_degC.size
    zc = np.asarray(s.zone_capacity_share)
    cap = np.concatenate([p["C_i"] * zc, [p["C_m"]], p["C_w"] * np.asarray(s.shell_layer_share),
                          [s.glass_capacity_J_K]])
    amb, sky, v = inputs.ambient_degC, inputs.sky_degC, inputs.speed_m_s
    vent = inputs.vent_mode
    mdot = inputs.supply_mass_flow_kg_s * np.where(vent > 0.5, inputs.defrost_flow_ratio, 1.0)
    t_del = first_order_lag(inputs.supply_air_temp_degC, dt_s, s.tau_heater_s)
    face, defr = np.asarray(s.supply_share_face), np.asarray(s.supply_share_defrost)
    # fixed conductances
    G0 = np.zeros((9, 9))

    def link(i: int, j: int, g: float) -> None:
        G0[i, j] += g
        G0[j, i] += g

    for z in range(4):
        link(z, _IM, p["UA_im"] * s.mass_share[z])
        link(z, _LI, p["UA_iw"] * s.wall_share[z])
        link(z, _GL, s.glass_inner_W_K * s.glass_share[z])
    g_layer = s.layer_conductance_factor * p["UA_ew"]
    link(_LI, _LM, g_layer)
    link(_LM, _LO, g_layer)
    fu, fl, ru, rl = (_Z[z] for z in ZONES)
    pairs_h = ((fu, ru), (fl, rl))     # front-rear per level
    pairs_v = ((fu, fl), (ru, rl))     # upper-lower per side
    gate_pt = s.powertrain_W_K > 0
    ram_on = v > s.ram_air_threshold_m_s
    ram_g = s.ram_air_W * np.where(ram_on, np.maximum(v, 0.0) ** s.ram_air_power, 0.0)
    grid = s.defrost_grid_W * (vent > 0.5)
    internal = np.asarray(s.load_share)[None, :] * inputs.internal_W[:, None]
    T = np.zeros((n, 9))
    T[0, :4] = initial["cabin_air_temp_degC"]
    T[0, _IM] = initial["interior_mass_temp_degC"]
    T[0, _LI:] = initial["walls_temp_degC"]
    B = np.zeros((n, 9))
    hid = {k: np.zeros(n) for k in RICH_EFFECT_FIELDS}
    eye_c = np.diag(cap / dt_s)
    sig = STEFAN_BOLTZMANN_W_M2_K4
    for k in range(1, n):
        x = T[k - 1]
        j = k  # inputs held at the end of the step (the sample the step reaches)
        G = G0.copy()
        cp_flow = mdot[j] * CP_AIR_J_KG_K
        mix = (s.mixing_W_K + s.jet_mixing_frac * cp_flow) * s.coupling_scale
        for a, b in pairs_h:
            G[a, b] += mix
            G[b, a] += mix
        for up, lo in pairs_v:
            g = (s.vertical_mixing_W_K + s.buoyancy_W_K2 * max(x[lo] - x[up], 0.0)
                 + s.jet_mixing_frac * cp_flow) * s.coupling_scale
            G[up, lo] += g
            G[lo, up] += g
        tm = 0.5 * (x[_IM] + x[_LI]) + KELVIN
        g_rad = 4.0 * sig * p["eps_m"] * a_mass * tm ** 3
        G[_IM, _LI] += g_rad
        G[_LI, _IM] += g_rad
        # boundary: conductance g to an outside temperature te, and a power pw
        g_b = np.zeros(9)
        te = np.zeros(9)
        pw = np.zeros(9)
        share = defr if vent[j] > 0.5 else face
        g_b[:4] = share * cp_flow
        te[:4] = t_del[j]
        adv = np.zeros((9, 9))  # front -> rear through-flow: adv[rear, front] = s_front m_dot c_p
        adv[ru, fu] = share[fu] * cp_flow
        adv[rl, fl] = share[fl] * cp_flow
        g_b[_LO] = p["UA_ew"]
        te[_LO] = amb[j]
        pw[_LO] = -sig * p["eps_w"] * a_shell * (_k4(x[_LO]) - _k4(sky[j])) + p["alpha_w"] * inputs.solar_wall_W[j]
        g_b[_GL] = s.glass_outer_W_K
        te[_GL] = amb[j]
        pw[_GL] = (-sig * s.eps_glass * s.glass_area_m2 * (_k4(x[_GL]) - _k4(sky[j]))
                   + s.glass_solar_absorptance * inputs.solar_glass_W[j]
                   + (1.0 - s.defrost_grid_air_share) * grid[j])
        pw[_IM] = p["alpha_m"] * p["tau_g"] * inputs.solar_glass_W[j]
        pw[:4] += internal[j]
        pw[ru] += s.defrost_grid_air_share * grid[j]
        # front-lower: seals bridge (ambient), firewall (coolant), ram air (ambient)
        g_pt = s.powertrain_W_K if (gate_pt and inputs.coolant_degC[j] > x[fl]) else 0.0
        g_fl = s.bridge_ambient_W_K + ram_g[j]
        te_fl_num = g_b[fl] * te[fl] + g_fl * amb[j] + g_pt * inputs.coolant_degC[j]
        g_b[fl] += g_fl + g_pt
        te[fl] = te_fl_num / g_b[fl] if g_b[fl] > 0 else 0.0
        L = np.diag(G.sum(axis=1)) - G
        A = eye_c + L + np.diag(g_b) + np.diag(adv.sum(axis=1)) - adv
        rhs = cap / dt_s * x + g_b * te + pw
        y = np.linalg.solve(A, rhs)
        T[k] = y
        B[k] = g_b * (te - y) + pw + adv @ y - adv.sum(axis=1) * y
        hid["powertrain_W_K"][k] = g_pt * (inputs.coolant_degC[j] - y[fl])
        hid["ram_air_W"][k] = ram_g[j] * (amb[j] - y[fl])
        hid["defrost_grid_W"][k] = grid[j]
    temps = {nm: T[:, i].copy() for i, nm in enumerate(NODES)}
    pos = {POSITION_COLUMNS[q]: sum(w * temps[nd] for nd, w in ws.items())
           for q, ws in s.position_weights.items()}
    air_mean = T[:, :4] @ zc
    return RichCabinResult(temps, B, hid, t_del, mdot, cap,
                           pd.DataFrame({c: pos[c] for c in POSITION_COLUMNS.values()}),
                           air_mean, float(dt_s))


def energy_balance_error(result: RichCabinResult) -> float:
    """Largest |sum_i C_i dT_i - dt sum_i q_boundary,i| over the steps, relative to the
    largest stored energy change of a step [-] (0 up to rounding: internal flows cancel)."""
    T = np.column_stack([result.temps[nd] for nd in NODES])
    stored = np.diff(T, axis=0) @ result.capacities
    supplied = result.dt_s * result.boundary_W[1:].sum(axis=1)
    scale = max(float(np.max(np.abs(stored))), 1e-12)
    return float(np.max(np.abs(stored - supplied)) / scale)


def rich_inputs_from_truth(truth: pd.DataFrame, truth_meta: Mapping[str, Any],
                           structure: TruthStructure, blower: BlowerCurve) -> RichInputs:
    """The open-loop drive from a scenario's 1 Hz truth table (truth-only columns of
    :func:`thermid.testbench.truth.truth_table`) and its truth metadata."""
    need = ("truth_supply_mass_flow_kg_s", "truth_supply_air_temp_degC", "truth_sky_temp_degC",
            "truth_solar_wall_W", "truth_internal_heat_W", "truth_fan_setting", "truth_engine_on")
    miss = [c for c in need if c not in truth]
    if miss:
        raise ConfigError(f"rich truth: the truth table lacks {miss}; build the day with "
                          "thermid.testbench.scenarios (truth_table adds them)")
    n = len(truth)

    def col(c: str) -> np.ndarray:
        return truth[c].to_numpy(float)

    effects = set(truth_meta["model"]["effects"])
    extra = sorted(e for e in effects - SUPPORTED_SIM_EFFECTS
                   if _is_cabin_effect(e))
    if extra:
        raise ConfigError(f"rich truth carries the cabin effects {sorted(SUPPORTED_SIM_EFFECTS)} in its own "
                          f"form; the day's truth model also has {extra}. Drop those hidden effects "
                          "or use truth='model'")
    # the defrost schedule runs where the HVAC module logs its vent mode (a parked,
    # switched-off car has no defrost and no vent_mode on the bus)
    logged = "vent_mode" in truth
    vent = (defrost_schedule(n, structure.defrost_periods_frac) if structure.defrost_grid_W > 0 and logged
            else (col("vent_mode") if logged else np.zeros(n)))
    fan = col("truth_fan_setting")
    eng = col("truth_engine_on") > 0.5
    ratio = np.ones(n)
    for e in (False, True):
        sel = eng == e
        if sel.any():
            face = blower.volume_flow_m3_s(fan[sel], "face", e)
            dfr = blower.volume_flow_m3_s(fan[sel], "defrost", e)
            ratio[sel] = np.where(face > 0, dfr / np.where(face > 0, face, 1.0), 1.0)
    speed = col("vehicle_speed_m_s") if "vehicle_speed_m_s" in truth else np.zeros(n)
    return RichInputs(col("ambient_temp_degC"), col("truth_sky_temp_degC"),
                      col("truth_supply_mass_flow_kg_s"), col("truth_supply_air_temp_degC"), speed,
                      col("truth_coolant_temp_degC"), col("truth_solar_glass_W"), col("truth_solar_wall_W"),
                      col("truth_internal_heat_W"), vent, ratio)


def _is_cabin_effect(name: str) -> bool:
    """Whether effect ``name`` heats a cabin node (an unregistered name counts as one, so
    the rich truth refuses what it cannot check)."""
    try:
        eff = get_effect(name)
    except EffectError:
        return True
    return eff.node in _CABIN_NODES


def rich_day(day: Any, structure: TruthStructure, blower: BlowerCurve) -> Any:
    """Replace the cabin of a scenario day by the rich cabin.

    Parameters
    ----------
    day : a :class:`~thermid.testbench.scenarios.ScenarioDay` (not a flow-bench day)
    structure : coefficients, hidden-effect fields included; without the day's
        ``solar_glass`` effect its ``glass_solar_absorptance`` is taken as 0 (the truth
        metadata records the structure used)
    blower : the vehicle's blower curve (for the defrost flow)

    Returns
    -------
    ScenarioDay with the five positions, the car's cabin estimate, the vent
    thermocouple, ``vent_mode`` and the ``truth_*`` cabin columns from the rich cabin,
    ``truth_zone_<zone>_temp_degC``, ``truth_hidden_<field>_W`` and
    ``truth_hidden_heat_W`` (their sum) added; the truth metadata gains
    ``truth_structure: "rich"`` and ``rich_truth`` (every coefficient).
    """
    if day.flowbench is not None:
        return day
    truth = day.truth.copy()
    meta = dict(day.truth_meta)
    params = meta["model"]["parameters"]
    effects = set(meta["model"]["effects"])
    p = {k: float(params[k]) for k in ("C_i", "C_m", "C_w", "UA_im", "UA_iw", "UA_ew", "eps_m", "eps_w",
                                        "alpha_w", "alpha_m", "tau_g", "A_mass_m2", "A_shell_m2")
         if k in params}
    if "solar_shell" not in effects:
        p["alpha_w"] = 0.0
    if "solar_glass" not in effects:
        p["alpha_m"] = 0.0
        # the glazing's own absorption is solar heat too: without it a day with the solar
        # effects off would still warm the cabin in sun, a load the base model cannot have
        structure = replace(structure, glass_solar_absorptance=0.0)
    inp = rich_inputs_from_truth(truth, meta, structure, blower)
    init = meta["initial"]
    res = simulate_rich_cabin(inp, p, {"cabin_air_temp_degC": init.get("cabin_air_temp_degC", inp.ambient_degC[0]),
                                       "interior_mass_temp_degC": init.get("interior_mass_temp_degC", inp.ambient_degC[0]),
                                       "walls_temp_degC": init.get("walls_temp_degC", inp.ambient_degC[0])},
                              structure)
    pos = res.positions
    for c in pos.columns:
        truth[c] = pos[c].to_numpy()
    if "can_cabin_air_temp_degC" in truth:
        can = can_side_quantities(pos, truth_options=meta.get("truth_options") or {})
        truth["can_cabin_air_temp_degC"] = can["can_cabin_air_temp_degC"].to_numpy()
    if "supply_air_temp_degC" in truth:
        truth["supply_air_temp_degC"] = np.where(res.supply_mass_flow_kg_s > 0, res.delivered_supply_degC,
                                                 pos["cabin_ip_temp_degC"].to_numpy())
    if "vent_mode" in truth:
        truth["vent_mode"] = inp.vent_mode
    truth["truth_supply_delivered_kg_s"] = res.supply_mass_flow_kg_s
    truth["truth_supply_delivered_degC"] = res.delivered_supply_degC
    truth["truth_cabin_air_temp_degC"] = res.air_mean_degC
    truth["truth_interior_mass_temp_degC"] = res.temps["interior_mass"]
    truth["truth_walls_temp_degC"] = res.temps["shell_inner"]
    for z in ZONES:
        truth[f"truth_zone_{z}_temp_degC"] = res.temps[z]
    for k, v in res.hidden_W.items():
        truth[f"truth_hidden_{k}"] = v
    truth["truth_hidden_heat_W"] = sum(res.hidden_W.values())
    pos_cols = list(pos.columns)
    meta["truth_structure"] = "rich"
    meta["rich_truth"] = {
        "structure": structure.to_dict(),
        "equations": "thermid.testbench.rich_truth (module docstring)",
        "nodes": list(NODES),
        "capacities_J_K": {nd: float(c) for nd, c in zip(NODES, res.capacities, strict=True)},
        "hidden_heat_rms_W": {k: float(np.sqrt(np.mean(v ** 2))) for k, v in res.hidden_W.items()},
        "energy_balance_rel_error": energy_balance_error(res),
    }
    meta["cabin_mean_minus_model_degC"] = float(np.mean(truth[pos_cols].mean(axis=1)
                                                        - truth["truth_cabin_air_temp_degC"]))
    meta["series_60s"] = summarise_series(truth, [
        "truth_cabin_air_temp_degC", "truth_interior_mass_temp_degC", "truth_walls_temp_degC",
        "truth_coolant_temp_degC", *[f"truth_zone_{z}_temp_degC" for z in ZONES],
        "truth_hidden_heat_W", *pos_cols])
    return type(day)(day.manifest, truth, meta, day.flowbench)


def lumped_air_residual_W(truth: pd.DataFrame, truth_meta: Mapping[str, Any]) -> np.ndarray:
    """Heat flow the three-node model's air node misses on a rich day [W].

    With the lumped states taken from the rich truth (air: the capacity-weighted zone
    mean T_a; interior mass T_m; walls: the inner shell layer T_w),

    .. math::

        q = C_i \\frac{dT_a}{dt} - \\dot m c_p (T_{del} - T_a) - UA_{im}(T_m - T_a)
            - UA_{iw}(T_w - T_a) - Q_{int}

    (Eq. (3.1) with the truth parameters): the hidden effects plus what the zones, the
    glass, the bridge and the supply distribution add beyond a well-mixed node.
    Central differences; the first and last sample one-sided.

    Parameters
    ----------
    truth : the 1 Hz truth table of :func:`rich_day`
    truth_meta : its truth metadata
    """
    if truth_meta.get("truth_structure") != "rich":
        raise ConfigError("lumped_air_residual_W needs a rich-truth day (truth_meta['truth_structure'] == 'rich')")
    p = truth_meta["model"]["parameters"]
    ta = truth["truth_cabin_air_temp_degC"].to_numpy(float)
    tm = truth["truth_interior_mass_temp_degC"].to_numpy(float)
    tw = truth["truth_walls_temp_degC"].to_numpy(float)
    mdot = truth["truth_supply_delivered_kg_s"].to_numpy(float)
    tdel = truth["truth_supply_delivered_degC"].to_numpy(float)
    dt = float(np.median(np.diff(truth["time_s"].to_numpy(float))))
    return (float(p["C_i"]) * np.gradient(ta, dt) - mdot * CP_AIR_J_KG_K * (tdel - ta)
            - float(p["UA_im"]) * (tm - ta) - float(p["UA_iw"]) * (tw - ta)
            - truth["truth_internal_heat_W"].to_numpy(float))
