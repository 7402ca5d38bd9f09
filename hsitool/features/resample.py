"""Streaming resampling of every agent's track onto one regular time grid.

The grid is ``t_k = t_0 + k * dt`` (k integer, t_0 the log's first time stamp), shared by all
agents so that time steps line up across agents (a log already sampled at the rate is taken as
it is). Between two consecutive observations of an agent at most ``max_gap`` apart a grid point
gets, by ``mode``:

- ``hold`` (default, causal): the last observation at or before it (zero-order hold), with the
  velocity of the interval that *ended* at that observation (the backward slope, or the
  source's velocity of that observation). A sample at ``t`` depends on observations at or before
  ``t`` only. The first interval of a gap-segment gives no held samples (no backward slope yet):
  a segment starts at its second observation (or at the first grid point on it).
- ``interpolate`` (the former default): linear interpolation between the two observations
  around it, the velocity their slope. A grid point between observations then depends on the
  *next* observation: a look-ahead of up to one sampling step.

A longer gap ends the segment (never bridged) and the next observation starts a new one. A
segment is also cut every ``max_segment`` samples so that no per-agent buffer grows without
bound. One compiled pass per chunk visits each agent's rows in time order
(:mod:`hsitool.features.jit`; the NumPy array program it replaced took 0.39 s per million rows,
several passes over temporaries); the only state carried from chunk to chunk is one observation,
its backward slope and a few counters per agent, so the output does not depend on how the input
is chunked.
"""

from __future__ import annotations

import numpy as np

from hsitool.features.jit import kernel
from hsitool.features.params import RESAMPLE_MODES
from hsitool.features.samples import Samples

__all__ = ["RESAMPLE_MODES", "Resampler"]

_TOL = 1e-9


@kernel
def _count_samples(
    code: np.ndarray,
    t: np.ndarray,
    grid: tuple[float, float, bool],
    has_carry: np.ndarray,
    last_t: np.ndarray,
    carry_start: np.ndarray,
) -> int:
    """How many samples :func:`_resample_kernel` will make of these rows (the state arrays are
    not changed), so that its output is allocated once. ``grid``: dt, the gap bound, hold."""
    dt, gap, hold = grid
    seen, prev_t, prev_start = has_carry.copy(), last_t.copy(), carry_start.copy()
    total = 0
    for i in range(len(code)):
        c = code[i]
        ti = t[i]
        if seen[c] and ti - prev_t[c] <= gap:
            # the same points as _resample_kernel's interval (see there)
            kf1, kf2 = prev_t[c] / dt, ti / dt
            kl = int(np.ceil(kf1 - _TOL)) if prev_start[c] else int(np.floor(kf1 + _TOL)) + 1
            kh = int(np.floor(kf2 + _TOL))
            if hold and prev_start[c]:
                kl = max(kl, int(np.ceil(kf2 - _TOL)))
            total += max(kh - kl + 1, 0)
            prev_start[c] = False
        else:
            prev_start[c] = True
        seen[c] = True
        prev_t[c] = ti
    return total


@kernel
def _resample_kernel(
    rows: tuple[np.ndarray, ...],
    grid: tuple[float, float, int, bool],
    state: tuple[np.ndarray, ...],
    out: tuple[np.ndarray, ...],
) -> int:
    """Rows (time-ordered, ``t`` relative to the origin) taken in order, each against its agent's
    carried observation; writes the samples into the columns ``out`` (code, k, seg, x, y, vx,
    vy; of the length :func:`_count_samples` gave) sorted by (code, k) and returns the number
    of isolated observations. Updates the per-agent state arrays in place. Rows are read
    sequentially and the samples put in agent order by a counting sort at the end (visiting
    the rows agent by agent instead is ~3x slower: strided reads).

    ``rows``: code, t, x, y, vx, vy; ``grid``: dt, the gap bound, max_segment, hold; ``state``:
    the :class:`Resampler`'s per-agent arrays in :meth:`Resampler.state` order. Returns the
    number of observations whose gap-segment gave no sample (closed by a gap in this chunk)."""
    code, t, x, y, vx, vy = rows
    dt, gap, max_segment, hold = grid
    (
        has_carry,
        last_t,
        last,
        carry_start,
        carry_gapseg,
        s_gapseg,
        s_pos,
        s_seg,
        use_source,
        slope,
        gap_obs,
    ) = state
    out_code, out_k, out_seg, out_x, out_y, out_vx, out_vy = out
    total = len(out_code)
    o_code = np.empty(total, np.int32)
    o_k = np.empty(total, np.int64)
    o_seg = np.empty(total, np.int32)
    o_v = np.empty((total, 4), np.float64)
    n = 0
    isolated = 0
    for i in range(len(code)):
        c = code[i]
        ti = t[i]
        b0, b1, b2, b3 = x[i], y[i], vx[i], vy[i]
        if not has_carry[c] or ti - last_t[c] > gap:
            if has_carry[c] and s_gapseg[c] != carry_gapseg[c]:
                isolated += gap_obs[c]  # the closed gap-segment gave no sample
            start = True
            g = carry_gapseg[c] + 1
            gap_obs[c] = 1
        else:
            start = False
            g = carry_gapseg[c]
            gap_obs[c] += 1
            t1 = last_t[c]
            a0, a1, a2, a3 = last[c, 0], last[c, 1], last[c, 2], last[c, 3]
            kf1, kf2 = t1 / dt, ti / dt
            # grid points (t1, ti], or [t1, ti] when the interval starts the gap-segment; in
            # hold mode the first interval gives only a point on ti (no backward slope at t1)
            inclusive = carry_start[c]
            kl = int(np.ceil(kf1 - _TOL)) if inclusive else int(np.floor(kf1 + _TOL)) + 1
            kh = int(np.floor(kf2 + _TOL))
            if hold and inclusive:
                kl = max(kl, int(np.ceil(kf2 - _TOL)))
            span = ti - t1
            inv = span if span > 0 else np.inf
            slope_x, slope_y = (b0 - a0) / inv, (b1 - a1) / inv
            for kk in range(kl, kh + 1):
                if abs(kk - kf2) < 1e-6:  # on an observation: take it exactly
                    frac = 1.0
                else:
                    frac = (kk * dt - t1) / (span if span > 0 else 1.0)
                    frac = min(max(frac, 0.0), 1.0)
                if frac >= 1.0:
                    g0, g1, g2, g3 = b0, b1, b2, b3
                    h_x, h_y = slope_x, slope_y
                elif hold:  # the last observation and the slope that ended there
                    g0, g1, g2, g3 = a0, a1, a2, a3
                    h_x, h_y = slope[c, 0], slope[c, 1]
                else:
                    g0 = a0 + frac * (b0 - a0)
                    g1 = a1 + frac * (b1 - a1)
                    g2 = a2 + frac * (b2 - a2)
                    g3 = a3 + frac * (b3 - a3)
                    h_x, h_y = slope_x, slope_y
                if not (use_source[c] and np.isfinite(g2) and np.isfinite(g3)):
                    g2, g3 = h_x, h_y
                # segment numbers: a new one at each gap-segment and every max_segment samples
                pos = s_pos[c] + 1 if s_gapseg[c] == g else 0
                seg = s_seg[c] + (1 if pos % max_segment == 0 else 0)
                s_gapseg[c], s_pos[c], s_seg[c] = g, pos, seg
                o_code[n], o_k[n], o_seg[n] = c, kk, seg
                o_v[n, 0], o_v[n, 1], o_v[n, 2], o_v[n, 3] = g0, g1, g2, g3
                n += 1
            slope[c, 0], slope[c, 1] = slope_x, slope_y
        has_carry[c] = True
        last_t[c] = ti
        last[c, 0], last[c, 1], last[c, 2], last[c, 3] = b0, b1, b2, b3
        carry_start[c] = start
        carry_gapseg[c] = g
    # counting sort by agent (stable: time order within an agent)
    start_of = np.zeros(len(has_carry) + 1, np.int64)
    for j in range(n):
        start_of[o_code[j] + 1] += 1
    for c in range(len(has_carry)):
        start_of[c + 1] += start_of[c]
    for j in range(n):
        d = start_of[o_code[j]]
        start_of[o_code[j]] = d + 1
        out_code[d], out_k[d], out_seg[d] = o_code[j], o_k[j], o_seg[j]
        out_x[d], out_y[d], out_vx[d], out_vy[d] = o_v[j, 0], o_v[j, 1], o_v[j, 2], o_v[j, 3]
    return isolated


class Resampler:
    """Turn time-ordered raw agent states into regular-grid samples, chunk by chunk."""

    def __init__(
        self,
        dt: float,
        max_gap: float,
        max_segment: int,
        n_agents: int = 0,
        *,
        mode: str = "hold",
    ) -> None:
        if mode not in RESAMPLE_MODES:
            raise ValueError(f"resample mode {mode!r}: one of {', '.join(RESAMPLE_MODES)}")
        self.mode = mode
        self.dt = float(dt)
        self.origin: float | None = None  # grid origin: the first time stamp pushed
        self.max_gap = float(max_gap)
        self.max_segment = int(max_segment)
        self.isolated = 0  # observations whose gap-segment gave no grid sample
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
        self.slope = np.zeros((n, 2))  # slope of the interval that ended at the carried obs.
        self.gap_obs = np.zeros(n, np.int64)  # observations in the carried gap-segment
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
        self.slope = np.vstack([self.slope, np.full((extra, 2), np.nan)])
        self.gap_obs = np.r_[self.gap_obs, np.zeros(extra, np.int64)]

    def state(self) -> tuple[np.ndarray, ...]:
        """The per-agent arrays the compiled pass updates, in its order."""
        return (
            self.has_carry,
            self.last_t,
            self.last,
            self.carry_start,
            self.carry_gapseg,
            self.s_gapseg,
            self.s_pos,
            self.s_seg,
            self.use_source,
            self.slope,
            self.gap_obs,
        )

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
    ) -> Samples:
        """Add one chunk of raw states (time-ordered, whole time steps); return the new
        samples (the base fields), sorted by (code, k)."""
        if len(code) == 0:
            return Samples.empty()
        if self.origin is None:
            self.origin = float(t[0])
        self._grow(int(code.max()) + 1)
        f8 = np.float64
        code = np.ascontiguousarray(code, np.int64)
        t = np.ascontiguousarray(t, f8) - self.origin
        gap = self.max_gap * (1 + 1e-9)
        hold = self.mode == "hold"
        total = _count_samples(
            code, t, (self.dt, gap, hold), self.has_carry, self.last_t, self.carry_start
        )
        out = Samples.empty(total)
        rows = (code, t, *(np.ascontiguousarray(c, f8) for c in (x, y, vx, vy)))
        grid = (self.dt, gap, self.max_segment, hold)
        self.isolated += _resample_kernel(rows, grid, self.state(), tuple(out.values()))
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
        """Count the observations of open gap-segments that never produced a sample."""
        empty = self.has_carry & (self.s_gapseg != self.carry_gapseg)
        self.isolated += int(self.gap_obs[empty].sum())
