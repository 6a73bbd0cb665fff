"""Cabin blower: fan setting -> air volume flow, by vent mode and engine state (§2.4, Fig. 4.2).

The thesis measured the blower on a flow bench (orifice plate + oil manometer, §2.4) for
each fan setting with the vents on face ("forward only") or defrost, engine off or on.
:class:`BlowerCurve` holds such a table and interpolates it; the default curve is the
plausible shape of Fig. 4.2 (defrost restricts the flow; engine on raises the blower
supply voltage slightly).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from thermid.errors import ConfigError

VENT_MODES: tuple[str, ...] = ("face", "defrost")
AIR_DENSITY_KG_M3 = 1.2  # at ~20 degC, sea level; use :func:`air_density_kg_m3` otherwise


def air_density_kg_m3(temp_degC: np.ndarray | float, pressure_Pa: float = 101325.0) -> np.ndarray:
    """Dry-air density from the ideal gas law, rho = p / (R T) [kg m^-3].

    Parameters
    ----------
    temp_degC : air temperature [degC]
    pressure_Pa : absolute pressure [Pa]
    """
    return pressure_Pa / (287.058 * (np.asarray(temp_degC, dtype=float) + 273.15))


def _key(vent_mode: str, engine_on: bool) -> str:
    if vent_mode not in VENT_MODES:
        raise ConfigError(f"vent_mode must be one of {VENT_MODES}, got {vent_mode!r}")
    return f"{vent_mode}/engine_{'on' if engine_on else 'off'}"


@dataclass(frozen=True)
class BlowerCurve:
    """Volume flow per fan setting for each (vent mode, engine state).

    Attributes
    ----------
    fan_settings : fan settings measured, increasing (e.g. 0..8) [-]
    flows_m3_s : key ``"face/engine_off"`` etc. -> volume flow at each setting [m^3 s^-1]
    source : where the curve comes from ("default", or a fit result id)
    """

    fan_settings: tuple[float, ...]
    flows_m3_s: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    source: str = "default"

    def __post_init__(self) -> None:
        s = np.asarray(self.fan_settings, dtype=float)
        if s.ndim != 1 or s.size < 2 or np.any(np.diff(s) <= 0):
            raise ConfigError("BlowerCurve.fan_settings must be >= 2 strictly increasing values")
        for k, v in self.flows_m3_s.items():
            if len(v) != s.size:
                raise ConfigError(f"BlowerCurve[{k}] has {len(v)} flows for {s.size} settings")

    def volume_flow_m3_s(
        self, fan_setting: np.ndarray | float, vent_mode: str = "face", engine_on: bool = False
    ) -> np.ndarray:
        """Interpolated volume flow [m^3 s^-1] at ``fan_setting`` [-] (clipped to the table)."""
        key = _key(vent_mode, engine_on)
        if key not in self.flows_m3_s:
            raise ConfigError(f"BlowerCurve has no data for {key}; has {sorted(self.flows_m3_s)}")
        return np.interp(
            np.asarray(fan_setting, dtype=float), self.fan_settings, self.flows_m3_s[key]
        )

    def mass_flow_kg_s(
        self,
        fan_setting: np.ndarray | float,
        vent_mode: str = "face",
        engine_on: bool = False,
        air_temp_degC: np.ndarray | float = 20.0,
    ) -> np.ndarray:
        """Air mass flow [kg s^-1] = rho(T) * volume flow."""
        return air_density_kg_m3(air_temp_degC) * self.volume_flow_m3_s(
            fan_setting, vent_mode, engine_on
        )

    def to_dict(self) -> dict:
        return {
            "fan_settings": list(self.fan_settings),
            "flows_m3_s": {k: list(v) for k, v in sorted(self.flows_m3_s.items())},
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> BlowerCurve:
        return cls(
            tuple(float(x) for x in d["fan_settings"]),
            {k: tuple(float(x) for x in v) for k, v in d["flows_m3_s"].items()},
            d.get("source", "file"),
        )


def default_blower_curve() -> BlowerCurve:
    """A plausible Volt Gen II blower curve (shape of Fig. 4.2), 8 fan settings.

    Face vents: ~0.018 m^3/s at setting 1 rising to ~0.11 m^3/s at setting 8 with a
    slightly concave shape; defrost ~18 % lower (higher duct resistance); engine on +4 %
    (blower motor supply voltage 14 V instead of 12.6 V).
    """
    s = np.arange(0, 9, dtype=float)
    face = 0.11 * (s / 8.0) ** 0.85
    curves = {}
    for mode, k_mode in (("face", 1.0), ("defrost", 0.82)):
        for eng, k_eng in ((False, 1.0), (True, 1.04)):
            curves[_key(mode, eng)] = tuple(np.round(face * k_mode * k_eng, 6).tolist())
    return BlowerCurve(tuple(s.tolist()), curves, "default")


def blower_pct_to_setting(blower_pct: np.ndarray | float, n_settings: int = 8) -> np.ndarray:
    """CAN blower command [%] -> fan setting [-] on a 0..n_settings scale (linear)."""
    return np.clip(np.asarray(blower_pct, dtype=float), 0.0, 100.0) / 100.0 * n_settings
