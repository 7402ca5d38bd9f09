"""ROS agent states into the fixed frame, with the row accounting of states that have none.

The message adapter of :mod:`hsitool.ingest.ros`: the agents of a block of messages
(:class:`Seen`) are transformed through the tf buffer (:mod:`hsitool.ingest.ros_tf`, one
vectorised lookup per source frame) into the columns the writer takes; states without a
transform at their stamp are dropped and counted (``no_tf_at_stamp``), and times and values go
through the row policy of every converter (:func:`~hsitool.ingest.common.check_values`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hsitool.errors import InputError
from hsitool.ingest.common import check_values
from hsitool.ingest.ros_tf import (
    TfBuffer,
    TfExtrapolation,
    TfMissing,
    Transform,
    normalised,
    quat_mul,
    quat_rotate,
    yaw_of,
)

if TYPE_CHECKING:
    from hsitool.ingest.ros_people import Observed
    from hsitool.ingest.writer import TrackWriter

__all__ = ["FixedFrame", "Seen"]


@dataclass(frozen=True)
class Seen:
    """One message's agents waiting for their transform: stamp, id prefix, default kind."""

    obs: Observed
    t: float
    prefix: str
    kind: str
    topic: str


@dataclass
class FixedFrame:
    """Transforms into the fixed frame, with the row accounting of states that have none."""

    tf: TfBuffer
    fixed: str | None
    src: Path
    writer: TrackWriter | None = None
    on_bad: str = "error"
    empty_frames: int = 0
    dropped: Counter[str] = field(default_factory=Counter)

    def drop(self, reason: str, n: int) -> None:
        assert self.writer is not None
        self.dropped[reason] += n
        self.writer.count_dropped(reason, n)

    def _frame(self, frame: str) -> str:
        """A message's frame; an empty one (counted) is the fixed frame, and the first frame
        seen becomes the fixed frame when none is chosen."""
        if not frame:
            self.empty_frames += 1
            frame = self.fixed or ""
        if self.fixed is None:
            self.fixed = frame
        return frame

    def lookup(self, frame: str, t: float) -> Transform | None:
        """``fixed <- frame`` at ``t``; None at a stamp outside the tf samples."""
        frame = self._frame(frame)
        try:
            return self.tf.lookup(self.fixed or "", frame, t)
        except TfMissing as err:
            raise InputError(self.src, str(err)) from err
        except TfExtrapolation:
            return None

    def _transforms(self, items: Sequence[Seen]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per item: translation (3), rotation (4) into the fixed frame at its stamp, found."""
        frames = [self._frame(it.obs.frame) for it in items]
        fixed = self.fixed or ""
        t_item = np.array([it.t for it in items])
        trans = np.zeros((len(items), 3))
        rots = np.zeros((len(items), 4))
        found = np.zeros(len(items), dtype=bool)
        names = np.array(frames, dtype=object)
        for frame in dict.fromkeys(frames):
            idx = np.flatnonzero(names == frame)
            try:
                tr, q, ok = self.tf.lookup_many(fixed, frame, t_item[idx])
            except TfMissing as err:
                if not all(items[int(i)].obs.frame_optional for i in idx):
                    raise InputError(self.src, str(err)) from err
                continue  # e.g. a ROS4HRI person without a located frame: no state
            trans[idx], rots[idx], found[idx] = tr, q, ok
        return trans, rots, found

    def states(self, items: Sequence[Seen]) -> dict[str, np.ndarray]:
        """The columns of the agents of ``items`` (message order) in the fixed frame.

        One vectorised tf lookup per source frame. States without a transform at their stamp
        are dropped and counted; times and values are checked as in every converter
        (:func:`check_values`): a bad one raises naming the topic and field, or with
        ``on_bad="skip"`` is dropped and counted.
        """
        assert self.writer is not None
        counts = np.array([len(it.obs) for it in items], dtype=np.int64)
        total = int(counts.sum())
        self.writer.count_read(total)
        if not total:
            return {}
        trans, rots, found = self._transforms(items)
        row_item = np.repeat(np.arange(len(items)), counts)
        q_row = rots[row_item]
        pos = quat_rotate(q_row, np.concatenate([it.obs.pos for it in items])) + trans[row_item]
        vel = quat_rotate(q_row, np.concatenate([it.obs.vel for it in items]))
        quat = np.concatenate([it.obs.quat for it in items])
        heading = yaw_of(quat_mul(q_row, normalised(quat)))
        heading[~np.any(quat != 0, axis=1)] = np.nan
        t_row = np.array([it.t for it in items])[row_item]
        keep = found[row_item]
        if not keep.all():
            self.drop("no_tf_at_stamp", int((~keep).sum()))
        keep &= self._checked(items, row_item, t_row, pos, vel, keep)
        names = [it.prefix + n for it in items for n in it.obs.names]
        kinds = [k for it in items for k in (it.obs.kinds or [it.kind] * len(it.obs))]
        return {
            "t": t_row[keep],
            "name": np.array(names, dtype=object)[keep],
            "kind": np.array(kinds, dtype=object)[keep],
            "x": pos[keep, 0],
            "y": pos[keep, 1],
            "z": pos[keep, 2],
            "vx": vel[keep, 0],
            "vy": vel[keep, 1],
            "heading": heading[keep],
        }

    def _checked(
        self,
        items: Sequence[Seen],
        row_item: np.ndarray,
        t: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        rows: np.ndarray,
    ) -> np.ndarray:
        """The mask of good rows among ``rows`` (check_values); raises for the first bad one."""

        def values(sel: np.ndarray | slice) -> dict[str, np.ndarray]:
            return {
                "x": pos[sel, 0],
                "y": pos[sel, 1],
                "z": pos[sel, 2],
                "vx": vel[sel, 0],
                "vy": vel[sel, 1],
            }

        bad: Counter[str] = Counter()
        opts: dict[str, Any] = {"time_field": "header.stamp", "nan_ok": ("vx", "vy")}
        idx = np.flatnonzero(rows)
        keep = check_values(self.src, t[idx], values(idx), on_bad="skip", bad=bad, **opts)
        good = np.ones(len(t), dtype=bool)
        if keep is None:
            return good
        first = int(idx[np.argmin(keep)])
        if self.on_bad == "error":  # the standard message, naming the topic
            where = f"{self.src}: topic {items[int(row_item[first])].topic}"
            sel = slice(first, first + 1)
            check_values(where, t[sel], values(sel), on_bad="error", bad=bad, **opts)
        for reason, count in bad.items():
            self.drop(reason, count)
        good[idx[~keep]] = False
        return good
