"""CAN log writer: truth table -> frames of both buses -> one Vector BLF or ASC log.

Frames follow the vehicle's ``channels.yaml`` (see :mod:`thermid.vehicles`): every
message that carries at least one channel present in the truth table is sent at its
period with jitter and random drops (:func:`thermid.testbench.sensors.can_frame_times`).
Signal values are the truth interpolated to the frame time (linear; ``vent_mode`` held
from the previous second), converted to the DBC unit with the channel map and quantised
to the DBC raw integer. Signals of a sent message whose channel is absent are sent as
raw 0.

File conventions (what a reader must know):

- file channel 1 = HS-CAN (11-bit ids), file channel 2 = GMLAN single wire (29-bit ids,
  ``priority<<26 | PID<<13 | source``); python-can reports them 0-based (0 and 1);
- BLF: object timestamps relative to the header start time, which is the day start
  (UTC SYSTEMTIME, millisecond precision), so absolute times are Unix epochs;
- ASC: ``base hex  timestamps absolute``; the ``date`` and ``Begin Triggerblock`` lines
  give the day start in the local wall time of the manifest's time zone (as CANoe on
  a PC set to local time), English day and month names; event times are seconds since
  that start.

Frames are encoded with a vectorised packer that gives the same bytes as cantools'
``Message.encode(raw, scaling=False, strict=True)`` (checked in the tests).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import can
import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.testbench import sensors
from thermid.vehicles import load_channel_map, load_vehicle_dbc

__all__ = [
    "CanFrames",
    "encode_raw",
    "build_can_frames",
    "write_can_log",
    "child_rng",
    "BUS_FILE_CHANNEL",
]

#: File channel (1-based, as in Vector files) of each bus.
BUS_FILE_CHANNEL = {"hs": 1, "sw": 2}

#: Canonical channels that are discrete states: held, not interpolated.
_DISCRETE = {"vent_mode", "engine_on"}

#: Canonical channels measured by the project's thermocouples (lag + noise applied).
_THERMOCOUPLES = {"catalyst_temp_degC", "heater_core_inlet_temp_degC", "supply_air_temp_degC"}

_DAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
_MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")


def child_rng(seed: int, *names: str) -> np.random.Generator:
    """A generator for one named component, independent of which other components exist.

    Parameters
    ----------
    seed : day seed
    names : component path, e.g. ``("can", "sw", "Outside_Air_Temperature_LS")``

    Returns
    -------
    numpy.random.Generator seeded from ``seed`` and a CRC-32 of the names.
    """
    key = zlib.crc32("/".join(names).encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))


def encode_raw(message: Any, raw: dict[str, np.ndarray], n: int) -> np.ndarray:
    """Pack raw signal integers of many frames into message bytes.

    Parameters
    ----------
    message : ``cantools.database.Message`` (at most 8 bytes)
    raw : {signal name: int array of length ``n``}; missing signals are 0. For a
        multiplexed message, the multiplexer signal's raw values select which
        multiplexed signals are packed in each frame.
    n : number of frames

    Returns
    -------
    numpy.ndarray uint8 of shape ``(n, message.length)``.
    """
    if message.length > 8:
        raise ConfigError(f"encode_raw: {message.name} has {message.length} bytes; only CAN 2.0 (<= 8)")
    be = np.zeros(n, dtype=np.uint64)
    le = np.zeros(n, dtype=np.uint64)
    mux_raw = None
    for sig in message.signals:
        if sig.is_multiplexer and sig.name in raw:
            mux_raw = np.asarray(raw[sig.name], dtype=np.int64)
    for sig in message.signals:
        if sig.name not in raw:
            continue
        r = np.asarray(raw[sig.name], dtype=np.int64)
        if r.shape != (n,):
            raise ConfigError(f"encode_raw: {message.name}.{sig.name} has shape {r.shape}, expected ({n},)")
        u = (r & ((1 << sig.length) - 1)).astype(np.uint64)
        if sig.multiplexer_ids:
            if mux_raw is None:
                raise ConfigError(f"encode_raw: {message.name} needs its multiplexer value")
            u = np.where(np.isin(mux_raw, sig.multiplexer_ids), u, np.uint64(0))
        if sig.byte_order == "little_endian":
            le |= u << np.uint64(sig.start)
        else:
            msb = (sig.start // 8) * 8 + (7 - sig.start % 8)
            be |= u << np.uint64(63 - (msb + sig.length - 1))
    data = be.astype(">u8").view(np.uint8).reshape(n, 8) | le.astype("<u8").view(np.uint8).reshape(n, 8)
    return np.ascontiguousarray(data[:, : message.length])


@dataclass
class CanFrames:
    """Frames of one day, sorted by time.

    Attributes
    ----------
    t_s : frame times since the day start [s]
    file_channel : 1 (HS) or 2 (SW) per frame
    arbitration_id : wire id per frame
    is_extended : 29-bit id flag per frame
    data : list of frame payloads (bytes)
    dropped : {"bus.message": number of frames lost to the drop model}
    """

    t_s: np.ndarray
    file_channel: np.ndarray
    arbitration_id: np.ndarray
    is_extended: np.ndarray
    data: list[bytes]
    dropped: dict[str, int]

    def __len__(self) -> int:
        return int(self.t_s.size)


def _sampled(truth: pd.DataFrame, column: str, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    ts = truth["time_s"].to_numpy(dtype=float)
    if column in _DISCRETE:
        idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)
        return values[idx]
    return np.interp(t, ts, values)


def _prepared_channel(
    truth: pd.DataFrame, column: str, config: sensors.SensorConfig, seed: int
) -> np.ndarray:
    """Truth column after miscalibration and, for thermocouples, lag and noise (1 Hz grid)."""
    x = truth[column].to_numpy(dtype=float)
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"truth column {column!r} has NaN; the CAN writer needs complete channels")
    if column in config.miscalibration:
        off, gain = config.miscalibration[column]
        x = sensors.miscalibrate(x, off, gain)
    if column in _THERMOCOUPLES:
        dt = float(np.median(np.diff(truth["time_s"].to_numpy(dtype=float)))) if len(x) > 1 else 1.0
        x = sensors.first_order_lag(x, dt, config.thermocouple_tau_s)
        x = sensors.gaussian_noise(x, config.thermocouple_sigma_degC, child_rng(seed, "tc", column))
    return x


def _present(truth: pd.DataFrame, column: str) -> bool:
    return column in truth.columns and bool(truth[column].notna().any())


def build_can_frames(
    truth: pd.DataFrame,
    vehicle_model: str,
    *,
    seed: int,
    sensor_config: sensors.SensorConfig | None = None,
) -> CanFrames:
    """Frames of both buses for every channel present in the truth table.

    Parameters
    ----------
    truth : 1 Hz truth table with ``time_s`` [s since day start] and canonical columns
        (true values in canonical units); absent or all-NaN columns are not sent
    vehicle_model : folder in ``thermid/vehicles`` (e.g. ``"volt_gen2"``)
    seed : day seed (each message draws from its own child generator)
    sensor_config : measurement settings; ``None`` uses :class:`SensorConfig` defaults

    Returns
    -------
    CanFrames sorted by time (ties: HS first, then channel-map order).
    """
    config = sensor_config or sensors.SensorConfig()
    cmap = load_channel_map(vehicle_model)
    dbs = load_vehicle_dbc(vehicle_model)
    ts = truth["time_s"].to_numpy(dtype=float)
    if ts.size == 0:
        raise ConfigError("truth table is empty")
    t0, t1 = float(ts[0]), float(ts[-1])

    # signal assignments per (bus, message): list of (signal, column, scale, offset)
    plan: dict[tuple[str, str], list[tuple[str, str, float, float]]] = {}
    for column, spec in cmap["channels"].items():
        if not _present(truth, column):
            continue
        for src in spec["sources"]:
            key = (src["bus"], src["message"])
            for sig in [src["signal"], *src.get("also_writes", [])]:
                plan.setdefault(key, []).append(
                    (sig, column, float(src["scale"]), float(src["offset"]))
                )
    counters = {
        (c["bus"], c["message"]): c
        for c in cmap.get("counters", {}).values()
        if _present(truth, c["from_channel"])
    }

    prepared: dict[str, np.ndarray] = {}
    parts = []
    dropped: dict[str, int] = {}
    order = 0
    for bus in ("hs", "sw"):
        for name, mspec in cmap["messages"].get(bus, {}).items():
            key = (bus, name)
            if key not in plan and key not in counters:
                order += 1
                continue
            msg = dbs[bus].get_message_by_name(name)
            rng = child_rng(seed, "can", bus, name)
            period = float(mspec["period_s"])
            phase = float(rng.uniform(0.0, period))
            t = sensors.can_frame_times(
                t0, t1, period, rng, jitter_frac=config.can_jitter_frac, drop_prob=0.0, phase_s=phase
            )
            if config.can_drop_prob > 0:
                keep = rng.random(t.size) >= config.can_drop_prob
                dropped[f"{bus}.{name}"] = int(np.count_nonzero(~keep))
                t = t[keep]
            else:
                dropped[f"{bus}.{name}"] = 0
            n = t.size
            if n == 0:
                order += 1
                continue
            raw: dict[str, np.ndarray] = {}
            signals = {s.name: s for s in msg.signals}
            for sig_name, column, scale, offset in plan.get(key, []):
                if column not in prepared:
                    prepared[column] = _prepared_channel(truth, column, config, seed)
                canonical = _sampled(truth, column, t, prepared[column])
                physical = (canonical - offset) / scale
                raw[sig_name] = sensors.dbc_quantise(physical, signals[sig_name])
            if key in counters:
                c = counters[key]
                col = c["from_channel"]
                if col not in prepared:
                    prepared[col] = _prepared_channel(truth, col, config, seed)
                rate = prepared[col]  # kg/s on the 1 Hz grid
                vol = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(ts))])
                vol = vol / float(c["density_kg_m3"]) / float(c["unit_m3"])  # in signal unit
                v_t = np.interp(t, ts, vol) % float(c["wrap"])
                sig = signals[c["signal"]]
                raw[c["signal"]] = np.mod(np.round(v_t / float(sig.scale)), 1 << sig.length).astype(np.int64)
            mux = [s for s in msg.signals if s.is_multiplexer]
            if mux:
                ids = sorted({i for s in msg.signals for i in (s.multiplexer_ids or [])})
                raw[mux[0].name] = np.asarray(ids, dtype=np.int64)[np.arange(n) % len(ids)]
            data = encode_raw(msg, raw, n)
            if bus == "sw":
                arb = (int(mspec.get("priority", 6)) << 26) | msg.frame_id | int(mspec.get("source", 0))
            else:
                arb = msg.frame_id
            parts.append(
                (t, np.full(n, BUS_FILE_CHANNEL[bus]), np.full(n, arb, dtype=np.int64),
                 np.full(n, msg.is_extended_frame), data, np.full(n, order))
            )
            order += 1
    if not parts:
        return CanFrames(np.empty(0), np.empty(0, int), np.empty(0, np.int64), np.empty(0, bool), [], dropped)
    t_all = np.concatenate([p[0] for p in parts])
    ch = np.concatenate([p[1] for p in parts])
    arb = np.concatenate([p[2] for p in parts])
    ext = np.concatenate([p[3] for p in parts])
    rank = np.concatenate([p[5] for p in parts])
    payloads = [bytes(row) for p in parts for row in p[4]]
    idx = np.lexsort((rank, t_all))
    return CanFrames(t_all[idx], ch[idx], arb[idx], ext[idx], [payloads[i] for i in idx], dropped)


def _vector_date(dt: datetime) -> str:
    """``Thu Jan 15 09:00:00.000 2026`` with English names (CANoe's ASC date format)."""
    return (
        f"{_DAYS[dt.weekday()]} {_MONTHS[dt.month - 1]} {dt.day:02d} "
        f"{dt:%H:%M:%S}.{dt.microsecond // 1000:03d} {dt.year}"
    )


class _DeterministicASCWriter(can.ASCWriter):
    """python-can's ASCWriter with the header dates fixed to the measurement start."""

    def __init__(self, file: Path, start_epoch_s: float, tz: str) -> None:
        self._start_local = datetime.fromtimestamp(start_epoch_s, tz=ZoneInfo(tz)).replace(tzinfo=None)
        super().__init__(file, channel=1)
        self.started = self.last_timestamp = start_epoch_s
        self.header_written = True
        self.file.write(f"Begin Triggerblock {_vector_date(self._start_local)}\n")
        self.file.write(self.FORMAT_EVENT.format(timestamp=0.0, message="Start of measurement"))

    def _format_header_datetime(self, dt: datetime) -> str:
        # python-can passes datetime.now(); the header must show the measurement start
        return _vector_date(self._start_local)


def write_can_log(
    path: Path,
    frames: CanFrames,
    *,
    start_epoch_s: float,
    tz: str,
    fmt: str = "blf",
) -> Path:
    """Write frames to a Vector BLF or ASC file, deterministically.

    Parameters
    ----------
    path : output file; its suffix is replaced by ``.blf`` or ``.asc``
    frames : from :func:`build_can_frames`
    start_epoch_s : Unix time of the day start (``time_s = 0``) [s]
    tz : IANA time zone of the ASC header dates (ignored for BLF)
    fmt : ``"blf"`` or ``"asc"``

    Returns
    -------
    Path of the written file.
    """
    if fmt not in ("blf", "asc"):
        raise ConfigError(f"can log format {fmt!r} is not supported; use 'blf' or 'asc'")
    path = Path(path).with_suffix("." + fmt)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "blf":
        writer: can.io.generic.MessageWriter = can.BLFWriter(path)
        # BLF stores object times relative to the header start: pin it to the day start
        writer.start_timestamp = float(start_epoch_s)
        writer.stop_timestamp = float(start_epoch_s)
    else:
        writer = _DeterministicASCWriter(path, float(start_epoch_s), tz)
    try:
        for i in range(len(frames)):
            writer.on_message_received(
                can.Message(
                    timestamp=float(start_epoch_s) + float(frames.t_s[i]),
                    arbitration_id=int(frames.arbitration_id[i]),
                    is_extended_id=bool(frames.is_extended[i]),
                    data=frames.data[i],
                    channel=int(frames.file_channel[i]) - 1,
                    is_rx=True,
                )
            )
    finally:
        writer.stop()
    return path
