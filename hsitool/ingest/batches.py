"""What converters hand :class:`~hsitool.ingest.writer.TrackWriter` and what it returns: the
source description, static obstacles, the write summary, and the checks and normalisation of
the track batches before they are packed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import IngestError
from hsitool.ingest.schema import MAX_TIME_S

__all__ = [
    "Obstacle",
    "SourceInfo",
    "WriteSummary",
    "check_range",
    "concat_batches",
    "normalise",
    "source_name",
]


@dataclass
class SourceInfo:
    """Where a log came from; stored in the ``hsitool`` metadata record."""

    dataset: str
    source_file: str
    converter: str
    run: str = ""
    frame_rate_hz: float | None = None
    conversions: str = ""
    extra: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: a polygon (xs, ys) or, with one vertex, a disc of ``radius``."""

    obstacle_id: str
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    radius: float = 0.0


@dataclass
class WriteSummary:
    """What a conversion wrote and dropped."""

    path: str
    rows_read: int
    rows_written: int
    frames: int
    agents: int
    dropped: dict[str, int]
    t_start: float | None
    t_end: float | None

    @property
    def rows_dropped(self) -> int:
        return sum(self.dropped.values())


def check_range(source: str, batch: pa.RecordBatch, t: np.ndarray) -> None:
    """Last guard for converters that skipped :func:`hsitool.ingest.common.check_values`:
    times finite in 0 .. MAX_TIME_S, x and y finite, z, velocities and heading finite or NaN."""
    bad_t = ~((t >= 0.0) & (t <= MAX_TIME_S))  # NaN compares False
    if bad_t.any():
        value = float(t[int(np.argmax(bad_t))])
        raise IngestError(
            f"{source}: time {value!r} s is not a log time (finite, 0 .. {MAX_TIME_S:.3g} s)"
        )
    for name in ("x", "y", "z", "vx", "vy", "heading"):
        col = batch.column(name).to_numpy(zero_copy_only=False)
        bad = ~np.isfinite(col) if name in ("x", "y") else np.isinf(col)
        if bad.any():
            row = int(np.argmax(bad))
            raise IngestError(
                f"{source}: {name} = {float(col[row])!r} at t = {float(t[row])!r} s "
                "(positions must be finite numbers)"
            )


def source_name(agent_id: str) -> str:
    return agent_id.rsplit("/", 1)[-1]


def concat_batches(batches: list[pa.RecordBatch]) -> pa.RecordBatch:
    """Concatenate batches, decoding dictionary ids to plain strings first."""
    plain = []
    for b in batches:
        col = b.column("agent_id")
        if pa.types.is_dictionary(col.type):
            b = b.set_column(
                b.schema.get_field_index("agent_id"), "agent_id", col.cast(pa.string())
            )
        plain.append(b)
    return pa.Table.from_batches(plain).combine_chunks().to_batches()[0]


def normalise(batch: pa.RecordBatch) -> pa.RecordBatch:
    """Cast to the track schema (ids may stay dictionary-encoded), fill optional columns."""
    n = batch.num_rows
    cols: dict[str, pa.Array] = {}
    names = set(batch.schema.names)
    for req in ("t", "agent_id", "kind", "x", "y"):
        if req not in names:
            raise IngestError(f"track batch lacks column {req!r}")
    for name in ("t", "x", "y", "z", "vx", "vy", "heading"):
        if name in names:
            col = batch.column(name)
            cols[name] = col if col.type == pa.float64() else pc.cast(col, pa.float64())
        else:
            cols[name] = pa.array(np.zeros(n) if name == "z" else np.full(n, np.nan))
    for name in ("agent_id", "kind"):
        col = batch.column(name)
        if pa.types.is_dictionary(col.type) and pa.types.is_string(col.type.value_type):
            cols[name] = col
        elif col.type != pa.string():
            cols[name] = pc.cast(col, pa.string())
        else:
            cols[name] = col
    order = ("t", "agent_id", "kind", "x", "y", "z", "vx", "vy", "heading")
    return pa.RecordBatch.from_arrays([cols[k] for k in order], names=list(order))
