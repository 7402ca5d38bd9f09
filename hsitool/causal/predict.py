"""Prediction: causal vs non-causal GPR of each variable against persistence and constant
velocity, scored with NMAE (bootstrap intervals over people) over a horizon of 1..H steps.

For every variable two one-step models (:mod:`hsitool.causal.stepmodel`) predict ``x_j(t)``:
the *causal* one from its parents in the graph at their lags, the *non-causal* one from every
variable at lags ``1..L`` (``L = max(1, tau_max)``); each gated against persistence on a
validation part of the training rows. Series are cut where the goal changes
(:mod:`hsitool.causal.panel`).

Split (:mod:`hsitool.causal.split`, shared with discovery): the log's time span in blocks,
each block test, validation or fit for every agent in it, the test blocks spread over the whole
log; series are cut where the role changes. Fit rows train, validation rows gate and calibrate
the intervals, test rows are the origins. With ``train=`` (transfer) every series of the
training log trains (its validation blocks validate) and every series of the test log is
tested. The intervals resample people (ids chained in time and space). Sizes: the GP is
conditioned on at most ``max_train`` training rows (evenly spaced, seeded phase; its
hyper-parameters on 500 of them, see :mod:`hsitool.causal.regress`), validation uses at most
``MAX_VALIDATION`` rows, and when a log has more than ``max_test`` test origins every k-th series
is tested (whole series, so the bootstrap over people stays valid). Test origins are processed
in blocks of ``BLOCK`` rows (:mod:`hsitool.causal.evaluation`): memory is bounded by the panel
and one block, never test x train.

From each test origin all models roll forward ``horizon`` steps, feeding back their own
predictions; NMAE is reported for every step 1..H on the same origins.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.causal.evaluation import Evaluation, ranges
from hsitool.causal.graph import CausalGraph
from hsitool.causal.panel import Panel, load_panel
from hsitool.causal.params import PredictParams
from hsitool.causal.result import PredictionResult, VariableResult
from hsitool.causal.split import (
    FIT,
    TEST,
    VALIDATION,
    VALIDATION_SHARE,
    blocks_of,
    goals_of,
    people_of,
    split_panel,
    step_seconds,
)
from hsitool.causal.stepmodel import ANGLE_VARIABLES, StepModel, fit_step_model, windows
from hsitool.causal.uncertainty import METHODS, interval
from hsitool.errors import CausalError
from hsitool.params import to_plain
from hsitool.threads import pinned

__all__ = ["PredictionResult", "VariableResult", "predict", "run_predict", "run_predict_on"]

log = logging.getLogger(__name__)

MAX_VALIDATION = 5000


def _thin(idx: np.ndarray, cap: int | None, seed: int) -> np.ndarray:
    """At most ``cap`` evenly spaced entries of ``idx`` (seeded phase)."""
    if cap is None or len(idx) <= cap:
        return idx
    step = len(idx) / cap
    phase = np.random.default_rng(seed).uniform(0, step)
    picks = np.minimum(np.floor(phase + step * np.arange(cap)).astype(np.int64), len(idx) - 1)
    return np.asarray(idx[picks], dtype=np.int64)


@dataclass
class _Rows:
    fit: np.ndarray
    validation: np.ndarray
    n_train: int


def _targets(p: Panel, lags: int, keep: np.ndarray) -> np.ndarray:
    """The predicted rows (a full window of ``lags + 1`` earlier rows) of the kept series."""
    first = p.starts[:-1] + lags + 1
    end = np.where(keep, p.starts[1:], first)
    return ranges(first, end)


def _train_rows(p: Panel, lags: int, roles: np.ndarray) -> _Rows:
    """Fit rows from the FIT series, validation rows from the VALIDATION series."""
    fit = _targets(p, lags, roles == FIT)
    validation = _targets(p, lags, roles == VALIDATION)
    return _Rows(fit, validation, len(fit) + len(validation))


def _test_starts(p: Panel, lags: int, test: np.ndarray, horizon: int) -> np.ndarray:
    """Per series the first predicted rows ``s`` (``s + horizon - 1`` inside the series); an
    empty range for series that are not tested."""
    first = p.starts[:-1] + lags + 1
    end = np.where(test, p.starts[1:] - horizon + 1, first)
    return np.stack([first, np.maximum(end, first)], axis=1)


def _cap_series(bounds: np.ndarray, max_test: int | None, seed: int) -> np.ndarray:
    """Series indices to test: all, or every k-th (seeded phase) above ``max_test`` origins."""
    counts = np.maximum(bounds[:, 1] - bounds[:, 0], 0)
    usable = np.flatnonzero(counts > 0)
    total = int(counts.sum())
    if max_test is None or total <= max_test:
        return usable
    k = math.ceil(total / max_test)
    phase = int(np.random.default_rng(seed + 1).integers(0, k))
    return usable[phase::k]


def _inputs(names: list[str], lags: int, parents: list[tuple[str, int]]) -> list[tuple[int, int]]:
    index = {n: i for i, n in enumerate(names)}
    return sorted(((index[n], lag) for n, lag in parents), key=lambda p: (p[1], p[0]))


@pinned
def predict(
    data: pa.Table | str | Path,
    graph: CausalGraph | str | Path,
    params: PredictParams | None = None,
    *,
    train: pa.Table | str | Path | None = None,
) -> PredictionResult:
    """Fit causal and non-causal GPRs on the training rows and score them, with persistence
    and constant velocity, on the test origins (see the module docstring).

    ``params`` are the :class:`~hsitool.causal.params.PredictParams` (None: the defaults).
    ``train``: a second features folder / table to train on (transfer); ``data`` is then
    tested whole. ``only_kept`` and ``agents`` default to the values the graph was discovered
    with (agents only without ``train``). Unusable agents are left out and counted by reason
    (``skipped_by_reason`` in the metrics); ``strict`` makes the first one an error.
    """
    prm = params or PredictParams()
    train_fraction, horizon, gp, seed = prm.train_fraction, prm.horizon, prm.gp, prm.seed
    max_train, max_test, bootstrap = prm.train_cap, prm.test_cap, prm.ci_resamples
    only_kept, agents, strict = prm.only_kept, prm.agents, prm.strict
    g = graph if isinstance(graph, CausalGraph) else CausalGraph.read(graph)
    names, lags = list(g.variables), max(1, g.tau_max)
    kept = bool(g.params.get("only_kept", True)) if only_kept is None else only_kept
    agent_list = (
        agents if agents is not None else (None if train is not None else g.params.get("agents"))
    )
    min_length = lags + 3
    opts = {"only_kept": kept, "min_length": min_length, "strict": strict, "seed": seed}
    test_p = load_panel(data, names, agents=agent_list, **opts)  # type: ignore[arg-type]
    train_p = (
        test_p if train is None else load_panel(train, names, agents=None, **opts)  # type: ignore[arg-type]
    )
    test_blocks = blocks_of(data if train is None else train, train_fraction)
    train_p, train_roles = split_panel(train_p, test_blocks)
    if train is None:
        test_p, test_roles = train_p, train_roles
        tested_series = test_roles == TEST
    else:  # transfer: the test blocks of the training log train too; the test log is all test
        train_roles = np.where(train_roles == TEST, FIT, train_roles)
        tested_series = np.ones(test_p.n_series, bool)
    rows = _train_rows(train_p, lags, train_roles)
    if len(rows.fit) < 2:
        raise CausalError("no training samples: series too short for this train fraction")
    bounds = _test_starts(test_p, lags, tested_series, horizon)
    tested = _cap_series(bounds, max_test, seed)
    if not len(tested):
        raise CausalError("no test samples: series too short for this train fraction / horizon")
    angles = frozenset(i for i, n in enumerate(names) if n in ANGLE_VARIABLES)
    theta_low = 0.0
    for j in angles:
        if float(np.min(train_p.values[:, j])) < 0 or float(np.min(test_p.values[:, j])) < 0:
            theta_low = -math.pi
    depth = lags + 1
    vals = train_p.values
    fit_idx = _thin(rows.fit, max_train, seed)
    val_idx = _thin(rows.validation, MAX_VALIDATION, seed + 2)
    final_idx = _thin(np.sort(np.concatenate([rows.fit, rows.validation])), max_train, seed + 3)

    def part(idx: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
        return windows(vals, idx, depth), vals[idx, j]

    parents = {v: [p for p in g.parents(v) if p[1] <= lags] for v in names}
    all_inputs = [(j, lag) for lag in range(1, lags + 1) for j in range(len(names))]
    log.info(
        "fitting %s GPs on %d training rows (of %d; %d validation)",
        gp,
        len(final_idx),
        rows.n_train,
        len(val_idx),
    )
    causal: list[StepModel] = []
    non_causal: list[StepModel] = []
    same: list[bool] = []
    for j, v in enumerate(names):
        fit_args = {
            "angles": angles,
            "theta_low": theta_low,
            "gp": gp,
            "seed": seed,
            "fit": part(fit_idx, j),
            "validation": part(val_idx, j),
            "final": part(final_idx, j),
        }
        nc = fit_step_model(j, all_inputs, **fit_args)  # type: ignore[arg-type]
        non_causal.append(nc)
        inputs = _inputs(names, lags, parents[v])
        same.append(inputs == all_inputs)
        causal.append(nc if same[-1] else fit_step_model(j, inputs, **fit_args))  # type: ignore[arg-type]
        log.debug("%s: parents %s", v, parents[v])
    for models in (causal, non_causal):  # rolled forward, a distance or speed stays >= 0
        for j, m in enumerate(models):
            if j not in angles and float(np.min(vals[:, j])) >= 0:
                m.low = 0.0
    people = people_of(test_p)
    ev = Evaluation(test_p, names, horizon, depth, theta_low, angles, people)
    ev.run(bounds, tested, causal, non_causal)
    step = step_seconds(test_p)
    graph_split = g.params.get("train_fraction")
    graph_rows = (
        "training rows only (the same split)"
        if train is None and graph_split == train_fraction
        else "a different log (transfer)"
        if train is not None
        else "all rows, the test rows included"
        if graph_split is None
        else f"the training rows of another split (train_fraction {graph_split})"
    )
    return _result(
        ev,
        g,
        parents,
        causal,
        non_causal,
        same,
        bootstrap=bootstrap,
        seed=seed,
        split={
            "scheme": (
                "transfer: every series of the training log trains (its validation blocks "
                "validate), every series of the test log is tested"
                if train is not None
                else f"time blocks ({test_blocks.length:.4g} s, the same for every agent): "
                f"{100 * (1 - train_fraction):.0f} % of the blocks, spread over the whole "
                "log, are tested; of the others 20 % validate (gate, interval calibration), "
                "the rest fit"
            ),
            "blocks": test_blocks.to_dict(),
            "graph_rows": graph_rows,
            "graph_on_training_rows": train is not None or graph_split == train_fraction,
            "goals": goals_of(data),
            "transfer": train is not None,
            "train_fraction": train_fraction,
            "validation_share": VALIDATION_SHARE,
            "horizon": horizon,
            "step_seconds": step,
            "horizon_seconds": step * horizon,
            "n_people": int(people.max()) + 1 if len(people) else 0,
            "lags": lags,
            "n_series": test_p.n_series,
            "n_agents": len(test_p.agent_ids),
            "n_train_series": train_p.n_series,
            "n_train": rows.n_train,
            "n_train_used": len(final_idx),
            "n_fit_used": len(fit_idx),
            "n_validation_used": len(val_idx),
            "n_test": ev.n_origins,
            "n_test_series": len(tested),
            "goal_switches": test_p.goal_switches,
            "dropped": test_p.dropped,
            "n_skipped_agents": test_p.n_skipped_agents,
            "skipped_by_reason": test_p.skipped_by_reason,
            "sampled_agents": test_p.sampled_agents,
        },
        params={
            **to_plain(prm),
            "variables": names,
            "graph_test": g.test,
            "only_kept": kept,
            "agents": list(agent_list) if agent_list else None,
            "train": None if train is None or isinstance(train, pa.Table) else str(train),
        },
    )


def _num(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f}"


def _model_info(m: StepModel, names: list[str]) -> dict[str, Any]:
    own = m.own_lag
    return {
        "kind": m.kind,
        "inputs": [[names[j], lag] for j, lag in m.inputs],
        "target": "persistence"
        if m.regressor is None
        else ("level" if own is None else "increment"),
        "fallback": m.fallback,
        "validation_nmae": {k: (v if math.isfinite(v) else None) for k, v in m.validation.items()},
        "conformal_factor": m.conformal if math.isfinite(m.conformal) else None,
        "lower_bound": m.low if math.isfinite(m.low) else None,
    }


def _result(
    ev: Evaluation,
    g: CausalGraph,
    parents: dict[str, list[tuple[str, int]]],
    causal: list[StepModel],
    non_causal: list[StepModel],
    same: list[bool],
    *,
    bootstrap: int,
    seed: int,
    split: dict[str, Any],
    params: dict[str, Any],
) -> PredictionResult:
    names, sums, horizon = ev.names, ev.sums, ev.horizon
    reps = sums.bootstrap(bootstrap, seed)
    other_reps = {k: sums.bootstrap(bootstrap, seed, k)[:, 0] for k in ("mae", "rae")}
    results: dict[str, VariableResult] = {}
    notes: list[str] = []
    point = np.full((horizon, len(METHODS), len(names)), np.nan)
    for h in range(1, horizon + 1):
        for m, method in enumerate(METHODS):
            for j in range(len(names)):
                point[h - 1, m, j] = sums.metrics(h, method, j)["nmae"]
    for j, v in enumerate(names):
        metrics = {method: sums.metrics(1, method, j) for method in METHODS}
        intervals = {
            method: interval(point[0, m, j], reps[:, 0, m, j]) for m, method in enumerate(METHODS)
        }
        diff = interval(point[0, 0, j] - point[0, 1, j], reps[:, 0, 0, j] - reps[:, 0, 1, j])
        curve = {
            method: [interval(point[h, m, j], reps[:, h, m, j]) for h in range(horizon)]
            for m, method in enumerate(METHODS)
        }
        mean_y = sums.mean_y(1, j)
        zero = ev.near_zero[j]
        models = {
            "causal": _model_info(causal[j], names),
            "non_causal": _model_info(non_causal[j], names),
        }
        results[v] = VariableResult(
            parents=parents[v],
            metrics=metrics,
            intervals=intervals,
            difference=diff,
            coverage={
                "causal": ev.coverage.share(0, j),
                "non_causal": ev.coverage.share(1, j),
                "causal_calibrated": ev.coverage.share(0, j, kind=1),
                "non_causal_calibrated": ev.coverage.share(1, j, kind=1),
            },
            error_intervals={
                k: {
                    method: interval(metrics[method][k], r[:, m, j])
                    for m, method in enumerate(METHODS)
                }
                for k, r in other_reps.items()
            },
            models=models,
            horizon=curve,
            mean_y=mean_y,
            near_zero_mean=zero,
            same_model=same[j],
        )
        if zero:
            notes.append(
                f"{v}: mean of the actual values ({mean_y:.4g}) is small against their spread "
                "or negative; its NMAE is not meaningful"
            )
        if not parents[v]:
            notes.append(f"{v}: no causal parents; the causal predictor is the training mean")
        for fam, info in models.items():
            if info["fallback"]:
                val = info["validation_nmae"]
                notes.append(
                    f"{v}: the {fam.replace('_', '-')} GP did not beat persistence on the "
                    f"validation rows (NMAE {_num(val.get('model'))} vs "
                    f"{_num(val.get('persistence'))}); "
                    "persistence is used instead (fallback)"
                )
    if ev.p.aux is None:
        notes.append("constant velocity not available: the features lack x, y, goal_x, goal_y")
    mean = {method: float(np.mean(point[0, m])) for m, method in enumerate(METHODS)}
    mean_reps = reps[:, 0].mean(axis=2) if len(reps) else np.empty((0, len(METHODS)))
    mean_intervals = {
        method: interval(mean[method], mean_reps[:, m]) for m, method in enumerate(METHODS)
    }
    mean_diff = interval(mean["causal"] - mean["non_causal"], mean_reps[:, 0] - mean_reps[:, 1])
    mean_horizon = {
        method: [float(np.mean(point[h, m])) for h in range(horizon)]
        for m, method in enumerate(METHODS)
    }
    split["n_bootstrap_agents"] = int((sums.n.sum(axis=0) > 0).sum())  # people, in fact
    split["n_bootstrap_people"] = split["n_bootstrap_agents"]
    if not split.get("graph_on_training_rows", True):
        notes.append(
            f"the graph was discovered on {split.get('graph_rows')}: its links have seen the "
            "test rows (run discover with --train-fraction, as pipeline does)"
        )
    return PredictionResult(
        results,
        mean,
        split,
        params,
        ev.trace_table(),
        notes,
        mean_intervals,
        mean_diff,
        mean_horizon,
    )


def run_predict(
    features_dir: str | Path,
    graph_json: str | Path,
    out_dir: str | Path,
    params: PredictParams | None = None,
    *,
    train: str | Path | None = None,
    force: bool = False,
) -> PredictionResult:
    """:func:`predict` on a features folder; writes metrics.json, metrics.md, traces.parquet,
    nmae.png, horizon.png, trace_<var>.png and manifest.json into ``out_dir`` (whole or not at
    all; an existing folder that is not a predict output is refused unless ``force``)."""
    inputs = [Path(graph_json), *([Path(train)] if train is not None else [])]
    graph = CausalGraph.read(graph_json)
    return run_predict_on(
        features_dir, graph, out_dir, params, inputs=inputs, train=train, force=force
    )


def run_predict_on(
    features_dir: str | Path,
    graph: CausalGraph,
    out_dir: str | Path,
    params: PredictParams | None = None,
    *,
    inputs: Sequence[Path],
    train: pa.Table | str | Path | None = None,
    force: bool = False,
) -> PredictionResult:
    """:func:`run_predict` with a graph object; ``features_dir`` and ``inputs`` are hashed
    into the manifest. ``out_dir`` may be or hold none of them (:func:`hsitool.outputs.guard`)."""
    from hsitool.causal.report import write_prediction
    from hsitool.outputs import folder_output, guard

    guard([folder_output(out_dir, "predict")], [features_dir, *inputs], force=force)
    result = predict(Path(features_dir), graph, params, train=train)
    write_prediction(result, out_dir, inputs=[Path(features_dir), *inputs])
    return result
