"""Compiled kernels: plain typed Python functions compiled by numba on first call.

``@kernel`` leaves the function importable without numba being imported (``hsitool --help`` and
modules that never call a kernel stay fast); the first call compiles it with ``nogil=True`` and
``cache=True`` (numba keeps the machine code in ``__pycache__``, or in its user cache directory
when that is not writable), so only the first run on a machine pays the compilation. Kernels
work on NumPy arrays and scalars only and write their results into arrays they are given.

Why compiled code at all: the features stage walks every state once, per agent, in order (the
resampler's interpolation and segment counters) and per time step over nearby agents (the
closest obstacle); as NumPy array programs both take several passes over temporaries, and as a
k-d tree the neighbour search was the largest single cost (bench/bench_features.py, numbers in
docs/features.md).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Generic, ParamSpec, TypeVar

__all__ = ["kernel"]

P = ParamSpec("P")
R = TypeVar("R")


class _Kernel(Generic[P, R]):
    """A function compiled with numba on its first call."""

    def __init__(self, fn: Callable[P, R]) -> None:
        self.fn = fn
        self.compiled: Callable[P, R] | None = None
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__

    def __call__(self, *args: P.args, **kwargs: P.kwargs) -> R:
        if self.compiled is None:
            self.compiled = _compile(self.fn)
        return self.compiled(*args, **kwargs)


def _compile(fn: Callable[P, R]) -> Callable[P, R]:
    if os.environ.get("HSITOOL_NO_JIT"):  # plain Python (debugging; very slow)
        return fn
    import numba

    out: Callable[P, R] = numba.njit(cache=True, nogil=True)(fn)
    return out


def kernel(fn: Callable[P, R]) -> _Kernel[P, R]:
    """Mark ``fn`` as a compiled kernel (see the module docstring)."""
    return _Kernel(fn)
