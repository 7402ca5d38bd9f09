"""Artefacts checked end to end: what hsitool wrote is read back only as it wrote it.

* Parquet files are written with page checksums (CRC-32 of every data page, a field of the
  Parquet format: :data:`PARQUET_CHECKSUMS`) and read with their verification on
  (:func:`read_parquet`, :func:`parquet_format`): a flipped bit in a page is an
  :class:`~hsitool.errors.InputError` naming the file, never different numbers.
* Every part file of a features folder carries the folder's run id in its key-value metadata
  (:data:`RUN_ID_KEY`), the same id as the folder's ``manifest.json`` (``run_id``): a part copied
  from another run, dataset or scenario is refused by name (:mod:`hsitool.features.store`).
* The single-file outputs of a stage folder (graph.json, metrics.json, traces.parquet, ...) have
  their SHA-256 in the folder's manifest (``sha256``: name -> hex digest,
  :func:`output_hashes`); :func:`check_artefact` compares on read. A file without a manifest
  beside it (written by hand) is read as it is.
"""

from __future__ import annotations

import hashlib
import json
import logging
import secrets
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from hsitool.errors import InputError

__all__ = [
    "PARQUET_CHECKSUMS",
    "RUN_ID_KEY",
    "check_artefact",
    "mcap_fingerprint",
    "new_run_id",
    "output_hashes",
    "parquet_format",
    "read_parquet",
    "write_parquet",
]

log = logging.getLogger(__name__)

#: the Parquet key-value metadata entry that ties a part file to its features run
RUN_ID_KEY = b"hsitool.run_id"
#: ``pyarrow.parquet.write_table`` / ``ParquetWriter`` options of every Parquet file written
PARQUET_CHECKSUMS: dict[str, Any] = {"write_page_checksum": True}


def new_run_id(*parts: Any) -> str:
    """A run id (128 bits, hex): a digest of ``parts`` (the input's fingerprint, the
    parameters, the version: the same run gives the same bytes), or random without parts."""
    if not parts:
        return secrets.token_hex(16)
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def mcap_fingerprint(path: str | Path) -> str:
    """What tells one MCAP log's content from another's without reading it all: every chunk's
    offset, time span, size and CRC of its records (from the summary and the chunk headers);
    the whole file's SHA-256 for a log without a chunk index."""
    import struct

    from mcap.reader import make_reader

    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
            if summary is None or not summary.chunk_indexes:
                return _sha256(Path(path))
            for ci in summary.chunk_indexes:
                fh.seek(ci.chunk_start_offset + 1 + 8 + 24)  # opcode, length, times, size
                crc = fh.read(4)
                h.update(
                    struct.pack(
                        "<QQQQQ",
                        ci.chunk_start_offset,
                        ci.message_start_time,
                        ci.message_end_time,
                        ci.uncompressed_size,
                        ci.compressed_size,
                    )
                    + crc
                )
    except Exception:
        return _sha256(Path(path))
    return h.hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def output_hashes(folder: str | Path, names: Iterable[str]) -> dict[str, str]:
    """``{name: sha256}`` of the files ``names`` in ``folder`` that exist (for the manifest's
    ``sha256``)."""
    root = Path(folder)
    return {n: _sha256(root / n) for n in names if (root / n).is_file()}


def check_artefact(path: str | Path) -> None:
    """Refuse ``path`` when the ``manifest.json`` beside it records another SHA-256 for it."""
    p = Path(path)
    manifest = p.parent / "manifest.json"
    if not manifest.is_file():
        return
    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as err:
        raise InputError(manifest, f"corrupt manifest ({err})") from err
    hashes = doc.get("sha256") if isinstance(doc, dict) else None
    if not isinstance(hashes, dict) or p.name not in hashes:
        return
    if _sha256(p) != hashes[p.name]:
        raise InputError(
            p,
            f"does not match its SHA-256 in {manifest.name}: changed since hsitool wrote it "
            "(damaged; to use an edited copy, move it out of the folder)",
        )


def write_parquet(
    table: Any,
    path: str | Path,
    *,
    compression: str = "snappy",
    use_dictionary: bool | Sequence[str] = True,
    write_statistics: bool | Sequence[str] = True,
    row_group_size: int | None = None,
    store_schema: bool = True,
) -> None:
    """``pyarrow.parquet.write_table`` with page checksums that keeps the table's key-value
    metadata (the run id) when ``store_schema=False`` (write_table drops it then); the other
    arguments are pyarrow's (``compression``, ``use_dictionary``, ``write_statistics``,
    ``row_group_size``)."""
    import pyarrow.parquet as pq

    meta = table.schema.metadata
    with pq.ParquetWriter(
        path,
        table.schema,
        compression=compression,
        use_dictionary=use_dictionary,
        write_statistics=write_statistics,
        store_schema=store_schema,
        **PARQUET_CHECKSUMS,
    ) as writer:
        writer.write_table(table, row_group_size=row_group_size)
        if meta:
            writer.add_key_value_metadata({k.decode(): v.decode() for k, v in meta.items()})


def read_parquet(path: str | Path) -> Any:
    """``pyarrow.parquet.read_table`` with page checksums verified (files written without
    them read as before)."""
    import pyarrow.parquet as pq

    return pq.read_table(path, page_checksum_verification=True)


def parquet_format() -> Any:
    """The ``pyarrow.dataset`` Parquet format that verifies page checksums."""
    import pyarrow.dataset as ds

    return ds.ParquetFileFormat(
        default_fragment_scan_options=ds.ParquetFragmentScanOptions(page_checksum_verification=True)
    )
