"""``hsitool transfer``: train on one log, test on another, through the command line."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hsitool.causal import run_discover
from hsitool.causal.params import DiscoverParams
from hsitool.causal.transfer import run_transfer
from hsitool.cli import app
from hsitool.errors import OutputError


def test_transfer_writes_the_paired_table(
    make_features: Callable[..., Path], tmp_path: Path
) -> None:
    # TRAIN laid out as a pipeline output (features/, graph/graph.json): the graph is found
    train = make_features("human-goal", seed=0, length=120, name="eth/features")
    test = make_features("human-goal", seed=1, length=120, noise=0.8, name="hotel")
    graph = run_discover(train, tmp_path / "eth" / "graph", DiscoverParams(test="parcorr"))
    assert len(graph.links) < 6  # a sparse graph: the two families differ somewhere
    out = tmp_path / "t"
    args = ["-q", "transfer", str(tmp_path / "eth"), str(test), "-o", str(out)]
    run = CliRunner().invoke(app, [*args, "--max-train", "60", "--ci-resamples", "100"])
    assert run.exit_code == 0, run.output
    assert "to_hotel" in run.output and "report.md" in run.output
    summary = json.loads((out / "transfer.json").read_text())
    assert set(summary) == {"in_domain", "to_hotel"}
    metrics = json.loads((out / "to_hotel" / "metrics.json").read_text())
    assert metrics["split"]["transfer"] is True and metrics["params"]["max_train"] == 60
    assert metrics["split"]["n_agents"] == 2  # every series of the test log is tested
    own = json.loads((out / "in_domain" / "metrics.json").read_text())
    assert own["split"]["transfer"] is False
    report = (out / "report.md").read_text()
    assert "trained on eth, tested on hotel" in report and "in domain: eth" in report
    assert f"Graph: {len(graph.links)} of 6 possible cross links" in report
    for v, row in summary["to_hotel"]["variables"].items():
        m = metrics["variables"][v]
        diff = row["difference_causal_minus_non_causal"]
        assert abs(diff["value"] - (m["causal"]["nmae"] - m["non_causal"]["nmae"])) < 1e-12
        assert diff["low"] <= diff["value"] <= diff["high"]
        if m["same_model"]:
            assert diff["value"] == 0 and row["verdict"].startswith("same model")
        assert f"| {v} | {m['intervals']['causal']['value']:.4f}" in report
    assert json.loads((out / "manifest.json").read_text())["stage"] == "transfer"
    # an existing folder that is not a transfer output is refused before any work
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    with pytest.raises(OutputError, match="transfer"):
        run_transfer(train, [test], foreign, graph=tmp_path / "eth" / "graph" / "graph.json")
    assert (foreign / "keep.txt").read_text() == "mine"
