"""``compute_features``: stream a common-schema MCAP log into a features folder.

Set-up here (parameters, rate, gap bound, goals), then :class:`FeatureStream` does the work: raw
states -> :class:`Resampler` (regular grid, segments) -> a small pool of samples whose time step
may still gain agents -> once a step is final the cross-agent step (closest obstacle, VO) runs on
all final samples at once -> samples wait per agent until their segment closes -> closed segments
are finished together (goals, theta_g, d_g, v, risk, subsampling) and written as Parquet parts.
Memory holds the open segments (at most ``max_segment`` samples each), one time block and the
pool; see docs/features.md.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

from hsitool.atomic import atomic_dir
from hsitool.errors import FeaturesError, not_a_file
from hsitool.features.goals import GoalSet, read_goal_csv
from hsitool.features.mining import GoalMiner
from hsitool.features.obstacles import annotate_obstacles
from hsitool.features.params import FeatureParams, rate_from_step
from hsitool.features.resample import Resampler
from hsitool.features.samples import Samples
from hsitool.features.segment import SegmentWriter
from hsitool.features.store import FEATURES_SUBDIR, REPORT_NAME
from hsitool.features.stream import AgentTable, FeatureStream

__all__ = ["FeaturesSummary", "compute_features", "median_step", "obstacle_step"]

log = logging.getLogger(__name__)

#: Below this share of samples with a goal, features warn (theta_g, d_g undefined elsewhere).
LOW_GOAL_COVERAGE = 0.5
GOALS_HINT = "try --goal-source auto (goals mined from where agents dwell and end)"


@dataclass
class FeaturesSummary:
    """What a features run read and wrote."""

    out_dir: str
    scenario: str
    rows_read: int
    samples: int
    kept: int
    agents: int
    segments: int
    rate_hz: float
    max_gap_s: float
    goals: int
    goal_source: str
    isolated_rows: int
    seconds: float
    goal_samples: int = 0
    agents_with_goal: int = 0

    @property
    def goal_coverage(self) -> float:
        """Share of samples with a current goal (0 when there are no samples)."""
        return self.goal_samples / self.samples if self.samples else 0.0

    @property
    def low_goal_coverage(self) -> bool:
        """Fewer than :data:`LOW_GOAL_COVERAGE` of the samples have a goal."""
        return self.samples > 0 and self.goal_coverage < LOW_GOAL_COVERAGE

    def coverage_text(self) -> str:
        """``goal coverage 7.4 % of samples, 65 of 566 agents`` (+ the hint when low)."""
        text = (
            f"goal coverage {100 * self.goal_coverage:.1f} % of samples, "
            f"{self.agents_with_goal} of {self.agents} agents"
        )
        return text + (f" (LOW: {GOALS_HINT})" if self.low_goal_coverage else "")

    def line(self) -> str:
        """One-line human summary."""
        return (
            f"{self.out_dir}: {self.samples} samples ({self.kept} kept) in {self.segments} "
            f"segments of {self.agents} agents at {self.rate_hz:g} Hz from {self.rows_read} "
            f"rows; {self.goals} goals ({self.goal_source}), {self.coverage_text()}; "
            f"scenario {self.scenario}; {self.isolated_rows} isolated rows; {self.seconds:.1f} s"
        )


def median_step(log_path: Path) -> float:
    """Median time between consecutive observations of the same agent in the log's first
    65 536 rows (a fixed amount, so the result does not depend on any chunk size)."""
    from hsitool.ingest import read_tracks

    for batch in read_tracks(log_path, batch_rows=65_536):
        t = batch.column("t").to_numpy()
        ids = pc.dictionary_encode(batch.column("agent_id")).indices.to_numpy()
        order = np.lexsort((t, ids))
        t, ids = t[order], ids[order]
        same = ids[1:] == ids[:-1]
        steps = (t[1:] - t[:-1])[same]
        steps = steps[steps > 0]
        if len(steps):
            return float(np.median(steps))
        break
    raise FeaturesError(f"{log_path}: cannot infer a sampling rate (give --rate)")


def _warn_rate(log_path: Path, rate_hz: float, sample_period: str | None) -> None:
    """One warning when the analysis rate is far above the log's measured sample rate (the
    ``sample_period_s`` the writer measured): most steps would be interpolated, not observed."""
    try:
        period = float(sample_period or "nan")
    except ValueError:
        return
    if period > 0 and rate_hz * period > 2.0:
        log.warning(
            "%s: --rate %g Hz on a log sampled every %.3g s (%.3g Hz): %.0fx more steps than "
            "samples, most interpolated; a rate at or below %.3g Hz keeps to the data",
            log_path.name,
            rate_hz,
            period,
            1.0 / period,
            rate_hz * period,
            1.0 / period,
        )


def _resolve_goals(log_path: Path, p: FeatureParams, max_gap: float) -> tuple[GoalSet, str]:
    from hsitool.ingest import read_goals, read_tracks

    if p.goal_source == "log":
        goals = GoalSet.from_table(read_goals(log_path))
        if not len(goals):
            log.warning(
                "%s: the log stores no goals; goal columns will be empty "
                "(use --goal-source auto or a CSV)",
                log_path,
            )
        return goals, "log"
    if p.goal_source == "auto":
        miner = GoalMiner(max_gap=max(max_gap, 1.0))
        seen = AgentTable(None)
        for batch in read_tracks(log_path, batch_rows=p.chunk_rows):
            miner.push(
                seen.codes(batch),
                batch.column("t").to_numpy(),
                batch.column("x").to_numpy(),
                batch.column("y").to_numpy(),
            )
        goals = miner.goals(max_goals=p.auto_goal_count)
        log.info(
            "mined %d goals: %s",
            len(goals),
            ", ".join(
                f"{i} ({x:.2f}, {y:.2f}) r {r:.2f}"
                for i, x, y, r in zip(goals.ids, goals.x, goals.y, goals.radius, strict=True)
            ),
        )
        return goals, "auto"
    return read_goal_csv(p.goal_source), "csv"


def obstacle_step(p: FeatureParams, dt: float) -> Callable[[Samples, np.ndarray], None] | None:
    """The cross-agent step of :class:`FeatureStream` for ``p`` (closest obstacle and VO of
    final samples; None outside the moving-obstacles scenario)."""
    if p.scenario != "moving-obstacles":
        return None

    def cross(final: Samples, eligible: np.ndarray) -> None:
        annotate_obstacles(
            final,
            eligible,
            variant=p.risk,
            eta0=p.eta0,
            radius=p.safety_radius,
            search_range=p.obstacle_range,
            dt=dt,
        )

    return cross


def compute_features(
    log_path: str | Path,
    out_dir: str | Path,
    params: FeatureParams | None = None,
    *,
    force: bool = False,
) -> FeaturesSummary:
    """Compute the interaction variables of every agent of ``log_path`` into ``out_dir``.

    ``params`` are the :class:`FeatureParams` (None: the defaults).
    See ``docs/features.md`` for the columns and the method. ``out_dir`` is replaced whole; an
    existing folder that is not a features output is refused unless ``force``.
    """
    from hsitool import __version__
    from hsitool.ingest import read_agents, read_metadata
    from hsitool.ingest.reader import read_track_points
    from hsitool.integrity import PARQUET_CHECKSUMS, mcap_fingerprint, new_run_id
    from hsitool.manifest import file_sha256, write_manifest
    from hsitool.outputs import folder_output, guard
    from hsitool.progress import progress
    from hsitool.threads import prefetch

    started = time.perf_counter()
    log_path, out_dir = Path(log_path), Path(out_dir)
    p = params or FeatureParams()
    if not log_path.is_file():
        raise not_a_file(log_path)
    goal_file = None if p.goal_source in ("log", "auto") else p.goal_source
    if goal_file is not None and not Path(goal_file).is_file():
        raise not_a_file(goal_file, "goals file")
    guard([folder_output(out_dir, "features")], [log_path, goal_file], force=force)
    meta = read_metadata(log_path)
    src_rate = float(meta["frame_rate_hz"]) if meta.get("frame_rate_hz") else None
    if isinstance(p.rate, float):  # no pass over the log for its rate
        rate_hz = p.rate
    else:
        rate_hz = p.rate_for(src_rate or rate_from_step(median_step(log_path)))
    _warn_rate(log_path, rate_hz, meta.get("sample_period_s"))
    max_gap = p.max_gap or max(5.0 / rate_hz, 2.0 / src_rate if src_rate else 0.0, 0.5)
    p = p.resolved(rate_hz, max_gap)
    dt = 1.0 / rate_hz
    if p.agents:
        known = {str(a) for a in read_agents(log_path).column("agent_id").to_pylist()}
        absent = sorted(set(p.agents) - known)
        if absent:
            raise FeaturesError(f"{log_path}: no agents {absent} in the log")
    goal_set, goal_source = _resolve_goals(log_path, p, max_gap)

    agents_table = AgentTable(p.agents)
    # samples get the obstacle fields once their time step is final
    resampler = Resampler(dt, max_gap, p.max_segment, mode=p.resample)
    total_rows = int(meta.get("rows_written", "0") or 0)

    # in every part file and the manifest (parts stay with their run); a digest of the log,
    # the parameters and the version, so the same run writes the same bytes
    result_params = {
        k: v for k, v in p.to_json().items() if k not in ("chunk_rows", "block_seconds")
    }
    run_id = new_run_id(mcap_fingerprint(log_path), meta, result_params, __version__)
    # the log's SHA-256 for the manifest, on a thread while the stream runs (hashlib lets go
    # of the GIL)
    hasher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="features-sha256")
    log_hash = hasher.submit(file_sha256, log_path)
    hasher.shutdown(wait=False)
    with atomic_dir(out_dir) as tmp:
        (tmp / FEATURES_SUBDIR).mkdir()
        writer = SegmentWriter(
            tmp,
            dataset=meta.get("dataset") or "unknown",
            params=p,
            goals=goal_set,
            dt=dt,
            agents=agents_table,
            resampler=resampler,
            run_id=run_id,
        )
        stream = FeatureStream(
            agents=agents_table,
            resampler=resampler,
            writer=writer,
            speed_source=p.speed_source,
            block_seconds=p.block_seconds,
            cross=obstacle_step(p, dt),
        )
        try:
            with progress("features", total=total_rows or None) as bar:
                # the log is read and decompressed on a thread of its own, one batch ahead
                points = read_track_points(log_path, batch_rows=p.chunk_rows)
                for batch in prefetch(points, name="features-read"):
                    stream.push_points(batch)
                    bar.advance(batch.num_rows)
                stream.finish()
        except BaseException:
            writer.abort()
            raise
        writer.close()
        rows_read = stream.rows

        report = writer.report_table().sort_by(
            [
                ("agent_id", "ascending"),
                ("segment", "ascending"),
                ("step", "ascending"),
                ("window_start", "ascending"),
            ]
        )
        import pyarrow.parquet as pq

        pq.write_table(report, tmp / REPORT_NAME, compression="zstd", **PARQUET_CHECKSUMS)
        summary = FeaturesSummary(
            out_dir=str(out_dir),
            scenario=p.scenario,
            rows_read=rows_read,
            samples=writer.rows,
            kept=writer.kept,
            agents=len(writer.agents_written),
            segments=writer.segments,
            rate_hz=rate_hz,
            max_gap_s=max_gap,
            goals=len(goal_set),
            goal_source=goal_source,
            isolated_rows=resampler.isolated,
            seconds=0.0,
            goal_samples=writer.goal_samples,
            agents_with_goal=len(writer.agents_with_goal),
        )
        summary.seconds = time.perf_counter() - started
        write_manifest(
            tmp,
            stage="features",
            params=p.to_json(),
            inputs=[log_path],
            hashes={str(log_path): log_hash.result()},
            extra={
                "run_id": run_id,
                "dataset": meta.get("dataset", ""),
                "variables": list(p.variables),
                "columns": [f.name for f in writer.schema],
                "goals": goal_set.to_table().to_pylist(),
                "goal_source": goal_source,
                "summary": {k: v for k, v in asdict(summary).items() if k != "seconds"},
                "goal_coverage": {
                    "samples_with_goal": summary.goal_samples,
                    "samples": summary.samples,
                    "share_of_samples": round(summary.goal_coverage, 6),
                    "agents_with_goal": summary.agents_with_goal,
                    "agents": summary.agents,
                    "low": summary.low_goal_coverage,
                },
            },
        )
    log.debug("%s", summary.line())
    if summary.low_goal_coverage and len(goal_set):
        log.warning(
            "%s: low goal coverage: %.1f %% of samples and %d of %d agents have a goal among the "
            "%d goals (%s); theta_g and d_g are undefined elsewhere and agents without a goal "
            "are left out of discovery: %s",
            log_path,
            100 * summary.goal_coverage,
            summary.agents_with_goal,
            summary.agents,
            len(goal_set),
            goal_source,
            GOALS_HINT,
        )
    return summary
