"""The hand-written MCAP chunk writer (ingest.mcapfile) against the mcap library (its reading
side is tests/ingest/test_mcapwalk.py)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from hsitool.errors import OptionError
from hsitool.ingest.mcapfile import Compression, McapChunkWriter
from hsitool.ingest.writer import SourceInfo, TrackWriter


def _messages(n: int, seed: int = 0) -> list[tuple[int, int, bytes]]:
    """(channel, log_time ns, payload): two channels, non-decreasing time per channel."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(0, 5_000_000, size=n)).astype(np.int64)
    return [
        (1 + int(i % 3 == 0), int(t[i]), rng.bytes(int(rng.integers(0, 300)))) for i in range(n)
    ]


def _write(path: Path, msgs: list[tuple[int, int, bytes]], compression: str) -> None:
    with path.open("wb") as fh:
        w = McapChunkWriter(fh, chunk_size=4096, compression=compression, profile="test")
        sid = w.register_schema("s", "raw", b"")
        a = w.register_channel("/a", "raw", sid, {"k": "v"})
        b = w.register_channel("/b", "raw", sid, {})
        assert (a, b) == (1, 2)
        for ch, stamp, data in msgs:
            w.add_message(ch, stamp, data)
        w.add_metadata("hsitool", {"x": "1"})
        w.finish()


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_written_file_passes_mcap_crc_validation(tmp_path: Path, compression: str) -> None:
    msgs = _messages(2000)
    path = tmp_path / "f.mcap"
    _write(path, msgs, compression)
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 10
        assert summary.statistics.message_count == len(msgs)
        messages = reader.iter_messages(log_time_order=False)
        got = [(c.id, m.log_time, m.data) for _s, c, m in messages]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert sorted(got, key=lambda r: (r[1], r[0])) == sorted(msgs, key=lambda r: (r[1], r[0]))
    assert meta == {"hsitool": {"x": "1"}}
    # the data-section CRC check of mcap's non-seeking reader too
    from mcap.stream_reader import StreamReader

    records = list(StreamReader(io.BytesIO(path.read_bytes()), validate_crcs=True).records)
    assert records


@pytest.mark.parametrize("compression", ["none", ""])
def test_none_is_written_uncompressed(tmp_path: Path, compression: str) -> None:
    path = tmp_path / "f.mcap"
    _write(path, _messages(200), compression)
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {""}  # MCAP's name of none


@pytest.mark.parametrize("bad", ["gzip", "ZSTD", "lz"])
def test_unknown_compression_is_an_option_error(tmp_path: Path, bad: str) -> None:
    """Not a silent fall-back to uncompressed chunks: the option and the choices named, and
    no file begun."""
    with pytest.raises(OptionError, match=rf"compression: '{bad}' is not one of none, zstd, lz4"):
        McapChunkWriter(io.BytesIO(), compression=bad)
    out = tmp_path / "log.mcap"
    with pytest.raises(OptionError, match="compression"):
        TrackWriter(out, SourceInfo("d", "src", "test"), compression=bad)
    assert list(tmp_path.iterdir()) == []
    assert [c.value for c in Compression] == ["none", "zstd", "lz4"]
