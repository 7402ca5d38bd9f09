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
    "HyperSpace",
    "farthest_points",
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
    """Kernel hyper-parameters: ``amplitude * RBF(length_scale) + White(noise)``.

    ``length_scale`` is one float (isotropic) or one per input dimension (ARD).
    """

    length_scale: float | tuple[float, ...]
    noise: float
    amplitude: float = 1.0


@dataclass(frozen=True)
class HyperSpace:
    """Start values and bounds of the hyper-parameter search (scikit-learn defaults)."""

    amplitude: float = 1.0
    length_scale: float = 1.0
    noise: float = 1.0
    amplitude_bounds: tuple[float, float] = (1e-5, 1e5)
    length_scale_bounds: tuple[float, float] = (1e-5, 1e5)
    noise_bounds: tuple[float, float] = (1e-5, 1e5)


def rbf(
    a: FloatArray,
    b: FloatArray,
    length_scale: float | tuple[float, ...],
    amplitude: float = 1.0,
) -> FloatArray:
    """RBF kernel matrix ``amplitude * exp(-|(a_i - b_j) / l|² / 2)`` between rows of a and b."""
    ls = np.asarray(length_scale, dtype=np.float64)
    sa = a / ls
    sb = b / ls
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


def farthest_points(z: FloatArray, size: int, seed: int) -> NDArray[np.intp]:
    """Indices of ``size`` rows of ``z`` chosen by farthest-point sampling (seeded start).

    Covers the input space evenly (Nyström landmarks that leave no region of the inputs far
    from every inducing point); O(n * size * d).
    """
    n = z.shape[0]
    if size >= n:
        return np.arange(n)
    rng = np.random.default_rng(seed)
    chosen = np.empty(size, dtype=np.intp)
    chosen[0] = int(rng.integers(n))
    dist = ((z - z[chosen[0]]) ** 2).sum(1)
    for k in range(1, size):
        nxt = int(np.argmax(dist))
        chosen[k] = nxt
        np.minimum(dist, ((z - z[nxt]) ** 2).sum(1), out=dist)
    return np.sort(chosen)


def _lml_and_grad(
    theta: FloatArray, d2: FloatArray, y: FloatArray, fit_amplitude: bool
) -> tuple[float, FloatArray]:
    """Log marginal likelihood and its gradient in log-parameters.

    ``theta`` = [log amplitude,] log length_scale(s) (one per slice of ``d2``), log noise;
    ``d2`` has shape (p, n, n): squared distances (p = 1, isotropic) or per dimension (ARD).
    """
    off = 1 if fit_amplitude else 0
    p = d2.shape[0]
    amp = float(np.exp(theta[0])) if fit_amplitude else 1.0
    ls2 = np.exp(2.0 * theta[off : off + p])
    noise = float(np.exp(theta[off + p]))
    n = y.shape[0]
    scaled = d2[0] / ls2[0] if p == 1 else np.tensordot(1.0 / ls2, d2, axes=1)
    k_rbf = np.exp(-0.5 * scaled)
    if fit_amplitude:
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
    grad = np.empty_like(theta)
    tr_inv = float(np.trace(k_inv_low))
    if fit_amplitude:
        tr_amp = 2.0 * float(np.vdot(k_inv_low, k_rbf)) - amp * tr_inv
        grad[0] = 0.5 * (float(alpha @ (k_rbf @ alpha)) - tr_amp)
    for j in range(p):
        kd = k_rbf * d2[j]  # dK / dlog(l_j) = kd / l_j² (zero diagonal)
        grad[off + j] = (
            0.5 * (float(alpha @ (kd @ alpha)) - 2.0 * float(np.vdot(k_inv_low, kd))) / ls2[j]
        )
    grad[off + p] = 0.5 * noise * (float(alpha @ alpha) - tr_inv)
    return lml, grad


def _sqdist(z: FloatArray, ard: bool = False) -> FloatArray:
    """Squared distances between rows: shape (1, n, n), or (d, n, n) per dimension if ard."""
    if ard:
        diff = z[:, None, :] - z[None, :, :]
        out: FloatArray = np.ascontiguousarray(np.moveaxis(diff**2, 2, 0))
        return out
    sq = (z**2).sum(1)
    d2: FloatArray = sq[:, None] + sq[None, :] - 2.0 * z @ z.T
    np.maximum(d2, 0.0, out=d2)
    np.fill_diagonal(d2, 0.0)
    return d2[None]


def _theta(hyper: GPHyper, fit_amplitude: bool) -> FloatArray:
    ls = np.atleast_1d(np.asarray(hyper.length_scale, dtype=np.float64))
    head = [hyper.amplitude] if fit_amplitude else []
    out: FloatArray = np.log(np.concatenate([head, ls, [hyper.noise]]))
    return out


def log_marginal_likelihood(z: FloatArray, y: FloatArray, hyper: GPHyper) -> float:
    """Exact log marginal likelihood of ``y`` given inputs ``z`` (rows) under ``hyper``."""
    ard = np.ndim(hyper.length_scale) > 0
    return _lml_and_grad(_theta(hyper, True), _sqdist(z, ard), y, True)[0]


def fit_hyper(
    z: FloatArray,
    y: FloatArray,
    *,
    fit_amplitude: bool = False,
    ard: bool = False,
    space: HyperSpace | None = None,
) -> GPHyper:
    """Maximise the exact log marginal likelihood over the hyper-parameters.

    Same optimiser as scikit-learn's GaussianProcessRegressor fit (L-BFGS-B on
    log-parameters from the start values, no restarts); start and bounds from ``space``
    (scikit-learn's kernel defaults when None).
    """
    sp = space or HyperSpace()
    p = z.shape[1] if ard else 1
    start = GPHyper(
        length_scale=tuple([sp.length_scale] * p) if ard else sp.length_scale,
        noise=sp.noise,
        amplitude=sp.amplitude,
    )
    theta0 = _theta(start, fit_amplitude)
    bounds = (
        ([np.log(sp.amplitude_bounds)] if fit_amplitude else [])
        + [np.log(sp.length_scale_bounds)] * p
        + [np.log(sp.noise_bounds)]
    )
    d2 = _sqdist(z, ard)

    def objective(theta: FloatArray) -> tuple[float, FloatArray]:
        lml, grad = _lml_and_grad(theta, d2, y, fit_amplitude)
        if not np.isfinite(lml):
            return 1e25, np.zeros_like(theta)
        return -lml, -grad

    res = sopt.minimize(objective, theta0, method="L-BFGS-B", jac=True, bounds=bounds)
    theta = np.exp(res.x)
    off = 1 if fit_amplitude else 0
    ls = tuple(float(v) for v in theta[off : off + p])
    return GPHyper(
        length_scale=ls if ard else ls[0],
        noise=float(theta[off + p]),
        amplitude=float(theta[0]) if fit_amplitude else 1.0,
    )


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
