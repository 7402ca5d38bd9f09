"""The real stages in a batch: simulator logs through features (and the whole pipeline), and
cross-log discovery over the pooled features."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_support import write_sim_log

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.features import load_features


@pytest.fixture
def sim_logs(tmp_path: Path) -> list[Path]:
    src = tmp_path / "sim"
    src.mkdir()
    return [write_sim_log(src / f"walk_{seed}.mcap", seed=seed, duration=40.0) for seed in (0, 1)]


def test_whole_pipeline_per_log_then_pooled_discovery(
    sim_logs: list[Path], tmp_path: Path, scheduler: str
) -> None:
    out = tmp_path / "out"
    options = {"discover": {"test": "parcorr"}, "predict": {"max_train": 100}}
    summary = run(
        sim_logs,
        out,
        BatchParams(scheduler=scheduler, discover_pooled=True),
        fmt="mcap",
        stage_options=options,
    )
    assert summary.ok, [r.error for r in summary.logs]
    for result in summary.logs:
        folder = out / result.name
        assert result.artefacts == [
            "log.mcap",
            "features/",
            "graph/",
            "predict/",
            "recording.rrd",
            "report.md",
        ]
        assert json.loads((folder / "graph" / "graph.json").read_text())["test"] == "parcorr"
        metrics = json.loads((folder / "predict" / "metrics.json").read_text())
        assert set(metrics["variables"]) == {"theta_g", "d_g", "v"}
        assert (folder / "recording.rrd").stat().st_size > 0
        assert "nmae_causal" in result.stages["predict"]

    assert summary.pooled == str(out / "_pooled")
    per_log = [load_features(out / f"walk_{s}" / "features") for s in (0, 1)]
    assert set(per_log[0]["agent_id"].to_pylist()) == set(per_log[1]["agent_id"].to_pylist())
    pooled = load_features(out / "_pooled")
    assert pooled.num_rows == sum(t.num_rows for t in per_log)
    ids = set(pooled["agent_id"].to_pylist())
    assert len(ids) == 6 and all(i.split("/")[0] in ("walk_0", "walk_1") for i in ids)
    graph_dir = out / "_pooled_discover"
    assert summary.pooled_graph == str(graph_dir)
    doc = json.loads((graph_dir / "graph.json").read_text())
    assert doc["variables"] == ["theta_g", "d_g", "v"]  # the scenario of the pooled manifest
    assert doc["test"] == "parcorr"
    assert "6 series" in (graph_dir / "graph.md").read_text()
    assert "_pooled_discover/graph.md" in (out / "summary.md").read_text()

    stamps = [(out / d / "manifest.json").stat().st_mtime_ns for d in ("_pooled", graph_dir)]
    again = run(
        sim_logs,
        out,
        BatchParams(scheduler=scheduler, discover_pooled=True),
        fmt="mcap",
        stage_options=options,
    )
    assert [r.status for r in again.logs] == ["skipped", "skipped"]
    # pooled features and pooled graph reused
    assert [
        (out / d / "manifest.json").stat().st_mtime_ns for d in ("_pooled", graph_dir)
    ] == stamps
