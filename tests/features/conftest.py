"""Helpers for the features tests: build common-schema MCAP logs with TrackWriter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from hsitool.ingest import SourceInfo, TrackWriter


def make_tracks(agents: dict[str, dict[str, Any]]) -> pa.Table:
    """agents: id -> {"t": array, "x": array, "y": array, optional "kind", "vx", "vy"}."""
    parts = []
    for agent_id, tr in agents.items():
        n = len(tr["t"])
        parts.append(
            pa.table(
                {
                    "t": np.asarray(tr["t"], float),
                    "agent_id": [agent_id] * n,
                    "kind": [tr.get("kind", "human")] * n,
                    "x": np.asarray(tr["x"], float),
                    "y": np.asarray(tr["y"], float),
                    "z": np.zeros(n),
                    "vx": np.asarray(tr.get("vx", np.full(n, np.nan)), float),
                    "vy": np.asarray(tr.get("vy", np.full(n, np.nan)), float),
                    "heading": np.full(n, np.nan),
                }
            )
        )
    table = pa.concat_tables(parts)
    order = np.lexsort((np.arange(table.num_rows), table.column("t").to_numpy()))
    return table.take(pa.array(order))


def write_log(
    path: Path,
    agents: dict[str, dict[str, Any]],
    *,
    goals: list[tuple[str, float, float, float]] | None = None,
    rate: float | None = 10.0,
    dataset: str = "test",
) -> Path:
    table = make_tracks(agents)
    goal_table = None
    if goals:
        goal_table = pa.table(
            {
                "goal_id": [g[0] for g in goals],
                "x": [float(g[1]) for g in goals],
                "y": [float(g[2]) for g in goals],
                "radius": [float(g[3]) for g in goals],
            }
        )
    src = SourceInfo(dataset=dataset, source_file="synthetic", converter="test", frame_rate_hz=rate)
    with TrackWriter(path, src, goals=goal_table) as w:
        w.write_batch(table)
    return path


@pytest.fixture
def log_factory(tmp_path: Path):  # type: ignore[no-untyped-def]
    counter = iter(range(1000))

    def make(agents: dict[str, dict[str, Any]], **kw: Any) -> Path:
        return write_log(tmp_path / f"log{next(counter)}.mcap", agents, **kw)

    return make
