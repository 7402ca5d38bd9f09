"""Seed stability of discovery on the real recordings (issue 22): the tables of docs/causal.md.

For every real set in ../shared/data/real (ETH seq_eth, seq_hotel, UCY zara01, THÖR-MAGNI
scenario 5, the Qualisys export) this script builds the features once (ingest as
tests/causal/test_predict_real_data.py, goals auto), runs single discoveries (``--resamples 0
--min-strength 0``, gpdc-fast on all samples) for test seeds 0..N-1 and records every candidate
link's MCI strength and p-value. A default discovery of seed S is exactly the runs of test seeds
3S, 3S+1, 3S+2 (``hsitool.causal.stability.rerun_seeds``) with the floor and the 2-of-3 rule
applied, so ``--summary`` prints the defaults' graphs for seeds 0-9 without rerunning them, next
to one run with and without the floor.

    nice -n 15 .venv/bin/python bench/real_seed_stability.py --work /tmp/seeds --seeds 30
    .venv/bin/python bench/real_seed_stability.py --work /tmp/seeds --summary

Results go to WORK/runs.jsonl (a re-run skips the runs already there). Needs ../shared/data/real.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "causal"))
REAL = HERE.parents[1] / "shared" / "data" / "real"
QUALISYS = REAL / "qualisys" / "Measurement1.tsv"
ALPHA = 0.05


def _features(name: str, work: Path) -> Path:
    from test_predict_real_data import DATASETS

    from hsitool.features import FeatureParams, compute_features
    from hsitool.ingest import convert

    out = work / name
    if (out / "features" / "manifest.json").exists():
        return out / "features"
    out.mkdir(parents=True, exist_ok=True)
    if name == "qualisys":
        convert(QUALISYS, out / "log.mcap", fmt="thor")
        compute_features(out / "log.mcap", out / "features", FeatureParams(goal_source="auto"))
    else:
        src, ingest, feats = DATASETS[name]
        convert(src, out / "log.mcap", fmt="csv", **ingest)
        params = FeatureParams(goal_source="auto", **feats)
        compute_features(out / "log.mcap", out / "features", params)
    return out / "features"


def _run(features: Path, seed: int) -> dict[str, Any]:
    """One single discovery; every candidate's strength and p-value (tigramite's matrices)."""
    from hsitool.causal import discover
    from hsitool.causal.params import DiscoverParams

    module = importlib.import_module("hsitool.causal.discover")
    seen: dict[str, Any] = {}
    original = module.run_pcmci

    def recording(*args: Any, **kwargs: Any) -> Any:
        found, val, pval = original(*args, **kwargs)
        seen["val"], seen["pval"] = np.asarray(val).tolist(), np.asarray(pval).tolist()
        return found, val, pval

    module.run_pcmci = recording
    try:
        t0 = time.process_time()
        graph = discover(features, DiscoverParams(resamples=0, min_strength=0.0, seed=seed))
    finally:
        module.run_pcmci = original
    return {
        "variables": graph.variables,
        "n": graph.params["data"].get("n_samples"),
        "cpu": time.process_time() - t0,
        **seen,
    }


def _graph(runs: list[dict[str, Any]], floor: float, min_frequency: float = 0.6) -> tuple:  # type: ignore[type-arg]
    names = runs[0]["variables"]
    kept = []
    for i, src in enumerate(names):
        for j, dst in enumerate(names):
            if i == j:
                continue
            votes = [r["pval"][i][j][1] < ALPHA and abs(r["val"][i][j][1]) >= floor for r in runs]
            if np.mean(votes) >= min_frequency - 1e-12:
                kept.append(f"{src}->{dst}")
    return tuple(kept)


def summary(work: Path) -> None:
    by: dict[str, dict[int, dict[str, Any]]] = {}
    for line in (work / "runs.jsonl").read_text().splitlines():
        rec = json.loads(line)
        by.setdefault(rec["set"], {})[rec["seed"]] = rec
    print(
        "| set | samples | one run, no floor | default (3 reruns, floor 0.05) "
        "| one run, floor 0.05 |"
    )
    print("|---|---|---|---|---|")
    for name, runs in by.items():
        cells = []
        for reruns, floor in ((1, 0.0), (3, 0.05), (1, 0.05)):
            seeds = [s for s in range(10) if all(reruns * s + b in runs for b in range(reruns))]
            graphs = [_graph([runs[reruns * s + b] for b in range(reruns)], floor) for s in seeds]
            sizes = " ".join(str(len(g)) for g in graphs)
            cells.append(f"{sizes}: {len(Counter(graphs))} graphs")
        print(f"| {name} | {runs[min(runs)]['n']} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--seeds", type=int, default=30, help="test seeds 0..N-1 (30: seeds 0-9)")
    parser.add_argument("--sets", default="seq_eth,seq_hotel,zara01,thor_magni_sc5,qualisys")
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    if args.summary:
        summary(args.work)
        return
    results = args.work / "runs.jsonl"
    done = set()
    if results.exists():
        done = {(r["set"], r["seed"]) for r in map(json.loads, results.read_text().splitlines())}
    for name in args.sets.split(","):
        if not REAL.is_dir():
            print("no ../shared/data/real: nothing to measure")
            return
        features = _features(name, args.work)
        for seed in range(args.seeds):
            if (name, seed) in done:
                continue
            rec = {"set": name, "seed": seed, **_run(features, seed)}
            with open(results, "a") as fh:
                fh.write(json.dumps(rec) + "\n")
            print(f"{name} seed {seed}: {rec['cpu']:.1f} s CPU", flush=True)


if __name__ == "__main__":
    main()
