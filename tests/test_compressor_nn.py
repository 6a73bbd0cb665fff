"""A/C compressor neural network: training, metrics, save/load, numpy inference (§3.8)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from thermid.errors import ConfigError, FitError
from thermid.ident.compressor_nn import (
    PARAMETER_LAYOUT,
    CompressorFit,
    TrainOptions,
    cross_validate,
    fit_compressor_network,
    make_module,
    network_output,
    residual_jacobian,
    split_indices,
    unflatten,
    unit_from_name,
)
from thermid.sim.compressor_net import CompressorNetwork, mapminmax_apply

N_POINTS = 5000


def compressor_map(n: int, seed: int, extra: bool = False):
    """Plausible hot-weather compressor map: power rises with T_amb - T_sup and T_amb.

    Returns X [degC (, m/s)] and y [W].
    """
    rng = np.random.default_rng(seed)
    t_amb = rng.uniform(22.0, 41.0, n)
    t_sup = rng.uniform(4.0, 20.0, n)
    p = -300.0 + 100.0 * (t_amb - t_sup) + 1.2 * (t_amb - 20.0) ** 2
    cols = [t_amb, t_sup]
    if extra:
        v = rng.uniform(0.0, 30.0, n)  # vehicle speed [m/s]: ram air helps the condenser
        p = p - 8.0 * v
        cols.append(v)
    p = np.maximum(0.0, p) + rng.normal(0.0, 40.0, n)
    return np.column_stack(cols), p


@pytest.fixture(scope="module")
def data():
    return compressor_map(N_POINTS, seed=42)


@pytest.fixture(scope="module")
def lm_fit(data) -> CompressorFit:
    X, y = data
    return fit_compressor_network(X, y, method="lm", seed=3)


@pytest.fixture(scope="module")
def adam_fit(data) -> CompressorFit:
    X, y = data
    return fit_compressor_network(X, y, method="adam", seed=3)


def test_lm_fit_reaches_r_099_on_test_set(lm_fit):
    reg = lm_fit.regression
    assert reg["test"].r >= 0.99
    assert set(reg) == {"train", "val", "test", "all"}
    assert abs(reg["test"].slope - 1.0) < 0.02
    assert lm_fit.mse_W2["test"] < 2.0 * 40.0**2  # near the noise floor (40 W)
    assert lm_fit.stop_reason in {"max_fail", "min_grad", "mu_max"}
    assert lm_fit.flat_parameters.size == 41  # fitnet(10), two inputs
    t, o = lm_fit.regression_points("test")
    assert t.shape == o.shape == (lm_fit.indices["test"].size,)
    np.testing.assert_allclose(np.corrcoef(t, o)[0, 1], reg["test"].r, rtol=1e-12)


def test_regression_points_are_written_small_and_deterministic(lm_fit):
    """Fig. 3.9's data points in the fit JSON: every split, at most 2000 points by a fixed
    stride, float32-rounded, the same bytes twice."""
    pts = lm_fit.to_json_dict(include_history=False, include_points=True)["regression_points"]
    assert set(pts) == {"train", "val", "test", "all"}
    assert "regression_points" not in lm_fit.to_json_dict(include_history=False)
    for split, d in pts.items():
        t, o = lm_fit.regression_points(split)
        step = -(-t.size // 2000)
        assert len(d["target_W"]) == len(d["output_W"]) == min(t.size, -(-t.size // step))
        np.testing.assert_array_equal(np.float32(d["target_W"]), np.float32(t[::step]))
        np.testing.assert_array_equal(np.float32(d["output_W"]), np.float32(o[::step]))
        np.testing.assert_allclose(d["output_W"], o[::step], rtol=2e-7, atol=1e-3)  # float32
    small = lm_fit.regression_points_json(max_points=7)
    assert all(len(d["target_W"]) <= 7 for d in small.values())
    t_all = lm_fit.regression_points("all")[0]
    assert small["all"]["target_W"][1] == float(str(np.float32(t_all[-(-t_all.size // 7)])))
    assert json.dumps(pts) == json.dumps(lm_fit.regression_points_json())
    with pytest.raises(ConfigError, match="max_points must be >= 1"):
        lm_fit.regression_points_json(max_points=0)


def test_lm_reaches_adam_validation_mse_in_fewer_epochs(lm_fit, adam_fit):
    target = adam_fit.history["val"].min()  # Adam's final (best-epoch) validation MSE
    np.testing.assert_allclose(adam_fit.mse_W2["val"], target, rtol=1e-9)
    lm_epochs = lm_fit.epochs_to_reach(target, "val")
    adam_epochs = adam_fit.epochs_to_reach(target, "val")
    print(f"\nvalidation MSE {target:.1f} W^2 reached by LM after {lm_epochs} epochs, "
          f"by Adam after {adam_epochs} epochs (Adam ran {adam_fit.epochs})")
    assert lm_epochs is not None and adam_epochs is not None
    assert lm_epochs < adam_epochs
    # same split and initial weights for both methods
    for s in ("train", "val", "test"):
        np.testing.assert_array_equal(lm_fit.indices[s], adam_fit.indices[s])
    assert lm_fit.history["train"][0] == adam_fit.history["train"][0]


def test_lbfgs_trains(data):
    X, y = data
    fit = fit_compressor_network(X, y, method="lbfgs", seed=3)
    assert fit.regression["test"].r >= 0.99
    assert fit.method == "lbfgs"
    assert np.all(np.isnan(fit.history["mu"]))


def test_history_and_mu_adaptation(lm_fit):
    h = lm_fit.history
    n = lm_fit.epochs + 1
    assert all(h[k].shape == (n,) for k in ("train", "val", "test", "gradient", "mu"))
    # trainlm accepts only steps that lower the training error
    assert np.all(np.diff(h["train"]) < 0)
    assert h["val"][lm_fit.best_epoch] == h["val"].min()
    np.testing.assert_allclose(lm_fit.mse_W2["val"], h["val"].min(), rtol=1e-9)
    # mu moves by factors of 10 from 1e-3 and never drops below 1e-20
    exponents = np.log10(h["mu"] / 1e-3)
    np.testing.assert_allclose(exponents, np.round(exponents), atol=1e-9)
    assert h["mu"][0] == 1e-3 and h["mu"].min() >= 1e-20


def test_split_is_70_15_15_and_disjoint():
    idx = split_indices(1000, (0.7, 0.15, 0.15), seed=1)
    assert [idx[s].size for s in ("train", "val", "test")] == [700, 150, 150]
    assert np.array_equal(np.sort(np.concatenate(list(idx.values()))), np.arange(1000))
    other = split_indices(1000, (0.7, 0.15, 0.15), seed=2)
    assert not np.array_equal(idx["test"], other["test"])
    with pytest.raises(ConfigError):
        split_indices(10, (0.8, 0.15, 0.15), seed=0)


def test_training_is_deterministic(data, tmp_path, lm_fit):
    X, y = data
    again = fit_compressor_network(X, y, method="lm", seed=3)
    assert again.flat_parameters.tobytes() == lm_fit.flat_parameters.tobytes()
    a = lm_fit.save(tmp_path / "a" / "net.npz")
    b = again.save(tmp_path / "b" / "net.npz")
    assert a.read_bytes() == b.read_bytes()
    assert a.with_suffix(".json").read_bytes() == b.with_suffix(".json").read_bytes()
    other = fit_compressor_network(X, y, method="lm", seed=4)
    assert other.flat_parameters.tobytes() != lm_fit.flat_parameters.tobytes()


def test_training_restores_torch_state(data):
    X, y = data
    threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    fit_compressor_network(X[:300], y[:300], seed=0, options=TrainOptions(max_epochs=2))
    assert torch.get_num_threads() == threads
    assert torch.are_deterministic_algorithms_enabled() == det


def _torch_power(fit: CompressorFit, X: np.ndarray) -> np.ndarray:
    """The trained network evaluated by torch (nn.Module with the flat weights)."""
    net = fit.network
    module = make_module(net.n_inputs, net.hidden)
    theta = torch.from_numpy(fit.flat_parameters)
    module.load_state_dict(unflatten(theta, net.n_inputs, net.hidden))
    xn = torch.from_numpy(mapminmax_apply(X, net.x_min, net.x_max))
    with torch.no_grad():
        yn = module(xn)[:, 0]
    span = float(net.y_max[0] - net.y_min[0])
    return ((yn + 1.0) * span / 2.0 + float(net.y_min[0])).numpy()


def test_numpy_inference_matches_torch(lm_fit, data, tmp_path):
    X, _ = data
    path = lm_fit.save(tmp_path / "compressor.npz")
    net = CompressorNetwork.load(path)
    assert net.input_names == ("ambient_temp_degC", "supply_air_temp_degC")
    assert net.input_units == ("degC", "degC")
    numpy_power = net.power_W(X[:, 0], X[:, 1])
    np.testing.assert_allclose(numpy_power, _torch_power(lm_fit, X), rtol=0, atol=1e-10)
    np.testing.assert_allclose(numpy_power, lm_fit.outputs_W, rtol=0, atol=1e-10)
    # broadcasting: a scalar ambient against a supply-air vector
    sup = np.linspace(5.0, 15.0, 4)
    np.testing.assert_allclose(net.power_W(35.0, sup), net.predict(np.column_stack(
        [np.full(4, 35.0), sup])), rtol=0, atol=0)
    assert CompressorNetwork.load(tmp_path / "compressor.json").W1.tobytes() == net.W1.tobytes()
    meta = json.loads((tmp_path / "compressor.json").read_text())
    assert meta["training"]["method"] == "lm" and meta["hidden"] == 10


def test_extra_input_and_numpy_inference(tmp_path):
    X, y = compressor_map(1500, seed=7, extra=True)
    names = ("ambient_temp_degC", "supply_air_temp_degC", "vehicle_speed_m_s")
    fit = fit_compressor_network(X, y, input_names=names, seed=0)
    assert fit.input_units == ("degC", "degC", "m/s")
    assert fit.regression["test"].r >= 0.99
    net = CompressorNetwork.load(fit.save(tmp_path / "net3.npz"))
    assert net.extra_input_names == ("vehicle_speed_m_s",)
    np.testing.assert_allclose(
        net.power_W(X[:, 0], X[:, 1], X[:, 2]), _torch_power(fit, X), rtol=0, atol=1e-10
    )
    with pytest.raises(ConfigError, match="vehicle_speed_m_s"):
        net.power_W(X[:, 0], X[:, 1])


@pytest.mark.stats
def test_cross_validate_ten_runs_small_spread(data):
    X, y = data
    cv = cross_validate(X[:3000], y[:3000], n_runs=10)
    assert cv.n_runs == 10 and cv.test_mse_W2.shape == (10,)
    assert len(set(cv.seeds)) == 10
    summary = cv.summary()
    print(f"\ncross-validation test MSE [W^2]: {summary}")
    assert summary["min"] <= summary["mean"] <= summary["max"]
    assert summary["cv"] < 0.15  # negligible spread, Fig. 3.10
    assert np.all(cv.test_r >= 0.99)
    json.dumps(cv.to_json_dict(), allow_nan=False)
    with pytest.raises(ConfigError):
        cross_validate(X, y, n_runs=3, seeds=[1, 2])


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    module = make_module(3, 10)
    theta = torch.from_numpy(rng.normal(0.0, 0.8, 10 * 5 + 1))
    x = torch.from_numpy(rng.uniform(-1.0, 1.0, (40, 3)))
    J = residual_jacobian(theta, x, module)
    assert J.shape == (40, 51) and J.dtype == torch.float64
    h = 1e-6
    fd = torch.empty_like(J)
    with torch.no_grad():
        for k in range(theta.numel()):
            d = torch.zeros_like(theta)
            d[k] = h
            fd[:, k] = (network_output(theta + d, x, module)
                        - network_output(theta - d, x, module)) / (2 * h)
    torch.testing.assert_close(J, fd, rtol=1e-6, atol=1e-8)
    # block layout: d e / d b2 = 1 and d e / d W2 = tanh(W1 x + b1)
    p = unflatten(theta, 3, 10)
    torch.testing.assert_close(J[:, -1], torch.ones(40, dtype=torch.float64))
    torch.testing.assert_close(J[:, 40:50], torch.tanh(x @ p["0.weight"].T + p["0.bias"]))
    assert PARAMETER_LAYOUT[0] == "0.weight"


def test_json_dict_has_metrics_no_weights(lm_fit):
    d = lm_fit.to_json_dict()
    text = json.dumps(d, allow_nan=False)
    assert "W1" not in text
    assert set(d["mse_W2"]) == {"train", "val", "test", "all"}
    assert d["regression"]["test"]["r"] == lm_fit.regression["test"].r
    assert d["n_points"] == {"train": 3500, "val": 750, "test": 750, "all": 5000}
    assert len(d["history"]["val"]) == lm_fit.epochs + 1


def test_errors_name_the_problem(data, tmp_path, lm_fit):
    X, y = data
    with pytest.raises(ConfigError, match="method"):
        fit_compressor_network(X, y, method="trainscg")
    with pytest.raises(ConfigError, match="ambient_temp_degC"):
        fit_compressor_network(X, y, input_names=("supply_air_temp_degC", "ambient_temp_degC"))
    Xn = X.copy()
    Xn[5, 1] = np.nan
    with pytest.raises(FitError, match="non-finite"):
        fit_compressor_network(Xn, y)
    with pytest.raises(ConfigError, match="unit"):
        unit_from_name("blower")
    assert unit_from_name("blower_pct") == "%"
    with pytest.raises(ConfigError, match="non-finite"):
        lm_fit.network.power_W(np.nan, 10.0)
    assert np.isnan(lm_fit.network.power_W(np.nan, 10.0, nan_policy="propagate"))
    path = lm_fit.save(tmp_path / "n.npz")
    path.write_bytes(path.read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(ConfigError, match="sha256"):
        CompressorNetwork.load(path)
    with pytest.raises(FileNotFoundError):
        CompressorNetwork.load(tmp_path / "missing.npz")


def test_simulator_loader_does_not_import_torch(lm_fit, tmp_path):
    path = lm_fit.save(tmp_path / "c.npz")
    code = (
        "import sys; from thermid.sim.compressor_net import CompressorNetwork; "
        f"net = CompressorNetwork.load({str(path)!r}); net.power_W(30.0, 10.0); "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    import thermid

    root = str(Path(thermid.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60, env=env)


def test_train_benchmark_smoke():
    from thermid.testbench.synthetic_days import train_benchmark

    result = train_benchmark(n_points=2000, seed=1)
    assert result["threads"] == 1 and result["n_points"] == 2000
    assert result["lm_seconds"] > 0 and result["adam_seconds"] > 0
    assert result["lm_epochs_to_adam_val_mse"] < result["adam_epochs"]
    json.dumps(result)
