"""PCMCI split per target variable (``map_fn``): same graph.json as the serial run."""

from __future__ import annotations

import pickle
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import pytest

from hsitool.causal import run_discover
from hsitool.causal.parallel import mci_target, pc_target
from hsitool.causal.params import DiscoverParams


class RecordingMap:
    """The builtin ``map`` through pickle (as a cluster would ship the tasks), recording calls."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def __call__(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> list[Any]:
        items = [pickle.loads(pickle.dumps(item)) for item in items]
        self.calls.append((fn.__name__, len(items)))
        fn = pickle.loads(pickle.dumps(fn))
        return [pickle.loads(pickle.dumps(r)) for r in map(fn, items)]


@pytest.mark.parametrize(
    ("test", "options"),
    [
        ("parcorr", {"tau_max": 2, "require": ["v->d_g"], "bootstrap": 2}),
        ("gpdc-fast", {"resamples": 0}),
    ],
)
def test_split_gives_the_serial_graph_json(
    make_features: Callable[..., Path], tmp_path: Path, test: str, options: dict[str, Any]
) -> None:
    features = make_features("moving-obstacles", seed=2, length=150)  # 2 agents: T = 300
    run_discover(features, tmp_path / "serial", DiscoverParams(test=test, seed=3, **options))
    run_discover(
        features, tmp_path / "builtin", DiscoverParams(test=test, seed=3, **options), map_fn=map
    )
    recorder = RecordingMap()
    graph = run_discover(
        features, tmp_path / "rec", DiscoverParams(test=test, seed=3, **options), map_fn=recorder
    )
    serial = (tmp_path / "serial" / "graph.json").read_text()
    assert (tmp_path / "builtin" / "graph.json").read_text() == serial
    assert (tmp_path / "rec" / "graph.json").read_text() == serial
    assert graph.links  # a real graph, not an empty agreement
    runs = int(options.get("bootstrap", 0)) or 1  # reruns on all samples: no separate run
    assert recorder.calls == [("pc_target", 3), ("mci_target", 3)] * runs


def test_order_dependent_test_runs_serially() -> None:
    from causal_synth import simulate_scm

    from hsitool.causal import discover

    recorder = RecordingMap()
    graph = discover(
        simulate_scm("human-goal", seed=0, length=30),
        DiscoverParams(test="cmiknn"),
        map_fn=recorder,
    )
    assert recorder.calls == []  # cmiknn's shuffle test draws per test: a split would differ
    assert graph.test == "cmiknn"


def test_tasks_need_a_target() -> None:
    from hsitool.causal.parallel import PcmciJob
    from hsitool.errors import CausalError

    job = PcmciJob((), (), "parcorr", 0, 1, 1, 0.05, 0.05, {})
    with pytest.raises(CausalError):
        pc_target(job)
    with pytest.raises(CausalError):
        mci_target(job.for_target(0))
