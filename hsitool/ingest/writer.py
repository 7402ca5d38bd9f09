"""Streaming writer of common-schema MCAP logs.

Converters hand :class:`TrackWriter` Arrow batches of :data:`TRACK_SCHEMA` rows in time order; the
writer groups rows of equal time into one ``/tracks`` message per time step, registers agents as
they first appear, and writes goals, obstacles and a metadata record of row counts. The file is
written under a temporary name and renamed on :meth:`TrackWriter.close`; an error or interruption
leaves nothing at the output path, and temporary files of killed writers of the same output are
removed when the next writer starts (:mod:`hsitool.ingest.tempfiles`). The messages of a time step
(agent registry, canonical order, point cloud bytes) are built by :mod:`hsitool.ingest.trackframes`.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import Counter
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa

from hsitool.errors import IngestError
from hsitool.ingest.batches import (
    Obstacle,
    SourceInfo,
    WriteSummary,
    check_range,
    concat_batches,
    normalise,
)
from hsitool.ingest.plausible import Plausibility
from hsitool.ingest.scene import ViewerChannels, clock_kind, viewer_topics
from hsitool.ingest.schema import (
    AGENTS_TOPIC,
    GOALS_TOPIC,
    METADATA_NAME,
    OBSTACLES_TOPIC,
    SCHEMA_VERSION,
    TRACKS_TOPIC,
    custom_messages,
    file_descriptor_set,
    pointcloud_template,
    seal_metadata,
    seconds_to_ns,
)
from hsitool.ingest.tempfiles import remove_stale_temps, temp_path
from hsitool.ingest.trackframes import (
    AgentRegistry,
    PointCloudFrames,
    conflicting,
    frame_states,
)

__all__ = ["Obstacle", "SourceInfo", "TrackWriter", "WriteSummary"]

log = logging.getLogger(__name__)


class TrackWriter:
    """Write a common-schema MCAP log from time-ordered Arrow batches.

    Use as a context manager; leaving the block normally finishes and renames the file, leaving it
    through an exception removes the temporary file.
    """

    def __init__(
        self,
        path: str | Path,
        source: SourceInfo,
        *,
        goals: pa.Table | None = None,
        obstacles: list[Obstacle] | None = None,
        chunk_size: int = 4 * 1024 * 1024,
        compression: str = "zstd",
        compression_level: int = 3,
        live: bool = False,
        on_bad: str = "skip",
        check_jumps: bool = False,
    ) -> None:
        # zstd 3: on goal-directed ATC tracks 0.54x the CSV's size vs 0.70x at level 1 (levels
        # 5 / 9: 0.51x / 0.50x at 2.5x / 5x level 3's time); chunk size 1-16 MiB changes < 1 %
        # (bench/bench_ingest.py --day --levels). Chunks compress on a background thread.
        from hsitool import __version__
        from hsitool.ingest.mcapfile import Compression, McapChunkWriter

        Compression.of(compression)  # an unknown name: OptionError before any file is opened
        self.path = Path(path)
        self.source = source
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)
        # live: written in place (a recorder's log that readers follow, see flush())
        self._live = live
        # an agent's different states at one time: an error with "error" (see _count_duplicates)
        self._on_bad = on_bad
        self._tmp = self.path if live else temp_path(self.path)
        self._fh = open(self._tmp, "wb")  # noqa: SIM115 - closed in close()/abort()
        try:  # the header, schemas and channels are written here: a failed write (ENOSPC,
            # EFBIG) must not leave the temporary behind (no __exit__ runs for __init__)
            self._w = McapChunkWriter(
                self._fh,
                chunk_size=chunk_size,
                compression=compression,
                level=compression_level,
                profile="",
                library=f"hsitool {__version__}",
            )
            self._ch = self._register_channels()
        except BaseException:
            with contextlib.suppress(OSError):  # closing flushes the buffer: EFBIG again
                self._fh.close()
            if not live:
                self._tmp.unlink(missing_ok=True)
            raise
        ch = self._ch
        self._agents = AgentRegistry()
        self._lo = np.full(2, np.inf)  # extent of the positions (units sanity check)
        self._hi = np.full(2, -np.inf)
        # a live log has no synchronous channels: its steps would lag max_gap behind
        self._view = None if live else ViewerChannels(ch, self._agents.ids, self._agents.kinds)
        self._pending: pa.RecordBatch | None = None
        self._last_t: float | None = None
        self._t_start: float | None = None
        self._rows_read = 0
        self._rows_written = 0
        self._frames = 0
        self._dropped: Counter[str] = Counter()
        self._plausible = Plausibility(source.source_file, on_bad, self._dropped, check_jumps)
        self._closed = False
        self.summary: WriteSummary
        self._goal_rows = 0
        self._static_time = 0
        self._goals = goals
        self._obstacles = obstacles or []

    def _register_channels(self) -> dict[str, int]:
        """Schemas and channels of every topic (the viewer channels unless live)."""
        pc_class, template = pointcloud_template()
        self._clouds = PointCloudFrames(template)
        msgs = custom_messages()
        ch: dict[str, int] = {}
        sids: dict[str, int] = {}
        for topic, cls in (
            (TRACKS_TOPIC, pc_class),
            (AGENTS_TOPIC, msgs["AgentInfo"]),
            (GOALS_TOPIC, msgs["Goal"]),
            (OBSTACLES_TOPIC, msgs["StaticObstacle"]),
            *(() if self._live else viewer_topics()),
        ):
            name = cls.DESCRIPTOR.full_name
            if name not in sids:
                sids[name] = self._w.register_schema(
                    name=name, encoding="protobuf", data=file_descriptor_set(cls)
                )
            ch[topic] = self._w.register_channel(
                topic=topic,
                message_encoding="protobuf",
                schema_id=sids[name],
                metadata={"hsitool_schema_version": SCHEMA_VERSION},
            )
        return ch

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> TrackWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- counting --------------------------------------------------------------------------
    @property
    def rows_read(self) -> int:
        """Source rows counted as read so far."""
        return self._rows_read

    @property
    def rows_kept(self) -> int:
        """States written so far plus those of the held-back last time step (0: none kept)."""
        pending = self._pending.num_rows if self._pending is not None else 0
        return self._rows_written + pending

    @property
    def dropped(self) -> dict[str, int]:
        """Rows dropped so far, by reason."""
        return dict(self._dropped)

    def count_read(self, rows: int) -> None:
        """Count source rows read (for the row accounting in the metadata)."""
        self._rows_read += rows

    def count_dropped(self, reason: str, rows: int) -> None:
        """Count source rows dropped for ``reason`` (reported in metadata and summary)."""
        if rows:
            self._dropped[reason] += int(rows)

    # -- writing ---------------------------------------------------------------------------
    def write_batch(self, batch: pa.RecordBatch | pa.Table) -> None:
        """Append rows (columns t, agent_id, kind, x, y and optionally z, vx, vy, heading).

        ``agent_id`` may be a string or a dictionary-of-strings column (cheaper for converters
        whose ids repeat). Rows must be in non-decreasing ``t``, also across batches.
        """
        if isinstance(batch, pa.Table):
            if not batch.num_rows:
                return
            batch = batch.combine_chunks().to_batches()[0]
        if batch.num_rows == 0:
            return
        batch = normalise(batch)
        t = batch.column("t").to_numpy()
        check_range(self.source.source_file, batch, t)
        plausible = self._plausible.keep(batch, t)  # physical ranges (hsitool.ingest.plausible)
        if plausible is not None:
            batch, t = batch.filter(pa.array(plausible)), t[plausible]
            if not batch.num_rows:
                return
        back = np.diff(t) < 0
        if back.any() or (self._last_t is not None and t[0] < self._last_t):
            bad = int(np.argmax(back)) + 1 if back.any() else 0
            raise IngestError(
                f"{self.source.source_file}: time goes back at t={t[bad]!r} s "
                "(rows must be in time order)"
            )
        if self._pending is not None:
            pending_t = float(self._pending.column("t")[0].as_py())
            if t[0] > pending_t:  # the held-back time step is complete
                self._write_frames(self._pending)
            else:  # the time step continues in this batch: merge its rows (plain string ids)
                m = int(np.searchsorted(t, pending_t, side="right"))
                head = concat_batches([self._pending, batch.slice(0, m)])
                self._pending = None
                if m == batch.num_rows:  # the whole batch is that time step
                    batch, t = head, head.column("t").to_numpy()
                else:  # only the step's rows are copied, not the whole batch
                    self._write_frames(head)
                    batch, t = batch.slice(m), t[m:]
            self._pending = None
        self._last_t = float(t[-1])
        # hold back the last time step: it may continue in the next batch
        last = int(np.searchsorted(t, t[-1], side="left"))
        self._pending = batch.slice(last)
        if last:
            self._write_frames(batch.slice(0, last))

    def flush(self) -> None:
        """Write every complete time step so far as whole chunks and flush the file (the last
        time step is held back until the next one starts). With ``live=True`` a reader
        following the file (``hsitool watch --follow``) then sees them."""
        self._w.flush()

    def _write_frames(self, batch: pa.RecordBatch) -> None:
        t = batch.column("t").to_numpy()
        if t[0] < 0:
            raise IngestError(
                f"{self.source.source_file}: negative time {t[0]!r} s (MCAP log times are "
                "unsigned; shift the clock)"
            )
        if self._t_start is None:
            self._t_start = float(t[0])
            self._write_static(seconds_to_ns(float(t[0])))
        agent, new_agents = self._agents.indices(batch)

        def duplicates(order: np.ndarray, dup: np.ndarray) -> None:
            self._count_duplicates(batch, t, agent, order, dup)

        states = frame_states(batch, t, agent, duplicates)
        view = self._view
        # messages wait in the viewer queue for the synchronous steps
        add = self._w.add_message if view is None else view.queue_message
        chan, agents_chan = self._ch[TRACKS_TOPIC], self._ch[AGENTS_TOPIC]
        next_agent = 0
        for stamp, data in self._clouds.messages(states):
            # register agents just before their first time step: the file stays in time order
            while next_agent < len(new_agents) and new_agents[next_agent][0] <= stamp:
                add(agents_chan, *new_agents[next_agent])
                next_agent += 1
            add(chan, stamp, data)
        pts = states.pts
        self._frames += len(states.starts)
        self._rows_written += len(pts)
        if len(pts):
            self._lo = np.minimum(self._lo, [pts["x"].min(), pts["y"].min()])
            self._hi = np.maximum(self._hi, [pts["x"].max(), pts["y"].max()])
        if view is not None:
            xyz = np.column_stack([pts["x"], pts["y"], pts["z"]])
            view.feed(states.ns[states.frame], pts["agent"], xyz)
            view.drain(self._w.add_message)

    def _count_duplicates(
        self,
        batch: pa.RecordBatch,
        t: np.ndarray,
        agent: np.ndarray,
        order: np.ndarray,
        dup: np.ndarray,
    ) -> None:
        """Count the repeated states of an agent at a time step (``dup``: in ``order``, equal
        to the previous one's key). An identical repeat loses nothing (``repeated_state``); a
        different state of the same id is another agent sharing its id or a conflicting
        sample: an error with ``on_bad="error"``, else counted as ``duplicate_agent_at_time``.
        """
        conflict = conflicting(batch, order, dup)
        if conflict.any() and self._on_bad == "error":
            row = int(order[int(np.argmax(conflict))])
            agent_id = self._agents.ids[int(agent[row])]
            raise IngestError(
                f"{self.source.source_file}: agent {agent_id!r} has two different states at "
                f"t = {float(t[row])!r} s (distinct agents sharing one id, or conflicting "
                "samples: give an id column that tells them apart, or --on-bad skip keeps the "
                "first and counts the rest)"
            )
        self.count_dropped("repeated_state", int((dup & ~conflict).sum()))
        self.count_dropped("duplicate_agent_at_time", int(conflict.sum()))

    def _write_static(self, stamp: int) -> None:
        msgs = custom_messages()
        if self._view is not None:
            goals = [] if self._goals is None else self._goals.to_pylist()
            self._view.write_static(self._w.add_message, stamp, goals)
        if self._goals is not None:
            for row in self._goals.to_pylist():
                m = msgs["Goal"](
                    id=str(row["goal_id"]), x=row["x"], y=row["y"], radius=row["radius"]
                )
                self._w.add_message(self._ch[GOALS_TOPIC], stamp, m.SerializeToString())
                self._goal_rows += 1
        for ob in self._obstacles:
            m = msgs["StaticObstacle"](
                id=ob.obstacle_id, xs=list(ob.xs), ys=list(ob.ys), radius=ob.radius
            )
            self._w.add_message(self._ch[OBSTACLES_TOPIC], stamp, m.SerializeToString())

    # -- finishing -------------------------------------------------------------------------
    def close(self) -> WriteSummary:
        """Flush, write the metadata record and summary, and rename into place."""
        if self._closed:
            return self.summary
        try:
            if self._pending is not None and self._pending.num_rows:
                self._write_frames(self._pending)
            self._pending = None
            if self._t_start is None:
                self._write_static(0)
            view_meta: dict[str, str] = {}
            if self._view is not None:
                view_meta = self._view.finish(self._w.add_message)
                extent = float(np.max(self._hi - self._lo)) if self._rows_written else 0.0
                doubt = self._view.units_warning(self.source.source_file, extent)
                if doubt is not None:
                    log.warning(doubt)
            meta = {
                "schema_version": SCHEMA_VERSION,
                "dataset": self.source.dataset,
                "source_file": self.source.source_file,
                "run": self.source.run,
                "frame_rate_hz": ""
                if self.source.frame_rate_hz is None
                else repr(float(self.source.frame_rate_hz)),
                "units": "m, m/s, rad, s",
                "conversions": self.source.conversions,
                "converter": self.source.converter,
                "rows_read": str(self._rows_read),
                "rows_written": str(self._rows_written),
                "rows_dropped": str(sum(self._dropped.values())),
                "frames": str(self._frames),
                "agents": str(len(self._agents)),
                "goals": str(self._goal_rows),
                "clock": clock_kind(self._t_start),
                **view_meta,
                **{f"dropped.{k}": str(v) for k, v in sorted(self._dropped.items())},
                **{f"extra.{k}": str(v) for k, v in sorted(self.source.extra.items())},
            }
            from hsitool import __version__

            meta["converter_version"] = __version__
            self._w.add_metadata(METADATA_NAME, seal_metadata(meta))
            self._w.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            if not self._live:
                os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self.summary = WriteSummary(
            path=str(self.path),
            rows_read=self._rows_read,
            rows_written=self._rows_written,
            frames=self._frames,
            agents=len(self._agents),
            dropped=dict(self._dropped),
            t_start=self._t_start,
            t_end=self._last_t,
        )
        log.debug(
            "wrote %s: %d states in %d frames, %d agents, %d rows dropped",
            self.path,
            self._rows_written,
            self._frames,
            len(self._agents),
            sum(self._dropped.values()),
        )
        return self.summary

    def abort(self) -> None:
        """Discard the temporary file (a live log keeps what was written, without a footer:
        ``hsitool recover`` territory)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._w.abort()
            self._fh.close()
        finally:
            if not self._live and self._tmp.exists():
                self._tmp.unlink()
