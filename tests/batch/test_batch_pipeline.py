"""The real stages in a batch: simulator logs through features (and the whole pipeline), and
cross-log discovery over the pooled features."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_support import write_sim_log

from hsitool.batch import run
from hsitool.features import load_features

pytest.importorskip("hsitool.features").compute_features  # noqa: B018 - the stages must exist
pytest.importorskip("hsitool.causal").run_discover  # noqa: B018


@pytest.fixture
def sim_logs(tmp_path: Path) -> list[Path]:
    src = tmp_path / "sim"
    src.mkdir()
    return [write_sim_log(src / f"walk_{seed}.mcap", seed=seed) for seed in (0, 1)]


def test_whole_pipeline_per_log_then_pooled_discovery(
    sim_logs: list[Path], tmp_path: Path, scheduler: str
) -> None:
    pytest.importorskip("hsitool.viz").write_recording  # noqa: B018
    from hsitool.causal import run_discover

    out = tmp_path / "out"
    options = {"discover": {"test": "parcorr"}, "predict": {"max_train": 200}}
    summary = run(sim_logs, out, fmt="mcap", scheduler=scheduler, stage_options=options)
    assert summary.ok, [r.error for r in summary.logs]
    for result in summary.logs:
        folder = out / result.name
        assert result.artefacts == ["features/", "discover/", "predict/", "recording.rrd"]
        assert json.loads((folder / "discover" / "graph.json").read_text())["test"] == "parcorr"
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
    run_discover(out / "_pooled", tmp_path / "graph", test="parcorr")
    doc = json.loads((tmp_path / "graph" / "graph.json").read_text())
    assert doc["variables"] == ["theta_g", "d_g", "v"]  # the scenario of the pooled manifest
    assert "6 series" in (tmp_path / "graph" / "graph.md").read_text()

    stamp = (out / "_pooled" / "manifest.json").stat().st_mtime_ns
    again = run(sim_logs, out, fmt="mcap", scheduler=scheduler, stage_options=options)
    assert [r.status for r in again.logs] == ["skipped", "skipped"]
    assert (out / "_pooled" / "manifest.json").stat().st_mtime_ns == stamp  # pool reused
