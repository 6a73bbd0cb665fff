"""Integrated trip behaviour (§5.1.1) and the compiled/numpy path contract."""

from __future__ import annotations

import numpy as np
import pytest

from thermid.sim.builtin_effects import BUILTIN_EFFECTS, DEFAULT_EFFECTS
from thermid.sim.controls import MODE_COLD_START, MODE_SUPPLEMENT
from thermid.sim.effects import load_effect_file
from thermid.sim.model import VehicleModel, builtin_numpy_equivalent
from thermid.sim.trip import (
    TripConditions,
    initial_states,
    simulate_trip,
    simulate_trip_batch,
    trip_input_arrays,
    trip_inputs,
)


@pytest.fixture(scope="module")
def cold_trip():
    return simulate_trip(TripConditions(cycle="mtudc", ambient_temp_degC=-10.0))


def test_cold_mtudc_thesis_behaviour(cold_trip):
    e, df = cold_trip.energy, cold_trip.table
    assert len(df) == 2701
    # several engine-on events for heat (baseline: four, Fig. 5.7)
    assert 3 <= e["engine_on_events"] <= 6
    # §3.4 pattern: heater alone at full power at the cold start, reduced power later
    mode = df["heat_mode"].to_numpy()
    assert mode[0] == MODE_COLD_START
    ph = df["heater_power_W"].to_numpy()
    assert ph[:60].min() == pytest.approx(6000.0)
    assert (mode == MODE_SUPPLEMENT).any()
    assert set(np.unique(ph[mode == MODE_SUPPLEMENT])) == {1500.0}
    # engine turns off at P1 and restarts at P3
    eng = df["engine_on"].to_numpy()
    tc = df["coolant_temp_degC"].to_numpy()
    offs = np.flatnonzero((eng[:-1] > 0.5) & (eng[1:] < 0.5))
    ons = np.flatnonzero((eng[:-1] < 0.5) & (eng[1:] > 0.5))
    assert len(offs) >= 3 and len(ons) >= 2
    assert np.all((tc[offs] < 65.0) & (tc[offs + 1] >= 65.0))
    assert np.all((tc[ons] > 49.0) & (tc[ons + 1] <= 49.0))
    # cabin inside 19-27 degC after warm-up
    assert 19.0 <= e["cabin_min_after_warmup_degC"] and e["cabin_max_after_warmup_degC"] <= 27.0
    # energies of the order of Table 5.2 (heater 3.8 MJ, fuel 29.9 MJ)
    assert 2.5 <= e["heater_MJ"] <= 6.0
    assert 15.0 <= e["fuel_MJ"] <= 60.0
    # catalyst lights off
    assert df["catalyst_temp_degC"].max() > 300.0


def test_single_and_batch_agree(cold_trip):
    cond = TripConditions()
    p = {"P1_degC": np.array([60.0, 65.0, 70.0]), "P2_degC": np.array([50.0, 52.0, 55.0]),
         "P3_degC": np.array([45.0, 49.0, 50.0])}
    batch = simulate_trip_batch(cond, params=p)
    e = cold_trip.energy
    row = batch.iloc[1]
    assert row["heater_energy_J"] / 1e6 == pytest.approx(e["heater_MJ"], rel=1e-9)
    assert row["fuel_energy_J"] / 1e6 == pytest.approx(e["fuel_MJ"], rel=1e-9)
    assert row["engine_on_events"] == e["engine_on_events"]
    assert batch["fuel_energy_J"].nunique() == 3


def test_simulate_trips_is_one_call_per_trip():
    """The multi-trip call (all ambients in one kernel call) gives every trip exactly the
    summaries of its own ``simulate``; ``simulate_trip_batch`` is built on it; trips of
    different lengths or a wrong number of initial states are refused."""
    from thermid.errors import ConfigError
    from thermid.sim.layout import SUMMARY_NAMES

    model = VehicleModel()
    p = {"P1_degC": np.array([60.0, 65.0, 70.0, 65.0]), "P2_degC": np.array([50.0, 52.0, 55.0, 52.0]),
         "P3_degC": np.array([45.0, 49.0, 50.0, 47.0])}
    tables, inits = [], []
    for ta in (-12.0, 3.0, 12.0):
        c = TripConditions(cycle="udds", ambient_temp_degC=ta)
        tables.append(trip_inputs(c).drop(columns=["time_s", "ghi_W_m2"]))
        inits.append(initial_states(c))
    many = model.simulate_trips(tables, params=p, initial=inits)
    assert many.shape == (3, 4, model.simulate(tables[0], params=p, record=False).summary.shape[1])
    for i in range(3):
        one = model.simulate(tables[i], params=p, initial=inits[i], record=False).summary
        np.testing.assert_array_equal(many[i], one)
    assert not np.array_equal(many[0], many[2])  # the ambients differ
    batch = simulate_trip_batch(TripConditions(cycle="udds"), params=p, ambient_temps_degC=(-12.0, 3.0, 12.0))
    fuel = SUMMARY_NAMES.index("fuel_energy_J")
    np.testing.assert_array_equal(batch["fuel_energy_J"].to_numpy(), many[:, :, fuel].ravel())
    # numpy-path effects: one simulate per trip, the same summaries
    slow = VehicleModel(python_effects=("coolant_loss",))
    short = [t.iloc[:300] for t in tables[:2]]
    np.testing.assert_allclose(slow.simulate_trips(short, params=p, initial=inits[:2]),
                               model.simulate_trips(short, params=p, initial=inits[:2]), rtol=1e-9)
    with pytest.raises(ConfigError, match="the trips must have one length"):
        model.simulate_trips([tables[0], tables[1].iloc[:600]], params=p)
    with pytest.raises(ConfigError, match="3 input tables but 2 initial states"):
        model.simulate_trips(tables, params=p, initial=inits[:2])


@pytest.mark.parametrize("name", [e.name for e in BUILTIN_EFFECTS if e.kind == "heat" and e.name in DEFAULT_EFFECTS])
def test_numpy_path_equals_compiled(name):
    """Every built-in effect's numpy twin gives the compiled result to 1e-9 (contract 1)."""
    cond = TripConditions(ghi_W_m2=500.0, start_utc="2026-01-15T17:00:00Z", ambient_temp_degC=-4.0)
    inp = trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]).iloc[:900]
    init = initial_states(cond)
    fast = VehicleModel().simulate(inp, initial=init).outputs
    slow = VehicleModel(python_effects=(name,)).simulate(inp, initial=init).outputs
    np.testing.assert_allclose(slow, fast, rtol=1e-9, atol=1e-9)


def test_user_effect_file_in_batch_path(tmp_path):
    f = tmp_path / "my_occupants.py"
    f.write_text(
        "from thermid.sim.effects import Effect, register_effect\n"
        "from thermid.sim.parameters import Parameter\n"
        "@register_effect\n"
        "def occupants_user():\n"
        "    def q(p, x, u):\n"
        "        return {'cabin_air': p['q_occ_user_W'] * u['occupants']}\n"
        "    return Effect('occupants_user', 'occupants written by a user', 'cabin_air',\n"
        "                  inputs=('occupants',), parameters=(Parameter('q_occ_user_W', 105.0, 'W', 0, 400),),\n"
        "                  heat_flow=q, sign=1, form='n q')\n"
    )
    (eff,) = load_effect_file(f)
    assert eff.origin == str(f.resolve())
    cond = TripConditions(occupants=3)
    inp = trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]).iloc[:600]
    init = initial_states(cond)
    built_in = VehicleModel().simulate(inp, initial=init, params={"C_i": np.array([3e4, 3.3e4])})
    user = VehicleModel().without_effects("occupants").with_effects("occupants_user").simulate(
        inp, initial=init, params={"C_i": np.array([3e4, 3.3e4])})
    np.testing.assert_allclose(user.outputs, built_in.outputs, rtol=1e-9, atol=1e-9)
    # the numpy twin of a built-in is usable the same way
    twin = builtin_numpy_equivalent("occupants")
    assert twin.kernel_code is None and twin.heat_flow is not None


def test_warm_start_and_cli(tmp_path):
    from typer.testing import CliRunner

    from thermid.cli import app

    r = CliRunner().invoke(app, ["simulate", "--cycle", "udds", "--ambient-c", "-10", "--out", str(tmp_path / "x")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "x" / "trip.parquet").is_file() and (tmp_path / "x" / "trip.svg").is_file()
    assert "engine-on events" in " ".join(r.output.split())
    r2 = CliRunner().invoke(app, ["simulate", "--cycle", "udds", "--ambient-c", "-10", "--out", str(tmp_path / "y")])
    assert (tmp_path / "x" / "trip.svg").read_bytes() == (tmp_path / "y" / "trip.svg").read_bytes()
    assert (tmp_path / "x" / "trip.parquet").read_bytes() == (tmp_path / "y" / "trip.parquet").read_bytes()
    assert r2.exit_code == 0


def test_trained_compressor_network_drives_the_sim(tmp_path):
    """The §3.8 network, saved with its scaling, is loaded by thermid.sim as the compressor model."""
    from thermid.ident.compressor_nn import fit_compressor_network
    from thermid.sim.compressor_net import CompressorNetwork

    cond = TripConditions(ambient_temp_degC=35.0, ghi_W_m2=700.0, start_utc="2026-07-15T17:00:00Z", warm_start=True)
    inp = trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]).iloc[:900]
    init = initial_states(cond)
    base = VehicleModel().simulate(inp, initial=init)
    names = ("ambient_temp_degC", "supply_air_temp_degC", "supply_mass_flow_kg_s", "cabin_air_temp_degC")
    p0 = base.output("compressor_power_W")[0]
    on = p0 > 0
    assert on.sum() > 200
    X = np.column_stack(
        [np.full(on.sum(), 35.0)] + [base.output(n)[0][on] for n in names[1:]])
    X[:, 0] += np.random.default_rng(0).normal(0, 0.01, on.sum())  # ambient is constant on this day
    fit = fit_compressor_network(X, p0[on], input_names=names, seed=0)
    net = CompressorNetwork.load(fit.save(tmp_path / "net"))
    withnet = VehicleModel(compressor_net=net).simulate(inp, initial=init)
    p1 = withnet.output("compressor_power_W")[0]
    Xs = np.column_stack([np.full(on.sum(), 35.0)] + [withnet.output(n)[0][on] for n in names[1:]])
    np.testing.assert_allclose(p1[on], np.clip(net.predict(Xs), 0, None), rtol=1e-12)
    assert np.all(p1[~on] == 0.0)
    e0, e1 = base.summary_dict()["compressor_energy_J"], withnet.summary_dict()["compressor_energy_J"]
    assert e1 == pytest.approx(e0, rel=0.03)


def test_hot_trip_cools_without_heating():
    """A/C operation: no heater power, the idle heater loop stays at ambient, compressor runs."""
    cond = TripConditions(ambient_temp_degC=38.0, ghi_W_m2=800.0, start_utc="2026-07-15T17:00:00Z")
    t = simulate_trip(cond).table
    assert t["heater_power_W"].max() == 0.0
    assert t["heater_loop_temp_degC"].max() <= 38.0 + 1e-9
    assert t["compressor_power_W"].mean() > 300.0
    assert t["supply_air_temp_degC"].iloc[600:].max() < 38.0


def test_trip_powertrain_comes_from_the_vehicle_file(tmp_path, monkeypatch):
    """TripConditions names its vehicle; the road load and powertrain are the
    ``powertrain_parameters`` of that vehicle.yaml (the dataclass has no defaults of its own);
    a vehicle file without the section is refused."""
    from dataclasses import fields, replace

    from thermid.errors import ConfigError
    from thermid.sim.powertrain import VehicleParams, vehicle_params

    cond = TripConditions()
    assert cond.vehicle == "volt_gen2" and cond.powertrain() == vehicle_params("volt_gen2")
    assert {f.name for f in fields(VehicleParams)} - {"name"} == set(
        vehicle_params("volt_gen2").__dict__) - {"name"}
    own = replace(vehicle_params("volt_gen2"), test_mass_kg=2000.0)
    heavy = trip_input_arrays(TripConditions(vehicle=own, duration_s=300.0))["traction_battery_power_W"]
    base = trip_input_arrays(TripConditions(duration_s=300.0))["traction_battery_power_W"]
    assert heavy.max() > base.max() * 1.05
    import shutil

    from thermid.vehicles.spec import BUILTIN_VEHICLES_DIR, ENV_VEHICLES

    folder = tmp_path / "no_powertrain_t"
    shutil.copytree(BUILTIN_VEHICLES_DIR / "volt_gen2", folder)
    text = (folder / "vehicle.yaml").read_text(encoding="utf-8")
    text = text.split("\n# Road load and powertrain")[0].replace("name: volt_gen2", "name: no_powertrain_t")
    (folder / "vehicle.yaml").write_text(text + "\n", encoding="utf-8")
    monkeypatch.setenv(ENV_VEHICLES, str(tmp_path))
    with pytest.raises(ConfigError, match=r"no_powertrain_t/vehicle.yaml: no powertrain_parameters section; add one"):
        vehicle_params("no_powertrain_t")
