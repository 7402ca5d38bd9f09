"""One log's stages: the code path shared by ``hsitool pipeline`` and ``hsitool batch``.

A :class:`RunLayout` names every output of one log's run (the one layout of both commands)::

    log.mcap        the common-schema log (converted, or a link to / copy of an MCAP input)
    features/       hsitool features output
    graph/          graph.json, graph.png, graph.md, manifest.json (+ the window files)
    predict/        metrics.json, metrics.md, traces.parquet, nmae.png, trace_<var>.png
    recording.rrd   the Rerun recording
    report.md       links the graph, the NMAE table and the plots, with the parameters
    manifest.json   the run's parameters (``run``: a run file for ``--config``)

:data:`STEPS` maps each stage name to its step: a function of the :class:`RunState` that
calls the stage's library function with the :class:`~hsitool.runfile.RunConfig`'s parameter
object whole and keeps its result in the state. ``pipeline`` runs every step into its staging
folder; each batch task runs the chosen ones into its log's temporary folder.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hsitool.causal.graph import CausalGraph
    from hsitool.causal.params import DiscoverParams
    from hsitool.causal.predict import PredictionResult
    from hsitool.features.compute import FeaturesSummary
    from hsitool.ingest.writer import WriteSummary
    from hsitool.runfile import RunConfig

__all__ = [
    "LAYOUT_NAMES",
    "STEPS",
    "RunLayout",
    "RunState",
    "final_names_in_logs",
    "finish",
    "link_input",
    "on_training_rows",
    "run_steps",
    "write_run_report",
]

log = logging.getLogger(__name__)

#: Every entry a run may write in its output folder (others in an old folder are kept).
LAYOUT_NAMES = (
    "log.mcap",
    "features",
    "graph",
    "predict",
    "recording.rrd",
    "report.md",
    "manifest.json",
)


@dataclass(frozen=True)
class RunLayout:
    """Where one log's run reads and writes: ``out`` is the folder being built (a staging or
    temporary folder), ``src`` the user's input."""

    src: Path
    fmt: str
    out: Path

    @property
    def log(self) -> Path:
        return self.out / "log.mcap"

    @property
    def read_log(self) -> Path:
        """The log the stages read: the input itself for an MCAP input (errors name it)."""
        return self.src if self.fmt == "mcap" else self.log

    @property
    def features(self) -> Path:
        return self.out / "features"

    @property
    def graph(self) -> Path:
        return self.out / "graph"

    @property
    def graph_json(self) -> Path:
        return self.graph / "graph.json"

    @property
    def predict(self) -> Path:
        return self.out / "predict"

    @property
    def recording(self) -> Path:
        return self.out / "recording.rrd"

    @property
    def report(self) -> Path:
        return self.out / "report.md"


@dataclass
class RunState:
    """A run's layout, parameters and what its steps produced so far."""

    layout: RunLayout
    config: RunConfig
    force: bool = False
    ingest_line: str = ""
    ingest: WriteSummary | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    features: FeaturesSummary | None = None
    graph: CausalGraph | None = None
    prediction: PredictionResult | None = None
    recording: Path | None = None
    seconds: dict[str, float] = field(default_factory=dict)


def on_training_rows(config: RunConfig) -> DiscoverParams:
    """Discovery on predict's training rows only (the graph that scores the predictions must
    not have seen the test rows): ``train_fraction`` from predict unless given."""
    if config.discover.train_fraction is not None:
        return config.discover
    return dataclasses.replace(config.discover, train_fraction=config.predict.train_fraction)


def _ingest(state: RunState) -> None:
    """Convert a raw log; an MCAP input is checked, linked as log.mcap and read in place (so
    that errors name the user's file)."""
    from hsitool.ingest import convert, read_metadata

    src, params = state.layout.src, state.config.ingest
    if state.layout.fmt == "mcap":
        state.metadata = read_metadata(src)  # InputError on a corrupt or foreign file
        link_input(src, state.layout.log)
        state.ingest_line = f"{src}: MCAP input, used as is"
        return

    s = convert(src, state.layout.log, params, force=state.force)
    dropped = ", ".join(f"{k} {v}" for k, v in sorted(s.dropped.items())) or "none"
    state.ingest = s
    state.ingest_line = (
        f"{src} ({params.format}): {s.rows_read} rows read, {s.rows_written} written, "
        f"{s.frames} frames, {s.agents} agents; dropped: {dropped}"
    )


def _features(state: RunState) -> None:
    from hsitool.features import compute_features

    lay = state.layout
    state.features = compute_features(
        lay.read_log, lay.features, state.config.features, force=state.force
    )
    log.info("features: %s", state.features.coverage_text())


def _discover(state: RunState) -> None:
    lay, config = state.layout, state.config
    if config.window.window is None:
        from hsitool.causal import run_discover

        state.graph = run_discover(
            lay.features, lay.graph, on_training_rows(config), force=state.force
        )
    else:  # also per sliding window: graph/graphs.parquet, windows.parquet, drift.png
        from hsitool.causal.window import run_discover_windows

        state.graph, _ = run_discover_windows(
            lay.features, lay.graph, on_training_rows(config), config.window, force=state.force
        )


def _predict(state: RunState) -> None:
    from hsitool.causal import run_predict

    lay = state.layout
    state.prediction = run_predict(
        lay.features, lay.graph_json, lay.predict, state.config.predict, force=state.force
    )


def _viz(state: RunState) -> None:
    """The log with whatever of its features, graph and predictions the run has."""
    from hsitool.viz import write_recording
    from hsitool.viz.params import VizParams

    lay = state.layout
    state.recording = write_recording(
        lay.read_log,
        lay.recording,
        state.config.viz or VizParams(),
        features=lay.features if lay.features.is_dir() else None,
        graph=lay.graph_json if lay.graph_json.is_file() else None,
        predictions=lay.predict if lay.predict.is_dir() else None,
        force=state.force,
    )


#: The steps by stage name, in the order they run.
STEPS: dict[str, Callable[[RunState], None]] = {
    "ingest": _ingest,
    "features": _features,
    "discover": _discover,
    "predict": _predict,
    "viz": _viz,
}


def run_steps(state: RunState, names: Sequence[str], *, label: str = "pipeline") -> None:
    """Run the steps ``names`` (in that order) on ``state``, timing each."""
    for name in names:
        clock = time.perf_counter()
        STEPS[name](state)
        state.seconds[name] = round(time.perf_counter() - clock, 2)
        log.info("%s: %s done in %.1f s", label, name, state.seconds[name])


def report_params(state: RunState) -> dict[str, Any]:
    """The parameters report.md lists: the input, the format, the resolved rate and the run."""
    config = state.config
    return {
        "src": str(state.layout.src),
        "format": config.format,
        "scenario": config.features.scenario,
        "resolved_rate_hz": state.features.rate_hz if state.features else None,
        **config.to_plain(),
    }


def write_run_report(state: RunState) -> Path | None:
    """report.md of a run whose features, graph and predictions are done (else None)."""
    from hsitool.report import write_report

    if state.features is None or state.graph is None or state.prediction is None:
        return None
    write_report(
        state.layout.report,
        report_params(state),
        state.ingest_line,
        state.features.line(),
        state.graph,
        state.prediction,
        state.recording,
        state.seconds,
    )
    return state.layout.report


def finish(state: RunState) -> list[str]:
    """After the steps: an MCAP input linked as log.mcap (when no ingest step did), then
    report.md when features, graph and predictions are done; the entries written (relative
    to the run's folder)."""
    lay, written = state.layout, []
    if lay.fmt == "mcap" and not lay.log.exists():
        link_input(lay.src, lay.log)
        written.append(lay.log.name)
    if write_run_report(state) is not None:
        written.append(lay.report.name)
    return written


def link_input(src: Path, log_path: Path) -> None:
    """``log.mcap`` for an MCAP input: a hard link (else a copy); the source keeps its bytes
    and mode."""
    if same_file(src, log_path):
        return
    from hsitool.atomic import atomic_path

    with atomic_path(log_path) as tmp:
        tmp.unlink()
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)


def same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


@contextmanager
def final_names_in_logs(tmp: Path, final: Path) -> Iterator[None]:
    """While a run is built in ``tmp``, log lines name ``final`` instead (what the user will
    find), e.g. ``graph: 3 links -> OUT/graph/graph.json``, not the hidden staging folder."""
    old_text, new_text = str(tmp), str(final)
    factory = logging.getLogRecordFactory()

    def renamed(*args: Any, **kwargs: Any) -> logging.LogRecord:
        record = factory(*args, **kwargs)
        if record.name.startswith("hsitool"):
            if isinstance(record.msg, str) and old_text in record.msg:
                record.msg = record.msg.replace(old_text, new_text)
            if isinstance(record.args, tuple) and record.args:
                record.args = tuple(_renamed(a, old_text, new_text) for a in record.args)
        return record

    logging.setLogRecordFactory(renamed)
    try:
        yield
    finally:
        logging.setLogRecordFactory(factory)


def _renamed(value: Any, old: str, new: str) -> Any:
    if isinstance(value, str | os.PathLike) and old in str(value):
        return str(value).replace(old, new)
    return value
