"""``hsitool recover``: truncated or partly corrupt logs are salvaged (issue 12, class 4)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsitool.errors import InputError
from hsitool.ingest import read_agents, read_goals, read_metadata
from hsitool.ingest.recover import recover

from . import mcapcases as mc
from .faults import assert_fault, flip_bit, run_main, truncate
from .mcaplogs import same_table, tracks_table, write_log


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(tmp_path_factory.mktemp("log") / "log.mcap")


def _source_part(meta: dict[str, str]) -> dict[str, str]:
    """A recovered log's metadata without the keys recover adds (its own counts are equal)."""
    return {k: v for k, v in meta.items() if not k.startswith("recovered.")}


def test_complete_log_round_trips(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "fixed.mcap"
    summary = recover(log, out)
    assert summary.complete and summary.bad_chunks == 0
    assert same_table(tracks_table(out), tracks_table(log))
    assert _source_part(read_metadata(out)) == read_metadata(log)
    assert read_metadata(out)["recovered.from"] == log.name
    assert read_goals(out).equals(read_goals(log))
    assert summary.states == 900 and summary.agents == 3 and summary.goals == 2


@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.99])
def test_truncated_log_recovers_every_complete_message(
    log: Path, tmp_path: Path, capsys, fraction: float
) -> None:
    cut = truncate(log, tmp_path / "cut.mcap", fraction)
    out = tmp_path / "fixed.mcap"
    code, stdout, err = run_main(capsys, "recover", str(cut), "-o", str(out), quiet=False)
    assert code == 0, err
    assert "recovered" in stdout
    assert ("stopped at byte" in stdout) != ("data section complete" in stdout)
    ref = tracks_table(log)
    got = tracks_table(out)
    assert 0 < got.num_rows <= ref.num_rows
    assert same_table(got, ref.slice(0, got.num_rows))  # a prefix, exactly as written
    if fraction == 0.99:
        assert got.num_rows == ref.num_rows  # only index / summary records were cut
    else:
        assert got.num_rows > fraction * ref.num_rows * 0.8  # the cut chunk's prefix too
    assert read_agents(out).num_rows == 3
    assert read_goals(out).num_rows == 2
    meta = read_metadata(out)
    if meta["converter"] != "recover":  # the metadata record (written last) survived the cut
        assert _source_part(meta) == read_metadata(log)
    assert meta["rows_written"] == str(got.num_rows)
    # the recovered log goes on through the next stage
    code, _o, err = run_main(capsys, "features", str(out), "-o", str(tmp_path / "feat"))
    assert code == 0, err


def test_corrupt_chunk_is_skipped_and_counted(log: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    with open(log, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[2]
    bad = flip_bit(log, tmp_path / "bad.mcap", (chunk.chunk_start_offset + 80) * 8)
    out = tmp_path / "fixed.mcap"
    result = recover(bad, out)
    assert result.bad_chunks == 1 and result.complete
    kept = tracks_table(out).num_rows
    assert 0 < kept < 900
    meta = read_metadata(out)  # the counts are those of what was kept, not the old 900
    assert meta["rows_written"] == str(kept) == str(result.states)
    assert meta["dropped.lost_in_recovery"] == str(900 - kept)
    assert int(meta["rows_read"]) == kept + int(meta["rows_dropped"])


# -- issue 28: recover keeps at least what the readers read, and checks its own output ---------


def _two_chunks(tmp_path: Path) -> Path:
    return write_log(tmp_path / "two.mcap", frames=250, agents=3, chunk_size=30_000)


def _readable(path: Path) -> int:
    try:
        return tracks_table(path).num_rows
    except InputError:
        return 0


@pytest.mark.parametrize(
    "make",
    [
        lambda s, d: s,
        mc.channel_before_schema,
        mc.swap_chunks,
        lambda s, d: mc.rewrite(s, d, topics={"/goals": "/viewer/goals"}),
        lambda s, d: truncate(s, d, 0.97),
    ],
    ids=["intact", "channel before schema", "chunks swapped", "other channel", "cut"],
)
def test_never_keeps_less_than_the_readers_read(tmp_path: Path, make) -> None:
    src = make(_two_chunks(tmp_path), tmp_path / "case.mcap")
    out = tmp_path / "fixed.mcap"
    summary = recover(src, out)
    got = tracks_table(out).num_rows  # the normal reader reads the output
    assert got == summary.states >= _readable(src)
    assert got == 750
    meta = read_metadata(out)
    assert meta["rows_written"] == "750" and meta["agents"] == "3"


def test_first_of_two_chunks_removed_fails_clearly(tmp_path: Path, capsys) -> None:
    """Its agent registry is in the removed chunk: no consistent log can be made of the rest."""
    src = mc.drop_first_chunk(_two_chunks(tmp_path), tmp_path / "nofirst.mcap")
    out = tmp_path / "fixed.mcap"
    assert_fault(
        run_main(capsys, "recover", str(src), "-o", str(out)),
        "nothing recovered",
        "missing from /agents",
    )
    assert not out.exists() and not list(tmp_path.glob(".fixed*"))


def test_refuses_to_overwrite_its_input(log: Path, tmp_path: Path, capsys) -> None:
    cut = truncate(log, tmp_path / "cut.mcap", 0.5)
    before = cut.read_bytes()
    assert_fault(run_main(capsys, "recover", str(cut), "-o", str(cut)), "overwrite")
    assert cut.read_bytes() == before


@pytest.mark.parametrize("data", [b"", b"not an mcap at all"])
def test_not_an_mcap(tmp_path: Path, capsys, data: bytes) -> None:
    src = tmp_path / "x.mcap"
    src.write_bytes(data)
    assert_fault(run_main(capsys, "recover", str(src), "-o", str(tmp_path / "o.mcap")), "x.mcap")
    assert not (tmp_path / "o.mcap").exists()
    with pytest.raises(InputError):
        recover(tmp_path / "missing.mcap", tmp_path / "o.mcap")


def test_help_has_example(capsys) -> None:
    code, out, _err = run_main(capsys, "recover", "--help")
    assert code == 0
    assert "Example: hsitool recover" in out and "--out" in out


def test_not_a_regular_file_is_named_as_such(tmp_path: Path) -> None:
    """A FIFO is said to be one (it was "no such file") and never opened (it would block), in
    the readers' words."""
    import os

    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"is a FIFO \(named pipe\), not a regular file"):
        recover(fifo, tmp_path / "o.mcap")
    with pytest.raises(InputError, match="is a folder, not a file"):
        recover(tmp_path, tmp_path / "o.mcap")
    with pytest.raises(InputError, match="no such file"):
        recover(tmp_path / "missing.mcap", tmp_path / "o.mcap")
