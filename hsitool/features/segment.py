"""Finishing one closed segment: goals, theta_g, d_g, v, risk, subsampling, one Parquet file."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.features.goals import GoalSet, OnlineState, hindsight_goals, online_goals
from hsitool.features.kinematics import goal_terms, speed
from hsitool.features.params import FeatureParams
from hsitool.features.store import FEATURES_SUBDIR, agent_key
from hsitool.features.subsample import subsample_segment
from hsitool.features.vo import risk_from_terms

__all__ = ["BASE_SCHEMA", "OBSTACLE_FIELDS", "REPORT_SCHEMA", "SegmentWriter", "feature_schema"]

BASE_SCHEMA = pa.schema(
    [
        pa.field("t", pa.float64(), nullable=False),
        pa.field("agent_id", pa.string(), nullable=False),
        pa.field("kind", pa.string(), nullable=False),
        pa.field("segment", pa.int32(), nullable=False),
        pa.field("goal_id", pa.string()),
        pa.field("goal_x", pa.float64()),
        pa.field("goal_y", pa.float64()),
        pa.field("x", pa.float64(), nullable=False),
        pa.field("y", pa.float64(), nullable=False),
        pa.field("vx", pa.float64()),
        pa.field("vy", pa.float64()),
        pa.field("theta_g", pa.float64()),
        pa.field("d_g", pa.float64()),
        pa.field("v", pa.float64()),
        pa.field("kept", pa.bool_(), nullable=False),
    ]
)

OBSTACLE_FIELDS = [
    pa.field("obstacle_id", pa.string()),
    pa.field("obstacle_kind", pa.string()),
    pa.field("obstacle_dist", pa.float64()),
    pa.field("inside_vo", pa.bool_(), nullable=False),
    pa.field("d_op", pa.float64()),
    pa.field("d_bp", pa.float64()),
    pa.field("risk", pa.float64()),
    pa.field("vo_apex_x", pa.float64()),
    pa.field("vo_apex_y", pa.float64()),
    pa.field("vo_left_x", pa.float64()),
    pa.field("vo_left_y", pa.float64()),
    pa.field("vo_right_x", pa.float64()),
    pa.field("vo_right_y", pa.float64()),
]

REPORT_SCHEMA = pa.schema(
    [
        pa.field("agent_id", pa.string(), nullable=False),
        pa.field("segment", pa.int32(), nullable=False),
        pa.field("step", pa.int32(), nullable=False),
        pa.field("mode", pa.string(), nullable=False),
        pa.field("window_start", pa.float64()),
        pa.field("window_end", pa.float64()),
        pa.field("samples_in", pa.int64()),
        pa.field("kept", pa.int64()),
        pa.field("entropy_before", pa.float64()),
        pa.field("entropy_after", pa.float64()),
        pa.field("relative_loss", pa.float64()),
    ]
)


def feature_schema(scenario: str) -> pa.Schema:
    """The Arrow schema of the features files of a scenario."""
    if scenario == "moving-obstacles":
        return pa.schema(list(BASE_SCHEMA) + OBSTACLE_FIELDS)
    return BASE_SCHEMA


class SegmentWriter:
    """Turns closed segments (SAMPLE_DTYPE arrays) into Parquet files under ``root``."""

    def __init__(
        self,
        root: Path,
        *,
        dataset: str,
        params: FeatureParams,
        goals: GoalSet,
        dt: float,
        agent_ids: list[str],
        agent_kinds: list[str],
    ) -> None:
        self.root = root / FEATURES_SUBDIR / f"dataset={agent_key(dataset)}"
        self.params = params
        self.goals = goals
        self.dt = dt
        self.agent_ids = agent_ids
        self.agent_kinds = agent_kinds
        self.schema = feature_schema(params.scenario)
        self.online: dict[int, OnlineState] = {}
        self.report: list[dict[str, Any]] = []
        self.rows = 0
        self.kept = 0
        self.segments = 0
        self.agents_written: set[int] = set()
        self._goal_ids = pa.array(list(goals.ids), pa.string())

    def _current_goal(self, code: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.params.goal_mode == "hindsight":
            return hindsight_goals(x, y, self.goals)
        state = self.online.setdefault(code, OnlineState())
        return online_goals(
            x,
            y,
            self.goals,
            state,
            dt=self.dt,
            heading_window=self.params.online_heading_window,
            min_speed=self.params.online_min_speed,
        )

    def table(self, seg: np.ndarray, use_source: bool) -> pa.Table:
        """The features table of one segment (all samples of one agent and segment number)."""
        p = self.params
        code = int(seg["code"][0])
        number = int(seg["seg"][0])
        x, y = seg["x"], seg["y"]
        n = len(seg)
        g = self._current_goal(code, x, y)
        has_goal = g >= 0
        gi = np.maximum(g, 0)
        gx = np.where(has_goal, self.goals.x[gi] if len(self.goals) else np.nan, np.nan)
        gy = np.where(has_goal, self.goals.y[gi] if len(self.goals) else np.nan, np.nan)
        theta, d_g = goal_terms(x, y, gx, gy, p.theta_wrap)
        v = speed(seg["vx"], seg["vy"], 1 if use_source else p.median_window)
        goal_col = (
            self._goal_ids.take(pa.array(gi, pa.int64(), mask=~has_goal))
            if len(self.goals)
            else pa.nulls(n, pa.string())
        )
        cols: dict[str, Any] = {
            "t": seg["k"].astype(np.float64) * self.dt,
            "agent_id": pa.array([self.agent_ids[code]] * n, pa.string()),
            "kind": pa.array([self.agent_kinds[code]] * n, pa.string()),
            "segment": np.full(n, number, np.int32),
            "goal_id": goal_col,
            "goal_x": gx,
            "goal_y": gy,
            "x": x,
            "y": y,
            "vx": seg["vx"],
            "vy": seg["vy"],
            "theta_g": theta,
            "d_g": d_g,
            "v": v,
        }
        if p.scenario == "moving-obstacles":
            ob = seg["ob"]
            has_ob = ob >= 0
            ids = pa.array(self.agent_ids, pa.string())
            kinds = pa.array(self.agent_kinds, pa.string())
            take = pa.array(np.maximum(ob, 0), pa.int64(), mask=~has_ob)
            interacting = has_ob & (seg["ob_dist"] < p.eta0)
            cols.update(
                {
                    "obstacle_id": ids.take(take),
                    "obstacle_kind": kinds.take(take),
                    "obstacle_dist": seg["ob_dist"],
                    "inside_vo": seg["inside"],
                    "d_op": seg["d_op"],
                    "d_bp": seg["d_bp"],
                    "risk": risk_from_terms(
                        p.risk, v, interacting, seg["d_op"], seg["d_bp"], seg["risk_sum"]
                    ),
                    "vo_apex_x": seg["apex_x"],
                    "vo_apex_y": seg["apex_y"],
                    "vo_left_x": seg["left_x"],
                    "vo_left_y": seg["left_y"],
                    "vo_right_x": seg["right_x"],
                    "vo_right_y": seg["right_y"],
                }
            )
        if p.steps:
            values = np.column_stack([np.asarray(cols[name], np.float64) for name in p.variables])
            kept, rows = subsample_segment(values, cols["t"], p.steps, self.dt)
            for row in rows:
                row["agent_id"] = self.agent_ids[code]
                row["segment"] = number
            self.report.extend(rows)
        else:
            kept = np.ones(n, bool)
        cols["kept"] = kept
        return pa.table({f.name: cols[f.name] for f in self.schema}, schema=self.schema)

    def write(self, seg: np.ndarray, use_source: bool) -> None:
        """Finish one segment and write it as its own Parquet file."""
        import pyarrow.parquet as pq

        table = self.table(seg, use_source)
        code = int(seg["code"][0])
        agent_id = self.agent_ids[code]
        folder = self.root / f"agent={agent_key(agent_id)}"
        folder.mkdir(parents=True, exist_ok=True)
        tag = hashlib.sha1(agent_id.encode()).hexdigest()[:8]
        pq.write_table(
            table, folder / f"part-{int(seg['seg'][0]):05d}-{tag}.parquet", compression="zstd"
        )
        self.rows += table.num_rows
        self.kept += int(np.count_nonzero(table.column("kept").to_numpy(zero_copy_only=False)))
        self.segments += 1
        self.agents_written.add(code)

    def report_table(self) -> pa.Table:
        """The per-window subsampling report."""
        cols = {f.name: [r[f.name] for r in self.report] for f in REPORT_SCHEMA}
        return pa.table(cols, schema=REPORT_SCHEMA)
