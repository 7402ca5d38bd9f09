"""Human-readable summaries (graph.md, metrics.md) and writing a prediction folder."""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hsitool.causal.graph import CausalGraph
from hsitool.causal.uncertainty import Interval

if TYPE_CHECKING:
    from hsitool.causal.predict import PredictionResult

__all__ = ["graph_markdown", "lag_text", "metrics_markdown", "trace_name", "write_prediction"]

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def _fmt(value: float | None, digits: int = 4) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}" if abs(value) < 1e-3 else f"{value:.{digits}f}"


def _conf(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def lag_text(tau_min: int, tau_max: int) -> str:
    """``"lag 1"`` or ``"lags 1..3"``."""
    return f"lag {tau_min}" if tau_min == tau_max else f"lags {tau_min}..{tau_max}"


def graph_markdown(graph: CausalGraph) -> str:
    """A short summary of a discovered graph."""
    p = graph.params
    data = p.get("data", {})
    reasons = ", ".join(f"{k}={v}" for k, v in data.get("skipped_by_reason", {}).items())
    lines = [
        "# Causal graph",
        "",
        f"PCMCI with `{graph.test}`, {lag_text(graph.tau_min, graph.tau_max)}, "
        f"alpha {graph.alpha}, pc_alpha {p.get('pc_alpha')}; "
        f"variables: {', '.join(graph.variables)}.",
        f"Data: {data.get('n_samples', '?')} samples in {data.get('n_series', '?')} series "
        f"from {data.get('n_agents', '?')} agent(s)"
        + (f"; dropped {data['dropped']}" if data.get("dropped") else "")
        + (
            f"; {data.get('n_skipped_agents', len(data['skipped_agents']))} unusable agents "
            f"left out ({reasons}"
            f": {', '.join(data['skipped_agents'][:5])}"
            f"{', ...' if len(data['skipped_agents']) > 5 else ''})"
            if data.get("skipped_agents")
            else ""
        )
        + ".",
        "",
        "![graph](graph.png)",
        "",
        "## Cross links (source(t-lag) -> target(t))",
        "",
    ]
    if graph.links:
        lines += [
            "| source | target | lag | strength | p-value | frequency |",
            "|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {x.source} | {x.target} | {x.lag} | {x.strength:.3f} | {_fmt(x.p_value)} | "
            f"{_conf(x.confidence)} |"
            for x in graph.links
        ]
    else:
        lines.append("No cross links selected.")
    lines += ["", "## Auto-links", ""]
    if graph.autodependency:
        lines += ["| variable | lag | strength | p-value | frequency |", "|---|---|---|---|---|"]
        lines += [
            f"| {k} | {a.lag} | {a.strength:.3f} | {_fmt(a.p_value)} | {_conf(a.confidence)} |"
            for k, a in graph.autodependency.items()
        ]
    else:
        lines.append("No auto-links selected.")
    if p.get("forbid") or p.get("require"):
        lines += [
            "",
            f"Forbidden: {p.get('forbid') or '-'}; required (always reported): "
            f"{p.get('require') or '-'}.",
        ]
    lines += _selection_lines(p.get("selection") or {}, p)
    lines += _check_lines(data.get("checks") or {})
    return "\n".join(lines) + "\n"


def _selection_lines(sel: dict[str, Any], p: dict[str, Any]) -> list[str]:
    if not sel:  # a graph written before stability selection
        if p.get("bootstrap"):
            return ["", f"Confidence: share of {p['bootstrap']} block-bootstrap resamples."]
        return []
    if sel.get("method") == "seeded-reruns":
        rule = (
            f"Selection: a link is kept when at least {sel['min_frequency']} of "
            f"{sel['resamples']} seeded reruns on all samples (test seeds {p.get('seed')} x "
            f"{sel['resamples']} + 0..{sel['resamples'] - 1}) select it; selected = p < alpha "
            f"and |strength| >= {sel['min_strength']}. Frequency: that share. Strength and "
            "p-value: their medians over the reruns."
        )
    elif sel.get("method") == "stability-selection":
        rule = (
            f"Selection: a link is kept when {sel['resamples']} seeded subsamples of "
            f"{sel.get('fraction', 0.5)} of the blocks of {sel['block']} steps (over agents "
            "and time, without replacement; seed "
            f"{p.get('seed')}) select it in at least {sel['min_frequency']} of them; selected = "
            f"p < alpha and |strength| >= {sel['min_strength']}. Frequency: that share. "
            "Strength and p-value: the run on all samples."
        )
    else:
        rule = (
            f"Selection: one run; a link is kept when p < alpha and |strength| >= "
            f"{sel['min_strength']}."
        )
    out = ["", rule]
    left = sel.get("left_out") or []
    if left:
        out += [
            "",
            "## Candidate links left out",
            "",
            "| link | lag | strength | p-value | frequency | why |",
            "|---|---|---|---|---|---|",
        ]
        out += [
            f"| {c['source']} -> {c['target']} | {c['lag']} | {c['strength']:.3f} | "
            f"{_fmt(c['p_value'])} | {_conf(c.get('frequency'))} | {c['reason']} |"
            for c in left
        ]
    return out


def _check_lines(checks: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for name, reason in (checks.get("left_out") or {}).items():
        out.append(f"- variable `{name}` {reason}")
    for name, info in (checks.get("derived") or {}).items():
        if name not in (checks.get("left_out") or {}):
            out.append(
                f"- `{name}` equals a function of `{info['function_of']}` on "
                f"{100 * info['share']:.1f} % of the samples ({info['meaning']})"
            )
    if checks.get("motion"):
        out.append("- **the agents do not move like pedestrians**: " + "; ".join(checks["motion"]))
    return ["", "## Input checks", "", *out] if out else []


_LABELS = {
    "causal": "Causal",
    "non_causal": "Non-causal",
    "persistence": "Persistence",
    "constant_velocity": "Constant velocity",
}


def _ci(est: Interval) -> str:
    if not np.isfinite(est.value):
        return "n/a"
    if not (np.isfinite(est.low) and np.isfinite(est.high)):
        return _fmt(est.value)
    return f"{_fmt(est.value)} [{_fmt(est.low, 3)}, {_fmt(est.high, 3)}]"


def _error_row(result: PredictionResult, method: str, names: list[str]) -> str:
    cells = []
    for v in names:
        ei = result.variables[v].error_intervals
        for k in ("mae", "rae"):
            est = ei.get(k, {}).get(method)
            cells.append(_ci(est) if est is not None else "n/a")
    return f"| {_LABELS[method]} | " + " | ".join(cells) + " |"


def _cover(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def metrics_markdown(result: PredictionResult) -> str:
    """The NMAE table in the form of the paper's Table 1 (with the two naive baselines and
    95 % intervals), the paired difference, the models, calibration, horizon and split."""
    names = list(result.variables)
    head = "| | " + " | ".join(names) + " | mean |"
    rule = "|---" * (len(names) + 2) + "|"
    s = result.split

    def row(method: str) -> str:
        cells = [_ci(result.variables[v].intervals[method]) for v in names]
        mean = result.mean_intervals.get(method, Interval(result.mean[method], np.nan, np.nan))
        return f"| {_LABELS[method]} | " + " | ".join(cells) + f" | {_ci(mean)} |"

    diff = [_ci(result.variables[v].difference) for v in names]
    lines = [
        "# Prediction: causal vs non-causal GPR, against persistence and constant velocity",
        "",
        f"NMAE = mean|y - yhat| / mean(y) on the test part, 1 step ahead (GP "
        f"`{result.params['gp']}`, inputs at {lag_text(1, s['lags'])} with their last change); "
        "theta_g errors are wrapped to [-pi, pi) (docs/causal.md). "
        "[a, b]: 95 % bootstrap interval over "
        f"{s.get('n_bootstrap_people', s.get('n_bootstrap_agents', '?'))} test people (ids "
        "chained into persons, docs/causal.md; "
        f"{result.params.get('ci_resamples')} resamples, seed {result.params.get('seed')}).",
        "",
        f"Evaluation: {s.get('goals', {}).get('text', 'goals unknown')}; the graph was "
        f"discovered on {s.get('graph_rows', 'all rows')}. One step = "
        f"{_fmt(s.get('step_seconds'), 3)} s.",
        "",
        head,
        rule,
        *[row(m) for m in ("causal", "non_causal", "persistence", "constant_velocity")],
        "| Causal - non-causal | " + " | ".join(diff) + f" | {_ci(result.mean_difference)} |",
        "",
        "Frame-free errors, 1 step: MAE (radians for theta_g) and RAE = sum|e| / sum|y - mean|"
        " (circular for theta_g; NMAE of theta_g depends on the world frame, RAE does not).",
        "",
        "| | " + " | ".join(f"{v} MAE | {v} RAE" for v in names) + " |",
        "|---" * (2 * len(names) + 1) + "|",
        *[_error_row(result, m, names) for m in _LABELS],
        "",
        "| variable | family | inputs | target | validation NMAE (model / persistence) | "
        "coverage of the GP's 95 % PI | coverage of the calibrated 95 % PI |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in names:
        r = result.variables[v]
        for fam in ("causal", "non_causal"):
            info = r.models[fam]
            inputs = ", ".join(f"{n}(t-{lag})" for n, lag in info["inputs"]) or "none"
            if fam == "non_causal" and r.same_model:
                inputs = "same model as causal"
            val = info.get("validation_nmae") or {}
            target = info["target"] + (" (fallback)" if info["fallback"] else "")
            lines.append(
                f"| {v} | {fam.replace('_', '-')} | {inputs} | {target} | "
                f"{_fmt(val.get('model'))} / {_fmt(val.get('persistence'))} | "
                f"{_cover(r.coverage.get(fam))} | {_cover(r.coverage.get(fam + '_calibrated'))} |"
            )
    horizon = int(s["horizon"])
    if horizon > 1:
        lines += [
            "",
            f"## Horizon: mean NMAE over the variables, 1..{horizon} steps rolled forward",
            "",
            "| steps | seconds | " + " | ".join(_LABELS[m] for m in result.mean_horizon) + " |",
            "|---" * (len(result.mean_horizon) + 2) + "|",
        ]
        step = s.get("step_seconds")
        for h in range(horizon):
            cells = [_fmt(result.mean_horizon[m][h]) for m in result.mean_horizon]
            secs = _fmt((h + 1) * step, 3) if step is not None else "n/a"
            lines.append(f"| {h + 1} | {secs} | " + " | ".join(cells) + " |")
        lines += ["", "![horizon](horizon.png)"]
    lines += [
        "",
        f"Split: {s['scheme']} (train_fraction {s['train_fraction']}); {s['n_series']} series of "
        f"{s['n_agents']} agent(s) ({s.get('goal_switches', 0)} goal switches cut); "
        f"{s['n_train']} training rows ({s['n_train_used']} used), {s['n_test']} test origins "
        f"in {s.get('n_test_series', s['n_series'])} series.",
        "",
        "![NMAE](nmae.png)",
        "",
    ]
    lines += [f"![{v}]({trace_name(v)})" for v in names]
    if result.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in result.notes]
    return "\n".join(lines) + "\n"


def trace_name(variable: str) -> str:
    """File name of a variable's trace plot."""
    return f"trace_{_UNSAFE.sub('_', variable)}.png"


def write_prediction(
    result: PredictionResult, out_dir: str | Path, *, inputs: Sequence[Path] = ()
) -> None:
    """Write a prediction folder atomically (see :func:`hsitool.causal.predict.run_predict`)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from hsitool.atomic import atomic_dir
    from hsitool.causal.plot import draw_horizon, draw_nmae, draw_trace
    from hsitool.integrity import PARQUET_CHECKSUMS, output_hashes
    from hsitool.manifest import write_manifest

    names = list(result.variables)
    with atomic_dir(out_dir) as tmp:
        doc = result.to_dict()
        (tmp / "metrics.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
        (tmp / "metrics.md").write_text(metrics_markdown(result))
        pq.write_table(
            result.traces, tmp / "traces.parquet", compression="zstd", **PARQUET_CHECKSUMS
        )
        draw_nmae(
            {
                v: {m: (i.value, i.low, i.high) for m, i in r.intervals.items()}
                for v, r in result.variables.items()
            },
            {m: (i.value, i.low, i.high) for m, i in result.mean_intervals.items()},
            tmp / "nmae.png",
        )
        outputs = ["metrics.json", "metrics.md", "traces.parquet", "nmae.png"]
        if int(result.split["horizon"]) > 1:
            draw_horizon(
                {
                    v: {m: [(c.value, c.low, c.high) for c in cs] for m, cs in r.horizon.items()}
                    for v, r in result.variables.items()
                },
                tmp / "horizon.png",
            )
            outputs.append("horizon.png")
        traces = result.traces
        if "horizon" in traces.column_names:
            traces = traces.filter(pc.equal(traces.column("horizon"), 1))
        counts = pc.value_counts(
            pc.binary_join_element_wise(
                traces.column("agent_id"), pc.cast(traces.column("segment"), "string"), "\x1f"
            )
        )
        best = max(counts.to_pylist(), key=lambda d: (d["counts"], d["values"]))["values"]
        agent, seg = best.split("\x1f")
        for v in names:
            mask = pc.and_(
                pc.and_(
                    pc.equal(traces.column("variable"), v),
                    pc.equal(traces.column("agent_id"), agent),
                ),
                pc.equal(traces.column("segment"), int(seg)),
            )
            part = traces.filter(mask).slice(0, 2000)
            draw_trace(
                part.column("t").to_numpy(),
                part.column("actual").to_numpy(),
                part.column("causal").to_numpy(),
                part.column("non_causal").to_numpy(),
                tmp / trace_name(v),
                variable=v,
                subtitle=f"(agent {agent}, segment {seg}, test part, 1 step ahead)",
                baselines={
                    m: pc.fill_null(part.column(m), np.nan).to_numpy()
                    for m in ("persistence", "constant_velocity")
                    if m in part.column_names
                },
            )
        write_manifest(
            tmp,
            stage="predict",
            params=result.params,
            inputs=list(inputs),
            extra={
                "outputs": outputs + [trace_name(v) for v in names],
                "sha256": output_hashes(tmp, ["metrics.json", "metrics.md", "traces.parquet"]),
                "mean_nmae": doc["mean"],
            },
        )
