"""Manifests: every output folder records its parameters, input hashes and the hsitool version."""

from __future__ import annotations

import hashlib
import json
import logging
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hsitool.atomic import atomic_write_text

__all__ = [
    "MANIFEST_FIELDS",
    "MANIFEST_NAME",
    "check_manifest",
    "file_sha256",
    "read_manifest",
    "write_manifest",
]

log = logging.getLogger(__name__)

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
    hashes: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """Write ``manifest.json`` into ``folder`` and return its content.

    ``hashes``: SHA-256 of some ``inputs`` (by ``str(path)``) already computed, e.g. on a
    thread while the stage ran; the others are hashed here.

    ``created`` is informative only; everything else is a pure function of the inputs and
    parameters, so two runs can be compared by their ``inputs`` and ``params``.
    """
    from hsitool import __version__

    doc: dict[str, Any] = {
        "stage": stage,
        "hsitool_version": __version__,
        "python": platform.python_version(),
        "params": _jsonable(dict(params)),
        "inputs": [
            {"path": str(p), "sha256": (hashes or {}).get(str(p)) or file_sha256(p)} for p in inputs
        ],
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if extra:
        doc.update(_jsonable(dict(extra)))
    atomic_write_text(Path(folder) / MANIFEST_NAME, json.dumps(doc, indent=2, sort_keys=True))
    return doc


#: the typed fields of a manifest: name -> (JSON type, required)
MANIFEST_FIELDS: dict[str, tuple[type, bool]] = {
    "stage": (str, True),
    "params": (dict, True),
    "inputs": (list, False),
    "hsitool_version": (str, False),
    "python": (str, False),
    "created": (str, False),
}


def check_manifest(doc: Any) -> dict[str, Any]:
    """``doc`` if it is a manifest (:data:`MANIFEST_FIELDS`; inputs are {path, sha256}), else
    ``ValueError`` naming the field. Other keys (stage extras) are kept as they are."""
    if not isinstance(doc, dict):
        raise ValueError(f"must hold a JSON object, not {type(doc).__name__}")
    for name, (kind, required) in MANIFEST_FIELDS.items():
        if name not in doc:
            if required:
                raise ValueError(f"'{name}' is missing")
            continue
        if not isinstance(doc[name], kind):
            raise ValueError(f"'{name}' must be a {kind.__name__}, not {type(doc[name]).__name__}")
    for i, entry in enumerate(doc.get("inputs", [])):
        if not (
            isinstance(entry, dict)
            and isinstance(entry.get("path"), str)
            and isinstance(entry.get("sha256"), str)
        ):
            raise ValueError(f"'inputs[{i}]' must be an object with 'path' and 'sha256' strings")
    return doc


def read_manifest(folder: str | Path, *, corrupt: str = "error") -> dict[str, Any] | None:
    """The manifest of ``folder`` (checked by :func:`check_manifest`), or None when it has none.

    A manifest that is not UTF-8 JSON of that shape raises :class:`~hsitool.errors.InputError`
    naming it, or, with ``corrupt="none"`` (resume checks: redo the work), gives None.
    """
    from hsitool.errors import InputError

    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        return None
    try:
        return check_manifest(json.loads(path.read_text(encoding="utf-8")))
    except (ValueError, RecursionError) as err:  # JSONDecodeError, UnicodeDecodeError, shape
        if corrupt == "none":
            log.warning("%s: ignoring a corrupt manifest (%s)", path, err)
            return None
        raise InputError(path, f"corrupt manifest ({err})") from err
