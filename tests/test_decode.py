"""Tests of the vectorised DBC decoder: exact agreement with cantools, errors, real files."""

from __future__ import annotations

import re
from pathlib import Path

import cantools
import numpy as np
import pytest
from cantools.database.utils import create_encode_decode_formats, decode_data

from thermid.errors import DecodeError, ReaderError
from thermid.pipelines.decode import decode_frames, load_dbc
from thermid.pipelines.readers import CanFrames, read_can_log

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
DBC_GM = REALDATA / "dbc_gm"

DBC_TEXT = """VERSION ""

NS_ :

BS_:

BU_: ECU

BO_ 256 Intel: 8 ECU
 SG_ U16 : 0|16@1+ (0.25,0) [0|0] "rpm" ECU
 SG_ S12 : 16|12@1- (0.1,-5) [0|0] "degC" ECU
 SG_ U1 : 28|1@1+ (1,0) [0|0] "" ECU
 SG_ S3 : 29|3@1- (2,1) [0|0] "" ECU
 SG_ U32 : 32|32@1+ (1,0) [0|0] "" ECU

BO_ 257 Motorola: 8 ECU
 SG_ M8 : 7|8@0+ (0.5,-40) [0|0] "degC" ECU
 SG_ M12 : 15|12@0- (0.01,0) [0|0] "kW" ECU
 SG_ M13 : 19|13@0+ (1,0) [0|0] "" ECU
 SG_ M31 : 38|31@0- (1e-3,0) [0|0] "" ECU

BO_ 258 Floats: 8 ECU
 SG_ F32 : 0|32@1- (1,0) [0|0] "" ECU
 SG_ F32B : 39|32@0- (2,1) [0|0] "" ECU

BO_ 259 Whole64: 8 ECU
 SG_ L64 : 0|64@1+ (1,0) [0|0] "" ECU

BO_ 260 Whole64BE: 8 ECU
 SG_ B64 : 7|64@0- (1,0) [0|0] "" ECU

BO_ 261 Odd5: 5 ECU
 SG_ A : 4|20@1+ (0.5,0) [0|0] "" ECU
 SG_ B : 39|8@0+ (1,0) [0|0] "" ECU

BO_ 2147484160 Ext: 8 ECU
 SG_ E : 0|8@1+ (1,100) [0|0] "V" ECU

BO_ 300 Mux: 8 ECU
 SG_ Sel M : 0|8@1+ (1,0) [0|0] "" ECU
 SG_ A1 m1 : 8|16@1+ (0.5,0) [0|0] "V" ECU
 SG_ Sub m2M : 8|8@1+ (1,0) [0|0] "" ECU
 SG_ B5 m5 : 16|16@1- (1,0) [0|0] "" ECU
 SG_ C6 m6 : 16|8@1+ (1,0) [0|0] "" ECU
 SG_ Plain : 56|8@1+ (1,0) [0|0] "" ECU

BO_ 301 FdLong: 64 ECU
 SG_ X : 60|20@1+ (1,0) [0|0] "" ECU
 SG_ Y : 130|60@1- (1,0) [0|0] "" ECU
 SG_ Z : 250|63@0+ (0.5,0) [0|0] "" ECU
 SG_ W : 500|12@0- (1,0) [0|0] "" ECU
 SG_ D : 320|64@1- (1,0) [0|0] "" ECU
 SG_ V : 389|62@1+ (1,0) [0|0] "" ECU

SIG_VALTYPE_ 258 F32 : 1;
SIG_VALTYPE_ 258 F32B : 1;
SG_MUL_VAL_ 300 B5 Sub 5-5;
SG_MUL_VAL_ 300 C6 Sub 6-7;
SG_MUL_VAL_ 300 Sub Sel 2-2;
"""


def _db():
    return cantools.database.load_string(DBC_TEXT, database_format="dbc", strict=False)


def _frames_for(db, n_per: int, seed: int = 0, channel: int = 1,
                mux_bias: bool = False) -> CanFrames:
    """Random payloads for every message (zero past its length), interleaved in time."""
    rng = np.random.default_rng(seed)
    ids, lengths, data = [], [], []
    for msg in db.messages:
        d = rng.integers(0, 256, (n_per, 64), dtype=np.uint8)
        d[:, msg.length:] = 0
        if mux_bias and msg.name == "Mux":
            d[:, 0] = rng.choice([1, 2, 2, 3], n_per)
            d[:, 1] = rng.choice([5, 6, 7, 9], n_per)
        ids += [msg.frame_id] * n_per
        lengths += [msg.length] * n_per
        data.append(d)
    n = len(ids)
    perm = rng.permutation(n)
    return CanFrames.from_columns(
        n, metadata={"path": "synthetic.blf"}, timestamp_s=np.arange(n) * 1e-3,
        arbitration_id=np.array(ids)[perm], length=np.array(lengths)[perm],
        dlc=np.array(lengths)[perm], data=np.concatenate(data)[perm],
        is_extended=np.array(ids)[perm] > 0x7FF, channel=np.full(n, channel))


_FORMATS: dict[tuple[int, str], object] = {}


def _single_signal(msg, sig, payload: bytes):
    key = (id(msg), sig.name)
    if key not in _FORMATS:
        _FORMATS[key] = create_encode_decode_formats([sig], msg.length)
    formats = _FORMATS[key]
    return decode_data(payload, msg.length, [sig], formats, False, True, False, True)[sig.name]


def _same(ours: float, ref) -> bool:
    """Exact float64 equality; NaN equals NaN (float signals can carry NaN payloads)."""
    ref = np.float64(ref)
    return bool(ours == ref or (np.isnan(ours) and np.isnan(ref)))


def _assert_matches_cantools(db, frames: CanFrames, result, *, id_mask=None) -> int:
    """Every decoded value equals cantools; returns the number of values compared."""
    by_key = {}
    for msg in db.messages:
        key = msg.frame_id if id_mask is None or msg.frame_id <= 0x7FF else (
            msg.frame_id & id_mask, True)
        by_key.setdefault(key, msg)
    row = {name: 0 for name in result.signals}
    compared = 0
    for i in range(len(frames)):
        arb = int(frames.arbitration_id[i])
        ext = bool(frames.is_extended[i]) or arb > 0x7FF
        key = arb if id_mask is None or not ext else (arb & id_mask, True)
        msg = by_key.get(key)
        if msg is None or msg.name not in result.signals:
            continue
        df = result.signals[msg.name]
        r = row[msg.name]
        row[msg.name] += 1
        assert df["timestamp_s"].iat[r] == frames.timestamp_s[i]
        payload = frames.data[i, :msg.length].tobytes()
        try:
            ref = msg.decode(payload, decode_choices=False, scaling=True)
        except cantools.database.DecodeError:
            ref = None
        for sig in msg.signals:
            ours = df[sig.name].iat[r]
            if ref is not None:
                if sig.name in ref:
                    assert _same(ours, ref[sig.name]), (msg.name, sig.name, r)
                else:
                    assert np.isnan(ours), (msg.name, sig.name, r)
            elif not np.isnan(ours):  # cantools refuses the frame: check one signal at a time
                assert _same(ours, _single_signal(msg, sig, payload)), (msg.name, sig.name)
            else:
                assert sig.multiplexer_signal is not None, (msg.name, sig.name)
            compared += 1
    assert row == {name: len(df) for name, df in result.signals.items()}
    return compared


def test_synthetic_dbc_exact(tmp_path):
    db = _db()
    frames = _frames_for(db, 400, mux_bias=True)
    result = decode_frames(frames, db)
    assert set(result.signals) == {m.name for m in db.messages}
    assert _assert_matches_cantools(db, frames, result) > 10000
    mux = result.signals["Mux"]
    assert mux["A1"].notna().any() and mux["B5"].notna().any() and mux["C6"].notna().any()
    assert mux["Plain"].notna().all()
    assert np.isnan(mux.loc[mux["Sel"] == 1, "B5"]).all()
    assert result.units["U16"] == "rpm" and result.units_by_message["Ext"] == {"E": "V"}
    assert all(df.dtypes.iloc[1:].eq(np.float64).all() for df in result.signals.values())
    assert result.unknown_ids == {} and result.dlc_mismatch == {}


def test_unknown_ids_channel_and_special_frames():
    db = _db()
    base = _frames_for(db, 5, channel=1)
    other = _frames_for(db, 3, channel=2, seed=1)
    n = len(base) + len(other) + 3
    cols = {k: np.concatenate([getattr(base, k), getattr(other, k), np.zeros(
        (3, 64) if k == "data" else 3, getattr(base, k).dtype)])
        for k in ("timestamp_s", "arbitration_id", "is_extended", "channel", "dlc",
                  "length", "data", "is_fd", "is_error", "is_remote")}
    cols["arbitration_id"][-3:] = [0x7FF, 0x7FF, 256]
    cols["length"][-3:] = 8
    cols["is_remote"][-1] = True
    frames = CanFrames.from_columns(n, metadata={"path": "x.asc"}, **cols)
    result = decode_frames(frames, db, channel=1)
    assert result.unknown_ids == {}  # the unknown frames are on channel 0
    assert all(len(df) == 5 for df in result.signals.values())
    result = decode_frames(frames, db)
    assert result.unknown_ids == {0x7FF: 2}
    assert len(result.signals["Intel"]) == 8  # remote frame on 256 not decoded


def test_dlc_mismatch_strict_and_lenient():
    db = _db()
    frames = _frames_for(db, 10)
    lengths = frames.length.copy()
    intel = np.flatnonzero(frames.arbitration_id == 256)
    lengths[intel[[3, 7]]] = 4
    short = CanFrames.from_columns(len(frames), metadata={"path": "run1.blf"},
                                   **{**{k: getattr(frames, k) for k in (
                                       "timestamp_s", "arbitration_id", "is_extended",
                                       "channel", "dlc", "data")}, "length": lengths})
    t_first = frames.timestamp_s[intel[3]]
    with pytest.raises(DecodeError, match=rf"run1\.blf, t={t_first:.6f} s: message Intel "
                                          r"\(frame id 0x100, DBC id 0x100\): 2 frame\(s\) "
                                          r"shorter than its DBC length of 8 bytes"):
        decode_frames(short, db)
    result = decode_frames(short, db, strict=False)
    assert result.dlc_mismatch == {"Intel": 2}
    assert len(result.signals["Intel"]) == 8


def test_id_mask_gmlan_style():
    db = cantools.database.load_string(
        'VERSION ""\nNS_ :\nBS_:\nBU_: ECU\n'
        f'BO_ {0x9080A000} OAT: 2 ECU\n SG_ OtsAirTmp : 7|8@0+ (0.5,-40) [0|0] "deg C" ECU\n'
        'BO_ 256 Std: 1 ECU\n SG_ S : 0|8@1+ (1,0) [0|0] "" ECU\n', database_format="dbc")
    pid = 0x0C80A000  # wire id: priority | PID | source; DBC id 0x1080A000
    wire = np.array([pid | 0x40, (0x10000000 | (pid & 0x03FFE000)) | 0x97, 0x100, 0x400],
                    np.uint32)
    data = np.zeros((4, 64), np.uint8)
    data[:, 0] = [140, 150, 7, 1]
    frames = CanFrames.from_columns(4, metadata={"path": "sw.log"}, arbitration_id=wire,
                                    is_extended=[True, True, False, False], length=[2, 2, 1, 1],
                                    data=data, timestamp_s=[0.0, 1.0, 2.0, 3.0])
    result = decode_frames(frames, db, id_mask=0x03FFE000)
    assert result.signals["OAT"]["OtsAirTmp"].tolist() == [30.0, 35.0]
    assert result.signals["Std"]["S"].tolist() == [7.0]
    assert result.unknown_ids == {0x400: 1}
    assert decode_frames(frames, db, strict=False).unknown_ids == {
        int(wire[0]): 1, int(wire[1]): 1, 0x400: 1}


def test_load_dbc_errors(tmp_path):
    with pytest.raises(ReaderError, match=r"nothere\.dbc: DBC file not found"):
        load_dbc(tmp_path / "nothere.dbc")
    bad = tmp_path / "bad.dbc"
    bad.write_text(DBC_TEXT.replace(" SG_ U1 : 28|1@1+", " SG_ U1 : 20|1@1+"))
    with pytest.raises(ReaderError, match=r"bad\.dbc: cantools cannot load the database: .*"
                                          r"overlapping.*try load_dbc\(path, strict=False\)"):
        load_dbc(bad)
    assert load_dbc(bad, strict=False).get_message_by_name("Intel").length == 8


# ----------------------------------------------------------------------------- real files
def _real(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real data {path} absent (shared/realdata is not beside the repo)")
    return path


def _load_gm(name: str):
    path = _real(DBC_GM) / name
    if name == "gm_global_a_powertrain_generated.dbc":  # stale VAL_ line (see README)
        text = re.sub(r"^VAL_ 715 GasRegenCmdActiveInv .*$", "", path.read_text(),
                      flags=re.MULTILINE)
        return cantools.database.load_string(text, database_format="dbc")
    try:
        return load_dbc(path)
    except ReaderError:
        return load_dbc(path, strict=False)


@pytest.mark.parametrize("name", ["gm_global_a_chassis.dbc",
                                  "gm_global_a_high_voltage_management.dbc",
                                  "gm_global_a_lowspeed_1818125.dbc",
                                  "gm_global_a_object.dbc",
                                  "gm_global_a_powertrain_expansion.dbc",
                                  "gm_global_a_powertrain_generated.dbc"])
def test_real_gm_dbcs_random_payloads(name):
    db = _load_gm(name)
    frames = _frames_for(db, 12, seed=len(name))
    result = decode_frames(frames, db)
    assert len(result.signals) == len(db.messages)
    assert _assert_matches_cantools(db, frames, result) > 0


def test_real_gmlan_candump():
    log = _real(REALDATA / "can_logs" / "gmlan_candump" /
                "rawlog_2017_GMC_Truck_20170422_first8000.log")
    db = load_dbc(_real(DBC_GM / "gm_global_a_lowspeed_1818125.dbc"), strict=False)
    frames = read_can_log(log)
    result = decode_frames(frames, db, id_mask=0x03FFE000)
    decoded = sum(len(df) for df in result.signals.values())
    assert decoded + sum(result.unknown_ids.values()) == len(frames)
    assert decoded / len(frames) > 0.9
    oat = result.signals["Outside_Air_Temperature_LS"]["OtsAirTmp"]
    clt = result.signals["Analog_Values_Slow_LS"]["EngCltTmp"]
    assert 29.5 <= oat.min() and oat.max() <= 43.0
    assert 81.0 <= clt.min() and clt.max() <= 104.0
    assert result.units["OtsAirTmp"] == "deg C"
    _assert_matches_cantools(db, frames, result, id_mask=0x03FFE000)


def test_real_mf4_with_its_dbc():
    pytest.importorskip("asammdf")
    folder = _real(REALDATA / "can_logs" / "mf4")
    frames = read_can_log(next(folder.glob("*.MF4")))
    db = load_dbc(folder / "tp_uds_nissan.dbc")
    # SoC_Temp is a 55-byte ISO-TP response; the log holds its 8-byte CAN segments
    with pytest.raises(DecodeError, match=r"\.MF4, t=.* s: message SoC_Temp \(frame id 0x7BB, "
                                          r"DBC id 0x7BB\): 169 frame\(s\) shorter"):
        decode_frames(frames, db)
    result = decode_frames(frames, db, strict=False)
    assert result.dlc_mismatch == {"SoC_Temp": 169}
    assert result.signals["SoC_Temp"].empty
    assert sum(result.unknown_ids.values()) == len(frames) - 169
    with pytest.raises(cantools.database.DecodeError, match="Wrong data size"):
        db.decode_message(0x7BB, frames.data[frames.arbitration_id == 0x7BB][0, :8].tobytes())
