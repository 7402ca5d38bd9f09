"""Logging set-up and rich progress bars shared by every command."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from typing import Protocol

__all__ = ["Progress", "configure_logging", "progress", "set_quiet"]

_QUIET = False


def set_quiet(quiet: bool) -> None:
    """Silence progress bars (and info logging) process-wide."""
    global _QUIET
    _QUIET = quiet


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Route hsitool's ``logging`` to stderr through rich."""
    from rich.console import Console
    from rich.logging import RichHandler

    set_quiet(quiet)
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 0 else logging.INFO)
    # rich's default console is stdout: results would mix with the log in a pipe
    handler = RichHandler(
        console=Console(stderr=True),
        show_time=False,
        show_path=False,
        markup=False,
        rich_tracebacks=False,
    )
    root = logging.getLogger("hsitool")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


class Progress(Protocol):
    def advance(self, amount: float = 1) -> None: ...

    def total(self, total: float | None) -> None: ...


class _Bar:
    def __init__(self, bar: object, task: object) -> None:
        self._bar = bar
        self._task = task

    def advance(self, amount: float = 1) -> None:
        self._bar.update(self._task, advance=amount)  # type: ignore[attr-defined]

    def total(self, total: float | None) -> None:
        self._bar.update(self._task, total=total)  # type: ignore[attr-defined]


class _Null:
    def advance(self, amount: float = 1) -> None:
        pass

    def total(self, total: float | None) -> None:
        pass


@contextlib.contextmanager
def progress(description: str, total: float | None = None) -> Iterator[Progress]:
    """A rich progress bar on stderr (nothing when quiet or when stderr is not a terminal)."""
    import sys

    if _QUIET or not sys.stderr.isatty():
        yield _Null()
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.progress import Progress as RichProgress

    with RichProgress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=total)
        yield _Bar(bar, task)
