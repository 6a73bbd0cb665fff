"""The DVC pipeline on a fresh clone of the project, with a one-vehicle fleet.

- ``dvc repro`` builds the lake, every fit, the validation, the diagnosis, metrics.json
  and the report;
- a second ``dvc repro`` skips every stage;
- forcing the report stage writes byte-identical HTML;
- changing one fit parameter re-runs only that fit and what follows it;
- the cabin fit reads its structure from the committed ``models/cabin.yaml``;
- adding one test day makes ``thermid ingest`` ingest that day only (the rest skipped
  by hash).

The clone is ``git clone <repo root>``: committed files only. Set
``THERMID_TEST_WORKTREE=1`` to lay the working tree's uncommitted files over the clone
(development). Skipped when the repo root is not a git work tree or dvc is missing.

Kept fast (it was 343 s alone, longer than the whole suite's budget) without skipping a
stage: the raw sample is the session's cached fleet (``tests/_fleets.py``, keyed by the
testbench code; the CLI's ``make-sample`` is checked byte-identical to it on one day), the
clone's params.yaml asks for the cheapest settings every stage still runs with
(:data:`CHEAP`), and the clone starts with this checkout's numba JIT cache, which numba
loads only for source files byte-identical to the ones it was compiled from (else it
compiles, as on any fresh clone).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import _fleets
import pytest
import yaml
from typer.testing import CliRunner

from thermid.cli import app

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = BIN / "dvc" if (BIN / "dvc").is_file() else shutil.which("dvc")
SCENARIOS = ("thermal_mass", "flow_bench", "solar_soak", "coolant_cruise", "cold_mtudc",
             "catalyst", "hot_ac")
CHEAP = {
    "fit": {"compressor": {"cv-runs": 1}},
    # the coolant diagnosis replays its candidates' refits on the Python stepping model:
    # one fit day, no held-out days (50 s -> 10 s CPU)
    "diagnose": {"coolant": {"days": "V01/2026-03-25_coolant_cruise_20mph", "heldout": "none"}},
    "optimize": {"grid-n": 3, "duration-s": 900.0},
    "montecarlo": {"n": 4, "grid-n": 3},
    "report": {"max-heldout-days": 1},
}
"""The clone's params.yaml overrides (merged into the committed blocks): one network
training, one coolant day diagnosed, 3x3x3 Chapter 5 grids on short trips, one held-out
overlay per model in the report."""
RUN = re.compile(r"Running stage '([^']+)'")
SKIP = re.compile(r"Stage '([^']+)' didn't change, skipping")

pytestmark = pytest.mark.slow


def _is_git(root: Path) -> bool:
    r = subprocess.run(["git", "rev-parse", "--is-inside-work-tree"], cwd=root,
                       capture_output=True, text=True, check=False)
    return r.returncode == 0


def _env(clone: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(DVC_NO_ANALYTICS="1", PYTHONHASHSEED="0", PYTHONPATH=str(clone),
               PATH=str(BIN) + os.pathsep + env.get("PATH", ""), COLUMNS="200")
    return env


def _run(cmd: list[str], clone: Path) -> str:
    r = subprocess.run(cmd, cwd=clone, env=_env(clone), capture_output=True, text=True,
                       check=False)
    out = r.stdout + r.stderr
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{out[-6000:]}"
    return out


def _clone(tmp: Path) -> Path:
    clone = tmp / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    if os.environ.get("THERMID_TEST_WORKTREE") == "1":
        files = subprocess.run(["git", "ls-files", "-com", "--exclude-standard", "-z"], cwd=ROOT,
                               capture_output=True, check=True).stdout.split(b"\0")
        for f in filter(None, files):
            src = ROOT / f.decode()
            if src.is_file():
                dst = clone / f.decode()
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)
    return clone


def _numba_files(root: Path) -> list[Path]:
    """The numba JIT cache files (``__pycache__/*.nbi``, ``*.nbc``) under ``root/thermid``."""
    return sorted((root / "thermid").rglob("__pycache__/*.nb[ic]"))


def _seed_numba_cache(clone: Path) -> None:
    """Give the clone the numba JIT cache files of this checkout's ``thermid`` and, over
    them, those a previous run's clone compiled (kept in ``<fleet cache>/numba-jit``).
    numba keys each entry by the SHA-256 of its source file, so an entry is used only
    where the clone's file is byte-identical to the one compiled (else it compiles, as on
    any fresh clone): ~40 s of kernel compilation saved per fresh clone."""
    saved = _fleets.cache_root() / "numba-jit"
    for src in (ROOT, saved):
        for f in _numba_files(src):
            dst = clone / f.relative_to(src)
            if dst.parent.parent.is_dir():
                dst.parent.mkdir(exist_ok=True)
                shutil.copyfile(f, dst)


def _save_numba_cache(clone: Path) -> None:
    """Keep the clone's numba JIT cache files for the next run (each written atomically)."""
    saved = _fleets.cache_root() / "numba-jit"
    for f in _numba_files(clone):
        dst = saved / f.relative_to(clone)
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{os.getpid()}")
        shutil.copyfile(f, tmp)
        os.replace(tmp, dst)


def _merge(params: dict, over: dict) -> dict:
    """``params`` with the blocks of ``over`` merged in (nested dicts merged, key by key)."""
    out = dict(params)
    for k, v in over.items():
        out[k] = _merge(out.get(k) or {}, v) if isinstance(v, dict) else v
    return out


def _stages(clone: Path) -> list[str]:
    r = subprocess.run([sys.executable, "-m", "thermid.demo", "--print-commands"], cwd=clone,
                       env=_env(clone), capture_output=True, text=True, check=True)
    return sorted({ln[2:] for ln in r.stdout.splitlines() if ln.startswith("# ")})


@pytest.fixture(scope="module")
def sample(shared_fleet):
    """The one-vehicle demo sample (raw days and their truth), cached for the session."""
    return shared_fleet("pipeline_sample", _fleets.build_sample, vehicles=["V01"],
                        scenarios=list(SCENARIOS), seed=0)


def test_make_sample_cli_writes_the_cached_sample(sample, tmp_path):
    """``thermid testbench make-sample`` writes what the cached sample holds, to the byte."""
    entry, meta = sample
    r = CliRunner().invoke(app, ["testbench", "make-sample", "--out", str(tmp_path), "--seed", "0",
                                 "--vehicles", "V01", "--scenarios", "flow_bench"])
    assert r.exit_code == 0, (r.output, r.exception)
    assert "1 days written" in r.output
    (day,) = [k for k in meta["days"] if k.endswith("_flow_bench")]
    ours, cached = tmp_path / day, entry / "raw" / day
    files = sorted(p.relative_to(cached).as_posix() for p in cached.rglob("*") if p.is_file())
    assert files and files == sorted(p.relative_to(ours).as_posix()
                                     for p in ours.rglob("*") if p.is_file())
    for f in files:
        assert (ours / f).read_bytes() == (cached / f).read_bytes(), f


@pytest.mark.skipif(DVC is None, reason="dvc is not installed (pip install dvc)")
def test_dvc_pipeline_on_a_fresh_clone(sample, tmp_path):
    if not _is_git(ROOT):
        pytest.skip(f"{ROOT} is not a git work tree; the test clones it")
    clone = _clone(tmp_path)
    for f in ("dvc.yaml", "params.yaml", ".dvc/config", ".dvcignore"):
        assert (clone / f).is_file(), f"{f} is not committed"
    _seed_numba_cache(clone)
    # a small, fast fleet: one vehicle, the cheapest settings (CHEAP)
    params = _merge(yaml.safe_load((clone / "params.yaml").read_text()), CHEAP)
    (clone / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    shutil.copytree(sample[0] / "raw", clone / "data" / "raw")
    stages = _stages(clone)

    # 1. everything builds
    out = _run([str(DVC), "repro"], clone)
    assert sorted(set(RUN.findall(out))) == stages, out[-3000:]
    _save_numba_cache(clone)
    for model in [*params["fit"], "cabin", "heater"]:  # cabin, heater: their own stages
        assert (clone / "results" / "fits" / f"{model}.json").is_file(), model
    for sub, key in (("validation", "validate"), ("diagnosis", "diagnose")):
        for model in params[key]:
            assert (clone / "results" / sub / f"{model}.json").is_file(), (sub, model)
    report = clone / "reports_out" / "report.html"
    assert report.is_file() and (clone / "metrics.json").is_file()
    assert (clone / "dvc.lock").is_file() and (clone / "lake" / "manifest.json").is_file()
    first = report.read_bytes()
    assert b"Regenerates thesis Fig. 4.1" in first

    # 2. nothing changed: every stage skipped
    out = _run([str(DVC), "repro"], clone)
    assert RUN.findall(out) == [], out[-3000:]
    assert sorted(set(SKIP.findall(out))) == stages

    # 3. the report is byte-identical when rebuilt
    _run([str(DVC), "repro", "--force", "--single-item", "report"], clone)
    assert report.read_bytes() == first

    # 4. one fit parameter: only that fit and what follows re-run
    params["fit_cabin"]["step-s"] = float(params["fit_cabin"].get("step-s", 10.0)) * 2
    (clone / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = _run([str(DVC), "repro"], clone)
    ran = set(RUN.findall(out))
    downstream = {s for s in stages if s.endswith("@cabin")}
    # Chapter 5 runs on the fitted models (cabin.json among them), so it re-runs too
    assert ran == {"fit-cabin", "report", "optimize", "montecarlo"} | downstream, out[-3000:]
    assert "ingest" in SKIP.findall(out)

    # 5. one more test day: ingest re-ingests that day only
    manifest_before = (clone / "lake" / "manifest.json").read_text()
    _run([sys.executable, "-m", "thermid", "testbench", "day", "--scenario",
          "hot_ac_25", "--out", "data/raw", "--vehicle", "V01"], clone)
    out = _run([str(DVC), "repro", "ingest"], clone)
    assert RUN.findall(out) == ["ingest"], out[-3000:]
    m = re.search(r"(\d+) ingested, (\d+) skipped, (\d+) rejected", out)
    assert m, out[-3000:]
    n_before = len(yaml.safe_load(manifest_before)["days"])  # JSON is YAML
    n_rejected_before = len(list((clone / "lake" / "rejected").glob("*.json")))
    assert int(m.group(1)) == 1, m.group(0)
    assert int(m.group(2)) + int(m.group(3)) >= n_before, m.group(0)
    assert int(m.group(3)) <= n_rejected_before, m.group(0)
    days_after = yaml.safe_load((clone / "lake" / "manifest.json").read_text())["days"]
    assert len(days_after) == n_before + 1
    assert any("coolant_cruise_20mph" in k for k in days_after)
