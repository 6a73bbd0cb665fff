"""Unit tests of the simulator components against hand-computed values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from thermid.errors import ConfigError, EffectError
from thermid.sim import solar
from thermid.sim.builtin_effects import BUILTIN_EFFECTS, CABIN_EFFECTS_DEFAULT
from thermid.sim.controls import (
    F15_DEGC,
    F35_DEGC,
    MODE_COAST,
    MODE_COLD_START,
    MODE_ELECTRIC,
    MODE_ENGINE_HEAT,
    MODE_SUPPLEMENT,
    heat_mode_next,
)
from thermid.sim.geometry import STEFAN_BOLTZMANN_W_M2_K4, vehicle_geometry
from thermid.sim.heater_core import effectiveness_counterflow, heater_core
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import Parameter, ParameterSet


def test_table_2_1_areas():
    g = vehicle_geometry("volt_gen2")
    # shell = roof + front + both side walls + rear + both side windows (Table 2.1 reading)
    opaque = g.opaque_area_m2
    side_windows = sum(s.area_m2 for s in g.surfaces if s.name.endswith("_window"))
    assert opaque + side_windows == pytest.approx(6.82, abs=1e-9)
    assert [s.tilt_deg for s in g.surfaces if s.name == "front_windshield"] == [26.94]
    assert [s.tilt_deg for s in g.surfaces if s.name == "rear_windshield"] == [16.37]


def test_parameter_bounds_and_roundtrip():
    p = Parameter("C_i", 3e4, "J/K", 1e3, 1e6)
    assert Parameter.from_dict(p.to_dict()) == p
    with pytest.raises(ConfigError, match="outside bounds"):
        Parameter("C_i", -1.0, "J/K", 0.0, 1.0)
    ps = ParameterSet.of([p, Parameter("UA", 10.0, "W/K", 0, 100, vary=False)])
    assert ps.free_vector().tolist() == [3e4]
    assert ps.with_free_vector(np.array([5e4]))["C_i"].value == 5e4
    with pytest.raises(ConfigError, match="unknown parameters"):
        ps.updated(nope=1.0)


# --- epsilon-NTU limits (Eq. (3.14)-(3.19)) -------------------------------------------
def test_eps_ntu_limits():
    assert effectiveness_counterflow(0.0, 0.5) == pytest.approx(0.0)
    assert effectiveness_counterflow(1e3, 0.5) == pytest.approx(1.0, abs=1e-12)
    # Cr = 1: NTU/(1+NTU)
    assert effectiveness_counterflow(2.0, 1.0) == pytest.approx(2.0 / 3.0, rel=1e-12)
    # Cr = 0: 1 - exp(-NTU)
    assert effectiveness_counterflow(1.5, 0.0) == pytest.approx(1 - np.exp(-1.5), rel=1e-12)
    # continuity near Cr = 1
    assert effectiveness_counterflow(2.0, 1 - 1e-7) == pytest.approx(2.0 / 3.0, rel=1e-6)


def test_heater_core_energy_balance():
    r = heater_core(0.08, 0.12, -10.0, 70.0, 260.0)
    q_air = 0.08 * 1006.0 * (r["air_out_temp_degC"] - -10.0)
    q_cool = 0.12 * 3500.0 * (70.0 - r["coolant_out_temp_degC"])
    assert q_air == pytest.approx(q_cool, rel=1e-12)
    assert q_air == pytest.approx(r["effectiveness"] * r["q_max_W"], rel=1e-12)
    assert 0.0 < r["effectiveness"] < 1.0


# --- solar (Eq. (B.1)-(B.7)) ------------------------------------------------------------
def test_reindl_branches():
    # kt <= 0.3 branch, sin(alpha)=0.5: 1.02 - 0.254*0.2 + 0.0123*0.5
    assert solar.reindl_diffuse_fraction(0.2, 30.0) == pytest.approx(1.02 - 0.0508 + 0.00615)
    assert solar.reindl_diffuse_fraction(0.5, 30.0) == pytest.approx(1.4 - 0.8745 + 0.0885)
    assert solar.reindl_diffuse_fraction(0.9, 30.0) == pytest.approx(max(0.1, 0.4374 - 0.0915))


def test_ghi_closure_and_no_sun():
    ghi = np.array([0.0, 300.0, 800.0])
    el = np.array([-5.0, 25.0, 55.0])
    dhi, dni = solar.decompose_ghi(ghi, el)
    assert dhi + dni * np.sin(np.radians(el)) == pytest.approx(ghi)  # Eq. (3.11)
    assert dhi[0] == 0.0 and dni[0] == 0.0
    t = pd.date_range("2026-06-21 03:00", periods=3, freq="1h", tz="UTC")  # night in Michigan
    s = solar.cabin_solar_inputs(t, np.zeros(3), 47.12, -88.57, 0.0)
    assert (s["solar_wall_W"] == 0).all() and (s["solar_glass_W"] == 0).all()


def test_horizontal_surface_gets_ghi():
    # horizontal surface, albedo 0: G' = DNI cos z + DHI R_d with r_b = 1 and C_phi(0) = 1.0115
    # (Eq. (B.7) is a fit of (1 + cos tilt)/2 that gives 1.0115, not 1, at tilt 0)
    g = solar.surface_irradiance(np.array([600.0]), np.array([40.0]), np.array([180.0]), 0.0, 0.0, 0.0)
    dhi, dni = solar.decompose_ghi(np.array([600.0]), np.array([50.0]))
    ai = dni[0] / 1367.0
    expected = 600.0 + dhi[0] * (ai + 1.0115 * (1 - ai) - 1.0)
    assert g[0] == pytest.approx(expected, rel=1e-12)
    assert g[0] == pytest.approx(600.0, rel=0.01)


# --- heater rules (§3.4) ------------------------------------------------------------------
def test_heater_rules_thresholds():
    args = (65.0, 52.0, 49.0, 60.0, F35_DEGC)
    assert F35_DEGC == pytest.approx(1.6667, abs=1e-3) and F15_DEGC == pytest.approx(-9.444, abs=1e-3)
    assert heat_mode_next(-1, -10.0, -10.0, *args) == MODE_COLD_START
    assert heat_mode_next(MODE_COLD_START, 59.99, -10.0, *args) == MODE_COLD_START
    assert heat_mode_next(MODE_COLD_START, 60.0, -10.0, *args) == MODE_ENGINE_HEAT
    assert heat_mode_next(MODE_ENGINE_HEAT, 64.99, -10.0, *args) == MODE_ENGINE_HEAT
    assert heat_mode_next(MODE_ENGINE_HEAT, 65.0, -10.0, *args) == MODE_COAST
    assert heat_mode_next(MODE_COAST, 52.01, -10.0, *args) == MODE_COAST
    assert heat_mode_next(MODE_COAST, 52.0, -10.0, *args) == MODE_SUPPLEMENT
    assert heat_mode_next(MODE_SUPPLEMENT, 49.01, -10.0, *args) == MODE_SUPPLEMENT
    assert heat_mode_next(MODE_SUPPLEMENT, 49.0, -10.0, *args) == MODE_ENGINE_HEAT
    # ambient above 35 degF: electric heater only; 15 degF threshold setting
    assert heat_mode_next(-1, 20.0, 5.0, *args) == MODE_ELECTRIC
    assert heat_mode_next(-1, 20.0, -5.0, 65.0, 52.0, 49.0, 60.0, F15_DEGC) == MODE_ELECTRIC


def test_battery_heater_switches_at_3C():
    m = VehicleModel()
    T = 300
    res = m.simulate({"ambient_temp_degC": np.full(T, -5.0)},
                     initial={"hv_battery_temp_degC": np.array([2.9, 3.5]), "coolant_temp_degC": 80.0})
    p_bh = res.output("battery_heater_W")
    assert p_bh[0, 0] == 2500.0 and p_bh[1, 0] == 0.0


# --- energy balance (steady state closes to 1e-6) ------------------------------------------
def test_cabin_steady_state_energy_balance():
    effects = ("supply_air", "conv_air_mass", "conv_air_wall", "conv_ext_wall", "rad_mass_wall",
               "rad_wall_sky", "occupants", "solar_shell", "solar_glass", "auxiliary")
    m = VehicleModel(effects=effects, control="prescribed")
    T = 60000
    inp = {"ambient_temp_degC": np.full(T, 5.0), "supply_air_temp_degC": np.full(T, 40.0),
           "supply_mass_flow_kg_s": np.full(T, 0.05), "occupants": np.full(T, 2.0),
           "solar_wall_W": np.full(T, 2000.0), "solar_glass_W": np.full(T, 1500.0), "vehicle_on": np.ones(T)}
    df = m.simulate(inp, dt_s=10.0, n_sub=10).frame()
    last = df.iloc[-1]
    ti, tm, tw = last["cabin_air_temp_degC"], last["interior_mass_temp_degC"], last["walls_temp_degC"]
    p = m.parameters.values()
    sky = solar.sky_temperature_degC(5.0)
    q_in = (0.05 * 1006.0 * (40.0 - ti) + 2 * p["q_occupant_W"] + p["Q_aux_W"]
            + p["alpha_w"] * 2000.0 + p["alpha_m"] * p["tau_g"] * 1500.0)
    q_out = (p["UA_ew"] * (tw - 5.0)
             + STEFAN_BOLTZMANN_W_M2_K4 * p["eps_w"] * 6.82 * ((tw + 273.15) ** 4 - (float(sky) + 273.15) ** 4))
    assert abs(q_in - q_out) / q_in < 1e-6
    # each node in balance
    q_im = p["UA_im"] * (ti - tm)
    q_mw = STEFAN_BOLTZMANN_W_M2_K4 * p["eps_m"] * 8.31 * ((tm + 273.15) ** 4 - (tw + 273.15) ** 4)
    assert abs(q_im + p["alpha_m"] * p["tau_g"] * 1500.0 - q_mw) < 1e-6 * q_in


def test_no_sun_no_solar_gain():
    m = VehicleModel(effects=CABIN_EFFECTS_DEFAULT, control="prescribed")
    T = 500
    base = {"ambient_temp_degC": np.full(T, 10.0)}
    a = m.simulate(base).output("cabin_air_temp_degC")
    b = m.without_effects("solar_shell", "solar_glass").simulate(base).output("cabin_air_temp_degC")
    np.testing.assert_array_equal(a, b)


def test_effect_registry_errors(tmp_path):
    from thermid.sim.effects import get_effect, load_effect_file

    with pytest.raises(EffectError, match="unknown effect 'nope'"):
        get_effect("nope")
    f = tmp_path / "empty_effects.py"
    f.write_text("x = 1\n")
    with pytest.raises(EffectError, match="registered no effect"):
        load_effect_file(f)
    assert {e.name for e in BUILTIN_EFFECTS} >= {"solar_glass", "infiltration", "coolant_loss_blower"}


def test_effect_file_reload_and_no_shadowing(tmp_path):
    from thermid.sim.effects import get_effect, load_effect_file

    f = tmp_path / "seat.py"
    f.write_text(
        "from thermid.sim.effects import Effect, register_effect\n"
        "from thermid.sim.parameters import Parameter\n"
        "register_effect(Effect('seat_heater_t', 'seat heaters', 'interior_mass', inputs=('seat_on',),\n"
        "    parameters=(Parameter('P_seat_W', 100.0, 'W', 0, 500),),\n"
        "    heat_flow=lambda p, x, u: {'interior_mass': p['P_seat_W'] * u['seat_on']}))\n"
    )
    a = load_effect_file(f)
    b = load_effect_file(f)  # loading twice is harmless
    assert [e.name for e in a] == [e.name for e in b] == ["seat_heater_t"]
    assert get_effect("seat_heater_t").origin == str(f.resolve())
    g = tmp_path / "shadow.py"
    g.write_text(
        "from thermid.sim.effects import Effect, register_effect\n"
        "register_effect(Effect('occupants', 'fake', 'cabin_air', heat_flow=lambda p, x, u: {}))\n"
    )
    with pytest.raises(EffectError, match="already registered by thermid"):
        load_effect_file(g)
    assert get_effect("occupants").origin == "thermid"
    h = tmp_path / "other" / "seat.py"  # another user file of the same name: the last one loaded
    h.parent.mkdir()
    h.write_text(f.read_text().replace("100.0", "150.0"))
    load_effect_file(h)
    assert get_effect("seat_heater_t").origin == str(h.resolve())
    assert get_effect("seat_heater_t").parameters[0].value == 150.0
    load_effect_file(f)
    assert get_effect("seat_heater_t").origin == str(f.resolve())
