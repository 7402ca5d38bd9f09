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


def _cross_term(xs: FloatArray, ys: FloatArray, ranks: bool = False) -> FloatArray:
    """``sum_{i,j} |x_i - x_j| |y_i - y_j|`` per row, for rows with ``xs`` sorted ascending.

    In x order, ``sum_{j<i} (x_i - x_j) |y_i - y_j| = 2 P(below_i) - P(prefix_i)`` where ``P``
    is linear in the sums of ``1, x_j, y_j, x_j y_j`` over ``j < i`` (``prefix``) or over
    ``j < i`` with ``y_j < y_i`` (``below``, dominance sums). Only the total over ``i`` is
    needed, so each merge-sort level adds its share directly, in its own order.
    """
    b, n = xs.shape
    by_y = np.argsort(ys, axis=1, kind="stable")  # x positions in y order (ties contribute 0)
    x_by_y = np.take_along_axis(xs, by_y, axis=1)
    y_by_y = np.take_along_axis(ys, by_y, axis=1)
    key_dtype = np.uint16 if n <= 1 << 16 else np.int64
    total_below = np.zeros(b)
    csum = np.zeros((b, n + 1))
    level = 0
    while (1 << level) < n:
        size = 1 << (level + 1)
        # stable sort of the y-ordered positions by block: order = (block, y)
        perm = np.argsort((by_y >> (level + 1)).astype(key_dtype), axis=1, kind="stable")
        order = np.take_along_axis(by_y, perm, axis=1)
        right = ((order >> level) & 1).astype(bool)
        left = ~right
        if ranks:  # centred ranks: the value is the position / y rank minus (n - 1) / 2
            xv = order - 0.5 * (n - 1)
            yv = perm - 0.5 * (n - 1)
        else:
            xv = np.take_along_axis(x_by_y, perm, axis=1)
            yv = np.take_along_axis(y_by_y, perm, axis=1)
        xyv = xv * yv
        n_blocks = -(-n // size)

        def excl(w: FloatArray, *, _size: int = size, _nb: int = n_blocks) -> FloatArray:
            # sums of left-half w over earlier slots of the same block (blocks are contiguous
            # and hold the same slots in every row)
            np.cumsum(w, axis=1, out=csum[:, 1:])
            starts = np.repeat(csum[:, : _nb * _size : _size], _size, axis=1)[:, :n]
            out: FloatArray = csum[:, :-1] - starts
            return out

        c0 = excl(left.astype(np.float64))
        c1 = excl(xv * left)
        c2 = excl(yv * left)
        c3 = excl(xyv * left)
        part = xyv * c0 - xv * c2 - yv * c1 + c3
        total_below += (part * right).sum(axis=1)
        level += 1
    xy = xs * ys
    p0 = np.arange(n, dtype=np.float64)[None, :]
    p1 = np.cumsum(xs, axis=1) - xs
    p2 = np.cumsum(ys, axis=1) - ys
    p3 = np.cumsum(xy, axis=1) - xy
    prefix_part = (xy * p0 - xs * p2 - ys * p1 + p3).sum(axis=1)
    total: FloatArray = 2.0 * (2.0 * total_below - prefix_part)
    return total


def _dcor_chunk(x: FloatArray, y: FloatArray, ranks: bool) -> FloatArray:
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
    cross = _cross_term(xs, ys, ranks)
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


def distance_correlation_rows(x: FloatArray, y: FloatArray, *, ranks: bool = False) -> FloatArray:
    """Distance correlation of each row pair ``(x[k], y[k])``; inputs of shape ``(b, n)``.

    ``ranks=True`` promises that every row is a permutation of ``0, 1, ..., n - 1`` (as
    floats), which skips two gathers per merge level (used for the null distribution).
    """
    xa = np.atleast_2d(np.asarray(x, dtype=np.float64))
    ya = np.atleast_2d(np.asarray(y, dtype=np.float64))
    if xa.shape != ya.shape:
        raise ValueError(f"x and y shapes differ: {xa.shape} vs {ya.shape}")
    b, n = xa.shape
    if n < 2:
        return np.zeros(b)
    step = max(1, _CHUNK_ELEMENTS // n)
    parts = [_dcor_chunk(xa[s : s + step], ya[s : s + step], ranks) for s in range(0, b, step)]
    return np.concatenate(parts)


def distance_correlation(x: FloatArray, y: FloatArray) -> float:
    """Distance correlation of two 1-D samples (``dcor.distance_correlation`` value)."""
    return float(distance_correlation_rows(np.ravel(x)[None, :], np.ravel(y)[None, :])[0])
