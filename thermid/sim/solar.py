"""Solar geometry and irradiance on each cabin surface (§3.2.7, Appendix B.3).

Sun position comes from :func:`pvlib.solarposition.get_solarposition` (not re-implemented).
GHI is split into DHI and DNI with the Reindl decomposition, Eq. (B.1)-(B.2), and each
surface's irradiance follows the transposition of Eq. (3.12) with Eq. (B.3)-(B.7).

The effective sky temperature of the shell's long-wave exchange, Eq. (3.8), is Swinbank's
clear sky (:func:`sky_temperature_degC`) or follows the cloud cover that the logged GHI
implies (:func:`cloudy_sky_temperature_degC`): clear-sky index against pvlib's clear sky
(:func:`clearsky_index_daylight`), cloud fraction by Crawford & Duchon (1999), clf = 1 - kc
(:func:`cloud_fraction_from_clearsky_index`; Kasten & Czeplak's (1980) inverse as the
alternative) carried through the night
(:func:`carry_through_night`), all-sky emissivity by Crawford & Duchon (1999)
(:func:`cloudy_sky_emissivity`) and ``T_sky = eps^0.25 T_a``
(:func:`sky_temperature_from_emissivity_degC`).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
import pvlib

from thermid.errors import ConfigError, DataQualityWarning
from thermid.sim.geometry import SOLAR_CONSTANT_W_M2, CabinGeometry, vehicle_geometry


def sun_position(
    time_utc: pd.DatetimeIndex, latitude_deg: float, longitude_deg: float, altitude_m: float = 0.0
) -> pd.DataFrame:
    """Solar zenith and azimuth [deg] via pvlib (NREL SPA).

    Returns a DataFrame on ``time_utc`` with ``zenith_deg``, ``elevation_deg``, ``azimuth_deg``.
    """
    if time_utc.tz is None:
        raise ConfigError("sun_position needs tz-aware UTC times; localise them first")
    sp = pvlib.solarposition.get_solarposition(time_utc, latitude_deg, longitude_deg, altitude_m)
    return pd.DataFrame(
        {
            "zenith_deg": sp["apparent_zenith"].to_numpy(),
            "elevation_deg": sp["apparent_elevation"].to_numpy(),
            "azimuth_deg": sp["azimuth"].to_numpy(),
        },
        index=time_utc,
    )


def reindl_diffuse_fraction(kt: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    """Reindl et al. diffuse fraction k from clearness index and sun elevation, Eq. (B.1).

    Parameters
    ----------
    kt : clearness index GHI / (S_o cos z) [-]
    elevation_deg : solar elevation alpha_s [deg]
    """
    kt = np.asarray(kt, dtype=float)
    s = np.sin(np.radians(np.asarray(elevation_deg, dtype=float)))
    k1 = np.minimum(1.0, 1.02 - 0.254 * kt + 0.0123 * s)
    k2 = np.minimum(0.97, 1.4 - 1.749 * kt + 0.177 * s)
    k3 = np.maximum(0.1, 0.486 * kt - 0.183 * s)
    return np.where(kt <= 0.3, k1, np.where(kt < 0.78, k2, k3))


def decompose_ghi(ghi_W_m2: np.ndarray, elevation_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split GHI into (DHI, DNI) [W m^-2], Eq. (B.2) with GHI = DHI + DNI cos z, Eq. (3.11).

    Below 2 deg elevation all irradiance is taken as diffuse (DNI = 0), avoiding the
    1/sin(alpha_s) blow-up at sunrise and sunset.
    """
    ghi = np.clip(np.asarray(ghi_W_m2, dtype=float), 0.0, None)
    el = np.asarray(elevation_deg, dtype=float)
    s = np.sin(np.radians(el))
    up = el > 2.0
    kt = np.where(up, ghi / (SOLAR_CONSTANT_W_M2 * np.where(up, s, 1.0)), 0.0)
    k = np.where(up, reindl_diffuse_fraction(np.clip(kt, 0.0, 1.2), el), 1.0)
    dhi = k * ghi
    dni = np.where(up, (1.0 - k) * ghi / np.where(up, s, 1.0), 0.0)
    return dhi, dni


def surface_irradiance(
    ghi_W_m2: np.ndarray,
    zenith_deg: np.ndarray,
    azimuth_deg: np.ndarray,
    tilt_deg: float,
    surface_azimuth_deg: np.ndarray | float,
    albedo: np.ndarray | float = 0.2,
) -> np.ndarray:
    """Global irradiance G' on a tilted surface [W m^-2], Eq. (3.12), (B.3)-(B.7).

    Parameters
    ----------
    ghi_W_m2 : global horizontal irradiance [W m^-2]
    zenith_deg, azimuth_deg : sun position [deg] (azimuth clockwise from north)
    tilt_deg : surface tilt Theta from horizontal [deg]
    surface_azimuth_deg : outward normal azimuth gamma [deg]
    albedo : ground reflectance rho [-]

    Notes
    -----
    Eq. (B.6) as printed reads ``cos(theta / cos(90 - alpha_s))``; the beam ratio it
    stands for is r_b = cos(theta) / cos(z), used here. In Eq. (B.5) the anisotropy index
    is DNI/S_o.
    """
    el = 90.0 - np.asarray(zenith_deg, dtype=float)
    dhi, dni = decompose_ghi(ghi_W_m2, el)
    ghi = np.clip(np.asarray(ghi_W_m2, dtype=float), 0.0, None)
    z = np.radians(np.asarray(zenith_deg, dtype=float))
    tilt = np.radians(tilt_deg)
    cos_theta = np.cos(z) * np.cos(tilt) + np.sin(z) * np.sin(tilt) * np.cos(
        np.radians(np.asarray(azimuth_deg, dtype=float) - surface_azimuth_deg)
    )  # Eq. (B.3)
    cos_z = np.cos(z)
    rb = np.where(cos_z > 0.035, np.maximum(0.0, cos_theta) / np.maximum(cos_z, 0.035), 0.0)  # (B.6)
    c_phi = 1.0115 - 0.20293 * tilt - 0.080823 * tilt**2  # Eq. (B.7)
    ai = np.clip(dni / SOLAR_CONSTANT_W_M2, 0.0, 1.0)
    r_d = rb * ai + c_phi * (1.0 - ai)  # Eq. (B.5)
    r_r = (1.0 - np.cos(tilt)) / 2.0  # Eq. (B.4)
    beam = dni * np.maximum(0.0, cos_theta)
    return beam + dhi * r_d + np.asarray(albedo, dtype=float) * ghi * r_r  # Eq. (3.12)


def cabin_solar_inputs(
    time_utc: pd.DatetimeIndex,
    ghi_W_m2: np.ndarray,
    latitude_deg: float,
    longitude_deg: float,
    heading_deg: np.ndarray | float,
    albedo: np.ndarray | float = 0.2,
    geometry: CabinGeometry | None = None,
    altitude_m: float = 0.0,
) -> pd.DataFrame:
    """Irradiance-area sums driving the solar effects, per time step.

    Returns a DataFrame with ``solar_wall_W`` = sum over opaque surfaces of G'_side A_side
    (multiplied by alpha_w in Eq. (3.9)) and ``solar_glass_W`` = sum over glazing of
    G'_side A_side,g (multiplied by alpha_m tau_g in Eq. (3.10)), both [W], plus one
    ``g_<surface>_W_m2`` column per surface. ``geometry``: the vehicle's cabin surfaces
    (:func:`thermid.sim.geometry.geometry_of` of its spec); default the default vehicle's.
    """
    geometry = vehicle_geometry() if geometry is None else geometry
    sp = sun_position(time_utc, latitude_deg, longitude_deg, altitude_m)
    ghi = np.asarray(ghi_W_m2, dtype=float)
    heading = np.broadcast_to(np.asarray(heading_deg, dtype=float), ghi.shape)
    out = {}
    wall = np.zeros_like(ghi)
    glass = np.zeros_like(ghi)
    for s in geometry.surfaces:
        g = surface_irradiance(
            ghi, sp["zenith_deg"].to_numpy(), sp["azimuth_deg"].to_numpy(), s.tilt_deg,
            (heading + s.azimuth_offset_deg) % 360.0, albedo,
        )
        g = np.where(ghi > 0, g, 0.0)
        out[f"g_{s.name}_W_m2"] = g
        if s.glass:
            glass += g * s.area_m2
        else:
            wall += g * s.area_m2
    out["solar_wall_W"] = wall
    out["solar_glass_W"] = glass
    out["sun_elevation_deg"] = sp["elevation_deg"].to_numpy()
    return pd.DataFrame(out, index=time_utc)


SWINBANK_COEFF_K_NEG_HALF = 0.0552
"""Swinbank (1963): T_sky = 0.0552 T_a^1.5 [K^-0.5] (both temperatures in K)."""
KASTEN_CZEPLAK_A = 0.75
KASTEN_CZEPLAK_B = 3.4
"""Kasten & Czeplak (1980): GHI / GHI_clear = 1 - A (N/8)^B, A = 0.75, B = 3.4 [-]."""
MIN_SUN_ELEVATION_DEG = 5.0
"""Below this sun elevation [deg] the clear-sky index is not used (horizon, cosine errors;
a winter morning drive at 42 deg N sees the sun at 3-9 deg)."""
MIN_CLEAR_GHI_W_M2 = 25.0
"""Below this clear-sky GHI [W m^-2] the clear-sky index is not used."""
CLEARSKY_INDEX_WINDOW_S = 1800.0
"""Centred window [s] over which the clear-sky index is averaged before it is turned into
a cloud fraction (pyranometer noise, passing cloud edges)."""
CLOUD_FRACTION_METHODS: tuple[str, ...] = ("crawford_duchon", "kasten_czeplak")
"""Cloud fraction from the clear-sky index: Crawford & Duchon's clf = 1 - kc (default; the
fraction their all-sky emissivity was fitted with, linear, so noise on kc stays noise) or
the inverse of Kasten & Czeplak (1980) (steep near kc = 1: kc 0.98 reads as N = 0.34, so a
2 % clear-sky-model error is read as broken cloud)."""
UNKNOWN_CLOUD_NOTE = ("sky assumed clear (Swinbank): the long-wave loss to an overcast sky is "
                      "overestimated and the exterior conductance UA_ew absorbs the error "
                      "(log GHI with the day's site, or fit with sky_temp='ambient' indoors)")
"""What a clear-sky assumption does to the fit, said where the cloud cover is unknown."""


def sky_temperature_degC(ambient_temp_degC: np.ndarray | float) -> np.ndarray:
    """Clear-sky effective temperature by Swinbank (1963), T_sky = 0.0552 T_a^1.5 [K] -> degC."""
    ta = np.asarray(ambient_temp_degC, dtype=float) + 273.15
    return SWINBANK_COEFF_K_NEG_HALF * ta**1.5 - 273.15


def clear_sky_emissivity_swinbank(ambient_temp_degC: np.ndarray | float) -> np.ndarray:
    """Clear-sky emissivity equivalent to Swinbank (1963), eps_clr = (T_sky / T_a)^4 =
    0.0552^4 T_a^2 = 9.28e-6 T_a^2 [-] (T_a [K]; Swinbank's own fit 9.2e-6 T_a^2).

    No humidity is logged, so the dew-point forms (Berdahl & Martin 1984, Brutsaert 1975)
    are not used; at clear sky the result equals :func:`sky_temperature_degC`.
    """
    ta = np.asarray(ambient_temp_degC, dtype=float) + 273.15
    return SWINBANK_COEFF_K_NEG_HALF**4 * ta**2


def clearsky_index_daylight(
    ghi_W_m2: np.ndarray, ghi_clear_W_m2: np.ndarray, elevation_deg: np.ndarray, *,
    min_elevation_deg: float = MIN_SUN_ELEVATION_DEG, min_clear_W_m2: float = MIN_CLEAR_GHI_W_M2,
) -> np.ndarray:
    """Clear-sky index kc = GHI_meas / GHI_clear [-] where the sun is high enough, NaN elsewhere.

    kc is :func:`pvlib.irradiance.clearsky_index` (truncated to 0..2); it is kept only where
    the sun stands above ``min_elevation_deg`` [deg], the clear-sky GHI exceeds
    ``min_clear_W_m2`` [W m^-2] and the measurement is finite: at low sun the ratio of two
    small numbers carries the pyranometer's cosine error and the clear-sky model's.
    """
    ghi = np.asarray(ghi_W_m2, dtype=float)
    clear = np.asarray(ghi_clear_W_m2, dtype=float)
    ok = (np.isfinite(ghi) & (np.asarray(elevation_deg, dtype=float) >= min_elevation_deg)
          & (clear >= min_clear_W_m2))
    kc = np.asarray(pvlib.irradiance.clearsky_index(np.where(ok, ghi, 0.0), np.where(ok, clear, 1.0)),
                    dtype=float)
    return np.where(ok, kc, np.nan)


def cloud_fraction_kasten_czeplak(clearsky_index: np.ndarray | float) -> np.ndarray:
    """Cloud fraction N/8 [-] from the clear-sky index by inverting Kasten & Czeplak (1980),
    GHI / GHI_clear = 1 - 0.75 (N/8)^3.4.

    kc >= 1 (clear, or cloud enhancement) gives 0; kc <= 0.25 gives 1 (overcast); NaN stays
    NaN (unknown).
    """
    kc = np.asarray(clearsky_index, dtype=float)
    deficit = np.clip((1.0 - kc) / KASTEN_CZEPLAK_A, 0.0, 1.0)
    return np.where(np.isfinite(kc), deficit ** (1.0 / KASTEN_CZEPLAK_B), np.nan)


def cloud_fraction_crawford_duchon(clearsky_index: np.ndarray | float) -> np.ndarray:
    """Cloud fraction clf = 1 - s [-] of Crawford & Duchon (1999), s the ratio of measured
    to clear-sky solar irradiance (here the clear-sky index kc), clipped to 0..1; NaN stays
    NaN (unknown)."""
    kc = np.asarray(clearsky_index, dtype=float)
    return np.where(np.isfinite(kc), np.clip(1.0 - kc, 0.0, 1.0), np.nan)


def cloud_fraction_from_clearsky_index(clearsky_index: np.ndarray | float,
                                       method: str = "crawford_duchon") -> np.ndarray:
    """Cloud fraction [-] of a clear-sky index [-] by ``method`` (:data:`CLOUD_FRACTION_METHODS`)."""
    if method == "crawford_duchon":
        return cloud_fraction_crawford_duchon(clearsky_index)
    if method == "kasten_czeplak":
        return cloud_fraction_kasten_czeplak(clearsky_index)
    raise ConfigError(f"cloud fraction method must be one of {list(CLOUD_FRACTION_METHODS)}, "
                      f"got {method!r}")


def clearsky_index_kasten_czeplak(cloud_fraction: np.ndarray | float) -> np.ndarray:
    """Clear-sky index GHI / GHI_clear = 1 - 0.75 N^3.4 [-] of a cloud fraction N [-]
    (Kasten & Czeplak 1980; inverse of :func:`cloud_fraction_kasten_czeplak`)."""
    n = np.clip(np.asarray(cloud_fraction, dtype=float), 0.0, 1.0)
    return 1.0 - KASTEN_CZEPLAK_A * n**KASTEN_CZEPLAK_B


def carry_through_night(time_s: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Fill the NaN of a daylight estimate along ``time_s`` [s]: linear interpolation in
    time between finite values, held constant before the first and after the last one
    (nights keep the cloud cover of the evening and of the next morning). All NaN stays
    all NaN (nothing known)."""
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(value, dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return np.full(v.shape, np.nan)
    return np.interp(t, t[ok], v[ok])


def cloudy_sky_emissivity(clear_emissivity: np.ndarray | float,
                          cloud_fraction: np.ndarray | float) -> np.ndarray:
    """All-sky emissivity eps = clf + (1 - clf) eps_clr [-] (Crawford & Duchon 1999,
    J. Appl. Meteor. 38, 474-480: the clouded part radiates as a black body at air
    temperature); ``cloud_fraction`` clf in 0..1 [-]."""
    clf = np.clip(np.asarray(cloud_fraction, dtype=float), 0.0, 1.0)
    return clf + (1.0 - clf) * np.asarray(clear_emissivity, dtype=float)


def sky_temperature_from_emissivity_degC(ambient_temp_degC: np.ndarray | float,
                                         emissivity: np.ndarray | float) -> np.ndarray:
    """Effective sky temperature T_sky = eps^0.25 T_a [K] -> degC, so that
    sigma T_sky^4 = eps sigma T_a^4 is the downwelling long-wave irradiance of Eq. (3.8)."""
    ta = np.asarray(ambient_temp_degC, dtype=float) + 273.15
    return np.asarray(emissivity, dtype=float) ** 0.25 * ta - 273.15


def sky_temperature_with_cloud_degC(ambient_temp_degC: np.ndarray | float,
                                    cloud_fraction: np.ndarray | float) -> np.ndarray:
    """Sky temperature [degC] of air at ``ambient_temp_degC`` under ``cloud_fraction`` [-]:
    Swinbank's clear sky (:func:`clear_sky_emissivity_swinbank`) through Crawford & Duchon's
    cloud correction (:func:`cloudy_sky_emissivity`); cloud fraction 0 gives
    :func:`sky_temperature_degC`, 1 gives the air temperature."""
    eps = cloudy_sky_emissivity(clear_sky_emissivity_swinbank(ambient_temp_degC), cloud_fraction)
    return sky_temperature_from_emissivity_degC(ambient_temp_degC, eps)


def smooth_in_time(time_s: np.ndarray, value: np.ndarray, window_s: float) -> np.ndarray:
    """Centred running mean of the finite values within ``window_s`` [s] along ``time_s``
    [s] (NaN stays NaN; a sample with no finite neighbour in its window stays NaN)."""
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(value, dtype=float)
    ok = np.isfinite(v)
    c = np.r_[0.0, np.cumsum(np.where(ok, v, 0.0))]
    k = np.r_[0, np.cumsum(ok)]
    lo = np.searchsorted(t, t - window_s / 2.0, side="left")
    hi = np.searchsorted(t, t + window_s / 2.0, side="right")
    n = k[hi] - k[lo]
    mean = (c[hi] - c[lo]) / np.maximum(n, 1)
    return np.where(ok & (n > 0), mean, np.nan)


def cloud_fraction_from_ghi(
    time_utc: pd.DatetimeIndex, ghi_W_m2: np.ndarray, latitude_deg: float, longitude_deg: float,
    altitude_m: float = 0.0, *, window_s: float = CLEARSKY_INDEX_WINDOW_S,
    method: str = "crawford_duchon",
) -> np.ndarray:
    """Cloud fraction [-] at ``time_utc`` implied by the measured GHI [W m^-2]: clear-sky
    index against :func:`clear_sky_ghi` where the sun is high (:func:`clearsky_index_daylight`),
    averaged over ``window_s`` [s] (:func:`smooth_in_time`), turned into a cloud fraction by
    ``method`` (:func:`cloud_fraction_from_clearsky_index`), carried through the night
    (:func:`carry_through_night`). All NaN where no daylight estimate exists (night-only
    day, or no finite GHI with the sun up)."""
    sp = sun_position(time_utc, latitude_deg, longitude_deg, altitude_m)
    kc = clearsky_index_daylight(ghi_W_m2, clear_sky_ghi(time_utc, latitude_deg, longitude_deg,
                                                         altitude_m),
                                 sp["elevation_deg"].to_numpy())
    t = (time_utc - time_utc[0]).total_seconds().to_numpy(dtype=float)
    return carry_through_night(t, cloud_fraction_from_clearsky_index(
        smooth_in_time(t, kc, window_s), method))


def cloudy_sky_temperature_degC(
    ambient_temp_degC: np.ndarray, ghi_W_m2: np.ndarray | None,
    time_utc: pd.DatetimeIndex | None, site: Mapping[str, Any] | None, *, where: str = "day",
) -> np.ndarray:
    """Sky temperature [degC] following the cloud cover the logged GHI implies.

    :func:`cloud_fraction_from_ghi` at the ``site`` (``latitude_deg``, ``longitude_deg``,
    optional ``altitude_m``) and times, then :func:`sky_temperature_with_cloud_degC`.
    Without GHI, times or site, or on a day without a daylight estimate (night only), the
    cloud cover is unknown: Swinbank's clear sky is kept and a
    :class:`~thermid.errors.DataQualityWarning` names ``where``, the cause and the
    parameter that absorbs the error (:data:`UNKNOWN_CLOUD_NOTE`).

    Parameters
    ----------
    ambient_temp_degC : (T,) outside air temperature [degC]
    ghi_W_m2 : (T,) measured GHI [W m^-2] (NaN = not logged), or ``None``
    time_utc : (T,) tz-aware UTC times, or ``None``
    site : the day's site, or ``None``
    where : the day, for the warning
    """
    amb = np.asarray(ambient_temp_degC, dtype=float)
    if ghi_W_m2 is None or time_utc is None or not site:
        missing = ("GHI" if ghi_W_m2 is None else "UTC times" if time_utc is None
                   else "site")
        cause = f"no {missing} logged"
    else:
        clf = cloud_fraction_from_ghi(time_utc, ghi_W_m2, float(site["latitude_deg"]),
                                      float(site["longitude_deg"]),
                                      float(site.get("altitude_m", 0.0) or 0.0))
        if np.isfinite(clf).all():
            return sky_temperature_with_cloud_degC(amb, clf)
        cause = (f"cloud cover unknown: no GHI with the sun above {MIN_SUN_ELEVATION_DEG:g} deg "
                 "(night-only day)")
    warnings.warn(f"{where}: {cause}; {UNKNOWN_CLOUD_NOTE}", DataQualityWarning, stacklevel=2)
    return sky_temperature_degC(amb)


def clear_sky_ghi(
    time_utc: pd.DatetimeIndex, latitude_deg: float, longitude_deg: float, altitude_m: float = 0.0
) -> np.ndarray:
    """Clear-sky GHI [W m^-2] from pvlib's Ineichen model with its default turbidity lookup
    replaced by a fixed Linke turbidity of 3 (no data files needed)."""
    loc = pvlib.location.Location(latitude_deg, longitude_deg, altitude=altitude_m)
    cs = loc.get_clearsky(time_utc, model="ineichen", linke_turbidity=3.0)
    return cs["ghi"].to_numpy()
