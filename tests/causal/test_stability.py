"""Stability selection: half-subsamples without repeated rows, frequencies that mean what they
say on independent series, the graph keeping links by frequency and effect size."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from causal_synth import expected_links, simulate_scm

from hsitool.causal import CausalGraph, discover, run_discover
from hsitool.causal.data import Series, SeriesSet, block_bootstrap
from hsitool.causal.discover import _link_assumptions
from hsitool.causal.parallel import run_pcmci
from hsitool.causal.params import DiscoverParams
from hsitool.causal.stability import half_subsample, rerun_seeds
from hsitool.errors import OptionError


def _independent(n_agents: int = 20, length: int = 100, seed: int = 1) -> SeriesSet:
    """Three independent AR(1) series per agent: no cross link exists."""
    rng = np.random.default_rng(seed)
    series = []
    for a in range(n_agents):
        x = np.zeros((length, 3))
        for t in range(1, length):
            x[t] = 0.8 * x[t - 1] + rng.normal(size=3)
        series.append(Series(str(a), 0, np.arange(length, dtype=float), x))
    return SeriesSet(["a", "b", "c"], series)


def test_half_subsample_draws_half_the_blocks_without_repeating_a_row() -> None:
    data = _independent(n_agents=4, length=95)
    # tag every row with its agent and time so that repeats would show
    tagged = SeriesSet(
        data.variables,
        [
            Series(s.agent_id, 0, s.t, np.column_stack([np.full(len(s.t), k), s.t, s.t]))
            for k, s in enumerate(data.series)
        ],
    )
    out = half_subsample(tagged, np.random.default_rng(3), block=20, min_length=10)
    rows = np.concatenate(out)[:, :2]
    assert len({tuple(r) for r in rows}) == len(rows)  # no row twice
    # 4 series of 95 steps = 4 blocks each (the last takes 35): 8 of 16 blocks drawn
    assert 8 * 20 <= len(rows) <= 8 * 35
    for x in out:  # every dataset is contiguous in one series (joined blocks, no bridge)
        assert len(set(x[:, 0])) == 1 and np.all(np.diff(x[:, 1]) == 1)


@pytest.mark.slow
def test_half_subsamples_select_false_links_at_alpha_unlike_the_bootstrap() -> None:
    """The cause of the over-optimistic ``--bootstrap`` confidences: drawing blocks with
    replacement repeats rows, the tests count them as new observations, and false links are
    selected far more often than alpha says; half-subsamples without replacement do not."""
    data = _independent()
    names = data.variables
    assumptions = _link_assumptions(names, 1, 1, set(), set())
    run = dict(test="parcorr", tau_min=1, tau_max=1, pc_alpha=0.05, alpha=0.05)
    rate: dict[str, float] = {}
    for kind in ("bootstrap", "half"):
        hits = 0
        for b in range(15):
            rng = np.random.default_rng([0, b])
            if kind == "bootstrap":
                datasets = block_bootstrap(data, rng, block=20, min_length=10)
            else:
                datasets = half_subsample(data, rng, block=20, min_length=10)
            found, _, _ = run_pcmci(datasets, names, seed=b, assumptions=assumptions, **run)
            hits += sum(int(found[i, j, 1]) for i in range(3) for j in range(3) if i != j)
        rate[kind] = hits / (15 * 6)
    assert rate["half"] <= 0.1  # alpha = 0.05 (100 resamples: 0.03)
    assert rate["bootstrap"] >= 0.15  # 100 resamples: 0.26


def test_graph_keeps_links_by_frequency_and_reports_what_it_left_out() -> None:
    graph = discover(
        simulate_scm("human-goal", seed=0, length=300),
        DiscoverParams(
            test="parcorr",
            resamples=10,
            resample_fraction=0.5,
            min_strength=0.1,
            require=["theta_g->v"],
        ),
    )
    freq = {(x.source, x.target): x.confidence for x in graph.links}
    assert all(freq[e] is not None and freq[e] >= 0.9 for e in expected_links("human-goal"))
    assert freq[("theta_g", "v")] is not None and freq[("theta_g", "v")] < 0.5  # required
    sel = graph.params["selection"]
    assert sel["method"] == "stability-selection" and sel["resamples"] == 10
    assert sel["min_frequency"] == 0.6 and sel["min_strength"] == 0.1
    assert graph.edges() == expected_links("human-goal") | {("theta_g", "v")}
    doc = json.loads(graph.to_json())
    assert CausalGraph.from_dict(doc).to_json() == graph.to_json()  # readers still read it


def test_min_strength_leaves_out_significant_but_weak_links() -> None:
    table = simulate_scm("human-goal", seed=0, length=300)
    plain = discover(table, DiscoverParams(test="parcorr", resamples=0, min_strength=0.0))
    strong = discover(table, DiscoverParams(test="parcorr", resamples=0, min_strength=0.9))
    assert plain.links and not strong.links
    left = strong.params["selection"]["left_out"]
    assert {(c["source"], c["target"]) for c in left} >= plain.edges()
    assert all("strength" in c["reason"] for c in left if c["significant"])


def test_former_bootstrap_option_sets_the_resamples(
    make_features: Callable[..., Path], tmp_path: Path
) -> None:
    features = make_features("human-goal", seed=1, length=200)
    graph = run_discover(
        features, tmp_path / "g", DiscoverParams(test="parcorr", bootstrap=4, resample_fraction=0.5)
    )
    assert graph.params["selection"]["resamples"] == 4
    md = (tmp_path / "g" / "graph.md").read_text()
    assert "| frequency |" in md and "4 seeded subsamples of 0.5" in md
    with pytest.raises(OptionError, match="min_frequency"):
        discover(
            simulate_scm("human-goal", seed=0), DiscoverParams(test="parcorr", min_frequency=1.5)
        )


def test_reruns_use_distinct_seeds_per_seed() -> None:
    assert rerun_seeds(0, 5) == [0, 1, 2, 3, 4]  # seed 0's first rerun is its single run
    assert rerun_seeds(3, 5) == [15, 16, 17, 18, 19]
    assert not set(rerun_seeds(1, 5)) & set(rerun_seeds(2, 5))


def test_reruns_of_a_seed_free_test_equal_the_single_run() -> None:
    """ParCorr's analytic p-values do not depend on the seed: 5 reruns on all samples select
    every link 0 or 5 times, and keep exactly the single run's graph, figures included."""
    table = simulate_scm("human-goal", seed=0, length=300)
    one = discover(table, DiscoverParams(test="parcorr", resamples=0))
    five = discover(table, DiscoverParams(test="parcorr", resamples=5))
    assert five.params["selection"]["method"] == "seeded-reruns"
    assert five.params["selection"]["fraction"] == 1.0
    assert five.edges() == one.edges() and five.edges()
    assert all(x.confidence == 1.0 for x in five.links)
    assert [(x.strength, x.p_value) for x in five.links] == [
        (x.strength, x.p_value) for x in one.links
    ]


@pytest.mark.slow
def test_reruns_keep_the_links_a_majority_of_seeds_select(
    make_features: Callable[..., Path],
) -> None:
    """gpdc-fast depends on its seed (GP subsamples, Monte-Carlo null): the rerun graph keeps
    a link exactly when at least 3 of the 5 seeded single runs select it."""
    features = make_features("human-goal", seed=2, length=300)
    five = discover(features, DiscoverParams(test="gpdc-fast", resamples=5, min_strength=0.0))
    votes: dict[tuple[str, str], int] = {}
    for s in rerun_seeds(0, 5):
        single = discover(
            features, DiscoverParams(test="gpdc-fast", resamples=0, min_strength=0.0, seed=s)
        )
        for e in single.edges():
            votes[e] = votes.get(e, 0) + 1
    assert five.edges() == {e for e, n in votes.items() if n >= 3}
    assert {(x.source, x.target): x.confidence for x in five.links} == {
        e: n / 5 for e, n in votes.items() if n >= 3
    }
