"""Throughput of ``compute_features`` vs plainly reading the same MCAP back with ``read_tracks``.

Generates a log of N agent-states (default 1 M): many agents walking between goals at 10 Hz,
entering and leaving over time, then in one run times (1) reading every batch with
``read_tracks`` and (2) ``compute_features`` for both scenarios, and prints rows/s and the ratio
(goal: features >= 0.5x the read throughput).

    OMP_NUM_THREADS=1 python bench/bench_features.py --rows 1000000 --agents 2000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

from hsitool.features import compute_features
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--agents", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bench.mcap"
        generate(log, args.rows, args.agents)
        best_read = float("inf")
        n = 0
        for _ in range(args.repeat):
            start = time.perf_counter()
            n = sum(b.num_rows for b in read_tracks(log))
            best_read = min(best_read, time.perf_counter() - start)
        print(f"read_tracks: {n} rows in {best_read:.2f} s = {n / best_read:,.0f} rows/s")
        for scenario in ("human-goal", "moving-obstacles"):
            best = float("inf")
            for _ in range(args.repeat):
                start = time.perf_counter()
                s = compute_features(log, Path(tmp) / f"f-{scenario}", scenario=scenario)
                best = min(best, time.perf_counter() - start)
            print(
                f"features {scenario}: {s.rows_read} rows ({s.samples} samples, {s.segments} "
                f"segments) in {best:.2f} s = {s.rows_read / best:,.0f} rows/s; "
                f"ratio to read {best_read / best:.2f}x (goal >= 0.5x)"
            )


if __name__ == "__main__":
    main()
