"""Sliding-window discovery: one PCMCI graph per window of log time, and the graph's drift.

Windows are ``[s, s + window)`` seconds of the features' clock with ``s = base + k * step``,
``base = floor(t_min / step) * step`` (so windows sit on multiples of the step whatever the first
sample), for every ``k`` whose window ends at or before the last sample (plus a tolerance of
1 microsecond). Each window runs :func:`hsitool.causal.discover.discover` on the rows inside it:
every continuous piece of an agent's track present is its own dataset (segments cut only at
``max_segment`` are joined again: :func:`join_segments`), agents unusable within the window
(standing still, too short) are left out, and a window with fewer than ``min_samples`` usable
samples or no usable agent is *skipped* (reported with its reason, never fatal). A variable
that is a monotone function of another over the window (the paper's ``risk = exp(v)`` while
no obstacle is within range) is left out of that window (:func:`degenerate`): its links are
not identifiable there, and the CI tests report spurious ones.

A link (source, target, lag) *appears* in a window when it is significant there and was not in
the previous evaluated window, and *disappears* when it was and is not (skipped windows are
passed over; the first evaluated window has no events). :class:`WindowRunner` holds that state,
so the offline command and ``hsitool watch`` share it: the same rows give the same table.

``graphs.parquet``: one row per significant link per window (auto-links have source == target)
plus one row per disappeared link (strength and p-value NaN, ``event = "disappeared"``);
``windows.parquet``: one row per window (samples, agents, links, status, reason, variables
left out); ``drift.png``:
link strength over time with the events marked.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.causal.checks import DEGENERATE_RHO, degenerate
from hsitool.causal.data import default_variables, load_table, scenario_of
from hsitool.causal.graph import CausalGraph
from hsitool.causal.params import DiscoverParams, WindowParams
from hsitool.causal.window_outputs import (
    GRAPHS_SCHEMA,
    WINDOWS_SCHEMA,
    draw_drift,
    graphs_table,
    summary,
    windows_table,
    write_window_outputs,
)
from hsitool.errors import CausalError, OptionError

if TYPE_CHECKING:
    from hsitool.causal.parallel import MapFn

__all__ = [
    "DEGENERATE_RHO",
    "GRAPHS_SCHEMA",
    "WINDOWS_SCHEMA",
    "WindowResult",
    "WindowRunner",
    "degenerate",
    "discover_windows",
    "draw_drift",
    "graphs_table",
    "run_discover_windows",
    "summary",
    "window_base",
    "window_starts",
    "windows_table",
    "write_window_outputs",
]

log = logging.getLogger(__name__)

#: A window is complete when it ends at most this far [s] after the last sample.
TOLERANCE_S = 1e-6

LinkKey = tuple[str, str, int]


@dataclass
class WindowResult:
    """One window: its span, what went in, the graph (None when skipped) and the events."""

    index: int
    start: float
    end: float
    n_samples: int
    n_agents: int
    graph: CausalGraph | None = None
    reason: str = ""
    appeared: list[LinkKey] = field(default_factory=list)
    disappeared: list[LinkKey] = field(default_factory=list)
    left_out: dict[str, str] = field(default_factory=dict)

    @property
    def skipped(self) -> bool:
        """True when no graph was computed for this window."""
        return self.graph is None

    def links(self) -> dict[LinkKey, tuple[float, float]]:
        """Significant links (auto-links included) -> (strength, p-value)."""
        if self.graph is None:
            return {}
        out = {(k.source, k.target, k.lag): (k.strength, k.p_value) for k in self.graph.links}
        for var, a in self.graph.autodependency.items():
            out[(var, var, a.lag)] = (a.strength, a.p_value)
        return out


def _check(window: float, step: float) -> None:
    if not (window > 0 and math.isfinite(window)):
        raise CausalError(f"--window {window}: must be a positive number of seconds")
    if not (step > 0 and math.isfinite(step)):
        raise CausalError(f"--step {step}: must be a positive number of seconds")


def window_base(t_min: float, step: float) -> float:
    """The first window's start: ``t_min`` rounded down to a multiple of ``step``."""
    return math.floor(t_min / step) * step


def window_starts(t_min: float, t_max: float, window: float, step: float) -> list[float]:
    """Starts of the complete windows over samples spanning ``[t_min, t_max]``."""
    _check(window, step)
    base = window_base(t_min, step)
    n = math.floor((t_max + TOLERANCE_S - window - base) / step) + 1
    return [base + k * step for k in range(max(n, 0))]


@contextmanager
def _quiet_agents() -> Iterator[None]:
    """Per-window "agent left out" warnings and "PCMCI on ..." lines are silenced (the window
    table and summary report what each window used)."""
    loggers = [logging.getLogger(f"hsitool.causal.{m}") for m in ("data", "discover", "checks")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def join_segments(rows: pa.Table) -> pa.Table:
    """``rows`` (sorted by agent, segment, t) with consecutive segments of an agent that
    continue each other on the time grid (a cut at ``max_segment``, not a gap: the next
    segment starts one sample step later) renumbered as one, so no lagged pair is lost at
    cuts and PCMCI gets one dataset per continuous piece (tigramite's cost grows with the
    number of datasets). The sample step is the median step within segments."""
    if rows.num_rows < 2:
        return rows
    t = rows.column("t").to_numpy()
    agent = pc.dictionary_encode(rows.column("agent_id").combine_chunks()).indices.to_numpy()
    seg = rows.column("segment").to_numpy()
    dt = np.diff(t)
    same_agent = agent[1:] == agent[:-1]
    same_seg = same_agent & (seg[1:] == seg[:-1])
    if not same_seg.any():
        return rows
    step = float(np.median(dt[same_seg]))
    joined = same_agent & (dt > 0) & (dt <= 1.5 * step)
    new = np.concatenate([[0], np.cumsum(~joined)]).astype(np.int32)
    return rows.set_column(rows.schema.get_field_index("segment"), "segment", pa.array(new))


class WindowRunner:
    """Discovery on successive windows (in order), with the change events between them.

    ``params`` are the :class:`~hsitool.causal.params.DiscoverParams` of every window (their
    ``variables`` are replaced by the window's usable ones); agents unusable within a window
    are always left out (``strict`` off), and each window is one PCMCI run (``resamples`` and
    ``bootstrap`` 0: the whole-log graph has them), its links significant with
    ``|strength| >= min_strength``.
    """

    def __init__(
        self,
        variables: Sequence[str],
        params: DiscoverParams | None = None,
        *,
        min_samples: int = 100,
        scenario: str | None = None,
    ) -> None:
        self.variables = list(variables)
        self.min_samples = int(min_samples)
        self.scenario = scenario
        self.params = dataclasses.replace(
            params or DiscoverParams(), strict=False, resamples=0, bootstrap=0
        )
        self.previous: dict[LinkKey, tuple[float, float]] | None = None
        self.results: list[WindowResult] = []

    def run(self, table: pa.Table, start: float, end: float) -> WindowResult:
        """Discover the graph of the rows of ``table`` with ``start <= t < end``.

        ``table`` holds at least the rows of the window (more is fine); columns ``t``,
        ``agent_id``, ``segment`` and the variables.
        """
        from hsitool.causal.discover import discover

        t = table.column("t")
        rows = table.filter(pc.and_(pc.greater_equal(t, start), pc.less(t, end)))
        index = len(self.results)
        n_agents = len(pc.unique(rows.column("agent_id"))) if rows.num_rows else 0
        result = WindowResult(index, start, end, rows.num_rows, n_agents)
        if rows.num_rows < self.min_samples:
            result.reason = f"{rows.num_rows} samples (< {self.min_samples})"
        else:
            rows = join_segments(rows)
            result.left_out = degenerate(rows, self.variables)
            names = [v for v in self.variables if v not in result.left_out]
            try:
                with _quiet_agents():
                    params = dataclasses.replace(self.params, variables=tuple(names))
                    graph = discover(rows, params, scenario=self.scenario)
            except CausalError as err:
                result.reason = str(err)
            else:
                used = graph.params.get("data", {})
                result.n_samples = int(used.get("n_samples", rows.num_rows))
                result.n_agents = int(used.get("n_agents", n_agents))
                if result.n_samples < self.min_samples:
                    result.reason = f"{result.n_samples} usable samples (< {self.min_samples})"
                else:
                    result.graph = graph
        if result.graph is not None:
            now = result.links()
            if self.previous is not None:
                result.appeared = sorted(set(now) - set(self.previous))
                result.disappeared = sorted(set(self.previous) - set(now))
            self.previous = now
        else:
            log.info("window %d [%g, %g) skipped: %s", index, start, end, result.reason)
        self.results.append(result)
        return result


def discover_windows(
    data: pa.Table | str | Path,
    windows: WindowParams,
    params: DiscoverParams | None = None,
    *,
    scenario: str | None = None,
) -> list[WindowResult]:
    """Discovery on every complete window of a features table or folder (see the module doc):
    ``windows`` (its ``window`` is required) and the discover ``params`` of every window
    (``variables`` and ``only_kept`` choose the rows, as for the whole-log graph)."""
    from hsitool.progress import progress

    if windows.window is None:
        raise OptionError("window", "is required for sliding-window discovery")
    p = params or DiscoverParams()
    window, step, variables, only_kept = windows.window, windows.step, p.variables, p.only_kept
    _check(window, step)
    if isinstance(data, pa.Table):
        table = data
        if only_kept and "kept" in table.column_names:
            table = table.filter(pc.fill_null(table.column("kept"), False))
        names = list(variables) if variables else default_variables(scenario, table.column_names)
    else:
        scenario = scenario or scenario_of(data)
        names = list(variables) if variables else default_variables(scenario)
        table = load_table(data, names, only_kept=only_kept)
    runner = WindowRunner(names, p, min_samples=windows.min_samples, scenario=scenario)
    if table.num_rows == 0:
        return []
    t_min = float(pc.min(table.column("t")).as_py())
    t_max = float(pc.max(table.column("t")).as_py())
    starts = window_starts(t_min, t_max, window, step)
    if not starts:
        log.warning(
            "features span %.1f s, shorter than one %g s window: no windows", t_max - t_min, window
        )
    # rows in time order, so each window is one contiguous slice
    table = table.sort_by([("t", "ascending"), ("agent_id", "ascending")])
    times = table.column("t").to_numpy()
    with progress(f"windows ({p.test})", total=len(starts)) as bar:
        for s in starts:
            a, b = np.searchsorted(times, [s, s + window], side="left")
            part = table.slice(int(a), int(b - a)).sort_by(
                [("agent_id", "ascending"), ("segment", "ascending"), ("t", "ascending")]
            )
            runner.run(part, s, s + window)
            bar.advance()
    return runner.results


def run_discover_windows(
    features_dir: str | Path,
    out_dir: str | Path,
    params: DiscoverParams | None,
    windows: WindowParams,
    *,
    map_fn: MapFn | None = None,
    force: bool = False,
) -> tuple[CausalGraph, list[WindowResult]]:
    """:func:`hsitool.causal.discover.run_discover` (graph of the whole log) plus the windows:
    graphs.parquet, windows.parquet and drift.png beside graph.json; the manifest records the
    window parameters and the summary. ``params`` / ``windows`` are the
    :class:`~hsitool.causal.params.DiscoverParams` (None: the defaults) and
    :class:`~hsitool.causal.params.WindowParams` (its ``window`` is required)."""
    from hsitool.atomic import atomic_dir
    from hsitool.causal.discover import run_discover
    from hsitool.integrity import output_hashes
    from hsitool.manifest import read_manifest, write_manifest
    from hsitool.outputs import folder_output, guard

    if windows.window is None:
        raise OptionError("window", "is required for sliding-window discovery")
    window, step, min_samples = windows.window, windows.step, windows.min_samples
    _check(window, step)
    p = params or DiscoverParams()
    guard([folder_output(out_dir, "discover")], [features_dir], force=force)
    # the whole-log graph and the windows are built in one temporary folder and replace an
    # old output in one exchange: a run killed at any point leaves the old folder or the new
    with atomic_dir(out_dir) as tmp:
        graph = run_discover(features_dir, tmp, p, map_fn=map_fn, force=True)
        results = discover_windows(features_dir, windows, p)
        outputs = write_window_outputs(results, tmp)
        manifest = read_manifest(tmp) or {}
        info = summary(results)
        recorded = {
            **graph.params,
            "window": window,
            "step": step,
            "window_min_samples": min_samples,
        }
        extra = {
            "outputs": [*manifest.get("outputs", []), *outputs],
            "sha256": {**manifest.get("sha256", {}), **output_hashes(tmp, outputs)},
            "windows": info,
        }
        write_manifest(tmp, stage="discover", params=recorded, inputs=[features_dir], extra=extra)
    log.info(
        "windows: %d (%d skipped), %d events -> %s",
        info["n_windows"],
        info["n_skipped"],
        info["n_events"],
        Path(out_dir) / "graphs.parquet",
    )
    return graph, results
