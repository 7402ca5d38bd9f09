"""Benchmark: forecasting speed, causal GP rollout against constant velocity, one core.

The models are fitted once (``hsitool.forecast.model.fit_models``, default settings: GPs
conditioned on 1000 rows) on the features of a simulated human-goal log at 2.5 Hz; then, from
observed pasts of 8 steps, the online part of a forecast is timed: observed velocity, goal
posterior, goal sampling and K = 20 sample paths over 30 steps of 0.4 s (12 s), for one person
and for 20 people at once (one call: a robot's 10 Hz loop has 100 ms). Constant velocity (the
baseline) is timed on the same pasts. Best of ``--repeat`` runs.

Example: python bench/bench_forecast.py
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hsitool.features.params import FeatureParams


def _prepare(root: Path) -> tuple[object, object, object, np.ndarray]:
    from hsitool.causal import CausalGraph, run_discover
    from hsitool.features import compute_features, load_features
    from hsitool.forecast.goals import fit_goal_model
    from hsitool.forecast.model import fit_models
    from hsitool.forecast.run import TRAIN_COLUMNS
    from hsitool.ingest import read_goals
    from hsitool.sim import simulate, write_mcap

    sim = simulate("human-goal", seed=2, n_agents=8, duration=200, rate=2.5)
    log = write_mcap(sim, root / "sim.mcap")
    compute_features(log, root / "f", FeatureParams(rate=2.5))
    run_discover(root / "f", root / "g")
    table = load_features(root / "f", columns=TRAIN_COLUMNS)
    graph = CausalGraph.read(root / "g" / "graph.json")
    fitted = fit_models(table, graph, 0.4, gp="exact", max_train=1000, seed=0)
    exact = fit_models(table, graph, 0.4, gp="exact", max_train=1000, seed=0, inducing=0)
    goals = fit_goal_model(read_goals(log), table, None)
    x = np.asarray(table.column("x").to_numpy())
    y = np.asarray(table.column("y").to_numpy())
    pasts = np.stack([np.column_stack([x[i : i + 8], y[i : i + 8]]) for i in range(0, 2000, 97)])
    return fitted, exact, goals, pasts


def _best(fn: object, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from hsitool.forecast.baselines import constant_velocity, observed_velocity
    from hsitool.forecast.goals import posterior
    from hsitool.forecast.model import Rollout
    from hsitool.threads import small_matrix_threads

    k, steps, step = args.samples, args.steps, 0.4
    with tempfile.TemporaryDirectory() as tmp, small_matrix_threads():
        fitted, exact, goals, pasts = _prepare(Path(tmp))

        def ours(grids: np.ndarray, fitted: object = fitted) -> np.ndarray:
            n = len(grids)
            rng = np.random.default_rng(0)
            vel = observed_velocity(grids, step)
            p0 = grids[:, -1]
            prob = posterior(goals, p0, np.arctan2(vel[:, 1], vel[:, 0]), np.hypot(*vel.T))  # type: ignore[arg-type]
            cdf = np.repeat(np.cumsum(prob, axis=1), k, axis=0)
            goal = np.minimum((rng.random(n * k)[:, None] > cdf).sum(axis=1), cdf.shape[1] - 1)
            noise = rng.standard_normal((n * k, steps, 4))
            unif = rng.random((n * k, steps, 2))
            roll = Rollout(fitted, goals, step, "speed", noise, unif)  # type: ignore[arg-type]
            hist = np.repeat(grids[:, ::-1], k, axis=0)
            return roll.causal(hist, goal, steps)[0]

        def cv(grids: np.ndarray) -> np.ndarray:
            return constant_velocity(grids[:, -1], observed_velocity(grids, step), steps, step)

        one, twenty = pasts[:1], pasts[:20]
        ours(one)  # warm-up
        diff = ours(twenty) - ours(twenty, exact)
        dev = float(np.mean(np.hypot(diff[..., 0], diff[..., 1])))
        rows = []
        for name, grids in (("1 person", one), ("20 people", twenty)):
            t_ours = _best(lambda g=grids: ours(g), args.repeat)
            t_exact = _best(lambda g=grids: ours(g, exact), args.repeat)
            t_cv = _best(lambda g=grids: cv(g), args.repeat)
            rows.append((name, t_ours, t_exact, t_cv))
    load = os.getloadavg()
    print(
        f"forecast: K = {k} samples x {steps} steps of {step} s, one core "
        f"(load {load[0]:.1f} {load[1]:.1f} {load[2]:.1f})"
    )
    print(
        f"{'':10s} {'exact GP':>11s} {'SoR GP':>11s} {'exact/SoR':>10s} {'const. vel.':>12s} "
        f"{'SoR/CV':>8s}"
    )
    for name, t_ours, t_exact, t_cv in rows:
        print(
            f"{name:10s} {t_exact * 1e3:8.1f} ms {t_ours * 1e3:8.1f} ms {t_exact / t_ours:9.1f}x "
            f"{t_cv * 1e3:9.3f} ms {t_ours / t_cv:7.0f}x"
        )
    t1 = rows[0][1]
    print(
        f"causal GP (SoR, default): {1 / t1:.1f} forecasts/s one person at a time; 20 people at "
        f"once {rows[1][1] * 1e3:.0f} ms ({'under' if rows[1][1] < 0.1 else 'over'} 100 ms); "
        f"mean distance SoR vs exact sample paths {dev:.3f} m (same draws)"
    )


if __name__ == "__main__":
    main()
