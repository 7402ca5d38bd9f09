"""The ``/tracks`` messages of :class:`~hsitool.ingest.writer.TrackWriter`: the agent registry,
the canonical order of the states of a time step (by agent index, an agent's repeated states
counted), and the bytes of one ``foxglove.PointCloud`` per time step.

Split from the writer, which keeps the file, the counts and the viewer channels; these are the
per-batch encoding steps, the hot path of every conversion (bench/bench_ingest.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import IngestError
from hsitool.ingest.batches import source_name
from hsitool.ingest.schema import (
    AGENT_KINDS,
    POINT_DTYPE,
    custom_messages,
    seconds_to_ns,
    varint,
    varint_cached,
)

__all__ = ["AgentRegistry", "FrameStates", "PointCloudFrames", "conflicting", "frame_states"]

#: the fields of a state, in the point cloud's order
STATE_FIELDS = ("x", "y", "z", "vx", "vy", "heading")


@dataclass
class AgentRegistry:
    """Agents in the order they first appear: index, id and kind (``/scene/agents``)."""

    index: dict[str, int] = field(default_factory=dict)
    kinds: list[str] = field(default_factory=list)
    ids: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._cls: Any = custom_messages()["AgentInfo"]

    def __len__(self) -> int:
        return len(self.kinds)

    def indices(self, batch: pa.RecordBatch) -> tuple[np.ndarray, list[tuple[int, bytes]]]:
        """Global agent index per row, and registry messages (log time, data) of new agents."""
        col = batch.column("agent_id")
        enc = col if pa.types.is_dictionary(col.type) else pc.dictionary_encode(col)
        kind_col = batch.column("kind")
        codes = enc.indices.to_numpy(zero_copy_only=False)
        n_dict = len(enc.dictionary)
        local_to_global = np.zeros(n_dict, dtype=np.uint32)
        first_rows = np.full(n_dict, -1, dtype=np.int64)
        order = np.arange(len(codes))[::-1]
        first_rows[codes[order]] = order  # first occurrence of each local code
        t_col = batch.column("t")
        new: list[tuple[int, bytes]] = []
        for local, agent_id in enumerate(enc.dictionary.to_pylist()):
            if first_rows[local] < 0:
                continue
            idx = self.index.get(agent_id)
            if idx is None:
                row = int(first_rows[local])
                idx = self._register(agent_id, str(kind_col[row].as_py()))
                t0 = seconds_to_ns(float(t_col[row].as_py()))
                msg = self._cls(
                    index=idx, id=agent_id, kind=self.kinds[idx], source_name=source_name(agent_id)
                )
                new.append((t0, msg.SerializeToString()))
            local_to_global[local] = idx
        out: np.ndarray = local_to_global[codes]
        new.sort(key=lambda m: m[0])
        return out, new

    def _register(self, agent_id: str, kind: str) -> int:
        if kind not in AGENT_KINDS:
            raise IngestError(f"agent {agent_id!r}: unknown kind {kind!r}")
        idx = len(self.kinds)
        self.index[agent_id] = idx
        self.kinds.append(kind)
        self.ids.append(agent_id)
        return idx


@dataclass
class FrameStates:
    """The states of a batch in canonical order: ``pts`` (POINT_DTYPE), the time step of
    each (``frame``), the steps' stamps [ns] and their [start, end) ranges in ``pts``."""

    pts: np.ndarray
    frame: np.ndarray
    ns: np.ndarray
    starts: np.ndarray
    ends: np.ndarray


def frame_states(
    batch: pa.RecordBatch,
    t: np.ndarray,
    agent: np.ndarray,
    duplicates: Callable[[np.ndarray, np.ndarray], None],
) -> FrameStates:
    """The rows of ``batch`` (times ``t``, agent indices ``agent``) ordered by agent inside
    each time step; an agent's repeated states after its first are dropped, after
    ``duplicates(order, dup)`` has counted them."""
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    ns = np.round(t[starts] * 1e6).astype(np.int64) * 1000
    frame_of_row = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(t)]))
    key = frame_of_row.astype(np.int64) << 32 | agent.astype(np.int64)
    order: np.ndarray | None = None
    if len(key) > 1 and not bool((key[1:] > key[:-1]).all()):
        # canonical order inside a time step (by agent index), duplicates dropped
        order = np.argsort(key, kind="stable")
        key = key[order]
        dup = np.r_[False, key[1:] == key[:-1]]
        if dup.any():
            duplicates(order, dup)
            order, key = order[~dup], key[~dup]
    pts = np.zeros(len(key), dtype=POINT_DTYPE)  # zeroed padding: reproducible bytes
    for name in STATE_FIELDS:
        col = batch.column(name).to_numpy(zero_copy_only=False)
        pts[name] = col if order is None else col[order]
    pts["agent"] = agent if order is None else agent[order]
    frame = key >> 32
    starts = np.flatnonzero(np.r_[True, frame[1:] != frame[:-1]])
    return FrameStates(pts, frame, ns, starts, np.r_[starts[1:], len(pts)])


def conflicting(batch: pa.RecordBatch, order: np.ndarray, dup: np.ndarray) -> np.ndarray:
    """Of the repeated states ``dup`` (in ``order``), those that differ from the previous one
    (another agent sharing the id, or a conflicting sample; identical repeats lose nothing)."""
    differs = np.zeros(len(order), dtype=bool)
    for name in STATE_FIELDS:
        col = batch.column(name).to_numpy(zero_copy_only=False)[order]
        same = (col[1:] == col[:-1]) | (np.isnan(col[1:]) & np.isnan(col[:-1]))
        differs[1:] |= ~same
    out: np.ndarray = dup & differs
    return out


class PointCloudFrames:
    """The ``foxglove.PointCloud`` bytes of each time step: the template's fixed fields, the
    timestamp and the packed points (varint-encoded seconds and nanoseconds cached)."""

    def __init__(self, template: bytes) -> None:
        self.template = template
        self._sec: dict[int, bytes] = {}
        self._nsec: dict[int, bytes] = {}

    def messages(self, states: FrameStates) -> Iterator[tuple[int, bytes]]:
        """(stamp [ns], message bytes) of each time step of ``states``."""
        sec_cache, nsec_cache = self._sec, self._nsec
        if len(nsec_cache) > 200_000:
            nsec_cache.clear()
        if len(sec_cache) > 200_000:
            sec_cache.clear()
        raw = memoryview(states.pts.tobytes())
        stride = POINT_DTYPE.itemsize
        template, join, vlen = self.template, b"".join, varint_cached
        for stamp, s0, s1 in zip(
            states.ns.tolist(), states.starts.tolist(), states.ends.tolist(), strict=True
        ):
            sec, nsec = divmod(stamp, 1_000_000_000)
            ts = sec_cache.get(sec)
            if ts is None:
                ts = sec_cache[sec] = b"\x08" + varint(sec)
            if nsec:
                nv = nsec_cache.get(nsec)
                if nv is None:
                    nv = nsec_cache[nsec] = b"\x10" + varint(nsec)
                ts = ts + nv
            data = raw[s0 * stride : s1 * stride]
            parts = (template, b"\x0a", vlen(len(ts)), ts, b"\x32", vlen(len(data)), data)
            yield stamp, join(parts)
