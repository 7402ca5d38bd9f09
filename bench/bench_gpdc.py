"""Benchmark: tigramite's GPDC(significance='analytic') vs hsitool's FastGPDC inside PCMCI.

Same data, same PCMCI settings (tau_min = tau_max = 1, pc_alpha = alpha = 0.05, 3 variables),
one run each; prints both times, the ratio and the significant link sets per seed, then a
summary. Data: a seeded synthetic nonlinear SCM with known lag-1 links ("scm"), and the
simulator's human-goal scenario turned into (theta_g, d_g, v) series ("sim", needs
hsitool.sim and hsitool.features).

Examples:
    OMP_NUM_THREADS=1 python bench/bench_gpdc.py --T 500 --seeds 0-9
    OMP_NUM_THREADS=1 python bench/bench_gpdc.py --T 2000 --seeds 0-2
    OMP_NUM_THREADS=1 python bench/bench_gpdc.py --T 20000 --seeds 0 --ours-only
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hsitool.features.params import FeatureParams

NAMES = ["x0", "x1", "x2"]
SCM_TRUTH = {(0, 0), (1, 1), (2, 2), (0, 1), (1, 2)}


def scm(t: int, seed: int) -> np.ndarray:
    """Nonlinear SCM with lag-1 links x0->x1 (symmetric, ParCorr-blind), x1->x2, auto-links."""
    rng = np.random.default_rng(seed)
    n = t + 200
    x = np.zeros((n, 3))
    e = rng.normal(size=(n, 3))
    for k in range(1, n):
        x[k, 0] = 0.6 * x[k - 1, 0] + e[k, 0]
        x[k, 1] = 0.4 * x[k - 1, 1] + 0.5 * (x[k - 1, 0] ** 2 - 1.5) + e[k, 1]
        x[k, 2] = 0.4 * x[k - 1, 2] + 0.9 * np.sin(1.5 * x[k - 1, 1]) + e[k, 2]
    return x[200:]


def sim_series(
    t: int, seed: int, rate: float = 10.0, duration: float = 120.0
) -> tuple[dict[int, np.ndarray], list[str]]:
    """(theta_g, d_g, v) per agent segment, simulator human-goal scenario, features at ``rate``.

    Enough agents are simulated for about ``t`` rows in total; the series are cut at ``t``.
    """
    from hsitool.features import compute_features
    from hsitool.features.store import iter_segments, load_features
    from hsitool.sim import simulate, write_mcap

    variables = ["theta_g", "d_g", "v"]
    n_agents = min(9, max(2, -(-t // int(duration * rate * 0.9))))
    duration = max(duration, t / (n_agents * rate * 0.85))  # the simulator allows <= 9 agents
    with tempfile.TemporaryDirectory() as tmp:
        res = simulate("human-goal", seed=seed, n_agents=n_agents, duration=duration)
        log = Path(tmp) / "sim.mcap"
        write_mcap(res, log)
        feat = Path(tmp) / "feat"
        compute_features(log, feat, FeatureParams(scenario="human-goal", rate=rate))
        table = load_features(feat, only_kept=True)
        data: dict[int, np.ndarray] = {}
        total = 0
        for _agent, _seg, rows in iter_segments(table):
            arr = np.column_stack([np.asarray(rows[v], dtype=np.float64) for v in variables])
            arr = arr[np.all(np.isfinite(arr), axis=1)][: max(0, t - total)]
            if arr.shape[0] < 10:
                continue
            data[len(data)] = arr
            total += arr.shape[0]
            if total >= t:
                break
    return data, variables


def run_pcmci(
    data: Any, test: Any, multiple: bool
) -> tuple[set[tuple[int, int]], float, np.ndarray]:
    """PCMCI tau 1..1: the significant (source, target) set, the wall time, the p-values."""
    from tigramite import data_processing as pp
    from tigramite.pcmci import PCMCI

    if multiple:
        df = pp.DataFrame(data, analysis_mode="multiple", var_names=NAMES)
    else:
        df = pp.DataFrame(data, var_names=NAMES)
    t0 = time.perf_counter()
    res = PCMCI(dataframe=df, cond_ind_test=test, verbosity=0).run_pcmci(
        tau_min=1, tau_max=1, pc_alpha=0.05, alpha_level=0.05
    )
    dt = time.perf_counter() - t0
    g = res["graph"]
    links = {(i, j) for i in range(g.shape[0]) for j in range(g.shape[1]) if g[i, j, 1] == "-->"}
    return links, dt, np.asarray(res["p_matrix"][:, :, 1])


def reference(
    data: Any, multiple: bool, cache: Path | None, tag: str
) -> tuple[set[tuple[int, int]], float, np.ndarray, bool]:
    """tigramite GPDC run, or its stored result (``--ref-cache``) from an earlier run."""
    import json

    from tigramite.independence_tests.gpdc import GPDC

    path = cache / f"{tag}.json" if cache is not None else None
    if path is not None and path.exists():
        d = json.loads(path.read_text())
        links = {(int(a), int(b)) for a, b in d["links"]}
        return links, float(d["seconds"]), np.array(d["p"]), True
    links, dt, p = run_pcmci(data, GPDC(significance="analytic"), multiple)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        rec = {"links": sorted(links), "seconds": dt, "p": p.tolist()}
        path.write_text(json.dumps(rec))
    return links, dt, p, False


def fmt(links: set[tuple[int, int]]) -> str:
    return "{" + ", ".join(f"{i}->{j}" for i, j in sorted(links)) + "}"


def parse_seeds(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--T", type=int, nargs="+", default=[500])
    ap.add_argument("--seeds", default="0-2", help="e.g. 0-9 or 0,3,5")
    ap.add_argument("--data", choices=["scm", "sim", "both"], default="scm")
    ap.add_argument("--ours-only", action="store_true", help="skip tigramite's GPDC")
    ap.add_argument("--n-hyper", type=int, default=None)
    ap.add_argument("--exact-max", type=int, default=None)
    ap.add_argument("--n-inducing", type=int, default=None)
    ap.add_argument(
        "--warm-null",
        action="store_true",
        help="keep FastGPDC's per-process null-distribution cache between runs",
    )
    ap.add_argument(
        "--ref-cache",
        type=Path,
        default=None,
        help="folder storing tigramite results per (data, T, seed); reused when present",
    )
    args = ap.parse_args(argv)

    from hsitool.causal.fastgpdc import FastGPDC, clear_null_cache

    opts = {
        k: v
        for k, v in (
            ("n_hyper", args.n_hyper),
            ("exact_max", args.exact_max),
            ("n_inducing", args.n_inducing),
        )
        if v is not None
    }
    kinds = ["scm", "sim"] if args.data == "both" else [args.data]
    if not args.ours_only:
        t0 = time.perf_counter()
        import tigramite.independence_tests.gpdc  # noqa: F401

        print(f"import tigramite GPDC (imports dcor): {time.perf_counter() - t0:.1f} s")
    print(
        f"FastGPDC options: {opts or 'defaults'}; OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}"
    )
    rows = []
    for kind in kinds:
        for t in args.T:
            for seed in parse_seeds(args.seeds):
                if kind == "scm":
                    data: Any = scm(t, seed)
                    multiple = False
                    n_rows = data.shape[0]
                else:
                    data, _ = sim_series(t, seed)
                    multiple = True
                    n_rows = sum(a.shape[0] for a in data.values())
                if not args.warm_null:
                    clear_null_cache()  # measure cold runs: the null is recomputed every run
                fast = FastGPDC(**opts)
                ours, t_ours, p_ours = run_pcmci(data, fast, multiple)
                line = f"{kind} T={n_rows} seed={seed}: fast {t_ours:8.2f} s {fmt(ours)}"
                if args.ours_only:
                    print(line, flush=True)
                    rows.append((kind, t, seed, None, t_ours, None))
                    continue
                ref, t_ref, p_ref, stored = reference(
                    data, multiple, args.ref_cache, f"{kind}_T{t}_seed{seed}"
                )
                same = ref == ours
                dp = float(np.nanmax(np.abs(p_ref - p_ours)))
                print(
                    f"{line} | tigramite {t_ref:8.2f} s{' (stored)' if stored else ''} {fmt(ref)}"
                    f" | ratio {t_ref / t_ours:6.1f}x | max|dp| {dp:.3f}"
                    f" | {'SAME' if same else 'DIFF'}",
                    flush=True,
                )
                rows.append((kind, t, seed, t_ref, t_ours, same))
    if not args.ours_only and rows:
        print("\nsummary:")
        for kind in kinds:
            for t in args.T:
                sel = [r for r in rows if r[0] == kind and r[1] == t]
                if not sel:
                    continue
                ref_t = sum(r[3] for r in sel)
                our_t = sum(r[4] for r in sel)
                n_same = sum(bool(r[5]) for r in sel)
                print(
                    f"  {kind} T={t}: {len(sel)} seeds, identical link sets {n_same}/{len(sel)},"
                    f" tigramite {ref_t:.1f} s, fast {our_t:.2f} s, ratio {ref_t / our_t:.1f}x"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
