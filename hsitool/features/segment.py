"""Finishing closed segments: goals, theta_g, d_g, v, risk, subsampling, Parquet part files."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from hsitool.features.goals import GoalSet, OnlineState, hindsight_goals_segments, online_goals
from hsitool.features.kinematics import goal_terms, median_filter
from hsitool.features.params import FeatureParams
from hsitool.features.resample import Resampler
from hsitool.features.samples import Samples
from hsitool.features.store import (
    BASE_SCHEMA,
    FEATURES_SUBDIR,
    OBSTACLE_FIELDS,
    REPORT_SCHEMA,
    agent_key,
    feature_schema,
)
from hsitool.features.subsample import subsample_segment
from hsitool.features.vo import risk_from_terms
from hsitool.integrity import RUN_ID_KEY, write_parquet

if TYPE_CHECKING:
    from hsitool.features.stream import AgentTable

__all__ = [
    "BASE_SCHEMA",
    "OBSTACLE_FIELDS",
    "PARQUET_OPTIONS",
    "REPORT_SCHEMA",
    "SegmentWriter",
    "feature_schema",
]

#: Parquet writer settings: LZ4 (fast, read by pandas, polars and duckdb), dictionary encoding
#: only for the string columns, min / max statistics on the row key and ``kept`` only (the
#: columns readers filter on: row-group pruning by agent, time span, kept rows; statistics on
#: every column were a fifth of the encoding time); written by
#: :func:`hsitool.integrity.write_parquet` (page checksums, the run id).
PARQUET_OPTIONS: dict[str, Any] = {
    "compression": "lz4",
    "use_dictionary": ["agent_id", "kind", "goal_id", "obstacle_id", "obstacle_kind"],
    "write_statistics": ["t", "agent_id", "segment", "kept"],
    "row_group_size": 1 << 17,
}


class SegmentWriter:
    """Turns closed segments (:class:`Samples`) into features rows and Parquet part files.

    Segments are finished many at once (vectorised, goals compiled); finished rows collect in
    memory and go to ``part-<n>.parquet`` once ``file_rows`` are waiting (and at :meth:`close`),
    encoded and compressed on a background thread (pyarrow holds no GIL there) while the
    caller goes on. Finishing on a thread too was measured no faster (1 M-row bench: 0.43-0.59
    s against 0.46-0.57 s; the NumPy steps are short and contend for the GIL).
    """

    def __init__(
        self,
        root: Path,
        *,
        dataset: str,
        params: FeatureParams,
        goals: GoalSet,
        dt: float,
        agents: AgentTable,
        resampler: Resampler,
        file_rows: int = 1 << 18,
        run_id: str = "",
    ) -> None:
        self.folder = root / FEATURES_SUBDIR / f"dataset={agent_key(dataset)}"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.params = params
        self.goals = goals
        self.dt = dt
        self.agents = agents
        self.resampler = resampler
        self.file_rows = file_rows
        self.schema = feature_schema(params.scenario)
        #: the string columns as dictionaries while writing (see :func:`coded`); the files
        #: hold plain strings of ``schema`` (no Arrow schema stored: readers get strings).
        #: The numeric and boolean columns come from NumPy and never hold a null (a missing
        #: value is NaN): they are written as required Parquet columns (no definition levels:
        #: a quarter of the encoding time of the moving-obstacles files), read back as before
        self.write_schema = pa.schema(
            [
                pa.field(f.name, pa.dictionary(pa.int32(), f.type), f.nullable)
                if f.type == pa.string()
                else f.with_nullable(False)
                for f in self.schema
            ],
            metadata={RUN_ID_KEY: run_id.encode()} if run_id else None,  # ties parts to the run
        )
        self.online: dict[int, OnlineState] = {}
        self.report: list[dict[str, Any]] = []
        self.rows = 0
        self.kept = 0
        self.segments = 0
        self._written = np.zeros(0, bool)  # by code: the agent has rows
        self.goal_samples = 0  # samples with a current goal (goal coverage)
        self._with_goal = np.zeros(0, bool)  # by code: the agent has a goal in some row
        self._goal_ids = pa.array(list(goals.ids), pa.string())
        self._pending: list[pa.Table] = []
        self._pending_rows = 0
        self._files = 0
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="features-parquet")
        self._writes: list[Future[None]] = []

    def _goals(self, arr: Mapping[str, np.ndarray], starts: np.ndarray) -> np.ndarray:
        if self.params.goal_mode == "hindsight":
            return hindsight_goals_segments(arr["x"], arr["y"], starts, self.goals)
        out = np.empty(len(arr["code"]), np.int64)
        for a, b in itertools.pairwise([*starts.tolist(), len(arr["code"])]):
            code = int(arr["code"][a])
            state = self.online.setdefault(code, OnlineState())
            out[a:b] = online_goals(
                arr["x"][a:b],
                arr["y"][a:b],
                self.goals,
                state,
                dt=self.dt,
                heading_window=self.params.online_heading_window,
                min_speed=self.params.online_min_speed,
            )
        return out

    def table(self, arr: Mapping[str, np.ndarray]) -> pa.Table:
        """Features of closed segments: ``arr`` (the sample fields) sorted by (code, seg, k),
        whole segments."""
        p = self.params
        n = len(arr["code"])
        code = arr["code"]
        starts = np.flatnonzero(
            np.r_[True, (code[1:] != code[:-1]) | (arr["seg"][1:] != arr["seg"][:-1])]
        )
        x, y = arr["x"], arr["y"]
        g = self._goals(arr, starts)
        has_goal = g >= 0
        self.goal_samples += int(has_goal.sum())
        seg_code = code[starts]  # codes are constant within a segment
        self._with_goal = _mark(self._with_goal, seg_code[np.logical_or.reduceat(has_goal, starts)])
        gi = np.maximum(g, 0)
        goal_col = coded(gi, self._goal_ids, has_goal)
        if len(self.goals):
            gx = np.where(has_goal, self.goals.x[gi], np.nan)
            gy = np.where(has_goal, self.goals.y[gi], np.nan)
        else:
            gx = gy = np.full(n, np.nan)
        theta, d_g, raw_speed = goal_terms(x, y, gx, gy, arr["vx"], arr["vy"], p.theta_wrap)
        v = raw_speed
        positions = ~self.resampler.use_source[code]
        if (p.median_window or 1) > 1 and positions.any():
            smooth = median_filter(
                raw_speed, p.median_window or 1, starts, trailing=p.resample == "hold"
            )
            v = np.where(positions, smooth, v)
        ids, _ = self.agents.arrays()
        kind_of, kinds = self.agents.kind_codes()
        cols: dict[str, Any] = {
            "t": (self.resampler.origin or 0.0) + arr["k"].astype(np.float64) * self.dt,
            "agent_id": coded(code, ids),
            "kind": coded(kind_of[code], kinds),
            "segment": arr["seg"].astype(np.int32, copy=False),
            "goal_id": goal_col,
            "goal_x": gx,
            "goal_y": gy,
            "x": x,
            "y": y,
            "vx": arr["vx"],
            "vy": arr["vy"],
            "theta_g": theta,
            "d_g": d_g,
            "v": v,
        }
        if p.scenario == "moving-obstacles":
            ob = arr["ob"]
            has_ob = ob >= 0
            ob_code = np.maximum(ob, 0)
            interacting = has_ob & (arr["ob_dist"] < p.eta0)
            cols.update(
                {
                    "obstacle_id": coded(ob_code, ids, has_ob),
                    "obstacle_kind": coded(kind_of[ob_code], kinds, has_ob),
                    "obstacle_dist": arr["ob_dist"],
                    "inside_vo": arr["inside"],
                    "d_op": arr["d_op"],
                    "d_bp": arr["d_bp"],
                    "risk": risk_from_terms(
                        p.risk, v, interacting, arr["d_op"], arr["d_bp"], arr["risk_sum"]
                    ),
                    "vo_apex_x": arr["apex_x"],
                    "vo_apex_y": arr["apex_y"],
                    "vo_left_x": arr["left_x"],
                    "vo_left_y": arr["left_y"],
                    "vo_right_x": arr["right_x"],
                    "vo_right_y": arr["right_y"],
                }
            )
        kept = np.ones(n, bool)
        if p.steps:
            values = np.column_stack([np.asarray(cols[name], np.float64) for name in p.variables])
            for a, b in itertools.pairwise([*starts.tolist(), n]):
                kept[a:b], rows = subsample_segment(values[a:b], cols["t"][a:b], p.steps, self.dt)
                for row in rows:
                    row["agent_id"] = str(ids[int(code[a])].as_py())
                    row["segment"] = int(arr["seg"][a])
                self.report.extend(rows)
        cols["kept"] = kept
        self.segments += len(starts)
        self._written = _mark(self._written, seg_code)
        return pa.table({f.name: cols[f.name] for f in self.schema}, schema=self.write_schema)

    def add(self, parts: list[Samples]) -> None:
        """Finish closed segments (whole segments, in any order over the parts) and queue
        their rows."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return
        # (code, k) order is (code, seg, k) order: segments are consecutive in time per agent
        key = np.concatenate([p["code"].astype(np.int64) << 40 | p["k"] for p in parts])
        if np.all(key[1:] > key[:-1]):
            arr: Mapping[str, np.ndarray] = Samples.concat(parts)
        else:  # each column joined and put in order (one column's temporaries at a time)
            order = np.argsort(key, kind="stable")
            arr = {name: np.concatenate([p[name] for p in parts])[order] for name in parts[0]}
        table = self.table(arr)
        self.rows += table.num_rows
        self.kept += int(np.count_nonzero(table.column("kept").to_numpy(zero_copy_only=False)))
        self._pending.append(table)
        self._pending_rows += table.num_rows
        if self._pending_rows >= self.file_rows:
            self._write()

    def _write(self) -> None:
        if not self._pending:
            return
        table = pa.concat_tables(self._pending)
        self._pending, self._pending_rows = [], 0
        path = self.folder / f"part-{self._files:05d}.parquet"
        self._files += 1
        while len(self._writes) > 1:  # at most two part files in memory at once
            self._writes.pop(0).result()
        self._writes.append(
            self._writer.submit(write_parquet, table, path, store_schema=False, **PARQUET_OPTIONS)
        )

    @property
    def agents_written(self) -> set[int]:
        """Codes of the agents with rows written."""
        return set(np.flatnonzero(self._written).tolist())

    @property
    def agents_with_goal(self) -> set[int]:
        """Codes of the agents with a goal in some row."""
        return set(np.flatnonzero(self._with_goal).tolist())

    def close(self) -> None:
        """Write the last part (an empty one when nothing was written, to keep the schema) and
        wait for every part file."""
        try:
            if not self._files and not self._pending:
                self._pending.append(self.write_schema.empty_table())
            self._write()
            while self._writes:
                self._writes.pop(0).result()
        finally:
            self._writer.shutdown()

    def abort(self) -> None:
        """Stop after a failure: drop queued part files, let a running one finish."""
        for fut in self._writes:
            fut.cancel()
        self._writes = []
        self._writer.shutdown()

    def report_table(self) -> pa.Table:
        """The per-window subsampling report."""
        cols = {f.name: [r[f.name] for r in self.report] for f in REPORT_SCHEMA}
        return pa.table(cols, schema=REPORT_SCHEMA)


def _mark(flags: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """``flags`` (grown as needed) with ``flags[codes]`` set."""
    if len(codes) == 0:
        return flags
    top = int(codes.max()) + 1
    if top > len(flags):
        flags = np.r_[flags, np.zeros(top - len(flags), bool)]
    flags[codes] = True
    return flags


def coded(codes: np.ndarray, values: pa.Array, valid: np.ndarray | None = None) -> pa.Array:
    """``values[codes]`` (nulls where not ``valid``) as a dictionary array over the values used.

    Parquet stores the string columns dictionary-encoded anyway; handing it the dictionary
    saves copying every row's string and hashing it again (the files read back as plain
    strings). The values must be distinct.
    """
    codes = codes.astype(np.int64, copy=False)
    used = np.zeros(len(values), bool)
    used[codes if valid is None else codes[valid]] = True
    local = (np.cumsum(used) - 1).astype(np.int32)
    indices = pa.array(
        local[codes] if len(values) else np.zeros(len(codes), np.int32),
        mask=None if valid is None else ~valid,
    )
    return pa.DictionaryArray.from_arrays(indices, values.filter(pa.array(used)))
