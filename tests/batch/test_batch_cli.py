"""``hsitool batch`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_support import write_log
from typer.testing import CliRunner

from hsitool.batch.cli import parse_options
from hsitool.cli import app
from hsitool.errors import BatchError


def test_parse_options() -> None:
    assert parse_options(["features.goal-mode=online", "discover.alpha=0.01", "x.y=[1, 2]"]) == {
        "features": {"goal_mode": "online"},
        "discover": {"alpha": 0.01},
        "x": {"y": [1, 2]},
    }
    with pytest.raises(BatchError, match=r"STAGE\.KEY=VALUE"):
        parse_options(["alpha=0.1"])


def test_cli_batch_reports_and_exits_1_on_a_failed_log(tmp_path: Path, scheduler: str) -> None:
    good = write_log(tmp_path / "a b.mcap")
    bad = tmp_path / "../" / tmp_path.name / "bad.mcap"
    bad.write_text("not an mcap")
    out = tmp_path / "out"
    args = [
        "batch",
        str(good),
        str(bad),
        "--format",
        "mcap",
        "-o",
        str(out),
        "--stages",
        "ingest",
        "--scheduler",
        scheduler,
        "--retries",
        "0",
    ]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    assert "2 logs: 1 ok, 1 failed" in result.output
    assert "failed bad:" in result.output
    doc = json.loads((out / "summary.json").read_text())
    assert {r["name"]: r["status"] for r in doc["logs"]} == {"a_b": "ok", "bad": "failed"}
    again = CliRunner().invoke(app, [*args[:2], *args[3:]])  # the good log only
    assert again.exit_code == 0 and "1 skipped" in again.output


def test_cli_batch_bad_stage_is_a_user_error(tmp_path: Path) -> None:
    good = write_log(tmp_path / "a.mcap")
    result = CliRunner().invoke(
        app, ["batch", str(good), "-f", "mcap", "-o", str(tmp_path / "o"), "--stages", "nope"]
    )
    assert isinstance(result.exception, BatchError)
    assert not (tmp_path / "o").exists()
