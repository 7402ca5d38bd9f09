"""The closest eligible agent at the same time step (features.neighbours) against brute force."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hsitool.features.neighbours import nearest_same_step


def _brute(
    k: np.ndarray, code: np.ndarray, x: np.ndarray, y: np.ndarray, elig: np.ndarray, r: float
) -> tuple[np.ndarray, np.ndarray]:
    n = len(k)
    other, dist = np.full(n, -1), np.full(n, np.nan)
    for i in range(n):
        best: tuple[float, int] | None = None
        for j in range(n):
            if j == i or not elig[j] or k[j] != k[i]:
                continue
            d = float(np.hypot(x[j] - x[i], y[j] - y[i]))
            if d <= r and (best is None or (d, code[j]) < (best[0], code[best[1]])):
                best = (d, j)
        if best is not None:
            dist[i], other[i] = best
    return other, dist


def _scene(seed: int, steps: int, per_step: int, span: float) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    n = steps * per_step
    k = np.repeat(np.arange(steps), per_step) * 3  # steps need not be consecutive
    code = np.tile(rng.permutation(per_step), steps)
    x = rng.uniform(-span, span, n)
    y = rng.uniform(-span / 4, span / 4, n)
    elig = rng.uniform(size=n) < 0.8
    order = rng.permutation(n)  # any order of the samples
    return tuple(a[order] for a in (k, code, x, y, elig))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    per_step=st.sampled_from([1, 2, 5, 30, 120]),  # pairwise (<= 24) and grid steps
    span=st.sampled_from([0.5, 5.0, 40.0]),
    r=st.sampled_from([0.3, 2.0, 10.0]),
)
def test_nearest_matches_brute_force(seed: int, per_step: int, span: float, r: float) -> None:
    k, code, x, y, elig = _scene(seed, 3, per_step, span)
    other, dist = nearest_same_step(k, code, x, y, elig, r)
    ref_other, ref_dist = _brute(k, code, x, y, elig, r)
    np.testing.assert_array_equal(other, ref_other)
    np.testing.assert_allclose(dist, ref_dist, rtol=0, atol=1e-12)


def test_ties_go_to_the_lower_code_whatever_the_order() -> None:
    # agent 9 at the origin, agents 4 and 2 both 1 m away, plus 40 far agents (grid path)
    far = np.arange(40)
    x = np.r_[0.0, 1.0, -1.0, 50.0 + far]
    y = np.r_[0.0, 0.0, 0.0, 30.0 + 0 * far]
    code = np.r_[9, 4, 2, 100 + far]
    k = np.zeros(len(x), np.int64)
    elig = np.ones(len(x), bool)
    for order in (np.arange(len(x)), np.arange(len(x))[::-1]):
        other, dist = nearest_same_step(k[order], code[order], x[order], y[order], elig, 10.0)
        first = int(np.flatnonzero(code[order] == 9)[0])
        assert code[order][other[first]] == 2 and dist[first] == 1.0


def test_a_line_of_agents_and_no_eligible_agent() -> None:
    n = 500  # all on one line: a degenerate box for the grid
    x, y = np.arange(n) * 0.5, np.zeros(n)
    k, code = np.zeros(n, np.int64), np.arange(n)
    other, dist = nearest_same_step(k, code, x, y, np.ones(n, bool), 10.0)
    assert other[0] == 1 and other[-1] == n - 2 and np.allclose(dist, 0.5)
    other, dist = nearest_same_step(k, code, x, y, np.zeros(n, bool), 10.0)
    assert (other == -1).all() and np.isnan(dist).all()
