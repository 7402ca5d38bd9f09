"""Layout of a features folder and reading it back.

``FEATURES_DIR/features/dataset=<dataset>/part-<n>.parquet`` (Hive partitioning by dataset; the
key is the dataset name with every character outside ``[A-Za-z0-9._-]`` replaced by ``_``, see
:func:`agent_key`; each part holds whole segments of many agents, with the exact ``agent_id``
column), plus ``manifest.json`` and ``subsample_report.parquet``. Readers that partition by agent
are not needed: :func:`load_features` filters by ``agent_id``. See ``docs/features.md``.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import FeaturesError

__all__ = [
    "FEATURES_SUBDIR",
    "REPORT_NAME",
    "agent_key",
    "iter_segments",
    "load_features",
]

FEATURES_SUBDIR = "features"
REPORT_NAME = "subsample_report.parquet"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def agent_key(agent_id: str) -> str:
    """The partition folder key of an agent id (filesystem-safe, never empty)."""
    return _UNSAFE.sub("_", agent_id) or "_"


def load_features(
    features_dir: str | Path,
    *,
    agents: Sequence[str] | None = None,
    columns: Sequence[str] | None = None,
    only_kept: bool = False,
) -> pa.Table:
    """Read a features folder as one table sorted by ``agent_id, segment, t``.

    ``agents`` filters by exact agent id; ``only_kept`` keeps rows whose ``kept`` flag is set.
    Partition columns (``dataset``, ``agent``) are not returned unless asked for in ``columns``.
    """
    import pyarrow.dataset as ds

    root = Path(features_dir) / FEATURES_SUBDIR
    if not root.is_dir():
        raise FeaturesError(f"{features_dir}: not a features folder (no '{FEATURES_SUBDIR}/')")
    dataset = ds.dataset(root, format="parquet", partitioning="hive")
    filt = None
    if agents:
        filt = pc.field("agent_id").isin(list(agents))
    if only_kept:
        kept = pc.field("kept") == True  # noqa: E712 - Arrow expression
        filt = kept if filt is None else filt & kept
    names = [n for n in dataset.schema.names if n not in ("dataset", "agent")]
    cols = list(columns) if columns is not None else names
    for need in ("agent_id", "segment", "t"):
        if need not in cols:
            cols.append(need)
    missing = [c for c in cols if c not in dataset.schema.names]
    if missing:
        raise FeaturesError(f"{features_dir}: features lack columns {missing}")
    table = dataset.to_table(columns=cols, filter=filt)
    if agents:
        found = set(pc.unique(table.column("agent_id")).to_pylist())
        absent = [a for a in agents if a not in found]
        if absent:
            raise FeaturesError(f"{features_dir}: no features for agents {absent}")
    return table.sort_by([("agent_id", "ascending"), ("segment", "ascending"), ("t", "ascending")])


def iter_segments(table: pa.Table) -> Iterator[tuple[str, int, pa.Table]]:
    """Yield ``(agent_id, segment, rows)`` of a table sorted as :func:`load_features` returns."""
    if table.num_rows == 0:
        return
    agent = table.column("agent_id").combine_chunks()
    seg = table.column("segment").combine_chunks()
    changed = pc.or_(
        pc.not_equal(agent.slice(1), agent.slice(0, len(agent) - 1)),
        pc.not_equal(seg.slice(1), seg.slice(0, len(seg) - 1)),
    )
    import numpy as np

    cuts = np.flatnonzero(changed.to_numpy(zero_copy_only=False)) + 1
    bounds = [0, *cuts.tolist(), table.num_rows]
    for a, b in itertools.pairwise(bounds):
        part = table.slice(a, b - a)
        yield str(agent[a].as_py()), int(seg[a].as_py()), part
