"""A batch log's folder is what ``pipeline`` writes for that log: the same layout and the same
results for the same parameter objects (both run the steps of hsitool/steps.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hsitool.batch import BatchParams, run
from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.features.params import FeatureParams
from hsitool.ingest.params import ThorIngest
from hsitool.manifest import file_sha256
from hsitool.params import to_plain
from hsitool.pipeline import run_pipeline
from hsitool.runfile import read_run_file

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _files(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): file_sha256(p) for p in sorted(folder.rglob("*.parquet"))
    }


def _json(path: Path) -> dict[str, object]:
    doc: dict[str, object] = json.loads(path.read_text())
    return doc


@pytest.mark.slow  # a pipeline run and a batch of the same log: ~25-40 s on 2 loaded cores
def test_batch_log_equals_the_pipeline_run(tmp_path: Path, scheduler: str) -> None:
    src = SAMPLES / "human_goal_thor.tsv"
    ingest = ThorIngest(goals=str(SAMPLES / "human_goal_thor_goals.csv"))
    features = FeatureParams(rate=5.0)
    discover = DiscoverParams(test="parcorr")
    predict = PredictParams(max_train=100)
    pipe = tmp_path / "pipe"
    run_pipeline(
        src,
        pipe,
        ingest=ingest,
        features=features,
        discover=discover,
        predict=predict,
        viz=False,
    )
    out = tmp_path / "batch"
    options = {
        "ingest": to_plain(ingest),
        "features": to_plain(features),
        "discover": to_plain(discover),
        "predict": to_plain(predict),
    }
    stages = ["ingest", "features", "discover", "predict"]
    params = BatchParams(scheduler=scheduler)
    summary = run([src], out, params, fmt="thor", stages=stages, stage_options=options)
    assert summary.ok, [r.error for r in summary.logs]
    log = out / "human_goal_thor"
    names = {"log.mcap", "features", "graph", "predict", "report.md", "manifest.json"}
    assert {p.name for p in log.iterdir()} == {p.name for p in pipe.iterdir()} == names
    assert summary.logs[0].artefacts == [
        "log.mcap",
        "features/",
        "graph/",
        "predict/",
        "report.md",
    ]
    # the same results: features parts, graph, metrics and traces
    assert _files(log / "features") == _files(pipe / "features")
    assert _json(log / "graph" / "graph.json") == _json(pipe / "graph" / "graph.json")
    assert _json(log / "predict" / "metrics.json") == _json(pipe / "predict" / "metrics.json")
    assert file_sha256(log / "predict" / "traces.parquet") == file_sha256(
        pipe / "predict" / "traces.parquet"
    )
    report = (log / "report.md").read_text()
    assert str(log) in report and ".tmp" not in report  # the log's folder, not a temporary
    # its manifest is a run file of the same run (pipeline --config OUT/<log>/manifest.json)
    assert read_run_file(log / "manifest.json") == read_run_file(pipe / "manifest.json")
