"""Vehicles as data: vehicle.yaml validation and search path, the Volt's values read from its
file, the PTC air-heater effect (numpy = compiled), per-member geometry, the heater-path
refusal, ``thermid vehicle new/check`` and the battery-electric testbench fleet."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.errors import ConfigError, VehicleSpecError
from thermid.ident.cabin import ThermalMassFitter
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.geometry import vehicle_geometry
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.model import VehicleModel, vehicle_effects
from thermid.testbench.bev import BEV_MODEL, PTC_STAGE_W, bev_day, make_bev_sample
from thermid.vehicles.spec import BUILTIN_VEHICLES_DIR, load_vehicle, read_vehicle_file
from thermid.vehicles.template import vehicle_template


def _cli(*args, code: int = 0) -> str:
    r = CliRunner().invoke(app, [str(a) for a in args])
    assert r.exit_code == code, (r.output, r.exception)
    return " ".join(r.output.split())


# ----------------------------------------------------------------------------- the Volt
def test_volt_values_come_from_its_vehicle_file():
    spec = load_vehicle("volt_gen2")
    assert spec.folder == BUILTIN_VEHICLES_DIR / "volt_gen2"
    # the layout defaults are the default vehicle's data
    assert ALL_PARAMETERS["A_shell_m2"].value == 6.82 and not ALL_PARAMETERS["A_shell_m2"].vary
    assert ALL_PARAMETERS["A_mass_m2"].value == 8.31
    assert ALL_PARAMETERS["Q_aux_W"].value == 400.0 and ALL_PARAMETERS["q_occupant_W"].value == 105.0
    g = vehicle_geometry("volt_gen2")
    assert g.glass_area_m2 == pytest.approx(1.26 + 1.0 + 0.71, abs=1e-12)
    m = VehicleModel.for_vehicle("volt_gen2")
    assert m.effects == VehicleModel().effects
    assert m.parameters == VehicleModel().parameters
    assert m.blower.flows_m3_s == VehicleModel().blower.flows_m3_s


def test_bev_model_has_no_engine_coolant_or_catalyst():
    spec = load_vehicle(BEV_MODEL)
    effs = vehicle_effects(spec)
    assert "ptc_air" in effs and "supply_air" not in effs
    assert not {"fuel_heat", "coolant_loss", "heater_core_draw", "heater_to_coolant",
                "catalyst_cooldown"} & set(effs)
    m = VehicleModel.for_vehicle(spec, control="prescribed")
    assert m.parameters["A_shell_m2"].value == 6.7 and m.parameters["Q_aux_W"].value == 250.0
    assert (m.parameters["eta_ptc"].value, m.parameters["eta_ptc"].min) == (0.92, 0.3)
    with pytest.raises(ConfigError, match="no blower curve .* use control='prescribed'"):
        VehicleModel.for_vehicle(spec)


# ----------------------------------------------------------------------------- effects
def _prescribed_inputs(n: int = 600) -> dict[str, np.ndarray]:
    t = np.arange(n, dtype=float)
    return {"ambient_temp_degC": np.full(n, -5.0), "vehicle_speed_m_s": 10.0 + 5.0 * np.sin(t / 60.0),
            "heater_power_W": np.where(t < 300, 5000.0, 1500.0), "occupants": np.ones(n)}


def test_ptc_numpy_path_equals_compiled_and_heats_by_eta_p():
    effs = vehicle_effects(load_vehicle(BEV_MODEL), cabin_only=True)
    fast = VehicleModel.for_vehicle(BEV_MODEL, effects=effs, control="prescribed")
    slow = VehicleModel.for_vehicle(BEV_MODEL, effects=effs, control="prescribed",
                                    python_effects=("ptc_air",))
    init = {"cabin_air_temp_degC": -5.0, "interior_mass_temp_degC": -5.0, "walls_temp_degC": -5.0}
    params = {"eta_ptc": np.array([0.8, 0.95])}
    a = fast.simulate(_prescribed_inputs(), initial=init, params=params).outputs
    b = slow.simulate(_prescribed_inputs(), initial=init, params=params).outputs
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9)
    # one Euler step from a uniform -5 degC cabin: only ptc, aux and the occupant heat the air
    c_i = fast.parameters["C_i"].value
    dt = (a[:, 1, 0] - a[:, 0, 0]) * c_i
    np.testing.assert_allclose(dt, np.array([0.8, 0.95]) * 5000.0 + 250.0 + 105.0, rtol=1e-9)


def test_ptc_in_the_lane_blocks_equals_members_alone():
    """Integrated control, members that share nothing (the lane blocks of the batch kernel):
    with ptc_air on, each member's summaries equal a run of its own, and the PTC path heats."""
    from thermid.sim.trip import TripConditions, initial_states, trip_input_arrays

    cond = TripConditions(ambient_temp_degC=-8.0, start_utc="2026-01-15T17:00:00Z")
    cols = {k: v[:900] for k, v in trip_input_arrays(cond).items() if k not in ("time_s", "ghi_W_m2")}
    init = initial_states(cond)
    model = VehicleModel().with_effects("ptc_air")
    c_i = np.linspace(2.5e4, 3.5e4, 9)
    params = {"C_i": c_i, "eta_ptc": np.linspace(0.5, 1.0, 9)}
    batch = model.simulate_trips([cols], params=params, initial=[init], t_warmup_s=300.0)[0]
    for j in (0, 4, 8):
        alone = model.simulate(cols, params={"C_i": c_i[j], "eta_ptc": params["eta_ptc"][j]},
                               initial=init, record=False, t_warmup_s=300.0).summary[0]
        np.testing.assert_array_equal(batch[j], alone)
    base = VehicleModel().simulate_trips([cols], params={"C_i": c_i}, initial=[init], t_warmup_s=300.0)[0]
    k = list(model.simulate(cols, initial=init, record=False).summary_names).index("cabin_max_after_warmup_degC")
    assert np.all(batch[:, k] > base[:, k])


def test_geometry_areas_are_per_member_parameters():
    inp = _prescribed_inputs(300)
    init = {"cabin_air_temp_degC": 20.0, "interior_mass_temp_degC": 25.0, "walls_temp_degC": 10.0}
    areas = {"A_shell_m2": np.array([6.82, 3.0]), "A_mass_m2": np.array([8.31, 4.0])}
    effs = ("conv_air_wall", "rad_mass_wall", "rad_wall_sky", "ext_convection_speed")
    fast = VehicleModel(effects=effs, control="prescribed").simulate(inp, initial=init, params=areas)
    slow = VehicleModel(effects=effs, control="prescribed",
                        python_effects=("rad_mass_wall", "rad_wall_sky", "ext_convection_speed")
                        ).simulate(inp, initial=init, params=areas)
    np.testing.assert_allclose(slow.outputs, fast.outputs, rtol=1e-9, atol=1e-9)
    tw = fast.output("walls_temp_degC")
    assert abs(tw[0, -1] - tw[1, -1]) > 0.5  # the areas reach the kernel per member


# ----------------------------------------------------------------------------- heat paths
def _frame(n: int = 600, **cols) -> pd.DataFrame:
    t = np.arange(n, dtype=float)
    base = {"time_s": t, "ambient_temp_degC": np.full(n, -5.0), "cabin_air_temp_degC": np.linspace(-5, 15, n),
            "vehicle_speed_m_s": np.full(n, 10.0), "heater_power_W": np.full(n, 4000.0),
            "supply_air_temp_degC": np.full(n, 45.0)}
    return pd.DataFrame({**base, **cols})


def _cabin_replay(frame: pd.DataFrame, day_id: str, effects=CABIN_EFFECTS_DEFAULT):
    fitter = ThermalMassFitter(effects=effects, sky_temp="swinbank")
    return fitter.replay(fitter.make_problem(frame, day_id=day_id))


def test_heater_power_reaching_no_node_is_refused():
    with pytest.raises(ConfigError, match=r"channel heater_power_W logs 4000 W .* 100% of that heat "
                                          r"reaches no node.*switch on ptc_air"):
        _cabin_replay(_frame(), "E01/d")
    # the PTC path takes it; a measured flow gives the supply-air path
    p = _cabin_replay(_frame(), "E01/d", effects=CABIN_EFFECTS_DEFAULT + ("ptc_air",))
    assert p.inputs["heater_power_W"].max() == 4000.0
    q = _cabin_replay(_frame(supply_air_flow_kg_s=np.full(600, 0.07)), "E01/d")
    np.testing.assert_allclose(q.inputs["supply_mass_flow_kg_s"], 0.07)
    # an all-NaN flow column (a fused day of a car without the channel) leaves the blower curve
    r = _cabin_replay(_frame(supply_air_flow_kg_s=np.full(600, np.nan),
                             blower_pct=np.full(600, 50.0)), "V01/d")
    assert 0.04 < r.inputs["supply_mass_flow_kg_s"].min() < 0.08


# ----------------------------------------------------------------------------- files
def _write(tmp_path, text: str):
    d = tmp_path / "my_car"
    d.mkdir(exist_ok=True)
    (d / "vehicle.yaml").write_text(text, encoding="utf-8")
    return d / "vehicle.yaml"


@pytest.mark.parametrize("edit, field, fix", [
    (("  air_volume_m3: 2.7", "  air_volume_m3: -2.7"), "cabin.air_volume_m3", "give a value greater than 0"),
    (("  battery: true", "  battery: true\n  radiator: true"), "nodes.radiator", "remove it or correct its spelling"),
    (("  occupant_W: 105.0", "  occupant_w: 105.0"), "loads.occupant_W", "add it"),
    (("powertrain: bev", "powertrain: diesel"), "powertrain", "use 'phev', 'bev', 'hev' or 'ice'"),
    (("flow: none", "flow: curve"), "blower", "correct the value"),
    (("name: my_car", "name: other_car"), "name", "make them equal"),
])
def test_malformed_vehicle_yaml_one_line_error(tmp_path, edit, field, fix):
    text = vehicle_template("my_car")
    assert edit[0] in text
    path = _write(tmp_path, text.replace(edit[0], edit[1], 1))
    with pytest.raises(VehicleSpecError) as exc:
        read_vehicle_file(path)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{path}: field {field}:") and f"fix: {fix}" in msg


def test_unknown_prior_named_with_a_suggestion(tmp_path):
    path = _write(tmp_path, vehicle_template("my_car").replace("  eta_ptc: {value", "  eta_pt: {value"))
    out = _cli("vehicle", "check", "my_car", "--vehicles-dir", tmp_path, code=2)
    assert out == (f"error: {path}: field parameters.eta_pt: unknown parameter; fix: use a model "
                   "parameter (did you mean eta_ptc?)")


def test_vehicle_new_then_check_and_search_order(tmp_path, monkeypatch):
    out = _cli("vehicle", "new", "my_car", "--vehicles-dir", tmp_path)
    assert out.startswith(f"wrote {tmp_path / 'my_car' / 'vehicle.yaml'}")
    _cli("vehicle", "new", "my_car", "--vehicles-dir", tmp_path, code=2)  # no silent overwrite
    assert load_vehicle("my_car", tmp_path).heater_kinds() == ("ptc_air",)
    # THERMID_VEHICLES is searched before the built-in folder: a user's volt_gen2 wins
    user = tmp_path / "env"
    (user / "volt_gen2").mkdir(parents=True)
    (user / "volt_gen2" / "vehicle.yaml").write_text(vehicle_template("volt_gen2"))
    monkeypatch.setenv("THERMID_VEHICLES", str(user))
    assert load_vehicle("volt_gen2").folder == user / "volt_gen2"
    monkeypatch.delenv("THERMID_VEHICLES")
    assert load_vehicle("volt_gen2").folder == BUILTIN_VEHICLES_DIR / "volt_gen2"
    with pytest.raises(ConfigError, match="unknown vehicle 'nope'.*found: .*bev_compact"):
        load_vehicle("nope")


def test_vehicle_check_output_volt():
    out = _cli("vehicle", "check", "volt_gen2")
    assert "volt_gen2/vehicle.yaml: valid" in out and "supply flow curve" in out
    for row in ("identifiable │ heater core (eps-NTU, §3.6) │ UA_core_W_K │ heater_core_inlet_temp_degC",
                "identifiable │ engine coolant (Eq. (3.13))",
                "identifiable │ catalyst (Eq. (3.21)-(3.22))",
                "not applicable │ PTC air heater / heat pump │ eta_ptc │ no ptc_air or heat_pump heater",
                "identifiable │ solar absorptivities (Eq. (3.9)-(3.10)) │ alpha_w, alpha_m │ ghi_W_m2"):
        assert row in out, row
    assert out.endswith("10 identifiable, 0 not identifiable, 1 fixed, 1 not applicable")


def test_vehicle_check_output_bev():
    out = _cli("vehicle", "check", BEV_MODEL)
    assert "heaters ptc_air; supply flow none" in out
    for row in ("identifiable │ PTC air heater │ eta_ptc │ heater_power_W, cabin_air_temp_degC",
                "not applicable │ supply air (Eq. (3.4)) │ │ blower.flow none",
                "not identifiable │ solar absorptivities (Eq. (3.9)-(3.10)) │ alpha_w, alpha_m │ missing ghi_W_m2",
                "not applicable │ engine coolant (Eq. (3.13)) │ C_cool, alpha_fuel │ no engine coolant loop",
                "not applicable │ catalyst (Eq. (3.21)-(3.22)) │ C_cat │ no catalyst",
                "not identifiable │ traction battery (§3.5) │ C_batt, UA_batt, R_batt_ohm │ missing hv_battery_temp_degC"):
        assert row in out, row
    assert out.endswith("4 identifiable, 2 not identifiable, 1 fixed, 5 not applicable")


# ----------------------------------------------------------------------------- BEV fleet
def test_bev_day_heater_is_staged_and_bounded():
    d = bev_day("cold_drive_m10", "E01", duration_s=900)
    p = d.truth["heater_power_W"].to_numpy()
    assert p[:60].max() == 0.0 and p.max() == 5500.0  # climate control starts after 1 min
    np.testing.assert_array_equal(np.mod(p, PTC_STAGE_W), 0.0)
    ti = d.truth["truth_cabin_air_temp_degC"].to_numpy()
    assert ti[0] == -10.0 and 15.0 < ti[-1] < 26.0
    assert d.meta["model"]["effects"] == list(vehicle_effects(load_vehicle(BEV_MODEL), cabin_only=True))


def test_bev_sample_is_deterministic(tmp_path):
    def digest(root):
        return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file()}
    a = make_bev_sample(tmp_path / "a", seed=2, vehicles=("E01",), days=("cold_drive_0",), duration_s=300)
    make_bev_sample(tmp_path / "b", seed=2, vehicles=("E01",), days=("cold_drive_0",), duration_s=300)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    raw = a[0].csv_path.read_bytes()
    assert b";Heizleistung [kW];" in raw and "Temp. Innen [\u00b0C]".encode("latin-1") in raw
    assert b"T_cabin;T_cabin ;" in raw


def test_make_sample_cli_writes_the_bev_fleet(tmp_path):
    out = _cli("testbench", "make-sample", "--vehicle", BEV_MODEL, "--vehicles", "E02",
               "--scenarios", "cold_drive_0", "--out", tmp_path)
    assert "E02 │ cold_drive_0 │ Fahrt_cold_drive_0.csv │ 0.38 │ yes" in out
    assert "1 trips written" in out
    assert (tmp_path / "E02" / "Fahrt_cold_drive_0.mapping.yaml").is_file()
    assert (tmp_path / "_truth" / "E02" / "cold_drive_0.parquet").is_file()
    _cli("testbench", "make-sample", "--vehicle", "nope", "--out", tmp_path, code=2)


@pytest.fixture(scope="module")
def bev_lake(tmp_path_factory):
    import yaml

    root = tmp_path_factory.mktemp("bev")
    trips = make_bev_sample(root / "export", seed=1, vehicles=("E01",),
                            days=("cold_drive_m10", "ready_soak_m5"), duration_s=1500)
    out = _cli("import", *[t.csv_path for t in trips], "--mapping", trips[0].mapping_path,
               "--vehicle", BEV_MODEL, "--vehicle-id", "E01", "--out", root / "raw",
               "--occupants", 1)  # the driver: what the user knows about the trip
    assert "(1500 rows" in out
    keys = []
    for d in sorted((root / "raw" / "E01").iterdir()):
        assert yaml.safe_load((d / "testday.yaml").read_text())["occupants"] == 1
        assert "1 ingested, 0 skipped, 0 rejected" in _cli("ingest", d, "--lake", root / "lake")
        keys.append(("E01", d.name))
    return root, trips, keys


def test_bev_logger_trips_fit_the_ptc_efficiency(bev_lake):
    import json

    from thermid.ident.cabin import ThermalMassFitter, lake_problems
    from thermid.ident.model_file import cabin_fitter_keywords

    root, trips, keys = bev_lake
    spec = load_vehicle(BEV_MODEL)
    kw = cabin_fitter_keywords(None, vehicle=spec)  # what `thermid fit cabin --vehicle` uses
    assert kw["free"] == ("C_i", "C_m", "C_w", "UA_ew", "eta_ptc")
    assert kw["effects"] == vehicle_effects(spec, cabin_only=True)
    assert kw["fixed_values"] == spec.parameter_values()
    fitter = ThermalMassFitter(**kw, vary_initial_states=True, sky_temp="swinbank")
    probs = lake_problems(fitter, root / "lake", keys)
    assert probs[0].inputs["heater_power_W"].max() == 5500.0  # the 40 kW spike is masked
    with pytest.warns(Warning):  # T_m0 and T_w0 of a day are strongly correlated (flagged)
        fitter.fit(probs)
    truth = json.loads((root / "export" / "_truth" / "E01" / "cold_drive_m10.json").read_text())
    eta = fitter.result_.parameters["eta_ptc"]
    lo, hi = eta.ci95
    assert lo <= truth["truth_parameters"]["eta_ptc"] <= hi
    assert (hi - lo) / eta.value < 0.01
    assert eta.value == pytest.approx(truth["truth_parameters"]["eta_ptc"], rel=3e-3)
    c_i = fitter.result_.parameters["C_i"].value
    assert c_i == pytest.approx(truth["truth_parameters"]["C_i"], rel=0.01)


def test_import_writes_site_and_heading_when_given(tmp_path):
    import yaml

    trips = make_bev_sample(tmp_path / "export", seed=4, vehicles=("E01",), days=("cold_drive_0",),
                            duration_s=120)
    args = ["import", trips[0].csv_path, "--mapping", trips[0].mapping_path, "--vehicle",
            BEV_MODEL, "--vehicle-id", "E01", "--out", tmp_path / "raw"]
    _cli(*args, "--site", "52.52,13.40,34,Berlin", "--heading-deg", 90)
    m = yaml.safe_load(next((tmp_path / "raw" / "E01").glob("*/testday.yaml")).read_text())
    assert m["site"] == {"name": "Berlin", "latitude_deg": 52.52, "longitude_deg": 13.4,
                         "altitude_m": 34.0}
    assert m["heading_deg"] == 90.0 and "occupants" not in m
    assert m["notes"].endswith("; set-point, occupants unknown")
    r = CliRunner().invoke(app, [str(a) for a in args] + ["--site", "Berlin", "--overwrite"])
    assert r.exit_code == 1
    assert r.output.strip() == ("error: --site 'Berlin': give 'LAT,LON[,ALT_M[,NAME]]' (degrees, "
                                "metres), e.g. '52.52,13.40,34,Berlin'")


def test_bev_truth_takes_simulator_hidden_effects_only():
    d = bev_day("cold_drive_0", "E01", duration_s=300, hidden=("infiltration",))
    base = bev_day("cold_drive_0", "E01", duration_s=300)
    assert d.meta["hidden_effects"] == ["infiltration"] and "infiltration" in d.meta["model"]["effects"]
    assert d.meta["truth_parameters"]["k_inf_kg_m"] == 0.002
    # more heat lost at speed in the cold: the controller heats more for the same cabin
    assert d.truth["heater_power_W"].sum() > base.truth["heater_power_W"].sum()
    with pytest.raises(ConfigError, match="hidden effect 'thermocouple_lag' is of kind sensor, "
                                          "which the bev_compact truth cannot carry; use one of "
                                          ".*infiltration"):
        make_bev_sample("unused", hidden=("thermocouple_lag",))
