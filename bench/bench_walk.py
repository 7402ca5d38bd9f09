"""Benchmark: the three walks of MCAP records (issue 25) against the ``mcap`` library's readers.

On two generated logs of N agent-states each (default 1 M): bench_features.py's log (2000
agents at 10 Hz, ~170 per time step: few, large messages) and bench_ingest.py's ATC day (22 per
step, 30 Hz: many small messages), it times, best of ``--repeat``:

- ``read``: every row by ``read_tracks`` (the indexed reader, chunk CRCs checked; the read
  baseline of bench_features.py and bench_read_integrity.py), against ``mcap``'s
  ``make_reader(validate_crcs=True).iter_messages`` over the same topics (messages only, no
  rows built);
- ``follow``: every row by ``follow_tracks(McapFollower(log))`` (the walk ``hsitool watch``
  does, front to back without the summary), against ``mcap``'s ``StreamReader`` walking every
  record (``validate_crcs=True``, chunks broken up into records);
- ``recover``: ``recover`` of a copy cut at 90 % (every intact record copied, then the output
  read back), against the same ``StreamReader`` walk up to the cut.

Prints seconds and M rows/s of each with ours / baseline, and the load average. To compare two
versions of hsitool, run it with each on the same ``--keep`` folder (``PYTHONPATH=OLD_TREE``).

    python bench/bench_walk.py --rows 1000000 --repeat 3
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

TOPICS = ["/tracks", "/agents"]


def _logs(folder: Path, rows: int) -> dict[str, Path]:
    """The two logs (written once into ``folder``; existing ones are reused)."""
    from bench_features import generate
    from bench_ingest import generate_atc

    from hsitool.ingest import convert

    logs = {"features": folder / "features.mcap", "atc": folder / "atc.mcap"}
    if not logs["features"].exists():
        generate(logs["features"], rows, 2000)
    if not logs["atc"].exists():
        src = folder / "atc-20121114.csv"
        generate_atc(src, rows)
        convert(src, logs["atc"], fmt="atc")
        src.unlink()
    for name, log in logs.items():
        cut = folder / f"{name}-cut.mcap"
        if not cut.exists():
            data = log.read_bytes()
            cut.write_bytes(data[: int(len(data) * 0.9)])
    return logs


def _best(fn: Callable[[], int], repeat: int) -> tuple[float, int]:
    best, n = float("inf"), 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        best = min(best, time.perf_counter() - t0)
    return best, n


def _ours(path: Path, cut: Path, out: Path) -> dict[str, Callable[[], int]]:
    from hsitool.ingest import read_tracks
    from hsitool.ingest.follow import McapFollower, follow_tracks
    from hsitool.ingest.recover import recover

    def do_recover() -> int:
        out.unlink(missing_ok=True)
        return recover(cut, out).states

    return {
        "read": lambda: sum(b.num_rows for b in read_tracks(path)),
        "follow": lambda: sum(b.num_rows for b in follow_tracks(McapFollower(path))),
        "recover": do_recover,
    }


def _stream_walk(path: Path) -> int:
    """Records of ``mcap``'s StreamReader up to the end or the cut (0 rows: records only)."""
    from mcap.exceptions import EndOfFile
    from mcap.stream_reader import StreamReader

    n = 0
    try:
        for _rec in StreamReader(io.BytesIO(path.read_bytes()), validate_crcs=True).records:
            n += 1
    except EndOfFile:
        pass
    return n


def _theirs(path: Path, cut: Path) -> dict[str, Callable[[], int]]:
    from mcap.reader import make_reader

    def read() -> int:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            return sum(1 for _m in reader.iter_messages(topics=TOPICS))

    return {
        "read": read,
        "follow": lambda: _stream_walk(path),
        "recover": lambda: _stream_walk(cut),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, help="folder for the logs (kept, reused)")
    ap.add_argument("--only-ours", action="store_true", help="skip the mcap baselines")
    args = ap.parse_args()

    import hsitool

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        logs = _logs(folder, args.rows)
        print(f"hsitool from {Path(hsitool.__file__).parent}")
        for name, log in logs.items():
            cut = folder / f"{name}-cut.mcap"
            ours = _ours(log, cut, Path(tmp) / f"{name}-fixed.mcap")
            theirs = _theirs(log, cut)
            print(f"{name} log: {log.stat().st_size / 1e6:.1f} MB")
            for path in ("read", "follow", "recover"):
                secs, rows = _best(ours[path], args.repeat)
                line = f"  {path:8s} ours {secs:6.3f} s ({rows / secs / 1e6:5.2f} M rows/s)"
                if not args.only_ours:
                    base, _n = _best(theirs[path], args.repeat)
                    line += f"   mcap {base:6.3f} s   ours / mcap {secs / base:5.2f}x"
                print(line, flush=True)
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
