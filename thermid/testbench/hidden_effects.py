"""Hidden effects: physics the testbench truth can carry beyond the base fitted model.

"Hidden" is relative to a base model structure, :data:`BASE_FIT_EFFECTS`, one tuple of
:mod:`thermid.sim` effects per node family. The base cabin family is the thesis's cabin
model (§3.2) *without* the solar loads (Eq. (3.9), (3.10)) and without the occupant
load (Eq. (3.8)); the base powertrain family is the thesis's coolant, catalyst and
battery model (§3.3-§3.7). A fit built on the base structure should miss exactly the
hidden effects switched on in a day's truth, which is what the diagnosis tests look for.

Every hidden effect is applied in one (or more) of three ways:

``sim``
    switch on :mod:`thermid.sim` effects (``sim_effects``) in the truth model, with
    parameter values (``parameters``) where the default is not the truth;
``parameter``
    scale truth-model parameters (``parameter_scale``), e.g. a fouled heater core;
``sensor``
    change the measurement: :class:`~thermid.testbench.sensors.SensorConfig` fields
    (``sensor``) and truth-side sensor options (``truth_options``, read by
    :func:`thermid.testbench.truth.can_side_quantities`);
``rich``
    set coefficients (``rich``) of the rich cabin truth
    (:class:`~thermid.testbench.rich_truth.TruthStructure`): effects outside the
    diagnosis's candidate library, each driven by a different kind of logged signal.
    A day with one of them is simulated with ``truth="rich"``
    (:func:`thermid.testbench.fleet.make_day`).

Registry
--------
=======================  =========  ==========================================================
name                     kind       what changes (measured signal: expected sign)
=======================  =========  ==========================================================
``solar_glass``          sim        cabin temperatures in sun: + (several K at noon, soak)
``solar_shell``          sim        cabin temperatures in sun: + (about 1 K, via the shell)
``infiltration``         sim        cabin temperatures at speed in the cold: -
``ext_convection_speed`` sim        cabin temperatures at speed in the cold: - (small)
``occupants``            sim        cabin temperatures: + (about 105 W per occupant)
``thermocouple_lag``     sensor     EasyLog and CAN cabin readings: delayed (tau 120 s)
``heater_core_fouling``  parameter  supply air temperature: - ; heater-core UA -40 %
``coolant_loss_blower``  sim        coolant temperature at high blower: - (cools faster)
``miscalibrated_sensor`` sensor     instrument-panel EasyLog: +1.5 K offset, gain 1.03
``powertrain_heat``      rich       cabin temperatures, coolant warm: + (firewall, 20 W/K)
``defrost_grid``         rich       cabin temperatures while ``vent_mode`` = defrost: + (400 W)
``ram_air_leak``         rich       cabin temperatures above 22 m/s in the cold: - (k v^2 dT)
=======================  =========  ==========================================================
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from thermid.errors import ConfigError
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT, POWERTRAIN_EFFECTS_DEFAULT
from thermid.testbench.sensors import SensorConfig

__all__ = [
    "BASE_FIT_EFFECTS",
    "BASE_EFFECTS",
    "HIDDEN_EFFECTS",
    "HIDDEN_KINDS",
    "HiddenEffect",
    "AppliedHiddenEffects",
    "apply_hidden_effects",
    "get_hidden_effect",
]

_NOT_IN_BASE_CABIN = ("solar_shell", "solar_glass", "occupants")

BASE_FIT_EFFECTS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "cabin": tuple(e for e in CABIN_EFFECTS_DEFAULT if e not in _NOT_IN_BASE_CABIN),
    "powertrain": tuple(POWERTRAIN_EFFECTS_DEFAULT),
})
"""Base model structure per node family; the hidden effects are relative to it.

``cabin``: supply air, the three convection paths, the two radiation paths, auxiliaries
and the test heater (§3.2 without Eq. (3.8)-(3.10)). ``powertrain``: fuel heat, speed
lookup coolant loss, heater-core draw, shared heater loop, catalyst cool-down, battery
heater/ambient/Joule (§3.3-§3.7)."""

BASE_EFFECTS: tuple[str, ...] = BASE_FIT_EFFECTS["cabin"] + BASE_FIT_EFFECTS["powertrain"]
"""All base effects, the truth model's structure when no hidden effect is on."""

HIDDEN_KINDS = ("sim", "parameter", "sensor", "rich")


@dataclass(frozen=True)
class HiddenEffect:
    """One documented effect the truth can carry beyond :data:`BASE_FIT_EFFECTS`.

    Attributes
    ----------
    name : registry name
    description : one line of physics
    kinds : how it is applied, a subset of :data:`HIDDEN_KINDS`
    family : node family it belongs to (``"cabin"``, ``"powertrain"``, ``"sensor"``)
    sim_effects : :mod:`thermid.sim` effects switched on in the truth model
    parameters : truth values of model parameters {name: value [parameter unit]}
    parameter_scale : multipliers of truth-model parameters {name: factor [-]}
    sensor : :class:`SensorConfig` field overrides
    truth_options : truth-side sensor options (see
        :func:`thermid.testbench.truth.can_side_quantities`)
    signals : measured canonical channel -> expected change (``"+"``, ``"-"``,
        ``"lag"``, ``"offset"``) and the condition under which it shows
    reference : thesis section / equation
    rich : :class:`~thermid.testbench.rich_truth.TruthStructure` field -> value [field unit]
    driver : the logged channel that drives a ``rich`` effect (what a diagnosis should name)
    """

    name: str
    description: str
    kinds: tuple[str, ...]
    family: str
    sim_effects: tuple[str, ...] = ()
    parameters: Mapping[str, float] = field(default_factory=dict)
    parameter_scale: Mapping[str, float] = field(default_factory=dict)
    sensor: Mapping[str, Any] = field(default_factory=dict)
    truth_options: Mapping[str, float] = field(default_factory=dict)
    signals: Mapping[str, str] = field(default_factory=dict)
    reference: str = ""
    rich: Mapping[str, float] = field(default_factory=dict)
    driver: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (for truth files and reports)."""
        return {
            "name": self.name, "description": self.description, "kinds": list(self.kinds),
            "family": self.family, "sim_effects": list(self.sim_effects),
            "parameters": dict(self.parameters), "parameter_scale": dict(self.parameter_scale),
            "sensor": {k: ({c: list(v) for c, v in val.items()} if isinstance(val, Mapping) else val)
                       for k, val in self.sensor.items()},
            "truth_options": dict(self.truth_options), "signals": dict(self.signals),
            "reference": self.reference, "rich": dict(self.rich), "driver": self.driver,
        }


_CABIN = ("cabin_ip_temp_degC, cabin_front_head_temp_degC, cabin_rear_head_temp_degC, "
          "cabin_footwell_temp_degC, cabin_rear_shelf_temp_degC, cabin_air_temp_degC, "
          "can_cabin_air_temp_degC")

_REGISTRY: tuple[HiddenEffect, ...] = (
    HiddenEffect(
        "solar_glass", "sun through the glazing absorbed by the interior mass",
        ("sim",), "cabin", sim_effects=("solar_glass",),
        signals={_CABIN: "+ in sun (several K at noon on the soak day)",
                 "cabin_rear_shelf_temp_degC": "+ most (sunlit shelf under the rear glass)"},
        reference="Eq. (3.10), §4.3 (Fig. 4.5)",
    ),
    HiddenEffect(
        "solar_shell", "sun absorbed by the opaque shell (roof, doors)",
        ("sim",), "cabin", sim_effects=("solar_shell",),
        signals={_CABIN: "+ in sun (about 1 K)"},
        reference="Eq. (3.9), §4.3",
    ),
    HiddenEffect(
        "infiltration", "speed-dependent air leakage exchanging cabin air with ambient",
        ("sim",), "cabin", sim_effects=("infiltration",), parameters={"k_inf_kg_m": 0.002},
        signals={_CABIN: "- at speed in the cold (0.04 kg/s of ambient air at 20 m/s)"},
        reference="§3.2.2 (extension)",
    ),
    HiddenEffect(
        "ext_convection_speed", "exterior film coefficient rising with vehicle speed",
        ("sim",), "cabin", sim_effects=("ext_convection_speed",), parameters={"h_v_W_s_m3_K": 0.8},
        signals={_CABIN: "- at speed in the cold (walls colder)"},
        reference="Eq. (3.5) (extension)",
    ),
    HiddenEffect(
        "occupants", "sensible + latent heat of the occupants, 105 W each (ASHRAE)",
        ("sim",), "cabin", sim_effects=("occupants",), parameters={"q_occupant_W": 105.0},
        signals={_CABIN: "+ with occupants on board (order 1-5 K without climate control)"},
        reference="Eq. (3.8)",
    ),
    HiddenEffect(
        "thermocouple_lag", "slow cabin probes: first-order lag of 120 s on the EasyLog and "
        "the CAN cabin estimate",
        ("sensor",), "sensor", sensor={"easylog_tau_s": 120.0},
        truth_options={"can_cabin_extra_tau_s": 120.0},
        signals={_CABIN: "lag (step responses delayed by ~100 s more)"},
        reference="Table 2.2, Fig. 4.3 sensors",
    ),
    HiddenEffect(
        "heater_core_fouling", "fouled heater core: UA of the coolant-air exchanger -40 %",
        ("parameter",), "powertrain", parameter_scale={"UA_core_W_K": 0.6},
        signals={"supply_air_temp_degC": "- while heating from coolant or heater loop",
                 _CABIN: "- (slower warm-up)"},
        reference="§3.6 (eps-NTU heater core)",
    ),
    HiddenEffect(
        "coolant_loss_blower", "coolant heat loss rising with the blower air flow",
        ("sim",), "powertrain", sim_effects=("coolant_loss_blower",),
        parameters={"k_blower_W_K_s_m3": 150.0},
        signals={"coolant_temp_degC": "- faster cool-down at high blower, engine off"},
        reference="Eq. (3.13), §4.4",
    ),
    HiddenEffect(
        "miscalibrated_sensor", "instrument-panel EasyLog reads 1.03 T + 1.5 K",
        ("sensor",), "sensor", sensor={"miscalibration": {"cabin_ip_temp_degC": (1.5, 1.03)}},
        signals={"cabin_ip_temp_degC": "offset +1.5 K + 3 % of the reading in degC",
                 "cabin_air_temp_degC": "+ (one fifth of the IP error)"},
        reference="Table 2.2 (accuracy +-0.2 K exceeded)",
    ),
    HiddenEffect(
        "powertrain_heat", "heat from the warm powertrain (firewall, heater hoses and the "
        "heater-core case in the dash) into the front footwell zone, 20 W/K x (T_coolant - T_air) "
        "while the coolant is warmer (rich truth)",
        ("rich",), "cabin", rich={"powertrain_W_K": 20.0}, driver="coolant_temp_degC",
        signals={_CABIN: "+ once the engine has warmed the coolant"},
        reference="outside the library (firewall bridge)",
    ),
    HiddenEffect(
        "defrost_grid", "rear-window defrost grid, 400 W, on with the defrost vent mode "
        "(logged vent_mode = 1 over 35 % of the day; 60 % into the rear air, 40 % into the glass)",
        ("rich",), "cabin", rich={"defrost_grid_W": 400.0}, driver="vent_mode",
        signals={_CABIN: "+ while vent_mode = defrost", "vent_mode": "1 during 20-40 % and 60-75 % of the day"},
        reference="outside the library (bus state flag)",
    ),
    HiddenEffect(
        "ram_air_leak", "ram-air leak at the firewall seal, a flap the dynamic pressure opens "
        "above 22 m/s (80 km/h): 0.04 W s^2 m^-2 K^-1 x v^2 (T_amb - T_air) while open "
        "(rich truth; the library's infiltration, k v (T_amb - T_air) at every speed, explains "
        "about 57 % of its heat flow on a cold MTUDC day)",
        ("rich",), "cabin", rich={"ram_air_W": 0.04, "ram_air_threshold_m_s": 22.0, "ram_air_power": 2.0},
        driver="vehicle_speed_m_s",
        signals={_CABIN: "- above 22 m/s in the cold (the MTUDC's 65 mph highway part)"},
        reference="outside the library (dynamic-pressure speed form v^2 with an opening speed)",
    ),
)

HIDDEN_EFFECTS: Mapping[str, HiddenEffect] = MappingProxyType({h.name: h for h in _REGISTRY})
"""Registry of hidden effects by name (see the module table)."""


def get_hidden_effect(name: str) -> HiddenEffect:
    """The registered hidden effect ``name``; raises :class:`ConfigError` naming the known ones."""
    try:
        return HIDDEN_EFFECTS[name]
    except KeyError:
        raise ConfigError(f"unknown hidden effect {name!r}; known: {sorted(HIDDEN_EFFECTS)}") from None


@dataclass(frozen=True)
class AppliedHiddenEffects:
    """What a set of hidden effects does to the truth model and the measurement.

    Attributes
    ----------
    names : hidden effects on, in the order given
    sim_effects : effects of the truth model (base + hidden, no duplicates)
    parameters : truth parameter values to set [parameter units]
    parameter_scale : multipliers applied to the vehicle's parameter values [-]
    sensor_config : measurement settings for the day writer
    truth_options : truth-side sensor options
    rich : rich-truth coefficients (empty when no ``rich`` effect is on)
    """

    names: tuple[str, ...]
    sim_effects: tuple[str, ...]
    parameters: Mapping[str, float]
    parameter_scale: Mapping[str, float]
    sensor_config: SensorConfig
    truth_options: Mapping[str, float]
    rich: Mapping[str, float] = field(default_factory=dict)


def apply_hidden_effects(
    names: Iterable[str], sensor_config: SensorConfig | None = None,
    base_effects: Iterable[str] = BASE_EFFECTS,
) -> AppliedHiddenEffects:
    """Combine hidden effects into truth-model and sensor settings.

    Parameters
    ----------
    names : hidden effect names (:data:`HIDDEN_EFFECTS`); order does not matter
    sensor_config : measurement settings to start from (default :class:`SensorConfig`)
    base_effects : base structure of the truth model (default :data:`BASE_EFFECTS`)

    Returns
    -------
    AppliedHiddenEffects
    """
    names = tuple(dict.fromkeys(names))
    effs = list(base_effects)
    params: dict[str, float] = {}
    scale: dict[str, float] = {}
    opts: dict[str, float] = {}
    rich: dict[str, float] = {}
    cfg = sensor_config or SensorConfig()
    for n in names:
        h = get_hidden_effect(n)
        rich.update(h.rich)
        effs += [e for e in h.sim_effects if e not in effs]
        params.update(h.parameters)
        for p, f in h.parameter_scale.items():
            scale[p] = scale.get(p, 1.0) * f
        opts.update(h.truth_options)
        upd: dict[str, Any] = {}
        for k, v in h.sensor.items():
            if isinstance(v, Mapping):
                upd[k] = {**getattr(cfg, k), **{c: tuple(x) for c, x in v.items()}}
            else:
                upd[k] = v
        cfg = replace(cfg, **upd)
    return AppliedHiddenEffects(names, tuple(effs), params, scale, cfg, opts, rich)
