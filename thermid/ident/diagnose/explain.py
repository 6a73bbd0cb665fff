"""Beyond the library: explain the unknown heat flow by every logged channel.

View (b) (:mod:`thermid.ident.diagnose.disturbance`) estimates the heat flow ``q_hat(t)``
[W] a node misses, with its posterior variance. The candidate library tests only the
physics it lists; this module asks which *logged* signal ``q_hat`` follows, and in what
physical form, so that a missing effect no candidate describes can still be named.

Features (:func:`derived_features`), each a heat-flow form ``q = k f(t)`` with ``k`` in
physical units and the sign physics expects:

=====================  ==============================================  ===========  ======
kind                   f(t)                                            unit of k    sign
=====================  ==============================================  ===========  ======
``diff``               T_x - T_node (any logged temperature)           W K^-1       +
``diff_ambient``       T_x - T_amb                                     W K^-1       either
``speed_ambient``      |v|^a (T_amb - T_node), a in 0.5, 1, 1.5, 2,    W (s/m)^a/K  +
                       also only above v0 in 5, 8, ..., 24 m/s
``flow_ambient``       V (T_amb - T_node) for a flow or fan channel    W/(unit K)   +
``speed``              |v|^a                                           W (s/m)^a    either
``flag``               1 while a binary channel (or engine_on) is on   W            either
``raw``                the channel itself                              W/unit       either
``raw`` (irradiance)   an irradiance channel (``*_W_m2``)              m^2          +
``raw`` (solar power)  the sun on a surface (``solar_*_W``)            -            +
=====================  ==============================================  ===========  ======

**Physical admissibility** (:func:`admissibility`): a feature's ``k`` must be physically
possible before it can be named. One rule per kind, in the unit of ``k``: a form whose
physics fixes the sign (the ``+`` rows: heat flows from warm to cold, a solar load only
adds heat) needs that sign; an irradiance [W m^-2] turned into a heat flow [W] needs
``0 < k <= A_sun``, the vehicle's sunlit area [m^2] (its glass and opaque exterior
surfaces: the sun on them times an absorptance <= 1 is the most a solar load can be;
``sunlit_area_m2``, default the default vehicle's); the sun on a surface [W] (the
model's ``solar_glass_W``, ``solar_wall_W``, Eq. (3.9)-(3.10)) needs ``0 < k <= 1``
[-], an absorptance. An inadmissible feature is reported
in the drivers table with its reason (``Driver.inadmissible_reason``), never named and
never kept by the stepwise regression.

Each feature may also be taken ``lag`` seconds late (``LAGS_S``). The existing inputs of
the model (the directions a refit could already take; on a diagnosed fit also the heat
flows of its fixed paths and their rates, :func:`path_controls`) and a constant are the
controls,
optionally with a linear time trend per day (``time_trend``; off by default: on the
20-set rich-truth control it traded the irradiance alarms, which admissibility already
rejects, for a catalyst warm-up matching the slow residual's curvature, docs/diagnosis.md):
the partial correlation of ``q_hat`` with a feature is the correlation of the two after
both are regressed on the controls, weighted by ``1 / var(q_hat)``. Its significance
uses an effective sample size (Bartlett: ``N / sum_k rho_q(k) rho_f(k)``, the smoothed
heat flow is strongly autocorrelated) and Holm's correction over all features. A
forward stepwise weighted regression in physical units then adds, one at a time, the
feature with the largest partial correlation given the terms kept so far, while that
conditional test stays significant (Bonferroni over all features) and its ``k`` is
admissible; every admissible feature is tried, so a driver masked by another's slow
course is found once the other is in. A feature whose ``k`` is inadmissible (the wrong
sign for its physics, or beyond its physical bound) is reported but never named as the
answer. The answer is the first term kept
that is not the model's own structure: a kept difference between an ambient-type
temperature or the supply air and the node (:func:`is_structural`, e.g. ``T_amb - T_air``,
a path the model already has through its lumped shell) says "the model's shell path (or
supply-air path) is mis-sized" and stays a control for the terms after it, never a
missing effect.

The predicted drop of the squared output error maps the term's heat flow through the
model's sensitivity to a heat flow on the node (:func:`linear_heat_response` of view
(b)'s linearisation, or a first-order node) and takes one Gauss-Newton step with the
term's coefficient and the existing parameters free (their output sensitivities given);
without a sensitivity it is the share of the heat flow (said so). On a diagnosed fit the
answer's drop is then refined as the library's, by Gauss-Newton steps of the refit with
its effect file (:func:`~thermid.ident.diagnose.explain_fit.refine_data_prediction`); the
one-step value stays as ``Driver.linear_drop``.

The last :data:`EDGE_S` of each day are left out of the statistics (the smoother's end,
where a step in the last readings becomes a heat flow of any size). Of two forms of one
channel the stepwise regression takes the earlier in :data:`KIND_ORDER` (a temperature's
difference to the node before its difference to the ambient) unless the other leaves
:data:`LAG_GAIN` or less of its unexplained variance.

Missing data: a channel with NaN spans (a day without it) is used on the samples and days
that have it; :class:`Driver` says which days it used and which it lacked.

:func:`write_effect_file` turns a proposal into a plug-in effect file
(:func:`thermid.sim.effects.load_effect_file`) with ``k`` free, starting at the estimate.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal, stats

from thermid.atomic import atomic_write_text
from thermid.errors import ConfigError, EffectError
from thermid.ident.diagnose.disturbance import expm_batch
from thermid.sim.effects import NODES, load_effect_file
from thermid.sim.geometry import vehicle_geometry

__all__ = [
    "LAGS_S",
    "SPEED_POWERS",
    "MEASURED_OUTPUT_CHANNELS",
    "FeatureSpec",
    "Driver",
    "EffectProposal",
    "Explanation",
    "derived_features",
    "feature_values",
    "explain_heat_flow",
    "proposal_from_driver",
    "write_effect_file",
    "check_effect_file",
    "effect_file_text",
    "effective_sample_size",
    "path_controls",
    "linear_heat_response",
    "verdict_text",
    "is_structural",
    "AMBIENT_TYPE_CHANNELS",
    "STRUCTURAL_PATHS",
]

LAGS_S: tuple[float, ...] = (5.0, 15.0, 30.0, 60.0, 120.0, 300.0)
"""Lags tried on the best features [s]."""
SPEED_POWERS: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
"""Powers of the speed in the speed forms [-]."""
SPEED_THRESHOLDS_M_S: tuple[float, ...] = (5.0, 8.0, 12.0, 16.0, 20.0, 24.0)
"""Speeds above which a thresholded ``speed_ambient`` form acts (a leak the ram pressure
opens), each tried where 5-95 % of the samples lie above it [m s^-1]: city (5, 8, 12),
suburban (16, 20) and highway (24, above the 45 mph = 20.1 m/s of the drive cycles)."""
MEASURED_OUTPUT_CHANNELS: frozenset[str] = frozenset({
    "cabin_air_temp_degC", "can_cabin_air_temp_degC", "cabin_ip_temp_degC",
    "cabin_front_head_temp_degC", "cabin_rear_head_temp_degC", "cabin_footwell_temp_degC",
    "cabin_rear_shelf_temp_degC",
})
"""Channels that measure the cabin node itself: never a driver (their difference to the
node temperature is the node's own error)."""
SPEED_CHANNELS: tuple[str, ...] = ("vehicle_speed_m_s",)
"""Channels treated as a speed [m s^-1]."""
FLOW_CHANNELS: tuple[str, ...] = ("blower_pct", "supply_air_flow_kg_s", "supply_mass_flow_kg_s",
                                  "blower_flow_m3_s")
"""Channels treated as an air flow (or its command)."""
AMBIENT = "ambient_temp_degC"
"""Ambient channel [degC]."""
AMBIENT_TYPE_CHANNELS: frozenset[str] = frozenset({AMBIENT, "weather_air_temp_degC", "sky_temp_degC"})
"""Temperatures the model's shell path already exchanges with (conduction to the ambient
air, radiation to the sky) [degC]: a driver built on them is structure (:func:`is_structural`)."""
SUPPLY_PATH_CHANNELS: frozenset[str] = frozenset({"supply_air_temp_degC"})
"""Temperatures of the model's own supply-air path, ``m_dot c_p (T_supply - T_air)``
[degC]: a driver built on them says that path is mis-sized or lags (a heater whose
delivered air lags its outlet sensor), not that an effect is missing."""
STRUCTURAL_PATHS: Mapping[str, str] = {
    **{c: "shell path" for c in AMBIENT_TYPE_CHANNELS},
    **{c: "supply-air path" for c in SUPPLY_PATH_CHANNELS},
}
"""Channel -> the model path a difference on it follows (:func:`is_structural`)."""
KIND_ORDER: tuple[str, ...] = ("diff", "speed_ambient", "flow_ambient", "flag", "diff_ambient", "speed", "raw")
"""Preference between equally good features: physical forms first."""
LAG_GAIN = 0.95
"""A lagged feature replaces the unlagged one only if it leaves this fraction or less of
its unexplained variance [-]."""
ENGINE_ON_RPM = 400.0
"""Engine speed above which the engine counts as on (as the fuse step) [rpm]."""
EDGE_S = 90.0
"""The last samples of each day, this long, are left out of the statistics [s]: a heat
flow shows in the node temperature only after the node's lag, so near a day's end the
smoothed heat flow has no later readings to be checked against (the smoother's end is the
filter's estimate) and a step in the last readings (a logger's final sample, key-off)
becomes a heat flow of any size. On the rich-truth cold-start days such a step (the
ingest's cabin mean changing its set of positions as the loggers stopped, since fixed in
:func:`thermid.pipelines.fuse.cabin_mean_degC`) made a 700-970 W spike over the last 60 s
of every day: in 3 % of the samples, 69 % of the heat flow's variance (docs/diagnosis.md)."""


@dataclass(frozen=True)
class FeatureSpec:
    """One derived feature: a heat-flow form ``q = k f(t)``.

    Attributes
    ----------
    kind : see the module table
    channel : the driving logged channel
    power : speed power ``a`` (speed forms), else 1 [-]
    lag_s : the feature is taken this late [s]
    threshold : ``speed_ambient`` only: the form acts above this speed, ``[|v| > v0]``
        (a seal or flap the ram pressure opens); 0 for every speed [m s^-1]
    """

    kind: str
    channel: str
    power: float = 1.0
    lag_s: float = 0.0
    threshold: float = 0.0

    @property
    def name(self) -> str:
        p = f"^{self.power:g}" if self.kind in ("speed_ambient", "speed") else ""
        thr = f">{self.threshold:g}" if self.threshold else ""
        lag = f"@{self.lag_s:g}s" if self.lag_s else ""
        return f"{self.kind}:{self.channel}{p}{thr}{lag}"

    def expected_sign(self) -> int:
        """+1 when physics requires k > 0, 0 when either sign is physical."""
        if self.kind == "raw" and (is_irradiance(self.channel) or is_solar_power(self.channel)):
            return 1
        return 1 if self.kind in ("diff", "speed_ambient", "flow_ambient") else 0

    def form(self, node_symbol: str = "T_node") -> str:
        """The heat flow in words, e.g. ``q = k (T[coolant_temp_degC] - T_node)``."""
        x = f"{self.channel}(t - {self.lag_s:g} s)" if self.lag_s else self.channel
        amb = AMBIENT
        return {
            "diff": f"q = k ({x} - {node_symbol})",
            "diff_ambient": f"q = k ({x} - {amb})",
            "speed_ambient": f"q = k |{x}|^{self.power:g}"
                             + (f" [|{x}| > {self.threshold:g} m/s]" if self.threshold else "")
                             + f" ({amb} - {node_symbol})",
            "flow_ambient": f"q = k {x} ({amb} - {node_symbol})",
            "speed": f"q = k |{x}|^{self.power:g}",
            "flag": f"q = k [{x} on]",
            "raw": f"q = k {x}",
        }[self.kind]

    def unit_of_k(self, channel_unit: str) -> str:
        """Unit of ``k`` given the channel's unit."""
        if self.kind in ("diff", "diff_ambient"):
            return "W/K"
        if self.kind == "speed_ambient":
            return f"W s^{self.power:g}/(m^{self.power:g} K)"
        if self.kind == "speed":
            return f"W s^{self.power:g}/m^{self.power:g}"
        if self.kind == "flow_ambient":
            return f"W/({channel_unit} K)"
        if self.kind == "flag":
            return "W"
        if self.kind == "raw" and channel_unit == "W/m2":
            return "m^2"
        if self.kind == "raw" and is_solar_power(self.channel):
            return "-"
        return f"W/({channel_unit})"


IRRADIANCE_SUFFIX = "_W_m2"
"""Channels ending so are an irradiance [W m^-2] (GHI, plane-of-array, pyranometer)."""


def is_irradiance(channel: str) -> bool:
    """The channel is an irradiance [W m^-2] (:data:`IRRADIANCE_SUFFIX`)."""
    return channel.endswith(IRRADIANCE_SUFFIX)


def is_solar_power(channel: str) -> bool:
    """The channel is the sun on a surface [W], ``solar_<surface>_W`` (the model's
    ``solar_glass_W`` and ``solar_wall_W``, :func:`thermid.sim.solar.cabin_solar_inputs`)."""
    return channel.startswith("solar_") and channel.endswith("_W")


def default_sunlit_area_m2() -> float:
    """The default vehicle's sunlit area: its glass and opaque exterior surfaces [m^2]
    (:func:`thermid.sim.geometry.vehicle_geometry`; the Volt's 2.97 + 6.11 = 9.08 m^2)."""
    g = vehicle_geometry()
    return float(g.glass_area_m2 + g.opaque_area_m2)


def admissibility(spec: FeatureSpec, k: float, *, sunlit_area_m2: float) -> str:
    """Why the coefficient ``k`` of ``spec`` is physically impossible, or ``""``.

    One rule per kind, in the unit of ``k`` (module docstring): a form whose physics
    fixes the sign (:meth:`FeatureSpec.expected_sign`) needs that sign; an irradiance
    [W m^-2] as a heat flow [W] needs ``0 < k <= sunlit_area_m2`` [m^2] (a solar load is
    at most the sunlit area times an absorptance <= 1); the sun on a surface [W] needs
    ``0 < k <= 1`` [-] (an absorptance, Eq. (3.9)-(3.10)).

    Parameters
    ----------
    spec : the feature
    k : its fitted coefficient [``spec.unit_of_k``]
    sunlit_area_m2 : the vehicle's sunlit area, glass and opaque exterior surfaces [m^2]
    """
    sgn = spec.expected_sign()
    if sgn and not np.sign(k) == sgn:
        u = spec.unit_of_k(_unit(spec.channel))
        return f"k = {k:.4g}{'' if u == '-' else ' ' + u} has the wrong sign: {spec.form()} needs k > 0"
    if spec.kind == "raw" and is_irradiance(spec.channel) and k > sunlit_area_m2:
        return (f"k = {k:.4g} m^2 exceeds the vehicle's sunlit area {sunlit_area_m2:.3g} m^2: "
                f"a solar load is at most that area times an absorptance <= 1")
    if spec.kind == "raw" and is_solar_power(spec.channel) and k > 1.0:
        return (f"k = {k:.4g} exceeds 1: a surface absorbs at most the sun on it "
                f"(an absorptance <= 1)")
    return ""


def _unit(channel: str) -> str:
    for suf, u in (("_degC", "K"), ("_m_s", "m/s"), ("_pct", "%"), ("_W_m2", "W/m2"), ("_kg_s", "kg/s"),
                   ("_m3_s", "m3/s"), ("_rpm", "rpm"), ("_W", "W"), ("_A", "A"), ("_V", "V"),
                   ("_frac", "-")):
        if channel.endswith(suf):
            return u
    return "-"


def _shift(x: np.ndarray, lag: int, day: np.ndarray | None) -> np.ndarray:
    """``x`` delayed by ``lag`` samples within each day (NaN where the day has no past)."""
    if lag <= 0:
        return x
    out = np.full_like(x, np.nan)
    out[lag:] = x[:-lag]
    if day is not None:
        same = np.zeros(x.size, bool)
        same[lag:] = day[lag:] == day[:-lag]
        out[~same] = np.nan
    return out


def feature_values(spec: FeatureSpec, channels: Mapping[str, np.ndarray], node_temp_degC: np.ndarray,
                   *, dt_s: float = 1.0, day: np.ndarray | None = None,
                   nan_to_zero: bool = False) -> np.ndarray:
    """The feature ``f(t)`` of ``spec`` (module table) [its unit].

    Parameters
    ----------
    spec : the feature
    channels : channel name -> (N,) values (NaN where not logged)
    node_temp_degC : (N,) the node's temperature [degC]
    dt_s : sample period, for the lag [s]
    day : (N,) day label per sample; a lag never crosses days
    nan_to_zero : NaN (channel not logged) gives f = 0 (no heat), as the written effect
        does; otherwise NaN stays NaN (the sample is left out)
    """
    t_node = np.asarray(node_temp_degC, float)
    if spec.kind == "flag" and spec.channel == "engine_on" and "engine_on" not in channels:
        rpm = np.asarray(channels["engine_speed_rpm"], float)
        c = np.where(np.isfinite(rpm), (rpm > ENGINE_ON_RPM).astype(float), np.nan)
    else:
        c = np.asarray(channels[spec.channel], float)
    amb = np.asarray(channels[AMBIENT], float) if spec.kind in ("diff_ambient", "speed_ambient",
                                                                 "flow_ambient") else None
    if spec.kind == "diff":
        f = c - t_node
    elif spec.kind == "diff_ambient":
        f = c - amb
    elif spec.kind == "speed_ambient":
        f = np.abs(c) ** spec.power * (amb - t_node)
        if spec.threshold:
            f = np.where(np.isfinite(c), f * (np.abs(c) > spec.threshold), np.nan)
    elif spec.kind == "flow_ambient":
        f = c * (amb - t_node)
    elif spec.kind == "speed":
        f = np.abs(c) ** spec.power
    elif spec.kind == "flag":
        f = np.where(np.isfinite(c), (c > 0.5).astype(float), np.nan)
    elif spec.kind == "raw":
        f = c.copy()
    else:
        raise ConfigError(f"feature kind {spec.kind!r} unknown; see thermid.ident.diagnose.explain")
    if spec.lag_s:
        f = _shift(f, int(round(spec.lag_s / dt_s)), day)
    return np.where(np.isfinite(f), f, 0.0) if nan_to_zero else f


def _is_flag(x: np.ndarray) -> bool:
    """A 0/1 channel with both states; a resampled flag (a grid cell averaging a switch
    gives a fraction) counts while 90 % of its samples are exactly 0 or 1."""
    v = x[np.isfinite(x)]
    if v.size == 0 or v.min() < 0 or v.max() > 1:
        return False
    binary = (v == 0) | (v == 1)
    return bool(binary.mean() >= 0.9) and bool((v[binary] == 1).any()) and bool((v[binary] == 0).any())


def derived_features(channels: Mapping[str, np.ndarray], *, exclude: Iterable[str] = MEASURED_OUTPUT_CHANNELS
                     ) -> list[FeatureSpec]:
    """Every lag-0 feature of the module table the channels allow.

    Parameters
    ----------
    channels : channel name -> (N,) values
    exclude : channels that are never drivers (default: the cabin node's own readings)
    """
    ex = set(exclude)
    names = sorted(c for c in channels if c not in ex and c not in ("time_s", "time_utc"))
    out: list[FeatureSpec] = []
    has_amb = AMBIENT in channels
    for c in names:
        x = np.asarray(channels[c], float)
        fin = x[np.isfinite(x)]
        if fin.size < 3 or np.ptp(fin) == 0:
            continue
        if _is_flag(x):
            out.append(FeatureSpec("flag", c))
            continue
        if c.endswith("_degC"):
            out.append(FeatureSpec("diff", c))
            if has_amb and c != AMBIENT:
                out.append(FeatureSpec("diff_ambient", c))
            continue
        if c in SPEED_CHANNELS:
            for a in SPEED_POWERS:
                if has_amb:
                    out.append(FeatureSpec("speed_ambient", c, a))
                    for v0 in SPEED_THRESHOLDS_M_S:
                        if 0.05 < float(np.mean(np.abs(fin) > v0)) < 0.95:
                            out.append(FeatureSpec("speed_ambient", c, a, threshold=v0))
                out.append(FeatureSpec("speed", c, a))
            continue
        if c in FLOW_CHANNELS and has_amb:
            out.append(FeatureSpec("flow_ambient", c))
        out.append(FeatureSpec("raw", c))
    if "engine_on" not in channels and "engine_speed_rpm" in channels and "engine_speed_rpm" not in ex:
        rpm = np.asarray(channels["engine_speed_rpm"], float)
        on = rpm[np.isfinite(rpm)] > ENGINE_ON_RPM
        if on.size and 0 < on.mean() < 1:
            out.append(FeatureSpec("flag", "engine_on"))
    return out


@dataclass
class Driver:
    """One feature's evidence.

    Attributes
    ----------
    feature : feature name (:attr:`FeatureSpec.name`)
    kind, channel, power, lag_s : the :class:`FeatureSpec`
    form : heat-flow form, e.g. ``q = k (coolant_temp_degC - T_air)``
    partial_r : partial correlation with q_hat, controls held out [-]
    p_value : two-sided, effective sample size, Holm-corrected over all features [-]
    n_samples, n_eff : samples used and the effective sample size [-]
    share : share of the q_hat variance left by the controls that the term explains,
        the squared partial correlation [-]
    k, k_unit, k_ci95 : coefficient, its unit and 95 % interval
    expected_sign : +1 (k > 0 physical) or 0 (either)
    sign_ok : the estimate has a physical sign
    significant : Holm p < alpha, admissible and consistent across days, or kept by the
        stepwise regression (so given the terms selected before it)
    predicted_drop : predicted relative drop of the squared output error if the term is
        added [-]
    drop_method : how ``predicted_drop`` was computed
    threshold : speed threshold of a ``speed_ambient`` form (:class:`FeatureSpec`) [m s^-1]
    linear_drop : the one-step linear prediction when ``predicted_drop`` was refined
        afterwards (:func:`~.explain_fit.refine_data_prediction`), else NaN [-]
    days_used, days_missing : days whose samples carry / lack the channel
    k_by_day : day -> its own ``k`` [k_unit] (with the pooled controls; days where the
        feature varies); :attr:`consistent` when they share the pooled sign
    inadmissible_reason : why ``k`` is physically impossible (:func:`admissibility`),
        ``""`` when it is admissible
    k_refit : the coefficient where the refined prediction's Gauss-Newton refit ends,
        with every existing free parameter moved with it (the ``k`` a full refit of the
        effect file tends to) [k_unit]; NaN when the drop was not refined. Off ``k`` by
        more than a factor :data:`REFIT_K_RATIO` (:attr:`refit_confounded`) the model's own
        error on the fit days follows the driver too, and a refit splits the heat between
        them
    """

    feature: str
    kind: str
    channel: str
    power: float
    lag_s: float
    form: str
    partial_r: float
    p_value: float
    n_samples: int
    n_eff: float
    share: float
    k: float
    k_unit: str
    k_ci95: tuple[float, float]
    expected_sign: int
    sign_ok: bool
    significant: bool = False
    predicted_drop: float = 0.0
    drop_method: str = ""
    days_used: list[str] = field(default_factory=list)
    days_missing: list[str] = field(default_factory=list)
    k_by_day: dict[str, float] = field(default_factory=dict)
    linear_drop: float = float("nan")
    threshold: float = 0.0
    inadmissible_reason: str = ""
    k_refit: float = float("nan")

    @property
    def refit_confounded(self) -> bool:
        """The refined prediction's refit keeps less than 1/:data:`REFIT_K_RATIO` of ``k``
        or more than :data:`REFIT_K_RATIO` times it."""
        if not (np.isfinite(self.k_refit) and self.k != 0.0):
            return False
        ratio = self.k_refit / self.k
        return not 1.0 / REFIT_K_RATIO <= ratio <= REFIT_K_RATIO

    @property
    def admissible(self) -> bool:
        """``k`` is physically possible (:func:`admissibility`): only then can it be named."""
        return self.sign_ok and not self.inadmissible_reason

    @property
    def consistent(self) -> bool:
        """Every day's own ``k`` (the pooled controls held) has the pooled estimate's sign:
        a driver, not a slow course that happens to match one day's residual."""
        return all(np.sign(v) == np.sign(self.k) for v in self.k_by_day.values())

    @property
    def spec(self) -> FeatureSpec:
        return FeatureSpec(self.kind, self.channel, self.power, self.lag_s, self.threshold)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["k_ci95"] = [float(self.k_ci95[0]), float(self.k_ci95[1])]
        d["consistent"] = self.consistent
        d["admissible"] = self.admissible
        d["refit_confounded"] = self.refit_confounded
        return _jsonable(d)


@dataclass
class EffectProposal:
    """A data-driven effect ready to be written (:func:`write_effect_file`).

    Attributes
    ----------
    name : effect name (identifier, unique per proposal)
    node : node the heat flow enters
    spec : the feature (lag 0: effects have no memory)
    k : start value of the coefficient [k_unit]
    k_unit : unit of k
    k_bounds : (min, max) bounds of k
    k_ci95 : 95 % interval of the estimate
    parameter : parameter name of k
    form : heat-flow form
    inputs : input channels the effect reads
    note : provenance (feature, lag found, share, partial r)
    """

    name: str
    node: str
    spec: FeatureSpec
    k: float
    k_unit: str
    k_bounds: tuple[float, float]
    k_ci95: tuple[float, float]
    parameter: str
    form: str
    inputs: tuple[str, ...]
    note: str = ""

    def heat_flow_W(self, channels: Mapping[str, np.ndarray], node_temp_degC: np.ndarray) -> np.ndarray:
        """The proposal's heat flow on data [W] (a channel's NaN gives no heat, as the file)."""
        return self.k * feature_values(self.spec, channels, node_temp_degC, nan_to_zero=True)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["spec"] = asdict(self.spec)
        return _jsonable(d)


@dataclass
class Explanation:
    """Result of :func:`explain_heat_flow` (JSON-ready via :meth:`to_dict`).

    Attributes
    ----------
    node : node of the heat flow
    n_samples : samples with a finite q_hat [-]
    rms_heat_flow_W : RMS of q_hat [W]
    drivers : every admissible feature's best lag, ranked by |partial r| (then the
        inadmissible ones, with their reason), at most ``max_report``
    selected : terms kept by the stepwise regression, in the order added
    answer : the named driver (first selected), or None
    library_best : (name, share) of the library's best candidate, or None
    combined : library candidates and data-driven drivers ranked together by share
    channel_coverage : channel -> {"days_used": [...], "days_missing": [...]}
    verdict : the text (:func:`verdict_text`)
    wrong_library : library candidates whose estimate has the wrong sign
    structural : terms kept by the stepwise regression that follow a path the model
        already has (:func:`is_structural`): the model's own structure is mis-sized
        there, they are never the answer
    small_share : below this share the library's best counts as explaining little [-]
    sunlit_area_m2 : the vehicle's sunlit area the irradiance drivers were bounded by [m^2]
    """

    node: str
    n_samples: int
    rms_heat_flow_W: float
    drivers: list[Driver]
    selected: list[Driver]
    answer: Driver | None
    library_best: tuple[str, float] | None
    combined: list[dict[str, Any]]
    channel_coverage: dict[str, dict[str, list[str]]]
    verdict: str
    wrong_library: list[str] = field(default_factory=list)
    small_share: float = 0.3
    structural: list[Driver] = field(default_factory=list)
    sunlit_area_m2: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return _jsonable({
            "node": self.node, "n_samples": self.n_samples, "rms_heat_flow_W": self.rms_heat_flow_W,
            "drivers": [d.to_dict() for d in self.drivers],
            "selected": [d.to_dict() for d in self.selected],
            "answer": None if self.answer is None else self.answer.to_dict(),
            "library_best": None if self.library_best is None else list(self.library_best),
            "combined": self.combined, "channel_coverage": self.channel_coverage,
            "verdict": self.verdict, "structural": [d.to_dict() for d in self.structural],
            "sunlit_area_m2": self.sunlit_area_m2,
        })


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


# --------------------------------------------------------------------------- statistics
def _acf(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Autocorrelation at lags 0..max_lag (FFT)."""
    x = x - x.mean()
    n = x.size
    f = np.fft.rfft(x, 2 * n)
    r = np.fft.irfft(f * np.conj(f))[: max_lag + 1]
    return r / r[0] if r[0] > 0 else np.r_[1.0, np.zeros(max_lag)]


def effective_sample_size(a: np.ndarray, b: np.ndarray) -> float:
    """Bartlett's effective sample size of the correlation of two autocorrelated series,
    ``N / (1 + 2 sum_{k=1}^{K} rho_a(k) rho_b(k))`` [-].

    The sum stops before the first lag whose product is <= 0 (an initial positive
    sequence, as Geyer's), at most N/5: the sample autocorrelations of a demeaned series
    sum to -1/2 over all lags, so summing further would make the size unboundedly large.
    """
    n = a.size
    if n < 4:
        return float(n)
    m = max(1, n // 5)
    prod = _acf(a, m)[1:] * _acf(b, m)[1:]
    stop = np.flatnonzero(prod <= 0)
    K = int(stop[0]) if stop.size else prod.size
    s = 1.0 + 2.0 * float(np.sum(prod[:K]))
    return float(min(n, max(n / s, 3.0)))


def _mask_key(ok: np.ndarray) -> bytes:
    """A cache key of a boolean sample mask."""
    return hashlib.sha256(np.packbits(ok).tobytes()).digest()


class _Projector:
    """The weighted least-squares residual on fixed controls ``Z`` (weights ``w``), with
    the orthonormal basis of ``sqrt(w) Z`` factorised once: the heat flow and every
    feature on the same samples and controls share it, each further right-hand side
    costs two matrix-vector products. The basis keeps the singular directions
    ``np.linalg.lstsq`` keeps (``rcond`` = machine epsilon times the larger dimension),
    so the residual is the same projection to rounding."""

    def __init__(self, Z: np.ndarray, w: np.ndarray) -> None:
        self.sw = np.sqrt(w)
        if Z.shape[1] == 0:
            self.U = np.zeros((Z.shape[0], 0))
            return
        U, sv, _vt = np.linalg.svd(Z * self.sw[:, None], full_matrices=False)
        tol = np.finfo(float).eps * max(Z.shape) * (sv[0] if sv.size else 0.0)
        self.U = U[:, sv > tol]

    def __call__(self, y: np.ndarray) -> np.ndarray:
        yw = y * self.sw
        return (yw - self.U @ (self.U.T @ yw)) / self.sw


# --------------------------------------------------------------------------- main
def _trend_columns(time_s: np.ndarray, day: np.ndarray | None) -> list[np.ndarray]:
    """A linear time trend per day, one control column each: within its day the time
    centred on the day's mean and scaled by its span, zero on the other days [-].

    The smoothed heat flow carries the model's slow errors (a warm-up the lumped nodes
    follow late); a channel that merely rises over a drive would take them without it."""
    t = np.asarray(time_s, float)
    labels = [None] if day is None else list(dict.fromkeys(day.tolist()))
    out = []
    for lab in labels:
        sel = np.ones(t.size, bool) if lab is None else day == lab
        ts = t[sel]
        span = float(np.ptp(ts)) if ts.size else 0.0
        if ts.size < 3 or span <= 0:
            continue
        col = np.zeros(t.size)
        col[sel] = (ts - ts.mean()) / span
        out.append(col)
    return out


def _near_day_end(time_s: np.ndarray, day: np.ndarray | None, edge_s: float) -> np.ndarray:
    """True on the samples within ``edge_s`` [s] of their day's last sample (:data:`EDGE_S`)."""
    t = np.asarray(time_s, float)
    out = np.zeros(t.size, bool)
    if edge_s <= 0 or t.size == 0:
        return out
    labels = [None] if day is None else list(dict.fromkeys(day.tolist()))
    for lab in labels:
        sel = np.ones(t.size, bool) if lab is None else day == lab
        ts = t[sel]
        end = np.nanmax(ts) if np.isfinite(ts).any() else np.nan
        out[sel] = ts > end - edge_s
    return out


def _coverage(x: np.ndarray, day: np.ndarray | None, days: list[str]) -> tuple[list[str], list[str]]:
    if day is None:
        return (["all"], []) if np.isfinite(x).any() else ([], ["all"])
    used = [d for d in days if np.isfinite(x[day == d]).any()]
    return used, [d for d in days if d not in used]


def _heat_to_output_first_order(capacity_J_K: float, time_constant_s: float, dt_s: float,
                                day: np.ndarray | None) -> Callable[[np.ndarray], np.ndarray]:
    """Output change [K] of a first-order node, ``C dy/dt = q - C y / tau`` (zero-order
    hold, ``y = 0`` at each day's start), as a linear map of the heat flow [W]."""
    a = float(np.exp(-dt_s / time_constant_s))
    gain = (1.0 - a) * time_constant_s / capacity_J_K
    starts = [0] if day is None else [0, *np.flatnonzero(day[1:] != day[:-1]) + 1]

    def f(q: np.ndarray) -> np.ndarray:
        y = np.zeros_like(q)
        for s0, s1 in zip(starts, [*starts[1:], q.size], strict=True):
            # y[i] = a y[i-1] + gain q[i-1], y[s0] = 0
            y[s0 + 1:s1] = signal.lfilter([gain], [1.0, -a], q[s0:s1 - 1])
        return y
    return f


def _output_drop(r: np.ndarray, dy: np.ndarray, J: np.ndarray | None,
                 cache: dict[bytes, tuple[_Projector, np.ndarray]] | None = None) -> float:
    """Relative drop of the squared output error when the term (output change ``dy``)
    joins the model with its coefficient and the existing parameters (output
    sensitivities ``J``, (N, p)) refitted: one Gauss-Newton step,
    ``((P r . P dy)^2 / |P dy|^2) / |r|^2`` with ``P`` the projection off ``J`` [-].
    ``cache`` (one per ``r`` and ``J``) keeps the projector and ``P r`` per sample mask,
    so the terms of one explanation factorise ``J`` once."""
    ok = np.isfinite(r) & np.isfinite(dy)
    if J is not None:
        ok &= np.all(np.isfinite(J), axis=1)
    r, dy = r[ok], dy[ok]
    sse = float(r @ r)
    if sse <= 0:
        return 0.0
    if J is not None and J.shape[1]:
        key = _mask_key(ok)
        if cache is None or key not in cache:
            P = _Projector(np.asarray(J, float)[ok], np.ones(r.size))
            entry = (P, P(r))
            if cache is not None:
                cache[key] = entry
        else:
            entry = cache[key]
        r, dy = entry[1], entry[0](dy)
    dd = float(dy @ dy)
    # <= 1 by Cauchy-Schwarz; the clip only takes off the rounding
    return min(float((r @ dy) ** 2 / dd / sse), 1.0) if dd > 0 else 0.0


def linear_heat_response(A_by_day: Sequence[np.ndarray], capacity_J_K: float, dt_s: float
                         ) -> Callable[[np.ndarray], np.ndarray]:
    """The model's output sensitivity to a heat flow on its measured node, as a map.

    Per day the linearised node model of view (b) (``Linearisation.A``, (T, n, n), the
    measured node first), ``d(dT)/dt = A(t) dT + e_0 q(t) / C_0``, is discretised exactly
    (zero-order hold, :func:`~thermid.ident.diagnose.disturbance.expm_batch`) and
    integrated from ``dT = 0``; the map returns the measured node's change [K] for a heat
    flow [W] over the concatenated days.

    Parameters
    ----------
    A_by_day : per day, the (T_d, n, n) Jacobians [1/s], in the order of the samples
    capacity_J_K : heat capacity of the measured node [J/K]
    dt_s : sample period [s]
    """
    trans = []
    for A in A_by_day:
        T, m, _ = A.shape
        M = np.zeros((T, 2 * m, 2 * m))
        M[:, :m, :m] = A * dt_s
        M[:, :m, m:] = np.eye(m) * dt_s
        E = expm_batch(M)
        trans.append((E[:, :m, :m].copy(), E[:, :m, m] / capacity_J_K))

    def f(q: np.ndarray) -> np.ndarray:
        out = np.zeros(q.size)
        row = 0
        for Phi, g in trans:
            x = np.zeros(Phi.shape[1])
            for k in range(Phi.shape[0]):
                out[row + k] = x[0]
                x = Phi[k] @ x + g[k] * q[row + k]
            row += Phi.shape[0]
        return out
    return f


def path_controls(effects: Iterable[Any], free_parameters: Iterable[str],
                  trajectories: Sequence[tuple[Mapping[str, np.ndarray], Mapping[str, np.ndarray],
                                               Mapping[str, np.ndarray]]],
                  node: str, dt_s: float) -> dict[str, np.ndarray]:
    """Controls for the model's own paths into ``node`` whose size the fit did not take.

    A heat effect of the model with no free parameter (a parameter-free path such as the
    supply air's ``m_dot c_p (T_sup - T_i)``, Eq. (3.4), or one whose conductance is
    fixed) gives two columns over the concatenated days: its heat flow on ``node`` along
    the fitted trajectory [W] (the path mis-sized) and that heat flow's rate of change
    [W s^-1] (the path lagging: ``q(t - tau) = q(t) - tau dq/dt`` to first order, a
    heater whose delivered air lags its outlet sensor). The existing free parameters are
    already controls through view (b)'s directions (``nuisance_W``); without these two a
    fixed path's error is credited to whatever logged signal moves with it (the heater's
    power and on-flag, which the climate control switches against the coolant's
    temperature, docs/diagnosis.md).

    Parameters
    ----------
    effects : the model's effect objects (:class:`thermid.sim.effect_base.Effect`)
    free_parameters : names of the fit's free parameters
    trajectories : per day, in the order of the samples, ``(params, temps, inputs)``:
        parameter arrays, node temperatures [degC] and inputs along the fitted
        trajectory (:class:`~thermid.ident.diagnose.disturbance.Linearisation`)
    node : the measured node
    dt_s : sample period [s]

    Returns
    -------
    dict
        ``"path:<effect>"`` [W] and ``"path_rate:<effect>"`` [W s^-1] per such effect
        whose heat flow on ``node`` varies.
    """
    free = set(free_parameters)
    out: dict[str, np.ndarray] = {}
    for e in effects:
        if e.kind != "heat" or any(p.name in free for p in e.parameters):
            continue
        parts = []
        for params, temps, inputs in trajectories:
            n_t = next(iter(temps.values())).size
            qn = e.evaluate(params, temps, inputs).get(node)
            parts.append(np.zeros(n_t) if qn is None
                         else np.broadcast_to(np.asarray(qn, float), (n_t,)).astype(float))
        q = np.concatenate(parts) if parts else np.zeros(0)
        fin = q[np.isfinite(q)]
        if fin.size < 3 or np.ptp(fin) == 0:
            continue
        out[f"path:{e.name}"] = q
        out[f"path_rate:{e.name}"] = np.concatenate(
            [np.gradient(x, dt_s) if x.size > 1 else np.zeros(x.size) for x in parts])
    return out


def explain_heat_flow(
    heat_flow_W: np.ndarray,
    heat_flow_var_W2: np.ndarray,
    time_s: np.ndarray,
    node_temp_degC: np.ndarray,
    channels: pd.DataFrame | Mapping[str, np.ndarray],
    controls: Mapping[str, np.ndarray] | None = None,
    *,
    node: str = "cabin_air",
    day: Sequence[str] | np.ndarray | None = None,
    exclude: Iterable[str] = MEASURED_OUTPUT_CHANNELS,
    library_shares: Mapping[str, float] | None = None,
    library_sign_ok: Mapping[str, bool] | None = None,
    residual_K: np.ndarray | None = None,
    heat_to_output: Callable[[np.ndarray], np.ndarray] | None = None,
    capacity_J_K: float | None = None,
    time_constant_s: float | None = None,
    output_nuisance: np.ndarray | None = None,
    alpha: float = 0.01,
    max_terms: int = 3,
    max_report: int = 20,
    lags_s: Sequence[float] = LAGS_S,
    n_lagged: int = 6,
    small_share: float = 0.3,
    sunlit_area_m2: float | None = None,
    time_trend: bool = False,
    edge_s: float = EDGE_S,
) -> Explanation:
    """Rank the logged channels and derived features that explain ``q_hat``.

    Parameters
    ----------
    heat_flow_W : (N,) estimated unknown heat flow on ``node`` [W] (view (b)'s
        ``DisturbanceEstimate.heat_flow_W``)
    heat_flow_var_W2 : (N,) its posterior variance [W^2] (``std_W ** 2``)
    time_s : (N,) sample times within each day [s]; uniform step
    node_temp_degC : (N,) the node's temperature [degC] (the measured cabin air)
    channels : every logged channel of the day(s) on the same samples (NaN allowed)
    controls : the model's existing inputs / parameter directions, name -> (N,) (any
        unit; NaN counts as 0); a constant is always added
    node : node name the heat flow enters (:data:`thermid.sim.effects.NODES`)
    day : (N,) day id per sample (coverage, lags and the error-drop model restart per day)
    exclude : channels that are never drivers
    library_shares : library candidate -> share of q_hat it explains [-] (view (b)'s
        ``DisturbanceFit.r2``)
    library_sign_ok : library candidate -> its estimate has the physical sign
    residual_K : (N,) output residual y - y_hat [K], for the predicted error drop
    heat_to_output : linear map of a heat flow on the node [W] to the output change [K]
        (the model's sensitivity, e.g. :func:`linear_heat_response` of view (b)'s
        linearisations); default a first-order node with ``capacity_J_K`` and
        ``time_constant_s`` if given
    capacity_J_K, time_constant_s : the node's capacity [J/K] and time constant [s]
    output_nuisance : (N, p) output sensitivities to the existing free parameters [K per
        parameter unit] (view (a)'s ``Sensitivities.J`` of the measured channel); the
        predicted drop then lets them refit (without: the term alone, coefficient free)
    alpha : family-wise significance level (Holm) [-]
    max_terms : most terms the stepwise regression keeps [-]
    max_report : most drivers listed [-]
    lags_s : lags tried on the ``n_lagged`` best features [s]
    n_lagged : how many of the best lag-0 features get lags tried [-]
    small_share : below this share the library's best counts as explaining little [-]
    sunlit_area_m2 : the vehicle's sunlit area, glass and opaque exterior surfaces, the
        bound of an irradiance driver's ``k`` (:func:`admissibility`) [m^2]; default
        :func:`default_sunlit_area_m2`
    time_trend : add a linear time trend per day to the controls (:func:`_trend_columns`;
        off by default, see docs/diagnosis.md, "A slow time-trend control")
    edge_s : the last samples of each day, this long, are left out of the statistics
        (:data:`EDGE_S`; the predicted drop still uses every sample) [s]
    """
    q = np.asarray(heat_flow_W, float)
    var = np.asarray(heat_flow_var_W2, float)
    t = np.asarray(time_s, float)
    tn = np.asarray(node_temp_degC, float)
    n = q.size
    if node not in NODES:
        raise ConfigError(f"explain_heat_flow: node {node!r} is not one of {NODES}")
    for nm, a in (("heat_flow_var_W2", var), ("time_s", t), ("node_temp_degC", tn)):
        if a.shape != (n,):
            raise ConfigError(f"explain_heat_flow: {nm} has shape {a.shape}, heat_flow_W has ({n},)")
    ch = {c: np.asarray(channels[c], float) for c in channels
          if c not in ("time_s", "time_utc") and np.issubdtype(np.asarray(channels[c]).dtype, np.number)}
    for c, a in ch.items():
        if a.shape != (n,):
            raise ConfigError(f"explain_heat_flow: channel {c} has {a.size} samples, heat_flow_W {n}")
    dayv = None if day is None else np.asarray(day).astype(str)
    days = [] if dayv is None else list(dict.fromkeys(dayv.tolist()))
    dts = np.diff(t)
    dt = float(np.median(dts[dts > 0])) if np.any(dts > 0) else 1.0
    w = 1.0 / np.maximum(np.where(np.isfinite(var), var, np.inf), 1e-12)
    base_ok = np.isfinite(q) & np.isfinite(tn) & (w > 0) & ~_near_day_end(t, dayv, edge_s)
    area = default_sunlit_area_m2() if sunlit_area_m2 is None else float(sunlit_area_m2)
    Zc = [np.ones(n)] + [np.nan_to_num(np.asarray(v, float)) for v in (controls or {}).values()]
    if time_trend:
        Zc += _trend_columns(t, dayv)
    Z = np.column_stack(Zc)
    projectors: dict[tuple[bytes, tuple[str, ...]], tuple[_Projector, np.ndarray]] = {}

    def project(ok: np.ndarray, extra: list[np.ndarray], extra_key: tuple[str, ...]
                ) -> tuple[_Projector, np.ndarray]:
        """The projector off the controls (and ``extra``) on the samples ``ok`` and the
        heat flow's residual there, computed once per (samples, controls)."""
        key = (_mask_key(ok), extra_key)
        if key not in projectors:
            Zk = np.column_stack([Z[ok]] + [e[ok][:, None] for e in extra]) if extra else Z[ok]
            P = _Projector(Zk, w[ok])
            projectors[key] = (P, P(q[ok]))
        return projectors[key]
    specs = derived_features(ch, exclude=exclude)
    coverage = {c: dict(zip(("days_used", "days_missing"), _coverage(ch[c], dayv, days), strict=True))
                for c in sorted({s.channel for s in specs} & set(ch))}

    def evaluate(spec: FeatureSpec, extra: list[np.ndarray], extra_key: tuple[str, ...] = ()
                 ) -> tuple[Driver, np.ndarray] | None:
        f = feature_values(spec, ch, tn, dt_s=dt, day=dayv)
        ok = base_ok & np.isfinite(f)
        n_ctrl = Z.shape[1] + len(extra)
        if ok.sum() < max(30, n_ctrl + 5):
            return None
        P, qr = project(ok, extra, extra_key)
        fr = P(f[ok])
        sw = P.sw
        ff = float(np.sum((fr * sw) ** 2))
        qq = float(np.sum((qr * sw) ** 2))
        if ff <= 1e-12 * max(float(np.sum((f[ok] * sw) ** 2)), 1e-300) or qq <= 0:
            return None
        qf = float(np.sum(w[ok] * qr * fr))
        r = qf / np.sqrt(ff * qq)
        k = qf / ff
        # Bartlett on the fit's residual (under the null the same as on q): a slow driver
        # in q would otherwise count against its own significance
        neff = effective_sample_size((qr - k * fr) * sw, fr * sw)
        dof = max(neff - n_ctrl - 1, 1.0)
        tstat = r * np.sqrt(dof / max(1.0 - r * r, 1e-12))
        p = float(2.0 * stats.t.sf(abs(tstat), dof))
        resid_var = (qq - qf * qf / ff) / max(ok.sum() - n_ctrl - 1, 1)
        se = float(np.sqrt(resid_var / ff * ok.sum() / neff))
        tq = float(stats.t.ppf(0.975, dof))
        share = float(r * r)
        sgn = spec.expected_sign()
        used, missing = _coverage(f, dayv, days)
        k_day = {}
        if dayv is not None:
            dk = dayv[ok]
            for dd in used:
                sel = dk == dd
                fd = float(np.sum(w[ok][sel] * fr[sel] ** 2))
                if sel.sum() >= 10 and fd > 1e-9 * ff:
                    k_day[dd] = float(np.sum(w[ok][sel] * qr[sel] * fr[sel]) / fd)
        d = Driver(spec.name, spec.kind, spec.channel, spec.power, spec.lag_s,
                   spec.form("T_" + node), float(r), p, int(ok.sum()), float(neff), share, float(k),
                   spec.unit_of_k(_unit(spec.channel)), (float(k - tq * se), float(k + tq * se)), sgn,
                   bool(sgn == 0 or np.sign(k) == sgn), days_used=used, days_missing=missing,
                   k_by_day=k_day, threshold=spec.threshold,
                   inadmissible_reason=admissibility(spec, float(k), sunlit_area_m2=area))
        return d, f

    lag0 = [x for x in (evaluate(s, []) for s in specs) if x is not None]
    lag0.sort(key=lambda df: -abs(df[0].partial_r))
    cands: list[tuple[Driver, np.ndarray]] = list(lag0)
    for d, _f in lag0[:n_lagged]:
        for L in lags_s:
            if L <= 0 or L >= 0.25 * n * dt:
                continue
            x = evaluate(FeatureSpec(d.kind, d.channel, d.power, float(L), d.threshold), [])
            if x is not None:
                cands.append(x)
    m = max(len(cands), 1)
    # Holm over every feature tried
    order = np.argsort([c[0].p_value for c in cands])
    for rank, i in enumerate(order):
        cands[i][0].p_value = float(min(1.0, cands[i][0].p_value * (m - rank)))
    prev = 0.0
    for i in order:
        prev = max(prev, cands[i][0].p_value)
        cands[i][0].p_value = prev
    for d, _f in cands:
        d.significant = bool(d.p_value < alpha and d.admissible and d.consistent)
    # best lag and speed threshold per (kind, channel, power): a lag or a threshold must
    # leave 5 % less unexplained variance than the plain form
    best: dict[tuple, tuple[Driver, np.ndarray]] = {}
    for d, f in sorted(cands, key=lambda df: (df[0].lag_s, df[0].threshold)):
        key = (d.kind, d.channel, d.power)
        if key not in best or (1.0 - d.partial_r ** 2) < LAG_GAIN * (1.0 - best[key][0].partial_r ** 2):
            best[key] = (d, f)
    ranked = sorted(best.values(), key=lambda df: (not df[0].admissible, -round(abs(df[0].partial_r), 9),
                                                   KIND_ORDER.index(df[0].kind)))
    # stepwise
    selected: list[tuple[Driver, np.ndarray]] = []
    # forward selection over every admissible feature: a driver masked by another
    # (its residual carries the other's slow course) is tested again given the first
    pool = [x for x in ranked if x[0].admissible]
    while pool and len(selected) < max_terms:
        extra = [np.nan_to_num(f) for _d, f in selected]
        extra_key = tuple(d.feature for d, _f in selected)
        trial = []
        for d, _f in pool:
            x = evaluate(d.spec, extra, extra_key)
            if x is None:
                continue
            # p of the conditional test, Holm-corrected over the features tried
            x[0].p_value = float(min(1.0, x[0].p_value * m))
            if x[0].p_value < alpha and x[0].admissible and x[0].consistent:
                trial.append(x)
        if not trial:
            break
        trial.sort(key=lambda df: (-round(abs(df[0].partial_r), 9), KIND_ORDER.index(df[0].kind)))
        pick = _preferred_form(trial[0], trial)
        chosen = next(d for d, _f in pool if d.feature == pick[0].feature)
        chosen.significant = True  # significant given the terms selected before it
        selected.append((chosen, pick[1]))
        pool = [x for x in pool if x[0].channel != pick[0].channel]
    # predicted drop of the squared output error
    h2o = heat_to_output
    if h2o is None and capacity_J_K and time_constant_s:
        h2o = _heat_to_output_first_order(float(capacity_J_K), float(time_constant_s), dt, dayv)
    reported = {id(d) for d, _f in ranked[:max_report]} | {id(d) for d, _f in selected}
    drop_cache: dict[bytes, tuple[_Projector, np.ndarray]] = {}
    for d, f in list(best.values()):
        if id(d) not in reported:
            continue
        if residual_K is not None and h2o is not None:
            d.predicted_drop = _output_drop(np.asarray(residual_K, float), h2o(d.k * np.nan_to_num(f)),
                                            output_nuisance, drop_cache)
            d.drop_method = ("output sensitivity to a unit heat flow, the existing parameters refitted"
                             if output_nuisance is not None else "output sensitivity to a unit heat flow")
        else:
            d.predicted_drop = d.share
            d.drop_method = "share of the smoothed heat flow removed (no output sensitivity given)"
    drivers = [d for d, _f in ranked[:max_report]]
    structural = [d for d, _f in selected if is_structural(d.spec)]
    answer = next((d for d, _f in selected if not is_structural(d.spec)), None)
    lib_best = None
    if library_shares:
        ok_lib = {k: v for k, v in library_shares.items() if (library_sign_ok or {}).get(k, True)}
        if ok_lib:
            nm = max(ok_lib, key=lambda k: ok_lib[k])
            lib_best = (nm, float(ok_lib[nm]))
    combined = sorted(
        [{"source": "library", "name": k, "share": float(v),
          "sign_ok": bool((library_sign_ok or {}).get(k, True)),
          "admissible": bool((library_sign_ok or {}).get(k, True))} for k, v in (library_shares or {}).items()]
        + [{"source": "data", "name": d.feature, "form": d.form, "share": d.share, "sign_ok": d.sign_ok,
            "admissible": d.admissible, "inadmissible_reason": d.inadmissible_reason,
            "significant": d.significant} for d in drivers],
        # shares equal to rounding (one feature a control's shift of another) keep the
        # drivers' order, which prefers the physical forms
        key=lambda e: (not e["admissible"], -round(e["share"], 9)))
    wrong_lib = sorted(k for k, ok in (library_sign_ok or {}).items() if not ok and k in (library_shares or {}))
    rms = float(np.sqrt(np.mean(q[base_ok] ** 2))) if base_ok.any() else 0.0
    ex = Explanation(node, int(base_ok.sum()), rms, drivers, [d for d, _f in selected], answer, lib_best,
                     combined, coverage, "", wrong_library=wrong_lib, small_share=small_share,
                     structural=structural, sunlit_area_m2=area)
    ex.verdict = verdict_text(ex)
    return ex


def _preferred_form(pick: tuple[Driver, np.ndarray], trial: Sequence[tuple[Driver, np.ndarray]]
                    ) -> tuple[Driver, np.ndarray]:
    """The form physics prefers for the channel of ``pick`` (:data:`KIND_ORDER`: a
    temperature's difference to the node, the path a heat flow into the node follows,
    before its difference to the ambient): another significant form of the same channel
    earlier in that order is taken unless ``pick`` leaves :data:`LAG_GAIN` or less of its
    unexplained variance, as a lag or a speed threshold must."""
    d0 = pick[0]
    rank = KIND_ORDER.index(d0.kind)
    better = [x for x in trial if x[0].channel == d0.channel and KIND_ORDER.index(x[0].kind) < rank
              and (1.0 - d0.partial_r ** 2) >= LAG_GAIN * (1.0 - x[0].partial_r ** 2)]
    if not better:
        return pick
    return min(better, key=lambda x: (KIND_ORDER.index(x[0].kind), -abs(x[0].partial_r)))


def is_structural(spec: FeatureSpec) -> bool:
    """The feature is a path the 3-node model already has (:data:`STRUCTURAL_PATHS`): a
    difference between an ambient-type temperature (the ambient air the shell conducts
    to, the sky it radiates to) or the supply air and the node or the ambient. A heat
    flow that follows it says that path of the model is mis-sized (a multi-layer shell,
    a thermal bridge the lumped walls cannot follow, a heater whose delivered air lags),
    not that an effect is missing."""
    return spec.kind in ("diff", "diff_ambient") and spec.channel in STRUCTURAL_PATHS


_PATH_WORDS = {"shell path": "exterior conduction and sky radiation through the lumped walls",
               "supply-air path": "the supply air's m_dot c_p (T_supply - T_air)"}


def _structure_sentence(node: str, terms: list[Driver]) -> str:
    out = []
    for path in dict.fromkeys(STRUCTURAL_PATHS[d.channel] for d in terms):
        d = next(x for x in terms if STRUCTURAL_PATHS[x.channel] == path)
        out.append(f"The model's {path} is mis-sized: the unknown heat flow on {node} follows {d.form} "
                   f"({_fmt_k(d)}, partial r {d.partial_r:.2f}), a path the model already has "
                   f"({_PATH_WORDS[path]}); that is the model's own structure, not a missing effect.")
    return " ".join(out)


def verdict_text(ex: Explanation) -> str:
    """The words of an explanation's verdict (again after its answer's predicted drop is
    refined)."""
    text = _verdict(ex.node, ex.answer, ex.drivers, ex.library_best, ex.wrong_library, ex.small_share)
    if not ex.structural:
        return text
    text = text.replace("No logged signal explains", "Beyond the model's own paths, no logged signal explains")
    return _structure_sentence(ex.node, ex.structural) + " " + text


def _fmt_k(d: Driver) -> str:
    return f"k = {d.k:.4g} {d.k_unit} (95 % {d.k_ci95[0]:.4g} .. {d.k_ci95[1]:.4g})"


PREDICTION_TOLERANCE = 0.25
"""Relative error of a refined predicted drop against the drop a full refit realises, the
bound the testbench checks (docs/diagnosis.md, "Beyond the library") [-]."""


REFIT_K_RATIO = 2.0
"""Factor between the refined prediction's refit coefficient and the diagnosed ``k``
beyond which the verdict says that the model's own error on the fit days follows the
driver too (the 95 % interval of ``k`` is the heat flow's, narrower than a refit moves it
on every testbench case: ram-air 0.0354 -> 0.0317, defrost 245 -> 174 W, powertrain
7.03 -> 1.74 W/K) [-]."""


ABSORBED_DROP = 0.005
"""Below this refined predicted drop the existing parameters already take the named term's
heat on the fit days (the refit moves its coefficient to about zero), and the verdict says
so [-]."""


def _how_predicted(d: Driver) -> str:
    """How good the predicted drop is, in words."""
    if d.drop_method.startswith("gauss_newton") and d.predicted_drop < ABSORBED_DROP:
        return (f" (Gauss-Newton refit of the effect with the existing parameters, as the library's; "
                f"one-step linear {d.linear_drop:.0%}): on these days the existing parameters already "
                f"take its heat, a refit moves its coefficient to about zero; the unknown heat flow "
                f"names it, the output error of these days cannot confirm it")
    if d.drop_method.startswith("gauss_newton"):
        text = (f" (Gauss-Newton refit of the effect with the existing parameters, as the library's; "
                f"one-step linear {d.linear_drop:.0%}; on the testbench within "
                f"{PREDICTION_TOLERANCE:.0%} of the drop a full refit realises)")
        if d.refit_confounded:
            text += (f". That refit takes k to {d.k_refit:.4g} {d.k_unit} ({d.k_refit / d.k:.0%} of it): "
                     f"on these days the model's own error follows {d.channel} too, and a refit splits "
                     f"the heat between the new term and the existing parameters; the unknown heat flow "
                     f"sizes the term, a refit of the effect file on these days will not")
        return text
    if d.drop_method.startswith("output sensitivity"):
        return " (one-step linear: it underrates what a refit with the existing parameters realises)"
    return ""


def _verdict(node: str, answer: Driver | None, drivers: list[Driver], lib_best: tuple[str, float] | None,
             wrong_lib: list[str], small_share: float) -> str:
    parts = []
    if wrong_lib:
        parts.append(f"Library candidates with the wrong sign are not an answer: {', '.join(wrong_lib)}.")
    lib_small = lib_best is None or lib_best[1] < small_share
    if answer is None:
        best = next((d for d in drivers if d.admissible), None)
        head = f"No logged signal explains the unknown heat flow on {node} significantly"
        parts.append(head + (f" (closest: {best.form}, partial r {best.partial_r:.2f}, p {best.p_value:.2g})."
                             if best else "."))
        if lib_best is not None:
            parts.append(f"The library's best, {lib_best[0]}, explains {lib_best[1]:.0%}"
                         + ("; most of the unknown heat flow is unexplained." if lib_small else "."))
        return " ".join(parts)
    cover = (f" (logged on {len(answer.days_used)} of {len(answer.days_used) + len(answer.days_missing)} days; "
             f"missing on {', '.join(answer.days_missing)})" if answer.days_missing else "")
    follows = (f"It follows {answer.channel}{cover}: {answer.form}, {_fmt_k(answer)}, partial r "
               f"{answer.partial_r:.2f}, {answer.share:.0%} of the heat flow; adding it is predicted to cut "
               f"the squared output error by {answer.predicted_drop:.0%}{_how_predicted(answer)}.")
    if lib_best is not None and not lib_small and lib_best[1] >= answer.share:
        parts.append(f"The library candidate {lib_best[0]} explains {lib_best[1]:.0%} of the unknown heat flow "
                     f"on {node}. Beyond it: " + follows)
    elif lib_best is not None and not lib_small:
        parts.append(f"The library candidate {lib_best[0]} explains {lib_best[1]:.0%} of the unknown heat flow "
                     f"on {node}; a form outside the library explains more. " + follows)
    elif lib_best is not None:
        parts.append(f"The library's best candidate, {lib_best[0]}, explains only {lib_best[1]:.0%} of the "
                     f"unknown heat flow on {node}; most of it is unexplained by the library. " + follows)
    else:
        parts.append(f"The unknown heat flow on {node} is explained by a signal outside the library. " + follows)
    return " ".join(parts)


# --------------------------------------------------------------------------- effect files
def proposal_from_driver(driver: Driver, node: str = "cabin_air", name: str | None = None) -> EffectProposal:
    """An :class:`EffectProposal` from a driver (lag dropped: effects have no memory).

    The bounds of ``k``: ``[0, max(3 |k|, 2 ci_hi)]`` for a form that needs ``k > 0``,
    ``+-max(3 |k|, 2 |ci|)`` otherwise.

    Raises
    ------
    EffectError
        For a driver whose ``k`` is physically impossible (:func:`admissibility`: the wrong
        sign for its physics, or beyond its bound).
    """
    if not driver.admissible:
        why = driver.inadmissible_reason or f"k = {driver.k:.4g} has the wrong sign for {driver.form}"
        raise EffectError(f"driver {driver.feature}: {why}; it is not a physical effect")
    spec = FeatureSpec(driver.kind, driver.channel, driver.power, 0.0, driver.threshold)
    span = max(3.0 * abs(driver.k), 2.0 * max(abs(driver.k_ci95[0]), abs(driver.k_ci95[1])), 1e-9)
    bounds = (0.0, span) if spec.expected_sign() > 0 else (-span, span)
    key = json.dumps({"spec": asdict(spec), "k": round(driver.k, 9), "node": node}, sort_keys=True)
    slug = "".join(ch if ch.isalnum() else "_" for ch in f"{spec.kind}_{spec.channel}").strip("_")
    nm = name or f"explained_{slug}_{hashlib.sha256(key.encode()).hexdigest()[:6]}"
    inputs = tuple(dict.fromkeys(
        ([driver.channel] if driver.channel != "engine_on" or spec.kind != "flag" else ["engine_speed_rpm"])
        + ([AMBIENT] if spec.kind in ("diff_ambient", "speed_ambient", "flow_ambient") else [])))
    note = (f"from {driver.feature}: partial r {driver.partial_r:.3f}, share {driver.share:.3f}, "
            f"95 % {driver.k_ci95[0]:.4g} .. {driver.k_ci95[1]:.4g}"
            + (f"; best lag {driver.lag_s:g} s, written without lag" if driver.lag_s else ""))
    return EffectProposal(nm, node, spec, float(driver.k), driver.k_unit, bounds, driver.k_ci95,
                          f"k_{nm}", spec.form("T_" + node), inputs, note)


_FEATURE_CODE = {
    "diff": "c = u[{ch!r}]\n    f = np.where(np.isfinite(c), c - x[{node!r}], 0.0)",
    "diff_ambient": "c = u[{ch!r}]\n    a = u[{amb!r}]\n    f = np.where(np.isfinite(c) & np.isfinite(a), c - a, 0.0)",
    "speed_ambient": "c = np.abs(u[{ch!r}]) ** {power!r} * (np.abs(u[{ch!r}]) > {thr!r})\n"
                     "    f = c * (u[{amb!r}] - x[{node!r}])\n"
                     "    f = np.where(np.isfinite(f), f, 0.0)",
    "flow_ambient": "f = u[{ch!r}] * (u[{amb!r}] - x[{node!r}])\n    f = np.where(np.isfinite(f), f, 0.0)",
    "speed": "f = np.abs(u[{ch!r}]) ** {power!r}\n    f = np.where(np.isfinite(f), f, 0.0)",
    "flag": "c = u[{ch!r}]\n    f = np.where(np.isfinite(c), (c > 0.5).astype(float), 0.0)",
    "raw": "c = u[{ch!r}]\n    f = np.where(np.isfinite(c), c, 0.0)",
}
_ENGINE_FLAG_CODE = ("c = u['engine_speed_rpm']\n"
                     "    f = np.where(np.isfinite(c), (c > {rpm!r}).astype(float), 0.0)")

_TEMPLATE = '''"""Plug-in effect proposed by thermid's diagnosis (thermid.ident.diagnose.explain).

{form}, k [{unit}] free, starting at the estimate.
{note}
A logged channel's NaN (not logged on a day) gives no heat.
Load with ``thermid extend --effect-file <this file>`` or
``thermid.sim.effects.load_effect_file``.
"""

import numpy as np

from thermid.sim.effects import Effect, register_effect
from thermid.sim.parameters import Parameter


def _heat_flow(p, x, u):
    {code}
    return {{{node!r}: p[{param!r}] * f}}


register_effect(Effect(
    {name!r}, {description!r}, {node!r}, inputs={inputs!r},
    parameters=(Parameter({param!r}, {k!r}, {unit!r}, {lo!r}, {hi!r},
                          description={pdesc!r}),),
    heat_flow=_heat_flow, sign={sign!r}, form={form!r}, equation="data-driven (diagnosis)",
))
'''


def effect_file_text(proposal: EffectProposal) -> str:
    """The Python source of the plug-in effect file of ``proposal``."""
    s = proposal.spec
    if s.kind == "flag" and s.channel == "engine_on" and "engine_on" not in proposal.inputs:
        code = _ENGINE_FLAG_CODE.format(rpm=ENGINE_ON_RPM)
    else:
        code = _FEATURE_CODE[s.kind].format(ch=s.channel, node=proposal.node, amb=AMBIENT, power=float(s.power),
                                            thr=float(s.threshold))
    return _TEMPLATE.format(
        form=proposal.form, unit=proposal.k_unit, note=proposal.note, code=code, node=proposal.node,
        param=proposal.parameter, name=proposal.name,
        description=f"data-driven: {proposal.form}", inputs=tuple(proposal.inputs), k=float(proposal.k),
        lo=float(proposal.k_bounds[0]), hi=float(proposal.k_bounds[1]),
        pdesc=f"coefficient of {proposal.form} (95 % {proposal.k_ci95[0]:.4g} .. {proposal.k_ci95[1]:.4g})",
        sign=int(np.sign(proposal.k)) if s.expected_sign() == 0 else 1)


def write_effect_file(proposal: EffectProposal, path: str | Path, *,
                      channels: pd.DataFrame | Mapping[str, np.ndarray] | None = None,
                      node_temp_degC: np.ndarray | None = None, atol_W: float = 1e-9) -> Path:
    """Write ``proposal`` as a plug-in effect file and check that it loads.

    With ``channels`` and ``node_temp_degC`` the loaded effect is also evaluated on the
    data and must give the proposal's heat flow to ``atol_W``.

    Parameters
    ----------
    proposal : the proposal
    path : file to write (atomically)
    channels : logged channels (for the check) [channel units]
    node_temp_degC : the node's temperature (for the check) [degC]
    atol_W : tolerance of the check [W]

    Raises
    ------
    EffectError
        If the file does not load as exactly one effect or gives another heat flow.
    """
    p = atomic_write_text(Path(path), effect_file_text(proposal))
    return check_effect_file(proposal, p, channels=channels, node_temp_degC=node_temp_degC, atol_W=atol_W)


def check_effect_file(proposal: EffectProposal, path: str | Path, *,
                      channels: pd.DataFrame | Mapping[str, np.ndarray] | None = None,
                      node_temp_degC: np.ndarray | None = None, atol_W: float = 1e-9) -> Path:
    """Load an effect file and check it registers ``proposal.name`` and, with data, gives
    the proposal's heat flow to ``atol_W`` [W] (arguments as :func:`write_effect_file`).

    Raises
    ------
    EffectError
        If the file does not load as exactly that effect or gives another heat flow.
    """
    p = Path(path)
    effs = load_effect_file(p)
    if [e.name for e in effs] != [proposal.name]:
        raise EffectError(f"effect file {p}: registered {[e.name for e in effs]}, expected [{proposal.name}]")
    if channels is not None and node_temp_degC is not None:
        eff = effs[0]
        tn = np.asarray(node_temp_degC, float)
        u = {c: np.asarray(channels[c], float) for c in eff.inputs}
        k = {q.name: np.full(tn.size, float(q.value)) for q in eff.parameters}
        got = eff.evaluate(k, {proposal.node: tn}, u)
        want = proposal.heat_flow_W({c: np.asarray(channels[c], float) for c in channels
                                     if c in eff.inputs or c == AMBIENT}, tn)
        err = float(np.max(np.abs(np.asarray(got[proposal.node]) - want))) if tn.size else 0.0
        if err > atol_W:
            raise EffectError(f"effect file {p}: heat flow differs from the proposal by {err:.3g} W "
                              f"(> {atol_W:g} W)")
    return p
