"""Following an MCAP log while it is being written (``hsitool watch --follow``).

An MCAP writer appends records: header, schemas and channels, then chunks (each followed by its
message indexes), metadata, data end, summary and footer. :class:`McapFollower` reads the file
front to back, record by record, and hands on only *whole* records: when the file ends inside a
record (the writer has not flushed all of it yet) it waits and reads again. It stops at the
data-end record (or footer), when the file has not grown for ``idle_timeout`` seconds, or,
without ``follow``, at the end of the file: the walk is
:class:`hsitool.ingest.mcapwalk.FileWalker`'s, chunks are decoded by its
:func:`~hsitool.ingest.mcapwalk.chunk_messages`. A log written by
:class:`hsitool.ingest.TrackWriter` with ``live=True`` and ``flush()`` calls is readable
this way while it grows (without ``live`` the file only appears, renamed, when complete).

:func:`follow_tracks` turns the ``/tracks`` messages into :data:`TRACK_SCHEMA` batches (one per
chunk, whole time steps) and collects the agent registry and the goals as they arrive.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError
from hsitool.ingest.logcheck import ChannelInfo, check_channels, check_complete_log
from hsitool.ingest.schema import (
    AGENTS_TOPIC,
    GOAL_SCHEMA,
    GOALS_TOPIC,
    POINT_DTYPE,
    TRACKS_TOPIC,
    custom_messages,
)

if TYPE_CHECKING:
    from hsitool.ingest.mcapwalk import Record

__all__ = ["FollowedLog", "McapFollower", "follow_tracks"]

log = logging.getLogger(__name__)


class McapFollower:
    """Read the messages of an MCAP file as its writer appends whole records.

    ``messages()`` yields one list of ``(log_time_ns, topic, data)`` per chunk (or per message
    record outside chunks), in file order. ``complete`` tells afterwards whether the data-end
    record was reached; ``metadata`` holds the metadata records read (name -> dict).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        follow: bool = False,
        poll_s: float = 0.2,
        idle_timeout: float | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.path = Path(path)
        self.follow = follow
        self.poll_s = poll_s
        self.idle_timeout = idle_timeout
        self.sleep = sleep
        self.topics: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str, int]] = {}  # id -> topic, encoding, schema
        self.schemas: dict[int, tuple[str, str]] = {}  # id -> name, encoding
        self.checked = False
        self.metadata: dict[str, dict[str, str]] = {}
        self.complete = False
        self.offset = 0
        self.record_at = 0  # byte offset of the record whose messages were yielded last
        self.chunks = 0

    def _wait(self, attempt: int) -> bool:
        """Wait a poll for more data when following (the walker's ``wait``); False once it
        will not come (a finished file, or idle for ``idle_timeout``)."""
        if not self.follow or (
            self.idle_timeout is not None and attempt * self.poll_s >= self.idle_timeout
        ):
            return False
        self.sleep(self.poll_s)
        return True

    def messages(self) -> Iterator[list[tuple[int, str, bytes]]]:
        """Whole chunks' messages as they become readable (see the class doc)."""
        from hsitool.ingest.mcapwalk import ChunkError, FileWalker, RecordError

        attempt = 0
        while not self.path.exists():  # a recorder may not have created it yet
            if not self._wait(attempt):
                raise InputError(self.path, "no such file")
            attempt += 1
        check_complete_log(self.path)  # a finished log: the readers' whole check
        with open(self.path, "rb") as fh:
            walker = FileWalker(fh, self.path, wait=self._wait, strict=True)
            for rec in walker:
                self.offset = walker.offset
                try:
                    out = self._record(rec)
                except ChunkError as err:  # the indexed reader's words (without its channels)
                    raise InputError(self.path, f"corrupt MCAP {err}") from err
                except RecordError as err:
                    raise InputError(
                        self.path, f"corrupt MCAP record at byte {rec.offset} ({err})"
                    ) from err
                if out:
                    if not self.checked:  # the channels so far, before the first message
                        check_channels(self.path, self._channel_infos())
                        self.checked = True
                    self.record_at = rec.offset
                    yield out
            self.offset = walker.offset
            self.complete = walker.complete
        if not self.complete:
            why = f"not grown for {self.idle_timeout:g} s" if self.follow else "ends"
            log.warning(
                "%s: %s before its data-end record (byte %d): read up to the last whole record",
                self.path,
                why,
                self.offset,
            )

    def _record(self, rec: Record) -> list[tuple[int, str, bytes]]:
        """The messages of one record (a chunk's or a lone message's); schemas, channels and
        metadata are kept."""
        from hsitool.ingest.mcapwalk import Opcode, chunk_messages, parse_record

        op = rec.op
        if op == Opcode.CHUNK:
            self.chunks += 1
            msgs = chunk_messages(rec.data, rec.offset)
            return [(t, self.topics.get(c, ""), d) for t, c, d in msgs]
        r = parse_record(op, rec.body, rec.offset)
        if op == Opcode.SCHEMA:
            self.schemas[r.id] = (r.name, r.encoding)
        elif op == Opcode.CHANNEL:
            self.topics[r.id] = r.topic
            self.channels[r.id] = (r.topic, r.message_encoding, r.schema_id)
        elif op == Opcode.MESSAGE:
            return [(r.log_time, self.topics.get(r.channel_id, ""), r.data)]
        elif op == Opcode.METADATA:
            self.metadata[r.name] = dict(r.metadata)
        return []

    def _channel_infos(self) -> list[ChannelInfo]:
        out = []
        for topic, encoding, sid in self.channels.values():
            name, schema_encoding = self.schemas.get(sid, (None, ""))
            out.append(ChannelInfo(topic, encoding, name, schema_encoding))
        return out


@dataclass
class FollowedLog:
    """What :func:`follow_tracks` has seen so far: agents (index -> (id, kind)) and goals."""

    agents: dict[int, tuple[str, str]] = field(default_factory=dict)
    goal_rows: list[dict[str, Any]] = field(default_factory=list)
    rows: int = 0
    frames: int = 0

    def goals(self) -> pa.Table:
        """The goals read so far as a GOAL_SCHEMA table."""
        cols = {f.name: [g[f.name] for g in self.goal_rows] for f in GOAL_SCHEMA}
        return pa.table(cols, schema=GOAL_SCHEMA)

    def registry(self) -> pa.Table:
        """The agents read so far, as :func:`hsitool.ingest.read_agents` returns them."""
        from hsitool.ingest.reader import AGENT_TABLE_SCHEMA, table_of

        rows = [(i, *self.agents[i], self.agents[i][0]) for i in sorted(self.agents)]
        return table_of(rows, AGENT_TABLE_SCHEMA)


def follow_tracks(
    follower: McapFollower, state: FollowedLog | None = None
) -> Iterator[pa.RecordBatch]:
    """TRACK_SCHEMA batches of a followed log (one per chunk with /tracks messages), in time
    order; ``state`` collects the agent registry and the goals on the way."""
    from hsitool.ingest.points import seconds, track_points

    state = state if state is not None else FollowedLog()
    msgs = custom_messages()
    agent_cls, goal_cls = msgs["AgentInfo"], msgs["Goal"]
    for chunk in follower.messages():
        raws: list[bytes] = []
        times: list[float] = []
        counts: list[int] = []
        for stamp, topic, data in chunk:
            if topic == AGENTS_TOPIC:
                m = agent_cls.FromString(data)
                state.agents[m.index] = (m.id, m.kind)
            elif topic == GOALS_TOPIC:
                g = goal_cls.FromString(data)
                state.goal_rows.append({"goal_id": g.id, "x": g.x, "y": g.y, "radius": g.radius})
            elif topic == TRACKS_TOPIC:
                n, raw = track_points(follower.path, stamp, data, follower.record_at)
                if n:
                    raws.append(raw)
                    times.append(seconds(stamp))
                    counts.append(n)
        if raws:
            batch = _batch(follower.path, raws, times, counts, state)
            state.rows += batch.num_rows
            state.frames += len(times)
            yield batch


def _batch(
    path: Path, raws: list[bytes], times: list[float], counts: list[int], state: FollowedLog
) -> pa.RecordBatch:
    pts = np.frombuffer(b"".join(raws), dtype=POINT_DTYPE)
    agent = pts["agent"].astype(np.int64)
    missing = set(np.unique(agent).tolist()) - set(state.agents)
    if missing:
        raise InputError(
            path, f"a /tracks message names agents {sorted(missing)[:5]} not in /agents"
        )
    from hsitool.ingest.reader import TrackPoints

    n = max(state.agents) + 1
    ids = pa.array([state.agents.get(i, ("", ""))[0] for i in range(n)], pa.string())
    kinds = pa.array([state.agents.get(i, ("", ""))[1] for i in range(n)], pa.string())
    return TrackPoints(np.repeat(np.array(times), counts), pts, ids, kinds).record_batch()
