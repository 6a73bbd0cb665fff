"""Road load, battery power and engine fuel maps of the Volt Gen II."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from thermid.errors import ConfigError
from thermid.sim.cycles import load_cycle
from thermid.sim.powertrain import (
    ENGINE_MAP_EFFICIENCY,
    ENGINE_MAP_POWER_W,
    FUEL_DENSITY_KG_L,
    FUEL_LHV_J_KG,
    aerodynamic_drag_N,
    battery_power_W,
    engine_efficiency,
    fuel_flow_kg_s,
    interp,
    road_load_force_N,
    rolling_resistance_N,
    soc_change,
    traction_power_W,
    vehicle_params,
)

VOLT = vehicle_params("volt_gen2")
"""The Volt's road-load and powertrain parameters, from its vehicle file."""


def test_default_parameters():
    p = VOLT
    assert vehicle_params() == p and p.name == "volt_gen2"  # the default vehicle
    assert p.test_mass_kg == 1755.0 and p.curb_mass_kg == 1607.0
    assert p.drag_area_m2 == pytest.approx(0.28 * 2.2)
    assert p.rolling_resistance_coeff == 0.0083
    assert p.battery_capacity_kWh == 18.4
    assert (p.soc_min, p.soc_max) == (0.15, 0.91)
    assert p.usable_energy_J / 3.6e6 == pytest.approx(18.4 * 0.76)
    assert p.regen_fraction == 0.6 and p.aux_power_W == 300.0
    assert FUEL_LHV_J_KG == 43.42e6 and FUEL_DENSITY_KG_L == 0.745
    with pytest.raises(ConfigError):
        replace(p, drivetrain_efficiency=1.2)
    with pytest.raises(ConfigError):
        replace(p, soc_min=0.95)
    with pytest.raises(ConfigError):
        replace(p, test_mass_kg=-1.0)


def test_road_load_at_rest_is_zero():
    assert aerodynamic_drag_N(0.0) == 0.0
    assert rolling_resistance_N(0.0) == 0.0
    assert road_load_force_N(0.0, 0.0) == 0.0
    assert traction_power_W(0.0, 1.0) == 0.0


def test_road_load_at_100_kmh():
    v = 100 / 3.6
    p_kw = traction_power_W(v, 0.0) / 1e3
    assert 12.0 <= p_kw <= 16.0
    aero = aerodynamic_drag_N(v)
    assert aero == pytest.approx(0.5 * 1.2 * 0.616 * v**2)
    roll = rolling_resistance_N(v)
    assert roll == pytest.approx(1755 * 9.80665 * (0.0083 + 4e-5 * v))


def test_grade_and_inertia_terms():
    m = VOLT.test_mass_kg
    f_flat = road_load_force_N(10.0, 0.0)
    f_up = road_load_force_N(10.0, 0.0, grade_rad=0.05)
    assert f_up - f_flat == pytest.approx(m * 9.80665 * np.sin(0.05), rel=1e-3)
    f_acc = road_load_force_N(10.0, 1.0)
    assert f_acc - f_flat == pytest.approx(1.03 * m)


def test_functions_are_vectorised():
    v = np.linspace(0, 30, 12).reshape(3, 4)
    a = np.full_like(v, 0.5)
    assert road_load_force_N(v, a).shape == (3, 4)
    assert traction_power_W(v, a, np.zeros_like(v)).shape == (3, 4)
    assert battery_power_W(traction_power_W(v, a)).shape == (3, 4)
    assert engine_efficiency(v * 1e3).shape == (3, 4)
    assert fuel_flow_kg_s(v * 1e3).shape == (3, 4)


def test_battery_power_drive_and_regen():
    eta = 0.9 * 0.9
    assert battery_power_W(10e3, aux_W=0.0) == pytest.approx(10e3 / eta)
    assert battery_power_W(-10e3, aux_W=0.0) == pytest.approx(-0.6 * 10e3 * eta)
    assert battery_power_W(0.0) == pytest.approx(300.0)
    assert battery_power_W(-500e3, aux_W=0.0) == pytest.approx(-60e3)  # regen limit
    np.testing.assert_allclose(battery_power_W([0.0, 0.0], aux_W=[100.0, 2500.0]), [100, 2500])


def test_udds_energy_per_km_at_battery():
    c = load_cycle("udds")
    pb = battery_power_W(traction_power_W(c.speed_m_s, c.accel_m_s2))
    kwh_per_km = pb.sum() * 1.0 / 3.6e6 / (c.distance_m / 1e3)
    assert 0.10 <= kwh_per_km <= 0.16
    # a usable window covers a plausible electric range on the UDDS
    range_km = VOLT.usable_energy_J / 3.6e6 / kwh_per_km
    assert 80 <= range_km <= 140


def test_hwfet_and_us06_energy_ordering():
    def per_km(name):
        c = load_cycle(name)
        pb = battery_power_W(traction_power_W(c.speed_m_s, c.accel_m_s2))
        return pb.sum() / 3.6e6 / (c.distance_m / 1e3)

    assert per_km("us06") > per_km("udds")
    assert 0.10 <= per_km("hwfet") <= 0.18
    assert 0.15 <= per_km("us06") <= 0.26


def test_engine_map_shape():
    assert ENGINE_MAP_POWER_W.shape == ENGINE_MAP_EFFICIENCY.shape
    assert np.all(np.diff(ENGINE_MAP_POWER_W) > 0)
    assert engine_efficiency(0.0) == 0.0
    assert engine_efficiency(10e3) == pytest.approx(0.30, abs=0.02)
    peak = ENGINE_MAP_POWER_W[np.argmax(ENGINE_MAP_EFFICIENCY)]
    assert 30e3 <= peak <= 40e3
    assert ENGINE_MAP_EFFICIENCY.max() == pytest.approx(0.38, abs=0.01)
    assert engine_efficiency(75e3) == pytest.approx(0.35, abs=0.01)
    assert engine_efficiency(200e3) == engine_efficiency(75e3)  # held beyond the table
    with pytest.raises(ValueError):
        ENGINE_MAP_EFFICIENCY[0] = 1.0


def test_interp_helper_matches_numpy():
    x = np.array([[-5.0, 0.0], [12.5e3, 1e6]])
    np.testing.assert_allclose(
        interp(x, ENGINE_MAP_POWER_W, ENGINE_MAP_EFFICIENCY),
        np.interp(x.ravel(), ENGINE_MAP_POWER_W, ENGINE_MAP_EFFICIENCY).reshape(2, 2),
    )
    assert interp(5.0, np.array([0.0, 10.0]), np.array([0.0, 1.0])) == pytest.approx(0.5)


def test_fuel_flow():
    idle = VOLT.idle_fuel_flow_kg_s
    assert fuel_flow_kg_s(0.0) == pytest.approx(idle)
    assert fuel_flow_kg_s(-5e3) == pytest.approx(idle)
    assert fuel_flow_kg_s(30e3) == pytest.approx(30e3 / (0.375 * 43.42e6))
    p = np.linspace(0, 75e3, 301)
    m = fuel_flow_kg_s(p)
    assert np.all(np.diff(m) >= -1e-15)  # more power never burns less fuel
    assert np.all(m >= idle)
    np.testing.assert_array_equal(fuel_flow_kg_s([10e3, 10e3], engine_on=[True, False])[1], 0.0)
    # BSFC at the sweet spot ~ 218 g/kWh
    bsfc = fuel_flow_kg_s(35e3) * 3.6e9 / 35e3
    assert 200 <= bsfc <= 240
    # fuel energy over the §5.1 case study scale: ~30 MJ is ~0.7 kg (~0.93 L)
    kg = 29.9e6 / FUEL_LHV_J_KG
    assert kg / FUEL_DENSITY_KG_L == pytest.approx(0.924, abs=0.01)


def test_soc_change():
    assert soc_change(18.4 * 3.6e6) == pytest.approx(1.0)
    custom = replace(VOLT, battery_capacity_kWh=10.0)
    assert soc_change(3.6e6, custom) == pytest.approx(0.1)
