"""The prediction model: increment GP vs persistence, goal-switch cuts, blocks, transfer."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from causal_synth import lag1_graph, simulate_scm

from hsitool.causal import CausalGraph, predict
from hsitool.causal.params import PredictParams

evaluation_mod = sys.modules["hsitool.causal.evaluation"]  # where the block loop lives


def _graph(names: list[str], links: list[tuple[str, str]] | None = None) -> CausalGraph:
    return lag1_graph(names, links or [])  # type: ignore[return-value]


def _walk(n_agents: int = 6, length: int = 150, seed: int = 0) -> pa.Table:
    rng = np.random.default_rng(seed)
    y = 50.0 + np.cumsum(rng.normal(size=(n_agents, length)), axis=1)
    return pa.table(
        {
            "t": pa.array(np.tile(np.arange(length) * 0.1, n_agents)),
            "agent_id": pa.array(np.repeat([f"a{i}" for i in range(n_agents)], length)),
            "segment": pa.array(np.zeros(n_agents * length, np.int32)),
            "d_g": pa.array(y.ravel()),
        }
    )


def test_gp_on_a_random_walk_is_no_worse_than_persistence() -> None:
    result = predict(_walk(), _graph(["d_g"]), PredictParams(max_train=300, ci_resamples=100))
    r = result.variables["d_g"]
    assert r.models["causal"]["target"] in ("increment", "persistence")
    assert r.causal["nmae"] <= r.metrics["persistence"]["nmae"] * 1.01
    # the GP's own 95 % intervals hold about 95 % of the outcomes of a Gaussian walk
    if r.coverage["causal"] is not None:
        assert 0.85 <= r.coverage["causal"] <= 1.0


def test_series_are_cut_where_the_goal_changes() -> None:
    table = _walk(n_agents=2, length=80)
    goal = np.where(np.arange(160) % 80 < 40, "A", "B")
    table = table.append_column("goal_id", pa.array(goal))
    result = predict(table, _graph(["d_g"]), PredictParams(max_train=100, ci_resamples=0))
    assert result.split["goal_switches"] == 2
    # no traced window crosses a switch: every test origin and the two rows before it have the
    # origin's goal (the rows are cut at switches and at the split's block roles)
    t = result.traces.column("t").to_numpy()
    assert result.split["n_series"] >= 4 and not np.isin(np.round(t / 0.1), [40, 41]).any()


def test_results_do_not_depend_on_the_block_size(monkeypatch: pytest.MonkeyPatch) -> None:
    table = simulate_scm("human-goal", seed=3, length=100)
    graph = _graph(["theta_g", "d_g", "v"], [("d_g", "v"), ("theta_g", "d_g")])
    big = predict(table, graph, PredictParams(max_train=120, horizon=2, ci_resamples=50))
    monkeypatch.setattr(evaluation_mod, "BLOCK", 7)
    small = predict(table, graph, PredictParams(max_train=120, horizon=2, ci_resamples=50))
    # the same numbers up to the order of floating-point summation
    assert _rounded(big.to_dict()) == _rounded(small.to_dict())
    for col in ("actual", "causal", "non_causal", "persistence"):
        np.testing.assert_allclose(
            big.traces.column(col).to_numpy(), small.traces.column(col).to_numpy(), rtol=1e-9
        )


def _rounded(doc: object) -> object:
    if isinstance(doc, float):
        return float(f"{doc:.9g}")
    if isinstance(doc, dict):
        return {k: _rounded(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_rounded(v) for v in doc]
    return doc


def test_transfer_trains_on_one_log_and_tests_another(
    make_features: Callable[..., Path], tmp_path: Path
) -> None:
    train = make_features("human-goal", seed=1, length=120, name="train")
    test = make_features("human-goal", seed=2, length=80, n_agents=3, name="test")
    graph = _graph(["theta_g", "d_g", "v"], [("d_g", "v"), ("v", "d_g")])
    graph.write(tmp_path / "graph.json")
    out = tmp_path / "transfer"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hsitool",
            "predict",
            str(test),
            "--train",
            str(train),
            "--graph",
            str(tmp_path / "graph.json"),
            "-o",
            str(out),
            "--max-train",
            "150",
            "--ci-resamples",
            "100",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "metrics.json").read_text())
    split = doc["split"]
    # every test series is tested from its first full window: 80 - 2 targets each; the
    # training log trains whole, its validation blocks cut off (2 rows lost at each cut)
    assert split["transfer"] and split["n_test"] == 3 * 78
    assert 0.85 * 2 * 118 < split["n_train"] < 2 * 118
    assert doc["params"]["train"] == str(train)
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["inputs"]) == 3
    assert "persistence" in proc.stdout
