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
from hsitool.features.vo import VOResult, vo_triangle

__all__ = ["annotate_obstacles"]

_SEP = 1000.0  # metres between time-step layers; > the largest allowed obstacle_range (100 m)


#: The VO fields of the samples, as named in :class:`VOResult`.
VO_FIELDS = ("inside", "d_op", "d_bp", "apex_x", "apex_y", "left_x", "left_y", "right_x", "right_y")


@kernel
def _fill_kernel(
    samples: np.ndarray,
    code: np.ndarray,
    other: np.ndarray,
    dist: np.ndarray,
    eta0: float,
    radius: float,
    cone: bool,
) -> None:
    """``ob`` and ``ob_dist`` of every sample; with ``cone``, the VO fields of the samples whose
    obstacle is within ``eta0``: the values of :func:`hsitool.features.vo.vo_cone` (the paper's
    cone; tests/features/test_vo.py checks the two agree)."""
    for i in range(len(samples)):
        rec = samples[i]
        j = other[i]
        if j < 0:
            rec.ob = -1
            rec.ob_dist = np.nan
            continue
        rec.ob = code[j]
        rec.ob_dist = dist[i]
        if not cone or not dist[i] < eta0:
            continue
        ob = samples[j]
        dx, dy = ob.x - rec.x, ob.y - rec.y
        norm = np.hypot(dx, dy)
        ux, uy = (dx / norm, dy / norm) if norm > 0 else (1.0, 0.0)
        # the cone's half-angle alpha = asin(R / d) as its sine and cosine, and the relative
        # velocity's angle phi to the line of sight through its dot and cross products: the same
        # values as vo_cone's, without trigonometric calls (inside: cos phi >= cos alpha;
        # speed * sin(alpha - phi) = sin alpha * dot - cos alpha * |cross|)
        sa = min(max(radius / norm, 0.0), 1.0) if norm > 0 else 1.0
        ca = np.sqrt(1.0 - sa * sa)
        wx, wy = rec.vx - ob.vx, rec.vy - ob.vy
        speed = np.hypot(wx, wy)
        dot, cross = ux * wx + uy * wy, abs(ux * wy - uy * wx)
        inside = speed > 0 and dot >= ca * speed
        rec.inside = inside
        rec.d_op = speed if inside else 0.0
        rec.d_bp = max(sa * dot - ca * cross, 0.0) if inside else 0.0
        rec.apex_x, rec.apex_y = rec.x + ob.vx, rec.y + ob.vy
        rec.left_x, rec.left_y = ux * ca - uy * sa, ux * sa + uy * ca
        rec.right_x, rec.right_y = ux * ca + uy * sa, -ux * sa + uy * ca


def _triangles(
    samples: np.ndarray,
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
    samples: np.ndarray,
    eligible: np.ndarray,
    *,
    variant: str,
    eta0: float,
    radius: float,
    search_range: float,
    dt: float,
) -> None:
    """Fill the obstacle and VO fields of ``samples`` (SAMPLE_DTYPE) in place.

    ``eligible[code]`` says whether an agent counts as an obstacle (humans and robots).
    """
    n = len(samples)
    if n == 0:
        return
    # the fields as contiguous columns, read once from the records
    code = np.ascontiguousarray(samples["code"])
    elig = eligible[code]
    if not elig.any():
        return
    x, y = np.ascontiguousarray(samples["x"]), np.ascontiguousarray(samples["y"])
    other, odist = nearest_same_step(samples["k"], code, x, y, elig, search_range)
    # the closest obstacle, and the paper's VO cone of every sample within eta0 of it, straight
    # into the records (one compiled pass; the array version took ~3x as long)
    _fill_kernel(samples, code, other, odist, eta0, radius, variant == "paper")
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
