"""Readers of raw test-day files, one module per source format.

CAN logs (``.blf``, ``.asc``, candump ``.log``, ``.mf4``) are read by
:func:`thermid.pipelines.readers.can_logs.read_can_log` into :class:`CanFrames`.
"""

from .can_logs import CanFrames, read_can_log

__all__ = ["CanFrames", "read_can_log"]

# non-CAN readers (easylog, toa5, anl, mapped, flowbench) and the suffix/folder registry
from .anl import read_anl  # noqa: E402
from .easylog import read_easylog  # noqa: E402
from .flowbench import read_flowbench  # noqa: E402
from .mapped import read_mapped  # noqa: E402
from .registry import READERS, read_any, reader_for  # noqa: E402
from .toa5 import read_toa5  # noqa: E402

__all__ += ["READERS", "read_anl", "read_any", "read_easylog", "read_flowbench", "read_mapped",
            "read_toa5", "reader_for"]
