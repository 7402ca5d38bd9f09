"""Pooling the features of many logs keeps every log's agents as separate datasets."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hsitool.batch import pool_features
from hsitool.errors import BatchError
from hsitool.features import load_features


def _features(out: Path, log: str, agents: list[str], scenario: str = "human-goal") -> None:
    root = out / log / "features"
    for k, agent in enumerate(agents):
        folder = root / "features" / "dataset=thor" / f"agent={agent}"
        folder.mkdir(parents=True)
        n = 5 + k
        table = pa.table(
            {
                "t": [0.1 * i for i in range(n)],
                "agent_id": [agent] * n,
                "segment": pa.array([0] * n, pa.int32()),
                "theta_g": [float(i) for i in range(n)],
                "kept": [True] * n,
            }
        )
        pq.write_table(table, folder / "part-0.parquet")
    (root / "manifest.json").write_text(
        json.dumps({"stage": "features", "params": {"scenario": scenario, "rate": 10.0}})
    )


def test_same_agent_ids_of_two_logs_stay_apart(tmp_path: Path) -> None:
    _features(tmp_path, "run_1", ["Helmet_2", "Helmet_3"])
    _features(tmp_path, "run_2", ["Helmet_2"])
    pooled = pool_features(tmp_path)
    assert pooled == tmp_path / "_pooled"
    table = load_features(pooled)
    counts = dict(
        zip(
            *[
                table.group_by("agent_id").aggregate([("t", "count")])[c].to_pylist()
                for c in ("agent_id", "t_count")
            ],
            strict=True,
        )
    )
    assert counts == {"run_1/Helmet_2": 5, "run_1/Helmet_3": 6, "run_2/Helmet_2": 5}
    manifest = json.loads((pooled / "manifest.json").read_text())
    assert manifest["params"]["scenario"] == "human-goal"
    assert manifest["logs"]["run_1"] == {"agents": 2, "rows": 11}


def test_pool_is_reused_until_a_log_changes(tmp_path: Path) -> None:
    _features(tmp_path, "a", ["x"])
    _features(tmp_path, "b", ["x"])
    stamp = (pool_features(tmp_path) / "manifest.json").stat().st_mtime_ns
    assert (pool_features(tmp_path) / "manifest.json").stat().st_mtime_ns == stamp
    assert set(load_features(pool_features(tmp_path, ["a"]))["agent_id"].to_pylist()) == {"a/x"}


def test_pool_rejects_mixed_scenarios_and_missing_logs(tmp_path: Path) -> None:
    _features(tmp_path, "a", ["x"])
    _features(tmp_path, "b", ["x"], scenario="moving-obstacles")
    with pytest.raises(BatchError, match="different scenarios"):
        pool_features(tmp_path)
    with pytest.raises(BatchError, match="no features for log"):
        pool_features(tmp_path, ["zzz"])
    assert not (tmp_path / "_pooled").exists()
