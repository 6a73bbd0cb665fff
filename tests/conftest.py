"""Session fixtures shared by every test module.

``shared_fleet(name, build, **spec)`` gives the folder and metadata of a testbench fleet
(raw days and their lake) built once for every test run and every xdist worker, cached
on disk by a hash of the code and the spec (:mod:`_fleets`). The folder is read-only for
the tests: the session fails at its end when a test changed it.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import time
from pathlib import Path

import _fleets
import pytest

from thermid.ident.greybox import single_threaded_blas

# One OpenBLAS thread in the test processes and their children (dvc stages, CLI and ingest
# subprocesses, forkserver workers): two xdist workers on two cores leave no core for a
# second BLAS thread, which then spins. Measured on this machine under load: the BEV CLI
# diagnosis (test_bev_cli, its lstsq/QR calls) 32 s CPU with the default two threads and
# 15 s with one; a tall lstsq + QR loop 17 s against 1.1 s. An OPENBLAS_NUM_THREADS given
# by the caller is kept.
_BLAS_THREADS_GIVEN = "OPENBLAS_NUM_THREADS" in os.environ
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
_SESSION = contextlib.ExitStack()


def pytest_configure(config):
    """Set this process's OpenBLAS to one thread: numpy is loaded (by a plugin) before
    this file, too early for the variable above to reach it."""
    if not _BLAS_THREADS_GIVEN:
        _SESSION.enter_context(single_threaded_blas())


def pytest_unconfigure(config):
    _SESSION.close()


@pytest.fixture(scope="session")
def shared_fleet():
    """Factory ``shared_fleet(name, build, **spec) -> (folder, metadata)`` over
    :func:`_fleets.fleet`; checks at the end of the session that no test changed a fleet."""
    yield _fleets.fleet
    problems = _fleets.check_unchanged()
    _fleets.release()
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)


GROUPED = {
    # module: its module- or session-scoped fixtures that compute (not cached), so its tests
    # share a worker
    "test_bev_cli.py": "the BEV logger fleet's CLI fits (clean and with infiltration hidden)",
    "test_compressor_nn.py": "the LM and Adam network trainings",
    "test_damaged_days.py": "the good lake",
    "test_diagnose_cli.py": "the cabin fit",
    "test_diagnose_everywhere.py": "the days, fits and diagnoses of every model",
    "test_diagnose_explain.py": "the rich-truth defrost lake, its fit and diagnosis",
    "test_diagnose_out_of_library.py": "the rich-truth cases' fits, diagnoses and extensions",
    "test_days.py": "the lake days",
    "test_family_baselines.py": "the coolant and catalyst fits",
    "test_report_diagnosis.py": "the real diagnosis of the diagnose_cli fleet",
    "test_sky.py": "the overcast soaks and their fits",
    "test_import_decode.py": "the logger trip",
    "test_lake_faults.py": "the fault-injection world (days and reference lakes)",
    "test_lake_ingest.py": "the two days",
    "test_powertrain_fits.py": "the simulated coolant, catalyst, drive and hot days",
    "test_powertrain_testbench.py": "the coolant, catalyst and heater fits",
    "test_rebuild_exact.py": "the lake and the fits the tests share (written beside it)",
    "test_report.py": "the synthetic project and its two reports",
    "test_report_browser.py": "the synthetic project and its report",
    "test_sim_trip.py": "the cold trip",
    "test_vehicles.py": "the BEV lake",
    "test_writers.py": "the written days",
}
"""Modules whose tests run on one xdist worker (``--dist loadgroup``): their module
fixtures compute on every worker that runs one of the tests. The other modules' tests
are spread one by one (their fixtures are cheap or come from :func:`shared_fleet`)."""

COST_S = {
    "test_pipeline_dvc.py": 149.0, "test_diagnose_out_of_library.py": 96.0,
    "test_diagnose_testbench.py": 77.0, "test_diagnose_explain.py": 69.0,
    "test_diagnose.py": 53.0, "test_diagnose_fouling_testbench.py": 45.0, "test_report.py": 42.0,
    "test_lake_faults.py": 33.0, "test_pipeline_loop.py": 27.0, "test_bev_cli.py": 24.0,
    "test_rebuild_exact.py": 17.0, "test_lake_ingest.py": 13.0, "test_diagnose_cli.py": 11.0,
    "test_diagnose_everywhere.py": 11.0, "test_damaged_days.py": 8.0, "test_chapter5.py": 8.0,
    "test_compressor_nn.py": 8.0, "test_decode.py": 8.0, "test_powertrain_fits.py": 7.0,
    "test_import_decode.py": 7.0, "test_cabin_testbench.py": 6.0, "test_cabin_fit.py": 6.0,
    "test_bad_input.py": 6.0, "test_sim_trip.py": 5.0, "test_testbench.py": 4.0,
    "test_explain.py": 3.0, "test_sim_kernel.py": 3.0, "test_fitter_contract.py": 3.0,
    "test_report_diagnosis.py": 2.0, "test_sky.py": 2.0, "test_powertrain_testbench.py": 2.0,
    "test_vehicles.py": 2.0, "test_greybox.py": 2.0, "test_thesis_case.py": 2.0,
    "test_cli_start.py": 2.0,
}
"""Cost of each heavy module [s]: its tests' CPU seconds (set-up, call, tear-down, their
waited-for subprocesses) in the ``THERMID_TEST_CPU_LOG`` of the ``-n 2`` run of branch
suitefast on 2026-12-24 (one OpenBLAS thread; load 8-10, fleets partly built in that run).
Work in forkserver children is not counted there, so ``test_lake_faults.py`` (its kills)
keeps its wall seconds of the 2026-12-16 21:45 run and ``test_decode.py`` (real files,
absent beside that worktree) its earlier estimate. The run starts with the costliest so
that neither worker is left with a long test at the end (longest-first list scheduling);
the single DVC pipeline test is the longest. Modules not listed count 0 s and keep their
collection order."""


TRAILERS = {"test_pipeline_dvc.py": "test_cli_start.py"}
"""Cheap module run in the group of a long one, right after it. xdist hands a worker its
next unit as soon as it has two tests or fewer left (a worker needs a next item to run the
current one), so a worker starting the two-test DVC module would get the next-costliest
unit queued behind the 150-200 s pipeline test while the other worker drains the queue;
the trailer's tests keep the worker's queue above two until the long test ends, and the
next unit then goes to whichever worker is free first (longest-first list scheduling)."""


def pytest_collection_modifyitems(config, items):
    """Put each module in :data:`GROUPED` into its own ``xdist_group`` (a
    :data:`TRAILERS` module into its host's, after it) and order the modules costliest
    first (:data:`COST_S`), keeping the order of tests within a module (module fixtures
    are set up once)."""
    host_of = {trailer: host for host, trailer in TRAILERS.items()}
    for item in items:
        name = item.path.name
        if name in GROUPED or name in TRAILERS:
            item.add_marker(pytest.mark.xdist_group(name))
        elif name in host_of:
            item.add_marker(pytest.mark.xdist_group(host_of[name]))
    order = {name: i for i, name in enumerate(dict.fromkeys(item.path.name for item in items))}

    def key(item):
        name = item.path.name
        host = host_of.get(name, name)
        return (-COST_S.get(host, 0.0), order[host], name != host)

    items.sort(key=key)


def _cpu_s() -> float:
    """CPU seconds of this process and its waited-for children [s]."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``THERMID_TEST_CPU_LOG=<folder>``: add each test's CPU seconds (set-up, call,
    tear-down), its start [unix s] and wall seconds to ``<folder>/<worker>.jsonl``, to keep
    :data:`COST_S` measured and to see where a worker waits."""
    folder = os.environ.get("THERMID_TEST_CPU_LOG")
    if not folder:
        return (yield)
    t0, w0 = _cpu_s(), time.time()
    try:
        return (yield)
    finally:
        Path(folder).mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(Path(folder) / f"{worker}.jsonl", "a", encoding="utf-8") as f:
            f.write(json.dumps({"nodeid": item.nodeid, "cpu_s": round(_cpu_s() - t0, 3),
                                "start_unix_s": round(w0, 3), "wall_s": round(time.time() - w0, 3)}) + "\n")
