"""Velocity-Obstacle geometry on hand-worked cases, and the risk formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsitool.features.samples import Samples
from hsitool.features.vo import risk_from_terms, vo_cone, vo_triangle


def one(*pairs: tuple[float, float]) -> list[np.ndarray]:
    return [np.array([p], float) for p in pairs]


def test_head_on_paper_cone() -> None:
    # A at the origin walking +x at 1 m/s, B 1 m ahead walking -x at 1 m/s, safety radius 0.5:
    # relative velocity (2, 0) along the line of sight, half-angle asin(0.5 / 1) = 30 deg.
    pa, va, pb, vb = one((0, 0), (1, 0), (1, 0), (-1, 0))
    r = vo_cone(pa, va, pb, vb, 0.5)
    assert r.inside[0]
    assert r.d_op[0] == pytest.approx(2.0)
    assert r.d_bp[0] == pytest.approx(2.0 * math.sin(math.radians(30)))  # 1.0
    # apex at A + v_B, edges at +-30 deg around the line of sight
    assert (r.apex_x[0], r.apex_y[0]) == pytest.approx((-1.0, 0.0))
    assert (r.left_x[0], r.left_y[0]) == pytest.approx((math.cos(math.pi / 6), 0.5))
    assert (r.right_x[0], r.right_y[0]) == pytest.approx((math.cos(math.pi / 6), -0.5))


def test_off_axis_inside_distance_to_nearer_edge() -> None:
    # relative velocity at 10 deg off the axis: d_BP = |w| sin(30 - 10 deg)
    w = 2.0
    ang = math.radians(10)
    pa, va, pb, vb = one((0, 0), (w * math.cos(ang), w * math.sin(ang)), (1, 0), (0, 0))
    r = vo_cone(pa, va, pb, vb, 0.5)
    assert r.inside[0]
    assert r.d_bp[0] == pytest.approx(w * math.sin(math.radians(20)))


def test_head_on_code_triangle() -> None:
    # The MATLAB construction with dt = 0.1 s, eta0 = 1.5 m: A_prev = (-0.1, 0),
    # B_prev = (1.1, 0); apex O = A_prev + v_B dt = (-0.2, 0); base (1.0, +-1.5); P = A = (0, 0).
    pa, va, pb, vb = one((0, 0), (1, 0), (1, 0), (-1, 0))
    r = vo_triangle(pa, va, pb, vb, 1.5, 0.1)
    assert r.inside[0]
    assert r.d_op[0] == pytest.approx(2.0)
    # distance from (0,0) to the line through (-0.2,0) and (1.0,1.5): 0.3 / |(1.2,1.5)|
    assert r.d_bp[0] == pytest.approx(0.3 / math.hypot(1.2, 1.5))
    assert (r.apex_x[0], r.apex_y[0]) == pytest.approx((-0.2, 0.0))
    assert (r.left_x[0], r.left_y[0]) == pytest.approx((1.2 / 1.92094, 1.5 / 1.92094), abs=1e-5)


@pytest.mark.parametrize("variant", ["cone", "triangle"])
def test_parallel_and_diverging_walks_are_outside(variant: str) -> None:
    def vo(pa: np.ndarray, va: np.ndarray, pb: np.ndarray, vb: np.ndarray):  # type: ignore[no-untyped-def]
        return (
            vo_cone(pa, va, pb, vb, 0.5)
            if variant == "cone"
            else vo_triangle(pa, va, pb, vb, 1.5, 0.1)
        )

    # parallel: side by side 1 m apart, same velocity -> zero relative velocity
    r = vo(*one((0, 0), (1, 0), (0, 1), (1, 0)))
    assert not r.inside[0] and r.d_op[0] == 0 and r.d_bp[0] == 0
    # diverging: back to back, walking apart
    r = vo(*one((0, 0), (-1, 0), (1, 0), (1, 0)))
    assert not r.inside[0] and r.d_op[0] == 0


def test_obstacle_standing_still() -> None:
    # A walks at 1 m/s straight at a standing B 1 m away: d_OP = 1, d_BP = 1 * sin 30 deg
    r = vo_cone(*one((0, 0), (1, 0), (1, 0), (0, 0)), 0.5)
    assert r.inside[0]
    assert r.d_op[0] == pytest.approx(1.0)
    assert r.d_bp[0] == pytest.approx(0.5)
    # walking past it 1 m to the side (perpendicular offset > radius) is outside
    r = vo_cone(*one((0, -1), (1, 0), (1, 0), (0, 0)), 0.5)
    assert not r.inside[0]


def test_risk_formulas() -> None:
    v = np.array([1.0, 1.0, 0.5])
    interacting = np.array([True, False, True])
    d_op = np.array([2.0, 0.0, 0.0])
    d_bp = np.array([1.0, 0.0, 0.0])
    paper = risk_from_terms("paper", v, interacting, d_op, d_bp, np.zeros(3))
    assert paper == pytest.approx([math.exp(4.0), math.e, math.exp(0.5)])
    thor = risk_from_terms("thor-code", v, interacting, d_op, d_bp, np.zeros(3))
    # inside: exp(v) + exp(d_op + d_bp); in range but outside the cone: exp(v) + 1
    assert thor == pytest.approx([math.e + math.exp(3.0), math.e, math.exp(0.5) + 1.0])
    sums = np.array([math.exp(3.0), 0.0, 2.0])  # two obstacles in range, both outside
    sim = risk_from_terms("sim-code", v, interacting, d_op, d_bp, sums)
    assert sim == pytest.approx([math.exp(4.0), math.e, 2 * math.exp(0.5)])


def _samples(rows: list[tuple[int, int, float, float, float, float]]) -> Samples:
    code, k, x, y, vx, vy = (np.array(c) for c in zip(*rows, strict=True))
    return Samples.of(code=code, k=k, x=x, y=y, vx=vx, vy=vy)


def test_closest_obstacle_per_time_step_and_range() -> None:
    from hsitool.features.obstacles import annotate_obstacles

    s = _samples(
        [
            (0, 0, 0.0, 0.0, 1.0, 0.0),  # A, step 0: B 1 m ahead, head-on
            (1, 0, 1.0, 0.0, -1.0, 0.0),
            (2, 0, 0.0, -0.5, 0.0, 0.0),  # an object closer to A: not an obstacle
            (0, 1, 0.0, 0.0, 1.0, 0.0),  # step 1: B 2 m away, beyond eta0
            (1, 1, 2.0, 0.0, -1.0, 0.0),
            (1, 2, 0.0, 0.1, 0.0, 0.0),  # step 2: B alone (A absent): no obstacle
        ]
    )
    eligible = np.array([True, True, False])
    annotate_obstacles(
        s, eligible, variant="paper", eta0=1.5, radius=0.5, search_range=10.0, dt=0.1
    )
    assert s["ob"].tolist() == [1, 0, 0, 1, 0, -1]
    assert s["ob_dist"][:5] == pytest.approx([1.0, 1.0, 0.5, 2.0, 2.0])
    assert np.isnan(s["ob_dist"][5])
    # the object's closest obstacle is A, 0.5 m away: the discs overlap (alpha = 90 deg) and A is
    # not moving away from it, so it is inside too
    assert s["inside"].tolist() == [True, True, True, False, False, False]
    assert s["d_op"][0] == pytest.approx(2.0) and s["d_bp"][0] == pytest.approx(1.0)
    # beyond eta0: no VO at all (geometry NaN, terms 0 -> risk exp(v))
    assert np.isnan(s["apex_x"][3]) and s["d_op"][3] == 0 and s["d_bp"][3] == 0
    assert not np.isnan(s["apex_x"][2])  # the object has B within eta0: its VO is drawn


def test_compiled_cone_equals_vo_cone_on_a_crowd() -> None:
    from hsitool.features.obstacles import VO_FIELDS, annotate_obstacles
    from hsitool.features.vo import vo_cone

    rng = np.random.default_rng(11)
    rows = [
        (a, k, *rng.uniform(-4, 4, 2), *rng.normal(0, 1, 2))
        for k in range(6)
        for a in range(40)
        if rng.uniform() < 0.9
    ]
    s = _samples(rows)
    s["vx"][::7] = 0.0  # some without relative motion
    s["vy"][::7] = 0.0
    eligible = np.arange(40) % 5 != 0
    annotate_obstacles(
        s, eligible, variant="paper", eta0=1.5, radius=0.5, search_range=10.0, dt=0.1
    )
    near = np.flatnonzero((s["ob"] >= 0) & (s["ob_dist"] < 1.5))
    assert 50 < len(near) < len(s)
    # the obstacle's row: same step, its code
    row_of = {(int(c), int(k)): i for i, (c, k) in enumerate(zip(s["code"], s["k"], strict=True))}
    b = np.array([row_of[(int(s["ob"][i]), int(s["k"][i]))] for i in near])
    xy, v = np.c_[s["x"], s["y"]], np.c_[s["vx"], s["vy"]]
    ref = vo_cone(xy[near], v[near], xy[b], v[b], 0.5)
    for name in VO_FIELDS:
        np.testing.assert_allclose(s[name][near], getattr(ref, name), rtol=0, atol=1e-12)
    far = np.setdiff1d(np.arange(len(s)), near)
    assert not s["inside"][far].any() and np.isnan(s["apex_x"][far]).all()
