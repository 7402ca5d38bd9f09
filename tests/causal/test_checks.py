"""Discovery names its degenerate and non-pedestrian inputs: risk == exp(v) left out or flagged
with its share, a body-marker-sized scene warned about."""

from __future__ import annotations

import logging

import numpy as np
import pyarrow as pa
import pytest
from causal_synth import simulate_scm

from hsitool.causal import discover
from hsitool.causal.checks import check_inputs, motion_warnings
from hsitool.causal.params import DiscoverParams


def _with_risk_exp_v(share: float) -> pa.Table:
    table = simulate_scm("moving-obstacles", seed=0, length=200)
    v = table.column("v").to_numpy()
    risk = table.column("risk").to_numpy().copy()
    on = np.arange(len(v)) < int(share * len(v))
    risk[on] = np.exp(v[on])
    return table.set_column(table.schema.get_field_index("risk"), "risk", pa.array(risk))


def test_risk_equal_to_exp_v_everywhere_is_left_out_of_discovery() -> None:
    graph = discover(_with_risk_exp_v(1.0), DiscoverParams(test="parcorr", resamples=0))
    assert graph.variables == ["d_g", "v"]
    checks = graph.params["data"]["checks"]
    assert "risk" in checks["left_out"] and checks["derived"]["risk"]["share"] == 1.0
    assert checks["derived"]["risk"]["function_of"] == "v"


def test_partial_share_is_flagged_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    table = _with_risk_exp_v(0.6)
    with caplog.at_level(logging.WARNING, logger="hsitool.causal.checks"):
        left_out, doc = check_inputs(table, ["d_g", "v", "risk"])
    assert left_out == {}
    assert doc["derived"]["risk"]["share"] == pytest.approx(0.6, abs=0.01)
    assert any("60.0 %" in r.getMessage() for r in caplog.records)


def test_agents_that_do_not_move_like_people_are_named() -> None:
    rng = np.random.default_rng(0)
    n = 400
    markers = pa.table(  # 8 markers of one body: a 0.3 m scene, 2 cm tracks
        {
            "agent_id": [f"m{i % 8}" for i in range(n)],
            "x": 0.3 * (np.arange(n) % 8) / 8 + 0.01 * rng.normal(size=n),
            "y": 0.01 * rng.normal(size=n),
            "v": np.abs(0.02 * rng.normal(size=n)),
        }
    )
    found = motion_warnings(markers)
    assert any("scene spans" in f for f in found) and any("track spans" in f for f in found)
    walkers = pa.table(
        {
            "agent_id": [f"p{i // 100}" for i in range(n)],
            "x": np.tile(np.linspace(0, 10, 100), 4),
            "y": np.repeat(np.arange(4.0), 100),
            "v": np.full(n, 1.3),
        }
    )
    assert motion_warnings(walkers) == []
