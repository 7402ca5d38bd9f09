"""Prediction: causal vs non-causal GPR of each variable, evaluated with NMAE.

For every variable ``x_j`` two regressors predict ``x_j(t)``: the *causal* one from its parents
in the graph (auto-link included) at their lags, the *non-causal* one from every variable at lags
``1..tau_max``. When the parent set is the full input set both are the same fitted model. A
variable with no parents is predicted by its training mean.

Split (per contiguous series, i.e. per agent segment, in time order): of the ``T - tau_max``
samples that have a full lag window, the first ``floor(train_fraction * n)`` are training
targets, the rest test targets. Training rows of all series are pooled and, above
``max_train``, thinned to ``max_train`` evenly spaced rows (seeded phase). Test predictions are
``horizon`` steps ahead: from the actual window ending at ``t - horizon`` the models roll forward,
feeding back their own predictions (each predictor family feeds back its own).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.causal.data import Series, build_series, load_table, select_rows
from hsitool.causal.graph import CausalGraph
from hsitool.causal.metrics import error_metrics, near_zero_mean
from hsitool.causal.regress import GP_KINDS, Regressor, make_regressor
from hsitool.errors import CausalError

__all__ = ["PredictionResult", "VariableResult", "predict", "run_predict"]

log = logging.getLogger(__name__)


@dataclass
class VariableResult:
    """Metrics of one variable."""

    parents: list[tuple[str, int]]
    causal: dict[str, float]
    non_causal: dict[str, float]
    mean_y: float
    near_zero_mean: bool
    same_model: bool

    def to_dict(self) -> dict[str, Any]:
        """The metrics.json form (parents as names; lags listed separately)."""
        return {
            "parents": [name for name, _ in self.parents],
            "parent_lags": [[name, lag] for name, lag in self.parents],
            "causal": _finite(self.causal),
            "non_causal": _finite(self.non_causal),
            "mean_y": self.mean_y,
            "near_zero_mean": self.near_zero_mean,
            "same_model": self.same_model,
        }


@dataclass
class PredictionResult:
    """Per-variable metrics, their means, the split, the traces and the parameters."""

    variables: dict[str, VariableResult]
    mean: dict[str, float]
    split: dict[str, Any]
    params: dict[str, Any]
    traces: pa.Table
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The ``metrics.json`` document."""
        return {
            "variables": {k: v.to_dict() for k, v in self.variables.items()},
            "mean": _finite(self.mean),
            "split": self.split,
            "params": self.params,
            "notes": list(self.notes),
        }


def _finite(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}


def _windows(x: np.ndarray, origins: np.ndarray, lags: int) -> np.ndarray:
    """``w[n, l - 1] = x[origins[n] - l + 1]``: the lag-``l`` value seen from each origin."""
    idx = origins[:, None] - np.arange(lags)[None, :]
    return x[idx]


def _flat(windows: np.ndarray) -> np.ndarray:
    """Design rows: column ``(l - 1) * N + k`` holds variable ``k`` at lag ``l``."""
    return windows.reshape(len(windows), -1)


def _forecast(
    models: Sequence[Regressor], cols: Sequence[list[int]], windows: np.ndarray, horizon: int
) -> np.ndarray:
    """Roll all variables forward ``horizon`` steps, feeding predictions back."""
    w = windows.copy()
    pred = np.empty((len(w), w.shape[2]))
    for _ in range(horizon):
        x = _flat(w)
        pred = np.column_stack([m.predict(x[:, c]) for m, c in zip(models, cols, strict=True)])
        w = np.concatenate([pred[:, None, :], w[:, :-1, :]], axis=1)
    return pred


@dataclass
class _Split:
    train_x: np.ndarray
    train_y: np.ndarray
    test_windows: np.ndarray
    test_y: np.ndarray
    test_rows: list[tuple[Series, np.ndarray]]


def _split(series: Sequence[Series], lags: int, fraction: float, horizon: int) -> _Split:
    xs, ys, ws, ts, rows = [], [], [], [], []
    for s in series:
        n = len(s.t) - lags
        n_train = math.floor(fraction * n)
        if n_train > 0:
            targets = np.arange(lags, lags + n_train)
            xs.append(_flat(_windows(s.values, targets - 1, lags)))
            ys.append(s.values[targets])
        first = max(lags + n_train, lags - 1 + horizon)
        targets = np.arange(first, len(s.t))
        if len(targets):
            ws.append(_windows(s.values, targets - horizon, lags))
            ts.append(s.values[targets])
            rows.append((s, targets))
    if not xs:
        raise CausalError("no training samples: series too short for this train fraction")
    if not ws:
        raise CausalError("no test samples: series too short for this train fraction / horizon")
    return _Split(
        np.concatenate(xs), np.concatenate(ys), np.concatenate(ws), np.concatenate(ts), rows
    )


def _thin(n: int, max_train: int | None, seed: int) -> np.ndarray:
    if max_train is None or n <= max_train:
        return np.arange(n)
    step = n / max_train
    phase = np.random.default_rng(seed).uniform(0, step)
    picks = np.floor(phase + step * np.arange(max_train)).astype(np.int64)
    return np.asarray(np.minimum(picks, n - 1), dtype=np.int64)


def predict(
    data: pa.Table | str | Path,
    graph: CausalGraph | str | Path,
    *,
    train_fraction: float = 0.7,
    horizon: int = 1,
    max_train: int | None = 2000,
    gp: str = "exact",
    seed: int = 0,
    only_kept: bool | None = None,
    agents: Sequence[str] | None = None,
) -> PredictionResult:
    """Fit causal and non-causal GPRs on the training part and score them on the test part.

    ``only_kept`` and ``agents`` default to the values the graph was discovered with.
    """
    if not 0 < train_fraction < 1:
        raise CausalError("train_fraction must lie in (0, 1)")
    if horizon < 1:
        raise CausalError("horizon must be at least 1")
    if gp not in GP_KINDS:
        raise CausalError(f"unknown gp '{gp}' (choose from {', '.join(GP_KINDS)})")
    if max_train is not None and max_train < 2:
        raise CausalError("max_train must be at least 2")
    g = graph if isinstance(graph, CausalGraph) else CausalGraph.read(graph)
    names, lags = list(g.variables), max(1, g.tau_max)
    kept = bool(g.params.get("only_kept", True)) if only_kept is None else only_kept
    agent_list = agents if agents is not None else g.params.get("agents")
    if isinstance(data, pa.Table):
        table = select_rows(data, agent_list, kept)
    else:
        table = load_table(data, names, agents=agent_list, only_kept=kept)
    series = build_series(
        table, names, min_length=lags + 2, check_constant=False, skip_bad_agents=True, warn=False
    )
    sp = _split(series.series, lags, train_fraction, horizon)
    pick = _thin(len(sp.train_x), max_train, seed)
    x, y = sp.train_x[pick], sp.train_y[pick]
    all_cols = list(range(len(names) * lags))
    col = {
        (name, lag): (lag - 1) * len(names) + k
        for k, name in enumerate(names)
        for lag in range(1, lags + 1)
    }
    parents = {v: [p for p in g.parents(v) if p[1] <= lags] for v in names}
    causal_cols = [sorted(col[p] for p in parents[v]) for v in names]
    log.info("fitting %s GPs on %d training rows (of %d)", gp, len(x), len(sp.train_x))
    non_causal: list[Regressor] = []
    causal: list[Regressor] = []
    for j, v in enumerate(names):
        nc = make_regressor(gp, len(all_cols), seed=seed).fit(x, y[:, j])
        non_causal.append(nc)
        if causal_cols[j] == all_cols:
            causal.append(nc)
        else:
            cols = causal_cols[j]
            causal.append(make_regressor(gp, len(cols), seed=seed).fit(x[:, cols], y[:, j]))
        log.debug("%s: parents %s", v, parents[v])
    pred_c = _forecast(causal, causal_cols, sp.test_windows, horizon)
    pred_n = _forecast(non_causal, [all_cols] * len(names), sp.test_windows, horizon)
    results: dict[str, VariableResult] = {}
    notes: list[str] = []
    for j, v in enumerate(names):
        actual = sp.test_y[:, j]
        zero = near_zero_mean(actual)
        results[v] = VariableResult(
            parents=parents[v],
            causal=error_metrics(actual, pred_c[:, j]),
            non_causal=error_metrics(actual, pred_n[:, j]),
            mean_y=float(np.mean(actual)),
            near_zero_mean=zero,
            same_model=causal_cols[j] == all_cols,
        )
        if zero:
            note = (
                f"{v}: mean of the actual values ({np.mean(actual):.4g}) is small against their "
                f"spread (std {np.std(actual):.4g}) or negative; its NMAE is not meaningful"
            )
            log.warning(note)
            notes.append(note)
        if not parents[v]:
            notes.append(f"{v}: no causal parents; the causal predictor is the training mean")
    mean = {
        "causal": float(np.mean([r.causal["nmae"] for r in results.values()])),
        "non_causal": float(np.mean([r.non_causal["nmae"] for r in results.values()])),
    }
    split = {
        "scheme": "per-segment time order: first train_fraction of each series trains",
        "train_fraction": train_fraction,
        "horizon": horizon,
        "lags": lags,
        "n_series": len(series.series),
        "n_agents": len(series.agents),
        "n_train": len(sp.train_x),
        "n_train_used": len(x),
        "n_test": len(sp.test_y),
        "dropped": series.summary()["dropped"],
        "n_skipped_agents": len(series.skipped_agents),
    }
    params = {
        "variables": names,
        "graph_test": g.test,
        "train_fraction": train_fraction,
        "horizon": horizon,
        "max_train": max_train,
        "gp": gp,
        "seed": seed,
        "only_kept": kept,
        "agents": list(agent_list) if agent_list else None,
    }
    traces = _traces(names, sp, pred_c, pred_n)
    return PredictionResult(results, mean, split, params, traces, notes)


def _traces(names: list[str], sp: _Split, pred_c: np.ndarray, pred_n: np.ndarray) -> pa.Table:
    t = np.concatenate([s.t[r] for s, r in sp.test_rows])
    agent = np.concatenate([np.full(len(r), s.agent_id, dtype=object) for s, r in sp.test_rows])
    seg = np.concatenate([np.full(len(r), s.segment, dtype=np.int32) for s, r in sp.test_rows])
    n, k = len(t), len(names)
    return pa.table(
        {
            "t": pa.array(np.tile(t, k), pa.float64()),
            "agent_id": pa.array(np.tile(agent, k), pa.string()),
            "segment": pa.array(np.tile(seg, k), pa.int32()),
            "variable": pa.array(np.repeat(np.array(names, dtype=object), n), pa.string()),
            "actual": pa.array(sp.test_y.T.ravel(), pa.float64()),
            "causal": pa.array(pred_c.T.ravel(), pa.float64()),
            "non_causal": pa.array(pred_n.T.ravel(), pa.float64()),
        }
    )


def run_predict(
    features_dir: str | Path,
    graph_json: str | Path,
    out_dir: str | Path,
    **options: Any,
) -> PredictionResult:
    """:func:`predict` on a features folder; writes metrics.json, metrics.md, traces.parquet,
    nmae.png, trace_<var>.png and manifest.json into ``out_dir`` (whole or not at all)."""
    from hsitool.causal.report import write_prediction

    graph = CausalGraph.read(graph_json)
    result = predict(Path(features_dir), graph, **options)
    write_prediction(result, out_dir, inputs=[Path(features_dir), Path(graph_json)])
    return result
