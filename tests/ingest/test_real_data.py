"""Real excerpts in ../shared/data/real converted with ``ingest csv`` (skipped when absent)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from hsitool.ingest import read_agents, read_metadata, read_tracks

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"real data not available: {path}")
    return path


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsitool", *args],
        capture_output=True,
        text=True,
        timeout=180,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )


def test_eth_obsmat(tmp_path: Path) -> None:
    src = _need(REAL / "eth_ucy" / "seq_eth" / "obsmat.txt")
    out = tmp_path / "eth.mcap"
    proc = _cli(
        "ingest",
        "csv",
        str(src),
        "--sep",
        "whitespace",
        "--time",
        "0",
        "--id",
        "1",
        "--x",
        "2",
        "--y",
        "4",
        "--vx",
        "5",
        "--vy",
        "7",
        "--time-scale",
        str(0.4 / 6),
        "--dataset",
        "eth",
        "--run",
        "seq_eth",
        "-o",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    table = pa.Table.from_batches(list(read_tracks(out)))
    n_lines = sum(1 for line in src.read_text().splitlines() if line.strip())
    assert table.num_rows == n_lines
    agents = read_agents(out)
    assert len(agents) == 360 and agents["agent_id"][0].as_py() == "eth/seq_eth/1"
    x, y = table["x"].to_numpy(), table["y"].to_numpy()
    assert -15 < x.min() < x.max() < 25 and -15 < y.min() < y.max() < 20  # metres, one square
    speed = np.hypot(table["vx"].to_numpy(), table["vy"].to_numpy())
    assert 0.5 < np.median(speed) < 2.5  # walking speed
    dt = np.diff(np.unique(table["t"].to_numpy()))
    np.testing.assert_allclose(np.median(dt), 0.4, rtol=1e-6)


def test_thor_magni_tracklets(tmp_path: Path) -> None:
    src = _need(REAL / "thor_magni" / "challenge_Scenario_5_tracklets_2.5Hz.csv")
    out = tmp_path / "magni.mcap"
    base = [
        "ingest",
        "csv",
        str(src),
        "--time",
        "Time",
        "--id",
        "ag_id",
        "--x",
        "x",
        "--y",
        "y",
        "--z",
        "z",
        "--kind-col",
        "data_label",
        "--dataset",
        "thor-magni",
        "--run",
        "sc5",
        "-o",
        str(out),
    ]
    unsorted = _cli(*base, "--no-sort")
    assert unsorted.returncode == 2 and "time goes back" in unsorted.stderr
    assert "--sort" in unsorted.stderr
    # ag_id names helmets, and one helmet has two different positions at one time (two
    # recordings of the challenge set): distinct agents sharing an id are refused ...
    merged = _cli(*base)
    assert merged.returncode == 2 and "has two different states at t = " in merged.stderr
    assert not out.exists()
    proc = _cli(*base, "--on-bad", "skip")  # ... or the later ones dropped and counted
    assert proc.returncode == 0, proc.stderr
    said = proc.stdout + proc.stderr
    assert "not in time order" in said and "sorting" in said
    meta = read_metadata(out)
    table = pa.Table.from_batches(list(read_tracks(out)))
    assert int(meta["rows_read"]) == 10040
    assert int(meta["rows_written"]) + int(meta["dropped.duplicate_agent_at_time"]) == 10040
    import pyarrow.csv as pcsv

    source_ids = set(pcsv.read_csv(src)["ag_id"].to_pylist())
    assert set(table["agent_id"].to_pylist()) == {f"thor-magni/sc5/{a}" for a in source_ids}
    assert all(a.startswith("thor-magni/sc5/Helmet_") for a in table["agent_id"].to_pylist())
    x, y, z = (table[c].to_numpy() for c in ("x", "y", "z"))
    assert -12 < x.min() < x.max() < 12 and -6 < y.min() < y.max() < 6
    assert 1.2 < np.median(z) < 2.0  # helmet height in metres
    assert np.all(np.diff(table["t"].to_numpy()) >= 0)


def test_thor_magni_command_reads_a_challenge_tracklet_file(tmp_path: Path) -> None:
    """`ingest thor-magni` on the challenge tracklet CSV as a new user runs it: no column
    options, one agent per tracklet (helmet ids are shared by people at one time), kinds from
    data_label, every row kept."""
    src = _need(REAL / "thor_magni" / "challenge_Scenario_5_tracklets_2.5Hz.csv")
    out = tmp_path / "sc5.mcap"
    proc = _cli("ingest", "thor-magni", str(src), "-o", str(out), "--run", "sc5")
    assert proc.returncode == 0, proc.stderr
    import pyarrow.csv as pcsv

    raw = pcsv.read_csv(src)
    meta = read_metadata(out)
    assert int(meta["rows_read"]) == int(meta["rows_written"]) == raw.num_rows
    table = pa.Table.from_batches(list(read_tracks(out)))
    tracklets = {str(int(t)) for t in raw["tracklet_id"].to_pylist()}  # written as 102.0
    assert set(table["agent_id"].to_pylist()) == {f"thor-magni/sc5/{t}" for t in tracklets}
    assert np.all(np.diff(table["t"].to_numpy()) >= 0)
    kinds = set(read_agents(out)["kind"].to_pylist())
    assert "human" in kinds, kinds
