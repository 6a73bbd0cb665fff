"""Follow-ups of issues 14 and 17: every command that rebuilds a fitted model refuses a
changed vehicle file; the BEV cabin fit runs to convergence without
``--vary-initial-states``; the coolant fit identifies the idle loss from catalyst days."""

from __future__ import annotations

import hashlib
import json

import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.errors import VehicleSpecError
from thermid.ident.model_file import vehicle_record
from thermid.vehicles.spec import load_vehicle


def _run(*args) -> tuple[int, str]:
    r = CliRunner().invoke(app, [str(a) for a in args])
    return r.exit_code, " ".join(r.output.split())


@pytest.fixture
def user_vehicle_fit(tmp_path):
    """A user vehicle (the BEV's file renamed, one value changed) and a fit file that
    records it, as ``thermid fit cabin --vehicle my_bev --vehicles-dir ...`` would."""
    src = load_vehicle("bev_compact").folder / "vehicle.yaml"
    vdir = tmp_path / "vehicles"
    mine = vdir / "my_bev" / "vehicle.yaml"
    mine.parent.mkdir(parents=True)
    mine.write_text(src.read_text().replace("name: bev_compact", "name: my_bev")
                    .replace("auxiliary_W: 250.0", "auxiliary_W: 180.0"))
    rec = vehicle_record(load_vehicle("my_bev", vdir))
    fit = tmp_path / "cabin.json"
    fit.write_text(json.dumps({"schema_version": 1, "settings": {"vehicle": rec}}))
    return fit, vdir, mine, rec["sha256"]


COMMANDS = {
    "validate": ("validate", "--out", "val.json"),
    "compare": ("compare", "--out", "cmp.json"),
    "diagnose": ("diagnose", "--out", "dg.json"),
    "extend": ("extend", "--effect", "infiltration", "--out", "ext.json", "--lineage", "lin.jsonl"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_refit_command_refuses_a_changed_vehicle_file(user_vehicle_fit, tmp_path, command):
    fit, vdir, mine, old = user_vehicle_fit
    name, *rest = COMMANDS[command]
    args = (name, "--lake", tmp_path / "no_lake", "--fit", fit, "--vehicles-dir", vdir,
            *[tmp_path / a if a.endswith(("json", "jsonl")) else a for a in rest])
    # unchanged: the vehicle check passes and the command goes on to the lake check
    code, out = _run(*args)
    assert code == 1 and f"no lake at {tmp_path / 'no_lake'}" in out, out
    assert "changed since the fit" not in out
    mine.write_text(mine.read_text().replace("auxiliary_W: 180.0", "auxiliary_W: 190.0"))
    new = hashlib.sha256(mine.read_bytes()).hexdigest()
    code, out = _run(*args)
    assert code == VehicleSpecError.exit_code, out
    assert (f"{fit}, settings.vehicle: vehicle 'my_bev' ({mine}) changed since the fit "
            f"(sha256 {old} at the fit, {new} now) — restore the file or refit with "
            "--vehicle") in out
    assert "no lake" not in out  # refused before anything is read
