"""Readers of raw test-day files, one module per source format.

CAN logs (``.blf``, ``.asc``, candump ``.log``, ``.mf4``) are read by
:func:`thermid.pipelines.readers.can_logs.read_can_log` into :class:`CanFrames`.
"""

from .can_logs import CanFrames, read_can_log

__all__ = ["CanFrames", "read_can_log"]
