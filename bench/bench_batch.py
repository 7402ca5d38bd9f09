"""Batch speed-up: the same logs on a local Dask cluster of 1 worker, then of 2, in one run.

Each log is a simulator run written in the raw ATC format (a few hundred thousand rows), taken
through ``ingest`` and ``features`` (CPU-bound, one process per worker). The batch times include
every worker's first imports; the cluster start-up is timed apart (a user's running cluster has
none) and added in the last line. Prints both wall times, the speed-up (goal: >= 1.6x on 2
cores) and the load average, since the machine may be shared.

    OMP_NUM_THREADS=1 python bench/bench_batch.py [--logs 8] [--agents 9] [--duration 300]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from hsitool.batch import open_client, run
from hsitool.sim import simulate


def write_atc(path: Path, seed: int, agents: int, duration: float, rate: float) -> int:
    """A simulator run as an ATC day file (unix s, id, x, y, z mm, speed mm/s, angles rad)."""
    result = simulate("human-goal", seed=seed, n_agents=agents, duration=duration, rate=rate)
    tr = result.tracks
    ids = {a: 1000 + i for i, a in enumerate(sorted(set(tr["agent_id"].to_pylist())))}
    vx = np.nan_to_num(tr["vx"].to_numpy(zero_copy_only=False))
    vy = np.nan_to_num(tr["vy"].to_numpy(zero_copy_only=False))
    table = pa.table(
        {
            "t": np.round(1353474000.0 + tr["t"].to_numpy(), 3),
            "id": [ids[a] for a in tr["agent_id"].to_pylist()],
            "x": np.round(tr["x"].to_numpy() * 1000.0, 1),
            "y": np.round(tr["y"].to_numpy() * 1000.0, 1),
            "z": np.full(tr.num_rows, 1700.0),
            "v": np.round(np.hypot(vx, vy) * 1000.0, 1),
            "motion": np.round(np.arctan2(vy, vx), 4),
            "facing": np.round(np.arctan2(vy, vx), 4),
        }
    )
    pacsv.write_csv(table, path, pacsv.WriteOptions(include_header=False))
    goals = path.with_name("goals.csv")
    if not goals.exists():
        g = result.goals
        lines = ["id,x,y,radius"] + [
            f"{i},{x},{y},{r}"
            for i, x, y, r in zip(*(g[c].to_pylist() for c in g.column_names), strict=True)
        ]
        goals.write_text("\n".join(lines) + "\n")
    return tr.num_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--stages", default="ingest,features")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        root = Path(tmp)
        src = root / "logs"
        src.mkdir()
        rows = 0
        inputs = []
        for i in range(args.logs):
            path = src / f"atc-201211{i + 10:02d}.csv"
            rows += write_atc(path, i, args.agents, args.duration, args.rate)
            inputs.append(path)
        options = {"ingest": {"goals": str(src / "goals.csv")}}
        stages = args.stages.split(",")
        print(
            f"{args.logs} logs, {rows:,} rows in all ({rows // args.logs:,} a log); "
            f"stages {args.stages}; {os.cpu_count()} cores"
        )
        times: dict[int, float] = {}
        starts: dict[int, float] = {}
        for workers in (1, 2):
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            with open_client(workers=workers, scheduler=None, n_tasks=args.logs) as (client, _):
                starts[workers] = time.perf_counter() - t0
                t1 = time.perf_counter()
                summary = run(
                    inputs,
                    root / f"out{workers}",
                    fmt="atc",
                    stages=stages,
                    scheduler=client.scheduler.address,
                    resume=False,
                    stage_options=options,
                    pool=False,
                )
                times[workers] = time.perf_counter() - t1
            if not summary.ok:
                raise SystemExit(f"batch failed: {[r.error for r in summary.logs if r.error]}")
            busy = sum(r.seconds for r in summary.logs)
            print(
                f"{workers} worker(s): {times[workers]:6.1f} s batch + {starts[workers]:4.1f} s "
                f"cluster start, {busy:6.1f} s in tasks, {rows / times[workers]:,.0f} rows/s; "
                f"load average before {load:.1f}"
            )
        total = {w: times[w] + starts[w] for w in times}
        print(
            f"with cluster start-up: {total[1]:.1f} s vs {total[2]:.1f} s, "
            f"{total[1] / total[2]:.2f}x"
        )
        print(
            f"speed-up 2 vs 1 workers: {times[1] / times[2]:.2f}x (goal >= 1.6x); "
            f"load average after {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
