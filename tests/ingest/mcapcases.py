"""Malformed common-schema logs made from a good one at the record level (issue 28): swapped
or missing chunks, a Channel record before its Schema, channels renamed, retyped or dropped,
foreign JSON logs. Each function reads ``src`` and writes ``dst``."""

from __future__ import annotations

import json
from pathlib import Path

from hsitool.ingest.mcapfile import McapChunkWriter
from hsitool.ingest.mcapwalk import MAGIC, Opcode, buffer_records


def records(data: bytes) -> list[tuple[int, int, bytes]]:
    """(offset, opcode, whole record) of every record between the magics."""
    inner = data[len(MAGIC) : -len(MAGIC)]
    return [(len(MAGIC) + a - 9, op, inner[a - 9 : b]) for op, a, b in buffer_records(inner, 0)]


def _chunk_groups(recs: list[tuple[int, int, bytes]]) -> list[list[int]]:
    """Indices of each chunk record with the message-index records that follow it."""
    groups: list[list[int]] = []
    for i, (_o, op, _r) in enumerate(recs):
        if op == Opcode.CHUNK:
            groups.append([i])
        elif op == Opcode.MESSAGE_INDEX and groups:
            groups[-1].append(i)
    return groups


def _write(dst: Path, recs: list[bytes]) -> Path:
    dst.write_bytes(MAGIC + b"".join(recs) + MAGIC)
    return dst


def swap_chunks(src: Path, dst: Path) -> Path:
    """The first two chunks (with their message indexes) exchanged; the summary kept as is."""
    recs = records(src.read_bytes())
    g = _chunk_groups(recs)
    assert len(g) >= 2, "needs two chunks"
    order = list(range(len(recs)))
    a, b = g[0], g[1]
    order[a[0] : b[-1] + 1] = b + a
    return _write(dst, [recs[i][2] for i in order])


def drop_first_chunk(src: Path, dst: Path) -> Path:
    """The first chunk and its message indexes removed (the rest, summary included, kept)."""
    recs = records(src.read_bytes())
    gone = set(_chunk_groups(recs)[0])
    return _write(dst, [r for i, (_o, _op, r) in enumerate(recs) if i not in gone])


def channel_before_schema(src: Path, dst: Path) -> Path:
    """The first Channel record moved before the first Schema record."""
    recs = [r for _o, _op, r in records(src.read_bytes())]
    ops = [r[0] for r in recs]
    s, c = ops.index(Opcode.SCHEMA), ops.index(Opcode.CHANNEL)
    channel = recs.pop(c)
    recs.insert(s, channel)
    return _write(dst, recs)


def rewrite(
    src: Path,
    dst: Path,
    *,
    topics: dict[str, str] | None = None,
    drop: tuple[str, ...] = (),
    schema_names: dict[str, str] | None = None,
    encodings: dict[str, str] | None = None,
    chunk_size: int = 1 << 20,
) -> Path:
    """Every message and metadata record of ``src`` written again, with channels renamed
    (``topics``), dropped, or given another schema name / message encoding (by old topic)."""
    from mcap.reader import make_reader

    topics, schema_names, encodings = topics or {}, schema_names or {}, encodings or {}
    with open(src, "rb") as fh, open(dst, "wb") as out:
        reader = make_reader(fh)
        w = McapChunkWriter(out, chunk_size=chunk_size)
        ids: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.topic in drop:
                continue
            if channel.id not in ids:
                assert schema is not None
                enc = encodings.get(channel.topic, channel.message_encoding)
                sid = w.register_schema(
                    schema_names.get(channel.topic, schema.name), enc, schema.data
                )
                ids[channel.id] = w.register_channel(
                    topics.get(channel.topic, channel.topic), enc, sid, dict(channel.metadata)
                )
            w.add_message(ids[channel.id], msg.log_time, msg.data)
        fh.seek(0)
        for rec in make_reader(fh).iter_metadata():
            w.add_metadata(rec.name, dict(rec.metadata))
        w.finish()
    return dst


def foreign_json(dst: Path, topic: str = "/tracks", with_metadata: bool = True) -> Path:
    """A JSON MCAP of another tool: ``topic`` carries JSON points (an hsitool-like metadata
    record copied in when ``with_metadata``)."""
    with open(dst, "wb") as out:
        w = McapChunkWriter(out)
        sid = w.register_schema("Points", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel(topic, "json", sid, {})
        for i in range(50):
            data = json.dumps({"points": [{"x": i * 0.1, "y": 0.0, "id": "a"}]}).encode()
            w.add_message(cid, i * 100_000_000, data)
        if with_metadata:
            w.add_metadata("hsitool", {"schema_version": "1", "rows_written": "50"})
        w.finish()
    return dst
