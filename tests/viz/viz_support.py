"""Reading .rrd files back with rerun's own reader (rerun.chunk.RrdReader) for the viz tests."""

from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa


@dataclass
class Entity:
    """All chunks of one entity path, split into static and temporal rows."""

    static: list[pa.RecordBatch] = field(default_factory=list)
    temporal: list[pa.RecordBatch] = field(default_factory=list)

    def rows(self) -> int:
        return sum(b.num_rows for b in self.temporal)

    def table(self) -> pa.Table:
        """Temporal rows sorted by the sample index, then time."""
        cols = None
        batches = []
        for b in self.temporal:
            keep = [n for n in b.schema.names if n != "rerun.controls.RowId"]
            batches.append(pa.table({n: b.column(n) for n in keep}))
            cols = keep if cols is None else cols
        t = pa.concat_tables(batches, promote_options="permissive")
        return t.sort_by([("time", "ascending"), ("sample", "ascending")])

    def static_value(self, component: str) -> Any:
        for b in reversed(self.static):
            if component in b.schema.names:
                return b.column(component)[b.num_rows - 1].as_py()
        raise KeyError(component)


def read_rrd(path: Path) -> dict[str, Entity]:
    """Entities of the first recording of an .rrd (needs the footer: LazyStore)."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. "RRD file has no footer" fails the test
        store = RrdReader(path).store()
    out: dict[str, Entity] = defaultdict(Entity)
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        # an empty temporal chunk makes the 0.41 viewer panic (time range MIN..MAX)
        assert chunk.is_static or batch.num_rows > 0, f"empty chunk at {chunk.entity_path}"
        ent = out[chunk.entity_path]
        (ent.static if chunk.is_static else ent.temporal).append(batch)
    return dict(out)


def path(*parts: str) -> str:
    """An entity path as the reader reports it (leading slash, escaped parts)."""
    from hsitool.viz import entity

    return "/" + entity(*parts)


def positions(ent: Entity, component: str = "Points2D:positions") -> list[list[list[float]]]:
    return ent.table().column(component).to_pylist()


def scalars(ent: Entity) -> tuple[np.ndarray, list[list[float]]]:
    """Times [s] and the scalar lists of a series entity."""
    table = ent.table()
    t = table.column("time").cast(pa.int64()).to_numpy() / 1e9
    return t, table.column("Scalars:scalars").to_pylist()


def blueprint_views(path: Path) -> dict[str, tuple[str, str, list[str]]]:
    """Views of the default blueprint stored in an .rrd: name -> (class, origin, contents)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    by_entity: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in reader.store(store=bp).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                by_entity[chunk.entity_path][name] = batch.column(name)[batch.num_rows - 1].as_py()
    views = {}
    for ent, comps in by_entity.items():
        if "ViewBlueprint:class_identifier" in comps:
            query = by_entity.get(ent + "/ViewContents", {}).get("ViewContents:query", [])
            views[comps["ViewBlueprint:display_name"][0]] = (
                comps["ViewBlueprint:class_identifier"][0],
                comps["ViewBlueprint:space_origin"][0],
                query,
            )
    return views
