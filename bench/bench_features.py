"""Throughput of ``compute_features`` vs plainly reading the same MCAP back with ``read_tracks``.

Generates a log of N agent-states (default 1 M): many agents walking between goals at 10 Hz,
entering and leaving over time, then in one run times (1) reading every batch with
``read_tracks`` and (2) ``compute_features`` for both scenarios, and prints rows/s and the ratio
(goal: features >= 0.5x the read throughput). Each is run ``--repeat`` times and the best
wall time and the best CPU time (process time, the Parquet writer thread included) are
reported: on a shared machine the CPU ratio is the steadier figure.

    OMP_NUM_THREADS=1 python bench/bench_features.py --rows 1000000 --agents 2000
"""

from __future__ import annotations

import argparse
import functools
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa

from hsitool.features import FeaturesSummary, compute_features
from hsitool.features.params import FeatureParams
from hsitool.ingest import SourceInfo, TrackWriter, read_tracks

GOALS = [
    ("G1", -10.0, -10.0, 1.5),
    ("G2", 10.0, -10.0, 1.5),
    ("G3", 10.0, 10.0, 1.5),
    ("G4", -10.0, 10.0, 1.5),
]


def generate(path: Path, rows: int, agents: int, rate: float = 10.0, seed: int = 0) -> None:
    """Write a log of about ``rows`` states of ``agents`` agents walking between the goals."""
    rng = np.random.default_rng(seed)
    per_agent = max(rows // agents, 2)
    dt = 1.0 / rate
    span = per_agent * dt
    duration = span * 4  # about a quarter of the agents present at any time
    gx = np.array([g[1] for g in GOALS])
    gy = np.array([g[2] for g in GOALS])
    parts = []
    for a in range(agents):
        t0 = np.round(rng.uniform(0, duration - span) / dt) * dt
        t = t0 + np.arange(per_agent) * dt
        seq = rng.integers(0, 4, size=8)
        legs = np.linspace(0, 1, len(seq))
        s = np.linspace(0, 1, per_agent)
        x = np.interp(s, legs, gx[seq]) + rng.normal(0, 0.02, per_agent)
        y = np.interp(s, legs, gy[seq]) + rng.normal(0, 0.02, per_agent)
        parts.append(
            pa.table(
                {
                    "t": t,
                    "agent_id": [f"p{a}"] * per_agent,
                    "kind": ["robot" if a % 50 == 0 else "human"] * per_agent,
                    "x": x,
                    "y": y,
                }
            )
        )
    table = pa.concat_tables(parts)
    table = table.take(pa.array(np.argsort(table.column("t").to_numpy(), kind="stable")))
    goals = pa.table(
        {"goal_id": [g[0] for g in GOALS], "x": gx, "y": gy, "radius": [g[3] for g in GOALS]}
    )
    src = SourceInfo(
        dataset="bench", source_file="generated", converter="bench", frame_rate_hz=rate
    )
    with TrackWriter(path, src, goals=goals) as w:
        for batch in table.to_batches(max_chunksize=200_000):
            w.write_batch(batch)


def _timed(fn: Callable[[], object]) -> tuple[float, float, object]:
    """(wall seconds, CPU seconds of the process incl. its threads, result) of ``fn()``."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--agents", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each; the best is reported")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bench.mcap"
        generate(log, args.rows, args.agents)
        # one small run first, so that imports (scipy.spatial, pandas via pyarrow) are not timed
        compute_features(
            log, Path(tmp) / "warm-up", FeatureParams(scenario="moving-obstacles", rate=0.5)
        )
        reads = [
            _timed(lambda: sum(b.num_rows for b in read_tracks(log))) for _ in range(args.repeat)
        ]
        r_wall, r_cpu = min(r[0] for r in reads), min(r[1] for r in reads)
        n = reads[0][2]
        assert isinstance(n, int)
        print(
            f"read_tracks: {n} rows in {r_wall:.2f} s (CPU {r_cpu:.2f} s) = "
            f"{n / r_wall:,.0f} rows/s"
        )
        for scenario in ("human-goal", "moving-obstacles"):
            out = Path(tmp) / f"f-{scenario}"
            runs = []
            for _ in range(args.repeat):
                shutil.rmtree(out, ignore_errors=True)
                run = functools.partial(
                    compute_features, log, out, FeatureParams(scenario=scenario)
                )
                runs.append(_timed(run))
            wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
            s = runs[0][2]
            assert isinstance(s, FeaturesSummary)
            print(
                f"features {scenario}: {s.rows_read} rows ({s.samples} samples, {s.segments} "
                f"segments) in {wall:.2f} s (CPU {cpu:.2f} s) = {s.rows_read / wall:,.0f} "
                f"rows/s; ratio to read {r_wall / wall:.2f}x wall, {r_cpu / cpu:.2f}x CPU "
                "(goal >= 0.5x)"
            )


if __name__ == "__main__":
    main()
