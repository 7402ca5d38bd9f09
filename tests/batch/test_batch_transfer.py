"""Leave-one-log-out prediction: each log tested with models trained on the other logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hsitool.batch.pool import POOLED_GRAPH_DIR
from hsitool.batch.transfer import leave_one_log_out
from hsitool.causal import AutoLink, CausalGraph, Link
from hsitool.causal.params import PredictParams
from hsitool.errors import BatchError

NAMES = ["theta_g", "d_g", "v"]


def _log(out: Path, name: str, seed: int, agents: int = 3, length: int = 60) -> None:
    rng = np.random.default_rng(seed)
    folder = out / name / "features" / "features" / "dataset=sim"
    folder.mkdir(parents=True)
    rows = []
    for a in range(agents):
        x = np.cumsum(np.full(length, 0.4)) + rng.normal(0, 0.02, length)
        y = np.cumsum(rng.normal(0, 0.05, length)) + a
        dx, dy = 40.0 - x, 5.0 - y
        rows.append(
            pa.table(
                {
                    "t": np.arange(length) * 0.4,
                    "agent_id": [f"p{a}"] * length,
                    "segment": pa.array(np.zeros(length, np.int32)),
                    "goal_id": ["G"] * length,
                    "x": x,
                    "y": y,
                    "goal_x": np.full(length, 40.0),
                    "goal_y": np.full(length, 5.0),
                    "theta_g": np.mod(np.arctan2(dy, dx), 2 * np.pi),
                    "d_g": np.hypot(dx, dy),
                    "v": 1.0 + rng.normal(0, 0.05, length),
                    "kept": np.ones(length, bool),
                }
            )
        )
    pq.write_table(pa.concat_tables(rows), folder / "part-00000.parquet")
    (out / name / "features" / "manifest.json").write_text(
        json.dumps({"stage": "features", "params": {"scenario": "human-goal"}})
    )


def _graph(out: Path) -> None:
    graph = CausalGraph(
        variables=NAMES,
        tau_min=1,
        tau_max=1,
        test="parcorr",
        alpha=0.05,
        links=[Link("theta_g", "d_g", 1, 0.3, 0.001), Link("v", "d_g", 1, 0.3, 0.001)],
        autodependency={v: AutoLink(1, 0.8, 0.0) for v in NAMES},
        params={"only_kept": True},
    )
    (out / POOLED_GRAPH_DIR).mkdir()
    graph.write(out / POOLED_GRAPH_DIR / "graph.json")


def test_every_log_is_tested_on_models_of_the_others(tmp_path: Path) -> None:
    for k, name in enumerate(("a", "b", "c")):
        _log(tmp_path, name, seed=k)
    _graph(tmp_path)
    dest = leave_one_log_out(tmp_path, PredictParams(max_train=100, ci_resamples=50))
    summary = json.loads((dest / "summary.json").read_text())
    assert set(summary) == {"a", "b", "c"}
    assert summary["b"]["trained_on"] == ["a", "c"]
    for name in ("a", "b", "c"):
        metrics = json.loads((dest / name / "metrics.json").read_text())
        # the 6 series of the two other logs, cut into contiguous pieces by the time blocks
        # of the fit / validation split (hsitool/causal/split.py)
        assert metrics["split"]["transfer"] and metrics["split"]["n_train_series"] >= 6
        assert metrics["split"]["n_test"] == 3 * (60 - 2)
        assert summary[name]["mean_nmae"]["constant_velocity"] is not None
    assert "| b |" in (dest / "summary.md").read_text()


def test_needs_the_pooled_graph_and_two_logs(tmp_path: Path) -> None:
    _log(tmp_path, "a", seed=0)
    with pytest.raises(BatchError, match="at least 2 logs"):
        leave_one_log_out(tmp_path)
    _log(tmp_path, "b", seed=1)
    with pytest.raises(BatchError, match="pooled graph"):
        leave_one_log_out(tmp_path)
