"""Temporary output files of :class:`~hsitool.ingest.writer.TrackWriter`: ``.NAME.<pid>.tmp``.

A conversion killed with SIGKILL (or by a power loss) cannot remove its temporary file; the next
writer of the same output removes the ones whose process no longer exists.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

__all__ = ["remove_stale_temps", "temp_path"]

log = logging.getLogger(__name__)


def temp_path(path: Path, pid: int | None = None) -> Path:
    """The temporary file a writer of ``path`` in process ``pid`` (default: this one) uses."""
    return path.with_name(f".{path.name}.{os.getpid() if pid is None else pid}.tmp")


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one of another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: alive but not ours; anything else: do not guess
        return True
    return True


def remove_stale_temps(path: str | Path) -> list[Path]:
    """Remove ``.NAME.<pid>.tmp`` files beside ``path`` left by writers that no longer run.

    A killed conversion (SIGKILL, power loss) cannot clean up after itself; the next writer of the
    same output removes those temporary files whose process is gone. Files of running processes
    (a concurrent conversion) and of this process are kept. Returns the removed paths.
    """
    path = Path(path)
    prefix = f".{path.name}."
    removed: list[Path] = []
    try:
        names = os.listdir(path.parent)
    except OSError:
        return removed
    for name in sorted(names):
        middle = name[len(prefix) : -len(".tmp")]
        if not (name.startswith(prefix) and name.endswith(".tmp") and middle.isdigit()):
            continue
        pid = int(middle)
        if pid <= 0 or pid == os.getpid() or _pid_alive(pid):
            continue
        stale = path.parent / name
        try:
            stale.unlink()
        except FileNotFoundError:  # another writer removed it first
            continue
        log.warning("removed stale temporary file %s (process %d is gone)", stale, pid)
        removed.append(stale)
    return removed
