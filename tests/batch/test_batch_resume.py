"""Resume verifies what it skips: a finished log whose files changed since they were written
(a flipped bit in a features part, an emptied graph.json) is redone, the intact ones skipped."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_support import write_sim_log

from hsitool.batch import BatchSummary, run
from hsitool.batch.params import BatchParams
from hsitool.features import load_features

OPTIONS = {"discover": {"test": "parcorr"}}


def _run(logs: list[Path], out: Path, scheduler: str) -> BatchSummary:
    return run(
        logs,
        out,
        BatchParams(scheduler=scheduler, pool=False),
        fmt="mcap",
        stages=["features", "discover"],
        stage_options=OPTIONS,
    )


@pytest.mark.slow
def test_resume_redoes_tampered_logs_and_skips_intact_ones(tmp_path: Path, scheduler: str) -> None:
    src = tmp_path / "sim"
    src.mkdir()
    logs = [write_sim_log(src / f"walk_{s}.mcap", seed=s, duration=20.0) for s in (0, 1, 2)]
    out = tmp_path / "out"
    first = _run(logs, out, scheduler)
    assert first.ok, [r.error for r in first.logs]
    graph_1 = (out / "walk_1" / "graph" / "graph.json").read_bytes()
    features_0 = load_features(out / "walk_0" / "features")

    part = sorted((out / "walk_0" / "features").rglob("*.parquet"))[0]
    data = bytearray(part.read_bytes())
    data[len(data) // 2] ^= 0x10  # one flipped bit inside a data page
    part.write_bytes(bytes(data))
    (out / "walk_1" / "graph" / "graph.json").write_text("")
    intact = (out / "walk_2" / "manifest.json").stat().st_mtime_ns

    again = _run(logs, out, scheduler)
    by = again.by_name()
    assert [by[f"walk_{s}"].status for s in (0, 1, 2)] == ["ok", "ok", "skipped"]
    assert "features/" in (by["walk_0"].redone or "") and "changed" in (by["walk_0"].redone or "")
    assert "graph/graph.json changed" in (by["walk_1"].redone or "")
    assert by["walk_2"].redone is None
    assert (out / "walk_2" / "manifest.json").stat().st_mtime_ns == intact
    # the redone logs are whole again: the same features and graph as the first run
    assert load_features(out / "walk_0" / "features").equals(features_0)
    assert (out / "walk_1" / "graph" / "graph.json").read_bytes() == graph_1
    doc = json.loads((out / "summary.json").read_text())
    assert {r["name"]: r["redone"] is not None for r in doc["logs"]} == {
        "walk_0": True,
        "walk_1": True,
        "walk_2": False,
    }

    # a folder of an earlier batch (graph in discover/, options as given) is read and redone
    old = out / "walk_2"
    (old / "graph").rename(old / "discover")
    manifest = json.loads((old / "manifest.json").read_text())
    del manifest["params"]["run"]
    manifest["params"]["options"] = OPTIONS
    (old / "manifest.json").write_text(json.dumps(manifest))
    third = _run(logs, out, scheduler)
    assert [r.status for r in third.logs] == ["skipped", "skipped", "ok"]
    assert "discover/ is now graph/" in (third.by_name()["walk_2"].redone or "")
    assert (old / "graph" / "graph.json").is_file() and not (old / "discover").exists()

    fourth = _run(logs, out, scheduler)
    assert [r.status for r in fourth.logs] == ["skipped"] * 3
