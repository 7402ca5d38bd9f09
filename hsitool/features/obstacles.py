"""Cross-agent step: the closest other agent at each time step and the VO against it.

Works on a block of final resampled samples (every agent's state at each grid step in the block
is known). The closest agent at the same time step comes from a compiled uniform-grid search
(:mod:`hsitool.features.neighbours`). The ``sim-code`` risk sums over every obstacle within eta0:
those pairs come from one k-d tree query over the block, each sample the 3-D point
``(x, y, (k - k0) * SEP)`` with ``SEP`` larger than any search radius, so pairs never span two
time steps.
"""

from __future__ import annotations

import numpy as np

from hsitool.features.jit import kernel
from hsitool.features.neighbours import nearest_same_step
from hsitool.features.samples import Samples
from hsitool.features.vo import VOResult, vo_triangle

__all__ = ["annotate_obstacles"]

_SEP = 1000.0  # metres between time-step layers; > the largest allowed obstacle_range (100 m)


#: The VO fields of the samples, as named in :class:`VOResult`.
VO_FIELDS = ("inside", "d_op", "d_bp", "apex_x", "apex_y", "left_x", "left_y", "right_x", "right_y")


@kernel
def _fill_kernel(
    state: tuple[np.ndarray, ...],
    other: np.ndarray,
    dist: np.ndarray,
    geometry: tuple[float, float, bool],
    out: tuple[np.ndarray, ...],
) -> None:
    """``ob`` and ``ob_dist`` of every sample; with ``cone``, the VO fields of the samples whose
    obstacle is within ``eta0``: the values of :func:`hsitool.features.vo.vo_cone` (the paper's
    cone; tests/features/test_vo.py checks the two agree). ``state``: code, x, y, vx, vy;
    ``geometry``: eta0, the safety radius, cone; ``out``: the columns of :data:`VO_FIELDS`
    preceded by ``ob`` and ``ob_dist`` (blank where nothing is written)."""
    code, x, y, vx, vy = state
    eta0, radius, cone = geometry
    ob, ob_dist, o_in, o_dop, o_dbp, o_ax, o_ay, o_lx, o_ly, o_rx, o_ry = out
    for i in range(len(code)):
        j = other[i]
        if j < 0:
            continue
        ob[i] = code[j]
        ob_dist[i] = dist[i]
        if not cone or not dist[i] < eta0:
            continue
        dx, dy = x[j] - x[i], y[j] - y[i]
        norm = np.hypot(dx, dy)
        ux, uy = (dx / norm, dy / norm) if norm > 0 else (1.0, 0.0)
        # the cone's half-angle alpha = asin(R / d) as its sine and cosine, and the relative
        # velocity's angle phi to the line of sight through its dot and cross products: the same
        # values as vo_cone's, without trigonometric calls (inside: cos phi >= cos alpha;
        # speed * sin(alpha - phi) = sin alpha * dot - cos alpha * |cross|)
        sa = min(max(radius / norm, 0.0), 1.0) if norm > 0 else 1.0
        ca = np.sqrt(1.0 - sa * sa)
        wx, wy = vx[i] - vx[j], vy[i] - vy[j]
        speed = np.hypot(wx, wy)
        dot, cross = ux * wx + uy * wy, abs(ux * wy - uy * wx)
        inside = speed > 0 and dot >= ca * speed
        o_in[i] = inside
        o_dop[i] = speed if inside else 0.0
        o_dbp[i] = max(sa * dot - ca * cross, 0.0) if inside else 0.0
        o_ax[i], o_ay[i] = x[i] + vx[j], y[i] + vy[j]
        o_lx[i], o_ly[i] = ux * ca - uy * sa, ux * sa + uy * ca
        o_rx[i], o_ry[i] = ux * ca + uy * sa, -ux * sa + uy * ca


def _triangles(
    samples: Samples,
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    eta0: float,
    dt: float,
) -> VOResult:
    """The authors' VO triangle of sample rows ``a`` against rows ``b``."""
    vx, vy = samples["vx"], samples["vy"]
    pa, va = np.column_stack([x[a], y[a]]), np.column_stack([vx[a], vy[a]])
    pb, vb = np.column_stack([x[b], y[b]]), np.column_stack([vx[b], vy[b]])
    return vo_triangle(pa, va, pb, vb, eta0, dt)


def annotate_obstacles(
    samples: Samples,
    eligible: np.ndarray,
    *,
    variant: str,
    eta0: float,
    radius: float,
    search_range: float,
    dt: float,
) -> None:
    """Fill the obstacle and VO fields of ``samples`` (blank, see
    :meth:`Samples.with_obstacles`) in place.

    ``eligible[code]`` says whether an agent counts as an obstacle (humans and robots).
    """
    n = len(samples)
    if n == 0:
        return
    code = samples["code"]
    elig = eligible[code]
    if not elig.any():
        return
    x, y = samples["x"], samples["y"]
    other, odist = nearest_same_step(samples["k"], code, x, y, elig, search_range)
    # the closest obstacle, and the paper's VO cone of every sample within eta0 of it, into the
    # columns (one compiled pass; the array version took ~3x as long)
    state = (code, x, y, samples["vx"], samples["vy"])
    out = tuple(samples[name] for name in ("ob", "ob_dist", *VO_FIELDS))
    _fill_kernel(state, other, odist, (eta0, radius, variant == "paper"), out)
    if variant != "paper":
        near = np.flatnonzero((other >= 0) & (odist < eta0))
        if len(near):
            res = _triangles(samples, x, y, near, other[near], eta0, dt)
            for name in VO_FIELDS:
                samples[name][near] = getattr(res, name)

    if variant == "sim-code":
        from scipy.spatial import cKDTree

        k = samples["k"]
        pts = np.column_stack([x, y, (k - k.min()).astype(np.float64) * _SEP])
        elig_rows = np.flatnonzero(elig)
        tree = cKDTree(pts[elig_rows], balanced_tree=False, compact_nodes=False)
        all_tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        pairs = tree.sparse_distance_matrix(all_tree, eta0, output_type="ndarray")
        bi = elig_rows[pairs["i"]]
        ai = pairs["j"].astype(np.int64)
        keep = (ai != bi) & (pairs["v"] < eta0)
        ai, bi = ai[keep], bi[keep]
        if len(ai):
            res = _triangles(samples, x, y, ai, bi, eta0, dt)
            terms = np.exp(res.d_op + res.d_bp)
            samples["risk_sum"] = np.bincount(ai, weights=terms, minlength=n)
