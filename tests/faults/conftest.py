"""Shared parts of the fault tests: small real inputs, an in-process CLI run, file-system faults.

Inputs are made by hsitool itself (simulator -> THÖR TSV / MCAP -> features -> graph), small
enough that a stage takes a fraction of a second. Faults are real: a read-only tmpfs mount, a tiny
tmpfs (ENOSPC), the process file size limit (EFBIG), real hard and symbolic links.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import resource
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from hsitool.causal.params import DiscoverParams


@dataclass(frozen=True)
class Workspace:
    """Inputs every fault case reads (never to be changed by any case)."""

    root: Path
    raw: Path  # THÖR TSV
    log: Path  # MCAP
    features: Path
    graph: Path  # folder with graph.json


@pytest.fixture(scope="session")
def ws(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    from hsitool.causal import run_discover
    from hsitool.features import compute_features
    from hsitool.sim import simulate, write_mcap, write_thor_tsv

    root = tmp_path_factory.mktemp("inputs")
    result = simulate("human-goal", seed=0, n_agents=2, duration=20.0, rate=10.0)
    raw = write_thor_tsv(result, root / "run.tsv")
    log = write_mcap(result, root / "run.mcap")
    compute_features(log, root / "feat")
    run_discover(root / "feat", root / "graph", DiscoverParams(test="parcorr"))
    return Workspace(root, Path(raw), Path(log), root / "feat", root / "graph")


def snapshot(*roots: Path) -> dict[str, tuple[str, int, str]]:
    """Every entry below ``roots``: kind, mode and content hash (links not followed)."""
    out: dict[str, tuple[str, int, str]] = {}
    for root in roots:
        entries = [root, *sorted(root.rglob("*"))] if root.is_dir() else [root]
        for p in entries:
            if not os.path.lexists(p):
                continue
            st = p.lstat()
            if p.is_symlink():
                out[str(p)] = ("link", st.st_mode, os.readlink(p))
            elif p.is_dir():
                out[str(p)] = ("dir", st.st_mode, "")
            else:
                out[str(p)] = ("file", st.st_mode, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run ``hsitool -q ARGV`` in this process through the real entry point; (exit code, stderr)."""
    from hsitool.cli import main

    capsys.readouterr()
    old = sys.argv
    sys.argv = ["hsitool", "-q", *argv]
    code: int
    try:
        main()
        code = 0
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    finally:
        sys.argv = old
    return code, capsys.readouterr().err


def run_cli_bounded(
    argv: list[str], *, file_size: int | None = None, timeout: float = 90.0
) -> tuple[int, str]:
    """``hsitool -q ARGV`` in a subprocess (optionally under RLIMIT_FSIZE), given ``timeout``
    seconds. For viz: rerun-sdk 0.41's file sink can block for ever when a write fails
    (seen in rec.save and rec.flush after EFBIG / ENOSPC, in its Rust threads, where hsitool
    cannot interrupt it); a run that blocks is an expected failure of that library, not a
    hang of the suite."""
    import signal

    def limit() -> None:
        if file_size is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))

    try:
        proc = subprocess.run(
            [sys.executable, "-m", "hsitool", "-q", *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=limit,
            check=False,
        )
    except subprocess.TimeoutExpired:
        pytest.xfail("rerun's file sink blocked on a failed write (rerun-sdk 0.41)")
    return proc.returncode, proc.stderr


def assert_one_line_error(code: int, err: str) -> None:
    """Exit code 2 and exactly one stderr line, an hsitool error, no traceback."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("hsitool: error: "), err
    assert "Traceback" not in err


def _mount(target: Path, options: str) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    target.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(target)],
        capture_output=True,
        check=False,
    )
    return proc.returncode == 0


def _umount(target: Path) -> None:
    subprocess.run(["umount", "-l", str(target)], capture_output=True, check=False)


@pytest.fixture
def readonly_dir(tmp_path: Path) -> Iterator[Path]:
    """A folder that cannot be written: a read-only tmpfs (root), else mode 0555."""
    target = tmp_path / "ro"
    if _mount(target, "ro,size=64k"):
        try:
            yield target
        finally:
            _umount(target)
        return
    if os.geteuid() == 0:
        pytest.skip("root without mount: cannot make a read-only folder")
    target.mkdir(exist_ok=True)
    target.chmod(0o555)
    try:
        yield target
    finally:
        target.chmod(0o755)


@pytest.fixture
def full_dir(tmp_path: Path) -> Iterator[Path]:
    """A folder on a 64 KiB tmpfs: writes beyond that fail with ENOSPC."""
    target = tmp_path / "full"
    if not _mount(target, "size=64k"):
        pytest.skip("cannot mount a small tmpfs here")
    try:
        yield target
    finally:
        _umount(target)


@contextlib.contextmanager
def file_size_limit(limit: int) -> Iterator[None]:
    """RLIMIT_FSIZE for this process: writes past ``limit`` bytes fail with EFBIG (Python
    ignores SIGXFSZ), like a full disk for the writer."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def temporaries(folder: Path) -> list[str]:
    """hsitool temporaries (``.NAME.<pid>...tmp`` / ``.old``) left in ``folder``."""
    from hsitool.atomic import final_of_temp

    if not folder.is_dir():
        return []
    return sorted(
        p.name for p in folder.iterdir() if final_of_temp(p) != p or p.name.startswith(".hsitool")
    )
