"""Manifests: every output folder records its parameters, input hashes and the hsitool version."""

from __future__ import annotations

import hashlib
import json
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hsitool.atomic import atomic_write_text

__all__ = ["MANIFEST_NAME", "file_sha256", "read_manifest", "write_manifest"]

MANIFEST_NAME = "manifest.json"


def file_sha256(path: str | Path, block: int = 1 << 20) -> str:
    """SHA-256 of a file (or of every file below a folder, in sorted order), streamed."""
    p = Path(path)
    h = hashlib.sha256()
    files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode())
        with open(f, "rb") as fh:
            while chunk := fh.read(block):
                h.update(chunk)
    return h.hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return value.item()
    return value


def write_manifest(
    folder: str | Path,
    *,
    stage: str,
    params: Mapping[str, Any],
    inputs: Sequence[str | Path] = (),
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write ``manifest.json`` into ``folder`` and return its content.

    ``created`` is informative only; everything else is a pure function of the inputs and
    parameters, so two runs can be compared by their ``inputs`` and ``params``.
    """
    from hsitool import __version__

    doc: dict[str, Any] = {
        "stage": stage,
        "hsitool_version": __version__,
        "python": platform.python_version(),
        "params": _jsonable(dict(params)),
        "inputs": [{"path": str(p), "sha256": file_sha256(p)} for p in inputs],
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if extra:
        doc.update(_jsonable(dict(extra)))
    atomic_write_text(Path(folder) / MANIFEST_NAME, json.dumps(doc, indent=2, sort_keys=True))
    return doc


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The manifest of ``folder``, or None when it has none."""
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    result: dict[str, Any] = json.loads(path.read_text())
    return result
