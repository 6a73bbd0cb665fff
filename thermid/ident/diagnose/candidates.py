"""The library of candidate effects: the physics a diagnosis may say is missing.

Each :class:`Candidate` is typed: the node family it belongs to (cabin, coolant,
catalyst), the driving signals, the form of the heat flow, the unit and expected sign of
the parameter that is added, and the simulator effect (:mod:`thermid.sim.effects`) it
maps to. Adding a candidate to a model = switching that effect on with its parameter
free.

Cabin: solar through glass (Eq. 3.10), solar on the shell (Eq. 3.9), speed-dependent
exterior convection, infiltration proportional to speed times the temperature
difference, occupants (Eq. 3.8), auxiliary load (§3.2.5), thermocouple/sensor lag, and
heater-core fouling. Coolant: blower-dependent loss, an extra speed-proportional loss,
a shared heater-loop gain (§3.3-3.4). Catalyst: speed-squared cool-down (Eq. 3.21) and a
loss while the engine runs.

Heater-core fouling. In prescribed mode the supply-air temperature is an input; the
model's supply temperature comes from the coolant-based heater-core prediction (nominal
``UA_core``). A fouled core (lower ``UA_core``) delivers only a fraction of the predicted
core heat. The candidate :data:`heater_core_fouling` is therefore a cabin-air heat flow
``-f_foul * Q_core_nom`` with ``Q_core_nom = m_dot c_p (T_sup,nom - T_in)`` [W] supplied
as the input column ``core_heat_nominal_W``: the lost fraction ``f_foul`` [-] of the
nominal core heat. It is exact when the effectiveness ratio is constant.

A user's effect (``load_effect_file``) becomes a candidate with
:func:`candidate_from_effect`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from thermid.errors import EffectError
from thermid.sim.effects import Effect, get_effect, register_effect, registered_effects
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.sim.parameters import Parameter

FAMILIES: dict[str, tuple[str, ...]] = {
    "cabin": ("cabin_air", "interior_mass", "walls"),
    "coolant": ("coolant",),
    "catalyst": ("catalyst",),
    "battery": ("battery",),
}
"""Node family -> the nodes it holds."""


def family_of_node(node: str) -> str:
    """Family (``"cabin"``, ``"coolant"``, ...) of a node name."""
    for fam, nodes in FAMILIES.items():
        if node in nodes:
            return fam
    raise EffectError(f"node {node!r} belongs to no family {sorted(FAMILIES)}")


@dataclass(frozen=True)
class Candidate:
    """One candidate effect.

    Attributes
    ----------
    name : candidate key (equals the simulator effect name)
    effect : simulator effect switched on when the candidate is added
    family : ``"cabin"``, ``"coolant"`` or ``"catalyst"``
    node : node the heat flow enters
    signals : driving input channels
    form : heat flow in words, e.g. ``"alpha_m tau_g G_glass"``
    parameter : the parameter tested and added (free)
    unit : unit of ``parameter``
    expected_sign : expected sign of ``parameter`` (the effect's sign is built into the
        form; +1 means a positive parameter is physical)
    kind : ``"heat"`` or ``"sensor"``
    description : one line of physics
    """

    name: str
    effect: str
    family: str
    node: str
    signals: tuple[str, ...]
    form: str
    parameter: str
    unit: str
    expected_sign: int = 1
    kind: str = "heat"
    description: str = ""

    @property
    def effect_object(self) -> Effect:
        return get_effect(self.effect)

    def nominal(self) -> float:
        """Default (textbook) value of the parameter [unit]."""
        for p in self.effect_object.parameters:
            if p.name == self.parameter:
                return float(p.value)
        raise EffectError(f"candidate {self.name}: effect {self.effect} has no {self.parameter}")

    def parameter_object(self) -> Parameter:
        return next(p for p in self.effect_object.parameters if p.name == self.parameter)

    def heat_flow(self, params: Mapping[str, np.ndarray], temps: Mapping[str, np.ndarray],
                  inputs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The candidate's heat flow into its node [W] (time on the batch axis)."""
        if self.kind != "heat":
            raise EffectError(f"candidate {self.name} is a {self.kind} effect, not a heat flow")
        out = self.effect_object.evaluate(params, temps, inputs)
        return np.asarray(out.get(self.node, 0.0), dtype=float)

    def describe(self) -> dict:
        return {"name": self.name, "effect": self.effect, "family": self.family,
                "node": self.node, "signals": list(self.signals), "form": self.form,
                "parameter": self.parameter, "unit": self.unit,
                "expected_sign": self.expected_sign, "kind": self.kind,
                "description": self.description}


# --------------------------------------------------------------------------- numpy effects
def _heater_core_fouling(p, x, u):
    return {"cabin_air": -p["f_foul"] * u["core_heat_nominal_W"]}


def _coolant_loss_speed_extra(p, x, u):
    return {"coolant": p["k_cool_v_W_s_m_K"] * u["vehicle_speed_m_s"]
            * (u["ambient_temp_degC"] - x["coolant"])}


def _heater_loop_share(p, x, u):
    return {"coolant": p["k_heater_share"] * u["heater_power_W"]}


def _catalyst_loss_engine_on(p, x, u):
    return {"catalyst": p["hA_cat_on_W_K"] * u["engine_on"] * (u["ambient_temp_degC"] - x["catalyst"])}


def _infiltration_check(p, x, u):  # pragma: no cover - documents the built-in form
    return {"cabin_air": p["k_inf_kg_m"] * u["vehicle_speed_m_s"] * CP_AIR_J_KG_K
            * (u["ambient_temp_degC"] - x["cabin_air"])}


DIAGNOSIS_EFFECTS: tuple[Effect, ...] = (
    Effect("heater_core_fouling", "fouled heater core delivers a fraction less of the nominal core heat",
           "cabin_air", ("core_heat_nominal_W",),
           (Parameter("f_foul", 0.2, "-", 0.0, 0.95, description="lost fraction of nominal core heat"),),
           _heater_core_fouling, -1, "-f_foul m_dot c_p (T_sup,nom - T_in)", "Eq. (3.16) (fouling)"),
    Effect("coolant_loss_speed_extra", "extra coolant loss proportional to vehicle speed (ram air)",
           "coolant", ("vehicle_speed_m_s", "ambient_temp_degC"),
           (Parameter("k_cool_v_W_s_m_K", 1.0, "W s/(m K)", 0.0, 50.0,
                      description="coolant hA per unit speed"),),
           _coolant_loss_speed_extra, -1, "k_v v (T_e - T_c)", "Eq. (3.13) (extension)"),
    Effect("heater_loop_share", "part of the electric heater power reaches the engine coolant",
           "coolant", ("heater_power_W",),
           (Parameter("k_heater_share", 0.2, "-", 0.0, 1.0, description="heater power fraction to coolant"),),
           _heater_loop_share, 1, "k_share P_heater", "§3.4 (extension)"),
    Effect("catalyst_loss_engine_on", "catalyst heat loss to ambient while the engine runs",
           "catalyst", ("engine_on", "ambient_temp_degC"),
           (Parameter("hA_cat_on_W_K", 2.0, "W/K", 0.0, 100.0, description="catalyst hA, engine on"),),
           _catalyst_loss_engine_on, -1, "hA_on on (T_e - T_cat)", "Eq. (3.21) (extension)"),
)

for _e in DIAGNOSIS_EFFECTS:
    if _e.name not in registered_effects():
        register_effect(_e)


def _c(name, family, node, signals, form, parameter, unit, desc, kind="heat"):
    return Candidate(name, name, family, node, tuple(signals), form, parameter, unit, 1, kind, desc)


CANDIDATES: dict[str, Candidate] = {c.name: c for c in (
    _c("solar_glass", "cabin", "interior_mass", ["solar_glass_W"], "alpha_m tau_g G_glass",
       "alpha_m", "-", "solar irradiance through the glazing heats the interior mass (Eq. 3.10)"),
    _c("solar_shell", "cabin", "walls", ["solar_wall_W"], "alpha_w G_shell",
       "alpha_w", "-", "solar irradiance absorbed by the opaque shell (Eq. 3.9)"),
    _c("ext_convection_speed", "cabin", "walls", ["vehicle_speed_m_s", "ambient_temp_degC"],
       "h_v A_w v (T_e - T_w)", "h_v_W_s_m3_K", "W s/(m3 K)",
       "exterior convection rising with vehicle speed"),
    _c("infiltration", "cabin", "cabin_air", ["vehicle_speed_m_s", "ambient_temp_degC"],
       "k_inf v c_p (T_e - T_i)", "k_inf_kg_m", "kg/m",
       "air leakage proportional to speed times the inside-outside difference"),
    _c("occupants", "cabin", "cabin_air", ["occupants"], "n q_occ", "q_occupant_W", "W",
       "sensible + latent heat of the occupants (Eq. 3.8)"),
    _c("auxiliary", "cabin", "cabin_air", ["vehicle_on"], "Q_aux on", "Q_aux_W", "W",
       "electrical auxiliaries in the cabin (§3.2.5)"),
    _c("sensor_lag", "cabin", "cabin_air", [], "tau dT_s/dt = T_i - T_s", "tau_sensor_s", "s",
       "first-order lag of the cabin thermocouple", kind="sensor"),
    _c("heater_core_fouling", "cabin", "cabin_air", ["core_heat_nominal_W"],
       "-f_foul Q_core,nom", "f_foul", "-", "fouled heater core: supply air cooler than predicted"),
    _c("coolant_loss_blower", "coolant", "coolant", ["blower_flow_m3_s", "ambient_temp_degC"],
       "k_b V_blower (T_e - T_c)", "k_blower_W_K_s_m3", "W s/(K m3)",
       "coolant heat loss rising with blower air flow (Eq. 3.13 lookup over blower)"),
    _c("coolant_loss_speed_extra", "coolant", "coolant", ["vehicle_speed_m_s", "ambient_temp_degC"],
       "k_v v (T_e - T_c)", "k_cool_v_W_s_m_K", "W s/(m K)", "extra speed-proportional coolant loss"),
    _c("heater_loop_share", "coolant", "coolant", ["heater_power_W"], "k_share P_heater",
       "k_heater_share", "-", "electric heater power shared with the engine coolant (§3.4)"),
    _c("catalyst_cooldown_speed_sq", "catalyst", "catalyst",
       ["vehicle_speed_m_s", "ambient_temp_degC"], "k_v2 v^2 (T_e - T_cat), engine off",
       "hA_cat_v2", "W s2/(K m2)", "catalyst cool-down in speed squared (ram air, Eq. 3.21)"),
    _c("catalyst_loss_engine_on", "catalyst", "catalyst", ["engine_on", "ambient_temp_degC"],
       "hA_on on (T_e - T_cat)", "hA_cat_on_W_K", "W/K", "catalyst loss while the engine runs"),
)}
"""Built-in candidate library, by name."""


def candidate_from_effect(effect: Effect | str, parameter: str | None = None) -> Candidate:
    """A candidate for any registered effect (e.g. from a user's file).

    Parameters
    ----------
    effect : the effect or its registry name
    parameter : the parameter to test and add; default: the first one with ``vary=True``
    """
    eff = get_effect(effect) if isinstance(effect, str) else effect
    if eff.name in CANDIDATES and parameter is None:
        return CANDIDATES[eff.name]
    free = [p for p in eff.parameters if p.vary] or list(eff.parameters)
    if not free:
        raise EffectError(f"effect {eff.name} has no parameter to add; a candidate needs one")
    par = parameter or free[0].name
    if par not in eff.parameter_names:
        raise EffectError(f"effect {eff.name} has no parameter {par!r}; has {eff.parameter_names}")
    unit = next(p.unit for p in eff.parameters if p.name == par)
    return Candidate(eff.name, eff.name, family_of_node(eff.node), eff.node, tuple(eff.inputs),
                     eff.form, par, unit, 1, eff.kind, eff.description)


# ``signals`` are the driving channels; a gate such as ``engine_on`` in the engine-off
# cool-down (zero on every cool-down segment) is not one, or the candidate would be
# dropped as "not excited" on exactly the days it is tested on.


def candidates_for(model, families: Iterable[str], available: Iterable[str],
                   library: Mapping[str, Candidate] | None = None) -> list[Candidate]:
    """Candidates of ``families`` not yet in ``model`` whose signals are all ``available``
    and not constant zero is checked by the caller.

    Parameters
    ----------
    model : the current :class:`~thermid.sim.model.VehicleModel`
    families : node families the measured outputs observe
    available : input channel names present in the day tables
    library : candidates to choose from (default :data:`CANDIDATES`)
    """
    fams = set(families)
    av = set(available)
    lib = CANDIDATES if library is None else library
    return [c for c in lib.values()
            if c.family in fams and c.effect not in model.effects and set(c.signals) <= av]
