"""``hsitool watch``: follow a (growing) MCAP log, re-discover the causal graph every step.

Per chunk of the log (:mod:`hsitool.ingest.follow`): the tracks go to the Rerun stream (agents
at their positions; the tracks as line strips at the end), and into the incremental features
(:class:`hsitool.online.features.OnlineFeatures`). Whenever the features are settled past the
end of the next window, that window is discovered by the same
:class:`hsitool.causal.window.WindowRunner` as ``hsitool discover --window`` (same windows:
``[base + k step, base + k step + window)``, the same rows, the same events), so a watched log
gives the offline command's per-window graphs. Each window logs, at its end time: the graph
(``causal/graph``: GraphNodes / GraphEdges changing on the timeline), the links table
(``causal/links``), every link's strength (``drift/<source>-><target>``, a scalar series) and its
appear / disappear events (``drift/events``, a TextLog; skipped windows too).

Memory: the features rows of the current window plus those not settled yet.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from hsitool.causal.params import DiscoverParams
from hsitool.causal.window import TOLERANCE_S, WindowResult, WindowRunner, window_base
from hsitool.features.params import FeatureParams
from hsitool.params import opt
from hsitool.viz.style import format_time

__all__ = ["WatchParams", "WatchResult", "watch"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WatchParams:
    """Everything ``watch`` needs besides the log and the outputs.

    ``features`` as for ``hsitool features`` (``rate`` / ``max_gap`` None: from the first chunk);
    ``discover``: the :class:`~hsitool.causal.params.DiscoverParams` of every window.
    ``idle_timeout`` None waits for a growing log forever (until its data end or Ctrl-C).
    ``segment_seconds`` None cuts feature segments every ``step`` seconds (``max_segment``; a
    row settles only when its segment closes); the offline features need the same
    ``max_segment`` for the same rows.
    """

    window: float = field(default=90.0, metadata=opt("Window length [s]."))
    step: float = field(default=10.0, metadata=opt("Seconds between window starts [s]."))
    min_samples: int = field(
        default=100,
        metadata=opt(
            "Skip (and report) windows with fewer usable samples.", flag="--window-min-samples"
        ),
    )
    follow: bool = field(
        default=False,
        metadata=opt(
            "Wait for more chunks until the log's data end (or Ctrl-C).",
            flag="--follow/--no-follow",
        ),
    )
    poll_s: float = field(default=0.2, metadata=opt("", cli=False))
    idle_timeout: float | None = field(
        default=None,
        metadata=opt("With --follow: stop when the log has not grown for [s].", flag="--timeout"),
    )
    only_kept: bool = field(default=True, metadata=opt("", cli=False))
    segment_seconds: float | None = field(
        default=None,
        metadata=opt(
            "Cut feature segments every this many seconds [s] (default: the step); rows "
            "settle when their segment closes."
        ),
    )
    features: FeatureParams = field(default_factory=FeatureParams, metadata=opt("", cli=False))
    discover: DiscoverParams = field(default_factory=DiscoverParams, metadata=opt("", cli=False))


@dataclass
class WatchResult:
    """The windows discovered, what was read, and whether the log was complete."""

    windows: list[WindowResult]
    rows: int
    frames: int
    complete: bool
    interrupted: bool
    features: FeatureParams | None


class _Windows:
    """Buffers settled features rows and runs every window that is complete."""

    def __init__(self, p: WatchParams, variables: list[str]) -> None:
        self.p = p
        self.columns = ["t", "agent_id", "segment", *variables]
        self.runner = WindowRunner(variables, p.discover, min_samples=p.min_samples)
        self.parts: list[pa.Table] = []
        self.t_min = math.inf
        self.t_max = -math.inf
        self.base: float | None = None
        self.k = 0

    def add(self, rows: pa.Table | None) -> None:
        if rows is None or rows.num_rows == 0:
            return
        if self.p.only_kept and "kept" in rows.column_names:
            rows = rows.filter(pc.fill_null(rows.column("kept"), False))
        if rows.num_rows == 0:
            return
        rows = rows.select(self.columns)
        self.t_min = min(self.t_min, float(pc.min(rows.column("t")).as_py()))
        self.t_max = max(self.t_max, float(pc.max(rows.column("t")).as_py()))
        self.parts.append(rows)

    def ready(self, settled: float) -> list[WindowResult]:
        """Run every window complete under ``settled`` (inf: the log has ended)."""
        out: list[WindowResult] = []
        if self.base is None:
            if not (self.t_min < settled):  # the first row of all may still come
                return out
            self.base = window_base(self.t_min, self.p.step)
        while True:
            start = self.base + self.k * self.p.step
            end = start + self.p.window
            if settled < end or self.t_max + TOLERANCE_S < end:
                break
            table = pa.concat_tables(self.parts) if len(self.parts) > 1 else self.parts[0]
            t = table.column("t")
            rows = table.filter(pc.and_(pc.greater_equal(t, start), pc.less(t, end)))
            rows = rows.sort_by(
                [("agent_id", "ascending"), ("segment", "ascending"), ("t", "ascending")]
            )
            out.append(self.runner.run(rows, start, end))
            self.k += 1
            keep_from = self.base + self.k * self.p.step
            table = table.filter(pc.greater_equal(table.column("t"), keep_from))
            self.parts = [table]
        return out


def watch(
    log_path: str | Path,
    params: WatchParams,
    *,
    out_rrd: str | Path | None = None,
    connect: str | None = None,
    on_window: Callable[[WindowResult], None] | None = None,
) -> WatchResult:
    """Follow ``log_path`` and discover each window as it completes (see the module doc).

    ``out_rrd`` writes a Rerun recording (renamed into place when complete), ``connect`` streams
    to a viewer at that gRPC URL (``rerun+http://HOST:PORT/proxy``); neither: windows only.
    Ctrl-C stops reading; the windows so far and the recording are kept.
    """
    from hsitool.atomic import atomic_path
    from hsitool.ingest.follow import FollowedLog, McapFollower, follow_tracks
    from hsitool.online.features import OnlineFeatures, resolve_params
    from hsitool.online.rerun import LiveRecording

    path = Path(log_path)
    follower = McapFollower(
        path, follow=params.follow, poll_s=params.poll_s, idle_timeout=params.idle_timeout
    )
    state = FollowedLog()
    variables = list(params.discover.variables or params.features.variables)
    windows = _Windows(params, variables)
    online: OnlineFeatures | None = None
    interrupted = False

    def run(settled: float, live: LiveRecording | None) -> None:
        assert online is not None
        windows.add(online.take())
        for result in windows.ready(settled):
            _report(result)
            if live is not None:
                live.log_window(result)
            if on_window is not None:
                on_window(result)

    def body(live: LiveRecording | None) -> None:
        nonlocal online, interrupted
        try:
            for batch in follow_tracks(follower, state):
                if online is None:
                    online = OnlineFeatures(
                        resolve_params(
                            params.features, batch, params.segment_seconds or params.step
                        ),
                        state.goals(),
                    )
                    if live is not None:
                        live.start(state.goals())
                if live is not None:
                    live.add_tracks(batch, state.registry())
                online.push(batch)
                run(online.settled_until(), live)
        except KeyboardInterrupt:
            interrupted = True
            log.warning("%s: interrupted; finishing the features read so far", path)
        if online is not None:
            online.finish()
            if not interrupted:
                run(math.inf, live)
        if live is not None:
            live.finish()

    if out_rrd is None and connect is None:
        body(None)
    elif out_rrd is None:
        with LiveRecording(path, variables, out=None, connect=connect) as live:
            body(live)
    else:
        with (
            atomic_path(out_rrd, suffix=".rrd") as tmp,
            LiveRecording(path, variables, out=tmp, connect=connect) as live,
        ):
            body(live)
    return WatchResult(
        windows=windows.runner.results,
        rows=state.rows,
        frames=state.frames,
        complete=follower.complete,
        interrupted=interrupted,
        features=online.params if online is not None else None,
    )


def _report(result: WindowResult) -> None:
    span = f"window {result.index} [{format_time(result.start)}, {format_time(result.end)})"
    if result.skipped:
        log.info("%s skipped: %s", span, result.reason)
        return
    changes = [f"+{s}->{t}" for s, t, _ in result.appeared if s != t]
    changes += [f"-{s}->{t}" for s, t, _ in result.disappeared if s != t]
    log.info(
        "%s: %d samples of %d agents, %d links%s",
        span,
        result.n_samples,
        result.n_agents,
        len(result.links()),
        f" ({', '.join(changes)})" if changes else "",
    )
