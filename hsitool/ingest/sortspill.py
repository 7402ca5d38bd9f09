"""Bounded-memory external sort of track batches by (t, agent_id, source order).

For files whose rows are not in time order (e.g. tracklet exports sorted by agent): batches are
collected into runs of at most ``run_rows`` rows, each run sorted and spilled to an Arrow IPC file
in a temporary folder, and the runs merged batch by batch. The order is total (ties broken by
the row's position in the source), so the result does not depend on run or batch sizes.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa

__all__ = ["ExternalSorter"]

_SORT_KEYS = [("t", "ascending"), ("agent_id", "ascending"), ("_seq", "ascending")]
_SPILL_BATCH = 65_536


class ExternalSorter:
    """Collect batches with :meth:`add`, then iterate :meth:`sorted_batches` once."""

    def __init__(self, tmp_parent: Path, run_rows: int = 1_000_000) -> None:
        self._dir = Path(tempfile.mkdtemp(prefix=".hsitool-sort.", dir=tmp_parent))
        self._run_rows = max(int(run_rows), 1)
        self._buf: list[pa.RecordBatch] = []
        self._size = 0
        self._seq = 0
        self._runs: list[Path] = []

    def add(self, batch: pa.RecordBatch) -> None:
        """Add rows (any order); spills a sorted run when ``run_rows`` are buffered."""
        n = batch.num_rows
        if not n:
            return
        col = batch.column("agent_id")
        if pa.types.is_dictionary(col.type):
            batch = batch.set_column(
                batch.schema.get_field_index("agent_id"), "agent_id", col.cast(pa.string())
            )
        seq = pa.array(np.arange(self._seq, self._seq + n, dtype=np.int64))
        self._seq += n
        self._buf.append(batch.append_column("_seq", seq))
        self._size += n
        if self._size >= self._run_rows:
            self._spill()

    def _sorted_buffer(self) -> pa.Table:
        table = pa.Table.from_batches(self._buf).sort_by(_SORT_KEYS)
        self._buf, self._size = [], 0
        return table

    def _spill(self) -> None:
        table = self._sorted_buffer()
        path = self._dir / f"run{len(self._runs):05d}.arrow"
        with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, table.schema) as w:
            for b in table.to_batches(max_chunksize=_SPILL_BATCH):
                w.write_batch(b)
        self._runs.append(path)

    def sorted_batches(self) -> Iterator[pa.RecordBatch]:
        """All rows in (t, agent_id, source order); removes the spill folder at the end."""
        try:
            if not self._runs:
                if self._buf:
                    table = self._sorted_buffer().drop_columns(["_seq"])
                    yield from table.to_batches(max_chunksize=_SPILL_BATCH)
                return
            if self._buf:
                self._spill()
            yield from self._merge()
        finally:
            self.close()

    def _merge(self) -> Iterator[pa.RecordBatch]:
        readers = [pa.ipc.open_file(pa.memory_map(str(p))) for p in self._runs]
        pos = [0] * len(readers)
        cur: list[pa.RecordBatch | None] = []
        for i, r in enumerate(readers):
            cur.append(r.get_batch(0) if r.num_record_batches else None)
            pos[i] = 1
        while True:
            active = [i for i, b in enumerate(cur) if b is not None]
            if not active:
                return
            cutoff = min(float(b.column("t")[-1].as_py()) for b in cur if b is not None)
            taken: list[pa.RecordBatch] = []
            for i in active:
                b = cur[i]
                assert b is not None
                t = b.column("t").to_numpy()
                k = int(np.searchsorted(t, cutoff, side="right"))
                if k:
                    taken.append(b.slice(0, k))
                if k == b.num_rows:
                    r = readers[i]
                    cur[i] = r.get_batch(pos[i]) if pos[i] < r.num_record_batches else None
                    pos[i] += 1
                else:
                    cur[i] = b.slice(k)
            if taken:
                table = pa.Table.from_batches(taken).sort_by(_SORT_KEYS).drop_columns(["_seq"])
                yield from table.combine_chunks().to_batches()

    def close(self) -> None:
        """Remove the spill folder."""
        shutil.rmtree(self._dir, ignore_errors=True)
