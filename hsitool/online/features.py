"""Features of a growing log, incrementally: the features stage's streaming core, kept in memory.

:class:`OnlineFeatures` drives :class:`hsitool.features.stream.FeatureStream` exactly as
:func:`hsitool.features.compute_features` does (same resampler, cross-agent step, segment
finishing), but the finished rows stay in memory instead of going to Parquet part files, and
:meth:`OnlineFeatures.settled_until` says up to which time they are complete. The same
:class:`FeatureParams` (rate and gap bound resolved) therefore give the same rows as the offline
stage. Rows are final only once their segment closes: ``max_segment`` bounds the wait.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import FeaturesError
from hsitool.features.goals import GoalSet, read_goal_csv
from hsitool.features.params import FeatureParams, rate_from_step
from hsitool.features.resample import Resampler
from hsitool.features.segment import SegmentWriter
from hsitool.features.stream import AgentTable, FeatureStream

__all__ = ["OnlineFeatures", "resolve_params", "sampling_step"]


class _MemoryWriter(SegmentWriter):
    """A :class:`SegmentWriter` whose finished rows are collected in memory (no part files)."""

    def _write(self) -> None:
        self.ready.extend(t.cast(self.schema) for t in self._pending)
        self._pending, self._pending_rows = [], 0

    ready: list[pa.Table]


def sampling_step(batch: pa.RecordBatch) -> float | None:
    """Median time between consecutive observations of one agent in ``batch`` [s]."""
    t = batch.column("t").to_numpy()
    ids = pc.dictionary_encode(batch.column("agent_id")).indices.to_numpy()
    order = np.lexsort((t, ids))
    t, ids = t[order], ids[order]
    steps = (t[1:] - t[:-1])[ids[1:] == ids[:-1]]
    steps = steps[steps > 0]
    return float(np.median(steps)) if len(steps) else None


def resolve_params(
    p: FeatureParams, first: pa.RecordBatch, segment_seconds: float | None = None
) -> FeatureParams:
    """``p`` with the rate (given, else the median sampling step of the first batch) and the gap
    bound (given, else max(5 sample periods, 0.5 s), as the features stage without a source
    frame rate) fixed; ``segment_seconds`` sets ``max_segment`` to that many seconds of samples
    (segments are final only when they close, so this bounds how late rows settle)."""
    import dataclasses

    if isinstance(p.rate, float):
        rate = p.rate
    else:  # "auto" / "log": from the first chunk's sampling step
        step = sampling_step(first)
        if step is None:
            raise FeaturesError("cannot infer a sampling rate from the first chunk (give --rate)")
        rate = p.rate_for(rate_from_step(step))  # as offline: 10 Hz, not 10.000000000000002
    if segment_seconds is not None:
        p = dataclasses.replace(p, max_segment=max(2, round(segment_seconds * rate)))
    return p.resolved(rate, p.max_gap or max(5.0 / rate, 0.5))


class OnlineFeatures:
    """Push track batches in time order; take the finished features rows as they settle."""

    def __init__(self, params: FeatureParams, goals: pa.Table, *, dataset: str = "live") -> None:
        from hsitool.features.compute import obstacle_step

        if not isinstance(params.rate, float) or params.max_gap is None:
            raise FeaturesError("OnlineFeatures needs resolved parameters (resolve_params)")
        if params.goal_source == "auto":
            raise FeaturesError(
                "--goal-source auto mines the whole log: give 'log' or a CSV online"
            )
        p = self.params = params
        goal_set = (
            read_goal_csv(p.goal_source) if p.goal_source != "log" else GoalSet.from_table(goals)
        )
        self.goals = goal_set
        dt = 1.0 / params.rate
        self.agents = AgentTable(p.agents)
        self.resampler = Resampler(dt, params.max_gap, p.max_segment, mode=p.resample)
        self._tmp = tempfile.TemporaryDirectory(prefix="hsitool-online-")
        self.writer = _MemoryWriter(
            Path(self._tmp.name),
            dataset=dataset,
            params=p,
            goals=goal_set,
            dt=dt,
            agents=self.agents,
            resampler=self.resampler,
            file_rows=1,
        )
        self.writer.ready = []

        self.stream = FeatureStream(
            agents=self.agents,
            resampler=self.resampler,
            writer=self.writer,
            speed_source=p.speed_source,
            block_seconds=p.block_seconds,
            cross=obstacle_step(p, dt),
        )

    def push(self, batch: pa.RecordBatch) -> None:
        """Add one time-ordered batch of track rows."""
        self.stream.push(batch)

    def finish(self) -> None:
        """The log has ended: flush every open segment."""
        if not self.stream.finished:
            self.stream.finish()
            self.writer.close()
            self._tmp.cleanup()

    def settled_until(self) -> float:
        """No features row with a smaller ``t`` can still come (see FeatureStream)."""
        return self.stream.settled_until()

    def take(self) -> pa.Table | None:
        """The rows finished since the last call (None when there are none)."""
        ready, self.writer.ready = self.writer.ready, []
        ready = [t for t in ready if t.num_rows]
        return pa.concat_tables(ready) if ready else None
