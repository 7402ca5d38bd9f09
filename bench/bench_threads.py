"""Benchmark: BLAS/OpenMP threads at the libraries' default vs pinned by hsitool (one thread).

Same process, same data, back to back: each case runs once with ``HSITOOL_BLAS_THREADS=default``
(OpenBLAS / OpenMP start one thread per core, what a user got before hsitool pinned them) and
once with hsitool's default (pinned to one thread), then the ratio. Cases:

- ``fastgpdc``: PCMCI with FastGPDC (``gpdc-fast``, the default test) on a seeded nonlinear
  3-variable SCM at ``--T`` samples (1000);
- ``thor-like discover``: the pipeline's discover step (``run_discover`` with default settings)
  on features of a simulated THÖR-like run (human-goal scenario written as a THÖR TSV, ingested,
  features at the default rate), about ``--thor-rows`` rows as THÖR exp-1 (2 180).

Everything runs twice: on the machine as it is ("quiet", though other users may be running
things: the load average is printed) and "under load", with one CPU-burning ``python -c
'while 1: pass'`` subprocess per core started by this script (and stopped by it, by pid).
Do not set OMP_NUM_THREADS / OPENBLAS_NUM_THREADS when running it: that would make "default"
pinned too.

Example:
    python bench/bench_threads.py            # T = 1000, both phases
    python bench/bench_threads.py --T 500 --no-load
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hsitool.causal.params import DiscoverParams
from hsitool.features.params import FeatureParams
from hsitool.threads import THREADS_ENV


def scm(t: int, seed: int) -> np.ndarray:
    """Nonlinear SCM, lag-1 links x0 -> x1 (through x0^2), x1 -> x2 (through sin), auto-links."""
    rng = np.random.default_rng(seed)
    n = t + 200
    x = np.zeros((n, 3))
    e = rng.normal(size=(n, 3))
    for k in range(1, n):
        x[k, 0] = 0.6 * x[k - 1, 0] + e[k, 0]
        x[k, 1] = 0.4 * x[k - 1, 1] + 0.5 * (x[k - 1, 0] ** 2 - 1.5) + e[k, 1]
        x[k, 2] = 0.4 * x[k - 1, 2] + 0.9 * np.sin(1.5 * x[k - 1, 1]) + e[k, 2]
    return x[200:]


def fastgpdc_case(t: int) -> Callable[[], Any]:
    from hsitool.causal.discover import _link_assumptions
    from hsitool.causal.fastgpdc import clear_null_cache
    from hsitool.causal.parallel import run_pcmci

    data = scm(t, seed=0)
    names = ["x0", "x1", "x2"]
    assumptions = _link_assumptions(names, 1, 1, set(), set())

    def run() -> Any:
        clear_null_cache()
        graph, _val, _p = run_pcmci(
            [data],
            names,
            test="gpdc-fast",
            seed=0,
            tau_min=1,
            tau_max=1,
            pc_alpha=0.05,
            alpha=0.05,
            assumptions=assumptions,
        )
        return sorted(
            (names[i], names[j]) for i, j in zip(*np.nonzero(graph[:, :, 1] == "-->"), strict=True)
        )

    return run


def thor_like_case(tmp: Path, rows: int) -> Callable[[], Any]:
    from hsitool.causal import run_discover
    from hsitool.causal.fastgpdc import clear_null_cache
    from hsitool.causal.sampling import auto_max_samples
    from hsitool.features import compute_features
    from hsitool.ingest import convert
    from hsitool.sim import simulate, write_thor_tsv
    from hsitool.sim.writers import write_goals_csv

    agents, rate = 6, 2.439  # THÖR exp-1 as the issue ran it: ~2 180 rows at 2.439 Hz
    res = simulate("human-goal", seed=1, n_agents=agents, duration=rows / agents / rate)
    tsv = write_thor_tsv(res, tmp / "Exp_1_run_1.tsv")
    goals = write_goals_csv(res, tmp / "goals.csv")
    convert(tsv, tmp / "run.mcap", fmt="thor", goals=goals)
    compute_features(
        tmp / "run.mcap", tmp / "feat", FeatureParams(scenario="human-goal", rate=rate)
    )
    n = 0
    import pyarrow.parquet as pq

    for f in (tmp / "feat").rglob("*.parquet"):
        n += pq.read_metadata(f).num_rows
    print(f"  thor-like: {len(res.agent_names())} agents, {n} feature rows at {rate} Hz")
    count = [0]

    def run() -> Any:
        clear_null_cache()
        count[0] += 1
        graph = run_discover(
            tmp / "feat",
            tmp / f"graph{count[0]}",
            DiscoverParams(max_samples=auto_max_samples("gpdc-fast")),
        )
        return sorted((lk.source, lk.target) for lk in graph.links)

    return run


def loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(run: Callable[[], Any], threads: str) -> tuple[float, Any]:
    os.environ[THREADS_ENV] = threads
    t0 = time.perf_counter()
    out = run()
    return time.perf_counter() - t0, out


def phase(label: str, cases: dict[str, Callable[[], Any]]) -> list[str]:
    rows = []
    for name, run in cases.items():
        print(f"[{label}] {name}: load average before {loadavg()}", flush=True)
        t_def, links_def = timed(run, "default")
        print(f"  default threads: {t_def:.1f} s  (load {loadavg()})", flush=True)
        t_pin, links_pin = timed(run, "1")
        print(f"  pinned (1):      {t_pin:.1f} s  (load {loadavg()})", flush=True)
        same = "same links" if links_def == links_pin else f"LINKS DIFFER {links_def} {links_pin}"
        row = (
            f"| {label} | {name} | {t_def:.1f} s | {t_pin:.1f} s | {t_def / t_pin:.1f}x | "
            f"{same} | {loadavg()} |"
        )
        print(row, flush=True)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--T", type=int, default=1000, help="FastGPDC samples (default 1000)")
    ap.add_argument("--thor-rows", type=int, default=2180, help="THÖR-like feature rows")
    ap.add_argument("--no-load", action="store_true", help="skip the under-load phase")
    ap.add_argument("--no-quiet", action="store_true", help="skip the phase without burners")
    args = ap.parse_args(argv)
    for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        if key in os.environ:
            print(f"warning: {key}={os.environ[key]} is set: 'default' is pinned too")
    from threadpoolctl import threadpool_info

    np.linalg.cholesky(np.eye(2))
    pools = ", ".join(f"{d['internal_api']}={d['num_threads']}" for d in threadpool_info())
    print(f"cores {os.cpu_count()}; library default pools: {pools}")
    rows: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            f"FastGPDC PCMCI T={args.T}": fastgpdc_case(args.T),
            "THÖR-like discover": thor_like_case(Path(tmp), args.thor_rows),
        }
        if not args.no_quiet:
            rows += phase("as is", cases)
        if not args.no_load:
            burners = [
                subprocess.Popen([sys.executable, "-c", "while 1: pass"])
                for _ in range(os.cpu_count() or 1)
            ]
            try:
                time.sleep(2.0)
                rows += phase(f"+{len(burners)} burners", cases)
            finally:
                for p in burners:
                    p.kill()
                for p in burners:
                    p.wait()
    print("\n| machine | case | default threads | pinned | ratio | result | load avg after |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        print(row)


if __name__ == "__main__":
    main()
