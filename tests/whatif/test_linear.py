"""The structural model on linear simulated data: the factual run reproduces the data, an
intervention without a path to a variable leaves it exactly unchanged, and the effect equals
tigramite's ``CausalEffects`` estimate within its bootstrap interval (and ours)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.whatif import WhatIfResult, effects, whatif
from hsitool.whatif.data import load_rollout_data, make_runs
from hsitool.whatif.params import WhatIfParams

#: a(t) = 0.5 a(t-1) + e;  b(t) = 0.6 b(t-1) + 0.8 a(t-1) + e;  c(t) = 0.5 c(t-1) + e
A_AUTO, B_AUTO, A_TO_B, C_AUTO = 0.5, 0.6, 0.8, 0.5
N_AGENTS, T = 6, 400
LEAD = 3  # steps: b at lead 3 feels a set at the two steps before
HORIZON = 5
OFFSET = np.array([5.0, 10.0, 5.0])  # added to a, b, c (the effects do not change)
DOSE = 6.0  # do(a = 6): one above a's mean


def linear_table(seed: int = 3, T: int = T) -> pa.Table:
    rng = np.random.default_rng(seed)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "agent_id", "a", "b", "c")}
    for i in range(N_AGENTS):
        x = np.zeros((T + 50, 3))
        e = rng.normal(size=x.shape)
        for t in range(1, len(x)):
            x[t, 0] = A_AUTO * x[t - 1, 0] + e[t, 0]
            x[t, 1] = B_AUTO * x[t - 1, 1] + A_TO_B * x[t - 1, 0] + e[t, 1]
            x[t, 2] = C_AUTO * x[t - 1, 2] + e[t, 2]
        x = x[50:] + OFFSET  # positive levels: predict's validation gate compares NMAEs
        cols["t"].append(np.arange(T) * 0.2)
        cols["agent_id"].append(np.full(T, f"agent{i}", dtype=object))
        for j, name in enumerate("abc"):
            cols[name].append(x[:, j])
    return pa.table({k: np.concatenate(v) for k, v in cols.items()})


def true_graph() -> CausalGraph:
    return CausalGraph(
        variables=["a", "b", "c"],
        tau_min=1,
        tau_max=1,
        test="parcorr",
        alpha=0.05,
        links=[Link("a", "b", 1, 0.5, 0.0)],
        autodependency={v: AutoLink(1, 0.5, 0.0) for v in "abc"},
    )


@pytest.fixture(scope="module")
def table() -> pa.Table:
    return linear_table()


@pytest.fixture(scope="module")
def result(table: pa.Table) -> WhatIfResult:
    return whatif(
        table, true_graph(), WhatIfParams(do=(f"a={DOSE}",), horizon=HORIZON * 0.2, max_train=500)
    )


@pytest.fixture(scope="module")
def small() -> tuple[pa.Table, WhatIfResult]:
    table = linear_table(T=80)
    return table, whatif(
        table, true_graph(), WhatIfParams(do=(f"a={DOSE}",), horizon=HORIZON * 0.2)
    )


def test_factual_run_reproduces_the_data(small: tuple[pa.Table, WhatIfResult]) -> None:
    table, result = small
    rd = load_rollout_data(
        table, ["a", "b", "c"], agents=None, only_kept=True, start=None, end=None, min_length=3
    )
    runs = make_runs(rd, 2, HORIZON)
    observed = rd.values[runs.rows()]
    gap = np.abs(np.where(result.valid[..., None], result.factual - observed, 0.0))
    assert gap.max() < 1e-9
    assert np.all(result.intervened[..., 0][result.valid] == DOSE)


def test_no_path_gives_zero_effect(small: tuple[pa.Table, WhatIfResult]) -> None:
    """``c`` has no path from ``a``: its intervened run equals the factual one exactly."""
    result = small[1]
    diff = result.difference
    assert np.nanmax(np.abs(diff[..., 2])) == 0.0
    table = {(e.variable, e.lead): e for e in effects(result, resamples=200)}
    zero = table[("c", 0)].difference
    assert (zero.value, zero.low, zero.high) == (0.0, 0.0, 0.0)
    assert table[("b", 1)].difference.value == 0.0  # lag 1: nothing at the first step


def tigramite_effect(table: pa.Table, lead: int, level: float) -> tuple[float, float, float]:
    """CausalEffects of do(a(t-1..t-lead+1) = DOSE) vs do(... = level) on b(t): the linear
    estimate with the optimal adjustment set and its 95 % block-bootstrap interval."""
    from sklearn.linear_model import LinearRegression
    from tigramite.causal_effects import CausalEffects

    from hsitool.causal.data import to_dataframe

    values = np.column_stack([table.column(n).to_numpy() for n in "abc"])
    agents = np.asarray(table.column("agent_id").to_pylist())
    datasets = [values[agents == a] for a in sorted(set(agents))]
    links = {0: [(0, -1)], 1: [(1, -1), (0, -1)], 2: [(2, -1)]}
    graph = CausalEffects.get_graph_from_dict(links, tau_max=lead)
    x = [(0, -m) for m in range(1, lead)]
    ce = CausalEffects(graph, graph_type="stationary_dag", X=x, Y=[(1, 0)])
    df = to_dataframe(datasets, ["a", "b", "c"])
    ce.fit_bootstrap_of(
        "fit_total_effect",
        {"dataframe": df, "estimator": LinearRegression()},
        boot_samples=200,
        boot_blocklength=1,
        seed=0,
    )
    doses = np.array([[DOSE] * len(x), [level] * len(x)])
    point = ce.predict_total_effect(doses)
    boot = ce.predict_bootstrap_of(
        "predict_total_effect",
        {"intervention_data": doses},
        conf_lev=0.95,
        return_individual_bootstrap_results=True,
    )
    point = np.asarray(point).reshape(2)
    reps = np.asarray(boot[0]).reshape(-1, 2)  # the individual bootstrap predictions
    effect = float(point[0] - point[1])
    low, high = np.percentile(reps[:, 0] - reps[:, 1], [2.5, 97.5])
    return effect, float(low), float(high)


@pytest.mark.slow
def test_effect_equals_tigramite_causal_effects(table: pa.Table, result: WhatIfResult) -> None:
    ours = effects(result, resamples=500, leads=[LEAD], overall=False)[1]
    assert (ours.variable, ours.lead) == ("b", LEAD)
    # the factual level of a at the intervened steps (the contrast tigramite is asked for)
    level = float(np.mean(result.factual[:, : LEAD - 1, 0][result.valid[:, : LEAD - 1]]))
    effect, low, high = tigramite_effect(table, LEAD, level)
    truth = A_TO_B * (1 + B_AUTO) * (DOSE - level)
    print(
        f"lead {LEAD}: ours {ours.difference}, tigramite {effect:.4f} [{low:.4f}, {high:.4f}], "
        f"truth {truth:.4f}"
    )
    assert low <= ours.difference.value <= high
    assert ours.difference.low <= effect <= ours.difference.high
    assert abs(effect - truth) < 0.15


def test_interventional_mean_shares_the_draws(small: tuple[pa.Table, WhatIfResult]) -> None:
    """Interventional mode: drawn residuals shared by both runs, `samples` draws per run; the
    no-path variable still unchanged, the effect on b still there."""
    table, counterfactual = small
    res = whatif(
        table,
        true_graph(),
        WhatIfParams(
            do=(f"a={DOSE}",), horizon=HORIZON * 0.2, mode="interventional", samples=3, seed=4
        ),
    )
    runs = counterfactual.factual.shape[0]
    assert res.factual.shape[0] == 3 * runs
    assert sorted(set(res.draw.tolist())) == [0, 1, 2]
    assert np.nanmax(np.abs(res.difference[..., 2])) == 0.0
    assert not np.allclose(res.factual[:runs], counterfactual.factual)  # the model's own run
    effect = effects(res, resamples=100, leads=[LEAD], overall=False)[1]
    assert effect.variable == "b" and effect.difference.value > 0.5
    assert "interventional mean" in res.notes[0]
