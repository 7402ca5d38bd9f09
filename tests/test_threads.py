"""BLAS/OpenMP pinning: on by default where small matrices dominate, with an escape hatch."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from hsitool.causal import discover, predict
from hsitool.causal.fastgp import FastGPRegressor
from hsitool.causal.fastgpdc import gp_residuals
from hsitool.causal.parallel import mci_target, pc_target, run_pcmci
from hsitool.errors import HsiError
from hsitool.threads import THREADS_ENV, blas_threads, pinned, small_matrix_threads


def _threads() -> list[int]:
    np.linalg.cholesky(np.eye(3))  # OpenBLAS loaded
    return [int(d["num_threads"]) for d in threadpool_info()]


def test_default_pins_to_one_thread_and_restores(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    before = _threads()
    with small_matrix_threads():
        assert set(_threads()) == {1}
        with small_matrix_threads():  # nested: still pinned
            assert set(_threads()) == {1}
        assert set(_threads()) == {1}
    assert _threads() == before


def test_escape_hatch(monkeypatch: pytest.MonkeyPatch) -> None:
    before = _threads()
    monkeypatch.setenv(THREADS_ENV, "default")
    assert blas_threads() is None
    with small_matrix_threads():
        assert _threads() == before
    monkeypatch.setenv(THREADS_ENV, "2")
    with small_matrix_threads():
        assert max(_threads()) <= 2
    monkeypatch.setenv(THREADS_ENV, "many")
    with pytest.raises(HsiError, match=THREADS_ENV):
        blas_threads()


def test_pinned_decorator_runs_inside(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)

    @pinned
    def inside() -> list[int]:
        return _threads()

    assert set(inside()) == {1}


@pytest.mark.parametrize(
    "fn",
    [discover, predict, run_pcmci, pc_target, mci_target, gp_residuals, FastGPRegressor.fit],
)
def test_small_matrix_work_is_pinned(fn: object) -> None:
    """The stages and the GP work a user reaches (API or CLI) run pinned by default."""
    assert getattr(fn, "pins_threads", False), fn


def test_prefetch_keeps_order_raises_where_the_source_did_and_stops_early() -> None:
    from collections.abc import Iterator

    from hsitool.threads import prefetch

    assert list(prefetch(iter(range(100)), depth=3)) == list(range(100))

    def failing() -> Iterator[int]:
        yield 1
        yield 2
        raise ValueError("bad row 3")

    got: list[int] = []
    with pytest.raises(ValueError, match="bad row 3"):
        for item in prefetch(failing()):
            got.append(item)
    assert got == [1, 2]

    closed: list[bool] = []

    def endless() -> Iterator[int]:
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.append(True)

    gen = prefetch(endless(), depth=2)
    assert [next(gen) for _ in range(5)] == [0, 1, 2, 3, 4]
    gen.close()  # the consumer stops: the thread stops and closes the source
    assert closed == [True]
