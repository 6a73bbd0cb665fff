"""Road load and powertrain maps of the Chevrolet Volt Gen II (MY2016+), vectorised numpy.

Chain of functions, each working elementwise on numpy arrays of any shape (scalars too):

``speed, accel, grade`` -> :func:`road_load_force_N` [N] -> :func:`traction_power_W` (wheel
power, signed) [W] -> :func:`battery_power_W` (motor/inverter and driveline losses,
regenerative braking, 12 V auxiliaries) [W]; engine output power -> :func:`engine_efficiency`
-> :func:`fuel_flow_kg_s` [kg s^-1] -> fuel energy with the lower heating value
:data:`FUEL_LHV_J_KG` (thesis nomenclature: Q_LHV = 43,420 kJ/kg; §5.1, Table 5.2 report
fuel energy in MJ).

The engine map is exposed as raw tables (:data:`ENGINE_MAP_POWER_W`,
:data:`ENGINE_MAP_EFFICIENCY`) and every lookup goes through :func:`interp`, a thin
wrapper of :func:`numpy.interp` (which numba supports), so the same tables can be used
in a compiled kernel.

Vehicle data (:class:`VehicleParams`) are public manufacturer/EPA data for the 2016-2019
Volt (curb mass, drag coefficient, battery energy and SOC window, engine rating, tyre
size); quantities not published (frontal area, rolling-resistance speed term, driveline
and motor efficiencies, regen fraction, idle fuel flow) are typical values for this
class of vehicle and say so in their description.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from thermid.errors import ConfigError
from thermid.vehicles.spec import DEFAULT_VEHICLE, load_vehicle

GRAVITY_M_S2 = 9.80665
"""Standard gravity [m s^-2]."""

FUEL_LHV_J_KG = 43.42e6
"""Lower heating value of gasoline, 43,420 kJ/kg (thesis nomenclature, Q_LHV) [J kg^-1]."""

FUEL_DENSITY_KG_L = 0.745
"""Density of gasoline (E0-E10 pump fuel, ~15 degC) [kg L^-1]."""

ENGINE_MAP_POWER_W = (
    np.array(
        [0.0, 1.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
        + [45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0]
    )
    * 1e3
)
"""Engine brake power grid of :data:`ENGINE_MAP_EFFICIENCY` [W]."""

ENGINE_MAP_EFFICIENCY = np.array(
    [0.0, 0.190, 0.210, 0.255, 0.283, 0.300, 0.330, 0.350, 0.365, 0.375, 0.380, 0.380]
    + [0.378, 0.374, 0.369, 0.364, 0.359, 0.355, 0.350]
)
"""Best brake thermal efficiency of the 1.5 L Atkinson engine at each grid power [-].

A smooth, plausible operating-line map (the engine on its best-BSFC line, as the Volt's
planetary gearset lets it run): 0 at zero output, 0.30 at 10 kW, a plateau of 0.38 at
30-40 kW (BSFC ~218 g/kWh), easing to 0.35 at the 75 kW rating. The 1 kW point is set so
that fuel flow at light load meets the idle flow of :class:`VehicleParams` (about
1.2e-4 kg/s); fuel flow rises monotonically along the table.
"""

ENGINE_MAP_POWER_W.setflags(write=False)
ENGINE_MAP_EFFICIENCY.setflags(write=False)


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Longitudinal and powertrain parameters of one vehicle.

    Every value comes from a vehicle file's ``powertrain_parameters:`` section
    (:func:`vehicle_params`); the figures quoted below are the Chevrolet Volt Gen II
    (2016-2019) PHEV of the thesis (§2.1, MY2017, ``vehicles/volt_gen2/vehicle.yaml``).

    Attributes
    ----------
    test_mass_kg : mass driven on a test: curb mass plus driver and test equipment,
        1,755 kg (curb 1,607 kg + ~148 kg; close to the EPA 3,875 lb test weight class)
        [kg]
    curb_mass_kg : curb mass, 1,607 kg (3,543 lb; public manufacturer data) [kg]
    rotating_mass_factor : equivalent-mass factor of wheels, tyres and motors; the
        inertial force is ``factor * test_mass_kg * a`` (typical 1.03) [-]
    drag_coefficient : aerodynamic drag coefficient, 0.28 (public manufacturer data) [-]
    frontal_area_m2 : frontal area, 2.2 m^2 (typical compact sedan; not published) [m^2]
    air_density_kg_m3 : air density for the drag force, 1.2 kg/m^3 at ~20 degC [kg m^-3];
        pass ``air_density_kg_m3(temp)`` of :mod:`thermid.sim.blower` for cold days
    rolling_resistance_coeff : rolling-resistance coefficient at low speed, 0.0083
        (low-rolling-resistance 215/55R17 tyres) [-]
    rolling_resistance_speed_coeff_s_m : speed term, ``c_rr(v) = c0 + c1 * v``
        (typical 4e-5 s/m: +0.0011 at 100 km/h) [s m^-1]
    wheel_radius_m : rolling radius of a 215/55R17 tyre, 0.334 m [m]
    drivetrain_efficiency : gearset and final drive, motor shaft to wheels (typical 0.90) [-]
    motor_inverter_efficiency : drive motors with inverter, average over a cycle, in
        either direction (typical 0.90) [-]
    regen_fraction : share of braking power at the wheels that goes to regeneration
        rather than friction brakes (0.6) [-]
    max_regen_power_W : limit of regenerative charging power at the battery (typical
        60 kW) [W]
    battery_capacity_kWh : nominal battery energy, 18.4 kWh (public manufacturer data)
        [kWh]
    battery_nominal_voltage_V : nominal pack voltage, 96 cells in series, ~350 V [V]
    soc_min, soc_max : usable state-of-charge window, 0.15 - 0.91 (about 14 kWh usable;
        the thesis starts its MTUDC trips at 91 %, §5.1.1) [-]
    aux_power_W : 12 V accessory load (controllers, lights, pumps) (~300 W) [W]
    engine_max_power_W : rating of the 1.5 L Atkinson engine, 75 kW (101 hp; public
        manufacturer data) [W]
    engine_displacement_L : 1.5 L [L]
    idle_fuel_flow_kg_s : fuel flow of the warm engine at zero output (~0.58 L/h,
        typical for 1.5 L) [kg s^-1]
    fuel_lhv_J_kg : fuel lower heating value, 43,420 kJ/kg (thesis Q_LHV) [J kg^-1]
    fuel_density_kg_L : fuel density, 0.745 kg/L [kg L^-1]
    name : label of this parameter set
    """

    test_mass_kg: float
    curb_mass_kg: float
    rotating_mass_factor: float
    drag_coefficient: float
    frontal_area_m2: float
    air_density_kg_m3: float
    rolling_resistance_coeff: float
    rolling_resistance_speed_coeff_s_m: float
    wheel_radius_m: float
    drivetrain_efficiency: float
    motor_inverter_efficiency: float
    regen_fraction: float
    max_regen_power_W: float
    battery_capacity_kWh: float
    battery_nominal_voltage_V: float
    soc_min: float
    soc_max: float
    aux_power_W: float
    engine_max_power_W: float
    engine_displacement_L: float
    idle_fuel_flow_kg_s: float
    fuel_lhv_J_kg: float
    fuel_density_kg_L: float
    name: str = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ConfigError(f"VehicleParams.{f.name} must be a number >= 0, got {value!r}")
        for f in ("drivetrain_efficiency", "motor_inverter_efficiency"):
            if not 0 < getattr(self, f) <= 1:
                raise ConfigError(f"VehicleParams.{f} must lie in (0, 1], got {getattr(self, f)}")
        if not 0 <= self.regen_fraction <= 1:
            raise ConfigError(
                f"VehicleParams.regen_fraction must lie in [0, 1], got {self.regen_fraction}"
            )
        if not 0 <= self.soc_min < self.soc_max <= 1:
            raise ConfigError(
                f"VehicleParams needs 0 <= soc_min < soc_max <= 1, got {self.soc_min}, {self.soc_max}"
            )
        if self.test_mass_kg <= 0 or self.fuel_lhv_J_kg <= 0 or self.fuel_density_kg_L <= 0:
            raise ConfigError("VehicleParams: test mass, fuel LHV and fuel density must be > 0")

    @property
    def drag_area_m2(self) -> float:
        """Drag coefficient times frontal area, CdA [m^2]."""
        return self.drag_coefficient * self.frontal_area_m2

    @property
    def usable_energy_J(self) -> float:
        """Battery energy of the usable SOC window at nominal capacity [J]."""
        return self.battery_capacity_kWh * 3.6e6 * (self.soc_max - self.soc_min)


@lru_cache(maxsize=32)
def vehicle_params(vehicle: str = DEFAULT_VEHICLE) -> VehicleParams:
    """Road load and powertrain parameters of the vehicle named ``vehicle`` (a folder of
    ``thermid/vehicles/`` or of the vehicle search path), read from the
    ``powertrain_parameters:`` section of its ``vehicle.yaml`` (read once per name).

    Raises :class:`thermid.errors.ConfigError` naming the file when it has no such section."""
    spec = load_vehicle(vehicle)
    pp = spec.powertrain_parameters
    if pp is None:
        where = spec.folder / "vehicle.yaml" if spec.folder is not None else vehicle
        raise ConfigError(f"{where}: no powertrain_parameters section; add one (every field of "
                          "thermid.vehicles.spec.PowertrainParamsSpec, see vehicles/volt_gen2/vehicle.yaml) "
                          "to simulate trips with this vehicle")
    return VehicleParams(**pp.model_dump(), name=spec.name)


def _params(params: VehicleParams | None) -> VehicleParams:
    """``params``, or the default vehicle's (:func:`vehicle_params`) when ``None``."""
    return vehicle_params() if params is None else params


def interp(x: np.ndarray | float, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Piecewise-linear table lookup, held constant beyond the table ends.

    :func:`numpy.interp` for inputs of any shape (numba supports the same call).

    Parameters
    ----------
    x : points to look up, any shape [unit of ``xp``]
    xp : table grid, 1-D, increasing [unit of ``x``]
    fp : table values at ``xp``, 1-D [unit of the result]

    Returns
    -------
    ndarray shaped like ``x`` [unit of ``fp``]
    """
    x = np.asarray(x, dtype=float)
    return np.interp(x.ravel(), xp, fp).reshape(x.shape)


# --------------------------------------------------------------------------------------
# road load
# --------------------------------------------------------------------------------------
def aerodynamic_drag_N(
    speed_m_s: np.ndarray | float, params: VehicleParams | None = None
) -> np.ndarray:
    """Aerodynamic drag in still air, ``0.5 rho CdA v^2`` [N].

    Parameters
    ----------
    speed_m_s : vehicle speed, >= 0 [m s^-1]
    params : vehicle parameters
    """
    params = _params(params)
    v = np.asarray(speed_m_s, dtype=float)
    return 0.5 * params.air_density_kg_m3 * params.drag_area_m2 * v * v


def rolling_resistance_N(
    speed_m_s: np.ndarray | float,
    grade_rad: np.ndarray | float = 0.0,
    params: VehicleParams | None = None,
) -> np.ndarray:
    """Tyre rolling resistance, ``m g cos(grade) (c0 + c1 v)`` while moving, 0 at rest [N].

    Parameters
    ----------
    speed_m_s : vehicle speed, >= 0 [m s^-1]
    grade_rad : road grade angle, positive uphill [rad]
    params : vehicle parameters
    """
    params = _params(params)
    v = np.asarray(speed_m_s, dtype=float)
    crr = params.rolling_resistance_coeff + params.rolling_resistance_speed_coeff_s_m * v
    normal = params.test_mass_kg * GRAVITY_M_S2 * np.cos(grade_rad)
    return np.where(v > 0.0, normal * crr, 0.0)


def road_load_force_N(
    speed_m_s: np.ndarray | float,
    accel_m_s2: np.ndarray | float,
    grade_rad: np.ndarray | float = 0.0,
    params: VehicleParams | None = None,
) -> np.ndarray:
    """Tractive force the wheels must deliver (negative when braking is needed) [N].

    .. math::

        F = \\tfrac12 \\rho C_d A v^2 + m g \\cos\\theta\\,(c_0 + c_1 v)
            + m g \\sin\\theta + k_r m a

    Rolling resistance acts only while moving (``v > 0``), so at rest with ``a = 0`` and
    no grade the force is zero.

    Parameters
    ----------
    speed_m_s : vehicle speed, >= 0 [m s^-1]
    accel_m_s2 : vehicle acceleration [m s^-2]
    grade_rad : road grade angle, positive uphill [rad]
    params : vehicle parameters

    Returns
    -------
    ndarray, broadcast shape of the inputs [N]
    """
    params = _params(params)
    a = np.asarray(accel_m_s2, dtype=float)
    m = params.test_mass_kg
    return (
        aerodynamic_drag_N(speed_m_s, params)
        + rolling_resistance_N(speed_m_s, grade_rad, params)
        + m * GRAVITY_M_S2 * np.sin(grade_rad)
        + params.rotating_mass_factor * m * a
    )


def traction_power_W(
    speed_m_s: np.ndarray | float,
    accel_m_s2: np.ndarray | float,
    grade_rad: np.ndarray | float = 0.0,
    params: VehicleParams | None = None,
) -> np.ndarray:
    """Power at the wheels, ``F v``: positive driving, negative braking [W].

    Parameters
    ----------
    speed_m_s : vehicle speed, >= 0 [m s^-1]
    accel_m_s2 : vehicle acceleration [m s^-2]
    grade_rad : road grade angle, positive uphill [rad]
    params : vehicle parameters
    """
    params = _params(params)
    v = np.asarray(speed_m_s, dtype=float)
    return road_load_force_N(v, accel_m_s2, grade_rad, params) * v


# --------------------------------------------------------------------------------------
# battery
# --------------------------------------------------------------------------------------
def battery_power_W(
    traction_W: np.ndarray | float,
    params: VehicleParams | None = None,
    *,
    aux_W: np.ndarray | float | None = None,
) -> np.ndarray:
    """Battery terminal power for a wheel power in electric drive: + discharge, - charge [W].

    Driving (``P_w > 0``): ``P_b = P_w / (eta_dt eta_mi) + P_aux``.
    Braking (``P_w < 0``): the regen share ``f_r`` of the braking power passes the
    driveline and motors back, ``P_b = max(f_r P_w eta_dt eta_mi, -P_regen,max) + P_aux``;
    the rest is lost in the friction brakes.

    Parameters
    ----------
    traction_W : wheel power, signed (:func:`traction_power_W`) [W]
    params : vehicle parameters
    aux_W : electrical auxiliary load [W]; default ``params.aux_power_W`` (12 V
        accessories). Add HVAC loads (heater, compressor) here or pass 0 to leave out.

    Returns
    -------
    ndarray shaped like ``traction_W`` (broadcast with ``aux_W``) [W]
    """
    params = _params(params)
    p = np.asarray(traction_W, dtype=float)
    eta = params.drivetrain_efficiency * params.motor_inverter_efficiency
    aux = params.aux_power_W if aux_W is None else np.asarray(aux_W, dtype=float)
    regen = np.maximum(params.regen_fraction * p * eta, -params.max_regen_power_W)
    return np.where(p >= 0.0, p / eta, regen) + aux


def soc_change(
    battery_energy_J: np.ndarray | float, params: VehicleParams | None = None
) -> np.ndarray:
    """State-of-charge drop for a battery energy drawn at nominal capacity [-].

    Parameters
    ----------
    battery_energy_J : energy taken from the battery (negative when charged) [J]
    params : vehicle parameters
    """
    params = _params(params)
    return np.asarray(battery_energy_J, dtype=float) / (params.battery_capacity_kWh * 3.6e6)


# --------------------------------------------------------------------------------------
# engine
# --------------------------------------------------------------------------------------
def engine_efficiency(power_W: np.ndarray | float, params: VehicleParams | None = None) -> np.ndarray:
    """Brake thermal efficiency of the engine on its operating line at output ``power_W`` [-].

    Linear interpolation in (:data:`ENGINE_MAP_POWER_W`, :data:`ENGINE_MAP_EFFICIENCY`);
    0 at or below zero output, held at the last table value above the table (75 kW).
    ``params`` is accepted for a uniform signature (one map per engine).

    Parameters
    ----------
    power_W : engine brake (shaft) power [W]
    params : vehicle parameters
    """
    params = _params(params)
    return interp(power_W, ENGINE_MAP_POWER_W, ENGINE_MAP_EFFICIENCY)


def fuel_flow_kg_s(
    engine_power_W: np.ndarray | float,
    params: VehicleParams | None = None,
    *,
    engine_on: np.ndarray | bool | None = None,
) -> np.ndarray:
    """Fuel mass flow of the running engine at output power ``engine_power_W`` [kg s^-1].

    ``m_f = max(m_idle, P / (eta(P) Q_LHV))`` for ``P > 0`` and ``m_idle`` at ``P <= 0``
    (idling or motored); ``Q_LHV`` is :attr:`VehicleParams.fuel_lhv_J_kg`. The fuel energy
    rate is ``m_f Q_LHV`` [W] (thesis Eq. 3.13 uses it for coolant heating); the volume
    flow is ``m_f / fuel_density_kg_L`` [L s^-1].

    Parameters
    ----------
    engine_power_W : engine brake power [W]
    params : vehicle parameters
    engine_on : optional mask; where ``False`` the flow is 0 (engine stopped)

    Returns
    -------
    ndarray shaped like ``engine_power_W`` (broadcast with ``engine_on``) [kg s^-1]
    """
    params = _params(params)
    p = np.asarray(engine_power_W, dtype=float)
    eta = engine_efficiency(p, params)
    pos = p > 0.0
    burn = np.where(pos, p / (np.where(pos, eta, 1.0) * params.fuel_lhv_J_kg), 0.0)
    flow = np.maximum(burn, params.idle_fuel_flow_kg_s)
    if engine_on is not None:
        flow = np.where(np.asarray(engine_on, dtype=bool), flow, 0.0)
    return flow
