"""Leave-one-log-out prediction over the logs of a batch (transfer across logs or scenes).

For every log ``L`` with features in ``OUT_DIR``, :func:`hsitool.causal.predict` trains on the
features of all *other* logs (read into memory with agent ids ``<log>/<agent_id>``, as the
pooled folder names them) and tests on ``L`` whole, with the pooled causal graph
``OUT_DIR/_pooled_discover/graph.json`` (discovered on all logs: the structure has seen ``L``,
the fitted models have not). Results: ``OUT_DIR/_leave_one_out/<log>/`` (an ordinary PRED_DIR)
and ``summary.md`` / ``summary.json`` there with every log's mean NMAE per family.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hsitool.errors import BatchError, HsiError

if TYPE_CHECKING:
    from hsitool.causal.params import PredictParams

__all__ = ["LOO_DIR", "leave_one_log_out"]

log = logging.getLogger(__name__)

LOO_DIR = "_leave_one_out"
_COLUMNS = ("kept", "goal_id", "x", "y", "goal_x", "goal_y")


def _training_table(out: Path, logs: Sequence[str], variables: Sequence[str]) -> Any:
    import pyarrow as pa
    import pyarrow.compute as pc

    from hsitool.causal.panel import columns_of
    from hsitool.features.store import load_features

    tables = []
    for name in logs:
        folder = out / name / "features"
        columns = [c for c in (*variables, *_COLUMNS) if c in columns_of(folder)]
        table = load_features(folder, columns=columns)
        ids = pc.binary_join_element_wise(pa.scalar(name), table.column("agent_id"), "/")
        tables.append(table.set_column(table.column_names.index("agent_id"), "agent_id", ids))
    return pa.concat_tables(tables, promote_options="default")


def leave_one_log_out(
    out_dir: str | Path,
    params: PredictParams | None = None,
    *,
    logs: Sequence[str] | None = None,
) -> Path:
    """Run the leave-one-log-out evaluation (see the module docstring); returns its folder.

    ``params``: the :class:`~hsitool.causal.params.PredictParams` of every prediction.
    """
    from hsitool.atomic import atomic_write_text
    from hsitool.causal import CausalGraph
    from hsitool.causal.predict import run_predict_on

    from .pool import POOLED_GRAPH_DIR, feature_logs

    out = Path(out_dir)
    names = sorted(logs) if logs is not None else feature_logs(out)
    if len(names) < 2:
        raise BatchError(f"{out}: leave-one-log-out needs at least 2 logs with features")
    graph_json = out / POOLED_GRAPH_DIR / "graph.json"
    if not graph_json.is_file():
        raise BatchError(f"{out}: no pooled graph {graph_json} (run with --discover-pooled)")
    graph = CausalGraph.read(graph_json)
    dest = out / LOO_DIR
    dest.mkdir(exist_ok=True)
    rows: dict[str, Any] = {}
    for name in names:
        others = [n for n in names if n != name]
        try:
            train = _training_table(out, others, graph.variables)
            result = run_predict_on(
                out / name / "features",
                graph,
                dest / name,
                params,
                inputs=[graph_json, *(out / n / "features" for n in others)],
                train=train,
            )
        except HsiError as err:
            log.warning("leave-one-out %s: %s", name, err)
            rows[name] = {"error": str(err)}
            continue
        rows[name] = {"trained_on": others, "mean_nmae": result.to_dict()["mean"]}
    atomic_write_text(dest / "summary.json", json.dumps(rows, indent=2) + "\n")
    atomic_write_text(dest / "summary.md", _markdown(rows))
    return dest


def _markdown(rows: Mapping[str, Any]) -> str:
    families = ("causal", "non_causal", "persistence", "constant_velocity")
    lines = [
        "# Leave-one-log-out prediction (mean NMAE over the variables, 1 step)",
        "",
        "Each log is tested with models trained on all other logs (pooled graph).",
        "",
        "| test log | " + " | ".join(f.replace("_", " ") for f in families) + " |",
        "|---" * (len(families) + 1) + "|",
    ]
    for name, row in rows.items():
        if "error" in row:
            lines.append(f"| {name} | " + " | ".join(["failed"] * len(families)) + " |")
            continue
        mean = row["mean_nmae"]
        cells = ["n/a" if mean.get(f) is None else f"{mean[f]:.4f}" for f in families]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
