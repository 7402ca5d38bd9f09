"""Batches through the real ingest stage: ATC day files to common-schema MCAP logs."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pytest
from batch_support import write_atc_csv

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.ingest import read_metadata, read_tracks


def test_atc_days_ingested_and_bad_line_reported(tmp_path: Path, scheduler: str) -> None:
    src = tmp_path / "atc"
    src.mkdir()
    days = [write_atc_csv(src / f"atc-2012112{i}.csv", seed=i, people=2 + i) for i in range(3)]
    bad = src / "atc-20121128.csv"
    lines = write_atc_csv(bad).read_text().splitlines()
    lines[49] = lines[49].replace(",1000,", ",1000,not-a-number-x,", 1).replace(",", ";", 1)
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    summary = run([*days, bad], out, BatchParams(scheduler=scheduler), fmt="atc", stages=["ingest"])
    by = summary.by_name()
    for i, day in enumerate(days):
        result = by[day.stem]
        assert result.status == "ok" and result.artefacts == ["log.mcap"]
        assert result.rows == 150 * (2 + i)
        log = out / day.stem / "log.mcap"
        assert read_metadata(log)["source_file"] == day.name
        table = pa.Table.from_batches(list(read_tracks(log)))
        assert table.num_rows == 150 * (2 + i)
        assert table.column("x").to_pylist()[0] == pytest.approx(0.0, abs=0.05)  # mm -> m
    failed = by[bad.stem]
    assert failed.status == "failed" and failed.failed_stage == "ingest"
    assert f"{bad.name}:50" in (failed.error or "")  # names the file and line
    assert not (out / bad.stem).exists()

    again = run(
        [*days, bad], out, BatchParams(scheduler=scheduler, retries=0), fmt="atc", stages=["ingest"]
    )
    assert [r.status for r in again.logs] == ["skipped"] * 3 + ["failed"]
    assert again.logs[3].attempts == 1
    redo = run(
        [days[0], bad],
        out,
        BatchParams(scheduler=scheduler),
        fmt="atc",
        stages=["ingest"],
        stage_options={"ingest": {"on_bad": "skip"}},
    )
    assert [r.status for r in redo.logs] == ["ok", "ok"]  # a changed parameter redoes the log
    assert (redo.logs[0].dropped, redo.logs[1].dropped) == (0, 1)  # the bad line, counted
    assert redo.logs[1].rows == 449
    assert "| atc-20121128 | ok | 449 | 1 |" in (out / "summary.md").read_text()


SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def test_sample_thor_log_through_ingest_and_features(tmp_path: Path, scheduler: str) -> None:
    from hsitool.features import load_features

    tsv = SAMPLES / "human_goal_thor.tsv"
    options = {"ingest": {"goals": str(SAMPLES / "human_goal_thor_goals.csv")}}
    summary = run(
        [tsv],
        tmp_path,
        BatchParams(scheduler=scheduler),
        fmt="thor",
        stages=["ingest", "features"],
        stage_options=options,
    )
    result = summary.logs[0]
    assert result.status == "ok", result.error
    assert result.artefacts == ["log.mcap", "features/"]
    assert result.rows is not None and result.rows > 1000
    assert result.dropped == result.stages["ingest"]["rows_read"] - result.rows
    features = load_features(tmp_path / "human_goal_thor" / "features", columns=["d_g"])
    assert features.num_rows > 0
