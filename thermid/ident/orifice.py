"""Orifice-plate flow metering to ISO 5167-1/-2:2003 (the flow bench of §2.4 and §4.2).

The thesis measured the cabin blower with a 65 mm orifice plate at the end of a 4 in PVC
pipe and an oil manometer, solving the flow "using an iterative solver scheme" (§4.2).
This module gives the pieces: the Reader-Harris/Gallagher discharge coefficient
(ISO 5167-2 Eq. (4)), the expansibility factor (ISO 5167-2 Eq. (5)), the mass-flow
equation (ISO 5167-1 Eq. (1)) solved by fixed-point iteration on the pipe Reynolds number
(ISO 5167-1 Annex E), air properties (Sutherland's law, ideal gas) and the oil-manometer
conversion.

Glossary
--------
``beta`` = d / D [-]; ``d`` orifice bore [m]; ``D`` pipe internal diameter [m];
``re_d`` pipe Reynolds number 4 q_m / (pi mu D) [-]; ``dp`` differential pressure
p1 - p2 [Pa]; ``p1`` upstream absolute pressure [Pa]; ``kappa`` isentropic exponent [-].
"""

from __future__ import annotations

import numpy as np

from thermid.errors import ConfigError, FitError

G_M_S2 = 9.80665  # standard gravity [m s^-2]
R_AIR_J_KG_K = 287.058  # specific gas constant of dry air [J kg^-1 K^-1]
MANOMETER_OIL_DENSITY_KG_M3 = 826.0  # red gauge oil, SG 0.826 (Dwyer/Meriam) at 20 degC
TAPPINGS = ("corner", "flange", "D-D/2")


def air_viscosity_sutherland(temp_degC: np.ndarray | float) -> np.ndarray:
    """Dynamic viscosity of air by Sutherland's law [Pa s].

    mu = mu0 (T/T0)^1.5 (T0 + S)/(T + S), mu0 = 1.716e-5 Pa s, T0 = 273.15 K, S = 110.4 K.

    Parameters
    ----------
    temp_degC : air temperature [degC]
    """
    t = np.asarray(temp_degC, dtype=float) + 273.15
    return 1.716e-5 * (t / 273.15) ** 1.5 * (273.15 + 110.4) / (t + 110.4)


def air_density_ideal_gas(temp_degC: np.ndarray | float, p_Pa: np.ndarray | float) -> np.ndarray:
    """Dry-air density rho = p / (R T) [kg m^-3].

    Parameters
    ----------
    temp_degC : air temperature [degC]
    p_Pa : absolute pressure [Pa]
    """
    return np.asarray(p_Pa, dtype=float) / (R_AIR_J_KG_K * (np.asarray(temp_degC, float) + 273.15))


def manometer_dp_Pa(
    reading_mm: np.ndarray | float,
    oil_density_kg_m3: float = MANOMETER_OIL_DENSITY_KG_M3,
    air_density_kg_m3: float = 1.2,
) -> np.ndarray:
    """Differential pressure from a vertical oil-manometer reading [Pa].

    dp = (rho_oil - rho_air) g h (the air column over the lower meniscus is subtracted).

    Parameters
    ----------
    reading_mm : vertical height difference of the menisci [mm of oil]
    oil_density_kg_m3 : manometer fluid density [kg m^-3]
    air_density_kg_m3 : density of the air above the fluid [kg m^-3]
    """
    h = np.asarray(reading_mm, dtype=float) * 1e-3
    return (oil_density_kg_m3 - air_density_kg_m3) * G_M_S2 * h


def _tapping_lengths(tapping: str, pipe_diameter_m: float) -> tuple[float, float]:
    if tapping == "corner":
        return 0.0, 0.0
    if tapping == "D-D/2":
        return 1.0, 0.47
    if tapping == "flange":
        l = 25.4 / (pipe_diameter_m * 1e3)
        return l, l
    raise ConfigError(f"tapping must be one of {TAPPINGS}, got {tapping!r}")


def reader_harris_gallagher_cd(
    beta: np.ndarray | float,
    re_d: np.ndarray | float,
    pipe_diameter_m: float,
    tapping: str = "flange",
) -> np.ndarray:
    """Discharge coefficient C of an orifice plate, ISO 5167-2:2003 Eq. (4) [-].

    .. math::
        C = 0.5961 + 0.0261\\beta^2 - 0.216\\beta^8 + 0.000521 (10^6\\beta/Re_D)^{0.7}
            + (0.0188 + 0.0063A)\\beta^{3.5}(10^6/Re_D)^{0.3}
            + (0.043 + 0.080e^{-10L_1} - 0.123e^{-7L_1})(1 - 0.11A)\\beta^4/(1-\\beta^4)
            - 0.031(M_2' - 0.8M_2'^{1.1})\\beta^{1.3}

    with A = (19000 beta/Re_D)^0.8, M2' = 2 L2'/(1 - beta), plus
    0.011 (0.75 - beta)(2.8 - D/25.4 mm) when D < 71.12 mm.
    L1 = L2' = 0 (corner), L1 = 1, L2' = 0.47 (D and D/2), L1 = L2' = 25.4 mm / D (flange).

    Parameters
    ----------
    beta : diameter ratio d/D [-]
    re_d : pipe Reynolds number [-]
    pipe_diameter_m : pipe internal diameter D [m]
    tapping : ``"corner"``, ``"flange"`` or ``"D-D/2"``

    Notes
    -----
    Valid (ISO 5167-2 §5.3.1) for d >= 12.5 mm, 50 mm <= D <= 1000 mm,
    0.1 <= beta <= 0.75 and Re_D >= 5000 (more for flange/large beta); not checked here.
    """
    b = np.asarray(beta, dtype=float)
    re = np.asarray(re_d, dtype=float)
    l1, l2 = _tapping_lengths(tapping, pipe_diameter_m)
    a = (19000.0 * b / re) ** 0.8
    m2 = 2.0 * l2 / (1.0 - b)
    b4 = b**4
    c = (
        0.5961 + 0.0261 * b**2 - 0.216 * b**8
        + 0.000521 * (1e6 * b / re) ** 0.7
        + (0.0188 + 0.0063 * a) * b**3.5 * (1e6 / re) ** 0.3
        + (0.043 + 0.080 * np.exp(-10.0 * l1) - 0.123 * np.exp(-7.0 * l1))
        * (1.0 - 0.11 * a) * b4 / (1.0 - b4)
        - 0.031 * (m2 - 0.8 * m2**1.1) * b**1.3
    )
    d_mm = pipe_diameter_m * 1e3
    if d_mm < 71.12:
        c = c + 0.011 * (0.75 - b) * (2.8 - d_mm / 25.4)
    return c


def expansibility_factor(
    beta: np.ndarray | float,
    dp_Pa: np.ndarray | float,
    p1_Pa: np.ndarray | float,
    kappa: float = 1.4,
) -> np.ndarray:
    """Expansibility factor of an orifice plate, ISO 5167-2:2003 Eq. (5) [-].

    eps = 1 - (0.351 + 0.256 beta^4 + 0.93 beta^8) (1 - (p2/p1)^(1/kappa)), p2 = p1 - dp.

    Parameters
    ----------
    beta : diameter ratio d/D [-]
    dp_Pa : differential pressure p1 - p2 [Pa]
    p1_Pa : upstream absolute pressure [Pa]
    kappa : isentropic exponent [-] (1.4 for air)

    Valid for p2/p1 >= 0.75 (not checked).
    """
    b = np.asarray(beta, dtype=float)
    ratio = 1.0 - np.asarray(dp_Pa, dtype=float) / np.asarray(p1_Pa, dtype=float)
    return 1.0 - (0.351 + 0.256 * b**4 + 0.93 * b**8) * (1.0 - ratio ** (1.0 / kappa))


def orifice_mass_flow(
    dp_Pa: np.ndarray | float,
    bore_m: float,
    pipe_m: float,
    rho_kg_m3: np.ndarray | float | None = None,
    mu_Pa_s: np.ndarray | float | None = None,
    p1_Pa: np.ndarray | float = 101325.0,
    *,
    temp_degC: np.ndarray | float = 20.0,
    kappa: float = 1.4,
    tapping: str = "flange",
    dp_unit: str = "Pa",
    oil_density_kg_m3: float = MANOMETER_OIL_DENSITY_KG_M3,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Mass flow through an orifice plate, ISO 5167-1 Eq. (1), iterated on Re_D.

    q_m = C / sqrt(1 - beta^4) * eps * (pi/4) d^2 sqrt(2 dp rho1). Starting from
    C = 0.6 and one fixed-point step (Re_D = 4 q_m / (pi mu D), C = C(Re_D)), the
    residual q_m - C(Re_D(q_m)) K is driven to zero by the secant (linear) acceleration of
    ISO 5167-1 Annex E until |dq_m / q_m| < ``tol``.

    Parameters
    ----------
    dp_Pa : differential pressure [Pa], or manometer reading [mm of oil] if
        ``dp_unit="mm_oil"``; 0 gives 0 flow
    bore_m : orifice bore d [m]
    pipe_m : pipe internal diameter D [m]
    rho_kg_m3 : upstream density [kg m^-3]; ``None`` = ideal-gas air at ``p1_Pa``, ``temp_degC``
    mu_Pa_s : dynamic viscosity [Pa s]; ``None`` = Sutherland's law for air at ``temp_degC``
    p1_Pa : upstream absolute pressure [Pa]
    temp_degC : upstream temperature [degC] (used only for the defaults)
    kappa : isentropic exponent [-]
    tapping : ``"corner"``, ``"flange"`` or ``"D-D/2"``
    dp_unit : ``"Pa"`` or ``"mm_oil"``
    oil_density_kg_m3 : manometer fluid density for ``dp_unit="mm_oil"`` [kg m^-3]
    tol : relative convergence tolerance on q_m [-]
    max_iter : iteration limit [-]

    Returns
    -------
    (q_m [kg s^-1], C [-], iterations [-]) — arrays of the broadcast input shape
    """
    beta = bore_m / pipe_m
    if not (0.0 < beta < 1.0):
        raise ConfigError(f"bore {bore_m} m must be smaller than the pipe {pipe_m} m")
    rho = air_density_ideal_gas(temp_degC, p1_Pa) if rho_kg_m3 is None else np.asarray(
        rho_kg_m3, dtype=float)
    mu = air_viscosity_sutherland(temp_degC) if mu_Pa_s is None else np.asarray(mu_Pa_s, float)
    if dp_unit == "mm_oil":
        dp = manometer_dp_Pa(dp_Pa, oil_density_kg_m3, float(np.mean(rho)))
    elif dp_unit == "Pa":
        dp = np.asarray(dp_Pa, dtype=float)
    else:
        raise ConfigError(f"dp_unit must be 'Pa' or 'mm_oil', got {dp_unit!r}")
    if np.any(dp < 0):
        raise ConfigError("differential pressure must be >= 0 (upstream tap to p1)")
    dp, rho, mu, p1 = np.broadcast_arrays(dp, rho, mu, np.asarray(p1_Pa, dtype=float))
    eps = expansibility_factor(beta, dp, p1, kappa)
    k = eps * np.pi / 4.0 * bore_m**2 * np.sqrt(2.0 * dp * rho) / np.sqrt(1.0 - beta**4)
    flowing = k > 0

    def resid(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        re = np.where(flowing, 4.0 * np.maximum(q, 1e-300) / (np.pi * mu * pipe_m), 1.0)
        cq = np.where(flowing, reader_harris_gallagher_cd(beta, re, pipe_m, tapping), 0.6)
        return q - cq * k, cq  # zero at the solution

    # ISO 5167-1 Annex E: q_n = q_{n-1} - d_{n-1} (q_{n-1} - q_{n-2}) / (d_{n-1} - d_{n-2})
    q_prev = 0.6 * k
    d_prev, c = resid(q_prev)
    qm = q_prev - d_prev  # one fixed-point step (q = C(Re) k)
    it = 1
    while True:
        it += 1
        d, c = resid(qm)
        denom = d - d_prev
        step = np.where(flowing & (denom != 0), d * (qm - q_prev) / np.where(denom != 0, denom, 1.0), 0.0)
        q_new = np.where(flowing, np.maximum(qm - step, 0.5 * qm), 0.0)
        rel = np.abs(q_new - qm) / np.where(flowing & (q_new > 0), q_new, 1.0)
        q_prev, d_prev, qm = qm, d, q_new
        if not flowing.any() or np.all(rel[flowing] < tol):
            break
        if it >= max_iter:
            raise FitError(f"orifice flow did not converge in {max_iter} iterations")
    _, c = resid(qm)
    c = np.where(flowing, c, np.nan)
    return qm, c, it
