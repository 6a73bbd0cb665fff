"""The fast paths of the numpy stepping model and of the fit engine agree with their
reference paths: the stepping loop with one preallocated input buffer against a loop that
builds fresh arrays at every step (the loop before, written out here), a batch member
against the same parameter set simulated alone (what the fit engine's cache relies on),
and a fit whose Jacobian is simulated with each residual evaluation against one that
simulates every set when it is asked for."""

import warnings

import numpy as np
import pytest

from thermid.errors import EffectError
from thermid.ident.greybox import GreyBoxFitter, _Layout, _Objective
from thermid.sim import kernel as K
from thermid.sim.effects import NODES, Effect, get_effect, register_effect
from thermid.sim.layout import (
    DERIVED_NAMES,
    IIDX,
    MIDX,
    NODE_STATE,
    OUTPUT_NAMES,
    SIDX,
    SUMMARY_NAMES,
)
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import Parameter, ParameterSet
from thermid.testbench.synthetic_diagnose import make_day

N = 600  # samples [s]


def _vent_heat(p, x, u):
    """A proposal of the diagnosis' form (q = k [flag on]) that also reads a state, a
    derived signal and writes into one of its inputs (which must not leak to the next step)."""
    c = u["vent_flag"]
    f = np.where(np.isfinite(c), (c > 0.5).astype(float), 0.0)
    u["vent_flag"] *= 0.0
    return {"cabin_air": p["k_speed_vent_W"] * f + 1e-3 * (x["walls"] - x["cabin_air"]),
            "walls": 0.01 * u["heater_power_W"]}


def _effect() -> Effect:
    name = "speed_path_vent"
    try:
        return get_effect(name)
    except EffectError:
        register_effect(Effect(name, "check: heat while a flag is on", "cabin_air",
                               inputs=("vent_flag", "heater_power_W"),
                               parameters=(Parameter("k_speed_vent_W", 250.0, "W", -800.0, 800.0),),
                               heat_flow=_vent_heat, sign=1, form="k [vent_flag on]"))
        return get_effect(name)


def _inputs() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    t = np.arange(N)
    return {"ambient_temp_degC": -6.0 + 0.3 * np.sin(t / 90.0),
            "vehicle_speed_m_s": np.abs(rng.normal(12.0, 4.0, N)),
            "solar_wall_W": np.full(N, 40.0),
            "vent_flag": (t // 120 % 2).astype(float),
            "heater_power_W": np.full(N, 5.0)}  # an input a derived signal replaces


def _reference_stepping(model: VehicleModel, inputs, params, n_sub: int) -> tuple[np.ndarray, np.ndarray]:
    """The stepping loop as it was: fresh input arrays at every step, Effect.evaluate."""
    U, cols = model._input_matrix(inputs)
    P = model.parameter_matrix(params)
    B = P.shape[0]
    S = model.initial_state(U, None, B)
    M = np.zeros((B, len(MIDX)))
    M[:, MIDX["heat_mode"]] = -1.0
    py_heat, F, (fan_grid, flow_off, flow_on, pw, eff) = model._kernel_setup()
    T, NS = U.shape[0], S.shape[1]
    OUT = np.zeros((B, T, len(OUTPUT_NAMES)))
    Y = np.zeros((B, len(SUMMARY_NAMES)))
    D = np.zeros((B, len(DERIVED_NAMES)))
    QX = np.zeros((B, len(NODES)))
    Y[:, SUMMARY_NAMES.index("cabin_min_after_warmup_degC")] = 1e9
    Y[:, SUMMARY_NAMES.index("cabin_max_after_warmup_degC")] = -1e9
    h = 1.0 / n_sub
    pvals = {"k_speed_vent_W": np.broadcast_to(np.asarray(params["k_speed_vent_W"], float), (B,)).copy()}
    extra = {k: v for k, v in cols.items() if k not in IIDX}
    X = K.input_terms(U)
    for k in range(T):
        for j in range(n_sub):
            K.controller_step(k, h, True, S, M, P, U, X, D, fan_grid, flow_off, flow_on, pw, eff)
            if j == 0:
                OUT[:, k, :NS] = S
                OUT[:, k, NS:] = D
            temps = {node: S[:, idx] for node, idx in NODE_STATE.items()}
            u = {name: np.full(B, U[k, i]) for name, i in IIDX.items()}
            for i, name in enumerate(DERIVED_NAMES):
                u[name] = D[:, i].copy()
            for name, v in extra.items():
                u[name] = np.full(B, v[k])
            QX[:] = 0.0
            for e in py_heat:
                for node, q in e.evaluate(pvals, temps, u).items():
                    QX[:, NODES.index(node)] += np.broadcast_to(q, (B,))
            K.integrate_step(k, h, True, S, M, P, U, X, D, F, QX, 900.0, Y)
    Y[:, SUMMARY_NAMES.index("final_soc_frac")] = S[:, SIDX["soc_frac"]]
    Y[:, SUMMARY_NAMES.index("final_coolant_degC")] = S[:, SIDX["coolant_temp_degC"]]
    return OUT, Y


@pytest.mark.parametrize("n_sub", [1, 3])
def test_stepping_loop_equals_the_fresh_array_loop(n_sub):
    model = VehicleModel().with_effects(_effect().name)
    params = {"k_speed_vent_W": np.array([150.0, 250.0, 400.0]), "C_i": np.array([3.0e4, 3.3e4, 3.6e4])}
    res = model.simulate(_inputs(), params=params, n_sub=n_sub)
    OUT, Y = _reference_stepping(model, _inputs(), params, n_sub)
    np.testing.assert_allclose(res.outputs, OUT, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(res.summary, Y, rtol=1e-12, atol=0.0)
    # the effect acts: its flag switches the cabin heat
    plain = VehicleModel().simulate(_inputs(), params={"C_i": params["C_i"]}, n_sub=n_sub)
    assert np.abs(res.output("cabin_air_temp_degC") - plain.output("cabin_air_temp_degC")).max() > 0.5


def test_stepping_errors_name_the_effect():
    def missing(p, x, u):
        return {"cabin_air": u["no_such_channel"]}

    def bad_node(p, x, u):
        return {"trunk": np.zeros(1)}

    for name, fn, inputs in (("speed_path_missing", missing, ("no_such_channel",)),
                             ("speed_path_bad_node", bad_node, ())):
        try:
            get_effect(name)
        except EffectError:
            register_effect(Effect(name, "check", "cabin_air", inputs=inputs, heat_flow=fn))
    m = VehicleModel().with_effects("speed_path_missing")
    with pytest.raises(EffectError, match=r"effect speed_path_missing needs input channels "
                                          r"\['no_such_channel'\]; available: \['ambient_temp_degC'"):
        m.simulate(_inputs())
    m = VehicleModel().with_effects("speed_path_bad_node")
    with pytest.raises(EffectError, match=r"effect speed_path_bad_node returned heat for unknown nodes \['trunk'\]"):
        m.simulate(_inputs())


@pytest.mark.parametrize("path", ["kernel", "stepping"])
def test_a_batch_member_has_the_numbers_of_its_set_alone(path):
    """The fit engine's cache hands out a member of one batch as the simulation of that
    parameter set (and simulates only the sets it lacks): both paths give equal numbers."""
    model = VehicleModel().with_effects(_effect().name) if path == "stepping" else VehicleModel()
    X = np.array([[3.0e4, 30.0, 250.0], [3.03e4, 30.0, 250.0], [3.0e4, 30.3, 250.0], [3.0e4, 30.0, 260.0]])
    names = ("C_i", "UA_im", "k_speed_vent_W") if path == "stepping" else ("C_i", "UA_im", "UA_ew")

    def run(rows):
        return model.simulate(_inputs(), params={n: X[rows, j] for j, n in enumerate(names)}).outputs

    whole = run([0, 1, 2, 3])
    np.testing.assert_array_equal(whole[:1], run([0]))
    np.testing.assert_array_equal(whole[1:], run([1, 2, 3]))


class _Plain:
    """A day without ``batch_cheap``: the engine simulates each set when asked for it."""

    def __init__(self, day):
        self._d = day
        self.day_id, self.output_names = day.day_id, day.output_names
        self.time_s, self.measured = day.time_s, day.measured

    def simulate(self, params):
        return self._d.simulate(params)

    def initial_guess(self, name):
        return self._d.initial_guess(name)


def test_fit_with_the_jacobian_simulated_ahead_equals_the_plain_fit():
    n = 180  # samples of 10 s
    on = (np.arange(n) // 15 % 2).astype(float)
    name = _effect().name
    days = [make_day(f"V01/s{i}", 40 + i, duration_s=10.0 * n, hidden=(name,),
                     truth_params={"k_speed_vent_W": 300.0}, extra_inputs={"vent_flag": on})
            for i in range(2)]
    days = [d.with_model(d.model.with_effects(name)) for d in days]
    assert all(d.batch_cheap for d in days)
    m = days[0].model
    tmpl = ParameterSet.of([m.parameters[k].with_value(1.1 * m.parameters[k].value)
                            for k in ("C_i", "UA_im", "UA_ew")] + [m.parameters["k_speed_vent_W"]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fast = GreyBoxFitter(tmpl).fit(days)
        plain = GreyBoxFitter(tmpl).fit([_Plain(d) for d in days])
    assert fast.values().keys() == plain.values().keys()
    for k, v in plain.values().items():
        assert fast.values()[k] == pytest.approx(v, rel=1e-12, abs=0.0), k
    for d in plain.residuals:
        np.testing.assert_allclose(fast.residuals[d], plain.residuals[d], rtol=1e-12, atol=1e-12)
    assert abs(fast.values()["k_speed_vent_W"] - 300.0) < 30.0
    # the Jacobian at an evaluated point comes from the cache: no set simulated again
    L = _Layout(tmpl, days, {})
    obj = _Objective(L, [d.measured for d in days], [np.ones(1)] * 2, 1e-4)
    x = L.x0.copy()
    obj.residuals_x(x, speculate=True)
    after_fun = obj.n_simulated
    assert after_fun == 2 * (1 + x.size)
    obj.jac_x(x)
    obj.residuals_x(x)
    obj.predict(0, x)
    assert obj.n_simulated == after_fun
