"""The report's diagnosis section reads the JSON ``thermid diagnose`` writes: run the real
command on a small testbench lake and build the section from its output."""

import json

import numpy as np
import pytest
from _fleets import build_testbench_lake, view
from typer.testing import CliRunner

from thermid.cli import app
from thermid.ident.results import DIAGNOSIS_HEAT_FLOW_SERIES, HEAT_FLOW_SERIES_FIELDS
from thermid.plotstyle import plt
from thermid.reports import diagnosis as D
from thermid.reports.inputs import ReportInputs

SHORT = {"lead_s": 60.0, "heat_s": 900.0, "cool_s": 600.0}


@pytest.fixture(scope="module")
def diagnosed(shared_fleet, tmp_path_factory):
    """A cabin fit and its diagnosis on the two short characterisation days of the
    ``diagnose_cli`` fleet (shared with tests/test_diagnose_cli.py, read-only)."""
    entry, _ = shared_fleet("diagnose_cli", build_testbench_lake, days=[
        [s, {"scenario": "thermal_mass", "effects": ["thermocouple_lag"], "seed": s,
             "date": f"2026-02-1{s}", **SHORT}] for s in (1, 2)])
    root = view(entry, tmp_path_factory.mktemp("repdiag"))
    fit, out = root / "cabin.json", root / "diagnosis" / "cabin.json"
    for args in (["fit", "cabin", "--lake", root / "lake", "--out", fit, "--no-validate"],
                 ["diagnose", "--lake", root / "lake", "--fit", fit, "--out", out]):
        r = CliRunner().invoke(app, [str(a) for a in args])
        assert r.exit_code == 0, (r.output, r.exception)
    return root, json.loads(out.read_text())


def test_heat_flow_view_reads_the_written_json(diagnosed):
    _, d = diagnosed
    series = d[DIAGNOSIS_HEAT_FLOW_SERIES]
    assert series and all(set(s) <= set(HEAT_FLOW_SERIES_FIELDS) for s in series.values())
    hf = D.heat_flow_view(d)
    assert hf is not None and sorted(hf.days) == sorted(series)
    assert hf.node == d["explanation"]["node"] == "cabin_air"
    lead = D.lead_driver(d["explanation"])
    if lead is None:  # no driver of physical sign on these days: the view overlays none
        assert hf.k is None and hf.driver_name == "driver"
        assert not any("driver" in v for v in hf.days.values())
        return
    assert hf.driver_name == lead["feature"] and hf.k == lead["k"]
    day, s = next(iter(sorted(series.items())))
    assert hf.days[day]["heat_flow_W"] == s["heat_flow_W"]
    drv = np.array([np.nan if v is None else v for v in hf.days[day]["driver"]], float)
    kx = np.array([np.nan if v is None else v for v in s["driver_W"]], float)
    np.testing.assert_allclose(drv * lead["k"], kx, rtol=1e-12)


def test_report_section_shows_the_heat_flow_figure(diagnosed):
    root, d = diagnosed
    inp = ReportInputs(root, root / "lake", diagnoses={"cabin": d})
    entries, figs = D.section(inp)
    keys = [f.key for f in figs]
    assert "diag-cabin-heat-flow" in keys, keys
    f = figs[keys.index("diag-cabin-heat-flow")]
    assert f.key in entries[0]["figure_keys"]
    assert "Kalman smoother" in f.caption and D.heat_flow_view(d).driver_name in f.caption
    ax = f.fig.axes[0]
    q = ax.get_lines()[0].get_ydata()
    first = sorted(d[DIAGNOSIS_HEAT_FLOW_SERIES])[0]
    n = len(d[DIAGNOSIS_HEAT_FLOW_SERIES][first]["heat_flow_W"])
    assert q.size == n  # every stored sample of the first day drawn
    # heat flow, its driver's twin axis (only with a driver of physical sign), the scatter
    assert len(f.fig.axes) == (3 if D.heat_flow_view(d).k is not None else 2)
    plt.close("all")


def test_feature_units():
    assert D.feature_unit("W/K") == "K"
    assert D.feature_unit("W/(kg/s K)") == "kg/s K"
    assert D.feature_unit("W") == "on/off"
    assert D.feature_unit("W s^2/m^2") == "W/(W s^2/m^2)"
    assert D.heat_flow_view({"explanation": None}) is None
