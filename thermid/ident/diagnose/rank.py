"""The three views side by side, agreement statements and confounding.

(a) score test with the predicted drop of the squared error before a full refit
(:mod:`.score`: one step, refined by a few Gauss-Newton steps when significant), (b) the
unknown heat flow from the Kalman smoother regressed on the candidates
(:mod:`.disturbance`), (c) prewhitened cross-correlation of the residual with each
candidate's signature (:mod:`.localise`). Two candidates whose projected sensitivities
correlate with ``|corr| > 0.9`` on these days cannot be separated by them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from thermid.ident.diagnose.candidates import Candidate, candidates_for, family_of_node
from thermid.ident.diagnose.disturbance import (
    MEASURED_NODE,
    candidate_signature,
    estimate_disturbance,
    linearise,
    regress_on_candidates,
    sensitivity_by_day,
)
from thermid.ident.diagnose.localise import fit_ar, prewhitened_ccf
from thermid.ident.diagnose.score import (
    REFIT_STEPS,
    ScoreResult,
    compute_sensitivities,
    projected_sensitivities,
    refine_predictions,
    score_tests,
)

CONFOUND_CORR = 0.9
"""|corr| of projected sensitivities above which two candidates cannot be separated."""


@dataclass
class Diagnosis:
    """Ranked candidates of one model on some days.

    Attributes
    ----------
    rows : one dict per candidate: score view, disturbance view, xcorr view, ranks
    ranking : candidate names in the order of view (a) (predicted drop)
    best : the candidate all evidence points to, ``None`` if it cannot be separated
    confounded : pairs (a, b, corr) with |corr| > 0.9
    statements : agreement, disagreement and confounding, in words
    sse : current sum of squared errors [unit^2]
    """

    rows: list[dict]
    ranking: list[str]
    best: str | None
    confounded: list[tuple[str, str, float]]
    statements: list[str]
    sse: float
    extras: dict = field(default_factory=dict)

    def row(self, name: str) -> dict:
        return next(r for r in self.rows if r["candidate"] == name)

    def to_dict(self) -> dict:
        return {"rows": self.rows, "ranking": self.ranking, "best": self.best,
                "confounded": [list(c) for c in self.confounded],
                "statements": self.statements, "sse": self.sse}


SMALL_SHARE = 0.01
"""A significant candidate predicted to remove less than this share of the squared error
is reported as small [-]."""


def _order(values: dict[str, float]) -> list[str]:
    return sorted(values, key=lambda k: (-values[k], k))


def diagnose(problems: Sequence, values, template, candidates: Sequence[Candidate] | None = None,
             *, views: Sequence[str] = ("a", "b", "c"), max_lag: int = 30,
             refit_steps: int = REFIT_STEPS) -> Diagnosis:
    """Rank candidate effects three ways for a fitted model.

    Parameters
    ----------
    problems : :class:`~thermid.ident.replay.DayReplay` days
        with the fitted structure
    values : fitted values (``FitResult.values()``) [their units]
    template : the fitter's parameter set
    candidates : default: every library candidate of the measured families whose
        signals the days have and that the model lacks
    views : which views to compute (``"a"`` is always computed)
    max_lag : cross-correlation lags [samples]
    refit_steps : Gauss-Newton steps of the predicted drop before a full refit of the
        candidates significant at 5 % and the three leading ones
        (:func:`~.score.refine_predictions`; 0: the one-step prediction only)
    """
    p0 = problems[0]
    fams = sorted({family_of_node(MEASURED_NODE[o]) for o in p0.output_names if o in MEASURED_NODE})
    if candidates is None:
        avail = set.intersection(*[set(p.inputs.columns) for p in problems])
        candidates = candidates_for(p0.model, fams, avail)
        candidates = [c for c in candidates if all(
            np.ptp(np.concatenate([p.inputs[s].to_numpy() for p in problems])) > 0
            or np.any(np.concatenate([p.inputs[s].to_numpy() for p in problems]) != 0)
            for s in c.signals)]
    candidates = list(candidates)
    sens = compute_sensitivities(problems, values, template, candidates)
    score = score_tests(sens, candidates)
    refits: dict = {}
    score = refine_predictions(problems, values, template, candidates, score,
                               float(sens.r @ sens.r), n_steps=refit_steps, store=refits)
    names = [c.name for c in candidates if c.name in score]
    by = {c.name: c for c in candidates}
    # ---- views (b) and (c)
    dist, xc, extras = {}, {}, {}
    if ("b" in views or "c" in views) and fams:
        fam = fams[0]
        ch = next(i for i, o in enumerate(p0.output_names) if o in MEASURED_NODE)
        lins = {p.day_id: linearise(p, values, template, fam) for p in problems}
        nz = {}
        for d, c_, idx, sl in sens.blocks:
            if c_ != ch:
                continue
            z = np.zeros((problems[d].time_s.size, sens.J.shape[1]))
            z[idx] = sens.J[sl]
            nz[problems[d].day_id] = z
        sigs = {}
        for n in names:
            sb = sensitivity_by_day(sens, n, problems, ch)
            parts, node = [], None
            for p in problems:
                node, q = candidate_signature(by[n], lins[p.day_id], p.dt_s, sb[p.day_id])
                parts.append(q)
            sigs[n] = (node, np.concatenate(parts))
        if "b" in views:
            node = lins[p0.day_id].nodes[0]
            est = estimate_disturbance(problems, values, template, fam, node, ch,
                                       linearisations=lins, nuisance=nz)
            dist = regress_on_candidates({node: est}, sigs, [by[n] for n in names])
            extras["disturbance"] = est
            extras["signatures"] = sigs
            extras["linearisations"] = [lins[p.day_id] for p in problems]
            extras["output_nuisance"] = np.vstack([
                nz.get(p.day_id, np.zeros((p.time_s.size, sens.J.shape[1]))) for p in problems])
            extras["measured_channel"] = ch
        if "c" in views:
            e = np.concatenate([sens.residuals[p.day_id][:, ch] for p in problems])
            ok = np.isfinite(e)
            a = fit_ar(e[ok])
            for n in names:
                c, bnd = prewhitened_ccf(e[ok], sigs[n][1][ok], max_lag, a)
                k = int(np.argmax(np.abs(c)))
                xc[n] = {"max_abs_ccf": float(abs(c[k])), "lag_samples": k, "bound": bnd}
    # ---- ranks
    ra = _order({n: score[n].predicted_drop for n in names})
    rb = _order({n: dist[n].r2 for n in names if n in dist}) if dist else []
    rc = _order({n: xc[n]["max_abs_ccf"] for n in names if n in xc}) if xc else []
    proj = projected_sensitivities(sens)
    conf = []
    for i, a_ in enumerate(ra):
        for b_ in ra[i + 1:]:
            va, vb = proj[a_], proj[b_]
            den = float(np.linalg.norm(va) * np.linalg.norm(vb))
            corr = float(va @ vb) / den if den > 0 else 0.0
            if abs(corr) > CONFOUND_CORR:
                conf.append((a_, b_, corr))
    rows = []
    for n in ra:
        s = score[n]
        row = {"candidate": n, **by[n].describe(), **{f"score_{k}": v for k, v in s.to_dict().items()
                                                      if k != "candidate"},
               "rank_a": ra.index(n) + 1}
        if n in dist:
            row.update({f"kf_{k}": v for k, v in dist[n].to_dict().items() if k != "candidate"})
            row["rank_b"] = rb.index(n) + 1
        if n in xc:
            row.update({f"xcorr_{k}": v for k, v in xc[n].items()})
            row["rank_c"] = rc.index(n) + 1
        rows.append(row)
    best, st = verdict(ra, rb, rc, score, conf, refined=refit_steps > 0)
    return Diagnosis(rows, ra, best, conf, st, float(sens.r @ sens.r),
                     {**extras, "sensitivities": sens, "score": score, "disturbance_fits": dist,
                      "refit_predictions": refits})


def verdict(ra: Sequence[str], rb: Sequence[str], rc: Sequence[str],
            score: Mapping[str, ScoreResult], confounded: Sequence[tuple[str, str, float]],
            *, refined: bool = False) -> tuple[str | None, list[str]]:
    """The candidate all evidence points to (``None`` if none) and the statements saying
    why: significance (Holm), agreement of the views, confounding, practical size, sign.

    Parameters
    ----------
    ra, rb, rc : candidates ranked by view (a), (b), (c) (empty if not computed)
    score : view (a) results by candidate
    confounded : ``(a, b, correlation)`` pairs whose projected sensitivities correlate
        above :data:`CONFOUND_CORR`
    refined : the significant candidates' predictions were refined by Gauss-Newton steps
        (:func:`~.score.refine_predictions`); one still ``"linear"`` then is one whose
        steps lowered nothing from either start, and it is not named: a refit would not
        realise its one-step prediction
    """
    st: list[str] = []
    top = {"a": ra[0] if ra else None, "b": rb[0] if rb else None, "c": rc[0] if rc else None}
    tops = {v for v in top.values() if v is not None}
    best = ra[0] if ra else None
    if best is not None and not score[best].significant:
        sig = [n for n in ra if score[n].significant]
        if sig:
            st.append(f"the largest predicted drop, {best}, is not significant at 5 % (Holm, "
                      f"p = {score[best].p_holm:.2g}); significant: " + ", ".join(
                          f"{n} (p = {score[n].p_holm:.2g})" for n in sig)
                      + "; refit with extend to decide")
        else:
            st.append(f"no candidate is significant at 5 % (Holm); the best, {best}, has "
                      f"p = {score[best].p_holm:.2g}")
        best = None
    elif len(tops) == 1 and best is not None:
        st.append(f"all views rank {best} first (predicted drop "
                  f"{100 * score[best].predicted_share:.0f} % of the squared error)")
    elif best is not None:
        st.append("the views disagree: " + ", ".join(f"view ({k}) ranks {v} first"
                                                  for k, v in top.items() if v))
    for a_, b_, corr in confounded:
        if best in (a_, b_):
            st.append(f"{a_} and {b_} cannot be separated on these days (correlation of "
                      f"their sensitivities {corr:.2f})")
            best = None
    top_a = ra[0] if ra else None
    if top_a is not None and score[top_a].significant and score[top_a].predicted_share < SMALL_SHARE:
        st.append(f"{top_a} is significant but small: it would remove "
                  f"{100 * score[top_a].predicted_share:.2g} % of the squared error (the "
                  "model misses little that these candidates describe)")
    if best is not None and refined and score[best].predicted_drop_method == "linear":
        st.append(f"{best}: a Gauss-Newton refit with the existing parameters lowers nothing, from "
                  f"the fit or from their priors (one-step prediction "
                  f"{100 * score[best].predicted_share:.0f} %); it is not named as the answer")
        best = None
    if best is not None and not score[best].sign_ok:
        st.append(f"{best}: the predicted parameter {score[best].beta_hat:.3g} has the wrong sign; "
                  "it is not named as the answer")
        best = None
    return best, st
