"""The volt_gen2 DBCs: strict load, and every GM signal identical to GM's public DBCs."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest

from thermid.vehicles import load_channel_map, load_vehicle_dbc, vehicle_dir

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
GM = REALDATA / "dbc_gm"
SW_MASK = 0x03FFE000

# (our message, signal) -> GM file holding the original
SW_SIGNALS = [
    ("Outside_Air_Temperature_LS", "OtsAirTmp"),
    ("Alarm_2_Request_LS", "EstBulkIntAirTmp"),
    ("Rear_Window_Defog_Inhibit", "IPSnsrRwSolrInt"),
    ("Climate_Control_Basic_Status_LS", "ClmCntFrBlwFnSp"),
    ("Coolant_Heater_Status_LS", "ClntHtrElecPwr"),
    ("Climate_Control_Status_LS", "ClmCntCmpPwrUsdClc"),
    ("Analog_Values_Slow_LS", "EngCltTmp"),
    ("Engine_Information_1_LS", "EngSpd"),
    ("Vehicle_Speed_Information", "VehSpdAvgDrvn"),
    ("Fuel_Information", "FlInjRlCt"),
]
HS_POWERTRAIN_SIGNALS = [
    ("ECMEngineCoolantTemp", "EngineCoolantTemp"),
    ("ECMEngineStatus", "EngineRPM"),
    ("ECMVehicleSpeed", "VehicleSpeed"),
    ("BECMBatteryVoltageCurrent", "HVBatteryVoltage"),
    ("BECMBatteryVoltageCurrent", "HVBatteryCurrent"),
]
HS_HV_SIGNALS = [("Battery_temp", s) for s in ["Switch", *[f"Temp_{c}" for c in "ABCDEFGHI"]]]
PROJECT_MESSAGES = [
    "TID_CatalystTemp",
    "TID_HeaterCoreInletTemp",
    "TID_SupplyAirTemp",
    "TID_VentMode",
    "TID_BatterySOC",
    "TID_FuelRate",
]


def _needs_gm():
    if not GM.is_dir():
        pytest.skip(f"GM reference DBCs not found at {GM} (shared/realdata is absent in a fresh clone)")


@pytest.fixture(scope="module")
def ours():
    return load_vehicle_dbc("volt_gen2")


@pytest.fixture(scope="module")
def gm_lowspeed():
    _needs_gm()
    return cantools.database.load_file(GM / "gm_global_a_lowspeed_1818125.dbc", strict=False)


@pytest.fixture(scope="module")
def gm_powertrain():
    _needs_gm()
    text = (GM / "gm_global_a_powertrain_generated.dbc").read_text(encoding="latin-1")
    # opendbc's generated file has a dangling VAL_ for a signal that no longer exists
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("VAL_ 715 GasRegenCmdActiveInv"))
    return cantools.database.load_string(text, database_format="dbc", strict=True)


@pytest.fixture(scope="module")
def gm_hv():
    _needs_gm()
    return cantools.database.load_file(GM / "gm_global_a_high_voltage_management.dbc", strict=True)


def _same_layout(a, b):
    for attr in ("start", "length", "byte_order", "is_signed", "scale", "offset"):
        assert getattr(a, attr) == getattr(b, attr), f"{a.name}.{attr}: {getattr(a, attr)} != {getattr(b, attr)}"
    assert a.is_multiplexer == b.is_multiplexer
    assert (a.multiplexer_ids or None) == (b.multiplexer_ids or None)


def test_dbcs_load_strict():
    folder = vehicle_dir("volt_gen2")
    for name in ("volt_gen2_hs.dbc", "volt_gen2_sw.dbc"):
        db = cantools.database.load_file(folder / name, strict=True)
        assert db.messages


def test_sw_ids_are_extended_pid_frames(ours):
    for msg in ours["sw"].messages:
        assert msg.is_extended_frame
        assert msg.frame_id & ~SW_MASK == 0, f"{msg.name}: frame id must hold only PID<<13"
    for msg in ours["hs"].messages:
        assert not msg.is_extended_frame and msg.frame_id < 0x800


@pytest.mark.parametrize(("message", "signal"), SW_SIGNALS)
def test_sw_signal_matches_gm(ours, gm_lowspeed, message, signal):
    mine = ours["sw"].get_message_by_name(message)
    gm = gm_lowspeed.get_message_by_name(message)
    assert mine.frame_id & SW_MASK == gm.frame_id & SW_MASK
    assert mine.frame_id == gm.frame_id and mine.is_extended_frame == gm.is_extended_frame
    assert mine.length == gm.length
    _same_layout(mine.get_signal_by_name(signal), gm.get_signal_by_name(signal))


@pytest.mark.parametrize(("message", "signal"), HS_POWERTRAIN_SIGNALS)
def test_hs_signal_matches_gm_powertrain(ours, gm_powertrain, message, signal):
    mine = ours["hs"].get_message_by_name(message)
    gm = gm_powertrain.get_message_by_name(message)
    assert (mine.frame_id, mine.length, mine.is_extended_frame) == (gm.frame_id, gm.length, gm.is_extended_frame)
    _same_layout(mine.get_signal_by_name(signal), gm.get_signal_by_name(signal))


@pytest.mark.parametrize(("message", "signal"), HS_HV_SIGNALS)
def test_hs_signal_matches_gm_hv_management(ours, gm_hv, message, signal):
    mine = ours["hs"].get_message_by_name(message)
    gm = gm_hv.get_message_by_name(message)
    assert (mine.frame_id, mine.length) == (gm.frame_id, gm.length)
    _same_layout(mine.get_signal_by_name(signal), gm.get_signal_by_name(signal))


def test_only_documented_signals(ours):
    """Every signal is either copied from GM (listed above) or a commented project signal."""
    listed = {(m, s) for m, s in SW_SIGNALS + HS_POWERTRAIN_SIGNALS + HS_HV_SIGNALS}
    for bus, db in ours.items():
        for msg in db.messages:
            for sig in msg.signals:
                if (msg.name, sig.name) in listed:
                    continue
                assert msg.name in PROJECT_MESSAGES, f"{bus}.{msg.name}.{sig.name} is neither GM nor project"
                assert sig.comment, f"project signal {msg.name}.{sig.name} lacks a CM_ comment"
    for name in PROJECT_MESSAGES:
        msg = ours["hs"].get_message_by_name(name)
        assert msg.comment and msg.comment.startswith("Project message")


def test_project_ids_free_in_gm(ours, gm_powertrain, gm_hv):
    gm_ids = {m.frame_id for m in gm_powertrain.messages} | {m.frame_id for m in gm_hv.messages}
    for name in PROJECT_MESSAGES:
        assert ours["hs"].get_message_by_name(name).frame_id not in gm_ids


def test_readme_documents_project_messages():
    text = (vehicle_dir("volt_gen2") / "README.md").read_text(encoding="utf-8")
    for name in PROJECT_MESSAGES:
        assert name in text


def test_channel_map_conversions(ours):
    cmap = load_channel_map("volt_gen2")
    assert cmap["buses"]["sw"]["id_mask"] == SW_MASK and cmap["buses"]["hs"]["id_mask"] is None
    ch = cmap["channels"]

    def src(channel, bus):
        return next(s for s in ch[channel]["sources"] if s["bus"] == bus)

    assert src("heater_power_W", "sw")["scale"] == 1000.0
    assert src("compressor_power_W", "sw")["scale"] == 1000.0
    assert src("vehicle_speed_m_s", "sw")["scale"] == pytest.approx(1 / 3.6)
    assert src("vehicle_speed_m_s", "hs")["scale"] == pytest.approx(0.44704)
    assert src("soc_frac", "hs")["scale"] == 0.01
    for channel in ("coolant_temp_degC", "engine_speed_rpm", "vehicle_speed_m_s"):
        assert {s["bus"] for s in ch[channel]["sources"]} == {"hs", "sw"}
        assert ch[channel]["preferred"] == ch[channel]["sources"][0]["bus"]
    # every message used by a channel has a period and single-wire ones a priority and source
    for bus, msgs in cmap["messages"].items():
        for name, spec in msgs.items():
            assert spec["period_s"] > 0
            if bus == "sw":
                assert 0 <= spec["priority"] <= 7 and 0 <= spec["source"] <= 0x1FFF
                ours["sw"].get_message_by_name(name)
