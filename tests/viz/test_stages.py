"""Recording the real stages' outputs: simulator -> MCAP -> features -> discover -> predict."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from viz_support import path, read_rrd, scalars

from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.features.params import FeatureParams
from hsitool.viz import write_recording


@pytest.fixture(scope="module")
def stages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from hsitool import causal, features, sim
    from hsitool.ingest import SourceInfo, TrackWriter

    root = tmp_path_factory.mktemp("stages")
    res = sim.simulate("moving-obstacles", seed=1, rate=10.0, duration=40.0)
    log = root / "log.mcap"
    with TrackWriter(
        log, SourceInfo("sim", "sim", "tests.viz", frame_rate_hz=10.0), goals=res.goals
    ) as w:
        for batch in res.tracks.to_batches(max_chunksize=4096):
            w.write_batch(batch)
    features.compute_features(log, root / "features", FeatureParams(scenario="moving-obstacles"))
    causal.run_discover(
        root / "features", root / "graph", DiscoverParams(test="parcorr", strict=not (True))
    )
    causal.run_predict(
        root / "features",
        root / "graph" / "graph.json",
        root / "pred",
        PredictParams(max_train=100),
    )
    return {
        "log": log,
        "features": root / "features",
        "graph": root / "graph" / "graph.json",
        "pred": root / "pred",
        "root": root,
    }


def test_recording_of_the_stage_outputs(stages: dict[str, Path]) -> None:
    from hsitool.features import load_features
    from hsitool.ingest import read_agents

    out = write_recording(
        stages["log"],
        stages["root"] / "recording.rrd",
        features=stages["features"],
        graph=stages["graph"],
        predictions=stages["pred"],
    )
    ents = read_rrd(out)
    agents = read_agents(stages["log"]).column("agent_id").to_pylist()
    assert all(path("world", "agents", a) in ents for a in agents)
    feats = load_features(stages["features"])
    for aid in set(feats.column("agent_id").to_pylist()):
        mine = feats.filter(pc.equal(feats.column("agent_id"), aid))
        v = mine.column("v").to_numpy(zero_copy_only=False)
        if not np.isfinite(v).any():
            continue
        _t, vals = scalars(ents[path("series", aid, "v")])
        np.testing.assert_allclose([x[0] for x in vals if x], v[np.isfinite(v)])
    graph = json.loads(stages["graph"].read_text())
    ids = ents[path("causal", "graph")].static_value("GraphNodes:node_ids")
    assert set(graph["variables"]) <= set(ids)
    assert len(ids) == len(graph["variables"]) + len(graph["links"])
    traces = pq.read_table(stages["pred"] / "traces.parquet")
    agent_col = "agent_id" if "agent_id" in traces.column_names else "agent"
    logged = 0
    for var in set(traces.column("variable").to_pylist()):
        for aid in set(traces.column(agent_col).to_pylist()):
            p = path("prediction", var, aid, "actual")
            if p in ents:
                logged += sum(1 for x in scalars(ents[p])[1] if x)
    actual = traces.column("actual").to_numpy(zero_copy_only=False)
    assert logged == int(np.isfinite(actual).sum())
    # the naive baselines are lines of the prediction view too, with the traces' values
    var, aid = traces.column("variable")[0].as_py(), traces.column(agent_col)[0].as_py()
    sel = traces.filter(
        pc.and_(pc.equal(traces.column("variable"), var), pc.equal(traces.column(agent_col), aid))
    )
    for series in ("persistence", "constant_velocity"):
        _t, vals = scalars(ents[path("prediction", var, aid, series)])
        np.testing.assert_allclose([x[0] for x in vals if x], sel.column(series).to_numpy())
    nmae = ents[path("prediction", "nmae")].static_value("TextDocument:text")[0]
    assert nmae == (stages["pred"] / "metrics.md").read_text()
