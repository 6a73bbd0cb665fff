"""Goodness-of-fit metrics on (measured, predicted) arrays; NaN in either is ignored.

Below every package: the fits (:mod:`thermid.ident`) compute them, the report
(:mod:`thermid.reports`) recomputes the few a result may lack.

Sign conventions differ between communities, so they are stated per function:
:func:`bias` is ``mean(predicted - measured)`` (positive = the model over-predicts);
:func:`nmbe_percent` follows ASHRAE Guideline 14-2014 and uses ``measured - predicted``
(positive = the model under-predicts).

:func:`cv_rmse_percent` and :func:`nmbe_percent` divide by the mean measurement, so
they are meaningful for ratio-scale quantities (energy, power, kelvin), not for
temperatures in degC near zero.
"""

from __future__ import annotations

import numpy as np

from thermid.errors import ConfigError


def _pair(measured: np.ndarray, predicted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(measured, dtype=float)
    yhat = np.asarray(predicted, dtype=float)
    if y.shape != yhat.shape:
        raise ConfigError(f"measured shape {y.shape} differs from predicted shape {yhat.shape}")
    ok = np.isfinite(y) & np.isfinite(yhat)
    return y[ok], yhat[ok]


def rmse(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Root-mean-square error sqrt(mean((yhat - y)^2)) [unit of y]; NaN if no valid pair.

    Parameters
    ----------
    measured : measurements y [unit]
    predicted : predictions yhat, same shape [unit]
    """
    y, yh = _pair(measured, predicted)
    return float(np.sqrt(np.mean((yh - y) ** 2))) if y.size else float("nan")


def mae(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Mean absolute error mean(|yhat - y|) [unit of y]."""
    y, yh = _pair(measured, predicted)
    return float(np.mean(np.abs(yh - y))) if y.size else float("nan")


def bias(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Mean error mean(yhat - y) [unit of y]; positive = the model over-predicts."""
    y, yh = _pair(measured, predicted)
    return float(np.mean(yh - y)) if y.size else float("nan")


def max_abs_error(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Largest absolute error max|yhat - y| [unit of y]."""
    y, yh = _pair(measured, predicted)
    return float(np.max(np.abs(yh - y))) if y.size else float("nan")


def nrmse_fit_percent(measured: np.ndarray, predicted: np.ndarray) -> float:
    """MATLAB ``compare`` fit: 100 (1 - ||y - yhat|| / ||y - mean(y)||) [%].

    100 % is a perfect fit, 0 % is as good as the mean, negative is worse. NaN if the
    measurement is constant.
    """
    y, yh = _pair(measured, predicted)
    den = np.linalg.norm(y - y.mean()) if y.size else 0.0
    if den == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yh) / den))


def _guideline14(measured: np.ndarray, predicted: np.ndarray, n_params: int
                 ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """(y, yhat, n - p) of the finite pairs for the ASHRAE Guideline 14 statistics, or
    ``None`` where they are undefined (n <= p, or mean(y) = 0)."""
    y, yh = _pair(measured, predicted)
    dof = y.size - n_params
    if dof <= 0 or y.mean() == 0.0:
        return None
    return y, yh, dof


def cv_rmse_percent(measured: np.ndarray, predicted: np.ndarray, n_params: int = 1) -> float:
    """Coefficient of variation of the RMSE, ASHRAE Guideline 14 [%].

    CV(RMSE) = 100 sqrt(sum((y - yhat)^2) / (n - p)) / mean(y).

    Parameters
    ----------
    measured, predicted : y and yhat [unit]
    n_params : p, number of model parameters [-] (Guideline 14 default 1)
    """
    g = _guideline14(measured, predicted, n_params)
    if g is None:
        return float("nan")
    y, yh, dof = g
    return float(100.0 * np.sqrt(np.sum((y - yh) ** 2) / dof) / y.mean())


def nmbe_percent(measured: np.ndarray, predicted: np.ndarray, n_params: int = 1) -> float:
    """Normalised mean bias error, ASHRAE Guideline 14 [%].

    NMBE = 100 sum(y - yhat) / ((n - p) mean(y)); positive = the model under-predicts.

    Parameters
    ----------
    measured, predicted : y and yhat [unit]
    n_params : p, number of model parameters [-] (Guideline 14 default 1)
    """
    g = _guideline14(measured, predicted, n_params)
    if g is None:
        return float("nan")
    y, yh, dof = g
    return float(100.0 * np.sum(y - yh) / (dof * y.mean()))


def cumulative_energy_error_percent(
    power_measured_W: np.ndarray, power_pred_W: np.ndarray, dt_s: float | np.ndarray
) -> float:
    """Error of the integrated energy, 100 (E_pred - E_meas) / E_meas [%].

    Parameters
    ----------
    power_measured_W : measured power [W]
    power_pred_W : predicted power, same shape [W]
    dt_s : sample period, scalar or per sample (same shape) [s]

    Pairs with a NaN are left out of both integrals.
    """
    p = np.asarray(power_measured_W, dtype=float)
    ph = np.asarray(power_pred_W, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), p.shape)
    ok = np.isfinite(p) & np.isfinite(ph) & np.isfinite(dt)
    e_meas = float(np.sum(p[ok] * dt[ok]))
    if e_meas == 0.0:
        return float("nan")
    return float(100.0 * (np.sum(ph[ok] * dt[ok]) - e_meas) / e_meas)


def channel_metrics(measured: np.ndarray, predicted: np.ndarray, n_params: int = 1) -> dict:
    """All metrics of one channel as a dict (``n`` = number of valid pairs).

    Parameters
    ----------
    measured, predicted : y and yhat [unit]
    n_params : p for the Guideline 14 metrics [-]
    """
    y, yh = _pair(measured, predicted)
    return {
        "n": int(y.size),
        "rmse": rmse(y, yh),
        "mae": mae(y, yh),
        "bias": bias(y, yh),
        "max_abs_error": max_abs_error(y, yh),
        "nrmse_fit_percent": nrmse_fit_percent(y, yh),
        "cv_rmse_percent": cv_rmse_percent(y, yh, n_params),
        "nmbe_percent": nmbe_percent(y, yh, n_params),
    }
