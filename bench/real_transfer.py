"""Transfer and tau_max measurements on the real recordings (issue 22): what causality buys.

For every real set in ../shared/data/real (ETH seq_eth, seq_hotel, UCY zara01, THÖR-MAGNI
scenario 5, the Qualisys export) and the simulator's robot scenario this script builds the
features once (ingest as tests/causal/test_predict_real_data.py, goals auto), discovers one
graph per set on predict's training blocks (``train_fraction`` 0.7, as ``pipeline``;
``--resamples 0``, gpdc-fast, strength floor 0: the floors are applied afterwards, which is
what ``--min-strength`` does with one run; floor -1: discover's default selection) and then
predicts

- in domain: each set's own split (causal vs non-causal, persistence, constant velocity);
- transfer: ``predict TARGET --train SOURCE`` with the source's graph, for the pairs below;

for every strength floor and tau_max asked. THÖR-MAGNI's scenario A -> B is a split of its one
scenario by the room's area: tracklets whose mean x lies west of the median (A) vs east (B).
The robot pair is ``hsitool simulate moving-obstacles`` with the robot patrolling from t = 0
(present, seed 0) vs never entering (absent, seed 1), 3 walkers, 400 s.

Results go to WORK/results.jsonl (one JSON object per run; a re-run skips the runs already
there). Run under ``nice -n 15`` on a shared machine:

    nice -n 15 .venv/bin/python bench/real_transfer.py --work /tmp/transfer --floors 0.1 0.05
    .venv/bin/python bench/real_transfer.py --work /tmp/transfer --summary

Needs ../shared/data/real (skips the sets that are absent).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")

_ETH = {"sep": "whitespace", "time": "0", "id": "1", "x": "2", "y": "4", "vx": "5", "vy": "7"}
_MAGNI = {
    "time": "Time",
    "id": "tracklet_id",
    "x": "x",
    "y": "y",
    "z": "z",
    "kind_col": "data_label",
    "dataset": "thor-magni",
    "sort": True,
}
MAGNI_CSV = REAL / "thor_magni" / "challenge_Scenario_5_tracklets_2.5Hz.csv"
SIM = {"n_agents": 3, "duration": 400.0, "rate": 10.0}

#: name -> (source, ingest options, feature options); "sim:*" and "magni:*" are built here
SETS: dict[str, tuple[str | Path, dict[str, Any], dict[str, Any]]] = {
    "seq_eth": (
        REAL / "eth_ucy" / "seq_eth" / "obsmat.txt",
        {**_ETH, "time_scale": 0.4 / 6, "dataset": "eth", "run": "seq_eth"},
        {},
    ),
    "seq_hotel": (
        REAL / "eth_ucy" / "seq_hotel" / "obsmat.txt",
        {**_ETH, "time_scale": 0.4 / 6, "dataset": "eth", "run": "seq_hotel"},
        {},
    ),
    "zara01": (
        REAL / "eth_ucy" / "zara01" / "obsmat.txt",
        {**_ETH, "time_scale": 0.4 / 6, "dataset": "ucy", "run": "zara01", "sort": True},
        {},
    ),
    "thor_magni_sc5": (MAGNI_CSV, {**_MAGNI, "run": "sc5"}, {"median_window": 3}),
    "magni_west": ("magni:west", {**_MAGNI, "run": "sc5-west"}, {"median_window": 3}),
    "magni_east": ("magni:east", {**_MAGNI, "run": "sc5-east"}, {"median_window": 3}),
    "magni_alone": ("magni:alone", {**_MAGNI, "run": "sc5-alone"}, {"median_window": 3}),
    "magni_hri": ("magni:hri", {**_MAGNI, "run": "sc5-hri"}, {"median_window": 3}),
    "qualisys": (REAL / "qualisys" / "Measurement1.tsv", {}, {}),
    # the simulator's own goals (mined ones would include the robot's patrol ends)
    "sim_robot": (
        "sim:0:0",
        {},
        {"scenario": "moving-obstacles", "rate": 5.0, "goal_source": "log"},
    ),
    "sim_no_robot": (
        "sim:1:never",
        {},
        {"scenario": "moving-obstacles", "rate": 5.0, "goal_source": "log"},
    ),
}
IN_DOMAIN = ["seq_eth", "seq_hotel", "zara01", "thor_magni_sc5", "qualisys", "sim_robot"]
PAIRS = [
    ("seq_eth", "seq_hotel"),
    ("seq_hotel", "seq_eth"),
    ("seq_eth", "zara01"),
    ("zara01", "seq_hotel"),
    ("magni_west", "magni_east"),
    ("magni_alone", "magni_hri"),
    ("sim_robot", "sim_no_robot"),
]
#: floor -1: discover's default selection, or these fields (``--resamples``, ``--min-strength``)
SELECTION: dict[str, Any] = {}
SELECTION_TAG = "default"
#: graphs needed: the in-domain sets and the transfer sources
GRAPH_SETS = list(dict.fromkeys([*IN_DOMAIN, *(s for s, _ in PAIRS)]))


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _load() -> float:
    return os.getloadavg()[0]


def _magni_part(out: Path, side: str) -> Path:
    """THÖR-MAGNI rows of the tracklets whose mean x lies west / east of the median, or of
    the visitors alone (``alone``: role Visitors-Alone) / meeting the robot (``hri``)."""
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv

    t = pcsv.read_csv(MAGNI_CSV)
    if side in ("alone", "hri"):
        role = "Visitors-Alone" if side == "alone" else "Visitors-Alone HRI"
        dst = out / f"magni_{side}.csv"
        pcsv.write_csv(t.filter(pc.equal(t["data_label"], role)), dst)
        return dst
    ids = t["tracklet_id"].to_numpy()
    x = t["x"].to_numpy()
    _, inv = np.unique(ids, return_inverse=True)
    mean_x = np.bincount(inv, weights=x) / np.bincount(inv)
    cut = float(np.median(mean_x))
    west = mean_x[inv] < cut
    keep = west if side == "west" else ~west
    part = t.filter(pc.equal(pc.cast(np.asarray(keep), "bool"), True))
    dst = out / f"magni_{side}.csv"
    pcsv.write_csv(part, dst)
    return dst


def features(work: Path, name: str) -> Path:
    """The features folder of a set (built once)."""
    from hsitool.features import FeatureParams, compute_features
    from hsitool.ingest import convert

    src, ingest, feat = SETS[name]
    folder = work / name
    fdir = folder / "f"
    if (fdir / "manifest.json").is_file():
        return fdir
    folder.mkdir(parents=True, exist_ok=True)
    log_path = folder / "log.mcap"
    if str(src).startswith("sim:"):
        from hsitool.sim import WalkParams, simulate, write_mcap

        _, seed, enter = str(src).split(":")
        wp = WalkParams(robot_enter=SIM["duration"] if enter == "never" else float(enter))
        res = simulate(
            "moving-obstacles",
            seed=int(seed),
            n_agents=int(SIM["n_agents"]),
            duration=SIM["duration"],
            rate=SIM["rate"],
            params=wp,
        )
        write_mcap(res, log_path)
    else:
        if str(src).startswith("magni:"):
            src = _magni_part(folder, str(src).split(":")[1])
        fmt = "thor" if str(src).endswith(".tsv") else "csv"
        convert(Path(src), log_path, fmt=fmt, **ingest)
    compute_features(log_path, fdir, FeatureParams(**{"goal_source": "auto", **feat}))
    return fdir


def graph_for(
    work: Path, name: str, tau_max: int, seed: int = 0, *, default: bool = False
) -> tuple[Any, dict[str, Any]]:
    """The set's graph on predict's training blocks, strength floor 0 (or, ``default``, with
    discover's default selection: resamples, floor, frequency); read back when built."""
    from hsitool.causal import CausalGraph, run_discover
    from hsitool.causal.params import DiscoverParams

    gdir = (
        work / name / (f"g_{SELECTION_TAG}_tau{tau_max}" if default else f"g_tau{tau_max}_s{seed}")
    )
    info_path = gdir / "cost.json"
    if info_path.is_file():
        return CausalGraph.read(gdir / "graph.json"), json.loads(info_path.read_text())
    fdir = features(work, name)
    if default:
        prm = DiscoverParams(tau_max=tau_max, train_fraction=0.7, seed=seed, **SELECTION)
    else:
        prm = DiscoverParams(
            tau_max=tau_max, resamples=0, min_strength=0.0, train_fraction=0.7, seed=seed
        )
    cpu, wall, load = _cpu(), time.perf_counter(), _load()
    g = run_discover(fdir, gdir, prm)
    info = {
        "cpu_s": _cpu() - cpu,
        "wall_s": time.perf_counter() - wall,
        "load": [load, _load()],
        "n_samples": g.params["data"].get("n_samples"),
    }
    info_path.write_text(json.dumps(info))
    return g, info


def floored(g: Any, floor: float) -> Any:
    """The graph that ``--min-strength floor`` keeps with one run (links and auto-links)."""
    links = [x for x in g.links if abs(x.strength) >= floor]
    auto = {k: a for k, a in g.autodependency.items() if abs(a.strength) >= floor}
    return replace(g, links=links, autodependency=auto)


def _link_text(g: Any) -> list[str]:
    return [f"{x.source}->{x.target}@{x.lag} {x.strength:.3f}" for x in g.links]


def _interval(i: Any) -> list[float]:
    return [i.value, i.low, i.high]


def _summary_of(res: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"variables": {}, "split": {}}
    for v, r in res.variables.items():
        out["variables"][v] = {
            "parents": [list(p) for p in r.parents],
            "same_model": r.same_model,
            **{m: _interval(r.intervals[m]) for m in r.intervals},
            "difference": _interval(r.difference),
            "fallback": {k: r.models[k]["fallback"] for k in ("causal", "non_causal")},
        }
    out["mean"] = {m: _interval(i) for m, i in res.mean_intervals.items()}
    out["mean_difference"] = _interval(res.mean_difference)
    for k in ("n_test", "n_train", "n_people", "n_bootstrap_people", "step_seconds", "lags"):
        out["split"][k] = res.split.get(k)
    return out


def predict_run(
    work: Path, graph: Any, test: str, train: str | None, tag: str, keep_traces: bool
) -> dict[str, Any]:
    from hsitool.causal import predict
    from hsitool.causal.params import PredictParams

    test_f = features(work, test)
    train_f = None if train is None else features(work, train)
    cpu, wall, load = _cpu(), time.perf_counter(), _load()
    res = predict(test_f, graph, PredictParams(), train=train_f)
    out = _summary_of(res)
    out["cost"] = {
        "cpu_s": _cpu() - cpu,
        "wall_s": time.perf_counter() - wall,
        "load": [load, _load()],
    }
    if keep_traces:
        import pyarrow.parquet as pq

        tr = res.traces.filter(np.asarray(res.traces["horizon"].to_numpy() == 1))
        pq.write_table(tr, work / test / f"traces_{tag}.parquet")
    return out


def _done(results: Path) -> set[str]:
    if not results.is_file():
        return set()
    return {json.loads(line)["key"] for line in results.read_text().splitlines() if line}


def _append(results: Path, row: dict[str, Any]) -> None:
    with results.open("a") as fh:
        fh.write(json.dumps(row) + "\n")


def run(work: Path, floors: list[float], taus: list[int], only: list[str] | None) -> None:
    results = work / "results.jsonl"
    done = _done(results)
    for tau in taus:
        for name in GRAPH_SETS:
            if only and name not in only:
                continue
            src = SETS[name][0]
            if isinstance(src, Path) and not src.is_file():
                print(f"skip {name}: {src} absent", file=sys.stderr)
                continue
            g, cost = graph_for(work, name, tau)
            key = f"graph|{name}|tau{tau}"
            if key not in done:
                _append(
                    results,
                    {
                        "key": key,
                        "set": name,
                        "tau_max": tau,
                        "links": [
                            {
                                "source": x.source,
                                "target": x.target,
                                "lag": x.lag,
                                "strength": x.strength,
                                "p": x.p_value,
                            }
                            for x in g.links
                        ],
                        "auto": {k: [a.lag, a.strength] for k, a in g.autodependency.items()},
                        "left_out": g.params["selection"]["left_out"],
                        "cost": cost,
                    },
                )
        for floor in floors:
            jobs: list[tuple[str, str | None]] = [(s, None) for s in IN_DOMAIN]
            jobs += [(t, s) for s, t in PAIRS]
            for test, train in jobs:
                source = test if train is None else train
                if only and source not in only and test not in only:
                    continue
                fl = f"floor{floor}" if floor >= 0 else SELECTION_TAG
                key = f"predict|{source}->{test}|{fl}|tau{tau}"
                if key in done:
                    continue
                src = SETS[source][0]
                if isinstance(src, Path) and not src.is_file():
                    continue
                if floor < 0:  # discover's defaults (stability selection, its floor)
                    gf, gcost = graph_for(work, source, tau, default=True)
                    gkey = f"graph|{source}|tau{tau}|{SELECTION_TAG}"
                    if gkey not in done:
                        done.add(gkey)
                        _append(
                            results,
                            {
                                "key": gkey,
                                "set": source,
                                "tau_max": tau,
                                "links": [
                                    [x.source, x.target, x.lag, x.strength, x.confidence]
                                    for x in gf.links
                                ],
                                "selection": {
                                    k: v
                                    for k, v in gf.params["selection"].items()
                                    if k != "left_out"
                                },
                                "left_out": gf.params["selection"]["left_out"],
                                "cost": gcost,
                            },
                        )
                else:
                    g, _ = graph_for(work, source, tau)
                    gf = floored(g, floor)
                tag = f"{source}_{fl}_tau{tau}"
                print(f"{time.strftime('%H:%M:%S')} {key} (load {_load():.1f})", flush=True)
                out = predict_run(work, gf, test, train, tag, keep_traces=True)
                out.update(
                    key=key,
                    source=source,
                    test=test,
                    transfer=train is not None,
                    floor=floor,
                    selection=fl,
                    tau_max=tau,
                    links=_link_text(gf),
                )
                _append(results, out)
                print(
                    f"  mean causal {out['mean']['causal'][0]:.4f} non-causal "
                    f"{out['mean']['non_causal'][0]:.4f} diff {out['mean_difference']} "
                    f"cpu {out['cost']['cpu_s']:.0f} s",
                    flush=True,
                )


def paired_tau(
    work: Path, source: str, test: str, floor: float, resamples: int = 1000
) -> dict[str, Any]:
    """Paired NMAE difference tau_max 2 - tau_max 1 of the causal (and non-causal) GP on the
    origins both tested, with a bootstrap over people of the test set."""
    import pyarrow.parquet as pq

    from hsitool.causal.panel import load_panel
    from hsitool.causal.split import people_of

    t1 = pq.read_table(work / test / f"traces_{source}_floor{floor}_tau1.parquet").to_pandas()
    t2 = pq.read_table(work / test / f"traces_{source}_floor{floor}_tau2.parquet").to_pandas()
    keys = ["agent_id", "t", "variable"]
    m = t1.merge(t2, on=keys, suffixes=("_1", "_2"))
    names = sorted(m["variable"].unique())
    panel = load_panel(features(work, test), names, agents=None, only_kept=True, min_length=2)
    person = dict(zip(panel.agent_ids, people_of(panel), strict=True))
    m["person"] = m["agent_id"].map(person)
    rng = np.random.default_rng(0)
    people = m["person"].dropna().unique()
    out: dict[str, Any] = {"n_common": len(m) // max(1, len(names)), "variables": {}}
    draws = [rng.choice(len(people), len(people)) for _ in range(resamples)]
    means: dict[str, list[tuple[float, float, float, np.ndarray]]] = {
        "causal": [],
        "non_causal": [],
    }
    for v in names:
        d = m[m["variable"] == v]
        y = d["actual_1"].to_numpy()
        per = {}
        for fam in ("causal", "non_causal"):
            e1, e2 = d[f"{fam}_1"].to_numpy() - y, d[f"{fam}_2"].to_numpy() - y
            if v == "theta_g":
                e1 = (e1 + math.pi) % (2 * math.pi) - math.pi
                e2 = (e2 + math.pi) % (2 * math.pi) - math.pi
            per[fam] = (np.abs(e1), np.abs(e2))
        idx = {p: np.flatnonzero(d["person"].to_numpy() == p) for p in people}
        row = {}
        for fam, (a1, a2) in per.items():
            s1 = np.array([a1[idx[p]].sum() for p in people])
            s2 = np.array([a2[idx[p]].sum() for p in people])
            sy = np.array([y[idx[p]].sum() for p in people])
            point = (s2.sum() - s1.sum()) / sy.sum()
            reps = [(s2[k].sum() - s1[k].sum()) / sy[k].sum() for k in draws]
            means[fam].append((point, s1.sum() / sy.sum(), s2.sum() / sy.sum(), np.array(reps)))
            row[fam] = {
                "tau1": s1.sum() / sy.sum(),
                "tau2": s2.sum() / sy.sum(),
                "diff": [point, *np.percentile(reps, [2.5, 97.5]).tolist()],
            }
        out["variables"][v] = row
    out["mean"] = {}
    for fam, items in means.items():
        reps = np.mean([r for *_, r in items], axis=0)
        out["mean"][fam] = {
            "tau1": float(np.mean([a for _, a, _, _ in items])),
            "tau2": float(np.mean([b for _, _, b, _ in items])),
            "diff": [
                float(np.mean([p for p, *_ in items])),
                *np.percentile(reps, [2.5, 97.5]).tolist(),
            ],
        }
    return out


def tau_table(work: Path) -> str:
    """One row per run with tau_max 1 and 2: lag-2 links, the paired tau 2 - tau 1 change."""
    rows = [json.loads(line) for line in (work / "results.jsonl").read_text().splitlines()]
    graphs = {r["key"]: r for r in rows if r["key"].startswith("graph")}
    preds = [r for r in rows if r["key"].startswith("predict") and r["tau_max"] == 2]
    out = [
        "",
        "| set | floor | lag-2 links kept | theta_g causal tau 2 - tau 1 | d_g | v | mean causal "
        "tau 1 / tau 2 | mean causal tau 2 - tau 1 | mean non-causal tau 2 - tau 1 |",
        "|---" * 9 + "|",
    ]
    for r in sorted(preds, key=lambda r: (r["transfer"], r["source"], r["test"], -r["floor"])):
        if r["floor"] < 0:
            continue
        g2 = graphs.get(f"graph|{r['source']}|tau2", {})
        lag2 = [
            x for x in g2.get("links", []) if x["lag"] == 2 and abs(x["strength"]) >= r["floor"]
        ]
        try:
            pt = paired_tau(work, r["source"], r["test"], r["floor"])
        except FileNotFoundError:
            continue
        name = f"{r['source']} -> {r['test']}" if r["transfer"] else r["source"]
        cells = []
        names = list(pt["variables"])
        usual = sorted(names) == ["d_g", "theta_g", "v"]
        for v in ("theta_g", "d_g", "v") if usual else names:
            d = pt["variables"][v]["causal"]["diff"]
            cell = _cell({"same_model": False, "difference": d, "fallback": {}})
            cells.append(cell if usual else f"{v}: {cell}")
        mc, mn = pt["mean"]["causal"], pt["mean"]["non_causal"]
        out.append(
            f"| {name} | {r['floor']} | {len(lag2)} of 6 | "
            + " | ".join(cells[:3])
            + f" | {mc['tau1']:.4f} / {mc['tau2']:.4f} | "
            + _cell({"same_model": False, "difference": mc["diff"], "fallback": {}})
            + " | "
            + _cell({"same_model": False, "difference": mn["diff"], "fallback": {}})
            + " |"
        )
    return "\n".join(out)


def _f(x: list[float] | None) -> str:
    if x is None or not all(math.isfinite(v) for v in x):
        return "n/a"
    return f"{x[0]:.4f} [{x[1]:.4f}, {x[2]:.4f}]"


def _note(d: dict[str, Any]) -> str:
    if d["same_model"]:
        return "same model"
    fb = [k.replace("_", "-") for k, v in d["fallback"].items() if v]
    lo, hi = d["difference"][1], d["difference"][2]
    win = "causal better" if hi < 0 else "non-causal better" if lo > 0 else "no difference"
    return win + (f" ({', '.join(fb)} = persistence)" if fb else "")


def _cell(d: dict[str, Any]) -> str:
    """A variable's paired difference: ``same`` for one model, bold when 0 is outside."""
    if d["same_model"]:
        return "same"
    v, lo, hi = d["difference"]
    text = f"{v:+.4f} [{lo:+.4f}, {hi:+.4f}]"
    if hi < 0 or lo > 0:
        text = f"**{text}**"
    fb = [k for k, x in d["fallback"].items() if x]
    mark = {"causal": "c", "non_causal": "n"}
    return text + (" P:" + "".join(mark[k] for k in fb) if fb else "")


def compact(work: Path) -> str:
    """One row per run: per-variable paired differences, the means and the baselines."""
    rows = [json.loads(line) for line in (work / "results.jsonl").read_text().splitlines()]
    preds = [r for r in rows if r["key"].startswith("predict")]
    out: list[str] = []
    for transfer in (True, False):
        first = next(r for r in preds if r["transfer"] == transfer)
        names = list(first["variables"])
        out += [
            "",
            f"| {'train -> test' if transfer else 'set'} | tau_max | floor | links | "
            + " | ".join(f"{v}: c - nc" for v in names)
            + " | mean causal | mean non-causal | mean c - nc | persistence | const. vel. |",
            "|---" * (9 + len(names)) + "|",
        ]
        order = sorted(
            (r for r in preds if r["transfer"] == transfer),
            key=lambda r: (r["source"], r["test"], r["tau_max"], -r["floor"]),
        )
        for r in order:
            name = f"{r['source']} -> {r['test']}" if transfer else r["source"]
            m = r["mean"]
            cells = [_cell(d) for d in r["variables"].values()]
            cells += [
                _f(m["causal"]),
                _f(m["non_causal"]),
                _cell({"same_model": False, "difference": r["mean_difference"], "fallback": {}}),
                _f(m["persistence"]),
                _f(m["constant_velocity"]),
            ]
            out.append(
                f"| {name} | {r['tau_max']} | {r.get('selection', r['floor'])} | "
                f"{len(r['links'])} of "
                f"{6 * r['tau_max']} | " + " | ".join(cells) + " |"
            )
    return "\n".join(out)


def summary(work: Path, taus: list[int]) -> str:
    """Markdown tables of results.jsonl: transfer, in domain, tau_max 2."""
    rows = [json.loads(line) for line in (work / "results.jsonl").read_text().splitlines()]
    graphs = {r["key"]: r for r in rows if r["key"].startswith("graph")}
    preds = [r for r in rows if r["key"].startswith("predict")]
    out: list[str] = []
    head = (
        "| {what} | tau_max | floor | links | variable | causal | non-causal | causal - non-causal "
        "[95 %] | persistence | constant velocity | verdict |"
    )
    for transfer in (True, False):
        what = "train -> test" if transfer else "set"
        out += ["", head.format(what=what), "|---" * 11 + "|"]
        for r in sorted(preds, key=lambda r: (r["tau_max"], r["floor"] < 0.09)):
            if r["transfer"] != transfer:
                continue
            name = f"{r['source']} -> {r['test']}" if transfer else r["source"]
            n = len(r["links"])
            for v, d in [*r["variables"].items(), ("mean", None)]:
                if d is None:
                    m = r["mean"]
                    cells = [m["causal"], m["non_causal"], r["mean_difference"]]
                    base, note = [m["persistence"], m["constant_velocity"]], ""
                else:
                    cells = [d["causal"], d["non_causal"], d["difference"]]
                    base, note = [d["persistence"], d["constant_velocity"]], _note(d)
                out.append(
                    f"| {name} | {r['tau_max']} | {r['floor']} | {n} of {6 * r['tau_max']} | {v} | "
                    + " | ".join(_f(c) for c in [*cells, *base])
                    + f" | {note} |"
                )
    if 2 in taus:
        out += [
            "",
            "| set | floor | lag-2 links (strength) | variable | causal tau 1 | causal tau 2 | "
            "tau 2 - tau 1 [95 %] | non-causal tau 2 - tau 1 [95 %] |",
            "|---" * 8 + "|",
        ]
        for r in preds:
            if r["tau_max"] != 2 or r["floor"] < 0:
                continue
            g2 = graphs.get(f"graph|{r['source']}|tau2", {})
            lag2 = [
                f"{x['source']}->{x['target']} {x['strength']:.3f}"
                for x in g2.get("links", [])
                if x["lag"] == 2 and abs(x["strength"]) >= r["floor"]
            ]
            try:
                pt = paired_tau(work, r["source"], r["test"], r["floor"])
            except FileNotFoundError:
                continue
            for v, d in pt["variables"].items():
                c, nc = d["causal"], d["non_causal"]
                name = f"{r['source']} -> {r['test']}" if r["transfer"] else r["source"]
                out.append(
                    f"| {name} | {r['floor']} | {', '.join(lag2) or 'none'} | {v} | "
                    f"{c['tau1']:.4f} | {c['tau2']:.4f} | {_f(c['diff'])} | {_f(nc['diff'])} |"
                )
        out += ["", "| set | discover CPU tau 1 / tau 2 [s] | predict CPU tau 1 / tau 2 [s] |"]
        out.append("|---|---|---|")
        for name in GRAPH_SETS:
            g1, g2 = graphs.get(f"graph|{name}|tau1"), graphs.get(f"graph|{name}|tau2")
            if not (g1 and g2):
                continue
            p = {
                r["tau_max"]: r["cost"]["cpu_s"]
                for r in preds
                if r["source"] == name and not r["transfer"]
            }
            out.append(
                f"| {name} | {g1['cost']['cpu_s']:.1f} / {g2['cost']['cpu_s']:.1f} | "
                f"{p.get(1, math.nan):.1f} / {p.get(2, math.nan):.1f} |"
            )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--work", type=Path, required=True, help="Work folder (features, graphs, results)."
    )
    ap.add_argument(
        "--floors",
        type=float,
        nargs="+",
        default=[0.1, 0.05],
        help="Strength floors (-1: discover's default selection).",
    )
    ap.add_argument("--tau", type=int, nargs="+", default=[1], help="tau_max values.")
    ap.add_argument("--only", nargs="*", default=None, help="Only these sets.")
    ap.add_argument("--features-only", action="store_true", help="Build the features and stop.")
    ap.add_argument("--resamples", type=int, default=None, help="Floor -1: resamples.")
    ap.add_argument("--min-strength", type=float, default=None, help="Floor -1: its floor.")
    ap.add_argument("--summary", action="store_true", help="Print the tables and stop.")
    ap.add_argument("--full", action="store_true", help="With --summary: every variable's row.")
    args = ap.parse_args()
    os.environ.setdefault("HSITOOL_BLAS_THREADS", "1")
    args.work.mkdir(parents=True, exist_ok=True)
    if args.summary:
        print(compact(args.work))
        print(tau_table(args.work))
        if args.full:
            print(summary(args.work, args.tau))
        return
    if args.features_only:
        for name in args.only or list(SETS):
            cpu = _cpu()
            print(name, features(args.work, name), f"{_cpu() - cpu:.1f} s CPU", flush=True)
        return
    global SELECTION_TAG
    if args.resamples is not None:
        SELECTION["resamples"] = args.resamples
    if args.min_strength is not None:
        SELECTION["min_strength"] = args.min_strength
    if SELECTION:
        SELECTION_TAG = "sel" + "_".join(f"{k}{v}" for k, v in sorted(SELECTION.items()))
    run(args.work, args.floors, args.tau, args.only)


if __name__ == "__main__":
    main()
