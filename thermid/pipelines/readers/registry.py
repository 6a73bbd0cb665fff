"""Pick the reader of a raw file by its folder and suffix (``read_any``).

:data:`READERS` maps a reader name to ``(function, folders, suffixes, sniff)``; the first
reader whose folder matches the file's parent folder wins, else the first whose suffix
and content sniff match. Readers added with :func:`register_reader` join the table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from thermid.errors import ReaderError


@dataclass(frozen=True)
class ReaderSpec:
    """One entry of the reader table.

    Attributes
    ----------
    name : reader name (``"easylog"``)
    function : ``f(path, **kwargs) -> (data, metadata)`` (CAN: ``-> CanFrames``)
    folders : day sub-folders whose files this reader reads (``("easylog",)``)
    suffixes : lower-case suffixes (``(".csv", ".txt")``)
    sniff : ``f(first_bytes) -> bool`` telling whether the content looks right, or ``None``
    """

    name: str
    function: Callable[..., Any]
    folders: tuple[str, ...]
    suffixes: tuple[str, ...]
    sniff: Callable[[bytes], bool] | None = None


def _can(path, **kw):
    from thermid.pipelines.readers.can_logs import read_can_log

    return read_can_log(path, **kw)


def _easylog(path, **kw):
    from thermid.pipelines.readers.easylog import read_easylog

    return read_easylog(path, **kw)


def _toa5(path, **kw):
    from thermid.pipelines.readers.toa5 import read_toa5

    return read_toa5(path, **kw)


def _flowbench(path, **kw):
    from thermid.pipelines.readers.flowbench import read_flowbench

    return read_flowbench(path, **kw)


def _anl(path, **kw):
    from thermid.pipelines.readers.anl import read_anl

    return read_anl(path, **kw)


def _decode_head(head: bytes) -> str:
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return head.decode("utf-16", errors="ignore")
    return head.decode("cp1252", errors="ignore")


READERS: list[ReaderSpec] = [
    ReaderSpec("can", _can, ("can",), (".blf", ".asc", ".log", ".mf4")),
    ReaderSpec("toa5", _toa5, ("weather",), (".dat",),
               lambda h: _decode_head(h).lstrip('\ufeff"').startswith("TOA5")),
    ReaderSpec("flowbench", _flowbench, ("flowbench",), (".csv",),
               lambda h: "manometer_dp_Pa" in _decode_head(h)),
    ReaderSpec("anl_d3", _anl, ("dyno", "anl"), (".txt", ".csv"),
               lambda h: "Time[s]" in _decode_head(h).splitlines()[0] if h else False),
    ReaderSpec("easylog", _easylog, ("easylog",), (".csv", ".txt"),
               lambda h: "Time" in _decode_head(h) and "(" in _decode_head(h)),
]
"""The reader table, in order of precedence."""


def register_reader(spec: ReaderSpec, *, first: bool = False) -> None:
    """Add a reader to :data:`READERS` (at the front if ``first``)."""
    if first:
        READERS.insert(0, spec)
    else:
        READERS.append(spec)


def reader_for(path: str | Path) -> ReaderSpec:
    """The reader :func:`read_any` would use for ``path``.

    Raises
    ------
    ReaderError
        No reader fits; the message lists what was tried and why each did not fit.
    """
    p = Path(path)
    folder = p.parent.name.lower()
    suffix = p.suffix.lower()
    for spec in READERS:
        if folder in spec.folders and (suffix in spec.suffixes):
            return spec
    head = b""
    if p.is_file():
        with open(p, "rb") as fh:
            head = fh.read(2048)
    tried = []
    for spec in READERS:
        if suffix not in spec.suffixes:
            tried.append(f"{spec.name} (suffix {suffix!r} not in {list(spec.suffixes)})")
            continue
        if spec.sniff is None or spec.sniff(head):
            return spec
        tried.append(f"{spec.name} (content does not look like {spec.name})")
    raise ReaderError(p, None, f"no reader for this file (folder {folder!r}, suffix "
                      f"{suffix!r}); tried: " + "; ".join(tried))


def read_any(path: str | Path, **kwargs: Any) -> Any:
    """Read any raw file with the reader chosen by folder, suffix and content.

    Parameters
    ----------
    path : raw file
    **kwargs : passed to the reader (``tz=``, ``lenient=``)

    Returns
    -------
    Whatever the reader returns: ``(DataFrame, metadata)``, or ``CanFrames`` for CAN logs.

    Raises
    ------
    ReaderError
        No reader fits (listing what was tried), or the reader's own error.
    """
    return reader_for(path).function(path, **kwargs)
