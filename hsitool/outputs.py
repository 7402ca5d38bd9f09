"""Outputs never destroy inputs or foreign files: the one guard every command runs first.

:func:`guard` refuses, before any work, an output that

* is one of the command's inputs (same file after resolving symlinks, or the same inode: a hard
  link), contains one (a folder output whose replacement would delete it) or lies inside an input
  folder;
* exists and is not hsitool's own product of the same kind: a folder without a ``manifest.json``
  of the same stage, a file that is not an hsitool MCAP, a Rerun recording, ... (``force=True``,
  the CLI's ``--force``, replaces it anyway; an empty file or folder holds nothing to lose);
* cannot be written: a folder where a file is wanted (or the reverse), a parent that is a file, a
  read-only or non-writable folder;
* is not a regular file or folder: a character or block device (``/dev/null``), a FIFO, a socket,
  or a symbolic link to one. Writing atomically replaces the path, so the node itself would be
  destroyed (as root, ``-o /dev/null`` would remove the device); no command writes to standard
  output by a path, so these are refused even with ``--force``.

Inside :func:`exclusive` (the CLI runs every command in it), the guard also makes this process
the one writer of each output until the command ends (:func:`hsitool.atomic.lock_output`): a
second run writing the same output at the same time is refused with one line.

Like git, hsitool replaces only what it wrote. The refusal is an :class:`OutputError` (one line,
exit code 2). The guarded outputs are remembered so that a later file-system error without a path
(disk full inside a library) still names them (:func:`current_outputs`).
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import struct
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from hsitool.errors import OutputError

__all__ = [
    "FILE_KINDS",
    "MIN_FREE_BYTES",
    "Output",
    "check_room",
    "current_outputs",
    "exclusive",
    "file_output",
    "folder_output",
    "guard",
    "is_hsitool_mcap",
    "node_kind",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
_EXCLUSIVE: list[bool] = []
RRD_MAGIC = b"RRF2"
_CURRENT: list[Path] = []


@dataclass(frozen=True)
class Output:
    """One output of a command: a folder written by ``stage`` or a file of ``kind``."""

    path: Path
    kind: str
    folder: bool


def folder_output(path: str | Path, stage: str) -> Output:
    """A folder output whose ``manifest.json`` records ``stage`` (features, discover, ...)."""
    return Output(Path(path), stage, True)


def file_output(path: str | Path, kind: str) -> Output:
    """A file output of ``kind``, one of :data:`FILE_KINDS`."""
    if kind not in FILE_KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    return Output(Path(path), kind, False)


def node_kind(path: str | Path) -> str | None:
    """What ``path`` is when it is neither a regular file nor a folder ("a FIFO", ...), after
    following symbolic links; None for files, folders and missing paths."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _head(path: Path, n: int = 4096) -> bytes:
    """The first ``n`` bytes of a regular file (never blocks on a FIFO or device: b"")."""
    if node_kind(path) is not None:
        return b""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return b""
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return b""
        return os.read(fd, n)
    except OSError:
        return b""
    finally:
        os.close(fd)


def is_hsitool_mcap(path: str | Path) -> bool:
    """Whether ``path`` is an MCAP file whose header names hsitool as the writing library."""
    from mcap.opcode import Opcode

    head = _head(Path(path), 1024)
    if not head.startswith(MCAP_MAGIC) or len(head) < 21 or head[8] != Opcode.HEADER:
        return False
    at = 17
    (n,) = struct.unpack_from("<I", head, at)  # profile
    at += 4 + n
    if at + 4 > len(head):
        return False
    (n,) = struct.unpack_from("<I", head, at)  # library
    return head[at + 4 : at + 4 + n].startswith(b"hsitool")


def _is_rrd(path: Path) -> bool:
    head = _head(path)
    return head.startswith(RRD_MAGIC) and b"hsitool" in head


def _is_report(path: Path) -> bool:
    return _head(path, 64).startswith(b"# hsitool pipeline report")


def _is_sim_tsv(path: Path) -> bool:
    return b"DESCRIPTION\thsitool simulate" in _head(path)


def _is_goals_csv(path: Path) -> bool:
    """One of the simulator's goal sets, byte for byte (a user's own goals CSV has the same
    header: it is not hsitool's to replace)."""
    from hsitool.sim.writers import simulator_goal_texts

    head = _head(path, 1 << 16)
    return any(head == text.encode() for text in simulator_goal_texts())


def _is_batch_summary(path: Path) -> bool:
    if path.suffix == ".md":
        return _head(path, 32).startswith(b"# Batch summary")
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(doc, dict) and "logs" in doc


def _never(path: Path) -> bool:
    return False


#: File kinds and how an existing file is recognised as hsitool's own product of that kind.
FILE_KINDS: dict[str, Callable[[Path], bool]] = {
    "mcap": is_hsitool_mcap,
    "rrd": _is_rrd,
    "report": _is_report,
    "thor-tsv": _is_sim_tsv,
    "goals-csv": _is_goals_csv,
    "batch-summary": _is_batch_summary,
    "atc-csv": _never,  # no marker in the format: replaced only with --force
    "png": _never,
}

_WHAT = {
    "mcap": "an MCAP log written by hsitool",
    "rrd": "a Rerun recording written by hsitool",
    "report": "an hsitool pipeline report",
    "thor-tsv": "a THÖR TSV written by hsitool simulate",
    "goals-csv": "a goals CSV written by hsitool simulate",
    "batch-summary": "an hsitool batch summary",
    "atc-csv": "known to be hsitool's",
    "png": "known to be hsitool's",
}


#: free space [bytes] below which a recording is not started: rerun's file sink blocks for
#: ever on a write that fails for lack of space (rerun-sdk 0.41), so a full disk is refused first
MIN_FREE_BYTES = 1 << 20


def check_room(path: str | Path, need: int = MIN_FREE_BYTES) -> None:
    """Refuse to start writing ``path`` when its file system has less than ``need`` bytes free."""
    parent = _resolved(Path(path)).parent
    while not parent.exists():
        parent = parent.parent
    try:
        st = os.statvfs(parent)
    except OSError:
        return
    free = st.f_bavail * st.f_frsize
    if free < need:
        raise OutputError(
            path,
            f"no space left on the device ({free >> 10} KiB free in {parent}; at least "
            f"{need >> 20} MiB needed to start writing)",
        )


def current_outputs() -> list[Path]:
    """The outputs of the last :func:`guard` call (named by file-system error messages)."""
    return list(_CURRENT)


def _resolved(path: Path) -> Path:
    return Path(os.path.abspath(path.expanduser())).resolve()


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _check_against_input(out: Output, rout: Path, src: Path) -> None:
    rsrc = _resolved(src)
    if _same(out.path, src) or rout == rsrc:
        raise OutputError(out.path, f"output is the input {src}; choose another output path")
    if _inside(rsrc, rout):
        raise OutputError(
            out.path, f"output would replace a folder that holds the input {src}; choose another"
        )
    if rsrc.is_dir() and _inside(rout, rsrc):
        raise OutputError(out.path, f"output lies inside the input folder {src}; choose another")


def _check_writable(out: Output) -> None:
    parent = _resolved(out.path).parent
    while not parent.exists():
        if os.path.lexists(parent):  # a dangling symlink
            raise OutputError(out.path, f"{parent} is a broken symbolic link")
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(out.path, f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        try:
            readonly = bool(os.statvfs(parent).f_flag & os.ST_RDONLY)
        except OSError:
            readonly = False
        why = "read-only file system" if readonly else "permission denied"
        raise OutputError(out.path, f"cannot write in {parent}: {why}")


def _check_existing(out: Output, force: bool) -> None:
    path = out.path
    if not os.path.lexists(path):
        return
    kind = node_kind(path)
    if kind is not None:
        raise OutputError(
            path,
            f"is {kind}, not a regular file or folder: hsitool writes only files and folders "
            "(it would replace the node); choose another output path",
        )
    advice = "remove it, choose another output or pass --force to replace it"
    if out.folder:
        if not path.is_dir():
            if force:
                return
            raise OutputError(path, f"exists and is a file, not a folder; {advice}")
        from hsitool.manifest import MANIFEST_NAME

        if not any(path.iterdir()) or force:
            return
        try:
            stage = json.loads(_head(path / MANIFEST_NAME, 1 << 22)).get("stage")
        except (OSError, ValueError, AttributeError, UnicodeDecodeError, RecursionError):
            stage = None
        if stage != out.kind:
            raise OutputError(
                path,
                f"folder exists and is not an 'hsitool {out.kind}' output (no {MANIFEST_NAME} "
                f"of that stage); {advice}",
            )
        return
    if path.is_dir():
        raise OutputError(path, "is a folder; give a file path")
    if not os.path.exists(path):
        raise OutputError(path, "is a broken symbolic link; remove it or choose another path")
    if force or os.path.getsize(path) == 0 or FILE_KINDS[out.kind](path):
        return
    raise OutputError(path, f"file exists and is not {_WHAT[out.kind]}; {advice}")


def guard(
    outputs: Iterable[Output],
    inputs: Sequence[str | Path | None] = (),
    *,
    force: bool = False,
) -> None:
    """Refuse ``outputs`` that would destroy an input or a foreign file, or cannot be written.

    ``inputs`` are every file or folder the command reads (None entries and built-in names that
    are not paths are ignored). Raises :class:`OutputError`; does nothing else.
    """
    outs = list(outputs)
    srcs = [Path(s) for s in inputs if s is not None and os.path.lexists(Path(s))]
    for out in outs:
        rout = _resolved(out.path)
        for src in srcs:
            _check_against_input(out, rout, src)
        _check_existing(out, force)
        _check_writable(out)
    if _EXCLUSIVE:
        from hsitool.atomic import lock_output

        for out in outs:
            lock_output(out.path)
    _CURRENT[:] = [o.path for o in outs]


@contextlib.contextmanager
def exclusive() -> Iterator[None]:
    """Within this block, :func:`guard` locks every output it passes until the block ends."""
    from hsitool.atomic import release_locks

    _EXCLUSIVE.append(True)
    try:
        yield
    finally:
        _EXCLUSIVE.pop()
        if not _EXCLUSIVE:
            release_locks()
