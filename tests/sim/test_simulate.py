"""The simulator: determinism, shapes, and the structural equations visible in its output."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from hsitool.errors import HsiError
from hsitool.ingest import TRACK_SCHEMA
from hsitool.sim import SCENARIOS, WalkParams, simulate


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_output_other_seed_differs(scenario: str) -> None:
    a = simulate(scenario, seed=3, duration=40)
    b = simulate(scenario, seed=3, duration=40)
    c = simulate(scenario, seed=4, duration=40)
    # pandas' equals treats NaN (unknown heading) as equal to NaN
    assert a.tracks.to_pandas().equals(b.tracks.to_pandas())
    assert a.variables.to_pandas().equals(b.variables.to_pandas())
    assert not a.tracks.to_pandas().equals(c.tracks.to_pandas())


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_tracks_schema_time_order_and_kinds(scenario: str) -> None:
    r = simulate(scenario, seed=0, n_agents=2, duration=30, rate=100)
    assert r.tracks.schema.equals(TRACK_SCHEMA)
    t = r.tracks.column("t").to_numpy()
    assert np.all(np.diff(t) >= 0)
    assert np.allclose(np.unique(t), np.arange(0, 30, 0.01)[: len(np.unique(t))])
    kinds = set(r.tracks.column("kind").to_pylist())
    assert kinds == ({"human", "robot"} if scenario == "moving-obstacles" else {"human"})
    # the second walker appears one stagger later
    first = pc.min(r.tracks.filter(pc.equal(r.tracks.column("agent_id"), "Helmet_3"))["t"])
    assert first.as_py() == pytest.approx(WalkParams().stagger)
    assert r.truth["variables"] == (
        ["theta_g", "d_g", "v"] if scenario == "human-goal" else ["d_g", "v", "risk"]
    )


def _agent(r_table: pa.Table, name: str) -> dict[str, np.ndarray]:
    rows = r_table.filter(pc.equal(r_table.column("agent_id"), name))
    return {c: rows.column(c).to_numpy(zero_copy_only=False) for c in rows.column_names}


def test_ground_truth_variables_follow_the_kinematics() -> None:
    r = simulate("human-goal", seed=2, n_agents=1, duration=60)
    v = _agent(r.variables, "Helmet_2")
    goals = {g["goal_id"]: g for g in r.goals.to_pylist()}
    gx = np.array([goals[g]["x"] for g in v["goal_id"]])
    gy = np.array([goals[g]["y"] for g in v["goal_id"]])
    assert np.allclose(v["d_g"], np.hypot(gx - v["x"], gy - v["y"]))
    theta = np.mod(np.arctan2(gy - v["y"], gx - v["x"]), 2 * math.pi)
    assert np.allclose(v["theta_g"], theta)
    assert v["theta_g"].min() >= 0 and v["theta_g"].max() < 2 * math.pi
    # v(t) is the speed over [t, t + dt]
    dt = r.params["dt"]
    step = np.hypot(np.diff(v["x"]), np.diff(v["y"])) / dt
    assert np.allclose(v["v"][:-1], step)
    # the goal switches exactly one step after d_g falls under the goal radius
    switch = np.flatnonzero(v["goal_id"][1:] != v["goal_id"][:-1])
    assert len(switch) >= 3
    radius = np.array([goals[g]["radius"] for g in v["goal_id"]])
    assert np.all(v["d_g"][switch] < radius[switch])
    before = np.setdiff1d(np.arange(len(v["d_g"]) - 1), switch)
    assert np.all(v["d_g"][before] >= radius[before])
    # speed falls approaching a goal and rises leaving it
    assert v["v"][switch].mean() < 0.6 * np.median(v["v"])


def test_tracks_sample_the_structural_path() -> None:
    r = simulate("human-goal", seed=1, n_agents=1, duration=20, rate=100)
    tr, var = _agent(r.tracks, "Helmet_2"), _agent(r.variables, "Helmet_2")
    k = np.round(var["t"] * 100).astype(int)
    assert np.allclose(tr["x"][k], var["x"]) and np.allclose(tr["y"][k], var["y"])
    assert np.allclose(np.hypot(tr["vx"][k], tr["vy"][k]), var["v"])


def test_moving_obstacles_risk_columns() -> None:
    r = simulate("moving-obstacles", seed=0, duration=60)
    v = r.variables
    risk = v.column("risk").to_numpy()
    inside = v.column("inside_vo").to_numpy(zero_copy_only=False)
    d_op, d_bp = v.column("d_op").to_numpy(), v.column("d_bp").to_numpy()
    assert inside.any() and not inside.all()
    assert np.all(d_op[~inside] == 0) and np.all(d_bp[~inside] == 0)
    assert np.all(d_op[inside] > 0) and np.all(d_bp[inside] >= 0)
    dist = v.column("obstacle_dist").to_numpy()
    assert not np.any(inside & (dist > WalkParams().eta0))
    # risk = exp(d_op + d_bp + speed over [t - dt, t])
    for name in ("Helmet_2", "Helmet_4"):
        a = _agent(v, name)
        speed_in = np.r_[0.0, a["v"][:-1]]
        assert np.allclose(a["risk"], np.exp(a["d_op"] + a["d_bp"] + speed_in))
    assert risk.max() > math.exp(2.0)
    assert "Citi_1" in set(v.column("obstacle_id").drop_null().to_pylist())


def test_bad_arguments_raise_user_errors() -> None:
    with pytest.raises(HsiError, match="unknown scenario"):
        simulate("crowd")
    with pytest.raises(HsiError, match="n_agents"):
        simulate("human-goal", n_agents=0)
    with pytest.raises(HsiError, match="too short"):
        simulate("human-goal", n_agents=5, duration=10)
    with pytest.raises(HsiError, match="rate"):
        simulate("human-goal", rate=7)
