"""Run the stages over many logs on Dask distributed: a local cluster or an existing one.

The client side of a batch: check inputs and parameters, name the output folders, start a
``LocalCluster`` (processes, one thread each) or connect to ``scheduler`` (the same code path:
``Client(address)``), submit one :func:`~hsitool.batch.task.process_log` task per log, resubmit
logs whose stages raised (``retries`` times), show one progress bar, pool the features and write
``summary.json`` / ``summary.md``. Worker deaths are retried by Dask itself: ``retries=`` on
submit, and the scheduler's ``allowed-failures`` (set to ``retries`` on a cluster started here).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from hsitool.atomic import clean_stale
from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.errors import BatchError, HsiError
from hsitool.features.store import FEATURES_SUBDIR
from hsitool.progress import progress

from .names import log_names
from .params import BatchParams
from .pool import discover_pooled as discover_pooled_task
from .pool import pinned_map, pool_features
from .stages import STAGE_ORDER, Stage, batch_config, normalise_options, resolve_stages
from .summary import BatchSummary, LogResult, write_summary
from .task import MANIFEST_STAGE, THREAD_ENV, LogTask, process_log

__all__ = ["DEFAULT_STAGES", "open_client", "run"]

log = logging.getLogger(__name__)

DEFAULT_STAGES: tuple[str, ...] = STAGE_ORDER
Client = Any  # distributed.Client (untyped library: kept as Any for mypy --strict)
Future = Any  # distributed.Future


def _distributed() -> Any:
    import distributed

    return distributed


@contextlib.contextmanager
def open_client(
    *, workers: int | None, scheduler: str | None, n_tasks: int, retries: int = 1
) -> Iterator[tuple[Client, int]]:
    """A Dask client: to ``scheduler`` when given, else to a new local cluster of ``workers``
    processes (default: one per core, at most one per task) with one thread each and BLAS /
    OpenMP pinned to one thread. Yields the client and its worker count."""
    if scheduler is not None:
        if workers:
            log.warning("--workers is ignored with --scheduler: the cluster has its own workers")
        try:
            client = _distributed().Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as err:
            raise BatchError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from err
        try:
            yield client, len(client.scheduler_info().get("workers", {}))
        finally:
            client.close()
        return
    n = workers if workers else max(1, min(os.cpu_count() or 1, n_tasks))
    with _quiet_distributed():
        yield from _local_client(n, retries)


@contextlib.contextmanager
def _quiet_distributed() -> Iterator[None]:
    """Keep the in-process scheduler's start/stop chatter out of the user's terminal."""
    _distributed()  # importing distributed configures its loggers: do it first
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(max(level, logging.ERROR))
    try:
        yield
    finally:
        logger.setLevel(level)


def _local_client(n: int, retries: int) -> Iterator[tuple[Client, int]]:
    import dask

    dist = _distributed()
    env = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **THREAD_ENV}
    config = {
        "distributed.scheduler.allowed-failures": retries,
        "distributed.nanny.pre-spawn-environ": env,
    }
    with dask.config.set(config):
        cluster = dist.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # every listener (scheduler, nannies, workers, dashboard) on loopback: the cluster
            # has no authentication, so nothing else may reach it; ":0" alone binds 0.0.0.0
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",  # a free port: never clashes with another cluster
            silence_logs=logging.CRITICAL,  # shutdown races log harmless errors
        )
        try:
            client = dist.Client(cluster)
        except BaseException:
            cluster.close()
            raise
    log.info("local Dask cluster: %d worker(s), dashboard %s", n, client.dashboard_link)
    try:
        yield client, n
    finally:
        client.close()
        cluster.close()


def _ros_bags(folder: Path) -> list[Path]:
    """A ROS 2 bag folder is one bag; any other folder holds bags (.bag, .mcap, bag folders)."""
    from hsitool.ingest.ros import is_ros_bag

    if (folder / "metadata.yaml").is_file():
        return [folder]
    bags = sorted(p for p in folder.iterdir() if p.name[:1] != "." and is_ros_bag(p))
    if not bags:
        raise BatchError(f"{folder}: no ROS bags in this folder (*.bag, *.mcap, bag folders)")
    return bags


def _inputs(inputs: Sequence[str | Path], fmt: str = "") -> list[Path]:
    paths: list[Path] = []
    seen: set[Path] = set()
    for item in inputs:
        path = Path(item).expanduser()
        if not path.exists():
            raise BatchError(f"{item}: no such input file")
        for one in _ros_bags(path) if fmt == "ros" and path.is_dir() else [path]:
            resolved = one.resolve()
            if resolved in seen:
                log.warning("%s is given twice; processing it once", one)
                continue
            seen.add(resolved)
            paths.append(resolved)
    if not paths:
        raise BatchError("no input logs given")
    return paths


def _failed(task: LogTask, message: str) -> dict[str, Any]:
    return {"name": task.name, "input": task.source, "status": "failed", "error": message}


def _outcome(future: Future, task: LogTask) -> tuple[dict[str, Any], bool]:
    """The task's summary dict, and whether the client may resubmit it."""
    killed_worker = _distributed().KilledWorker
    try:
        doc: dict[str, Any] = future.result()
    except killed_worker as err:
        msg = f"worker died while processing this log, {err.allowed_failures + 1} time(s)"
        return _failed(task, msg), False
    except Exception as err:  # raised outside the stages (Dask's retries= already applied)
        return _failed(task, f"{type(err).__name__}: {err}"), False
    finally:
        future.release()
    return doc, doc.get("status") == "failed"


def _execute(
    client: Client, tasks: Sequence[LogTask], retries: int, results: dict[str, LogResult]
) -> None:
    """Run every task, resubmitting failed ones; fill ``results`` as logs finish."""
    attempts: dict[str, tuple[LogTask, int]] = {}

    def submit(task: LogTask, attempt: int) -> Future:
        key = f"hsitool-batch-{task.name}-{attempt}-{uuid.uuid4().hex[:8]}"
        future = client.submit(process_log, task, key=key, pure=False, retries=retries)
        attempts[future.key] = (task, attempt)
        return future

    queue = _distributed().as_completed([submit(t, 1) for t in tasks])
    try:
        with progress("logs", total=len(tasks)) as bar:
            for future in queue:
                task, attempt = attempts.pop(future.key)
                doc, may_retry = _outcome(future, task)
                if may_retry and attempt <= retries:
                    log.warning(
                        "%s: attempt %d failed in %s: %s; retrying",
                        task.name,
                        attempt,
                        doc.get("failed_stage"),
                        doc.get("error"),
                    )
                    queue.add(submit(task, attempt + 1))
                    continue
                result = LogResult.from_dict(doc, attempts=attempt)
                if result.redone:
                    log.warning("%s: redone on resume: %s", task.name, result.redone)
                if result.status == "failed":
                    where = f" in {result.failed_stage}" if result.failed_stage else ""
                    log.warning("%s failed%s: %s", task.name, where, result.error)
                else:
                    log.info("%s %s (%.1f s)", task.name, result.status, result.seconds)
                results[task.name] = result
                bar.advance(1)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel([f for f in queue.futures if not f.done()])
        raise


def _or_warning(what: str, call: Callable[[], Any]) -> Any:
    """``call()``, or None with a warning naming ``what`` when it raises (the logs are done:
    what follows them must not lose the summary)."""
    try:
        return call()
    except Exception as err:
        text = str(err) if isinstance(err, HsiError) else f"{type(err).__name__}: {err}"
        log.warning("%s failed: %s", what, text)
        return None


def _pool(client: Client, out: Path, results: Sequence[LogResult]) -> str | None:
    names = [
        r.name
        for r in results
        if r.status in ("ok", "skipped") and (out / r.name / "features" / FEATURES_SUBDIR).is_dir()
    ]
    if not names:
        return None
    pooled = _or_warning(
        "pooling the features",
        lambda: client.submit(pool_features, out, names, pure=False).result(),
    )
    return None if pooled is None else str(pooled)


def _discover_pooled(client: Client, out: Path, params: DiscoverParams) -> str | None:
    # here, not as one task: its independence tests are the tasks (one per target and step)
    graph = _or_warning(
        "pooled discovery", lambda: discover_pooled_task(out, params, map_fn=pinned_map(client))
    )
    return None if graph is None else str(graph)


def _leave_one_out(client: Client, out: Path, params: PredictParams) -> str | None:
    from .transfer import leave_one_log_out

    dest = _or_warning(
        "leave-one-log-out prediction",
        lambda: client.submit(leave_one_log_out, out, params, pure=False).result(),
    )
    if dest is None:
        return None
    log.info("leave-one-log-out prediction: %s", dest / "summary.md")
    return str(dest)


def _guard(
    out: Path,
    tasks: Sequence[LogTask],
    paths: Sequence[Path],
    pool: bool,
    discover_pooled: bool,
    force: bool,
) -> None:
    """Every output of the batch, checked before any work (:func:`hsitool.outputs.guard`)."""
    from hsitool.outputs import Output, file_output, folder_output, guard

    from .pool import POOLED_DIR, POOLED_GRAPH_DIR, POOLED_STAGE

    outputs: list[Output] = [folder_output(t.final_dir, MANIFEST_STAGE) for t in tasks]
    outputs += [file_output(out / n, "batch-summary") for n in ("summary.json", "summary.md")]
    if pool:
        outputs.append(folder_output(out / POOLED_DIR, POOLED_STAGE))
    if discover_pooled:
        outputs.append(folder_output(out / POOLED_GRAPH_DIR, "discover"))
    guard(outputs, paths, force=force)


def run(
    inputs: Sequence[str | Path],
    out_dir: str | Path,
    params: BatchParams | None = None,
    *,
    fmt: str,
    stages: Sequence[str | Stage] = DEFAULT_STAGES,
    stage_options: Mapping[str, Mapping[str, Any]] | None = None,
) -> BatchSummary:
    """Process every log in ``inputs`` through ``stages`` on a Dask cluster.

    Each log runs the pipeline's steps (:mod:`hsitool.steps`) of the built-in stages, with
    the stages' parameter objects built once from ``stage_options``, into the pipeline's
    layout ``out_dir/<log>/`` (see :mod:`hsitool.batch.stages`); the summary goes to
    ``out_dir/summary.json`` and ``summary.md``; with a features stage and ``pool``, the features
    of all finished logs are pooled in ``out_dir/_pooled`` (:func:`pool_features`), and with
    ``discover_pooled`` a discovery over them (``stage_options["discover"]``) into
    ``out_dir/_pooled_discover``, its independence tests spread over the cluster (one task per
    target variable and PCMCI step; same graph as a serial run). With ``leave_one_out`` (needs
    ``discover_pooled``) every log is then predicted by models trained on the others
    (:func:`hsitool.batch.transfer.leave_one_log_out`, ``stage_options["predict"]``) into
    ``out_dir/_leave_one_out``.
    ``stage_options`` maps a stage name to the fields of its parameter object (your own
    stages: their options), e.g. ``{"features": {"scenario": "moving-obstacles"},
    "discover": {"test": "parcorr"}}`` (the ``-O STAGE.KEY=VALUE`` of the CLI, as JSON values:
    they are recorded in the manifests and compared on resume).
    A failing log is reported in the summary; it does not stop the others. Outputs that would
    replace an input or a folder hsitool did not write are refused first unless ``force``.
    ``params`` (``workers``, ``scheduler``, ``retries``, ``resume``, ``pool``,
    ``discover_pooled``, ``leave_one_out``, ``force``) are the
    :class:`~hsitool.batch.params.BatchParams` (None: the defaults).
    """
    start = time.perf_counter()
    p = params or BatchParams()
    workers, scheduler, retries, resume = p.workers, p.scheduler, p.retries, p.resume
    pool, discover_pooled, leave_one_out = p.pool, p.discover_pooled, p.leave_one_out
    force = p.force
    options = normalise_options(stage_options)
    also = ("discover",) if discover_pooled else ()
    chosen = resolve_stages(stages, fmt, options, also=also)
    config = batch_config(fmt, options, [s.name for s in chosen])  # every log's run
    own = {s.name: options.get(s.name, {}) for s in chosen if s.func is not None}
    if discover_pooled and not (pool and any(s.name == "features" for s in chosen)):
        raise BatchError("discover_pooled needs the features stage and pooling")
    if leave_one_out and not discover_pooled:
        raise BatchError("leave_one_out needs discover_pooled (the pooled graph)")
    paths = _inputs(inputs, fmt)
    out = Path(out_dir).expanduser().resolve()
    if os.path.lexists(out) and not out.is_dir():
        from hsitool.errors import OutputError

        raise OutputError(out_dir, "exists and is not a folder; give an output folder")
    out.mkdir(parents=True, exist_ok=True)
    tasks = []
    for path, name in zip(paths, log_names(paths), strict=True):
        final = out / name
        if final.parent != out:  # names are single safe components; guard anyway
            raise BatchError(f"{path}: output name {name!r} escapes {out}")
        tasks.append(LogTask(name, str(path), str(final), fmt, chosen, config, own, resume))
    _guard(out, tasks, paths, pool, discover_pooled, force)
    results: dict[str, LogResult] = {}
    pooled: str | None = None
    pooled_graph: str | None = None
    n_workers: int | None = None
    try:
        with open_client(
            workers=workers, scheduler=scheduler, n_tasks=len(tasks), retries=retries
        ) as (client, n_workers):
            _execute(client, tasks, retries, results)
            for task in tasks:  # temporaries of workers killed mid-task (retried elsewhere)
                clean_stale(task.final_dir)
            if pool and any(s.name == "features" for s in chosen):
                pooled = _pool(client, out, list(results.values()))
            if discover_pooled and pooled:
                pooled_graph = _discover_pooled(client, out, config.discover)
            if leave_one_out and pooled_graph:
                _leave_one_out(client, out, config.predict)
    finally:
        logs = [
            results.get(t.name) or LogResult(t.name, t.source, "cancelled", attempts=0)
            for t in tasks
        ]
        summary = BatchSummary(
            out_dir=str(out),
            fmt=fmt,
            stages=[s.name for s in chosen],
            logs=logs,
            seconds=round(time.perf_counter() - start, 3),
            workers=n_workers,
            scheduler=scheduler,
            pooled=pooled,
            pooled_graph=pooled_graph,
            params={
                "options": options,
                "run": config.to_plain(),
                "retries": retries,
                "resume": resume,
            },
        )
        write_summary(out, summary)
    log.info(
        "batch: %d ok, %d skipped, %d failed in %.1f s",
        summary.count("ok"),
        summary.count("skipped"),
        summary.count("failed"),
        summary.seconds,
    )
    return summary
