"""Diagnose-and-extend: localise model error, rank missing effects three ways, add one.

Public API: :func:`~thermid.ident.diagnose.rank.diagnose`,
:func:`~thermid.ident.diagnose.extend.extend`, :data:`~.candidates.CANDIDATES`,
:mod:`.localise`, :mod:`.lineage`, :class:`~.vehicle_problem.VehicleDayProblem`.
"""

from thermid.ident.diagnose.candidates import CANDIDATES, Candidate, candidate_from_effect
from thermid.ident.diagnose.extend import Extension, extend
from thermid.ident.diagnose.lineage import append_lineage, read_lineage
from thermid.ident.diagnose.rank import Diagnosis, diagnose
from thermid.ident.diagnose.vehicle_problem import VehicleDayProblem

__all__ = ["CANDIDATES", "Candidate", "Diagnosis", "Extension", "VehicleDayProblem",
           "append_lineage", "candidate_from_effect", "diagnose", "extend", "read_lineage"]
