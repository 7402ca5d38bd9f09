"""One log's work, as run inside a Dask worker: a pure function of (input path, parameters).

:func:`process_log` hashes the input, skips the log when its folder's manifest already records
the same input hash, stages and parameters and every file it recorded is unchanged (SHA-256: a
flipped bit or an emptied file is redone, not trusted), and otherwise runs the stages in a
temporary folder beside the final one (:func:`hsitool.atomic.atomic_dir`), renamed into place
only when every stage and the manifest are written. It returns a small JSON-able dict and never
raises for a failing log (the error goes into the dict), so the client decides about retries.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hsitool.atomic import atomic_dir
from hsitool.errors import HsiError
from hsitool.manifest import file_sha256, read_manifest, write_manifest
from hsitool.params import to_plain
from hsitool.runfile import RunConfig

from .stages import Stage, StageContext, stage_outcome

__all__ = [
    "MANIFEST_STAGE",
    "THREAD_ENV",
    "LogTask",
    "damage",
    "file_hashes",
    "finished",
    "is_done",
    "pinned_threads",
    "process_log",
]

log = logging.getLogger(__name__)

MANIFEST_STAGE = "batch"
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class LogTask:
    """Everything a worker needs to process one log (paths are absolute): the stages, the
    run's parameter objects (``config``, what the built-in stages get whole) and the options
    of your own stages (as given)."""

    name: str
    source: str
    final_dir: str
    fmt: str
    stages: tuple[Stage, ...]
    config: RunConfig
    options: dict[str, Any]
    resume: bool = True

    @property
    def params(self) -> dict[str, Any]:
        """The parameters a finished log is compared on (besides the input hash): the
        objects of the built-in stages run (as plain values), your stages' options."""
        return {
            "fmt": self.fmt,
            "stages": [s.name for s in self.stages],
            "run": {s.name: stage_run(self.config, s.name) for s in self.stages if not s.func},
            "options": {s.name: self.options.get(s.name, {}) for s in self.stages if s.func},
        }


def stage_run(config: RunConfig, name: str) -> dict[str, Any]:
    """The parameters built-in stage ``name`` runs with, as plain values."""
    from hsitool.steps import on_training_rows

    if name == "ingest":
        return {"format": config.format, **to_plain(config.ingest)}
    if name == "discover":  # on predict's training rows, as the step runs it
        return to_plain(on_training_rows(config))
    return to_plain(getattr(config, name))


@contextlib.contextmanager
def pinned_threads() -> Iterator[None]:
    """One BLAS/OpenMP thread inside a task: the cluster's parallelism is one task per core.

    Environment variables only reach libraries loaded later (and subprocesses); threadpoolctl
    limits the pools already loaded (NumPy's OpenBLAS, scikit-learn's OpenMP).
    """
    for key, value in THREAD_ENV.items():
        os.environ.setdefault(key, value)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - comes with scikit-learn
        yield
        return
    with threadpool_limits(limits=1):
        yield


def file_hashes(folder: Path, known: Mapping[str, str] | None = None) -> dict[str, str]:
    """``relative path -> sha256`` of every file below ``folder`` but its own manifest.json
    (``known``: digests already computed, e.g. of the input a log.mcap links to)."""
    known = known or {}
    hashes = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p != folder / "manifest.json":
            rel = p.relative_to(folder).as_posix()
            hashes[rel] = known.get(rel) or file_sha256(p)
    return hashes


def damage(final: Path, manifest: dict[str, Any]) -> str | None:
    """Why a finished log's folder no longer holds what its manifest recorded, else None.

    Every file written is recorded with its SHA-256 (``files``): a missing, changed (a flipped
    bit, an emptied graph.json) or added file below an artefact folder is damage. A manifest
    without hashes (an older hsitool) cannot be verified, so it counts as damage too.
    """
    recorded = manifest.get("files")
    if not isinstance(recorded, dict):
        return "its manifest records no file hashes (written by an older hsitool)"
    for rel, digest in sorted(recorded.items()):
        path = final / rel
        if not path.is_file():
            return f"{rel} is missing"
        if file_sha256(path) != digest:
            return f"{rel} changed since it was written (SHA-256 differs)"
    for rel in manifest.get("artefacts", []):
        folder = final / rel
        if rel.endswith("/") and folder.is_dir():
            added = sorted(
                p.relative_to(final).as_posix()
                for p in folder.rglob("*")
                if p.is_file() and p.relative_to(final).as_posix() not in recorded
            )
            if added:
                return f"{added[0]} was added after the log was written"
        elif not (final / rel).exists():
            return f"{rel} is missing"
    return None


def is_done(final: Path, digest: str, params: dict[str, Any]) -> dict[str, Any] | None:
    """The manifest of a finished log with this input hash and these parameters whose files
    are all as written (:func:`damage`), else None."""
    found = finished(final, digest, params)
    return found if found is not None and damage(final, found) is None else None


def former_layout(final: Path) -> bool:
    """A log folder of a batch before the one layout (``discover/``, stage options as dicts):
    read to say why it is redone, never skipped."""
    manifest = read_manifest(final, corrupt="none") if final.is_dir() else None
    params = manifest.get("params") if manifest else None
    return (
        manifest is not None
        and manifest.get("stage") == MANIFEST_STAGE
        and isinstance(params, dict)
        and "run" not in params
    )


def finished(final: Path, digest: str, params: dict[str, Any]) -> dict[str, Any] | None:
    """The manifest of a log finished with this input hash and these parameters (its files
    not yet verified), else None."""
    manifest = read_manifest(final, corrupt="none") if final.is_dir() else None
    if manifest is None or manifest.get("stage") != MANIFEST_STAGE:
        return None
    inputs = manifest.get("inputs") or [{}]
    if manifest.get("params") != params or inputs[0].get("sha256") != digest:
        return None
    return manifest


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _error_text(err: BaseException) -> str:
    return str(err) if isinstance(err, HsiError) else f"{type(err).__name__}: {err}"


def process_log(task: LogTask) -> dict[str, Any]:
    """Run ``task``'s stages on its log; return its summary (status ok, skipped or failed)."""
    from hsitool.progress import set_quiet
    from hsitool.staging import relocate
    from hsitool.steps import RunState, final_names_in_logs, finish, run_steps

    set_quiet(True)  # workers share the user's terminal: the client draws the only bar
    start = time.perf_counter()
    final = Path(task.final_dir)
    params = task.params
    result: dict[str, Any] = {
        "name": task.name,
        "input": task.source,
        "status": "failed",
        "rows": None,
        "dropped": 0,
        "seconds": 0.0,
        "artefacts": [],
        "stages": {},
        "error": None,
        "failed_stage": None,
        "worker": _worker_id(),
    }
    current = "hash"
    try:
        digest = file_sha256(task.source)
        done = finished(final, digest, params) if task.resume else None
        if task.resume and former_layout(final):
            old = "written by an hsitool before the pipeline's layout (discover/ is now graph/)"
            log.warning("%s: redoing the log: %s", task.name, old)
            result["redone"] = old
        if done is not None and (why := damage(final, done)) is not None:
            log.warning("%s: redoing the log: %s", task.name, why)
            result["redone"] = why
            done = None
        if done is not None:
            result.update(
                status="skipped",
                rows=done.get("rows"),
                dropped=done.get("dropped", 0),
                artefacts=list(done.get("artefacts", [])),
                stages=done.get("stage_info", {}),
            )
            return result
        rows: int | None = None
        dropped = 0
        artefacts: list[str] = []
        info: dict[str, Any] = {}
        with pinned_threads(), atomic_dir(final) as work, final_names_in_logs(work, final):
            work.chmod(0o777 & ~_umask())  # mkdtemp makes it private; the result is not
            ctx = StageContext(Path(task.source), task.fmt, work)
            state = RunState(ctx.layout, task.config)  # the pipeline's steps, on this log
            for stage in task.stages:
                current = stage.name
                t0 = time.perf_counter()
                if stage.func is None:
                    run_steps(state, [stage.name], label=task.name)
                    outcome = stage_outcome(stage.name, state, ctx)
                else:
                    outcome = stage.func(ctx, dict(task.options.get(stage.name, {})))
                artefacts.extend(outcome.artefacts)
                dropped += outcome.dropped
                if rows is None and outcome.rows is not None:
                    rows = outcome.rows
                facts = {  # paths inside the temporary folder mean nothing afterwards
                    k: v
                    for k, v in outcome.info.items()
                    if not (isinstance(v, str) and str(work) in v)
                }
                info[stage.name] = {**facts, "seconds": round(time.perf_counter() - t0, 3)}
                log.debug("%s: stage %s done", task.name, stage.name)
            current = "report"
            artefacts.extend(finish(state))  # log.mcap of an MCAP input, report.md
            relocate(work, final)  # the reports name the log's folder, not this temporary
            current = "manifest"
            known = {"log.mcap": digest} if task.fmt == "mcap" else {}  # the input's link
            write_manifest(
                work,
                stage=MANIFEST_STAGE,
                params=params,
                extra={
                    "inputs": [{"path": task.source, "sha256": digest}],
                    "run": task.config.to_plain(),  # a run file: pipeline --config
                    "log": task.name,
                    "rows": rows,
                    "dropped": dropped,
                    "artefacts": artefacts,
                    "stage_info": info,
                    "files": file_hashes(work, known),  # what resume verifies before skipping
                },
            )
        result.update(status="ok", rows=rows, dropped=dropped, artefacts=artefacts, stages=info)
    except Exception as err:  # a failing log is reported, never raised: see module docstring
        result.update(error=_error_text(err), failed_stage=current)
        log.debug("%s failed in %s", task.name, current, exc_info=True)
    finally:
        result["seconds"] = round(time.perf_counter() - start, 3)
    return result
