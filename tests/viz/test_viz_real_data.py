"""A recording of real pedestrian data (ETH, ../shared/data/real; skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from viz_support import path, read_rrd

from hsitool.features.params import FeatureParams
from hsitool.viz import write_recording

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")
ETH = REAL / "eth_ucy" / "seq_eth"


@pytest.mark.slow
@pytest.mark.skipif(not ETH.is_dir(), reason=f"real ETH data absent ({ETH})")
def test_eth_recording(tmp_path: Path) -> None:
    from hsitool.features import compute_features
    from hsitool.ingest import SourceInfo, TrackWriter

    m = np.loadtxt(ETH / "obsmat.txt")
    dest = np.loadtxt(ETH / "destinations.txt")
    # frame, ped, pos_x, pos_z, pos_y, v_x, v_z, v_y; 2.5 Hz annotations (every 6 of 15 fps)
    t = m[:, 0] / 15.0
    order = np.lexsort((np.arange(len(t)), t))
    tracks = pa.table(
        {
            "t": t[order],
            "agent_id": pa.array([f"eth/{int(p)}" for p in m[order, 1]]),
            "kind": ["human"] * len(t),
            "x": m[order, 2],
            "y": m[order, 4],
            "vx": m[order, 5],
            "vy": m[order, 7],
        }
    )
    goals = pa.table(
        {
            "goal_id": [f"D{i}" for i in range(len(dest))],
            "x": dest[:, 0],
            "y": dest[:, 1],
            "radius": np.full(len(dest), 1.5),
        }
    )
    log = tmp_path / "eth.mcap"
    with TrackWriter(
        log, SourceInfo("eth", "obsmat.txt", "test", frame_rate_hz=2.5), goals=goals
    ) as w:
        w.write_batch(tracks)
    compute_features(log, tmp_path / "features", FeatureParams(scenario="moving-obstacles"))
    out = write_recording(log, tmp_path / "eth.rrd", features=tmp_path / "features")
    ents = read_rrd(out)
    ids = set(tracks.column("agent_id").to_pylist())
    agents = [p for p in ents if p.startswith("/world/agents/")]
    assert len(agents) == len(ids)  # every pedestrian is one entity, 'eth/<n>' escaped
    rows = sum(
        sum(1 for p in ents[a].table().column("Points2D:positions").to_pylist() if p)
        for a in agents
    )
    assert rows == tracks.num_rows
    one = "eth/" + str(int(m[0, 1]))
    mine = tracks.filter(pc.equal(tracks.column("agent_id"), one))
    pos = [
        p[0]
        for p in ents[path("world", "agents", one)].table().column("Points2D:positions").to_pylist()
        if p
    ]
    np.testing.assert_allclose(np.array(pos)[:, 0], mine.column("x").to_numpy(), atol=1e-4)
    assert any(p.startswith("/world/vo/") for p in ents)  # pedestrians meet: cones are drawn
    assert any(p.startswith("/series/") and p.endswith("/risk") for p in ents)
