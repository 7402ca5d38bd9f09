"""features warns once when --rate is far above the log's measured sample rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from hsitool.features import compute_features
from hsitool.features.params import FeatureParams
from hsitool.ingest.writer import SourceInfo, TrackWriter


def _log(path: Path) -> Path:
    """Three walkers at 2.5 Hz (0.4 s), straight lines towards one goal."""
    t = np.repeat(np.arange(40) * 0.4, 3)
    agent = np.tile([f"eth/seq/p{i}" for i in range(3)], 40)
    k = np.tile(np.arange(3), 40)
    goals = pa.table({"goal_id": ["G"], "x": [20.0], "y": [0.0], "radius": [1.0]})
    batch = pa.table(
        {"t": t, "agent_id": agent, "kind": ["human"] * len(t), "x": 0.5 * t, "y": 1.0 * k}
    )
    with TrackWriter(path, SourceInfo("eth", "seq.txt", "test"), goals=goals) as w:
        w.count_read(batch.num_rows)
        w.write_batch(batch)
    return path


def test_rate_far_above_the_samples_warns_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    log = _log(tmp_path / "seq.mcap")
    with caplog.at_level("WARNING", logger="hsitool.features.compute"):
        compute_features(log, tmp_path / "f5", FeatureParams(scenario="human-goal", rate=2.5))
        assert not [r for r in caplog.records if "--rate" in r.getMessage()]
        compute_features(log, tmp_path / "f", FeatureParams(scenario="human-goal", rate=100.0))
    [line] = [r.getMessage() for r in caplog.records if "--rate" in r.getMessage()]
    assert "--rate 100 Hz on a log sampled every 0.4 s (2.5 Hz): 40x more steps" in line
