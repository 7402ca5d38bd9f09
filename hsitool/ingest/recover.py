"""``hsitool recover``: salvage a truncated or partly corrupt MCAP log in one linear pass.

Like ``mcap recover``, the file is read record by record from the start, without its summary or
footer (which a cut file lacks), by :class:`hsitool.ingest.mcapwalk.FileWalker`: schemas,
channels, messages, chunks whose CRC and records are intact, and metadata records are copied
into a new, indexed log; a chunk that fails its CRC or cannot be decompressed is skipped and
counted; reading stops at the first record cut short (the cut chunk's complete first records
are kept). A log cut before its ``hsitool`` metadata record (written last) gets a synthesized
one (``converter = recover``, dataset and run from the agent ids, the recovered counts) so
every later stage reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mcap.opcode import Opcode

from hsitool.errors import InputError, not_a_file

if TYPE_CHECKING:
    from hsitool.ingest.mcapwalk import FileWalker, Record

__all__ = ["RecoverSummary", "recover"]


@dataclass
class RecoverSummary:
    """What a recovery kept and lost."""

    path: str
    messages: int = 0
    chunks: int = 0
    bad_chunks: int = 0
    partial_messages: int = 0
    metadata: int = 0
    states: int = 0
    agents: int = 0
    goals: int = 0
    complete: bool = False
    stopped_at: int | None = None
    reason: str = ""
    per_topic: dict[str, int] = field(default_factory=dict)

    def line(self) -> str:
        """One line for the CLI."""
        status = (
            "data section complete"
            if self.complete
            else f"stopped at byte {self.stopped_at} ({self.reason})"
        )
        cut = f" and {self.partial_messages} from the cut chunk" if self.partial_messages else ""
        return (
            f"{self.path}: recovered {self.messages} messages ({self.states} states, "
            f"{self.agents} agents, {self.goals} goals) from {self.chunks} chunks{cut}, "
            f"{self.bad_chunks} corrupt chunks skipped, {self.metadata} metadata records; {status}"
        )


class _Copier:
    """Re-registers schemas / channels under new ids and copies messages into a writer."""

    def __init__(self, writer: Any) -> None:
        self.w = writer
        self.schemas: dict[int, int] = {0: 0}
        self.channels: dict[int, int] = {}
        self.topics: dict[int, str] = {}
        self.pending_channels: dict[int, Any] = {}
        self.summary_topics: dict[str, int] = {}
        self.agents: set[int] = set()
        self.states = 0
        self.messages = 0

    def record(self, op: int, body: bytes) -> None:
        from hsitool.ingest.mcapwalk import parse_record

        r = parse_record(op, body)
        if op == Opcode.SCHEMA:
            if r.id not in self.schemas:
                self.schemas[r.id] = self.w.register_schema(r.name, r.encoding, r.data)
            for pending in [c for c in self.pending_channels.values() if c.schema_id == r.id]:
                del self.pending_channels[pending.id]
                self._register(pending)
        elif op == Opcode.CHANNEL:
            if r.id in self.channels:
                return
            if r.schema_id in self.schemas:
                self._register(r)
            else:  # its Schema record comes later (readers accept that order): wait for it
                self.pending_channels[r.id] = r
        elif op == Opcode.MESSAGE:
            new = self.channels.get(r.channel_id)
            if new is None:
                return  # a message before (or without) its channel: not recoverable
            self.w.add_message(new, r.log_time, r.data)
            self.messages += 1
            topic = self.topics[r.channel_id]
            self.summary_topics[topic] = self.summary_topics.get(topic, 0) + 1
            self._count(topic, r.data)

    def _register(self, c: Any) -> None:
        self.channels[c.id] = self.w.register_channel(
            c.topic, c.message_encoding, self.schemas[c.schema_id], dict(c.metadata)
        )
        self.topics[c.id] = c.topic

    def _count(self, topic: str, data: bytes) -> None:
        from hsitool.ingest.points import points_bytes
        from hsitool.ingest.schema import AGENTS_TOPIC, TRACKS_TOPIC

        if topic == TRACKS_TOPIC:
            try:
                self.states += points_bytes(data)[0]
            except Exception:  # a foreign layout the reader would refuse: count the message
                return
        elif topic == AGENTS_TOPIC:
            self.agents.add(len(self.agents))


def recover(src: str | Path, out: str | Path, *, force: bool = False) -> RecoverSummary:
    """Copy every intact message, schema, channel and metadata record of ``src`` into ``out``.

    ``out`` is written atomically and must differ from ``src``; an existing ``out`` that is not
    an hsitool MCAP is replaced only with ``force`` (:func:`hsitool.outputs.guard`). Returns the
    counts.
    """
    from hsitool import __version__
    from hsitool.atomic import atomic_path
    from hsitool.ingest.mcapfile import McapChunkWriter
    from hsitool.ingest.mcapwalk import FileWalker
    from hsitool.ingest.schema import GOALS_TOPIC, METADATA_NAME, seal_metadata
    from hsitool.outputs import file_output, guard

    src, out = Path(src), Path(out)
    if not src.is_file():  # a folder, a FIFO or device, a broken link, nothing: said as such
        raise not_a_file(src, "file")
    if out.exists() and out.resolve() == src.resolve():
        raise InputError(out, "the output would overwrite the broken input; choose another -o")
    guard([file_output(out, "mcap")], [src], force=force)
    summary = RecoverSummary(path=str(out))
    readable = _readable_states(src)
    with atomic_path(out) as tmp:
        with open(tmp, "wb") as dst, open(src, "rb") as fh:
            w = McapChunkWriter(dst, library=f"hsitool {__version__} recover")
            copy = _Copier(w)
            kept_meta = _copy_records(FileWalker(fh, src, keep_cut={Opcode.CHUNK}), copy, summary)
            summary.messages = copy.messages
            summary.states = copy.states
            summary.agents = len(copy.agents)
            summary.goals = copy.summary_topics.get(GOALS_TOPIC, 0)
            summary.per_topic = dict(copy.summary_topics)
            # the metadata after the data, the hsitool record's counts those of what was kept
            original = next((m for name, m in kept_meta if name == METADATA_NAME), None)
            for name, meta in kept_meta:
                if name != METADATA_NAME:
                    w.add_metadata(name, meta)
            w.add_metadata(
                METADATA_NAME, seal_metadata(_recovered_metadata(src, summary, original))
            )
            summary.metadata = len(kept_meta) + (original is None)
            w.finish()
        _check_output(src, tmp, summary, readable)
    return summary


def _copy_records(
    walker: FileWalker, copy: _Copier, summary: RecoverSummary
) -> list[tuple[str, dict[str, str]]]:
    """Copy the intact records the walker reads; the metadata records kept, in file order (the
    walker's stop and why go into ``summary``)."""
    from hsitool.ingest.mcapwalk import RecordError

    kept_meta: list[tuple[str, dict[str, str]]] = []
    for rec in walker:
        if rec.op == Opcode.CHUNK:
            for op, body in _chunk_records(rec, summary):
                copy.record(op, body)
        elif rec.op == Opcode.METADATA:
            kept = _metadata_record(rec.body)
            if kept is not None:
                kept_meta.append(kept)
        elif rec.op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            try:
                copy.record(rec.op, rec.body)
            except RecordError:  # a corrupt structural record outside chunks: skipped
                continue
    summary.complete = walker.complete
    summary.stopped_at, summary.reason = walker.stopped_at, walker.reason
    return kept_meta


def _metadata_record(body: bytes) -> tuple[str, dict[str, str]] | None:
    """(name, record) of an intact metadata record; None for a corrupt one or an ``hsitool``
    record failing its CRC (lost: a record is synthesised)."""
    from hsitool.ingest.mcapwalk import RecordError, parse_record
    from hsitool.ingest.schema import METADATA_CRC_KEY, METADATA_NAME, metadata_crc

    try:
        rec = parse_record(Opcode.METADATA, body)
    except RecordError:  # a corrupt metadata record: skipped
        return None
    meta = dict(rec.metadata)
    if rec.name == METADATA_NAME:
        crc = meta.pop(METADATA_CRC_KEY, None)
        if crc is not None and crc != metadata_crc(meta):
            return None
    return str(rec.name), meta


def _readable_states(src: Path) -> int:
    """The states the normal reader reads from ``src`` (0 when it refuses the file)."""
    from hsitool.ingest.reader import read_track_points

    try:
        return sum(p.num_rows for p in read_track_points(src))
    except InputError:
        return 0


def _check_output(src: Path, tmp: Path, summary: RecoverSummary, readable: int) -> None:
    """Read the recovered log back with the normal reader before it takes the output's name:
    it must read (registry, tracks, metadata) and keep at least what the input read."""
    from hsitool.ingest.reader import read_metadata, read_track_points

    try:
        read_metadata(tmp)
        states = sum(p.num_rows for p in read_track_points(tmp))
    except InputError as err:
        raise InputError(
            src,
            f"nothing recovered: the salvaged records do not make a readable log "
            f"({err.reason}; {summary.bad_chunks} corrupt chunks skipped)",
        ) from err
    if states < readable:  # a bug in recover, never the input's fault
        raise InputError(
            src,
            f"nothing recovered: the salvaged log reads {states} states, the input {readable} "
            "(the input is readable as it is)",
        )
    summary.states = states


def _chunk_records(rec: Record, summary: RecoverSummary) -> list[tuple[int, bytes]]:
    """(opcode, body) of the records of a chunk: all of them when its CRC and records are
    intact (a bad one is counted and gives none), the complete ones at the start of a chunk
    cut short by the end of the file (no CRC to check)."""
    from hsitool.ingest.mcapwalk import (
        ChunkError,
        buffer_records,
        cut_chunk_prefix,
        decompress_chunk,
    )

    if not rec.complete:
        data = cut_chunk_prefix(rec.data)
        inner = [(op, data[a:b]) for op, a, b in buffer_records(data, rec.offset, partial=True)]
        summary.partial_messages = sum(1 for op, _b in inner if op == Opcode.MESSAGE)
        return inner
    try:
        data = decompress_chunk(rec.data, rec.offset)
        inner = [(op, data[a:b]) for op, a, b in buffer_records(data, rec.offset)]
    except ChunkError:
        summary.bad_chunks += 1
        return []
    summary.chunks += 1
    return inner


def _recovered_metadata(
    src: Path, summary: RecoverSummary, original: dict[str, str] | None
) -> dict[str, str]:
    """The ``hsitool`` record of the recovered log: the original's source description (or,
    when it was lost, an empty one with ``converter = recover``) with the counts of what was
    kept; states the original wrote that were not recovered are ``dropped.lost_in_recovery``
    (so rows_read = rows_written + rows_dropped still holds)."""
    from hsitool import __version__
    from hsitool.ingest.schema import SCHEMA_VERSION

    states = summary.states
    meta = (
        dict(original)
        if original is not None
        else {
            "schema_version": SCHEMA_VERSION,
            "dataset": "",
            "source_file": src.name,
            "run": "",
            "frame_rate_hz": "",
            "units": "m, m/s, rad, s",
            "conversions": f"recovered from {src.name} (its metadata record was lost)",
            "converter": "recover",
            "converter_version": __version__,
            "rows_read": str(states),
            "rows_dropped": "0",
        }
    )
    try:
        lost = max(int(meta.get("rows_written", "")) - states, 0)
    except ValueError:
        lost = 0
    if lost:
        meta["dropped.lost_in_recovery"] = str(lost)
        meta["rows_dropped"] = str(int(meta.get("rows_dropped") or 0) + lost)
    meta.update(
        {
            "rows_written": str(states),
            "frames": str(summary.per_topic.get("/tracks", 0)),
            "agents": str(summary.agents),
            "goals": str(summary.goals),
            "recovered.from": src.name,
            "recovered.by": __version__,
            "recovered.bad_chunks": str(summary.bad_chunks),
            "recovered.cut_chunk_messages": str(summary.partial_messages),
            "recovered.stopped_at": "" if summary.stopped_at is None else str(summary.stopped_at),
        }
    )
    return meta
