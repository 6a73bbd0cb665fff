"""The truth vehicle: :mod:`thermid.sim` at truth settings plus what the model lumps.

The simulator has one well-mixed cabin air node T_i (§3.2). A real cabin is not
uniform; the thesis measured five positions (Fig. 4.3: instrument panel, front head,
rear head, footwell, rear shelf) and used the instrument panel as "the" cabin
temperature (§4.3). :func:`cabin_position_temperatures` puts physically motivated
deviations around T_i; :func:`can_side_quantities` makes the quantities the car itself
publishes on CAN (its bulk cabin estimate, the sun sensor, blower command, pack
voltage). :class:`FleetVehicle` gives the eight vehicles V01..V08 their own slightly
different parameters; :func:`truth_table` assembles the 1 Hz table the day writer turns
into raw files.

Units: temperatures [degC], powers and heat flows [W], irradiance [W m^-2], time [s].
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.sim.blower import BlowerCurve, default_blower_curve
from thermid.sim.geometry import CP_AIR_J_KG_K
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.model import INPUT_DEFAULTS, VehicleModel
from thermid.sim.solar import sky_temperature_degC
from thermid.testbench.sensors import first_order_lag
from thermid.testbench.writers.day import POSITION_COLUMNS

__all__ = [
    "FLEET_IDS",
    "FLEET_SPREAD",
    "POSITIONS",
    "POSITION_COLUMNS",
    "TRUTH_N_SUB",
    "CabinNonUniformity",
    "CanSideSettings",
    "FleetVehicle",
    "cabin_position_temperatures",
    "can_side_quantities",
    "truth_table",
    "simulate_truth",
    "BUS_PROFILES",
    "summarise_series",
    "check_finite",
]

FLEET_IDS: tuple[str, ...] = tuple(f"V{i:02d}" for i in range(1, 9))
"""The eight vehicles of the demo fleet."""

POSITIONS: tuple[str, ...] = tuple(POSITION_COLUMNS)
"""The five cabin sensor positions of Fig. 4.3, in manifest spelling."""

TRUTH_N_SUB = 2
"""Euler sub-steps per 1 s sample of the truth simulation (step 0.5 s)."""

INTERVAL_MEAN_CHANNELS: tuple[str, ...] = ("fuel_rate_kg_s",)
"""Truth outputs logged as their mean over the 1 s sample that they open, not as the
instantaneous value at its start: an engine controller's fuel-rate signal is the fuel
injected over its broadcast period. The truth engine starts and stops on its 0.5 s
sub-steps, so the instantaneous sample held over the second counts 0 or 0.5 s of fuel
too much at every stop, +0.15 % of the fuel energy on the -10 degC MTUDC, and that bias
went into the coolant fit's alpha and loss table (-0.4 % on noise-free data). The
sample's mean, held over its second as the fit holds every input, carries the truth's
fuel energy exactly. Power and state channels stay instantaneous samples, as their
CAN signals are."""

FLEET_SPREAD: Mapping[str, float] = MappingProxyType({
    "C_i": 0.05, "C_m": 0.05, "C_w": 0.05, "C_cool": 0.05, "C_hl": 0.05, "C_cat": 0.05,
    "C_batt": 0.05, "UA_im": 0.05, "UA_iw": 0.05, "UA_ew": 0.05, "alpha_fuel": 0.03,
    "blower": 0.03,
})
"""Half-width of the uniform relative spread of each vehicle parameter [-]:
+-5 % on the seven node capacities and the three cabin conductances, +-3 % on the fuel
heat fraction alpha (Eq. (3.13)) and +-3 % on the whole blower curve (``"blower"``)."""


def _rng(seed: int, *names: str) -> np.random.Generator:
    key = zlib.crc32("/".join(names).encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))


@dataclass(frozen=True)
class FleetVehicle:
    """One vehicle of the fleet: the nominal Volt Gen II with its own small deviations.

    The factors are drawn from a generator seeded by ``fleet_seed`` and the vehicle id
    only (never the day seed), so a vehicle keeps its parameters across all its days.
    Each factor is uniform in ``1 +- FLEET_SPREAD[name]``.

    Parameters
    ----------
    vehicle_id : ``"V01"`` .. ``"V08"`` (any id is accepted; it seeds the draw)
    fleet_seed : seed of the whole fleet [-]
    """

    vehicle_id: str = "V01"
    fleet_seed: int = 0

    def factors(self) -> dict[str, float]:
        """Relative factor per varied parameter (and ``"blower"``) [-]."""
        rng = _rng(self.fleet_seed, "fleet", self.vehicle_id)
        return {k: float(1.0 + s * rng.uniform(-1.0, 1.0)) for k, s in FLEET_SPREAD.items()}

    def parameters(self) -> dict[str, float]:
        """This vehicle's values of the varied parameters [their units]."""
        return {k: ALL_PARAMETERS[k].value * f for k, f in self.factors().items() if k != "blower"}

    def blower_curve(self) -> BlowerCurve:
        """The default blower curve scaled by this vehicle's blower factor [m^3 s^-1]."""
        base = default_blower_curve()
        f = self.factors()["blower"]
        flows = {k: tuple(round(v * f, 7) for v in vals) for k, vals in base.flows_m3_s.items()}
        return BlowerCurve(base.fan_settings, flows, f"fleet {self.vehicle_id}")

    def model(
        self,
        effects: Sequence[str],
        *,
        control: str = "integrated",
        parameters: Mapping[str, float] | None = None,
        parameter_scale: Mapping[str, float] | None = None,
    ) -> VehicleModel:
        """The truth :class:`VehicleModel` of this vehicle.

        Parameters
        ----------
        effects : effects switched on
        control : ``"integrated"`` or ``"prescribed"``
        parameters : truth values that replace the vehicle's (e.g. from hidden effects)
        parameter_scale : multipliers applied last, {name: factor [-]}
        """
        model = VehicleModel(effects=tuple(effects), control=control, blower=self.blower_curve())
        values = {**self.parameters(), **dict(parameters or {})}
        for k, f in dict(parameter_scale or {}).items():
            base = values.get(k, model.parameters[k].value)
            values[k] = base * f
        return model.with_parameters(**values)


@dataclass(frozen=True)
class CabinNonUniformity:
    """Coefficients of the cabin temperature distribution around the mean T_i.

    Attributes
    ----------
    k_strat_K_kW : head-to-footwell stratification per kW of supply heat |Q_sup|
        with face vents [K kW^-1]; warm air rises, cold supply air sinks
    defrost_strat_factor : stratification factor with defrost vents [-]
    k_wall_strat : natural stratification from the air-to-shell difference [-]
    k_jet_head : fraction of (T_sup - T_i) seen at the front head at full face flow [-]
    k_jet_ip : fraction of (T_sup - T_i) seen at the instrument panel at full flow [-]
    k_shelf_K_kW : rear-shelf rise per kW of sun absorbed through the glass [K kW^-1]
    k_shelf_mass : rear-shelf air following the interior mass surface, fraction of
        (T_m - T_i) [-]
    heights : per-position stratification weight (head +, footwell -) [-]
    tau_mix_s : time constant with which the pattern establishes [s]
    mean_residual : fraction of the raw mean deviation left in the five-sensor mean [-];
        keeps the mean of the five within ~0.1-0.3 K of T_i in steady state
    full_flow_m3_s : face flow at the highest fan setting used to normalise the jets
        [m^3 s^-1]
    """

    k_strat_K_kW: float = 0.8
    defrost_strat_factor: float = 0.5
    k_wall_strat: float = 0.05
    k_jet_head: float = 0.08
    k_jet_ip: float = 0.03
    k_shelf_K_kW: float = 2.5
    k_shelf_mass: float = 0.3
    heights: Mapping[str, float] = field(default_factory=lambda: {
        "instrument_panel": 0.0, "front_head": 0.45, "rear_head": 0.55, "footwell": -0.75,
        "rear_shelf": 0.2,
    })
    tau_mix_s: float = 60.0
    mean_residual: float = 0.1
    full_flow_m3_s: float = 0.11

    @classmethod
    def uniform(cls) -> CabinNonUniformity:
        """A well-mixed cabin: every position reads the model air node T_i exactly.

        All deviation coefficients are zero, so the truth cabin has the structure of the
        fitted three-node model (§3.2: one air temperature); for coverage checks of the
        cabin identification on testbench days.
        """
        return cls(k_strat_K_kW=0.0, defrost_strat_factor=0.0, k_wall_strat=0.0, k_jet_head=0.0,
                   k_jet_ip=0.0, k_shelf_K_kW=0.0, k_shelf_mass=0.0,
                   heights={p: 0.0 for p in POSITIONS}, mean_residual=0.0)


def cabin_position_temperatures(
    sim: pd.DataFrame,
    *,
    vent_mode: np.ndarray | float = 0.0,
    solar_absorbed_W: np.ndarray | float = 0.0,
    settings: CabinNonUniformity | None = None,
    dt_s: float = 1.0,
) -> pd.DataFrame:
    """Air temperature at the five sensor positions of Fig. 4.3.

    With Q_sup = m_dot c_p (T_sup - T_i) and the normalised flow phi = V / V_full, the
    raw deviation of position p is

    .. math::

        d_p = h_p\\,S + J_p + R_p, \\quad
        S = k_s f_{vent} |Q_{sup}| / 1000 + k_w (T_i - T_w), \\quad
        J = k_j \\phi (T_{sup} - T_i)

    with the jet term J at the front head (face vents; a third of it with defrost) and
    the instrument panel, and the rear-shelf term R = k_shelf G_abs / 1000 +
    k_m (T_m - T_i). The pattern lags by ``tau_mix_s``; finally all but
    ``mean_residual`` of the five-position mean is removed, so the mean of the five
    follows T_i (§4.3: the IP reading is "the" cabin temperature).

    Parameters
    ----------
    sim : simulator frame with ``cabin_air_temp_degC``, ``interior_mass_temp_degC``,
        ``walls_temp_degC`` [degC], ``supply_mass_flow_kg_s`` [kg s^-1],
        ``supply_air_temp_degC`` [degC], ``blower_flow_m3_s`` [m^3 s^-1]
    vent_mode : 0 face, 1 defrost [-] (scalar or per sample)
    solar_absorbed_W : sun absorbed by the interior mass, alpha_m tau_g G_glass [W]
        (0 when the ``solar_glass`` effect is off)
    settings : coefficients; default :class:`CabinNonUniformity`
    dt_s : sample period [s]

    Returns
    -------
    DataFrame with the five position columns of :data:`POSITION_COLUMNS` [degC].
    """
    c = settings or CabinNonUniformity()
    ti = sim["cabin_air_temp_degC"].to_numpy(float)
    tm = sim["interior_mass_temp_degC"].to_numpy(float)
    tw = sim["walls_temp_degC"].to_numpy(float)
    mdot = sim["supply_mass_flow_kg_s"].to_numpy(float)
    tsup = np.where(mdot > 0, sim["supply_air_temp_degC"].to_numpy(float), ti)
    phi = np.clip(sim["blower_flow_m3_s"].to_numpy(float) / c.full_flow_m3_s, 0.0, 1.5)
    vent = np.broadcast_to(np.asarray(vent_mode, float), ti.shape)
    defrost = vent > 0.5
    q_sup = mdot * CP_AIR_J_KG_K * (tsup - ti)
    strat = (np.where(defrost, c.defrost_strat_factor, 1.0) * c.k_strat_K_kW * np.abs(q_sup) / 1000.0
             + c.k_wall_strat * (ti - tw))
    jet = phi * (tsup - ti)
    sol = np.broadcast_to(np.asarray(solar_absorbed_W, float), ti.shape)
    raw = {p: c.heights[p] * strat for p in POSITIONS}
    raw["front_head"] = raw["front_head"] + c.k_jet_head * jet * np.where(defrost, 1.0 / 3.0, 1.0)
    raw["instrument_panel"] = raw["instrument_panel"] + c.k_jet_ip * jet
    raw["rear_shelf"] = raw["rear_shelf"] + c.k_shelf_K_kW * sol / 1000.0 + c.k_shelf_mass * (tm - ti)
    dev = np.stack([first_order_lag(raw[p], dt_s, c.tau_mix_s) for p in POSITIONS], axis=1)
    dev -= (1.0 - c.mean_residual) * dev.mean(axis=1, keepdims=True)
    return pd.DataFrame({POSITION_COLUMNS[p]: ti + dev[:, i] for i, p in enumerate(POSITIONS)},
                        index=sim.index)


@dataclass(frozen=True)
class CanSideSettings:
    """How the car's own modules turn the truth into CAN quantities.

    Attributes
    ----------
    cabin_estimate_tau_s : lag of the climate-control bulk cabin estimate
        ``EstBulkIntAirTmp`` behind the instrument-panel air [s] (aspirated sensor and
        module filtering); about the EasyLog probe time constant, so that
        cross-correlating the two (the pipeline's clock-offset estimate) is unbiased
    cabin_estimate_bias_K : bias of that estimate (aspirator motor self-heating) [K]
    solar_window_transmittance : windshield transmittance seen by the IP sun sensor [-]
    solar_elevation_scale_deg : the dash sun sensor's response to low sun, factor
        1 - exp(-elevation / scale) [deg]
    pack_ocv_V : open-circuit pack voltage at SOC 0 and the rise to SOC 1 [V]
    """

    cabin_estimate_tau_s: float = 20.0
    cabin_estimate_bias_K: float = 0.5
    solar_window_transmittance: float = 0.85
    solar_elevation_scale_deg: float = 8.0
    pack_ocv_V: tuple[float, float] = (310.0, 85.0)


def can_side_quantities(
    positions: pd.DataFrame,
    *,
    ghi_W_m2: np.ndarray | float = 0.0,
    sun_elevation_deg: np.ndarray | float = -90.0,
    soc_frac: np.ndarray | float | None = None,
    hv_battery_current_A: np.ndarray | float | None = None,
    pack_resistance_ohm: float = 0.09,
    settings: CanSideSettings | None = None,
    truth_options: Mapping[str, float] | None = None,
    dt_s: float = 1.0,
) -> pd.DataFrame:
    """Quantities the car computes and publishes on CAN.

    ``can_cabin_air_temp_degC`` (EstBulkIntAirTmp) = lag(T_IP, tau) + bias, with an
    extra lag ``truth_options["can_cabin_extra_tau_s"]`` when the ``thermocouple_lag``
    hidden effect is on; ``can_solar_W_m2`` (IPSnsrRwSolrInt) = tau_ws GHI (1 -
    exp(-el/scale)) for a sun above the horizon, clipped to the DBC range 0..765;
    ``hv_battery_voltage_V`` = OCV(SOC) - R I.

    Parameters
    ----------
    positions : output of :func:`cabin_position_temperatures` [degC]
    ghi_W_m2 : global horizontal irradiance [W m^-2]
    sun_elevation_deg : apparent solar elevation [deg]
    soc_frac : battery state of charge [-] (None: no voltage column)
    hv_battery_current_A : pack current, positive = discharge [A]
    pack_resistance_ohm : pack internal resistance [ohm]
    settings : module behaviour; default :class:`CanSideSettings`
    truth_options : hidden-effect sensor options
    dt_s : sample period [s]

    Returns
    -------
    DataFrame on the index of ``positions``.
    """
    s = settings or CanSideSettings()
    opts = dict(truth_options or {})
    ip = positions["cabin_ip_temp_degC"].to_numpy(float)
    est = first_order_lag(ip, dt_s, s.cabin_estimate_tau_s)
    extra = float(opts.get("can_cabin_extra_tau_s", 0.0))
    if extra > 0:
        est = first_order_lag(est, dt_s, extra)
    n = ip.size
    ghi = np.broadcast_to(np.asarray(ghi_W_m2, float), (n,))
    el = np.broadcast_to(np.asarray(sun_elevation_deg, float), (n,))
    resp = np.where(el > 0, -np.expm1(-np.maximum(el, 0.0) / s.solar_elevation_scale_deg), 0.0)
    out = {
        "can_cabin_air_temp_degC": est + s.cabin_estimate_bias_K,
        "can_solar_W_m2": np.clip(s.solar_window_transmittance * ghi * resp, 0.0, 765.0),
    }
    if soc_frac is not None:
        soc = np.broadcast_to(np.asarray(soc_frac, float), (n,))
        cur = np.broadcast_to(np.asarray(0.0 if hv_battery_current_A is None else hv_battery_current_A,
                                         float), (n,))
        out["hv_battery_voltage_V"] = s.pack_ocv_V[0] + s.pack_ocv_V[1] * soc - pack_resistance_ohm * cur
    return pd.DataFrame(out, index=positions.index)


BUS_PROFILES: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "drive": (
        "ambient_temp_degC", "can_cabin_air_temp_degC", "can_solar_W_m2", "blower_pct",
        "heater_power_W", "compressor_power_W", "coolant_temp_degC", "engine_speed_rpm",
        "vehicle_speed_m_s", "fuel_rate_kg_s", "hv_battery_voltage_V", "hv_battery_current_A",
        "hv_battery_temp_degC", "soc_frac", "catalyst_temp_degC", "heater_core_inlet_temp_degC",
        "supply_air_temp_degC", "vent_mode",
    ),
    "vehicle_off": ("ambient_temp_degC", "can_cabin_air_temp_degC", "can_solar_W_m2"),
    "none": (),
})
"""CAN channels written per bus profile. ``drive``: every canonical CAN channel.
``vehicle_off``: the vehicle is off but the project logger keeps the single-wire bus
awake; the body controller still publishes outside air, its bulk cabin estimate and
the sun sensor (1 s messages), powertrain and HVAC modules are silent. This keeps a
24 h soak day to ~260 000 frames. ``none``: no CAN log (flow bench)."""


def simulate_truth(
    model: VehicleModel,
    inputs: Mapping[str, np.ndarray],
    *,
    initial: Mapping[str, float],
    n_sub: int = TRUTH_N_SUB,
) -> tuple[pd.DataFrame, dict[str, float]]:
    """Simulate the truth vehicle on 1 Hz inputs and sample it as the loggers do.

    The simulation outputs every Euler sub-step (``1 / n_sub`` s, the inputs held over
    their second as in a 1 s, ``n_sub``-step run, which it equals at every whole second);
    states and powers are taken at the whole seconds, :data:`INTERVAL_MEAN_CHANNELS` as
    their mean over the second.

    Parameters
    ----------
    model : the truth model
    inputs : input channels, one row per second (arrays of one length, or scalars)
    initial : initial states by name
    n_sub : Euler sub-steps per second

    Returns
    -------
    (frame, summary): :meth:`SimResult.frame` at 1 Hz (``time_s`` 0, 1, ...) and the
    trip summaries (energies integrated over the sub-steps).
    """
    if n_sub < 1:
        raise ConfigError(f"n_sub must be >= 1, got {n_sub}")
    fine = {k: (np.repeat(np.asarray(v, float), n_sub, axis=0) if np.ndim(v) > 0 else v)
            for k, v in inputs.items()}
    res = model.simulate(fine, dt_s=1.0 / n_sub, n_sub=1, initial=dict(initial))
    full = res.frame()
    frame = full.iloc[::n_sub].reset_index(drop=True)
    frame["time_s"] = np.arange(len(frame), dtype=float)
    for c in INTERVAL_MEAN_CHANNELS:
        frame[c] = full[c].to_numpy(float).reshape(-1, n_sub).mean(axis=1)
    return frame, res.summary_dict()


def truth_table(
    sim: pd.DataFrame,
    inputs: pd.DataFrame,
    *,
    start_utc: pd.Timestamp,
    model: VehicleModel,
    bus_profile: str = "drive",
    vent_mode: np.ndarray | float = 0.0,
    weather: bool = True,
    sun_elevation_deg: np.ndarray | float = -90.0,
    fan_setting: np.ndarray | None = None,
    truth_options: Mapping[str, float] | None = None,
    nonuniformity: CabinNonUniformity | None = None,
    can_settings: CanSideSettings | None = None,
    extra: Mapping[str, np.ndarray] | None = None,
) -> pd.DataFrame:
    """Assemble the 1 Hz truth table of a day from a simulation.

    Columns: ``time_s``, ``time_utc``, the canonical CAN channels of ``bus_profile``
    (:data:`BUS_PROFILES`), the five cabin position temperatures, the weather columns
    ``ghi_W_m2``, ``weather_air_temp_degC``, ``albedo_frac`` (if ``weather``), and
    truth-only columns the writers ignore: ``truth_cabin_air_temp_degC`` (model T_i),
    ``truth_interior_mass_temp_degC``, ``truth_walls_temp_degC``,
    ``truth_coolant_temp_degC``, ``truth_solar_glass_W``, ``test_heater_power_W``, and the
    cabin drive that :mod:`thermid.testbench.rich_truth` re-simulates a richer cabin with:
    ``truth_supply_mass_flow_kg_s``, ``truth_supply_air_temp_degC`` (before the still-air
    substitution), ``truth_fan_setting``, ``truth_engine_on``, ``truth_sky_temp_degC``,
    ``truth_solar_wall_W`` and ``truth_internal_heat_W`` (occupants + auxiliaries + test
    heater into the air, as the truth model's effects give them).

    Parameters
    ----------
    sim : :meth:`SimResult.frame` of the truth model (one row per second)
    inputs : the input table that drove it (``ambient_temp_degC``, optional
        ``ghi_W_m2``, ``albedo``, ``solar_glass_W``, ``test_heater_power_W``)
    start_utc : UTC time of row 0
    model : the truth model (parameters for the solar absorption and pack resistance)
    bus_profile : key of :data:`BUS_PROFILES`
    vent_mode : 0 face, 1 defrost [-]
    weather : include weather-station columns
    sun_elevation_deg : apparent solar elevation per sample [deg]
    fan_setting : fan setting per sample (default the simulator's ``fan_setting``) [-]
    truth_options : hidden-effect sensor options (:func:`can_side_quantities`)
    nonuniformity, can_settings : truth-side coefficients
    extra : further columns to add as given

    Returns
    -------
    DataFrame, one row per second.
    """
    if bus_profile not in BUS_PROFILES:
        raise ConfigError(f"bus_profile {bus_profile!r} is not one of {sorted(BUS_PROFILES)}")
    n = len(sim)
    if len(inputs) != n:
        raise ConfigError(f"inputs have {len(inputs)} rows, simulation {n}")
    t = np.arange(n, dtype=float)
    glass = inputs["solar_glass_W"].to_numpy(float) if "solar_glass_W" in inputs else np.zeros(n)
    absorbed = glass * model.parameters["alpha_m"].value * model.parameters["tau_g"].value \
        if "solar_glass" in model.effects else np.zeros(n)
    simi = sim.reset_index(drop=True)
    pos = cabin_position_temperatures(simi, vent_mode=vent_mode, solar_absorbed_W=absorbed,
                                      settings=nonuniformity)
    ghi = inputs["ghi_W_m2"].to_numpy(float) if "ghi_W_m2" in inputs else np.zeros(n)
    can = can_side_quantities(
        pos, ghi_W_m2=ghi, sun_elevation_deg=sun_elevation_deg, soc_frac=simi["soc_frac"].to_numpy(),
        hv_battery_current_A=simi["hv_battery_current_A"].to_numpy(),
        pack_resistance_ohm=model.parameters["R_batt_ohm"].value, settings=can_settings,
        truth_options=truth_options,
    )
    fan = simi["fan_setting"].to_numpy(float) if fan_setting is None else np.asarray(fan_setting, float)
    amb = inputs["ambient_temp_degC"].to_numpy(float)
    avail: dict[str, np.ndarray] = {
        "ambient_temp_degC": amb,
        "blower_pct": np.clip(fan, 0.0, 8.0) * 12.5,
        "vent_mode": np.broadcast_to(np.asarray(vent_mode, float), (n,)).copy(),
        **{k: can[k].to_numpy() for k in can.columns},
    }
    for k in ("heater_power_W", "compressor_power_W", "coolant_temp_degC", "engine_speed_rpm",
              "fuel_rate_kg_s", "hv_battery_current_A", "hv_battery_temp_degC", "soc_frac",
              "catalyst_temp_degC", "heater_core_inlet_temp_degC", "supply_air_temp_degC"):
        avail[k] = simi[k].to_numpy(float)
    # with the blower off the vent thermocouple sits in still cabin air near the IP
    avail["supply_air_temp_degC"] = np.where(simi["supply_mass_flow_kg_s"].to_numpy(float) > 0,
                                             avail["supply_air_temp_degC"],
                                             pos["cabin_ip_temp_degC"].to_numpy())
    avail["vehicle_speed_m_s"] = inputs["vehicle_speed_m_s"].to_numpy(float) \
        if "vehicle_speed_m_s" in inputs else np.zeros(n)
    start = pd.Timestamp(start_utc)
    start = start.tz_localize("UTC") if start.tzinfo is None else start.tz_convert("UTC")
    cols: dict[str, Any] = {"time_s": t, "time_utc": start + pd.to_timedelta(t, unit="s")}
    for k in BUS_PROFILES[bus_profile]:
        cols[k] = avail[k]
    for k in pos.columns:
        cols[k] = pos[k].to_numpy()
    if weather:
        cols["ghi_W_m2"] = ghi
        cols["weather_air_temp_degC"] = amb
        cols["albedo_frac"] = (inputs["albedo"].to_numpy(float) if "albedo" in inputs
                               else np.full(n, 0.2))
    cols["truth_cabin_air_temp_degC"] = simi["cabin_air_temp_degC"].to_numpy()
    cols["truth_interior_mass_temp_degC"] = simi["interior_mass_temp_degC"].to_numpy()
    cols["truth_walls_temp_degC"] = simi["walls_temp_degC"].to_numpy()
    cols["truth_coolant_temp_degC"] = simi["coolant_temp_degC"].to_numpy()
    cols["truth_solar_glass_W"] = glass
    cols["test_heater_power_W"] = (inputs["test_heater_power_W"].to_numpy(float)
                                   if "test_heater_power_W" in inputs else np.zeros(n))
    cols["truth_supply_mass_flow_kg_s"] = simi["supply_mass_flow_kg_s"].to_numpy(float)
    cols["truth_supply_air_temp_degC"] = simi["supply_air_temp_degC"].to_numpy(float)
    cols["truth_fan_setting"] = fan
    cols["truth_engine_on"] = simi["engine_on"].to_numpy(float)
    cols["truth_sky_temp_degC"] = (inputs["sky_temp_degC"].to_numpy(float) if "sky_temp_degC" in inputs
                                   else sky_temperature_degC(amb))
    cols["truth_solar_wall_W"] = _input(inputs, "solar_wall_W", n)
    cols["truth_internal_heat_W"] = _internal_heat_W(model, inputs, n)
    for k, v in dict(extra or {}).items():
        cols[k] = np.asarray(v)
    return pd.DataFrame(cols)


def _input(inputs: pd.DataFrame, name: str, n: int) -> np.ndarray:
    """Input column ``name`` or the simulator's default (:data:`INPUT_DEFAULTS`)."""
    if name in inputs:
        return inputs[name].to_numpy(float)
    return np.full(n, float(INPUT_DEFAULTS.get(name, 0.0)))


def _internal_heat_W(model: VehicleModel, inputs: pd.DataFrame, n: int) -> np.ndarray:
    """Heat released in the cabin air by occupants (Eq. (3.8)), auxiliaries (§3.2.5) and
    the test heater, as the truth model's switched-on effects give it [W]."""
    p = model.parameters
    q = np.zeros(n)
    if "occupants" in model.effects:
        q = q + p["q_occupant_W"].value * _input(inputs, "occupants", n)
    if "auxiliary" in model.effects:
        q = q + p["Q_aux_W"].value * _input(inputs, "vehicle_on", n)
    if "test_heater" in model.effects:
        q = q + p["eta_test_heater"].value * _input(inputs, "test_heater_power_W", n)
    return q


def summarise_series(truth: pd.DataFrame, columns: Iterable[str], every_s: int = 60) -> dict[str, list]:
    """Every ``every_s``-th row of some truth columns, JSON-ready (for the truth file)."""
    sub = truth.iloc[::every_s]
    out: dict[str, list] = {"time_s": [float(x) for x in sub["time_s"]]}
    for c in columns:
        if c in sub:
            out[c] = [round(float(x), 4) for x in sub[c]]
    return out


def check_finite(df: pd.DataFrame) -> None:
    """Raise :class:`ConfigError` if a numeric truth column has NaN or inf."""
    num = df.select_dtypes("number")
    bad = [c for c in num.columns if not np.all(np.isfinite(num[c].to_numpy()))]
    if bad:
        raise ConfigError(f"truth columns {bad} have NaN/inf; the simulation diverged")

