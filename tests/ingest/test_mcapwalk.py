"""The one MCAP record walker (ingest.mcapwalk) against the mcap library's own readers, on files
written by hsitool's chunk writer and by ``mcap.writer.Writer``: whole, cut and growing."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer

from hsitool.errors import InputError
from hsitool.ingest.mcapfile import McapChunkWriter
from hsitool.ingest.mcapwalk import (
    MAGIC,
    ChunkError,
    FileWalker,
    Opcode,
    RecordError,
    buffer_records,
    chunk_messages,
    chunks_in_time_order,
    cut_chunk_prefix,
    decompress_chunk,
    iter_chunk_messages,
    parse_record,
)

from .test_mcapfile import _messages, _write


@pytest.mark.parametrize("window", [(None, None), (0, 10**18), (2_000_000_000, 4_000_000_000)])
def test_fast_reader_equals_mcap_reader(tmp_path: Path, window: tuple[int | None, int | None]):
    msgs = _messages(3000, seed=1)
    path = tmp_path / "f.mcap"
    _write(path, msgs, "zstd")
    lo, hi = window
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None and chunks_in_time_order(summary.chunk_indexes)
        fast = list(iter_chunk_messages(fh, summary.chunk_indexes, {1}, lo, hi))
    expected = [
        (stamp, ch, data)
        for ch, stamp, data in msgs
        if ch == 1 and (lo is None or stamp >= lo) and (hi is None or stamp < hi)
    ]
    assert [m[0] for m in fast] == sorted(m[0] for m in expected)
    assert sorted(fast) == sorted(expected)


def test_overlapping_chunks_are_detected(tmp_path: Path) -> None:
    """A file from another writer whose chunks overlap in time is not given to the fast
    reader (which assumes time-ordered chunks)."""
    path = tmp_path / "overlap.mcap"
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=200)
        w.start()
        sid = w.register_schema("s", "raw", b"")
        ch = w.register_channel("/a", "raw", sid)
        for stamp in [*range(0, 100, 10), *range(5, 100, 10)]:  # two interleaved passes
            w.add_message(ch, stamp, b"x" * 40, stamp)
        w.finish()
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 2
        assert not chunks_in_time_order(summary.chunk_indexes)


def test_fast_reader_sorts_messages_within_a_chunk(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with path.open("wb") as fh:
        w = McapChunkWriter(fh, chunk_size=1 << 20, compression="zstd")
        sid = w.register_schema("s", "raw", b"")
        a = w.register_channel("/a", "raw", sid, {})
        b = w.register_channel("/b", "raw", sid, {})
        for stamp, ch in [(30, a), (10, b), (20, a), (5, b)]:
            w.add_message(ch, stamp, bytes([stamp]))
        w.finish()
    with path.open("rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
        assert summary is not None
        got = list(iter_chunk_messages(fh, summary.chunk_indexes, {a, b}))
    assert [m[0] for m in got] == [5, 10, 20, 30]


def _mcap_writer_file(path: Path) -> Path:
    """A file of mcap's own writer: chunked (lz4), schemas and channels inside chunks too."""
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=300)
        w.start(profile="x", library="mcap")
        sid = w.register_schema("s", "raw", b"schema")
        ch = w.register_channel("/a", "raw", sid, {"k": "v"})
        for i in range(40):
            w.add_message(ch, 10 * i, bytes([i]) * (i % 7), 10 * i)
        w.add_metadata("m", {"a": "b"})
        w.finish()
    return path


@pytest.mark.parametrize("writer", ["hsitool", "mcap"])
def test_file_walk_equals_mcap_stream_reader(tmp_path: Path, writer: str) -> None:
    """Every record of the data section, at its byte offset, as mcap's StreamReader reads
    it; the chunks' records as its breakup_chunk reads them."""
    path = tmp_path / "f.mcap"
    if writer == "hsitool":
        _write(path, _messages(500), "zstd")
    else:
        _mcap_writer_file(path)
    data = path.read_bytes()
    with path.open("rb") as fh:
        walker = FileWalker(fh, path)
        recs = list(walker)
    assert walker.complete and walker.stopped_at is None
    theirs = list(StreamReader(io.BytesIO(data), emit_chunks=True).records)
    ours = [r for r in recs if r.op != Opcode.HEADER]
    assert [Opcode(r.op).name for r in ours] == [
        type(t).__name__.upper().replace("INDEX", "_INDEX") for t in theirs[1 : len(ours) + 1]
    ]
    assert all(data[r.offset : r.offset + len(r.data)] == r.data and r.complete for r in recs)
    chunks = [(r, t) for r, t in zip(ours, theirs[1:], strict=False) if r.op == Opcode.CHUNK]
    assert chunks
    for rec, chunk in chunks:
        assert isinstance(chunk, Chunk)
        inner = decompress_chunk(rec.data, rec.offset)
        mine = [parse_record(op, inner[a:b]) for op, a, b in buffer_records(inner, rec.offset)]
        assert mine == breakup_chunk(chunk, validate_crc=True)
        msgs = [m for m in mine if isinstance(m, Message)]
        assert chunk_messages(rec.data, rec.offset) == [
            (m.log_time, m.channel_id, m.data) for m in msgs
        ]


def _big_chunks(path: Path, compression: str = "zstd") -> Path:
    """Chunks of 256 KiB: several compressed blocks each, so a cut one has a readable prefix
    (zstd and lz4 decode block by block)."""
    with path.open("wb") as fh:
        w = McapChunkWriter(fh, chunk_size=1 << 18, compression=compression)
        sid = w.register_schema("s", "raw", b"")
        ch = w.register_channel("/a", "raw", sid, {})
        for _ch, stamp, data in _messages(8000):
            w.add_message(ch, stamp, data)
        w.finish()
    return path


def test_cut_file_stops_at_the_cut_and_keeps_the_cut_chunk(tmp_path: Path) -> None:
    whole = _big_chunks(tmp_path / "f.mcap")
    data = whole.read_bytes()
    with whole.open("rb") as fh:
        chunks = [r for r in FileWalker(fh, whole) if r.op == Opcode.CHUNK]
    assert len(chunks) > 3
    cut_at = chunks[3].offset + len(chunks[3].data) // 2
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:cut_at])
    with cut.open("rb") as fh:
        walker = FileWalker(fh, cut, keep_cut={Opcode.CHUNK})
        recs = list(walker)
    assert not walker.complete
    assert (walker.stopped_at, walker.reason) == (
        chunks[3].offset,
        "record cut short or corrupt length",
    )
    assert not recs[-1].complete and recs[-1].offset == chunks[3].offset
    assert all(r.complete for r in recs[:-1])
    # the cut chunk's intact prefix: the first messages of the whole chunk
    prefix = cut_chunk_prefix(recs[-1].data)
    got = [prefix[a:b] for op, a, b in buffer_records(prefix, 0, partial=True)]
    want = decompress_chunk(chunks[3].data, chunks[3].offset)
    assert 0 < len(got) < len(list(buffer_records(want, 0)))
    assert got == [want[a:b] for _op, a, b in buffer_records(want, 0)][: len(got)]
    with pytest.raises(ChunkError, match="chunk at byte 7: record at"):
        list(buffer_records(prefix, 7))
    # without keep_cut, and cut inside a record header
    with cut.open("rb") as fh:
        assert [r.offset for r in FileWalker(fh, cut)] == [r.offset for r in recs[:-1]]
    cut.write_bytes(data[: chunks[3].offset + 5])
    with cut.open("rb") as fh:
        walker = FileWalker(fh, cut, keep_cut={Opcode.CHUNK})
        assert all(r.complete for r in walker)
    assert walker.reason == "end of file inside the data section"


@pytest.mark.parametrize("compression", ["lz4", "none", "zstd"])
def test_cut_chunk_prefix_of_each_compression(tmp_path: Path, compression: str) -> None:
    path = _big_chunks(tmp_path / "f.mcap", compression)
    with path.open("rb") as fh:
        rec = next(r for r in FileWalker(fh, path) if r.op == Opcode.CHUNK)
    whole = decompress_chunk(rec.data, rec.offset)
    prefix = cut_chunk_prefix(rec.data[: len(rec.data) * 3 // 4])
    assert len(prefix) > 0 and whole.startswith(prefix)
    unknown = bytearray(rec.data)
    name_at = 9 + 28 + 4
    if compression != "none":
        unknown[name_at] ^= 0x20  # zstd -> Zstd, lz4 -> Lz4: not a compression
        assert cut_chunk_prefix(bytes(unknown)) == b""
    assert cut_chunk_prefix(rec.data[:20]) == b""


def test_growing_file_waits_for_the_rest_of_a_record(tmp_path: Path) -> None:
    """A live log: the file ends inside a record; ``wait`` (the follower's poll) lets the
    writer add the rest, and the walk goes on from the same record."""
    whole = tmp_path / "f.mcap"
    _write(whole, _messages(1500), "zstd")
    data = whole.read_bytes()
    with whole.open("rb") as fh:
        ref = [(r.offset, r.op) for r in FileWalker(fh, whole)]
    path = tmp_path / "live.mcap"
    steps = [4, 200, len(data) // 3, len(data) // 2, len(data)]
    path.write_bytes(data[: steps[0]])
    attempts: list[int] = []

    def wait(attempt: int) -> bool:
        attempts.append(attempt)
        if attempt == 1:  # nothing new on the first poll: a second one
            size = path.stat().st_size
            with path.open("ab") as out:
                out.write(data[size : next(s for s in steps if s > size)])
        return True

    with path.open("rb") as fh:
        walker = FileWalker(fh, path, wait=wait)
        got = [(r.offset, r.op) for r in walker]
    assert got == ref and walker.complete
    assert attempts.count(0) == len(steps) - 1 and set(attempts) == {0, 1}


def test_impossible_headers(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    _write(path, _messages(100), "zstd")
    data = path.read_bytes()
    with path.open("rb") as fh:
        second = [r.offset for r in FileWalker(fh, path)][1]
    bad = tmp_path / "bad.mcap"
    for head, strict_line in [
        (b"\x00" + (3).to_bytes(8, "little"), f"corrupt MCAP record at byte {second} (opcode 0)"),
        (b"\x03" + (1 << 40).to_bytes(8, "little"), f"at byte {second} (opcode 3)"),
    ]:
        bad.write_bytes(data[:second] + head + data[second + 9 :])
        with (
            bad.open("rb") as fh,
            pytest.raises(InputError, match=strict_line.replace("(", r"\(").replace(")", r"\)")),
        ):
            list(FileWalker(fh, bad, strict=True))
        with bad.open("rb") as fh:
            walker = FileWalker(fh, bad)
            recs = list(walker)
        if head[0] == 0:  # lenient: an unknown record, walked over
            assert recs[1].op == 0 and recs[1].complete
        else:
            assert len(recs) == 1 and walker.stopped_at == second
    for short in (b"", b"\x89MCAP", b"not an mcap at all"):
        bad.write_bytes(short)
        with bad.open("rb") as fh, pytest.raises(InputError, match="no MCAP magic"):
            list(FileWalker(fh, bad))
    assert data[:8] == MAGIC


def test_parse_record_uses_mcaps_records() -> None:
    from mcap.data_stream import RecordBuilder

    b = RecordBuilder()
    for rec in (
        Schema(id=2, name="n", encoding="e", data=b"d"),
        Channel(id=3, topic="/t", message_encoding="m", schema_id=2, metadata={"a": "b"}),
        Message(channel_id=3, sequence=1, log_time=5, publish_time=6, data=b"xy"),
        Metadata(name="hsitool", metadata={"k": "v"}),
    ):
        rec.write(b)
    data = b.end()
    parsed = [parse_record(op, data[a:b], 0) for op, a, b in buffer_records(data, 0)]
    assert [type(p).__name__ for p in parsed] == ["Schema", "Channel", "Message", "Metadata"]
    assert parsed[1].metadata == {"a": "b"} and parsed[2].data == b"xy"
    assert parse_record(Opcode.STATISTICS, b"") is None
    with pytest.raises(RecordError, match="bad channel record") as err:
        parse_record(Opcode.CHANNEL, b"\x03\x00\x02\x00\xff\x00\x00\x00/t", 77)
    assert err.value.offset == 77
