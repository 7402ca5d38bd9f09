"""Build a Rerun recording from a log and, optionally, its features, graph and predictions.

:func:`write_recording` is the stage entry point: it writes ``out.rrd`` under a temporary name,
finishes the stream (footer written) and renames it. :func:`record` logs everything into any
``rerun.RecordingStream`` (a file, a remote viewer, a hosted gRPC server). An explicit stream
object is used throughout, never rerun's global recording, so this is safe inside libraries and
in parallel workers.
"""

from __future__ import annotations

import hashlib
import logging
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.atomic import atomic_path
from hsitool.errors import InputError, OutputError, VizError
from hsitool.viz.blueprint import Layout, build_blueprint
from hsitool.viz.decimate import (
    Decimation,
    FrameDecimator,
    top_feature_agents,
)
from hsitool.viz.forecast import Forecasts, log_forecasts, read_forecasts
from hsitool.viz.graph import log_graph, read_graph
from hsitool.viz.info import info_markdown, log_info
from hsitool.viz.params import VizParams
from hsitool.viz.prediction import Predictions, log_predictions, read_predictions
from hsitool.viz.series import SERIES_VARIABLES, log_features
from hsitool.viz.style import TimeAxis
from hsitool.viz.whatif import WhatIf, log_whatif, read_whatif
from hsitool.viz.world import WorldLogger, agent_styles, log_goals, log_obstacles

if TYPE_CHECKING:
    import rerun as rr


__all__ = [
    "APPLICATION_ID",
    "RecordingInputs",
    "RecordingSummary",
    "info_markdown",
    "load_inputs",
    "log_info",
    "log_summary",
    "new_stream",
    "record",
    "write_recording",
]

log = logging.getLogger(__name__)
#: the longest wait [s] for rerun's writer to finish a recording (bounded: a full disk can stop it)
FLUSH_TIMEOUT_S = 120.0

APPLICATION_ID = "hsitool"
#: ``hsitool watch``'s application id: a viewer keeps one blueprint per application id, so a
#: live recording opened beside a viz one no longer replaces its layout.
WATCH_APPLICATION_ID = "hsitool-watch"
MAX_SERIES_AGENTS = 4


@dataclass
class RecordingInputs:
    """Everything a recording is built from, checked and loaded (tracks stay on disk)."""

    log: Path
    registry: pa.Table
    goals: pa.Table
    obstacles: list[dict[str, Any]]
    metadata: dict[str, str]
    agents: list[str] | None
    start: float | None
    end: float | None
    features: pa.Table | None = None
    graph: dict[str, Any] | None = None
    predictions: Predictions | None = None
    whatif: WhatIf | None = None
    forecasts: Forecasts | None = None
    focus: str | None = None
    layout: Layout = field(default_factory=Layout)
    sources: list[str] = field(default_factory=list)
    decimation: Decimation = field(default_factory=Decimation)
    #: The features' scenario (from their manifest), whose variables get series views.
    scenario: str | None = None


@dataclass
class RecordingSummary:
    """What a recording holds (row counts per part)."""

    path: str | None
    track_rows: int
    agents: int
    frames: int
    feature_rows: dict[str, int]
    trace_rows: int
    focus: str | None


def _load_features(
    path: Path,
    agents: list[str] | None,
    start: float | None,
    end: float | None,
    known: bool = False,
) -> pa.Table | None:
    """The features of ``agents`` (all when None) in the span; ``known``: the agents are
    known to have features (no check pass over the folder)."""
    from hsitool.features import load_features

    if agents and known:
        table = load_features(path, agents=agents)
    elif agents:
        present = pc.unique(load_features(path, columns=["agent_id"]).column("agent_id"))
        wanted = [a for a in agents if a in set(present.to_pylist())]
        if not wanted:
            log.warning("%s: no features for the selected agents; series skipped", path)
            return None
        table = load_features(path, agents=wanted)
    else:
        table = load_features(path)
    if start is not None:
        table = table.filter(pc.greater_equal(table.column("t"), start))
    if end is not None:
        table = table.filter(pc.less(table.column("t"), end))
    return table


def _rank_agents(table: pa.Table) -> list[str]:
    """Agents by the number of finite series values they hold (most first), ties by id."""
    present = [v for v in SERIES_VARIABLES if v in table.column_names]
    score = np.zeros(table.num_rows)
    for var in present:
        vals = np.asarray(pc.fill_null(table.column(var), np.nan).to_numpy(), dtype=float)
        score += np.isfinite(vals)
    keys = pc.dictionary_encode(table.column("agent_id").combine_chunks())
    codes = keys.indices.to_numpy(zero_copy_only=False)
    totals = np.bincount(codes, weights=score, minlength=len(keys.dictionary))
    names = [str(n) for n in keys.dictionary.to_pylist()]
    return [names[i] for i in sorted(range(len(names)), key=lambda i: (-totals[i], names[i]))]


def check_time(name: str, value: float | None) -> None:
    """An option in seconds of the log's clock: finite, within the MCAP time range."""
    import math

    from hsitool.ingest.schema import MAX_TIME_S

    if value is not None and not (math.isfinite(value) and 0.0 <= value <= MAX_TIME_S):
        raise VizError(f"{name} {value}: a time in seconds of the log's clock, 0 .. 9.2e9")


def check_span(start: float | None, end: float | None) -> None:
    """``--start`` / ``--end``: finite times, the end after the start."""
    check_time("--start", start)
    check_time("--end", end)
    if start is not None and end is not None and end <= start:
        raise VizError(f"--end ({end}) must be after --start ({start})")


def load_inputs(
    log_path: str | Path,
    params: VizParams | None = None,
    *,
    features: str | Path | None = None,
    graph: str | Path | None = None,
    predictions: str | Path | None = None,
    whatif: str | Path | None = None,
    forecasts: str | Path | None = None,
) -> RecordingInputs:
    """Check and load the inputs of a recording; bad input raises ``InputError`` / ``VizError``.

    ``params`` (:class:`~hsitool.viz.params.VizParams`): without ``agents`` and a time span, a
    log of more than ``max_track_rows`` states is recorded at every k-th time step and series
    are logged for at most ``max_series_agents`` agents (see :mod:`hsitool.viz.decimate`; 0: no
    cap).
    """
    from hsitool.ingest import read_agents, read_goals, read_metadata, read_obstacles

    prm = params or VizParams()
    agents, start, end = prm.agents, prm.start, prm.end
    max_track_rows, max_series_agents = prm.max_track_rows or None, prm.max_series_agents or None
    p = Path(log_path)
    check_span(start, end)
    metadata = read_metadata(p)
    registry = read_agents(p)
    wanted = [str(a) for a in agents] if agents else None
    if wanted:
        known = set(registry.column("agent_id").to_pylist())
        unknown = [a for a in wanted if a not in known]
        if unknown:
            raise InputError(p, f"no agents {unknown} in this log", field="agent_id")
    inputs = RecordingInputs(
        p, registry, read_goals(p), read_obstacles(p), metadata, wanted, start, end
    )
    inputs.sources = [str(p) for p in (features, graph, predictions)]
    if whatif is not None:
        inputs.sources.append(str(whatif))
    whole = not wanted and start is None and end is None
    step = FrameDecimator.for_rows(_int(metadata.get("rows_written")), max_track_rows).step
    series_agents, n_feature_agents = None, None
    if features is not None and whole and max_series_agents:
        series_agents, n_feature_agents = top_feature_agents(
            Path(features), SERIES_VARIABLES, max_series_agents
        )
    inputs.decimation = Decimation(
        track_step=step if whole else 1,
        track_rows=_int(metadata.get("rows_written")),
        series_agents=None if series_agents is None else len(series_agents),
        feature_agents=n_feature_agents if series_agents is not None else None,
    )
    for line in inputs.decimation.lines():
        log.info("viz: %s: %s", p.name, line)
    if features is not None:
        inputs.scenario = _scenario(Path(features))
        inputs.features = _load_features(
            Path(features), wanted or series_agents, start, end, known=not wanted
        )
    if graph is not None:
        inputs.graph = read_graph(graph)
    if predictions is not None:
        inputs.predictions = read_predictions(
            predictions, agents=wanted or series_agents, start=start, end=end
        )
    if whatif is not None:
        inputs.whatif = read_whatif(whatif, agents=wanted, start=start, end=end)
    if forecasts is not None:
        inputs.forecasts = read_forecasts(forecasts, agents=wanted)
    _plan(inputs)
    return inputs


def _scenario(features: Path) -> str | None:
    """The scenario in a features folder's manifest (None when it says none)."""
    import json

    try:
        doc = json.loads((features / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    value = doc.get("params", {}).get("scenario") if isinstance(doc, dict) else None
    return str(value) if value else None


def _int(text: str | None) -> int:
    try:
        return int(text or 0)
    except ValueError:
        return 0


def _plan(inputs: RecordingInputs) -> None:
    """Choose the selected agent and the views."""
    lay = Layout()
    kinds = dict(
        zip(
            inputs.registry.column("agent_id").to_pylist(),
            inputs.registry.column("kind").to_pylist(),
            strict=True,
        )
    )
    ranked: list[str] = []
    if inputs.features is not None and inputs.features.num_rows:
        ranked = _rank_agents(inputs.features)
        ranked.sort(key=lambda a: kinds.get(a) != "human")  # stable: humans first
        from hsitool.features import SCENARIO_VARIABLES

        # views for the scenario's variables only (moving-obstacles has no theta_g)
        wanted = SCENARIO_VARIABLES.get(inputs.scenario or "", SERIES_VARIABLES)
        lay.series_vars = [
            v for v in SERIES_VARIABLES if v in inputs.features.column_names and v in wanted
        ]
    if inputs.agents:
        inputs.focus = inputs.agents[0]
        shown = [a for a in inputs.agents if a in ranked] if ranked else []
    else:
        humans = [a for a, k in kinds.items() if k == "human"]
        inputs.focus = ranked[0] if ranked else (humans[0] if humans else None)
        shown = ranked
    lay.series_agents = shown[:MAX_SERIES_AGENTS]
    lay.series_total = inputs.decimation.feature_agents or len(ranked)
    if lay.series_agents and inputs.features is not None:
        # a view per variable that has data for the shown agents
        mine = inputs.features.filter(
            pc.is_in(inputs.features.column("agent_id"), pa.array(lay.series_agents))
        )
        lay.series_vars = [
            v
            for v in lay.series_vars
            if np.isfinite(np.asarray(pc.fill_null(mine.column(v), np.nan), dtype=float)).any()
        ]
    else:
        lay.series_vars = []
    lay.graph = inputs.graph is not None
    pred = inputs.predictions
    if pred is not None:
        lay.nmae = True
        lay.prediction_vars = pred.variables() if pred.traces is not None else []
        pa_agents = pred.agents()
        if pa_agents:
            lay.prediction_agent = inputs.focus if inputs.focus in pa_agents else pa_agents[0]
    lay.whatif = inputs.whatif is not None
    inputs.layout = lay


def _recording_id(inputs: RecordingInputs) -> str:
    """A recording id stable for the same inputs (log name and size, other inputs, selection)."""
    h = hashlib.sha256()
    st = inputs.log.stat()
    h.update(f"{inputs.log.name}|{st.st_size}|{inputs.sources}".encode())
    h.update(f"{inputs.agents}|{inputs.start}|{inputs.end}".encode())
    return str(uuid.UUID(bytes=h.digest()[:16], version=4))


def new_stream(inputs: RecordingInputs) -> rr.RecordingStream:
    """A fresh, explicit recording stream for ``inputs`` (not rerun's global one).

    rerun's automatic properties are off: their start time is the wall clock, the one thing
    that made two recordings of the same inputs differ. :func:`record` sends the name, and the
    start time from the log's own clock when it is an epoch clock.
    """
    import rerun as rr

    return rr.RecordingStream(
        APPLICATION_ID, recording_id=_recording_id(inputs), send_properties=False
    )


def record(
    rec: rr.RecordingStream, inputs: RecordingInputs, *, batch_rows: int = 65_536
) -> RecordingSummary:
    """Log everything of ``inputs`` into the stream ``rec`` (its sinks are set by the caller)."""
    from hsitool.ingest import read_tracks
    from hsitool.progress import progress

    rec.send_recording_name(inputs.log.stem)
    axis = TimeAxis()
    styles = agent_styles(inputs.registry)
    log_goals(rec, inputs.goals)
    log_obstacles(rec, inputs.obstacles)
    world = WorldLogger(rec, axis, styles, agents=inputs.agents)
    try:
        total: float | None = float(inputs.metadata.get("rows_written", ""))
    except ValueError:
        total = None
    decimate = FrameDecimator(inputs.decimation.track_step)
    with progress("viz: tracks", total=total) as bar:
        for batch in read_tracks(
            inputs.log, start=inputs.start, end=inputs.end, batch_rows=batch_rows
        ):
            world.add_batch(decimate(batch))
            bar.advance(batch.num_rows)
    world.finish()
    frames = axis.frame_times()
    if axis.epoch and len(frames):  # the log's start, not the moment the recording was made
        rec.send_recording_start_time_nanos(round(float(frames[0]) * 1e9))
    if world.rows == 0:
        log.warning("%s: no track rows in the selected agents and time span", inputs.log)
    feature_rows: dict[str, int] = {}
    if inputs.features is not None and inputs.features.num_rows:
        if axis.epoch is None:
            axis.decide(float(np.asarray(inputs.features.column("t").to_numpy())[0]))
        colours = {aid: st.colour for aid, st in styles.items()}
        radius = dict(
            zip(
                [str(g) for g in inputs.goals.column("goal_id").to_pylist()],
                [float(v) for v in inputs.goals.column("radius").to_pylist()],
                strict=True,
            )
        )
        feature_rows = log_features(
            rec,
            axis,
            inputs.features,
            colours=colours,
            focus=inputs.focus,
            goal_radius=radius,
            labelled=set(inputs.layout.series_agents),
        )
    if inputs.graph is not None:
        log_graph(rec, inputs.graph)
    trace_rows = 0
    if inputs.predictions is not None:
        trace_rows = log_predictions(rec, axis, inputs.predictions)
    if inputs.whatif is not None:
        log_whatif(rec, axis, inputs.whatif)
    if inputs.forecasts is not None:
        log.info("viz: %d forecasts drawn", log_forecasts(rec, axis, inputs.forecasts))
    summary = RecordingSummary(
        path=None,
        track_rows=world.rows,
        agents=len(world.states),
        frames=axis.n_frames,
        feature_rows=feature_rows,
        trace_rows=trace_rows,
        focus=inputs.focus,
    )
    log_info(rec, inputs, summary)
    return summary


def write_recording(
    log: str | Path,
    out_rrd: str | Path,
    params: VizParams | None = None,
    *,
    features: str | Path | None = None,
    graph: str | Path | None = None,
    predictions: str | Path | None = None,
    whatif: str | Path | None = None,
    forecasts: str | Path | None = None,
    connect: str | None = None,
    force: bool = False,
) -> Path:
    """Write a Rerun recording of ``log`` (and its features, graph, predictions) to ``out_rrd``.

    ``graph`` is a ``graph.json`` (or the folder holding it), ``predictions`` a PRED_DIR.
    ``agents`` limits the agents (the first one is the *selected* agent whose current goal is
    highlighted), ``start``/``end`` the time span in seconds of the log's clock. ``connect``
    (a ``rerun+http://HOST:PORT/proxy`` URL) also streams the recording to a running viewer.
    The file appears at ``out_rrd`` only once complete, footer included. A huge log is
    decimated to stay viewable (``max_track_rows``, ``max_series_agents``: see
    :func:`load_inputs`). ``params`` are the :class:`~hsitool.viz.params.VizParams`
    (None: the defaults). The file appears at ``out_rrd`` only once complete,
    footer included; an existing file that is not an hsitool recording is refused unless
    ``force`` (:mod:`hsitool.outputs`).
    """
    import rerun as rr

    from hsitool.outputs import check_room, file_output, guard

    p = params or VizParams()
    sources = [log, features, graph, predictions, whatif, forecasts]
    guard([file_output(out_rrd, "rrd")], sources, force=force)
    check_room(out_rrd)  # rerun's file sink blocks on a full disk: refuse one first
    inputs = load_inputs(
        log,
        p,
        features=features,
        graph=graph,
        predictions=predictions,
        whatif=whatif,
        forecasts=forecasts,
    )
    out = Path(out_rrd)
    blueprint = build_blueprint(inputs.layout)
    with atomic_path(out, suffix=".rrd") as tmp:
        rec = new_stream(inputs)
        try:
            if connect:
                rec.set_sinks(rr.FileSink(tmp), rr.GrpcSink(connect), default_blueprint=blueprint)
            else:
                rec.save(tmp, default_blueprint=blueprint)
            summary = record(rec, inputs, batch_rows=p.batch_rows)
            try:
                rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except RuntimeError as err:  # rerun's file-writer thread died: the file is incomplete
                raise _write_failure(out, err) from err
        finally:
            rec.disconnect()
    log_summary(summary, out)
    return out


def _write_failure(out: Path, err: RuntimeError) -> OutputError:
    """Why rerun could not write ``out``: a full disk (or file size limit) when so, else why."""
    import os

    try:
        st = os.statvfs(out.parent)
        full = st.f_bavail * st.f_frsize < 1 << 20
    except OSError:
        full = False
    why = "no space left on the device" if full else f"{err} (disk full or file size limit?)"
    return OutputError(out, f"cannot write the recording: {why}")


def log_summary(summary: RecordingSummary, out: Path | None) -> None:
    """One info line about a finished recording."""
    log.info(
        "%s: %d track rows of %d agents over %d frames, %d feature rows, %d trace rows",
        out if out is not None else "recording",
        summary.track_rows,
        summary.agents,
        summary.frames,
        sum(summary.feature_rows.values()),
        summary.trace_rows,
    )
