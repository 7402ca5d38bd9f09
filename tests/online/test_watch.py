"""hsitool watch: a log written in the background is followed while it grows and gives the
offline ``discover --window`` graphs; the Rerun recording holds the per-window graph."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pytest

from hsitool.causal.params import DiscoverParams, WindowParams
from hsitool.causal.window import discover_windows, graphs_table, windows_table
from hsitool.features import compute_features
from hsitool.features.params import FeatureParams
from hsitool.ingest import SourceInfo, TrackWriter
from hsitool.ingest.follow import McapFollower
from hsitool.online import WatchParams, watch
from hsitool.sim import simulate, write_mcap

WINDOW, STEP, RATE = 40.0, 20.0, 5.0


@pytest.fixture(scope="module")
def sim() -> tuple[pa.Table, pa.Table]:
    r = simulate("moving-obstacles", seed=3, n_agents=2, duration=130, rate=RATE)
    return r.tracks, r.goals


def _rows(table: pa.Table) -> list[dict[str, object]]:
    """Rows with NaN as None (NaN != NaN would fail any equality of disappeared links)."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}
        for row in table.to_pylist()
    ]


def _params(follow: bool) -> WatchParams:
    return WatchParams(
        window=WINDOW,
        step=STEP,
        follow=follow,
        poll_s=0.05,
        idle_timeout=60.0,
        features=FeatureParams(scenario="moving-obstacles", rate=RATE),
        discover=DiscoverParams(test="parcorr"),
    )


def _write_live(
    path: Path, tracks: pa.Table, goals: pa.Table, halfway: threading.Event, seen: list[int]
) -> None:
    """Append 10 s batches with a flush after each; halfway, wait until the watcher has
    discovered a window from the partial file (the test fails if it never does)."""
    source = SourceInfo(dataset="sim", source_file="test", converter="test", frame_rate_hz=RATE)
    with TrackWriter(path, source, goals=goals, live=True, chunk_size=1 << 14) as writer:
        for start in range(0, 130, 10):
            part = tracks.filter(
                pc.and_(pc.greater_equal(tracks["t"], start), pc.less(tracks["t"], start + 10))
            )
            writer.write_batch(part)
            writer.flush()
            if start == 70:
                seen.append(int(halfway.wait(timeout=120)))


def test_follow_growing_log_gives_offline_windows(
    sim: tuple[pa.Table, pa.Table], tmp_path: Path
) -> None:
    tracks, goals = sim
    log = tmp_path / "live.mcap"
    halfway = threading.Event()
    seen: list[int] = []
    writer = threading.Thread(target=_write_live, args=(log, tracks, goals, halfway, seen))
    writer.start()
    done_while_growing: list[int] = []

    def on_window(result: object) -> None:
        if not halfway.is_set():
            done_while_growing.append(1)
            halfway.set()

    try:
        result = watch(
            log, _params(follow=True), out_rrd=tmp_path / "live.rrd", on_window=on_window
        )
    finally:
        halfway.set()
        writer.join()
    assert seen == [1]  # a window was discovered before the writer wrote its second half
    assert done_while_growing and result.complete and not result.interrupted
    assert result.rows == tracks.num_rows
    assert result.features is not None

    # offline: the finished log, the same feature parameters, discover --window
    feats = tmp_path / "features"
    compute_features(
        log,
        feats,
        FeatureParams(
            scenario="moving-obstacles", rate=RATE, max_segment=result.features.max_segment
        ),
    )
    offline = discover_windows(
        feats, WindowParams(window=WINDOW, step=STEP), DiscoverParams(test="parcorr")
    )
    assert len(offline) == 5  # [0, 40) ... [80, 120); [100, 140) ends after the last sample
    assert windows_table(result.windows).equals(windows_table(offline))
    assert _rows(graphs_table(result.windows)) == _rows(graphs_table(offline))
    assert graphs_table(offline).num_rows > 10

    # the recording: one graph per window on the timeline, strength series, events
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        store = RrdReader(tmp_path / "live.rrd").store()
    rows: dict[str, int] = {}
    for chunk in store.stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = (
                rows.get(chunk.entity_path, 0) + chunk.to_record_batch().num_rows
            )
    assert rows["/causal/graph"] == len(offline)
    assert any(p.startswith("/drift/") and p != "/drift/events" for p in rows)
    assert "/drift/events" in rows  # link events (appear / disappear) as a TextLog
    assert any(p.startswith("/world/agents/") for p in rows)


def test_complete_log_without_follow_and_truncated_log(
    sim: tuple[pa.Table, pa.Table], tmp_path: Path
) -> None:
    tracks, goals = sim
    log = tmp_path / "done.mcap"
    source = SourceInfo(dataset="sim", source_file="test", converter="test", frame_rate_hz=RATE)
    with TrackWriter(log, source, goals=goals, chunk_size=1 << 14) as writer:
        writer.write_batch(tracks)
    whole = watch(log, _params(follow=False))
    assert whole.complete and len(whole.windows) == 5
    # cut inside a record: the reader stops at the last whole record and says so
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    follower = McapFollower(cut)
    chunks = list(follower.messages())
    assert chunks and not follower.complete
    part = watch(cut, _params(follow=False))
    assert not part.complete and 0 < part.rows < whole.rows
    assert [w.start for w in part.windows] == [w.start for w in whole.windows][: len(part.windows)]


def test_watch_cli_writes_recording_and_window_tables(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    write_mcap(simulate("moving-obstacles", seed=1, n_agents=2, duration=100, rate=RATE), log)
    out = tmp_path / "w"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hsitool",
            "-q",
            "watch",
            str(log),
            "--scenario",
            "moving-obstacles",
            "--rate",
            "5",
            "--test",
            "parcorr",
            "--window",
            "40",
            "--step",
            "20",
            "-o",
            str(tmp_path / "w.rrd"),
            "--windows-out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    assert "3 windows" in proc.stdout  # [0, 40), [20, 60), [40, 80); [60, 100) passes the end
    for name in ("graphs.parquet", "windows.parquet", "drift.png"):
        assert (out / name).stat().st_size > 0
    assert (tmp_path / "w.rrd").stat().st_size > 0
    bad = subprocess.run(
        [sys.executable, "-m", "hsitool", "watch", str(tmp_path / "nope.mcap")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "nope.mcap" in bad.stderr and "Traceback" not in bad.stderr


def test_params_are_frozen() -> None:
    p = _params(follow=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.window = 1.0  # type: ignore[misc]


def _stalled(log: Path, tracks: pa.Table, goals: pa.Table) -> TrackWriter:
    """A live log with the first 70 s written and flushed, the writer left open."""
    source = SourceInfo(dataset="sim", source_file="test", converter="test", frame_rate_hz=RATE)
    writer = TrackWriter(log, source, goals=goals, live=True, chunk_size=1 << 14)
    writer.write_batch(tracks.filter(pc.less(tracks["t"], 70.0)))
    writer.flush()
    return writer


def test_follow_stops_after_idle_timeout_on_an_unfinished_log(
    sim: tuple[pa.Table, pa.Table], tmp_path: Path
) -> None:
    """A recorder that stops writing (no data end): --follow waits, then stops after the
    timeout with the windows of what was written, and says the log is incomplete."""
    tracks, goals = sim
    log = tmp_path / "stalled.mcap"
    writer = _stalled(log, tracks, goals)
    try:
        params = dataclasses.replace(_params(follow=True), idle_timeout=1.0)
        result = watch(log, params)
    finally:
        writer.abort()  # a live log keeps what was written
    assert log.exists() and not result.complete and not result.interrupted
    # at the stop the open segments are closed: every window inside the 70 s read is done
    assert [w.start for w in result.windows] == [0.0, 20.0]  # [40, 80) passes 69.8 s
    assert 0 < result.rows < tracks.num_rows


def test_ctrl_c_keeps_the_recording(sim: tuple[pa.Table, pa.Table], tmp_path: Path) -> None:
    """SIGINT while following a log that never ends: exit 0, the recording is kept, stdout says
    interrupted."""
    import signal
    import time

    tracks, goals = sim
    log = tmp_path / "endless.mcap"
    writer = _stalled(log, tracks, goals)
    try:
        args = ["--scenario", "moving-obstacles", "--rate", "5", "--test", "parcorr"]
        args += ["--window", "40", "--step", "20", "-o", str(tmp_path / "live.rrd")]
        proc = subprocess.Popen(
            [sys.executable, "-m", "hsitool", "-q", "watch", str(log), "--follow", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        # tracks in the temporary recording (more than rerun's header): watch is reading
        for _ in range(1200):
            if any(p.stat().st_size > 10_000 for p in tmp_path.glob(".live.rrd.*")):
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=300)
    finally:
        writer.abort()
    assert proc.returncode == 0, err
    assert "(interrupted)" in out and "Traceback" not in err
    assert (tmp_path / "live.rrd").stat().st_size > 0


def test_rate_estimated_from_uneven_live_chunks_gives_offline_windows(tmp_path: Path) -> None:
    """Issue 27: a 10 Hz log written live in 1.3 s flushes, watched with the default --rate
    auto, gave other graphs than `discover --window` on the finished log: watch estimated the
    rate from its first chunk's time steps (10.000000000000002 Hz, a slightly different
    resampling grid), the features stage took the metadata's 10 Hz. Both now round the
    estimate to 6 significant digits."""
    rate = 10.0
    r = simulate("moving-obstacles", seed=3, n_agents=2, duration=90, rate=rate)
    log = tmp_path / "live.mcap"
    source = SourceInfo(dataset="sim", source_file="test", converter="test", frame_rate_hz=rate)
    t = r.tracks["t"]
    with TrackWriter(log, source, goals=r.goals, live=True, chunk_size=1 << 14) as writer:
        for k in range(70):
            start, end = 1.3 * k, 1.3 * (k + 1)
            writer.write_batch(
                r.tracks.filter(pc.and_(pc.greater_equal(t, start), pc.less(t, end)))
            )
            writer.flush()
    discover = DiscoverParams(test="parcorr", max_samples="realtime")
    params = WatchParams(
        window=WINDOW,
        step=STEP,
        features=FeatureParams(scenario="moving-obstacles"),  # rate "auto": estimated
        discover=discover,
    )
    result = watch(log, params)
    assert result.features is not None and result.features.rate == rate
    feats = tmp_path / "features"
    compute_features(
        log,
        feats,
        FeatureParams(scenario="moving-obstacles", max_segment=result.features.max_segment),
    )
    offline = discover_windows(feats, WindowParams(window=WINDOW, step=STEP), discover)
    assert len(offline) == 3
    assert windows_table(result.windows).equals(windows_table(offline))
    assert _rows(graphs_table(result.windows)) == _rows(graphs_table(offline))
