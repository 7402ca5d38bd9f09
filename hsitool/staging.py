"""A multi-stage output folder built beside the old one and exchanged once.

``hsitool pipeline`` writes several stage outputs into one folder (log.mcap, features/, graph/,
predict/, recording.rrd, manifest.json, report.md). Replacing each of them atomically is not
enough: a run killed between two stages would leave the new features beside the old graph. Here
the whole run is built in a temporary folder beside the final one
(:func:`hsitool.atomic.atomic_dir`) and exchanged with it in one step once every stage is
written, so the final folder always holds the old run or the new one, whole.

What the run does not write is kept: entries of the old folder that are not the run's own
(``owned``: a user's notes, an input kept there) are linked (else copied) into the new folder
just before the exchange. Paths of the temporary folder that stages recorded in their manifests
and reports are rewritten to the final path.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import stat
from collections.abc import Collection, Iterator
from pathlib import Path

from hsitool.atomic import atomic_dir, final_of_temp

__all__ = ["relocate", "staged_output"]

log = logging.getLogger(__name__)

_TEXT_OUTPUTS = ("manifest.json", "*.md")


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


def _carry_over(old: Path, new: Path, owned: Collection[str]) -> list[str]:
    """Link every entry of ``old`` the run does not own (and is not a temporary) into ``new``."""
    kept: list[str] = []
    for entry in sorted(os.scandir(old), key=lambda e: e.name):
        name = entry.name
        if name in owned or os.path.lexists(new / name) or final_of_temp(name).name != name:
            continue
        src, dst = old / name, new / name
        if entry.is_symlink():
            os.symlink(os.readlink(src), dst)
        elif entry.is_dir(follow_symlinks=False):
            shutil.copytree(src, dst, symlinks=True, copy_function=_link_or_copy)
        else:
            _link_or_copy(str(src), str(dst))
        kept.append(name)
    return kept


def relocate(tmp: Path, final: Path) -> None:
    """Rewrite the temporary folder's path to the final one in the run's manifests and reports."""
    old, new = str(tmp), str(final)
    for pattern in _TEXT_OUTPUTS:
        for path in tmp.rglob(pattern):
            if not path.is_file() or path.is_symlink():
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                continue
            if old in text:
                path.write_text(text.replace(old, new), encoding="utf-8")


@contextlib.contextmanager
def staged_output(final: str | Path, owned: Collection[str]) -> Iterator[Path]:
    """Yield an empty folder beside ``final`` to build the whole output in; on success it
    replaces ``final`` in one exchange, keeping the old folder's entries not in ``owned``.

    A symbolic link ``final`` is followed (its target is replaced). On an exception, SIGTERM or
    Ctrl-C the temporary folder is removed and ``final`` is untouched; after kill -9 the next
    writer of ``final`` removes it (:func:`hsitool.atomic.clean_stale`).
    """
    final = Path(final)
    if final.is_symlink():
        final = final.resolve()
    final = Path(os.path.abspath(final))
    with atomic_dir(final) as tmp:
        if final.is_dir():
            os.chmod(tmp, stat.S_IMODE(final.stat().st_mode))
        yield tmp
        relocate(tmp, final)
        if final.is_dir():
            kept = _carry_over(final, tmp, owned)
            if kept:
                log.debug("%s: kept %s (not outputs of this run)", final, kept)
