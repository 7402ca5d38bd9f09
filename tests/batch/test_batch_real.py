"""A batch over real pedestrian data (ETH/UCY excerpts in ../shared; skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.features import load_features

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "eth_ucy"
SCENES = ("seq_eth", "seq_hotel", "zara01")


@pytest.mark.skipif(not REAL.is_dir(), reason="real data folder absent")
def test_eth_ucy_scenes_ingested_and_featured(tmp_path: Path, scheduler: str) -> None:
    inputs = [REAL / scene / "obsmat.txt" for scene in SCENES]  # three inputs, one file name
    csv = {
        "time": "0",
        "id": "1",
        "x": "2",
        "y": "4",
        "vx": "5",
        "vy": "7",
        "sep": "whitespace",
        "header": False,
        "time_scale": 0.4 / 6,
        "sort": True,
    }  # frames at 15 Hz, every 6th
    out = tmp_path / "out"
    summary = run(
        inputs,
        out,
        BatchParams(scheduler=scheduler),
        fmt="csv",
        stages=["ingest", "features"],
        stage_options={"ingest": csv, "features": {"goal_source": "auto"}},
    )
    assert summary.ok, [r.error for r in summary.logs]
    names = [r.name for r in summary.logs]
    assert len(set(names)) == 3 and all(n.startswith("obsmat-") for n in names)
    for result in summary.logs:
        assert result.rows is not None and result.rows > 1000
        table = load_features(out / result.name / "features", columns=["v"])
        speeds = table.column("v").to_numpy()
        assert 0.3 < float(speeds[speeds == speeds].mean()) < 2.5  # walking speeds, m/s
    pooled = load_features(out / "_pooled", columns=["agent_id"])
    prefixes = {a.split("/")[0] for a in pooled.column("agent_id").to_pylist()}
    assert prefixes == set(names)
