"""The loop in the pipeline (issue 17, item 6): the model structure lives in
``models/cabin.yaml``; ``thermid extend --accept`` writes an accepted extension there and
``dvc repro`` refits the extended model, re-running only the cabin stages, and the
held-out error falls.

The days: three short characterisation days of one testbench vehicle whose cabin
readings carry the hidden ``thermocouple_lag`` (tau 120 s) while the base model
(:data:`~thermid.testbench.hidden_effects.BASE_FIT_EFFECTS`) reads the air temperature
directly; two are fitted, the third is held out. A fresh git + DVC repo holds a trimmed
pipeline: ``fit-cabin`` and ``validate-cabin`` as in the project's ``dvc.yaml``, and one
unrelated stage that must be skipped.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from _fleets import build_testbench_lake, copy_of

from thermid.ident.model_file import (
    cabin_model_file,
    read_model_file,
    write_model_file,
)
from thermid.testbench.hidden_effects import BASE_FIT_EFFECTS

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent
DVC = BIN / "dvc" if (BIN / "dvc").is_file() else shutil.which("dvc")
ROOT = Path(__file__).resolve().parents[1]
TM = {"lead_s": 60.0, "heat_s": 900.0, "cool_s": 600.0}
DATES = ("2026-02-11", "2026-02-12", "2026-02-13")
CHANNEL = "cabin_air_temp_degC"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(DVC_NO_ANALYTICS="1", PYTHONHASHSEED="0", PYTHONPATH=str(ROOT),
               PATH=str(BIN) + os.pathsep + env.get("PATH", ""), COLUMNS="200")
    return env


def _run(cmd: list, cwd: Path, stdout_only: bool = False) -> str:
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=_env(), capture_output=True,
                       text=True, check=False)
    out = r.stdout + r.stderr
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{out[-6000:]}"
    return r.stdout if stdout_only else out


def _thermid(*args) -> list:
    return [sys.executable, "-m", "thermid", *args]


def _dvc_yaml(fit_days: str, held_day: str) -> dict:
    fit = ("thermid fit cabin --lake lake --out results/fits/cabin.json --model "
           f"models/cabin.yaml --days {fit_days} --no-validate --step-s 10.0")
    val = (f"thermid validate --lake lake --fit results/fits/cabin.json --days {held_day} "
           "--out results/validation/cabin.json")
    return {"stages": {
        "fit-cabin": {"cmd": fit, "deps": ["lake", "models/cabin.yaml"],
                      "outs": [{"results/fits/cabin.json": {"cache": False}}]},
        "validate-cabin": {"cmd": val, "deps": ["lake", "results/fits/cabin.json"],
                           "metrics": [{"results/validation/cabin.json": {"cache": False}}]},
        "other": {"cmd": "python -c \"open('other.txt', 'w').write('x')\"",
                  "deps": ["lake"], "outs": [{"other.txt": {"cache": False}}]},
    }}


@pytest.fixture(scope="module")
def repo(shared_fleet, tmp_path_factory):
    """A fresh git + DVC repo: the lake (a copy of the session's cached fleet),
    models/cabin.yaml (base model) and dvc.yaml."""
    if DVC is None:
        pytest.skip("dvc is not installed")
    days = [["loop", {"scenario": "thermal_mass", "effects": ["thermocouple_lag"], "seed": 1 + i,
                      "vehicle": "V01", **TM, "date": d}] for i, d in enumerate(DATES)]
    entry, meta = shared_fleet("pipeline_loop", build_testbench_lake, days=days)
    ((_, ids),) = meta["groups"]
    repo = tmp_path_factory.mktemp("loop") / "repo"
    repo.mkdir()
    copy_of(entry / "lake", repo / "lake")
    write_model_file(repo / "models" / "cabin.yaml",
                     cabin_model_file(BASE_FIT_EFFECTS["cabin"], ("C_i", "C_m", "C_w", "UA_ew")))
    (repo / "dvc.yaml").write_text(yaml.safe_dump(_dvc_yaml(",".join(ids[:2]), ids[2]),
                                                  sort_keys=False))
    # the metrics file is committed (``dvc metrics diff`` compares with HEAD's)
    (repo / ".gitignore").write_text("/lake\n/results/fits\n/results/lineage.jsonl\n"
                                     "/other.txt\n")
    _run(["git", "init", "-q"], repo)
    _run(["git", "config", "user.email", "t@example.com"], repo)
    _run(["git", "config", "user.name", "t"], repo)
    _run([DVC, "init", "-q"], repo)
    return repo, ids


def _heldout_rmse(repo: Path) -> float:
    doc = json.loads((repo / "results" / "validation" / "cabin.json").read_text())
    return float(doc["metrics"]["overall"][CHANNEL]["rmse"])


def _ran(out: str) -> set[str]:
    return {ln.split("'")[1] for ln in out.splitlines() if ln.startswith("Running stage '")}


def test_extend_accept_then_dvc_repro_lowers_the_heldout_error(repo):
    repo, ids = repo
    out = _run([DVC, "repro"], repo)
    assert _ran(out) == {"fit-cabin", "validate-cabin", "other"}, out[-3000:]
    _run(["git", "add", "-A"], repo)
    _run(["git", "commit", "-qm", "base model"], repo)
    before = _heldout_rmse(repo)
    fit0 = json.loads((repo / "results" / "fits" / "cabin.json").read_text())
    assert fit0["settings"]["cabin"]["sensor_lag"] is False

    out = _run(_thermid("extend", "--lake", "lake", "--fit", "results/fits/cabin.json",
                        "--effect", "sensor_lag", "--heldout", ids[2], "--out",
                        "results/fits/cabin_ext.json", "--lineage", "results/lineage.jsonl",
                        "--accept", "--model", "models/cabin.yaml"), repo)
    assert "wrote models/cabin.yaml: sensor_lag on, tau_sensor_s free from" in out, out
    mf = read_model_file(repo / "models" / "cabin.yaml")
    ext = json.loads((repo / "results" / "fits" / "cabin_ext.json").read_text())
    tau = next(p for p in ext["parameters"] if p["name"] == "tau_sensor_s")["value"]
    # the lag starts at extend's estimate (near the truth's 120 s), free, not at 45 s
    assert mf.sensor_lag and mf.parameters["tau_sensor_s"].free
    assert mf.parameters["tau_sensor_s"].value == pytest.approx(tau, rel=1e-12)
    assert 60.0 < tau < 200.0, tau
    assert mf.effects == list(BASE_FIT_EFFECTS["cabin"])

    out = _run([DVC, "repro"], repo)
    assert _ran(out) == {"fit-cabin", "validate-cabin"}, out[-3000:]
    fit1 = json.loads((repo / "results" / "fits" / "cabin.json").read_text())
    assert fit1["settings"]["cabin"]["sensor_lag"] is True
    assert "tau_sensor_s" in fit1["settings"]["cabin"]["free"]
    after = _heldout_rmse(repo)
    assert after < 0.7 * before, (before, after)
    diff = _run([DVC, "metrics", "diff", "--json"], repo, stdout_only=True)
    rows = json.loads(diff)["results/validation/cabin.json"]
    key = f"metrics.overall.{CHANNEL}.rmse"
    assert rows[key]["old"] == pytest.approx(before) and rows[key]["new"] == pytest.approx(after)
