"""Following a growing MCAP log (ingest.follow): whole records only, waiting while it grows,
the idle timeout, and corruption named as the indexed reader names it."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from hsitool.errors import InputError
from hsitool.ingest.follow import FollowedLog, McapFollower, follow_tracks
from hsitool.ingest.mcapwalk import FileWalker, Opcode

from .faults import assert_fault, flip_bit, run_main
from .mcaplogs import same_table, tracks_table, write_log


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(tmp_path_factory.mktemp("log") / "log.mcap", frames=200)


def _rows(follower: McapFollower, state: FollowedLog | None = None) -> object:
    import pyarrow as pa

    return pa.Table.from_batches(list(follow_tracks(follower, state)))


def test_a_log_growing_in_pieces_reads_as_the_whole(log: Path, tmp_path: Path) -> None:
    """The writer appends ~1/7 of the file per poll, cutting records anywhere: the follower
    waits at each cut and ends with every row, the registry and the goals."""
    data = log.read_bytes()
    live = tmp_path / "live.mcap"
    live.write_bytes(data[:5])
    polls: list[float] = []

    def sleep(seconds: float) -> None:  # the writer's next flush, instead of time passing
        polls.append(seconds)
        size = live.stat().st_size
        with live.open("ab") as out:
            out.write(data[size : size + len(data) // 7 + 1])

    state = FollowedLog()
    follower = McapFollower(live, follow=True, poll_s=0.5, idle_timeout=2.0, sleep=sleep)
    table = _rows(follower, state)
    assert (
        follower.complete and len(polls) >= 5 and set(polls) == {0.5}
    )  # data end before the summary
    assert same_table(table, tracks_table(log))  # type: ignore[arg-type]
    assert len(state.agents) == 3 and state.goals().num_rows == 2
    assert state.registry().column("agent_id").to_pylist() == [a for a, _k in state.agents.values()]
    assert follower.metadata["hsitool"]["agents"] == "3"  # written before the data end


def test_idle_timeout_stops_at_the_last_whole_record(
    log: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = log.read_bytes()
    with log.open("rb") as fh:
        chunks = [r for r in FileWalker(fh, log) if r.op == Opcode.CHUNK]
    live = tmp_path / "stalled.mcap"
    live.write_bytes(data[: chunks[2].offset + 100])  # inside the third chunk
    slept: list[float] = []
    follower = McapFollower(live, follow=True, poll_s=0.25, idle_timeout=1.0, sleep=slept.append)
    with caplog.at_level(logging.WARNING):
        table = _rows(follower)
    assert not follower.complete and sum(slept) == pytest.approx(1.0)
    assert follower.chunks == 2 and follower.offset == chunks[2].offset
    assert "not grown for 1 s before its data-end record" in caplog.text
    ref = tracks_table(log)
    assert same_table(table, ref.slice(0, table.num_rows))  # type: ignore[arg-type]


def test_missing_file_waits_then_says_so(tmp_path: Path) -> None:
    slept: list[float] = []
    follower = McapFollower(
        tmp_path / "none.mcap", follow=True, idle_timeout=1.0, sleep=slept.append
    )
    with pytest.raises(InputError, match="no such file"):
        list(follower.messages())
    assert sum(slept) == pytest.approx(1.0)


def test_corrupt_chunk_is_one_line_as_the_reader_words_it(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with log.open("rb") as fh:
        chunk = [r for r in FileWalker(fh, log) if r.op == Opcode.CHUNK][1]
    bad = flip_bit(log, tmp_path / "bad.mcap", (chunk.offset + 200) * 8)
    cut = tmp_path / "cut.mcap"  # no footer: the follower's record walk, not the summary check
    cut.write_bytes(bad.read_bytes()[: chunk.offset + len(chunk.data) + 10])
    with pytest.raises(InputError) as err:
        list(follow_tracks(McapFollower(cut)))
    assert err.value.reason.startswith(f"corrupt MCAP chunk at byte {chunk.offset}: ")
    line = assert_fault(
        run_main(capsys, "watch", str(cut), "--test", "parcorr", "-o", str(tmp_path / "w.rrd")),
        f"chunk at byte {chunk.offset}",
    )
    assert str(cut) in line
    with pytest.raises(InputError) as indexed:
        tracks_table(bad)
    assert indexed.value.reason.startswith(err.value.reason)  # + the chunk's channels
