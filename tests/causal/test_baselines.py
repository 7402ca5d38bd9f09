"""Naive baselines (persistence, constant velocity) and circular errors against hand values."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
from causal_synth import lag1_graph

from hsitool.causal import CausalGraph, predict
from hsitool.causal.baselines import constant_velocity, persistence, wrap_angle
from hsitool.causal.params import PredictParams
from hsitool.causal.uncertainty import ErrorSums, wrap_diff


def test_persistence_repeats_the_last_value() -> None:
    last = np.array([[1.0, 2.0], [3.0, 4.0]])
    out = persistence(last)
    assert np.array_equal(out, last) and out is not last


def test_constant_velocity_by_hand() -> None:
    # at the origin x = 1, y = 1; one step before x = 0, y = 1; goal (10, 4)
    last = np.array([[0.0, 0.0, 1.3]])  # theta_g, d_g, v at the origin
    aux_last = np.array([[1.0, 1.0, 10.0, 4.0]])
    aux_prev = np.array([[0.0, 1.0, 10.0, 4.0]])
    names = ["theta_g", "d_g", "v"]
    one = constant_velocity(last, aux_last, aux_prev, 1, names, 0.0)
    two = constant_velocity(last, aux_last, aux_prev, 2, names, 0.0)
    assert one[0, 0] == pytest.approx(math.atan2(3.0, 8.0))  # from (2, 1)
    assert one[0, 1] == pytest.approx(math.hypot(8.0, 3.0))
    assert two[0, 1] == pytest.approx(math.hypot(7.0, 3.0))  # from (3, 1)
    assert one[0, 2] == two[0, 2] == 1.3  # the speed stays constant
    # a goal behind-left: theta in [0, 2 pi) with the 2pi convention, (-pi, pi] otherwise
    back = constant_velocity(last, np.array([[1.0, 1.0, -5.0, 0.0]]), aux_prev, 1, names, 0.0)
    assert back[0, 0] == pytest.approx(math.atan2(-1.0, -7.0) + 2 * math.pi)
    back_pi = constant_velocity(
        last, np.array([[1.0, 1.0, -5.0, 0.0]]), aux_prev, 1, names, -math.pi
    )
    assert back_pi[0, 0] == pytest.approx(math.atan2(-1.0, -7.0))


def test_wrap_around_error_is_the_short_way() -> None:
    # true 0.05 rad, predicted 6.25 rad: 0.05 + 2 pi - 6.25 = 0.0832 rad, not 6.2
    assert abs(float(wrap_diff(np.array([0.05]), np.array([6.25]))[0])) == pytest.approx(
        0.05 + 2 * math.pi - 6.25
    )
    assert wrap_angle(np.array([2 * math.pi + 0.1, -0.1]), 0.0) == pytest.approx(
        [0.1, 2 * math.pi - 0.1]
    )
    sums = ErrorSums(1, 1, 1, angles=[0])
    pred = np.array([[6.25]])
    sums.add(1, np.array([0]), np.array([[0.05]]), {m: pred for m in ("causal", "persistence")})
    assert sums.metrics(1, "persistence", 0)["mae"] == pytest.approx(0.0832, abs=1e-4)
    assert math.isnan(sums.metrics(1, "constant_velocity", 0)["mae"])


def _walkers(n_agents: int = 4, length: int = 60, dt: float = 0.4) -> pa.Table:
    """Straight walkers at constant velocity towards a goal far ahead."""
    cols: dict[str, list[object]] = {k: [] for k in ("t", "agent_id", "segment", "goal_id")}
    num: dict[str, list[np.ndarray]] = {k: [] for k in ("x", "y", "goal_x", "goal_y")}
    for a in range(n_agents):
        k = np.arange(length)
        x, y = 0.5 * a + 1.2 * dt * k, np.full(length, float(a))
        cols["t"] += list(k * dt)
        cols["agent_id"] += [f"w{a}"] * length
        cols["segment"] += [0] * length
        cols["goal_id"] += ["G"] * length
        for key, vals in (("x", x), ("y", y), ("goal_x", np.full(length, 100.0))):
            num[key].append(vals)
        num["goal_y"].append(np.full(length, 10.0))
    arr = {k: np.concatenate(v) for k, v in num.items()}
    dx, dy = arr["goal_x"] - arr["x"], arr["goal_y"] - arr["y"]
    return pa.table(
        {
            "t": pa.array(cols["t"], pa.float64()),
            "agent_id": pa.array(cols["agent_id"], pa.string()),
            "segment": pa.array(cols["segment"], pa.int32()),
            "goal_id": pa.array(cols["goal_id"], pa.string()),
            **{k: pa.array(v) for k, v in arr.items()},
            "theta_g": pa.array(np.mod(np.arctan2(dy, dx), 2 * np.pi)),
            "d_g": pa.array(np.hypot(dx, dy)),
            "v": pa.array(np.full(len(dx), 1.2)),
        }
    )


def _auto_graph(names: list[str]) -> CausalGraph:
    return lag1_graph(names)  # type: ignore[return-value]


def test_predict_scores_the_baselines_by_hand() -> None:
    table = _walkers()
    result = predict(
        table, _auto_graph(["theta_g", "d_g", "v"]), PredictParams(max_train=100, ci_resamples=50)
    )
    d = result.variables["d_g"]
    # constant velocity is exact on straight constant-speed walks
    assert d.metrics["constant_velocity"]["mae"] == pytest.approx(0.0, abs=1e-9)
    # persistence: |d_g(t) - d_g(t-1)| = the distance gained per step, summed by hand
    tr = result.traces.filter(pa.compute.equal(result.traces.column("variable"), "d_g"))
    actual = tr.column("actual").to_numpy()
    hand = np.mean(np.abs(actual - tr.column("persistence").to_numpy())) / np.mean(actual)
    assert d.metrics["persistence"]["nmae"] == pytest.approx(hand)
    step = np.abs(np.diff(np.hypot(100 - 1.2 * 0.4 * np.arange(60), 10.0)))
    assert d.metrics["persistence"]["mae"] == pytest.approx(step.mean(), rel=0.2)
    assert result.mean["constant_velocity"] < result.mean["persistence"]
