"""Output folder names: safe, distinct, deterministic."""

from __future__ import annotations

from pathlib import Path

from hsitool.batch import log_names, sanitise_name


def test_names_cannot_leave_the_output_folder() -> None:
    for raw in ["../../etc/passwd", "..", ".", "/abs/x/../..", "a/b\\..\\c", "...", ""]:
        name = sanitise_name(raw)
        assert name and "/" not in name and "\\" not in name
        assert name not in (".", "..") and not name.startswith(".")
    assert sanitise_name("../../etc/passwd") == "passwd"
    assert sanitise_name("..") == "log"


def test_odd_characters_reserved_and_hidden_names() -> None:
    assert sanitise_name("Exp 1 run:3 (copy)") == "Exp_1_run_3_copy_"
    assert sanitise_name("THÖR-run") == "TH_R-run"
    assert sanitise_name(".hidden") == "hidden"
    assert sanitise_name("_pooled") == "pooled"
    assert sanitise_name("summary.json") == "log-summary.json"
    assert len(sanitise_name("x" * 500)) <= 96


def test_stems_and_collisions_are_deterministic() -> None:
    a, b, c = Path("/d1/run.tsv"), Path("/d2/run.tsv"), Path("/d3/RUN.csv")
    names = log_names([a, b, c, Path("/d1/other.tsv")])
    assert names[3] == "other"
    assert len({n.lower() for n in names}) == 4
    assert all(n.lower().startswith("run-") for n in names[:3])
    assert log_names([c, a, b]) == [names[2], names[0], names[1]]  # order does not matter
    assert log_names([a]) == ["run"]
    assert log_names([Path("x.tar.gz"), Path("x.tar")]) == ["x.tar", "x"]
