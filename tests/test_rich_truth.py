"""The rich testbench truth (thermid.testbench.rich_truth): energy balance, the
well-mixed limit, the out-of-library hidden effects and the opt-in switch."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from thermid.errors import ConfigError
from thermid.testbench.fleet import make_day, resolve_truth
from thermid.testbench.hidden_effects import HIDDEN_EFFECTS, apply_hidden_effects
from thermid.testbench.rich_truth import (
    NODES,
    ZONES,
    RichInputs,
    TruthStructure,
    energy_balance_error,
    lumped_air_residual_W,
    rich_day,
    simulate_rich_cabin,
)
from thermid.testbench.scenarios import build_day
from thermid.testbench.truth import FleetVehicle

PARAMS = {"C_i": 30000.0, "C_m": 80000.0, "C_w": 60000.0, "UA_im": 60.0, "UA_iw": 40.0, "UA_ew": 50.0,
          "eps_m": 0.9, "eps_w": 0.9, "alpha_w": 0.6, "alpha_m": 0.75, "tau_g": 0.6}
INIT = {"cabin_air_temp_degC": -5.0, "interior_mass_temp_degC": -5.0, "walls_temp_degC": -5.0}
TM_SHORT = {"lead_s": 60.0, "heat_s": 300.0, "cool_s": 300.0}


def _inputs(n: int = 1800, seed: int = 0) -> RichInputs:
    """A cold drive: heater warming up, blower at two settings, sun, speed, warm coolant,
    defrost for a third of the time."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    sup = -5.0 + 50.0 * (1 - np.exp(-t / 300.0))
    v = np.clip(14.0 + 8.0 * np.sin(t / 150.0) + rng.normal(0, 0.5, n), 0, None)
    return RichInputs(
        ambient_degC=np.full(n, -5.0), sky_degC=np.full(n, -15.0),
        supply_mass_flow_kg_s=np.where(t % 600 < 300, 0.08, 0.05), supply_air_temp_degC=sup,
        speed_m_s=v, coolant_degC=-5.0 + 85.0 * (1 - np.exp(-t / 600.0)),
        solar_glass_W=np.full(n, 300.0), solar_wall_W=np.full(n, 500.0), internal_W=np.full(n, 500.0),
        vent_mode=((t > 600) & (t < 1200)).astype(float), defrost_flow_ratio=np.full(n, 0.82))


ALL_ON = TruthStructure(powertrain_W_K=6.0, defrost_grid_W=400.0, ram_air_W=0.2)


def test_energy_balance_closes_to_rounding():
    res = simulate_rich_cabin(_inputs(), PARAMS, INIT, ALL_ON)
    assert energy_balance_error(res) < 1e-10
    # the boundary heat really moves the cabin: the warm-up stores megajoules
    T = np.column_stack([res.temps[n] for n in NODES])
    stored = float((T[-1] - T[0]) @ res.capacities)
    assert stored > 1e6
    assert abs(stored - res.dt_s * res.boundary_W[1:].sum()) < 1e-8 * stored
    # each hidden effect delivers heat of the documented sign
    assert res.hidden_W["powertrain_W_K"].max() > 100.0 and res.hidden_W["powertrain_W_K"].min() >= 0.0
    assert res.hidden_W["ram_air_W"].min() < -50.0 and res.hidden_W["ram_air_W"].max() <= 0.0
    assert set(np.unique(res.hidden_W["defrost_grid_W"])) == {0.0, 400.0}


def test_zones_stratify_and_positions_differ():
    res = simulate_rich_cabin(_inputs(), PARAMS, INIT, TruthStructure())
    z = np.column_stack([res.temps[n] for n in ZONES])
    spread = z.max(axis=1) - z.min(axis=1)
    assert 0.5 < float(spread[300:].max()) < 8.0       # several K, not tens
    p = res.positions.to_numpy()
    assert float((p.max(axis=1) - p.min(axis=1))[300:].mean()) > 0.3


def test_strong_coupling_gives_a_well_mixed_cabin():
    inp = _inputs()
    strong = TruthStructure(coupling_scale=1e6)
    other = TruthStructure(coupling_scale=1e6, supply_share_face=(0.1, 0.1, 0.4, 0.4),
                           mass_share=(0.25, 0.25, 0.25, 0.25), wall_share=(0.1, 0.4, 0.1, 0.4),
                           load_share=(0.0, 0.0, 0.5, 0.5), supply_share_defrost=(0.25, 0.25, 0.25, 0.25))
    a = simulate_rich_cabin(inp, PARAMS, INIT, strong)
    b = simulate_rich_cabin(inp, PARAMS, INIT, other)
    za = np.column_stack([a.temps[n] for n in ZONES])
    assert float(np.max(za.max(axis=1) - za.min(axis=1))) < 2e-3
    # where the air, the loads and the conductances attach no longer matters
    assert float(np.max(np.abs(a.air_mean_degC - b.air_mean_degC))) < 5e-3
    assert float(np.max(np.abs(a.temps["interior_mass"] - b.temps["interior_mass"]))) < 5e-3
    weak = simulate_rich_cabin(inp, PARAMS, INIT, TruthStructure())
    assert float(np.max(np.abs(weak.air_mean_degC - a.air_mean_degC))) > 0.05


def test_structure_checks_its_shares():
    with pytest.raises(ConfigError, match="supply_share_face must be 4 shares"):
        TruthStructure(supply_share_face=(0.5, 0.5, 0.5, 0.5))
    with pytest.raises(ConfigError, match="has no fields"):
        TruthStructure().with_effects({"k_unknown": 1.0})


def test_rich_effects_are_registered_outside_the_library():
    from thermid.ident.diagnose.candidates import CANDIDATES

    rich = [h for h in HIDDEN_EFFECTS.values() if "rich" in h.kinds]
    assert {h.name for h in rich} == {"powertrain_heat", "defrost_grid", "ram_air_leak"}
    assert len({h.driver for h in rich}) == 3          # three kinds of logged signal
    for h in rich:
        assert h.name not in CANDIDATES and not h.sim_effects
    applied = apply_hidden_effects(["powertrain_heat", "ram_air_leak"])
    assert dict(applied.rich) == {"powertrain_W_K": 20.0, "ram_air_W": 0.04, "ram_air_threshold_m_s": 22.0,
                                  "ram_air_power": 2.0}
    assert applied.sim_effects == apply_hidden_effects([]).sim_effects


def test_truth_kind_resolution():
    assert resolve_truth(None, apply_hidden_effects(["defrost_grid"])) == "rich"
    assert resolve_truth(None, apply_hidden_effects(["occupants"])) == "model"
    with pytest.raises(ConfigError, match="use truth='rich'"):
        resolve_truth("model", apply_hidden_effects(["defrost_grid"]))
    with pytest.raises(ConfigError, match="is not one of"):
        resolve_truth("fancy", apply_hidden_effects([]))


def test_rich_truth_refuses_cabin_effects_it_does_not_carry():
    day = build_day("thermal_mass", effects=("infiltration",), **TM_SHORT)
    with pytest.raises(ConfigError, match=r"also has \['infiltration'\]"):
        rich_day(day, TruthStructure(), FleetVehicle("V01").blower_curve())


def test_rich_day_written_with_its_truth(tmp_path):
    path = make_day(tmp_path, "thermal_mass", ("defrost_grid",), seed=2, **TM_SHORT)
    meta = json.loads((tmp_path / "_truth" / "V01" / f"{path.name}.json").read_text())
    assert meta["truth_structure"] == "rich"
    st = meta["rich_truth"]["structure"]
    assert st["defrost_grid_W"] == 400.0 and st["powertrain_W_K"] == 0.0
    assert st["zone_capacity_share"] == [0.3, 0.2, 0.3, 0.2]
    assert meta["rich_truth"]["energy_balance_rel_error"] < 1e-10
    assert meta["hidden_effects"] == ["defrost_grid"]
    assert "truth_zone_front_upper_temp_degC" in meta["series_60s"]
    # the same seed gives the same files
    again = make_day(tmp_path / "b", "thermal_mass", ("defrost_grid",), seed=2, **TM_SHORT)
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        assert f.read_bytes() == (again / f.relative_to(path)).read_bytes()
    # the model truth stays the default and carries no rich section
    plain = make_day(tmp_path / "c", "thermal_mass", (), seed=2, **TM_SHORT)
    pmeta = json.loads((tmp_path / "c" / "_truth" / "V01" / f"{plain.name}.json").read_text())
    assert "truth_structure" not in pmeta and "rich_truth" not in pmeta


def test_defrost_flag_reaches_the_truth_table_and_the_residual():
    day = build_day("cold_mtudc", duration_s=900)
    st = TruthStructure(defrost_grid_W=400.0)
    rich = rich_day(day, st, FleetVehicle("V01").blower_curve())
    vm = rich.truth["vent_mode"].to_numpy()
    assert 0.3 < vm.mean() < 0.4 and set(np.unique(vm)) == {0.0, 1.0}
    assert float(rich.truth["truth_hidden_heat_W"].max()) == 400.0
    q = lumped_air_residual_W(rich.truth, rich.truth_meta)
    on = vm > 0.5
    # the lumped air node misses the grid's air share while it is on
    assert 150.0 < float(np.median(q[on]) - np.median(q[~on])) < 400.0
    with pytest.raises(ConfigError, match="needs a rich-truth day"):
        lumped_air_residual_W(day.truth, day.truth_meta)


def test_solar_effects_off_means_no_solar_heat_in_the_glass():
    """Without the day's solar_glass effect the glazing absorbs no sun either: the rich
    cabin is then the one with ``glass_solar_absorptance = 0``, to the last bit."""
    blower = FleetVehicle("V01").blower_curve()
    dark = build_day("cold_mtudc", duration_s=900)
    assert float(dark.truth["truth_solar_glass_W"].max()) > 10.0  # the sun is up
    a = rich_day(dark, TruthStructure(), blower)
    b = rich_day(dark, TruthStructure(glass_solar_absorptance=0.0), blower)
    assert a.truth_meta["rich_truth"]["structure"]["glass_solar_absorptance"] == 0.0
    pd.testing.assert_frame_equal(a.truth, b.truth)
    sunny = build_day("cold_mtudc", effects=("solar_glass",), duration_s=900)
    c = rich_day(sunny, TruthStructure(), blower)
    assert c.truth_meta["rich_truth"]["structure"]["glass_solar_absorptance"] == 0.1
    shelf = "cabin_rear_shelf_temp_degC"  # 15 % glass: the sunlit glass warms it
    assert float((c.truth[shelf] - a.truth[shelf]).max()) > 0.0


def test_no_defrost_on_a_switched_off_car():
    day = build_day("thermal_mass", **TM_SHORT)  # vehicle_off bus: no vent_mode logged
    rich = rich_day(day, TruthStructure(defrost_grid_W=400.0), FleetVehicle("V01").blower_curve())
    assert "vent_mode" not in rich.truth
    assert float(rich.truth["truth_hidden_heat_W"].abs().max()) == 0.0


def test_cli_day_with_the_rich_truth(tmp_path):
    from typer.testing import CliRunner

    from thermid.cli import app

    runner = CliRunner()
    bad = runner.invoke(app, ["testbench", "day", "--scenario", "thermal_mass", "--effects", "defrost_grid",
                              "--truth", "model", "--out", str(tmp_path)])
    assert bad.exit_code == 2  # a configuration mistake is a usage error
    assert "error: hidden effects ['defrost_grid'] include rich-truth effects" in bad.output
    ok = runner.invoke(app, ["testbench", "day", "--scenario", "thermal_mass", "--truth", "rich",
                             "--out", str(tmp_path), "--seed", "4"])
    assert ok.exit_code == 0, ok.output
    (truth_json,) = (tmp_path / "_truth" / "V01").glob("*.json")
    meta = json.loads(truth_json.read_text())
    assert meta["truth_structure"] == "rich" and meta["rich_truth"]["structure"]["defrost_grid_W"] == 0.0
