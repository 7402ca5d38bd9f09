"""Goal-relative kinematics: theta_g, d_g and the moving median that smooths the speed v."""

from __future__ import annotations

import functools

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hsitool.features.jit import kernel

__all__ = ["goal_terms", "median_filter"]


def goal_terms(
    x: np.ndarray,
    y: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    wrap: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``theta_g = atan2(gy - y, gx - x)`` (world frame), ``d_g`` (m) and the speed
    ``|(vx, vy)|`` (m/s), in one compiled pass (the NumPy expressions' values, bit for bit).

    ``wrap`` "2pi" maps theta_g to [0, 2 pi) (the authors' THÖR choice), "pi" leaves (-pi, pi].
    NaN where there is no goal.
    """
    f8 = np.float64
    cols = [np.ascontiguousarray(c, f8) for c in (x, y, gx, gy, vx, vy)]
    theta, d_g, speed = (np.empty(len(x)) for _ in range(3))
    _goal_kernel(tuple(cols), wrap == "2pi", theta, d_g, speed)
    return theta, d_g, speed


@kernel
def _goal_kernel(
    cols: tuple[np.ndarray, ...],
    wrap_2pi: bool,
    theta: np.ndarray,
    d_g: np.ndarray,
    speed: np.ndarray,
) -> None:
    x, y, gx, gy, vx, vy = cols
    two_pi = 2 * np.pi
    for i in range(len(x)):
        dx, dy = gx[i] - x[i], gy[i] - y[i]
        th = np.arctan2(dy, dx)
        if wrap_2pi:
            # = np.mod(theta, 2 pi) for theta in [-pi, pi] (exact there; + 0.0 turns -0.0
            # into 0.0 as np.mod does), without the division
            th = th + two_pi if th < 0 else th + 0.0
            if th >= two_pi:
                th = 0.0
        theta[i] = th
        d_g[i] = np.hypot(dx, dy)
        speed[i] = np.hypot(vx[i], vy[i])


def median_filter(
    values: np.ndarray,
    window: int,
    starts: np.ndarray | None = None,
    *,
    trailing: bool = False,
) -> np.ndarray:
    """Moving median of every segment of a concatenation at once (hsitool's one median filter).

    MATLAB ``medfilt1`` alignment: the window of row k spans k - window//2 .. k + (window-1)//2
    (centred for odd windows), shrunk at each segment's ends ("truncate"), NaN ignored there as
    ``np.nanmedian`` does. ``trailing``: the window spans k - window + 1 .. k (the past only, no
    look-ahead), shrunk at the segment's start. ``starts`` are the first row of every segment
    (ascending, starting with 0); ``None`` is one segment.
    """
    n = len(values)
    if starts is None:
        starts = np.zeros(1, dtype=np.int64)
    if window <= 1 or n == 0:
        return values.copy()
    before = window - 1 if trailing else window // 2
    after = window - before - 1
    seg_of = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, n]))
    lo = starts[seg_of]
    hi = np.r_[starts[1:], n][seg_of]
    rows = np.arange(n)
    interior = (rows - before >= lo) & (rows + after < hi)
    out = np.empty(n)
    if n >= window:
        # rows with a full window (the others are edge rows, set below)
        out[before : n - after] = _window_median(values, window)
    edge = np.flatnonzero(~interior)
    if len(edge):
        # the window cut at the segment's ends: the median of its non-NaN values (as
        # np.nanmedian: the two middle values of the sorted ones, NaN sorting last)
        idx = edge[:, None] + np.arange(-before, after + 1)[None, :]
        ok = (idx >= lo[edge, None]) & (idx < hi[edge, None])
        gathered = np.sort(np.where(ok, values[np.clip(idx, 0, n - 1)], np.nan), axis=1)
        m = np.count_nonzero(~np.isnan(gathered), axis=1)
        rows = np.arange(len(edge))
        low = gathered[rows, np.maximum(m - 1, 0) // 2]
        high = gathered[rows, np.minimum(m // 2, window - 1)]
        out[edge] = np.where(m > 0, 0.5 * (low + high), np.nan)
    return out


_NETWORK_MAX = 32  # larger windows use np.partition


@functools.cache
def _median_network(window: int) -> tuple[tuple[int, int, bool, bool], ...]:
    """The comparators ``(i, j, need_min, need_max)`` of Batcher's odd-even merge sort on
    ``window`` wires (padding wires dropped: they hold +inf and never move a value), pruned to
    those that the two middle outputs depend on."""
    size = 1
    while size < window:
        size *= 2
    pairs: list[tuple[int, int]] = []
    p = 1
    while p < size:
        k = p
        while k >= 1:
            for j in range(k % p, size - k, 2 * k):
                for i in range(min(k, size - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p) and i + j + k < window:
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    live = {(window - 1) // 2, window // 2}
    kept: list[tuple[int, int, bool, bool]] = []
    for i, j in reversed(pairs):
        need_min, need_max = i in live, j in live
        if need_min or need_max:
            kept.append((i, j, need_min, need_max))
            live |= {i, j}
    return tuple(reversed(kept))


def _window_median(values: np.ndarray, window: int) -> np.ndarray:
    """Median of every full window ``values[r : r + window]`` (length ``n - window + 1``).

    Exactly what ``np.partition`` gives (NaN ordered last, the mean of the two middle order
    statistics for even windows): a pruned sorting network over shifted views, with
    ``np.fmin`` / ``np.maximum`` as the compare-exchange (so NaN behaves as the largest value).
    """
    n = len(values) - window + 1
    if window > _NETWORK_MAX:
        win = sliding_window_view(values, window)
        part = np.partition(win, [(window - 1) // 2, window // 2], axis=1)
        out: np.ndarray = 0.5 * (part[:, (window - 1) // 2] + part[:, window // 2])
        return out
    wires: list[np.ndarray] = [values[o : o + n] for o in range(window)]
    for i, j, need_min, need_max in _median_network(window):
        a, b = wires[i], wires[j]
        if need_min:
            wires[i] = np.fmin(a, b)
        if need_max:
            wires[j] = np.maximum(a, b)
    return np.asarray(0.5 * (wires[(window - 1) // 2] + wires[window // 2]))
