"""Feature time series, the selected agent's current goal and velocity-obstacle cones.

Everything here is sent column-wise: one ``send_columns`` call per agent and entity. Rows that
carry nothing (a segment break, a NaN value, the end of an interaction, no current goal) are
empty rows (partition length 0), so plots show gaps and the 2D view stops drawing the item.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterator
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.viz.style import (
    GOAL_CURRENT_COLOUR,
    VO_INSIDE_COLOUR,
    VO_OUTSIDE_COLOUR,
    TimeAxis,
    entity,
)

__all__ = ["SERIES_VARIABLES", "VO_COLUMNS", "iter_agents", "log_features"]

log = logging.getLogger(__name__)

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
BOOL = npt.NDArray[np.bool_]

#: Feature columns plotted under ``series/<agent>/<var>``, when present.
SERIES_VARIABLES = ("theta_g", "d_g", "v", "risk")
VO_COLUMNS = ("vo_apex_x", "vo_apex_y", "vo_left_x", "vo_left_y", "vo_right_x", "vo_right_y")


def iter_agents(table: pa.Table) -> Iterator[tuple[str, pa.Table]]:
    """Yield ``(agent_id, rows)`` of a table sorted by agent (as ``load_features`` returns)."""
    if table.num_rows == 0:
        return
    agent = table.column("agent_id").combine_chunks()
    changed = pc.not_equal(agent.slice(1), agent.slice(0, len(agent) - 1))
    cuts = np.flatnonzero(changed.to_numpy(zero_copy_only=False)) + 1
    bounds = [0, *cuts.tolist(), table.num_rows]
    for a, b in itertools.pairwise(bounds):
        yield str(agent[a].as_py()), table.slice(a, b - a)


def _f64(rows: pa.Table, name: str) -> F64:
    col = rows.column(name)
    return np.asarray(pc.fill_null(col, np.nan).to_numpy(), dtype=np.float64)


def _bool(rows: pa.Table, name: str) -> BOOL:
    return np.asarray(pc.fill_null(rows.column(name), False).to_numpy(), dtype=bool)


class _Rows:
    """One agent's feature rows with an empty break row between consecutive segments."""

    def __init__(self, axis: TimeAxis, rows: pa.Table) -> None:
        t = _f64(rows, "t")
        seg = rows.column("segment").to_numpy()
        cut = np.flatnonzero(np.diff(seg) != 0) + 1
        self.n = len(t)
        self.data_pos = np.arange(self.n) + np.searchsorted(cut, np.arange(self.n), side="right")
        total = self.n + len(cut)
        self.times = np.empty(total)
        self.times[self.data_pos] = t
        brk = np.ones(total, dtype=bool)
        brk[self.data_pos] = False
        self.break_pos = np.flatnonzero(brk)
        self.times[self.break_pos] = 0.5 * (t[cut - 1] + t[cut])
        self.samples = axis.samples_of(self.times)
        self.axis = axis
        self.t = t

    def lengths(self, present: BOOL) -> I64:
        """Partition lengths: 1 where a data row is present, 0 on break rows and absent rows."""
        out = np.zeros(len(self.times), dtype=np.int64)
        out[self.data_pos[present]] = 1
        return out

    def indexes(self, keep: BOOL | None = None) -> list[object]:
        if keep is None:
            return self.axis.columns(self.times, self.samples)
        return self.axis.columns(self.times[keep], self.samples[keep])

    def runs(self, active: BOOL) -> BOOL:
        """Rows to send for an on/off item: active rows plus the first row after each run."""
        keep = np.zeros(len(self.times), dtype=bool)
        keep[self.data_pos[active]] = True
        full_active = keep.copy()
        # the row right after an active row (data or break row) ends the run
        after = np.r_[False, full_active[:-1]] & ~full_active
        out: BOOL = keep | after
        return out


def log_features(
    rec: Any,
    axis: TimeAxis,
    table: pa.Table,
    *,
    colours: dict[str, tuple[int, int, int]],
    focus: str | None,
    goal_radius: dict[str, float] | None = None,
) -> dict[str, int]:
    """Log series for every agent of ``table``, VO cones, and the focus agent's current goal.

    Returns the number of feature rows per agent.
    """
    import rerun as rr

    names = set(table.column_names)
    variables = [v for v in SERIES_VARIABLES if v in names]
    has_vo = all(c in names for c in VO_COLUMNS)
    subsampled = "kept" in names and not pc.all(pc.fill_null(table.column("kept"), False)).as_py()
    counts: dict[str, int] = {}
    for aid, rows in iter_agents(table):
        r = _Rows(axis, rows)
        counts[aid] = r.n
        colour = colours.get(aid, (200, 200, 200))
        kept = _bool(rows, "kept") if "kept" in names else np.ones(r.n, dtype=bool)
        for var in variables:
            vals = _f64(rows, var)
            ok = np.isfinite(vals)
            if not ok.any():  # nothing to plot (e.g. no goal: no theta_g); never an empty chunk
                continue
            path = entity("series", aid, var)
            rec.send_columns(
                path,
                indexes=r.indexes(),
                columns=rr.Scalars.columns(scalars=vals[ok]).partition(r.lengths(ok)),
                strict=True,
            )
            rec.log(
                path,
                rr.SeriesLines(colors=[colour], names=[aid], widths=[1.5]),
                static=True,
                strict=True,
            )
            if subsampled and (ok & kept).any():
                mark = ok & kept
                keep = np.zeros(len(r.times), dtype=bool)
                keep[r.data_pos[mark]] = True
                kpath = entity("series", aid, var, "kept")
                rec.send_columns(
                    kpath,
                    indexes=r.indexes(keep),
                    columns=rr.Scalars.columns(scalars=vals[mark]),
                    strict=True,
                )
                rec.log(
                    kpath,
                    rr.SeriesPoints(
                        colors=[colour], names=[aid], markers=["circle"], marker_sizes=[2.5]
                    ),
                    static=True,
                    strict=True,
                )
        if has_vo:
            _log_vo(rr, rec, r, aid, rows, names)
        if aid == focus and {"goal_x", "goal_y", "x", "y"} <= names:
            _log_current_goal(rr, rec, r, rows, goal_radius or {})
    return counts


def _ring(cx: F64, cy: F64, radius: F64, n: int = 33) -> npt.NDArray[np.float64]:
    """Closed circles (rows, n, 2) around the given centres."""
    ang = np.linspace(0.0, 2 * np.pi, n)
    return np.stack(
        [cx[:, None] + radius[:, None] * np.cos(ang), cy[:, None] + radius[:, None] * np.sin(ang)],
        axis=2,
    )


def _log_current_goal(
    rr: Any, rec: Any, r: _Rows, rows: pa.Table, goal_radius: dict[str, float]
) -> None:
    """``world/goal_current``: a ring around the focus agent's goal (sent when it changes) and
    ``world/goal_current/link``: a line from the agent to that goal (every row)."""
    gx, gy = _f64(rows, "goal_x"), _f64(rows, "goal_y")
    x, y = _f64(rows, "x"), _f64(rows, "y")
    active = np.isfinite(gx) & np.isfinite(gy)
    if not active.any():
        return
    keep = r.runs(active)
    lengths = r.lengths(active)[keep]
    link = np.stack(
        [np.column_stack([x[active], y[active]]), np.column_stack([gx[active], gy[active]])], axis=1
    )
    rec.send_columns(
        "world/goal_current/link",
        indexes=r.indexes(keep),
        columns=rr.LineStrips2D.columns(strips=link).partition(lengths),
        strict=True,
    )
    rec.log(
        "world/goal_current/link",
        rr.LineStrips2D.from_fields(
            colors=[(*GOAL_CURRENT_COLOUR[:3], 140)], radii=[0.02], draw_order=34.0
        ),
        static=True,
        strict=True,
    )
    # the ring: one row per change of goal (position) or of presence
    full_gx = np.full(len(r.times), np.nan)
    full_gy = np.full(len(r.times), np.nan)
    full_gx[r.data_pos] = gx
    full_gy[r.data_pos] = gy
    same = np.r_[False, (full_gx[1:] == full_gx[:-1]) & (full_gy[1:] == full_gy[:-1])]
    gone = ~np.isfinite(full_gx)
    change = ~same & ~(gone & np.r_[True, gone[:-1]])
    on = change & ~gone
    ids = rows.column("goal_id").to_pylist() if "goal_id" in rows.column_names else [None] * r.n
    full_id: list[str | None] = [None] * len(r.times)
    for pos, gid in zip(r.data_pos.tolist(), ids, strict=True):
        full_id[pos] = gid
    radius = np.array([goal_radius.get(str(full_id[i]), 0.5) for i in np.flatnonzero(on)])
    rings = _ring(full_gx[on], full_gy[on], radius)
    rec.send_columns(
        "world/goal_current",
        indexes=r.axis.columns(r.times[change], r.samples[change]),
        columns=rr.LineStrips2D.columns(strips=rings).partition(on[change].astype(np.int64)),
        strict=True,
    )
    rec.log(
        "world/goal_current",
        rr.LineStrips2D.from_fields(colors=[GOAL_CURRENT_COLOUR], radii=[0.06], draw_order=36.0),
        static=True,
        strict=True,
    )


def _log_vo(rr: Any, rec: Any, r: _Rows, aid: str, rows: pa.Table, names: set[str]) -> None:
    c = {n: _f64(rows, n) for n in VO_COLUMNS}
    active = (
        np.isfinite(c["vo_apex_x"]) & np.isfinite(c["vo_left_x"]) & np.isfinite(c["vo_right_x"])
    )
    if not active.any():
        return
    keep = r.runs(active)
    lengths = r.lengths(active)[keep]
    dist = _f64(rows, "obstacle_dist")[active] if "obstacle_dist" in names else None
    reach = np.full(int(active.sum()), 3.0) if dist is None else dist * 1.25 + 0.5
    reach = np.where(np.isfinite(reach), np.clip(reach, 0.5, 15.0), 3.0)
    apex = np.column_stack([c["vo_apex_x"][active], c["vo_apex_y"][active]])
    left = apex + reach[:, None] * np.column_stack([c["vo_left_x"][active], c["vo_left_y"][active]])
    right = apex + reach[:, None] * np.column_stack(
        [c["vo_right_x"][active], c["vo_right_y"][active]]
    )
    cone = np.stack([apex, left, right, apex], axis=1)
    inside = _bool(rows, "inside_vo")[active] if "inside_vo" in names else np.zeros(len(apex), bool)
    colours = np.where(inside[:, None], VO_INSIDE_COLOUR, VO_OUTSIDE_COLOUR).astype(np.uint8)
    labels = None
    if "risk" in names:
        risk = _f64(rows, "risk")[active]
        labels = [f"risk {v:.2f}" if np.isfinite(v) else "risk -" for v in risk.tolist()]
    path = entity("world", "vo", aid)
    rec.send_columns(
        path,
        indexes=r.indexes(keep),
        columns=rr.LineStrips2D.columns(strips=cone, colors=colours, labels=labels).partition(
            lengths
        ),
        strict=True,
    )
    rec.log(path, rr.LineStrips2D.from_fields(radii=[0.03], draw_order=25.0), static=True)
    have_v = {"vx", "vy", "x", "y"} <= names
    if have_v:
        origin = np.column_stack([_f64(rows, "x")[active], _f64(rows, "y")[active]])
        vec = np.column_stack([_f64(rows, "vx")[active], _f64(rows, "vy")[active]])
        vec = np.where(np.isfinite(vec), vec, 0.0)
        rec.send_columns(
            entity("world", "vo", aid, "velocity"),
            indexes=r.indexes(keep),
            columns=rr.Arrows2D.columns(origins=origin, vectors=vec, colors=colours).partition(
                lengths
            ),
            strict=True,
        )
        rec.log(
            entity("world", "vo", aid, "velocity"),
            rr.Arrows2D.from_fields(radii=[0.04], draw_order=45.0),
            static=True,
            strict=True,
        )
