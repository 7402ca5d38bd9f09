"""Sliding-window discovery: window bounds, a link switching on mid-log found as an event,
windows without enough samples reported, and ``discover --window`` through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from causal_synth import write_features

from hsitool.causal.params import DiscoverParams, WindowParams
from hsitool.causal.window import (
    degenerate,
    discover_windows,
    graphs_table,
    join_segments,
    run_discover_windows,
    window_starts,
    windows_table,
)
from hsitool.errors import CausalError
from hsitool.features.params import FeatureParams

DT = 0.1


def _switching(seed: int = 0, length: int = 1200, switch_at: float = 60.0) -> pa.Table:
    """Two agents; d_g, v, risk autoregressive; from ``switch_at`` on, risk(t-1) drives v(t)."""
    rng = np.random.default_rng(seed)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "agent_id", "d_g", "v", "risk")}
    for agent in range(2):
        x = np.zeros((length, 3))
        t = np.arange(length) * DT
        for k in range(1, length):
            x[k] = 0.5 * x[k - 1] + rng.normal(size=3)
            if t[k] >= switch_at:
                x[k, 1] += 0.8 * x[k - 1, 2]
        cols["t"].append(t)
        cols["agent_id"].append(np.full(length, f"a{agent}", dtype=object))
        for i, name in enumerate(("d_g", "v", "risk")):
            cols[name].append(x[:, i])
    data = {k: np.concatenate(v) for k, v in cols.items()}
    n = len(data["t"])
    return pa.table(
        {
            "t": pa.array(data["t"], pa.float64()),
            "agent_id": pa.array(data["agent_id"], pa.string()),
            "segment": pa.array(np.zeros(n, np.int32)),
            "d_g": data["d_g"],
            "v": data["v"],
            "risk": data["risk"],
            "kept": pa.array(np.ones(n, bool)),
        }
    )


def test_window_starts() -> None:
    assert window_starts(0.0, 119.9, 30.0, 15.0) == [0.0, 15.0, 30.0, 45.0, 60.0, 75.0]
    # windows sit on multiples of the step whatever the first sample; one ending at the last
    # sample counts, half-open windows need no sample at their end
    assert window_starts(3.2, 40.0, 20.0, 10.0) == [0.0, 10.0, 20.0]
    assert window_starts(0.0, 10.0, 30.0, 10.0) == []
    with pytest.raises(CausalError, match="--step"):
        window_starts(0.0, 10.0, 30.0, 0.0)


def test_link_switching_on_is_an_event_and_sparse_windows_are_skipped() -> None:
    table = _switching()
    gap = pc.and_(pc.greater_equal(table["t"], 10.0), pc.less(table["t"], 28.0))
    table = table.filter(pc.invert(gap))  # [0, 30) keeps 12 s of 2 agents: 240 samples
    results = discover_windows(
        table,
        WindowParams(window=30.0, step=15.0, min_samples=400),
        DiscoverParams(test="parcorr"),
        scenario="moving-obstacles",
    )
    # [90, 120) would end after the last sample (119.9 s)
    assert [r.start for r in results] == [0.0, 15.0, 30.0, 45.0, 60.0, 75.0]
    assert results[0].skipped and "240 samples" in results[0].reason
    assert results[1].skipped and "340 samples" in results[1].reason
    present = [("risk", "v", 1) in r.links() for r in results]
    assert not present[2]  # [30, 60): before the switch
    assert present[4:] == [True, True]  # [60, 90), [75, 105): after it
    graphs = graphs_table(results)
    events = graphs.filter(pc.equal(graphs["event"], "appeared")).to_pylist()
    first = [e for e in events if (e["source"], e["target"]) == ("risk", "v")]
    assert first and first[0]["window"] in (3, 4) and first[0]["start"] in (45.0, 60.0)
    assert set(graphs.column("n_agents").to_pylist()) == {2}
    win = windows_table(results)
    assert win.column("status").to_pylist()[:2] == ["skipped", "skipped"]
    assert win.column("n_samples").to_pylist()[:2] == [240, 340]
    # a pure function of the rows: again gives the same table
    again = discover_windows(
        table,
        WindowParams(window=30.0, step=15.0, min_samples=400),
        DiscoverParams(test="parcorr"),
        scenario="moving-obstacles",
    )
    assert graphs_table(again).to_pandas().equals(graphs.to_pandas())  # NaN == NaN here


def test_run_discover_windows_writes_outputs(tmp_path: Path) -> None:
    feats = write_features(_switching(length=901), tmp_path / "f", "moving-obstacles")
    graph, results = run_discover_windows(
        feats, tmp_path / "g", DiscoverParams(test="parcorr"), WindowParams(window=30.0, step=30.0)
    )
    assert len(results) == 3 and graph.links
    assert pq.read_table(tmp_path / "g" / "graphs.parquet").num_rows > 0
    assert (tmp_path / "g" / "drift.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    manifest = json.loads((tmp_path / "g" / "manifest.json").read_text())
    assert manifest["params"]["window"] == 30.0 and manifest["windows"]["n_windows"] == 3
    assert "graphs.parquet" in manifest["outputs"] and "graph.json" in manifest["outputs"]


def test_discover_cli_window(tmp_path: Path) -> None:
    feats = write_features(_switching(length=701), tmp_path / "f", "moving-obstacles")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "hsitool", "-q", "discover", str(feats), "-o"]
    proc = subprocess.run(
        [*cmd, str(tmp_path / "g"), "--test", "parcorr", "--window", "30", "--step", "10"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "5 windows of 30 s every 10 s, 0 skipped" in proc.stdout
    assert (tmp_path / "g" / "graph.json").is_file()
    assert pq.read_table(tmp_path / "g" / "windows.parquet").num_rows == 5
    bad = subprocess.run(
        [*cmd, str(tmp_path / "g2"), "--window", "30", "--step", "-1"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert bad.returncode == 2 and "--step" in bad.stderr and "Traceback" not in bad.stderr


def test_variable_that_is_a_function_of_another_is_left_out() -> None:
    table = _switching(length=601)
    v = table.column("v").to_numpy()
    t = table.column("t").to_numpy()
    # risk = exp(v) (no obstacle in range) for t < 30 s, then an independent part is added
    extra = np.where(t >= 30.0, np.random.default_rng(1).exponential(size=len(t)), 0.0)
    table = table.set_column(5, "risk", pa.array(np.exp(v) + extra))
    assert degenerate(table.filter(pc.less(table["t"], 30.0)), ["d_g", "v", "risk"])["risk"]
    results = discover_windows(
        table, WindowParams(window=30.0, step=30.0), DiscoverParams(test="parcorr")
    )
    assert [list(r.left_out) for r in results] == [["risk"], []]
    assert "Spearman" in results[0].left_out["risk"]
    assert not any("risk" in key[:2] for key in results[0].links())
    assert results[0].graph is not None and results[0].graph.variables == ["d_g", "v"]
    assert windows_table(results).column("left_out").to_pylist()[0].startswith("risk: ")


@pytest.mark.slow  # gpdc-fast on six windows: ~100 s at load 20
def test_robot_entering_turns_on_risk_to_v(tmp_path: Path) -> None:
    """A lone walker; the moving-obstacles robot enters at 180 s of 360 s. Before, risk is
    exp(v) (no obstacle): left out, no risk link; once the robot crosses, risk -> v is found
    (gpdc-fast: parcorr misses it in this seed, see docs/online.md)."""
    from hsitool.features import compute_features
    from hsitool.sim import simulate, write_mcap
    from hsitool.sim.model import WalkParams

    sim = simulate(
        "moving-obstacles",
        seed=1,
        n_agents=1,
        duration=360,
        rate=5,
        params=WalkParams(robot_enter=180.0),
    )
    log = write_mcap(sim, tmp_path / "robot.mcap")
    feats = tmp_path / "features"
    compute_features(log, feats, FeatureParams(scenario="moving-obstacles", rate=5))
    results = discover_windows(
        feats, WindowParams(window=90.0, step=45.0), DiscoverParams(test="gpdc-fast")
    )
    assert [r.start for r in results] == [0.0, 45.0, 90.0, 135.0, 180.0, 225.0]
    early = [r for r in results if r.end <= 180.0]
    late = [r for r in results if r.start >= 180.0]
    assert len(early) == 3 and len(late) == 2
    for r in early:
        assert not any("risk" in key[:2] for key in r.links()), r.index
        assert "risk" in r.left_out
    for r in late:
        assert not r.left_out and ("risk", "v", 1) in r.links(), r.index
    appeared = graphs_table(results).filter(pc.equal(graphs_table(results)["event"], "appeared"))
    assert ("risk", "v") in set(
        zip(appeared["source"].to_pylist(), appeared["target"].to_pylist(), strict=True)
    )


def test_join_segments_rejoins_cuts_not_gaps() -> None:
    t = np.r_[np.arange(0, 10) * DT, np.arange(10, 20) * DT, np.arange(30, 40) * DT]
    rows = pa.table(
        {
            "t": t,
            "agent_id": ["a"] * 30,
            "segment": pa.array(np.repeat([0, 1, 2], 10).astype(np.int32)),
        }
    )
    # segments 0 and 1 continue each other (a max_segment cut); 2 starts after a 1 s gap
    joined = join_segments(rows).column("segment").to_pylist()
    assert joined == [0] * 20 + [1] * 10
