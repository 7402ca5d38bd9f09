"""Reading common-schema MCAP logs back: tracks in bounded Arrow batches, goals, agents, meta."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError
from hsitool.ingest.schema import (
    AGENTS_TOPIC,
    GOAL_SCHEMA,
    GOALS_TOPIC,
    METADATA_NAME,
    OBSTACLES_TOPIC,
    POINT_DTYPE,
    TRACK_SCHEMA,
    TRACKS_TOPIC,
    custom_messages,
    seconds_to_ns,
)

__all__ = [
    "iter_frames",
    "read_agents",
    "read_goals",
    "read_metadata",
    "read_obstacles",
    "read_tracks",
]

DEFAULT_BATCH_ROWS = 65_536


def _open_reader(path: str | Path) -> tuple[Any, Any]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    p = Path(path)
    if not p.is_file():
        raise InputError(p, "no such file")
    fh = open(p, "rb")  # noqa: SIM115 - caller closes
    try:
        reader = make_reader(fh)
        reader.get_header()
    except (McapError, ValueError, EOFError, OSError) as err:
        fh.close()
        raise InputError(p, f"not a readable MCAP file ({err})") from err
    return fh, reader


def _iter_raw(path: str | Path, topics: Sequence[str], **kw: Any) -> Iterator[tuple[Any, Any]]:
    from mcap.exceptions import McapError

    fh, reader = _open_reader(path)
    try:
        for _schema, channel, message in reader.iter_messages(topics=list(topics), **kw):
            yield channel, message
    except (McapError, ValueError, EOFError) as err:
        raise InputError(path, f"corrupt MCAP data ({err})") from err
    finally:
        fh.close()


def read_agents(path: str | Path) -> pa.Table:
    """The agent registry: columns ``index`` (uint32), ``agent_id``, ``kind``, ``source_name``."""
    cls = custom_messages()["AgentInfo"]
    rows: dict[str, list[Any]] = {"index": [], "agent_id": [], "kind": [], "source_name": []}
    for _ch, msg in _iter_raw(path, [AGENTS_TOPIC]):
        m = cls.FromString(msg.data)
        rows["index"].append(m.index)
        rows["agent_id"].append(m.id)
        rows["kind"].append(m.kind)
        rows["source_name"].append(m.source_name)
    return pa.table(
        {
            "index": pa.array(rows["index"], pa.uint32()),
            "agent_id": pa.array(rows["agent_id"], pa.string()),
            "kind": pa.array(rows["kind"], pa.string()),
            "source_name": pa.array(rows["source_name"], pa.string()),
        }
    )


def read_goals(path: str | Path) -> pa.Table:
    """The goals stored in a log: columns ``goal_id, x, y, radius`` (metres)."""
    cls = custom_messages()["Goal"]
    rows: dict[str, list[Any]] = {"goal_id": [], "x": [], "y": [], "radius": []}
    for _ch, msg in _iter_raw(path, [GOALS_TOPIC]):
        m = cls.FromString(msg.data)
        rows["goal_id"].append(m.id)
        rows["x"].append(m.x)
        rows["y"].append(m.y)
        rows["radius"].append(m.radius)
    return pa.table(rows, schema=GOAL_SCHEMA)


def read_obstacles(path: str | Path) -> list[dict[str, Any]]:
    """Static obstacles: dicts with ``obstacle_id``, ``xs``, ``ys``, ``radius``."""
    cls = custom_messages()["StaticObstacle"]
    out = []
    for _ch, msg in _iter_raw(path, [OBSTACLES_TOPIC]):
        m = cls.FromString(msg.data)
        out.append({"obstacle_id": m.id, "xs": list(m.xs), "ys": list(m.ys), "radius": m.radius})
    return out


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``hsitool`` metadata record (source, conversions, row counts)."""
    from mcap.exceptions import McapError

    fh, reader = _open_reader(path)
    try:
        for rec in reader.iter_metadata():
            if rec.name == METADATA_NAME:
                return dict(rec.metadata)
    except (McapError, ValueError, EOFError) as err:
        raise InputError(path, f"corrupt MCAP metadata ({err})") from err
    finally:
        fh.close()
    raise InputError(path, "no 'hsitool' metadata record: not a common-schema log")


def _decode_points(data: bytes) -> tuple[int, np.ndarray]:
    """Decode one /tracks PointCloud payload into (stamp_ns, structured points)."""
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    m = PointCloud.FromString(data)
    if m.point_stride != POINT_DTYPE.itemsize:
        names = [f.name for f in m.fields]
        offsets = [f.offset for f in m.fields]
        raise ValueError(f"unexpected point layout {list(zip(names, offsets, strict=True))}")
    return m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos, np.frombuffer(
        m.data, dtype=POINT_DTYPE
    )


def iter_frames(
    path: str | Path,
    *,
    topics: Sequence[str] | None = None,
    start: float | None = None,
    end: float | None = None,
) -> Iterator[tuple[float, np.ndarray]]:
    """Yield ``(t, points)`` per time step; ``points`` has :data:`POINT_DTYPE`."""
    kw: dict[str, Any] = {"log_time_order": True}
    if start is not None:
        kw["starting_at"] = seconds_to_ns(start)
    if end is not None:
        kw["ending_before"] = seconds_to_ns(end)
    for _ch, msg in _iter_raw(path, topics or [TRACKS_TOPIC], **kw):
        try:
            _stamp, pts = _decode_points(msg.data)
        except Exception as err:  # protobuf DecodeError and layout errors
            raise InputError(
                path, f"bad /tracks message at log_time {msg.log_time} ({err})"
            ) from err
        stamp = msg.log_time
        # microsecond stamps (the writer's rounding) convert exactly: µs / 1e6 is the double
        # nearest the decimal time, as the source's text parsed
        yield (stamp // 1000) / 1e6 if stamp % 1000 == 0 else stamp / 1e9, pts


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
    agents = read_agents(path)
    ids = agents.column("agent_id")
    kinds = agents.column("kind")
    order = np.argsort(agents.column("index").to_numpy())
    ids = ids.take(pa.array(order)).combine_chunks()
    kinds = kinds.take(pa.array(order)).combine_chunks()
    buf: list[np.ndarray] = []
    times: list[np.ndarray] = []
    size = 0

    def flush() -> pa.RecordBatch:
        pts = np.concatenate(buf)
        idx = pa.array(pts["agent"])
        if len(pts) and int(pts["agent"].max()) >= len(ids):
            raise InputError(path, "a /tracks message names an agent missing from /agents")
        cols = {
            "t": pa.array(np.concatenate(times)),
            "agent_id": ids.take(idx),
            "kind": kinds.take(idx),
        }
        for name in ("x", "y", "z", "vx", "vy", "heading"):
            cols[name] = pa.array(np.ascontiguousarray(pts[name]))
        return pa.RecordBatch.from_pydict(cols, schema=TRACK_SCHEMA)

    for t, pts in iter_frames(path, topics=topics, start=start, end=end):
        if not len(pts):
            continue
        buf.append(pts)
        times.append(np.full(len(pts), t))
        size += len(pts)
        if size >= batch_rows:
            yield flush()
            buf, times, size = [], [], 0
    if size:
        yield flush()
