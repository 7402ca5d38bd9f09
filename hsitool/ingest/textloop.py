"""One block loop over the text formats: THÖR TSV, THÖR-MAGNI CSV, ATC CSV, generic CSV.

A text format is a :class:`TextAdapter`: its :class:`Layout` (where the data lines start, their
columns and Arrow types), its :class:`RowPolicy` (which columns must be present, which are
checked as values, how time order is kept), the row times, an optional refinement (THÖR-MAGNI's
repeated frames) and the rows as track states. :func:`convert_text` drives every adapter through
the same loop, so every format applies one row policy in one order, each row counted once:

1. lines the block reader cannot parse (``non_numeric``, ``truncated_line``, ...);
2. rows with a null in a required column (``missing_value``);
3. bad times and coordinates (:func:`~hsitool.ingest.common.check_values`: ``bad_time``,
   ``bad_value``);
4. the adapter's refinement (its own reasons);
5. time order (``check``: rows going back are dropped as ``time_goes_back``; ``detect``: the
   first one raises :class:`NotInTimeOrder`, the CSV's first pass; ``sort``: rows go through a
   bounded-memory external sort);
6. each block's lines counted as read, ``per_line`` candidate states each (the bodies of a
   frame), with their drops by reason; states an adapter cannot place (a body without a marker
   at a frame, :class:`BodyFrames`) are counted by the adapter's reason.

With ``on_bad="error"`` the first bad row of steps 1-3 and 5 raises an
:class:`~hsitool.errors.InputError` naming file, line and field instead.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError
from hsitool.ingest.common import (
    ConvertContext,
    check_values,
    drop_null_rows,
    pad_trailing_columns,
    require_rows,
)
from hsitool.ingest.params import IngestParams
from hsitool.ingest.textio import Block, iter_blocks, time_order_mask
from hsitool.ingest.writer import SourceInfo, TrackWriter, WriteSummary

__all__ = [
    "BodyFrames",
    "Layout",
    "NotInTimeOrder",
    "Order",
    "RowPolicy",
    "TextAdapter",
    "convert_text",
    "frame_rows",
]

#: How time order is kept: dropped / refused (``check``), the first row going back raises
#: :class:`NotInTimeOrder` (``detect``), or every row sorted (``sort``).
Order = Literal["check", "detect", "sort"]


class NotInTimeOrder(Exception):
    """``order="detect"`` met a row going back in time (message: where)."""


@dataclass(frozen=True)
class Layout:
    """Where a file's data lines are and how they parse (see :func:`iter_blocks`)."""

    names: tuple[str, ...]
    types: Mapping[str, pa.DataType]
    include: tuple[str, ...]
    delimiter: str
    start_offset: int = 0
    first_line: int = 1
    quoting: bool = False


@dataclass(frozen=True)
class RowPolicy:
    """The checks every row goes through (the module docstring's steps 2, 3 and 5)."""

    required: tuple[str, ...]  # a null here: missing_value
    time: str  # the time field, named in errors
    values: tuple[str, ...]  # numeric columns that must be finite
    nan_ok: tuple[str, ...] = ()  # ... except NaN in these (missing marker, no velocity)
    scale_hint: str = ""  # the option that rescales times, for the error message
    order: Order = "check"
    order_hint: str = ""  # the way out named by a time-order error (default --on-bad skip)
    per_line: int = 1  # candidate states per line (the bodies of a motion-capture frame)
    sort_run_rows: int = 1_000_000  # order="sort": rows per sorted run


@dataclass
class BodyFrames:
    """Frame-major states of motion-capture bodies: ``pos`` (frames, bodies, 3) in metres,
    written where ``valid``; the other (frame, body) states are dropped as ``lost``."""

    t: np.ndarray
    pos: np.ndarray
    valid: np.ndarray
    ids: pa.Array
    kinds: pa.Array
    lost: str

    def batch(self) -> pa.RecordBatch:
        frame_idx, body_idx = np.nonzero(self.valid)
        take = pa.array(body_idx)
        p = self.pos[frame_idx, body_idx]
        return pa.RecordBatch.from_pydict(
            {
                "t": pa.array(self.t[frame_idx]),
                "agent_id": self.ids.take(take),
                "kind": self.kinds.take(take),
                "x": pa.array(p[:, 0]),
                "y": pa.array(p[:, 1]),
                "z": pa.array(p[:, 2]),
            }
        )


class TextAdapter:
    """A text format: set ``source``, ``layout``, ``policy`` and ``empty`` (the error of a file
    without data rows), define :meth:`times` and :meth:`to_tracks`; :meth:`refine` and
    :meth:`finish` are optional."""

    source: SourceInfo
    layout: Layout
    policy: RowPolicy
    empty: str = "no data rows"

    def times(self, table: pa.Table) -> np.ndarray:
        """The rows' times in seconds."""
        raise NotImplementedError

    def refine(
        self, table: pa.Table, t: np.ndarray, bad: Counter[str]
    ) -> tuple[pa.Table, np.ndarray]:
        """Rows this format drops after the value checks (counted in ``bad`` by reason)."""
        return table, t

    def to_tracks(
        self, block: Block, table: pa.Table, t: np.ndarray
    ) -> pa.RecordBatch | BodyFrames:
        """The kept rows as track states."""
        raise NotImplementedError

    def finish(self, writer: TrackWriter) -> None:
        """Checks once every line is read (THÖR: the header's frame count, the rate)."""


def frame_rows(
    src: Path,
    names: list[str],
    coords: list[str],
    *,
    delimiter: str,
    offset: int,
    first_line: int,
    bodies: int,
) -> tuple[Layout, RowPolicy]:
    """Layout and policy of a motion-capture export (THÖR TSV, THÖR-MAGNI CSV): one line per
    frame, ``Frame``, ``Time`` and the ``coords`` columns read as floats (NaN in a coordinate:
    a missing marker), ``bodies`` candidate states a line; empty trailing fields (exports that
    end each line with a delimiter) padded with names."""
    named = [n if n else f"_empty_{i}" for i, n in enumerate(names)]
    include = ("Frame", "Time", *coords)
    layout = Layout(
        names=tuple(pad_trailing_columns(src, offset, named, delimiter)),
        types=dict.fromkeys(include, pa.float64()),
        include=include,
        delimiter=delimiter,
        start_offset=offset,
        first_line=first_line,
    )
    policy = RowPolicy(
        required=("Frame", "Time"),
        time="Time",
        values=tuple(coords),
        nan_ok=tuple(coords),
        per_line=bodies,
    )
    return layout, policy


def convert_text(
    src: Path, out: Path, ctx: ConvertContext, params: IngestParams, adapter: TextAdapter
) -> WriteSummary:
    """Stream the text file ``src`` through ``adapter`` into the MCAP log ``out``."""
    with TrackWriter(out, adapter.source, goals=ctx.goals, on_bad=params.on_bad) as writer:
        _Loop(writer, ctx, params, adapter).run(src, out.parent)
        adapter.finish(writer)
        require_rows(writer, src, adapter.layout.first_line, adapter.empty)
    return writer.summary


@dataclass
class _Loop:
    """The block loop of :func:`convert_text` and its row accounting."""

    writer: TrackWriter
    ctx: ConvertContext
    params: IngestParams
    adapter: TextAdapter
    last_t: float | None = None
    bad: Counter[str] = field(default_factory=Counter)

    def run(self, src: Path, spill: Path) -> None:
        from hsitool.ingest.sortspill import ExternalSorter

        policy = self.adapter.policy
        sorter = ExternalSorter(spill, policy.sort_run_rows) if policy.order == "sort" else None
        try:
            for block in self._blocks(src):
                table, t = self._rows(block)
                self._flush(block)
                batch = self._batch(self.adapter.to_tracks(block, table, t))
                if sorter is None:
                    self.writer.write_batch(batch)
                else:
                    sorter.add(batch)
            if sorter is not None:
                for batch in sorter.sorted_batches():
                    self.writer.write_batch(batch)
        finally:
            if sorter is not None:
                sorter.close()

    def _blocks(self, src: Path) -> Iterator[Block]:
        """The non-empty blocks of ``src``; the lines the block reader skipped are counted."""
        layout, per_line = self.adapter.layout, self.adapter.policy.per_line
        blocks = iter_blocks(
            src,
            names=layout.names,
            types=dict(layout.types),
            include=layout.include,
            delimiter=layout.delimiter,
            start_offset=layout.start_offset,
            first_line=layout.first_line,
            on_bad=self.params.on_bad,
            block_bytes=self.params.block_bytes,
            advance=self.ctx.advance,
            quoting=layout.quoting,
        )
        for block in blocks:
            for reason, n in block.bad.items():  # read and dropped, ``per_line`` states each
                self.writer.count_read(n * per_line)
                self.writer.count_dropped(reason, n * per_line)
            block.bad.clear()
            if block.table.num_rows:
                yield block

    def _rows(self, block: Block) -> tuple[pa.Table, np.ndarray]:
        """The block's rows (and times) that pass the row policy."""
        policy, on_bad = self.adapter.policy, self.params.on_bad
        table = drop_null_rows(block, block.table, list(policy.required), on_bad, self.bad)
        t = self.adapter.times(table)
        keep = check_values(
            block.path,
            t,
            {c: table.column(c).to_numpy(zero_copy_only=False) for c in policy.values},
            time_field=policy.time,
            on_bad=on_bad,
            bad=self.bad,
            line_of=block.line_of_row,
            nan_ok=policy.nan_ok,
            scale_hint=policy.scale_hint,
        )
        if keep is not None:
            table, t = table.filter(pa.array(keep)), t[keep]
        table, t = self.adapter.refine(table, t, self.bad)
        if policy.order == "detect":
            try:
                time_order_mask(block, t, self.last_t, "error", policy.time)
            except InputError as err:
                raise NotInTimeOrder(f"line {err.line} goes back in time") from None
        if policy.order == "sort":
            return table, t
        hint = {"hint": policy.order_hint} if policy.order_hint else {}
        back, self.last_t = time_order_mask(block, t, self.last_t, on_bad, policy.time, **hint)
        if back is None:
            return table, t
        self.bad["time_goes_back"] += int((~back).sum())
        return table.filter(pa.array(back)), t[back]

    def _flush(self, block: Block) -> None:
        """Count the block's lines as read and the lines dropped from it by reason."""
        per_line = self.adapter.policy.per_line
        self.writer.count_read(block.table.num_rows * per_line)
        for reason, n in self.bad.items():
            self.writer.count_dropped(reason, n * per_line)
        self.bad.clear()

    def _batch(self, tracks: pa.RecordBatch | BodyFrames) -> pa.RecordBatch:
        if isinstance(tracks, pa.RecordBatch):
            return tracks
        self.writer.count_dropped(tracks.lost, int((~tracks.valid).sum()))
        return tracks.batch()
