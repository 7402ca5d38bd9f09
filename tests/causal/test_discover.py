"""PCMCI discovery on synthetic SCMs with known lag-1 graphs: recovery, determinism, options."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from causal_synth import expected_links, simulate_scm

from hsitool.causal import discover, run_discover
from hsitool.causal.params import DiscoverParams
from hsitool.errors import CausalError, HsiError

SCENARIOS = ["human-goal", "moving-obstacles"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parcorr_recovers_known_graph(scenario: str) -> None:
    graph = discover(
        simulate_scm(scenario, seed=0, length=300),
        DiscoverParams(test="parcorr"),
        scenario=scenario,
    )
    assert (
        graph.variables
        == {"human-goal": ["theta_g", "d_g", "v"], "moving-obstacles": ["d_g", "v", "risk"]}[
            scenario
        ]
    )
    assert graph.edges() == expected_links(scenario)
    assert sorted(graph.autodependency) == sorted(graph.variables)
    assert all(x.lag == 1 and x.p_value <= 0.05 for x in graph.links)
    assert graph.params["data"]["n_series"] == 2  # one dataset per agent, not concatenated


def test_gpdc_recovers_known_graph_at_small_t() -> None:
    graph = discover(
        simulate_scm("human-goal", seed=1, length=100), DiscoverParams(test="gpdc", resamples=0)
    )
    assert graph.test == "gpdc"
    assert graph.edges() == expected_links("human-goal")
    assert all(0 <= x.strength <= 1 for x in graph.links)  # distance correlation


def test_run_discover_writes_artefacts_and_is_deterministic(
    make_features: Callable[..., Path], tmp_path: Path
) -> None:
    features = make_features("moving-obstacles", seed=1, length=200)
    first = run_discover(
        features, tmp_path / "g1", DiscoverParams(test="parcorr", bootstrap=6, seed=5)
    )
    run_discover(features, tmp_path / "g2", DiscoverParams(test="parcorr", bootstrap=6, seed=5))
    text = (tmp_path / "g1" / "graph.json").read_text()
    assert text == (tmp_path / "g2" / "graph.json").read_text()
    doc = json.loads(text)
    assert doc["variables"] == ["d_g", "v", "risk"]  # from the features manifest's scenario
    assert doc["tau_max"] == 1 and doc["test"] == "parcorr" and doc["alpha"] == 0.05
    assert all(0 <= link["confidence"] <= 1 for link in doc["links"])
    assert {(x.source, x.target) for x in first.links} == {
        (d["source"], d["target"]) for d in doc["links"]
    }
    for name in ("graph.png", "graph.md", "manifest.json"):
        assert (tmp_path / "g1" / name).stat().st_size > 0
    assert (tmp_path / "g1" / "graph.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    manifest = json.loads((tmp_path / "g1" / "manifest.json").read_text())
    assert manifest["stage"] == "discover" and manifest["params"]["bootstrap"] == 6
    assert "created" not in doc and "created" not in doc["params"]
    # another seed changes the resamples' frequencies, not the links
    other = run_discover(
        features, tmp_path / "g3", DiscoverParams(test="parcorr", bootstrap=6, seed=6)
    )
    assert other.edges() == first.edges()


def test_forbid_and_require_are_honoured() -> None:
    table = simulate_scm("human-goal", seed=0, length=300)
    graph = discover(
        table, DiscoverParams(test="parcorr", forbid=["v->d_g"], require=["theta_g->v"])
    )
    assert ("v", "d_g") not in graph.edges()
    required = [x for x in graph.links if (x.source, x.target) == ("theta_g", "v")]
    assert len(required) == 1 and required[0].p_value > 0.05  # reported although not significant
    assert graph.params["forbid"] == ["v->d_g"] and graph.params["require"] == ["theta_g->v"]
    assert graph.params["resolved"]["forbid"] == ["v->d_g"]
    no_auto = discover(table, DiscoverParams(test="parcorr", forbid=["v->v"]))
    assert "v" not in no_auto.autodependency


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"forbid": ["v->speed"]}, "'speed' is not one of"),
        ({"forbid": ["v-d_g"]}, "expected SRC->DST"),
        ({"forbid": ["v->d_g"], "require": ["v->d_g"]}, "both forbidden and required"),
        ({"tau_min": 0}, "contemporaneous"),
        ({"test": "granger"}, "test: 'granger' is not one of"),
        ({"variables": ["theta_g", "nope"]}, "lack the variables"),
    ],
)
def test_bad_options_are_user_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(HsiError, match=message):
        options: dict[str, object] = {"test": "parcorr", **kwargs}
        discover(simulate_scm("human-goal", seed=0, length=60), DiscoverParams(**options))  # type: ignore[arg-type]


def test_constant_agent_left_out_and_counted_strict_rejects_it() -> None:
    table = simulate_scm("human-goal", seed=0, length=60, n_agents=2)
    v = table.column("v").to_numpy().copy()
    agents = np.asarray(table.column("agent_id").to_pylist())
    v[agents == "agent 1"] = 0.0
    table = table.set_column(table.column_names.index("v"), "v", pa.array(v))
    with pytest.raises(CausalError, match="agent 'agent 1': variable 'v' is constant"):
        discover(table, DiscoverParams(test="parcorr", strict=True))
    graph = discover(table, DiscoverParams(test="parcorr"))
    assert graph.params["data"]["skipped_agents"] == ["agent 1"]
    assert graph.params["data"]["skipped_by_reason"] == {"constant_variable": 1}
    assert graph.params["strict"] is False


def test_max_samples_caps_the_analysed_samples() -> None:
    graph = discover(
        simulate_scm("human-goal", seed=0, length=500),
        DiscoverParams(test="parcorr", max_samples=400),
    )
    assert graph.params["data"]["n_samples"] <= 400
    assert graph.edges() == expected_links("human-goal")
