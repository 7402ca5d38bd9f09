"""Logging agent positions to Rerun: hsitool's column path vs per-frame ``rr.log`` loops.

Generates a log of N agent-points (default 1 M: 10 agents, as in THÖR, x 100 000 frames), reads its
track batches into memory once, then in one run, each into its own .rrd in a temp folder (stream
finished, footer written):

* ours: ``hsitool.viz.world.WorldLogger`` (one ``send_columns`` per agent and batch, the same
  entities ``write_recording`` writes), plus the end-to-end ``write_recording`` time for context
  (that one includes decoding the MCAP);
* baseline: a per-frame ``rr.log`` loop, one call per frame with all agents of the frame as one
  Points2D (``set_time`` + ``log``), over all N points;
* naive: the same entities as ours, one ``rr.log`` per agent per frame, over ``--naive-points``
  (default 100 k; its time is also scaled to N for the ratio).

Prints each time and the ratios (goal: ours >= 10x faster than the per-frame loop).

    OMP_NUM_THREADS=1 python bench/bench_viz.py --points 1000000 --agents 10

With many agents per frame (``--agents 100``) one ``rr.log`` per frame carries more points and the
per-frame loop gets cheaper; the per-agent-frame loop (same entities as ours) does not.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.ingest import SourceInfo, TrackWriter, read_tracks
from hsitool.viz.style import TimeAxis, entity
from hsitool.viz.world import WorldLogger, agent_styles


def generate(path: Path, points: int, agents: int, rate: float = 100.0, seed: int = 0) -> None:
    """``agents`` agents on random walks, all present in every frame."""
    rng = np.random.default_rng(seed)
    frames = max(points // agents, 2)
    t = np.repeat(np.arange(frames) / rate, agents)
    ids = np.tile(np.array([f"a/{i}" for i in range(agents)], dtype=object), frames)
    kinds = np.tile(np.array(["robot" if i == 0 else "human" for i in range(agents)]), frames)
    steps = rng.normal(0.0, 0.01, size=(frames, agents, 2))
    xy = (rng.uniform(-10, 10, size=(1, agents, 2)) + np.cumsum(steps, axis=0)).reshape(-1, 2)
    table = pa.table({"t": t, "agent_id": ids, "kind": kinds, "x": xy[:, 0], "y": xy[:, 1]})
    src = SourceInfo("bench", "synthetic", "bench_viz", frame_rate_hz=rate)
    with TrackWriter(path, src) as w:
        for batch in table.to_batches(max_chunksize=65_536):
            w.write_batch(batch)


def _stream(out: Path) -> Any:
    import rerun as rr

    rec = rr.RecordingStream("hsitool-bench", recording_id=out.stem)
    rec.save(out)
    return rec


def ours(batches: list[pa.RecordBatch], registry: pa.Table, out: Path) -> float:
    t0 = time.perf_counter()
    rec = _stream(out)
    world = WorldLogger(rec, TimeAxis(), agent_styles(registry))
    for batch in batches:
        world.add_batch(batch)
    world.finish()
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def _frames(batches: list[pa.RecordBatch]) -> list[tuple[float, np.ndarray, list[str]]]:
    """Per frame: time, positions (n, 2), agent ids; prepared outside the timed loops."""
    out = []
    for batch in batches:
        t = batch.column("t").to_numpy()
        xy = np.column_stack([batch.column("x").to_numpy(), batch.column("y").to_numpy()])
        ids = batch.column("agent_id").to_pylist()
        cuts = np.r_[0, np.flatnonzero(np.diff(t) > 0) + 1, len(t)]
        for a, b in itertools.pairwise(cuts.tolist()):
            out.append((float(t[a]), xy[a:b], ids[a:b]))
    return out


def per_frame(frames: list[tuple[float, np.ndarray, list[str]]], out: Path) -> float:
    import rerun as rr

    t0 = time.perf_counter()
    rec = _stream(out)
    for i, (t, xy, _ids) in enumerate(frames):
        rec.set_time("time", duration=t)
        rec.set_time("sample", sequence=i)
        rec.log("world/agents", rr.Points2D(xy))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def per_agent_frame(frames: list[tuple[float, np.ndarray, list[str]]], out: Path) -> float:
    import rerun as rr

    paths: dict[str, str] = {}
    t0 = time.perf_counter()
    rec = _stream(out)
    for i, (t, xy, ids) in enumerate(frames):
        rec.set_time("time", duration=t)
        rec.set_time("sample", sequence=i)
        for k, aid in enumerate(ids):
            p = paths.get(aid) or paths.setdefault(aid, entity("world", "agents", aid))
            rec.log(p, rr.Points2D(xy[k : k + 1]))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def warm_up(out: Path) -> None:
    """Pay rerun's one-off start-up costs (first stream, first log) outside the timed parts."""
    import rerun as rr

    rec = _stream(out)
    rec.log("warm/static", rr.Points2D([[0.0, 0.0]]), static=True)
    rec.send_columns(
        "warm/columns",
        indexes=[rr.TimeColumn("time", duration=[0.0])],
        columns=rr.Points2D.columns(positions=[[0.0, 0.0]]),
    )
    rec.flush()
    rec.disconnect()


def _timed(label: str, fn: Callable[[], float]) -> float:
    sec = fn()
    print(f"{label:<46} {sec:8.2f} s")
    return sec


def _e2e(log: Path, out: Path) -> float:
    from hsitool.viz import write_recording

    t0 = time.perf_counter()
    write_recording(log, out)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--naive-points", type=int, default=100_000)
    args = ap.parse_args()
    import rerun  # noqa: F401 - import once, outside the timed parts

    from hsitool.ingest import read_agents

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        log = root / "bench.mcap"
        generate(log, args.points, args.agents)
        batches = list(read_tracks(log))
        n = sum(b.num_rows for b in batches)
        registry = read_agents(log)
        frames = _frames(batches)
        naive_frames = frames[: max(1, args.naive_points // args.agents)]
        n_naive = sum(len(f[2]) for f in naive_frames)
        warm_up(root / "warm.rrd")
        print(f"{n} agent-points, {args.agents} agents, {len(frames)} frames")
        t_ours = _timed(
            "ours: send_columns per agent and batch",
            lambda: ours(batches, registry, root / "o.rrd"),
        )
        t_frame = _timed(
            "baseline: rr.log per frame (all agents)", lambda: per_frame(frames, root / "f.rrd")
        )
        t_naive = _timed(
            f"naive: rr.log per agent per frame ({n_naive} pts)",
            lambda: per_agent_frame(naive_frames, root / "n.rrd"),
        )
        t0 = time.perf_counter()
        n_read = sum(b.num_rows for b in read_tracks(log))
        t_read = time.perf_counter() - t0
        print(f"{'(reading the MCAP alone: read_tracks)':<46} {t_read:8.2f} s  ({n_read} rows)")
        _timed("write_recording end to end (reading incl.)", lambda: _e2e(log, root / "e2e.rrd"))
        scaled = t_naive * n / max(n_naive, 1)
        print(f"ours vs per-frame rr.log loop:          {t_frame / t_ours:6.1f}x faster")
        print(f"ours vs per-agent-frame rr.log (scaled): {scaled / t_ours:6.1f}x faster")
        for name in ("o", "f", "n"):
            print(f"  {name}.rrd {(root / f'{name}.rrd').stat().st_size / 1e6:6.1f} MB")


if __name__ == "__main__":
    main()
