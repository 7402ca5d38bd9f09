"""Every script in examples/ (and the notebook, and the README's Python snippet) runs from a
temporary folder outside the repository, copied there alone, and produces what it says."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="module")
def samples(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sample logs written by ``hsitool samples DIR`` (the CLI, in a folder of its own)."""
    folder = tmp_path_factory.mktemp("samples") / "s"
    proc = subprocess.run(
        [sys.executable, "-m", "hsitool", "-q", "samples", str(folder)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=folder.parent,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("human_goal_thor.tsv", "moving_obstacles_atc.mcap"):
        assert (folder / name).read_bytes() == (ROOT / "sample_logs" / name).read_bytes()
    return folder


def _run(script: str, out: Path, *args: str) -> str:
    """Run ``script`` copied alone into a folder outside the repository, from that folder."""
    where = out.parent / f"{out.name}-cwd"
    where.mkdir()
    shutil.copy(EXAMPLES / script, where / script)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, script, str(out), *args],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=where,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def run_notebook(path: Path, cwd: Path) -> dict[str, object]:
    """Execute a notebook's code cells in order in one namespace, from ``cwd`` (nbclient and a
    Jupyter kernel would add 29 packages to the test set: pyzmq, ipykernel, debugpy, ...)."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["nbformat"] == 4
    namespace: dict[str, object] = {"__name__": "__main__"}
    old = Path.cwd()
    os.chdir(cwd)
    try:
        for i, cell in enumerate(doc["cells"]):
            if cell["cell_type"] == "code":
                exec(compile("".join(cell["source"]), f"{path.name} cell {i}", "exec"), namespace)
    finally:
        os.chdir(old)
    return namespace


def test_every_example_is_tested() -> None:
    scripts = {p.name for p in EXAMPLES.glob("*.py")} | {p.name for p in EXAMPLES.glob("*.ipynb")}
    tested = {
        "convert_and_inspect.py",
        "features_dataframes.py",
        "discovery_link_assumptions.py",
        "batch_cluster.py",
        "quickstart.ipynb",
    }
    assert scripts == tested
    readme = (EXAMPLES / "README.md").read_text()
    assert all(f"`{name}`" in readme for name in scripts)


def test_convert_and_inspect(tmp_path: Path) -> None:
    """No --samples and no ./sample_logs: the example writes the samples into OUT/sample_logs."""
    out = _run("convert_and_inspect.py", tmp_path)
    assert (tmp_path / "sample_logs" / "human_goal_thor.tsv").is_file()
    assert (tmp_path / "human_goal.mcap").is_file()
    assert "4 goals" not in out and "goal G1:" in out
    assert "rows read back" in out


def test_features_dataframes(tmp_path: Path, samples: Path) -> None:
    out = _run("features_dataframes.py", tmp_path, "--samples", str(samples))
    assert (tmp_path / "features" / "manifest.json").is_file()
    lines = {line.split(":")[0] for line in out.splitlines()}
    assert {"pandas", "polars", "duckdb"} <= lines


def test_discovery_link_assumptions(tmp_path: Path, samples: Path) -> None:
    out = _run("discovery_link_assumptions.py", tmp_path, "--samples", str(samples))
    graph = json.loads((tmp_path / "graph_assumed" / "graph.json").read_text())
    pairs = {(lk["source"], lk["target"]) for lk in graph["links"]}
    assert ("v", "d_g") in pairs and ("theta_g", "v") not in pairs
    assert "with theta_g->v forbidden" in out


def test_batch_cluster(tmp_path: Path) -> None:
    out = _run("batch_cluster.py", tmp_path)
    first = [line for line in out.splitlines() if line.startswith("walkers_")]
    assert [line.split(": ")[1].split(" ")[0] for line in first] == ["ok"] * 3
    # summary.json is the second (resumed) run's
    summary = json.loads((tmp_path / "batch" / "summary.json").read_text())
    assert [log["status"] for log in summary["logs"]] == ["skipped"] * 3
    assert "second run: skipped, skipped, skipped" in out
    for seed in range(3):
        assert (tmp_path / "batch" / f"walkers_{seed}" / "graph" / "graph.json").is_file()


def test_missing_samples_folder_is_one_line(tmp_path: Path) -> None:
    script = "features_dataframes.py"
    shutil.copy(EXAMPLES / script, tmp_path / script)
    proc = subprocess.run(
        [sys.executable, script, str(tmp_path / "o"), "--samples", str(tmp_path / "none")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode != 0 and "hsitool samples" in proc.stderr


@pytest.mark.slow
def test_quickstart_notebook(tmp_path: Path, samples: Path) -> None:
    shutil.copytree(samples, tmp_path / "sample_logs")  # as in a checkout: ./sample_logs
    ns = run_notebook(EXAMPLES / "quickstart.ipynb", tmp_path)
    assert (tmp_path / "graph" / "graph.json").is_file()
    assert str(ns["samples"]) == "sample_logs"
    assert len(ns["frame"]) > 100  # type: ignore[arg-type]


@pytest.mark.slow
def test_readme_python_snippet_runs_anywhere(tmp_path: Path) -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = text.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    script = tmp_path / "snippet.py"
    script.write_text(code, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=900, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "samples" / "human_goal_thor.tsv").is_file()
    assert (tmp_path / "run1.rrd").stat().st_size > 0
