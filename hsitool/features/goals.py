"""Goals: reading them (log or CSV) and choosing each sample's current goal.

* :func:`hindsight_goals` is the authors' rule: scan the segment, append a goal each time the agent
  enters its radius (skipping a repeat of the last appended goal); the current goal at a step is
  the next goal of that sequence not yet reached (the goal being entered stays current on the
  entry step; after the last entry the last goal stays current). Needs the whole segment.
* :func:`online_goals` uses only the past: the goal best aligned with the agent's heading
  (displacement over the last ``heading_window`` seconds) among the goals other than the one it
  visited last; at low speed the previous choice is held. The visit memory carries across
  segments of the same agent.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError, not_a_file
from hsitool.features.jit import kernel
from hsitool.ingest.schema import GOAL_SCHEMA

__all__ = [
    "GoalSet",
    "OnlineState",
    "hindsight_goals",
    "hindsight_goals_segments",
    "inside_goal",
    "online_goals",
    "read_goal_csv",
]


@dataclass(frozen=True)
class GoalSet:
    """Goals as arrays (metres)."""

    ids: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray

    @classmethod
    def from_table(cls, table: pa.Table) -> GoalSet:
        return cls(
            ids=tuple(str(v) for v in table.column("goal_id").to_pylist()),
            x=np.asarray(table.column("x").to_numpy(), dtype=np.float64),
            y=np.asarray(table.column("y").to_numpy(), dtype=np.float64),
            radius=np.asarray(table.column("radius").to_numpy(), dtype=np.float64),
        )

    def to_table(self) -> pa.Table:
        return pa.table(
            {"goal_id": list(self.ids), "x": self.x, "y": self.y, "radius": self.radius},
            schema=GOAL_SCHEMA,
        )

    def __len__(self) -> int:
        return len(self.ids)


def read_goal_csv(path: str | Path) -> GoalSet:
    """Read goals from a CSV with a header naming ``id`` (or ``goal_id``), ``x``, ``y`` and
    optionally ``radius`` (metres; default 1.0)."""
    p = Path(path)
    if not p.is_file():
        raise not_a_file(p, "goals file")
    ids: list[str] = []
    xs: list[float] = []
    ys: list[float] = []
    rs: list[float] = []
    with open(p, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = [h.strip().lower() for h in next(reader, [])]
        id_col = "goal_id" if "goal_id" in header else "id"
        for need in (id_col, "x", "y"):
            if need not in header:
                raise InputError(p, f"goals CSV lacks a '{need}' column", line=1)
        col = {name: header.index(name) for name in header}
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            values: dict[str, float] = {}
            for name in ("x", "y", "radius"):
                if name not in col:
                    continue
                try:
                    values[name] = float(row[col[name]])
                except (IndexError, ValueError):
                    raise InputError(p, "not a number", line=lineno, field=name) from None
                if not math.isfinite(values[name]):
                    raise InputError(p, "not a finite number", line=lineno, field=name)
            radius = values.get("radius", 1.0)
            if radius <= 0:
                raise InputError(p, "radius must be > 0", line=lineno, field="radius")
            try:
                ids.append(row[col[id_col]].strip())
            except IndexError:
                raise InputError(p, "missing goal id", line=lineno, field=id_col) from None
            xs.append(values["x"])
            ys.append(values["y"])
            rs.append(radius)
    if not ids:
        raise InputError(p, "goals CSV has no goals")
    return GoalSet(tuple(ids), np.array(xs), np.array(ys), np.array(rs))


def inside_goal(x: np.ndarray, y: np.ndarray, goals: GoalSet) -> np.ndarray:
    """Index of the goal whose radius contains each point (nearest if several), -1 if none.

    "Nearest" is the smallest distance / radius, the first such goal on a tie.
    """
    out = np.full(len(x), -1, np.int64)
    best = np.full(len(x), np.inf)
    for j in range(len(goals)):
        r = goals.radius[j]
        dx, dy = x - goals.x[j], y - goals.y[j]
        # the box |dx|, |dy| < r holds every point within r (hypot >= max(|dx|, |dy|))
        near = np.flatnonzero((np.abs(dx) < r) & (np.abs(dy) < r))
        d = np.hypot(dx[near], dy[near])
        ratio = d / r
        better = (d < r) & (ratio < best[near])
        rows = near[better]
        best[rows] = ratio[better]
        out[rows] = j
    return out


def hindsight_goals(x: np.ndarray, y: np.ndarray, goals: GoalSet) -> np.ndarray:
    """The authors' hindsight current goal per sample (index into ``goals``, -1 when none)."""
    n = len(x)
    ins = inside_goal(x, y, goals)
    hit = np.flatnonzero(ins >= 0)
    if len(hit) == 0:
        return np.full(n, -1, np.int64)
    seq_goal = ins[hit]
    # entries: the first sample inside a goal differing from the last appended goal
    keep = np.ones(len(hit), bool)
    keep[1:] = seq_goal[1:] != seq_goal[:-1]
    entry_at = hit[keep]
    entry_goal = seq_goal[keep]
    # current goal at i: the first entry at or after i; after the last entry, the last goal
    pos = np.searchsorted(entry_at, np.arange(n), side="left")
    return entry_goal[np.minimum(pos, len(entry_at) - 1)]


def hindsight_goals_segments(
    x: np.ndarray, y: np.ndarray, starts: np.ndarray, goals: GoalSet
) -> np.ndarray:
    """:func:`hindsight_goals` for every segment of a concatenation at once (``starts``: first
    row of each segment, ascending from 0); one compiled pass (the array version took 3x as
    long in the features stage)."""
    out = np.full(len(x), -1, np.int64)
    if len(goals) and len(x):
        _hindsight_kernel(
            np.ascontiguousarray(x, np.float64),
            np.ascontiguousarray(y, np.float64),
            np.ascontiguousarray(starts, np.int64),
            np.ascontiguousarray(goals.x, np.float64),
            np.ascontiguousarray(goals.y, np.float64),
            np.ascontiguousarray(goals.radius, np.float64),
            out,
        )
    return out


@kernel
def _hindsight_kernel(
    x: np.ndarray,
    y: np.ndarray,
    starts: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    gr: np.ndarray,
    out: np.ndarray,
) -> None:
    n = len(x)
    inside = np.empty(n, np.int64)
    for s in range(len(starts)):
        a = starts[s]
        b = starts[s + 1] if s + 1 < len(starts) else n
        # inside_goal per sample, and the goal entries (a hit on a goal other than the last hit)
        last_hit, last_entry = -1, -1
        for i in range(a, b):
            best, j_best = np.inf, -1
            for j in range(len(gx)):
                dx, dy = x[i] - gx[j], y[i] - gy[j]
                if abs(dx) < gr[j] and abs(dy) < gr[j]:
                    d = np.sqrt(dx * dx + dy * dy)
                    if d < gr[j] and d / gr[j] < best:
                        best, j_best = d / gr[j], j
            inside[i] = -1
            if j_best >= 0:
                if j_best != last_hit:
                    inside[i] = j_best  # an entry
                    last_entry = j_best
                last_hit = j_best
        # current goal: the next entry's goal; after the segment's last entry, that goal
        nxt = last_entry
        for i in range(b - 1, a - 1, -1):
            if inside[i] >= 0:
                nxt = inside[i]
            out[i] = nxt


@dataclass
class OnlineState:
    """What the online goal rule remembers about an agent between segments."""

    last_visited: int = -1
    current: int = -1


def online_goals(
    x: np.ndarray,
    y: np.ndarray,
    goals: GoalSet,
    state: OnlineState,
    *,
    dt: float,
    heading_window: float,
    min_speed: float,
) -> np.ndarray:
    """Online current goal per sample (uses only samples at or before each step)."""
    n = len(x)
    if len(goals) == 0 or n == 0:
        return np.full(n, -1, np.int64)
    ins = inside_goal(x, y, goals)
    # last visited goal at each step (forward fill, seeded by the carried state)
    marks = np.where(ins >= 0, np.arange(n), -1)
    last_idx = np.maximum.accumulate(marks)
    visited = np.where(last_idx >= 0, ins[np.maximum(last_idx, 0)], state.last_visited)
    lag = max(1, round(heading_window / dt))
    back = np.maximum(np.arange(n) - lag, 0)
    hx, hy = x - x[back], y - y[back]
    span = np.maximum(np.arange(n) - back, 1) * dt
    moving = np.hypot(hx, hy) / span >= min_speed
    gx = goals.x[None, :] - x[:, None]
    gy = goals.y[None, :] - y[:, None]
    cos = (gx * hx[:, None] + gy * hy[:, None]) / np.maximum(
        np.hypot(gx, gy) * np.hypot(hx, hy)[:, None], 1e-12
    )
    cols = np.arange(len(goals))[None, :]
    if len(goals) > 1:
        cos = np.where(cols == visited[:, None], -np.inf, cos)
    choice = np.argmax(cos, axis=1)
    # hold the previous choice while (nearly) standing still
    marks = np.where(moving, np.arange(n), -1)
    last_move = np.maximum.accumulate(marks)
    held = np.where(last_move >= 0, choice[np.maximum(last_move, 0)], state.current)
    if state.current < 0:
        # nothing chosen yet: until the first move, take the nearest non-visited goal
        d = np.hypot(gx, gy)
        if len(goals) > 1:
            d = np.where(cols == visited[:, None], np.inf, d)
        held = np.where(held < 0, np.argmin(d, axis=1), held)
    state.last_visited = int(visited[-1])
    state.current = int(held[-1])
    return held.astype(np.int64)
