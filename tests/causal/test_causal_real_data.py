"""Real pedestrian data (../shared/data/real, skipped when absent): discover + predict complete."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hsitool.causal import run_discover, run_predict
from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.features.params import FeatureParams

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")
ETH = REAL / "eth_ucy" / "seq_eth" / "obsmat.txt"
MAGNI = REAL / "thor_magni" / "challenge_Scenario_5_tracklets_2.5Hz.csv"


def _eth_log(tmp: Path) -> Path:
    from hsitool.ingest import convert

    # frame, ped, pos_x, pos_z, pos_y, v_x, v_z, v_y; 2.5 Hz = every 6th frame of 15 fps
    convert(
        ETH,
        tmp / "eth.mcap",
        fmt="csv",
        sep="whitespace",
        time="0",
        id="1",
        x="2",
        y="4",
        vx="5",
        vy="7",
        time_scale=0.4 / 6,
        dataset="eth",
        run="seq_eth",
    )
    return tmp / "eth.mcap"


def _run(
    log: Path, tmp: Path, scenario: str, min_series: int, **features: object
) -> tuple[dict, dict]:
    from hsitool.features import compute_features

    # the ETH destinations lie outside the tracked area: goals mined from the tracks
    compute_features(
        log, tmp / "f", FeatureParams(scenario=scenario, goal_source="auto", **features)
    )  # type: ignore[arg-type]
    graph = run_discover(tmp / "f", tmp / "g", DiscoverParams(test="parcorr", strict=not (True)))
    run_predict(tmp / "f", tmp / "g" / "graph.json", tmp / "p", PredictParams(max_train=300))
    doc = json.loads((tmp / "g" / "graph.json").read_text())
    metrics = json.loads((tmp / "p" / "metrics.json").read_text())
    assert doc["variables"] == graph.variables and graph.params["data"]["n_series"] >= min_series
    for v in graph.variables:
        for kind in ("causal", "non_causal"):
            assert np.isfinite(metrics["variables"][v][kind]["nmae"])
    assert (tmp / "g" / "graph.png").is_file() and (tmp / "p" / "nmae.png").is_file()
    return doc, metrics


@pytest.mark.skipif(not ETH.is_file(), reason="real ETH data absent")
@pytest.mark.parametrize("scenario", ["human-goal", "moving-obstacles"])
def test_eth_discover_and_predict(tmp_path: Path, scenario: str) -> None:
    doc, metrics = _run(_eth_log(tmp_path), tmp_path, scenario, min_series=300)
    assert doc["links"] or doc["autodependency"]
    assert metrics["split"]["n_test"] > 1000


@pytest.mark.skipif(not MAGNI.is_file(), reason="real THÖR-MAGNI data absent")
def test_thor_magni_discover_and_predict(tmp_path: Path) -> None:
    from hsitool.ingest import convert

    convert(
        MAGNI,
        tmp_path / "magni.mcap",
        fmt="csv",
        time="Time",
        id="tracklet_id",  # ag_id names helmets, reused by several people at one time
        x="x",
        y="y",
        z="z",
        kind_col="data_label",
        dataset="thor-magni",
        run="sc5",
        sort=True,
    )
    _, metrics = _run(
        tmp_path / "magni.mcap", tmp_path, "human-goal", min_series=10, median_window=3
    )
    assert metrics["split"]["n_test"] > 500


HOTEL = REAL / "eth_ucy" / "seq_hotel"


@pytest.mark.skipif(not (HOTEL / "obsmat.txt").is_file(), reason="real ETH hotel data absent")
def test_hotel_destinations_low_coverage_agents_left_out(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The dataset's own destinations: few agents reach one (as on an ATC hour). Features warn
    and point to --goal-source auto; discover leaves the goal-less agents out, counted by reason."""
    import logging

    from hsitool.errors import CausalError
    from hsitool.features import compute_features
    from hsitool.ingest import convert

    goals = np.loadtxt(HOTEL / "destinations.txt")
    csv = tmp_path / "destinations.csv"
    csv.write_text(
        "id,x,y,radius\n" + "".join(f"D{i},{x},{y},2.0\n" for i, (x, y) in enumerate(goals))
    )
    log = tmp_path / "hotel.mcap"
    cols = {"time": "0", "id": "1", "x": "2", "y": "4", "vx": "5", "vy": "7"}
    convert(HOTEL / "obsmat.txt", log, fmt="csv", sep="whitespace", time_scale=0.04, **cols)
    with caplog.at_level(logging.WARNING, logger="hsitool"):
        summary = compute_features(log, tmp_path / "f", FeatureParams(goal_source=str(csv)))
    assert summary.low_goal_coverage and summary.agents_with_goal < summary.agents // 10
    assert any("--goal-source auto" in r.getMessage() for r in caplog.records)
    graph = run_discover(tmp_path / "f", tmp_path / "g", DiscoverParams(test="parcorr"))
    data = graph.params["data"]
    assert data["skipped_by_reason"]["no_defined_sample"] > 300
    assert data["n_agents"] + data["n_skipped_agents"] == summary.agents
    with pytest.raises(CausalError, match="--strict"):
        run_discover(tmp_path / "f", tmp_path / "g2", DiscoverParams(test="parcorr", strict=True))
