"""The viz tests' scene: an MCAP log (TrackWriter), a features folder (the contracts' columns,
Hive layout of hsitool.features.store), a graph.json and a PRED_DIR, and the constants the tests
check them against (a module of its own name: ``from conftest import ...`` resolved to another
folder's conftest when several test folders were collected at once)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hsitool.features import agent_key
from hsitool.ingest import TRACK_SCHEMA, Obstacle, SourceInfo, TrackWriter

RATE = 10.0
DURATION = 20.0
GOALS = {"G1": (8.0, 0.0, 0.5), "G2": (0.0, 8.0, 0.5), "G3": (-8.0, -4.0, 0.5)}
# agent id -> (kind, start xy, goal sequence); ids hold '/', ' ' and ':' on purpose
AGENTS = {
    "thor/helmet 2": ("human", (-6.0, -1.0), ["G1", "G2"]),
    "p:7": ("human", (6.0, 6.0), ["G3"]),
    "robot/1": ("robot", (0.0, -6.0), ["G2"]),
}
GAP_AGENT = "thor/helmet 2"
GAP = (8.0, 10.0)  # this agent is absent in [8, 10) s: two segments


@dataclass
class Bundle:
    """Paths of one generated test case and the truth behind it."""

    log: Path
    features: Path
    graph: Path
    predictions: Path
    tracks: pa.Table
    feats: pa.Table


def _simulate() -> pa.Table:
    n = int(DURATION * RATE)
    t = np.arange(n) / RATE
    rows: dict[str, list[object]] = {k: [] for k in TRACK_SCHEMA.names}
    for aid, (kind, start, goals) in AGENTS.items():
        pos = np.array(start, dtype=float)
        gi = 0
        speed = 1.0 if kind == "human" else 0.7
        for k in range(n):
            g = np.array(GOALS[goals[gi]][:2])
            d = g - pos
            dist = float(np.hypot(*d))
            if dist < 0.5 and gi + 1 < len(goals):
                gi += 1
            vel = d / dist * min(speed, dist * RATE) if dist > 1e-9 else np.zeros(2)
            if not (aid == GAP_AGENT and GAP[0] <= t[k] < GAP[1]):
                rows["t"].append(float(t[k]))
                rows["agent_id"].append(aid)
                rows["kind"].append(kind)
                rows["x"].append(float(pos[0]))
                rows["y"].append(float(pos[1]))
                rows["z"].append(0.0)
                rows["vx"].append(float(vel[0]))
                rows["vy"].append(float(vel[1]))
                rows["heading"].append(float(np.arctan2(vel[1], vel[0])))
            pos = pos + vel / RATE
    table = pa.table(rows, schema=TRACK_SCHEMA)
    return table.sort_by([("t", "ascending")])


def write_log(path: Path, tracks: pa.Table) -> None:
    goals = pa.table(
        {
            "goal_id": list(GOALS),
            "x": [g[0] for g in GOALS.values()],
            "y": [g[1] for g in GOALS.values()],
            "radius": [g[2] for g in GOALS.values()],
        }
    )
    obstacles = [
        Obstacle("table/A", (2.0, 3.0, 3.0, 2.0), (2.0, 2.0, 3.0, 3.0)),
        Obstacle("pillar", (-3.0,), (3.0,), 0.4),
    ]
    src = SourceInfo("synthetic", "viz-tests", "tests.viz", frame_rate_hz=RATE)
    with TrackWriter(path, src, goals=goals, obstacles=obstacles) as w:
        for batch in tracks.to_batches(max_chunksize=97):
            w.write_batch(batch)


def _features(tracks: pa.Table) -> pa.Table:
    """Features per the contracts (moving-obstacles columns included)."""
    out = []
    robot = tracks.filter(pa.compute.equal(tracks.column("agent_id"), "robot/1")).to_pandas()
    robot = robot.set_index("t")
    for aid, (kind, _start, goals) in AGENTS.items():
        df = tracks.filter(pa.compute.equal(tracks.column("agent_id"), aid)).to_pandas()
        t = df["t"].to_numpy()
        seg = np.cumsum(np.r_[0, np.diff(t) > 0.5]).astype(np.int32)
        x, y, vx, vy = (df[c].to_numpy() for c in ("x", "y", "vx", "vy"))
        dists = {g: np.hypot(GOALS[g][0] - x, GOALS[g][1] - y) for g in goals}
        reached = np.maximum.accumulate(dists[goals[0]] < 0.5)
        goal = np.where(reached, goals[-1], goals[0])
        goal = np.where(np.arange(len(t)) < 3, None, goal)  # no goal during the first rows
        if kind == "robot":  # the robot has no goals: no theta_g, d_g; its own VO is not drawn
            goal = np.full(len(t), None)
            rx, ry = x + 50.0, y + 50.0
        gx = np.array([GOALS[g][0] if g else np.nan for g in goal])
        gy = np.array([GOALS[g][1] if g else np.nan for g in goal])
        if kind != "robot":
            rx = robot.loc[t, "x"].to_numpy()
            ry = robot.loc[t, "y"].to_numpy()
        od = np.hypot(rx - x, ry - y)
        active = od < 6.0
        nan = np.full(len(t), np.nan)
        ang = np.arctan2(ry - y, rx - x)
        out.append(
            pa.table(
                {
                    "t": t,
                    "agent_id": [aid] * len(t),
                    "segment": seg,
                    "goal_id": pa.array(list(goal), pa.string()),
                    "goal_x": gx,
                    "goal_y": gy,
                    "x": x,
                    "y": y,
                    "vx": vx,
                    "vy": vy,
                    "theta_g": np.where(np.isnan(gx), nan, np.arctan2(gy - y, gx - x)),
                    "d_g": np.hypot(gx - x, gy - y),
                    "v": np.hypot(vx, vy),
                    "kept": np.arange(len(t)) % 2 == 0,
                    "obstacle_id": pa.array(
                        ["robot/1" if a else None for a in active], pa.string()
                    ),
                    "obstacle_kind": pa.array(
                        ["robot" if a else None for a in active], pa.string()
                    ),
                    "obstacle_dist": np.where(active, od, nan),
                    "inside_vo": pa.array(active & (np.arange(len(t)) % 10 < 5)),
                    "d_op": np.where(active, od * 0.5, nan),
                    "d_bp": np.where(active, od * 0.3, nan),
                    "risk": np.where(active, np.exp(-od), nan),
                    "vo_apex_x": np.where(active, x, nan),
                    "vo_apex_y": np.where(active, y, nan),
                    "vo_left_x": np.where(active, np.cos(ang + 0.3), nan),
                    "vo_left_y": np.where(active, np.sin(ang + 0.3), nan),
                    "vo_right_x": np.where(active, np.cos(ang - 0.3), nan),
                    "vo_right_y": np.where(active, np.sin(ang - 0.3), nan),
                }
            )
        )
    return pa.concat_tables(out)


def write_features(folder: Path, feats: pa.Table) -> None:
    for aid in sorted(set(feats.column("agent_id").to_pylist())):
        part = folder / "features" / "dataset=synthetic" / f"agent={agent_key(aid)}"
        part.mkdir(parents=True)
        rows = feats.filter(pa.compute.equal(feats.column("agent_id"), aid))
        pq.write_table(rows, part / "part-0.parquet")
    manifest = {"stage": "features", "params": {"scenario": "moving-obstacles"}}
    (folder / "manifest.json").write_text(json.dumps(manifest))


GRAPH = {
    "variables": ["d_g", "v", "risk"],
    "tau_min": 1,
    "tau_max": 1,
    "test": "parcorr",
    "alpha": 0.05,
    "links": [
        {
            "source": "v",
            "target": "d_g",
            "lag": 1,
            "strength": 0.61,
            "p_value": 1e-5,
            "confidence": None,
        },
        {
            "source": "d_g",
            "target": "v",
            "lag": 1,
            "strength": 0.23,
            "p_value": 0.002,
            "confidence": 0.9,
        },
        {
            "source": "risk",
            "target": "v",
            "lag": 1,
            "strength": 0.37,
            "p_value": 0.01,
            "confidence": None,
        },
    ],
    "autodependency": {"v": {"strength": 0.88, "p_value": 0.0, "confidence": None}},
    "params": {"pc_alpha": 0.05},
}


def write_predictions(folder: Path, feats: pa.Table) -> None:
    folder.mkdir(parents=True)
    rows = []
    for aid in ["p:7", "thor/helmet 2"]:
        f = feats.filter(pa.compute.equal(feats.column("agent_id"), aid)).to_pandas()
        test = f.iloc[len(f) * 7 // 10 :]
        for var in ("d_g", "v"):
            actual = test[var].to_numpy()
            rows.append(
                pa.table(
                    {
                        "t": test["t"].to_numpy(),
                        "agent_id": [aid] * len(test),
                        "variable": [var] * len(test),
                        "actual": actual,
                        "causal": actual + 0.05,
                        "non_causal": actual - 0.1,
                    }
                )
            )
    pq.write_table(pa.concat_tables(rows), folder / "traces.parquet")
    metrics = {
        "variables": {
            "d_g": {
                "parents": ["v"],
                "causal": {"nmae": 0.011, "mae": 0.05, "rmse": 0.05},
                "non_causal": {"nmae": 0.022, "mae": 0.1, "rmse": 0.1},
            },
            "v": {
                "parents": ["d_g", "risk", "v"],
                "causal": {"nmae": 0.05},
                "non_causal": {"nmae": 0.1},
            },
        },
        "mean": {"causal": 0.0305, "non_causal": 0.061},
        "split": {"train_fraction": 0.7},
        "params": {},
    }
    (folder / "metrics.json").write_text(json.dumps(metrics))
