"""What a model must offer the fit engine for one test day, and a tiny reference model.

:class:`Replayable` is the protocol :class:`thermid.ident.greybox.GreyBoxFitter` speaks:
a day's time axis, its measured outputs (NaN = missing) and a batched free-run
``simulate`` (:class:`thermid.ident.replay.DayReplay` implements it for every model
family over a :class:`thermid.ident.days.DayProblem`, the day as data).
:class:`LinearRCProblem` is a 2-node RC network (cabin air and one lumped
wall/interior mass, §3.2 reduced to two nodes) simulated by forward Euler over a batch of
parameter sets; the tests use it and it shows how to write a problem.

Glossary
--------
``C_i`` [J K^-1] air-node heat capacity; ``C_w`` [J K^-1] wall/mass-node heat capacity;
``UA_iw`` [W K^-1] air-to-wall conductance; ``UA_we`` [W K^-1] wall-to-ambient
conductance; ``T_i0``, ``T_w0`` [degC] initial node temperatures (one per day).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.signal import lfilter

from thermid.errors import ConfigError
from thermid.sim.parameters import Parameter, ParameterSet

try:  # the compiled kernel is optional: the numpy path gives the same numbers
    import numba as _numba
except ImportError:  # pragma: no cover - numba is a hard dependency of thermid
    _numba = None


@runtime_checkable
class Replayable(Protocol):
    """One test day as the fit engine replays it.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    output_names : names of the simulated/measured channels, e.g. ``("cabin_air_temp_degC",)``
    time_s : sample times, shape (T,) [s]
    measured : measured outputs, shape (T, n_out) [channel units]; NaN = missing, excluded
        from the residual

    Optional members (looked up with ``getattr``)
    ---------------------------------------------
    initial_guess(name) -> float | None
        A data-based value for a per-day parameter (e.g. an initial state from the first
        measured sample). Used as the starting value of per-day parameters, and by
        :func:`thermid.ident.validate.leave_one_day_out` to set them on a held-out day.
    data_hash : str
        Hash of the lake data behind the day, written to the fit result.
    """

    day_id: str
    output_names: tuple[str, ...]
    time_s: np.ndarray
    measured: np.ndarray

    def simulate(self, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Free-run outputs for a batch of B parameter sets.

        Parameters
        ----------
        params : name -> (B,) float64 values [parameter units]; shared parameters and this
            day's per-day ones under their plain names

        Returns
        -------
        (B, T, n_out) float64 outputs [channel units]
        """
        ...

    def simulate_k_step(self, params: Mapping[str, np.ndarray], k: int) -> np.ndarray | None:
        """k-step-ahead prediction (states reset to the measurement-based estimate every
        ``k`` samples), (B, T, n_out); ``None`` if the model does not support it."""
        ...


# --------------------------------------------------------------------------- RC kernel
def _rc_euler_numpy(t_e, q, dt, c_i, c_w, ua_iw, ua_we, t_i0, t_w0, reset_ti, reset_every):
    b = c_i.shape[0]
    n = t_e.shape[0]
    out = np.empty((b, n, 2))
    ti = t_i0.copy()
    tw = t_w0.copy()
    for k in range(n):
        if reset_every > 0 and k % reset_every == 0 and np.isfinite(reset_ti[k]):
            ti[:] = reset_ti[k]
        out[:, k, 0] = ti
        out[:, k, 1] = tw
        if k + 1 < n:
            q_iw = ua_iw * (ti - tw)
            dti = dt[k] / c_i * (q[k] - q_iw)
            dtw = dt[k] / c_w * (q_iw - ua_we * (tw - t_e[k]))
            ti = ti + dti
            tw = tw + dtw
    return out


if _numba is not None:

    @_numba.njit(cache=True)
    def _rc_euler_compiled(t_e, q, dt, c_i, c_w, ua_iw, ua_we, t_i0, t_w0, reset_ti, reset_every):
        b = c_i.shape[0]
        n = t_e.shape[0]
        out = np.empty((b, n, 2))
        for j in range(b):
            ti = t_i0[j]
            tw = t_w0[j]
            for k in range(n):
                if reset_every > 0 and k % reset_every == 0 and np.isfinite(reset_ti[k]):
                    ti = reset_ti[k]
                out[j, k, 0] = ti
                out[j, k, 1] = tw
                if k + 1 < n:
                    q_iw = ua_iw[j] * (ti - tw)
                    dti = dt[k] / c_i[j] * (q[k] - q_iw)
                    dtw = dt[k] / c_w[j] * (q_iw - ua_we[j] * (tw - t_e[k]))
                    ti += dti
                    tw += dtw
        return out

else:  # pragma: no cover
    _rc_euler_compiled = _rc_euler_numpy

_RC_OUTPUTS = {"cabin_air_temp_degC": 0, "wall_temp_degC": 1}
RC_PARAMETER_NAMES = ("C_i", "C_w", "UA_iw", "UA_we", "T_i0", "T_w0")


def linear_rc_parameters(
    C_i: float = 5.0e4,
    C_w: float = 5.0e5,
    UA_iw: float = 100.0,
    UA_we: float = 30.0,
    T_i0: float = 20.0,
    T_w0: float = 20.0,
) -> ParameterSet:
    """Default :class:`ParameterSet` of :class:`LinearRCProblem` (initial states per day).

    Parameters
    ----------
    C_i : air-node heat capacity [J K^-1]
    C_w : wall/mass-node heat capacity [J K^-1]
    UA_iw : air-to-wall conductance [W K^-1]
    UA_we : wall-to-ambient conductance [W K^-1]
    T_i0 : initial air temperature [degC]
    T_w0 : initial wall temperature [degC]
    """
    return ParameterSet.of(
        [
            Parameter("C_i", C_i, "J/K", 1.0e2, 1.0e8, description="air-node heat capacity"),
            Parameter("C_w", C_w, "J/K", 1.0e3, 1.0e9, description="wall-node heat capacity"),
            Parameter("UA_iw", UA_iw, "W/K", 1e-3, 1.0e4, description="air-wall conductance"),
            Parameter("UA_we", UA_we, "W/K", 1e-3, 1.0e4, description="wall-ambient conductance"),
            Parameter("T_i0", T_i0, "degC", -60.0, 90.0, per_day=True,
                      description="initial air temperature"),
            Parameter("T_w0", T_w0, "degC", -60.0, 90.0, per_day=True,
                      description="initial wall temperature"),
        ]
    )


class LinearRCProblem:
    """2-node RC network (air, wall) for one day, forward Euler over a parameter batch.

    ``C_i dT_i/dt = Q_heater - UA_iw (T_i - T_w)``,
    ``C_w dT_w/dt = UA_iw (T_i - T_w) - UA_we (T_w - T_e)``.

    Parameters
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    time_s : sample times, increasing, shape (T,) [s]
    ambient_temp_degC : ambient temperature T_e, shape (T,) [degC]
    heater_power_W : heat into the air node, shape (T,) [W]
    measured : measured outputs, shape (T, n_out) or (T,) [degC]; NaN = missing
    output_names : which node temperatures are outputs, from ``"cabin_air_temp_degC"``
        and ``"wall_temp_degC"``
    compiled : use the numba kernel (``True``) or the numpy one (``False``); same numbers
    """

    def __init__(
        self,
        day_id: str,
        time_s: np.ndarray,
        ambient_temp_degC: np.ndarray,
        heater_power_W: np.ndarray,
        measured: np.ndarray,
        *,
        output_names: Sequence[str] = ("cabin_air_temp_degC",),
        compiled: bool = True,
    ) -> None:
        self.day_id = day_id
        self.time_s = np.ascontiguousarray(time_s, dtype=np.float64)
        self.ambient_temp_degC = np.ascontiguousarray(ambient_temp_degC, dtype=np.float64)
        self.heater_power_W = np.ascontiguousarray(heater_power_W, dtype=np.float64)
        m = np.asarray(measured, dtype=np.float64)
        self.measured = m.reshape(-1, 1) if m.ndim == 1 else m
        self.output_names = tuple(output_names)
        self.compiled = compiled
        unknown = [o for o in self.output_names if o not in _RC_OUTPUTS]
        if unknown:
            raise ConfigError(f"LinearRCProblem outputs {unknown} unknown; allowed {list(_RC_OUTPUTS)}")
        n = self.time_s.size
        if self.ambient_temp_degC.shape != (n,) or self.heater_power_W.shape != (n,):
            raise ConfigError("LinearRCProblem inputs must all have the shape of time_s")
        if self.measured.shape != (n, len(self.output_names)):
            raise ConfigError(
                f"LinearRCProblem measured has shape {self.measured.shape}, expected "
                f"({n}, {len(self.output_names)})"
            )
        if n < 2 or np.any(np.diff(self.time_s) <= 0):
            raise ConfigError("LinearRCProblem time_s must hold >= 2 strictly increasing values")
        self._dt = np.diff(self.time_s)
        self._cols = [_RC_OUTPUTS[o] for o in self.output_names]
        if "cabin_air_temp_degC" in self.output_names:
            self._reset = np.ascontiguousarray(
                self.measured[:, self.output_names.index("cabin_air_temp_degC")]
            )
        else:
            self._reset = np.full(n, np.nan)

    def _run(self, params: Mapping[str, np.ndarray], reset_every: int) -> np.ndarray:
        missing = [k for k in RC_PARAMETER_NAMES if k not in params]
        if missing:
            raise ConfigError(f"LinearRCProblem.simulate needs parameters {missing}")
        arrs = [np.ascontiguousarray(np.atleast_1d(params[k]), dtype=np.float64)
                for k in RC_PARAMETER_NAMES]
        b = max(a.size for a in arrs)
        arrs = [np.broadcast_to(a, (b,)).copy() if a.size != b else a for a in arrs]
        kernel = _rc_euler_compiled if self.compiled else _rc_euler_numpy
        out = kernel(self.ambient_temp_degC, self.heater_power_W, self._dt, *arrs,
                     self._reset, reset_every)
        return out[:, :, self._cols]

    def simulate(self, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Free-run node temperatures (B, T, n_out) [degC] for params name -> (B,)."""
        return self._run(params, 0)

    def simulate_k_step(self, params: Mapping[str, np.ndarray], k: int) -> np.ndarray | None:
        """k-step-ahead prediction [degC]: T_i reset to its measurement every ``k`` samples
        (T_w, unmeasured, keeps its simulated value)."""
        if k < 1:
            raise ConfigError(f"k must be >= 1, got {k}")
        return self._run(params, int(k))

    def initial_guess(self, name: str) -> float | None:
        """First measured air temperature for ``T_i0`` and ``T_w0`` [degC] (wall measured if
        it is an output), ``None`` for other names."""
        col = {"T_i0": "cabin_air_temp_degC", "T_w0": "wall_temp_degC"}.get(name)
        if col is None:
            return None
        if col not in self.output_names:
            col = "cabin_air_temp_degC"
            if col not in self.output_names:
                return None
        y = self.measured[:, self.output_names.index(col)]
        ok = np.flatnonzero(np.isfinite(y))
        return None if ok.size == 0 else float(y[ok[0]])


def ar1_noise(n: int, std: float, rho: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise e_k = rho e_{k-1} + w_k with marginal std ``std`` [unit].

    Parameters
    ----------
    n : number of samples [-]
    std : marginal standard deviation [unit of the noise]
    rho : lag-1 autocorrelation, |rho| < 1 [-]
    rng : seeded generator
    """
    w = rng.normal(0.0, std * np.sqrt(1.0 - rho * rho), n)
    e = np.empty(n)
    e[0] = rng.normal(0.0, std)
    e[1:] = lfilter([1.0], [1.0, -rho], w[1:], zi=[rho * e[0]])[0]
    return e


