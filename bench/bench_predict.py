"""Benchmark: FastGPRegressor vs exact scikit-learn GPR for the prediction stage.

One-step-ahead prediction of each variable at t from all variables at t-1 (the non-causal
model, 3 inputs), through hsitool.causal.regress.make_regressor — the same standardised
wrapper and exact kernel (C * RBF(ARD) + White, normalize_y) the predict stage uses.
Data: the simulator's human-goal scenario, features (theta_g, d_g, v) at 10 Hz, split per
agent (first 80 % train, rest test), or the synthetic SCM of bench_gpdc shifted to positive
means (``--data scm``). NMAE = mean|y - yhat| / mean(y).

Exact GPR's likelihood optimisation at n = 20 000 needs several (n, n) matrices (3.2 GB each,
sklearn also builds an (n, n, 5) gradient tensor: 16 GB) and O(n³) per evaluation, so it is
run at ``--exact-n`` training points (default 2000), and the fast model both at that size
(like for like) and at ``--n-train`` (default 20 000). ``--exact-fixed-n N`` additionally solves
exactly at N points (sklearn, optimizer=None) with the fast model's hyper-parameters, which
isolates the Nyström error from the hyper-parameter subsampling (memory: ~3 (N, N) matrices).

Examples:
    OMP_NUM_THREADS=1 python bench/bench_predict.py
    OMP_NUM_THREADS=1 python bench/bench_predict.py --n-train 5000 --exact-n 1000 --data scm
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_gpdc import scm, sim_series

VARS = ["theta_g", "d_g", "v"]


def build(
    data: str, n_train: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Lag-1 design: X = all variables at t-1, Y = all at t; per-agent 80/20 time split."""
    total = int(n_train / 0.8) + 50
    if data == "sim":
        series, _ = sim_series(total, seed)
        parts = list(series.values())
    else:
        parts = [scm(total, seed) + np.array([4.0, 4.0, 4.0])]
    xs_tr, ys_tr, xs_te, ys_te = [], [], [], []
    for arr in parts:
        x, y = arr[:-1], arr[1:]
        cut = int(0.8 * x.shape[0])
        xs_tr.append(x[:cut])
        ys_tr.append(y[:cut])
        xs_te.append(x[cut:])
        ys_te.append(y[cut:])
    x_tr, y_tr = np.concatenate(xs_tr)[:n_train], np.concatenate(ys_tr)[:n_train]
    return x_tr, y_tr, np.concatenate(xs_te), np.concatenate(ys_te)


def nmae(y: np.ndarray, yhat: np.ndarray) -> float:
    return float(np.abs(y - yhat).mean() / y.mean())


def run(kind: str, x: np.ndarray, y: np.ndarray, xt: np.ndarray, yt: np.ndarray) -> Any:
    """Fit one regressor per variable; returns (seconds, [nmae per variable], models)."""
    from hsitool.causal.regress import make_regressor

    t0 = time.perf_counter()
    scores, models = [], []
    for j in range(y.shape[1]):
        model = make_regressor(kind, x.shape[1], seed=0)
        model.fit(x, y[:, j])
        scores.append(nmae(yt[:, j], model.predict(xt)))
        models.append(model)
    return time.perf_counter() - t0, scores, models


def show(label: str, n: int, secs: float, scores: list[float]) -> None:
    per = " ".join(f"{v}={s:.4f}" for v, s in zip(VARS, scores, strict=True))
    print(
        f"{label:<28} n={n:>6}  {secs:8.1f} s  NMAE {per}  mean={np.mean(scores):.4f}", flush=True
    )


def exact_fixed(
    x: np.ndarray, y: np.ndarray, xt: np.ndarray, yt: np.ndarray, n: int, n_vars: int
) -> None:
    """Fast model vs exact sklearn GPR conditioned on the same n points, same kernel."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    from hsitool.causal.fastgp import FastGPRegressor
    from hsitool.causal.regress import StandardisedGP

    sub = np.linspace(0, x.shape[0] - 1, min(n, x.shape[0])).astype(int)
    xs, ys = x[sub], y[sub]
    for j in range(n_vars):
        t0 = time.perf_counter()
        fast = StandardisedGP(FastGPRegressor()).fit(xs, ys[:, j])
        s_fast = nmae(yt[:, j], fast.predict(xt))
        t_fast = time.perf_counter() - t0
        h = fast.inner.hyper_
        kernel = ConstantKernel(h.amplitude) * RBF(np.asarray(h.length_scale)) + WhiteKernel(
            h.noise
        )
        t0 = time.perf_counter()
        exact = StandardisedGP(
            GaussianProcessRegressor(kernel, optimizer=None, normalize_y=True)
        ).fit(xs, ys[:, j])
        s_exact = nmae(yt[:, j], exact.predict(xt))
        t_exact = time.perf_counter() - t0
        print(
            f"{VARS[j]} n={sub.shape[0]}: exact GPR (fixed kernel) {t_exact:.1f} s NMAE"
            f" {s_exact:.4f} | fast {t_fast:.1f} s NMAE {s_fast:.4f} | rel. diff"
            f" {abs(s_fast - s_exact) / s_exact:.2%}",
            flush=True,
        )
        del exact


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n-train", type=int, default=20000)
    ap.add_argument("--exact-n", type=int, default=2000)
    ap.add_argument("--data", choices=["sim", "scm"], default="sim")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--exact-fixed-n",
        type=int,
        default=0,
        help="also solve exactly (sklearn, optimizer=None) at this many training points with"
        " the fast model's hyper-parameters: isolates the Nyström error",
    )
    ap.add_argument("--exact-fixed-vars", type=int, default=3, help="how many variables")
    args = ap.parse_args(argv)

    x, y, xt, yt = build(args.data, args.n_train, args.seed)
    print(f"data={args.data} seed={args.seed}: train {x.shape[0]} rows, test {xt.shape[0]} rows")
    sub = np.linspace(0, x.shape[0] - 1, min(args.exact_n, x.shape[0])).astype(int)
    t_ex, s_ex, _ = run("exact", x[sub], y[sub], xt, yt)
    show("exact sklearn GPR", sub.shape[0], t_ex, s_ex)
    t_fs, s_fs, _ = run("fast", x[sub], y[sub], xt, yt)
    show("FastGPRegressor", sub.shape[0], t_fs, s_fs)
    t_fl, s_fl, _ = run("fast", x, y, xt, yt)
    show("FastGPRegressor", x.shape[0], t_fl, s_fl)
    rel_same = max(abs(a - b) / b for a, b in zip(s_fs, s_ex, strict=True))
    rel_full = max(abs(a - b) / b for a, b in zip(s_fl, s_ex, strict=True))
    print(f"\nNMAE, fast vs exact at n={sub.shape[0]}: max relative difference {rel_same:.1%}")
    print(
        f"NMAE, fast at n={x.shape[0]} vs exact at n={sub.shape[0]}: max rel. diff {rel_full:.1%}"
    )
    print(
        f"time at n={sub.shape[0]}: exact {t_ex:.1f} s, fast {t_fs:.2f} s, ratio {t_ex / t_fs:.0f}x"
    )
    scale = (x.shape[0] / sub.shape[0]) ** 3
    print(
        f"exact at n={x.shape[0]} extrapolated by n³: ~{t_ex * scale / 3600:.1f} h"
        f" (vs fast {t_fl:.1f} s: ~{t_ex * scale / t_fl:.0f}x)"
    )
    if args.exact_fixed_n:
        exact_fixed(x, y, xt, yt, args.exact_fixed_n, args.exact_fixed_vars)
    return 0


if __name__ == "__main__":
    sys.exit(main())
