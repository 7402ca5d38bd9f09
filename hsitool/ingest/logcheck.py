"""One validation of a common-schema log, used by every reader (issue 28).

``info``, ``features``, ``discover``/``viz`` (through :mod:`hsitool.ingest.reader`) and
``watch`` (through :mod:`hsitool.ingest.follow`) refuse the same logs with the same line:

* the channels of the known topics: ``/tracks`` a ``foxglove.PointCloud`` (protobuf schema,
  protobuf messages), ``/agents`` an ``hsitool.AgentInfo`` and required with ``/tracks``,
  ``/goals`` / ``/obstacles`` their ``hsitool`` messages; one channel per known topic. Other
  channels (a viewer's, a foreign tool's) are allowed and ignored. So a foreign JSON MCAP, a
  log whose ``/tracks`` and ``/agents`` are exchanged, or one without ``/agents`` are refused
  before any message is decoded, not read as zero rows or as garbage;
* for indexed (complete) logs, every chunk index against the chunk record it points at
  (opcode, length, time range, size): chunks swapped, moved or removed after the summary was
  written are refused as such.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

from mcap.opcode import Opcode

from hsitool.errors import InputError
from hsitool.ingest.schema import AGENTS_TOPIC, GOALS_TOPIC, OBSTACLES_TOPIC, TRACKS_TOPIC

if TYPE_CHECKING:
    from mcap.records import ChunkIndex
    from mcap.summary import Summary

__all__ = [
    "EXPECTED",
    "ChannelInfo",
    "TruncatedLogError",
    "check_channels",
    "check_chunk_indexes",
    "check_complete_log",
    "check_structure",
    "check_summary",
]

#: topic -> schema name of the common schema (schema and message encoding: protobuf).
EXPECTED = {
    TRACKS_TOPIC: "foxglove.PointCloud",
    AGENTS_TOPIC: "hsitool.AgentInfo",
    GOALS_TOPIC: "hsitool.Goal",
    OBSTACLES_TOPIC: "hsitool.StaticObstacle",
}


@dataclass(frozen=True)
class ChannelInfo:
    """What the check needs of one channel (from a summary or from records as they come)."""

    topic: str
    message_encoding: str
    schema_name: str | None  # None: its schema record is absent
    schema_encoding: str


def check_channels(path: str | Path, channels: Iterable[ChannelInfo]) -> None:
    """Refuse a log whose known topics break the common schema (see the module doc)."""
    seen: dict[str, ChannelInfo] = {}
    for ch in channels:
        if ch.topic not in EXPECTED:
            continue  # another tool's channel: allowed, not read
        if ch.topic in seen:
            raise InputError(path, f"two channels named {ch.topic}: not a common-schema log")
        seen[ch.topic] = ch
        want = EXPECTED[ch.topic]
        got = (ch.schema_name, ch.schema_encoding, ch.message_encoding)
        if got != (want, "protobuf", "protobuf"):
            schema = "no schema" if ch.schema_name is None else f"schema {ch.schema_name!r}"
            raise InputError(
                path,
                f"channel {ch.topic} has {schema} ({ch.schema_encoding or 'no'} encoding) and "
                f"{ch.message_encoding!r} messages, expected {want} (protobuf): not a "
                "common-schema log",
                field=ch.topic,
            )
    if TRACKS_TOPIC not in seen:
        raise InputError(
            path, f"no {TRACKS_TOPIC} channel: not a common-schema log (convert it with ingest)"
        )
    if AGENTS_TOPIC not in seen:
        raise InputError(
            path,
            f"no {AGENTS_TOPIC} channel: the agents of {TRACKS_TOPIC} have no ids "
            "(not a complete common-schema log)",
        )


def summary_channels(summary: Summary) -> list[ChannelInfo]:
    """The channels of an MCAP summary as :class:`ChannelInfo`."""
    out = []
    for ch in summary.channels.values():
        schema = summary.schemas.get(ch.schema_id)
        out.append(
            ChannelInfo(
                ch.topic,
                ch.message_encoding,
                None if schema is None else schema.name,
                "" if schema is None else schema.encoding,
            )
        )
    return out


_CHUNK_HEAD = struct.Struct("<BQQQQ")  # opcode, length, start time, end time, uncompressed size


def check_chunk_indexes(
    path: str | Path, fh: IO[bytes], size: int, chunk_indexes: Sequence[ChunkIndex]
) -> None:
    """Each chunk index points at a chunk record of its length, time range and size."""
    for n, ci in enumerate(chunk_indexes, start=1):
        at = ci.chunk_start_offset
        head = b""
        if at > 0 and at + ci.chunk_length <= size:
            fh.seek(at)
            head = fh.read(_CHUNK_HEAD.size)
        ok = len(head) == _CHUNK_HEAD.size
        if ok:
            op, length, start, end, usize = _CHUNK_HEAD.unpack(head)
            ok = (op, 9 + length, start, end, usize) == (
                Opcode.CHUNK,
                ci.chunk_length,
                ci.message_start_time,
                ci.message_end_time,
                ci.uncompressed_size,
            )
        if not ok:
            raise InputError(
                path,
                f"corrupt MCAP: chunk {n} of the summary's index (byte {at}) is not there "
                "(chunks moved, swapped or removed; `hsitool recover` salvages the intact ones)",
            )
    fh.seek(0)


def check_complete_log(path: str | Path) -> None:
    """The indexed readers' check (:func:`check_summary`) of a log that is complete (footer
    and summary there); a log still growing or cut short (no footer) is left to the record by
    record checks of its reader."""
    from mcap.reader import make_reader

    p = Path(path)
    if not p.is_file():
        return
    from hsitool.ingest.mcapwalk import MAGIC

    with open(p, "rb") as fh:
        head = fh.read(len(MAGIC))
        fh.seek(0, 2)
        if head != MAGIC or fh.tell() < 2 * len(MAGIC):  # empty or still being written
            return
        fh.seek(-len(MAGIC), 2)
        if fh.read(len(MAGIC)) != MAGIC:  # no closing magic yet: growing or cut
            return
        try:
            check_structure(fh, p)
        except TruncatedLogError:
            return
        try:
            summary = make_reader(fh).get_summary()
        except Exception as err:  # McapError, ValueError, EOFError, struct.error
            raise InputError(p, f"corrupt MCAP summary ({type(err).__name__}: {err})") from err
        check_summary(p, fh, summary)


def check_summary(path: str | Path, fh: IO[bytes], summary: Summary | None) -> None:
    """The whole check of an indexed log: its channels, then its chunk indexes."""
    if summary is None:
        raise InputError(path, "no MCAP summary: not an indexed log (`hsitool recover` indexes it)")
    check_channels(path, summary_channels(summary))
    fh.seek(0, 2)
    size = fh.tell()
    check_chunk_indexes(path, fh, size, summary.chunk_indexes)


class TruncatedLogError(InputError):
    """An MCAP log cut short (no footer): ``hsitool recover`` salvages its complete chunks."""

    def __init__(self, path: str | Path, what: str) -> None:
        super().__init__(
            path,
            f"truncated MCAP log ({what}); `hsitool recover {path} -o FIXED.mcap` "
            "salvages its complete chunks",
        )


_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc


def check_structure(fh: IO[bytes], path: str | Path) -> None:
    """Magic at both ends and the footer's summary CRC; truncation is a TruncatedLogError."""
    from hsitool.ingest.mcapwalk import MAGIC

    fh.seek(0, 2)
    size = fh.tell()
    fh.seek(0)
    head = fh.read(len(MAGIC))
    if head != MAGIC:
        raise InputError(path, "not an MCAP file (no MCAP magic at byte 0)")
    tail_len = _FOOTER.size + len(MAGIC)
    if size < len(MAGIC) + tail_len:
        raise TruncatedLogError(path, f"{size} bytes, no footer")
    fh.seek(size - tail_len)
    tail = fh.read(tail_len)
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != Opcode.FOOTER:
        raise TruncatedLogError(path, "no footer at the end")
    _op, _len, summary_start, _off, crc = _FOOTER.unpack_from(tail)
    if crc and summary_start:
        footer_at = size - tail_len
        if not len(MAGIC) <= summary_start <= footer_at:
            raise InputError(path, f"corrupt MCAP footer (summary at byte {summary_start})")
        fh.seek(summary_start)
        body = fh.read(footer_at - summary_start)
        got = zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(body))
        if got != crc:
            raise InputError(path, f"corrupt MCAP summary at byte {summary_start} (CRC mismatch)")
    fh.seek(0)
