"""Raw writers: the files parse per the real formats, and the ingest converters read them back."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from hsitool.ingest import read_goals, read_metadata, read_tracks
from hsitool.sim import (
    SimResult,
    goals_csv_path,
    simulate,
    write_atc_csv,
    write_goals_csv,
    write_mcap,
    write_thor_tsv,
)
from hsitool.sim.writers import ATC_EPOCH

THOR_KEYS = [
    "NO_OF_FRAMES",
    "NO_OF_CAMERAS",
    "NO_OF_MARKERS",
    "FREQUENCY",
    "NO_OF_ANALOG",
    "ANALOG_FREQUENCY",
    "DESCRIPTION",
    "TIME_STAMP",
    "DATA_INCLUDED",
    "MARKER_NAMES",
]


@pytest.fixture(scope="module")
def obstacles() -> SimResult:
    return simulate("moving-obstacles", seed=5, n_agents=3, duration=30)


def _tracks(path: Path) -> pa.Table:
    return pa.Table.from_batches(list(read_tracks(path)))


def test_thor_tsv_layout(tmp_path: Path, obstacles: SimResult) -> None:
    out = write_thor_tsv(obstacles, tmp_path / "run.tsv", dropout=2e-3)
    lines = out.read_text().splitlines()
    keys = [line.split("\t", 1)[0] for line in lines[:10]]
    assert keys == THOR_KEYS
    n_markers = int(lines[2].split("\t")[1])
    markers = lines[9].split("\t")[1:]
    assert len(markers) == n_markers == 3 * 3 + 4  # three helmets, the robot Citi_1
    assert "Citi_1 - 1" in markers and "Helmet_2 - 1" in markers
    header = lines[10].split("\t")
    assert header[:5] == ["Frame", "Time", "Helmet_2 - 1 X", "Helmet_2 - 1 Y", "Helmet_2 - 1 Z"]
    assert len(header) == 2 + 3 * n_markers
    data = lines[11:]
    assert len(data) == int(lines[0].split("\t")[1]) == 3000
    assert lines[3] == "FREQUENCY\t100"
    rows = [line.split("\t") for line in data]
    assert all(len(r) == len(header) for r in rows)
    assert rows[0][:2] == ["1", "0.000"] and rows[-1][:2] == ["3000", "29.990"]
    assert all("." in v and len(v.split(".")[1]) == 3 for v in rows[5][2:])
    # Helmet_4 appears at 10 s: all its markers are 0.000 before
    col = header.index("Helmet_4 - 1 X")
    assert {r[col] for r in rows[:1000]} == {"0.000"}
    assert any(rows[1000][col + 3 * k] != "0.000" for k in range(3))
    # occasional dropouts of single markers while present
    values = np.array([r[2:] for r in rows[1000:]], dtype=float)
    assert 0 < np.mean(values == 0.0) < 0.05


def test_thor_tsv_converts_back_to_the_tracks(tmp_path: Path, obstacles: SimResult) -> None:
    from hsitool.ingest import convert

    tsv = write_thor_tsv(obstacles, tmp_path / "run.tsv", dropout=0.0)
    goals = write_goals_csv(obstacles, goals_csv_path(tsv))
    summary = convert(tsv, tmp_path / "run.mcap", fmt="thor", goals=goals)
    assert summary.rows_written == obstacles.tracks.num_rows
    back = _tracks(tmp_path / "run.mcap")
    kinds = dict(zip(back["agent_id"].to_pylist(), back["kind"].to_pylist(), strict=True))
    assert kinds["thor/run/Citi_1"] == "robot" and kinds["thor/run/Helmet_2"] == "human"
    for name in ("Helmet_3", "Citi_1"):
        src = obstacles.tracks.filter(pc.equal(obstacles.tracks["agent_id"], name))
        got = back.filter(pc.equal(back["agent_id"], f"thor/run/{name}"))
        assert np.allclose(got["t"].to_numpy(), src["t"].to_numpy())
        # mean of the markers = the head / robot position, to the 1 µm of 3-decimal mm
        assert np.abs(got["x"].to_numpy() - src["x"].to_numpy()).max() < 1e-5
        assert np.abs(got["y"].to_numpy() - src["y"].to_numpy()).max() < 1e-5
    assert read_goals(tmp_path / "run.mcap").equals(obstacles.goals)


def test_atc_csv_layout_and_round_trip(tmp_path: Path, obstacles: SimResult) -> None:
    from hsitool.ingest import convert

    out = write_atc_csv(obstacles, tmp_path / "atc.csv")
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert all(len(r) == 8 for r in rows)
    t = np.array([float(r[0]) for r in rows])
    assert np.all(np.diff(t) >= 0) and t[0] == ATC_EPOCH
    assert all(len(r[0].split(".")[1]) == 3 for r in rows[:50])
    step = np.diff(np.unique(t))
    assert step.min() > 0.02 and step.max() < 0.05 and step.std() > 0.001  # ~30 Hz, irregular
    per_instant = {}
    for r in rows:
        per_instant.setdefault(r[0], set()).add(r[1])
    assert max(len(v) for v in per_instant.values()) == 4  # 3 walkers + the robot share times
    ids = {r[1] for r in rows}
    assert len(ids) == 4 and all(i.isdigit() for i in ids)
    summary = convert(out, tmp_path / "atc.mcap", fmt="atc")
    assert summary.rows_written == len(rows)
    back = _tracks(tmp_path / "atc.mcap")
    src = obstacles.tracks
    for aid in set(back["agent_id"].to_pylist()):
        got = back.filter(pc.equal(back["agent_id"], aid))
        ts = got["t"].to_numpy() - ATC_EPOCH
        cand = [n for n in ("Helmet_2", "Helmet_3", "Helmet_4", "Citi_1")]
        errs = []
        for name in cand:
            s = src.filter(pc.equal(src["agent_id"], name))
            st = s["t"].to_numpy()
            if ts[0] < st[0] - 1e-6 or ts[-1] > st[-1] + 1e-6:
                continue
            errs.append(np.abs(np.interp(ts, st, s["x"].to_numpy()) - got["x"].to_numpy()).max())
        assert errs and min(errs) <= 0.0005 + 1e-9  # whole millimetres
        speed = np.hypot(got["vx"].to_numpy(), got["vy"].to_numpy())
        assert speed.max() < 2.5


def test_write_mcap_namespaced_ids_goals_and_truth(tmp_path: Path, obstacles: SimResult) -> None:
    path = write_mcap(obstacles, tmp_path / "sim.mcap")
    back = _tracks(path)
    ids = set(back["agent_id"].to_pylist())
    assert ids == {f"sim/moving-obstacles-5/{n}" for n in obstacles.agent_names()}
    assert back.num_rows == obstacles.tracks.num_rows
    src = obstacles.tracks.sort_by([("t", "ascending"), ("agent_id", "ascending")])
    back = back.sort_by([("t", "ascending"), ("agent_id", "ascending")])
    assert np.allclose(back["x"].to_numpy(), src["x"].to_numpy())
    assert np.allclose(back["vy"].to_numpy(), src["vy"].to_numpy())
    assert read_goals(path).equals(obstacles.goals)
    meta = read_metadata(path)
    assert meta["dataset"] == "sim" and '"risk"' in meta["extra.truth"]


def test_goals_csv(tmp_path: Path, obstacles: SimResult) -> None:
    path = write_goals_csv(obstacles, goals_csv_path(tmp_path / "x.tsv"))
    assert path.name == "x_goals.csv"
    lines = path.read_text().splitlines()
    assert lines[0] == "id,x,y,radius" and len(lines) == 1 + obstacles.goals.num_rows
    assert lines[1] == "G1,7.000,0.000,1.000"
