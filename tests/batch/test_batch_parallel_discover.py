"""The pooled discovery spreads its PCMCI tests over the cluster and gives the serial graph."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from batch_support import write_sim_log

from hsitool import causal
from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.batch.pool import pinned_map
from hsitool.causal.params import DiscoverParams


def _prefixes(dask_scheduler: Any) -> list[str]:
    return list(dask_scheduler.task_prefixes)


def test_pooled_discovery_on_the_cluster_equals_serial(tmp_path: Path, scheduler: str) -> None:
    from distributed import Client

    src = tmp_path / "sim"
    src.mkdir()
    logs = [write_sim_log(src / f"walk_{s}.mcap", seed=s, duration=30.0) for s in (0, 1)]
    out = tmp_path / "out"
    summary = run(
        logs,
        out,
        BatchParams(scheduler=scheduler, discover_pooled=True),
        fmt="mcap",
        stages=["ingest", "features"],
        stage_options={"discover": {"test": "gpdc-fast"}},
    )
    assert summary.ok and summary.pooled_graph == str(out / "_pooled_discover")
    serial = causal.run_discover(
        out / "_pooled", tmp_path / "serial", DiscoverParams(test="gpdc-fast")
    )
    assert serial.links
    text = (tmp_path / "serial" / "graph.json").read_text()
    assert (out / "_pooled_discover" / "graph.json").read_text() == text
    with Client(scheduler) as client:
        assert "call_pinned" in client.run_on_scheduler(_prefixes)  # the tests ran as tasks
        causal.run_discover(
            out / "_pooled",
            tmp_path / "direct",
            DiscoverParams(test="parcorr"),
            map_fn=pinned_map(client),
        )
    causal.run_discover(out / "_pooled", tmp_path / "direct_serial", DiscoverParams(test="parcorr"))
    direct = (tmp_path / "direct" / "graph.json").read_text()
    assert direct == (tmp_path / "direct_serial" / "graph.json").read_text()
