"""The lane blocks of the batch kernel (members that share nothing, SIMD over the members)
against references computed in the test: the numpy stepping path of the same model (the
per-member code of the stepping path, one Python step at a time) and the kernel's own
per-member path (a recorded run), on a small seeded batch whose members all differ; and
the trip API's input building without pandas (cached cycles) against its table."""

from __future__ import annotations

import numpy as np
import pytest

from thermid.sim import kernel as K
from thermid.sim.layout import MIDX, SUMMARY_NAMES
from thermid.sim.model import VehicleModel
from thermid.sim.trip import (
    TripConditions,
    initial_states,
    simulate_trip,
    trip_input_arrays,
    trip_inputs,
)

N_STEPS = 1200  # 20 min of the MTUDC: cold start, engine heat, coast, supplement, restarts
N_SETS = K.LANES + 5  # one full lane block and a partial one per trip


def _trips():
    """Two trips (cold without sun, mild with sun) cut to N_STEPS samples."""
    tables, inits = [], []
    for ta, ghi in ((-9.0, 0.0), (3.0, 450.0)):
        cond = TripConditions(ambient_temp_degC=ta, ghi_W_m2=ghi, start_utc="2026-01-15T17:00:00Z")
        cols = trip_input_arrays(cond)
        tables.append({k: v[:N_STEPS] for k, v in cols.items() if k not in ("time_s", "ghi_W_m2")})
        inits.append(initial_states(cond))
    return tables, inits


def _distinct_params(model: VehicleModel) -> dict[str, np.ndarray]:
    """N_SETS seeded sets that differ in heat capacities, UA values and P1/P2/P3."""
    rng = np.random.default_rng(16)
    p = {n: model.parameters[n].value * rng.uniform(0.8, 1.2, N_SETS)
         for n in ("C_i", "C_m", "C_w", "C_cool", "C_cat", "UA_im", "UA_iw", "UA_ew")}
    p["P1_degC"] = rng.uniform(60.0, 70.0, N_SETS)
    p["P2_degC"] = rng.uniform(50.0, 56.0, N_SETS)
    p["P3_degC"] = rng.uniform(40.0, 48.0, N_SETS)
    return p


@pytest.fixture(scope="module")
def batch():
    model = VehicleModel()
    tables, inits = _trips()
    params = _distinct_params(model)
    lanes = model.simulate_trips(tables, params=params, initial=inits)
    return model, tables, inits, params, lanes


def test_batch_runs_in_lane_blocks():
    """No member of the batch shares a trajectory: all go to lane blocks of one trip each,
    at most LANES members a block."""
    model = VehicleModel()
    tables, inits = _trips()
    P = np.tile(model.parameter_matrix(_distinct_params(model)), (2, 1))
    U = np.stack([model._input_matrix(t)[0] for t in tables])
    S = np.concatenate([model.initial_state(U[i], inits[i], N_SETS) for i in range(2)])
    trip = np.repeat(np.arange(2), N_SETS)
    M = np.zeros((2 * N_SETS, len(MIDX)))
    M[:, 0] = -1.0
    order, bounds = K._sharing_units(S, M, P, np.zeros((2 * N_SETS, 13)), trip, 2)
    shared, shared_bounds, lane_mem, lane_bounds = K._lane_blocks(order, bounds, trip)
    assert shared.size == 0 and shared_bounds.tolist() == [0]
    assert sorted(lane_mem.tolist()) == list(range(2 * N_SETS))
    sizes = np.diff(lane_bounds)
    assert sizes.tolist() == [K.LANES, N_SETS - K.LANES] * 2
    for q in range(sizes.size):
        assert np.unique(trip[lane_mem[lane_bounds[q]:lane_bounds[q + 1]]]).size == 1


def test_lane_blocks_equal_the_numpy_stepping_path(batch):
    """Summaries of every member within 1e-9 of the numpy stepping path's (an effect on the
    numpy path sends the whole model through it), computed here for the same batch."""
    _, tables, inits, params, lanes = batch
    slow = VehicleModel(python_effects=("occupants",))
    for t in range(2):
        ref = slow.simulate(tables[t], params=params, initial=inits[t], record=False).summary
        np.testing.assert_allclose(lanes[t], ref, rtol=1e-9, atol=1e-6)
    fuel = lanes[0][:, SUMMARY_NAMES.index("fuel_energy_J")]
    assert np.unique(fuel).size == N_SETS  # every member has its own trip
    assert lanes[0][:, SUMMARY_NAMES.index("engine_on_events")].max() >= 2  # restarts happen in the cut trip


def test_lane_blocks_equal_the_per_member_path(batch):
    """The recorded run (per member, the step as tuples of locals) gives the same
    summaries and final states to 1e-12: the same operations, the compiler's reassociation
    (fastmath) of the two loops may differ in the last bits."""
    model, tables, inits, params, lanes = batch
    for t in range(2):
        rec = model.simulate(tables[t], params=params, initial=inits[t], record=True)
        np.testing.assert_allclose(lanes[t], rec.summary, rtol=1e-12, atol=1e-9)
        same_mode = np.array_equal(lanes[t][:, SUMMARY_NAMES.index("engine_on_events")],
                                   rec.summary[:, SUMMARY_NAMES.index("engine_on_events")])
        assert same_mode


def test_keep_warm_command_lane_blocks_equal_the_per_member_path():
    """The §5.2 keep-warm command (every mode, members that share nothing) in lane blocks
    against the per-member path to 1e-12, on a 22 degC trip that starts near the coolant
    threshold and the CS switch so that every rule acts."""
    model = VehicleModel()
    cond = TripConditions(ambient_temp_degC=22.0, warm_start=True, initial_soc=0.195, duration_s=float(N_STEPS))
    cols = {k: v for k, v in trip_input_arrays(cond).items() if k not in ("time_s", "ghi_W_m2")}
    init = {**initial_states(cond), "coolant_temp_degC": 52.0}
    rng = np.random.default_rng(5)
    n = 20
    params = {"engine_keep_warm_mode": np.arange(n) % 4 * 1.0, "C_cool": model.parameters["C_cool"].value
              * rng.uniform(0.8, 1.2, n), "C_cat": model.parameters["C_cat"].value * rng.uniform(0.8, 1.2, n)}
    lanes = model.simulate_trips([cols], params=params, initial=[init])[0]
    rec = model.simulate(cols, params=params, initial=init, record=True)
    np.testing.assert_allclose(lanes, rec.summary, rtol=1e-12, atol=1e-9)
    eng = rec.output("engine_on")
    soc = rec.output("soc_frac")
    cs = soc <= model.parameters["soc_cs"].value
    for b in range(n):
        cd_on = eng[b][~np.maximum.accumulate(cs[b])] > 0.5
        assert cd_on.any() == (params["engine_keep_warm_mode"][b] > 0.0)  # CD engine runs only by the command


def test_trip_input_arrays_are_the_table_and_fresh_per_call():
    """``trip_input_arrays`` holds ``trip_inputs``' columns; the cached cycle is not
    shared with the caller (writing into one call's arrays leaves the next call unchanged);
    ``simulate_trip``'s table holds the inputs and then the outputs, indexed by UTC time."""
    cond = TripConditions(cycle="udds", ambient_temp_degC=-4.0, ghi_W_m2=300.0, start_utc="2026-01-15T17:00:00Z")
    cols = trip_input_arrays(cond)
    table = trip_inputs(cond)
    assert list(cols) == list(table.columns)
    for name, v in cols.items():
        np.testing.assert_array_equal(v, table[name].to_numpy())
    for v in cols.values():
        v[:] = -1.0
    again = trip_input_arrays(cond)
    np.testing.assert_array_equal(again["vehicle_speed_m_s"], table["vehicle_speed_m_s"].to_numpy())
    np.testing.assert_array_equal(again["traction_battery_power_W"], table["traction_battery_power_W"].to_numpy())
    res = simulate_trip(TripConditions(cycle="udds", ambient_temp_degC=-4.0))
    assert res.table.index.name == "time_utc" and str(res.table.index.tz) == "UTC"
    assert list(res.table.columns[:len(cols)]) == list(cols)
    assert "coolant_temp_degC" in res.table.columns and "heat_mode" in res.table.columns
    assert res.table.shape[0] == cols["time_s"].size
