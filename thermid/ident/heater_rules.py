"""Recovery of the cabin electric heater rules from CAN data (thesis §3.4, §4.6, §5.1).

The §3.4 controller (:func:`thermid.sim.controls.heat_mode_next`) switches on coolant
temperature thresholds: in a cold start the heater heats alone (engine on) until the
coolant reaches ``T_heater_alone_off`` (60 degC); the engine runs until ``P1`` (65 degC)
and stops; the coolant alone heats the cabin down to ``P2`` (52 degC), where the heater
comes on at a reduced power; at ``P3`` (49 degC) the engine restarts (Table 5.1). Below
the ambient threshold (35 degF or 15 degF) the engine assists; above it the heater works
alone.

:func:`recover_heater_rules` finds the switching events in the measured heater power
(``heater_power_W``), engine speed (``engine_speed_rpm``) and coolant temperature
(``coolant_temp_degC``) of charge-depleting drives:

* heater on -> off with the engine running, after a cold start: ``T_heater_alone_off``
* engine on -> off: ``P1``
* heater off -> on with the engine off: ``P2``
* engine off -> on after the heater supplemented the coolant: ``P3``

Each event gives the coolant temperature at the switch (the controller acts on the first
sample past the threshold, so the threshold lies between the two samples around it):
a straight line is fitted by least squares to up to ``window_s`` samples before the
switch, within the run where the engine and heater states stay as they are, and
evaluated half-way between the two samples (:func:`switch_temperature`). Averaging over the window keeps the sensor noise
(~0.2 K) from moving the estimate by more than a few hundredths of a kelvin, which
matters: the end-of-drive heater energy can hinge on whether one more supplement cycle
fits into the drive. On a coarse sensor quantum (the ECM's 1 degC: readings repeat) the
midpoint of the two samples around the switch is used instead; the estimate is then no
finer than the quantum. The threshold is
the median over events with a seeded bootstrap 95 % interval. Heater power levels are the
median power while heating alone with the engine on at saturation (maximum) and while
supplementing with the engine off (reduced). The ambient threshold is bracketed by the
warmest day with engine-assisted heating and the coldest day without.

:func:`predict_heater_energy` runs the integrated model with the recovered rules over a
held-out drive and compares the cumulative heater energy with the measured one
(Fig. 4.11).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from thermid.errors import ConfigError, FitError
from thermid.ident.base import Fitter
from thermid.ident.coolant import ENGINE_ON_RPM, HEATER_ON_W, day_time_s
from thermid.ident.days import Day
from thermid.ident.results import SCHEMA_VERSION, FitResult, code_version
from thermid.sim.blower import BlowerCurve
from thermid.sim.layout import ALL_PARAMETERS
from thermid.sim.model import VehicleModel
from thermid.sim.parameters import Parameter, ParameterSet
from thermid.sim.powertrain import battery_power_W, traction_power_W, vehicle_params
from thermid.sim.solar import cloudy_sky_temperature_degC, sky_temperature_degC

HEATER_SCENARIOS: tuple[str, ...] = ("cold_mtudc",)
"""Manifest scenarios of charge-depleting cold drives used for the heater rules."""
RULE_NAMES = ("T_heater_alone_off_degC", "P1_degC", "P2_degC", "P3_degC", "P_heater_max_W",
              "P_heater_reduced_W", "T_assist_threshold_degC")
SOC_CD_MARGIN = 0.02
"""A sample is charge depleting when SOC > soc_cs + this [-]."""


@dataclass(frozen=True)
class RuleEstimate:
    """One recovered threshold or power level.

    Attributes
    ----------
    name : controller parameter name (:data:`thermid.sim.controls.CONTROL_PARAMETERS`)
    value : estimate [unit]
    ci95 : (low, high) 95 % interval [unit], ``None`` if it could not be computed
    n_events : number of events or days behind the estimate [-]
    unit : unit
    method : how it was obtained
    events : the per-event values [unit]
    """

    name: str
    value: float
    ci95: tuple[float, float] | None
    n_events: int
    unit: str
    method: str
    events: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"name": self.name, "value": self.value, "ci95": list(self.ci95) if self.ci95 else None,
                "n_events": self.n_events, "unit": self.unit, "method": self.method,
                "events": list(self.events)}


@dataclass
class HeaterRules:
    """The recovered §3.4 rules.

    Attributes
    ----------
    estimates : parameter name -> :class:`RuleEstimate`
    days : day ids used
    warnings : rules that could not be recovered (kept at the default) and why
    heldout : day_id -> ``{measured_J, predicted_J, error_percent}`` (filled by validation)
    """

    estimates: dict[str, RuleEstimate]
    days: list[str]
    warnings: list[str] = field(default_factory=list)
    heldout: dict[str, dict[str, float]] = field(default_factory=dict)

    def values(self) -> dict[str, float]:
        """Parameter name -> value, for ``VehicleModel.simulate(params=...)`` [their units]."""
        return {n: e.value for n, e in self.estimates.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (``kind = thermid.heater_rules``)."""
        return {"schema_version": SCHEMA_VERSION, "kind": "thermid.heater_rules",
                "reference": "thesis §3.4, §4.6, Table 5.1, Fig. 4.11",
                "code_version": code_version(),
                "parameters": [self.estimates[n].to_dict() for n in RULE_NAMES if n in self.estimates],
                "days": [{"id": d, "hash": None} for d in self.days], "warnings": list(self.warnings),
                "metrics": {"heldout": self.heldout}}

    def report(self) -> str:
        """Readable table of the rules and the held-out energy errors."""
        lines = ["[[Heater rules]] (thesis §3.4, Table 5.1)"]
        for n in RULE_NAMES:
            e = self.estimates.get(n)
            if e is None:
                continue
            ci = f"[{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]" if e.ci95 else "(no interval)"
            lines.append(f"    {n:26s} = {e.value:9.4g} {e.unit:5s} {ci}  n = {e.n_events}  ({e.method})")
        if self.warnings:
            lines.append("[[Warnings]]")
            lines += [f"    {w}" for w in self.warnings]
        if self.heldout:
            lines.append("[[Held-out cumulative heater energy]] (Fig. 4.11)")
            for d, m in self.heldout.items():
                lines.append(f"    {d}: measured {m['measured_J'] / 3.6e6:.4f} kWh, predicted "
                             f"{m['predicted_J'] / 3.6e6:.4f} kWh, error {m['error_percent']:+.2f} %")
        return "\n".join(lines)


def _bootstrap_median(x: np.ndarray, rng: np.random.Generator, n_boot: int = 2000) -> tuple[float, float] | None:
    if x.size < 2:
        return None
    b = np.median(rng.choice(x, size=(n_boot, x.size), replace=True), axis=1)
    return float(np.percentile(b, 2.5)), float(np.percentile(b, 97.5))


def _estimate(name: str, ev: list[float], brackets: list[tuple[float, float]], unit: str,
              method: str, rng: np.random.Generator) -> RuleEstimate | None:
    if not ev:
        return None
    x = np.asarray(ev, dtype=float)
    ci = _bootstrap_median(x, rng)
    if ci is None or ci[0] == ci[1]:
        lo = min(b[0] for b in brackets)
        hi = max(b[1] for b in brackets)
        ci = (min(lo, float(np.median(x))), max(hi, float(np.median(x))))
    return RuleEstimate(name, float(np.median(x)), ci, int(x.size), unit, method, tuple(map(float, x)))


def switch_temperature(tc: np.ndarray, k: int, state: np.ndarray, window_s: int = 20) -> float:
    """Coolant temperature at a switch between samples ``k - 1`` and ``k`` [degC].

    A straight line is fitted by least squares to up to ``window_s`` samples before the
    switch (the run where ``state`` -- the engine and heater state code -- keeps its value
    at ``k - 1``: one smooth mode of the controller) and evaluated at ``k - 1/2``. Only the
    side before the switch is used: after it the coolant turns (engine start or stop),
    which a line does not follow. With fewer than 3 samples in the run, or when the
    readings in the window repeat exactly (fewer than 3/4 distinct values: a coarse
    quantum such as the ECM's 1 degC, where a line follows the staircase, not the
    temperature), it is the midpoint of samples ``k - 1`` and ``k``.

    Parameters
    ----------
    tc : coolant temperature (T,) [degC], no NaN
    k : first sample after the switch
    state : state code per sample (T,)
    window_s : samples used at most [samples of the 1 Hz grid]
    """
    lo = k - 1
    while lo - 1 >= max(k - 1 - window_s, 0) and state[lo - 1] == state[k - 1]:
        lo -= 1
    if k - lo < 3:
        return 0.5 * float(tc[k - 1] + tc[k])
    if np.unique(tc[lo:k]).size < 0.75 * (k - lo):
        # readings repeat exactly: a coarse quantum (the ECM's 1 degC), the line would
        # follow the staircase; the two samples around the switch bracket the threshold
        return 0.5 * float(tc[k - 1] + tc[k])
    j = np.arange(lo, k, dtype=float) - (k - 0.5)
    slope, icpt = np.polyfit(j, tc[lo:k], 1)
    return float(icpt)


def day_events(day: pd.DataFrame, *, soc_cs: float | None = None,
               window_s: int = 20) -> dict[str, list[tuple[float, float, float]]]:
    """Switching events of one drive, as (estimate, before, after) coolant temperatures
    [degC]: the :func:`switch_temperature` estimate and the samples around the switch.

    Keys ``alone_off``, ``P1``, ``P2``, ``P3``; only charge-depleting samples count.
    ``window_s`` is the regression window per side [samples].
    """
    soc_cs = float(ALL_PARAMETERS["soc_cs"].value) if soc_cs is None else soc_cs
    tc = pd.to_numeric(day["coolant_temp_degC"], errors="coerce").interpolate(limit_direction="both").to_numpy(float)
    eng = pd.to_numeric(day["engine_speed_rpm"], errors="coerce").fillna(0).to_numpy(float) > ENGINE_ON_RPM
    heat = pd.to_numeric(day["heater_power_W"], errors="coerce").fillna(0).to_numpy(float) > HEATER_ON_W
    soc = (pd.to_numeric(day["soc_frac"], errors="coerce").interpolate(limit_direction="both").to_numpy(float)
           if "soc_frac" in day.columns else np.ones(len(day)))
    cd = soc > soc_cs + SOC_CD_MARGIN
    state = eng.astype(int) * 2 + heat.astype(int)
    out: dict[str, list[tuple[float, float, float]]] = {"alone_off": [], "P1": [], "P2": [], "P3": []}
    started_cold = bool(eng[0] and heat[0] and cd[0])  # the drive begins with a cold start
    for k in range(1, len(day)):
        if not cd[k] or state[k] == state[k - 1]:
            continue
        ev = (switch_temperature(tc, k, state, window_s), tc[k - 1], tc[k])
        if eng[k] and not eng[k - 1]:
            supplemented = heat[max(k - 10, 0):k].any() and not eng[max(k - 10, 0):k].any()
            if supplemented and k > 30:
                out["P3"].append(ev)
            elif heat[k]:
                started_cold = True
        if eng[k] and eng[k - 1] and heat[k - 1] and not heat[k] and started_cold:
            out["alone_off"].append(ev)
            started_cold = False
        if eng[k - 1] and not eng[k]:
            out["P1"].append(ev)
        if not eng[k] and not eng[k - 1] and heat[k] and not heat[k - 1]:
            out["P2"].append(ev)
    return out


def recover_heater_rules(days: Mapping[str, pd.DataFrame], *, seed: int = 0,
                         soc_cs: float | None = None) -> HeaterRules:
    """Recover the §3.4 thresholds and power levels from charge-depleting drives.

    Parameters
    ----------
    days : day_id -> fused day table with ``heater_power_W``, ``coolant_temp_degC``,
        ``engine_speed_rpm``, ``ambient_temp_degC`` (and ``soc_frac``)
    seed : seed of the bootstrap intervals
    soc_cs : charge-sustaining SOC [-] (default the simulator's 0.17)

    Returns
    -------
    :class:`HeaterRules`; rules without events keep the simulator default and are named
    in ``warnings``

    Raises
    ------
    ConfigError
        if a day lacks a needed channel.
    """
    rng = np.random.default_rng(seed)
    need = ("heater_power_W", "coolant_temp_degC", "engine_speed_rpm", "ambient_temp_degC")
    soc_cs = float(ALL_PARAMETERS["soc_cs"].value) if soc_cs is None else soc_cs
    events: dict[str, list[tuple[float, float, float]]] = {"alone_off": [], "P1": [], "P2": [], "P3": []}
    p_alone, p_supp = [], []
    assisted, electric = [], []
    for d, df in days.items():
        miss = [c for c in need if c not in df.columns]
        if miss:
            raise ConfigError(f"{d}: heater-rule recovery needs channels {miss}")
        for k, v in day_events(df, soc_cs=soc_cs).items():
            events[k].extend(v)
        eng = df["engine_speed_rpm"].fillna(0).to_numpy(float) > ENGINE_ON_RPM
        p = df["heater_power_W"].fillna(0).to_numpy(float)
        tc = df["coolant_temp_degC"].interpolate(limit_direction="both").to_numpy(float)
        soc = df["soc_frac"].interpolate(limit_direction="both").to_numpy(float) if "soc_frac" in df else np.ones(len(df))
        cd = soc > soc_cs + SOC_CD_MARGIN
        on = p > HEATER_ON_W
        p_alone.extend(p[on & eng & cd & (tc < np.nanmin(tc) + 30.0)])
        # supplement: engine off, heater on, coolant already warm (after a P1 stop)
        warm = np.maximum.accumulate(np.where(np.isfinite(tc), tc, -np.inf)) > 40.0
        p_supp.extend(p[on & ~eng & cd & warm])
        amb = float(np.nanmedian(df["ambient_temp_degC"].to_numpy(float)))
        (assisted if (eng & cd).any() else electric).append(amb)
    est: dict[str, RuleEstimate] = {}
    warns: list[str] = []
    labels = {"alone_off": "T_heater_alone_off_degC", "P1": "P1_degC", "P2": "P2_degC", "P3": "P3_degC"}
    what = {"alone_off": "heater on->off, engine on, after a cold start", "P1": "engine on->off",
            "P2": "heater off->on, engine off", "P3": "engine off->on after supplementing"}
    for key, name in labels.items():
        ev = events[key]
        e = _estimate(name, [x[0] for x in ev], [(min(x[1:]), max(x[1:])) for x in ev], "degC",
                      f"median coolant temperature at {what[key]}", rng)
        if e is None:
            warns.append(f"{name}: no {what[key]} event in the days; kept at the default "
                         f"{ALL_PARAMETERS[name].value:g} degC")
            e = RuleEstimate(name, float(ALL_PARAMETERS[name].value), None, 0, "degC", "default")
        est[name] = e
    for name, vals, how in (("P_heater_max_W", p_alone, "heating alone with the engine on (saturated)"),
                            ("P_heater_reduced_W", p_supp, "supplementing with the engine off")):
        x = np.asarray(vals, dtype=float)
        if x.size == 0:
            warns.append(f"{name}: no samples {how}; kept at the default")
            est[name] = RuleEstimate(name, float(ALL_PARAMETERS[name].value), None, 0, "W", "default")
            continue
        if name == "P_heater_max_W":
            top = np.percentile(x, 99.0)
            x = x[x >= 0.98 * top]  # the saturated level, not the modulated part
        sub = rng.choice(x, size=min(x.size, 5000), replace=False)
        est[name] = RuleEstimate(name, float(np.median(x)), _bootstrap_median(sub, rng, 500),
                                 int(x.size), "W", f"median power {how}")
    name = "T_assist_threshold_degC"
    default = float(ALL_PARAMETERS[name].value)
    lo = max(assisted) if assisted else None
    hi = min(electric) if electric else None
    if lo is not None and hi is not None and lo < hi:
        est[name] = RuleEstimate(name, 0.5 * (lo + hi), (lo, hi), len(assisted) + len(electric), "degC",
                                 "between the warmest engine-assisted and the coldest electric-only day")
    else:
        ci = (lo, math.inf) if lo is not None else None
        est[name] = RuleEstimate(name, default, ci if ci and lo is not None and lo < default else None,
                                 len(assisted) + len(electric), "degC",
                                 "default (the days do not bracket the threshold)")
        warns.append(f"{name}: the days do not bracket the ambient threshold (engine-assisted days up "
                     f"to {lo}, electric-only from {hi}); kept at the default {default:.3g} degC")
    return HeaterRules(est, sorted(days), warns)


# ----------------------------------------------------------------------------- energy
def drive_inputs(day: pd.DataFrame, *, setpoint_degC: float = 22.0, occupants: int = 1,
                 site: Mapping[str, Any] | None = None, vehicle: str = "volt_gen2") -> pd.DataFrame:
    """Integrated-model inputs of a measured drive: ambient, speed, traction power from the
    speed trace (road load of :mod:`thermid.sim.powertrain` with the powertrain parameters
    of the vehicle file named ``vehicle``), set-point, occupants; the sky follows the cloud
    cover the logged GHI implies at ``site`` (the manifest's site,
    :func:`thermid.sim.solar.cloudy_sky_temperature_degC`), Swinbank's clear sky without
    a site or GHI."""
    veh = vehicle_params(vehicle)
    t = day_time_s(day)
    v = pd.to_numeric(day["vehicle_speed_m_s"], errors="coerce").fillna(0).clip(lower=0).to_numpy(float)
    a = np.gradient(v, t) if v.size > 1 else np.zeros_like(v)
    amb = pd.to_numeric(day["ambient_temp_degC"], errors="coerce").interpolate(limit_direction="both").to_numpy(float)
    n = v.size
    sky = sky_temperature_degC(amb)
    if site and "ghi_W_m2" in day.columns and "time_utc" in day.columns:
        sky = cloudy_sky_temperature_degC(
            amb, pd.to_numeric(day["ghi_W_m2"], errors="coerce").to_numpy(float),
            pd.DatetimeIndex(pd.to_datetime(day["time_utc"], utc=True)), site, where="drive")
    return pd.DataFrame({
        "ambient_temp_degC": amb, "sky_temp_degC": sky, "vehicle_speed_m_s": v,
        "occupants": np.full(n, float(occupants)), "vehicle_on": np.ones(n),
        "setpoint_degC": np.full(n, float(setpoint_degC)),
        "traction_battery_power_W": battery_power_W(traction_power_W(v, a, 0.0, veh), veh, aux_W=0.0),
    })


def predict_heater_energy(day: pd.DataFrame, rules: HeaterRules | Mapping[str, float], *,
                          params: Mapping[str, float] | None = None, setpoint_degC: float = 22.0,
                          occupants: int = 1, site: Mapping[str, Any] | None = None,
                          blower: BlowerCurve | None = None) -> dict[str, Any]:
    """Cumulative heater energy of a drive: integrated model with the rules vs CAN (Fig. 4.11).

    Parameters
    ----------
    day : fused drive table (``heater_power_W`` measured; ambient, speed, coolant, cabin,
        SOC for the initial states)
    rules : recovered rules (or parameter name -> value)
    params : further parameter values (e.g. cabin and coolant fits) [their units]
    setpoint_degC : cabin set-point [degC]
    occupants : number of occupants [-]
    site : the day's site (manifest ``site``), for the cloud-following sky (:func:`drive_inputs`)
    blower : the blower curve of the climate control [m^3 s^-1 per fan setting], e.g. the
        one the vehicle's coolant fit recorded (:func:`thermid.ident.coolant.coolant_blower`),
        so the heater core's air flow is the fitted model's; ``None``: the default curve

    Returns
    -------
    dict with ``time_s`` (T,) [s], ``measured_cum_J`` and ``predicted_cum_J`` (T,) [J],
    ``measured_W`` and ``predicted_W`` heater power (T,) [W], ``measured_J``, ``predicted_J`` [J] and ``error_percent`` (predicted vs measured) [%]
    """
    vals = rules.values() if isinstance(rules, HeaterRules) else dict(rules)
    vals.update(params or {})
    u = drive_inputs(day, setpoint_degC=setpoint_degC, occupants=occupants, site=site)
    t = day_time_s(day)
    dt = float(np.median(np.diff(t)))

    def first(c: str, default: float) -> float:
        if c in day.columns:
            x = pd.to_numeric(day[c], errors="coerce").dropna()
            if len(x):
                return float(x.iloc[0])
        return default

    amb0 = float(u["ambient_temp_degC"].iloc[0])
    cab0 = first("cabin_air_temp_degC", first("can_cabin_air_temp_degC", amb0))
    tc0 = first("coolant_temp_degC", amb0)
    init = {"cabin_air_temp_degC": cab0, "interior_mass_temp_degC": cab0, "walls_temp_degC": cab0,
            "coolant_temp_degC": tc0, "heater_loop_temp_degC": first("heater_core_inlet_temp_degC", tc0),
            "catalyst_temp_degC": first("catalyst_temp_degC", amb0), "hv_battery_temp_degC":
            first("hv_battery_temp_degC", amb0), "soc_frac": first("soc_frac", 0.91)}
    model = VehicleModel() if blower is None else VehicleModel(blower=blower)
    known = {k: float(v) for k, v in vals.items() if k in model.parameters}
    res = model.simulate(u, dt_s=dt, params=known, initial=init)
    p_pred = res.output("heater_power_W")[0]
    p_meas = pd.to_numeric(day["heater_power_W"], errors="coerce").fillna(0).clip(lower=0).to_numpy(float)
    cum_p = np.cumsum(p_pred) * dt
    cum_m = np.cumsum(p_meas) * dt
    if cum_m[-1] <= 0:
        raise FitError("the drive has no measured heater energy to compare with")
    return {"time_s": t, "measured_cum_J": cum_m, "predicted_cum_J": cum_p,
            "measured_W": p_meas, "predicted_W": p_pred,
            "measured_J": float(cum_m[-1]), "predicted_J": float(cum_p[-1]),
            "error_percent": float(100.0 * (cum_p[-1] - cum_m[-1]) / cum_m[-1])}


def validate_heater_energy(rules: HeaterRules, days: Mapping[str, pd.DataFrame], *,
                           params: Mapping[str, float] | None = None,
                           setpoints: Mapping[str, float] | None = None,
                           series: dict[str, dict[str, np.ndarray]] | None = None,
                           sites: Mapping[str, Mapping[str, Any] | None] | None = None,
                           blower: BlowerCurve | None = None) -> HeaterRules:
    """Fill ``rules.heldout`` with the cumulative-energy comparison of each held-out drive.

    Parameters
    ----------
    rules : recovered rules
    days : day_id -> fused drive table
    params : further model parameters [their units], e.g. the vehicle's coolant fit
    setpoints : day_id -> cabin set-point [degC] (default 22)
    series : if given, filled with day_id -> ``{time_s, measured, predicted}`` heater
        power (T,) [s, W, W]
    sites : day_id -> the day's site (manifest ``site``; cloud-following sky)
    blower : the blower curve the drives are run with (:func:`predict_heater_energy`)
    """
    for d, df in days.items():
        sp = (setpoints or {}).get(d, 22.0)
        r = predict_heater_energy(df, rules, params=params, setpoint_degC=sp,
                                  site=(sites or {}).get(d), blower=blower)
        rules.heldout[d] = {"measured_J": r["measured_J"], "predicted_J": r["predicted_J"],
                            "error_percent": r["error_percent"]}
        if series is not None:
            series[d] = {"time_s": r["time_s"], "measured": r["measured_W"], "predicted": r["predicted_W"]}
    return rules


def energy_error_lines(heldout: Mapping[str, Mapping[str, float]],
                       groups: Mapping[str, Sequence[str]], rule: str) -> list[str]:
    """Text lines: each vehicle's worst held-out cumulative heater energy error and the
    pooled worst and total-energy errors [%].

    Parameters
    ----------
    heldout : day -> ``{measured_J, predicted_J, error_percent}``
    groups : vehicle (or ``"fleet"``) -> its held-out day ids
    rule : the split rule text
    """
    errs = {k: v["error_percent"] for k, v in heldout.items()}
    out = [f"[[Held-out cumulative heater energy error]] ({rule})"]
    for g, held in groups.items():
        e = [errs[k] for k in held if k in errs]
        worst = f"worst {max(e, key=abs):+.2f} %" if e else "no held-out drive"
        out.append(f"    {g}: {worst} over {len(e)} drive(s) ({', '.join(held)})")
    if errs:
        m = sum(v["measured_J"] for v in heldout.values())
        p = sum(v["predicted_J"] for v in heldout.values())
        out.append(f"    pooled: worst {max(errs.values(), key=abs):+.2f} % over {len(errs)} drive(s); "
                   f"total energy {100.0 * (p - m) / m:+.2f} %")
    return out


class HeaterRulesFitter(Fitter):
    """Recover the §3.4 heater rules from charge-depleting drives (the
    :mod:`thermid.ident.base` contract over :func:`recover_heater_rules`).

    Parameters
    ----------
    seed : seed of the bootstrap intervals
    soc_cs : charge-sustaining SOC [-] (default the simulator's 0.17)
    coolant_parameters : coolant parameter values [their units] the held-out drives are
        predicted with (e.g. the vehicle's coolant fit,
        :func:`thermid.ident.vehicle_fits.vehicle_values`); ``None``: simulator defaults
    coolant_source : where ``coolant_parameters`` come from (a file name); when it is
        given but ``coolant_parameters`` is ``None`` the fit warns that the drives fall
        back to the simulator defaults
    vehicle : the vehicle (or ``"fleet"``) whose drives these are, named in that warning
    coolant_blower : the blower curve the coolant fit was made with [m^3 s^-1 per fan
        setting] (:func:`thermid.ident.coolant.coolant_blower`), so the drives run the
        fitted coolant model's heater-core air flow; ``None``: the default curve

    ``fit``, ``validate``, ``predict`` and ``score`` take :class:`~thermid.ident.days.Day`\\ s
    (``setpoint_degC`` [degC] from each day's manifest, default 22).

    Attributes
    ----------
    result_ : :class:`~thermid.ident.results.FitResult` whose ``parameters`` are the
        :data:`RULE_NAMES` estimates (``ci95`` the bootstrap interval; ``vary=False`` for
        a rule kept at its default) and ``extras["rules"]`` the :class:`HeaterRules`
        with the switching events behind each estimate; ``validate`` fills
        ``heldout_metrics`` (day -> ``measured_J``, ``predicted_J`` [J],
        ``error_percent`` [%]) and ``heldout_series`` (heater power [W])
    """

    def __init__(self, *, seed: int = 0, soc_cs: float | None = None,
                 coolant_parameters: Mapping[str, float] | None = None,
                 coolant_source: str | None = None, vehicle: str | None = None,
                 coolant_blower: BlowerCurve | None = None) -> None:
        self.seed = seed
        self.soc_cs = soc_cs
        self.coolant_parameters = coolant_parameters
        self.coolant_source = coolant_source
        self.vehicle = vehicle
        self.coolant_blower = coolant_blower

    def fit(self, problems: Sequence[Day]) -> HeaterRulesFitter:
        """Recover the rules from the drives; returns ``self`` with ``result_``."""
        days = list(problems)
        if not days:
            raise FitError("HeaterRulesFitter.fit needs at least one drive")
        if not any("engine_speed_rpm" in d.frame.columns
                   and pd.to_numeric(d.frame["engine_speed_rpm"], errors="coerce").notna().any() for d in days):
            # a car without an engine (or whose bus does not publish it) has no §3.4 rules:
            # fitting them would only write the Volt's defaults as if they were its own
            raise FitError(f"no engine speed in any of the {len(days)} drive(s) ({', '.join(d.day_id for d in days)}):"
                           " the §3.4 heater rules switch the cabin heater with a plug-in hybrid's engine;"
                           " a car without one has none to fit (its heater power is a logged input of"
                           " `thermid fit cabin`)")
        rules = recover_heater_rules({d.day_id: d.frame for d in days}, seed=self.seed,
                                     soc_cs=self.soc_cs)
        if self.coolant_source is not None and self.coolant_parameters is None:
            rules.warnings.append(f"{self.coolant_source} has no coolant fit of {self.vehicle}: its "
                                  "drives are predicted with the simulator's coolant defaults")
        params = []
        for n in RULE_NAMES:
            e = rules.estimates[n]
            p = ALL_PARAMETERS[n]
            params.append(Parameter(n, e.value, e.unit, min(p.min, e.value), max(p.max, e.value),
                                    vary=not e.method.startswith("default"), description=e.method,
                                    ci95=e.ci95, init_value=float(p.value)))
        self.result_ = FitResult.without_optimiser(
            ParameterSet.of(params), message="median switching temperatures and power levels "
            "over the drives' events (§3.4)", n_obs=sum(e.n_events for e in rules.estimates.values()),
            warnings=rules.warnings, model_structure={"model": "heater_rules",
                                                      "reference": "thesis §3.4, §4.6, Table 5.1"},
            days=[{"id": d.day_id, "hash": d.data_hash} for d in days],
            settings={"seed": self.seed, "soc_cs": self.soc_cs}, extras={"rules": rules})
        return self

    @staticmethod
    def _setpoint(day: Day) -> float:
        return float(day.manifest.get("setpoint_degC", 22.0))

    def _rules(self) -> HeaterRules:
        return self.result_.extras["rules"]

    def validate(self, problems: Sequence[Day]) -> HeaterRulesFitter:
        """Cumulative heater energy of each held-out drive, integrated model with the rules
        vs CAN (Fig. 4.11); fills ``result_.heldout_metrics`` and ``heldout_series``."""
        self._check_fitted("validate")
        days = list(problems)
        series: dict[str, dict[str, np.ndarray]] = {}
        rules = validate_heater_energy(self._rules(), {d.day_id: d.frame for d in days},
                                       params=self.coolant_parameters,
                                       setpoints={d.day_id: self._setpoint(d) for d in days},
                                       series=series,
                                       sites={d.day_id: d.manifest.get("site") for d in days},
                                       blower=self.coolant_blower)
        self.result_ = replace(self.result_, heldout_metrics=dict(rules.heldout),
                               heldout_series=series)
        return self

    def predict(self, problem: Day) -> np.ndarray:
        """Heater power (T, 1) [W] of a drive run through the integrated model with the rules."""
        self._check_fitted("predict")
        r = predict_heater_energy(problem.frame, self._rules(), params=self.coolant_parameters,
                                  setpoint_degC=self._setpoint(problem),
                                  site=problem.manifest.get("site"), blower=self.coolant_blower)
        return r["predicted_W"].reshape(-1, 1)

    def measured(self, problem: Day) -> np.ndarray:
        """Measured heater power (T, 1) [W] (missing samples as 0, as in the energy sum)."""
        p = pd.to_numeric(problem.frame["heater_power_W"], errors="coerce").fillna(0).clip(lower=0)
        return p.to_numpy(float).reshape(-1, 1)

    def result_dict(self) -> dict[str, Any]:
        """JSON-ready result (``kind = thermid.heater_rules``: the estimates with their
        events, the days with hashes, the held-out energies and the coolant parameters used)."""
        self._check_fitted("result_dict")
        r = self._rules().to_dict()
        r["days"] = [dict(d) for d in self.result_.days]
        r["coolant_parameters"] = {
            "source": str(self.coolant_source) if self.coolant_parameters else "simulator defaults",
            "values": dict(self.coolant_parameters or {}),
            "blower_curve": None if self.coolant_blower is None else self.coolant_blower.to_dict()}
        return r

    def report(self) -> str:
        """Where the coolant parameters come from, then :meth:`HeaterRules.report`."""
        self._check_fitted("report")
        src = self.coolant_source if self.coolant_parameters else "the simulator defaults"
        return f"coolant parameters from {src}\n{self._rules().report()}"


__all__ = ["HeaterRules", "HeaterRulesFitter", "RuleEstimate", "day_events", "drive_inputs",
           "energy_error_lines", "predict_heater_energy", "recover_heater_rules",
           "validate_heater_energy"]

