"""Benchmark: time per window update of ``hsitool watch`` (90 s windows, 10 s step, 10 Hz).

Logs: simulator moving-obstacles runs (9 walkers + robot each, different seeds, ids prefixed)
merged on their common 10 Hz clock until N agents, 131 s long, written as an MCAP with ~1 s
chunks. For each N in 5, 20, 50 and each test (gpdc-fast, parcorr):

- ours: ``hsitool.online.watch`` over the log (no recording); a window update is the time
  between two consecutive window results: reading 10 s of chunks, the incremental features
  (FeatureStream) and PCMCI on the new window. Median over the updates after the first, wall
  clock and this process's CPU time (threads pinned to 1, so CPU time is about the wall time
  on an idle core; the machine is shared, wall time is inflated by the load).
- baseline: what re-running the offline stages every step costs: ``compute_features`` on a
  log holding just the window's 90 s, then ``discover`` on it (one run).

Discovery uses the default sample cap per test (``hsitool.causal.sampling.auto_max_samples``,
as ``pipeline`` and ``watch``) in both.
BLAS / OpenMP are pinned to one thread (threadpoolctl), the fast GPDC's large speed factor on
2 cores. Goal: an update below the step (10 s, real time) for 20 agents. Prints the load
average: the machine is shared.

Example:
    python bench/bench_online.py --agents 5,20,50 --tests parcorr,gpdc-fast
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pyarrow as pa
import pyarrow.compute as pc

from hsitool.causal.params import DiscoverParams
from hsitool.features.params import FeatureParams

WINDOW, STEP, RATE = 90.0, 10.0, 10.0


def crowd(n_agents: int, duration: float) -> tuple[pa.Table, pa.Table]:
    """Tracks of ``n_agents`` agents (walkers and robots of merged runs) and the goals."""
    from hsitool.sim import simulate

    parts, goals, have, seed = [], None, 0, 0
    while have < n_agents:
        r = simulate("moving-obstacles", seed=seed, n_agents=9, duration=duration, rate=RATE)
        goals = r.goals
        names = r.tracks.column("agent_id").unique().to_pylist()[: n_agents - have]
        t = r.tracks.filter(pc.is_in(r.tracks.column("agent_id"), pa.array(names)))
        ids = pc.binary_join_element_wise(pa.scalar(f"r{seed}/"), t.column("agent_id"), "")
        parts.append(t.set_column(t.schema.get_field_index("agent_id"), "agent_id", ids))
        have += len(names)
        seed += 1
    tracks = pa.concat_tables(parts).sort_by([("t", "ascending"), ("agent_id", "ascending")])
    assert goals is not None
    return tracks, goals


def write_log(path: Path, tracks: pa.Table, goals: pa.Table) -> Path:
    from hsitool.ingest import SourceInfo, TrackWriter

    source = SourceInfo(dataset="bench", source_file="bench", converter="bench", frame_rate_hz=RATE)
    rows_per_s = max(1, tracks.num_rows // int(tracks.column("t")[-1].as_py() + 1))
    with TrackWriter(path, source, goals=goals, chunk_size=rows_per_s * 60) as w:
        w.write_batch(tracks)
    return path


def ours(log: Path, test: str, cap: int | None) -> tuple[int, list[float], list[float]]:
    """Samples of the last window, wall and CPU seconds of each update after the first."""
    from hsitool.features.params import FeatureParams
    from hsitool.online import WatchParams, watch

    stamps: list[tuple[float, float]] = []
    params = WatchParams(
        window=WINDOW,
        step=STEP,
        features=FeatureParams(scenario="moving-obstacles", rate=RATE),
        discover={"test": test, "max_samples": cap},
    )
    result = watch(
        log, params, on_window=lambda _r: stamps.append((time.perf_counter(), time.process_time()))
    )
    wall = [b[0] - a[0] for a, b in itertools.pairwise(stamps)]
    cpu = [b[1] - a[1] for a, b in itertools.pairwise(stamps)]
    samples = result.windows[-1].n_samples if result.windows else 0
    return samples, wall, cpu


def baseline(log_window: Path, test: str, cap: int | None, tmp: Path) -> tuple[float, float]:
    """Wall and CPU seconds of features + discover on the window's own log."""
    from hsitool.causal import discover
    from hsitool.features import compute_features

    wall, cpu = time.perf_counter(), time.process_time()
    compute_features(log_window, tmp / "f", FeatureParams(scenario="moving-obstacles", rate=RATE))
    discover(tmp / "f", DiscoverParams(test=test, strict=not (True), max_samples=cap))
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    from threadpoolctl import threadpool_limits

    from hsitool.progress import configure_logging

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agents", default="5,20,50")
    parser.add_argument("--tests", default="parcorr,gpdc-fast")
    parser.add_argument("--duration", type=float, default=121.0, help="log length [s]")
    parser.add_argument("--max-samples", type=int, default=None, help="cap (default: auto)")
    args = parser.parse_args()
    configure_logging(quiet=True)
    from hsitool.causal.sampling import auto_max_samples

    print(f"load average before: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as td, threadpool_limits(limits=1):
        tmp = Path(td)
        for n in [int(a) for a in args.agents.split(",")]:
            tracks, goals = crowd(n, args.duration)
            log = write_log(tmp / f"crowd{n}.mcap", tracks, goals)
            first = tracks.filter(pc.less(tracks.column("t"), WINDOW))
            log_window = write_log(tmp / f"window{n}.mcap", first, goals)
            for test in args.tests.split(","):
                cap = args.max_samples or auto_max_samples(test)
                samples, wall, cpu = ours(log, test, cap)
                b_wall, b_cpu = baseline(log_window, test, cap, tmp / f"b{n}{test}")
                med, med_cpu = statistics.median(wall), statistics.median(cpu)
                live = "yes" if med < STEP else "NO"
                live_cpu = "yes" if med_cpu < STEP else "NO"
                print(
                    f"{n:3d} agents {test:9s} window {samples:6d} samples (cap {cap}): update "
                    f"median wall {med:7.2f} s, cpu {med_cpu:7.2f} s ({len(wall)} updates) | "
                    f"baseline re-run wall {b_wall:7.2f} s, cpu {b_cpu:7.2f} s | ratio wall "
                    f"{b_wall / med:5.1f}x, cpu {b_cpu / med_cpu:5.1f}x | < {STEP:g} s: wall "
                    f"{live}, cpu {live_cpu} | load {os.getloadavg()[0]:.1f}",
                    flush=True,
                )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
