"""Shared test fleets and lakes: built once, cached on disk, reused by every test run.

A fleet is a folder (``raw/`` test days written by :mod:`thermid.testbench`, ``lake/``
ingested by :mod:`thermid.pipelines.ingest`, whatever else its builder writes) made by a
*builder*: a module-level function ``build(root: Path, **spec) -> dict`` that writes into
``root`` and returns JSON-ready metadata (day keys, truths) for the tests.

:func:`fleet` keys the folder by a SHA-256 of

- the source of every module that can change the bytes written: the packages
  :data:`CODE_PACKAGES` and every ``thermid`` module they import (found by reading their
  ``import`` statements, function-level ones included), with the package ``__init__``
  files on the way;
- the versions of Python and of the libraries that write the files (:data:`LIBRARIES`);
- the builder's name, the source of its module, and the spec (its keyword arguments).

The cache lives in ``$THERMID_TEST_CACHE`` (default ``.test-cache/`` in the repository
root, gitignored). Under pytest-xdist two workers never build the same fleet at once: the
build holds an exclusive ``fcntl`` lock on the entry's lock file, a user holds a shared
one for as long as its process lives, so an entry in use is never pruned. A fleet is
built in its final folder (the lake records each raw day's absolute folder, ``day_dir``,
and ingest compares it on a re-ingest, so a renamed build would hold wrong paths) and
becomes visible only when its ``complete.json`` marker is written last, atomically; a
folder without the marker (a build that was killed) is removed and built again.

Tests must never modify a shared fleet: :func:`fleet` records every file's size and
mtime in the marker and :func:`check_unchanged` (run at the end of the session by
``tests/conftest.py``) fails naming the changed files, and drops the entry so the next
run builds it afresh. A test that needs to change a fleet copies it (:func:`copy_of`).
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib.metadata
import inspect
import json
import multiprocessing
import os
import re
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from thermid.pipelines.ingest import ingest_all
from thermid.testbench.fleet import make_day, make_sample

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "thermid"
CODE_PACKAGES = ("testbench", "sim", "pipelines", "data_schema", "vehicles")
"""Packages of ``thermid`` that write and ingest the test days (their data files too)."""
LIBRARIES = ("numpy", "scipy", "pandas", "pyarrow", "python-can", "cantools", "numba", "pyyaml")
"""Libraries whose version can change the bytes of a written day or lake."""
MARKER = "complete.json"
PRUNE_AFTER_S = 3600.0
"""An entry of a fleet under another key is removed once this old [s] and not in use."""

_held: dict[Path, int] = {}  # entry folder -> file descriptor holding its shared lock
_used: dict[Path, dict[str, list[int]]] = {}  # entry folder -> fingerprint at first use


def cache_root() -> Path:
    """The cache folder: ``$THERMID_TEST_CACHE``, else ``<repo>/.test-cache``."""
    return Path(os.environ.get("THERMID_TEST_CACHE") or REPO / ".test-cache").resolve()


def _module_files(module: str) -> list[Path]:
    """Files run by ``import <module>`` for a ``thermid`` module: its package
    ``__init__`` files and the module itself (file or package)."""
    parts = module.split(".")
    if parts[0] != "thermid":
        return []
    out = []
    for i in range(1, len(parts) + 1):
        base = REPO.joinpath(*parts[:i])
        for f in (base / "__init__.py", base.with_suffix(".py")):
            if f.is_file():
                out.append(f)
    return out


_FROM = re.compile(r"^[ \t]*from[ \t]+([.\w]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+([^\n]+)", re.M)


def _imports(path: Path) -> set[str]:
    """``thermid`` modules named by the import statements of one file (any depth)."""
    pkg = list(path.relative_to(REPO).parts[:-1])  # the package a relative import starts from
    text = path.read_text(encoding="utf-8")
    names: set[str] = set()
    for line in _IMPORT.findall(text):
        names.update(n.split()[0] for n in line.split("#")[0].split(",") if n.strip())
    for mod, what in _FROM.findall(text):
        level = len(mod) - len(mod.lstrip("."))
        if level:
            rest = mod[level:]
            mod = ".".join(pkg[:len(pkg) - level + 1] + ([rest] if rest else []))
        names.add(mod)
        for n in re.sub(r"#[^\n]*", "", what).strip("()").split(","):
            if n.strip():
                names.add(f"{mod}.{n.split()[0]}")  # a submodule imported by name
    return {n for n in names if n == "thermid" or n.startswith("thermid.")}


def code_files() -> list[Path]:
    """Every file whose content can change a fleet: :data:`CODE_PACKAGES` (all files but
    caches) and the transitive closure of the ``thermid`` modules they import."""
    files = {f for p in CODE_PACKAGES for f in (PACKAGE / p).rglob("*")
             if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc"}
    todo = [f for f in files if f.suffix == ".py"]
    while todo:
        for mod in _imports(todo.pop()):
            for f in _module_files(mod):
                if f not in files:
                    files.add(f)
                    todo.append(f)
    return sorted(files)


def _versions() -> dict[str, str]:
    out = {"python": sys.version}
    for lib in LIBRARIES:
        try:
            out[lib] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            out[lib] = "absent"
    return out


_CODE_HASH: list[str] = []


def code_hash() -> str:
    """SHA-256 over :func:`code_files` (paths and bytes) and the library versions."""
    if not _CODE_HASH:
        h = hashlib.sha256(json.dumps(_versions(), sort_keys=True).encode())
        for f in code_files():
            h.update(f.relative_to(REPO).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
        _CODE_HASH.append(h.hexdigest())
    return _CODE_HASH[0]


def fleet_key(build: Callable[..., dict], spec: dict[str, Any]) -> str:
    """Cache key of one fleet: code hash, builder name and the source of its whole module
    (its helpers too), spec (16 hex digits)."""
    source = Path(inspect.getsourcefile(build)).read_bytes().decode()
    body = json.dumps({"code": code_hash(), "builder": f"{build.__module__}.{build.__qualname__}",
                       "source": source, "spec": spec},
                      sort_keys=True, default=repr)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


def fingerprint(root: Path) -> dict[str, list[int]]:
    """``{relative path: [size, mtime_ns]}`` of every file under ``root`` but the marker."""
    return {p.relative_to(root).as_posix(): [p.stat().st_size, p.stat().st_mtime_ns]
            for p in sorted(root.rglob("*"))
            if p.is_file() and not (p.parent == root and MARKER in p.name)}


def _write_marker(entry: Path, meta: dict) -> None:
    tmp = entry / f".{MARKER}.{os.getpid()}"
    tmp.write_text(json.dumps({"meta": meta, "files": fingerprint(entry)}, sort_keys=True))
    os.replace(tmp, entry / MARKER)


def _read_marker(entry: Path) -> dict | None:
    try:
        return json.loads((entry / MARKER).read_text())
    except FileNotFoundError:
        return None


def _prune(root: Path, name: str, keep: Path) -> None:
    """Remove entries of fleet ``name`` under other keys, older than
    :data:`PRUNE_AFTER_S` and not held by any process."""
    for entry in root.glob(f"{name}-*"):
        if entry == keep or not entry.is_dir():
            continue
        lock = root / ".locks" / f"{entry.name}.lock"
        try:
            if time.time() - entry.stat().st_mtime < PRUNE_AFTER_S:
                continue
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        shutil.rmtree(entry, ignore_errors=True)
        lock.unlink(missing_ok=True)
        os.close(fd)


def fleet(name: str, build: Callable[..., dict], **spec: Any) -> tuple[Path, dict]:
    """The folder and metadata of fleet ``name`` made by ``build(root, **spec)``,
    from the cache or built now (once, whatever the number of xdist workers).

    Parameters
    ----------
    name : fleet name (folder prefix in the cache)
    build : module-level builder ``build(root, **spec) -> dict`` (JSON-ready metadata)
    spec : the builder's keyword arguments (JSON-ready; part of the key)

    Returns
    -------
    (entry folder, metadata returned by the builder, as JSON round-tripped)
    """
    root = cache_root()
    entry = root / f"{name}-{fleet_key(build, spec)}"
    (root / ".locks").mkdir(parents=True, exist_ok=True)
    if entry not in _held:
        fd = os.open(root / ".locks" / f"{entry.name}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, fcntl.LOCK_SH)
        if _read_marker(entry) is None:
            fcntl.flock(fd, fcntl.LOCK_EX)  # one builder; the other worker waits here
            if _read_marker(entry) is None:
                shutil.rmtree(entry, ignore_errors=True)  # a killed build's leftovers
                entry.mkdir(parents=True)
                meta = build(entry, **spec)
                _write_marker(entry, json.loads(json.dumps(meta)))
            fcntl.flock(fd, fcntl.LOCK_SH)
        _held[entry] = fd
        _prune(root, name, entry)
    marker = _read_marker(entry)
    _used.setdefault(entry, marker["files"])
    return entry, marker["meta"]


def check_unchanged() -> list[str]:
    """Problems with the fleets used in this process: files changed, added or removed
    since they were built. A changed entry loses its marker (rebuilt next run)."""
    problems = []
    for entry, before in _used.items():
        now = fingerprint(entry)
        changed = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
        if changed:
            (entry / MARKER).unlink(missing_ok=True)
            problems.append(f"shared fleet {entry} was modified by a test ({len(changed)} files, "
                            f"e.g. {changed[:3]}); copy it first (tests/_fleets.copy_of)")
    return problems


def release() -> None:
    """Drop this process's shared locks (end of the session)."""
    for fd in _held.values():
        os.close(fd)
    _held.clear()


def copy_of(src: Path, dst: Path) -> Path:
    """A private copy of a shared fleet folder (or part of one) that a test may change."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(MARKER))
    return dst


def view(entry: Path, dst: Path) -> Path:
    """A writable folder ``dst`` whose children link to the shared fleet's (``raw``,
    ``lake``...): tests write their outputs beside the lake without touching the fleet."""
    dst.mkdir(parents=True, exist_ok=True)
    for child in sorted(entry.iterdir()):
        if MARKER not in child.name:
            (dst / child.name).symlink_to(child, target_is_directory=child.is_dir())
    return dst


def _make_day(args: tuple[Path, dict]) -> Path:
    out, kwargs = args
    return make_day(out, **kwargs)


def build_workers() -> int:
    """Processes a build uses: the CPUs this process may run on, at most 2 [-]."""
    return max(1, min(2, len(os.sched_getaffinity(0))))


def build_testbench_lake(root: Path, days: list) -> dict:
    """Builder: write testbench days into ``root/raw`` and ingest them into ``root/lake``.

    The days are written and ingested by :func:`build_workers` processes (byte-identical
    to a serial build: each day has its own seed, and ingest gives identical results in
    every executor mode), so a build keeps both cores busy while the other xdist worker
    waits for it.

    Parameters
    ----------
    root : fleet folder
    days : ``[group, make_day keyword arguments]`` per day, in writing order (``scenario``,
        ``effects``, ``seed``, ``vehicle`` and the scenario options of
        :func:`thermid.testbench.fleet.make_day`); ``group`` is any JSON value

    Returns
    -------
    ``{"groups": [[group, [day key "<vehicle>/<test_day>", ...]], ...],
    "reports": [[day key, ingest status, error], ...]}``; groups in first-seen order.
    """
    n = build_workers()
    jobs = [(root / "raw", kwargs) for _, kwargs in days]
    if n > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("forkserver")) as ex:
            written = list(ex.map(_make_day, jobs))
        summary = ingest_all(written, root / "lake", executor="process", n_workers=n,
                             progress=False)
    else:
        written = [_make_day(j) for j in jobs]
        summary = ingest_all(written, root / "lake", progress=False)
    groups: dict[str, list[str]] = {}
    for (group, _), d in zip(days, written, strict=True):
        groups.setdefault(json.dumps(group), []).append(f"{d.parent.name}/{d.name}")
    return {"groups": [[json.loads(g), keys] for g, keys in groups.items()],
            "reports": [[f"{r.vehicle_id}/{r.test_day}", r.status, r.error]
                        for r in summary.reports]}


def build_sample(root: Path, vehicles: list, scenarios: list, seed: int) -> dict:
    """Builder: the demo sample fleet in ``root/raw``, as ``thermid testbench make-sample
    --seed <seed> --vehicles <vehicles> --scenarios <scenarios>`` writes it
    (:func:`thermid.testbench.fleet.make_sample`, its default hidden effects).

    Returns
    -------
    ``{"days": ["<vehicle>/<test_day>", ...]}`` in writing order.
    """
    written = make_sample(root / "raw", seed=seed, vehicles=vehicles, scenarios=scenarios)
    return {"days": [f"{d.vehicle_id}/{d.test_day}" for d in written]}
