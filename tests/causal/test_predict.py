"""Causal vs non-causal GPR prediction: identities, split, horizon, artefacts."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from causal_synth import simulate_scm

from hsitool.causal import AutoLink, CausalGraph, Link, predict, run_predict
from hsitool.causal.params import PredictParams
from hsitool.errors import CausalError, OptionError

NAMES = ["theta_g", "d_g", "v"]


def _graph(links: list[tuple[str, str]], auto: list[str]) -> CausalGraph:
    return CausalGraph(
        variables=NAMES,
        tau_min=1,
        tau_max=1,
        test="parcorr",
        alpha=0.05,
        links=[Link(s, d, 1, 0.3, 0.001) for s, d in links],
        autodependency={v: AutoLink(1, 0.5, 0.0) for v in auto},
        params={"only_kept": True},
    )


def _trace(result: object, variable: str) -> dict[str, np.ndarray]:
    traces = result.traces  # type: ignore[attr-defined]
    part = traces.filter(pc.equal(traces.column("variable"), variable))
    keys = ("actual", "causal", "non_causal", "persistence")
    return {k: part.column(k).to_numpy() for k in keys}


def test_full_parent_set_gives_identical_predictions_and_no_parents_the_mean() -> None:
    table = simulate_scm("human-goal", seed=0, length=120)
    graph = _graph([("theta_g", "d_g"), ("v", "d_g")], auto=["d_g", "v"])
    result = predict(table, graph, PredictParams(max_train=150))
    d = _trace(result, "d_g")
    assert np.array_equal(d["causal"], d["non_causal"])
    assert result.variables["d_g"].same_model
    assert result.variables["d_g"].causal == result.variables["d_g"].non_causal
    # theta_g has no parents: the causal predictor is the training mean (a constant), unless
    # it loses to persistence on the validation rows (then persistence, flagged)
    theta = _trace(result, "theta_g")
    model = result.variables["theta_g"].models["causal"]
    if model["fallback"]:
        assert np.array_equal(theta["causal"], theta["persistence"])
        assert any("theta_g: the causal GP did not beat persistence" in n for n in result.notes)
    else:
        assert np.ptp(theta["causal"]) == 0.0
    assert any("theta_g: no causal parents" in n for n in result.notes)
    assert result.variables["v"].parents == [("v", 1)] and not result.variables["v"].same_model


def test_metrics_match_the_traces_and_the_mean() -> None:
    table = simulate_scm("human-goal", seed=1, length=120)
    result = predict(table, _graph([("d_g", "v")], auto=NAMES), PredictParams(max_train=150))
    for v in NAMES:
        tr = _trace(result, v)
        err = tr["actual"] - tr["causal"]
        if v == "theta_g":  # wrapped angular error
            err = np.mod(err + np.pi, 2 * np.pi) - np.pi
        expect = np.mean(np.abs(err)) / np.mean(tr["actual"])
        assert result.variables[v].causal["nmae"] == pytest.approx(expect)
    assert result.mean["causal"] == pytest.approx(
        np.mean([result.variables[v].causal["nmae"] for v in NAMES])
    )


def test_split_is_by_time_blocks_spread_over_the_log_and_max_train_caps() -> None:
    from hsitool.causal.split import TEST, blocks_of

    table = simulate_scm("human-goal", seed=0, length=400, n_agents=3)
    result = predict(
        table, _graph([], auto=NAMES), PredictParams(train_fraction=0.6, max_train=100)
    )
    s = result.split
    blocks = blocks_of(table, 0.6)
    assert s["blocks"] == blocks.to_dict() and s["n_train_used"] == 100
    assert s["step_seconds"] == pytest.approx(0.1)
    tr = result.traces.filter(pc.equal(result.traces.column("variable"), "v"))
    t = tr.column("t").to_numpy()
    # every test row lies in a test block, and the test blocks cover the whole log
    assert (blocks.role(t) == TEST).all()
    span = 399 * 0.1
    assert t.min() < 0.3 * span and t.max() > 0.7 * span
    # about 40 % of the rows are tested (a full window of 2 rows lost at every role change)
    total = 3 * 400
    assert 0.25 * total < s["n_test"] < 0.45 * total
    assert 0.45 * total < s["n_train"] < 0.65 * total
    assert s["n_people"] == 3 and s["n_bootstrap_people"] == 3


def test_horizon_rolls_predictions_forward() -> None:
    table = simulate_scm("human-goal", seed=0, length=120)
    graph = _graph([("theta_g", "d_g"), ("v", "d_g"), ("d_g", "v")], auto=NAMES)
    one = predict(table, graph, PredictParams(max_train=150))
    three = predict(table, graph, PredictParams(horizon=3, max_train=150))
    # the same origins for every step: each of the 2 series loses its last 2 origins
    assert three.split["n_test"] == one.split["n_test"] - 2 * 2
    # an AR-like process: errors grow with the horizon, for every family
    for m in ("causal", "non_causal", "persistence"):
        curve = three.mean_horizon[m]
        assert len(curve) == 3 and curve[2] > curve[0]
    assert set(three.traces.column("horizon").to_pylist()) == {1, 3}


def test_run_predict_writes_all_artefacts(
    make_features: Callable[..., Path], tmp_path: Path
) -> None:
    features = make_features("human-goal", seed=2, length=120)
    graph = _graph([("theta_g", "d_g"), ("v", "d_g"), ("d_g", "v")], auto=NAMES)
    graph.write(tmp_path / "graph.json")
    out = tmp_path / "pred"
    run_predict(features, tmp_path / "graph.json", out, PredictParams(max_train=150))
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["variables"]) == set(NAMES)
    for v in NAMES:
        entry = doc["variables"][v]
        assert set(entry["causal"]) == {"nmae", "mae", "rmse", "rae"} == set(entry["non_causal"])
    assert doc["variables"]["v"]["parents"] == ["d_g", "v"]
    assert set(doc["mean"]) == {"causal", "non_causal", "persistence", "constant_velocity"}
    assert doc["split"]["train_fraction"] == 0.7
    traces = pq.read_table(out / "traces.parquet")
    assert {"t", "agent_id", "variable", "actual", "causal", "non_causal"} <= set(
        traces.column_names
    )
    md = (out / "metrics.md").read_text()
    for row in ("Non-causal", "Causal", "Persistence", "Constant velocity"):
        assert f"| {row} |" in md
    for name in ["nmae.png", *(f"trace_{v}.png" for v in NAMES)]:
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "manifest.json").read_text())["stage"] == "predict"
    # same input and seed -> same metrics
    run_predict(features, tmp_path / "graph.json", tmp_path / "pred2", PredictParams(max_train=150))
    assert (tmp_path / "pred2" / "metrics.json").read_text() == (out / "metrics.json").read_text()


def test_near_zero_mean_is_flagged() -> None:
    table = simulate_scm("human-goal", seed=0, length=120)
    theta = table.column("theta_g").to_numpy()
    table = table.set_column(
        0 + table.column_names.index("theta_g"), "theta_g", [theta - theta.mean()]
    )
    result = predict(table, _graph([], auto=NAMES), PredictParams(max_train=100))
    assert result.variables["theta_g"].near_zero_mean
    assert any(n.startswith("theta_g: mean of the actual values") for n in result.notes)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"train_fraction": 1.0}, "train_fraction"),
        ({"horizon": 0}, "horizon"),
        ({"gp": "svm"}, "gp: 'svm' is not one of"),
    ],
)
def test_bad_options(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(OptionError, match=message):
        predict(
            simulate_scm("human-goal", seed=0, length=50),
            _graph([], NAMES),
            PredictParams(**kwargs),
        )  # type: ignore[arg-type]


def test_fast_gp_option() -> None:
    table = simulate_scm("human-goal", seed=0, length=150)
    graph = _graph([("theta_g", "d_g"), ("v", "d_g"), ("d_g", "v")], auto=NAMES)
    exact = predict(table, graph, PredictParams(max_train=200))
    fast = predict(table, graph, PredictParams(max_train=200, gp="fast"))
    assert fast.params["gp"] == "fast"
    assert fast.mean["causal"] == pytest.approx(exact.mean["causal"], rel=0.1)


def test_unusable_agents_left_out_and_counted_strict_stops() -> None:
    """An agent without a goal-defined sample (THÖR, ATC hours) does not stop the run."""
    import pyarrow as pa

    table = simulate_scm("human-goal", seed=2, length=120, n_agents=3)
    agents = np.asarray(table.column("agent_id").to_pylist())
    d_g = table.column("d_g").to_numpy().copy()
    d_g[agents == "agent 2"] = np.nan  # never a goal
    table = table.set_column(table.column_names.index("d_g"), "d_g", pa.array(d_g))
    graph = _graph([("d_g", "v")], auto=NAMES)
    result = predict(table, graph, PredictParams(max_train=150, ci_resamples=0))
    assert result.split["n_skipped_agents"] == 1
    assert result.split["skipped_by_reason"] == {"no_defined_sample": 1}
    assert result.split["n_agents"] == 2
    with pytest.raises(CausalError, match="agent 'agent 2': no sample with all of"):
        predict(table, graph, PredictParams(max_train=150, ci_resamples=0, strict=True))
