"""BLAS / OpenMP thread pinning where small matrices dominate (GP fits, GPDC, PCMCI, predict).

OpenBLAS starts one thread per core. For the many small matrices of GP fitting (300 x 300
Cholesky factorisations) that is a loss, badly so on a loaded machine: 275 ms per factorisation
with the default threads against 0.7 ms with one (DESIGN.md, "BLAS threads"); THÖR exp-1 ran
in 6 min by default and 16 s pinned, with the same links and NMAE. So hsitool limits the pools
of the libraries already loaded (NumPy's OpenBLAS, scikit-learn's OpenMP) with threadpoolctl
around that work; environment variables such as ``OMP_NUM_THREADS`` would only reach libraries
loaded after they are set.

Escape hatch: the environment variable ``HSITOOL_BLAS_THREADS`` (read at each use):
unset or ``1`` = one thread (the default), ``N`` = at most N threads, ``default`` (or ``0``)
= leave the libraries' own settings alone (e.g. for large dense matrices on an idle machine).
Entries nest: only the outermost one calls threadpoolctl (about 3 ms), so wrapping both a stage
and the functions it calls costs nothing extra.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
from collections.abc import Callable, Iterator
from typing import ParamSpec, TypeVar, cast

from hsitool.errors import HsiError

__all__ = ["THREADS_ENV", "blas_threads", "pinned", "prefetch", "small_matrix_threads"]

THREADS_ENV = "HSITOOL_BLAS_THREADS"

_P = ParamSpec("_P")
_R = TypeVar("_R")
_state = threading.local()


def blas_threads() -> int | None:
    """Threads to allow from ``HSITOOL_BLAS_THREADS``: None = library defaults, else >= 1."""
    text = os.environ.get(THREADS_ENV, "1").strip().lower()
    if text in ("default", "0", "none", ""):
        return None
    try:
        n = int(text)
    except ValueError:
        raise HsiError(
            f"{THREADS_ENV}={text!r}: expected a number of threads or 'default'"
        ) from None
    if n < 0:
        raise HsiError(f"{THREADS_ENV}={text!r}: expected a number of threads or 'default'")
    return n


@contextlib.contextmanager
def small_matrix_threads() -> Iterator[None]:
    """Limit BLAS/OpenMP pools to :func:`blas_threads` inside the block (re-entrant)."""
    depth = getattr(_state, "depth", 0)
    limit = blas_threads() if depth == 0 else None
    _state.depth = depth + 1
    try:
        if limit is None:
            yield
            return
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=limit):
            yield
    finally:
        _state.depth = depth


def pinned(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorator: run ``fn`` inside :func:`small_matrix_threads`."""

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with small_matrix_threads():
            return fn(*args, **kwargs)

    wrapper.pins_threads = True  # type: ignore[attr-defined]  # checked by the tests
    return wrapper


_T = TypeVar("_T")
_DONE = object()


def prefetch(items: Iterator[_T], depth: int = 2, name: str = "hsitool-prefetch") -> Iterator[_T]:
    """Iterate ``items`` on a background thread, at most ``depth`` items ahead of the consumer.

    For a reader whose work releases the GIL (decompression, NumPy) feeding a consumer that
    computes: on two cores both run at once. The items and their order are those of
    ``items``; an exception raised by it is re-raised here, at the item where it happened;
    when the consumer stops early (break, exception, ``close()``) the thread stops at its next
    item and ``items`` is closed on it.
    """
    import queue

    q: queue.Queue[object] = queue.Queue(maxsize=max(depth, 1))
    stop = threading.Event()

    def put(obj: object) -> bool:
        while not stop.is_set():
            try:
                q.put(obj, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        try:
            for item in items:
                if not put(item):
                    break
            else:
                put(_DONE)
        except BaseException as err:  # handed to the consumer
            put(err)
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    try:
        while True:
            obj = q.get()
            if obj is _DONE:
                return
            if isinstance(obj, BaseException):
                raise obj
            yield cast(_T, obj)
    finally:
        stop.set()
        thread.join()
