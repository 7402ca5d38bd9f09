"""Transfer: train on one log, test on others, and say what the causal model buys there.

``hsitool transfer TRAIN TEST... -o OUT`` is :func:`hsitool.causal.predict.predict` with
``train=`` (every series of TRAIN trains, its validation blocks gate and calibrate, every series
of a TEST log is tested) for each TEST, plus (``in_domain``) TRAIN's own split as the reference,
all with one graph. TRAIN and TEST are features folders or ``pipeline`` output folders (their
``features/``; the graph defaults to TRAIN's ``graph/graph.json``). It writes one prediction
folder per run (``in_domain/``, ``to_<name>/``: metrics.json, metrics.md, traces, plots),
``transfer.json`` and ``report.md``: per variable causal, non-causal, their paired difference
with its 95 % interval over test people, persistence and constant velocity, and a verdict.

Why: a causal model uses a variable's causes only, so under a shift of the other variables'
distribution (another scene, the robot gone) it should degrade less than a model of every
variable. The verdict states which one wins where, including "same model" (the graph gives a
variable every input) and fallbacks to persistence (a GP that did not beat it on TRAIN's
validation rows), so a win of one family is not read as a causal model generalising.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hsitool.causal.graph import CausalGraph
from hsitool.causal.params import PredictParams
from hsitool.causal.result import PredictionResult
from hsitool.causal.uncertainty import Interval
from hsitool.errors import CausalError
from hsitool.params import freeze, opt, to_plain

__all__ = ["TransferParams", "TransferRun", "run_transfer", "transfer_markdown", "verdict"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TransferParams:
    """What :func:`run_transfer` adds to :class:`~hsitool.causal.params.PredictParams`."""

    in_domain: bool = field(
        default=True,
        metadata=opt(
            "Also score TRAIN on its own split (time blocks) with the same graph: the "
            "in-domain reference row.",
            flag="--in-domain/--no-in-domain",
        ),
    )

    def __post_init__(self) -> None:
        freeze(self)


@dataclass
class TransferRun:
    """One scored run: ``name`` (``in_domain`` or ``to_<test>``), the test log and the result."""

    name: str
    test: Path
    transfer: bool
    result: PredictionResult


def features_of(path: str | Path) -> Path:
    """The features folder of a features folder or of a ``pipeline`` output folder."""
    p = Path(path)
    if (p / "features" / "manifest.json").is_file():
        return p / "features"
    if not (p / "manifest.json").is_file():
        raise CausalError(f"{p}: not a features folder or a pipeline output (no manifest.json)")
    return p


#: folder names that say nothing about the log: its parent names it instead
_GENERIC = frozenset({"features", "feature", "feat", "feats", "f"})


def _label(path: Path) -> str:
    p = features_of(path).resolve()
    return (p.parent.name if p.name.lower() in _GENERIC else p.name) or "log"


def verdict(var: Any) -> str:
    """One line on a variable's paired difference causal - non-causal (a VariableResult)."""
    fam = var.models
    back = [k.replace("_", "-") for k in ("causal", "non_causal") if fam[k]["fallback"]]
    tail = f"; {' and '.join(back)} fell back to persistence" if back else ""
    if var.same_model:
        return "same model (every input is a parent)" + tail
    d: Interval = var.difference
    if not (math.isfinite(d.low) and math.isfinite(d.high)):
        return "no interval" + tail
    if d.high < 0:
        return "**causal better**" + tail
    if d.low > 0:
        return "**non-causal better**" + tail
    return "no difference (the interval holds 0)" + tail


def _ci(i: Interval) -> str:
    if not math.isfinite(i.value):
        return "n/a"
    if not (math.isfinite(i.low) and math.isfinite(i.high)):
        return f"{i.value:.4f}"
    return f"{i.value:.4f} [{i.low:.4f}, {i.high:.4f}]"


def _table(result: PredictionResult) -> list[str]:
    lines = [
        "| variable | causal | non-causal | causal - non-causal [95 %] | persistence | "
        "constant velocity | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for v, r in result.variables.items():
        cells = [_ci(r.intervals[m]) for m in ("causal", "non_causal")]
        base = [_ci(r.intervals[m]) for m in ("persistence", "constant_velocity")]
        lines.append(
            f"| {v} | {' | '.join(cells)} | {_ci(r.difference)} | {' | '.join(base)} | "
            f"{verdict(r)} |"
        )
    mi = result.mean_intervals
    lines.append(
        f"| mean | {_ci(mi['causal'])} | {_ci(mi['non_causal'])} | "
        f"{_ci(result.mean_difference)} | {_ci(mi['persistence'])} | "
        f"{_ci(mi['constant_velocity'])} | |"
    )
    return lines


def transfer_markdown(train: Path, graph: CausalGraph, runs: Sequence[TransferRun]) -> str:
    """report.md of a transfer: the graph, then one table per run."""
    links = ", ".join(
        f"{x.source}(t-{x.lag}) -> {x.target} ({x.strength:.3f})" for x in graph.links
    )
    n_max = len(graph.variables) * (len(graph.variables) - 1) * (graph.tau_max - graph.tau_min + 1)
    sel = graph.params.get("selection", {})
    lines = [
        f"# hsitool transfer report: trained on {_label(train)}",
        "",
        f"Graph: {len(graph.links)} of {n_max} possible cross links "
        f"(`{graph.test}`, alpha {graph.alpha}, strength floor {sel.get('min_strength', 0)}, "
        f"{sel.get('resamples', 0)} resamples): {links or 'none'}. Where the graph gives a "
        "variable every input the causal model is the non-causal one (*same model*); the "
        "comparison tests something only where the graph leaves inputs out.",
        "",
        "NMAE, 1 step ahead; [a, b]: 95 % bootstrap interval over the test people; the "
        "difference is paired (same origins, same resamples). *causal better*: the whole "
        "interval of causal - non-causal lies below 0. Transfer: every series of "
        f"{_label(train)} trains (its validation blocks gate and calibrate), every series of "
        "the test log is tested; in domain: the log's own split.",
    ]
    for run in runs:
        r = run.result
        s = r.split
        what = (
            f"trained on {_label(train)}, tested on {_label(run.test)}"
            if run.transfer
            else f"in domain: {_label(train)} on its own split"
        )
        lines += [
            "",
            f"## {what}",
            "",
            *_table(r),
            "",
            f"{s.get('n_test')} test origins of {s.get('n_bootstrap_people')} people; "
            f"{s.get('n_train')} training rows ({s.get('n_train_used')} used); one step = "
            f"{s.get('step_seconds', math.nan):.3g} s; {s.get('goals', {}).get('text', '')} "
            f"([metrics]({run.name}/metrics.md))",
        ]
    return "\n".join(lines) + "\n"


def _summary(runs: Sequence[TransferRun]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for run in runs:
        r = run.result
        out[run.name] = {
            "test": str(run.test),
            "transfer": run.transfer,
            "variables": {
                v: {
                    **{m: r.variables[v].intervals[m].to_dict() for m in r.variables[v].intervals},
                    "difference_causal_minus_non_causal": r.variables[v].difference.to_dict(),
                    "same_model": r.variables[v].same_model,
                    "verdict": verdict(r.variables[v]).replace("*", ""),
                }
                for v in r.variables
            },
            "mean": {m: i.to_dict() for m, i in r.mean_intervals.items()},
            "mean_difference_causal_minus_non_causal": r.mean_difference.to_dict(),
        }
    return out


def run_transfer(
    train: str | Path,
    tests: Sequence[str | Path],
    out_dir: str | Path,
    params: PredictParams | None = None,
    transfer: TransferParams | None = None,
    *,
    graph: str | Path | None = None,
    force: bool = False,
) -> list[TransferRun]:
    """Score ``graph`` (default: TRAIN's ``graph/graph.json``) trained on ``train`` on every
    log of ``tests`` (and on TRAIN's own split); write ``out_dir`` whole (see the module)."""
    from hsitool.atomic import atomic_dir
    from hsitool.causal.predict import predict
    from hsitool.causal.report import write_prediction
    from hsitool.manifest import write_manifest
    from hsitool.outputs import folder_output, guard

    prm, tp = params or PredictParams(), transfer or TransferParams()
    if not tests:
        raise CausalError("transfer: give at least one TEST log")
    train_f = features_of(train)
    graph_path = Path(graph) if graph is not None else Path(train) / "graph" / "graph.json"
    if not graph_path.is_file():
        raise CausalError(f"{graph_path}: no graph.json (give --graph)")
    test_fs = [features_of(t) for t in tests]
    guard([folder_output(out_dir, "transfer")], [train_f, graph_path, *test_fs], force=force)
    g = CausalGraph.read(graph_path)
    runs: list[TransferRun] = []
    if tp.in_domain:
        log.info("in domain: %s on its own split", train_f)
        runs.append(TransferRun("in_domain", train_f, False, predict(train_f, g, prm)))
    names: set[str] = set()
    for test in test_fs:
        name = base = f"to_{_label(test)}"
        k = 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.add(name)
        log.info("transfer: %s -> %s", train_f, test)
        runs.append(TransferRun(name, test, True, predict(test, g, prm, train=train_f)))
    with atomic_dir(out_dir) as tmp:
        for run in runs:
            inputs = [run.test, graph_path, *([train_f] if run.transfer else [])]
            write_prediction(run.result, tmp / run.name, inputs=inputs)
        (tmp / "transfer.json").write_text(json.dumps(_summary(runs), indent=2) + "\n")
        (tmp / "report.md").write_text(transfer_markdown(train_f, g, runs))
        write_manifest(
            tmp,
            stage="transfer",
            params={**to_plain(prm), **to_plain(tp), "graph": str(graph_path)},
            inputs=[train_f, graph_path, *test_fs],
            extra={"runs": [r.name for r in runs]},
        )
    return runs
