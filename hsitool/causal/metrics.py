"""Prediction error metrics: NMAE (the paper's), MAE, RMSE.

``NMAE(y, yhat) = mean(|y - yhat|) / mean(y)`` exactly as in Castri et al. (2022): the
denominator is the signed mean of the actual values. When ``mean(y)`` is not clearly positive
(``mean(y) < NEAR_ZERO * std(y)``, e.g. an angle wrapped to [-pi, pi]) the metric is
meaningless; such variables are flagged (``near_zero_mean``) and a note is logged and recorded.
"""

from __future__ import annotations

import logging
import math

import numpy as np

__all__ = ["NEAR_ZERO", "error_metrics", "mae", "near_zero_mean", "nmae", "rmse"]

log = logging.getLogger(__name__)

#: ``mean(y)`` below this share of ``std(y)`` (or not above 1e-12) makes NMAE meaningless.
NEAR_ZERO = 0.5


def _pair(y: np.ndarray, yhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(y, dtype=np.float64).ravel()
    b = np.asarray(yhat, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} vs {b.shape}")
    if a.size == 0:
        raise ValueError("no samples")
    return a, b


def mae(y: np.ndarray, yhat: np.ndarray) -> float:
    """Mean absolute error."""
    a, b = _pair(y, yhat)
    return float(np.mean(np.abs(a - b)))


def rmse(y: np.ndarray, yhat: np.ndarray) -> float:
    """Root mean squared error."""
    a, b = _pair(y, yhat)
    return float(math.sqrt(np.mean((a - b) ** 2)))


def nmae(y: np.ndarray, yhat: np.ndarray) -> float:
    """``mean|y - yhat| / mean(y)``; ``inf``/``nan`` when ``mean(y)`` is exactly 0."""
    a, b = _pair(y, yhat)
    denom = float(np.mean(a))
    err = float(np.mean(np.abs(a - b)))
    if denom == 0.0:
        return math.inf if err > 0 else math.nan
    return err / denom


def near_zero_mean(y: np.ndarray, *, threshold: float = NEAR_ZERO) -> bool:
    """True when ``mean(y) < threshold * std(y)`` (or ``<= 1e-12``): NMAE then says little."""
    a = np.asarray(y, dtype=np.float64).ravel()
    m = float(np.mean(a))
    return m <= 1e-12 or m < threshold * float(np.std(a))


def error_metrics(y: np.ndarray, yhat: np.ndarray) -> dict[str, float]:
    """``{"nmae", "mae", "rmse"}`` of one prediction."""
    return {"nmae": nmae(y, yhat), "mae": mae(y, yhat), "rmse": rmse(y, yhat)}
