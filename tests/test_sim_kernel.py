"""Batch kernel: members that differ only in the §3.4 mode-rule parameters share one
trajectory until the rules split them, and every member still gets the numbers of a run
of its own (exactly); the stepping path agrees with the fast path on such a batch."""

from __future__ import annotations

import numpy as np
import pytest

from thermid.sim import kernel as K
from thermid.sim.layout import MIDX, PIDX
from thermid.sim.model import VehicleModel
from thermid.sim.trip import TripConditions, initial_states, p_grid, trip_inputs

N_STEPS = 1500  # 25 min of the MTUDC: cold start, engine heat, coast and supplement


def _inputs(ambient_degC: float):
    cond = TripConditions(cycle="mtudc", ambient_temp_degC=ambient_degC)
    return trip_inputs(cond).drop(columns=["time_s", "ghi_W_m2"]).iloc[:N_STEPS], initial_states(cond)


def _batch_params() -> dict[str, np.ndarray]:
    """A 3x3x3 P1/P2/P3 grid plus two members that cannot share (other UA, other P's)."""
    g = p_grid(p1=(60.0, 70.0), p2=(50.0, 56.0), p3=(40.0, 48.0), n=3)
    n = g["P1_degC"].size
    ua = np.full(n + 2, 105.0)
    ua[-2] = 140.0
    out = {k: np.concatenate([v, [65.0, 62.0] if k == "P1_degC" else [53.0, 51.0] if k == "P2_degC" else [44.0, 41.0]])
           for k, v in g.items()}
    out["UA_ew"] = ua
    return out


@pytest.mark.parametrize("ambient_degC", [-12.0, 5.0])
def test_shared_batch_equals_members_run_alone(ambient_degC):
    inp, init = _inputs(ambient_degC)
    params = _batch_params()
    m = VehicleModel()
    batch = m.simulate(inp, initial=init, params=params)
    B = params["P1_degC"].size
    for b in (0, 4, 13, 26, B - 2, B - 1):
        alone = m.simulate(inp, initial=init, params={k: v[b] for k, v in params.items()})
        np.testing.assert_array_equal(batch.outputs[b], alone.outputs[0])
        np.testing.assert_array_equal(batch.summary[b], alone.summary[0])
    if ambient_degC < 0:  # cold: the P's matter, every grid member ends differently
        fuel = batch.summary[:27, batch.summary_names.index("fuel_energy_J")]
        assert np.unique(fuel).size > 20


def test_sharing_units_group_members_identical_outside_mode_rules():
    B = 6
    P = np.tile(np.arange(len(PIDX), dtype=float) + 1.0, (B, 1))
    P[1, PIDX["P1_degC"]] = 70.0
    P[2, PIDX["P3_degC"]] = 30.0
    P[3, PIDX["C_i"]] = 9.0  # differs in physics: its own group
    S = np.zeros((B, 9))
    S[4, 0] = 1.0  # differs in its initial state: its own group
    M = np.zeros((B, len(MIDX)))
    Y = np.zeros((B, 13))
    order, bounds = K._sharing_units(S, M, P, Y, np.zeros(B, dtype=np.int64), 1)
    units = [sorted(order[bounds[u]:bounds[u + 1]].tolist()) for u in range(bounds.size - 1)]
    assert sorted(units) == [[0, 1, 2, 5], [3], [4]]
    # with two threads the big group is cut in two units, the singletons stay whole
    order, bounds = K._sharing_units(S, M, P, Y, np.zeros(B, dtype=np.int64), 2)
    sizes = sorted(int(v) for v in np.diff(bounds))
    assert sizes == [1, 1, 2, 2]
    assert sorted(order.tolist()) == list(range(B))


def test_stepping_path_agrees_on_shared_batch():
    inp, init = _inputs(-12.0)
    params = _batch_params()
    fast = VehicleModel().simulate(inp, initial=init, params=params)
    slow = VehicleModel(python_effects=("occupants",)).simulate(inp, initial=init, params=params)
    np.testing.assert_allclose(slow.outputs, fast.outputs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(slow.summary, fast.summary, rtol=1e-9, atol=1e-9)
