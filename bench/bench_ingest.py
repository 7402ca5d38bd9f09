"""Benchmark: ``hsitool ingest atc`` against pyarrow's streaming CSV -> Parquet (zstd).

Generates an ATC-format day file of N rows (default 5 M; ~60 bytes a row like the real files,
~22 people per time step at ~30 Hz), then runs both conversions as subprocesses on the same file
and prints wall time, CPU time, rows/s, the throughput ratio (ours / pyarrow) and the peak RSS of
each child (from ``os.wait4``, per process). Several sizes show whether RSS grows with the file.

    python bench/bench_ingest.py --rows 1000000 5000000

Goal (issue 2): throughput >= 0.5x pyarrow's, peak RSS <= 1 GiB at 26 M rows.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv

BASELINE = r"""
import sys
import pyarrow as pa, pyarrow.csv as pcsv, pyarrow.parquet as pq
names = ["time", "person_id", "x", "y", "z", "velocity", "motion_angle", "facing_angle"]
reader = pcsv.open_csv(sys.argv[1], read_options=pcsv.ReadOptions(column_names=names))
writer = None
for batch in reader:
    if writer is None:
        writer = pq.ParquetWriter(sys.argv[2], batch.schema, compression="zstd")
    writer.write_batch(batch)
writer.close()
"""


def generate_atc(path: Path, rows: int, seed: int = 0, per_frame: int = 22) -> None:
    """Write ``rows`` ATC-format lines (headerless, 8 columns), in bounded chunks."""
    rng = np.random.default_rng(seed)
    chunk_frames = 50_000
    t0 = 1351651200.0
    frame0 = 0
    written = 0
    with open(path, "wb") as fh:
        while written < rows:
            n_frames = chunk_frames
            dt = rng.uniform(0.028, 0.038, n_frames)
            t = np.round(t0 + np.cumsum(dt), 3)
            t0 = float(t[-1])
            counts = np.clip(
                np.round(per_frame + 8 * np.sin((frame0 + np.arange(n_frames)) / 3000.0)), 1, None
            ).astype(np.int64)
            n = int(min(counts.sum(), rows - written))
            frame = np.repeat(np.arange(frame0, frame0 + n_frames), counts)[:n]
            slot = (np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)[:n]).astype(
                np.int64
            )
            life = 600 + 37 * slot  # frames each track lives
            pid = 9_350_000 + ((frame + 101 * slot) // life) * 64 + slot
            tab = pa.table(
                {
                    "time": np.repeat(t, counts)[:n],
                    "person_id": pid,
                    "x": np.round(rng.normal(0, 20_000, n)).astype(np.int64),
                    "y": np.round(rng.normal(0, 12_000, n)).astype(np.int64),
                    "z": np.round(rng.normal(1600, 100, n)).astype(np.int64),
                    "velocity": np.round(rng.uniform(0, 2000, n), 3),
                    "motion_angle": np.round(rng.uniform(-3.1416, 3.1416, n), 4),
                    "facing_angle": np.round(rng.uniform(-3.1416, 3.1416, n), 4),
                }
            )
            pcsv.write_csv(tab, fh, pcsv.WriteOptions(include_header=False))
            written += n
            frame0 += n_frames


def run_child(cmd: list[str]) -> dict[str, float]:
    """Run ``cmd``; wall time, CPU time and peak RSS (MiB) of that child alone."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{cmd[:4]} failed ({proc.returncode}): {err}")
    return {
        "wall": wall,
        "cpu": usage.ru_utime + usage.ru_stime,
        "rss_mib": usage.ru_maxrss / 1024.0,  # Linux: KiB
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[5_000_000], help="file sizes")
    ap.add_argument("--dir", type=Path, default=None, help="work folder (default: temporary)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    work = args.dir or Path(tempfile.mkdtemp(prefix="bench_ingest."))
    work.mkdir(parents=True, exist_ok=True)
    print(
        f"python {sys.version.split()[0]}, pyarrow {pa.__version__}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.1f}"
    )
    header = (
        f"{'rows':>10} {'MB':>6} | {'tool':<22} {'wall s':>7} {'cpu s':>6} {'rows/s':>10} "
        f"{'RSS MiB':>8} {'out MB':>7}"
    )
    print(header)
    print("-" * len(header))
    for rows in args.rows:
        src = work / "atc-20121031.csv"
        generate_atc(src, rows, seed=args.seed)
        size_mb = src.stat().st_size / 1e6
        mcap_out, pq_out = work / "out.mcap", work / "out.parquet"
        ours = run_child(
            [
                sys.executable,
                "-m",
                "hsitool",
                "--quiet",
                "ingest",
                "atc",
                str(src),
                "-o",
                str(mcap_out),
            ]
        )
        base = run_child([sys.executable, "-c", BASELINE, str(src), str(pq_out)])
        for name, res, out in (
            ("pyarrow csv->parquet", base, pq_out),
            ("hsitool ingest atc", ours, mcap_out),
        ):
            out_mb = out.stat().st_size / 1e6
            print(
                f"{rows:>10} {size_mb:>6.0f} | {name:<22} {res['wall']:>7.2f} {res['cpu']:>6.2f} "
                f"{rows / res['wall']:>10,.0f} {res['rss_mib']:>8.0f} {out_mb:>7.1f}"
            )
        wall_ratio = base["wall"] / ours["wall"]
        cpu_ratio = base["cpu"] / ours["cpu"]
        print(
            f"{'':>10} {'':>6} | ratio ours/pyarrow throughput: wall {wall_ratio:.2f}x, "
            f"cpu {cpu_ratio:.2f}x (goal >= 0.5x)"
        )
        for p in (src, mcap_out, pq_out):
            p.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
