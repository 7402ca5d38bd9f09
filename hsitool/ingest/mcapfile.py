"""A lean chunked MCAP writer for the ingest hot path.

It writes the same records as ``mcap.writer.Writer`` (header, schemas, channels, compressed
chunks with message indexes, metadata, and a summary with schemas, channels, statistics, chunk
and metadata indexes and summary offsets), but appends messages to a chunk as raw bytes with one
``struct.pack`` per message, and compresses a finished chunk in a background thread while the
next one is built. On a 1 M-row ATC file this is several times faster than ``Writer.add_message``
(which builds a record object and writes it field by field). Structural records reuse
``mcap.records`` so their encoding stays the library's.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from enum import StrEnum
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from hsitool.ingest.mcapwalk import MAGIC, MESSAGE_FIXED, Opcode

if TYPE_CHECKING:
    from mcap.records import (
        Channel,
        ChunkIndex,
        McapRecord,
        MetadataIndex,
        Schema,
        SummaryOffset,
    )

__all__ = ["Compression", "McapChunkWriter"]

_MSG_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_MESSAGE = int(Opcode.MESSAGE)  # a plain int packs faster per message


class Compression(StrEnum):
    """Chunk compression of a written log (``none`` is MCAP's empty name)."""

    NONE = "none"
    ZSTD = "zstd"
    LZ4 = "lz4"

    @classmethod
    def of(cls, value: str) -> Compression:
        """The member named ``value`` (``""`` is ``none``, as MCAP spells it); another name is
        an :class:`~hsitool.errors.OptionError` naming ``compression`` and the choices."""
        from hsitool.params import choice

        name = choice("compression", value or cls.NONE.value, tuple(c.value for c in cls))
        return cls(name)

    @property
    def mcap_name(self) -> str:
        """The name written in chunk records and indexes (none: the empty string)."""
        return "" if self is Compression.NONE else self.value


def _compress(data: bytes, compression: str, level: int) -> tuple[bytes, int]:
    crc = zlib.crc32(data)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=level).compress(data), crc
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.compress(data)), crc
    return data, crc


class McapChunkWriter:
    """Write an indexed, chunked MCAP stream.

    ``add_message`` appends one message; the caller must give non-decreasing log times per
    channel for the message index to be sorted (the track writer does). ``finish`` writes the
    summary and footer; the stream is not closed.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        chunk_size: int = 4 * 1024 * 1024,
        compression: str = Compression.ZSTD.value,
        level: int = 3,
        profile: str = "",
        library: str = "",
    ) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import Header

        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = Compression.of(compression).mcap_name  # unknown: OptionError
        self._level = level
        self._builder = RecordBuilder()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: defaultdict[int, int] = defaultdict(int)
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._parts: list[bytes] = []
        self._size = 0
        self._index: defaultdict[int, list[int]] = defaultdict(list)
        self._chunk_start: int | None = None
        self._chunk_end = 0
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-compress")
        self._pending: tuple[Future[tuple[bytes, int]], dict[str, Any]] | None = None
        stream.write(MAGIC)
        Header(profile=profile, library=library).write(self._builder)
        self._flush_builder()

    # -- registration ----------------------------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        from mcap.records import Schema

        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        schema.write(self._builder)
        self._flush_builder()
        return int(schema.id)

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        from mcap.records import Channel

        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        channel.write(self._builder)
        self._flush_builder()
        return int(channel.id)

    # -- messages --------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """Append one message (publish time = log time)."""
        if self._chunk_start is None or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        index = self._index[channel_id]
        index.append(log_time)
        index.append(self._size)
        self._parts.append(
            _MSG_HEADER.pack(_MESSAGE, MESSAGE_FIXED + len(data), channel_id, 0, log_time, log_time)
        )
        self._parts.append(data)
        self._size += 1 + 8 + MESSAGE_FIXED + len(data)
        self._channel_counts[channel_id] += 1
        self._message_count += 1
        if self._size >= self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        from mcap.records import Metadata, MetadataIndex

        self._finish_chunk()
        self._drain()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._builder)
        length = self._builder.count
        self._flush_builder()
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    # -- chunks ----------------------------------------------------------------------------
    def _finish_chunk(self) -> None:
        if not self._parts:
            return
        data = b"".join(self._parts)
        info = {
            "start": self._chunk_start or 0,
            "end": self._chunk_end,
            "index": {ch: np.asarray(v, dtype="<u8") for ch, v in self._index.items()},
            "size": len(data),
        }
        self._parts = []
        self._size = 0
        self._index = defaultdict(list)
        self._chunk_start = None
        self._chunk_end = 0
        self._drain()
        self._pending = (self._pool.submit(_compress, data, self._compression, self._level), info)

    def _drain(self) -> None:
        """Write the chunk being compressed, if any (keeps chunks in order)."""
        if self._pending is None:
            return
        future, info = self._pending
        self._pending = None
        compressed, crc = future.result()
        self._write_chunk(compressed, crc, info)

    def _write_chunk(self, compressed: bytes, crc: int, info: dict[str, Any]) -> None:
        from mcap.records import ChunkIndex

        comp = self._compression.encode()
        body = b"".join(
            (
                struct.pack("<QQQI", info["start"], info["end"], info["size"], crc),
                struct.pack("<I", len(comp)),
                comp,
                struct.pack("<Q", len(compressed)),
            )
        )
        chunk_offset = self._stream.tell()
        header = struct.pack("<BQ", Opcode.CHUNK, len(body) + len(compressed))
        self._stream.write(header)
        self._stream.write(body)
        self._stream.write(compressed)
        chunk_length = len(header) + len(body) + len(compressed)
        index_start = self._stream.tell()
        offsets: dict[int, int] = {}
        pos = index_start
        for ch in sorted(info["index"]):
            pairs = info["index"][ch]
            rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + pairs.nbytes, ch, pairs.nbytes)
            offsets[ch] = pos
            self._stream.write(rec)
            self._stream.write(pairs.tobytes())
            pos += len(rec) + pairs.nbytes
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=info["start"],
                message_end_time=info["end"],
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=pos - index_start,
                compression=self._compression,
                compressed_size=len(compressed),
                uncompressed_size=info["size"],
            )
        )
        if self._start_time is None or info["start"] < self._start_time:
            self._start_time = info["start"]
        self._end_time = max(self._end_time, info["end"])

    def flush(self) -> None:
        """Close the open chunk and write it (and every chunk before it) to the stream, so a
        reader following the file sees every message added so far; flushes the stream."""
        self._finish_chunk()
        self._drain()
        self._stream.flush()

    # -- finishing -------------------------------------------------------------------------
    def _flush_builder(self) -> None:
        self._stream.write(self._builder.end())  # type: ignore[no-untyped-call]

    def finish(self) -> None:
        """Write the last chunk, the summary section and the footer."""
        from mcap.data_stream import RecordBuilder
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset

        self._finish_chunk()
        self._drain()
        self._pool.shutdown()
        DataEnd(data_section_crc=0).write(self._builder)
        self._flush_builder()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: Sequence[McapRecord]) -> None:
            start = summary.count
            for r in records:
                r.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=summary.count - start,
                )
            )

        stats = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._channel_counts),
        )
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for off in offsets:
            off.write(summary)
        data: bytes = summary.end()  # type: ignore[no-untyped-call]
        crc = zlib.crc32(data)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        self._stream.write(data)
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(self._builder)
        self._flush_builder()
        self._stream.write(MAGIC)

    def abort(self) -> None:
        """Stop the compression thread without writing anything more."""
        self._pending = None
        self._pool.shutdown(wait=True, cancel_futures=True)
