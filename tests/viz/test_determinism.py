"""Two recordings of the same inputs hold the same content, read back with rerun's reader.

Bytes differ by design (rerun's row and chunk ids are time-based TUIDs); everything else must
not: rerun's automatic properties carried the wall-clock start time, which made them differ.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from viz_scene import Bundle

from hsitool.viz import write_recording


def _content(rrd: Path) -> list[tuple[str, bool, str]]:
    """Every chunk as (entity, static, rows without rerun's row ids), in a stable order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    chunks = []
    for chunk in RrdReader(rrd).store().stream():
        batch = chunk.to_record_batch()
        keep = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        rows: list[dict[str, Any]] = pa.table({n: batch.column(n) for n in keep}).to_pylist()
        chunks.append((str(chunk.entity_path), bool(chunk.is_static), repr(rows)))
    return sorted(chunks)


def test_two_runs_give_the_same_recording_content(bundle: Bundle, tmp_path: Path) -> None:
    a, b = (
        write_recording(
            bundle.log,
            tmp_path / name,
            features=bundle.features,
            graph=bundle.graph,
            predictions=bundle.predictions,
        )
        for name in ("a.rrd", "b.rrd")
    )
    first, second = _content(a), _content(b)
    assert len(first) > 10
    assert first == second
    props = [rows for entity, _, rows in first if entity == "/__properties"]
    assert props and all("start_time" not in rows for rows in props)  # not the wall clock
