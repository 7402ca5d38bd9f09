"""Batch: the stages over many logs, on a local Dask cluster or an existing one.

``hsitool.batch.run(inputs, out_dir, fmt=...)`` processes each log as one task; outputs per log
under ``OUT_DIR/<log>/``, a ``summary.json`` / ``summary.md``, resumable through each log's
manifest; :func:`pool_features` joins the logs' features for cross-log discovery.
See ``docs/batch.md``.
"""

from hsitool.batch.names import log_names, sanitise_name
from hsitool.batch.params import BatchParams
from hsitool.batch.pool import POOLED_DIR, POOLED_GRAPH_DIR, discover_pooled, pool_features
from hsitool.batch.runner import DEFAULT_STAGES, open_client, run
from hsitool.batch.stages import FORMATS, STAGE_ORDER, STAGES, Stage, StageContext, StageOutcome
from hsitool.batch.summary import BatchSummary, LogResult
from hsitool.batch.task import LogTask, process_log

__all__ = [
    "DEFAULT_STAGES",
    "FORMATS",
    "POOLED_DIR",
    "POOLED_GRAPH_DIR",
    "STAGES",
    "STAGE_ORDER",
    "BatchParams",
    "BatchSummary",
    "LogResult",
    "LogTask",
    "Stage",
    "StageContext",
    "StageOutcome",
    "discover_pooled",
    "log_names",
    "open_client",
    "pool_features",
    "process_log",
    "run",
    "sanitise_name",
]
