"""Real pedestrian data (../shared/data/real, skipped when absent): end to end, plausible values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")
ETH = REAL / "eth_ucy" / "seq_eth"
MAGNI = REAL / "thor_magni" / "challenge_Scenario_5_tracklets_2.5Hz.csv"


def _write(path: Path, t, agent, x, y, vx, vy, rate, goals=None) -> Path:  # type: ignore[no-untyped-def]
    import pyarrow as pa

    from hsitool.ingest import SourceInfo, TrackWriter

    order = np.lexsort((np.arange(len(t)), t))
    n = len(t)
    table = pa.table(
        {
            "t": np.asarray(t, float)[order],
            "agent_id": pa.array(np.asarray(agent, str)[order]),
            "kind": ["human"] * n,
            "x": np.asarray(x, float)[order],
            "y": np.asarray(y, float)[order],
            "vx": np.asarray(vx, float)[order],
            "vy": np.asarray(vy, float)[order],
        }
    )
    with TrackWriter(
        path, SourceInfo("real", "real", "test", frame_rate_hz=rate), goals=goals
    ) as w:
        w.write_batch(table)
    return path


def _plausible(df, scenario: str) -> None:  # type: ignore[no-untyped-def]
    for col in ("x", "y", "v", "theta_g", "d_g"):
        assert np.isfinite(df[col].dropna()).all()
    v = df.v.to_numpy()
    assert np.all(v >= 0) and np.quantile(v, 0.95) < 3.0 and np.median(v) < 2.0
    assert v.max() < 10.0
    assert df.theta_g.dropna().between(0, 2 * np.pi).all()
    if scenario == "moving-obstacles":
        assert np.isfinite(df.risk).all() and (df.risk >= np.exp(df.v) - 1e-9).all()
        assert df.inside_vo.any()


@pytest.mark.skipif(not ETH.is_dir(), reason="real ETH data absent")
def test_eth_obsmat_end_to_end(tmp_path: Path) -> None:
    import pyarrow as pa

    m = np.loadtxt(ETH / "obsmat.txt")
    dest = np.loadtxt(ETH / "destinations.txt")
    goals = pa.table(
        {
            "goal_id": [f"D{i}" for i in range(len(dest))],
            "x": dest[:, 0],
            "y": dest[:, 1],
            "radius": np.full(len(dest), 1.5),
        }
    )
    # frame, ped, pos_x, pos_z, pos_y, v_x, v_z, v_y; annotations every 6 frames at 2.5 Hz
    log = _write(
        tmp_path / "eth.mcap",
        m[:, 0] / 15.0,
        [f"eth/{int(p)}" for p in m[:, 1]],
        m[:, 2],
        m[:, 4],
        m[:, 5],
        m[:, 7],
        2.5,
        goals,
    )
    for scenario in ("human-goal", "moving-obstacles"):
        s = compute_features(log, tmp_path / scenario, FeatureParams(scenario=scenario))
        df = load_features(tmp_path / scenario).to_pandas()
        assert s.agents > 300 and len(df) > 5000
        _plausible(df, scenario)


@pytest.mark.skipif(not MAGNI.is_file(), reason="real THÖR-MAGNI data absent")
def test_thor_magni_tracklets_with_mined_goals(tmp_path: Path) -> None:
    import pandas as pd

    d = pd.read_csv(MAGNI)
    agent = d.ag_id + "/" + d.tracklet_id.astype(str)
    log = _write(
        tmp_path / "magni.mcap",
        d.Time.to_numpy(),
        agent.to_numpy(),
        d.x,
        d.y,
        np.full(len(d), np.nan),
        np.full(len(d), np.nan),
        2.5,
    )
    s = compute_features(
        log,
        tmp_path / "f",
        FeatureParams(scenario="moving-obstacles", goal_source="auto", median_window=3),
    )
    df = load_features(tmp_path / "f").to_pandas()
    assert s.goals >= 2 and s.agents > 400
    _plausible(df, "moving-obstacles")
