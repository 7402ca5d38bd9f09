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

from hsitool.features.neighbours import nearest_same_step
from hsitool.features.vo import VOResult, vo_cone, vo_triangle

__all__ = ["annotate_obstacles"]

_SEP = 1000.0  # metres between time-step layers; > the largest allowed obstacle_range (100 m)


def _vo(
    variant: str,
    pa: np.ndarray,
    va: np.ndarray,
    pb: np.ndarray,
    vb: np.ndarray,
    eta0: float,
    radius: float,
    dt: float,
) -> VOResult:
    if variant == "paper":
        return vo_cone(pa, va, pb, vb, radius)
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
    has = other >= 0
    samples["ob"] = np.where(has, code[np.maximum(other, 0)], -1)
    samples["ob_dist"] = odist

    near = np.flatnonzero(has & (odist < eta0))
    if len(near):
        b = other[near]
        vx, vy = samples["vx"], samples["vy"]
        pa = np.column_stack([x[near], y[near]])
        va = np.column_stack([vx[near], vy[near]])
        pb = np.column_stack([x[b], y[b]])
        vb = np.column_stack([vx[b], vy[b]])
        res = _vo(variant, pa, va, pb, vb, eta0, radius, dt)
        for name, value in (
            ("inside", res.inside),
            ("d_op", res.d_op),
            ("d_bp", res.d_bp),
            ("apex_x", res.apex_x),
            ("apex_y", res.apex_y),
            ("left_x", res.left_x),
            ("left_y", res.left_y),
            ("right_x", res.right_x),
            ("right_y", res.right_y),
        ):
            samples[name][near] = value

    if variant == "sim-code":
        from scipy.spatial import cKDTree

        k = samples["k"]
        pts = np.column_stack([samples["x"], samples["y"], (k - k.min()).astype(np.float64) * _SEP])
        elig_rows = np.flatnonzero(elig)
        tree = cKDTree(pts[elig_rows], balanced_tree=False, compact_nodes=False)
        all_tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        pairs = tree.sparse_distance_matrix(all_tree, eta0, output_type="ndarray")
        bi = elig_rows[pairs["i"]]
        ai = pairs["j"].astype(np.int64)
        keep = (ai != bi) & (pairs["v"] < eta0)
        ai, bi = ai[keep], bi[keep]
        if len(ai):
            pa = np.column_stack([samples["x"][ai], samples["y"][ai]])
            va = np.column_stack([samples["vx"][ai], samples["vy"][ai]])
            pb = np.column_stack([samples["x"][bi], samples["y"][bi]])
            vb = np.column_stack([samples["vx"][bi], samples["vy"][bi]])
            res = vo_triangle(pa, va, pb, vb, eta0, dt)
            terms = np.exp(res.d_op + res.d_bp)
            samples["risk_sum"] = np.bincount(ai, weights=terms, minlength=n)
