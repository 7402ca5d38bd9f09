"""On the simulator's logs the features follow the encoded structure and its ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsitool import sim
from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams
from hsitool.ingest import SourceInfo, TrackWriter


def _log(tmp_path: Path, scenario: str):  # type: ignore[no-untyped-def]
    result = sim.simulate(scenario, seed=1, duration=120.0, rate=10.0)
    path = tmp_path / f"{scenario}.mcap"
    with TrackWriter(
        path, SourceInfo("sim", "sim", "test", frame_rate_hz=result.rate), goals=result.goals
    ) as w:
        w.write_batch(result.tracks)
    truth = result.variables.to_pandas()
    truth["tk"] = np.round(truth.t, 3)
    return path, truth, result.params


def _merge(out: Path, truth):  # type: ignore[no-untyped-def]
    f = load_features(out).to_pandas()
    f["tk"] = np.round(f.t, 3)
    return f, f.merge(truth, on=["agent_id", "tk"], suffixes=("", "_true"))


def test_human_goal_matches_the_simulated_truth(tmp_path: Path) -> None:
    log, truth, _ = _log(tmp_path, "human-goal")
    compute_features(log, tmp_path / "f")
    f, m = _merge(tmp_path / "f", truth)
    # every step but each track's first (hold resampling: no backward slope there yet)
    assert len(m) == len(truth) - truth.agent_id.nunique()
    same = m.goal_id == m.goal_id_true
    assert same.mean() > 0.9  # hindsight recovers the walkers' goal sequence
    assert np.allclose(m.d_g[same], m.d_g_true[same])
    assert np.allclose(m.theta_g[same], m.theta_g_true[same])
    assert np.allclose(m.v, m.v_true)  # the source velocity, as simulated
    # v falls near goals: walkers slow down arriving and speed up leaving
    assert f.v[f.d_g < 0.5].mean() < 0.6 * f.v[f.d_g > 2.0].mean()


def test_moving_obstacles_vo_matches_and_risk_rises_near_the_robot(tmp_path: Path) -> None:
    log, truth, params = _log(tmp_path, "moving-obstacles")
    # the simulator's VO is the paper's cone with its safety radius, on the logged velocities
    compute_features(
        log,
        tmp_path / "f",
        FeatureParams(
            scenario="moving-obstacles",
            safety_radius=params.get("vo_radius", 0.6),
            eta0=params.get("eta0", 1.5),
            speed_source="positions",
        ),
    )
    f, m = _merge(tmp_path / "f", truth)
    # same cone and range: the VO terms agree with the simulator's on nearly every step (the
    # simulator's VO uses the backward position difference over the step as the velocity,
    # which is what the features take from positions: they agree on every step)
    assert (m.inside_vo == m.inside_vo_true).mean() > 0.99 and m.inside_vo.any()
    close = np.isclose(m.d_op, m.d_op_true, atol=0.05) & np.isclose(m.d_bp, m.d_bp_true, atol=0.05)
    assert close.mean() > 0.99
    within = m.obstacle_dist_true < 10.0  # our search range (obstacle_range) is 10 m
    # every step but one: a track's first step has no sample (hold resampling), so at t = 20 s,
    # where a walker's track starts, the simulator's closest agent is not there yet
    same = np.isclose(m.obstacle_dist[within], m.obstacle_dist_true[within])
    assert (~same).sum() <= truth.agent_id.nunique()
    assert m.obstacle_dist[~within].isna().all()
    humans = f[f.kind == "human"]
    near_robot = humans[(humans.obstacle_kind == "robot") & (humans.obstacle_dist < 1.5)]
    alone = humans[~(humans.obstacle_dist < 1.5)]
    assert len(near_robot) > 10
    assert (near_robot.risk / np.exp(near_robot.v)).mean() > (alone.risk / np.exp(alone.v)).mean()
    assert near_robot.inside_vo.mean() > alone.inside_vo.mean()
