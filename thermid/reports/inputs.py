"""Read what a report needs: fit, validation and diagnosis JSONs and the lake's day reports.

The report layer only reads results. Every loader tolerates a missing file (the report
then says what is not there yet) and every result kind the project writes:
``thermid.fit_result`` (grey-box fits), results that nest one under ``"fit"`` (heater core,
validation), ``thermid.blower_fit``, ``thermid.compressor_fit`` and
``thermid.vehicle_fits`` (coolant, catalyst and heater: one result per vehicle with merged
metrics and series, :mod:`thermid.ident.vehicle_fits`).

Day ids are ``"<vehicle>/<test_day>"`` throughout.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermid.errors import ConfigError, ResultsError
from thermid.testbench.truth_layout import day_truth_path

MODELS = ("cabin", "blower", "heater-core", "coolant", "catalyst", "heater", "compressor")
"""Fit result files the pipeline writes: ``results/fits/<model>.json``."""

MODEL_CHANNEL = {
    "cabin": "cabin_air_temp_degC",
    "coolant": "coolant_temp_degC",
    "catalyst": "catalyst_temp_degC",
    "heater": "heater_power_W",
    "compressor": "compressor_power_W",
    "heater-core": "supply_air_temp_degC",
}
"""Main measured channel of each model (what the summary metrics are taken on)."""

COVERAGE_CHANNELS = ("ambient_temp_degC", "ghi_W_m2", "can_solar_W_m2", "vehicle_speed_m_s")


def read_json(path: str | Path) -> dict[str, Any] | None:
    """A JSON file as a dict, ``None`` if absent.

    Raises
    ------
    ConfigError
        The file exists but is not valid JSON (names the file and the problem).
    """
    p = Path(path)
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from exc


def fit_core(d: dict[str, Any] | None) -> dict[str, Any] | None:
    """The grey-box fit-result dict inside ``d`` (``d`` itself, or ``d["fit"]``)."""
    if not d:
        return None
    if d.get("kind") == "thermid.fit_result" or "parameters" in d and "statistics" in d:
        return d
    inner = d.get("fit")
    if isinstance(inner, dict):
        return fit_core(inner)
    return None


def vehicle_results(d: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Vehicle -> result dict of a ``thermid.vehicle_fits`` file (empty for other kinds)."""
    if not d or d.get("kind") != "thermid.vehicle_fits":
        return {}
    return {k: v for k, v in sorted((d.get("vehicles") or {}).items()) if isinstance(v, dict)}


def _matrix(x: Any) -> np.ndarray:
    """(T, n_out) float array from nested lists (``None`` -> NaN) or an array."""
    if isinstance(x, np.ndarray):
        a = x.astype(float)
    else:
        a = np.array([[np.nan if v is None else v for v in row] if isinstance(row, list)
                      else (np.nan if row is None else row) for row in x], dtype=float)
    return a[:, None] if a.ndim == 1 else a


def measured_of(series: dict[str, Any]) -> np.ndarray:
    """Measured outputs of one day's series, (T, n_out): ``measured`` if the series has
    it, else predicted - residual."""
    if "measured" in series:
        return _matrix(series["measured"])
    return _matrix(series["predicted"]) - _matrix(series["residual"])


def normalise_series(s: dict[str, Any]) -> dict[str, Any] | None:
    """A day's series with ``time_s``, ``output_names``, ``predicted`` and ``residual``
    (residual = predicted - measured, computed from ``measured`` where needed)."""
    if not isinstance(s, dict) or "predicted" not in s or "time_s" not in s:
        return None
    if "residual" not in s and "measured" not in s:
        return None
    pred = _matrix(s["predicted"])
    out = {"time_s": s["time_s"], "output_names": list(s.get("output_names") or []),
           "predicted": pred}
    out["residual"] = pred - measured_of(s) if "residual" not in s else _matrix(s["residual"])
    return out


@dataclass
class DayInfo:
    """One lake day as the report sees it.

    Attributes
    ----------
    day_id : ``"<vehicle>/<test_day>"``
    vehicle, test_day : its parts
    scenario, date : from the day's manifest
    n_rows : rows of the fused table
    gaps : gaps listed by the ingest (channel, start, end, duration_s)
    ranges : channel -> (min, max) over the day [channel unit]
    has_test_heater : the manifest lists a known resistive heater (thermal-mass day)
    day_dir : the raw day folder the ingest read (from the day report), ``""`` if not given
    """

    day_id: str
    vehicle: str
    test_day: str
    scenario: str
    date: str
    n_rows: int
    gaps: list[dict[str, Any]] = field(default_factory=list)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    has_test_heater: bool = False
    day_dir: str = ""


@dataclass
class ReportInputs:
    """Everything a report is built from.

    Attributes
    ----------
    results : results root (``fits/``, ``validation/``, ``diagnosis/``)
    lake : lake root
    fits : model -> fit JSON (only the files present)
    validations : model -> validation JSON
    diagnoses : model -> diagnosis JSON
    days : lake days, sorted
    rejected : rejected days: ``{day_id, type, file, place, problem}``
    extra : other JSONs under ``results/`` (relative path -> dict), e.g. cross-validation
    lineage : records of ``results/lineage.jsonl`` (one per ``thermid extend`` decision)
    truth : day id -> testbench truth JSON of that day (empty for real data): the
        simulator's own parameters, found in ``<raw root>/_truth/<vehicle>/<test_day>.json``
    """

    results: Path
    lake: Path
    fits: dict[str, dict[str, Any]] = field(default_factory=dict)
    validations: dict[str, dict[str, Any]] = field(default_factory=dict)
    diagnoses: dict[str, dict[str, Any]] = field(default_factory=dict)
    days: list[DayInfo] = field(default_factory=list)
    rejected: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)
    lineage: list[dict[str, Any]] = field(default_factory=list)
    truth: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def testbench(self) -> bool:
        """The lake was written by thermid's own testbench (truth files found)."""
        return bool(self.truth)

    # ------------------------------------------------------------------ look-ups
    def day(self, day_id: str) -> DayInfo | None:
        """The :class:`DayInfo` of ``day_id``, ``None`` if not in the lake.

        A segment id ``"<vehicle>/<test_day>#<segment>"`` names its day.
        """
        day_id = day_id.split("#", 1)[0]
        for d in self.days:
            if d.day_id == day_id:
                return d
        return None

    def core(self, model: str) -> dict[str, Any] | None:
        """The grey-box fit-result dict of ``model`` (validation's full fit first)."""
        return fit_core(self.fits.get(model)) or fit_core(self.validations.get(model))

    def fitted_days(self, model: str) -> set[str]:
        """Days the fit of ``model`` was fitted on: its ``days`` list; for per-vehicle fits
        every vehicle's ``split`` fit list (the results' ``days`` where there is no split)."""
        raw = self.fits.get(model) or {}
        core = fit_core(raw)
        out = {x.get("id", "") for x in (core or {}).get("days") or [] if isinstance(x, dict)}
        split = (raw.get("split") or {}).get("vehicles") or {}
        for v in split.values():
            out |= set((v or {}).get("fit") or [])
        if not split:
            for res in vehicle_results(raw).values():
                out |= {x.get("id", "") for x in res.get("days") or [] if isinstance(x, dict)}
        return out - {""}

    def series(self, model: str) -> dict[str, dict[str, Any]]:
        """Day -> ``{time_s, output_names, predicted, residual, heldout}`` for ``model``.

        A series is held-out only when a fit that did not see the day predicted it: the
        validation file's series, or a fit-file series of a day listed under the held-out
        metrics and not among the days the fit was fitted on. A fit day's series is the fit
        on all days (its error is a fit error) even when the fit also reports a
        leave-one-day-out error for it. Held-out series from the validation file win over
        the fit's own series.
        """
        out: dict[str, dict[str, Any]] = {}
        core = fit_core(self.fits.get(model))
        raw = self.fits.get(model) or {}
        held_days = set(((core or {}).get("metrics") or {}).get("heldout") or {})
        held_days |= set((raw.get("metrics") or {}).get("heldout") or {})
        for v in ((raw.get("split") or {}).get("vehicles") or {}).values():
            held_days |= set((v or {}).get("heldout") or [])
        held_days -= self.fitted_days(model)
        for src in (raw, core or {}):
            for day, s in sorted((src.get("series") or {}).items()):
                n = normalise_series(s)
                if n is not None:
                    out[day] = {**n, "heldout": day.split("#", 1)[0] in held_days
                                or day in held_days}
        val = self.validations.get(model) or {}
        for key in ("heldout_series", "series"):
            for day, s in sorted((val.get(key) or {}).items()):
                n = normalise_series(s)
                if n is not None:
                    out[day] = {**n, "heldout": True}
        return out

    def heldout_metrics(self, model: str) -> dict[str, dict[str, dict[str, float]]]:
        """Day -> channel -> metric dict of the held-out days of ``model``."""
        val = self.validations.get(model) or {}
        got = val.get("heldout_metrics") or (val.get("metrics") or {}).get("heldout")
        if got:
            return got
        core = self.core(model) or {}
        if not core and vehicle_results(self.fits.get(model)):
            core = self.fits[model]  # per-vehicle fits: metrics merged over the vehicles
        held = (core.get("metrics") or {}).get("heldout") or {}
        return {d: {ch: m for ch, m in chans.items() if isinstance(m, dict)}
                for d, chans in held.items() if isinstance(chans, dict)}

    def overall_heldout(self, model: str) -> dict[str, dict[str, float]]:
        """Channel -> pooled held-out metric dict of ``model`` (empty if not given)."""
        val = self.validations.get(model) or {}
        got = val.get("overall_metrics") or (val.get("metrics") or {}).get("overall")
        if got:
            return got
        return ((self.fits.get(model) or {}).get("metrics") or {}).get("heldout_pooled") or {}

    def heldout_days(self, model: str) -> list[str]:
        """Days with a held-out prediction of ``model``."""
        return sorted(self.heldout_metrics(model))

    def lake_frame(self, day_id: str, columns: list[str] | None = None):
        """The fused lake table of ``day_id`` (only ``columns`` that exist), or ``None``."""
        import pyarrow.parquet as pq

        from thermid.pipelines.lake import partition_dir

        vehicle, _, test_day = day_id.split("#", 1)[0].partition("/")
        p = partition_dir(self.lake, "fused", vehicle, test_day) / "part-0.parquet"
        if not p.is_file():
            return None
        names = pq.read_schema(p).names
        cols = None if columns is None else [c for c in columns if c in names]
        return pq.read_table(p, columns=cols).to_pandas()


def _day_infos(lake: Path) -> list[DayInfo]:
    import pyarrow.parquet as pq

    from thermid.pipelines.lake import list_days, partition_dir, read_day_report

    out = []
    for key in list_days(lake):
        try:
            rep = read_day_report(lake, key.vehicle, key.test_day)
        except FileNotFoundError:
            rep = {}
        man = rep.get("manifest") or {}
        p = partition_dir(lake, "fused", key.vehicle, key.test_day) / "part-0.parquet"
        names = pq.read_schema(p).names
        cols = [c for c in COVERAGE_CHANNELS if c in names]
        ranges: dict[str, tuple[float, float]] = {}
        if cols:
            tab = pq.read_table(p, columns=cols).to_pandas()
            for c in cols:
                v = tab[c].to_numpy(dtype=float)
                v = v[np.isfinite(v)]
                if v.size:
                    ranges[c] = (float(v.min()), float(v.max()))
        out.append(DayInfo(
            day_id=f"{key.vehicle}/{key.test_day}", vehicle=key.vehicle, test_day=key.test_day,
            scenario=str(man.get("scenario", "")), date=str(man.get("date", "")),
            n_rows=int(rep.get("n_rows") or 0), gaps=list(rep.get("gaps") or []),
            ranges=ranges, has_test_heater=bool(man.get("test_heater")),
            day_dir=str(rep.get("day_dir") or ""),
        ))
    return out


def _rejected(lake: Path) -> list[dict[str, Any]]:
    out = []
    for p in sorted((lake / "rejected").glob("*.json")):
        d = json.loads(p.read_text(encoding="utf-8"))
        err = d.get("error") or {}
        out.append({"day_id": f"{d.get('vehicle_id', '?')}/{d.get('test_day', '?')}",
                    "type": err.get("type", ""), "file": err.get("file", ""),
                    "place": err.get("place") or "", "problem": err.get("problem")
                    or err.get("message", "")})
    return out


def truth_files(days: list[DayInfo], truth_dir: str | Path | None = None) -> dict[str, Path]:
    """Day id -> testbench truth file ``<truth>/<vehicle>/<test_day>.json`` that exists.

    ``truth_dir`` given: looked up there only. Else beside each day's raw data: the day
    report's ``day_dir`` is ``<raw>/<vehicle>/<test_day>``, the truth ``<raw>/_truth``.
    """
    out = {}
    for d in days:
        if truth_dir is not None:
            p = Path(truth_dir) / d.vehicle / f"{d.test_day}.json"
        elif d.day_dir:
            p = day_truth_path(d.day_dir, d.vehicle, d.test_day)
        else:
            continue
        if p is not None and p.is_file():
            out[d.day_id] = p
    return out


def load_truth(days: list[DayInfo], truth_dir: str | Path | None = None
               ) -> dict[str, dict[str, Any]]:
    """Day id -> the testbench truth's ``parameters`` [SI, the simulator's names],
    ``hidden_effects`` and ``vehicle_factors`` (only what the report shows)."""
    out = {}
    for day_id, p in sorted(truth_files(days, truth_dir).items()):
        d = read_json(p) or {}
        model = d.get("model") or {}
        params = model.get("parameters") or d.get("parameters") or {}
        out[day_id] = {
            "file": p.as_posix(),
            "parameters": {k: float(v) for k, v in params.items()
                           if isinstance(v, int | float) and not isinstance(v, bool)},
            "hidden_effects": [str(x) for x in d.get("hidden_effects") or []],
            "truth": str((d.get("truth_options") or {}).get("truth", "")
                         or d.get("truth", "") or ""),
        }
    return out


RESULT_FOLDERS = ("fits", "validation", "diagnosis")
"""Sub-folders of a results root that hold result JSON files."""


def require_results(results: str | Path) -> list[Path]:
    """The result files under ``results`` (``<sub>/*.json`` of :data:`RESULT_FOLDERS`),
    checked to be at least one.

    Raises
    ------
    ResultsError
        No folder at ``results``, or no result file in it.
    """
    root = Path(results)
    if not root.is_dir():
        raise ResultsError(f"no results folder at {root} — it does not exist — run the fits "
                           "first (thermid fit ..., or dvc repro) or give --results")
    files = [p for sub in RESULT_FOLDERS for p in sorted((root / sub).glob("*.json"))]
    if not files:
        raise ResultsError(f"no result file in {root} — {'/, '.join(RESULT_FOLDERS)}/ hold no "
                           "*.json — run the fits first (thermid fit ..., or dvc repro) or give "
                           "--results")
    return files


def load_inputs(results: str | Path = "results", lake: str | Path = "lake",
                truth_dir: str | Path | None = None) -> ReportInputs:
    """Read every result file under ``results`` and the day reports of ``lake``.

    Parameters
    ----------
    results : results root: ``fits/<model>.json``, ``validation/<model>.json``,
        ``diagnosis/<model>.json`` (any subset)
    lake : lake root (``days/``, ``fused/``, ``rejected/``, ``manifest.json``)
    truth_dir : testbench truth folder (``<vehicle>/<test_day>.json``); ``None``: looked
        for as ``_truth`` beside the raw data the lake's day reports name
    """
    results, lake = Path(results), Path(lake)
    inp = ReportInputs(results=results, lake=lake)
    for sub, target in (("fits", inp.fits), ("validation", inp.validations),
                        ("diagnosis", inp.diagnoses)):
        for p in sorted((results / sub).glob("*.json")):
            d = read_json(p)
            if d is not None:
                target[p.stem] = d
    for p in sorted(results.rglob("*.json")):
        rel = p.relative_to(results).as_posix()
        if rel.split("/")[0] in ("fits", "validation", "diagnosis") or rel == "last_metrics.json":
            continue
        d = read_json(p)
        if d is not None:
            inp.extra[rel] = d
    lin = results / "lineage.jsonl"  # `thermid extend` appends one JSON object per edit
    if lin.is_file():
        for n, line in enumerate(lin.read_text(encoding="utf-8").splitlines(), 1):
            if line.strip():
                try:
                    inp.lineage.append(json.loads(line))
                except json.JSONDecodeError as exc:
                    raise ConfigError(f"{lin}, line {n}: not valid JSON ({exc})") from exc
    if (lake / "fused").is_dir():
        inp.days = _day_infos(lake)
        inp.truth = load_truth(inp.days, truth_dir)
    inp.rejected = _rejected(lake)
    return inp
