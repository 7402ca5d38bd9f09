"""NMAE, MAE and RMSE against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsitool.causal.metrics import error_metrics, mae, near_zero_mean, nmae, rmse


def test_nmae_hand_computed() -> None:
    y = np.array([1.0, 2.0, 3.0, 6.0])  # mean 3
    yhat = np.array([1.5, 1.0, 3.0, 7.0])  # |e| = 0.5, 1, 0, 1 -> mean 0.625
    assert nmae(y, yhat) == pytest.approx(0.625 / 3.0)
    assert mae(y, yhat) == pytest.approx(0.625)
    assert rmse(y, yhat) == pytest.approx(math.sqrt((0.25 + 1 + 0 + 1) / 4))


def test_nmae_uses_signed_mean_as_in_paper() -> None:
    y = np.array([-2.0, -4.0])  # mean -3
    assert nmae(y, np.array([-3.0, -3.0])) == pytest.approx(1.0 / -3.0)


def test_perfect_prediction_is_zero_and_zero_mean_is_inf() -> None:
    y = np.array([0.5, 1.5])
    assert error_metrics(y, y) == {"nmae": 0.0, "mae": 0.0, "rmse": 0.0}
    assert nmae(np.array([-1.0, 1.0]), np.array([0.0, 0.0])) == math.inf


def test_near_zero_mean_flags_wrapped_angles() -> None:
    rng = np.random.default_rng(0)
    assert near_zero_mean(rng.uniform(-math.pi, math.pi, 1000))
    assert not near_zero_mean(rng.uniform(0, 2 * math.pi, 1000))


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError):
        nmae(np.ones(3), np.ones(2))
