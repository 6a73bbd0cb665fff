"""Sensor and measurement models of the testbench.

Each model is a small pure function. Models that draw random numbers take a seeded
``numpy.random.Generator`` as their ``rng`` argument and never use a global RNG, so the
same seed gives the same measurement. :class:`SensorConfig` gathers the settings the
day writer uses; :meth:`SensorConfig.ideal` switches every imperfection off (no lag,
noise, jitter, drops, clock error or miscalibration; only the resolution of the file
format and the DBC quantisation remain).

Units: times [s], temperatures [degC], clock drift [ppm = 1e-6 s/s], probabilities [-].

Models
------
=======================  =============================================================
``first_order_lag``      thermocouple / probe lag, :math:`\\tau \\dot y = u - y`
``gaussian_noise``       additive white noise with standard deviation ``sigma``
``quantise``             rounding to a resolution (logger display/export resolution)
``easylog_measure``      lag + noise + resolution of one EasyLog temperature channel
``dbc_quantise``         physical value -> raw DBC integer (scale, offset, clipped)
``dbc_physical``         raw DBC integer -> physical value
``can_frame_times``      periodic frame times with Gaussian jitter and dropped frames
``logger_clock``         CAN (true) time -> logger clock reading (offset + drift)
``logger_clock_inverse`` logger clock reading -> CAN (true) time
``miscalibrate``         offset + gain error of a sensor
=======================  =============================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from thermid.errors import ConfigError

__all__ = [
    "SensorConfig",
    "EASYLOG_ACCURACY_DEGC",
    "first_order_lag",
    "gaussian_noise",
    "quantise",
    "easylog_measure",
    "dbc_raw_limits",
    "dbc_quantise",
    "dbc_physical",
    "can_frame_times",
    "logger_clock",
    "logger_clock_inverse",
    "miscalibrate",
]

#: Accuracy of the EasyLog cabin sensors (thesis Table 2.2) [degC], read as a 2-sigma bound.
EASYLOG_ACCURACY_DEGC = 0.2


def first_order_lag(u: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """First-order sensor lag of a sampled signal (e.g. a thermocouple in air).

    Solves :math:`\\tau\\,\\mathrm{d}y/\\mathrm{d}t = u - y` with the input held over each
    step (exact zero-order-hold discretisation) and ``y[0] = u[0]`` (the sensor starts
    in equilibrium):

    .. math:: y_k = y_{k-1} + (1 - e^{-\\Delta t/\\tau})\\,(u_k - y_{k-1})

    Parameters
    ----------
    u : true quantity on a uniform grid [any unit]
    dt_s : grid step [s], > 0
    tau_s : time constant [s]; ``0`` returns ``u`` unchanged

    Returns
    -------
    numpy.ndarray of the sensed quantity, same shape and unit as ``u``.
    """
    u = np.asarray(u, dtype=float)
    if tau_s < 0 or dt_s <= 0:
        raise ConfigError(f"first_order_lag needs tau_s >= 0 and dt_s > 0 (got {tau_s}, {dt_s})")
    if tau_s == 0 or u.size == 0:
        return u.copy()
    if not np.all(np.isfinite(u)):
        raise ConfigError("first_order_lag: input has NaN or inf; fill or drop them first")
    alpha = -math.expm1(-dt_s / tau_s)
    out = np.empty(u.size)
    y = float(u.flat[0])
    for k, uk in enumerate(u.ravel().tolist()):
        y += alpha * (uk - y)
        out[k] = y
    return out.reshape(u.shape)


def gaussian_noise(x: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Add white Gaussian noise.

    Parameters
    ----------
    x : true values [any unit]
    sigma : standard deviation [unit of ``x``], >= 0; ``0`` draws nothing
    rng : seeded generator

    Returns
    -------
    numpy.ndarray ``x + N(0, sigma^2)``.
    """
    x = np.asarray(x, dtype=float)
    if sigma < 0:
        raise ConfigError(f"gaussian_noise needs sigma >= 0 (got {sigma})")
    if sigma == 0:
        return x.copy()
    return x + rng.normal(0.0, sigma, size=x.shape)


def quantise(x: np.ndarray, resolution: float) -> np.ndarray:
    """Round to a resolution (half to even), as a logger stores or exports a reading.

    Parameters
    ----------
    x : values [any unit]
    resolution : step [unit of ``x``], > 0 (EasyLog: 0.1 degC per Table 2.2; the two
        real exports in ``shared/realdata/easylog`` are 0.5 degC models)

    Returns
    -------
    numpy.ndarray rounded to a multiple of ``resolution``.
    """
    if resolution <= 0:
        raise ConfigError(f"quantise needs resolution > 0 (got {resolution})")
    x = np.asarray(x, dtype=float)
    q = np.round(x / resolution) * resolution
    # trim binary noise such as 0.30000000000000004 so formatting is stable
    decimals = max(0, -math.floor(math.log10(resolution)) + 1)
    return np.round(q, decimals) + 0.0


def easylog_measure(
    t_true_s: np.ndarray,
    sample_t_s: np.ndarray,
    truth: np.ndarray,
    rng: np.random.Generator,
    *,
    tau_s: float,
    sigma_degC: float,
    resolution_degC: float,
) -> np.ndarray:
    """One EasyLog temperature channel: lag, sample, noise, resolution.

    Parameters
    ----------
    t_true_s : uniform time grid of ``truth`` [s]
    sample_t_s : true (CAN-clock) times at which the logger samples [s]
    truth : true temperature at the sensor position on ``t_true_s`` [degC]
    rng : seeded generator
    tau_s : sensor time constant [s]
    sigma_degC : noise standard deviation [degC] (default config: accuracy / 2)
    resolution_degC : stored resolution [degC]

    Returns
    -------
    numpy.ndarray of readings at ``sample_t_s`` [degC].
    """
    t_true_s = np.asarray(t_true_s, dtype=float)
    dt = float(np.median(np.diff(t_true_s))) if t_true_s.size > 1 else 1.0
    lagged = first_order_lag(truth, dt, tau_s)
    sampled = np.interp(sample_t_s, t_true_s, lagged)
    return quantise(gaussian_noise(sampled, sigma_degC, rng), resolution_degC)


def dbc_raw_limits(signal: Any) -> tuple[int, int]:
    """Raw integer range a DBC signal can carry.

    The tighter of the bit-length range and the DBC ``[minimum|maximum]`` range.

    Parameters
    ----------
    signal : ``cantools.database.Signal``

    Returns
    -------
    (raw_min, raw_max) as ints.
    """
    if signal.is_signed:
        lo, hi = -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    else:
        lo, hi = 0, (1 << signal.length) - 1
    scale, offset = float(signal.scale), float(signal.offset)
    if signal.minimum is not None and signal.maximum is not None and signal.minimum < signal.maximum:
        a = (float(signal.minimum) - offset) / scale
        b = (float(signal.maximum) - offset) / scale
        a, b = min(a, b), max(a, b)
        lo = max(lo, math.ceil(a - 1e-6))
        hi = min(hi, math.floor(b + 1e-6))
    return int(lo), int(hi)


def dbc_quantise(physical: np.ndarray, signal: Any) -> np.ndarray:
    """Encode physical values to raw DBC integers as an ECU would.

    ``raw = round((physical - offset) / scale)`` (half to even, identical to cantools),
    clipped to :func:`dbc_raw_limits` (a sensor saturates at its range).

    Parameters
    ----------
    physical : values in the DBC signal's unit (e.g. km/h for ``VehSpdAvgDrvn``)
    signal : ``cantools.database.Signal``

    Returns
    -------
    numpy.ndarray of int64 raw values.
    """
    physical = np.asarray(physical, dtype=float)
    if not np.all(np.isfinite(physical)):
        raise ConfigError(f"dbc_quantise: signal {signal.name} got NaN or inf values")
    lo, hi = dbc_raw_limits(signal)
    raw = np.round((physical - float(signal.offset)) / float(signal.scale))
    return np.clip(raw, lo, hi).astype(np.int64)


def dbc_physical(raw: np.ndarray, signal: Any) -> np.ndarray:
    """Decode raw DBC integers to physical values: ``raw * scale + offset``.

    Parameters
    ----------
    raw : raw integers
    signal : ``cantools.database.Signal``

    Returns
    -------
    numpy.ndarray of float in the DBC signal's unit.
    """
    return np.asarray(raw, dtype=float) * float(signal.scale) + float(signal.offset)


def can_frame_times(
    t_start_s: float,
    t_end_s: float,
    period_s: float,
    rng: np.random.Generator,
    *,
    jitter_frac: float = 0.01,
    drop_prob: float = 0.0,
    phase_s: float | None = None,
) -> np.ndarray:
    """Transmission times of a periodic CAN message.

    ``t_k = t_start + phase + k * period + e_k`` with ``e_k ~ N(0, (jitter_frac *
    period)^2)`` clipped to +-0.4 period (frames keep their order), then each frame
    is dropped independently with probability ``drop_prob``.

    Parameters
    ----------
    t_start_s, t_end_s : window [s]; frames lie in ``[t_start_s, t_end_s]``
    period_s : nominal period [s], > 0
    rng : seeded generator
    jitter_frac : jitter standard deviation as a fraction of the period [-]
    drop_prob : probability that a frame is lost [-], 0 <= p < 1
    phase_s : offset of the first frame [s]; ``None`` draws it uniformly in [0, period)

    Returns
    -------
    numpy.ndarray of increasing frame times [s].
    """
    if period_s <= 0:
        raise ConfigError(f"can_frame_times needs period_s > 0 (got {period_s})")
    if not 0 <= drop_prob < 1:
        raise ConfigError(f"can_frame_times needs 0 <= drop_prob < 1 (got {drop_prob})")
    if jitter_frac < 0:
        raise ConfigError(f"can_frame_times needs jitter_frac >= 0 (got {jitter_frac})")
    phase = rng.uniform(0.0, period_s) if phase_s is None else float(phase_s)
    n = int(math.floor((t_end_s - t_start_s - phase) / period_s)) + 1
    if n <= 0:
        return np.empty(0)
    t = t_start_s + phase + period_s * np.arange(n)
    if jitter_frac > 0:
        e = rng.normal(0.0, jitter_frac * period_s, size=n)
        t = t + np.clip(e, -0.4 * period_s, 0.4 * period_s)
    if drop_prob > 0:
        t = t[rng.random(n) >= drop_prob]
    return t[(t >= t_start_s) & (t <= t_end_s)]


def logger_clock(t_s: np.ndarray, offset_s: float, drift_ppm: float) -> np.ndarray:
    """Reading of a free-running logger clock at true (CAN-clock) times.

    .. math:: t_\\mathrm{logger} = t + \\Delta + \\delta\\,10^{-6}\\,t

    Parameters
    ----------
    t_s : true time since the day start [s]
    offset_s : logger clock minus CAN clock at the day start [s]
    drift_ppm : rate error of the logger clock [ppm]; positive runs fast

    Returns
    -------
    numpy.ndarray of logger clock readings since the day start [s].
    """
    t_s = np.asarray(t_s, dtype=float)
    return t_s + offset_s + drift_ppm * 1e-6 * t_s


def logger_clock_inverse(t_logger_s: np.ndarray, offset_s: float, drift_ppm: float) -> np.ndarray:
    """True (CAN-clock) time at which a logger clock shows ``t_logger_s``.

    Inverse of :func:`logger_clock`: ``t = (t_logger - offset) / (1 + drift * 1e-6)``.

    Parameters
    ----------
    t_logger_s : logger clock reading since the day start [s]
    offset_s : logger clock minus CAN clock at the day start [s]
    drift_ppm : rate error [ppm]

    Returns
    -------
    numpy.ndarray of true times since the day start [s].
    """
    return (np.asarray(t_logger_s, dtype=float) - offset_s) / (1.0 + drift_ppm * 1e-6)


def miscalibrate(x: np.ndarray, offset: float = 0.0, gain: float = 1.0) -> np.ndarray:
    """A miscalibrated sensor: ``gain * x + offset``.

    Parameters
    ----------
    x : true values [any unit]
    offset : additive error [unit of ``x``]
    gain : multiplicative error [-]

    Returns
    -------
    numpy.ndarray of the reading.
    """
    return gain * np.asarray(x, dtype=float) + offset


@dataclass(frozen=True)
class SensorConfig:
    """Settings of every measurement model the day writer applies.

    Parameters
    ----------
    easylog_tau_s : EasyLog probe time constant [s]
    easylog_sigma_degC : EasyLog noise standard deviation [degC]; default
        ``EASYLOG_ACCURACY_DEGC / 2`` so the +-0.2 degC accuracy holds at 2 sigma
    easylog_resolution_degC : EasyLog stored resolution [degC] (Table 2.2: 0.1)
    easylog_interval_s : EasyLog logging interval [s]
    thermocouple_tau_s : time constant of the project CAN thermocouples (catalyst,
        heater-core inlet, supply air) [s]
    thermocouple_sigma_degC : their noise standard deviation [degC]
    can_jitter_frac : CAN period jitter standard deviation / period [-]
    can_drop_prob : probability that a CAN frame is lost [-]
    logger_clock_offset_s : {logger name: logger clock minus CAN clock [s]}; loggers
        not listed get an offset drawn uniformly in +-``logger_clock_offset_max_s``
    logger_clock_offset_max_s : bound of the drawn offsets [s]
    logger_drift_ppm : {logger name: clock drift [ppm]}; others drawn from
        N(0, ``logger_drift_sigma_ppm``^2)
    logger_drift_sigma_ppm : spread of the drawn drifts [ppm]
    miscalibration : {canonical column: (offset, gain)} applied to the truth before the
        other models, e.g. ``{"cabin_footwell_temp_degC": (0.8, 1.0)}``
    weather_ghi_rel_sigma : relative noise of the pyranometer at 1 s [-]
    weather_air_temp_sigma_degC : noise of the weather-station air temperature at 1 s [degC]
    weather_albedo_sigma : noise of the albedo at 1 s [-]
    manometer_sigma_Pa : reading noise of the flow-bench oil manometer [Pa]
    manometer_resolution_Pa : reading resolution of the manometer scale [Pa]
    easylog_serials : {logger name: serial number string}; others derived from the name
    """

    easylog_tau_s: float = 20.0
    easylog_sigma_degC: float = EASYLOG_ACCURACY_DEGC / 2.0
    easylog_resolution_degC: float = 0.1
    easylog_interval_s: float = 10.0
    thermocouple_tau_s: float = 5.0
    thermocouple_sigma_degC: float = 0.2
    can_jitter_frac: float = 0.01
    can_drop_prob: float = 1e-4
    logger_clock_offset_s: dict[str, float] = field(default_factory=dict)
    logger_clock_offset_max_s: float = 30.0
    logger_drift_ppm: dict[str, float] = field(default_factory=dict)
    logger_drift_sigma_ppm: float = 20.0
    miscalibration: dict[str, tuple[float, float]] = field(default_factory=dict)
    weather_ghi_rel_sigma: float = 0.01
    weather_air_temp_sigma_degC: float = 0.1
    weather_albedo_sigma: float = 0.005
    manometer_sigma_Pa: float = 1.0
    manometer_resolution_Pa: float = 2.5
    easylog_serials: dict[str, str] = field(default_factory=dict)

    @classmethod
    def ideal(cls, **overrides: Any) -> SensorConfig:
        """A configuration without lag, noise, jitter, drops, clock errors or miscalibration.

        Only format resolutions remain (EasyLog 0.1 degC, DBC quanta, manometer scale).
        Keyword arguments override single fields.
        """
        base = cls(
            easylog_tau_s=0.0,
            easylog_sigma_degC=0.0,
            thermocouple_tau_s=0.0,
            thermocouple_sigma_degC=0.0,
            can_jitter_frac=0.0,
            can_drop_prob=0.0,
            logger_clock_offset_max_s=0.0,
            logger_drift_sigma_ppm=0.0,
            weather_ghi_rel_sigma=0.0,
            weather_air_temp_sigma_degC=0.0,
            weather_albedo_sigma=0.0,
            manometer_sigma_Pa=0.0,
        )
        return replace(base, **overrides)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy of the settings (for the truth file)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, dict):
                value = {k: list(v) if isinstance(v, tuple) else v for k, v in sorted(value.items())}
            out[name] = value
        return out
