"""The streaming core: raw batches -> time blocks -> samples -> obstacles -> closed segments.

Work happens once per *time block* of ``block_seconds`` of log time (blocks are cut from the
reader's batches by timestamp), so every decision (which time steps are final, which segments
have closed, which rows go into which file) depends on the data only, never on the reader's
batch size: any ``chunk_rows`` gives byte-identical output.

Per block: the resampler turns the block's raw states into grid samples; samples wait in a small
pool until their time step is final (the block reaches ``max_gap`` past it, so no agent can still
appear at that step); final samples get their closest obstacle and VO all at once; they then
wait, per agent, until their segment closes (a gap, a cut at ``max_segment`` samples, or the agent
not seen for ``max_gap``) and are handed to the :class:`SegmentWriter`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.features.resample import Resampler
from hsitool.features.samples import Samples
from hsitool.features.segment import SegmentWriter

if TYPE_CHECKING:
    from hsitool.ingest.reader import TrackPoints

__all__ = ["AgentTable", "FeatureStream"]

_BIG = np.iinfo(np.int64).max


class AgentTable:
    """Agent ids, kinds and flags by code (order of first appearance), grown as agents appear."""

    def __init__(self, wanted: Sequence[str] | None) -> None:
        self.ids: list[str] = []
        self.kinds: list[str] = []
        self.lookup: dict[str, int] = {}
        self.wanted = set(wanted) if wanted else None
        self.selected = np.zeros(0, bool)
        self.eligible = np.zeros(0, bool)  # counts as an obstacle (human or robot)
        self._arrays: tuple[int, pa.Array, pa.Array] | None = None
        self._by_index = np.zeros(0, np.int64)  # log's agent index -> code (-1: not seen yet)
        self._kind_codes: tuple[np.ndarray, pa.Array] | None = None

    def _register(self, name: str, kind: str) -> int:
        code = self.lookup[name] = len(self.ids)
        self.ids.append(name)
        self.kinds.append(kind)
        return code

    def _flags(self, new: list[int]) -> None:
        n = len(self.ids)
        self.selected = np.r_[self.selected, np.zeros(n - len(self.selected), bool)]
        self.eligible = np.r_[self.eligible, np.zeros(n - len(self.eligible), bool)]
        self.selected[new] = [self.wanted is None or self.ids[c] in self.wanted for c in new]
        self.eligible[new] = [self.kinds[c] in ("human", "robot") for c in new]

    def codes_of_index(self, index: np.ndarray, ids: pa.Array, kinds: pa.Array) -> np.ndarray:
        """The code of every row given the log's agent ``index`` per row and the log's registry
        (``ids`` / ``kinds`` by index), registering new agents in order of first appearance:
        the same codes as :meth:`codes` on the same rows, without string work per row."""
        if len(self._by_index) < len(ids):
            grown = np.full(len(ids), -1, np.int64)
            grown[: len(self._by_index)] = self._by_index
            self._by_index = grown
        out: np.ndarray = self._by_index[index]
        missing = out < 0
        if missing.any():
            rows = np.flatnonzero(missing)
            fresh, first = np.unique(index[rows], return_index=True)
            new = []
            for i in fresh[np.argsort(first)].tolist():
                name = str(ids[i].as_py())
                code = self.lookup.get(name)
                if code is None:
                    code = self._register(name, str(kinds[i].as_py()))
                    new.append(code)
                self._by_index[i] = code
            if new:
                self._flags(new)
            out = self._by_index[index]
        return out

    def codes(self, batch: pa.RecordBatch) -> np.ndarray:
        """The code of every row of ``batch``, registering new agents."""
        enc = pc.dictionary_encode(batch.column("agent_id"))
        names = enc.dictionary.to_pylist()
        local = np.empty(len(names), np.int64)
        fresh = []
        for i, name in enumerate(names):
            code = self.lookup.get(name)
            if code is None:
                code = self._register(name, "")
                fresh.append(i)
            local[i] = code
        out: np.ndarray = local[enc.indices.to_numpy()]
        if fresh:
            first = np.full(len(names), -1, np.int64)
            idx = enc.indices.to_numpy()
            first[idx[::-1]] = np.arange(len(idx))[::-1]
            kinds = batch.column("kind")
            for i in fresh:
                self.kinds[int(local[i])] = str(kinds[int(first[i])].as_py())
            self._flags(local[fresh].tolist())
        return out

    def arrays(self) -> tuple[pa.Array, pa.Array]:
        """Ids and kinds as Arrow arrays (cached until an agent is added)."""
        if self._arrays is None or self._arrays[0] != len(self.ids):
            self._arrays = (
                len(self.ids),
                pa.array(self.ids, pa.string()),
                pa.array(self.kinds, pa.string()),
            )
        return self._arrays[1], self._arrays[2]

    def kind_codes(self) -> tuple[np.ndarray, pa.Array]:
        """Each agent's kind as an index into the distinct kinds (cached like :meth:`arrays`)."""
        if self._kind_codes is None or len(self._kind_codes[0]) != len(self.kinds):
            enc = pc.dictionary_encode(pa.array(self.kinds, pa.string()))
            self._kind_codes = (enc.indices.to_numpy().astype(np.int64), enc.dictionary)
        return self._kind_codes


class FeatureStream:
    """Feed :meth:`push` with track batches in time order, then call :meth:`finish`."""

    def __init__(
        self,
        *,
        agents: AgentTable,
        resampler: Resampler,
        writer: SegmentWriter,
        speed_source: str,
        block_seconds: float,
        cross: Callable[[Samples, np.ndarray], None] | None,
    ) -> None:
        self.agents = agents
        self.resampler = resampler
        self.writer = writer
        self.speed_source = speed_source
        self.block = float(block_seconds)
        self.cross = cross
        self.seen = np.zeros(0, bool)
        self.pool = Samples.empty()
        self.waiting: list[_Waiting] = []
        self.raw: list[dict[str, np.ndarray]] = []
        self.block_id: int | None = None
        self.rows = 0
        self.t_last = -math.inf  # the latest time stamp pushed
        self.finished = False

    # -- input -----------------------------------------------------------------------------
    def push(self, batch: pa.RecordBatch) -> None:
        """Add one time-ordered batch of :data:`TRACK_SCHEMA` rows."""
        if batch.num_rows == 0:
            return
        self.push_arrays(
            {
                "code": self.agents.codes(batch),
                "t": batch.column("t").to_numpy(),
                "x": batch.column("x").to_numpy(),
                "y": batch.column("y").to_numpy(),
                "vx": batch.column("vx").to_numpy(zero_copy_only=False),
                "vy": batch.column("vy").to_numpy(zero_copy_only=False),
            }
        )

    def push_points(self, points: TrackPoints) -> None:
        """Add one time-ordered batch read by :func:`hsitool.ingest.read_track_points`."""
        if points.num_rows == 0:
            return
        pts = points.points
        self.push_arrays(
            {
                "code": self.agents.codes_of_index(pts["agent"], points.ids, points.kinds),
                "t": points.t,
                **{name: pts[name] for name in ("x", "y", "vx", "vy")},
            }
        )

    def push_arrays(self, cols: dict[str, np.ndarray]) -> None:
        """Add time-ordered rows as arrays ``code`` (:class:`AgentTable` codes), ``t``, ``x``,
        ``y``, ``vx``, ``vy``."""
        code = cols["code"]
        if len(code) == 0:
            return
        self.rows += len(code)
        self.t_last = max(self.t_last, float(cols["t"][-1]))
        if len(self.seen) < len(self.agents.ids):
            self.seen = np.r_[self.seen, np.zeros(len(self.agents.ids) - len(self.seen), bool)]
        blocks = np.floor(cols["t"] / self.block).astype(np.int64)
        cuts = np.flatnonzero(blocks[1:] != blocks[:-1]) + 1
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(code)], strict=True):
            bid = int(blocks[a])
            if self.block_id is not None and bid != self.block_id:
                self._process_block()
            self.block_id = bid
            self.raw.append({k: v[a:b] for k, v in cols.items()})

    def finish(self) -> None:
        """Process the last block and flush everything."""
        if self.raw:
            self._process_block()
        self.resampler.finish()
        self._finalise(self.pool)
        self.pool = Samples.empty()
        self._flush(math.inf, everything=True)
        self.finished = True

    def settled_until(self) -> float:
        """A log time [s] before which every features row has been handed to the writer: no
        row with a smaller ``t`` can still come, whatever is pushed next (``-inf`` before any
        input, ``inf`` after :meth:`finish`). Online consumers use it to know when a time
        window of features is complete."""
        if self.finished:
            return math.inf
        rs = self.resampler
        if rs.origin is None:
            return -math.inf
        bound = math.inf
        if self.raw:  # the block not processed yet
            bound = min(float(r["t"][0]) for r in self.raw)
        # a carried observation still within the gap bound may yield samples from its time on
        alive = rs.has_carry & (rs.last_t + rs.max_gap * (1 + 1e-9) >= self.t_last - rs.origin)
        if alive.any():
            bound = min(bound, rs.origin + float(rs.last_t[alive].min()))
        ks = [int(self.pool["k"].min())] if len(self.pool) else []
        for w in self.waiting:  # final samples of open segments
            rows = w.alive_rows()
            k = w.arr["k"] if rows is None else w.arr["k"][rows]
            if len(k):
                ks.append(int(k.min()))
        if ks:
            bound = min(bound, rs.origin + min(ks) * rs.dt)
        # margin: grid times are rounded from observation times with a tolerance
        return bound - 1e-6 * rs.dt

    # -- per block -------------------------------------------------------------------------
    def _process_block(self) -> None:
        raw = self.raw
        self.raw = []
        cols = raw[0] if len(raw) == 1 else {k: np.concatenate([r[k] for r in raw]) for k in raw[0]}
        code = cols["code"]
        fresh = np.flatnonzero(~self.seen[code])  # rows of agents seen for the first time
        if len(fresh):
            new_codes, at = np.unique(code[fresh], return_index=True)
            first = fresh[at]  # each new agent's first row
            src = np.isfinite(cols["vx"][first]) & np.isfinite(cols["vy"][first])
            if self.speed_source != "auto":
                src[:] = self.speed_source == "source"
            self.resampler.set_source_mode(new_codes, src)
            self.seen[new_codes] = True
        samples = self.resampler.push(code, cols["t"], cols["x"], cols["y"], cols["vx"], cols["vy"])
        t_read = float(cols["t"][-1])
        if self.cross is None:  # no cross-agent step: samples need not wait for their time step
            self._finalise(samples)
            self._flush(t_read)
            return
        rel = t_read - (self.resampler.origin or 0.0)
        k_final = math.floor((rel - self.resampler.max_gap) / self.resampler.dt - 1e-6)
        final: list[Samples] = []
        pool: list[Samples] = []
        for part in (self.pool, samples):  # each split by whether its step is final
            is_final = part["k"] <= k_final
            n_final = int(np.count_nonzero(is_final))
            if n_final == len(part):
                final.append(part)
            elif n_final == 0:
                pool.append(part)
            else:
                final.append(part.take(is_final))
                pool.append(part.take(~is_final))
        if final:
            self._finalise(Samples.concat(final))
        self.pool = Samples.concat(pool) if pool else Samples.empty()
        self._flush(t_read)

    def _finalise(self, final: Samples) -> None:
        if len(final) == 0:
            return
        if self.cross is not None:
            final = final.with_obstacles()
            self.cross(final, self.agents.eligible)
        keep = self.agents.selected[final["code"]]
        if not keep.all():
            final = final.take(keep)
        if len(final):
            self.waiting.append(_Waiting(final))

    def _flush(self, t_read: float, everything: bool = False) -> None:
        """Hand every closed, fully final segment to the writer."""
        if not self.waiting:
            return
        n_agents = len(self.agents.ids)
        if everything:
            limit = np.full(n_agents, _BIG)
        else:
            codes = np.arange(n_agents)
            open_seg = self.resampler.open_segment(codes, t_read)
            limit = np.where(open_seg >= 0, open_seg, _BIG)
            if len(self.pool):
                np.minimum.at(limit, self.pool["code"], self.pool["seg"].astype(np.int64))
        done: list[Samples] = []
        still: list[_Waiting] = []
        for w in self.waiting:
            closed = w.seg < limit[w.code]  # per run of one segment
            if w.alive is not None:
                closed &= w.alive
            n_closed = int(w.lengths[closed].sum())
            if n_closed == 0:
                still.append(w)
                continue
            if n_closed == w.n_alive:
                done.append(w.arr if w.alive is None else w.arr.take(w.rows(closed)))
                continue
            done.append(w.arr.take(w.rows(closed)))
            w.alive = ~closed if w.alive is None else w.alive & ~closed
            w.n_alive -= n_closed
            if 2 * w.n_alive < len(w.arr):
                w.compact()
            still.append(w)
        if len(still) > 32:
            for w in still:
                w.compact()
            still = [_Waiting(Samples.concat([w.arr for w in still]))]
        self.waiting = still
        if done:
            self.writer.add(done)


class _Waiting:
    """Final samples waiting for their segments to close, as runs of one (agent, segment)
    each (the samples come sorted by agent and time, so a segment's samples are contiguous):
    whether a segment has closed is decided per run, not per sample. Runs already handed on
    are masked out (``alive``) and the samples compacted once fewer than half remain, so each
    sample is copied a bounded number of times however long its segment stays open."""

    __slots__ = ("alive", "arr", "code", "lengths", "n_alive", "seg")

    def __init__(self, arr: Samples) -> None:
        self.arr = arr
        code, seg = arr["code"], arr["seg"]
        starts = np.flatnonzero(np.r_[True, (code[1:] != code[:-1]) | (seg[1:] != seg[:-1])])
        self.code, self.seg = code[starts], seg[starts]
        self.lengths = np.diff(np.r_[starts, len(arr)])
        self.alive: np.ndarray | None = None  # per run
        self.n_alive = len(arr)

    def rows(self, runs: np.ndarray) -> np.ndarray:
        """The sample mask of a run mask."""
        out: np.ndarray = np.repeat(runs, self.lengths)
        return out

    def alive_rows(self) -> np.ndarray | None:
        """The samples not handed on yet (None: all of them)."""
        return None if self.alive is None else self.rows(self.alive)

    def compact(self) -> None:
        if self.alive is not None:
            keep = self.alive
            self.arr = self.arr.take(self.rows(keep))
            self.code, self.seg, self.lengths = self.code[keep], self.seg[keep], self.lengths[keep]
            self.alive = None
