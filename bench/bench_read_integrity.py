"""Benchmark: the cost of integrity checks when reading a log (issue 12, class 3).

Converts a generated ATC day file of N rows (default 1 M) to MCAP once, then reads every track
row back with ``read_tracks`` twice per repetition: with the checks (chunk CRC32 of the
decompressed records, summary CRC, structure, as shipped) and without the chunk CRC (the
baseline: what the reader did before). Prints both times, the overhead and the load average.

    python bench/bench_read_integrity.py --rows 1000000 --repeat 3

Goal: checks cost <= 10 % of the read time.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _read_all(path: Path) -> int:
    from hsitool.ingest import read_tracks

    return sum(b.num_rows for b in read_tracks(path))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from bench_ingest import generate_atc

    import hsitool.ingest.mcapwalk as mcapwalk
    from hsitool.ingest import convert

    checked = mcapwalk.iter_chunk_messages
    unchecked = functools.partial(checked, verify_crc=False)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "atc-20121114.csv"
        generate_atc(src, args.rows)
        log = Path(tmp) / "day.mcap"
        convert(src, log, fmt="atc")
        size = log.stat().st_size
        best = {"baseline (no chunk CRC)": float("inf"), "checked (CRC + structure)": float("inf")}
        for _ in range(args.repeat):
            for name, fn in (
                ("baseline (no chunk CRC)", unchecked),
                ("checked (CRC + structure)", checked),
            ):
                mcapwalk.iter_chunk_messages = fn  # type: ignore[assignment]
                t0 = time.perf_counter()
                rows = _read_all(log)
                best[name] = min(best[name], time.perf_counter() - t0)
        mcapwalk.iter_chunk_messages = checked
    base, ours = best.values()
    print(f"log: {args.rows} ATC rows -> {rows} states, {size / 1e6:.1f} MB MCAP")
    for name, secs in best.items():
        print(f"{name:28s} {secs:7.3f} s  ({rows / secs / 1e6:.2f} M rows/s)")
    print(f"overhead: {100 * (ours - base) / base:+.1f} % of the read time (goal <= 10 %)")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
