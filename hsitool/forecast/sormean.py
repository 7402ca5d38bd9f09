"""Subset-of-regressors means of fitted exact GPs, for the forecast rollout's many steps.

The kernel is :func:`hsitool.causal._fast_gp.rbf` on inputs already divided by the length
scales (so the same values as scikit-learn's ``C RBF``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hsitool.causal._fast_gp import rbf
from hsitool.causal.stepmodel import StepModel

__all__ = ["INDUCING", "SoRMean", "fast_means"]

#: inducing rows of the subset-of-regressors mean each GP is evaluated with in the rollout
INDUCING = 150


class SoRMean:
    """The mean of a fitted exact GP (:class:`hsitool.causal.regress.StandardisedGP` over a
    scikit-learn GPR, kernel ``C RBF + White``) by subset of regressors: ``m`` of its
    conditioning rows (evenly spaced) as inducing inputs ``U``, ``mu(x) = k(x, U) (s2 Kuu +
    Kun Knu)^-1 Kun y`` (every conditioning row's target still enters). Cost per row ``m`` kernel
    values instead of ``n``; with ``m >= n`` it is the exact mean."""

    def __init__(self, gp: Any, m: int) -> None:
        inner = gp.inner
        kernel = inner.kernel_
        self.mean_x, self.scale_x = gp.mean_, gp.scale_
        self.amp = float(kernel.k1.k1.constant_value)
        self.ell = np.asarray(kernel.k1.k2.length_scale, dtype=np.float64)
        noise = float(kernel.k2.noise_level)
        z = np.asarray(inner.X_train_, dtype=np.float64) / self.ell
        ym, ys = np.asarray(inner._y_train_mean), np.asarray(inner._y_train_std)
        self.ym, self.ys = float(np.ravel(ym)[0]), float(np.ravel(ys)[0])
        n = len(z)
        if m >= n:
            self.u = z
            self.w = np.asarray(inner.alpha_, dtype=np.float64).ravel()
            return
        idx = np.unique(np.floor(np.arange(m) * n / m).astype(np.int64))
        self.u = z[idx]
        yn = np.asarray(inner.y_train_, dtype=np.float64).ravel()
        kun = rbf(self.u, z, 1.0, self.amp)
        kuu = rbf(self.u, self.u, 1.0, self.amp)
        a = noise * kuu + kun @ kun.T
        a[np.diag_indices_from(a)] += 1e-8 * self.amp * n
        self.w = np.asarray(np.linalg.solve(a, kun @ yn), dtype=np.float64)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The mean at design rows ``x`` (not standardised)."""
        z = (x - self.mean_x) / self.scale_x / self.ell
        return np.asarray(rbf(z, self.u, 1.0, self.amp) @ self.w * self.ys + self.ym)


def fast_means(models: list[StepModel], m: int = INDUCING) -> list[StepModel]:
    """Copies of ``models`` whose exact GPs predict by :class:`SoRMean` (others as they are)."""
    from dataclasses import replace

    out = []
    for model in models:
        reg = model.regressor
        inner = getattr(reg, "inner", None)
        if type(inner).__name__ == "GaussianProcessRegressor" and hasattr(inner, "alpha_"):
            out.append(replace(model, regressor=SoRMean(reg, m)))  # type: ignore[arg-type]
        else:
            out.append(model)
    return out
