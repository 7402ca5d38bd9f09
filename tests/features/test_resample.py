"""The streaming resampler (features.resample.Resampler): hold mode against the last
observation at or before each grid point (no look-ahead), interpolate mode against np.interp,
and chunking."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsitool.features.resample import Resampler
from hsitool.features.samples import BASE_FIELDS

#: the samples' base fields as one record per sample (for sorting and masks in the tests)
RECORD = np.dtype(list(BASE_FIELDS.items()))


def _track(seed: int, n_agents: int = 3, n: int = 60) -> dict[str, np.ndarray]:
    """Time-ordered rows of ``n_agents`` agents at irregular times (some gaps of 1.5 s)."""
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(n_agents):
        t = np.cumsum(rng.uniform(0.02, 0.3, size=n)) + rng.uniform(0, 2)
        t[n // 2 :] += 1.5 * (a % 2)  # a gap longer than max_gap for odd agents
        x, y = np.cumsum(rng.normal(size=n)), np.cumsum(rng.normal(size=n))
        rows += [(ti, a, xi, yi) for ti, xi, yi in zip(t, x, y, strict=True)]
    rows.sort()
    arr = np.array(rows)
    return {
        "t": arr[:, 0],
        "code": arr[:, 1].astype(np.int64),
        "x": arr[:, 2],
        "y": arr[:, 3],
    }


def _run(
    tr: dict[str, np.ndarray], cuts: list[int], mode: str = "interpolate", **kw: float
) -> np.ndarray:
    r = Resampler(
        kw.get("dt", 0.1),
        kw.get("max_gap", 1.0),
        int(kw.get("max_segment", 10**6)),
        mode=mode,
    )
    nan = np.full(len(tr["t"]), np.nan)
    parts = []
    bounds = [0, *cuts, len(tr["t"])]
    for lo, hi in itertools.pairwise(bounds):
        sl = slice(lo, hi)
        parts.append(
            r.push(tr["code"][sl], tr["t"][sl], tr["x"][sl], tr["y"][sl], nan[sl], nan[sl])
        )
    r.finish()
    out = np.empty(sum(len(p) for p in parts), RECORD)
    for name in BASE_FIELDS:
        out[name] = np.concatenate([p[name] for p in parts]) if parts else []
    return np.sort(out, order=("code", "k"))


def test_positions_are_np_interp_on_the_shared_grid() -> None:
    tr = _track(0)
    out = _run(tr, [])
    t0, dt = tr["t"][0], 0.1
    for a in range(3):
        mine = tr["code"] == a
        t, x = tr["t"][mine], tr["x"][mine]
        got = out[out["code"] == a]
        tk = t0 + got["k"] * dt
        # every sample lies inside one interval of at most max_gap and equals the linear
        # interpolation there
        np.testing.assert_allclose(got["x"], np.interp(tk, t, x), rtol=0, atol=1e-9)
        seg_gap = np.flatnonzero(np.diff(t) > 1.0)
        for g in seg_gap:  # nothing is invented inside a gap
            assert not np.any((tk > t[g] + 1e-9) & (tk < t[g + 1] - 1e-9))
        # a gap starts a new segment
        assert len(np.unique(got["seg"])) == 1 + len(seg_gap)


def test_velocity_is_the_interval_slope() -> None:
    t = np.array([0.0, 0.5, 1.0])
    tr = {"t": t, "code": np.zeros(3, np.int64), "x": np.array([0.0, 1.0, 3.0]), "y": np.zeros(3)}
    out = _run(tr, [])
    assert out["k"].tolist() == list(range(11))
    np.testing.assert_allclose(out["vx"][1:6], 2.0)
    np.testing.assert_allclose(out["vx"][6:], 4.0)


def test_hold_takes_the_last_observation_and_the_backward_slope() -> None:
    tr = _track(0)
    out = _run(tr, [], mode="hold")
    t0, dt = tr["t"][0], 0.1
    for a in range(3):
        mine = tr["code"] == a
        t, x = tr["t"][mine], tr["x"][mine]
        got = out[out["code"] == a]
        tk = t0 + got["k"] * dt
        last = np.searchsorted(t, tk + 1e-9, side="right") - 1  # last observation <= t_k
        np.testing.assert_array_equal(got["x"], x[last])
        # velocity: the slope of the interval that ended at that observation
        np.testing.assert_allclose(
            got["vx"], (x[last] - x[last - 1]) / (t[last] - t[last - 1]), rtol=1e-12
        )
        assert np.all(t[last - 1] >= t[0])  # never the first observation of a segment
        starts = np.r_[0, np.flatnonzero(np.diff(t) > 1.0) + 1]
        assert not np.isin(last, starts).any()


def test_empty_segments_are_counted() -> None:
    # agent 1: one observation (the grid origin); agent 0: two observations between grid
    # points, a gap, then a track on the grid
    t = np.r_[0.0, 0.01, 0.05, 2.0 + 0.1 * np.arange(5)]
    code = np.r_[1, 0, 0, np.zeros(5, np.int64)]
    for mode, first in (("hold", 1), ("interpolate", 0)):
        r = Resampler(0.1, 1.0, 10**6, mode=mode)
        nan = np.full(len(t), np.nan)
        out = r.push(code, t, t, t, nan, nan)
        r.finish()
        assert r.isolated == 3  # no grid sample from the first three observations
        np.testing.assert_allclose(out["x"], t[3 + first :])


@pytest.mark.parametrize("mode", ["hold", "interpolate"])
def test_samples_never_depend_on_later_observations(mode: str) -> None:
    # the look-ahead test at the resampler: perturb every observation after t_cut; samples
    # before t_cut stay the same in hold mode and change in interpolate mode
    tr = _track(5, n_agents=2)
    t_cut = float(np.median(tr["t"]))
    moved = dict(tr)
    later = tr["t"] > t_cut
    moved["x"] = np.where(later, tr["x"] + 5.0, tr["x"])
    moved["t"] = tr["t"]
    base, alt = _run(tr, [], mode=mode), _run(moved, [], mode=mode)
    tk = tr["t"][0] + base["k"] * 0.1
    early = tk <= t_cut
    assert np.array_equal(base["k"], alt["k"])
    same = np.array_equal(base["x"][early], alt["x"][early]) and np.array_equal(
        base["vx"][early], alt["vx"][early]
    )
    assert same == (mode == "hold")


@pytest.mark.parametrize("mode", ["hold", "interpolate"])
def test_on_grid_input_is_passed_through_exactly(mode: str) -> None:
    t = np.arange(50) * 0.1
    x = np.random.default_rng(1).normal(size=50)
    tr = {"t": t, "code": np.zeros(50, np.int64), "x": x, "y": x}
    out = _run(tr, [7, 20], mode=mode)
    first = 1 if mode == "hold" else 0  # hold: no backward slope at the first observation
    assert out["k"].tolist() == list(range(first, 50))
    assert np.array_equal(out["x"], x[first:])


def test_segments_are_cut_at_max_segment() -> None:
    t = np.arange(35) * 0.1
    tr = {"t": t, "code": np.zeros(35, np.int64), "x": t, "y": t}
    out = _run(tr, [], max_segment=10)
    assert np.bincount(out["seg"]).tolist() == [10, 10, 10, 5]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n_cuts=st.integers(0, 8),
    mode=st.sampled_from(["hold", "interpolate"]),
    data=st.data(),
)
def test_property_output_does_not_depend_on_chunking(
    seed: int, n_cuts: int, mode: str, data: st.DataObject
) -> None:
    tr = _track(seed, n_agents=4, n=30)
    t = tr["t"]
    # chunks hold whole time steps: cut only where the time changes
    allowed = [i for i in range(1, len(t)) if t[i] != t[i - 1]]
    cuts = sorted(set(data.draw(st.lists(st.sampled_from(allowed), max_size=n_cuts))))
    one = _run(tr, [], mode=mode)
    many = _run(tr, cuts, mode=mode)
    assert len(one) == len(many)
    for name in BASE_FIELDS:
        assert one[name].tobytes() == many[name].tobytes(), name


@pytest.mark.parametrize("dt", [0.05, 0.4])
def test_rates_give_the_same_interpolant(dt: float) -> None:
    tr = _track(3, n_agents=1)
    out = _run(tr, [], dt=dt)
    tk = tr["t"][0] + out["k"] * dt
    np.testing.assert_allclose(out["y"], np.interp(tk, tr["t"], tr["y"]), atol=1e-9)
