"""Bad input: one stderr line naming file, line and field, exit code 2, nothing at the output."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hsitool.errors import InputError
from hsitool.ingest import convert, read_metadata
from hsitool.ingest.atc import convert_atc
from hsitool.ingest.common import ConvertContext
from hsitool.ingest.params import AtcIngest

from . import rawfiles


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "hsitool", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=120,
    )


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert lines[0].startswith("hsitool: error: ")
    for needle in needles:
        assert needle in lines[0], lines[0]


def assert_no_output(folder: Path, out: Path) -> None:
    assert not out.exists()
    assert not [p for p in folder.iterdir() if p.name.startswith(f".{out.name}")]


def atc_lines(tmp_path: Path) -> list[str]:
    src, _ = rawfiles.write_atc_csv(tmp_path / "atc-20121114.csv")
    return src.read_text().splitlines()


@pytest.fixture
def atc_src(tmp_path: Path) -> tuple[Path, list[str]]:
    return tmp_path / "atc-20121114.csv", atc_lines(tmp_path)


def test_truncated_last_line(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    src.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:20])
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "atc", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, f"atc-20121114.csv:{len(lines)}:", "no line end", "cut short")
    assert_no_output(tmp_path, out)


def test_non_numeric_field(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    parts = lines[10].split(",")
    parts[2] = "12a4"
    lines[10] = ",".join(parts)
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "atc", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, "atc-20121114.csv:11:", "field 'x'", "not a number")
    assert_no_output(tmp_path, out)


def test_skip_policy_counts_bad_lines(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    n = len(lines)
    lines[5] = lines[5].replace(",", ";", 3)
    parts = lines[10].split(",")
    parts[3] = "abc"
    lines[10] = ",".join(parts)
    src.write_text("\n".join(lines) + "\n" + lines[-1][:15])
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "atc", str(src), "-o", str(out), "--on-bad", "skip", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "truncated_line=1" in proc.stdout and "non_numeric=1" in proc.stdout
    assert "unterminated_last_line=1" in proc.stdout  # the cut last line
    meta = read_metadata(out)
    assert meta["dropped.truncated_line"] == "1" and meta["dropped.non_numeric"] == "1"
    assert int(meta["rows_read"]) == n + 1
    assert int(meta["rows_written"]) == n - 2


def test_quiet_prints_no_summary(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    src.write_text("\n".join(lines) + "\n")
    proc = run_cli(
        "--quiet", "ingest", "atc", str(src), "-o", str(tmp_path / "o.mcap"), cwd=tmp_path
    )
    assert proc.returncode == 0 and proc.stdout == ""
    # warnings stay (the generated rows move at ~850 m/s: the implausible-speed warning)
    assert proc.stderr == "" or proc.stderr.startswith("WARNING"), proc.stderr
    assert "INFO" not in proc.stderr and "rows" not in proc.stderr, proc.stderr


def test_time_goes_back(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    lines[30], lines[40] = lines[40], lines[30]
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "atc", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, "atc-20121114.csv:32:", "field 'time'", "time goes back")
    assert_no_output(tmp_path, out)


def test_empty_file(tmp_path: Path) -> None:
    src = tmp_path / "atc-20121114.csv"
    src.write_text("")
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "atc", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, "atc-20121114.csv:1:", "empty file")
    assert_no_output(tmp_path, out)


def test_wrong_header_thor(tmp_path: Path) -> None:
    src, _ = rawfiles.write_thor_tsv(tmp_path / "Exp_1_run_1.tsv")
    text = src.read_text().splitlines()
    src.write_text("\n".join(["hello world", *text[1:]]) + "\n")
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "thor", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, "Exp_1_run_1.tsv:1:", "wrong header")
    assert_no_output(tmp_path, out)


def test_wrong_header_magni_missing_centroid(tmp_path: Path) -> None:
    src, _ = rawfiles.write_magni_csv(tmp_path / "THOR-Magni_120522_SC1A_R1.csv")
    text = src.read_text().replace("LO1 Centroid_Y", "LO1 Centroid_Q")
    src.write_text(text)
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "thor-magni", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, ":17:", "field 'LO1 Centroid_Y'", "missing centroid column")
    assert_no_output(tmp_path, out)


def test_missing_column_csv(tmp_path: Path) -> None:
    src = tmp_path / "t.csv"
    src.write_text("time,id,x,y\n0,a,1,2\n")
    out = tmp_path / "o.mcap"
    proc = run_cli(
        "ingest",
        "csv",
        str(src),
        "--time",
        "time",
        "--id",
        "id",
        "--x",
        "x",
        "--y",
        "py",
        "-o",
        str(out),
        cwd=tmp_path,
    )
    assert_one_line_error(proc, "t.csv:1:", "field 'y'", "missing column 'py'")
    assert_no_output(tmp_path, out)


def test_unreadable_mat(tmp_path: Path) -> None:
    src = tmp_path / "Exp_1_run_1.mat"
    src.write_bytes(b"MATLAB 5.0 MAT-file" + os.urandom(300))
    out = tmp_path / "o.mcap"
    proc = run_cli("ingest", "thor", str(src), "-o", str(out), cwd=tmp_path)
    assert_one_line_error(proc, "Exp_1_run_1.mat:", "unreadable MAT file")
    assert_no_output(tmp_path, out)


def test_failure_late_in_file_leaves_nothing(tmp_path: Path, atc_src) -> None:
    """The error comes after several blocks were written: the partial file is removed."""
    src, lines = atc_src
    lines[-3], lines[-10] = lines[-10], lines[-3]
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    with pytest.raises(InputError) as info:
        convert(src, out, fmt="atc", block_bytes=1024)
    assert info.value.line == len(lines) - 8 and info.value.field == "time"
    assert_no_output(tmp_path, out)


def test_interrupted_conversion_leaves_nothing(tmp_path: Path, atc_src) -> None:
    src, lines = atc_src
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    out.write_bytes(b"previous result")
    calls = []

    def interrupt(_n: int) -> None:
        calls.append(_n)
        if len(calls) == 2:
            raise KeyboardInterrupt

    ctx = ConvertContext(advance=interrupt)
    with pytest.raises(KeyboardInterrupt):
        convert_atc(src, out, ctx, AtcIngest(block_bytes=1024))
    assert out.read_bytes() == b"previous result"  # untouched: the new file never replaced it
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".o.mcap")]
