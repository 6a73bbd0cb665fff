"""Testbench: truth vehicle, hidden effects, scenarios, fleet writer, end to end."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import can
import numpy as np
import pandas as pd
import pytest

from thermid.errors import ConfigError
from thermid.testbench import fleet, hidden_effects, scenarios, truth
from thermid.testbench.sensors import SensorConfig

SHORT = {
    "thermal_mass": {"lead_s": 60.0, "heat_s": 600.0, "cool_s": 300.0},
    "flow_bench": {},
    "solar_soak": {"hours": 2.0, "start_hour": 11},
    "coolant_cruise": {"duration_s": 300.0},
    "cold_mtudc": {"duration_s": 300.0},
    "catalyst": {"heat_s": 200.0, "cool_s": 200.0},
    "hot_ac": {"duration_s": 300.0},
    "anl_dyno": {"duration_s": 300.0},
}
POS = list(truth.POSITION_COLUMNS.values())


def _hashes(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _mean5(df: pd.DataFrame) -> np.ndarray:
    return df[POS].mean(axis=1).to_numpy()


# -- determinism and writing ----------------------------------------------------------
def test_same_seed_gives_byte_identical_days(tmp_path):
    for out in ("a", "b"):
        fleet.make_day(tmp_path / out, "cold_mtudc", ("infiltration",), seed=7, duration_s=200.0)
        fleet.make_day(tmp_path / out, "thermal_mass", (), seed=7, **SHORT["thermal_mass"])
    fleet.make_day(tmp_path / "c", "cold_mtudc", ("infiltration",), seed=8, duration_s=200.0)
    ha, hb, hc = _hashes(tmp_path / "a"), _hashes(tmp_path / "b"), _hashes(tmp_path / "c")
    assert len(ha) >= 14 and ha == hb
    can_file = "V01/2026-01-15_cold_mtudc_m10/can/V01_2026-01-15_cold_mtudc_m10.blf"
    assert ha[can_file] != hc[can_file]


@pytest.mark.parametrize("name", scenarios.SCENARIO_NAMES)
def test_every_scenario_builds_and_writes(tmp_path, name):
    day = scenarios.build_day(name, seed=1, vehicle="V02", **SHORT[name])
    m = day.manifest
    assert m["scenario"] == name and m["vehicle_id"] == "V02"
    assert m["test_day"].startswith(m["date"] + "_") and name.split("_")[0] in m["test_day"]
    path = fleet.make_day(tmp_path, name, seed=1, vehicle="V02", **SHORT[name])
    assert (path / "testday.yaml").is_file()
    meta = json.loads((tmp_path / "_truth" / "V02" / f"{m['test_day']}.json").read_text())
    assert meta["scenario"] == name and meta["testbench"]["seed"] == fleet.day_seed(1, "V02", meta["day"])
    if name == "flow_bench":
        assert (path / "flowbench" / "orifice_plate.csv").is_file()
        assert len(day.flowbench) == 2 * 2 * 3 * 8
    else:
        assert len(list((path / "easylog").glob("*.csv"))) == 5
        assert any((path / "can").glob("*.blf"))
        assert np.isfinite(day.truth.select_dtypes("number").to_numpy()).all()


def test_day_variants_and_unknown_names():
    assert set(scenarios.DEFAULT_DAYS.values()) <= set(scenarios.DAYS)
    assert scenarios.build_day("cold_mtudc_m4", duration_s=60).manifest["test_day"] == "2026-01-16_cold_mtudc_m4"
    assert scenarios.build_day("anl_dyno_38", duration_s=60).manifest["timezone"] == "America/Chicago"
    with pytest.raises(ConfigError, match="unknown scenario"):
        scenarios.build_day("nope")
    with pytest.raises(ConfigError, match="unknown hidden effect"):
        scenarios.build_day("cold_mtudc", effects=("nope",), duration_s=60)
    with pytest.raises(ConfigError):
        scenarios.build_day("cold_mtudc", bogus_option=1)


def test_thermal_mass_schedule_in_manifest():
    day = scenarios.thermal_mass(heater_W=800.0)
    assert day.manifest["test_heater"] == [{"start_local": "10:00:00", "end_local": "11:00:00", "power_W": 800.0}]
    assert len(day.truth) == 7500
    assert "coolant_temp_degC" not in day.truth  # vehicle-off bus
    amb = day.truth["ambient_temp_degC"]
    assert abs(amb.mean() - 20.0) < 0.5 and amb.max() - amb.min() < 0.7


# -- truth vehicle ----------------------------------------------------------------------
def test_fleet_vehicles_differ_within_spread_and_are_stable():
    f1, f2 = truth.FleetVehicle("V01").factors(), truth.FleetVehicle("V02").factors()
    assert f1 == truth.FleetVehicle("V01").factors() and f1 != f2
    for v in truth.FLEET_IDS:
        for k, f in truth.FleetVehicle(v).factors().items():
            assert abs(f - 1.0) <= truth.FLEET_SPREAD[k] + 1e-12
    p = truth.FleetVehicle("V03").parameters()
    assert p["C_i"] == pytest.approx(3.0e4 * truth.FleetVehicle("V03").factors()["C_i"])


def test_five_position_mean_follows_model_cabin_in_steady_state():
    for name, opts in (("anl_dyno_24", {}), ("cold_mtudc_m10", {}), ("thermal_mass", {})):
        tr = scenarios.build_day(name, **opts).truth
        late = tr.iloc[-600:]
        assert np.max(np.abs(_mean5(late) - late["truth_cabin_air_temp_degC"])) < 0.3, name
    tr = scenarios.build_day("cold_mtudc_m10").truth.iloc[-600:]
    # heating from face vents: head level warmer than the footwell
    assert (tr["cabin_front_head_temp_degC"] - tr["cabin_footwell_temp_degC"]).mean() > 1.0


def test_can_side_quantities():
    tr = scenarios.solar_soak(hours=3, start_hour=11, effects=("solar_glass",)).truth
    assert tr["can_solar_W_m2"].between(0, 765).all() and tr["can_solar_W_m2"].mean() > 300
    assert (tr["cabin_rear_shelf_temp_degC"] - tr["cabin_ip_temp_degC"]).iloc[-1800:].mean() > 1.0
    est = tr["can_cabin_air_temp_degC"] - tr["cabin_ip_temp_degC"]
    assert abs(est.iloc[-600:].mean() - 0.5) < 0.3  # biased, lagged IP estimate


def test_true_orifice_dp_inverts_the_iso_flow():
    from thermid.ident.orifice import orifice_mass_flow

    q = np.array([0.02, 0.06, 0.13])
    dp = scenarios.true_orifice_dp_Pa(q)
    qm, _, _ = orifice_mass_flow(dp, 0.065, 0.1023, p1_Pa=98900.0, temp_degC=21.0)
    np.testing.assert_allclose(qm, q, rtol=1e-8)
    fb = scenarios.flow_bench().flowbench
    face = fb[(fb.vent_mode == "face") & (fb.engine_on == 0) & (fb.repeat == 1)]
    assert np.all(np.diff(face["dp_Pa"]) > 0) and 10 < face["dp_Pa"].iloc[0] < face["dp_Pa"].iloc[-1] < 3000


# -- hidden effects -------------------------------------------------------------------------
def test_registry_documents_every_effect():
    need = {"solar_glass", "solar_shell", "infiltration", "ext_convection_speed", "occupants",
            "thermocouple_lag", "heater_core_fouling", "coolant_loss_blower", "miscalibrated_sensor"}
    assert need <= set(hidden_effects.HIDDEN_EFFECTS)
    for h in hidden_effects.HIDDEN_EFFECTS.values():
        assert h.description and h.signals and set(h.kinds) <= set(hidden_effects.HIDDEN_KINDS)
        json.dumps(h.to_dict())
    base = hidden_effects.BASE_FIT_EFFECTS["cabin"]
    assert "solar_glass" not in base and "solar_shell" not in base and "supply_air" in base


def _pair(name, effect, **opts):
    off = scenarios.build_day(name, **opts).truth
    on = scenarios.build_day(name, effects=(effect,), **opts).truth
    return off, on


def test_solar_effects_raise_soak_cabin_at_noon():
    opts = {"hours": 4.0, "start_hour": 10}
    off, glass = _pair("solar_soak", "solar_glass", **opts)
    _, shell = _pair("solar_soak", "solar_shell", **opts)
    noon = slice(3 * 3600 - 600, 3 * 3600)  # 12:50-13:00 local
    d_glass = (_mean5(glass) - _mean5(off))[noon].mean()
    d_shell = (_mean5(shell) - _mean5(off))[noon].mean()
    assert 3.0 < d_glass < 40.0
    assert 0.5 < d_shell < 40.0
    assert (glass["cabin_rear_shelf_temp_degC"] - off["cabin_rear_shelf_temp_degC"]).iloc[noon].mean() > d_glass


@pytest.mark.parametrize("effect", ["infiltration", "ext_convection_speed"])
def test_speed_effects_cool_the_cabin_in_the_cold(effect):
    off, on = _pair("cold_mtudc", effect, duration_s=1500.0)
    d = (_mean5(on) - _mean5(off))[-600:].mean()
    assert -10.0 < d < -0.02
    assert (on["truth_walls_temp_degC"] - off["truth_walls_temp_degC"]).iloc[-600:].mean() < 0.0


def test_occupants_warm_the_cabin():
    off, on = _pair("coolant_cruise", "occupants", duration_s=1500.0, occupants=2)
    d = (_mean5(on) - _mean5(off))[-300:].mean()
    assert 0.3 < d < 10.0


def test_heater_core_fouling_lowers_supply_air():
    off, on = _pair("cold_mtudc", "heater_core_fouling", duration_s=900.0)
    assert (on["supply_air_temp_degC"] - off["supply_air_temp_degC"]).iloc[60:].mean() < -0.5


def test_coolant_loss_blower_cools_coolant_faster():
    opts = {"duration_s": 1200.0, "fan_setting": 8.0}
    off, on = _pair("coolant_cruise", "coolant_loss_blower", **opts)
    low = scenarios.build_day("coolant_cruise", effects=("coolant_loss_blower",), duration_s=1200.0,
                              fan_setting=2.0).truth
    drop = lambda t: t["coolant_temp_degC"].iloc[0] - t["coolant_temp_degC"].iloc[-1]  # noqa: E731
    assert drop(on) > drop(off) + 0.5
    assert drop(on) > drop(low)


def _easylog(path: Path, logger: str) -> pd.DataFrame:
    from thermid.pipelines.readers.easylog import read_easylog

    d, _ = read_easylog(path / "easylog" / f"{logger}.csv", tz="America/Detroit")
    return d


def _truth_at(day: scenarios.ScenarioDay, col: str, t_utc: pd.Series) -> np.ndarray:
    t0 = day.truth["time_utc"].iloc[0]
    ts = (t_utc - t0).dt.total_seconds().to_numpy()
    return np.interp(ts, day.truth["time_s"].to_numpy(), day.truth[col].to_numpy())


def test_sensor_effects_lag_and_miscalibration(tmp_path):
    ideal = SensorConfig.ideal()
    opts = SHORT["thermal_mass"]
    day = scenarios.thermal_mass(**opts)
    p0 = fleet.make_day(tmp_path / "a", "thermal_mass", (), sensor_config=ideal, **opts)
    p1 = fleet.make_day(tmp_path / "b", "thermal_mass", ("thermocouple_lag",), sensor_config=ideal, **opts)
    p2 = fleet.make_day(tmp_path / "c", "thermal_mass", ("miscalibrated_sensor",), sensor_config=ideal, **opts)
    e0, e1, e2 = (_easylog(p, "EL-USB-TC_IP") for p in (p0, p1, p2))
    # during the heater step the lagged probe reads lower (delayed response)
    k = (e0["time_utc"] - e0["time_utc"].iloc[0]).dt.total_seconds().between(120, 400).to_numpy()
    lagdiff = (e1["temperature_degC"] - e0["temperature_degC"]).to_numpy()[k]
    assert lagdiff.mean() < -0.5
    lagged_day = scenarios.thermal_mass(effects=("thermocouple_lag",), **opts)
    est = lagged_day.truth["can_cabin_air_temp_degC"] - day.truth["can_cabin_air_temp_degC"]
    assert est.iloc[100:400].mean() < -0.5
    # miscalibrated IP sensor: 1.03 T + 1.5 K, within the 0.1 K export resolution
    true_ip = _truth_at(day, "cabin_ip_temp_degC", e2["time_utc"])
    np.testing.assert_allclose(e2["temperature_degC"], 1.03 * true_ip + 1.5, atol=0.051 + 1e-9)
    np.testing.assert_allclose(e0["temperature_degC"], true_ip, atol=0.051 + 1e-9)


# -- CAN decode ---------------------------------------------------------------------------
def test_can_log_decodes_to_truth_within_one_quantum(tmp_path):
    import cantools  # noqa: F401  (the decoder under test)

    from thermid.vehicles import load_channel_map, load_vehicle_dbc

    day = scenarios.cold_mtudc(duration_s=120.0)
    path = fleet.make_day(tmp_path, "cold_mtudc", sensor_config=SensorConfig.ideal(), duration_s=120.0)
    dbs = load_vehicle_dbc("volt_gen2")
    cmap = load_channel_map("volt_gen2")
    mask = {1: None, 2: int(cmap["buses"]["sw"]["id_mask"])}
    t0 = day.truth["time_utc"].iloc[0].value / 1e9
    ts = day.truth["time_s"].to_numpy()
    plan: dict[tuple[str, str], list] = {}
    for column, spec in cmap["channels"].items():
        if column in day.truth and column != "vent_mode":
            for src in spec["sources"]:
                plan.setdefault((src["bus"], src["message"]), []).append((column, src))
    truth_cols = {c: day.truth[c].to_numpy() for c in day.truth.columns if c in cmap["channels"]}
    checked = set()
    with can.BLFReader(next((path / "can").glob("*.blf"))) as reader:
        for msg in reader:
            ch = msg.channel + 1
            bus = {1: "hs", 2: "sw"}[ch]
            fid = msg.arbitration_id & mask[ch] if mask[ch] else msg.arbitration_id
            m = dbs[bus].get_message_by_frame_id(fid)
            if (bus, m.name) not in plan:
                continue
            dec = m.decode(msg.data, decode_choices=False)
            t = msg.timestamp - t0
            for column, src in plan[(bus, m.name)]:
                if src["signal"] not in dec:
                    continue
                sig = m.get_signal_by_name(src["signal"])
                got = float(dec[src["signal"]]) * src["scale"] + src["offset"]
                want = float(np.interp(t, ts, truth_cols[column]))
                lo, hi = sig.minimum * src["scale"] + src["offset"], sig.maximum * src["scale"] + src["offset"]
                want_c = min(max(want, lo), hi)
                quantum = abs(sig.scale * src["scale"])
                assert abs(got - want_c) <= quantum + 1e-6, (column, bus, t, got, want)
                checked.add((column, bus))
    assert {("coolant_temp_degC", "hs"), ("coolant_temp_degC", "sw"), ("vehicle_speed_m_s", "hs"),
            ("ambient_temp_degC", "sw"), ("can_cabin_air_temp_degC", "sw"),
            ("supply_air_temp_degC", "hs"), ("heater_power_W", "sw")} <= checked


# -- end to end -----------------------------------------------------------------------------
def _ingest(tmp_path, days):
    from thermid.pipelines.ingest import ingest_all
    from thermid.testbench.writers import write_day

    paths = [write_day(tmp_path / "raw", d.manifest, t, seed=5, flowbench=d.flowbench, truth_meta=d.truth_meta)
             for d, t in days]
    return ingest_all(paths, tmp_path / "lake")


def test_end_to_end_ingest_matches_truth(tmp_path):
    from thermid.pipelines import lake as lk

    cold = scenarios.cold_mtudc(duration_s=900.0)
    tm = scenarios.thermal_mass(**SHORT["thermal_mass"])
    # blower_pct capped below 100 % here: see test_full_blower_day_ingests
    cold_truth = cold.truth.assign(blower_pct=cold.truth["blower_pct"].clip(upper=99.5))
    summary = _ingest(tmp_path, [(cold, cold_truth), (tm, tm.truth)])
    assert not summary.rejected, [r.to_dict() for r in summary.rejected]
    for day in (cold, tm):
        fused = lk.read_day(tmp_path / "lake", "V01", day.manifest["test_day"])
        tu = pd.to_datetime(fused["time_utc"], utc=True)
        ts = (tu - day.truth["time_utc"].iloc[0]).dt.total_seconds().to_numpy()
        late = ts > 120
        mean_truth = np.interp(ts, day.truth["time_s"], _mean5(day.truth))
        # sensor tolerance: noise + resolution, plus probe lag (20 s) and uncorrected
        # logger clock offsets (up to 30 s) times the rate of change
        slope = np.abs(np.gradient(mean_truth, ts))
        err = np.abs(fused["cabin_air_temp_degC"].to_numpy() - mean_truth) - 50.0 * slope
        assert np.nanmedian(err[late]) < 0.3, day.manifest["scenario"]
        assert np.nanpercentile(err[late], 95) < 0.6, day.manifest["scenario"]
        if "coolant_temp_degC" in day.truth:
            cool = np.interp(ts, day.truth["time_s"], day.truth["coolant_temp_degC"])
            assert np.nanmax(np.abs(fused["coolant_temp_degC"].to_numpy() - cool)[late]) < 1.5
        else:
            assert fused["coolant_temp_degC"].isna().all()  # vehicle-off bus


def test_full_blower_day_ingests(tmp_path):
    cold = scenarios.cold_mtudc(duration_s=120.0)
    assert cold.truth["blower_pct"].max() == 100.0
    summary = _ingest(tmp_path, [(cold, cold.truth)])
    # the DBC value at full blower is 255 * 0.392157 = 100.000035 %: the schema allows it
    assert not summary.rejected, json.dumps([r.to_dict() for r in summary.rejected])


def test_truth_fuel_rate_is_the_mean_over_each_second(monkeypatch):
    # the truth engine stops on its 0.5 s sub-steps; the logged rate must carry the fuel
    # of each second, not the sample at its start held over it
    import thermid.testbench.scenarios as scen
    from thermid.sim.geometry import GASOLINE_LHV_J_KG
    from thermid.testbench.truth import simulate_truth

    seen = {}

    def spy(model, inputs, **kw):
        seen.update(model=model, inputs=inputs, kw=kw)
        return simulate_truth(model, inputs, **kw)

    monkeypatch.setattr(scen, "simulate_truth", spy)
    day = scen.cold_mtudc(duration_s=1500)
    frame, summary = simulate_truth(seen["model"], seen["inputs"], **seen["kw"])
    held = seen["model"].simulate(seen["inputs"], dt_s=1.0, n_sub=2, initial=seen["kw"]["initial"])
    ref = held.frame()
    # every state and power at the whole seconds is the 1 s, 2-sub-step run's
    for c in ref.columns.drop("fuel_rate_kg_s"):
        np.testing.assert_allclose(frame[c], ref[c], rtol=0, atol=1e-9, err_msg=c)
    # and so are the trip summaries, the comfort window's included (it opened at
    # 2 t_warmup with 2 sub-steps before the kernel took t_warmup per sample)
    assert summary == pytest.approx(held.summary_dict(), rel=1e-12, abs=1e-12)
    fuel_J = float(frame["fuel_rate_kg_s"].sum()) * GASOLINE_LHV_J_KG
    held_J = float(ref["fuel_rate_kg_s"].sum()) * GASOLINE_LHV_J_KG
    assert fuel_J == pytest.approx(summary["fuel_energy_J"], rel=1e-12)
    assert held.summary_dict()["engine_on_events"] >= 1
    assert held_J > summary["fuel_energy_J"] * (1 + 1e-4)  # the held sample over-counts a stop
    np.testing.assert_allclose(day.truth["fuel_rate_kg_s"], frame["fuel_rate_kg_s"], rtol=0, atol=0)


def test_comfort_window_opens_at_the_warm_up_time_whatever_the_sub_steps():
    from thermid.sim.model import VehicleModel

    n = 1200
    u = {"ambient_temp_degC": np.full(n, -5.0), "vehicle_speed_m_s": np.full(n, 10.0),
         "vehicle_on": np.ones(n), "setpoint_degC": np.full(n, 22.0)}
    model = VehicleModel(control="integrated")
    mins = []
    for n_sub in (1, 2, 4):
        res = model.simulate(u, dt_s=1.0, n_sub=n_sub, t_warmup_s=600.0)
        cabin = res.frame()["cabin_air_temp_degC"].to_numpy()
        mins.append((res.summary_dict()["cabin_min_after_warmup_degC"], cabin[600:].min()))
    for got, rec in mins:
        # the summary sees the sub-steps too, so its minimum is at most the recorded one,
        # and within the cabin's change over one second of it
        assert rec - 0.05 <= got <= rec + 1e-12, mins
