"""Pool the features of every log of a batch into one features folder for cross-log discovery.

``OUT_DIR/_pooled`` is an ordinary FEATURES_DIR (``load_features`` and ``hsitool discover`` read
it): ``features/dataset=<log>/agent=<key>/part-<n>.parquet`` plus ``manifest.json``. Agent ids
become ``<log>/<agent_id>``, so agents of different logs (THÖR's ``Helmet_2`` is in every run) stay
separate datasets for tigramite rather than being merged into one series. The pooled folder is
rebuilt only when some log's features changed (their manifests are fingerprinted).

The pooled discovery can spread its independence tests over the cluster: :func:`pinned_map` of
the batch's client runs each PCMCI step as one task per target variable (one BLAS thread each).
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hsitool.atomic import atomic_dir
from hsitool.causal.params import DiscoverParams
from hsitool.errors import BatchError
from hsitool.features.store import FEATURES_SUBDIR
from hsitool.integrity import new_run_id
from hsitool.manifest import file_sha256, read_manifest, write_manifest
from hsitool.params import to_plain

__all__ = [
    "POOLED_DIR",
    "POOLED_GRAPH_DIR",
    "POOLED_STAGE",
    "discover_pooled",
    "feature_logs",
    "pinned_map",
    "pool_features",
]

log = logging.getLogger(__name__)

POOLED_DIR = "_pooled"
POOLED_STAGE = "features-pooled"
POOLED_GRAPH_DIR = "_pooled_discover"


def feature_logs(out_dir: Path) -> list[str]:
    """Names of the log folders in ``out_dir`` that hold a features folder, sorted."""
    if not out_dir.is_dir():
        return []
    return sorted(
        d.name
        for d in out_dir.iterdir()
        if d.is_dir() and d.name[:1] not in "._" and (d / "features" / FEATURES_SUBDIR).is_dir()
    )


def _fingerprint(features_dir: Path) -> str:
    manifest = features_dir / "manifest.json"
    return file_sha256(manifest if manifest.is_file() else features_dir / FEATURES_SUBDIR)


def _common_params(out_dir: Path, logs: Sequence[str]) -> dict[str, Any]:
    docs = [
        (name, (read_manifest(out_dir / name / "features") or {}).get("params", {}))
        for name in logs
    ]
    scenarios = {name: p.get("scenario") for name, p in docs}
    if len(set(scenarios.values())) > 1:
        raise BatchError(f"cannot pool features of different scenarios: {scenarios}")
    first = docs[0][1]
    common = {k: v for k, v in first.items() if all(p.get(k) == v for _, p in docs)}
    dropped = sorted(set(first) - set(common))
    if dropped:
        log.warning("pooled logs differ in feature parameters %s; not recorded as common", dropped)
    return common


def _pool_log(name: str, src: Path, dest: Path, run_id: str) -> tuple[int, int]:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from hsitool.features import agent_key
    from hsitool.integrity import PARQUET_CHECKSUMS, RUN_ID_KEY, read_parquet

    parts: dict[str, int] = {}
    rows = 0
    for file in sorted(src.rglob("*.parquet")):
        table = read_parquet(file).replace_schema_metadata({RUN_ID_KEY: run_id.encode()})
        if "agent_id" not in table.schema.names:
            raise BatchError(f"{file}: features file without an agent_id column")
        idx = table.schema.get_field_index("agent_id")
        typ = table.schema.field("agent_id").type
        ids = table.column(idx).cast(pa.string())
        new = pc.binary_join_element_wise(pa.scalar(name), ids, "/")
        table = table.set_column(idx, table.schema.field(idx), new.cast(typ))
        for agent in sorted(pc.unique(new).to_pylist()):
            sub = table.filter(pc.equal(table.column(idx).cast(pa.string()), agent))
            folder = dest / f"dataset={name}" / f"agent={agent_key(agent)}"
            folder.mkdir(parents=True, exist_ok=True)
            k = parts.get(agent, 0)
            parts[agent] = k + 1
            pq.write_table(sub, folder / f"part-{k}.parquet", **PARQUET_CHECKSUMS)
            rows += sub.num_rows
    return len(parts), rows


def pool_features(out_dir: str | Path, logs: Sequence[str] | None = None) -> Path:
    """Build (or reuse) ``out_dir/_pooled``, a features folder holding every log's agents.

    ``logs`` limits pooling to these log folder names (default: every folder with features).
    Returns the pooled folder, ready for ``hsitool discover OUT_DIR/_pooled``.
    """
    out = Path(out_dir)
    names = sorted(logs) if logs is not None else feature_logs(out)
    missing = [n for n in names if not (out / n / "features" / FEATURES_SUBDIR).is_dir()]
    if missing:
        raise BatchError(f"{out}: no features for log(s) {missing}")
    if not names:
        raise BatchError(f"{out}: no per-log features folders to pool")
    dest = out / POOLED_DIR
    sources = {n: _fingerprint(out / n / "features") for n in names}
    previous = read_manifest(dest, corrupt="none")
    if previous and previous.get("stage") == POOLED_STAGE and previous.get("sources") == sources:
        log.info("pooled features up to date: %s", dest)
        return dest
    params = _common_params(out, names)
    counts: dict[str, dict[str, int]] = {}
    run_id = new_run_id(sources, params)  # same sources, same pooled bytes
    with atomic_dir(dest) as tmp:
        (tmp / FEATURES_SUBDIR).mkdir()
        for name in names:
            agents, rows = _pool_log(
                name, out / name / "features" / FEATURES_SUBDIR, tmp / FEATURES_SUBDIR, run_id
            )
            counts[name] = {"agents": agents, "rows": rows}
        write_manifest(
            tmp,
            stage=POOLED_STAGE,
            params=params,
            extra={
                "run_id": run_id,
                "sources": sources,
                "logs": counts,
                "agent_id_format": "<log>/<agent_id>",
            },
        )
    log.info("pooled features of %d logs into %s", len(names), dest)
    return dest


def _same(recorded: Mapping[str, Any], options: Mapping[str, Any]) -> bool:
    def norm(value: Any) -> str:
        return json.dumps(value, sort_keys=True, default=str)

    return all(norm(recorded.get(k)) == norm(v) for k, v in options.items())


def _call_pinned(fn: Callable[[Any], Any], item: Any) -> Any:
    from .task import pinned_threads

    with pinned_threads():
        return fn(item)


def pinned_map(client: Any) -> Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]]:
    """A ``map_fn`` for :func:`hsitool.causal.discover`: one task of ``client`` per item, with
    BLAS/OpenMP pinned to one thread inside the task (the cluster's parallelism is the tasks)."""
    from hsitool.causal.parallel import client_map

    base = client_map(client)

    def map_fn(fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterable[Any]:
        return base(functools.partial(_call_pinned, fn), items)

    return map_fn


def discover_pooled(
    out_dir: str | Path,
    params: DiscoverParams | None = None,
    *,
    map_fn: Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]] | None = None,
) -> Path:
    """``run_discover`` over ``out_dir/_pooled`` into ``out_dir/_pooled_discover``.

    Skipped when that folder's manifest already records the same pooled features (hash) and the
    same ``params`` (:class:`~hsitool.causal.params.DiscoverParams`, None: the defaults).
    Without ``map_fn`` it runs with BLAS/OpenMP pinned to one thread (as one cluster task next
    to others); with ``map_fn`` (e.g. :func:`pinned_map` of a client) the caller's process only
    loads, merges and writes, and PCMCI's tests run through ``map_fn``, one task per target
    variable and step, giving the same graph.
    """
    from hsitool.causal import run_discover

    from .task import pinned_threads

    out = Path(out_dir)
    pooled, dest = out / POOLED_DIR, out / POOLED_GRAPH_DIR
    if not (pooled / FEATURES_SUBDIR).is_dir():
        raise BatchError(f"{out}: no pooled features (run pool_features first)")
    p = params or DiscoverParams()
    digest = file_sha256(pooled)
    previous = read_manifest(dest, corrupt="none")
    if (
        previous is not None
        and (previous.get("inputs") or [{}])[0].get("sha256") == digest
        and _same(previous.get("params", {}), to_plain(p))
        and (dest / "graph.json").is_file()
    ):
        log.info("pooled graph up to date: %s", dest)
        return dest
    if map_fn is not None:
        run_discover(pooled, dest, p, map_fn=map_fn)
        return dest
    with pinned_threads():
        run_discover(pooled, dest, p)
    return dest
