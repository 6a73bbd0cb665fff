"""Benchmark: thermid CAN readers + vectorised decoder against python-can + cantools.

Generates (seeded, cached in the temp dir) a 2-million-frame BLF and ASC log of a small
DBC with several 8-byte messages, then measures in the same run, on one core:

* python-can ``BLFReader``/``ASCReader`` + cantools ``decode_message`` per frame on a
  subset (200 k frames), scaled per frame;
* thermid ``read_can_log`` + ``decode_frames`` on all frames.

Usage: ``python bench/ingest.py [--frames N] [--subset N]``. The table gives wall-clock
and process-CPU rates; the last three lines ``blf_frames_per_s=``, ``blf_vs_pythoncan=``
and ``asc_vs_pythoncan=`` use CPU time (single-threaded code, so one core), which stays
meaningful when other jobs share the machine.
"""

from __future__ import annotations

import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import itertools  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

DBC_TEXT = """VERSION ""

NS_ :

BS_:

BU_: ECU

BO_ 256 Engine: 8 ECU
 SG_ EngSpd : 0|16@1+ (0.25,0) [0|16383.75] "rpm" ECU
 SG_ EngCltTmp : 16|8@1+ (1,-40) [-40|215] "degC" ECU
 SG_ ThrottlePos : 24|8@1+ (0.392157,0) [0|100] "%" ECU
 SG_ EngTorque : 32|16@1- (0.1,0) [-3276.8|3276.7] "Nm" ECU
 SG_ Counter : 48|4@1+ (1,0) [0|15] "" ECU

BO_ 291 Climate: 8 ECU
 SG_ OtsAirTmp : 7|8@0+ (0.5,-40) [-40|87.5] "degC" ECU
 SG_ CabinTmp : 15|12@0+ (0.1,-40) [-40|369.5] "degC" ECU
 SG_ BlowerPct : 19|8@0+ (0.5,0) [0|127.5] "%" ECU
 SG_ SolarW : 39|16@0+ (1,0) [0|65535] "W/m2" ECU

BO_ 2214592512 HvBattery: 8 ECU
 SG_ HvVolt : 0|16@1+ (0.05,0) [0|3276.75] "V" ECU
 SG_ HvCurr : 16|16@1- (0.05,0) [-1638.4|1638.35] "A" ECU
 SG_ HvTemp : 32|8@1- (1,0) [-128|127] "degC" ECU
 SG_ Soc : 40|10@1+ (0.1,0) [0|102.3] "%" ECU

BO_ 512 Vehicle: 8 ECU
 SG_ VehSpd : 7|16@0+ (0.015625,0) [0|1023.98] "km/h" ECU
 SG_ HeaterPwr : 23|12@0+ (0.01,0) [0|40.95] "kW" ECU
 SG_ CmpPwr : 27|12@0- (0.01,0) [-20.48|20.47] "kW" ECU
 SG_ Gear : 56|4@1+ (1,0) [0|15] "" ECU
"""


def _generate(path_blf: Path, path_asc: Path, n_frames: int, seed: int = 0) -> None:
    """Write the seeded BLF and ASC logs with python-can's writers (slow, cached)."""
    import can

    rng = np.random.default_rng(seed)
    ids = np.array([256, 291, 0x4000000, 512], dtype=np.int64)  # HvBattery is 29-bit
    which = rng.integers(0, ids.size, n_frames)
    payload = rng.integers(0, 256, (n_frames, 8), dtype=np.uint8)
    t = 1.7e9 + np.cumsum(rng.uniform(50e-6, 1e-3, n_frames))
    for path, writer_cls in ((path_blf, can.BLFWriter), (path_asc, can.ASCWriter)):
        if path.exists():
            continue
        tmp = path.with_suffix(path.suffix + ".part")
        writer = writer_cls(tmp)
        for i in range(n_frames):
            arb = int(ids[which[i]])
            writer.on_message_received(can.Message(
                timestamp=float(t[i]), arbitration_id=arb, is_extended_id=arb > 0x7FF,
                dlc=8, data=payload[i].tobytes(), channel=0))
        writer.stop()
        tmp.rename(path)


def _pythoncan(path: Path, db, subset: int) -> tuple[float, float, int]:
    """Wall and CPU seconds per frame of python-can reading + cantools decoding, frames done."""
    import can

    reader_cls = can.BLFReader if path.suffix == ".blf" else can.ASCReader
    decode = db.decode_message
    t0, c0 = time.perf_counter(), time.process_time()
    n = 0
    for msg in itertools.islice(reader_cls(str(path)), subset):
        decode(msg.arbitration_id, msg.data, decode_choices=False, scaling=True)
        n += 1
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n, n


def _ours(path: Path, db, repeat: int = 3) -> tuple[float, float, int, float, float]:
    """Best-of-``repeat`` wall and CPU time [s] of read + decode, frames, read, decode [s]."""
    from thermid.pipelines.decode import decode_frames
    from thermid.pipelines.readers import read_can_log

    best = (np.inf, np.inf, 0, 0.0, 0.0)
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        frames = read_can_log(path)
        t1 = time.perf_counter()
        result = decode_frames(frames, db)
        t2, c2 = time.perf_counter(), time.process_time()
        assert sum(len(df) for df in result.signals.values()) == len(frames)
        if c2 - c0 < best[1]:
            best = (t2 - t0, c2 - c0, len(frames), t1 - t0, t2 - t1)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2_000_000)
    parser.add_argument("--subset", type=int, default=200_000)
    args = parser.parse_args()

    import cantools

    db = cantools.database.load_string(DBC_TEXT, database_format="dbc")
    cache = Path(tempfile.gettempdir()) / "thermid_bench_ingest"
    cache.mkdir(exist_ok=True)
    blf = cache / f"bench_{args.frames}.blf"
    asc = cache / f"bench_{args.frames}.asc"
    t0 = time.perf_counter()
    _generate(blf, asc, args.frames)
    gen_s = time.perf_counter() - t0

    # warm the numba cache (compilation is not part of the measurement)
    from thermid.pipelines.decode import decode_frames
    from thermid.pipelines.readers import read_can_log

    for path in (blf, asc):
        decode_frames(read_can_log(path).take(slice(0, 1000)), db)

    rows = []
    for label, path in (("blf", blf), ("asc", asc)):
        pc_wall, pc_cpu, pc_n = _pythoncan(path, db, args.subset)
        wall, cpu, n, read_s, dec_s = _ours(path, db)
        rows.append({"fmt": label, "n": n, "pc_n": pc_n, "pc_wall": 1 / pc_wall,
                     "pc_cpu": 1 / pc_cpu, "wall": n / wall, "cpu": n / cpu, "read": read_s,
                     "dec": dec_s, "ratio_wall": pc_wall * n / wall,
                     "ratio_cpu": pc_cpu * n / cpu})

    print(f"generation/cache: {gen_s:.1f} s ({cache})")
    print("rates in frames/s; wall = elapsed time, cpu = process CPU time (one core; robust "
          "when other jobs share the machine)")
    print(f"{'fmt':<4} {'frames':>9} {'pc subset':>9} {'pc wall':>9} {'pc cpu':>9} "
          f"{'ours wall':>10} {'ours cpu':>10} {'read[s]':>8} {'decode[s]':>9} "
          f"{'x wall':>7} {'x cpu':>7}")
    for r in rows:
        print(f"{r['fmt']:<4} {r['n']:>9d} {r['pc_n']:>9d} {r['pc_wall']:>9.0f} "
              f"{r['pc_cpu']:>9.0f} {r['wall']:>10.0f} {r['cpu']:>10.0f} {r['read']:>8.3f} "
              f"{r['dec']:>9.3f} {r['ratio_wall']:>6.1f}x {r['ratio_cpu']:>6.1f}x")
    blf_row, asc_row = rows
    print(f"blf_frames_per_s={blf_row['cpu']:.0f}")
    print(f"blf_vs_pythoncan={blf_row['ratio_cpu']:.1f}")
    print(f"asc_vs_pythoncan={asc_row['ratio_cpu']:.1f}")

if __name__ == "__main__":
    main()
