"""Stability of links: how often PCMCI selects each link over seeded resamples.

Two kinds of resample (``DiscoverParams.resample_fraction``):

- **reruns** (fraction 1, the default): every resample is all the samples, with its own test
  seed. On real data that seed moves the decisions a lot: gpdc-fast's GP hyper-parameter
  subsample and Nyström points, the Monte-Carlo null, and through them the PC step's parent
  sets, which every later MCI test conditions on (ETH seq_eth: 5 or 6 links per seed; the
  simulator's human-goal log, same data: d_g -> v at p 0.000 or 0.850). Reruns keep the full
  sample's power, so links that one run finds on a short log survive.
- **half-subsamples** (fraction 0.5, stability selection, Meinshausen & Buhlmann 2010): each
  series is cut into non-overlapping blocks of ``block`` steps (the last block takes the
  remainder; a series shorter than two blocks is one block); a resample draws ``fraction`` of
  all blocks, over agents and time, *without replacement*, and joins the drawn blocks that
  follow each other in a series again (so no lagged pair is lost between them, and none
  bridges a gap). They also cover the variation of the data, but half of a short log is too
  little for the tests to decide (docs/causal.md, "Stable links").

A link is *selected* in a resample when it is significant at ``alpha`` and its strength is at
least ``min_strength`` in absolute value; its *frequency* is the share of resamples selecting it.

Why not the bootstrap (drawing with replacement, as ``--bootstrap`` did before): a bootstrap
resample repeats about a third of its blocks, and moving blocks overlap, so it holds far fewer
distinct samples than its length. The independence tests take every row as a new observation
(GPDC's null distribution is that of ``T`` independent pairs, ParCorr's degrees of freedom are
``T - 2 - dim``), so on a resample the p-values are too small and links look more stable than
they are: measured on independent AR(1) series with ParCorr at alpha 0.05, the bootstrap
selected false links in ~25-50 % of resamples (see tests/causal/test_stability.py), halves
without replacement in ~5 %, as alpha says. A half-sample has no repeated row, so the tests'
nominal sample size is the true one.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hsitool.causal.data import SeriesSet
from hsitool.causal.parallel import MapFn, run_pcmci

__all__ = [
    "DEFAULT_FRACTION",
    "Selection",
    "half_subsample",
    "rerun_seeds",
    "selection_frequency",
]

log = logging.getLogger(__name__)

#: share of the blocks in one half-subsample (stability selection's n / 2)
DEFAULT_FRACTION = 0.5


def _blocks(data: SeriesSet, block: int) -> list[tuple[int, int, int]]:
    """(series index, start, end) of the non-overlapping blocks of every series."""
    out: list[tuple[int, int, int]] = []
    for k, s in enumerate(data.series):
        n = len(s.t)
        if n < 2 * block:
            out.append((k, 0, n))
            continue
        starts = list(range(0, n - block + 1, block))
        for i, a in enumerate(starts):
            b = n if i == len(starts) - 1 else a + block
            out.append((k, a, b))
    return out


def half_subsample(
    data: SeriesSet,
    rng: np.random.Generator,
    *,
    block: int,
    min_length: int,
    fraction: float = DEFAULT_FRACTION,
) -> list[np.ndarray]:
    """One resample: ``fraction`` of the blocks drawn without replacement, as datasets.

    Consecutive drawn blocks of a series are joined into one dataset; a dataset shorter than
    ``min_length`` is kept only when nothing else is drawn (never an empty resample).
    """
    blocks = _blocks(data, max(block, min_length))
    n_draw = max(1, math.ceil(fraction * len(blocks)))
    picks = np.sort(rng.choice(len(blocks), size=min(n_draw, len(blocks)), replace=False))
    out: list[np.ndarray] = []
    run: tuple[int, int, int] | None = None
    for p in picks.tolist():
        k, a, b = blocks[p]
        if run is not None and run[0] == k and run[2] == a:
            run = (k, run[1], b)
            continue
        if run is not None:
            out.append(data.series[run[0]].values[run[1] : run[2]])
        run = (k, a, b)
    assert run is not None
    out.append(data.series[run[0]].values[run[1] : run[2]])
    long = [x for x in out if len(x) >= min_length]
    return long or out


@dataclass(frozen=True)
class Selection:
    """What the resamples say of every link ``[i, j, tau]``.

    ``frequency`` is the share of resamples selecting it; ``strength`` and ``p_value`` are the
    medians over the resamples (the figures a rerun-based graph reports).
    """

    frequency: np.ndarray
    strength: np.ndarray
    p_value: np.ndarray


def rerun_seeds(seed: int, n: int) -> list[int]:
    """The test seeds of the ``n`` reruns of ``seed``: ``seed * n + b``, so the reruns of two
    seeds never share a test seed (seed 0's first rerun is the single run of seed 0)."""
    return [seed * n + b for b in range(n)]


def selection_frequency(
    draw: Callable[[int], Sequence[np.ndarray]],
    variables: Sequence[str],
    seeds: Sequence[int],
    *,
    min_strength: float,
    run: dict[str, Any],
    assumptions: dict[int, dict[tuple[int, int], str]],
    map_fn: MapFn | None = None,
    label: str = "half-samples",
) -> Selection:
    """PCMCI on resample ``b`` (``draw(b)`` gives its datasets) with test seed ``seeds[b]``:
    the share selecting each link (significant and ``|strength| >= min_strength``), and the
    median strength and p-value."""
    from hsitool.progress import progress

    n = len(seeds)
    shape = (n, len(variables), len(variables), int(run["tau_max"]) + 1)
    selected = np.zeros(shape, bool)
    vals, pvals = np.zeros(shape), np.ones(shape)
    with progress(f"stability ({run['test']}, {n} {label})", total=n) as bar:
        for b, test_seed in enumerate(seeds):
            found, val, pval = run_pcmci(
                list(draw(b)),
                variables,
                seed=int(test_seed),
                assumptions=assumptions,
                map_fn=map_fn,
                **run,
            )
            selected[b] = found & (np.abs(val) >= min_strength)
            vals[b], pvals[b] = val, pval
            bar.advance()
    return Selection(
        frequency=np.asarray(selected.mean(axis=0)),
        strength=np.asarray(np.median(vals, axis=0)),
        p_value=np.asarray(np.median(pvals, axis=0)),
    )
