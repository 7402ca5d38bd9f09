"""Helpers of the batch tests: small logs written for real, and test stages that workers run.

Workers unpickle the stage functions of this module by value (see conftest.py), so they need not
import the test folder.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hsitool.batch import Stage, StageContext, StageOutcome
from hsitool.ingest import TRACK_SCHEMA, SourceInfo, TrackWriter, read_tracks


def write_log(path: Path, *, seed: int = 0, agents: int = 3, steps: int = 200) -> Path:
    """A small common-schema MCAP log of random walkers at 10 Hz."""
    rng = np.random.default_rng(seed)
    n = agents * steps
    t = np.repeat(np.arange(steps) / 10.0, agents)
    ids = np.tile([f"human_{i}" for i in range(agents)], steps)
    x = rng.normal(scale=0.05, size=(steps, agents)).cumsum(axis=0).ravel()
    y = rng.normal(scale=0.05, size=(steps, agents)).cumsum(axis=0).ravel()
    nan = np.full(n, np.nan)
    batch = pa.RecordBatch.from_pydict(
        {
            "t": t,
            "agent_id": ids,
            "kind": ["human"] * n,
            "x": x,
            "y": y,
            "z": nan,
            "vx": nan,
            "vy": nan,
            "heading": nan,
        },
        schema=TRACK_SCHEMA,
    )
    goals = pa.table({"goal_id": ["g0"], "x": [5.0], "y": [0.0], "radius": [0.5]})
    with TrackWriter(path, SourceInfo("test", path.name, "batch-tests"), goals=goals) as w:
        w.count_read(n)
        w.write_batch(batch)
    return path


def write_atc_csv(path: Path, *, seed: int = 0, people: int = 3, steps: int = 150) -> Path:
    """A small ATC-format day file: time [unix s], id, x, y, z [mm], speed [mm/s], angles."""
    rng = np.random.default_rng(seed)
    lines = []
    for k in range(steps):
        t = 1353474000.0 + k / 30.0
        for p in range(people):
            x, y = 1000.0 * p + 40.0 * k + rng.normal(scale=5.0), 500.0 * p
            lines.append(f"{t:.3f},{1000 + p},{x:.1f},{y:.1f},1700.0,1200.0,0.0,0.0")
    path.write_text("\n".join(lines) + "\n")
    return path


def _track_stats(ctx: StageContext, options: dict[str, Any]) -> StageOutcome:
    """Rows per agent of the log, as a parquet table (a plug-in stage with one option)."""
    min_rows = int(options.get("min_rows", 0))
    counts: dict[str, int] = {}
    for batch in read_tracks(ctx.log):
        for agent, n in zip(
            *np.unique(batch.column("agent_id").to_numpy(False), return_counts=True), strict=True
        ):
            counts[str(agent)] = counts.get(str(agent), 0) + int(n)
    table = pa.table({"agent_id": list(counts), "rows": list(counts.values())})
    table = table.filter(pc.greater_equal(table["rows"], min_rows))
    pq.write_table(table, ctx.work / "stats.parquet")
    return StageOutcome(["stats.parquet"], int(sum(counts.values())), {"agents": table.num_rows})


def _crash_once(ctx: StageContext, options: dict[str, Any]) -> StageOutcome:
    """Kill the worker process on the first attempt (marker file absent), then succeed."""
    marker = Path(options["marker"])
    (ctx.work / "partial.txt").write_text("half-written")
    if not marker.exists():
        marker.write_text(str(os.getpid()))
        time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGKILL)
    (ctx.work / "partial.txt").write_text("complete")
    return StageOutcome(["partial.txt"], None, {"pid": os.getpid()})


def _slow(ctx: StageContext, options: dict[str, Any]) -> StageOutcome:
    """Write part of an artefact, signal that it runs, then sleep (for interruption tests)."""
    (ctx.work / "slow.txt").write_text("half-written")
    Path(options["started"]).write_text(str(os.getpid()))
    time.sleep(float(options.get("seconds", 60)))
    return StageOutcome(["slow.txt"])


def _threads(ctx: StageContext, options: dict[str, Any]) -> StageOutcome:
    """Report the thread settings a task runs with (BLAS / OpenMP pools and variables)."""
    from threadpoolctl import threadpool_info

    pools = [int(p["num_threads"]) for p in threadpool_info()]
    env = ",".join(os.environ.get(k, "-") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"))
    return StageOutcome([], None, {"max_pool_threads": max(pools, default=1), "env": env})


THREADS = Stage("threads", _threads)
STATS = Stage("stats", _track_stats, requires=("ingest",))
CRASH_ONCE = Stage("crash_once", _crash_once)
SLOW = Stage("slow", _slow)


def write_sim_log(
    path: Path,
    *,
    scenario: str = "human-goal",
    seed: int = 0,
    duration: float = 60.0,
    rate: float = 10.0,
    n_agents: int | None = None,
) -> Path:
    """A simulator log (known causal structure) written as a common-schema MCAP."""
    from hsitool.sim import simulate

    result = simulate(scenario, seed=seed, duration=duration, rate=rate, n_agents=n_agents)
    source = SourceInfo("sim", path.name, "batch-tests", run=f"seed{seed}", frame_rate_hz=rate)
    with TrackWriter(path, source, goals=result.goals) as w:
        w.count_read(result.tracks.num_rows)
        for batch in result.tracks.to_batches(max_chunksize=65536):
            w.write_batch(batch)
    return path
