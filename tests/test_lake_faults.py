"""Fault injection on the lake: a full disk during a re-ingest, kills at random points,
concurrent runs, a read-only lake, a busy lock. After each: the lake is consistent (every
listed day complete and readable, manifest equal to the committed days), every good day
byte-identical to a clean run, raw files untouched, and the next run finishes the work.

No root and no special file system: write failures come from wrapping the lake's write
primitive (``thermid.atomic.write_file``), crashes from SIGKILL-ing a forkserver child at a
seeded operation count (or after a seeded delay).
"""

from __future__ import annotations

import errno
import multiprocessing as mp
import os
import re
import shutil
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import typer
from _daybuilder import LOGGERS, build_day
from typer.testing import CliRunner

import thermid
from thermid import atomic
from thermid.cli import ingest as cli_ingest
from thermid.errors import LakeLockedError, WriteError
from thermid.pipelines import lake as lk
from thermid.pipelines.ingest import hash_day, ingest_all

KEEP = {n: LOGGERS[n] for n in ("EL_IP", "EL_FH")}
N_SEEDS = 20

_CTX = mp.get_context("forkserver")
# children fork from a server that has imported the readers once (the server takes
# importable names only: tests/ is not on its path, so _lake_child is imported per child)
_CTX.set_forkserver_preload([
    "thermid.pipelines.ingest", "thermid.pipelines.decode", "thermid.vehicles",
    "thermid.pipelines.readers", "thermid.pipelines.readers.easylog",
    "thermid.pipelines.readers.toa5", "thermid.pipelines.readers.flowbench"])


def _tiny_day(root: Path, i: int) -> Path:
    d = build_day(root, "V01", f"2026-01-1{i}_tiny", seed=i, duration_s=120, weather=False,
                  loggers=KEEP, manifest_offsets={n: 0.0 for n in KEEP})
    for n in set(LOGGERS) - set(KEEP):
        (d / "easylog" / f"{n}.csv").unlink()
    return d


def _lake_bytes(lake: Path) -> dict[str, bytes]:
    return {p.relative_to(lake).as_posix(): p.read_bytes() for p in sorted(lake.rglob("*"))
            if p.is_file()}


def _day_bytes(lake: Path, key) -> dict[str, bytes]:
    files = [lk.report_path(lake, *key)]
    for kind in lk.KINDS:
        files += sorted(lk.partition_dir(lake, kind, *key).glob("*"))
    return {p.relative_to(lake).as_posix(): p.read_bytes() for p in files if p.is_file()}


@dataclass
class World:
    days: list[Path]
    raw_hashes: dict[str, dict[str, str]]
    v1: Path  # days 0-2 ingested as code version "1"
    v2: Path  # days 0-2 ingested as code version "2" (the target of every re-ingest)
    all_v1: Path  # days 0-3 as version "1"
    ops_reingest: int  # write/rename operations of the re-ingest v1 -> v2
    ops_fresh: int  # ... of ingesting days 0-2 into an empty lake
    writes_reingest: int  # write_file calls of the re-ingest


def _counting(monkeypatch, counts: dict[str, int]) -> None:
    write_file, replace = atomic.write_file, atomic.replace

    def w(*a, **k):
        counts["write"] += 1
        return write_file(*a, **k)

    def r(*a, **k):
        counts["replace"] += 1
        return replace(*a, **k)

    monkeypatch.setattr(atomic, "write_file", w)
    monkeypatch.setattr(atomic, "replace", r)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> World:
    root = tmp_path_factory.mktemp("raw")
    days = [_tiny_day(root, i) for i in range(4)]
    refs = tmp_path_factory.mktemp("refs")
    with pytest.MonkeyPatch.context() as mpatch:
        mpatch.setattr(thermid, "__version__", "1")
        assert [r.status for r in ingest_all(days[:3], refs / "v1").reports] == ["ingested"] * 3
        ingest_all(days, refs / "all_v1")
        mpatch.setattr(thermid, "__version__", "2")
        ingest_all(days[:3], refs / "v2")
        shutil.copytree(refs / "v1", refs / "count")
        c1 = {"write": 0, "replace": 0}
        with pytest.MonkeyPatch.context() as m2:
            _counting(m2, c1)
            ingest_all(days[:3], refs / "count")
        c2 = {"write": 0, "replace": 0}
        with pytest.MonkeyPatch.context() as m2:
            _counting(m2, c2)
            ingest_all(days[:3], refs / "fresh")
    assert _lake_bytes(refs / "count") == _lake_bytes(refs / "v2")  # re-ingest == clean run
    return World(days, {str(d): hash_day(d) for d in days}, refs / "v1", refs / "v2",
                 refs / "all_v1", c1["write"] + c1["replace"], c2["write"] + c2["replace"],
                 c1["write"])


def _assert_listed_days_good(lake: Path, world: World) -> None:
    """Every listed day is complete, readable and byte-identical to its v1 or v2 copy."""
    keys = lk.list_days(lake)
    committed = set(lk.committed_days(lake))
    for key in keys:
        assert key in committed, key
        got = _day_bytes(lake, key)
        assert got in (_day_bytes(world.v1, key), _day_bytes(world.v2, key)), key
        assert len(lk.read_day(lake, *key)) > 100
    for d in world.days:
        assert hash_day(d) == world.raw_hashes[str(d)]  # raw files untouched


def _ingest_app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _main() -> None:
        """thermid (ingest only)."""

    cli_ingest.register(app)
    return app


# ----------------------------------------------------------------------------- ENOSPC
@pytest.mark.parametrize("frac", [0.0, 0.4, 0.75, 1.0])
def test_enospc_during_reingest_loses_no_day(world, tmp_path, monkeypatch, frac):
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    before = _lake_bytes(lake)
    monkeypatch.setattr(thermid, "__version__", "2")  # code-version bump: every day redone
    n_fail = 1 + int(frac * (world.writes_reingest - 1))
    calls = [0]
    write_file = atomic.write_file

    def full_disk(path, writer, **kw):
        calls[0] += 1
        if calls[0] != n_fail:
            return write_file(path, writer, **kw)

        def half(f):
            f.write(b"PAR1 half a file")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        return write_file(path, half, **kw)

    monkeypatch.setattr(atomic, "write_file", full_disk)
    res = CliRunner().invoke(_ingest_app(), ["ingest", *map(str, world.days[:3]),
                                             "--lake", str(lake)])
    assert res.exit_code == 1, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "[Errno 28 ENOSPC] No space left on device" in lines[0]
    assert f"cannot write {lake}" in lines[0] and "keeps every day" in lines[0]
    assert "Traceback" not in res.output
    assert lk.check_lake(lake) == []
    assert len(lk.list_days(lake)) == 3  # no day lost
    _assert_listed_days_good(lake, world)
    if frac == 0.0:
        assert _lake_bytes(lake) == before  # failed at the first write: nothing changed
    monkeypatch.setattr(atomic, "write_file", write_file)
    s = ingest_all(world.days[:3], lake)
    assert all(r.status in ("ingested", "skipped") for r in s.reports)
    assert _lake_bytes(lake) == _lake_bytes(world.v2)


def test_write_error_in_a_worker_process_stops_the_run(world, tmp_path, monkeypatch):
    """A write failure raised in a pool worker reaches the caller as WriteError."""
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    monkeypatch.setattr(thermid, "__version__", "2")
    (lake / ".tmp").write_bytes(b"")  # staging root is a file: every staging write fails
    # (recovery would remove a folder; a plain file named .tmp blocks mkdir with ENOTDIR)
    monkeypatch.setattr(lk, "recover_lake", lambda lake: [])
    with pytest.raises(WriteError, match=r"cannot create folder .*\.tmp/[0-9a-f]+: "
                                         r"\[Errno (17|20) E(EXIST|NOTDIR)\]"):
        ingest_all(world.days[:3], lake, executor="process", n_workers=2)
    (lake / ".tmp").unlink()
    assert _lake_bytes(lake) == _lake_bytes(world.v1)


# ----------------------------------------------------------------------------- crashes
def test_random_kills_leave_a_consistent_lake_and_the_next_run_finishes(world, tmp_path,
                                                                       monkeypatch):
    import _lake_child

    monkeypatch.setattr(thermid, "__version__", "2")
    outcomes = []
    for seed in range(N_SEEDS):
        rng = np.random.default_rng(seed)
        lake = tmp_path / f"lake{seed}"
        reingest = seed % 2 == 0
        if reingest:
            shutil.copytree(world.v1, lake)
        total = world.ops_reingest if reingest else world.ops_fresh
        by_delay = seed >= N_SEEDS - 4
        kill_at = None if by_delay else int(rng.integers(1, total + 1))
        p = _CTX.Process(target=_lake_child.run_ingest,
                         args=([str(d) for d in world.days[:3]], str(lake), "2", kill_at))
        p.start()
        if by_delay:
            time.sleep(float(rng.uniform(0.05, 1.2)))
            try:
                os.kill(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass  # the run finished before the kill (exit code 0, checked below)
        p.join(60)
        outcomes.append(p.exitcode)
        assert p.exitcode in (-signal.SIGKILL, 0), (seed, p.exitcode)
        if lake.exists():
            _assert_listed_days_good(lake, world)  # before any recovery
        s = ingest_all(world.days[:3], lake, progress=False)  # the next run
        assert all(r.status in ("ingested", "skipped") for r in s.reports), seed
        assert lk.check_lake(lake) == [], seed
        assert _lake_bytes(lake) == _lake_bytes(world.v2), seed
        shutil.rmtree(lake)
    assert outcomes[:N_SEEDS - 4] == [-signal.SIGKILL] * (N_SEEDS - 4)  # every count hit


def test_recovery_finishes_a_commit_cut_between_renames(world, tmp_path, monkeypatch):
    """Die after the old report was moved aside and one table replaced: the day is hidden,
    the next start rolls the commit forward."""
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    monkeypatch.setattr(thermid, "__version__", "2")
    key = lk.list_days(lake)[0]
    replace = atomic.replace
    n = [0]

    class Died(BaseException):
        pass

    def dying(src, dst):
        n[0] += 1
        if n[0] == 3:
            raise Died
        return replace(src, dst)

    monkeypatch.setattr(atomic, "replace", dying)
    monkeypatch.setattr(lk, "_rollback", lambda lake, st: (_ for _ in ()).throw(OSError()))
    with pytest.raises(Died):
        ingest_all(world.days[:1], lake)
    monkeypatch.undo()
    monkeypatch.setattr(thermid, "__version__", "2")
    assert key not in lk.list_days(lake)  # half-committed: not visible
    assert any((lake / ".tmp").glob("*/intent.json"))
    actions = lk.recover_lake(lake)
    assert actions == [f"finished the interrupted replace of {key.vehicle}/{key.test_day}"]
    assert _day_bytes(lake, key) == _day_bytes(world.v2, key)


def test_leftovers_cleaned_and_missing_manifest_rebuilt(world, tmp_path):
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    want = (lake / "manifest.json").read_bytes()
    (lake / "manifest.json").unlink()
    (lake / ".tmp" / "deadbeef" / "fused").mkdir(parents=True)
    (lake / ".tmp" / "deadbeef" / "fused" / "part-0.parquet").write_bytes(b"PAR1 partial")
    old = lake / "fused" / "vehicle=V01" / ".old-0123abcd"
    old.mkdir()
    (old / "part-0.parquet").write_bytes(b"old")
    (lake / "days" / "V01" / ".x.json.abc.tmp").write_bytes(b"{")
    problems = lk.check_lake(lake)
    assert "manifest.json is missing" in problems and len(problems) == 4
    with pytest.MonkeyPatch.context() as m:
        m.setattr(thermid, "__version__", "1")
        s = ingest_all(world.days[:3], lake)
    assert [r.status for r in s.reports] == ["skipped"] * 3  # rebuilt manifest: up to date
    assert (lake / "manifest.json").read_bytes() == want
    assert lk.check_lake(lake) == [] and _lake_bytes(lake) == _lake_bytes(world.v1)


def test_incomplete_day_is_hidden_and_reingested(world, tmp_path):
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    key = lk.list_days(lake)[1]
    victim = next(lk.partition_dir(lake, "raw", *key).glob("*.parquet"))
    victim.unlink()
    assert f"{key.vehicle}/{key.test_day} is listed but incomplete" in lk.check_lake(lake)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(thermid, "__version__", "1")
        s = ingest_all(world.days[:3], lake)
    assert sorted(r.status for r in s.reports) == ["ingested", "skipped", "skipped"]
    assert _lake_bytes(lake) == _lake_bytes(world.v1)


# ----------------------------------------------------------------------------- concurrency
def test_two_concurrent_ingests_list_every_day(world, tmp_path):
    import _lake_child

    lake = tmp_path / "lake"
    logs = [tmp_path / "wait_a.txt", tmp_path / "wait_b.txt"]
    ps = [_CTX.Process(target=_lake_child.run_ingest,
                       args=([str(d) for d in sel], str(lake), "1", None, str(log)))
          for sel, log in ((world.days[0:3], logs[0]), (world.days[1:4], logs[1]))]
    for p in ps:
        p.start()
    for p in ps:
        p.join(120)
    assert [p.exitcode for p in ps] == [0, 0]
    assert len(lk.list_days(lake)) == 4
    assert lk.check_lake(lake) == []
    assert _lake_bytes(lake) == _lake_bytes(world.all_v1)
    # the holder writes its pid into the lock file just after taking the lock: a waiter
    # that looks in between names "another process" (seen under load), else the pid
    waited = [log.read_text() for log in logs if log.exists()]
    assert all(re.fullmatch(rf"lake {re.escape(str(lake))} is locked by (pid \d+.*|another process); "
                            "waiting for it to finish", w) for w in waited), waited


def test_busy_lock_waits_with_a_message_or_times_out(world, tmp_path):
    lake = tmp_path / "lake"
    lake.mkdir()
    with lk.lake_lock(lake):
        t0 = time.monotonic()
        with pytest.raises(LakeLockedError, match=r"locked by pid \d+ on .* since .*; gave up "
                                                  r"after 0\.[3-9] s.*--lock-timeout"):
            ingest_all(world.days[:1], lake, lock_timeout_s=0.3)
        assert time.monotonic() - t0 < 5
    assert not (lake / ".lock").exists()  # released and removed
    messages = []
    held = threading.Event()

    def hold() -> None:
        with lk.lake_lock(lake):
            held.set()
            time.sleep(0.5)

    t = threading.Thread(target=hold)
    t.start()
    held.wait(5)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(thermid, "__version__", "1")
        s = ingest_all(world.days[:1], lake, on_lock_wait=messages.append)
    t.join()
    assert s.reports[0].status == "ingested"
    assert len(messages) == 1 and "waiting for it to finish" in messages[0]
    res = CliRunner().invoke(_ingest_app(), ["ingest", str(world.days[0]), "--lake",
                                             str(tmp_path / "lake2"), "--lock-timeout", "0"])
    assert res.exit_code == 0, res.output


# ----------------------------------------------------------------------------- read-only
def _read_only(monkeypatch) -> None:
    """What a read-only lake does to every write primitive (EROFS), without root."""
    def refuse(path, *a, **k):
        raise WriteError(path, OSError(errno.EROFS, os.strerror(errno.EROFS)))

    monkeypatch.setattr(atomic, "write_file", refuse)
    monkeypatch.setattr(atomic, "replace", lambda src, dst: refuse(dst))
    monkeypatch.setattr(atomic, "makedirs", lambda p: Path(p) if Path(p).is_dir() else refuse(p))
    monkeypatch.setattr(lk, "_open_lock", lambda path: None)


def test_read_only_lake_skip_all_needs_no_write_and_changes_give_one_line(world, tmp_path,
                                                                          monkeypatch):
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    monkeypatch.setattr(thermid, "__version__", "1")
    _read_only(monkeypatch)
    app = _ingest_app()
    args = ["ingest", *map(str, world.days[:3]), "--lake", str(lake)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0 and "3 skipped" in res.stdout, res.output
    monkeypatch.setattr(thermid, "__version__", "2")
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 1
    assert res.stderr.strip().count("\n") == 0 and "[Errno 30 EROFS]" in res.stderr
    assert _lake_bytes(lake) == _lake_bytes(world.v1)


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_really_read_only_lake(world, tmp_path, monkeypatch):
    lake = tmp_path / "lake"
    shutil.copytree(world.v1, lake)
    monkeypatch.setattr(thermid, "__version__", "1")
    for p in [lake, *lake.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    try:
        assert [r.status for r in ingest_all(world.days[:3], lake).reports] == ["skipped"] * 3
        monkeypatch.setattr(thermid, "__version__", "2")
        with pytest.raises(WriteError, match=r"\[Errno 13 EACCES\]"):
            ingest_all(world.days[:3], lake)
    finally:
        for p in [lake, *lake.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_outputs_get_the_users_umask(world, tmp_path):
    old = os.umask(0o002)
    try:
        with pytest.MonkeyPatch.context() as m:
            m.setattr(thermid, "__version__", "1")
            ingest_all(world.days[:1], tmp_path / "lake")
    finally:
        os.umask(old)
    files = [p for p in (tmp_path / "lake").rglob("*") if p.is_file()]
    assert files and {oct(p.stat().st_mode & 0o777) for p in files} == {"0o664"}
    dirs = [p for p in (tmp_path / "lake").rglob("*") if p.is_dir()]
    assert {oct(p.stat().st_mode & 0o777) for p in dirs} == {"0o775"}
