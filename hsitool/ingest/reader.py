"""Reading common-schema MCAP logs back: tracks in bounded Arrow batches, goals, agents, meta."""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

if TYPE_CHECKING:
    from mcap.reader import McapReader
    from mcap.records import Channel, Message
    from mcap.summary import Summary

from hsitool.errors import InputError, not_a_file
from hsitool.ingest.logcheck import TruncatedLogError, check_structure, check_summary
from hsitool.ingest.points import seconds, track_points, where
from hsitool.ingest.schema import (
    AGENTS_TOPIC,
    GOAL_SCHEMA,
    GOALS_TOPIC,
    MAX_TIME_S,
    METADATA_CRC_KEY,
    METADATA_NAME,
    OBSTACLES_TOPIC,
    POINT_DTYPE,
    TRACK_SCHEMA,
    TRACKS_TOPIC,
    custom_messages,
    metadata_crc,
    seconds_to_ns,
)

__all__ = [
    "TrackPoints",
    "TruncatedLogError",
    "check_structure",
    "iter_frames",
    "read_agents",
    "read_goals",
    "read_metadata",
    "read_obstacles",
    "read_track_points",
    "read_tracks",
]

DEFAULT_BATCH_ROWS = 65_536


def _open_reader(path: str | Path) -> tuple[IO[bytes], McapReader]:
    from mcap.reader import make_reader

    p = Path(path)
    if p.is_dir():
        raise InputError(p, "is a folder, not an MCAP file")
    if not p.is_file():
        raise not_a_file(p, "file")
    fh = open(p, "rb")  # noqa: SIM115 - caller closes
    try:
        check_structure(fh, path)
        reader = make_reader(fh, validate_crcs=True)
        reader.get_header()
        check_summary(path, fh, reader.get_summary())
    except InputError:
        fh.close()
        raise
    except Exception as err:  # McapError, ValueError, EOFError, struct.error, OSError...
        fh.close()
        raise InputError(p, f"not a readable MCAP file ({type(err).__name__}: {err})") from err
    return fh, reader


def _iter_raw(
    path: str | Path, topics: Sequence[str], **kw: Any
) -> Iterator[tuple[Channel, Message]]:
    fh, reader = _open_reader(path)
    try:
        for _schema, channel, message in reader.iter_messages(topics=list(topics), **kw):
            yield channel, message
    except InputError:
        raise
    except Exception as err:  # McapError, CRC errors, decoder errors of the mcap library
        where = f"near byte {fh.tell()}" if not fh.closed else ""
        raise InputError(path, f"corrupt MCAP data {where} ({type(err).__name__}: {err})") from err
    finally:
        fh.close()


def _decode(path: str | Path, cls: Any, topic: str, stamp: int, offset: int, data: bytes) -> Any:
    """``cls.FromString(data)``; a bad payload is an InputError naming channel and offset."""
    try:
        return cls.FromString(data)
    except Exception as err:  # google.protobuf.message.DecodeError and friends
        raise InputError(path, f"bad {topic} message {where(stamp, offset)} ({err})") from err


def _decoded(path: str | Path, topic: str, message: str) -> Iterator[Any]:
    """The messages of ``topic``, decoded as hsitool's protobuf ``message``, in time order."""
    cls = custom_messages()[message]
    for stamp, name, data, offset in _iter_payloads(path, [topic], None, None):
        yield _decode(path, cls, name, stamp, offset, data)


#: the columns of :func:`read_agents`
AGENT_TABLE_SCHEMA = pa.schema(
    [
        ("index", pa.uint32()),
        ("agent_id", pa.string()),
        ("kind", pa.string()),
        ("source_name", pa.string()),
    ]
)


def table_of(rows: Sequence[tuple[Any, ...]], schema: pa.Schema) -> pa.Table:
    """A table of ``schema`` from row tuples in its column order."""
    return pa.table({n: [r[i] for r in rows] for i, n in enumerate(schema.names)}, schema=schema)


def read_agents(path: str | Path) -> pa.Table:
    """The agent registry: columns ``index`` (uint32), ``agent_id``, ``kind``, ``source_name``."""
    msgs = _decoded(path, AGENTS_TOPIC, "AgentInfo")
    return table_of([(m.index, m.id, m.kind, m.source_name) for m in msgs], AGENT_TABLE_SCHEMA)


def read_goals(path: str | Path) -> pa.Table:
    """The goals stored in a log: columns ``goal_id, x, y, radius`` (metres)."""
    msgs = _decoded(path, GOALS_TOPIC, "Goal")
    return table_of([(m.id, m.x, m.y, m.radius) for m in msgs], GOAL_SCHEMA)


def read_obstacles(path: str | Path) -> list[dict[str, Any]]:
    """Static obstacles: dicts with ``obstacle_id``, ``xs``, ``ys``, ``radius``."""
    return [
        {"obstacle_id": m.id, "xs": list(m.xs), "ys": list(m.ys), "radius": m.radius}
        for m in _decoded(path, OBSTACLES_TOPIC, "StaticObstacle")
    ]


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``hsitool`` metadata record (source, conversions, row counts), its CRC checked when
    it has one (logs written by hsitool do; the key is not returned)."""
    fh, reader = _open_reader(path)
    try:
        for rec in reader.iter_metadata():
            if rec.name == METADATA_NAME:
                meta = dict(rec.metadata)
                crc = meta.pop(METADATA_CRC_KEY, None)
                if crc is not None and crc != metadata_crc(meta):
                    raise InputError(
                        path,
                        f"corrupt MCAP metadata: the 'hsitool' record fails its CRC ({crc} "
                        f"stored, {metadata_crc(meta)} computed)",
                        field=METADATA_NAME,
                    )
                return meta
    except InputError:
        raise
    except Exception as err:  # McapError, ValueError, EOFError, struct.error of a bad record
        raise InputError(path, f"corrupt MCAP metadata ({type(err).__name__}: {err})") from err
    finally:
        fh.close()
    raise InputError(path, "no 'hsitool' metadata record: not a common-schema log")


def _iter_payloads(
    path: str | Path, topics: Sequence[str], start: float | None, end: float | None
) -> Iterator[tuple[int, str, bytes, int]]:
    """(log_time ns, topic, data, chunk byte offset or -1) of the topics' messages in time
    order (fast path for files whose chunks do not overlap in time, the mcap reader otherwise);
    chunk CRCs are checked on both paths."""
    from hsitool.ingest.mcapwalk import chunks_in_time_order

    lo = seconds_to_ns(min(max(start, 0.0), MAX_TIME_S)) if start is not None else None
    hi = seconds_to_ns(min(max(end, 0.0), MAX_TIME_S)) if end is not None else None
    fh, reader = _open_reader(path)
    try:
        try:
            summary = reader.get_summary()
        except Exception as err:  # McapError, ValueError, EOFError, struct.error
            raise InputError(path, f"corrupt MCAP summary ({type(err).__name__}: {err})") from err
        if (
            summary is not None
            and summary.chunk_indexes
            and chunks_in_time_order(summary.chunk_indexes)
        ):
            yield from _chunked_payloads(path, fh, summary, topics, lo, hi)
            return
    finally:
        fh.close()
    kw: dict[str, Any] = {"log_time_order": True}
    if lo is not None:
        kw["starting_at"] = lo
    if hi is not None:
        kw["ending_before"] = hi
    for channel, msg in _iter_raw(path, topics, **kw):
        yield msg.log_time, channel.topic, msg.data, -1


def _chunked_payloads(
    path: str | Path,
    fh: IO[bytes],
    summary: Summary,
    topics: Sequence[str],
    lo: int | None,
    hi: int | None,
) -> Iterator[tuple[int, str, bytes, int]]:
    """:func:`_iter_payloads` of a log whose chunks are in time order: chunk by chunk
    (:func:`hsitool.ingest.mcapwalk.iter_chunk_messages`); a bad chunk is an InputError naming
    its byte offset and the channels its index lists."""
    from hsitool.ingest.mcapwalk import ChunkError, iter_chunk_messages

    topic_of = {c.id: c.topic for c in summary.channels.values() if c.topic in topics}
    where = [-1]
    try:
        for stamp, ch, data in iter_chunk_messages(
            fh, summary.chunk_indexes, set(topic_of), lo, hi, where
        ):
            yield stamp, topic_of[ch], data, where[0]
    except ChunkError as err:
        raise InputError(
            path, f"corrupt MCAP {err} (channels {_chunk_topics(summary, err.offset)})"
        ) from err
    except (ValueError, struct.error, OSError) as err:
        raise InputError(
            path, f"corrupt MCAP chunk at byte {where[0]} ({type(err).__name__}: {err})"
        ) from err


def _chunk_topics(summary: Summary, offset: int) -> str:
    """The topics with messages in the chunk at ``offset`` (from its chunk index)."""
    for ci in summary.chunk_indexes:
        if ci.chunk_start_offset == offset:
            names = sorted(
                summary.channels[c].topic for c in ci.message_index_offsets if c in summary.channels
            )
            return ", ".join(names) or "none indexed"
    return "unknown"


def iter_frames(
    path: str | Path,
    *,
    topics: Sequence[str] | None = None,
    start: float | None = None,
    end: float | None = None,
) -> Iterator[tuple[float, np.ndarray]]:
    """Yield ``(t, points)`` per time step; ``points`` has :data:`POINT_DTYPE`."""
    for stamp, _topic, data, offset in _iter_payloads(path, topics or [TRACKS_TOPIC], start, end):
        n, raw = track_points(path, stamp, data, offset)
        yield seconds(stamp), np.frombuffer(raw, dtype=POINT_DTYPE, count=n)


def _load_registry(path: str | Path, registry: dict[int, tuple[str, str]]) -> None:
    """Add every agent of the log's registry to ``registry`` (index -> (agent_id, kind))."""
    agents = read_agents(path)
    for i, a, k in zip(
        agents["index"].to_pylist(),
        agents["agent_id"].to_pylist(),
        agents["kind"].to_pylist(),
        strict=True,
    ):
        registry[i] = (a, k)


def _check_finite(path: str | Path, pts: np.ndarray, t: np.ndarray, ids: pa.Array) -> None:
    """Positions finite, velocities and heading finite or NaN: a log that breaks it (written
    by a foreign tool) is refused, never read as data."""
    for name in ("x", "y", "z", "vx", "vy", "heading"):
        col = pts[name]
        bad = ~np.isfinite(col) if name in ("x", "y") else np.isinf(col)
        if bad.any():
            row = int(np.argmax(bad))
            agent = ids[int(pts["agent"][row])].as_py()
            raise InputError(
                path,
                f"/tracks holds {name} = {float(col[row])!r} for agent {agent!r} at "
                f"t = {float(t[row])!r} s (positions must be finite numbers)",
                field=name,
            )


@dataclass(frozen=True)
class TrackPoints:
    """One batch of agent states as NumPy arrays: ``points`` (:data:`POINT_DTYPE`: agent index,
    x, y, z, vx, vy, heading) at times ``t`` [s]; ``ids`` / ``kinds`` map an agent index to
    its id and kind (Arrow string arrays of the log's registry)."""

    t: np.ndarray
    points: np.ndarray
    ids: pa.Array
    kinds: pa.Array

    @property
    def num_rows(self) -> int:
        return len(self.t)

    def record_batch(self) -> pa.RecordBatch:
        """The batch as :data:`TRACK_SCHEMA` rows."""
        idx = pa.array(self.points["agent"])
        cols = [
            pa.array(self.t),
            self.ids.take(idx),
            self.kinds.take(idx),
            *(
                pa.array(np.ascontiguousarray(self.points[n]))
                for n in ("x", "y", "z", "vx", "vy", "heading")
            ),
        ]
        return pa.RecordBatch.from_arrays(cols, schema=TRACK_SCHEMA)


def read_tracks(
    path: str | Path,
    *,
    topics: Sequence[str] | None = None,
    start: float | None = None,
    end: float | None = None,
    batch_rows: int = DEFAULT_BATCH_ROWS,
) -> Iterator[pa.RecordBatch]:
    """Stream the agent states of a log as Arrow batches of :data:`TRACK_SCHEMA`, in time order.

    Memory is bounded by ``batch_rows`` (a batch holds whole time steps, so it may exceed it by
    one step). ``start`` (inclusive) and ``end`` (exclusive) are in seconds of the log's clock.
    """
    for points in read_track_points(
        path, topics=topics, start=start, end=end, batch_rows=batch_rows
    ):
        yield points.record_batch()


def read_track_points(
    path: str | Path,
    *,
    topics: Sequence[str] | None = None,
    start: float | None = None,
    end: float | None = None,
    batch_rows: int = DEFAULT_BATCH_ROWS,
) -> Iterator[TrackPoints]:
    """:func:`read_tracks` without building the Arrow batches: the same rows, checks and
    batches as :class:`TrackPoints` (agents by index; no string columns per row)."""
    track_topics = list(topics or [TRACKS_TOPIC])
    agent_cls = custom_messages()["AgentInfo"]
    registry: dict[int, tuple[str, str]] = {}
    if start is not None:  # registry messages before ``start`` would be skipped: read it all
        _load_registry(path, registry)
    ids = pa.array([], pa.string())
    kinds = pa.array([], pa.string())
    known = np.zeros(0, bool)  # by agent index: registered
    n_known = -1
    raws: list[bytes] = []
    times: list[float] = []
    counts: list[int] = []
    size = 0

    def lookup(max_index: int) -> tuple[pa.Array, pa.Array]:
        nonlocal ids, kinds, known, n_known
        if len(registry) != n_known:
            if max_index not in registry or len(registry) <= max_index:
                # a foreign file may register agents after their first step: read all of them
                _load_registry(path, registry)
            n = max(registry) + 1 if registry else 0
            ids = pa.array([registry.get(i, ("", ""))[0] for i in range(n)], pa.string())
            kinds = pa.array([registry.get(i, ("", ""))[1] for i in range(n)], pa.string())
            known = np.zeros(n, bool)
            known[list(registry)] = True
            n_known = len(registry)
        return ids, kinds

    def flush() -> TrackPoints:
        pts = np.frombuffer(b"".join(raws), dtype=POINT_DTYPE, count=size)
        agent = pts["agent"]
        ids, kinds = lookup(int(agent.max()))
        if int(agent.max()) >= len(ids) or not known[agent].all():
            raise InputError(path, "a /tracks message names an agent missing from /agents")
        t = np.repeat(np.array(times), counts)
        _check_finite(path, pts, t, ids)
        return TrackPoints(t, pts, ids, kinds)

    for stamp, topic, data, offset in _iter_payloads(
        path, [*track_topics, AGENTS_TOPIC], start, end
    ):
        if topic == AGENTS_TOPIC and topic not in track_topics:
            m = _decode(path, agent_cls, topic, stamp, offset, data)
            registry[m.index] = (m.id, m.kind)
            continue
        n, raw = track_points(path, stamp, data, offset)
        if not n:
            continue
        raws.append(raw)
        times.append(seconds(stamp))
        counts.append(n)
        size += n
        if size >= batch_rows:
            yield flush()
            raws, times, counts, size = [], [], [], 0
    if size:
        yield flush()
