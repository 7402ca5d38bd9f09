"""Batch speed-up: the same logs on a local Dask cluster of 1 worker, then of 2, in one run.

Each log is a simulator run written in the raw ATC format (a few hundred thousand rows), taken
through ``ingest`` and ``features`` (CPU-bound, one process per worker). The cluster start-up
and the workers' first imports are timed apart (a running cluster has paid them once) and added
in the last line. Prints both wall times, the speed-up (goal: >= 1.6x on 2
cores) and the load average, since the machine may be shared.

    OMP_NUM_THREADS=1 python bench/bench_batch.py [--logs 8] [--agents 9] [--duration 1800]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from hsitool.batch import open_client, run
from hsitool.batch.params import BatchParams
from hsitool.sim import simulate, write_atc_csv, write_goals_csv


def write_log(path: Path, seed: int, agents: int, duration: float) -> int:
    """A simulator run written as an ATC day file (about 30 Hz, jittered); returns its rows."""
    result = simulate("human-goal", seed=seed, n_agents=agents, duration=duration)
    write_atc_csv(result, path)
    goals = path.with_name("goals.csv")
    if not goals.exists():  # the scenario's goal layout does not depend on the seed
        write_goals_csv(result, goals)
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


def _warm_up() -> None:
    import hsitool.features
    import hsitool.ingest  # noqa: F401


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=8)
    ap.add_argument("--agents", type=int, default=9)
    ap.add_argument("--duration", type=float, default=1800.0)
    ap.add_argument("--stages", default="ingest,features")
    ap.add_argument("--repeat", type=int, default=1, help="alternating runs; best counts")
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
            rows += write_log(path, i, args.agents, args.duration)
            inputs.append(path)
        options = {"ingest": {"goals": str(src / "goals.csv")}}
        stages = args.stages.split(",")
        print(
            f"{args.logs} logs, {rows:,} rows in all ({rows // args.logs:,} a log); "
            f"stages {args.stages}; {os.cpu_count()} cores"
        )
        times: dict[int, float] = {}
        starts: dict[int, float] = {}
        for workers in (1, 2) * args.repeat:  # alternating; the best run of each counts
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            with open_client(workers=workers, scheduler=None, n_tasks=args.logs) as (client, _):
                client.run(_warm_up)  # first imports, as on a cluster that has run before
                start = time.perf_counter() - t0
                t1 = time.perf_counter()
                summary = run(
                    inputs,
                    root / f"out{workers}",
                    BatchParams(scheduler=client.scheduler.address, resume=False, pool=False),
                    fmt="atc",
                    stages=stages,
                    stage_options=options,
                )
                took = time.perf_counter() - t1
            if not summary.ok:
                raise SystemExit(f"batch failed: {[r.error for r in summary.logs if r.error]}")
            busy = sum(r.seconds for r in summary.logs)
            print(
                f"{workers} worker(s): {took:6.1f} s batch + {start:4.1f} s "
                f"cluster start and imports, {busy:6.1f} s in tasks, "
                f"{rows / took:,.0f} rows/s; load average before {load:.1f}"
            )
            times[workers] = min(took, times.get(workers, took))
            starts[workers] = min(start, starts.get(workers, start))
        total = {w: times[w] + starts[w] for w in times}
        print(
            f"best: {times[1]:.1f} s vs {times[2]:.1f} s; with cluster start-up: "
            f"{total[1]:.1f} s vs {total[2]:.1f} s, {total[1] / total[2]:.2f}x"
        )
        print(
            f"speed-up 2 vs 1 workers: {times[1] / times[2]:.2f}x (goal >= 1.6x); "
            f"load average after {os.getloadavg()[0]:.1f}"
        )


if __name__ == "__main__":
    main()
