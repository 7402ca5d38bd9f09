"""CausalGraph JSON round trip and malformed graph files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.errors import InputError


def _graph() -> CausalGraph:
    return CausalGraph(
        variables=["theta_g", "d_g", "v"],
        tau_min=1,
        tau_max=1,
        test="parcorr",
        alpha=0.05,
        links=[Link("v", "d_g", 1, 0.4, 1e-9, 0.9), Link("d_g", "v", 1, -0.2, 0.01, None)],
        autodependency={"v": AutoLink(1, 0.7, 0.0, 1.0)},
        params={"seed": 3},
    )


def test_round_trip_is_exact(tmp_path: Path) -> None:
    g = _graph()
    g.write(tmp_path / "graph.json")
    back = CausalGraph.read(tmp_path / "graph.json")
    assert back == g
    assert back.to_json() == (tmp_path / "graph.json").read_text()
    doc = json.loads(g.to_json())
    assert set(doc) == {
        "variables",
        "tau_min",
        "tau_max",
        "test",
        "alpha",
        "links",
        "autodependency",
        "params",
    }
    assert doc["links"][0] == {
        "source": "v",
        "target": "d_g",
        "lag": 1,
        "strength": 0.4,
        "p_value": 1e-9,
        "confidence": 0.9,
    }


def test_parents_include_autolink_in_variable_order() -> None:
    g = _graph()
    assert g.parents("v") == [("d_g", 1), ("v", 1)]
    assert g.parents("d_g") == [("v", 1)]
    assert g.parents("theta_g") == []


def test_bad_graph_file_is_input_error(tmp_path: Path) -> None:
    bad = tmp_path / "graph.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"graph\.json:1: not JSON"):
        CausalGraph.read(bad)
    bad.write_text(json.dumps({"variables": ["a"], "links": [{"source": "zz", "target": "a"}]}))
    with pytest.raises(InputError, match="unknown variable 'zz'"):
        CausalGraph.read(bad)


def test_from_dict_rejects_variables_given_as_a_string() -> None:
    import pytest

    from hsitool.causal.graph import CausalGraph

    with pytest.raises(TypeError, match="variables"):
        CausalGraph.from_dict({"variables": "vd", "links": []})
