"""Diagnose-and-extend: localise model error, rank missing effects three ways, add one.

Public API: :func:`~thermid.ident.diagnose.compare.compare`,
:func:`~thermid.ident.diagnose.rank.diagnose`,
:func:`~thermid.ident.diagnose.extend.extend`, :data:`~.candidates.CANDIDATES`,
:mod:`.localise`, :mod:`.lineage`, :mod:`.figures`, :func:`~.lakefit.fit_days` (a fit's
lake days as :class:`~thermid.ident.replay.DayReplay`\\ s).
"""

from thermid.ident.diagnose.candidates import CANDIDATES, Candidate, candidate_from_effect
from thermid.ident.diagnose.compare import Comparison, compare
from thermid.ident.diagnose.extend import Extension, extend
from thermid.ident.diagnose.lakefit import FitDays, fit_days
from thermid.ident.diagnose.lineage import append_lineage, read_lineage
from thermid.ident.diagnose.rank import Diagnosis, diagnose

__all__ = ["CANDIDATES", "Candidate", "Comparison", "Diagnosis", "Extension", "FitDays",
           "append_lineage", "candidate_from_effect", "compare", "diagnose", "extend",
           "fit_days", "read_lineage"]
