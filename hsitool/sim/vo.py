"""Velocity-Obstacle collision risk, vectorised over agents (the simulator's ground truth).

The formula is the paper's (Castri et al. 2022, after Fiorini and Shiller 1998):
``risk = exp(d_OP + d_BP + v_a)``. For an agent A at ``p_a`` with velocity ``v_a`` and its
closest obstacle B at ``p_b`` with velocity ``v_b`` within range ``eta0``:

* the collision cone is the set of relative velocities ``w = v_a - v_b`` whose ray from A hits the
  disc of radius ``radius`` around B; its half-angle is ``alpha = asin(radius / |p_b - p_a|)``
  (``pi / 2`` once the discs overlap);
* the velocity obstacle is that cone translated by ``v_b``: apex ``O = p_a + v_b`` and A's velocity
  point ``P = p_a + v_a``, so ``P`` is inside the VO exactly when ``w`` is inside the cone;
* inside: ``d_OP = |P - O| = |w|`` and ``d_BP = |w| sin(alpha - beta)``, the distance from ``P`` to
  the nearer cone edge, ``beta`` being the angle between ``w`` and ``p_b - p_a``;
* outside the VO, or with no obstacle within ``eta0``, ``d_OP = d_BP = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["VOTerms", "closest_obstacle", "vo_terms"]

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class VOTerms:
    """Per-agent VO quantities of one time step (arrays of the agents' length)."""

    d_op: F64
    d_bp: F64
    inside: NDArray[np.bool_]
    risk: F64


def closest_obstacle(
    pos: F64, active: NDArray[np.bool_], movers: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], F64]:
    """Index of each mover's closest other active agent and its distance (``-1``, inf if none).

    ``pos`` is (n, 2); ``active`` marks agents present at this step; ``movers`` marks the agents
    whose obstacle is wanted. Ties go to the lower index.
    """
    n = pos.shape[0]
    diff = pos[None, :, :] - pos[:, None, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    mask = ~(active[None, :] & active[:, None]) | np.eye(n, dtype=bool)
    dist = np.where(mask, np.inf, dist)
    idx = np.argmin(dist, axis=1).astype(np.int64)
    best = dist[np.arange(n), idx]
    idx = np.where(np.isfinite(best) & movers, idx, -1)
    best = np.where(idx >= 0, best, np.inf)
    return idx, best


def vo_terms(
    p_a: F64,
    v_a: F64,
    p_b: F64,
    v_b: F64,
    dist: F64,
    *,
    radius: float,
    eta0: float,
) -> VOTerms:
    """VO terms and the paper's risk for agents A against obstacles B (rows aligned).

    ``dist`` is ``|p_b - p_a|`` (inf when there is no obstacle); all arrays are (n, 2) or (n,).
    """
    speed = np.hypot(v_a[:, 0], v_a[:, 1])
    near = np.isfinite(dist) & (dist <= eta0)
    w = v_a - v_b
    w_norm = np.hypot(w[:, 0], w[:, 1])
    c = p_b - p_a
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.where(dist > radius, np.arcsin(np.clip(radius / dist, 0.0, 1.0)), np.pi / 2)
        cos_beta = (w[:, 0] * c[:, 0] + w[:, 1] * c[:, 1]) / (w_norm * dist)
    beta = np.arccos(np.clip(np.nan_to_num(cos_beta, nan=-1.0), -1.0, 1.0))
    inside = near & (w_norm > 1e-9) & (beta < alpha)
    d_op = np.where(inside, w_norm, 0.0)
    d_bp = np.where(inside, w_norm * np.sin(np.clip(alpha - beta, 0.0, np.pi / 2)), 0.0)
    risk = np.exp(d_op + d_bp + speed)
    return VOTerms(d_op=d_op, d_bp=d_bp, inside=inside, risk=risk)
