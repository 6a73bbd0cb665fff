"""One model, rebuilt exactly: the model ``thermid compare | diagnose | extend`` rebuild
from a fit result (:func:`~thermid.ident.diagnose.lakefit.fit_days`) predicts what the fit
predicted, to 1e-9 K, for every fit option."""

import json

import numpy as np
import pytest
from _fleets import build_testbench_lake, view
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.diagnose.lakefit import fit_days, load_fit
from thermid.ident.diagnose.params import param_arrays

SHORT = {"lead_s": 60.0, "heat_s": 600.0, "cool_s": 300.0}

EFFECT = '''"""A plug-in effect driven by a logged channel the model does not use."""
import numpy as np

from thermid.sim.effects import Effect, register_effect
from thermid.sim.parameters import Parameter


def _q(p, x, u):
    c = u["test_heater_power_W"]
    return {"cabin_air": p["k_rebuild_test"] * np.where(np.isfinite(c), c, 0.0)}


register_effect(Effect("rebuild_test", "test: k test_heater_power_W", "cabin_air",
                       inputs=("test_heater_power_W",),
                       parameters=(Parameter("k_rebuild_test", 0.01, "W/W", -1.0, 1.0),),
                       heat_flow=_q, sign=1, form="q = k P"))
'''


@pytest.fixture(scope="module")
def lake(shared_fleet, tmp_path_factory):
    """Two short characterisation days with the hidden thermocouple lag, ingested (the
    shared fleet, read-only; the fits are written beside it in this module's folder)."""
    entry, _ = shared_fleet("rebuild_exact", build_testbench_lake, days=[
        [s, {"scenario": "thermal_mass", "effects": ["thermocouple_lag"], "seed": s,
             "date": f"2026-02-1{s}", **SHORT}] for s in (1, 2)])
    return view(entry, tmp_path_factory.mktemp("rebuild"))


def _fit(root, name, *args):
    out = root / f"{name}.json"
    if not out.exists():
        r = CliRunner().invoke(app, ["fit", "cabin", "--lake", str(root / "lake"), "--out", str(out),
                                     "--no-validate", *args])
        assert r.exit_code == 0, (r.output, r.exception)
    return out


def _assert_rebuilt(root, fit):
    res = load_fit(fit)
    fd = fit_days(root / "lake", fit)
    assert res.residuals and sorted(res.residuals) == sorted(p.day_id for p in fd.problems)
    for p in fd.problems:
        pred = p.simulate(param_arrays(fd.values, fd.template, p.day_id))[0]
        fitted = p.measured + np.asarray(res.residuals[p.day_id], float)
        ok = np.isfinite(fitted)
        assert ok.sum() > 50
        np.testing.assert_allclose(pred[ok], fitted[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name,args", [
    ("default", ()),
    ("sensor_tau", ("--sensor-lag", "--sensor-tau-s", "20")),
    ("sensor_lag", ("--sensor-lag",)),
    ("heater_core", ("--supply-air", "heater-core")),
])
def test_rebuilt_prediction_equals_the_fitted(lake, name, args):
    _assert_rebuilt(lake, _fit(lake, name, *args))


def test_rebuilt_with_a_plug_in_effect(lake, tmp_path):
    eff = tmp_path / "rebuild_effect.py"
    eff.write_text(EFFECT)
    ext = tmp_path / "ext.json"
    fit = _fit(lake, "default")
    # one day: a plug-in effect runs on the Python stepping model (the refit's cost)
    day = sorted(load_fit(fit).residuals)[0]
    r = CliRunner().invoke(app, ["extend", "--lake", str(lake / "lake"), "--fit", str(fit),
                                 "--days", day, "--effect-file", str(eff), "--out", str(ext),
                                 "--lineage", str(tmp_path / "lin.jsonl")])
    assert r.exit_code == 0, (r.output, r.exception)
    assert json.loads(ext.read_text())["settings"]["effect_files"][0]["effects"] == ["rebuild_test"]
    assert sorted(load_fit(ext).residuals) == [day]
    _assert_rebuilt(lake, ext)
