"""A/C compressor neural network for the simulator: numpy inference, no torch.

The Volt Gen II electric A/C compressor is modelled data-driven (thesis §3.8, Fig. 3.8):
a feed-forward network with one hidden layer of ``tanh`` neurons (MATLAB ``fitnet(10)``)
maps the ambient air temperature and the supply-air temperature (plus optional extra
inputs such as blower flow or vehicle speed) to the compressor electric power.
Inputs and output are scaled to [-1, 1] as MATLAB's ``mapminmax`` does:

.. math::

    x_n = (x - x_{min}) \\frac{2}{x_{max} - x_{min}} - 1, \\qquad
    \\hat P = \\left(W_2 \\tanh(W_1 x_n + b_1) + b_2 + 1\\right)
              \\frac{P_{max} - P_{min}}{2} + P_{min}

Networks are trained in :mod:`thermid.ident.compressor_nn` and written by
``CompressorFit.save(path)`` as two files with deterministic bytes:

``<stem>.npz``
    float64 arrays ``W1`` (H x n_in), ``b1`` (H), ``W2`` (1 x H), ``b2`` (1),
    ``x_min``, ``x_max`` (n_in), ``y_min``, ``y_max`` (1).
``<stem>.json``
    metadata: ``schema_version``, input names and units, output name and unit,
    hidden size, activation, training summary and the sha256 of the ``.npz``.

This module only needs numpy, so the simulator can evaluate the network on a whole
batch of time steps quickly.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermid.errors import ConfigError

SCHEMA_VERSION = 1
"""Version of the ``.npz`` + ``.json`` network format."""

ARRAY_NAMES = ("W1", "b1", "W2", "b2", "x_min", "x_max", "y_min", "y_max")
"""Arrays stored in the ``.npz`` file, in this order."""

REQUIRED_INPUTS = ("ambient_temp_degC", "supply_air_temp_degC")
"""The first two network inputs, in this order (thesis §3.8, Fig. 3.8)."""

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def mapminmax_gain(x_min: np.ndarray, x_max: np.ndarray) -> np.ndarray:
    """Gain of MATLAB's ``mapminmax`` to [-1, 1].

    Parameters
    ----------
    x_min, x_max : per-row minimum and maximum of the data [unit of the row]

    Returns
    -------
    gain : ``2 / (x_max - x_min)``; 1 where a row is constant (as MATLAB does)
        [1 / unit of the row]
    """
    x_min = np.asarray(x_min, dtype=np.float64)
    x_max = np.asarray(x_max, dtype=np.float64)
    span = x_max - x_min
    safe = np.where(span > 0, span, 2.0)
    return np.where(span > 0, 2.0 / safe, 1.0)


def mapminmax_apply(x: np.ndarray, x_min: np.ndarray, x_max: np.ndarray) -> np.ndarray:
    """Scale ``x`` (last axis = rows of the scaling) to [-1, 1] like MATLAB's ``mapminmax``.

    Parameters
    ----------
    x : data, last axis matching ``x_min`` [unit of each row]
    x_min, x_max : scaling minimum and maximum [unit of each row]

    Returns
    -------
    x_n : scaled data [-]
    """
    return (np.asarray(x, dtype=np.float64) - x_min) * mapminmax_gain(x_min, x_max) - 1.0


def mapminmax_reverse(x_n: np.ndarray, x_min: np.ndarray, x_max: np.ndarray) -> np.ndarray:
    """Inverse of :func:`mapminmax_apply`.

    Parameters
    ----------
    x_n : scaled data [-]
    x_min, x_max : scaling minimum and maximum [unit of each row]

    Returns
    -------
    x : data in the original unit [unit of each row]
    """
    return (np.asarray(x_n, dtype=np.float64) + 1.0) / mapminmax_gain(x_min, x_max) + x_min


def write_npz_deterministic(path: str | Path, arrays: Mapping[str, np.ndarray]) -> bytes:
    """Write an uncompressed ``.npz`` whose bytes depend only on the arrays.

    ``numpy.savez`` stamps the zip members with the current time; this writer fixes the
    time stamp (1980-01-01) and the member order so the same network gives the same bytes.

    Parameters
    ----------
    path : output file
    arrays : name -> array (written as float64 unless already another numeric dtype)

    Returns
    -------
    data : the bytes written
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    data = buf.getvalue()
    Path(path).write_bytes(data)
    return data


def _paths(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    if p.suffix == ".json":
        return p.with_suffix(".npz"), p
    if p.suffix == ".npz":
        return p, p.with_suffix(".json")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


@dataclass(frozen=True)
class CompressorNetwork:
    """Trained compressor network, evaluated in numpy (thesis §3.8, Fig. 3.8).

    Attributes
    ----------
    W1 : hidden-layer weights, shape (H, n_in) [-]
    b1 : hidden-layer biases, shape (H,) [-]
    W2 : output-layer weights, shape (1, H) [-]
    b2 : output-layer bias, shape (1,) [-]
    x_min, x_max : input scaling, shape (n_in,) [unit of each input]
    y_min, y_max : output scaling, shape (1,) [W]
    input_names : canonical channel names of the inputs; the first two are
        ``ambient_temp_degC`` and ``supply_air_temp_degC``
    input_units : unit of each input (``"degC"``, ``"m/s"``, ...)
    output_name : ``"compressor_power_W"``
    output_unit : ``"W"``
    metadata : the rest of the JSON sidecar (training summary), read-only by convention
    """

    W1: np.ndarray
    b1: np.ndarray
    W2: np.ndarray
    b2: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray
    input_names: tuple[str, ...] = REQUIRED_INPUTS
    input_units: tuple[str, ...] = ("degC", "degC")
    output_name: str = "compressor_power_W"
    output_unit: str = "W"
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ARRAY_NAMES:
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        h, n_in = self.W1.shape if self.W1.ndim == 2 else (-1, -1)
        expected = {
            "W1": (h, n_in), "b1": (h,), "W2": (1, h), "b2": (1,),
            "x_min": (n_in,), "x_max": (n_in,), "y_min": (1,), "y_max": (1,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape or h < 1:
                raise ConfigError(
                    f"compressor network array {name} has shape {getattr(self, name).shape}, "
                    f"expected {shape} for W1 of shape (hidden, n_inputs)"
                )
        if len(self.input_names) != n_in or len(self.input_units) != n_in:
            raise ConfigError(
                f"compressor network has {n_in} inputs but {len(self.input_names)} names "
                f"and {len(self.input_units)} units"
            )
        if tuple(self.input_names[:2]) != REQUIRED_INPUTS:
            raise ConfigError(
                f"compressor network inputs must start with {list(REQUIRED_INPUTS)}, "
                f"got {list(self.input_names)}"
            )

    @property
    def hidden(self) -> int:
        """Number of hidden ``tanh`` neurons."""
        return int(self.W1.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of inputs (2 + extras)."""
        return int(self.W1.shape[1])

    @property
    def extra_input_names(self) -> tuple[str, ...]:
        """Names of the inputs after ambient and supply-air temperature."""
        return tuple(self.input_names[2:])

    def predict(self, X: np.ndarray, *, nan_policy: str = "raise") -> np.ndarray:
        """Compressor electric power for a table of inputs.

        Parameters
        ----------
        X : inputs, shape (..., n_inputs), columns in the order of ``input_names``
            [unit of each input, see ``input_units``]
        nan_policy : ``"raise"`` (default) raises on non-finite inputs;
            ``"propagate"`` returns NaN for those rows

        Returns
        -------
        power : compressor electric power, shape ``X.shape[:-1]`` [W]

        Raises
        ------
        ConfigError
            if the last axis does not match the number of inputs, ``nan_policy`` is
            unknown or an input is not finite under ``nan_policy="raise"``.
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 0 or X.shape[-1] != self.n_inputs:
            raise ConfigError(
                f"compressor network expects {self.n_inputs} input columns "
                f"{list(self.input_names)}, got shape {X.shape}"
            )
        if nan_policy not in ("raise", "propagate"):
            raise ConfigError(f"nan_policy must be 'raise' or 'propagate', got {nan_policy!r}")
        if nan_policy == "raise" and not np.all(np.isfinite(X)):
            finite = np.isfinite(X).reshape(-1, self.n_inputs).all(axis=0)
            bad = [n for n, ok in zip(self.input_names, finite, strict=True) if not ok]
            raise ConfigError(
                f"non-finite compressor network input in {bad}; clean the data or pass "
                "nan_policy='propagate'"
            )
        xn = mapminmax_apply(X, self.x_min, self.x_max)
        hidden = np.tanh(xn @ self.W1.T + self.b1)
        yn = hidden @ self.W2[0] + self.b2[0]
        return mapminmax_reverse(yn, self.y_min[0], self.y_max[0])

    def power_W(
        self,
        ambient_temp_degC: np.ndarray | float,
        supply_air_temp_degC: np.ndarray | float,
        *extra: np.ndarray | float,
        nan_policy: str = "raise",
    ) -> np.ndarray:
        """Compressor electric power from ambient and supply-air temperature (§3.8).

        Parameters
        ----------
        ambient_temp_degC : ambient air temperature [degC]
        supply_air_temp_degC : temperature of the air entering the cabin [degC]
        *extra : the extra inputs in the order of ``extra_input_names``
            [unit of each, see ``input_units``]
        nan_policy : ``"raise"`` or ``"propagate"``, see :meth:`predict`

        Returns
        -------
        power : compressor electric power, broadcast shape of the inputs [W]

        Notes
        -----
        Like the MATLAB network it reproduces, the model is only trusted inside the
        training range ``x_min .. x_max`` (outside it the ``tanh`` units saturate and the
        power tends to a constant). Negative power is not clipped.
        """
        if len(extra) != self.n_inputs - 2:
            raise ConfigError(
                f"compressor network needs extra inputs {list(self.extra_input_names)} "
                f"({len(self.extra_input_names)}), got {len(extra)}"
            )
        cols = np.broadcast_arrays(
            np.asarray(ambient_temp_degC, dtype=np.float64),
            np.asarray(supply_air_temp_degC, dtype=np.float64),
            *(np.asarray(e, dtype=np.float64) for e in extra),
        )
        return self.predict(np.stack(cols, axis=-1), nan_policy=nan_policy)

    def arrays(self) -> dict[str, np.ndarray]:
        """The float64 arrays of the ``.npz`` file, in :data:`ARRAY_NAMES` order."""
        return {name: getattr(self, name) for name in ARRAY_NAMES}

    def save(self, path: str | Path, metadata: Mapping[str, Any] | None = None) -> Path:
        """Write ``<stem>.npz`` (weights, scaling) and ``<stem>.json`` (metadata).

        Parameters
        ----------
        path : ``.npz`` or ``.json`` path (the other file sits next to it)
        metadata : extra JSON-ready entries (training summary); defaults to ``self.metadata``

        Returns
        -------
        npz_path : path of the ``.npz`` written
        """
        npz_path, json_path = _paths(path)
        npz_path.parent.mkdir(parents=True, exist_ok=True)
        data = write_npz_deterministic(npz_path, self.arrays())
        meta = dict(self.metadata if metadata is None else metadata)
        meta.update(
            {
                "schema_version": SCHEMA_VERSION,
                "kind": "thermid.compressor_network",
                "inputs": [
                    {"name": n, "unit": u}
                    for n, u in zip(self.input_names, self.input_units, strict=True)
                ],
                "output": {"name": self.output_name, "unit": self.output_unit},
                "hidden": self.hidden,
                "activation": "tanh",
                "output_activation": "linear",
                "scaling": "mapminmax [-1, 1]",
                "npz_file": npz_path.name,
                "npz_sha256": hashlib.sha256(data).hexdigest(),
            }
        )
        json_path.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        return npz_path

    @classmethod
    def load(cls, path: str | Path) -> CompressorNetwork:
        """Load a network written by ``CompressorFit.save`` or :meth:`save`.

        Parameters
        ----------
        path : the ``.npz`` or the ``.json`` file (the other one must sit next to it)

        Returns
        -------
        network : :class:`CompressorNetwork`

        Raises
        ------
        FileNotFoundError
            if either file is missing.
        ConfigError
            if the schema version, the checksum or an array does not match.
        """
        npz_path, json_path = _paths(path)
        for p in (npz_path, json_path):
            if not p.is_file():
                raise FileNotFoundError(
                    f"compressor network file {p} missing (need both {npz_path.name} and "
                    f"{json_path.name})"
                )
        meta = json.loads(json_path.read_text(encoding="utf-8"))
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise ConfigError(
                f"{json_path}: schema_version {meta.get('schema_version')!r}, "
                f"this thermid reads {SCHEMA_VERSION}"
            )
        data = npz_path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        if meta.get("npz_sha256") not in (None, digest):
            raise ConfigError(
                f"{npz_path}: sha256 {digest} does not match {json_path.name} "
                f"({meta['npz_sha256']}); the files belong to different networks"
            )
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            missing = [n for n in ARRAY_NAMES if n not in npz.files]
            if missing:
                raise ConfigError(f"{npz_path}: missing arrays {missing}")
            arrays = {n: np.array(npz[n], dtype=np.float64) for n in ARRAY_NAMES}
        inputs: Sequence[Mapping[str, str]] = meta.get("inputs", [])
        output = meta.get("output", {})
        return cls(
            **arrays,
            input_names=tuple(str(i["name"]) for i in inputs),
            input_units=tuple(str(i["unit"]) for i in inputs),
            output_name=str(output.get("name", "compressor_power_W")),
            output_unit=str(output.get("unit", "W")),
            metadata=meta,
        )
