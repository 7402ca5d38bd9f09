"""Streaming resampling of every agent's track onto one regular time grid.

The grid is ``t_k = t_0 + k * dt`` (k integer, t_0 the log's first time stamp), shared by all
agents so that time steps line up across agents (a log already sampled at the rate is not
interpolated at all). Between two consecutive observations of an agent at most ``max_gap`` apart
the position is interpolated linearly; a longer gap ends the segment (never interpolated across)
and the next observation starts a new one. A segment is also cut every ``max_segment`` samples so
that no per-agent buffer grows without bound. All of it is vectorised over a whole chunk; the only
state carried from chunk to chunk is one observation and a few counters per agent, so the output
does not depend on how the input is chunked.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BASE_DTYPE",
    "SAMPLE_DTYPE",
    "Resampler",
    "blank_sample",
    "concat_rows",
    "take_rows",
    "with_obstacle_fields",
]

#: One resampled agent state, with the cross-agent (obstacle / VO) fields filled in later.
SAMPLE_DTYPE = np.dtype(
    [
        ("code", "<i4"),  # agent index (order of first appearance)
        ("k", "<i8"),  # grid index: t = origin + k * dt
        ("seg", "<i4"),  # segment number of the agent
        ("x", "<f8"),
        ("y", "<f8"),
        ("vx", "<f8"),
        ("vy", "<f8"),
        ("ob", "<i4"),  # closest obstacle's code, -1 when none within range
        ("ob_dist", "<f8"),
        ("inside", "?"),
        ("d_op", "<f8"),
        ("d_bp", "<f8"),
        ("apex_x", "<f8"),
        ("apex_y", "<f8"),
        ("left_x", "<f8"),
        ("left_y", "<f8"),
        ("right_x", "<f8"),
        ("right_y", "<f8"),
        ("risk_sum", "<f8"),  # sim-code: sum over obstacles within eta0 of exp(d_op + d_bp)
    ],
    align=True,  # aligned fields: faster strided access
)

#: The same without the obstacle fields (human-goal scenario).
BASE_DTYPE = np.dtype(
    [(n, SAMPLE_DTYPE[n]) for n in ("code", "k", "seg", "x", "y", "vx", "vy")], align=True
)

#: Fields :meth:`Resampler.push` sets itself; the others start from :func:`blank_sample`.
_PUSHED = ("code", "k", "seg", "x", "y", "vx", "vy")

_TOL = 1e-9


def blank_sample(dtype: np.dtype) -> np.ndarray:
    """A 0-d record with the "nothing known yet" values: no obstacle, NaN geometry, 0 terms."""
    rec = np.zeros((), dtype)
    for name in dtype.names or ():
        if name == "ob":
            rec[name] = -1
        elif dtype[name] == np.float64 and name not in (
            "x",
            "y",
            "vx",
            "vy",
            "d_op",
            "d_bp",
            "risk_sum",
        ):
            rec[name] = np.nan
    return rec


def take_rows(arr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``arr[rows]`` for a structured array (index or boolean ``rows``), copied as raw records:
    NumPy's field-wise copy of structured items is ~10x slower."""
    if rows.dtype == np.bool_:
        rows = np.flatnonzero(rows)
    out: np.ndarray = arr.take(rows)
    return out


def concat_rows(parts: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate(parts)`` for structured arrays of one dtype, as raw records."""
    if len(parts) == 1:
        return parts[0]
    dtype = parts[0].dtype
    raw = np.dtype((np.void, dtype.itemsize))
    out: np.ndarray = np.concatenate([p.view(raw) for p in parts]).view(dtype)
    return out


def with_obstacle_fields(samples: np.ndarray) -> np.ndarray:
    """``samples`` (BASE_DTYPE) as SAMPLE_DTYPE rows with the obstacle fields blank."""
    out = np.empty(len(samples), SAMPLE_DTYPE)
    blank = blank_sample(SAMPLE_DTYPE)
    have = set(samples.dtype.names or ())
    for name in SAMPLE_DTYPE.names or ():
        out[name] = samples[name] if name in have else blank[name]
    return out


def _group_starts(code: np.ndarray) -> np.ndarray:
    """Boolean mask: True where a run of equal ``code`` values starts."""
    out = np.ones(len(code), dtype=bool)
    out[1:] = code[1:] != code[:-1]
    return out


def _cumsum_in_groups(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Inclusive cumulative sum of ``values`` restarting at every group start."""
    c = np.cumsum(values)
    idx = np.flatnonzero(starts)
    before = np.zeros(len(values), dtype=c.dtype)
    if len(idx):
        offsets = c[idx] - values[idx]
        sizes = np.diff(np.r_[idx, len(values)])
        before = np.repeat(offsets, sizes)
    return c - before


class Resampler:
    """Turn time-ordered raw agent states into regular-grid samples, chunk by chunk."""

    def __init__(
        self,
        dt: float,
        max_gap: float,
        max_segment: int,
        n_agents: int = 0,
        *,
        obstacles: bool = True,
    ) -> None:
        self.dt = float(dt)
        self.dtype = SAMPLE_DTYPE if obstacles else BASE_DTYPE
        self._blank = blank_sample(self.dtype)
        self.origin: float | None = None  # grid origin: the first time stamp pushed
        self.max_gap = float(max_gap)
        self.max_segment = int(max_segment)
        self.isolated = 0  # observations that formed a segment of their own (no grid sample)
        n = 0
        self.has_carry = np.zeros(n, bool)
        self.last_t = np.zeros(n)
        self.last = np.zeros((n, 4))  # x, y, vx, vy of the carried observation
        self.carry_start = np.zeros(n, bool)
        self.carry_gapseg = np.zeros(n, np.int64)
        self.s_gapseg = np.zeros(n, np.int64)  # gap-segment of the agent's last sample
        self.s_pos = np.zeros(n, np.int64)  # its position within that gap-segment
        self.s_seg = np.zeros(n, np.int64)  # its segment number (-1: no sample yet)
        self.use_source = np.zeros(n, bool)  # per agent: velocity from the source columns
        self._grow(n_agents)

    def _grow(self, n: int) -> None:
        old = len(self.has_carry)
        if n <= old:
            return
        extra = n - old
        self.has_carry = np.r_[self.has_carry, np.zeros(extra, bool)]
        self.last_t = np.r_[self.last_t, np.zeros(extra)]
        self.last = np.vstack([self.last, np.zeros((extra, 4))])
        self.carry_start = np.r_[self.carry_start, np.zeros(extra, bool)]
        self.carry_gapseg = np.r_[self.carry_gapseg, np.full(extra, -1, np.int64)]
        self.s_gapseg = np.r_[self.s_gapseg, np.full(extra, -1, np.int64)]
        self.s_pos = np.r_[self.s_pos, np.zeros(extra, np.int64)]
        self.s_seg = np.r_[self.s_seg, np.full(extra, -1, np.int64)]
        self.use_source = np.r_[self.use_source, np.zeros(extra, bool)]

    def set_source_mode(self, codes: np.ndarray, use_source: np.ndarray) -> None:
        """Fix, for agents seen for the first time, whether their velocity comes from the source."""
        self._grow(int(codes.max()) + 1 if len(codes) else 0)
        self.use_source[codes] = use_source

    def push(
        self,
        code: np.ndarray,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        vx: np.ndarray,
        vy: np.ndarray,
    ) -> np.ndarray:
        """Add one chunk of raw states (time-ordered, whole time steps); return new samples.

        Samples come sorted by (code, k); only the cross-agent fields are left unset.
        """
        if len(code) == 0:
            return np.empty(0, self.dtype)
        if self.origin is None:
            self.origin = float(t[0])
        t = t - self.origin
        self._grow(int(code.max()) + 1)
        # the carried last observation of each agent present in this chunk, then the chunk
        present = np.flatnonzero(np.bincount(code, minlength=len(self.has_carry)))
        carried = present[self.has_carry[present]]
        n_obs = len(carried) + len(code)
        all_code = np.empty(n_obs, np.int64)
        all_code[: len(carried)], all_code[len(carried) :] = carried, code
        # stable sort by agent: carried observation first, then the chunk's rows in time order
        order = np.argsort(all_code, kind="stable")
        all_code = all_code[order]
        is_carry = order < len(carried)
        last = self.last[carried]
        all_t = np.r_[self.last_t[carried], t][order]
        vals = [np.r_[last[:, j], col][order] for j, col in enumerate((x, y, vx, vy))]
        first = _group_starts(all_code)

        dt_obs = np.zeros(n_obs)
        dt_obs[1:] = all_t[1:] - all_t[:-1]
        gap = ~first & (dt_obs > self.max_gap * (1 + 1e-9))
        start = gap.copy()
        start[first & ~is_carry] = True  # an agent's first observation ever
        start[is_carry] = self.carry_start[all_code[is_carry]]
        base = np.where(
            first & is_carry, self.carry_gapseg[all_code], np.where(first, -1, 0)
        ).astype(np.int64)
        counted = np.where(is_carry, 0, start.astype(np.int64))
        gapseg = _cumsum_in_groups(base + counted, first)

        # isolated observations: a segment start followed directly by a gap
        self.isolated += int(np.count_nonzero(gap[1:] & start[:-1]))

        # intervals (i-1, i] within an agent and without a gap
        iv = np.flatnonzero(~first & ~gap)
        t1, t2 = all_t[iv - 1], all_t[iv]
        inclusive = start[iv - 1]
        kf1, kf2 = t1 / self.dt, t2 / self.dt
        kl = np.where(inclusive, np.ceil(kf1 - _TOL), np.floor(kf1 + _TOL) + 1).astype(np.int64)
        kh = np.floor(kf2 + _TOL).astype(np.int64)
        count = np.clip(kh - kl + 1, 0, None)
        total = int(count.sum())
        out = np.empty(total, self.dtype)
        for name in self.dtype.names or ():
            if name not in _PUSHED:
                out[name] = self._blank[name]
        span_iv = t2 - t1
        if total == len(iv) and np.all(count == 1) and np.all(np.abs(kh - kf2) < 1e-6):
            # already on the grid (the usual case at the source rate): one sample per interval,
            # at its end observation; no interpolation needed (same result as below)
            end, k, span = iv, kh, span_iv
            a = [v[end - 1] for v in vals[:2]]  # (the start velocity is not needed)
            b = [v[end] for v in vals]
            got = b
        else:
            rep = np.repeat(np.arange(len(iv)), count)
            offs = np.cumsum(count) - count
            k = kl[rep] + (np.arange(total) - offs[rep])
            end = iv[rep]
            span = span_iv[rep]
            frac = np.clip((k * self.dt - all_t[end - 1]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
            frac[np.abs(k - kf2[rep]) < 1e-6] = 1.0  # on an observation: take it exactly
            a = [v[end - 1] for v in vals]
            b = [v[end] for v in vals]
            at_end = frac >= 1.0
            got = [np.where(at_end, bj, aj + frac * (bj - aj)) for aj, bj in zip(a, b, strict=True)]
        inv = np.where(span > 0, span, np.inf)
        slope_x, slope_y = (b[0] - a[0]) / inv, (b[1] - a[1]) / inv
        scode = all_code[end]
        use_src = self.use_source[scode] & np.isfinite(got[2]) & np.isfinite(got[3])
        sgap = gapseg[end]

        # segment numbers: a new one at each gap-segment and every max_segment samples
        sfirst = _group_starts(scode)
        run_start = sfirst.copy()
        run_start[1:] |= sgap[1:] != sgap[:-1]
        carried_run = sfirst & (self.s_gapseg[scode] == sgap)
        run_base = np.where(carried_run, self.s_pos[scode] + 1, 0)
        spos = _cumsum_in_groups(np.ones(total, np.int64), run_start) - 1
        if total:
            run_idx = np.flatnonzero(run_start)
            spos += np.repeat(run_base[run_idx], np.diff(np.r_[run_idx, total]))
        new_seg = (spos % self.max_segment) == 0
        seg_base = np.where(sfirst, self.s_seg[scode], 0)
        seg = _cumsum_in_groups(seg_base + new_seg.astype(np.int64), sfirst)

        out["code"], out["k"], out["seg"] = scode, k, seg
        out["x"], out["y"] = got[0], got[1]
        out["vx"] = np.where(use_src, got[2], slope_x)
        out["vy"] = np.where(use_src, got[3], slope_y)

        # carry: last observation of each agent, and its last sample's counters
        last_obs = np.r_[np.flatnonzero(first)[1:] - 1, n_obs - 1]
        lc = all_code[last_obs]
        self.has_carry[lc] = True
        self.last_t[lc] = all_t[last_obs]
        self.last[lc] = np.column_stack([v[last_obs] for v in vals])
        self.carry_start[lc] = start[last_obs]
        self.carry_gapseg[lc] = gapseg[last_obs]
        if total:
            last_s = np.r_[np.flatnonzero(sfirst)[1:] - 1, total - 1]
            ls = scode[last_s]
            self.s_gapseg[ls] = sgap[last_s]
            self.s_pos[ls] = spos[last_s]
            self.s_seg[ls] = seg[last_s]
        return out

    def open_segment(self, codes: np.ndarray, t_read: float) -> np.ndarray:
        """The segment of each agent that may still get samples (-1 when all are closed)."""
        codes = codes.astype(np.int64)
        if len(codes):
            self._grow(int(codes.max()) + 1)
        alive = (
            self.has_carry[codes]
            & (self.carry_gapseg[codes] == self.s_gapseg[codes])
            & (self.last_t[codes] + self.max_gap * (1 + 1e-9) >= t_read - (self.origin or 0.0))
        )
        return np.where(alive, self.s_seg[codes], -1)

    def finish(self) -> None:
        """Count carried observations that never produced a sample (isolated)."""
        self.isolated += int(np.count_nonzero(self.has_carry & self.carry_start))
