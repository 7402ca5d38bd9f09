"""Fixtures of the causal tests: features folders built from synthetic SCMs with known graphs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from causal_synth import simulate_scm, write_features


@pytest.fixture
def make_features(tmp_path: Path) -> Callable[..., Path]:
    """Factory: ``make_features(scenario, seed=0, **scm)`` -> a features folder."""
    counter = iter(range(1000))

    def make(
        scenario: str = "human-goal", *, seed: int = 0, name: str | None = None, **scm: int | float
    ) -> Path:
        table = simulate_scm(scenario, seed=seed, **scm)  # type: ignore[arg-type]
        folder = tmp_path / (name or f"features{next(counter)}")
        return write_features(table, folder, scenario)

    return make
