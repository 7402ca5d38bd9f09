"""Conditional-independence tests by name, for PCMCI.

- ``gpdc``: tigramite's GPDC with ``significance='analytic'`` (the paper's test; the reference).
- ``gpdc-fast``: :class:`hsitool.causal.fastgpdc.FastGPDC` (same decisions, much faster).
- ``parcorr``: tigramite's partial correlation (linear; milliseconds).
- ``cmiknn``: tigramite's nearest-neighbour conditional mutual information, shuffle test
  (``sig_blocklength`` set explicitly: tigramite's automatic block length breaks on numpy 2.4).

tigramite and the fast test are imported only when a test is built.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from hsitool.errors import CausalError

__all__ = ["TEST_NAMES", "make_test"]

TEST_NAMES: tuple[str, ...] = ("gpdc", "gpdc-fast", "parcorr", "cmiknn")


def _gpdc(seed: int) -> Any:
    from tigramite.independence_tests.gpdc import GPDC

    return GPDC(significance="analytic", seed=seed, verbosity=0)


def _gpdc_fast(seed: int) -> Any:
    try:
        from hsitool.causal.fastgpdc import FastGPDC
    except ImportError as err:
        raise CausalError(f"test 'gpdc-fast' is not available: {err}") from err
    kwargs: dict[str, Any] = {}
    params = inspect.signature(FastGPDC).parameters
    if "seed" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
        kwargs["seed"] = seed
    return FastGPDC(**kwargs)


def _parcorr(seed: int) -> Any:
    from tigramite.independence_tests.parcorr import ParCorr

    return ParCorr(significance="analytic", seed=seed, verbosity=0)


def _cmiknn(seed: int) -> Any:
    from tigramite.independence_tests.cmiknn import CMIknn

    return CMIknn(
        significance="shuffle_test",
        sig_samples=200,
        sig_blocklength=3,
        workers=1,
        seed=seed,
        verbosity=0,
    )


_REGISTRY: dict[str, Callable[[int], Any]] = {
    "gpdc": _gpdc,
    "gpdc-fast": _gpdc_fast,
    "parcorr": _parcorr,
    "cmiknn": _cmiknn,
}


def make_test(name: str, *, seed: int = 0) -> Any:
    """A fresh tigramite ``CondIndTest`` for ``name`` (one of :data:`TEST_NAMES`)."""
    try:
        factory = _REGISTRY[name]
    except KeyError as err:
        raise CausalError(f"unknown test '{name}' (choose from {', '.join(TEST_NAMES)})") from err
    return factory(seed)
