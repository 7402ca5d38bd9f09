"""The effect of the robot's speed on the people's speed, against the simulator.

The simulator's robot patrols at ``robot_speed`` with ``robot_pause`` at each end; halving the
speed and doubling the pause is exactly ``robot.speed*=0.5`` (the same path, twice as slow),
and the simulator draws its noise independently of the robot, so the same seed gives the
simulator's own counterfactual: every walker's speed with the slower robot, step for step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.features.params import FeatureParams
from hsitool.sim import simulate, write_mcap
from hsitool.sim.model import WalkParams
from hsitool.whatif import effects, whatif
from hsitool.whatif.params import WhatIfParams

SEED = 1


def simulator_effect(seed: int) -> tuple[float, float, float]:
    """Mean change of the walkers' speed [m/s] when the robot is twice as slow, with a 95 %
    bootstrap interval over walkers."""
    fast = simulate("moving-obstacles", seed=seed, rate=5).variables
    slow_params = WalkParams(robot_speed=0.35, robot_pause=6.0)
    slow = simulate("moving-obstacles", seed=seed, rate=5, params=slow_params).variables
    assert fast.column("agent_id").to_pylist() == slow.column("agent_id").to_pylist()
    diff = slow.column("v").to_numpy() - fast.column("v").to_numpy()
    agents = np.asarray(fast.column("agent_id").to_pylist())
    ids = sorted(set(agents))
    sums = np.array([diff[agents == a].sum() for a in ids])
    counts = np.array([(agents == a).sum() for a in ids])
    rng = np.random.default_rng(0)
    picks = rng.integers(0, len(ids), size=(2000, len(ids)))
    reps = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
    low, high = np.percentile(reps, [2.5, 97.5])
    return float(sums.sum() / counts.sum()), float(low), float(high)


@pytest.mark.slow
def test_robot_speed_effect_on_person_speed(tmp_path: Path) -> None:
    from hsitool.features import compute_features

    truth_value, truth_low, truth_high = simulator_effect(SEED)
    sim = simulate("moving-obstacles", seed=SEED, rate=5)
    write_mcap(sim, tmp_path / "sim.mcap")
    compute_features(
        tmp_path / "sim.mcap",
        tmp_path / "features",
        FeatureParams(scenario="moving-obstacles", rate=5, median_window=1),
    )
    truth = sim.truth
    graph = CausalGraph(
        variables=list(truth["variables"]),
        tau_min=1,
        tau_max=1,
        test="truth",
        alpha=0.05,
        links=[Link(a, b, 1, 0.1, 0.0) for a, b in truth["links"]],
        autodependency={v: AutoLink(1, 0.5, 0.0) for v in truth["variables"]},
    )
    res = whatif(tmp_path / "features", graph, WhatIfParams(do=("robot.speed*=0.5",), horizon=0))
    ours = next(e for e in effects(res, resamples=1000) if e.variable == "v" and e.lead == 0)
    d = ours.difference
    print(
        f"v: whatif {d.value:+.4f} [{d.low:+.4f}, {d.high:+.4f}], simulator "
        f"{truth_value:+.4f} [{truth_low:+.4f}, {truth_high:+.4f}] m/s"
    )
    assert np.sign(d.value) == np.sign(truth_value) == 1.0  # a slower robot: faster people
    assert d.low <= truth_value <= d.high
    assert max(d.low, truth_low) <= min(d.high, truth_high)  # the intervals overlap
