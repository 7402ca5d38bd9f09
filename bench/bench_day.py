"""A day-sized ATC run end to end: ``hsitool pipeline DAY.csv --format atc --goals atc -o OUT``.

Generates an ATC-format day file (headerless, 8 columns, mm and mm/s like the real
``atc-YYYYMMDD.csv``) of goal-directed walkers: each person enters inside one of the three ATC
goal areas (``--goals atc``), walks to one or two other goals with the simulator's human-goal
dynamics (speed relaxing to a preferred speed that falls near the goal, lateral sway; see
docs/simulator.md) at a structural step of 0.2 s, and is sampled on the shared ~30 Hz sensor
clock while present; about ``--people`` persons are present at a time (Poisson arrivals). The
file is generated and written in bounded chunks (memory holds the persons present, not the day),
so a 26 M-row day takes a bounded amount of memory.

Then runs the pipeline as a subprocess with default settings, as a user would, polls the process
tree's resident memory (psutil, every 0.2 s), attributes it to the stage announced by the
pipeline's log lines, and prints each stage's wall time and peak RSS and the totals against the
goals (issue 15, P7: < 10 min wall, peak RSS < 2 GiB on 2 cores).

    nice python bench/bench_day.py --rows 26000000 --dir /tmp/day   # the whole day
    python bench/bench_day.py --rows 2000000                        # a quick look

The day file and the outputs live under ``--dir`` (default: a temporary folder) and are deleted
afterwards unless ``--keep``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv

#: The ATC goals of ``--goals atc`` (x, y in m, radius 2 m), hsitool/ingest/goals.py.
GOALS = np.array([[46.264, -20.022], [-14.220, -9.931], [-10.184, 22.708]])
GOAL_RADIUS = 2.0
STEP = 0.2  # structural step [s] (docs/simulator.md)
FRAME = 1.0 / 30.0  # sensor clock [s]
T0 = 1351670400.0  # 2012-10-31 09:00 JST in unix seconds
GOAL_TIME_S = 600.0
GOAL_RSS_GIB = 2.0
STAGES = ("ingest", "features", "discover", "predict", "viz")


def frame_time(k: np.ndarray) -> np.ndarray:
    """Time of sensor frame ``k``: 30 Hz with a deterministic +-3 ms jitter, ms resolution."""
    jitter = ((k * 2654435761) % 7 - 3) * 0.001
    return np.round(T0 + k * FRAME + jitter, 3)


def walk_group(rng: np.random.Generator, n: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Structural paths of ``n`` persons: per person an array (steps, 3) of x, y, speed."""
    a, length, sigma_v, v_max, lam0, lam1 = 0.6, 3.0, 0.1, 2.2, 0.05, 0.45
    start_goal = rng.integers(0, 3, n)
    legs = rng.integers(1, 3, n)
    goal = (start_goal + rng.integers(1, 3, n)) % 3
    second = (goal + rng.integers(1, 3, n)) % 3
    ang, rad = rng.uniform(0, 2 * np.pi, n), GOAL_RADIUS * np.sqrt(rng.uniform(0, 1, n))
    p = GOALS[start_goal] + np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    v_pref = rng.uniform(1.1, 1.5, n)
    v = v_pref * 0.5
    done_legs = np.zeros(n, np.int64)
    alive = np.ones(n, bool)
    hist: list[np.ndarray] = []
    steps = np.zeros(n, np.int64)
    d = np.linalg.norm(GOALS[goal] - p, axis=1)
    while alive.any():
        idx = np.flatnonzero(alive)
        hist.append(np.c_[p, v])
        steps[idx] += 1
        g = GOALS[goal[idx]]
        delta = g - p[idx]
        d_now = np.hypot(delta[:, 0], delta[:, 1])
        u = delta / np.maximum(d_now, 1e-9)[:, None]
        theta = np.arctan2(delta[:, 1], delta[:, 0])
        v_new = a * v[idx] + (1 - a) * v_pref[idx] * (1 - np.exp(-d[idx] / length))
        v_new = np.clip(v_new + sigma_v * rng.standard_normal(len(idx)), 0.0, v_max)
        lam = lam0 + lam1 * (1 + np.sin(theta)) / 2
        lat = np.clip(lam * rng.standard_normal(len(idx)), -0.9 * v_new, 0.9 * v_new)
        fwd = np.sqrt(np.maximum(v_new**2 - lat**2, 0.0))
        p[idx] += STEP * (fwd[:, None] * u + lat[:, None] * np.c_[-u[:, 1], u[:, 0]])
        v[idx], d[idx] = v_new, d_now
        arrived = d_now < GOAL_RADIUS * 0.5
        if arrived.any():
            hit = idx[arrived]
            done_legs[hit] += 1
            leave = done_legs[hit] >= legs[hit]
            alive[hit[leave]] = False
            cont = hit[~leave]
            goal[cont] = second[cont]
        alive &= steps < 3000  # 10 min at most
    h = np.stack(hist, axis=1)  # (n, steps, 3); a person's rows after it left are unused
    return [h[i, : steps[i]] for i in range(n)], steps, start_goal


def _rows_of_person(
    path: np.ndarray, start: float, rng: np.random.Generator
) -> dict[str, np.ndarray] | None:
    """Sample a structural path (steps, 3) on the sensor clock from time ``start``."""
    k0 = int(np.ceil((start - T0) / FRAME))
    k1 = int(np.floor((start - T0 + (len(path) - 1) * STEP) / FRAME))
    if k1 <= k0:
        return None
    k = np.arange(k0, k1 + 1)
    t = frame_time(k)
    s = (t - start) / STEP
    s = np.clip(s, 0, len(path) - 1)
    x = np.interp(s, np.arange(len(path)), path[:, 0])
    y = np.interp(s, np.arange(len(path)), path[:, 1])
    seg = np.minimum(s.astype(np.int64), len(path) - 2)
    dx, dy = np.diff(path[:, 0])[seg], np.diff(path[:, 1])[seg]
    motion = np.arctan2(dy, dx)
    speed = np.hypot(dx, dy) / STEP
    n = len(k)
    return {
        "k": k,
        "x": np.round((x + rng.normal(0, 0.01, n)) * 1000),
        "y": np.round((y + rng.normal(0, 0.01, n)) * 1000),
        "z": np.round(rng.normal(1600, 60) + rng.normal(0, 10, n), 1),
        "velocity": np.round(speed * 1000 + rng.normal(0, 20, n), 1),
        "motion_angle": np.round(motion, 4),
        "facing_angle": np.round(np.angle(np.exp(1j * (motion + rng.normal(0, 0.1, n)))), 4),
    }


def generate_day(path: Path, rows: int, people: float = 22.0, seed: int = 0) -> dict[str, float]:
    """Write about ``rows`` ATC lines of goal-directed walkers to ``path``, in bounded chunks."""
    rng = np.random.default_rng(seed)
    mean_life = 60.0  # s, about (path length 30-70 m, 1-2 legs) / 1.3 m/s; calibrated below
    rate = people / mean_life  # arrivals per second
    group = 256
    next_start = 0.0
    pid = 9_350_000
    pending: list[dict[str, np.ndarray]] = []
    written = persons = 0
    lives: list[float] = []
    started = time.perf_counter()
    with open(path, "wb") as fh:
        while written < rows:
            starts = next_start + np.cumsum(rng.exponential(1.0 / rate, group))
            next_start = float(starts[-1])
            paths, steps, _ = walk_group(rng, group)
            lives.extend((steps * STEP).tolist())
            for p, s in zip(paths, starts.tolist(), strict=True):
                r = _rows_of_person(p, T0 + s, rng)
                if r is None:
                    continue
                r["person_id"] = np.full(len(r["k"]), pid, np.int64)
                pid += 1 + int(rng.integers(0, 3))
                persons += 1
                pending.append(r)
            # every frame before the next group's first arrival is complete
            limit = int(np.ceil((next_start) / FRAME))
            cols = {c: np.concatenate([r[c] for r in pending]) for c in pending[0]}
            ready = cols["k"] < limit
            order = np.lexsort((cols["person_id"][ready], cols["k"][ready]))
            out = {c: v[ready][order] for c, v in cols.items()}
            keep = ~ready
            pending = [{c: v[keep] for c, v in cols.items()}] if keep.any() else []
            n = min(len(out["k"]), rows - written)
            if n:
                table = pa.table(
                    {
                        "time": frame_time(out["k"][:n]),
                        "person_id": out["person_id"][:n],
                        "x": out["x"][:n].astype(np.int64),
                        "y": out["y"][:n].astype(np.int64),
                        "z": out["z"][:n],
                        "velocity": out["velocity"][:n],
                        "motion_angle": out["motion_angle"][:n],
                        "facing_angle": out["facing_angle"][:n],
                    }
                )
                pcsv.write_csv(table, fh, pcsv.WriteOptions(include_header=False))
                written += n
    return {
        "rows": written,
        "persons": persons,
        "hours": next_start / 3600.0,
        "mean_life_s": float(np.mean(lives)),
        "seconds": time.perf_counter() - started,
    }


class TreeSampler:
    """Poll the resident memory of a process and its children; the peak per stage."""

    def __init__(self, pid: int, interval: float = 0.2) -> None:
        import psutil

        self._proc = psutil.Process(pid)
        self.interval = interval
        self.stage = "ingest"
        self.peak: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import psutil

        while not self._stop.is_set():
            try:
                procs = [self._proc, *self._proc.children(recursive=True)]
                rss = 0
                for p in procs:
                    with contextlib.suppress(psutil.Error):
                        rss += p.memory_info().rss
            except psutil.Error:
                return
            mib = rss / 2**20
            if mib > self.peak.get(self.stage, 0.0):
                self.peak[self.stage] = mib
            self._stop.wait(self.interval)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def run_pipeline(src: Path, out: Path, extra: list[str]) -> dict[str, object]:
    """Run ``hsitool pipeline`` on ``src``; wall time and peak RSS per stage and in total."""
    cmd = [
        sys.executable,
        "-m",
        "hsitool",
        "pipeline",
        str(src),
        "--format",
        "atc",
        "--goals",
        "atc",
        "-o",
        str(out),
        *extra,
    ]
    env = {
        **os.environ,
        "COLUMNS": "240",
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2"),
    }
    start = time.perf_counter()
    # the log lines (stderr) and the result line (stdout), in one stream
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    sampler = TreeSampler(proc.pid)
    done = re.compile(r"pipeline: (\w+) done in ([0-9.]+) s")
    stage_wall: dict[str, float] = {}
    lines: list[str] = []
    last = start
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line.rstrip())
        m = done.search(line)
        if m:
            now = time.perf_counter()
            stage_wall[m.group(1)] = now - last
            last = now
            nxt = STAGES.index(m.group(1)) + 1 if m.group(1) in STAGES else len(STAGES)
            sampler.stage = STAGES[nxt] if nxt < len(STAGES) else "report"
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    sampler.stop()
    code = os.waitstatus_to_exitcode(status)
    if code:
        tail = "\n".join(lines[-15:])
        raise SystemExit(f"pipeline failed (exit {code}):\n{tail}")
    return {
        "wall": wall,
        "cpu": usage.ru_utime + usage.ru_stime,
        "maxrss_mib": usage.ru_maxrss / 1024.0,
        "stage_wall": stage_wall,
        "stage_rss": sampler.peak,
        "log": [ln for ln in lines if any(k in ln for k in ("WARNING", "sample", "viz:"))],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=26_000_000, help="rows of the day file")
    ap.add_argument("--people", type=float, default=22.0, help="persons present at a time")
    ap.add_argument("--dir", type=Path, default=None, help="work folder (default: temporary)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", action="store_true", help="keep the day file and outputs")
    ap.add_argument("--src", type=Path, default=None, help="an existing day file (no generation)")
    ap.add_argument("pipeline_args", nargs="*", help="extra pipeline options (after --)")
    args = ap.parse_args()
    work = args.dir or Path(tempfile.mkdtemp(prefix="bench_day."))
    work.mkdir(parents=True, exist_ok=True)
    print(
        f"python {sys.version.split()[0]}, pyarrow {pa.__version__}, {os.cpu_count()} CPUs, "
        f"load {' '.join(f'{x:.1f}' for x in os.getloadavg())}",
        flush=True,
    )
    src = args.src or work / "atc-20121031.csv"
    try:
        if args.src is None:
            g = generate_day(src, args.rows, people=args.people, seed=args.seed)
            print(
                f"generated {src.name}: {g['rows']:,} rows, {src.stat().st_size / 1e9:.2f} GB, "
                f"{g['persons']:,} persons over {g['hours']:.1f} h (mean stay "
                f"{g['mean_life_s']:.0f} s) in {g['seconds']:.0f} s",
                flush=True,
            )
        out = work / "day"
        shutil.rmtree(out, ignore_errors=True)
        res = run_pipeline(src, out, args.pipeline_args)
        print(f"{'stage':<10} {'wall s':>8} {'peak RSS MiB':>13}")
        stage_wall = res["stage_wall"]
        stage_rss = res["stage_rss"]
        assert isinstance(stage_wall, dict) and isinstance(stage_rss, dict)
        for stage in (*STAGES, "report"):
            w = stage_wall.get(stage)
            r = stage_rss.get(stage)
            print(
                f"{stage:<10} {'' if w is None else f'{w:8.1f}':>8} "
                f"{'' if r is None else f'{r:13.0f}':>13}"
            )
        wall, rss = float(res["wall"]), float(res["maxrss_mib"])  # type: ignore[arg-type]
        tree = max(stage_rss.values(), default=0.0)
        print(
            f"total: wall {wall:.0f} s (goal < {GOAL_TIME_S:.0f} s: "
            f"{'met' if wall < GOAL_TIME_S else 'NOT met'}), CPU {res['cpu']:.0f} s, peak RSS "
            f"{max(rss, tree):.0f} MiB (process {rss:.0f}, tree {tree:.0f}; goal < "
            f"{GOAL_RSS_GIB * 1024:.0f} MiB: "
            f"{'met' if max(rss, tree) < GOAL_RSS_GIB * 1024 else 'NOT met'}); load "
            f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}"
        )
        for line in res["log"]:  # type: ignore[attr-defined]
            print("  log:", line)
        for name in ("log.mcap", "features", "recording.rrd"):
            p = out / name
            if p.exists():
                size = (
                    sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
                    if p.is_dir()
                    else p.stat().st_size
                )
                print(f"  {name}: {size / 1e6:.0f} MB")
    finally:
        if not args.keep:
            if args.src is None:
                src.unlink(missing_ok=True)
            shutil.rmtree(work / "day", ignore_errors=True)
            if args.dir is None:
                shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
