"""The thesis's Chapter 5 case studies against its tables (docs/thesis_reconciliation.md).

The thesis's numbers are the reference; each tolerance and documented deviation is named
here. Table 5.2 is the §5.1.1 cold start; Fig. 5.7 / Table 5.4 the §5.2.1 warm start.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from thermid.cli import app
from thermid.sim.calibration import (
    BASELINE_P,
    coordinated_cases,
    optimise_continuous,
    optimise_grid,
)
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.trip import TripConditions, simulate_trip

# Table 5.2 (§5.1.1): heater, fuel, HVAC [MJ], events; optimal Δ HVAC [%]
TABLE_5_2 = {"baseline": {"heater_MJ": 3.8, "fuel_MJ": 29.9, "hvac_MJ": 33.7, "engine_on_events": 4},
             "optimal": {"heater_MJ": 4.2, "fuel_MJ": 24.8, "hvac_MJ": 29.0, "engine_on_events": 1},
             "delta_hvac_percent": -14.0}
TABLE_5_4_DELTA_TOTAL_PERCENT = -24.3  # the one legible figure of Table 5.4
FIG_5_7_ENGINE_ON_EVENTS = 4  # §5.2.1 Case A text
TOLERANCE = 0.05  # the brief's 5 %
# documented deviation (docs/thesis_reconciliation.md §3): thermid's fuel / Table 5.2's
FUEL_RATIO_DOCUMENTED = 40.05 / 29.9
FUEL_RATIO_TOL = 0.02

COLD = TripConditions()  # §5.1.1: MTUDC 45 min, -10 degC, SOC 0.91, cold start, 22 degC
WARM = TripConditions(warm_start=True, warm_powertrain=False)  # §5.2.1, cabin pre-conditioned


def test_table_5_2_baseline_api():
    e = simulate_trip(COLD).energy
    ref = TABLE_5_2["baseline"]
    assert e["heater_MJ"] == pytest.approx(ref["heater_MJ"], rel=TOLERANCE)
    assert e["engine_on_events"] == ref["engine_on_events"]
    # the documented fuel deviation (an Eq. (3.13) energy bound, see the next test)
    assert e["fuel_MJ"] / ref["fuel_MJ"] == pytest.approx(FUEL_RATIO_DOCUMENTED, abs=FUEL_RATIO_TOL)
    assert e["hvac_MJ"] == pytest.approx(e["heater_MJ"] + e["fuel_MJ"], rel=1e-12)


def test_table_5_2_fuel_below_the_eq_3_13_bound():
    """fuel >= C_cool/alpha [(P1 - T0) + 3 (P1 - P3)]: 33.8 MJ > Table 5.2's 29.9 MJ."""
    c, a = ALL_PARAMETERS["C_cool"].value, ALL_PARAMETERS["alpha_fuel"].value
    p1, p3, t0 = BASELINE_P["P1_degC"], BASELINE_P["P3_degC"], COLD.ambient_temp_degC
    bound_MJ = c / a * ((p1 - t0) + 3 * (p1 - p3)) / 1e6
    assert bound_MJ == pytest.approx(33.825, abs=1e-3)
    assert bound_MJ > TABLE_5_2["baseline"]["fuel_MJ"]
    assert simulate_trip(COLD).energy["fuel_MJ"] >= bound_MJ
    # the largest C_cool/alpha consistent with 29.9 MJ [kJ/K], 12 % below the nominal 275
    assert 29.9e6 / 123.0 / 1e3 == pytest.approx(243.1, abs=0.1)


def test_table_5_2_baseline_cli(tmp_path):
    r = CliRunner().invoke(app, ["simulate", "--out", str(tmp_path / "t")])
    assert r.exit_code == 0, r.output
    e = json.loads((tmp_path / "t" / "energy.json").read_text())
    e = e.get("energy", e)
    assert e["heater_MJ"] == pytest.approx(TABLE_5_2["baseline"]["heater_MJ"], rel=TOLERANCE)
    assert e["engine_on_events"] == TABLE_5_2["baseline"]["engine_on_events"]


def test_fig_5_7_case_a_four_events_with_a_cold_powertrain(tmp_path):
    assert simulate_trip(WARM).energy["engine_on_events"] == FIG_5_7_ENGINE_ON_EVENTS
    # a warm engine (coolant 70 degC) leaves room for three restarts only (documented)
    assert simulate_trip(TripConditions(warm_start=True)).energy["engine_on_events"] == 3
    r = CliRunner().invoke(app, ["simulate", "--warm-start", "--cold-powertrain", "--out", str(tmp_path / "w")])
    assert r.exit_code == 0, r.output
    assert "4 engine-on events" in r.output


def test_optimiser_on_the_5_2_1_case_beats_the_baseline():
    res = optimise_grid(WARM, n=10)
    assert res.feasible and res.n_evaluated == 1001
    assert res.best.engine_on_events < res.baseline.engine_on_events == 4
    assert res.best.total_MJ < res.baseline.total_MJ
    assert 19.0 <= res.best.cabin_min_degC <= res.best.cabin_max_degC <= 27.0
    tab = res.table()
    ref = TABLE_5_2
    print("\n§5.2.1 case, thermid beside Table 5.2 (thesis, §5.1.1):")
    for case in ("Baseline", "Optimal"):
        row, t = tab.loc[case], ref[case.lower()]
        print(f"{case:9s} heater {row.heater_MJ:5.2f} ({t['heater_MJ']}) MJ  fuel {row.fuel_MJ:5.2f} "
              f"({t['fuel_MJ']}) MJ  HVAC {row.hvac_MJ:5.2f} ({t['hvac_MJ']}) MJ  "
              f"events {int(row.engine_on_events)} ({t['engine_on_events']})")
    print(f"Δ HVAC {tab.loc['Optimal', 'delta_hvac_percent']:.1f} % ({ref['delta_hvac_percent']} %)")
    assert tab.loc["Optimal", "delta_hvac_percent"] < 0


def test_table_5_2_relative_saving_on_the_cold_start():
    res = optimise_grid(COLD, n=10)
    assert res.feasible
    assert res.best.engine_on_events < 4
    assert res.best.heater_MJ > res.baseline.heater_MJ  # as Table 5.2: 4.2 > 3.8
    # Δ HVAC -15.3 % against the thesis's -14 %: within 2 percentage points
    assert res.hvac_saving_percent == pytest.approx(TABLE_5_2["delta_hvac_percent"], abs=2.0)
    assert res.best_P == pytest.approx({"P1_degC": 65.0 + 5.0 / 9.0, "P2_degC": 55.0, "P3_degC": 40.0})


def test_table_5_4_coordinated_case_b():
    cc = coordinated_cases(WARM, n=10)
    tab = cc.table()
    a, b = tab.loc["Case A (baseline)"], tab.loc["Case B (coordinated)"]
    assert a.engine_on_events == 4 and b.engine_on_events == 1
    assert b.total_MJ <= tab.loc["Integrated (§5.1)", "total_MJ"] < a.total_MJ
    # -23.2 % against Table 5.4's -24.3 %: within 2 percentage points
    assert b.delta_total_percent == pytest.approx(TABLE_5_4_DELTA_TOTAL_PERCENT, abs=2.0)
    assert b.P3_degC < 49.0  # Case B restarts below the cold-start threshold (penalty charged)
    assert b.cold_start_penalty_s > 0 and b.catalyst_penalty_s > 0


def test_continuous_optimiser_is_seeded_and_feasible():
    r1 = optimise_continuous(WARM, seed=3, popsize=6, maxiter=6)
    r2 = optimise_continuous(WARM, seed=3, popsize=6, maxiter=6)
    assert r1.best_P == r2.best_P
    assert r1.feasible and r1.best.total_MJ < r1.baseline.total_MJ
    p = r1.best_P
    assert p["P1_degC"] > p["P2_degC"] > p["P3_degC"]
    assert np.isfinite(r1.total_saving_percent) and r1.total_saving_percent > 5.0


# Table 5.3 (§5.2, Fig. 5.6): fuel [MJ], engine-on events, cold-start penalties; Δ fuel from the MJ
TABLE_5_3 = {"baseline": {"fuel_MJ": 13.8, "engine_on_events": 3, "penalties": 0},
             "improved": {"fuel_MJ": 12.2, "engine_on_events": 2, "penalties": 1}}
TABLE_5_3_DELTA_FUEL_PERCENT = 100.0 * (12.2 - 13.8) / 13.8  # -11.6 %; the table prints -1.2 (a lost digit)
DELTA_FUEL_TOL_PP = 1.0  # Δ fuel within 1 percentage point of the thesis's
# documented deviations (docs/thesis_reconciliation.md §4): the absolute MJ depend on the trip
# length the thesis does not give (thermid: 7,800 s, CS from ~7,100 s), and thermid's CD phase
# from SOC 0.91 is long enough for three coolant cool-downs to the threshold, the thesis's for two


@pytest.fixture(scope="module")
def table_5_3_doc():
    from thermid.sim.chapter5 import table_5_3

    return table_5_3()


def test_table_5_3_catalyst_rule_saves_the_thesis_fuel_share(table_5_3_doc):
    base, imp, pre = table_5_3_doc["rows"]
    assert (base["keep_warm_mode"], imp["keep_warm_mode"], pre["keep_warm_mode"]) == ("coolant", "catalyst", "pre_cs")
    assert imp["delta_fuel_percent"] == pytest.approx(TABLE_5_3_DELTA_FUEL_PERCENT, abs=DELTA_FUEL_TOL_PP)
    assert TABLE_5_3_DELTA_FUEL_PERCENT == pytest.approx(-11.594, abs=1e-3)
    # events as the thesis counts them: the improved case's 2 (one CD run + CS) exactly,
    # the baseline one more than the thesis's 3 (a third cool-down in thermid's longer CD)
    assert imp["engine_on_events_thesis_count"] == TABLE_5_3["improved"]["engine_on_events"]
    assert base["engine_on_events_thesis_count"] == TABLE_5_3["baseline"]["engine_on_events"] + 1
    assert base["cd_engine_starts"] - imp["cd_engine_starts"] == 2
    # fuel penalties during CD: none with the coolant rule, one cold start with the catalyst rule
    assert base["cd_cold_start_penalty_starts"] == TABLE_5_3["baseline"]["penalties"]
    assert imp["cd_cold_start_penalty_starts"] == TABLE_5_3["improved"]["penalties"]
    assert base["cold_start_penalty_s"] == 0.0 and imp["cold_start_penalty_s"] > 0.0
    # the pre-CS command: one shorter run, fuel below the baseline's
    assert pre["cd_engine_starts"] == 1 and pre["delta_fuel_percent"] < -5.0
    # every case reaches CS before the trip ends, comfort kept (warm ambient, set-point 22 degC)
    for r in (base, imp, pre):
        assert 6500.0 < r["cs_start_s"] < 7800.0
        assert 21.0 < r["cabin_min_after_warmup_degC"] <= r["cabin_max_after_warmup_degC"] < 23.0


def test_fig_5_6_series_show_the_rule(table_5_3_doc):
    s = table_5_3_doc["series"]["Baseline"]
    t = np.asarray(s["time_s"])
    tc = np.asarray(s["coolant_temp_degC"])
    on = np.asarray(s["engine_on"]) > 0.5
    cd = t < table_5_3_doc["rows"][0]["cs_start_s"]
    # CD: the coolant never falls below the cold-start threshold, the engine runs at 22 degC ambient
    assert tc[cd].min() > 49.0 and on[cd].any()
    assert table_5_3_doc["case"]["ambient_temp_degC"] == 22.0
    imp = table_5_3_doc["series"]["Improved"]
    assert np.asarray(imp["coolant_temp_degC"])[cd].min() < 49.0
    assert set(s) == {"time_s", "engine_on", "coolant_temp_degC", "catalyst_temp_degC", "soc_frac",
                      "fuel_penalty_factor"}


def test_keep_warm_off_is_the_default_and_changes_nothing():
    """engine_keep_warm_mode defaults to off: a trip is bit-identical with and without it."""
    cond = TripConditions(ambient_temp_degC=22.0, warm_start=True, duration_s=1200.0)
    a = simulate_trip(cond).table
    b = simulate_trip(cond, params={"engine_keep_warm_mode": 0.0}).table
    assert ALL_PARAMETERS["engine_keep_warm_mode"].value == 0.0
    assert a.equals(b)


def _cli_energy(tmp_path, name: str, *extra: str) -> tuple[dict, str]:
    """``thermid simulate`` on the Table 5.3 conditions (22 degC, warmed-up vehicle, SOC 0.91,
    7,800 s) with ``extra`` options: energy.json's figures and the printed line."""
    args = ["simulate", "--ambient-c", "22", "--warm-start", "--soc", "0.91", "--duration-s", "7800",
            "--out", str(tmp_path / name), *extra]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return json.loads((tmp_path / name / "energy.json").read_text())["energy"], r.output


@pytest.mark.parametrize("row, option", [(0, "coolant"), (1, "catalyst"), (2, "pre-cs")])
def test_cli_keep_warm_reports_the_table_5_3_figures(tmp_path, table_5_3_doc, row, option):
    """``thermid simulate --keep-warm`` runs the Table 5.3 case the API runs: fuel, total
    energy [MJ] and engine-on events of the API's row, printed with the command's name."""
    ref = table_5_3_doc["rows"][row]
    e, out = _cli_energy(tmp_path, option, "--keep-warm", option)
    assert e["fuel_MJ"] == pytest.approx(ref["fuel_MJ"], rel=1e-12)
    assert e["total_MJ"] == pytest.approx(ref["total_MJ"], rel=1e-12)
    assert e["engine_on_events"] == ref["engine_on_events"]
    assert f"{ref['engine_on_events']} engine-on events (keep-warm {option})" in out
    assert f"fuel {ref['fuel_MJ']:.2f} MJ" in out


def test_cli_keep_warm_thresholds_and_default_off(tmp_path, table_5_3_doc):
    """Without ``--keep-warm`` the §3.4 rules act alone (the API's trip without the command:
    no engine start in charge-depleting operation at 22 degC, fewer events than the coolant
    rule); ``--keep-warm-off-c`` [degC] reaches the kernel's ``T_keep_warm_off_degC``; an
    unknown command is refused with the choices."""
    from thermid.sim.chapter5 import TABLE_5_3_CONDITIONS

    off, out = _cli_energy(tmp_path, "off")
    api = simulate_trip(TABLE_5_3_CONDITIONS).energy
    assert off["fuel_MJ"] == pytest.approx(api["fuel_MJ"], rel=1e-12)
    assert off["engine_on_events"] == api["engine_on_events"] < table_5_3_doc["rows"][0]["engine_on_events"]
    assert "(keep-warm off)" in out
    e60, _ = _cli_energy(tmp_path, "c60", "--keep-warm", "coolant", "--keep-warm-off-c", "60")
    ref60 = simulate_trip(TABLE_5_3_CONDITIONS, params={"engine_keep_warm_mode": 1.0,
                                                         "T_keep_warm_off_degC": 60.0}).energy
    assert e60["fuel_MJ"] == pytest.approx(ref60["fuel_MJ"], rel=1e-12)
    assert e60["engine_on_events"] == ref60["engine_on_events"]
    assert e60["fuel_MJ"] != pytest.approx(table_5_3_doc["rows"][0]["fuel_MJ"], rel=1e-6)
    r = CliRunner().invoke(app, ["simulate", "--keep-warm", "engine", "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2
    assert "'engine' is not one of 'off', 'coolant', 'catalyst', 'pre-cs'" in " ".join(r.output.split())
