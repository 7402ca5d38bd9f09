"""report.md of one pipeline run: links the graph, the NMAE table and the plots, with the
parameters and stage times (written last, by :func:`hsitool.pipeline.run_pipeline`)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hsitool.causal.graph import CausalGraph
    from hsitool.causal.predict import PredictionResult

__all__ = ["write_report"]


def write_report(
    path: Path,
    params: Mapping[str, Any],
    ingest_line: str,
    features_line: str,
    graph: CausalGraph,
    prediction: PredictionResult,
    viz: Path | None,
    seconds: Mapping[str, float],
) -> None:
    """Write the pipeline's report.md at ``path`` (atomically): stages, graph, NMAE table,
    plots, parameters and stage times."""
    from hsitool.atomic import atomic_write_text
    from hsitool.causal.report import lag_text, metrics_markdown, trace_name

    table = _table_lines(metrics_markdown(prediction))
    sel = graph.params.get("selection") or {}
    runs = int(sel.get("resamples") or 0)
    kind = "reruns" if sel.get("method") == "seeded-reruns" else "resamples"

    def chosen(conf: float | None) -> str:
        if conf is None:
            return ""
        if runs:
            return f", selected in {round(conf * runs)} of {runs} seeded {kind}"
        return f", confidence {conf:.2f}"

    links = "\n".join(
        f"- {x.source}(t-{x.lag}) -> {x.target}(t): strength {x.strength:.3f}, "
        f"p {x.p_value:.3g}" + chosen(x.confidence)
        for x in graph.links
    )
    left = sel.get("left_out") or []
    if left:
        links += "\n- left out: " + "; ".join(
            f"{c['source']} -> {c['target']} ({c['reason']}, strength {abs(c['strength']):.3f})"
            for c in left
        )
    data = graph.params.get("data", {})
    pred_skipped = prediction.split.get("skipped_by_reason") or {}
    lines = [
        f"# hsitool pipeline report: {Path(str(params['src'])).name}",
        "",
        f"Scenario **{params['scenario']}**; variables {', '.join(graph.variables)}.",
        "",
        "## Stages",
        "",
        f"- ingest: {ingest_line} -> [log.mcap](log.mcap)",
        f"- features: {features_line}",
        f"- discover: PCMCI `{graph.test}`, {lag_text(graph.tau_min, graph.tau_max)}, alpha "
        f"{graph.alpha}, on {data.get('n_samples')} samples in {data.get('n_series')} series "
        f"of {data.get('n_agents')} agents; {skipped_text(data.get('skipped_by_reason'))} "
        f"([graph.json](graph/graph.json), [summary](graph/graph.md))",
        f"- predict: GPR `{prediction.params['gp']}`, split: "
        f"{prediction.split.get('scheme', prediction.split['train_fraction'])}; horizon "
        f"{prediction.split['horizon']} step(s) of {prediction.split.get('step_seconds', 0):.3g} "
        f"s; {skipped_text(pred_skipped)} ([metrics.json](predict/metrics.json))",
        "- viz: " + (f"[{viz.name}]({viz.name}), view: `rerun {viz.name}`" if viz else "not run"),
        "",
        "## Causal graph",
        "",
        "![causal graph](graph/graph.png)",
        "",
        links or "No significant cross links.",
        "",
        "Auto-links: "
        + (", ".join(f"{k} ({a.strength:.3f})" for k, a in graph.autodependency.items()) or "none"),
        "",
        "## Prediction (mean NMAE, as in the paper's Table 1)",
        "",
        *table,
        "",
        f"Evaluation: {prediction.split.get('goals', {}).get('text', 'goals unknown')}; the "
        f"graph was discovered on {prediction.split.get('graph_rows', 'all rows')}.",
        "",
        "Coverage of the 95 % prediction intervals (causal GP: its own +- 1.96 std / "
        "calibrated, split-conformal on the validation blocks): "
        + "; ".join(
            f"{v} {_pct(r.coverage.get('causal'))} / {_pct(r.coverage.get('causal_calibrated'))}"
            for v, r in prediction.variables.items()
        )
        + ".",
        "",
        "![NMAE](predict/nmae.png)",
        "",
        *[f"![{v}](predict/{trace_name(v)})" for v in prediction.variables],
        "",
    ]
    if prediction.notes:
        lines += ["Notes:", "", *[f"- {n}" for n in prediction.notes], ""]
    lines += [
        "## Parameters",
        "",
        "```json",
        json.dumps(dict(params), indent=2),
        "```",
        "",
        "Stage times [s]: " + ", ".join(f"{k} {v:g}" for k, v in seconds.items()),
        "",
    ]
    atomic_write_text(path, "\n".join(lines))


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def skipped_text(by_reason: Mapping[str, int] | None) -> str:
    """``3 unusable agents left out (no_defined_sample=2, too_short=1)`` or ``no agent left
    out``."""
    if not by_reason:
        return "no agent left out"
    n = sum(by_reason.values())
    reasons = ", ".join(f"{k}={v}" for k, v in sorted(by_reason.items()))
    return f"{n} unusable agent{'s' if n != 1 else ''} left out ({reasons})"


def _table_lines(metrics_md: str) -> list[str]:
    """The first markdown table (the NMAE table) of metrics.md."""
    out: list[str] = []
    for line in metrics_md.splitlines():
        if line.startswith("|"):
            out.append(line)
        elif out:
            break
    return out
