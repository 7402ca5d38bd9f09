"""The one-command pipeline: every artefact under OUT_DIR, on simulator logs and the sample logs."""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hsitool.causal.params import DiscoverParams, PredictParams, WindowParams
from hsitool.features.params import FeatureParams
from hsitool.ingest.params import ThorIngest
from hsitool.pipeline import run_pipeline

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_logs"
GRAPH_FILES = ("graph.json", "graph.png", "graph.md", "manifest.json")
PREDICT_FILES = ("metrics.json", "metrics.md", "traces.parquet", "nmae.png", "manifest.json")


def _sim_mcap(scenario: str, path: Path, seed: int = 0) -> Path:
    from hsitool.sim import simulate, write_mcap

    return write_mcap(simulate(scenario, seed=seed, n_agents=2, duration=40.0, rate=10.0), path)


def _check_artefacts(out: Path, variables: list[str]) -> dict[str, object]:
    assert (out / "log.mcap").stat().st_size > 0
    assert (out / "features" / "manifest.json").is_file()
    for name in GRAPH_FILES:
        assert (out / "graph" / name).stat().st_size > 0, name
    for name in PREDICT_FILES:
        assert (out / "predict" / name).stat().st_size > 0, name
    for v in variables:
        assert (out / "predict" / f"trace_{v}.png").read_bytes()[:4] == b"\x89PNG"
    report = (out / "report.md").read_text()
    for link in ("graph/graph.png", "predict/nmae.png", "predict/metrics.json", "log.mcap"):
        assert f"({link})" in report, link
        assert (out / link).exists()
    assert "| Causal |" in report and "| Non-causal |" in report and "```json" in report
    graph = json.loads((out / "graph" / "graph.json").read_text())
    assert graph["variables"] == variables
    metrics: dict[str, object] = json.loads((out / "predict" / "metrics.json").read_text())
    assert set(metrics["variables"]) == set(variables)  # type: ignore[call-overload]
    return metrics


@pytest.mark.parametrize(
    ("scenario", "seed", "variables"),
    [
        ("human-goal", 0, ["theta_g", "d_g", "v"]),
        # seed 2: a person is inside the robot's velocity obstacle on 16 % of the samples. With
        # seed 0 nobody ever is in these 40 s, so risk == exp(v) on every sample and discovery
        # rightly leaves it out as a function of v (causal/checks.py): no risk to predict or draw
        ("moving-obstacles", 2, ["d_g", "v", "risk"]),
    ],
)
def test_pipeline_on_simulator_mcap(
    tmp_path: Path, scenario: str, seed: int, variables: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    log = _sim_mcap(scenario, tmp_path / "sim.mcap", seed)
    out = tmp_path / "out"
    logger = logging.getLogger("hsitool")  # the CLI's set-up may stop it propagating
    logger.addHandler(caplog.handler)
    try:
        with caplog.at_level(logging.INFO, logger="hsitool"):
            result = run_pipeline(
                log,
                out,
                features=FeatureParams(scenario=scenario),  # type: ignore[arg-type]
                discover=DiscoverParams(test="parcorr", seed=1),
                predict=PredictParams(max_train=200, seed=1),
                viz=False,
            )
    finally:
        logger.removeHandler(caplog.handler)
    # the log lines name OUT_DIR's paths, never the hidden staging folder beside it
    lines = [r.getMessage() for r in caplog.records]
    assert f"-> {out / 'graph' / 'graph.json'}" in "\n".join(lines)
    assert not [line for line in lines if f"{tmp_path}/.out" in line]
    metrics = _check_artefacts(out, variables)
    report = (out / "report.md").read_text()
    # the rate the run used (the log's 10 Hz under rate=auto), never null
    assert '"resolved_rate_hz": 10.0' in report
    # every link says how many of the 3 seeded reruns selected it (parcorr: all of them; it
    # finds the moving-obstacles log's linear links, none of human-goal's nonlinear ones)
    if scenario == "moving-obstacles":
        assert result.graph.links and "selected in 3 of 3 seeded reruns" in report
    humans = "2 of 2" if scenario == "human-goal" else "2 of 3"  # the robot has no goal
    assert re.search(rf"goal coverage [\d.]+ % of samples, {humans} agents", report)
    # unusable agents (the goal-less robot) are left out and counted by reason, not fatal
    left_out = "no agent left out" if scenario == "human-goal" else "1 unusable agent left out"
    assert report.count(left_out) == 2, report  # discover and predict lines
    assert result.viz is None and not (out / "recording.rrd").exists()  # --no-viz
    assert result.graph.params["seed"] == 1 and metrics["params"]["seed"] == 1  # type: ignore[index]
    assert set(result.seconds) == {"ingest", "features", "discover", "predict", "viz"}
    # the graph that scores the predictions saw the training rows only (the shared split)
    assert result.graph.params["train_fraction"] == 0.7
    assert result.prediction.split["graph_on_training_rows"]
    assert "discovered on training rows only" in report


@pytest.mark.parametrize(
    ("name", "fmt", "scenario", "variables"),
    [
        ("human_goal_thor.tsv", "thor", "human-goal", ["theta_g", "d_g", "v"]),
        ("moving_obstacles_atc.csv", "atc", "moving-obstacles", ["d_g", "v", "risk"]),
    ],
)
def test_pipeline_cli_on_sample_logs(
    tmp_path: Path, name: str, fmt: str, scenario: str, variables: list[str]
) -> None:
    src = SAMPLES / name
    assert src.is_file(), f"committed sample log {src} is missing"
    goals = SAMPLES / name.replace(src.suffix, "_goals.csv")
    out = tmp_path / "out"
    args = [
        sys.executable,
        "-m",
        "hsitool",
        "-q",
        "pipeline",
        str(src),
        "--format",
        fmt,
        "-o",
        str(out),
        "--scenario",
        scenario,
        "--test",
        "parcorr",
        "--max-train",
        "300",
    ]
    if goals.is_file():
        args += ["--goals", str(goals)]
    proc = subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    assert "mean NMAE causal" in proc.stdout
    _check_artefacts(out, variables)
    _check_recording(out / "recording.rrd", variables)


def _check_recording(rrd: Path, variables: list[str]) -> None:
    """The pipeline's recording holds the world, the series and the graph (Rerun's reader)."""
    assert "(recording.rrd)" in (rrd.parent / "report.md").read_text()
    from rerun.chunk import RrdReader

    paths = {str(chunk.entity_path) for chunk in RrdReader(rrd).store().stream()}
    assert any(p.startswith("/world/agents/") for p in paths), sorted(paths)[:20]
    assert any(p.startswith("/causal/graph") for p in paths)
    for var in variables:
        assert any(p.startswith("/series/") and p.endswith(f"/{var}") for p in paths), var


def test_pipeline_bad_format_is_one_line_error(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hsitool",
            "pipeline",
            str(tmp_path / "x.csv"),
            "--format",
            "excel",
            "-o",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "hsitool: error: Invalid value for '--format' / '-f': 'excel' is not one of 'thor', "
        "'thor-magni', 'atc', 'csv', 'ros', 'mcap'. (see: hsitool pipeline --help)"
    ]


def test_pipeline_on_a_csv_with_its_column_options(tmp_path: Path) -> None:
    """Issue 14, dead end 4: pipeline --format csv takes the converter's --time/--id/--x/--y;
    a missing column is one line naming the flag."""
    import pyarrow.csv as pacsv
    from typer.testing import CliRunner

    from hsitool.cli import app
    from hsitool.sim import simulate, write_goals_csv

    result = simulate("human-goal", seed=0, n_agents=2, duration=40.0, rate=10.0)
    src = tmp_path / "walk.csv"
    pacsv.write_csv(result.tracks.select(["t", "agent_id", "x", "y"]), src)
    goals = write_goals_csv(result, tmp_path / "goals.csv")
    out = tmp_path / "out"
    columns = ["--time", "t", "--id", "agent_id", "--x", "x", "--y", "y"]
    args = ["pipeline", str(src), "-f", "csv", *columns, "--goals", str(goals), "-o", str(out)]
    run = CliRunner().invoke(app, [*args, "--test", "parcorr", "--no-viz"])
    assert run.exit_code == 0, run.output
    assert "mean NMAE causal" in run.output
    graph = json.loads((out / "graph" / "graph.json").read_text())
    assert (
        graph["variables"] == ["theta_g", "d_g", "v"] and graph["params"]["data"]["n_agents"] == 2
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert (
        manifest["run"]["ingest"] | {"format": "csv", "time": "t", "x": "x"}
        == manifest["run"]["ingest"]
    )
    proc = subprocess.run(
        [sys.executable, "-m", "hsitool", "pipeline", str(src), "-f", "csv", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "hsitool: error: --time is required for format csv (missing: time, id, x, y; a column "
        "name or 0-based index)"
    ]


def test_pipeline_window_writes_window_graphs(tmp_path: Path) -> None:
    from hsitool.sim import simulate, write_mcap

    log = write_mcap(
        simulate("moving-obstacles", seed=0, n_agents=2, duration=80.0, rate=5.0),
        tmp_path / "s.mcap",
    )
    out = tmp_path / "out"
    run_pipeline(
        log,
        out,
        features=FeatureParams(scenario="moving-obstacles"),
        discover=DiscoverParams(test="parcorr"),
        predict=PredictParams(max_train=200),
        viz=False,
        window=WindowParams(window=40.0, step=20.0),
    )
    import pyarrow.parquet as pq

    windows = pq.read_table(out / "graph" / "windows.parquet")
    assert windows.column("start").to_pylist() == [0.0, 20.0]  # [40, 80) ends after 79.8 s
    assert pq.read_table(out / "graph" / "graphs.parquet").num_rows > 0
    assert (out / "graph" / "drift.png").stat().st_size > 0
    assert (out / "graph" / "graph.json").is_file()


def test_raw_log_with_goal_source_auto(tmp_path: Path) -> None:
    """`--goal-source auto` works with a raw format too (the hint of low goal coverage points
    to it): ingest stores no goals, features mine them."""
    out = tmp_path / "out"
    run_pipeline(
        SAMPLES / "human_goal_thor.tsv",
        out,
        ingest=ThorIngest(),
        features=FeatureParams(goal_source="auto", rate=5.0),
        discover=DiscoverParams(test="parcorr"),
        predict=PredictParams(max_train=100),
        viz=False,
    )
    manifest = json.loads((out / "features" / "manifest.json").read_text())
    assert manifest["goal_source"] == "auto" and manifest["goals"]
    assert "(auto)" in (out / "report.md").read_text()
