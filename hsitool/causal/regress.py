"""Regressors of the prediction step: Gaussian Process Regression and a training-mean baseline.

``exact``: scikit-learn ``GaussianProcessRegressor`` with kernel
``C * RBF(ARD length scales) + White``, ``normalize_y=True``, inputs standardised with the
training mean and deviation, hyper-parameters fitted by maximum likelihood (seeded, no restarts).
``fast``: :class:`hsitool.causal.fastgp.FastGPRegressor` (imported when asked for).
A variable without parents is predicted by its training mean (:class:`MeanRegressor`).
"""

from __future__ import annotations

import inspect
import logging
import warnings
from typing import Any, Protocol

import numpy as np

from hsitool.errors import CausalError

__all__ = ["GP_KINDS", "MeanRegressor", "Regressor", "StandardisedGP", "make_regressor"]

log = logging.getLogger(__name__)

GP_KINDS: tuple[str, ...] = ("exact", "fast")


class Regressor(Protocol):
    """What the predictor needs: scikit-learn's ``fit`` / ``predict``."""

    def fit(self, x: np.ndarray, y: np.ndarray) -> Any: ...

    def predict(self, x: np.ndarray) -> np.ndarray: ...


class MeanRegressor:
    """Predicts the training mean whatever the input (a variable with no causal parents)."""

    def __init__(self) -> None:
        self.mean_ = 0.0

    def fit(self, x: np.ndarray, y: np.ndarray) -> MeanRegressor:
        """Remember ``mean(y)``."""
        self.mean_ = float(np.mean(y))
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        """``mean(y)`` for every row of ``x``."""
        return np.full(len(x), self.mean_)


class StandardisedGP:
    """A GP on standardised inputs; ``inner`` is any sklearn-style regressor."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.mean_: np.ndarray | None = None
        self.scale_: np.ndarray | None = None

    def fit(self, x: np.ndarray, y: np.ndarray) -> StandardisedGP:
        """Standardise ``x`` and fit the inner regressor."""
        from sklearn.exceptions import ConvergenceWarning

        self.mean_ = x.mean(axis=0)
        std = x.std(axis=0)
        self.scale_ = np.where(std > 0, std, 1.0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            self.inner.fit((x - self.mean_) / self.scale_, y)
        if caught:
            log.debug("GP fit: %s", caught[0].message)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Predictive mean."""
        if self.mean_ is None or self.scale_ is None:
            raise CausalError("regressor used before fit")
        return np.asarray(self.inner.predict((x - self.mean_) / self.scale_), dtype=np.float64)


def _exact(n_inputs: int, seed: int) -> Any:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
        length_scale=np.ones(n_inputs), length_scale_bounds=(1e-2, 1e3)
    ) + WhiteKernel(0.1, (1e-6, 1e1))
    return GaussianProcessRegressor(
        kernel=kernel, normalize_y=True, n_restarts_optimizer=0, random_state=seed
    )


def _fast(n_inputs: int, seed: int) -> Any:
    try:
        from hsitool.causal.fastgp import FastGPRegressor
    except ImportError as err:
        raise CausalError(f"gp 'fast' is not available: {err}") from err
    params = inspect.signature(FastGPRegressor).parameters
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    kwargs: dict[str, Any] = {}
    for name in ("seed", "random_state"):
        if name in params or (takes_any and name == "seed"):
            kwargs[name] = seed
            break
    return FastGPRegressor(**kwargs)


def make_regressor(kind: str, n_inputs: int, *, seed: int = 0) -> Regressor:
    """A fresh regressor: ``MeanRegressor`` without inputs, else the GP of ``kind``."""
    if kind not in GP_KINDS:
        raise CausalError(f"unknown gp '{kind}' (choose from {', '.join(GP_KINDS)})")
    if n_inputs == 0:
        return MeanRegressor()
    inner = _exact(n_inputs, seed) if kind == "exact" else _fast(n_inputs, seed)
    return StandardisedGP(inner)
