"""``hsitool simulate`` through the real CLI entry point."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow as pa
from typer.testing import CliRunner

from hsitool.cli import app
from hsitool.ingest import read_tracks


def test_simulate_thor_tsv_writes_goals_beside(tmp_path: Path) -> None:
    out = tmp_path / "run.tsv"
    res = CliRunner().invoke(
        app,
        [
            "simulate",
            "human-goal",
            "--format",
            "thor",
            "--seed",
            "2",
            "--n-agents",
            "2",
            "--duration",
            "20",
            "-o",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    assert out.read_text().startswith("NO_OF_FRAMES\t2000\n")
    goals = (tmp_path / "run_goals.csv").read_text().splitlines()
    assert goals[0] == "id,x,y,radius" and len(goals) == 5
    assert "theta_g->d_g" in res.output


def test_simulate_mcap_and_atc(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(
        app, ["simulate", "moving-obstacles", "--duration", "30", "-o", str(tmp_path / "m.mcap")]
    )
    assert res.exit_code == 0, res.output
    table = pa.Table.from_batches(list(read_tracks(tmp_path / "m.mcap")))
    assert "sim/moving-obstacles-0/Citi_1" in set(table["agent_id"].to_pylist())
    res = runner.invoke(
        app,
        [
            "simulate",
            "moving-obstacles",
            "-f",
            "atc",
            "--duration",
            "30",
            "-o",
            str(tmp_path / "a.csv"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert len((tmp_path / "a.csv").read_text().splitlines()[0].split(",")) == 8
    assert (tmp_path / "a_goals.csv").is_file()


def test_simulate_help_and_user_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["simulate", "--help"])
    assert res.exit_code == 0 and "Example: hsitool simulate" in res.output
    proc = subprocess.run(
        [sys.executable, "-m", "hsitool", "simulate", "crowd", "-o", str(tmp_path / "x.mcap")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "hsitool: error: Invalid value for 'scenario': 'crowd' is not one of 'human-goal', "
        "'moving-obstacles'. (see: hsitool simulate --help)"
    ]
    assert not (tmp_path / "x.mcap").exists()


def test_format_follows_the_suffix_and_a_contradiction_is_refused(tmp_path: Path) -> None:
    """``-o s.tsv`` without --format is a THÖR TSV (it used to be an MCAP under a .tsv name);
    --format naming another format than the suffix is one line, exit 2, nothing written."""
    runner = CliRunner()
    base = ["simulate", "human-goal", "--n-agents", "2", "--duration", "20"]
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "s.tsv")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "s.tsv").read_text().startswith("NO_OF_FRAMES")
    assert (tmp_path / "s_goals.csv").is_file()
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "s.csv")])
    assert res.exit_code == 0 and (tmp_path / "s.csv").read_text().count(",") > 100
    proc = subprocess.run(
        [sys.executable, "-m", "hsitool", *base, "--format", "mcap", "-o", str(tmp_path / "m.tsv")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "hsitool: error: --format mcap writes an MCAP log, but m.tsv is named like a THÖR TSV: "
        "give -o m.mcap or --format thor (or leave --format out: the suffix tells it)"
    ]
    assert not (tmp_path / "m.tsv").exists() and not (tmp_path / "m_goals.csv").exists()
