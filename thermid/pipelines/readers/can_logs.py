"""Fast readers of CAN bus logs into one columnar :class:`CanFrames` table.

Supported formats (suffix -> reader):

=========  ===========================  =====================================================
suffix     format                       ``timestamp_s``
=========  ===========================  =====================================================
``.blf``   Vector Binary Logging File   file start (header SYSTEMTIME, read as UTC) + offset
                                        [s since 1970-01-01], as python-can ``BLFReader``
``.asc``   Vector ASCII log             the line's timestamp as written [s since measurement
                                        start]; the header date is ``metadata["start_time"]``
``.log``   SocketCAN ``candump -L``     as written [s since 1970-01-01]
``.mf4``   ASAM MDF 4 bus logging       file start (header, UTC) + record time [s since
                                        1970-01-01], as python-can ``MF4Reader``
=========  ===========================  =====================================================

The binary (BLF) and text (ASC) parsers are compiled with numba and reach several
million frames per second on one core; rare line types in ASC files fall back to a
Python path.

``metadata`` keys: ``path`` (str), ``format`` (suffix), ``start_time`` (POSIX seconds
[s] or ``None``; for ASC the naive local header date as ``datetime`` in
``start_datetime``), ``skipped`` (list of ``(place, reason)`` of lines/objects skipped
in lenient mode), ``n_skipped_other`` (non-frame lines or objects skipped by design:
statistics, status lines, J1939TP, markers, ...), and format-specific entries
(``channel_names`` for candump, ``object_types`` for BLF, ``base`` and
``timestamps`` for ASC).
"""

from __future__ import annotations

import datetime as _dt
import re
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np

from thermid.errors import ReaderError

try:  # isal ships with asammdf and decompresses zlib streams ~2x faster
    from isal import isal_zlib as _fast_zlib
except ImportError:  # pragma: no cover - isal is a dependency of asammdf
    _fast_zlib = zlib

__all__ = ["CanFrames", "READERS", "read_can_log", "read_blf", "read_asc", "read_candump",
           "read_mf4"]

#: Width of the payload matrix [bytes]: the largest CAN FD payload.
MAX_DATA = 64

_DLC2LEN = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64], dtype=np.uint8)


def _len2dlc(length: int) -> int:
    """Smallest CAN FD data length code that holds ``length`` bytes."""
    return int(np.searchsorted(_DLC2LEN, length))


@dataclass(frozen=True, eq=False)
class CanFrames:
    """CAN frames of one log as columns, one row per frame in file order.

    Attributes
    ----------
    timestamp_s : numpy.ndarray of float64, shape (n,)
        Frame time [s], see the module table for the epoch of each format.
    arbitration_id : numpy.ndarray of uint32
        CAN identifier without flag bits (11 or 29 bit) [-].
    is_extended : numpy.ndarray of bool
        29-bit identifier.
    channel : numpy.ndarray of int16
        Bus channel, 1-based as in BLF/ASC/MF4 files; candump interfaces are numbered
        1..k in order of appearance (names in ``metadata["channel_names"]``).
    dlc : numpy.ndarray of uint8
        Data length code as logged (0..15) [-].
    length : numpy.ndarray of uint8
        Number of payload bytes carried (0..64) [bytes]; ``data[i, length[i]:]`` is zero.
    data : numpy.ndarray of uint8, shape (n, 64)
        Payload, zero-padded [bytes].
    is_fd, is_error, is_remote : numpy.ndarray of bool
        CAN FD frame, error frame, remote frame.
    metadata : dict
        See the module docstring for the keys.
    """

    timestamp_s: np.ndarray
    arbitration_id: np.ndarray
    is_extended: np.ndarray
    channel: np.ndarray
    dlc: np.ndarray
    length: np.ndarray
    data: np.ndarray
    is_fd: np.ndarray
    is_error: np.ndarray
    is_remote: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.timestamp_s.shape[0])

    def __repr__(self) -> str:
        return (f"CanFrames(n={len(self)}, path={self.metadata.get('path')!r}, "
                f"format={self.metadata.get('format')!r})")

    def take(self, index: np.ndarray) -> CanFrames:
        """Rows selected by a boolean mask or an integer index (metadata is shared)."""
        return CanFrames(
            self.timestamp_s[index], self.arbitration_id[index], self.is_extended[index],
            self.channel[index], self.dlc[index], self.length[index], self.data[index],
            self.is_fd[index], self.is_error[index], self.is_remote[index], self.metadata,
        )

    @classmethod
    def from_columns(cls, n: int, *, metadata: dict[str, Any], **columns: np.ndarray) -> CanFrames:
        """Build a table from the given columns, filling the others with zeros/False."""
        dtypes = {
            "timestamp_s": np.float64, "arbitration_id": np.uint32, "is_extended": bool,
            "channel": np.int16, "dlc": np.uint8, "length": np.uint8, "is_fd": bool,
            "is_error": bool, "is_remote": bool,
        }
        kwargs: dict[str, Any] = {}
        for name, dtype in dtypes.items():
            if name in columns:
                kwargs[name] = np.ascontiguousarray(columns[name], dtype=dtype)
            else:
                kwargs[name] = np.zeros(n, dtype=dtype)
        data = columns.get("data")
        if data is None:
            data = np.zeros((n, MAX_DATA), dtype=np.uint8)
        kwargs["data"] = np.ascontiguousarray(data, dtype=np.uint8)
        return cls(metadata=metadata, **kwargs)


# --------------------------------------------------------------------------- BLF
_FILE_HEADER = struct.Struct("<4sLBBBBBBBBQQLL8H8H")
_OBJ_BASE = struct.Struct("<4sHHLL")
_LOG_CONTAINER = 10
# numba walker status codes
_OK, _TRUNCATED, _NO_SIGNATURE, _BAD_SIZE = 0, 1, 2, 3
_FLAG_FD, _FLAG_ERROR, _FLAG_REMOTE = 1, 2, 4


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _u16(b, i):  # pragma: no cover - compiled
    return np.uint32(b[i]) | (np.uint32(b[i + 1]) << np.uint32(8))


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _u32(b, i):  # pragma: no cover - compiled
    return (np.uint32(b[i]) | (np.uint32(b[i + 1]) << np.uint32(8))
            | (np.uint32(b[i + 2]) << np.uint32(16)) | (np.uint32(b[i + 3]) << np.uint32(24)))


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _u64(b, i):  # pragma: no cover - compiled
    return np.uint64(_u32(b, i)) | (np.uint64(_u32(b, i + 4)) << np.uint64(32))


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _blf_walk(buf, start, n0, ts_raw, ts_ns, ids, chan, dlc, length, flags, data,
              other_types):  # pragma: no cover - compiled
    """Walk the objects of the decompressed BLF stream ``buf`` from byte ``start``.

    Frames are written from row ``n0``.  Returns ``(n, status, pos)`` with the new row
    count, a status code and the byte position where the walk stopped.
    """
    size = buf.shape[0]
    n = n0
    pos = start
    cap = ts_raw.shape[0]
    while True:
        if pos >= size:
            return n, 0, pos
        # find the signature within the next 8 bytes (objects may be padded)
        found = -1
        last = min(pos + 5, size - 3)
        for k in range(pos, last):
            if buf[k] == 76 and buf[k + 1] == 79 and buf[k + 2] == 66 and buf[k + 3] == 74:
                found = k
                break
        if found < 0:
            allzero = True
            for k in range(pos, size):
                if buf[k] != 0:
                    allzero = False
                    break
            if allzero:
                return n, 0, pos
            if pos + 8 > size:
                return n, 1, pos
            return n, 2, pos
        pos = found
        if pos + 16 > size:
            return n, 1, pos
        header_size = np.int64(_u16(buf, pos + 4))
        header_version = np.int64(_u16(buf, pos + 6))
        obj_size = np.int64(_u32(buf, pos + 8))
        obj_type = np.int64(_u32(buf, pos + 12))
        if obj_size < 16:
            return n, 3, pos
        next_pos = pos + obj_size
        if next_pos > size:
            return n, 1, pos
        if header_version == 1:
            oflags = _u32(buf, pos + 16)
            ts = _u64(buf, pos + 24)
            d = pos + 32
        elif header_version == 2:
            oflags = _u32(buf, pos + 16)
            ts = _u64(buf, pos + 24)
            d = pos + 40
        else:
            other_types[min(obj_type, other_types.shape[0] - 1)] += 1
            pos = next_pos
            continue
        if obj_type == 1 or obj_type == 86 or obj_type == 73 or obj_type == 100 \
                or obj_type == 101:
            if n >= cap:
                return n, 3, pos
            f = 0
            c = 0
            nb = 0
            if obj_type == 1 or obj_type == 86:
                if d + 16 > size:
                    return n, 1, pos
                chan[n] = _u16(buf, d)
                fl = buf[d + 2]
                c = buf[d + 3]
                ids[n] = _u32(buf, d + 4)
                nb = min(c, 8)
                for j in range(nb):
                    data[n, j] = buf[d + 8 + j]
                if fl & 0x80:
                    f |= 4
            elif obj_type == 73:
                if d + 32 > size:
                    return n, 1, pos
                chan[n] = _u16(buf, d)
                c = buf[d + 10]
                ids[n] = _u32(buf, d + 16)
                nb = min(c, 8)
                for j in range(nb):
                    data[n, j] = buf[d + 24 + j]
                f |= 2
            elif obj_type == 100:
                if d + 84 > size:
                    return n, 1, pos
                chan[n] = _u16(buf, d)
                fl = buf[d + 2]
                c = buf[d + 3]
                ids[n] = _u32(buf, d + 4)
                fd_flags = buf[d + 13]
                nb = min(buf[d + 14], 64)
                for j in range(nb):
                    data[n, j] = buf[d + 20 + j]
                if fl & 0x80:
                    f |= 4
                if fd_flags & 1:
                    f |= 1
            else:
                if d + 40 > size:
                    return n, 1, pos
                chan[n] = buf[d]
                c = buf[d + 1]
                valid = np.int64(buf[d + 2])
                ids[n] = _u32(buf, d + 4)
                fd_flags = _u32(buf, d + 12)
                ext = np.int64(buf[d + 35])
                lim = ext if ext != 0 else np.int64(obj_size)
                avail = lim - np.int64(header_size) - 40
                nb = min(valid, 64)
                ncopy = max(min(nb, avail), 0)
                if d + 40 + ncopy > size:
                    return n, 1, pos
                for j in range(ncopy):
                    data[n, j] = buf[d + 40 + j]
                if fd_flags & 0x0010:
                    f |= 4
                if fd_flags & 0x1000:
                    f |= 1
            dlc[n] = c
            length[n] = nb
            flags[n] = f
            ts_raw[n] = ts
            ts_ns[n] = oflags != 1
            n += 1
        else:
            other_types[min(obj_type, other_types.shape[0] - 1)] += 1
        pos = next_pos


def _systemtime_to_posix(st: tuple[int, ...]) -> float | None:
    """SYSTEMTIME (year, month, weekday, day, hour, minute, second, ms) as UTC [s]."""
    try:
        t = _dt.datetime(st[0], st[1], st[3], st[4], st[5], st[6], st[7] * 1000,
                         tzinfo=_dt.UTC)
    except ValueError:
        return None
    return t.timestamp()


def read_blf(path: str | Path, *, lenient: bool = False) -> CanFrames:
    """Read a Vector BLF file.

    Parameters
    ----------
    path : str or Path
        ``.blf`` file.
    lenient : bool
        Skip damaged containers/objects (listed in ``metadata["skipped"]``) instead of
        raising.

    Returns
    -------
    CanFrames
        CAN_MESSAGE(1), CAN_MESSAGE2(86), CAN_ERROR_EXT(73), CAN_FD_MESSAGE(100) and
        CAN_FD_MESSAGE_64(101) objects; other object types are counted in
        ``metadata["object_types"]``. Timestamps [s] are POSIX (header start + offset),
        as python-can's ``BLFReader``.

    Raises
    ------
    ReaderError
        Empty or non-BLF file, truncated container or object, unknown data (strict).
    """
    path = Path(path)
    raw = path.read_bytes()
    skipped: list[tuple[str, str]] = []
    if len(raw) == 0:
        raise ReaderError(path, "byte 0", "empty file (0 bytes), expected a BLF header")
    if len(raw) < _FILE_HEADER.size or raw[:4] != b"LOGG":
        raise ReaderError(path, "byte 0", f"not a BLF file: expected signature 'LOGG', "
                          f"found {raw[:4]!r} ({len(raw)} bytes)")
    header = _FILE_HEADER.unpack_from(raw, 0)
    start_time = _systemtime_to_posix(header[14:22])
    stop_time = _systemtime_to_posix(header[22:30])
    pos = int(header[1])
    chunks: list[bytes] = []
    chunk_file_pos: list[int] = []
    size = len(raw)

    def fail(place: str, problem: str) -> None:
        if not lenient:
            raise ReaderError(path, place, problem)
        skipped.append((place, problem))

    while pos < size:
        if size - pos < 16:
            if raw[pos:].strip(b"\x00"):
                fail(f"byte {pos}", f"truncated object header ({size - pos} of 16 bytes)")
            break
        sig, _, _, obj_size, obj_type = _OBJ_BASE.unpack_from(raw, pos)
        if sig != b"LOBJ":
            if not raw[pos:].strip(b"\x00"):
                break  # loggers pad the file with zeros
            fail(f"byte {pos}", f"expected object signature 'LOBJ', found {sig!r}")
            nxt = raw.find(b"LOBJ", pos + 1)
            if nxt < 0:
                break
            pos = nxt
            continue
        if obj_size < 16:
            fail(f"byte {pos}", f"invalid object size {obj_size}")
            nxt = raw.find(b"LOBJ", pos + 1)
            if nxt < 0:
                break
            pos = nxt
            continue
        end = pos + obj_size
        if obj_type == _LOG_CONTAINER:
            truncated = end > size
            method = struct.unpack_from("<H", raw, pos + 16)[0] if pos + 18 <= size else -1
            payload = raw[pos + 32:min(end, size)]
            if truncated:
                fail(f"byte {pos}", f"truncated log container: {obj_size} bytes declared, "
                     f"{size - pos} present")
            if method == 0:
                chunks.append(payload)
                chunk_file_pos.append(pos)
            elif method == 2:
                try:
                    if truncated:
                        chunks.append(zlib.decompressobj().decompress(payload))
                    else:
                        chunks.append(_fast_zlib.decompress(payload))
                    chunk_file_pos.append(pos)
                except zlib.error as exc:
                    fail(f"byte {pos}", f"log container does not decompress ({exc})")
            else:
                fail(f"byte {pos}", f"unknown container compression method {method}")
        pos = end + obj_size % 4

    buf = np.frombuffer(b"".join(chunks), dtype=np.uint8)
    cap = buf.shape[0] // 48 + 1
    ts_raw = np.empty(cap, np.uint64)
    ts_ns = np.empty(cap, np.bool_)
    ids = np.empty(cap, np.uint32)
    chan = np.empty(cap, np.int16)
    dlc = np.empty(cap, np.uint8)
    length = np.empty(cap, np.uint8)
    flags = np.empty(cap, np.uint8)
    data = np.zeros((cap, MAX_DATA), np.uint8)
    other = np.zeros(1024, np.int64)
    n, start = 0, 0
    offsets = np.cumsum([0] + [len(c) for c in chunks])

    def where(p: int) -> str:
        k = max(int(np.searchsorted(offsets, p, side="right")) - 1, 0)
        k = min(k, len(chunk_file_pos) - 1)
        return (f"log container at byte {chunk_file_pos[k]}, "
                f"uncompressed byte {p - int(offsets[k])}")

    while True:
        n, status, stop = _blf_walk(buf, start, n, ts_raw, ts_ns, ids, chan, dlc, length,
                                    flags, data, other)
        if status == _OK:
            break
        if status == _TRUNCATED:
            fail(where(stop), f"truncated object: {buf.shape[0] - stop} bytes left at the end "
                 f"of the data")
            break
        problem = ("no object signature 'LOBJ' where the next object should start"
                   if status == _NO_SIGNATURE else "invalid object size")
        fail(where(stop), problem)
        nxt = buf.tobytes().find(b"LOBJ", stop + 1) if status else -1
        if nxt < 0:
            break
        start = nxt

    if n < cap // 2:
        data = data[:n].copy()
    else:
        data = data[:n]
    div = np.where(ts_ns[:n], 1e9, 1e5)
    timestamp = ts_raw[:n].astype(np.float64) / div + (start_time or 0.0)
    arb = ids[:n]
    types = {int(t): int(c) for t, c in enumerate(other) if c}
    meta = {
        "path": str(path), "format": "blf", "start_time": start_time, "stop_time": stop_time,
        "object_count_header": int(header[12]), "object_types": types,
        "n_skipped_other": int(sum(types.values())), "skipped": skipped,
    }
    fl = flags[:n]
    return CanFrames(
        timestamp_s=timestamp, arbitration_id=arb & np.uint32(0x1FFFFFFF),
        is_extended=(arb & np.uint32(0x80000000)) != 0, channel=chan[:n], dlc=dlc[:n],
        length=length[:n], data=data, is_fd=(fl & _FLAG_FD) != 0,
        is_error=(fl & _FLAG_ERROR) != 0, is_remote=(fl & _FLAG_REMOTE) != 0, metadata=meta,
    )


# --------------------------------------------------------------------------- ASC
@numba.njit(cache=True, nogil=True, boundscheck=False)
def _hexval(c):  # pragma: no cover - compiled
    if 48 <= c <= 57:
        return c - 48
    if 65 <= c <= 70:
        return c - 55
    if 97 <= c <= 102:
        return c - 87
    return -1


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _is_space(c):  # pragma: no cover - compiled
    return c == 32 or c == 9 or c == 13


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _asc_fast(buf, base, ts, chan, ids, ext, dlc, length, data, line_no, slow_start,
              slow_end, slow_line):  # pragma: no cover - compiled
    """Parse the classic data-frame lines of an ASC text; list the other lines.

    A fast line is ``<t> <ch> <id>[x] Rx|Tx d <dlc> <bytes...> [anything]`` with ``t``
    written as ``digits.digits``. Returns ``(n_frames, n_slow)``.
    """
    size = buf.shape[0]
    pos = 0
    line = 0
    n = 0
    m = 0
    ten_pow = np.empty(23, np.float64)
    ten_pow[0] = 1.0
    for k in range(1, 23):
        ten_pow[k] = ten_pow[k - 1] * 10.0
    while pos < size:
        line += 1
        ls = pos
        le = pos
        while le < size and buf[le] != 10:
            le += 1
        pos = le + 1
        i = ls
        ok = True
        t = 0.0
        ch = 0
        cid = np.int64(0)
        is_x = False
        c = 0
        nb = 0
        nf = 0
        # timestamp
        while i < le and _is_space(buf[i]):
            i += 1
        if i == le:
            continue  # blank line
        mant = np.int64(0)
        nd = 0
        while i < le and 48 <= buf[i] <= 57:
            mant = mant * 10 + (buf[i] - 48)
            nd += 1
            i += 1
        if nd == 0 or i >= le or buf[i] != 46:
            ok = False
        else:
            i += 1
            nf = 0
            while i < le and 48 <= buf[i] <= 57:
                mant = mant * 10 + (buf[i] - 48)
                nf += 1
                i += 1
            if nf == 0 or nd + nf > 15 or i >= le or not _is_space(buf[i]):
                ok = False
        if ok:
            t = np.float64(mant) / ten_pow[nf]
            while i < le and _is_space(buf[i]):
                i += 1
            ch = 0
            nd = 0
            while i < le and 48 <= buf[i] <= 57 and nd < 5:
                ch = ch * 10 + (buf[i] - 48)
                nd += 1
                i += 1
            if nd == 0 or i >= le or not _is_space(buf[i]):
                ok = False
        if ok:
            while i < le and _is_space(buf[i]):
                i += 1
            cid = np.int64(0)
            nd = 0
            while i < le and nd < 9:
                v = _hexval(buf[i]) if base == 16 else (buf[i] - 48 if 48 <= buf[i] <= 57
                                                         else -1)
                if v < 0:
                    break
                cid = cid * base + v
                nd += 1
                i += 1
            is_x = False
            if i < le and (buf[i] == 120 or buf[i] == 88):
                is_x = True
                i += 1
            if nd == 0 or i >= le or not _is_space(buf[i]) or cid > 0x1FFFFFFF:
                ok = False
        if ok:
            while i < le and _is_space(buf[i]):
                i += 1
            if i + 2 < le and (buf[i] == 82 or buf[i] == 84) and buf[i + 1] == 120 \
                    and _is_space(buf[i + 2]):
                i += 3
            else:
                ok = False
        if ok:
            while i < le and _is_space(buf[i]):
                i += 1
            if i + 1 < le and (buf[i] == 100 or buf[i] == 68) and _is_space(buf[i + 1]):
                i += 2
            else:
                ok = False
        if ok:
            while i < le and _is_space(buf[i]):
                i += 1
            c = _hexval(buf[i]) if i < le else -1
            if base == 10 and c > 9:
                c = -1
            if c < 0 or (i + 1 < le and not _is_space(buf[i + 1])):
                ok = False
            else:
                i += 1
        if ok:
            nb = min(8, c)
            if c > 8:
                nb = 8
            for j in range(nb):
                while i < le and _is_space(buf[i]):
                    i += 1
                if base == 16:
                    h1 = _hexval(buf[i]) if i < le else -1
                    h2 = _hexval(buf[i + 1]) if i + 1 < le else -1
                    if h1 < 0 or h2 < 0 or (i + 2 < le and not _is_space(buf[i + 2])):
                        ok = False
                        break
                    data[n, j] = h1 * 16 + h2
                    i += 2
                else:
                    v = 0
                    nd = 0
                    while i < le and 48 <= buf[i] <= 57 and nd < 4:
                        v = v * 10 + (buf[i] - 48)
                        nd += 1
                        i += 1
                    if nd == 0 or v > 255 or (i < le and not _is_space(buf[i])):
                        ok = False
                        break
                    data[n, j] = v
        if ok:
            ts[n] = t
            chan[n] = ch
            ids[n] = cid
            ext[n] = is_x
            dlc[n] = c
            length[n] = nb
            line_no[n] = line
            n += 1
        else:
            for j in range(8):
                data[n, j] = 0
            slow_start[m] = ls
            slow_end[m] = le
            slow_line[m] = line
            m += 1
    return n, m


_ASC_MESSAGE = re.compile(r"\d+\.\d+\s+(\d+\s+(\w+\s+(Tx|Rx)|ErrorFrame)|CANFD)",
                          re.ASCII | re.IGNORECASE)
_ASC_TIMESTAMPED = re.compile(r"\d+\.\d+(\s|$)")
_ASC_DATE = re.compile(r"date\s+\w+\s+(?P<datetime_string>.+)", re.IGNORECASE)
_ASC_BASE = re.compile(r"base\s+(?P<base>hex|dec)(?:\s+timestamps\s+"
                       r"(?P<timestamps>absolute|relative))?", re.IGNORECASE)
_ASC_TRIGGER = re.compile(r"(begin|end)\s+triggerblock", re.IGNORECASE)
_ASC_EVENTS = re.compile(r"(no)?\s*internal\s+events\s+logged", re.IGNORECASE)
_MONTHS = {
    "jan": 1, "feb": 2, "mar": 3, "mär": 3, "mrz": 3, "apr": 4, "may": 5, "mai": 5,
    "jun": 6, "jul": 7, "aug": 8, "sep": 9, "oct": 10, "okt": 10, "nov": 11, "dec": 12,
    "dez": 12,
}
_ASC_DATETIME = re.compile(
    r"(?P<mon>[^\W\d_]+)\.?\s+(?P<day>\d{1,2})\s+(?P<h>\d{1,2}):(?P<m>\d{2}):(?P<s>\d{2})"
    r"(?:\.(?P<frac>\d+))?\s*(?P<ampm>am|pm|vorm\.?|nachm\.?)?\s+(?P<year>\d{4})",
    re.IGNORECASE)


def parse_asc_date(text: str) -> _dt.datetime | None:
    """Parse the date of an ASC ``date`` / ``Begin TriggerBlock`` line.

    Handles English and German weekday/month names and 12-hour ``am``/``pm`` times,
    e.g. ``"Sam Sep 30 15:06:13.191 2017"`` or ``"Tue May 27 04:09:35.000 pm 2014"``.

    Returns
    -------
    datetime or None
        Naive local time of the logger, ``None`` if the text is not a date.
    """
    m = _ASC_DATETIME.search(text)
    if not m:
        return None
    month = _MONTHS.get(m["mon"][:3].lower())
    if month is None:
        return None
    hour = int(m["h"])
    ampm = (m["ampm"] or "").lower()
    if ampm:
        if not 1 <= hour <= 12:
            return None
        hour = hour % 12 + (12 if ampm.startswith(("pm", "nachm")) else 0)
    frac = (m["frac"] or "0")[:6].ljust(6, "0")
    try:
        return _dt.datetime(int(m["year"]), month, int(m["day"]), hour, int(m["m"]),
                            int(m["s"]), int(frac))
    except ValueError:
        return None


class _AscSlow:
    """Python parser of the ASC lines the compiled fast path does not take."""

    def __init__(self, path: Path, base: int, lenient: bool) -> None:
        self.path = path
        self.base = base
        self.lenient = lenient
        self.rows: list[tuple] = []  # (line, t, ch, id, ext, dlc, nbytes, data, fd, err, rtr)
        self.events: list[tuple[int, float]] = []  # timestamped non-frame lines
        self.skipped: list[tuple[str, str]] = []
        self.n_other = 0
        self.start_datetime: _dt.datetime | None = None
        self.timestamps = "absolute"

    def garbage(self, line_no: int, text: str, reason: str) -> None:
        problem = f"{reason}: {text[:120]!r}"
        if not self.lenient:
            raise ReaderError(self.path, f"line {line_no}", problem)
        self.skipped.append((f"line {line_no}", problem))

    def _int(self, s: str) -> int:
        return int(s, self.base)

    def _bytes(self, tokens: list[str], n: int) -> bytes:
        if len(tokens) < n:
            raise ValueError(f"{n} data bytes expected, {len(tokens)} found")
        out = bytes(self._int(b) for b in tokens[:n])
        return out

    def line(self, line_no: int, text: str) -> None:
        s = text.strip()
        if not s:
            return
        low = s.lower()
        if low.startswith("//") or _ASC_EVENTS.match(s) or _ASC_TRIGGER.match(s):
            self.n_other += 1
            if low.startswith("begin") and self.start_datetime is None:
                self.start_datetime = parse_asc_date(s)
            return
        if m := _ASC_DATE.match(s):
            self.n_other += 1
            if self.start_datetime is None:
                self.start_datetime = parse_asc_date(m["datetime_string"])
            return
        if m := _ASC_BASE.match(s):
            self.n_other += 1
            self.timestamps = (m["timestamps"] or "absolute").lower()
            return
        if not _ASC_MESSAGE.match(s):
            if _ASC_TIMESTAMPED.match(s):
                self.n_other += 1  # statistics, chip status, J1939TP, start of measurement
                self.events.append((line_no, float(s.split(None, 1)[0])))
            else:
                self.garbage(line_no, s, "not an ASC frame or event line")
            return
        try:
            self._frame(line_no, s)
        except (ValueError, IndexError) as exc:
            self.garbage(line_no, s, f"malformed frame line ({exc})")

    def _frame(self, line_no: int, s: str) -> None:
        ts_str, channel, rest = (s.split(None, 2) + [""])[:3]
        t = float(ts_str)
        if channel.upper() == "CANFD":
            self._fd_frame(line_no, t, rest)
            return
        if not channel.isdigit():
            self.n_other += 1
            self.events.append((line_no, t))
            return
        ch = int(channel)
        if rest.strip()[:10].lower() == "errorframe":
            self.rows.append((line_no, t, ch, 0, False, 0, 0, b"", False, True, False))
            return
        id_str, _direction, rest = rest.split(None, 2)
        can_id, ext = self._id(id_str)
        if rest[0].lower() == "r":
            tokens = rest.split()
            d = self._int(tokens[1]) if len(tokens) > 1 and tokens[1].isdigit() else 0
            self.rows.append((line_no, t, ch, can_id, ext, d, 0, b"", False, False, True))
            return
        tokens = rest.split()
        d = self._int(tokens[1])
        if not 0 <= d <= 15:
            raise ValueError(f"DLC {d} outside 0..15")
        nb = min(8, int(_DLC2LEN[d]))
        payload = self._bytes(tokens[2:], nb)
        self.rows.append((line_no, t, ch, can_id, ext, d, nb, payload, False, False, False))

    def _id(self, id_str: str) -> tuple[int, bool]:
        ext = id_str[-1:].lower() == "x"
        can_id = self._int(id_str[:-1] if ext else id_str)
        if not 0 <= can_id <= 0x1FFFFFFF:
            raise ValueError(f"identifier {id_str} out of range")
        return can_id, ext

    def _fd_frame(self, line_no: int, t: float, rest: str) -> None:
        channel, _direction, rest = rest.split(None, 2)
        ch = int(channel)
        if rest.strip()[:10].lower() == "errorframe":
            self.rows.append((line_no, t, ch, 0, False, 0, 0, b"", True, True, False))
            return
        id_str, name_or_brs, rest = rest.split(None, 2)
        if name_or_brs.isdigit():
            _esi, dlc_str, len_str, *data = rest.split()
        else:
            _brs, _esi, dlc_str, len_str, *data = rest.split()
        can_id, ext = self._id(id_str)
        d = self._int(dlc_str)
        nb = int(len_str)
        if not 0 <= nb <= 64:
            raise ValueError(f"data length {nb} outside 0..64")
        payload = self._bytes(data, nb)
        self.rows.append((line_no, t, ch, can_id, ext, d, nb, payload, True, False, nb == 0))


def read_asc(path: str | Path, *, lenient: bool = False) -> CanFrames:
    """Read a Vector ASC log.

    Parameters
    ----------
    path : str or Path
        ``.asc`` file (CANoe/CANalyzer or python-can), ``base hex`` or ``base dec``.
    lenient : bool
        Skip unparseable lines (listed as ``(line, reason)`` in ``metadata["skipped"]``)
        instead of raising; backwards timestamps are then allowed.

    Returns
    -------
    CanFrames
        Data, remote, error and CAN FD frames. Timestamps [s] are those of the file
        (``timestamps relative`` files are accumulated to measurement time); channels are
        1-based as in the file. Statistics, status, J1939TP and comment lines are counted
        in ``metadata["n_skipped_other"]``.

    Raises
    ------
    ReaderError
        Garbage or malformed frame line (file, line number, content) or a timestamp
        going backwards (strict mode).
    """
    path = Path(path)
    raw = np.fromfile(path, dtype=np.uint8)
    if raw.size == 0:
        raise ReaderError(path, "line 1", "empty file, expected an ASC header")
    text_head = raw[:4096].tobytes().decode("latin-1")
    base = 16
    for head_line in text_head.splitlines()[:20]:
        if m := _ASC_BASE.match(head_line.strip()):
            base = 10 if m["base"].lower() == "dec" else 16
            break
    cap = int(np.count_nonzero(raw == 10)) + 2
    ts = np.empty(cap, np.float64)
    chan = np.empty(cap, np.int16)
    ids = np.empty(cap, np.uint32)
    ext = np.empty(cap, np.bool_)
    dlc = np.empty(cap, np.uint8)
    length = np.empty(cap, np.uint8)
    data = np.zeros((cap, MAX_DATA), np.uint8)
    line_no = np.empty(cap, np.int64)
    slow_start = np.empty(cap, np.int64)
    slow_end = np.empty(cap, np.int64)
    slow_line = np.empty(cap, np.int64)
    n, m = _asc_fast(raw, base, ts, chan, ids, ext, dlc, length, data, line_no, slow_start,
                     slow_end, slow_line)
    slow = _AscSlow(path, base, lenient)
    for k in range(m):
        text = raw[slow_start[k]:slow_end[k]].tobytes().decode("latin-1")
        slow.line(int(slow_line[k]), text)

    cols: dict[str, np.ndarray] = {
        "timestamp_s": ts[:n], "channel": chan[:n], "arbitration_id": ids[:n],
        "is_extended": ext[:n], "dlc": dlc[:n], "length": length[:n],
    }
    lines = line_no[:n]
    dat = data[:n]
    is_fd = np.zeros(n, bool)
    is_err = np.zeros(n, bool)
    is_rtr = np.zeros(n, bool)
    if slow.rows:
        rows = slow.rows
        k = len(rows)
        sdata = np.zeros((k, MAX_DATA), np.uint8)
        for j, r in enumerate(rows):
            if r[7]:
                sdata[j, :len(r[7])] = np.frombuffer(r[7], np.uint8)
        slow_cols = {
            "timestamp_s": np.array([r[1] for r in rows], np.float64),
            "channel": np.array([r[2] for r in rows], np.int16),
            "arbitration_id": np.array([r[3] for r in rows], np.uint32),
            "is_extended": np.array([r[4] for r in rows], bool),
            "dlc": np.array([r[5] for r in rows], np.uint8),
            "length": np.array([r[6] for r in rows], np.uint8),
        }
        order = np.argsort(np.concatenate([lines, [r[0] for r in rows]]), kind="stable")
        cols = {key: np.concatenate([cols[key], slow_cols[key]])[order] for key in cols}
        dat = np.concatenate([dat, sdata])[order]
        lines = np.concatenate([lines, [r[0] for r in rows]])[order]
        is_fd = np.concatenate([is_fd, [r[8] for r in rows]])[order]
        is_err = np.concatenate([is_err, [r[9] for r in rows]])[order]
        is_rtr = np.concatenate([is_rtr, [r[10] for r in rows]])[order]
    elif n < cap // 2:
        dat = dat.copy()

    t = cols["timestamp_s"]
    if slow.timestamps == "relative":
        ev_lines = np.array([e[0] for e in slow.events], np.int64)
        ev_t = np.array([e[1] for e in slow.events], np.float64)
        all_lines = np.concatenate([lines, ev_lines])
        order = np.argsort(all_lines, kind="stable")
        acc = np.cumsum(np.concatenate([t, ev_t])[order])
        absolute = np.empty_like(acc)
        absolute[order] = acc
        t = absolute[:len(t)]
        cols["timestamp_s"] = t
    elif not lenient and t.size > 1:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise ReaderError(path, f"line {int(lines[i])}",
                              f"timestamp goes backwards: {t[i]:.6f} s after {t[i - 1]:.6f} s "
                              f"(line {int(lines[i - 1])}); use lenient=True to accept it")
    start_dt = slow.start_datetime
    meta = {
        "path": str(path), "format": "asc", "base": "dec" if base == 10 else "hex",
        "timestamps": slow.timestamps, "start_datetime": start_dt,
        "start_time": start_dt.replace(tzinfo=_dt.UTC).timestamp() if start_dt else None,
        "n_skipped_other": slow.n_other, "skipped": slow.skipped,
    }
    return CanFrames(metadata=meta, data=dat, is_fd=is_fd, is_error=is_err, is_remote=is_rtr,
                     **cols)


# --------------------------------------------------------------------------- candump
_CANDUMP = re.compile(
    r"\((?P<t>[0-9]+(?:\.[0-9]*)?)\)\s+(?P<ch>\S+)\s+(?P<id>[0-9A-Fa-f]{1,8})"
    r"#(?P<body>#[0-9A-Fa-f][0-9A-Fa-f]*|[Rr][0-9]?|[0-9A-Fa-f]*)(?:\s+[RTrt])?\s*$")
_CAN_ERR_FLAG = 0x20000000


def read_candump(path: str | Path, *, lenient: bool = False) -> CanFrames:
    """Read a SocketCAN ``candump -L`` log (``(t) can0 123#11223344``).

    Parameters
    ----------
    path : str or Path
        ``.log`` file.
    lenient : bool
        Skip malformed lines (listed in ``metadata["skipped"]``) instead of raising.

    Returns
    -------
    CanFrames
        Timestamps [s] as written (POSIX). Identifiers with more than 3 hex digits or
        above 0x7FF are extended. Interfaces are numbered 1..k in order of appearance;
        ``metadata["channel_names"]`` maps number -> interface name. Ids carrying
        the SocketCAN error flag (0x20000000) are error frames.

    Raises
    ------
    ReaderError
        Malformed line (file, line number, content) in strict mode.
    """
    path = Path(path)
    text = path.read_text(encoding="latin-1")
    if not text.strip():
        raise ReaderError(path, "line 1", "empty file, expected candump -L lines")
    t_l, ch_l, id_l, ext_l, dlc_l, len_l, fd_l, err_l, rtr_l = ([] for _ in range(9))
    payloads: list[bytes] = []
    names: dict[str, int] = {}
    skipped: list[tuple[str, str]] = []
    match = _CANDUMP.match
    for k, line in enumerate(text.splitlines(), start=1):
        m = match(line.strip())
        if m is None:
            if not line.strip():
                continue
            problem = f"not a candump -L frame line: {line[:120]!r}"
            if not lenient:
                raise ReaderError(path, f"line {k}", problem)
            skipped.append((f"line {k}", problem))
            continue
        id_str, body = m["id"], m["body"]
        can_id = int(id_str, 16)
        fd = body.startswith("#")
        if fd:
            body = body[2:]
        rtr = body[:1] in ("R", "r")
        if rtr:
            payload = b""
            d = int(body[1:]) if len(body) > 1 else 0
        else:
            if len(body) % 2 or len(body) > 128 or (not fd and len(body) > 16):
                problem = f"odd or too long payload {body!r}: {line[:120]!r}"
                if not lenient:
                    raise ReaderError(path, f"line {k}", problem)
                skipped.append((f"line {k}", problem))
                continue
            payload = bytes.fromhex(body)
            d = _len2dlc(len(payload)) if fd else len(payload)
        ch = names.setdefault(m["ch"], len(names) + 1)
        err = bool(can_id & _CAN_ERR_FLAG) and len(id_str) == 8
        t_l.append(float(m["t"]))
        ch_l.append(ch)
        id_l.append(can_id & 0x1FFFFFFF)
        ext_l.append(len(id_str) > 3 or can_id > 0x7FF)
        dlc_l.append(d)
        len_l.append(len(payload))
        fd_l.append(fd)
        err_l.append(err)
        rtr_l.append(rtr)
        payloads.append(payload)
    n = len(t_l)
    data = np.zeros((n, MAX_DATA), np.uint8)
    lengths = np.array(len_l, np.int64)
    for width in np.unique(lengths):
        rows = np.flatnonzero(lengths == width)
        if width:
            blob = b"".join(payloads[i] for i in rows)
            data[rows, :width] = np.frombuffer(blob, np.uint8).reshape(-1, width)
    meta = {"path": str(path), "format": "log", "start_time": None,
            "channel_names": {v: k for k, v in names.items()}, "n_skipped_other": 0,
            "skipped": skipped}
    return CanFrames.from_columns(
        n, metadata=meta, timestamp_s=np.array(t_l, np.float64), channel=np.array(ch_l),
        arbitration_id=np.array(id_l, np.uint32), is_extended=np.array(ext_l, bool),
        dlc=np.array(dlc_l), length=lengths, data=data, is_fd=np.array(fd_l, bool),
        is_error=np.array(err_l, bool), is_remote=np.array(rtr_l, bool))


# --------------------------------------------------------------------------- MF4
def read_mf4(path: str | Path, *, lenient: bool = False) -> CanFrames:
    """Read an ASAM MDF 4 bus-logging file (``CAN_DataFrame``, ``CAN_RemoteFrame``,
    ``CAN_ErrorFrame`` channel groups) with asammdf.

    Parameters
    ----------
    path : str or Path
        ``.mf4`` file.
    lenient : bool
        Unused (asammdf either reads the file or fails); kept for a uniform signature.

    Returns
    -------
    CanFrames
        Frames sorted by time; timestamps [s] POSIX (header start + record time).

    Raises
    ------
    ImportError
        asammdf is not installed (``pip install thermid`` installs it).
    ReaderError
        The file cannot be opened or holds no CAN bus-logging group.
    """
    del lenient
    try:
        import asammdf
    except ImportError as exc:  # pragma: no cover - asammdf is a dependency
        raise ImportError("reading .mf4 CAN logs needs asammdf: pip install 'asammdf>=7.4' "
                          "(a dependency of thermid)") from exc
    path = Path(path)
    try:
        mdf = asammdf.MDF(path)
    except Exception as exc:  # asammdf raises many types
        raise ReaderError(path, None, f"asammdf cannot open the file ({exc})") from exc
    try:
        start = mdf.header.start_time
        start_time = start.timestamp() if start is not None else None
        parts: list[dict[str, np.ndarray]] = []
        n_groups = 0
        for gi, group in enumerate(mdf.groups):
            kind = group.channel_group.acq_name
            names = {ch.name for ch in group.channels}
            for frame_kind in ("CAN_DataFrame", "CAN_RemoteFrame", "CAN_ErrorFrame"):
                if frame_kind in names and (kind == frame_kind or kind is None
                                            or frame_kind in str(kind)):
                    break
            else:
                continue
            n_groups += 1
            cycles = int(group.channel_group.cycles_nr)
            if cycles == 0:
                continue

            def get(name: str, _gi: int = gi, _kind: str = frame_kind,
                    _names: set = names) -> np.ndarray | None:
                full = f"{_kind}.{name}"
                if full not in _names:
                    return None
                return np.asarray(mdf.get(full, group=_gi, raw=True).samples)

            t = np.asarray(mdf.get(f"{frame_kind}.BusChannel", group=gi).timestamps)
            if t.size != cycles:
                t = np.asarray(mdf.get_master(gi))
            n = t.size
            part: dict[str, np.ndarray] = {"timestamp_s": t.astype(np.float64)}
            for col, name in (("channel", "BusChannel"), ("arbitration_id", "ID"),
                              ("is_extended", "IDE"), ("dlc", "DLC"),
                              ("length", "DataLength"), ("is_fd", "EDL")):
                v = get(name)
                part[col] = np.zeros(n, np.int64) if v is None else v.astype(np.int64)
            raw_bytes = get("DataBytes")
            data = np.zeros((n, MAX_DATA), np.uint8)
            if raw_bytes is not None and frame_kind == "CAN_DataFrame":
                rb = np.asarray(raw_bytes)
                if rb.dtype != np.uint8:
                    rb = np.array([np.frombuffer(bytes(r), np.uint8) for r in rb])
                w = min(rb.shape[1], MAX_DATA)
                data[:, :w] = rb[:, :w]
                lens = np.minimum(part["length"], w)
                data[:, :w][np.arange(w)[None, :] >= lens[:, None]] = 0
                part["length"] = lens
            else:
                part["length"] = np.zeros(n, np.int64)
            part["arbitration_id"] = part["arbitration_id"] & 0x1FFFFFFF
            part["is_error"] = np.full(n, frame_kind == "CAN_ErrorFrame")
            part["is_remote"] = np.full(n, frame_kind == "CAN_RemoteFrame")
            part["data"] = data
            parts.append(part)
    finally:
        mdf.close()
    if n_groups == 0:
        raise ReaderError(path, None, "no CAN bus-logging channel group (CAN_DataFrame) found")
    keys = ["timestamp_s", "channel", "arbitration_id", "is_extended", "dlc", "length",
            "is_fd", "is_error", "is_remote", "data"]
    if parts:
        cols = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    else:
        cols = {k: np.zeros((0, MAX_DATA) if k == "data" else 0) for k in keys}
    order = np.argsort(cols["timestamp_s"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    cols["timestamp_s"] = cols["timestamp_s"] + (start_time or 0.0)
    meta = {"path": str(path), "format": "mf4", "start_time": start_time,
            "n_skipped_other": 0, "skipped": []}
    return CanFrames.from_columns(len(order), metadata=meta, **cols)


# --------------------------------------------------------------------------- dispatch
#: CAN log readers by lower-case file suffix.
READERS: dict[str, Callable[..., CanFrames]] = {
    ".blf": read_blf,
    ".asc": read_asc,
    ".log": read_candump,
    ".mf4": read_mf4,
}


def read_can_log(path: str | Path, *, lenient: bool = False) -> CanFrames:
    """Read a CAN log, choosing the reader by the file suffix (see :data:`READERS`).

    Parameters
    ----------
    path : str or Path
        ``.blf``, ``.asc``, ``.log`` (candump -L) or ``.mf4``/``.MF4`` file.
    lenient : bool
        Skip damaged parts (recorded in ``metadata["skipped"]``) instead of raising.

    Returns
    -------
    CanFrames

    Raises
    ------
    ReaderError
        Unknown suffix (names the supported ones), missing file, or a damaged file.
    """
    path = Path(path)
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise ReaderError(path, None, f"unsupported CAN log suffix {path.suffix!r}; "
                          f"supported: {', '.join(sorted(READERS))}")
    if not path.is_file():
        raise ReaderError(path, None, "file not found")
    return reader(path, lenient=lenient)
