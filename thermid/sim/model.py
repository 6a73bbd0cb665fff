"""The whole-vehicle model: nodes + the effects switched on + parameters, simulated for a
batch of parameter sets at once.

>>> m = VehicleModel()                              # thesis structure, integrated control
>>> res = m.simulate(inputs, dt_s=1.0)              # inputs: DataFrame of input channels
>>> res.frame()                                     # time-indexed table of states + powers

Effects not built in (a user's file) or listed in ``python_effects`` run on the numpy
stepping path; everything else runs in the compiled kernel. Both give the same numbers.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, EffectError, VehicleSpecError
from thermid.sim import kernel as K
from thermid.sim.blower import BlowerCurve, curve_of, default_blower_curve
from thermid.sim.builtin_effects import (
    BUILTIN_BY_NAME,
    CABIN_EFFECTS_DEFAULT,
    DEFAULT_EFFECTS,
    N_KERNEL_EFFECTS,
)
from thermid.sim.effects import NODES, Effect, get_effect
from thermid.sim.layout import (
    ALL_PARAMETERS,
    DERIVED_NAMES,
    IIDX,
    INPUT_NAMES,
    MIDX,
    NODE_STATE,
    OUTPUT_NAMES,
    PIDX,
    SIDX,
    STATE_NAMES,
    SUMMARY_NAMES,
)
from thermid.sim.parameters import ParameterSet
from thermid.sim.solar import sky_temperature_degC
from thermid.vehicles.spec import VehicleSpec, load_vehicle

CONTROL_MODES = ("integrated", "prescribed")

INPUT_DEFAULTS: dict[str, float] = {
    "solar_wall_W": 0.0,
    "solar_glass_W": 0.0,
    "vehicle_speed_m_s": 0.0,
    "occupants": 0.0,
    "vehicle_on": 1.0,
    "test_heater_power_W": 0.0,
    "setpoint_degC": 22.0,
    "traction_battery_power_W": 0.0,
    "lambda_afr": 1.0,
}
"""Defaults of exogenous inputs not given; ``ambient_temp_degC`` is required and
``sky_temp_degC`` defaults to Swinbank's clear sky from it. Prescribed-mode inputs
default to 0."""


NODE_EFFECTS: dict[str, tuple[str, ...]] = {
    "engine_coolant": ("fuel_heat", "coolant_loss", "heater_core_draw"),
    "catalyst": ("catalyst_cooldown",),
    "battery": ("battery_heater", "battery_ambient", "battery_joule"),
}
"""Default powertrain effects of each optional node of :class:`~thermid.vehicles.spec.NodesSpec`."""


def vehicle_effects(spec: VehicleSpec, *, cabin_only: bool = False) -> tuple[str, ...]:
    """Effects a vehicle's model switches on by default (thesis structure, Ch. 3).

    The cabin set :data:`~thermid.sim.builtin_effects.CABIN_EFFECTS_DEFAULT`, without the
    supply air when the vehicle has no supply-air path (``blower.flow: none``), with
    ``ptc_air`` for a PTC air heater or a heat pump (heat = eta_ptc x electric power, the
    COP for a heat pump); then the effects of each node the vehicle has (:data:`NODE_EFFECTS`)
    and ``heater_to_coolant`` for an electric coolant heater.
    """
    kinds = spec.heater_kinds()
    cabin = [e for e in CABIN_EFFECTS_DEFAULT if not (e == "supply_air" and spec.blower.flow == "none")]
    if "ptc_air" in kinds or "heat_pump" in kinds:
        cabin.append("ptc_air")
    if cabin_only:
        return tuple(cabin)
    out = list(cabin)
    nodes = spec.nodes.model_dump()
    for node, effs in NODE_EFFECTS.items():
        if nodes[node]:
            out += effs
            if node == "engine_coolant" and "electric_coolant_heater" in kinds:
                out.append("heater_to_coolant")
    order = {n: i for i, n in enumerate(DEFAULT_EFFECTS)}
    return tuple(sorted(out, key=lambda n: order.get(n, len(order))))


def vehicle_parameters(spec: VehicleSpec, base: ParameterSet = ALL_PARAMETERS) -> ParameterSet:
    """``base`` with the vehicle's values: geometry areas and loads (fixed), and its priors
    (value and bounds).

    Raises
    ------
    VehicleSpecError
        A prior names an unknown parameter or lies outside its bounds (names the file).
    """
    where = spec.folder / "vehicle.yaml" if spec.folder is not None else f"vehicle {spec.name}"
    out = base
    for name, value in spec.parameter_values().items():
        if name not in out:
            close = difflib.get_close_matches(name, list(out), n=3)
            hint = f"did you mean {', '.join(close)}?" if close else "see thermid.sim.layout.PARAM_NAMES"
            raise VehicleSpecError(f"{where}: field parameters.{name}: unknown parameter; fix: "
                                   f"use a model parameter ({hint})")
        prior = spec.parameters.get(name)
        p = out[name]
        changes = {}
        if prior is not None:
            changes = {k: v for k, v in (("min", prior.min), ("max", prior.max), ("vary", prior.vary))
                       if v is not None}
        lo, hi = changes.get("min", p.min), changes.get("max", p.max)
        if not lo <= value <= hi:
            raise VehicleSpecError(f"{where}: field parameters.{name}: value {value} outside "
                                   f"[{lo}, {hi}] {p.unit}; fix: move the value or the bound")
        if value != p.value or changes:
            out = out.replaced(replace(p, value=float(value), **changes))
    return out


def _default_engine_map() -> tuple[np.ndarray, np.ndarray]:
    """Engine efficiency map resampled to a uniform 500 W grid (the kernel looks it up in O(1))."""
    from thermid.sim.powertrain import ENGINE_MAP_EFFICIENCY, ENGINE_MAP_POWER_W

    pw = np.asarray(ENGINE_MAP_POWER_W, float)
    grid = np.arange(0.0, pw[-1] + 1.0, 500.0)
    return grid, np.interp(grid, pw, np.asarray(ENGINE_MAP_EFFICIENCY, float))


@dataclass(frozen=True)
class SimResult:
    """Output of :meth:`VehicleModel.simulate`.

    Attributes
    ----------
    time_s : (T,) sample times [s]
    outputs : (B, T, n_out) states and derived signals, names in ``output_names``
        (empty when ``record=False``)
    output_names : column names (units in the names)
    summary : (B, n_sum) trip summaries (energies in J), names in ``summary_names``
    summary_names : names of the summary columns
    """

    time_s: np.ndarray
    outputs: np.ndarray
    output_names: tuple[str, ...]
    summary: np.ndarray
    summary_names: tuple[str, ...] = SUMMARY_NAMES

    def output(self, name: str) -> np.ndarray:
        """(B, T) array of one output channel."""
        try:
            return self.outputs[:, :, self.output_names.index(name)]
        except ValueError:
            raise ConfigError(f"no output {name!r}; have {self.output_names}") from None

    def frame(self, member: int = 0) -> pd.DataFrame:
        """Time-indexed table of every state and power of one batch member."""
        df = pd.DataFrame(self.outputs[member], columns=list(self.output_names))
        df.insert(0, "time_s", self.time_s)
        return df

    def summary_dict(self, member: int = 0) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.summary_names, self.summary[member], strict=True)}


@dataclass(frozen=True)
class VehicleModel:
    """Nodes + switched-on effects + parameters + controller settings.

    Attributes
    ----------
    effects : names of the effects switched on (registry names)
    parameters : every parameter value (built-ins + those of user effects)
    control : ``"integrated"`` (the §3.4 controller, powertrain and HVAC drive the
        derived signals) or ``"prescribed"`` (supply air, fuel, heater, engine state
        come from the input table, as when replaying a measured test day)
    blower : blower curve used by the automatic climate control [m^3/s per setting]
    python_effects : built-in effects to run on the numpy path (for checks)
    compressor_net : a trained A/C compressor network (:mod:`thermid.sim.compressor_net`,
        §3.8) replacing the physical compressor map; the network reads its inputs
        (ambient, supply air and any extra channel) from the simulated outputs and inputs
    """

    effects: tuple[str, ...] = DEFAULT_EFFECTS
    parameters: ParameterSet = field(default_factory=lambda: ALL_PARAMETERS)
    control: str = "integrated"
    blower: BlowerCurve = field(default_factory=default_blower_curve)
    python_effects: tuple[str, ...] = ()
    compressor_net: object | None = None

    def __post_init__(self) -> None:
        if self.control not in CONTROL_MODES:
            raise ConfigError(f"control must be one of {CONTROL_MODES}, got {self.control!r}")
        effs = [get_effect(n) for n in self.effects]
        if len(set(self.effects)) != len(self.effects):
            raise ConfigError(f"effects listed twice: {self.effects}")
        missing = [p.name for e in effs for p in e.parameters if p.name not in self.parameters]
        if missing:
            extra = [p for e in effs for p in e.parameters if p.name not in self.parameters]
            object.__setattr__(self, "parameters", self.parameters.merged(extra))
        for n in self.python_effects:
            if n not in self.effects:
                raise ConfigError(f"python_effects {n!r} is not switched on")

    @classmethod
    def for_vehicle(cls, vehicle: VehicleSpec | str, *, effects: Sequence[str] | None = None,
                    **kwargs) -> VehicleModel:
        """The model of a vehicle (a spec or a vehicle name, :func:`~thermid.vehicles.spec.load_vehicle`):
        its default effects (:func:`vehicle_effects`) unless ``effects`` is given, its
        parameter values (:func:`vehicle_parameters`) and its blower curve (the default
        curve when its supply flow is measured: the curve then only matters in integrated
        control). ``kwargs`` go to the constructor (``control``, ...)."""
        spec = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
        curve = curve_of(spec)
        if curve is None and kwargs.get("control", "integrated") == "integrated":
            raise ConfigError(f"vehicle {spec.name!r} has no blower curve (blower.flow "
                              f"{spec.blower.flow!r}); integrated control needs one, use "
                              "control='prescribed'")
        kwargs.setdefault("blower", curve if curve is not None else default_blower_curve())
        model = cls(effects=tuple(effects) if effects is not None else vehicle_effects(spec),
                    parameters=vehicle_parameters(spec), **kwargs)
        return model

    # structure ---------------------------------------------------------------------
    def with_effects(self, *names: str, **param_values: float) -> VehicleModel:
        """A copy with more effects switched on (their parameters added at defaults)."""
        new = tuple(self.effects) + tuple(n for n in names if n not in self.effects)
        m = replace(self, effects=new)
        return m.with_parameters(**param_values) if param_values else m

    def without_effects(self, *names: str) -> VehicleModel:
        """A copy with the named effects switched off."""
        unknown = [n for n in names if n not in self.effects]
        if unknown:
            raise EffectError(f"effects {unknown} are not on; on: {self.effects}")
        return replace(
            self,
            effects=tuple(e for e in self.effects if e not in names),
            python_effects=tuple(e for e in self.python_effects if e not in names),
        )

    def with_parameters(self, **values: float) -> VehicleModel:
        """A copy with parameter values replaced."""
        return replace(self, parameters=self.parameters.updated(**values))

    @property
    def effect_objects(self) -> tuple[Effect, ...]:
        return tuple(get_effect(n) for n in self.effects)

    def structure(self) -> dict:
        """JSON-ready model structure: nodes, effects on, control mode."""
        return {
            "nodes": list(NODES),
            "effects": list(self.effects),
            "control": self.control,
            "user_effects": [e.name for e in self.effect_objects if e.kernel_code is None],
        }

    # simulation ----------------------------------------------------------------------
    def _input_matrix(self, inputs: pd.DataFrame | Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        cols = {k: np.asarray(v, dtype=np.float64) for k, v in dict(inputs).items()}
        if "ambient_temp_degC" not in cols:
            raise ConfigError("inputs need 'ambient_temp_degC' [degC]")
        T = cols["ambient_temp_degC"].shape[0]
        U = np.empty((T, len(INPUT_NAMES)))
        given = []
        for name, j in IIDX.items():
            if name in cols:
                v = cols[name]
                if v.shape != (T,):
                    raise ConfigError(f"input {name!r} has shape {v.shape}, expected ({T},)")
                U[:, j] = v
                given.append(j)
            elif name == "sky_temp_degC":
                U[:, j] = sky_temperature_degC(cols["ambient_temp_degC"])
            else:
                U[:, j] = INPUT_DEFAULTS.get(name, 0.0)
        n_nan = np.isnan(U[:, given]).sum(axis=0)  # one pass over the given columns
        if n_nan.any():
            j = given[int(np.flatnonzero(n_nan)[0])]
            name = INPUT_NAMES[j]
            raise ConfigError(
                f"input {name!r} has {int(np.isnan(cols[name]).sum())} NaN values; fill or drop them first"
            )
        return U, cols

    @cached_property
    def _base_parameters(self) -> np.ndarray:
        """Every kernel parameter's value in slot order (read-only; the model is immutable)."""
        base = np.array([self.parameters[n].value for n in ALL_PARAMETERS], dtype=np.float64)
        base.setflags(write=False)
        return base

    def parameter_matrix(self, params: Mapping[str, np.ndarray | float] | None, batch: int | None = None) -> np.ndarray:
        """(B, n_param) kernel parameter matrix from defaults + batched overrides."""
        params = dict(params or {})
        sizes = {np.size(v) for v in params.values() if np.ndim(v) > 0}
        B = batch or (max(sizes) if sizes else 1)
        if any(s not in (1, B) for s in sizes):
            raise ConfigError(f"batched parameters have inconsistent sizes {sorted(sizes)}")
        P = np.tile(self._base_parameters, (B, 1))
        for n, v in params.items():
            if n in PIDX:
                P[:, PIDX[n]] = np.broadcast_to(np.asarray(v, dtype=np.float64), (B,))
            elif n not in self.parameters:
                raise ConfigError(f"unknown parameter {n!r}")
        return P

    def initial_state(self, U: np.ndarray, initial: Mapping[str, float | np.ndarray] | None, B: int) -> np.ndarray:
        t0 = U[0, IIDX["ambient_temp_degC"]]
        S = np.full((B, len(STATE_NAMES)), t0)
        S[:, SIDX["soc_frac"]] = 0.91
        for n, v in dict(initial or {}).items():
            if n not in SIDX:
                raise ConfigError(f"unknown initial state {n!r}; states: {STATE_NAMES}")
            S[:, SIDX[n]] = np.broadcast_to(np.asarray(v, dtype=np.float64), (B,))
        if initial is None or "cabin_sensor_temp_degC" not in initial:
            S[:, SIDX["cabin_sensor_temp_degC"]] = S[:, SIDX["cabin_air_temp_degC"]]
        return S

    def simulate(
        self,
        inputs: pd.DataFrame | Mapping[str, np.ndarray],
        *,
        dt_s: float = 1.0,
        n_sub: int = 1,
        params: Mapping[str, np.ndarray | float] | None = None,
        initial: Mapping[str, float | np.ndarray] | None = None,
        record: bool = True,
        t_warmup_s: float = 900.0,
    ) -> SimResult:
        """Simulate the model over the input table for a batch of parameter sets.

        Parameters
        ----------
        inputs : input channels (see :data:`thermid.sim.layout.INPUT_NAMES`), one row per
            sample of ``dt_s`` [s]; extra columns are passed to numpy-path effects
        dt_s : sample period [s]; inputs are held over a sample
        n_sub : Euler sub-steps per sample (step = dt_s / n_sub)
        params : parameter overrides, each a scalar or a (B,) array for a batch (parameters
            of numpy-path effects included)
        initial : initial states by name (scalars or (B,) arrays); default: ambient,
            SOC 0.91
        record : keep the time series (else only the summaries)
        t_warmup_s : summaries of cabin comfort start after this time [s]
        """
        if dt_s <= 0 or n_sub < 1:
            raise ConfigError("dt_s must be > 0 and n_sub >= 1")
        U, cols = self._input_matrix(inputs)
        sizes = [np.size(v) for v in dict(initial or {}).values() if np.ndim(v) > 0]
        sizes += [np.size(v) for v in dict(params or {}).values() if np.ndim(v) > 0]
        P = self.parameter_matrix(params, batch=max(sizes) if sizes else None)
        B = P.shape[0]
        S = self.initial_state(U, initial, B)
        M = np.zeros((B, len(MIDX)))
        M[:, MIDX["heat_mode"]] = -1.0
        py_heat, F, (fan_grid, flow_off, flow_on, pw, eff) = self._kernel_setup()
        T = U.shape[0]
        integrated = self.control == "integrated"
        NO = len(OUTPUT_NAMES)
        OUT = np.zeros((B, T, NO) if record else (1, 1, NO))
        Y = np.zeros((B, len(SUMMARY_NAMES)))
        if not py_heat:
            K.run_batch(S, M, P, U, F, float(dt_s), int(n_sub), integrated, fan_grid, flow_off,
                        flow_on, pw, eff, record, OUT, Y, float(t_warmup_s))
        else:
            self._run_stepping(py_heat, cols, dict(params or {}), S, M, P, U, F, float(dt_s), int(n_sub),
                               integrated, fan_grid, flow_off, flow_on, pw, eff, record, OUT, Y,
                               float(t_warmup_s))
        if self.compressor_net is not None and record:
            self._apply_compressor_net(OUT, Y, cols, float(dt_s))
        return SimResult(np.arange(T) * float(dt_s), OUT if record else OUT[:0], OUTPUT_NAMES, Y)

    def _kernel_setup(self) -> tuple[list[Effect], np.ndarray, tuple[np.ndarray, ...]]:
        """The numpy-path heat effects, the kernel's effect switches and its tables (the
        blower curve on a uniform fan-setting grid for an O(1) lookup, the engine map)."""
        effs = self.effect_objects
        py = [e for e in effs if e.kernel_code is None or e.name in self.python_effects]
        py_heat = [e for e in py if e.kind == "heat"]
        F = np.zeros(N_KERNEL_EFFECTS, dtype=np.bool_)
        for e in effs:
            if e.kernel_code is not None and e.name not in self.python_effects:
                F[e.kernel_code] = True
        if "sensor_lag" in self.python_effects:
            raise ConfigError("sensor_lag is a measurement effect; it runs in the kernel only")
        return py_heat, F, self._kernel_tables

    @cached_property
    def _kernel_tables(self) -> tuple[np.ndarray, ...]:
        """The kernel's tables, built once per model (it is immutable; read-only arrays)."""
        settings = np.asarray(self.blower.fan_settings, dtype=np.float64)
        fan_grid = np.linspace(settings[0], settings[-1], 8 * int(round(settings[-1] - settings[0])) + 1)
        flow_off = np.interp(fan_grid, settings, self.blower.flows_m3_s["face/engine_off"])
        flow_on = np.interp(fan_grid, settings, self.blower.flows_m3_s["face/engine_on"])
        pw, eff = _default_engine_map()
        tables = (fan_grid, flow_off, flow_on, pw, eff)
        for a in tables:
            a.setflags(write=False)
        return tables

    def simulate_trips(
        self,
        inputs: Sequence[pd.DataFrame | Mapping[str, np.ndarray]],
        *,
        dt_s: float = 1.0,
        n_sub: int = 1,
        params: Mapping[str, np.ndarray | float] | None = None,
        initial: Sequence[Mapping[str, float | np.ndarray] | None] | None = None,
        t_warmup_s: float = 900.0,
    ) -> np.ndarray:
        """Summaries of the same parameter sets on several trips of equal length, in one
        multi-trip kernel call (e.g. the §5.1 P1/P2/P3 grid at every ambient of the §5.3
        Monte Carlo): the work of all trips is shared by the threads.

        Parameters
        ----------
        inputs : one input table per trip (as :meth:`simulate`), all of the same length
        dt_s, n_sub, t_warmup_s : as :meth:`simulate`
        params : parameter overrides, scalars or (B,) arrays: the same B sets on every trip
        initial : initial states per trip (as :meth:`simulate`'s ``initial``), or ``None``

        Returns
        -------
        (n_trips, B, len(SUMMARY_NAMES)) summaries, each equal to :meth:`simulate`'s
        ``summary`` of that trip alone (numpy-path effects: one :meth:`simulate` per trip)
        """
        tables = list(inputs)
        inits = [None] * len(tables) if initial is None else list(initial)
        if not tables:
            raise ConfigError("simulate_trips needs at least one trip")
        if len(inits) != len(tables):
            raise ConfigError(f"simulate_trips: {len(tables)} input tables but {len(inits)} initial states")
        if dt_s <= 0 or n_sub < 1:
            raise ConfigError("dt_s must be > 0 and n_sub >= 1")
        py_heat, F, tables_k = self._kernel_setup()
        if py_heat or self.compressor_net is not None:
            return np.stack([self.simulate(u, dt_s=dt_s, n_sub=n_sub, params=params, initial=i,
                                           record=False, t_warmup_s=t_warmup_s).summary
                             for u, i in zip(tables, inits, strict=True)])
        Us = [self._input_matrix(u)[0] for u in tables]
        lengths = sorted({U.shape[0] for U in Us})
        if len(lengths) != 1:
            raise ConfigError(f"simulate_trips: the trips must have one length, got {lengths} samples")
        sizes = [np.size(v) for v in dict(params or {}).values() if np.ndim(v) > 0]
        sizes += [np.size(v) for i in inits for v in dict(i or {}).values() if np.ndim(v) > 0]
        P = self.parameter_matrix(params, batch=max(sizes) if sizes else None)
        B, n = P.shape[0], len(Us)
        S = np.concatenate([self.initial_state(U, i, B) for U, i in zip(Us, inits, strict=True)])
        M = np.zeros((n * B, len(MIDX)))
        M[:, MIDX["heat_mode"]] = -1.0
        Y = np.zeros((n * B, len(SUMMARY_NAMES)))
        OUT = np.zeros((1, 1, len(OUTPUT_NAMES)))
        K.run_batch(S, M, np.tile(P, (n, 1)), np.stack(Us), F, float(dt_s), int(n_sub),
                    self.control == "integrated", *tables_k, False, OUT, Y, float(t_warmup_s),
                    trip=np.repeat(np.arange(n), B))
        return Y.reshape(n, B, len(SUMMARY_NAMES))

    def _apply_compressor_net(self, OUT: np.ndarray, Y: np.ndarray, cols: Mapping[str, np.ndarray], dt: float) -> None:
        """Replace the compressor map by the trained network where the A/C runs (§3.8).

        The compressor power does not feed back into the thermal states, so it is
        evaluated after the run; the battery power and energy summary are corrected."""
        net = self.compressor_net
        j = OUTPUT_NAMES.index("compressor_power_W")
        jb = OUTPUT_NAMES.index("battery_power_W")
        on = OUT[:, :, j] > 0.0
        feats = []
        for name in net.input_names:  # type: ignore[attr-defined]
            if name in OUTPUT_NAMES:
                feats.append(OUT[:, :, OUTPUT_NAMES.index(name)])
            elif name in cols:
                feats.append(np.broadcast_to(cols[name], on.shape))
            else:
                raise ConfigError(f"compressor network input {name!r} is neither a model output nor an input column")
        X = np.stack(feats, axis=-1)
        p_net = np.where(on, np.clip(net.predict(X.reshape(-1, X.shape[-1])).reshape(on.shape), 0.0, None), 0.0)  # type: ignore[attr-defined]
        OUT[:, :, jb] += p_net - OUT[:, :, j]
        OUT[:, :, j] = p_net
        Y[:, SUMMARY_NAMES.index("compressor_energy_J")] = p_net.sum(axis=1) * dt

    def _run_stepping(self, py_heat: Sequence[Effect], cols, params, S, M, P, U, F, dt, n_sub,
                      integrated, fan_grid, flow_off, flow_on, pw, eff, record, OUT, Y, t_warm) -> None:
        B, NS = S.shape
        D = np.zeros((B, len(DERIVED_NAMES)))
        QX = np.zeros((B, len(NODES)))
        Y[:, SUMMARY_NAMES.index("cabin_min_after_warmup_degC")] = 1e9
        Y[:, SUMMARY_NAMES.index("cabin_max_after_warmup_degC")] = -1e9
        h = dt / n_sub
        pnames = {p.name for e in py_heat for p in e.parameters}
        extra_cols = {k: v for k, v in cols.items() if k not in IIDX}
        for n in pnames:
            if n not in self.parameters:
                raise EffectError(f"parameter {n!r} of a numpy effect has no value in the model")
        pvals: dict[str, np.ndarray] = {}
        for n in pnames:
            if n in PIDX:
                pvals[n] = P[:, PIDX[n]]
            elif n in params:  # a numpy effect's own parameter, possibly batched
                pvals[n] = np.broadcast_to(np.asarray(params[n], dtype=np.float64), (B,)).copy()
            else:
                pvals[n] = np.full(B, self.parameters[n].value)
        X = K.input_terms(U)  # the input-only terms, as the fast path uses them
        u, fill_u, UE, jd = _stepping_inputs(U, extra_cols, B)
        fill_d = fill_u[UE.shape[1]:]
        # views of S: integrate_step writes S in place, so they follow the states
        temps = {node: S[:, idx] for node, idx in NODE_STATE.items()}
        col = {node: i for i, node in enumerate(NODES)}
        for e in py_heat:  # the keys of u are the same at every step: check them once
            e.check_inputs(u)
        for k in range(U.shape[0]):
            for j in range(n_sub):
                K.controller_step(k, h, integrated, S, M, P, U, X, D, fan_grid, flow_off, flow_on, pw, eff)
                if j == 0 and record:
                    OUT[:, k, :NS] = S
                    OUT[:, k, NS:] = D
                # refilled at every sub-step: an effect that writes into its inputs changes
                # nothing the next step sees, as with fresh arrays
                fill_u[:UE.shape[1]] = UE[k][:, None]
                fill_d[...] = D[:, jd].T
                QX[:] = 0.0
                for e in py_heat:
                    for node, q in e.heat_flows(pvals, temps, u).items():
                        QX[:, col[node]] += q if q.shape == (B,) else np.broadcast_to(q, (B,))
                K.integrate_step(k, h, integrated, S, M, P, U, X, D, F, QX, t_warm / n_sub, Y)  # k h vs t_warm, as run_batch
        Y[:, SUMMARY_NAMES.index("final_soc_frac")] = S[:, SIDX["soc_frac"]]
        Y[:, SUMMARY_NAMES.index("final_coolant_degC")] = S[:, SIDX["coolant_temp_degC"]]


def _stepping_inputs(U: np.ndarray, extra: Mapping[str, np.ndarray],
                     B: int) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """The input mapping the numpy effects of the stepping path read, built once.

    Its keys and order are those of a dict of the input channels (:data:`IIDX`), then the
    derived signals (a derived signal replaces an input of its name), then the extra
    columns; every value is a (B,) row of one buffer, so a step fills them all with two
    array assignments instead of allocating one array per channel.

    Returns ``(u, buffer, UE, jd)``: the mapping; the (n, B) buffer whose first
    ``UE.shape[1]`` rows take ``UE[k]`` (the (T, n) table of the input and extra channels
    at each sample) and whose other rows take ``D[:, jd].T`` (the derived signals D (B, ND)).
    """
    src: dict[str, tuple[int, int]] = {name: (0, i) for name, i in IIDX.items()}
    src.update({name: (1, i) for i, name in enumerate(DERIVED_NAMES)})
    src.update({name: (2, i) for i, name in enumerate(extra)})
    columns = list(extra.values())
    table = [n for n, (kind, _) in src.items() if kind != 1]
    derived = [n for n, (kind, _) in src.items() if kind == 1]
    UE = np.empty((U.shape[0], len(table)))
    for c, n in enumerate(table):
        kind, i = src[n]
        UE[:, c] = U[:, i] if kind == 0 else columns[i]
    jd = np.array([src[n][1] for n in derived], dtype=np.int64)
    buffer = np.empty((len(table) + len(derived), B))
    row = {n: r for r, n in enumerate(table + derived)}
    return {n: buffer[row[n]] for n in src}, buffer, UE, jd


def builtin_numpy_equivalent(name: str) -> Effect:
    """The numpy twin of a built-in effect, registered nowhere (for path-agreement checks)."""
    e = BUILTIN_BY_NAME[name]
    return Effect(
        name=f"{name}_numpy", description=e.description, node=e.node, inputs=e.inputs,
        parameters=e.parameters, heat_flow=e.heat_flow, sign=e.sign, form=e.form,
        equation=e.equation, kernel_code=None, origin="check",
    )
