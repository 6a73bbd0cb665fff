"""One replay of a :class:`~thermid.ident.days.DayProblem` through the simulator, for
every model family.

:class:`DayReplay` implements the :class:`~thermid.ident.problem.Replayable` protocol of
:class:`~thermid.ident.greybox.GreyBoxFitter` on :class:`thermid.sim.model.VehicleModel`
with ``control="prescribed"``: the day's inputs drive the node equations (cabin
Eq. (3.1)-(3.10), coolant Eq. (3.13), catalyst Eq. (3.21)) and one call simulates a whole
batch of parameter sets. The day is data (:class:`~thermid.ident.days.DayProblem`); the
structure is the replay's: the effects switched on (or a ready model), which model output
each measured channel is compared with, the initial-state rules, an output sensor lag and
the k-step rule. The cabin, coolant and catalyst fitters build it from their own
structure; the diagnosis builds the same replay from a fit result
(:func:`thermid.ident.diagnose.lakefit.fit_days`), so a rebuilt prediction equals the
fitted one.

Initial states (in this order, a state set by an earlier rule is kept)
----------------------------------------------------------------------
1. a per-day initial-state parameter passed to :meth:`DayReplay.simulate`
   (``initial_parameters``: name -> state, e.g. ``T_m0`` -> ``interior_mass_temp_degC``);
2. with ``start_from_measurement``: every ``reset_states`` state of the structure the
   replay was built with at the first finite sample of its measured channel (a model
   changed later by :meth:`DayReplay.with_model` keeps these starts, so a candidate sensor
   lag starts the sensor with the air instead of moving the day's start);
3. the ``soaked_states`` and the cabin sensor (it sits in the air) at the initial
   cabin-air temperature (a car soaked before the test);
4. the other initial-parameter states at :meth:`DayReplay.initial_guess` (``"first"``:
   the first measurement of the state's channel, else the first cabin reading for the
   cabin states, else the first ambient sample; ``"before_engine"``: the median of the
   first (up to 5) measured samples before the engine first runs -- it heats the
   catalyst within seconds);
5. the fixed ``initial`` states; every other state at the first ambient sample (the
   simulator's default).

Output sensor lag
-----------------
With ``sensor_tau_s`` > 0 the free-run output passes through the first-order lag of
:func:`thermid.ident.sensor_lag.sensor_lag` before it is compared with the reading (the
catalyst thermocouple). The k-step prediction is not lagged: every ``k`` samples the
reset states are put at the reading itself.

k-step-ahead prediction
-----------------------
:meth:`DayReplay.simulate_k_step` simulates in chunks of ``k`` samples; at the start of
each chunk the ``reset_states`` are set to the measurement of that sample (kept where the
measurement is missing). The unmeasured states (``T_m``, ``T_w``, ...) either carry on
from the previous chunk (``k_step="carried"``, the cabin fit's rule) or are taken from
the free run at that sample (``k_step="free_run"``, the diagnosis's rule: every window
starts from the same trajectory the free-run residual comes from). The controller memory
(catalyst heat-up clock) is not carried across chunks.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Iterator, Mapping, Sequence
from functools import cached_property

import numba
import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.ident.days import DayProblem
from thermid.ident.powertrain_inputs import HEATER_ON_W
from thermid.ident.sensor_lag import sensor_lag
from thermid.ident.sim_problem import (
    CABIN_OUTPUT,
    INITIAL_STATE_PARAMETERS,
    initial_state_parameter,
)
from thermid.sim.builtin_effects import CABIN_EFFECTS_DEFAULT
from thermid.sim.effects import get_effect
from thermid.sim.layout import IIDX, OUTPUT_NAMES, PIDX, STATE_NAMES
from thermid.sim.model import SimResult, VehicleModel
from thermid.sim.parameters import ParameterSet

CABIN_STATES: tuple[str, ...] = ("interior_mass_temp_degC", "walls_temp_degC",
                                 "cabin_air_temp_degC", "cabin_sensor_temp_degC")
"""States whose data-based first guess is the first cabin reading (a soaked car)."""
GUESS_RULES: tuple[str, ...] = ("first", "before_engine")
"""Rules of :meth:`DayReplay.initial_guess` (module docstring)."""
K_STEP_RULES: tuple[str, ...] = ("carried", "free_run")
"""Where the unmeasured states of a k-step window start (module docstring)."""


@contextlib.contextmanager
def _one_numba_thread() -> Iterator[None]:
    """The numpy stepping path calls two parallel kernels per step; with one thread the
    per-call overhead is ~20x smaller."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(old)


def effect_inputs(inputs: Mapping[str, np.ndarray], channels: pd.DataFrame | None
                  ) -> dict[str, np.ndarray]:
    """The model inputs plus every other numeric logged channel of the day, for plug-in
    effects that read any logged channel (e.g. ``coolant_temp_degC``, ``vent_mode``).

    Channels that are model inputs (:data:`thermid.sim.layout.INPUT_NAMES`) come from
    ``inputs`` only, so the kernel sees exactly the fitted inputs; the others keep their
    NaN spans (a day or a span without the channel), which an effect must read as no
    heat (the diagnosis's effect files do).

    Parameters
    ----------
    inputs : the model inputs, name -> (T,) [channel units]
    channels : every logged channel on the same rows (``None``: the inputs only)
    """
    out = dict(inputs)
    if channels is None:
        return out
    for c in channels.columns:
        if c in out or c in IIDX or c in ("time_s", "time_utc"):
            continue
        if pd.api.types.is_numeric_dtype(channels[c]) or pd.api.types.is_bool_dtype(channels[c]):
            out[c] = np.ascontiguousarray(pd.to_numeric(channels[c], errors="coerce").to_numpy(float))
    return out


class DayReplay:
    """A :class:`~thermid.ident.days.DayProblem` replayed through a prescribed-mode
    :class:`VehicleModel` (the :class:`~thermid.ident.problem.Replayable` protocol).

    Parameters
    ----------
    problem : the day (data)
    effects : effects switched on (registry names); ignored when ``model`` is given.
        Default the cabin set :data:`thermid.sim.builtin_effects.CABIN_EFFECTS_DEFAULT`
    model : a ready prescribed-mode model (e.g. one with a candidate effect switched on)
    model_outputs : measured channel -> simulator output (names of
        :data:`thermid.sim.layout.OUTPUT_NAMES`); default the same name, except
        ``cabin_air_temp_degC`` -> ``cabin_sensor_temp_degC`` when ``sensor_lag`` is on
    base_parameters : values of parameters not passed to :meth:`simulate` [their units]
    initial_parameters : per-day parameter name -> state it initialises [degC]; default
        :data:`~thermid.ident.sim_problem.INITIAL_STATE_PARAMETERS`
    reset_states : state -> measured channel that resets it every ``k`` samples (and, with
        ``start_from_measurement``, sets it at the start); default every state among the
        ``model_outputs``, and the cabin air when the sensor state is the output (derived
        again for the model of :meth:`with_model`)
    start_from_measurement : the reset states start at their first measurement (module
        docstring, rule 2)
    soaked_states : states starting at the initial cabin-air temperature unless set by
        their own parameter (e.g. ``("interior_mass_temp_degC", "walls_temp_degC")``)
    initial : fixed initial states by name [degC] (lowest priority)
    initial_guess_rule : ``"first"`` or ``"before_engine"`` (module docstring, rule 4)
    sensor_tau_s : time constant of a first-order lag of the output sensor [s]; 0 = none
    n_sub : Euler sub-steps per sample [-]
    k_step : ``"carried"`` or ``"free_run"`` (module docstring)
    """

    def __init__(
        self,
        problem: DayProblem,
        *,
        effects: Sequence[str] = CABIN_EFFECTS_DEFAULT,
        model: VehicleModel | None = None,
        model_outputs: Mapping[str, str] | None = None,
        base_parameters: Mapping[str, float] | None = None,
        initial_parameters: Mapping[str, str] | None = None,
        reset_states: Mapping[str, str] | None = None,
        start_from_measurement: bool = True,
        soaked_states: Sequence[str] = (),
        initial: Mapping[str, float] | None = None,
        initial_guess_rule: str = "first",
        sensor_tau_s: float = 0.0,
        n_sub: int = 1,
        k_step: str = "carried",
    ) -> None:
        self.problem = problem
        day_id = problem.day_id
        self.model = model if model is not None else VehicleModel(effects=tuple(effects),
                                                                  control="prescribed")
        if self.model.control != "prescribed":
            raise ConfigError(f"{day_id}: a day replay needs a model with control='prescribed'")
        self._model_outputs_arg = None if model_outputs is None else dict(model_outputs)
        self._reset_arg = None if reset_states is None else dict(reset_states)
        self.initial_parameters = dict(INITIAL_STATE_PARAMETERS if initial_parameters is None
                                       else initial_parameters)
        bad = [s for s in self.initial_parameters.values() if s not in STATE_NAMES]
        if bad:
            raise ConfigError(f"{day_id}: initial_parameters name unknown states {bad}; "
                              f"states: {list(STATE_NAMES)}")
        self.start_from_measurement = bool(start_from_measurement)
        self.soaked_states = tuple(soaked_states)
        bad = [s for s in self.soaked_states if s not in STATE_NAMES]
        if bad:
            raise ConfigError(f"{day_id}: soaked_states {bad} unknown; states: {list(STATE_NAMES)}")
        self.initial = {k: float(v) for k, v in dict(initial or {}).items()}
        bad = [s for s in self.initial if s not in STATE_NAMES]
        if bad:
            raise ConfigError(f"{day_id}: initial states {bad} unknown; states: {list(STATE_NAMES)}")
        if initial_guess_rule not in GUESS_RULES:
            raise ConfigError(f"initial_guess_rule must be one of {list(GUESS_RULES)}, got "
                              f"{initial_guess_rule!r}")
        self.initial_guess_rule = initial_guess_rule
        if not (math.isfinite(sensor_tau_s) and sensor_tau_s >= 0.0):
            raise ConfigError(f"{day_id}: sensor_tau_s must be >= 0 s, got {sensor_tau_s!r}")
        self.sensor_tau_s = float(sensor_tau_s)
        self.n_sub = int(n_sub)
        if self.n_sub < 1:
            raise ConfigError(f"n_sub must be >= 1, got {n_sub}")
        if k_step not in K_STEP_RULES:
            raise ConfigError(f"k_step must be one of {list(K_STEP_RULES)}, got {k_step!r}")
        self.k_step = k_step
        self.base_parameters = {k: float(v) for k, v in dict(base_parameters or {}).items()}
        self._configure()
        # rule 2 belongs to the structure the replay was built with: a model changed later
        # (with_model, e.g. a candidate sensor lag) keeps the day's start
        self.start_states = dict(self.reset_states) if self.start_from_measurement else {}

    def _configure(self) -> None:
        """Derive the output map, the reset states and the checks of the current model."""
        day_id = self.problem.day_id
        unknown_p = [k for k in self.base_parameters if k not in self.model.parameters]
        if unknown_p:
            raise ConfigError(f"{day_id}: unknown base parameters {unknown_p} for effects "
                              f"{list(self.model.effects)}")
        lag = "sensor_lag" in self.model.effects
        mo = dict(self._model_outputs_arg or {})
        for o in self.output_names:
            mo.setdefault(o, "cabin_sensor_temp_degC" if (o == CABIN_OUTPUT and lag) else o)
        unknown = sorted({v for v in mo.values() if v not in OUTPUT_NAMES})
        if unknown:
            raise ConfigError(f"{day_id}: model outputs {unknown} unknown; the simulator has "
                              f"{list(OUTPUT_NAMES)}")
        self.model_outputs = {o: mo[o] for o in self.output_names}
        self._cols = [OUTPUT_NAMES.index(self.model_outputs[o]) for o in self.output_names]
        if self._reset_arg is None:
            rs: dict[str, str] = {}
            for o in self.output_names:
                s = self.model_outputs[o]
                if s in STATE_NAMES:
                    rs[s] = o
                    if s == "cabin_sensor_temp_degC":
                        rs["cabin_air_temp_degC"] = o
        else:
            rs = dict(self._reset_arg)
        for s, o in rs.items():
            if s not in STATE_NAMES or o not in self.output_names:
                raise ConfigError(f"{day_id}: reset_states {s!r} <- {o!r}: state must be one of "
                                  f"{list(STATE_NAMES)} and channel one of {list(self.output_names)}")
        self.reset_states = rs
        self._first = {o: self.problem.first_measured(o) for o in self.output_names}
        self._numpy_path = any(get_effect(n).kernel_code is None for n in self.model.effects)

    # ------------------------------------------------------------------ the day's data
    @property
    def batch_cheap(self) -> bool:
        """Whether a batch of parameter sets costs about as much as one: on the numpy
        stepping path (a plug-in effect) the per-step work is shared by the members, so
        the fit engine simulates the Jacobian's sets with each residual evaluation
        (:class:`~thermid.ident.greybox.GreyBoxFitter`)."""
        return self._numpy_path or bool(self.model.python_effects)

    @property
    def day_id(self) -> str:
        """The day id of the problem."""
        return self.problem.day_id

    @property
    def time_s(self) -> np.ndarray:
        """The grid (T,) [s]."""
        return self.problem.time_s

    @property
    def measured(self) -> np.ndarray:
        """Measured outputs (T, n_out) [channel units]; NaN = missing."""
        return self.problem.measured

    @property
    def output_names(self) -> tuple[str, ...]:
        """Measured channel names."""
        return self.problem.output_names

    @property
    def data_hash(self) -> str | None:
        """Hash of the lake data behind the day."""
        return self.problem.data_hash

    @property
    def dt_s(self) -> float:
        """Grid step [s]."""
        return self.problem.dt_s

    @property
    def start_hour(self) -> float | None:
        """Local clock time of the first sample [h] (``None``: unknown)."""
        return self.problem.start_hour

    @property
    def effects(self) -> tuple[str, ...]:
        """Effects switched on in the model."""
        return tuple(self.model.effects)

    @cached_property
    def inputs(self) -> pd.DataFrame:
        """The model inputs as a table, one row per sample [channel units]."""
        return pd.DataFrame(self.problem.inputs)

    @cached_property
    def channels(self) -> pd.DataFrame:
        """The model inputs plus every other logged channel on the same rows (for the
        diagnosis's regime maps and cross-correlations), and, for a day with logged
        channels, the heater state (``heater_power_W`` above
        :data:`~thermid.ident.powertrain_inputs.HEATER_ON_W`) where no input carries it."""
        out = self.inputs
        ch = self.problem.channels
        if ch is None:
            return out
        extra = ch[[c for c in ch.columns if c not in out.columns]].reset_index(drop=True)
        out = pd.concat([out, extra], axis=1)
        if "heater_on" not in out.columns and "heater_power_W" in out.columns:
            out = out.assign(heater_on=(np.nan_to_num(out["heater_power_W"].to_numpy(float))
                                        > HEATER_ON_W).astype(float))
        return out

    @cached_property
    def _model_inputs(self) -> dict[str, np.ndarray]:
        return effect_inputs(self.problem.inputs, self.problem.channels)

    # ------------------------------------------------------------------ structure
    def with_model(self, model: VehicleModel) -> DayReplay:
        """The same day and rules with another model structure (e.g. a candidate effect on)."""
        new = copy.copy(self)  # shares the day's cached input tables
        new.model = model
        new._configure()
        return new

    def with_effects(self, *names: str) -> DayReplay:
        """The same day with ``names`` switched on as well."""
        return self.with_model(self.model.with_effects(*names))

    # ------------------------------------------------------------------ initial states
    def initial_guess(self, name: str) -> float | None:
        """Data-based start of a per-day initial-state parameter [degC] (module docstring,
        rule 4), ``None`` for any other name."""
        state = self.initial_parameters.get(name)
        if state is None:
            return None
        if self.initial_guess_rule == "before_engine":
            o = next((o for o in self.output_names if self.model_outputs[o] == state), None)
            if o is None:
                return None
            y = self.measured[:, self.output_names.index(o)]
            eng = np.asarray(self.problem.inputs.get("engine_on", np.zeros(y.size))) > 0.5
            n_pre = int(np.argmax(eng)) if eng.any() else y.size
            ok = np.flatnonzero(np.isfinite(y[: max(min(n_pre + 1, 5), 1)]))
            if ok.size == 0:
                ok = np.flatnonzero(np.isfinite(y))[:1]
            return None if ok.size == 0 else float(np.median(y[ok]))
        for s, o in self.start_states.items():
            if s == state and self._first.get(o) is not None:
                return self._first[o]
        for o in self.output_names:
            if self.model_outputs[o] == state and self._first[o] is not None:
                return self._first[o]
        if state in CABIN_STATES:
            for o in self.output_names:
                if self.model_outputs[o] in ("cabin_air_temp_degC", "cabin_sensor_temp_degC"):
                    return self._first[o]
            return float(self.problem.inputs["ambient_temp_degC"][0])
        return None

    @property
    def unmeasured_initial_parameters(self) -> tuple[str, ...]:
        """Initial-state parameters whose state is neither a measured output nor reset
        from a measurement (e.g. ``T_m0``, ``T_w0``): a held-out day cannot take them
        from its first sample."""
        measured = set(self.model_outputs.values()) | set(self.reset_states)
        if measured & {"cabin_air_temp_degC", "cabin_sensor_temp_degC"}:
            measured |= {"cabin_air_temp_degC", "cabin_sensor_temp_degC"}
        return tuple(k for k, s in self.initial_parameters.items() if s not in measured)

    def _split(self, params: Mapping[str, np.ndarray]) -> tuple[dict, dict, int]:
        """(model parameters, initial states, batch size) of a parameter batch."""
        arrs = {k: np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in params.items()}
        b = max([a.size for a in arrs.values()] + [1])
        model_p = {k: np.full(b, v) for k, v in self.base_parameters.items()}
        init: dict[str, np.ndarray] = {}
        for k, a in arrs.items():
            if a.size not in (1, b):
                raise ConfigError(f"parameter {k!r} has batch size {a.size}, others {b}")
            a = np.broadcast_to(a, (b,)).astype(np.float64)
            if k in self.initial_parameters:
                init[self.initial_parameters[k]] = a
            elif k in self.model.parameters:
                model_p[k] = a
            else:
                raise ConfigError(f"{self.day_id}: unknown parameter {k!r} (effects on: "
                                  f"{list(self.model.effects)})")
        for s, o in self.start_states.items():
            if s not in init and self._first.get(o) is not None:
                init[s] = np.full(b, self._first[o])
        if "cabin_air_temp_degC" in init:
            for s in (*self.soaked_states, "cabin_sensor_temp_degC"):
                init.setdefault(s, init["cabin_air_temp_degC"])
        for name, s in self.initial_parameters.items():
            if s not in init:
                g = self.initial_guess(name)
                if g is not None:
                    init[s] = np.full(b, g)
        for s, v in self.initial.items():
            init.setdefault(s, np.full(b, v))
        if not model_p:
            model_p["C_i"] = np.full(b, self.model.parameters["C_i"].value)
        return model_p, init, b

    def initial_states(self) -> dict[str, float]:
        """State name -> initial value [state unit] the day starts from when no
        initial-state parameter is given (first measurements, soaked states, guesses)."""
        _, init, _ = self._split({})
        return {k: float(np.asarray(v).ravel()[0]) for k, v in init.items()}

    # ------------------------------------------------------------------ simulation
    def _run(self, inputs: Mapping[str, np.ndarray], model_p, init) -> SimResult:
        if self._numpy_path or any(k not in PIDX for k in model_p):
            with _one_numba_thread():
                return self.model.simulate(inputs, params=model_p, initial=init or None,
                                           dt_s=self.dt_s, n_sub=self.n_sub)
        return self.model.simulate(inputs, params=model_p, initial=init or None,
                                   dt_s=self.dt_s, n_sub=self.n_sub)

    def simulate_full(self, params: Mapping[str, np.ndarray]) -> SimResult:
        """Free-run :class:`SimResult` (every state and derived signal) for a batch
        (params as :meth:`simulate`)."""
        model_p, init, _ = self._split(params)
        return self._run(self._model_inputs, model_p, init)

    def simulate(self, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Free-run outputs (B, T, n_out) [channel units] for params name -> (B,).

        Parameters
        ----------
        params : simulator parameters and initial-state parameters (``T_m0``, ``T_w0``,
            ``T_cool0``, ...) by name, each (B,) or scalar [their units]
        """
        y = self.simulate_full(params).outputs[:, :, self._cols]
        if self.sensor_tau_s > 0.0:
            y = sensor_lag(y, self.dt_s, self.sensor_tau_s, axis=1)
        return y

    def _chunk(self, s: int, e: int) -> dict[str, np.ndarray]:
        u = {name: v[s:e] for name, v in self._model_inputs.items()}
        if e - s < 2:  # the simulator needs two rows; the second is never read
            u = {name: np.r_[v, v[-1:]] for name, v in u.items()}
        return u

    def simulate_k_step(self, params: Mapping[str, np.ndarray], k: int) -> np.ndarray:
        """k-step-ahead prediction (B, T, n_out) [channel units] (module docstring).

        Parameters
        ----------
        params : as :meth:`simulate`
        k : prediction horizon [samples], >= 1
        """
        k = int(k)
        if k < 1:
            raise ConfigError(f"k must be >= 1, got {k}")
        model_p, init, b = self._split(params)
        n = self.time_s.size
        out = np.empty((b, n, len(self._cols)))
        free = None
        if self.k_step == "free_run":
            free = self._run(self._model_inputs, model_p, init).outputs
        state = None
        for s in range(0, n, k):
            m = min(k, n - s)
            if free is not None:
                start = {name: free[:, s, i].copy() for i, name in enumerate(STATE_NAMES)}
            elif state is None:
                start = dict(init)
            else:
                start = {name: state[:, i].copy() for i, name in enumerate(STATE_NAMES)}
            if s > 0 or free is not None:
                for st, o in self.reset_states.items():
                    y = self.measured[s, self.output_names.index(o)]
                    if np.isfinite(y):
                        start[st] = np.full(b, y)
            e = min(s + k + 1, n) if free is None else max(min(s + k, n), s + 1)
            res = self._run(self._chunk(s, e), model_p, start).outputs
            out[:, s:s + m] = res[:, :m][:, :, self._cols]
            if free is None:
                state = res[:, -1, : len(STATE_NAMES)] if e - s > m else None
                if state is None:
                    break
        return out


def parameters_for(replay: DayReplay, free: Sequence[str],
                   fixed_values: Mapping[str, float] | None = None,
                   per_day: Sequence[str] = (), *, per_day_vary: bool = True) -> ParameterSet:
    """A :class:`ParameterSet` over the simulator parameters of a replay's effects.

    Parameters
    ----------
    replay : any day of the fit (for the effect set and the per-day first guesses)
    free : parameter names left free (``vary=True``); the others named in
        ``fixed_values`` are fixed at their value
    fixed_values : values overriding the defaults [their units]
    per_day : initial-state parameter names (one value per day)
    per_day_vary : the per-day parameters are free (else fixed at each day's
        ``initial_guess``)
    """
    vals = dict(fixed_values or {})
    used = set(free) | set(vals)
    items = []
    for p in replay.model.parameters.items_:
        if p.name in used:
            v = vals.get(p.name, p.value)
            items.append(p.with_value(float(v), vary=p.name in free))
    unknown = [n for n in free if n not in replay.model.parameters]
    if unknown:
        raise ConfigError(f"free parameters {unknown} are not simulator parameters of "
                          f"effects {list(replay.effects)}")
    for name in per_day:
        g = replay.initial_guess(name)
        items.append(initial_state_parameter(name, 20.0 if g is None else g, vary=per_day_vary))
    return ParameterSet(tuple(items))


__all__ = ["CABIN_STATES", "GUESS_RULES", "K_STEP_RULES", "DayReplay", "effect_inputs",
           "parameters_for"]
