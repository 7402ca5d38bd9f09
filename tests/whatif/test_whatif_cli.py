"""``hsitool whatif`` end to end on a small simulated log, and its one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.features.params import FeatureParams
from hsitool.sim import simulate, write_mcap


def small_scene(folder: Path) -> tuple[Path, Path, Path]:
    """A 3-walker, 40 s moving-obstacles log, its features and the true graph."""
    from hsitool.features import compute_features

    sim = simulate("moving-obstacles", seed=2, n_agents=3, duration=40, rate=5)
    log = write_mcap(sim, folder / "log.mcap")
    feats = folder / "features"
    compute_features(
        log, feats, FeatureParams(scenario="moving-obstacles", rate=5, median_window=1)
    )
    graph = CausalGraph(
        variables=["d_g", "v", "risk"],
        tau_min=1,
        tau_max=1,
        test="truth",
        alpha=0.05,
        links=[Link(a, b, 1, 0.1, 0.0) for a, b in sim.truth["links"]],
        autodependency={v: AutoLink(1, 0.5, 0.0) for v in ("d_g", "v", "risk")},
    )
    graph.write(folder / "graph.json")
    return Path(log), feats, folder / "graph.json"


def hsitool(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsitool", "-q", *args], capture_output=True, text=True, check=False
    )


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    return small_scene(tmp_path_factory.mktemp("whatif"))


@pytest.mark.slow
def test_cli_writes_every_output(scene: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, feats, graph = scene
    out = tmp_path / "out"
    run = hsitool(
        "whatif",
        str(feats),
        "--graph",
        str(graph),
        "--do",
        "robot.distance+=1.0",
        "--horizon",
        "4",
        "--max-train",
        "300",
        "--ci-resamples",
        "100",
        "-o",
        str(out),
    )
    assert run.returncode == 0, run.stderr
    assert "mean effect over all steps" in run.stdout
    names = {p.name for p in out.iterdir()}
    assert names == {
        "effects.parquet",
        "paths.parquet",
        "summary.md",
        "summary.json",
        "effects.png",
        "manifest.json",
    }
    table = pq.read_table(out / "effects.parquet")
    assert table.column_names[:6] == [
        "agent",
        "time",
        "variable",
        "factual",
        "intervened",
        "difference",
    ]
    assert set(table.column("variable").to_pylist()) == {"d_g", "v", "risk"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stage"] == "whatif"
    assert manifest["params"]["do"] == ["robot.distance+=1.0"]
    summary = json.loads((out / "summary.json").read_text())
    risk = [e for e in summary["effects"] if e["variable"] == "risk" and e["lead_steps"] == 0]
    assert risk[0]["difference"]["value"] <= 0.0  # a robot kept farther away: no more risk
    assert "| risk | all steps |" in (out / "summary.md").read_text()
    again = hsitool(
        "whatif",
        str(feats),
        "--graph",
        str(graph),
        "--do",
        "v=1",
        "--max-train",
        "300",
        "--ci-resamples",
        "10",
        "-o",
        str(feats),
    )
    assert again.returncode == 2 and "input" in again.stderr  # never over an input


@pytest.mark.parametrize(
    ("spec", "words"),
    [("v*=fast", "--do 'v*=fast': 'fast' is not a number"), ("theta_g=1", "not a variable")],
)
def test_bad_spec_is_one_line_exit_2(tmp_path: Path, spec: str, words: str) -> None:
    graph = tmp_path / "graph.json"
    CausalGraph(["d_g", "v", "risk"], 1, 1, "truth", 0.05).write(graph)
    feats = tmp_path / "features"
    feats.mkdir()
    run = hsitool("whatif", str(feats), "-g", str(graph), "--do", spec, "-o", str(tmp_path / "o"))
    assert run.returncode == 2
    assert words in run.stderr
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr


def test_recomputed_risk_equals_the_features(scene: tuple[Path, Path, Path]) -> None:
    """The robot interventions' VO recomputation, with nothing changed, is the features'
    risk; a robot moved 50 m away leaves the walkers only the other walkers as obstacles."""
    import numpy as np

    from hsitool.whatif.data import load_rollout_data
    from hsitool.whatif.robot import RobotChange, Scene

    _, feats, _ = scene
    sc = Scene.from_features(feats)
    rd = load_rollout_data(
        feats,
        ["d_g", "v", "risk"],
        agents=None,
        only_kept=True,
        start=None,
        end=None,
        min_length=3,
    )
    assert rd.track is not None
    codes = sc.codes([rd.agent_ids[a] for a in rd.agent[rd.series_of_rows()]])
    args = (rd.t, codes, rd.track[:, :2], rd.track[:, 2:4], rd.values[:, 1], rd.t)
    same = sc.risk(*args, RobotChange())
    np.testing.assert_allclose(same, rd.values[:, 2], rtol=1e-12)
    far = sc.risk(*args, RobotChange(distance=50.0))
    lower = far < same - 1e-9
    assert lower.any()  # the steps on a collision course with the robot
    assert np.mean(lower) > 10 * np.mean(far > same + 1e-9)  # rarely a walker is then closer
    assert sc.robot.sum() == 1
