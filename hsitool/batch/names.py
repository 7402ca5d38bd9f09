"""Per-log output folder names: safe inside OUT_DIR whatever the input is called.

A name keeps only ``[A-Za-z0-9._-]`` from the input's file name (its last suffix removed), never
starts with ``.`` or ``_`` (hidden files and the batch's own ``_pooled`` folder), is never ``.`` or
``..`` and never collides with the batch's summary files. Inputs whose names collide (compared
case-insensitively, for macOS and Windows file systems) each get a suffix made from a hash of their
resolved path, so the mapping depends only on the set of colliding inputs, not on their order.
"""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

__all__ = ["MAX_NAME", "RESERVED", "log_names", "sanitise_name"]

MAX_NAME = 96
RESERVED = frozenset({"summary.json", "summary.md", "manifest.json"})
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def sanitise_name(raw: str) -> str:
    """A single safe path component derived from ``raw`` (an input's file name or stem)."""
    name = raw.replace("\\", "/").rsplit("/", 1)[-1]
    name = _UNSAFE.sub("_", name)
    name = re.sub(r"\.{2,}", ".", name)
    name = name.lstrip("._-")
    name = name[:MAX_NAME].rstrip(".")
    if not name:
        return "log"
    if name.lower() in RESERVED:
        return f"log-{name}"
    return name


def _stem(path: Path) -> str:
    name = path.name
    if "." in name.lstrip("."):
        name = name[: name.rfind(".")]
    return name or path.name


def _path_hash(path: Path) -> str:
    return hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]


def log_names(inputs: Sequence[Path]) -> list[str]:
    """One distinct output folder name per input, in input order.

    >>> log_names([Path("a/run 1.tsv"), Path("b/../x.csv")])
    ['run_1', 'x']
    """
    base = [sanitise_name(_stem(p)) for p in inputs]
    groups: dict[str, list[int]] = defaultdict(list)
    for i, name in enumerate(base):
        groups[name.lower()].append(i)
    out = list(base)
    for members in groups.values():
        if len(members) > 1:
            for i in members:
                out[i] = f"{base[i][: MAX_NAME - 9]}-{_path_hash(inputs[i])}"
    # a hash suffix could in principle hit another input's plain name: number what remains
    seen: set[str] = set()
    for i, name in enumerate(out):
        final, k = name, 2
        while final.lower() in seen:
            final, k = f"{name}-{k}", k + 1
        seen.add(final.lower())
        out[i] = final
    return out
