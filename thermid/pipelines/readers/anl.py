"""Argonne ANL D3 chassis-dyno text exports, through the shipped ``anl_d3`` mapping.

The D3 export is a delimited text file (tab or comma) with the unit of each column in
brackets: ``Time[s]``, ``Dyno_Spd[mph]``, ``Eng_FuelFlow_Direct_DI[ccps]``. The mapping
``thermid/pipelines/mappings/anl_d3.yaml`` turns these into ``time_s`` [s],
``vehicle_speed_m_s`` [m/s] and ``fuel_rate_kg_s`` [kg/s] (gasoline 745 kg m⁻³).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from thermid.pipelines.readers.mapped import builtin_mapping, read_mapped


def read_anl(path: str | Path, *, mapping: str | Path | dict | None = None,
             ) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read an ANL D3 dyno file.

    Parameters
    ----------
    path : the D3 ``.txt`` export
    mapping : another mapping to use instead of the built-in ``anl_d3``

    Returns
    -------
    data, metadata : as :func:`thermid.pipelines.readers.mapped.read_mapped`
    """
    return read_mapped(path, mapping if mapping is not None else builtin_mapping("anl_d3"))
