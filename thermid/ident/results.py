"""The fit result (architecture Contract 3): one JSON per fit, a report, an HTML view.

JSON layout (``schema_version`` 1, deterministic bytes: sorted keys, floats written by
``repr``, NaN/inf as ``null``, no timestamps; written atomically)::

    {
      "schema_version": 1, "kind": "thermid.fit_result", "code_version": "0.1.0",
      "success": true, "message": "...", "nfev": 12, "njev": 10,
      "statistics": {"cost", "chi2", "redchi", "aic", "bic", "n_obs", "n_eff",
                     "n_free", "dof", "condition_number"},
      "ci_method": "ess" | "block_bootstrap", "ci_note": "<how intervals were corrected>",
      "parameters": [Parameter.to_dict(), ...],                # shared parameters
      "per_day_parameters": {"<day_id>": [Parameter.to_dict(), ...]},
      "correlation": {"names": ["C_i", "T_i0@V01/d1", ...], "matrix": [[...]]} | null,
      "covariance": {"names": [...], "matrix": [[...]]} | null,
      "warnings": ["C_i and UA_iw are 0.98 correlated", ...],
      "identifiability": {"<result name>": {"status": "ok" | "at_bound" | "not_identifiable"
                          | "no_influence" | "no_interval", "reason": "...",
                          at_bound also: "side", "bound", "prior", "day_kind", "suggestion";
                          not_identifiable also: "day_kind"}},
      "model_structure": {...caller's dict: nodes, effects on...},
      "days": [{"id": "<day_id>", "hash": "<sha256>" | null}, ...],
      "settings": {...fitter settings...},
      "metrics": {"fit": {day: {channel: {rmse, mae, ...}}}, "heldout": {...},
                  "heldout_baselines": {day: {channel: {hold_first_mae, hold_first_rmse,
                      setpoint_mae, setpoint_rmse, setpoint_degC, model_mae, skill, n}}}},
      "series": {day: {"time_s": [...], "output_names": [...],
                       "predicted": [[...]], "residual": [[...]]}}    # residual = pred - meas
    }

Per-day parameters are named ``"<name>@<day_id>"`` in the correlation/covariance names
and in :meth:`FitResult.flat_parameters`; a :class:`~thermid.sim.parameters.Parameter`
keeps its plain name (Parameter names must be Python identifiers).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

import thermid
from thermid.atomic import atomic_write_text
from thermid.errors import ConfigError
from thermid.ident.baselines import baseline_text, channel_unit
from thermid.sim.parameters import Parameter, ParameterSet

SCHEMA_VERSION = 1

# The diagnosis JSON (``thermid diagnose``) as its writer
# (:meth:`thermid.ident.diagnose.workflow.LakeDiagnosis.to_dict`) and its reader (the
# report, :mod:`thermid.reports.diagnosis`) both name it.
DIAGNOSIS_KIND = "thermid.diagnosis"
"""``kind`` of a diagnosis JSON."""
DIAGNOSIS_EXPLANATION = "explanation"
"""Key of the data-driven explanation of the unknown heat flow (``null`` or
:meth:`thermid.ident.diagnose.explain.Explanation.to_dict`: ``node``, ``drivers``,
``answer``, ``verdict``, ...; each driver with ``feature``, ``form``, ``k``, ``k_unit``,
``k_ci95``, ``sign_ok``)."""
DIAGNOSIS_HEAT_FLOW_SERIES = "heat_flow_series"
"""Key of the unknown heat flow over time: ``{day_id: {field: [...]}}`` with the fields of
:data:`HEAT_FLOW_SERIES_FIELDS` (decimated, ``null`` where not finite)."""
HEAT_FLOW_SERIES_FIELDS: tuple[str, ...] = ("time_s", "heat_flow_W", "std_W", "driver_W")
"""Per-day arrays of :data:`DIAGNOSIS_HEAT_FLOW_SERIES`: time [s], the Kalman-smoothed
unknown heat flow q [W] and its standard deviation [W], and the heat flow ``k x`` [W] of
the explanation's lead driver (its ``answer``, else its first driver of physical sign;
absent when there is none)."""


# ----------------------------------------------------------------------------- json io
def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and non-finite floats to JSON-ready values."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise ConfigError(f"cannot write {type(obj).__name__} to JSON")


def dumps_deterministic(obj: Any) -> str:
    """JSON text with sorted keys and shortest-repr floats (same input -> same bytes)."""
    return json.dumps(to_jsonable(obj), sort_keys=True, indent=1, allow_nan=False) + "\n"


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as deterministic JSON to ``path`` via a temporary file + ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, dumps_deterministic(obj))


def code_version() -> str:
    """``thermid.__version__`` if defined, else the installed distribution version, else "0"."""
    try:
        v = getattr(thermid, "__version__", None)
        if v:
            return str(v)
        return version("thermid")
    except Exception:  # noqa: BLE001 - any failure means "unknown"
        return "0"


def _arr(x: Any) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in row] for row in x], dtype=float) \
        if x and isinstance(x[0], list) else np.array(
            [np.nan if v is None else v for v in (x or [])], dtype=float)


def _fmt(x: float | None, spec: str = ".6g") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


# ----------------------------------------------------------------------------- result
@dataclass
class FitResult:
    """Outcome of :meth:`thermid.ident.greybox.GreyBoxFitter.fit`.

    Attributes
    ----------
    parameters : shared parameters with ``stderr``, ``ci95`` and ``init_value`` filled in
        (``None`` where no interval could be computed)
    per_day_parameters : day_id -> that day's per-day parameters (plain names)
    correlation_names : names of the free parameters, per-day ones as ``"name@day_id"``
    correlation : (p, p) correlation matrix of the free parameters, ``None`` if not computable
    covariance : (p, p) covariance [units of the parameters], ``None`` if not computable
    residuals : day_id -> (T, n_out) predicted - measured [channel units], NaN where missing
    predictions : day_id -> (T, n_out) free-run prediction [channel units]
    time_s : day_id -> (T,) sample times [s]
    output_names : day_id -> output channel names
    success, message : optimiser status
    nfev, njev : residual and Jacobian evaluations
    cost : 0.5 * sum(loss(weighted residual^2)) as least_squares reports it
    chi2 : sum of squared weighted residuals
    redchi : chi2 / (n_obs - n_free)
    aic, bic : n ln(chi2/n) + 2p, n ln(chi2/n) + p ln n (Gaussian, sigma estimated)
    n_obs : number of residuals (non-missing samples x channels)
    n_eff : effective number of independent residuals after the AR(1) correction
    n_free : number of free parameters
    dof : degrees of freedom of the t quantile (n_eff - n_free)
    condition_number : of the column-scaled Jacobian at the solution
    warnings : every warning raised during the fit, as text
    identifiability : result name of every free parameter -> why it has (``"status":
        "ok"``) or has no interval: ``"at_bound"`` (with ``side``, ``bound``, ``prior`` [the
        parameter's unit], ``day_kind`` and ``suggestion``: fix it to the prior or add a
        day of that kind), ``"not_identifiable"`` (in the null-space direction of a
        rank-deficient Jacobian, named in ``reason``), ``"no_influence"`` (zero Jacobian
        column) or ``"no_interval"`` (no covariance: ``reason`` says why); empty for
        results that are no least-squares fit
    ci_method : ``"ess"`` or ``"block_bootstrap"``
    ci_note : one line saying how the intervals were corrected for correlated residuals
    model_structure : caller's dict (nodes, effects on)
    days : ``[{"id", "hash"}]`` of the days used
    settings : fitter settings
    code_version : thermid version
    metrics : day_id -> channel -> metric dict (fit days)
    heldout_metrics : day_id -> channel -> metric dict (held-out days), empty if not validated
    heldout_baselines : day_id -> channel -> the naive baselines scored on the same samples
        (:func:`thermid.ident.baselines.baseline_metrics`), empty if not validated
    heldout_series : day_id -> ``{"time_s", "measured", "predicted"}`` arrays (T,) [s,
        channel unit, channel unit] of the held-out replays (filled by a fitter's
        ``validate``); not written by :meth:`to_dict` (the per-vehicle JSON of
        :mod:`thermid.ident.vehicle_fits` carries them under ``series``)
    extras : what a family's result holds beyond Contract 3, by family (not written by
        :meth:`to_dict`; each family writes its own part of its JSON):
        ``"heatup"`` -- :class:`thermid.ident.catalyst.HeatupFit` (catalyst);
        ``"rules"`` -- :class:`thermid.ident.heater_rules.HeaterRules` with the
        switching events of every estimate (heater rules);
        ``"blower"`` -- :class:`thermid.ident.blower_fit.BlowerFitResult` with the curve
        tables and points (blower); ``"heater_core"`` --
        :class:`thermid.ident.heater_core_fit.HeaterCoreFitResult` (heater core);
        ``"identification"`` -- :class:`thermid.ident.compressor.CompressorIdentification`
        whose ``saved`` lists the network weight files (compressor network)
    """

    parameters: ParameterSet
    per_day_parameters: dict[str, ParameterSet]
    correlation_names: tuple[str, ...]
    correlation: np.ndarray | None
    covariance: np.ndarray | None
    residuals: dict[str, np.ndarray]
    predictions: dict[str, np.ndarray]
    time_s: dict[str, np.ndarray]
    output_names: dict[str, tuple[str, ...]]
    success: bool
    message: str
    nfev: int
    njev: int
    cost: float
    chi2: float
    redchi: float
    aic: float
    bic: float
    n_obs: int
    n_eff: float
    n_free: int
    dof: float
    condition_number: float | None
    warnings: list[str] = field(default_factory=list)
    identifiability: dict[str, dict[str, Any]] = field(default_factory=dict)
    ci_method: str = "ess"
    ci_note: str = ""
    model_structure: dict[str, Any] = field(default_factory=dict)
    days: list[dict[str, Any]] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)
    code_version: str = "0"
    metrics: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    heldout_metrics: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    heldout_baselines: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    heldout_series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def without_optimiser(
        cls,
        parameters: ParameterSet,
        *,
        message: str,
        n_obs: int = 0,
        chi2: float = math.nan,
        warnings: Sequence[str] = (),
        model_structure: Mapping[str, Any] | None = None,
        days: Sequence[Mapping[str, Any]] = (),
        settings: Mapping[str, Any] | None = None,
        extras: Mapping[str, Any] | None = None,
    ) -> FitResult:
        """A result of a fit that is no least-squares run of the grey-box engine (event
        statistics, isotonic curves, a trained network): the parameters as given, no
        correlation matrix, the statistics it does not have as NaN.

        Parameters
        ----------
        parameters : the estimates with ``stderr``/``ci95`` where known
        message : how the estimates were obtained, in words
        n_obs : number of observations behind them [-]
        chi2 : sum of squared residuals [channel unit^2], NaN if not meaningful
        warnings : text of the warnings of the fit
        model_structure, days, settings, extras : as the fields of the same names
        """
        n_free = sum(1 for p in parameters.items_ if p.vary)
        return cls(
            parameters=parameters, per_day_parameters={}, correlation_names=(),
            correlation=None, covariance=None, residuals={}, predictions={}, time_s={},
            output_names={}, success=True, message=message, nfev=0, njev=0,
            cost=0.5 * chi2, chi2=chi2, redchi=math.nan, aic=math.nan, bic=math.nan,
            n_obs=int(n_obs), n_eff=math.nan, n_free=n_free, dof=math.nan,
            condition_number=None, warnings=list(warnings), ci_method="none",
            ci_note="no least-squares covariance (see the family's method)",
            model_structure=dict(model_structure or {}), days=[dict(d) for d in days],
            settings=dict(settings or {}), code_version=code_version(),
            extras=dict(extras or {}))

    # ------------------------------------------------------------------ access
    def flat_parameters(self) -> dict[str, Parameter]:
        """Every parameter keyed by its result name (per-day ones as ``"name@day_id"``)."""
        out = {p.name: p for p in self.parameters.items_}
        for day, ps in self.per_day_parameters.items():
            for p in ps.items_:
                out[f"{p.name}@{day}"] = p
        return out

    def values(self) -> dict[str, float]:
        """Result name -> fitted value."""
        return {k: p.value for k, p in self.flat_parameters().items()}

    def __getitem__(self, name: str) -> Parameter:
        flat = self.flat_parameters()
        if name not in flat:
            raise KeyError(f"no parameter {name!r}; known: {sorted(flat)}")
        return flat[name]

    # ------------------------------------------------------------------ serialise
    def to_dict(self, include_series: bool = True) -> dict[str, Any]:
        """JSON-ready dict (layout in the module docstring)."""

        def mat(m: np.ndarray | None) -> dict[str, Any] | None:
            return None if m is None else {"names": list(self.correlation_names),
                                           "matrix": np.asarray(m).tolist()}

        d: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "kind": "thermid.fit_result",
            "code_version": self.code_version,
            "success": bool(self.success),
            "message": self.message,
            "nfev": int(self.nfev),
            "njev": int(self.njev),
            "statistics": {
                "cost": self.cost, "chi2": self.chi2, "redchi": self.redchi,
                "aic": self.aic, "bic": self.bic, "n_obs": int(self.n_obs),
                "n_eff": self.n_eff, "n_free": int(self.n_free), "dof": self.dof,
                "condition_number": self.condition_number,
            },
            "ci_method": self.ci_method,
            "ci_note": self.ci_note,
            "parameters": self.parameters.to_list(),
            "per_day_parameters": {k: v.to_list() for k, v in self.per_day_parameters.items()},
            "correlation": mat(self.correlation),
            "covariance": mat(self.covariance),
            "warnings": list(self.warnings),
            "identifiability": self.identifiability,
            "model_structure": self.model_structure,
            "days": self.days,
            "settings": self.settings,
            "metrics": {"fit": self.metrics, "heldout": self.heldout_metrics},
        }
        if self.heldout_baselines:
            d["metrics"]["heldout_baselines"] = self.heldout_baselines
        if include_series:
            d["series"] = {
                day: {
                    "time_s": self.time_s[day],
                    "output_names": list(self.output_names[day]),
                    "predicted": self.predictions[day],
                    "residual": self.residuals[day],
                }
                for day in self.predictions
            }
        return to_jsonable(d)

    def to_json(self, path: str | Path, include_series: bool = True) -> Path:
        """Write :meth:`to_dict` to ``path`` (deterministic bytes, atomic replace)."""
        return write_json_atomic(path, self.to_dict(include_series))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FitResult:
        """Inverse of :meth:`to_dict`."""
        if d.get("schema_version") != SCHEMA_VERSION:
            raise ConfigError(
                f"fit result schema_version {d.get('schema_version')!r} unsupported; "
                f"this thermid reads {SCHEMA_VERSION}"
            )
        st = d["statistics"]
        corr = d.get("correlation")
        cov = d.get("covariance")
        names = tuple((corr or cov or {"names": []})["names"])
        series = d.get("series", {})

        def nan_f(x: Any) -> float:
            return math.nan if x is None else float(x)

        return cls(
            parameters=ParameterSet.from_list(d["parameters"]),
            per_day_parameters={k: ParameterSet.from_list(v)
                                for k, v in d.get("per_day_parameters", {}).items()},
            correlation_names=names,
            correlation=None if corr is None else _arr(corr["matrix"]),
            covariance=None if cov is None else _arr(cov["matrix"]),
            residuals={k: _arr(v["residual"]) for k, v in series.items()},
            predictions={k: _arr(v["predicted"]) for k, v in series.items()},
            time_s={k: _arr(v["time_s"]) for k, v in series.items()},
            output_names={k: tuple(v["output_names"]) for k, v in series.items()},
            success=bool(d["success"]),
            message=d["message"],
            nfev=int(d["nfev"]),
            njev=int(d.get("njev", 0)),
            cost=nan_f(st["cost"]),
            chi2=nan_f(st["chi2"]),
            redchi=nan_f(st["redchi"]),
            aic=nan_f(st["aic"]),
            bic=nan_f(st["bic"]),
            n_obs=int(st["n_obs"]),
            n_eff=nan_f(st["n_eff"]),
            n_free=int(st["n_free"]),
            dof=nan_f(st["dof"]),
            condition_number=st.get("condition_number"),
            warnings=list(d.get("warnings", [])),
            identifiability={k: dict(v) for k, v in d.get("identifiability", {}).items()},
            ci_method=d.get("ci_method", "ess"),
            ci_note=d.get("ci_note", ""),
            model_structure=dict(d.get("model_structure", {})),
            days=list(d.get("days", [])),
            settings=dict(d.get("settings", {})),
            code_version=d.get("code_version", "0"),
            metrics=d.get("metrics", {}).get("fit", {}),
            heldout_metrics=d.get("metrics", {}).get("heldout", {}),
            heldout_baselines=d.get("metrics", {}).get("heldout_baselines", {}),
        )

    @classmethod
    def from_json(cls, path: str | Path) -> FitResult:
        """Read a file written by :meth:`to_json`."""
        with open(path, encoding="utf-8") as fh:
            return cls.from_dict(json.load(fh))

    # ------------------------------------------------------------------ report
    def _variable_lines(self) -> list[str]:
        flat = self.flat_parameters()
        width = max((len(k) for k in flat), default=4) + 1
        lines = []
        for key, p in flat.items():
            head = f"    {key + ':':<{width}} {_fmt(p.value, '.6g')}"
            if not p.vary:
                lines.append(f"{head} {p.unit} (fixed)")
                continue
            why = self.identifiability.get(key, {})
            if why.get("status") == "at_bound":
                err = f" (at {why['side']} bound {_fmt(why['bound'], '.6g')} {p.unit})"
            elif p.stderr is None:
                err = " +/- n/a (no interval could be computed)"
            else:
                rel = abs(p.stderr / p.value) * 100 if p.value != 0 else math.inf
                err = f" +/- {_fmt(p.stderr, '.4g')} ({_fmt(rel, '.2f')}%)"
            ci = "" if p.ci95 is None else f" [{_fmt(p.ci95[0], '.5g')}, {_fmt(p.ci95[1], '.5g')}]"
            init = "" if p.init_value is None else f" (init = {_fmt(p.init_value, '.6g')})"
            lines.append(f"{head}{err}{ci}{init} {p.unit}")
        return lines

    def _no_interval_lines(self) -> list[str]:
        lines = []
        for key, why in self.identifiability.items():
            if why.get("status", "ok") == "ok":
                continue
            line = f"    {key}: {why['status'].replace('_', ' ')} -- {why.get('reason', '')}"
            if why.get("suggestion"):
                line += f"; suggestion: {why['suggestion']}"
            elif why.get("day_kind"):
                line += f"; suggestion: fix one of them, or add {why['day_kind']}"
            lines.append(line)
        return lines

    def _correlation_pairs(self, min_abs: float = 0.1) -> list[tuple[str, str, float]]:
        if self.correlation is None:
            return []
        n = len(self.correlation_names)
        pairs = [
            (self.correlation_names[i], self.correlation_names[j], float(self.correlation[i, j]))
            for i in range(n) for j in range(i + 1, n)
            if abs(self.correlation[i, j]) > min_abs
        ]
        return sorted(pairs, key=lambda t: (-abs(t[2]), t[0], t[1]))

    @staticmethod
    def _metric_lines(metrics: Mapping[str, Mapping[str, Mapping[str, float]]]) -> list[str]:
        lines = []
        for day in sorted(metrics):
            for ch, m in metrics[day].items():
                lines.append(
                    f"    {day} {ch}: rmse = {_fmt(m.get('rmse'), '.4g')}, "
                    f"mae = {_fmt(m.get('mae'), '.4g')}, bias = {_fmt(m.get('bias'), '.3g')}, "
                    f"fit = {_fmt(m.get('nrmse_fit_percent'), '.2f')} %"
                )
        return lines

    def report(self, min_correl: float = 0.1) -> str:
        """Text report in the style of lmfit's ``fit_report``."""
        L = ["[[Fit Statistics]]",
             f"    # fitting method   = least_squares (trf), loss = {self.settings.get('loss', '?')}",
             f"    # function evals   = {self.nfev}",
             f"    # data points      = {self.n_obs}",
             f"    # effective points = {_fmt(self.n_eff, '.1f')}",
             f"    # variables        = {self.n_free}",
             f"    chi-square         = {_fmt(self.chi2, '.6g')}",
             f"    reduced chi-square = {_fmt(self.redchi, '.6g')}",
             f"    Akaike info crit   = {_fmt(self.aic, '.6g')}",
             f"    Bayesian info crit = {_fmt(self.bic, '.6g')}",
             f"    Jacobian condition = {_fmt(self.condition_number, '.4g')}",
             f"    success            = {self.success} ({self.message})",
             f"    days               = {', '.join(d['id'] for d in self.days)}",
             "[[Variables]]", *self._variable_lines()]
        no_ci = self._no_interval_lines()
        if no_ci:
            L.append("[[No error bars]] (parameters without an interval, and why)")
            L += no_ci
        pairs = self._correlation_pairs(min_correl)
        L.append(f"[[Correlations]] (unreported correlations are < {min_correl:.3f})")
        if self.correlation is None:
            L.append("    no correlation matrix could be computed")
        L += [f"    C({a}, {b}) = {c:+.4f}" for a, b, c in pairs]
        L.append("[[Warnings]]")
        L += [f"    {w}" for w in self.warnings] or ["    none"]
        if self.metrics:
            L.append("[[Fit-day metrics]]")
            L += self._metric_lines(self.metrics)
        if self.heldout_metrics:
            L.append("[[Held-out metrics]]")
            L += self._metric_lines(self.heldout_metrics)
        if self.heldout_baselines:
            L.append("[[Held-out MAE beside naive baselines]] (skill = best baseline / model)")
            L += [f"    {day} {ch}: {baseline_text(b, channel_unit(ch))}"
                  for day in sorted(self.heldout_baselines)
                  for ch, b in self.heldout_baselines[day].items()]
        L.append(f"CI correction ({self.ci_method}): {self.ci_note}")
        return "\n".join(L)

    def _repr_html_(self) -> str:
        e = html.escape
        rows = []
        for key, p in self.flat_parameters().items():
            ci = "" if p.ci95 is None else f"[{_fmt(p.ci95[0], '.5g')}, {_fmt(p.ci95[1], '.5g')}]"
            status = self.identifiability.get(key, {}).get("status", "ok")
            cls = "" if status == "ok" else f" class='{status.replace('_', '-')}'"
            rows.append(
                f"<tr{cls}><td>{e(key)}</td><td>{_fmt(p.value)}</td><td>{_fmt(p.stderr, '.4g')}</td>"
                f"<td>{e(ci)}</td><td>{_fmt(p.init_value)}</td><td>{e(p.unit)}</td>"
                f"<td>{'yes' if p.vary else 'fixed'}</td></tr>"
            )
        warn = "".join(f"<li>{e(w)}</li>" for w in self.warnings) or "<li>none</li>"
        return (
            "<div class='thermid-fit'><h4>Fit statistics</h4>"
            f"<p>n_obs = {self.n_obs}, n_eff = {_fmt(self.n_eff, '.1f')}, p = {self.n_free}, "
            f"chi2 = {_fmt(self.chi2)}, redchi = {_fmt(self.redchi)}, AIC = {_fmt(self.aic)}, "
            f"BIC = {_fmt(self.bic)}, success = {self.success}</p>"
            "<table><tr><th>name</th><th>value</th><th>stderr</th><th>95 % CI</th>"
            "<th>init</th><th>unit</th><th>vary</th></tr>" + "".join(rows) + "</table>"
            f"<h4>Warnings</h4><ul>{warn}</ul>"
            f"<p>CI correction ({e(self.ci_method)}): {e(self.ci_note)}</p></div>"
        )
