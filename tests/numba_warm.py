"""pytest plugin (``-p numba_warm`` in pyproject.toml): with pytest-xdist, compile the numba
kernels once in the controller before the workers start.

Each worker would otherwise compile hsitool's kernels (``hsitool.features.jit``) and dcor's
(through tigramite's GPDC) at the same time and write the same on-disk caches; concurrently
generated numba caches can crash a process (numba issue #4807), and a CI run lost a worker
that way. After this the workers only load the caches. Without xdist (``-n 0``) nothing runs.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from hsitool.features.params import FeatureParams

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker
        return
    workers = config.getoption("numprocesses", default=None)
    if not workers or workers == 0:
        return
    warm()


def warm() -> None:
    """Run every compiled kernel once, with the argument types of a real run."""
    import dcor
    import numpy as np

    from hsitool.features import compute_features

    with tempfile.TemporaryDirectory() as tmp:
        compute_features(
            SAMPLES / "human_goal_thor.mcap", Path(tmp) / "hg", FeatureParams(rate=5.0)
        )
        compute_features(
            SAMPLES / "moving_obstacles_atc.mcap",
            Path(tmp) / "mo",
            FeatureParams(
                scenario="moving-obstacles",
                goal_source=str(SAMPLES / "moving_obstacles_atc_goals.csv"),
                rate=5.0,
            ),
        )
    x = np.random.default_rng(0).normal(size=64)
    for method in ("naive", "avl", "mergesort"):
        dcor.distance_correlation(x, x**2, method=method)
