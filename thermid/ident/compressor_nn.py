"""Identification of the A/C compressor neural network (thesis §3.8, §4.7, Figs. 3.8-3.10).

The Volt Gen II electric compressor has no public specification, so the thesis models its
electric power with a MATLAB ``fitnet(10)`` network: inputs ambient air temperature and
supply-air temperature (Fig. 3.8), one hidden layer of 10 ``tanh`` neurons, linear output,
inputs and output scaled to [-1, 1] (``mapminmax``), trained with Levenberg-Marquardt
(``trainlm``) on 1.7e5 points split 70/15/15 % into train / validation / test (§4.7).
Fig. 3.9 shows the regression R per split and Fig. 3.10 the spread of the test MSE over
repeated trainings with other initial weights and splits.

This module works on arrays (``X`` of shape (N, n_inputs), ``y`` of shape (N,)):

* :func:`fit_compressor_network` trains one network (``method="lm"``, ``"adam"`` or
  ``"lbfgs"``) and returns a :class:`CompressorFit` (metrics, histories, regression
  points, weights).
* :func:`cross_validate` repeats the training over seeds (Fig. 3.10).
* ``CompressorFit.save(path)`` writes the ``.npz`` + ``.json`` pair that
  :class:`thermid.sim.compressor_net.CompressorNetwork` loads for numpy inference.
* :func:`thermid.testbench.synthetic_days.train_benchmark` times the training at the
  thesis' data size on one core.

The Levenberg-Marquardt step is MATLAB's ``trainlm``:

.. math::

    \\Delta\\theta = -(J^\\top J + \\mu I)^{-1} J^\\top e

with :math:`e` the output errors in scaled units and :math:`J = \\partial e / \\partial
\\theta` computed with ``torch.func`` (``functional_call`` + ``vmap(grad)``) over the flat
parameter vector :math:`\\theta` (layout :data:`PARAMETER_LAYOUT`). ``mu`` falls by
``mu_dec`` after a successful step and rises by ``mu_inc`` until the step lowers the
training MSE; training stops at ``max_epochs``, ``mu > mu_max``, gradient below
``min_grad`` or ``max_fail`` consecutive epochs without a better validation MSE, and keeps
the weights of the best validation epoch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from thermid.errors import ConfigError, FitError
from thermid.sim.compressor_net import (
    REQUIRED_INPUTS,
    CompressorNetwork,
    mapminmax_apply,
    mapminmax_gain,
)

SCHEMA_VERSION = 1
"""Version of the JSON written by :meth:`CompressorFit.to_json_dict`."""

OUTPUT_NAME = "compressor_power_W"
"""Canonical channel the network predicts [W]."""

PARAMETER_LAYOUT = ("0.weight", "0.bias", "2.weight", "2.bias")
"""Order of the blocks of the flat parameter vector: ``W1`` (H x n_in, row-major),
``b1`` (H), ``W2`` (1 x H), ``b2`` (1); P = H (n_in + 2) + 1 (41 for 2 inputs, H = 10)."""

DEFAULT_MAX_FAIL = {"lm": 6, "lbfgs": 6, "adam": 50}
"""Validation checks before early stopping when ``TrainOptions.max_fail`` is ``None``."""

SPLITS = ("train", "val", "test")
"""Names of the data divisions (MATLAB ``dividerand``)."""
REGRESSION_POINTS_MAX = 2000
"""Most (target, output) points per split written for Fig. 3.9 (:meth:`CompressorFit.regression_points_json`)."""


_UNIT_SUFFIXES = {
    "degC": "degC",
    "W_m2": "W/m2",
    "m3_s": "m3/s",
    "kg_s": "kg/s",
    "m_s": "m/s",
    "rpm": "rpm",
    "pct": "%",
    "frac": "-",
    "kW": "kW",
    "W": "W",
    "V": "V",
    "A": "A",
    "K": "K",
    "Pa": "Pa",
    "s": "s",
}


def float32_list(values: np.ndarray) -> list[float]:
    """Values rounded to float32, each the shortest decimal that reads back to it (JSON
    lists a third the size of float64 reprs, the same bytes for the same values)."""
    return [float(str(v)) for v in np.asarray(values, dtype=np.float32)]


def unit_from_name(name: str) -> str:
    """Unit carried by a canonical channel name (``ambient_temp_degC`` -> ``degC``).

    Parameters
    ----------
    name : channel name ending in a unit suffix (see docs/architecture.md)

    Returns
    -------
    unit : unit string, e.g. ``"degC"``, ``"m/s"``, ``"%"``

    Raises
    ------
    ConfigError
        if the name carries no known unit suffix; pass ``input_units`` explicitly.
    """
    for suffix in sorted(_UNIT_SUFFIXES, key=len, reverse=True):
        if name.endswith("_" + suffix):
            return _UNIT_SUFFIXES[suffix]
    raise ConfigError(
        f"input {name!r} carries no unit suffix (known: {sorted(_UNIT_SUFFIXES)}); "
        "name it like 'vehicle_speed_m_s' or pass input_units="
    )


@dataclass(frozen=True)
class TrainOptions:
    """Training settings; the defaults are MATLAB's ``trainlm`` defaults.

    Attributes
    ----------
    max_epochs : maximum number of epochs (``epochs``) [-]
    max_fail : consecutive epochs without a better validation MSE before stopping; ``None``
        takes :data:`DEFAULT_MAX_FAIL` of the method (6 as MATLAB for LM and LBFGS, 50 for
        Adam, whose full-batch validation MSE plateaus for a few epochs early on) [-]
    min_grad : stop when the norm of the gradient of the scaled training MSE falls below [-]
    goal : stop when the scaled training MSE falls to or below [-]
    mu : initial Marquardt damping (``mu``) [-]
    mu_dec, mu_inc : damping decrease / increase factors [-]
    mu_max : stop when the damping exceeds this [-]
    learning_rate : Adam step size (scaled units) [-]
    lbfgs_history : LBFGS memory (``history_size``) [-]
    max_time_s : wall-time limit of one training (``time``) [s]
    """

    max_epochs: int = 1000
    max_fail: int | None = None
    min_grad: float = 1e-7
    goal: float = 0.0
    mu: float = 1e-3
    mu_dec: float = 0.1
    mu_inc: float = 10.0
    mu_max: float = 1e10
    learning_rate: float = 1e-2
    lbfgs_history: int = 10
    max_time_s: float = math.inf

    def __post_init__(self) -> None:
        if self.max_epochs < 1 or (self.max_fail or 1) < 1 or self.lbfgs_history < 1:
            raise ConfigError(
                f"max_epochs ({self.max_epochs}), max_fail ({self.max_fail}) and "
                f"lbfgs_history ({self.lbfgs_history}) must be >= 1"
            )
        if not (0 < self.mu_dec < 1 < self.mu_inc) or not (0 < self.mu < self.mu_max):
            raise ConfigError(
                f"need 0 < mu_dec < 1 < mu_inc and 0 < mu < mu_max, got mu={self.mu}, "
                f"mu_dec={self.mu_dec}, mu_inc={self.mu_inc}, mu_max={self.mu_max}"
            )
        if self.learning_rate <= 0 or self.min_grad < 0 or self.goal < 0 or self.max_time_s <= 0:
            raise ConfigError(
                "learning_rate and max_time_s must be > 0, min_grad and goal >= 0"
            )


@dataclass(frozen=True)
class RegressionStats:
    """Regression of network output on target, as MATLAB's ``plotregression`` (Fig. 3.9).

    Attributes
    ----------
    r : Pearson correlation of target and output [-]
    slope : slope m of the least-squares line ``output = m * target + b`` [-]
    intercept : intercept b of that line [W]
    n : number of points [-]
    """

    r: float
    slope: float
    intercept: float
    n: int

    @classmethod
    def of(cls, target: np.ndarray, output: np.ndarray) -> RegressionStats:
        """Statistics of ``output`` [W] against ``target`` [W]; NaN where undefined."""
        t = np.asarray(target, dtype=np.float64)
        o = np.asarray(output, dtype=np.float64)
        n = int(t.size)
        if n < 2 or np.ptp(t) == 0:
            return cls(math.nan, math.nan, math.nan, n)
        tc, oc = t - t.mean(), o - o.mean()
        stt, soo, sto = float(tc @ tc), float(oc @ oc), float(tc @ oc)
        slope = sto / stt
        r = sto / math.sqrt(stt * soo) if soo > 0 else math.nan
        return cls(float(r), float(slope), float(o.mean() - slope * t.mean()), n)


@dataclass
class CompressorFit:
    """Result of one compressor-network training (thesis §3.8, Fig. 3.9).

    Attributes
    ----------
    network : trained network for numpy inference
    method : ``"lm"``, ``"adam"`` or ``"lbfgs"``
    seed : seed of the split and the initial weights
    split : (train, val, test) fractions [-]
    indices : split name -> row indices into ``X`` / ``y``
    targets_W : measured compressor power of every row [W]
    outputs_W : network output for every row [W]
    mse_W2 : split name (``train``, ``val``, ``test``, ``all``) -> mean square error [W^2]
    regression : split name -> :class:`RegressionStats`
    epochs : number of epochs run [-]
    best_epoch : epoch whose weights were kept (best validation MSE) [-]
    stop_reason : ``"max_fail"``, ``"min_grad"``, ``"mu_max"``, ``"max_epochs"``,
        ``"goal"`` or ``"max_time"``
    history : ``train``/``val``/``test`` -> MSE per epoch, index 0 = initial weights [W^2];
        ``gradient`` -> gradient norm of the scaled training MSE [-]; ``mu`` -> damping
        (LM only, NaN otherwise) [-]
    wall_time_s : training wall time, one thread [s]
    options : the :class:`TrainOptions` used (``max_fail`` resolved)
    flat_parameters : trained parameters in scaled units, layout :data:`PARAMETER_LAYOUT`
    """

    network: CompressorNetwork
    method: str
    seed: int
    split: tuple[float, float, float]
    indices: dict[str, np.ndarray]
    targets_W: np.ndarray
    outputs_W: np.ndarray
    mse_W2: dict[str, float]
    regression: dict[str, RegressionStats]
    epochs: int
    best_epoch: int
    stop_reason: str
    history: dict[str, np.ndarray]
    wall_time_s: float
    options: TrainOptions = field(default_factory=TrainOptions)
    flat_parameters: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the network inputs."""
        return self.network.input_names

    @property
    def input_units(self) -> tuple[str, ...]:
        """Units of the network inputs."""
        return self.network.input_units

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Compressor power for inputs ``X`` (N, n_inputs) [input units] -> (N,) [W]."""
        return self.network.predict(X)

    def regression_points(self, split: str = "all") -> tuple[np.ndarray, np.ndarray]:
        """Target and output of one split, for a Fig. 3.9 regression plot.

        Parameters
        ----------
        split : ``"train"``, ``"val"``, ``"test"`` or ``"all"``

        Returns
        -------
        target, output : measured and predicted compressor power [W]
        """
        if split == "all":
            return self.targets_W.copy(), self.outputs_W.copy()
        if split not in self.indices:
            raise ConfigError(f"split must be one of {[*SPLITS, 'all']}, got {split!r}")
        idx = self.indices[split]
        return self.targets_W[idx], self.outputs_W[idx]

    def regression_points_json(self, max_points: int = REGRESSION_POINTS_MAX
                               ) -> dict[str, dict[str, list[float]]]:
        """The (target, output) points of every split for Fig. 3.9, small and deterministic.

        Each split (``"train"``, ``"val"``, ``"test"``, ``"all"``) keeps at most
        ``max_points`` points by a fixed stride over its stored order (no random draw), and
        each value [W] is rounded to float32 and written with the shortest decimal that
        reads back to it, so that the same fit gives the same bytes.

        Returns
        -------
        ``{split: {"target_W": [...], "output_W": [...]}}`` [W]
        """
        if max_points < 1:
            raise ConfigError(f"max_points must be >= 1, got {max_points}")
        out: dict[str, dict[str, list[float]]] = {}
        for split in (*SPLITS, "all"):
            if split != "all" and split not in self.indices:
                continue
            t, y = self.regression_points(split)
            sl = slice(0, t.size, max(1, -(-t.size // max_points)))
            out[split] = {"target_W": float32_list(t[sl]), "output_W": float32_list(y[sl])}
        return out

    def epochs_to_reach(self, mse_W2: float, split: str = "val") -> int | None:
        """First epoch whose MSE on ``split`` is at or below ``mse_W2`` [W^2], else ``None``."""
        if split not in SPLITS:
            raise ConfigError(f"split must be one of {list(SPLITS)}, got {split!r}")
        hits = np.flatnonzero(self.history[split] <= mse_W2)
        return int(hits[0]) if hits.size else None

    def to_json_dict(self, *, include_history: bool = True,
                     include_points: bool = False) -> dict[str, Any]:
        """JSON-ready metrics of the fit (no weights).

        Parameters
        ----------
        include_history : add the per-epoch MSE curves [W^2]
        include_points : add ``regression_points`` (:meth:`regression_points_json`), the
            data points of Fig. 3.9 [W]

        Returns
        -------
        d : ``schema_version``, method, seed, inputs, output, sizes, ``mse_W2``,
            ``rmse_W``, ``regression``, epochs, stop reason, options, wall time
        """
        d: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "kind": "thermid.compressor_fit",
            "model": f"mlp {self.network.n_inputs}-{self.network.hidden}-1 tanh/linear",
            "reference": "thesis §3.8, §4.7, Figs. 3.8-3.10",
            "method": self.method,
            "seed": int(self.seed),
            "inputs": [
                {"name": n, "unit": u, "min": float(lo), "max": float(hi)}
                for n, u, lo, hi in zip(
                    self.input_names, self.input_units, self.network.x_min,
                    self.network.x_max, strict=True,
                )
            ],
            "output": {
                "name": self.network.output_name,
                "unit": self.network.output_unit,
                "min": float(self.network.y_min[0]),
                "max": float(self.network.y_max[0]),
            },
            "hidden": self.network.hidden,
            "n_parameters": int(self.flat_parameters.size),
            "split": [float(s) for s in self.split],
            "n_points": {**{k: int(v.size) for k, v in self.indices.items()},
                         "all": int(self.targets_W.size)},
            "mse_W2": {k: float(v) for k, v in self.mse_W2.items()},
            "rmse_W": {k: float(math.sqrt(v)) for k, v in self.mse_W2.items()},
            "regression": {k: asdict(v) for k, v in self.regression.items()},
            "epochs": int(self.epochs),
            "best_epoch": int(self.best_epoch),
            "stop_reason": self.stop_reason,
            "options": asdict(self.options),
        }  # no wall time: the same data and seed give the same bytes (it is printed instead)
        if not math.isfinite(d["options"]["max_time_s"]):
            d["options"]["max_time_s"] = None
        if include_history:
            d["history"] = {k: [float(x) for x in v] for k, v in self.history.items()}
        if include_points:
            d["regression_points"] = self.regression_points_json()
        return d

    def save(self, path: str | Path) -> Path:
        """Write the network for the simulator: ``<stem>.npz`` + ``<stem>.json``.

        The ``.npz`` holds the float64 weights and the ``mapminmax`` scaling, the ``.json``
        the input names and units and the fit metrics (without history and wall time, so
        that the same seed and data give the same bytes). Load it with
        :meth:`thermid.sim.compressor_net.CompressorNetwork.load`.

        Parameters
        ----------
        path : ``.npz`` (or ``.json``) path

        Returns
        -------
        npz_path : the ``.npz`` written
        """
        meta = self.to_json_dict(include_history=False)
        meta["training"] = {k: meta.pop(k) for k in [
            "kind", "method", "seed", "split", "n_points", "mse_W2", "rmse_W", "regression",
            "epochs", "best_epoch", "stop_reason", "options", "n_parameters", "model",
            "reference", "schema_version",
        ]}
        return self.network.save(path, metadata=meta)


@dataclass
class CrossValidation:
    """Repeated trainings with other seeds, splits and initial weights (Fig. 3.10).

    Attributes
    ----------
    seeds : seed of each run
    method : training method
    train_mse_W2, val_mse_W2, test_mse_W2 : MSE of each run per split [W^2]
    test_r : test-set regression R of each run [-]
    epochs : epochs of each run [-]
    fits : the :class:`CompressorFit` of each run
    """

    seeds: tuple[int, ...]
    method: str
    train_mse_W2: np.ndarray
    val_mse_W2: np.ndarray
    test_mse_W2: np.ndarray
    test_r: np.ndarray
    epochs: np.ndarray
    fits: list[CompressorFit] = field(repr=False, default_factory=list)

    @property
    def n_runs(self) -> int:
        """Number of trainings."""
        return len(self.seeds)

    def summary(self) -> dict[str, float]:
        """Spread of the test MSE: ``mean``, ``std``, ``min``, ``max`` [W^2], ``cv`` [-]."""
        t = self.test_mse_W2
        mean = float(t.mean())
        return {
            "mean": mean,
            "std": float(t.std(ddof=1)) if t.size > 1 else 0.0,
            "min": float(t.min()),
            "max": float(t.max()),
            "cv": float(t.std(ddof=1) / mean) if t.size > 1 and mean > 0 else 0.0,
        }

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-ready per-run MSEs and their summary (Fig. 3.10)."""
        return {
            "schema_version": SCHEMA_VERSION,
            "kind": "thermid.compressor_cross_validation",
            "reference": "thesis §3.8, Fig. 3.10",
            "method": self.method,
            "seeds": [int(s) for s in self.seeds],
            "train_mse_W2": [float(x) for x in self.train_mse_W2],
            "val_mse_W2": [float(x) for x in self.val_mse_W2],
            "test_mse_W2": [float(x) for x in self.test_mse_W2],
            "test_r": [float(x) for x in self.test_r],
            "epochs": [int(x) for x in self.epochs],
            "test_mse_summary_W2": self.summary(),
        }


# --------------------------------------------------------------------------- torch part


def _torch():
    # torch is imported here on purpose, not at the module top: it is a heavy optional
    # dependency (~1 s to import) that only training needs; numpy inference
    # (thermid.sim.compressor_net) and the rest of thermid never load it
    try:
        import torch
    except ImportError as exc:  # pragma: no cover - torch is a dependency
        raise FitError("training the compressor network needs torch (pip install torch)") from exc
    return torch


@contextmanager
def _training_context(seed: int) -> Iterator[None]:
    """One thread, deterministic algorithms, seeded; restores the previous torch state."""
    torch = _torch()
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(seed)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)


def make_module(n_inputs: int, hidden: int = 10):
    """The ``torch.nn`` MLP ``Linear(n_in, H) -> Tanh -> Linear(H, 1)`` in float64.

    Parameters
    ----------
    n_inputs : number of inputs [-]
    hidden : number of hidden neurons [-]

    Returns
    -------
    module : ``torch.nn.Sequential`` whose parameter names are :data:`PARAMETER_LAYOUT`
    """
    torch = _torch()
    return torch.nn.Sequential(
        torch.nn.Linear(n_inputs, hidden, dtype=torch.float64),
        torch.nn.Tanh(),
        torch.nn.Linear(hidden, 1, dtype=torch.float64),
    )


def _shapes(n_inputs: int, hidden: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    return (
        ("0.weight", (hidden, n_inputs)),
        ("0.bias", (hidden,)),
        ("2.weight", (1, hidden)),
        ("2.bias", (1,)),
    )


def n_parameters(n_inputs: int, hidden: int = 10) -> int:
    """Number of weights and biases, ``H (n_in + 2) + 1`` [-]."""
    return hidden * (n_inputs + 2) + 1


def unflatten(theta, n_inputs: int, hidden: int) -> dict:
    """Flat parameters -> ``{name: view}`` for ``torch.func.functional_call``.

    Uses ``split`` (not slicing) so that differentiating w.r.t. the flat vector costs one
    concatenation in the backward pass instead of one zero-filled (N, P) array per block.

    Parameters
    ----------
    theta : flat parameters (P,), torch tensor or numpy array, layout
        :data:`PARAMETER_LAYOUT` [-]
    n_inputs, hidden : network size [-]

    Returns
    -------
    params : name -> tensor (or array) of the block's shape
    """
    shapes = _shapes(n_inputs, hidden)
    sizes = [math.prod(shape) for _, shape in shapes]
    if isinstance(theta, np.ndarray):
        blocks = np.split(theta, np.cumsum(sizes)[:-1])
    else:
        blocks = theta.split(sizes)
    return {name: b.reshape(shape) for (name, shape), b in zip(shapes, blocks, strict=True)}


def network_output(theta, x_scaled, module):
    """Scaled network output for flat parameters ``theta``.

    Parameters
    ----------
    theta : flat parameters, layout :data:`PARAMETER_LAYOUT`, float64 tensor (P,) [-]
    x_scaled : scaled inputs, tensor (N, n_in) [-]
    module : from :func:`make_module`

    Returns
    -------
    y_scaled : tensor (N,) [-]
    """
    from torch.func import functional_call

    n_in, hidden = module[0].in_features, module[0].out_features
    return functional_call(module, unflatten(theta, n_in, hidden), (x_scaled,))[:, 0]


def residual_jacobian(theta, x_scaled, module):
    """Jacobian of the residuals ``e = output - target`` w.r.t. the flat parameters.

    Per-sample gradients with ``torch.func``: ``vmap(grad(f), in_dims=(None, 0))`` where
    ``f(theta, x_i)`` is the ``functional_call`` of the module on one scaled input row.

    Parameters
    ----------
    theta : flat parameters, float64 tensor (P,), layout :data:`PARAMETER_LAYOUT` [-]
    x_scaled : scaled inputs, tensor (N, n_in) [-]
    module : from :func:`make_module`

    Returns
    -------
    J : tensor (N, P), ``J[i, k] = d e_i / d theta_k`` [-]
    """
    from torch.func import functional_call, grad, vmap

    n_in, hidden = module[0].in_features, module[0].out_features

    def single(th, x):
        return functional_call(module, unflatten(th, n_in, hidden), (x.unsqueeze(0),))[0, 0]

    return vmap(grad(single), in_dims=(None, 0))(theta.detach(), x_scaled)


def initial_parameters(n_inputs: int, hidden: int, seed: int) -> np.ndarray:
    """Initial weights: Nguyen-Widrow for the hidden layer (as MATLAB ``initnw``).

    Hidden rows get random directions of length ``beta = 0.7 H^(1/n_in)`` and biases
    spread over ``beta * linspace(-1, 1, H)``, so the ``tanh`` active regions tile the
    scaled input box [-1, 1]^n_in; output weights and bias are uniform in [-0.5, 0.5].

    Parameters
    ----------
    n_inputs, hidden : network size [-]
    seed : seed of ``numpy.random.default_rng``

    Returns
    -------
    theta0 : flat float64 parameters (P,), layout :data:`PARAMETER_LAYOUT` [-]
    """
    rng = np.random.default_rng([seed, 1])
    beta = 0.7 * hidden ** (1.0 / n_inputs)
    w = rng.uniform(-1.0, 1.0, size=(hidden, n_inputs))
    w *= beta / np.linalg.norm(w, axis=1, keepdims=True)
    b = beta * np.linspace(-1.0, 1.0, hidden) * np.sign(w[:, 0]) if hidden > 1 else np.zeros(1)
    w2 = rng.uniform(-0.5, 0.5, size=hidden)
    b2 = rng.uniform(-0.5, 0.5, size=1)
    return np.concatenate([w.ravel(), b, w2, b2]).astype(np.float64)


def split_indices(
    n: int, split: Sequence[float], seed: int
) -> dict[str, np.ndarray]:
    """Random division into train / validation / test (MATLAB ``dividerand``).

    Parameters
    ----------
    n : number of rows [-]
    split : (train, val, test) fractions summing to 1 [-]
    seed : seed of ``numpy.random.default_rng``

    Returns
    -------
    indices : ``{"train", "val", "test"} -> sorted row indices``
    """
    fr = tuple(float(s) for s in split)
    if len(fr) != 3 or min(fr) <= 0 or abs(sum(fr) - 1.0) > 1e-9:
        raise ConfigError(f"split must be three positive fractions summing to 1, got {split}")
    perm = np.random.default_rng([seed, 0]).permutation(n)
    n_train = int(round(fr[0] * n))
    n_val = int(round(fr[1] * n))
    parts = (perm[:n_train], perm[n_train:n_train + n_val], perm[n_train + n_val:])
    return {name: np.sort(p) for name, p in zip(SPLITS, parts, strict=True)}


@dataclass
class _Problem:
    """Scaled tensors of one training problem."""

    module: Any
    x: dict[str, Any]
    y: dict[str, Any]
    to_W2: float  # scaled MSE -> W^2
    options: TrainOptions

    def mse(self, theta, split: str) -> float:
        e = network_output(theta, self.x[split], self.module) - self.y[split]
        return float(e @ e) / e.shape[0]


class _Recorder:
    """Per-epoch history, early stopping on validation and the best weights."""

    def __init__(self, problem: _Problem, theta0) -> None:
        self.p = problem
        self.hist: dict[str, list[float]] = {s: [] for s in (*SPLITS, "gradient", "mu")}
        self.best_val = math.inf
        self.best_theta = theta0.detach().clone()
        self.best_epoch = 0
        self.fails = 0
        self.t0 = time.perf_counter()

    def record(
        self, epoch: int, theta, gradient: float, mu: float = math.nan,
        train_mse: float | None = None,
    ) -> str | None:
        """Store epoch ``epoch``; return a stop reason (early stopping, goal, time) or None.

        ``train_mse`` is the scaled training MSE at ``theta`` if already known.
        """
        with _torch().no_grad():
            for s in SPLITS:
                known = train_mse if s == "train" and train_mse is not None else None
                mse = self.p.mse(theta, s) if known is None else known
                self.hist[s].append(mse * self.p.to_W2)
        self.hist["gradient"].append(gradient)
        self.hist["mu"].append(mu)
        val = self.hist["val"][-1]
        if val < self.best_val:
            self.best_val, self.best_epoch, self.fails = val, epoch, 0
            self.best_theta = theta.detach().clone()
        elif val > self.best_val:
            self.fails += 1
        if self.fails >= self.p.options.max_fail:
            return "max_fail"
        if self.hist["train"][-1] / self.p.to_W2 <= self.p.options.goal:
            return "goal"
        if time.perf_counter() - self.t0 > self.p.options.max_time_s:
            return "max_time"
        return None


def _gradient_norm(theta, problem: _Problem) -> float:
    """Norm of the gradient of the scaled training MSE; leaves the gradient in ``theta.grad``."""
    torch = _torch()
    e = network_output(theta, problem.x["train"], problem.module) - problem.y["train"]
    (g,) = torch.autograd.grad((e @ e) / e.shape[0], theta)
    theta.grad = g
    return float(torch.linalg.vector_norm(g))


def _train_lm(theta0, problem: _Problem) -> tuple[Any, int, str, _Recorder]:
    """MATLAB ``trainlm``: damped Gauss-Newton with adaptive ``mu`` and early stopping."""
    torch = _torch()
    opt = problem.options
    theta = theta0.detach().clone()
    x, y = problem.x["train"], problem.y["train"]
    n = x.shape[0]
    eye = torch.eye(theta.numel(), dtype=torch.float64)
    mu = opt.mu
    rec = _Recorder(problem, theta)
    epoch, reason = 0, "max_epochs"
    with torch.no_grad():
        e = network_output(theta, x, problem.module) - y
    J = residual_jacobian(theta, x, problem.module)
    jte = J.T @ e
    rec.record(0, theta, float(torch.linalg.vector_norm(2.0 * jte / n)), mu, float(e @ e) / n)
    while True:
        if epoch >= opt.max_epochs:
            reason = "max_epochs"
            break
        gradient = rec.hist["gradient"][-1]
        if gradient < opt.min_grad:
            reason = "min_grad"
            break
        jtj = J.T @ J
        perf = float(e @ e) / n
        accepted = False
        with torch.no_grad():
            while mu <= opt.mu_max:
                chol, info = torch.linalg.cholesky_ex(jtj + mu * eye)
                if int(info) == 0:
                    dp = torch.cholesky_solve(-jte.unsqueeze(1), chol)[:, 0]
                    theta2 = theta + dp
                    e2 = network_output(theta2, x, problem.module) - y
                    perf2 = float(e2 @ e2) / n
                    if perf2 < perf:
                        theta, e = theta2, e2
                        mu = max(mu * opt.mu_dec, 1e-20)
                        accepted = True
                        break
                mu *= opt.mu_inc
        if not accepted:
            reason = "mu_max"
            break
        epoch += 1
        J = residual_jacobian(theta, x, problem.module)
        jte = J.T @ e
        gradient = float(torch.linalg.vector_norm(2.0 * jte / n))
        stop = rec.record(epoch, theta, gradient, mu, float(e @ e) / n)
        if stop is not None:
            reason = stop
            break
    return rec.best_theta, epoch, reason, rec


def _train_torch_optim(
    theta0, problem: _Problem, make_optimizer: Callable[[Any], Any], closure_based: bool
) -> tuple[Any, int, str, _Recorder]:
    """Full-batch training with a ``torch.optim`` optimizer, one step per epoch."""
    opt = problem.options
    theta = theta0.detach().clone().requires_grad_(True)
    optimizer = make_optimizer(theta)
    x, y = problem.x["train"], problem.y["train"]

    def closure():
        optimizer.zero_grad()
        e = network_output(theta, x, problem.module) - y
        loss = (e @ e) / e.shape[0]
        loss.backward()
        return loss

    rec = _Recorder(problem, theta)
    rec.record(0, theta, _gradient_norm(theta, problem))
    epoch, reason = 0, "max_epochs"
    while epoch < opt.max_epochs:
        if rec.hist["gradient"][-1] < opt.min_grad:
            reason = "min_grad"
            break
        if closure_based:
            optimizer.step(closure)
        else:
            optimizer.step()  # theta.grad was left at the current theta by record()
        epoch += 1
        stop = rec.record(epoch, theta, _gradient_norm(theta, problem))
        if stop is not None:
            reason = stop
            break
    return rec.best_theta.detach(), epoch, reason, rec


def _train_adam(theta0, problem: _Problem):
    torch = _torch()
    return _train_torch_optim(
        theta0, problem,
        lambda th: torch.optim.Adam([th], lr=problem.options.learning_rate),
        closure_based=False,
    )


def _train_lbfgs(theta0, problem: _Problem):
    torch = _torch()
    return _train_torch_optim(
        theta0, problem,
        lambda th: torch.optim.LBFGS(
            # max_eval must be set: its default (max_iter * 5 // 4 = 1) leaves the
            # strong-Wolfe line search no evaluations and LBFGS stalls.
            [th], lr=1.0, max_iter=1, max_eval=26, history_size=problem.options.lbfgs_history,
            line_search_fn="strong_wolfe", tolerance_grad=0.0, tolerance_change=0.0,
        ),
        closure_based=True,
    )


TRAINERS: dict[str, Callable[..., tuple[Any, int, str, _Recorder]]] = {
    "lm": _train_lm,
    "adam": _train_adam,
    "lbfgs": _train_lbfgs,
}
"""Training method name -> trainer (Levenberg-Marquardt, Adam, LBFGS)."""


def _check_data(X: np.ndarray, y: np.ndarray, input_names: Sequence[str]) -> tuple:
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2 or y.ndim != 1 or X.shape[0] != y.shape[0]:
        raise FitError(f"need X of shape (N, n_inputs) and y of shape (N,), got {X.shape} and {y.shape}")
    if X.shape[1] != len(input_names):
        raise ConfigError(
            f"X has {X.shape[1]} columns but input_names lists {len(input_names)}: "
            f"{list(input_names)}"
        )
    if tuple(input_names[:2]) != REQUIRED_INPUTS:
        raise ConfigError(
            f"input_names must start with {list(REQUIRED_INPUTS)} (thesis Fig. 3.8), "
            f"got {list(input_names)}"
        )
    if len(set(input_names)) != len(input_names):
        raise ConfigError(f"duplicate input names in {list(input_names)}")
    bad = ~(np.isfinite(X).all(axis=1) & np.isfinite(y))
    if bad.any():
        raise FitError(
            f"{int(bad.sum())} rows with non-finite inputs or power (first row "
            f"{int(np.flatnonzero(bad)[0])}); drop them before fitting"
        )
    if np.ptp(y) == 0:
        raise FitError("compressor power is constant; nothing to fit")
    return X, y


def fit_compressor_network(
    X: np.ndarray,
    y: np.ndarray,
    *,
    input_names: Sequence[str] = REQUIRED_INPUTS,
    input_units: Sequence[str] | None = None,
    method: str = "lm",
    hidden: int = 10,
    seed: int = 0,
    split: tuple[float, float, float] = (0.7, 0.15, 0.15),
    options: TrainOptions | None = None,
) -> CompressorFit:
    """Train the A/C compressor network (thesis §3.8, §4.7, Fig. 3.9).

    Parameters
    ----------
    X : inputs, shape (N, n_inputs); columns ambient air temperature [degC], supply-air
        temperature [degC], then any extra inputs [their unit]
    y : compressor electric power, shape (N,) [W]
    input_names : canonical channel names of the columns of ``X``, starting with
        ``ambient_temp_degC``, ``supply_air_temp_degC`` (e.g. ``blower_pct``,
        ``vehicle_speed_m_s`` as extras)
    input_units : unit of each column; default parsed from the name suffixes
    method : ``"lm"`` (Levenberg-Marquardt as MATLAB ``trainlm``), ``"adam"`` or
        ``"lbfgs"`` (``torch.optim``, full batch); all use the same split and
        initial weights for a given seed
    hidden : number of hidden ``tanh`` neurons (``fitnet(10)``) [-]
    seed : seed of the split (``dividerand``) and the initial weights (``initnw``)
    split : (train, validation, test) fractions [-]
    options : :class:`TrainOptions` (MATLAB ``trainlm`` defaults)

    Returns
    -------
    fit : :class:`CompressorFit` with the weights of the best validation epoch

    Raises
    ------
    ConfigError
        for an unknown method, bad split, sizes or names.
    FitError
        for unusable data (non-finite rows, constant power, too few rows).

    Notes
    -----
    The ``mapminmax`` scaling is taken over all rows, as MATLAB processes the data before
    dividing it. MSEs are reported in W^2 (the training itself works in scaled units).
    Training runs single-threaded with deterministic algorithms in float64, so the same
    data and seed give bit-identical weights.
    """
    if method not in TRAINERS:
        raise ConfigError(f"method must be one of {sorted(TRAINERS)}, got {method!r}")
    if int(hidden) != hidden or hidden < 1:
        raise ConfigError(f"hidden must be a positive integer, got {hidden!r}")
    hidden = int(hidden)
    options = TrainOptions() if options is None else options
    if options.max_fail is None:
        options = replace(options, max_fail=DEFAULT_MAX_FAIL[method])
    input_names = tuple(input_names)
    X, y = _check_data(X, y, input_names)
    units = (
        tuple(unit_from_name(n) for n in input_names) if input_units is None
        else tuple(input_units)
    )
    if len(units) != len(input_names):
        raise ConfigError(f"{len(units)} input_units for {len(input_names)} inputs")
    n, n_in = X.shape
    indices = split_indices(n, split, seed)
    if min(v.size for v in indices.values()) < 1 or indices["train"].size < 2:
        raise FitError(f"{n} rows are too few for the split {split}")

    torch = _torch()
    x_min, x_max = X.min(axis=0), X.max(axis=0)
    y_min, y_max = np.array([y.min()]), np.array([y.max()])
    xn = mapminmax_apply(X, x_min, x_max)
    yn = mapminmax_apply(y[:, None], y_min, y_max)[:, 0]
    gain_y = float(mapminmax_gain(y_min, y_max)[0])

    t0 = time.perf_counter()
    with _training_context(seed):
        module = make_module(n_in, hidden)
        problem = _Problem(
            module=module,
            x={s: torch.from_numpy(xn[idx]) for s, idx in indices.items()},
            y={s: torch.from_numpy(yn[idx]) for s, idx in indices.items()},
            to_W2=1.0 / gain_y**2,
            options=options,
        )
        theta0 = torch.from_numpy(initial_parameters(n_in, hidden, seed))
        theta, epochs, reason, rec = TRAINERS[method](theta0, problem)
        theta_np = theta.detach().numpy().astype(np.float64, copy=True)
    wall = time.perf_counter() - t0

    p = unflatten(theta_np, n_in, hidden)
    network = CompressorNetwork(
        W1=p["0.weight"], b1=p["0.bias"], W2=p["2.weight"], b2=p["2.bias"],
        x_min=x_min, x_max=x_max, y_min=y_min, y_max=y_max,
        input_names=input_names, input_units=units, output_name=OUTPUT_NAME,
        output_unit="W",
    )
    out = network.predict(X)
    mse = {s: float(np.mean((out[idx] - y[idx]) ** 2)) for s, idx in indices.items()}
    mse["all"] = float(np.mean((out - y) ** 2))
    regression = {s: RegressionStats.of(y[idx], out[idx]) for s, idx in indices.items()}
    regression["all"] = RegressionStats.of(y, out)
    return CompressorFit(
        network=network,
        method=method,
        seed=int(seed),
        split=tuple(float(s) for s in split),
        indices=indices,
        targets_W=y.copy(),
        outputs_W=out,
        mse_W2=mse,
        regression=regression,
        epochs=int(epochs),
        best_epoch=int(rec.best_epoch),
        stop_reason=reason,
        history={k: np.asarray(v, dtype=np.float64) for k, v in rec.hist.items()},
        wall_time_s=wall,
        options=options,
        flat_parameters=theta_np,
    )


def cross_validate(
    X: np.ndarray,
    y: np.ndarray,
    n_runs: int = 10,
    seeds: Sequence[int] | None = None,
    *,
    input_names: Sequence[str] = REQUIRED_INPUTS,
    input_units: Sequence[str] | None = None,
    method: str = "lm",
    hidden: int = 10,
    split: tuple[float, float, float] = (0.7, 0.15, 0.15),
    options: TrainOptions | None = None,
) -> CrossValidation:
    """Repeat the training with other splits and initial weights (thesis §3.8, Fig. 3.10).

    Parameters
    ----------
    X, y : as :func:`fit_compressor_network` [input units], [W]
    n_runs : number of trainings [-]
    seeds : one seed per run; default ``range(n_runs)``
    input_names, input_units, method, hidden, split, options : as
        :func:`fit_compressor_network`

    Returns
    -------
    cv : :class:`CrossValidation`; ``cv.summary()`` gives mean, std, min and max of the
        test MSE [W^2]
    """
    seeds = tuple(range(n_runs)) if seeds is None else tuple(int(s) for s in seeds)
    if n_runs < 1 or len(seeds) != n_runs:
        raise ConfigError(f"need n_runs >= 1 seeds, got n_runs={n_runs} and {len(seeds)} seeds")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must differ, got {list(seeds)}")
    fits = [
        fit_compressor_network(
            X, y, input_names=input_names, input_units=input_units, method=method,
            hidden=hidden, seed=s, split=split, options=options,
        )
        for s in seeds
    ]
    return CrossValidation(
        seeds=seeds,
        method=method,
        train_mse_W2=np.array([f.mse_W2["train"] for f in fits]),
        val_mse_W2=np.array([f.mse_W2["val"] for f in fits]),
        test_mse_W2=np.array([f.mse_W2["test"] for f in fits]),
        test_r=np.array([f.regression["test"].r for f in fits]),
        epochs=np.array([f.epochs for f in fits]),
        fits=fits,
    )
