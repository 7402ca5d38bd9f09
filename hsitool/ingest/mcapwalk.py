"""The one walker over MCAP records: the reader, the follower and ``recover`` all use it.

An MCAP file is the magic, then records ``opcode (u8), length (u64), body`` (opcodes are
``mcap``'s :class:`~mcap.opcode.Opcode`, declared nowhere else); a chunk record's records are
the same framing, compressed. Two walks cover every use:

* :func:`buffer_records` walks the records of a byte buffer (a decompressed chunk, or a cut
  chunk's decompressible prefix with ``partial=True``);
* :class:`FileWalker` walks a file front to back without its summary (a log still being written,
  or cut short): it hands on whole records with their byte offsets, waits for the rest of a
  record when told to (live logs), and stops at the data-end record, the end of the file or the
  first impossible record header, saying where and why.

Bodies of structural records are parsed by ``mcap``'s record classes (:func:`parse_record`).
``mcap``'s :class:`~mcap.stream_reader.StreamReader` is not the walk itself: it gives no
record offsets (the error lines name them), cannot resume a record the writer has not finished
(it raises at the end of the data) and drops a cut chunk's intact prefix, which ``recover``
keeps; ``bench/bench_walk.py`` measures it against this walker. The indexed, time-ordered
message path of :mod:`hsitool.ingest.reader` is :func:`iter_chunk_messages` (chunks in time
order, their records walked by :func:`buffer_records`, the chunk CRC computed in a second
thread); the follower's is :func:`chunk_messages`.
"""

from __future__ import annotations

import functools
import io
import itertools
import struct
import zlib
from collections.abc import Callable, Container, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from mcap.opcode import Opcode

from hsitool.errors import InputError

if TYPE_CHECKING:
    from mcap.records import ChunkIndex

__all__ = [
    "MAGIC",
    "MAX_RECORD",
    "RECORD_HEAD",
    "ChunkError",
    "FileWalker",
    "Opcode",
    "Record",
    "RecordError",
    "buffer_records",
    "chunk_messages",
    "chunks_in_time_order",
    "cut_chunk_prefix",
    "decompress_chunk",
    "iter_chunk_messages",
    "parse_record",
]

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
MESSAGE_FIXED = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
MAX_RECORD = 1 << 31  # a record claiming more is corrupt (hsitool's chunks are a few MiB)
_CHUNK_FIXED = 8 + 8 + 8 + 4  # start, end, uncompressed size, uncompressed CRC


class ChunkError(ValueError):
    """A chunk that cannot be read as written: bad CRC, undecodable, or records cut short."""

    def __init__(self, offset: int, message: str) -> None:
        self.offset = offset
        super().__init__(f"chunk at byte {offset}: {message}")


class RecordError(ValueError):
    """A record (at byte ``offset``) whose body does not parse as its opcode says."""

    def __init__(self, offset: int, message: str) -> None:
        self.offset = offset
        super().__init__(message)


# -- records of a buffer -----------------------------------------------------------------------


def buffer_records(
    data: bytes | memoryview, offset: int, *, partial: bool = False
) -> Iterator[tuple[int, int, int]]:
    """``(opcode, start, end)`` of each record of ``data``; its body is ``data[start:end]``.

    ``offset`` is the chunk's byte offset in the file, for :class:`ChunkError`: a record that
    runs past the buffer is one, unless ``partial`` (a cut chunk's prefix), where the walk stops
    before it.
    """
    unpack = RECORD_HEAD.unpack_from
    pos, n = 0, len(data)
    while pos < n:
        if pos + 9 > n:
            if partial:
                return
            raise ChunkError(offset, f"record at {pos} cut short")
        op, length = unpack(data, pos)
        if pos + 9 + length > n:
            if partial:
                return
            raise ChunkError(offset, f"record at {pos} runs past the chunk")
        yield op, pos + 9, pos + 9 + length
        pos += 9 + length


def _chunk_header(rec: bytes | memoryview, offset: int) -> tuple[str, int, int, int, int]:
    """(compression, uncompressed size, CRC, records start, records length) of a chunk record
    ``rec`` (opcode included)."""
    unpack = struct.unpack_from
    try:
        usize, crc = unpack("<QI", rec, 9 + 16)
        off = 9 + _CHUNK_FIXED
        clen = unpack("<I", rec, off)[0]
        comp = bytes(rec[off + 4 : off + 4 + clen]).decode("utf-8", errors="replace")
        off += 4 + clen
        dlen = unpack("<Q", rec, off)[0]
    except struct.error as err:
        raise ChunkError(offset, f"header cut short ({err})") from err
    return comp, usize, crc, off + 8, dlen


def decompress_chunk(rec: bytes | memoryview, offset: int, *, verify: bool = True) -> bytes:
    """The records of one chunk record ``rec`` (opcode included), CRC-checked.

    ``offset`` is the chunk's byte offset in the file, for :class:`ChunkError` messages. The
    chunk's ``uncompressed_crc`` (CRC32 of the decompressed records, 0 = none) is checked as
    ``mcap``'s readers do with ``validate_crcs`` (``verify=False`` skips it: benchmarks only).
    """
    comp, usize, crc, start, dlen = _chunk_header(rec, offset)
    if start + dlen > len(rec):
        raise ChunkError(offset, f"records need {dlen} bytes, the record holds fewer")
    data = rec[start : start + dlen]
    try:
        if comp == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif comp == "lz4":
            import lz4.frame

            out = lz4.frame.decompress(data)
        elif comp:
            raise ChunkError(offset, f"unsupported compression {comp!r}")
        else:
            out = bytes(data)
    except ChunkError:
        raise
    except Exception as err:  # zstd.ZstdError, lz4's RuntimeError: any decoder failure
        raise ChunkError(offset, f"cannot decompress ({comp}: {err})") from err
    if len(out) != usize:
        raise ChunkError(offset, f"decompressed to {len(out)} bytes, expected {usize}")
    if verify and crc and zlib.crc32(out) != crc:
        raise ChunkError(offset, "CRC mismatch (the chunk is corrupt)")
    return out


def cut_chunk_prefix(rec: bytes | memoryview) -> bytes:
    """What decompresses of a chunk record cut short (opcode included): its first records, no
    CRC to check; empty when the header is cut, the compression unknown or the decoder stops
    at once."""
    try:
        comp, _usize, _crc, start, _dlen = _chunk_header(rec, 0)
        data = bytes(rec[start:])
        if comp == "zstd":
            import zstandard

            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        if comp == "lz4":
            import lz4.frame

            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
        return b"" if comp else data  # an unknown compression: nothing to read
    except Exception:  # header cut, or the decoder stops at the cut: nothing to salvage
        return b""


def _messages(
    data: bytes,
    offset: int,
    channel_ids: set[int] | None,
    start: int | None,
    end: int | None,
) -> list[tuple[int, int, bytes]]:
    """``(log_time, channel_id, data)`` of the message records of a decompressed chunk, in
    log-time order (``channel_ids`` None: every channel)."""
    unpack = struct.unpack_from
    view = memoryview(data)
    out: list[tuple[int, int, bytes]] = []
    ordered = True
    last = -1
    message = int(Opcode.MESSAGE)
    for op, body, stop in buffer_records(data, offset):
        if op != message:
            continue
        if stop - body < MESSAGE_FIXED:
            raise ChunkError(offset, f"message at {body - 9} is cut short")
        ch, _seq, stamp = unpack("<HIQ", data, body)
        if (
            (channel_ids is None or ch in channel_ids)
            and (start is None or stamp >= start)
            and (end is None or stamp < end)
        ):
            out.append((stamp, ch, bytes(view[body + MESSAGE_FIXED : stop])))
            if stamp < last:
                ordered = False
            last = stamp
    if not ordered:
        out.sort(key=lambda m: m[0])
    return out


def chunk_messages(rec: bytes | memoryview, offset: int) -> list[tuple[int, int, bytes]]:
    """``(log_time, channel_id, data)`` of every message of one whole chunk record ``rec``
    (opcode included) at byte ``offset``, CRC-checked, in log-time order (the follower's)."""
    if len(rec) < 9 or rec[0] != Opcode.CHUNK:
        raise ChunkError(offset, "no chunk record there (file cut or corrupt)")
    return _messages(decompress_chunk(rec, offset), offset, None, None, None)


@functools.cache
def _crc_pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-crc")


def iter_chunk_messages(
    stream: IO[bytes],
    chunk_indexes: Sequence[ChunkIndex],
    channel_ids: set[int],
    start: int | None = None,
    end: int | None = None,
    where: list[int] | None = None,
    *,
    verify_crc: bool = True,
) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(log_time, channel_id, data)`` of the given channels, chunk by chunk.

    ``where[0]`` is set to the byte offset of the chunk being read (for error messages); a chunk
    whose CRC or records are wrong raises :class:`ChunkError` (``verify_crc=False`` skips the
    CRC: benchmarks only).

    A lean reader for files whose chunks do not overlap in time (what
    :class:`~hsitool.ingest.mcapfile.McapChunkWriter` writes): chunks are visited in time order
    and decompressed one at a time; ``start`` inclusive, ``end`` exclusive [ns]. Messages of one
    chunk are yielded in log-time order.
    """
    unpack = struct.unpack_from
    for ci in sorted(chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
        if where is not None:
            where[0] = ci.chunk_start_offset
        if end is not None and ci.message_start_time >= end:
            break
        if not _wanted(ci, channel_ids, start):
            continue
        stream.seek(ci.chunk_start_offset)
        rec = stream.read(ci.chunk_length)
        if len(rec) < ci.chunk_length or rec[0] != Opcode.CHUNK:
            raise ChunkError(ci.chunk_start_offset, "no chunk record there (file cut or corrupt)")
        data = decompress_chunk(rec, ci.chunk_start_offset, verify=False)
        crc = unpack("<I", rec, 9 + 24)[0]
        # CRC32 in a second thread (zlib releases the GIL) while the records are sliced out
        crc_done = _crc_pool().submit(zlib.crc32, data) if verify_crc and crc else None
        out = _messages(data, ci.chunk_start_offset, channel_ids, start, end)
        if crc_done is not None and crc_done.result() != crc:
            raise ChunkError(ci.chunk_start_offset, "CRC mismatch (the chunk is corrupt)")
        yield from out


def _wanted(ci: ChunkIndex, channel_ids: set[int], start: int | None) -> bool:
    """Whether the chunk may hold messages of ``channel_ids`` from ``start`` on."""
    if start is not None and ci.message_end_time < start:
        return False
    indexed = ci.message_index_offsets
    return not indexed or bool(channel_ids & indexed.keys())


def chunks_in_time_order(chunk_indexes: Sequence[ChunkIndex]) -> bool:
    """True when chunks, sorted by start time, do not overlap (fast reading applies)."""
    idx = sorted(chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
    return all(b.message_start_time >= a.message_end_time for a, b in itertools.pairwise(idx))


# -- records of a file -------------------------------------------------------------------------


@dataclass(frozen=True)
class Record:
    """One record of a file: its byte ``offset``, opcode, declared body ``length`` and
    ``data`` (the whole record, opcode and length included; for a record cut short, what the
    file holds of it)."""

    offset: int
    op: int
    length: int
    data: bytes

    @property
    def complete(self) -> bool:
        return len(self.data) == 9 + self.length

    @property
    def body(self) -> bytes:
        return self.data[9:]


def parse_record(op: int, body: bytes, offset: int = -1) -> Any:
    """The ``mcap.records`` object of a Schema, Channel, Message or Metadata record's body
    (None for other opcodes); a body that does not parse is a :class:`RecordError`."""
    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema

    stream = ReadDataStream(io.BytesIO(body))
    try:
        if op == Opcode.SCHEMA:
            return Schema.read(stream)
        if op == Opcode.CHANNEL:
            return Channel.read(stream)
        if op == Opcode.MESSAGE:
            return Message.read(stream, len(body))
        if op == Opcode.METADATA:
            return Metadata.read(stream)
    except (McapError, ValueError, struct.error) as err:  # EndOfFile, UnicodeDecodeError
        name = Opcode(op).name.lower()
        raise RecordError(offset, f"bad {name} record ({type(err).__name__}: {err})") from err
    return None


class FileWalker:
    """The records of an MCAP file ``fh`` front to back, read without its summary.

    Iterating yields every whole :class:`Record` after the magic and stops at the data-end
    (or footer) record (``complete`` True), at the end of the file, or at a record header that
    cannot be (its length over :data:`MAX_RECORD`; with ``strict``, opcode 0 too, which is
    then an :class:`~hsitool.errors.InputError` naming the byte). ``stopped_at`` / ``reason``
    tell where and why it stopped; a record cut short by the end of the file is yielded as it
    is (``Record.complete`` False) when its opcode is in ``keep_cut``.

    ``wait(attempt)`` (a live log): called when the file ends inside the magic or a record,
    with 0, 1, 2, ... for one read; True means the caller has waited and the read is tried
    again, False that the data will not come (the walk stops there). Without it the file is
    read as it is.
    """

    def __init__(
        self,
        fh: IO[bytes],
        path: str | Path,
        *,
        wait: Callable[[int], bool] | None = None,
        strict: bool = False,
        keep_cut: Container[int] = (),
    ) -> None:
        self.fh = fh
        self.path = path
        self.wait = wait
        self.strict = strict
        self.keep_cut = keep_cut
        self.offset = 0  # the next record's byte offset
        self.complete = False
        self.stopped_at: int | None = None
        self.reason = ""

    def _read(self, n: int) -> bytes:
        """``n`` bytes from :attr:`offset` (fewer when they do not come)."""
        attempt = 0
        while True:
            size = self.fh.seek(0, io.SEEK_END)  # never ask for more than there is: a corrupt
            self.fh.seek(self.offset)  # length would allocate that much
            data = self.fh.read(max(min(n, size - self.offset), 0))
            if len(data) == n or self.wait is None or not self.wait(attempt):
                return data
            attempt += 1

    def __iter__(self) -> Iterator[Record]:
        magic = self._read(len(MAGIC))
        if magic != MAGIC:
            raise InputError(self.path, "not an MCAP file (no MCAP magic at byte 0)")
        self.offset = len(MAGIC)
        while True:
            head = self._read(9)
            if len(head) < 9:
                self._stop("end of file inside the data section")
                return
            op, length = RECORD_HEAD.unpack(head)
            if length > MAX_RECORD or (self.strict and op == 0):
                if self.strict:
                    raise InputError(
                        self.path, f"corrupt MCAP record at byte {self.offset} (opcode {op})"
                    )
                self._stop("record cut short or corrupt length")
                return
            data = self._read(9 + length)
            at = self.offset
            if len(data) < 9 + length:
                self._stop("record cut short or corrupt length")
                if op in self.keep_cut:
                    yield Record(at, op, length, data)
                return
            self.offset += 9 + length
            if op in (Opcode.DATA_END, Opcode.FOOTER):
                self.complete = True
                return
            yield Record(at, op, length, data)

    def _stop(self, reason: str) -> None:
        self.stopped_at, self.reason = self.offset, reason
