"""The closest other agent at the same time step: a uniform-grid search compiled with numba.

For each time step the eligible agents (humans and robots) are binned into square cells; a query
scans rings of cells around its own cell, nearest first, and stops once no unscanned cell can
hold anything closer. The cell side follows the crowd's density (about one agent per cell) but is
never below ``search_range / 32`` (so an isolated agent scans a bounded number of empty cells);
steps with few agents are compared pairwise. Ties go to the lower agent code, so the result is a
function of the samples alone (not of their order within a step or of the block they came in).

Measured against the 3-D k-d tree it replaces (bench/bench_features.py, 1 M samples of ~500
agents per step): see docs/features.md. Compiled on first use (:mod:`hsitool.features.jit`).
"""

from __future__ import annotations

import numpy as np

from hsitool.features.jit import kernel

__all__ = ["nearest_same_step"]

#: Steps with at most this many eligible agents are compared pairwise (no grid).
_PAIRWISE_MAX = 24


@kernel
def _nearest_kernel(
    starts: np.ndarray,
    code: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    elig: np.ndarray,
    r_max: float,
    other: np.ndarray,
    dist: np.ndarray,
) -> None:
    n_steps = len(starts) - 1
    cand = np.empty(len(x), np.int64)
    m_idx, m_code = np.empty(len(x), np.int64), np.empty(len(x), np.int64)
    m_x, m_y = np.empty(len(x)), np.empty(len(x))
    for s in range(n_steps):
        a, b = starts[s], starts[s + 1]
        ne = 0
        for i in range(a, b):
            if elig[i]:
                cand[ne] = i
                ne += 1
        if ne == 0:
            continue
        r2 = r_max * r_max
        if ne <= _PAIRWISE_MAX:
            for i in range(a, b):
                best, bj = np.inf, -1
                for c in range(ne):
                    j = cand[c]
                    if j == i:
                        continue
                    dx, dy = x[j] - x[i], y[j] - y[i]
                    d2 = dx * dx + dy * dy
                    if d2 < best or (d2 == best and code[j] < code[bj]):
                        best, bj = d2, j
                if bj >= 0 and best <= r2:
                    other[i], dist[i] = bj, np.sqrt(best)
            continue
        # the grid over the eligible agents' bounding box
        x0, x1, y0, y1 = np.inf, -np.inf, np.inf, -np.inf
        for c in range(ne):
            j = cand[c]
            x0, x1 = min(x0, x[j]), max(x1, x[j])
            y0, y1 = min(y0, y[j]), max(y1, y[j])
        w, h = x1 - x0, y1 - y0
        side = max(np.sqrt(max(w * h, 1e-12) / ne), r_max / 32.0, 1e-6)
        nx = int(w / side) + 1
        ny = int(h / side) + 1
        while nx * ny > 4 * ne + 64:  # degenerate boxes (a line of agents)
            side *= 2.0
            nx = int(w / side) + 1
            ny = int(h / side) + 1
        count = np.zeros(nx * ny + 1, np.int64)
        cell = np.empty(ne, np.int64)
        for c in range(ne):
            j = cand[c]
            cx = min(int((x[j] - x0) / side), nx - 1)
            cy = min(int((y[j] - y0) / side), ny - 1)
            cell[c] = cy * nx + cx
            count[cell[c] + 1] += 1
        for q in range(nx * ny):
            count[q + 1] += count[q]
        # the members' index, code and position in cell order (row-major: the cells of a grid
        # row are contiguous, so a ring's top and bottom rows are one range each)
        fill = count[:-1].copy()
        for c in range(ne):
            m = fill[cell[c]]
            j = cand[c]
            m_idx[m], m_code[m], m_x[m], m_y[m] = j, code[j], x[j], y[j]
            fill[cell[c]] += 1
        max_ring = int(r_max / side) + 2
        for i in range(a, b):
            qx, qy = x[i], y[i]
            # distance from the query to the box: nothing within range when beyond it
            ox = max(x0 - qx, 0.0, qx - x1)
            oy = max(y0 - qy, 0.0, qy - y1)
            if ox * ox + oy * oy > r2:
                continue
            fx, fy = (qx - x0) / side, (qy - y0) / side
            cx, cy = int(np.floor(fx)), int(np.floor(fy))
            # every cell outside ring r is at least r * side + edge away (edge: from the query
            # to its own cell's sides)
            edge = max(min(fx - cx, cx + 1 - fx, fy - cy, cy + 1 - fy), 0.0) * side
            best, bj, bc = np.inf, -1, 0
            for r in range(max_ring + 1):
                lo_x, hi_x = max(cx - r, 0), min(cx + r, nx - 1)
                lo_y, hi_y = max(cy - r, 0), min(cy + r, ny - 1)
                for gy in range(lo_y, hi_y + 1):
                    # a whole row of the ring is one range of members; other rows have its two
                    # side cells
                    whole = gy == cy - r or gy == cy + r
                    for part in range(1 if whole else 2):
                        if whole:
                            gx0, gx1 = lo_x, hi_x
                        else:
                            gx0 = gx1 = cx - r if part == 0 else cx + r
                            if gx0 < lo_x or gx0 > hi_x:
                                continue
                        for m in range(count[gy * nx + gx0], count[gy * nx + gx1 + 1]):
                            j = m_idx[m]
                            if j == i:
                                continue
                            dx, dy = m_x[m] - qx, m_y[m] - qy
                            d2 = dx * dx + dy * dy
                            if d2 < best or (d2 == best and m_code[m] < bc):
                                best, bj, bc = d2, j, m_code[m]
                reach = r * side + edge
                if best <= reach * reach or r * side > r_max:
                    break
            if bj >= 0 and best <= r2:
                other[i], dist[i] = bj, np.sqrt(best)


def nearest_same_step(
    k: np.ndarray,
    code: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    eligible: np.ndarray,
    search_range: float,
) -> tuple[np.ndarray, np.ndarray]:
    """For every sample, the index of the closest *eligible* other sample at the same grid step
    ``k`` within ``search_range`` metres (-1 when none) and its distance (NaN when none); one
    sample per agent (``code``) and step, ties to the lower code."""
    n = len(k)
    other = np.full(n, -1, np.int64)
    dist = np.full(n, np.nan)
    if n == 0:
        return other, dist
    order = np.argsort(k, kind="stable")
    ks = k[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1], True])
    o_sorted = np.full(n, -1, np.int64)
    d_sorted = np.full(n, np.nan)
    _nearest_kernel(
        starts.astype(np.int64),
        np.ascontiguousarray(code[order], np.int64),
        np.ascontiguousarray(x[order], np.float64),
        np.ascontiguousarray(y[order], np.float64),
        np.ascontiguousarray(eligible[order], np.bool_),
        float(search_range),
        o_sorted,
        d_sorted,
    )
    found = o_sorted >= 0
    other[order[found]] = order[o_sorted[found]]
    dist[order] = d_sorted
    return other, dist
