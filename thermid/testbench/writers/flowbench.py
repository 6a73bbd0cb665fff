"""Flow-bench writer: orifice-plate manometer readings of the HVAC blower.

File layout (project format, UTF-8, LF)::

    # thermid flow bench, sharp-edged orifice plate in a 4 in schedule-40 PVC pipe
    # orifice_bore_m: 0.065
    # pipe_diameter_m: 0.1023
    # beta: 0.6354
    # manometer: inclined oil manometer, reading resolution 2.5 Pa
    fan_setting,vent_mode,engine_on,manometer_dp_Pa,orifice_bore_m,pipe_diameter_m,air_temp_degC,air_pressure_Pa
    1,face,0,12.5,0.065,0.1023,21.3,98650

Read it with ``pandas.read_csv(path, comment="#")``. One row per fan setting, vent
mode (``face`` | ``defrost``) and engine state (0/1), in the order given.
Geometry: 65 mm bore; 4 in schedule-40 PVC has 114.3 mm OD and 6.02 mm wall, so
an inside diameter of 102.3 mm (4.026 in), the diameter used here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from thermid.errors import ConfigError
from thermid.testbench import sensors

__all__ = ["ORIFICE_BORE_M", "PIPE_DIAMETER_M", "FLOWBENCH_COLUMNS", "write_flowbench"]

#: Orifice bore [m].
ORIFICE_BORE_M = 0.065
#: Inside diameter of 4 in schedule-40 PVC pipe [m] (4.026 in).
PIPE_DIAMETER_M = 0.1023

FLOWBENCH_COLUMNS = [
    "fan_setting",
    "vent_mode",
    "engine_on",
    "manometer_dp_Pa",
    "orifice_bore_m",
    "pipe_diameter_m",
    "air_temp_degC",
    "air_pressure_Pa",
]


def _setting(value: object) -> str:
    v = float(value)  # type: ignore[arg-type]
    return str(int(v)) if v.is_integer() else f"{v:g}"


def write_flowbench(
    path: Path,
    readings: pd.DataFrame,
    rng: np.random.Generator,
    *,
    manometer_sigma_Pa: float = 1.0,
    manometer_resolution_Pa: float = 2.5,
    orifice_bore_m: float = ORIFICE_BORE_M,
    pipe_diameter_m: float = PIPE_DIAMETER_M,
) -> Path:
    """Write flow-bench readings with manometer noise.

    Parameters
    ----------
    path : output ``.csv`` file
    readings : one row per operating point with ``fan_setting`` (int),
        ``vent_mode`` (``"face"``/``"defrost"`` or 0/1), ``engine_on`` (0/1) and the
        true orifice pressure drop ``dp_Pa`` [Pa]; optional ``air_temp_degC`` [degC]
        (default 20) and ``air_pressure_Pa`` [Pa] (default 101325)
    rng : seeded generator for the manometer reading noise
    manometer_sigma_Pa : reading noise standard deviation [Pa]
    manometer_resolution_Pa : reading resolution [Pa]
    orifice_bore_m, pipe_diameter_m : plate geometry [m]

    Returns
    -------
    Path written.
    """
    missing = {"fan_setting", "vent_mode", "engine_on", "dp_Pa"} - set(readings.columns)
    if missing:
        raise ConfigError(f"flow-bench readings lack columns {sorted(missing)}")
    vent = readings["vent_mode"].map(lambda v: {0: "face", 1: "defrost"}.get(v, v)).astype(str)
    bad = set(vent) - {"face", "defrost"}
    if bad:
        raise ConfigError(f"flow-bench vent_mode must be face|defrost or 0|1, got {sorted(bad)}")
    dp = sensors.quantise(
        sensors.gaussian_noise(readings["dp_Pa"].to_numpy(float), manometer_sigma_Pa, rng),
        manometer_resolution_Pa,
    )
    n = len(readings)
    temp = readings["air_temp_degC"] if "air_temp_degC" in readings else pd.Series([20.0] * n)
    pres = readings["air_pressure_Pa"] if "air_pressure_Pa" in readings else pd.Series([101325.0] * n)
    beta = orifice_bore_m / pipe_diameter_m
    header = [
        "# thermid flow bench, sharp-edged orifice plate in a 4 in schedule-40 PVC pipe",
        f"# orifice_bore_m: {orifice_bore_m:g}",
        f"# pipe_diameter_m: {pipe_diameter_m:g}",
        f"# beta: {beta:.4f}",
        f"# manometer: inclined oil manometer, reading resolution {manometer_resolution_Pa:g} Pa",
        ",".join(FLOWBENCH_COLUMNS),
    ]
    rows = []
    for i in range(n):
        rows.append(
            ",".join(
                [
                    _setting(readings["fan_setting"].iloc[i]),
                    vent.iloc[i],
                    str(int(readings["engine_on"].iloc[i])),
                    f"{dp[i] + 0.0:g}",
                    f"{orifice_bore_m:g}",
                    f"{pipe_diameter_m:g}",
                    f"{round(float(temp.iloc[i]), 1) + 0.0:g}",
                    f"{round(float(pres.iloc[i]), -1):.0f}",
                ]
            )
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(header + rows) + "\n", encoding="utf-8", newline="\n")
    return path
