"""Batch runs on a real LocalCluster: many logs, a corrupt one, resume, changed parameters,
worker deaths and retries."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from batch_support import CRASH_ONCE, STATS, THREADS, write_log

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.manifest import read_manifest


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith("."))


@pytest.fixture
def logs(tmp_path: Path) -> list[Path]:
    src = tmp_path / "in"
    src.mkdir()
    paths = [write_log(src / f"run_{i}.mcap", seed=i, agents=2 + i) for i in range(3)]
    corrupt = src / "corrupt.mcap"
    corrupt.write_bytes(paths[0].read_bytes()[:300])  # truncated: header only
    return [*paths, corrupt]


def test_logs_processed_and_corrupt_one_reported(
    logs: list[Path], tmp_path: Path, scheduler: str
) -> None:
    out = tmp_path / "out"
    summary = run(
        logs, out, BatchParams(scheduler=scheduler, retries=1), fmt="mcap", stages=["ingest", STATS]
    )
    by = summary.by_name()
    assert [by[f"run_{i}"].status for i in range(3)] == ["ok"] * 3
    assert by["corrupt"].status == "failed"
    assert by["corrupt"].failed_stage == "ingest"
    assert "corrupt.mcap" in (by["corrupt"].error or "")
    assert by["corrupt"].attempts == 2  # retried once, then reported
    for i in range(3):
        stats = pq.read_table(out / f"run_{i}" / "stats.parquet")
        assert stats.num_rows == 2 + i and set(stats["rows"].to_pylist()) == {200}
        assert by[f"run_{i}"].rows == 200 * (2 + i)
        assert by[f"run_{i}"].artefacts == ["log.mcap", "stats.parquet"]
    assert not (out / "corrupt").exists()
    assert _leftovers(out) == []
    doc = json.loads((out / "summary.json").read_text())
    assert doc["counts"] == {"ok": 3, "skipped": 0, "failed": 1, "cancelled": 0}
    assert {r["name"]: r["status"] for r in doc["logs"]}["corrupt"] == "failed"
    md = (out / "summary.md").read_text()
    assert "| corrupt | failed |" in md and "| run_2 | ok | 800 | 0 |" in md
    assert not summary.ok


def test_rerun_skips_and_changes_redo(logs: list[Path], tmp_path: Path, scheduler: str) -> None:
    out = tmp_path / "out"
    good = logs[:3]
    first = run(good, out, BatchParams(scheduler=scheduler), fmt="mcap", stages=["ingest", STATS])
    assert first.count("ok") == 3
    stamps = {i: (out / f"run_{i}" / "manifest.json").stat().st_mtime_ns for i in range(3)}

    again = run(good, out, BatchParams(scheduler=scheduler), fmt="mcap", stages=["ingest", STATS])
    assert [r.status for r in again.logs] == ["skipped"] * 3
    assert [r.rows for r in again.logs] == [400, 600, 800]  # reported from the manifests
    assert {i: (out / f"run_{i}" / "manifest.json").stat().st_mtime_ns for i in range(3)} == stamps

    changed = run(
        good,
        out,
        BatchParams(scheduler=scheduler),
        fmt="mcap",
        stages=["ingest", STATS],
        stage_options={"stats": {"min_rows": 1000}},
    )
    assert [r.status for r in changed.logs] == ["ok"] * 3
    assert pq.read_table(out / "run_1" / "stats.parquet").num_rows == 0
    manifest = read_manifest(out / "run_1")
    assert manifest is not None
    assert manifest["params"]["options"] == {"stats": {"min_rows": 1000}}  # your stages'
    assert manifest["params"]["run"] == {"ingest": {"format": "mcap"}}  # the built-in ones

    write_log(good[2], seed=99, agents=4)  # a changed input is redone, the others skipped
    final = run(
        good,
        out,
        BatchParams(scheduler=scheduler),
        fmt="mcap",
        stages=["ingest", STATS],
        stage_options={"stats": {"min_rows": 1000}},
    )
    assert [r.status for r in final.logs] == ["skipped", "skipped", "ok"]

    forced = run(
        good[:1],
        out,
        BatchParams(scheduler=scheduler, resume=False),
        fmt="mcap",
        stages=["ingest", STATS],
        stage_options={"stats": {"min_rows": 1000}},
    )
    assert forced.logs[0].status == "ok"


def test_killed_worker_task_is_retried(logs: list[Path], tmp_path: Path, scheduler: str) -> None:
    from distributed import Client

    out = tmp_path / "out"
    marker = tmp_path / "killed.pid"
    with Client(scheduler) as client:
        before = set(client.scheduler_info()["workers"])
    summary = run(
        logs[:2],
        out,
        BatchParams(scheduler=scheduler, retries=1),
        fmt="mcap",
        stages=[CRASH_ONCE],
        stage_options={"crash_once": {"marker": str(marker)}},
    )
    assert marker.exists()  # the first attempt ran and killed its worker process
    killed_pid = int(marker.read_text())
    by = summary.by_name()
    assert by["run_0"].status == by["run_1"].status == "ok"
    pids = {by[n].stages["crash_once"]["pid"] for n in ("run_0", "run_1")}
    assert all(isinstance(p, int) for p in pids)
    killed = [n for n in ("run_0", "run_1") if by[n].stages["crash_once"]["pid"] == killed_pid]
    assert killed == []  # no log finished in the killed process: its task was retried
    for name in ("run_0", "run_1"):
        assert (out / name / "partial.txt").read_text() == "complete"
    assert _leftovers(out) == []  # the killed attempt's temporary folder was cleaned up
    with Client(scheduler) as client:
        client.wait_for_workers(2, timeout=30)  # the nanny restarted the killed worker
        assert set(client.scheduler_info()["workers"]) != before


def test_local_cluster_on_demand_pins_threads_and_reports_worker_death(
    logs: list[Path], tmp_path: Path, scheduler: str
) -> None:
    out = tmp_path / "out"
    marker = tmp_path / "killed.pid"
    options = {"crash_once": {"marker": str(marker)}}
    summary = run(
        logs[:2],
        out,
        BatchParams(workers=2, retries=0),
        fmt="mcap",
        stages=[THREADS, CRASH_ONCE],
        stage_options=options,
    )
    assert summary.workers == 2
    failed = [r for r in summary.logs if r.status == "failed"]
    done = [r for r in summary.logs if r.status == "ok"]
    assert len(failed) == 1 and len(done) == 1  # the first to run killed its worker
    assert "worker died" in (failed[0].error or "")
    assert done[0].stages["threads"]["max_pool_threads"] == 1  # BLAS/OpenMP pinned in tasks
    assert done[0].stages["threads"]["env"] == "1,1"
    assert not (out / failed[0].name).exists()  # nothing half-written at the final path
    assert _leftovers(out) == []  # the killed attempt's temporary folder: removed by the client
    again = run(
        logs[:2],
        out,
        BatchParams(scheduler=scheduler, retries=0),
        fmt="mcap",
        stages=[THREADS, CRASH_ONCE],
        stage_options=options,
    )
    statuses = {r.name: r.status for r in again.logs}
    assert statuses == {failed[0].name: "ok", done[0].name: "skipped"}
    assert (out / failed[0].name / "partial.txt").read_text() == "complete"
    assert _leftovers(out) == []
