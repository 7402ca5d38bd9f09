"""Gaussian-process building blocks shared by FastGPDC and FastGPRegressor.

Kernel ``amplitude * RBF(length_scale) + WhiteKernel(noise)`` (isotropic RBF), the kernel
tigramite's GPDC uses with ``amplitude = 1`` fixed. Hyper-parameters maximise the exact log
marginal likelihood (L-BFGS-B on log-parameters from the same start and bounds as
scikit-learn's ``GaussianProcessRegressor``), on a seeded random subsample when the series is
long. The posterior mean at many points is then computed either exactly (Cholesky) or by the
subset-of-regressors / Nyström approximation with ``m`` inducing points, O(n m²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.optimize as sopt
from numpy.typing import NDArray

__all__ = [
    "GPHyper",
    "fit_hyper",
    "log_marginal_likelihood",
    "mean_weights",
    "rbf",
    "subsample_index",
]

FloatArray = NDArray[np.float64]

_LOG_BOUNDS = (np.log(1e-5), np.log(1e5))  # scikit-learn's default hyper-parameter bounds
_JITTER = 1e-8


@dataclass(frozen=True)
class GPHyper:
    """Fitted kernel hyper-parameters: ``amplitude * RBF(length_scale) + White(noise)``."""

    length_scale: float
    noise: float
    amplitude: float = 1.0


def rbf(a: FloatArray, b: FloatArray, length_scale: float, amplitude: float = 1.0) -> FloatArray:
    """RBF kernel matrix ``amplitude * exp(-|a_i - b_j|² / (2 l²))`` between rows of a and b."""
    sa = a / length_scale
    sb = b / length_scale
    d2 = (sa**2).sum(1)[:, None] + (sb**2).sum(1)[None, :] - 2.0 * sa @ sb.T
    np.maximum(d2, 0.0, out=d2)
    out: FloatArray = np.exp(-0.5 * d2)
    if amplitude != 1.0:
        out *= amplitude
    return out


def subsample_index(n: int, size: int, seed: int) -> NDArray[np.intp]:
    """Sorted seeded random subset of ``range(n)`` of ``min(n, size)`` indices."""
    if size >= n:
        return np.arange(n)
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n, size=size, replace=False))


def _lml_and_grad(
    theta: FloatArray, d2: FloatArray, y: FloatArray, fit_amplitude: bool
) -> tuple[float, FloatArray]:
    """Log marginal likelihood and its gradient in log-parameters.

    ``theta`` = [log amplitude,] log length_scale, log noise; ``d2`` squared distances.
    """
    if fit_amplitude:
        amp = float(np.exp(theta[0]))
        ls, noise = float(np.exp(theta[1])), float(np.exp(theta[2]))
    else:
        amp = 1.0
        ls, noise = float(np.exp(theta[0])), float(np.exp(theta[1]))
    n = y.shape[0]
    k_rbf = np.exp(d2 * (-0.5 / ls**2))
    if amp != 1.0:
        k_rbf *= amp
    k = k_rbf.copy()
    k.flat[:: n + 1] += noise
    try:
        chol = sla.cholesky(k, lower=True, check_finite=False, overwrite_a=True)
    except np.linalg.LinAlgError:
        return -np.inf, np.zeros_like(theta)
    alpha = sla.cho_solve((chol, True), y, check_finite=False)
    lml = -0.5 * float(y @ alpha) - float(np.log(np.diag(chol)).sum()) - 0.5 * n * np.log(2 * np.pi)
    # K^-1 from the Cholesky factor; dpotri fills the lower triangle (upper stays zero)
    k_inv_low, info = sla.lapack.dpotri(chol, lower=1, overwrite_c=True)
    if info != 0:
        return -np.inf, np.zeros_like(theta)
    k_inv_low = np.tril(k_inv_low)
    # d lml / d theta = 0.5 * (alpha' dK alpha - tr(K^-1 dK)); dK symmetric, so
    # tr(K^-1 dK) = 2 * <tril(K^-1), dK> - <diag K^-1, diag dK>
    kd = k_rbf * d2  # dK / dlog(ls) * ls^2 / ls^2 (diag is zero)
    g_ls = 0.5 * (float(alpha @ (kd @ alpha)) - 2.0 * float(np.vdot(k_inv_low, kd))) / ls**2
    tr_inv = float(np.trace(k_inv_low))
    g_noise = 0.5 * noise * (float(alpha @ alpha) - tr_inv)
    if fit_amplitude:
        tr_amp = 2.0 * float(np.vdot(k_inv_low, k_rbf)) - amp * tr_inv
        g_amp = 0.5 * (float(alpha @ (k_rbf @ alpha)) - tr_amp)
        return lml, np.array([g_amp, g_ls, g_noise])
    return lml, np.array([g_ls, g_noise])


def _sqdist(z: FloatArray) -> FloatArray:
    sq = (z**2).sum(1)
    d2: FloatArray = sq[:, None] + sq[None, :] - 2.0 * z @ z.T
    np.maximum(d2, 0.0, out=d2)
    np.fill_diagonal(d2, 0.0)
    return d2


def log_marginal_likelihood(z: FloatArray, y: FloatArray, hyper: GPHyper) -> float:
    """Exact log marginal likelihood of ``y`` given inputs ``z`` (rows) under ``hyper``."""
    theta = np.log([hyper.amplitude, hyper.length_scale, hyper.noise])
    return _lml_and_grad(theta, _sqdist(z), y, True)[0]


def fit_hyper(
    z: FloatArray,
    y: FloatArray,
    *,
    fit_amplitude: bool = False,
    init: GPHyper | None = None,
) -> GPHyper:
    """Maximise the exact log marginal likelihood over the hyper-parameters.

    Same start (all 1.0 unless ``init``), bounds (1e-5, 1e5) and optimiser (L-BFGS-B on
    log-parameters, no restarts) as scikit-learn's default GaussianProcessRegressor fit.
    """
    start = init or GPHyper(1.0, 1.0, 1.0)
    if fit_amplitude:
        theta0 = np.log([start.amplitude, start.length_scale, start.noise])
    else:
        theta0 = np.log([start.length_scale, start.noise])
    d2 = _sqdist(z)

    def objective(theta: FloatArray) -> tuple[float, FloatArray]:
        lml, grad = _lml_and_grad(theta, d2, y, fit_amplitude)
        if not np.isfinite(lml):
            return 1e25, np.zeros_like(theta)
        return -lml, -grad

    res = sopt.minimize(
        objective,
        theta0,
        method="L-BFGS-B",
        jac=True,
        bounds=[_LOG_BOUNDS] * theta0.shape[0],
    )
    theta = np.exp(res.x)
    if fit_amplitude:
        return GPHyper(
            length_scale=float(theta[1]), noise=float(theta[2]), amplitude=float(theta[0])
        )
    return GPHyper(length_scale=float(theta[0]), noise=float(theta[1]))


def mean_weights(
    z: FloatArray,
    y: FloatArray,
    hyper: GPHyper,
    inducing: FloatArray | None,
) -> FloatArray:
    """Weights ``w`` such that the posterior mean at points ``x`` is ``k(x, basis) @ w``.

    ``inducing is None``: exact GP, basis = ``z``, ``w = (K + noise I)^-1 y`` (Cholesky).
    Otherwise subset of regressors with basis = ``inducing`` (m points):
    ``w = (noise K_mm + K_mn K_nm)^-1 K_mn y``, computed stably through
    ``A = L_mm^-1 K_mn`` in O(n m²).
    """
    if inducing is None:
        k = rbf(z, z, hyper.length_scale, hyper.amplitude)
        k[np.diag_indices_from(k)] += hyper.noise
        chol = sla.cholesky(k, lower=True, check_finite=False)
        return np.asarray(sla.cho_solve((chol, True), y, check_finite=False), dtype=np.float64)
    k_mm = rbf(inducing, inducing, hyper.length_scale, hyper.amplitude)
    m = k_mm.shape[0]
    k_mm[np.diag_indices(m)] += _JITTER * hyper.amplitude
    l_mm = sla.cholesky(k_mm, lower=True, check_finite=False)
    k_mn = rbf(inducing, z, hyper.length_scale, hyper.amplitude)
    a = sla.solve_triangular(l_mm, k_mn, lower=True, check_finite=False)  # (m, n)
    inner = a @ a.T
    inner[np.diag_indices(m)] += hyper.noise
    l_in = sla.cholesky(inner, lower=True, check_finite=False)
    beta = sla.cho_solve((l_in, True), a @ y, check_finite=False)
    # mean(x) = k(x, ind) L_mm^-T beta
    return np.asarray(
        sla.solve_triangular(l_mm.T, beta, lower=False, check_finite=False), dtype=np.float64
    )
