"""One log through every entry point with default options gives the same graph and metrics.

The stage commands (ingest, features, discover, predict), ``pipeline``, ``batch`` (on the real
LocalCluster of conftest.py) and ``pipeline --config`` (the manifest and a --print-config run
file) build the same parameter objects, so their graph.json links and metrics.json means agree.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hsitool.cli import app


def _cli(*args: str | Path) -> str:
    result = CliRunner().invoke(app, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def _outcome(graph_dir: Path, predict_dir: Path) -> tuple[list[tuple[str, str, int]], dict]:  # type: ignore[type-arg]
    graph = json.loads((graph_dir / "graph.json").read_text())
    links = sorted((x["source"], x["target"], x["lag"]) for x in graph["links"])
    mean = json.loads((predict_dir / "metrics.json").read_text())["mean"]
    return links, mean


@pytest.fixture(scope="module")
def raw_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A THÖR TSV of the simulator at 20 Hz (resampled to 10 Hz by the default rate) + goals."""
    from hsitool.sim import goals_csv_path, simulate, write_goals_csv, write_thor_tsv

    folder = tmp_path_factory.mktemp("raw")
    result = simulate("human-goal", seed=3, n_agents=2, duration=40.0, rate=20.0)
    src = write_thor_tsv(result, folder / "walk.tsv")
    return Path(src), Path(write_goals_csv(result, goals_csv_path(folder / "walk.tsv")))


@pytest.mark.slow  # five runs of one log: ~1 min idle, several under load
def test_stage_commands_pipeline_batch_and_config_agree(
    raw_log: tuple[Path, Path], tmp_path: Path, scheduler: str
) -> None:
    src, goals = raw_log
    stages = tmp_path / "stages"
    _cli("ingest", "thor", src, "-o", stages / "log.mcap", "--goals", goals)
    _cli("features", stages / "log.mcap", "-o", stages / "features")
    # pipeline discovers on predict's training blocks (hsitool/causal/split.py): the same here
    _cli("discover", stages / "features", "-o", stages / "graph", "--train-fraction", 0.7)
    _cli(
        "predict",
        stages / "features",
        "--graph",
        stages / "graph" / "graph.json",
        "-o",
        stages / "predict",
    )
    expected = _outcome(stages / "graph", stages / "predict")
    assert expected[0], "the simulator's links are found"

    pipe = tmp_path / "pipeline"
    _cli("pipeline", src, "--format", "thor", "--goals", goals, "-o", pipe, "--no-viz")
    assert _outcome(pipe / "graph", pipe / "predict") == expected

    again = tmp_path / "from_manifest"
    _cli("pipeline", src, "--config", pipe / "manifest.json", "-o", again)
    assert _outcome(again / "graph", again / "predict") == expected
    assert not (again / "recording.rrd").exists()  # --no-viz is part of the run

    run_file = tmp_path / "run.toml"
    run_file.write_text(
        _cli("pipeline", src, "--format", "thor", "--goals", goals, "-o", pipe, "--print-config")
    )
    from_toml = tmp_path / "from_toml"
    _cli("pipeline", src, "--config", run_file, "-o", from_toml, "--no-viz")
    assert _outcome(from_toml / "graph", from_toml / "predict") == expected

    batch = tmp_path / "batch"
    _cli(
        "batch",
        src,
        "--format",
        "thor",
        "--goals",
        goals,
        "-o",
        batch,
        "--stages",
        "ingest,features,discover,predict",
        "--scheduler",
        scheduler,
    )
    assert _outcome(batch / "walk" / "graph", batch / "walk" / "predict") == expected
