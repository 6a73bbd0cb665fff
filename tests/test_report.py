"""The HTML validation report from small synthetic results: determinism, inlined images,
captions naming the thesis figures, unit-labelled axes, metrics and provenance."""

from __future__ import annotations

import html as htmllib
import json
import re
from pathlib import Path

import numpy as np
import pytest
from _report_synth import TRUE_PARAMETERS, _diagnosis, make_project
from typer.testing import CliRunner

from thermid.cli import app
from thermid.plotstyle import plt
from thermid.reports import diagnosis as D
from thermid.reports.figures import (
    check_figure,
    overlay_figure,
    physical_limits,
    quantisation_note,
    quantisation_step,
)
from thermid.reports.html import (
    ReportSettings,
    heldout_figures,
    heldout_index,
    thesis_figures,
    write_report,
)
from thermid.reports.inputs import load_inputs
from thermid.reports.powertrain import cv_verdict, fig_3_9, fig_3_10
from thermid.reports.provenance import dvc_lock_hash
from thermid.reports.tables import (
    LAST_METRICS,
    compute_metrics,
    summary_rows,
    truth_rows,
    write_metrics,
)

FIG_RE = re.compile(r"<figure id=\"(?!diag-)[^\"]+\">(.*?)</figure>", re.S)
"""Figures with a thesis counterpart (the diagnosis figures, ``diag-*``, have none)."""


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("proj")
    results, lake = make_project(root)
    return root, results, lake


@pytest.fixture(scope="module")
def built(project):
    """The project's report written twice: by the library, then by ``thermid report``
    (same settings by default)."""
    root, results, lake = project
    out1, out2 = root / "a" / "report.html", root / "b" / "report.html"
    rep = write_report(out1, results, lake, root=root)
    r = CliRunner().invoke(app, ["report", "--results", str(results), "--lake", str(lake),
                                 "--out", str(out2), "--root", str(root), "--no-progress"])
    assert r.exit_code == 0, r.output
    return rep, out1, out2, r.output


def test_report_is_byte_identical_across_runs(built):
    rep, out1, out2, _ = built
    assert out1.read_bytes() == out2.read_bytes()
    assert len(rep.figures) >= 13


def test_every_image_is_inlined(built):
    _, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    srcs = re.findall(r"<img[^>]*\ssrc=\"([^\"]*)\"", html)
    assert srcs and all(s.startswith("data:image/svg+xml;base64,") for s in srcs)
    assert not re.search(r"(src|href)=\"(https?:|//|file:)", html)
    assert "<script" not in html


def test_every_figure_has_a_caption_naming_its_thesis_figure(built):
    _, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    figs = FIG_RE.findall(html)
    assert len(figs) >= 13
    for body in figs:
        cap = re.search(r"<figcaption>(.*?)</figcaption>", body, re.S)
        assert cap, body[:200]
        assert re.search(r"Figs?\. [34]\.\d+", cap.group(1)), cap.group(1)
    for num in ("4.1", "4.2", "4.3", "4.4", "4.5", "4.6", "4.7", "4.8", "4.9", "4.10",
                "4.11", "3.9", "3.10"):
        assert f"Regenerates thesis Fig. {num} " in html, num


def test_figures_have_unit_labels_and_legends(project):
    _, results, lake = project
    inp = load_inputs(results, lake)
    figs, missing = thesis_figures(inp)
    held, _ = heldout_figures(inp, ReportSettings())
    assert held
    for f in figs + held:
        assert check_figure(f.fig) == [], (f.thesis, check_figure(f.fig))
        assert f.thesis in f.caption or f.thesis.replace("Figs.", "Fig.") in f.caption
        f.svg()  # closes the figure
    assert [m[0] for m in missing] == ["Fig. 4.12"]  # no compressor series in the sample


def test_report_sections_and_numbers(built):
    rep, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    for text in ("Summary against the thesis", "Provenance", "Data coverage",
                 "Table 4.1: cabin thermal masses", "Held-out days", "Diagnosis and lineage",
                 "timestamp goes backwards", "solar_glazing", "add solar_glazing",
                 "residual at boarding",
                 "Thesis figures not yet regenerated", "Fig. 4.12"):
        assert text in html, text
    assert "meets thesis" in html  # cabin MAE 0.9 degC against 1.2 degC
    assert rep.metrics["cabin_mae_heldout_degC"] == pytest.approx(0.9)
    assert rep.metrics["compressor_r"] == pytest.approx(0.98)
    assert "heater_energy_error_pct" in rep.metrics
    assert not re.search(r"20\d\d-\d\d-\d\dT\d\d:\d\d", html)  # no run time stamps


def test_missing_results_are_listed(tmp_path):
    results, lake = make_project(tmp_path)
    for name in ("blower", "coolant", "catalyst", "heater", "compressor"):
        (results / "fits" / f"{name}.json").unlink()
    inp = load_inputs(results, lake)
    figs, missing = thesis_figures(inp)
    assert {f.thesis for f in figs} == {"Fig. 4.1", "Fig. 4.3", "Fig. 4.4", "Fig. 4.5"}
    assert "Fig. 4.2" in [m[0] for m in missing]
    for f in figs:
        f.svg()


def test_metrics_keep_the_last_run(tmp_path):
    results, lake = make_project(tmp_path)
    out = tmp_path / "metrics.json"
    inp = load_inputs(results, lake)
    write_metrics(inp, out)
    first = out.read_bytes()
    _, kept = write_metrics(inp, out)  # unchanged metrics: nothing kept, same bytes
    assert not kept and out.read_bytes() == first
    assert not (results / LAST_METRICS).exists()
    old = json.loads(first)
    old["cabin_mae_heldout_degC"] = 1.5
    out.write_text(json.dumps(old))
    _, kept = write_metrics(inp, out)
    assert kept and json.loads((results / LAST_METRICS).read_text())[
        "cabin_mae_heldout_degC"] == 1.5
    rows = {r["key"]: r for r in summary_rows(compute_metrics(inp), old)}
    assert rows["cabin_mae_heldout_degC"]["change"] == "-0.6"
    assert rows["cabin_mae_heldout_degC"]["verdict"] == "meets thesis"


def test_dvc_lock_hash_ignores_the_report_stage(tmp_path):
    lock = "schema: '2.0'\nstages:\n  ingest:\n    cmd: a\n  fit@cabin:\n    cmd: b\n"
    (tmp_path / "dvc.lock").write_text(lock)
    h1 = dvc_lock_hash(tmp_path)
    (tmp_path / "dvc.lock").write_text(lock + "  report:\n    cmd: c\n")
    assert dvc_lock_hash(tmp_path) == h1
    (tmp_path / "dvc.lock").write_text(lock.replace("cmd: b", "cmd: b2"))
    assert dvc_lock_hash(tmp_path) != h1


def test_cli_report_and_metrics(built, project, tmp_path):
    _, results, lake = project
    r = CliRunner().invoke(app, ["metrics", "--results", str(results), "--lake", str(lake),
                                 "--out", str(tmp_path / "m.json")])
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and (tmp_path / "m.json").is_file()
    _, _, out, output = built  # the report written by ``thermid report``
    assert f"wrote {out}" in output and "Fig. 4.12" in output
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_demo_stage_commands_match_dvc_yaml():
    from thermid.demo import stage_commands

    root = Path(__file__).resolve().parents[1]
    cmds = dict(stage_commands(root))
    assert cmds["ingest"].startswith("thermid ingest --all data/raw --lake lake")
    assert cmds["fit-cabin"].startswith(
        "thermid fit cabin --lake lake --out results/fits/cabin.json --model models/cabin.yaml")
    assert "--step-s" in cmds["fit-cabin"]
    assert cmds["report"].startswith("thermid report")


def test_per_vehicle_fits_in_the_report(tmp_path):
    """A ``thermid.vehicle_fits`` catalyst result: one model section per vehicle, the
    pooled held-out MAE in the metrics, Figs. 4.9/4.10 from the held-out days' parts."""
    from thermid.ident.vehicle_fits import VehicleSplit, series_entry, vehicle_fits_dict

    results, lake = make_project(tmp_path)
    inp0 = load_inputs(results, lake)
    held = ["V01/2026-02-03_cold_m4", "V01/2026-02-01_cruise20"]
    series, metrics = {}, {}
    for i, d in enumerate(held):
        f = inp0.lake_frame(d, ["time_s", "catalyst_temp_degC"])
        y = f["catalyst_temp_degC"].to_numpy(float)
        yh = y + (0.5 if i == 0 else -1.0)
        series[d] = series_entry(f["time_s"].to_numpy(float), y, yh, "catalyst_temp_degC")
        metrics[d] = {"catalyst_temp_degC": {"n": int(y.size), "mae": float(np.mean(np.abs(yh - y))),
                                             "rmse": float(np.sqrt(np.mean((yh - y) ** 2)))}}
    vres = json.loads((results / "fits" / "catalyst.json").read_text())
    vres.pop("series")
    groups = [VehicleSplit("V01", ["V01/2026-02-02_cruise55"], held)]
    d = vehicle_fits_dict("catalyst", "Eqs. (3.21)-(3.22)", groups, {"V01": vres},
                          rule="each vehicle fitted on its own days", heldout_metrics=metrics,
                          series=series)
    (results / "fits" / "catalyst.json").write_text(json.dumps(d))
    comp = json.loads((results / "fits" / "compressor.json").read_text())
    comp["metrics"] = {"heldout": {held[0]: {"measured_J": 1.0e6, "predicted_J": 1.01e6,
                                             "error_percent": 1.0}}}  # energy, not channels
    (results / "fits" / "compressor.json").write_text(json.dumps(comp))
    inp = load_inputs(results, lake)
    n = {h: metrics[h]["catalyst_temp_degC"]["n"] for h in held}
    want = (0.5 * n[held[0]] + 1.0 * n[held[1]]) / (n[held[0]] + n[held[1]])
    assert compute_metrics(inp)["catalyst_mae_heldout_degC"] == pytest.approx(want)
    from thermid.reports.tables import vehicle_heldout_rows

    rows = vehicle_heldout_rows(inp)
    assert [(r["model"], r["vehicle"], r["days"]) for r in rows] == [
        ("catalyst", "V01", "2"), ("catalyst", "pooled", "2")]
    assert rows[1]["value"] == f"{want:.4g} degC"
    figs = {f.thesis: f for f in thesis_figures(inp)[0]}
    assert "held-out day(s)" in figs["Fig. 4.10"].caption and held[0] in figs["Fig. 4.10"].caption
    assert "held-out day(s)" in figs["Fig. 4.9"].caption and held[1] in figs["Fig. 4.9"].caption
    for f in figs.values():
        f.svg()
    out = tmp_path / "report.html"
    write_report(out, results, lake, root=tmp_path)
    html = out.read_text(encoding="utf-8")
    assert "catalyst (V01)" in html
    assert "<td>catalyst</td><td>pooled</td><td class=\"mono small\">MAE catalyst_temp_degC</td>" in html
    # a vehicle the fit left out is listed with its reason
    d["skipped"] = {"E01": "no catalyst temperature in any of its days"}
    (results / "fits" / "catalyst.json").write_text(json.dumps(d))
    rows = vehicle_heldout_rows(load_inputs(results, lake))
    assert rows[0] == {"model": "catalyst", "vehicle": "E01", "what": "not fitted",
                       "value": "no catalyst temperature in any of its days", "days": "0"}


# ----------------------------------------------------------------------------- issue 17
def _visible_text(html: str) -> str:
    body = re.sub(r"<style.*?</style>", "", html, flags=re.S)
    body = re.sub(r"<img[^>]*>", " ", body)
    return " ".join(htmllib.unescape(re.sub(r"<[^>]+>", " ", body)).split())


def test_no_raw_json_in_the_visible_text(built):
    _, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    text = _visible_text(html)
    assert '{"' not in text and "[{" not in text and "{'" not in text
    numbers = re.compile(r"(?:-?\d+(?:\.\d+)?(?:e[-+]?\d+)?\s*,\s*){7,}-?\d")
    assert not numbers.search(text), numbers.search(text).group(0)[:200]
    assert "<tr><th>value</th></tr>" not in html  # no one-column number dumps
    assert "0.9048" not in text  # the ACF values are drawn, not listed


def test_heldout_worst_first_and_fit_days_never_heldout(built, project):
    _, out1, _, _ = built
    _, results, lake = project
    inp = load_inputs(results, lake)
    rows = heldout_index(inp)["cabin"]
    assert [r["day"] for r in rows] == ["V01/2026-01-12_cooldown", "V01/2026-05-23_solar_soak",
                                        "V01/2026-01-11_heatup"]
    assert rows[0]["rmse"] > rows[1]["rmse"] > rows[2]["rmse"]
    assert rows[0]["rmse"] == pytest.approx(1.6 / 2 ** 0.5, rel=0.1)
    fit_day = "V01/2026-01-10_thermal_mass"
    assert inp.series("cabin")[fit_day]["heldout"] is False  # LODO metric, fit series
    assert fit_day not in {r["day"] for rs in heldout_index(inp).values() for r in rs}
    html = out1.read_text(encoding="utf-8")
    held = html[html.index('<h2 id="heldout">'):html.index('<h3 id="fit-days">')]
    fits = html[html.index('<h3 id="fit-days">'):html.index('<h2 id="diagnosis">')]
    assert "2026-01-10_thermal_mass" not in held and fit_day in fits
    order = [held.index(f'id="heldout-cabin-V01-{d}"') for d in
             ("2026-01-12_cooldown", "2026-05-23_solar_soak", "2026-01-11_heatup")]
    assert order == sorted(order)
    assert "#1 of 3 by held-out RMSE" in held


def test_every_heldout_day_is_reachable(project, tmp_path):
    root, results, lake = project
    out = tmp_path / "r.html"
    rep = write_report(out, results, lake, root=root, settings=ReportSettings(max_heldout_days=1))
    html = out.read_text(encoding="utf-8")
    ids = set(re.findall(r'id="([^"]+)"', html))
    table = html[html.index('<h2 id="heldout">'):html.index("<figure", html.index(
        '<h2 id="heldout">'))]
    links = re.findall(r'<td class="mono">([^<]+)</td>.*?<a href="#([^"]+)">(large|small '
                       r'multiples)</a>', table)
    days = {d for d, _, _ in links}
    assert {"V01/2026-01-12_cooldown", "V01/2026-05-23_solar_soak",
            "V01/2026-01-11_heatup"} <= days
    assert all(a in ids for _, a, _ in links)
    assert [k for _, _, k in links if _ .startswith("heldout-cabin")].count("large") == 1
    more = [f for f in rep.figures if f.key == "heldout-cabin-more"]
    assert len(more) == 1 and "the other 2 held-out days" in more[0].title


def test_testbench_banner_and_true_beside_fitted(tmp_path):
    results, lake = make_project(tmp_path, testbench=True)
    inp = load_inputs(results, lake)
    assert inp.testbench and len(inp.truth) == 7
    rows = {(r["model"], r["name"]): r for r in truth_rows(inp)}
    ci = rows[("cabin", "C_i")]
    assert ci["fitted"] == "3.1e+04" and ci["true"] == "V01 3e+04"
    assert ci["error"] == f"{100 * (3.1e4 - TRUE_PARAMETERS['C_i']) / 3e4:+.3g} %"
    assert ci["inside"] == "yes"  # [2.79e4, 3.41e4] holds 3e4
    assert rows[("coolant", "UA_cool")]["true"] == "V01 11"
    out = tmp_path / "tb.html"
    write_report(out, results, lake, root=tmp_path)
    html = out.read_text(encoding="utf-8")
    text = _visible_text(html)
    assert text.index("Testbench data.") < text.index("Summary against the thesis")
    assert "meets thesis" not in text and "worse than thesis" not in text
    assert "testbench: within the thesis's error (model vs its own simulator)" in text
    assert "true beside fitted parameters" in text.lower()
    assert "Hidden effects in the truth: occupants" in text
    # real data (no _truth beside the raw data): no banner, "meets thesis" stays
    plain = load_inputs(results, lake, truth_dir=tmp_path / "nowhere")
    assert not plain.testbench and truth_rows(plain) == []


def test_cli_report_takes_a_truth_folder(tmp_path):
    results, lake = make_project(tmp_path, testbench=True)
    out = tmp_path / "rep.html"
    r = CliRunner().invoke(app, ["report", "--results", str(results), "--lake", str(lake),
                                 "--out", str(out), "--root", str(tmp_path), "--no-progress",
                                 "--truth", str(tmp_path / "empty")])
    assert r.exit_code == 0, r.output
    assert "Testbench data." not in out.read_text(encoding="utf-8")


def test_diagnosis_section_pictures_and_tables(built):
    _, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    diag = html[html.index('<h2 id="diagnosis">'):html.index('<h2 id="chapter5">')]
    for key in ("diag-cabin-acf", "diag-cabin-ccf", "diag-cabin-heat-flow",
                "diag-cabin-regimes"):
        assert f'<figure id="{key}"><img src="data:image/svg+xml;base64,' in diag, key
    text = _visible_text(diag)
    assert "V01/2026-01-10_thermal_mass (fit, thermal_mass)" in text
    assert "V01/2026-01-12_cooldown (held-out, cabin_cooldown)" in text
    assert "1 solar_glazing q = a_g A G cabin_air 0.31 31 % 0.001 ok 1/1/2 0.42" in text
    assert "occupant q = n q_occ cabin_air -12 W 2 % 0.4 wrong sign" in text
    assert "Verdict: most of the unexplained heat follows coolant_temp_degC" in text
    assert "dT_coolant_air q = k (T_coolant - T_air) 30 0.83 1e-06 60 % 8 [7, 9] W/K ok 55 %" \
        in text
    assert '<a href="#heldout-cabin-V01-2026-01-12_cooldown">V01/2026-01-12_cooldown</a>' in diag
    assert "1 cabin add solar_glazing accepted likelihood ratio p = 0.003; dAIC -40 1.2 0.7" \
        in text
    assert "2 cabin add sensor_lag rejected likelihood ratio p = 0.2; dAIC +1.5 0.7 0.75" in text


def test_diagnosis_figures_from_arrays():
    d = _diagnosis()
    w = d["localise"]["whiteness"]
    fig = D.acf_figure(w["acf"], w["white_bound"], w["bartlett_bound"], lag_step_s=10.0)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "lag [s]" and check_figure(fig) == []
    band = ax.patches[0].get_patch_transform().transform(ax.patches[0].get_path().vertices) \
        if hasattr(ax.patches[0], "get_patch_transform") else ax.patches[0].get_xy()
    assert np.asarray(band)[:, 1].min() == pytest.approx(-0.05)
    assert np.asarray(band)[:, 1].max() == pytest.approx(0.05)
    fig = D.ccf_figure(d["localise"]["cross_correlations"])
    assert len([a for a in fig.axes if a.get_visible()]) == 2 and check_figure(fig) == []
    fig = D.ccf_figure([{k: v for k, v in e.items() if k not in ("ccf", "lags_s")}
                        for e in d["localise"]["cross_correlations"]])
    ticks = {t.get_text(): t.get_position()[1] for t in fig.axes[0].get_yticklabels()}
    assert len(fig.axes) == 1 and ticks["ghi_W_m2"] > ticks["ambient_temp_degC"]  # strongest on top
    hf = D.heat_flow_view(d)
    assert (hf.node, hf.driver_name, hf.driver_unit, hf.k) == ("cabin_air", "dT_coolant_air", "K", 8.0)
    day = hf.days["V01/2026-01-12_cooldown"]
    np.testing.assert_allclose(day["driver"], np.asarray(day["heat_flow_W"]) / 8.0)  # driver_W / k
    fig = D.heat_flow_figure(hf.days, hf.driver_name, hf.driver_unit, k=hf.k, k_unit=hf.k_unit)
    assert len(fig.axes) == 3 and check_figure(fig) == []
    lo, hi = fig.axes[2].get_ylim()  # the driver's twin axis: physical span >= 5 K
    assert hi - lo >= 10.0
    fig = D.regime_figure(d["localise"]["regimes"])
    img = fig.axes[0].images[0].get_array()
    assert img.shape == (2, 2) and img.mask[0, 1] and img[1, 1] == pytest.approx(0.9)
    assert D.ccf_figure([]) is None and D.regime_figure({}) is None
    plt.close("all")


def test_quantised_signal_and_physical_second_axes(project):
    t = np.linspace(0.0, 3600.0, 600)
    smooth = 70 - 30 * (1 - np.exp(-t / 2000.0))
    assert quantisation_step(np.round(smooth)) == 1.0
    assert quantisation_step(smooth) is None
    assert quantisation_step(np.where(t < 1800, 6000.0, 1500.0)) is None  # switched, not quantised
    assert "quantised in 1 degC steps" in quantisation_note(np.round(smooth), "coolant_temp_degC")
    lo, hi = physical_limits(np.r_[np.full(50, 20.0), np.full(50, 20.5)], "degC")
    assert hi - lo >= 5.0 and lo < 20.0 and hi > 20.5
    _, results, lake = project
    inp = load_inputs(results, lake)
    day = "V01/2026-02-03_cold_m4"
    fig = overlay_figure(inp, day, inp.series("coolant")[day], "coolant_temp_degC",
                         ("engine_speed_rpm", "ambient_temp_degC"), "coolant",
                         segments=((600.0, 1200.0),))
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert any("measured quantised in 1 degC steps" in s for s in labels)
    assert "worst segment (diagnosis)" in labels and fig.axes[0].patches
    amb = fig.axes[3]  # twin axis: ambient varies by ~2 K, drawn on >= 5 K
    assert amb.get_ylabel() == "ambient [degC]"
    assert amb.get_ylim()[1] - amb.get_ylim()[0] >= 5.0
    plt.close(fig)


def test_fig_3_9_points_and_fig_3_10_verdict(project, tmp_path):
    _, results, lake = project
    inp = load_inputs(results, lake)
    f = fig_3_10(inp)
    assert "Verdict: negligible spread, as the thesis's Fig. 3.10: test MSE cv = 0.03 <= 0.10" \
        in f.caption
    f.svg()
    f = fig_3_9(inp)
    assert "carries no (target, output) points" in f.caption
    f.svg()
    base = [48.2, 177.2, 263.7, 46.4, 47.7, 152.0, 76.8, 51.4, 182.0, 141.9]
    v = cv_verdict(np.array(base), 2240.0)
    assert v.startswith("not the thesis's negligible spread: test MSE cv = 0.64 > 0.10")
    assert "RMSE 6.81-16.2 W, 0.72 % of the 2240 W output range at worst" in v
    rng = np.random.default_rng(0)
    tgt = rng.uniform(0, 3000, 200)
    inp.fits["compressor"]["regression_points"] = {
        s: {"target_W": tgt.tolist(), "output_W": (tgt + rng.normal(0, 20, 200)).tolist()}
        for s in ("train", "val", "test", "all")}
    f = fig_3_9(inp)
    assert len(f.fig.axes) == 4 and check_figure(f.fig) == []
    pts = [ln for ln in f.fig.axes[0].get_lines() if ln.get_marker() == "o"]
    assert len(pts) == 1 and pts[0].get_xdata().size == 200
    assert "data points of each split are drawn" in f.caption
    f.svg()


def test_page_never_needs_more_than_its_width(built):
    _, out1, _, _ = built
    html = out1.read_text(encoding="utf-8")
    css = html[html.index("<style>"):html.index("</style>")]
    assert re.search(r"table \{[^}]*display: block;[^}]*overflow-x: auto;", css)
    assert "figure img { max-width: 100%;" in css


def test_a_comparison_beside_the_diagnosis_is_not_a_diagnosis(tmp_path):
    results, lake = make_project(tmp_path)
    d = _diagnosis()
    d["model_kind"] = "cabin"
    (results / "diagnosis" / "cabin_v02.json").write_text(json.dumps(d))
    (results / "diagnosis" / "compare_cabin.json").write_text(json.dumps(
        {"kind": "thermid.comparison", "days": [{"id": "V01/2026-01-12_cooldown"}]}))
    entries, figs = D.section(load_inputs(results, lake))
    assert [e["name"] for e in entries] == ["cabin", "cabin_v02 (cabin)"]
    assert {f.key for f in figs} >= {"diag-cabin-acf", "diag-cabin_v02-acf"}
    assert len({f.key for f in figs}) == len(figs)
    assert entries[1]["segments"][0]["anchor"] == "heldout-cabin-V01-2026-01-12_cooldown"
    plt.close("all")
