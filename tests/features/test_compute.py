"""compute_features: goal coverage (samples and agents with a goal) reported, low warned."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from hsitool.features import compute_features
from hsitool.features.params import FeatureParams
from hsitool.sim import simulate, write_goals_csv, write_mcap


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("cov")
    res = simulate("human-goal", seed=3, n_agents=3, duration=30.0, rate=5.0)
    return write_mcap(res, tmp / "sim.mcap"), write_goals_csv(res, tmp / "goals.csv")


def test_full_coverage_reported(tmp_path: Path, sim_log: tuple[Path, Path]) -> None:
    log, goals = sim_log
    summary = compute_features(log, tmp_path / "f", FeatureParams(goal_source=str(goals)))
    assert summary.agents_with_goal == summary.agents == 3
    assert summary.goal_coverage > 0.9 and not summary.low_goal_coverage
    assert "goal coverage" in summary.line() and "LOW" not in summary.line()
    cov = json.loads((tmp_path / "f" / "manifest.json").read_text())["goal_coverage"]
    assert cov["agents_with_goal"] == 3 and cov["low"] is False
    assert cov["samples_with_goal"] == summary.goal_samples <= cov["samples"]


def test_low_coverage_warns_and_points_to_goals_auto(
    tmp_path: Path, sim_log: tuple[Path, Path], caplog: pytest.LogCaptureFixture
) -> None:
    log, _ = sim_log
    far = tmp_path / "far.csv"
    far.write_text("id,x,y,radius\nG_far,500.0,500.0,1.0\n")  # a goal nobody reaches
    with caplog.at_level(logging.WARNING, logger="hsitool"):
        summary = compute_features(log, tmp_path / "f", FeatureParams(goal_source=str(far)))
    assert summary.goal_samples == 0 and summary.agents_with_goal == 0
    assert summary.low_goal_coverage and "--goal-source auto" in summary.line()
    warned = [r.getMessage() for r in caplog.records if "low goal coverage" in r.getMessage()]
    assert len(warned) == 1 and "--goal-source auto" in warned[0] and "0 of 3 agents" in warned[0]
    cov = json.loads((tmp_path / "f" / "manifest.json").read_text())["goal_coverage"]
    assert cov["low"] is True and cov["share_of_samples"] == 0.0
