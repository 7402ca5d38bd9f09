"""theta_g, d_g and v on known paths; goal sequences (hindsight, online, mined, CSV)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsitool.errors import InputError
from hsitool.features import compute_features, load_features
from hsitool.features.goals import (
    GoalSet,
    OnlineState,
    hindsight_goals,
    hindsight_goals_segments,
    online_goals,
    read_goal_csv,
)
from hsitool.features.kinematics import median_filter
from hsitool.features.params import FeatureParams
from hsitool.manifest import read_manifest

GOALS = GoalSet(
    ("A", "B", "C"),
    np.array([0.0, 10.0, 10.0]),
    np.array([0.0, 0.0, 10.0]),
    np.array([1.0, 1.0, 1.0]),
)


def test_hindsight_sequence_switches_at_the_radius_and_skips_repeats() -> None:
    # start at A, walk to B, wander out and back into B (a repeat), then to C
    x = np.r_[np.linspace(0, 10, 101), np.full(20, 10.0), np.full(101, 10.0)]
    y = np.r_[
        np.zeros(101), np.r_[np.linspace(0, 2, 10), np.linspace(2, 0, 10)], np.linspace(0, 10, 101)
    ]
    g = hindsight_goals(x, y, GOALS)
    # inside A (d < 1) for the first 10 samples: A stays current up to its entry (sample 0) only
    assert g[0] == 0
    assert np.all(g[1:92] == 1)  # heading to B until entering its radius at x = 9.1 (sample 91)
    enter_b = int(np.argmax(np.hypot(x - 10, y) < 1))
    assert enter_b == 91 and g[enter_b] == 1
    assert np.all(g[enter_b + 1 :] == 2)  # the re-entry into B is a repeat: C is next
    # one call over concatenated segments equals separate calls
    starts = np.array([0, 50, 130])
    joint = hindsight_goals_segments(x, y, starts, GOALS)
    parts = [
        hindsight_goals(xs, ys, GOALS)
        for xs, ys in zip(np.split(x, starts[1:]), np.split(y, starts[1:]), strict=True)
    ]
    assert np.array_equal(joint, np.concatenate(parts))


def test_hindsight_without_visits_has_no_goal() -> None:
    x = np.linspace(3, 6, 20)
    assert np.all(hindsight_goals(x, np.full(20, 5.0), GOALS) == -1)


def test_online_goal_uses_heading_and_last_visit() -> None:
    # leave A heading +x: B is ahead; after B, head +y: C
    x = np.r_[np.linspace(0, 10, 101), np.full(100, 10.0)]
    y = np.r_[np.zeros(101), np.linspace(0.1, 10, 100)]
    state = OnlineState()
    g = online_goals(x, y, GOALS, state, dt=0.1, heading_window=0.5, min_speed=0.2)
    assert np.all(g[10:91] == 1)  # B ahead until it is entered at x = 9.1
    assert np.all(g[92:191] == 2)  # B visited: C (heading +y) is next, until entered
    assert state.last_visited == 2 and state.current != 2


def _walk(t: np.ndarray, pts: list[tuple[float, float]], speed: float) -> tuple[np.ndarray, ...]:
    """Positions along a polyline at constant speed."""
    seg = np.hypot(np.diff([p[0] for p in pts]), np.diff([p[1] for p in pts]))
    s = np.clip(t * speed, 0, seg.sum())
    cum = np.r_[0, np.cumsum(seg)]
    return np.interp(s, cum, [p[0] for p in pts]), np.interp(s, cum, [p[1] for p in pts])


def test_straight_and_l_shaped_paths(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.round(np.arange(0, 20.0001, 0.1), 6)
    sx, sy = _walk(t, [(0, 0), (10, 0)], 1.0)  # straight to B, then stands there
    lx, ly = _walk(t, [(0, 10), (10, 10), (10, 0)], 1.0)  # L: to C, then down to B
    log = log_factory(
        {"s": {"t": t, "x": sx, "y": sy}, "l": {"t": t, "x": lx, "y": ly}},
        goals=[("B", 10, 0, 0.5), ("C", 10, 10, 0.5)],
    )
    compute_features(log, tmp_path / "f")
    df = load_features(tmp_path / "f").to_pandas()
    s = df[df.agent_id == "s"].reset_index(drop=True)
    assert s.goal_id.iloc[0] == "B"
    walking = s[(s.t > 1) & (s.t < 9)]
    assert walking.theta_g.to_numpy() == pytest.approx(0.0)
    assert walking.d_g.to_numpy() == pytest.approx(10 - walking.t.to_numpy(), abs=1e-9)
    assert walking.v.to_numpy() == pytest.approx(1.0)
    assert s[s.t > 11].v.to_numpy() == pytest.approx(0.0)  # standing at the goal
    el = df[df.agent_id == "l"].reset_index(drop=True)
    first = el[el.t < 9.4]
    assert set(first.goal_id) == {"C"} and first.theta_g.to_numpy() == pytest.approx(0.0)
    second = el[(el.t > 10.5) & (el.t < 19)]
    assert set(second.goal_id) == {"B"}
    # heading -y to B: atan2 = -pi/2, wrapped to [0, 2 pi) -> 3 pi / 2
    assert second.theta_g.to_numpy() == pytest.approx(1.5 * math.pi)
    assert second.d_g.to_numpy() == pytest.approx(20 - second.t.to_numpy(), abs=1e-9)
    # C (radius 0.5 m) is entered at t = 9.6 s (d = 0.4 m): current on the entry step, then B
    assert el[np.isclose(el.t, 9.6)].goal_id.item() == "C"
    assert el[np.isclose(el.t, 9.7)].goal_id.item() == "B"
    compute_features(log, tmp_path / "g", FeatureParams(theta_wrap="pi", agents=["l"]))
    el2 = load_features(tmp_path / "g").to_pandas()
    assert set(el2.agent_id) == {"l"}
    assert el2[(el2.t > 10.5) & (el2.t < 19)].theta_g.to_numpy() == pytest.approx(-0.5 * math.pi)


def test_speed_median_filter_and_source_velocity(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.round(np.arange(0, 10.0001, 0.1), 6)
    x = t.copy()
    x[50:] += 0.5  # one 0.5 m jump: a single 6 m/s spike in the position differences
    log = log_factory({"a": {"t": t, "x": x, "y": 0 * t}})
    compute_features(log, tmp_path / "f", FeatureParams(median_window=10))
    v = load_features(tmp_path / "f").column("v").to_numpy()
    assert v.max() == pytest.approx(1.0)  # the 10-sample median removes the spike
    # the default window spans 0.1 s: one sample at this 10 Hz log, so no filtering
    compute_features(log, tmp_path / "g")
    assert load_features(tmp_path / "g").column("v").to_numpy().max() == pytest.approx(6.0)
    assert read_manifest(tmp_path / "g")["params"]["median_window"] == 1
    # a source velocity column is used as is when present
    log2 = log_factory(
        {"a": {"t": t, "x": t, "y": 0 * t, "vx": np.full(len(t), 1.3), "vy": np.zeros(len(t))}}
    )
    compute_features(log2, tmp_path / "h")
    assert load_features(tmp_path / "h").column("v").to_numpy() == pytest.approx(1.3)
    compute_features(log2, tmp_path / "i", FeatureParams(speed_source="positions"))
    assert load_features(tmp_path / "i").column("v").to_numpy() == pytest.approx(1.0)


def test_median_filter_matlab_alignment() -> None:
    v = np.arange(20, dtype=float)
    out = median_filter(v, 10)
    # even window: samples k-5 .. k+4 -> median of k-5..k+4 = k - 0.5 in the interior
    assert out[5:16] == pytest.approx(np.arange(5, 16) - 0.5)
    assert out[0] == pytest.approx(np.median(v[0:5]))


def test_goal_csv_and_errors(tmp_path: Path) -> None:
    good = tmp_path / "g.csv"
    good.write_text("id,x,y,radius\nG1,1.5,2,0.75\nG2,-3,4,2\n")
    gs = read_goal_csv(good)
    assert gs.ids == ("G1", "G2") and gs.radius.tolist() == [0.75, 2.0]
    bad = tmp_path / "bad.csv"
    bad.write_text("id,x,y,radius\nG1,1.5,2,0.75\nG2,oops,4,2\n")
    with pytest.raises(InputError) as err:
        read_goal_csv(bad)
    assert err.value.line == 3 and err.value.field == "x" and "bad.csv" in str(err.value)


def test_auto_goals_found_at_dwell_places(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    agents = {}
    rng = np.random.default_rng(3)
    places = [(-5.0, 2.0), (6.0, -3.0)]
    for i in range(6):
        a, b = places[i % 2], places[(i + 1) % 2]
        t = np.round(np.arange(0, 30, 0.1) + i * 3, 6)
        s = np.clip((t - t[0] - 10) / 10, 0, 1)  # dwell 10 s at a, walk 10 s, dwell at b
        agents[f"p{i}"] = {
            "t": t,
            "x": a[0] + s * (b[0] - a[0]) + rng.normal(0, 0.02, len(t)),
            "y": a[1] + s * (b[1] - a[1]) + rng.normal(0, 0.02, len(t)),
        }
    log = log_factory(agents)
    summary = compute_features(log, tmp_path / "f", FeatureParams(goal_source="auto"))
    assert summary.goal_source == "auto" and summary.goals >= 2
    df = load_features(tmp_path / "f").to_pandas()
    centres = df.dropna(subset=["goal_x"])[["goal_x", "goal_y"]].drop_duplicates().to_numpy()
    for px, py in places:
        assert np.min(np.hypot(centres[:, 0] - px, centres[:, 1] - py)) < 0.5
    assert df.d_g.notna().mean() > 0.9


def test_mined_goals_do_not_depend_on_chunk_size(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(9)
    agents = {}
    for i in range(4):
        t = np.round(np.arange(0, 20, 0.1) + i, 6)
        s = np.clip((t - t[0] - 5) / 8, 0, 1)
        agents[f"p{i}"] = {
            "t": t,
            "x": -4 + 8 * s + rng.normal(0, 0.03, len(t)),
            "y": rng.normal(0, 0.03, len(t)),
        }
    log = log_factory(agents)
    a = compute_features(log, tmp_path / "a", FeatureParams(goal_source="auto", chunk_rows=7))
    b = compute_features(log, tmp_path / "b", FeatureParams(goal_source="auto", chunk_rows=10**6))
    assert a.goals == b.goals >= 2
    ta, tb = load_features(tmp_path / "a"), load_features(tmp_path / "b")
    assert ta.to_pandas().equals(tb.to_pandas())


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 400), n_cuts=st.integers(0, 6))
def test_segments_kernel_equals_the_rule_per_segment(seed: int, n: int, n_cuts: int) -> None:
    rng = np.random.default_rng(seed)
    # a random walk over the goals' area, often passing through (and re-entering) goals
    x = np.cumsum(rng.normal(0, 0.8, n)) + rng.uniform(0, 10)
    y = np.cumsum(rng.normal(0, 0.8, n)) + rng.uniform(0, 10)
    cuts = np.unique(rng.integers(1, max(n, 2), n_cuts)) if n > 1 else np.zeros(0, int)
    starts = np.r_[0, cuts[cuts < n]].astype(np.int64)
    joint = hindsight_goals_segments(x, y, starts, GOALS)
    parts = [
        hindsight_goals(xs, ys, GOALS)
        for xs, ys in zip(np.split(x, starts[1:]), np.split(y, starts[1:]), strict=True)
    ]
    np.testing.assert_array_equal(joint, np.concatenate(parts))
