"""O(n log n) distance correlation of 1-D samples in pure NumPy, batched.

The biased (V-statistic) distance correlation of Székely, Rizzo and Bakirov, the value
``dcor.distance_correlation(x, y)`` returns, computed without the ``dcor`` package (whose
import costs ~10 s of numba compilation) and without the O(n²) distance matrices.

For 1-D samples every term of the statistic reduces to sums over sorted data:

- row sums ``a_i. = sum_j |x_i - x_j|`` from one sort and a cumulative sum;
- ``sum_ij |x_i - x_j|^2`` in closed form;
- the cross term ``sum_ij |x_i - x_j| |y_i - y_j|`` from dominance sums: in x order, for each
  ``i`` the sums of ``1, x_j, y_j, x_j y_j`` over earlier ``j`` with ``y_j < y_i``. These are
  computed level by level of a merge-sort tree (pairs ``j < i`` are split by the highest bit in
  which their positions differ), one stable argsort and one cumulative sum per level, so the
  whole batch of rows is processed with vectorised NumPy: O(n log² n) work, no Python loop over
  samples.

Rows of a 2-D input are independent samples (used for the GPDC null distribution).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["distance_correlation", "distance_correlation_rows", "trafo2uniform"]

FloatArray = NDArray[np.float64]

# Upper bound on batch-rows x samples processed at once (bounds memory to ~100 MB).
_CHUNK_ELEMENTS = 2_000_000


def trafo2uniform(x: FloatArray) -> FloatArray:
    """Empirical-CDF transform of each row to (0, 1], exactly as tigramite's ``_trafo2uniform``.

    ``np.interp(x, sort(x), linspace(1/n, 1, n))`` per row (ties resolved the same way).
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        n = arr.shape[0]
        return np.interp(arr, np.sort(arr), np.linspace(1.0 / n, 1.0, n))
    out = np.empty_like(arr)
    n = arr.shape[1]
    grid = np.linspace(1.0 / n, 1.0, n)
    for i in range(arr.shape[0]):
        out[i] = np.interp(arr[i], np.sort(arr[i]), grid)
    return out


def _row_sums_sorted(vs: FloatArray) -> FloatArray:
    """``sum_j |v_k - v_j|`` for rows ``vs`` already sorted ascending along axis 1."""
    n = vs.shape[1]
    csum = np.cumsum(vs, axis=1)
    total = csum[:, -1:]
    k = np.arange(n, dtype=np.float64)
    out: FloatArray = vs * (2.0 * k + 2.0 - n) - 2.0 * csum + total
    return out


def _void(a: FloatArray) -> NDArray[np.void]:
    """View a C-contiguous ``(b, n, 4)`` float array as ``(b, n)`` 32-byte records."""
    return np.ascontiguousarray(a).view(np.dtype((np.void, 32)))[:, :, 0]


def _cross_term(xs: FloatArray, ys: FloatArray) -> FloatArray:
    """``sum_{i,j} |x_i - x_j| |y_i - y_j|`` per row, for rows with ``xs`` sorted ascending."""
    b, n = xs.shape
    # positions (in x order) sorted by y; ties in y contribute zero whichever way they are broken
    by_y = np.argsort(ys, axis=1, kind="stable")
    weights = np.stack([np.ones_like(xs), xs, ys, xs * ys], axis=2)  # (b, n, 4), x order
    w_by_y = _void(np.take_along_axis(weights, by_y[:, :, None], axis=1))
    key_dtype = np.uint16 if n <= 1 << 16 else np.int64
    below = np.zeros((b, n, 4))  # per position: sums over j < i (x order) with y_j < y_i
    scratch = np.empty((b, n, 4))
    slots = np.arange(n)
    scratch_v = scratch.view(np.dtype((np.void, 32)))[:, :, 0]
    level = 0
    while (1 << level) < n:
        # stable sort of the y-ordered positions by block: order = (block, y rank)
        perm = np.argsort((by_y >> (level + 1)).astype(key_dtype), axis=1, kind="stable")
        order = np.take_along_axis(by_y, perm, axis=1)
        right = ((order >> level) & 1).astype(bool)
        w = np.take_along_axis(w_by_y, perm, axis=1).view(np.float64).reshape(b, n, 4)
        w = w * (~right)[:, :, None]
        csum = np.zeros((b, n + 1, 4))
        np.cumsum(w, axis=1, out=csum[:, 1:])
        # each block holds the same slots in every row: slot q belongs to the block starting
        # at slot (q >> (level + 1)) << (level + 1)
        start = (slots >> (level + 1)) << (level + 1)
        contrib = csum[:, :-1] - csum[:, start]
        contrib *= right[:, :, None]
        np.put_along_axis(scratch_v, order, _void(contrib), axis=1)
        below += scratch
        level += 1
    prefix = np.zeros((b, n, 4))
    np.cumsum(weights[:, :-1], axis=1, out=prefix[:, 1:])
    above = prefix - below  # j < i with y_j >= y_i
    xy = xs * ys

    def part(s: FloatArray) -> FloatArray:
        return xy * s[:, :, 0] - xs * s[:, :, 2] - ys * s[:, :, 1] + s[:, :, 3]

    per_i = part(below) - part(above)
    total: FloatArray = 2.0 * per_i.sum(axis=1)
    return total


def _dcor_chunk(x: FloatArray, y: FloatArray) -> FloatArray:
    n = x.shape[1]
    x = x - x.mean(axis=1, keepdims=True)
    y = y - y.mean(axis=1, keepdims=True)
    rows = np.arange(x.shape[0])[:, None]
    ox = np.argsort(x, axis=1, kind="stable")
    xs = x[rows, ox]
    ys = y[rows, ox]
    a_row = _row_sums_sorted(xs)  # in x order
    oy = np.argsort(ys, axis=1, kind="stable")
    b_sorted = _row_sums_sorted(ys[rows, oy])
    b_row = np.empty_like(b_sorted)
    b_row[rows, oy] = b_sorted  # back to x order
    cross = _cross_term(xs, ys)
    nf = float(n)
    a_tot = a_row.sum(axis=1)
    b_tot = b_row.sum(axis=1)
    dcov = cross / nf**2 - 2.0 * (a_row * b_row).sum(axis=1) / nf**3 + a_tot * b_tot / nf**4
    sq_x = 2.0 * nf * (xs**2).sum(axis=1) - 2.0 * xs.sum(axis=1) ** 2
    sq_y = 2.0 * nf * (ys**2).sum(axis=1) - 2.0 * ys.sum(axis=1) ** 2
    dvar_x = sq_x / nf**2 - 2.0 * (a_row**2).sum(axis=1) / nf**3 + a_tot**2 / nf**4
    dvar_y = sq_y / nf**2 - 2.0 * (b_row**2).sum(axis=1) / nf**3 + b_tot**2 / nf**4
    denom = np.sqrt(np.clip(dvar_x, 0.0, None) * np.clip(dvar_y, 0.0, None))
    out = np.zeros(x.shape[0])
    ok = denom > 0.0
    out[ok] = np.sqrt(np.clip(dcov[ok] / denom[ok], 0.0, None))
    return out


def distance_correlation_rows(x: FloatArray, y: FloatArray) -> FloatArray:
    """Distance correlation of each row pair ``(x[k], y[k])``; inputs of shape ``(b, n)``."""
    xa = np.atleast_2d(np.asarray(x, dtype=np.float64))
    ya = np.atleast_2d(np.asarray(y, dtype=np.float64))
    if xa.shape != ya.shape:
        raise ValueError(f"x and y shapes differ: {xa.shape} vs {ya.shape}")
    b, n = xa.shape
    if n < 2:
        return np.zeros(b)
    step = max(1, _CHUNK_ELEMENTS // n)
    parts = [_dcor_chunk(xa[s : s + step], ya[s : s + step]) for s in range(0, b, step)]
    return np.concatenate(parts)


def distance_correlation(x: FloatArray, y: FloatArray) -> float:
    """Distance correlation of two 1-D samples (``dcor.distance_correlation`` value)."""
    return float(distance_correlation_rows(np.ravel(x)[None, :], np.ravel(y)[None, :])[0])
