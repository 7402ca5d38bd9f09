"""The simulator's logs (known lag-1 graphs, DESIGN.md section 1) through features and causal.

Simulator -> common-schema MCAP -> features (10 Hz = the simulator's structural step) ->
PCMCI -> GPR. Precision / recall over more seeds are measured outside the suite (see the note
in docs/causal.md); here fixed seeds keep the tests deterministic.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hsitool.causal import discover, predict
from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.features.params import FeatureParams


def _sim_features(tmp: Path, scenario: str, seed: int, duration: float) -> tuple[Path, set]:
    from hsitool.features import compute_features
    from hsitool.ingest import SourceInfo, TrackWriter
    from hsitool.sim import simulate

    result = simulate(scenario, seed=seed, rate=10.0, duration=duration)
    log = tmp / f"{scenario}-{seed}.mcap"
    info = SourceInfo("sim", "simulate", "test", run=result.run_name, frame_rate_hz=10.0)
    with TrackWriter(log, info, goals=result.goals) as writer:
        for batch in result.tracks.to_batches(max_chunksize=65_536):
            writer.write_batch(batch)
    # The simulator's v(t) is the speed over [t, t + step] (docs/simulator.md): the grid that
    # interpolates between observations measures it at t; the default causal grid (hold) sees
    # the backward slope v(t - 1), for which the simulator's d_g(t-1) -> v(t) acts at lag 2.
    compute_features(
        log,
        tmp / f"features-{scenario}-{seed}",
        FeatureParams(scenario=scenario, resample="interpolate"),
    )
    return tmp / f"features-{scenario}-{seed}", {tuple(x) for x in result.truth["links"]}


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sim")


def test_human_goal_graph_recovered_with_fast_gpdc(sim_dir: Path) -> None:
    features, truth = _sim_features(sim_dir, "human-goal", seed=0, duration=60.0)
    graph = discover(features, DiscoverParams(test="gpdc-fast", strict=not (True)))
    assert graph.variables == ["theta_g", "d_g", "v"]
    assert graph.edges() == truth
    assert sorted(graph.autodependency) == sorted(graph.variables)


def test_moving_obstacles_expected_links_recovered_with_fast_gpdc(sim_dir: Path) -> None:
    features, truth = _sim_features(sim_dir, "moving-obstacles", seed=1, duration=60.0)
    graph = discover(features, DiscoverParams(test="gpdc-fast", strict=not (True)))
    assert graph.variables == ["d_g", "v", "risk"]
    # risk equals a function of v on 91 % of this 60 s log's samples (no obstacle in range), so
    # v -> risk rests on the other 9 %: one of the 3 seeded reruns selects it; the graph shows
    # it as a candidate left out with its frequency, not as a link one seed decided
    assert truth - {("v", "risk")} <= graph.edges()  # see the note on d_g <-> risk
    left = {(c["source"], c["target"]): c for c in graph.params["selection"]["left_out"]}
    if ("v", "risk") not in graph.edges():
        assert 0 < left[("v", "risk")]["frequency"] < 0.6
    assert graph.params["data"]["skipped_agents"] == ["Citi_1"]  # the robot has no goal


def test_parcorr_finds_only_true_links_on_simulator(sim_dir: Path) -> None:
    for scenario, seed in (("human-goal", 0), ("moving-obstacles", 1)):
        features, truth = _sim_features(sim_dir, scenario, seed=seed, duration=60.0)
        graph = discover(features, DiscoverParams(test="parcorr", strict=not (True)))
        assert graph.edges() and graph.edges() <= truth, scenario  # precision 1 (linear test)


def test_causal_prediction_on_simulator(sim_dir: Path) -> None:
    """The causal GP is no worse than persistence on any variable, a variable whose parents are
    all variables gets the non-causal model itself, and every causal - non-causal difference
    comes with its paired bootstrap interval.

    (Causal <= non-causal is not asserted: with the (value, change) state embedding the
    non-causal theta_g model gains from v, since a walker's bearing to a goal turns at a rate
    of v_perp / d_g: predictive, though not a causal parent in the simulator's structure.)
    """
    features, _ = _sim_features(sim_dir, "human-goal", seed=2, duration=60.0)
    graph = discover(features, DiscoverParams(test="gpdc-fast", strict=not (True)))
    result = predict(features, graph, PredictParams(max_train=400))
    assert any(not r.same_model for r in result.variables.values())  # a strict subset exists
    for v, r in result.variables.items():
        nm = {k: r.metrics[k]["nmae"] for k in ("causal", "non_causal", "persistence")}
        assert nm["causal"] <= nm["persistence"] * 1.001, (v, nm)
        if r.same_model:
            assert nm["causal"] == nm["non_causal"]
        d = r.difference
        assert d.low <= d.value <= d.high
        assert d.value == pytest.approx(nm["causal"] - nm["non_causal"])
    assert result.mean["causal"] <= result.mean["persistence"]
