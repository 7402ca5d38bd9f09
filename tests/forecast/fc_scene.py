"""A simulated human-goal log with its features and graph, shared by the forecast tests."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.causal.params import DiscoverParams
from hsitool.features.params import FeatureParams
from hsitool.sim import SimResult, simulate, write_mcap


@dataclass
class Scene:
    sim: SimResult
    log: Path
    features: Path
    graph: Path


def make_scene(root: Path) -> Scene:
    from hsitool.causal import run_discover
    from hsitool.features import compute_features

    sim = simulate("human-goal", seed=3, n_agents=5, duration=90, rate=2.5)
    log = write_mcap(sim, root / "sim.mcap")
    compute_features(log, root / "f", FeatureParams(rate=2.5))
    run_discover(root / "f", root / "g", DiscoverParams(test="parcorr"))
    return Scene(sim, log, root / "f", root / "g" / "graph.json")


def shifted_log(scene: Scene, path: Path, after: dict[str, float], dx: float = 3.0) -> Path:
    """The scene's log with every row of the named agents (log ids) after the given time moved
    ``dx`` metres in x."""
    tr = scene.sim.tracks
    prefix = f"sim/{scene.sim.run_name}/"
    x = np.asarray(tr.column("x").to_numpy(), dtype=np.float64).copy()
    t = np.asarray(tr.column("t").to_numpy(), dtype=np.float64)
    ids = tr.column("agent_id").to_pylist()
    for agent, t0 in after.items():
        sel = (np.array([prefix + a for a in ids]) == agent) & (t > t0)
        x[sel] += dx
    moved = tr.set_column(tr.schema.get_field_index("x"), "x", pa.array(x))
    return write_mcap(replace(scene.sim, tracks=moved), path)


def truth_at(scene: Scene, agent: str, t: np.ndarray) -> np.ndarray:
    """The simulator's positions of a (log id) agent at times ``t`` (linear between samples)."""
    tr = scene.sim.tracks
    name = agent.split("/")[-1]
    rows = tr.filter(pc.equal(tr.column("agent_id"), name))
    tt = rows.column("t").to_numpy()
    return np.column_stack(
        [
            np.interp(t, tt, rows.column("x").to_numpy()),
            np.interp(t, tt, rows.column("y").to_numpy()),
        ]
    )
