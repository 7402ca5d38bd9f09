"""The one-command pipeline: ingest -> features -> discover -> predict -> viz.

``run_pipeline(src, out_dir, ingest=ThorIngest(...), features=..., discover=..., predict=...,
viz=...)`` (the stages' parameter objects; omitted ones take their defaults; or
``execute(src, out_dir, RunConfig(...))``) writes under OUT_DIR::

    log.mcap        the common-schema log (converted, or a copy of an MCAP input)
    features/       hsitool features output
    graph/          graph.json, graph.png, graph.md, manifest.json
    predict/        metrics.json, metrics.md, traces.parquet, nmae.png, trace_<var>.png
    recording.rrd   the Rerun recording (unless viz=None)
    manifest.json   the run's parameters (a run file: ``--config OUT_DIR/manifest.json``)
    report.md       links the graph, the NMAE table and the plots, with the parameters

Each stage writes its folder atomically; report.md is written last. The defaults are the
parameter objects' (the same in every entry point): the paper's method with caps that keep a
run on a laptop in minutes (``rate="auto"``: at most 10 Hz; ``max_samples="auto"``;
``max_train`` 2000).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from hsitool.causal.params import DiscoverParams, PredictParams, WindowParams
from hsitool.cliparams import params_command
from hsitool.features.params import FeatureParams
from hsitool.ingest.params import FORMATS, INGEST_PARAMS, Format, McapIngest
from hsitool.params import OutputOptions
from hsitool.steps import LAYOUT_NAMES, STEPS, RunLayout, RunState, same_file
from hsitool.viz.params import VizParams

if TYPE_CHECKING:
    from hsitool.causal.graph import CausalGraph
    from hsitool.causal.predict import PredictionResult
    from hsitool.runfile import RunConfig

__all__ = [
    "FORMATS",
    "STAGE_NAMES",
    "PipelineResult",
    "cli_config",
    "execute",
    "register",
    "run_pipeline",
]

log = logging.getLogger(__name__)

#: The stages of a run, in order (:data:`hsitool.steps.STEPS`).
STAGE_NAMES: tuple[str, ...] = tuple(STEPS)

#: ``--format``: a choice, so a typo lists the valid formats (the one list: ingest's Format).
FormatName = Format
#: The CLI option groups of a run (ingest: every format's options).
RUN_GROUPS: dict[str, Any] = {
    "ingest": tuple(INGEST_PARAMS.values()),
    "features": FeatureParams,
    "discover": DiscoverParams,
    "window": WindowParams,
    "predict": PredictParams,
    "viz": VizParams,
}


@dataclass
class PipelineResult:
    """Paths and results of one pipeline run."""

    out_dir: Path
    log: Path
    features: Path
    graph_dir: Path
    predict_dir: Path
    report: Path
    graph: CausalGraph
    prediction: PredictionResult
    viz: Path | None = None
    seconds: dict[str, float] = field(default_factory=dict)


def run_pipeline(
    src: str | Path,
    out_dir: str | Path,
    *,
    ingest: McapIngest | None = None,
    features: FeatureParams | None = None,
    discover: DiscoverParams | None = None,
    predict: PredictParams | None = None,
    viz: VizParams | bool | None = True,
    window: WindowParams | None = None,
    force: bool = False,
) -> PipelineResult:
    """Run every stage on one raw log (or MCAP) and write all artefacts under ``out_dir``.

    ``ingest``'s class names the format (None: ``McapIngest()``, a common-schema log); the
    other stages' objects default to theirs. ``viz`` None or False writes no recording;
    ``window`` (with its ``window`` set) adds the sliding-window graphs. The same as
    :func:`execute` with a :class:`~hsitool.runfile.RunConfig` of these objects.
    """
    from hsitool.runfile import RunConfig

    config = RunConfig(
        ingest=ingest or McapIngest(),
        features=features or FeatureParams(),
        discover=discover or DiscoverParams(),
        predict=predict or PredictParams(),
        viz=VizParams() if viz is True else viz or None,
        window=window or WindowParams(),
    )
    return execute(src, out_dir, config, force=force)


def execute(
    src: str | Path, out_dir: str | Path, config: RunConfig, *, force: bool = False
) -> PipelineResult:
    """Run the stages of ``config`` on ``src``; see :func:`run_pipeline`.

    Every output is checked before any work (:func:`_guard`): none may be or hold an input, and
    existing ones must be hsitool's own of the same kind unless ``force``. An MCAP input is read
    in place (errors name it) and linked, never modified, as ``OUT_DIR/log.mcap``. The run is
    built in a temporary folder beside OUT_DIR and replaces it whole at the end
    (:func:`hsitool.staging.staged_output`): killed at any point, OUT_DIR holds the old run or
    the new one, never a mix; what else OUT_DIR held is kept. The stages are
    :data:`hsitool.steps.STEPS`, the code path batch runs per log.
    """
    from hsitool.staging import staged_output
    from hsitool.steps import final_names_in_logs, finish, run_steps

    src, final = Path(src), Path(out_dir)
    goals = getattr(config.ingest, "goals", None) or config.features.goal_source
    _guard(src, final, config.format, goals, config.viz is not None, force)
    # the old run or the new one, whole; log lines name OUT_DIR, not the staging folder
    with staged_output(final, _owned(config)) as out, final_names_in_logs(out, final):
        state = RunState(RunLayout(src, config.format, out), config, force)
        run_steps(state, [s for s in STAGE_NAMES if s != "viz" or config.viz is not None])
        state.seconds.setdefault("viz", 0.0)
        _write_manifest(state)
        finish(state)  # log.mcap of an MCAP input, report.md
    lay = RunLayout(src, config.format, final)
    assert state.graph is not None and state.prediction is not None
    return PipelineResult(
        final,
        lay.log,
        lay.features,
        lay.graph,
        lay.predict,
        lay.report,
        state.graph,
        state.prediction,
        lay.recording if state.recording is not None else None,
        state.seconds,
    )


def _owned(config: RunConfig) -> tuple[str, ...]:
    """The entries of OUT_DIR a run writes (others in an old OUT_DIR are kept)."""
    if config.viz is not None:
        return LAYOUT_NAMES
    return tuple(n for n in LAYOUT_NAMES if n != "recording.rrd")


def _write_manifest(state: RunState) -> None:
    from hsitool.manifest import write_manifest

    run = state.config.to_plain()
    rate = state.features.rate_hz if state.features else None
    write_manifest(
        state.layout.out,
        stage="pipeline",
        params=run,
        inputs=[state.layout.src],
        extra={"run": run, "resolved_rate_hz": rate},
    )


def _guard(
    src: Path, out: Path, fmt: str, goals: str | Path | None, viz: bool, force: bool
) -> None:
    """Check every output of the run before any work (:func:`hsitool.outputs.guard`)."""
    from hsitool.errors import OutputError
    from hsitool.outputs import file_output, folder_output, guard

    if os.path.lexists(out) and not out.is_dir():
        raise OutputError(out, "exists and is not a folder; give an output folder")
    goal_file = goals if goals is not None and Path(str(goals)).exists() else None
    outputs = [
        folder_output(out / "features", "features"),
        folder_output(out / "graph", "discover"),
        folder_output(out / "predict", "predict"),
        file_output(out / "report.md", "report"),
    ]
    if viz:
        outputs.append(file_output(out / "recording.rrd", "rrd"))
    log_path = out / "log.mcap"
    if fmt != "mcap":
        outputs.append(file_output(log_path, "mcap"))
    elif not same_file(src, log_path):  # the link to the input is replaced, not the input
        guard([file_output(log_path, "mcap")], [goal_file], force=force)
    guard(outputs, [src, goal_file], force=force)


@params_command(output=OutputOptions, **RUN_GROUPS)
def pipeline_cmd(
    src: Annotated[
        Path, typer.Argument(help="Raw log (THÖR, THÖR-MAGNI, ATC, CSV), ROS bag or MCAP.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder OUT_DIR.")],
    given: dict[str, dict[str, Any]],
    fmt: Annotated[FormatName | None, typer.Option("--format", "-f", help="Input format.")] = None,
    config: Annotated[
        Path | None,
        typer.Option(
            "--config",
            help="Run file (TOML from --print-config, or a pipeline's manifest.json); flags "
            "given besides override its values.",
        ),
    ] = None,
    print_config: Annotated[
        bool,
        typer.Option("--print-config", help="Print the run file of these options and stop."),
    ] = False,
    with_viz: Annotated[
        bool | None, typer.Option("--viz/--no-viz", help="Write recording.rrd (Rerun).")
    ] = None,
) -> None:
    """Run ingest -> features -> discover -> predict -> viz on one log and write report.md.

    Takes every option of the stage commands (and of the format's converter) under the same
    names and defaults. OUT_DIR/manifest.json is a run file of the parameters used.

    Example: hsitool pipeline sample_logs/human_goal_thor.tsv --format thor -o out/
    """
    force = bool(given.pop("output").get("force"))
    run = cli_config(None if fmt is None else fmt.value, config, given, with_viz)
    if print_config:
        typer.echo(run.to_toml(), nl=False)
        return
    result = execute(src, out, run, force=force)
    m = result.prediction.mean
    typer.echo(
        f"{result.report}: {len(result.graph.links)} links; mean NMAE causal "
        f"{m['causal']:.4f}, non-causal {m['non_causal']:.4f}"
    )


def cli_config(
    fmt: str | None,
    config: Path | None,
    values: Mapping[str, Mapping[str, Any]],
    with_viz: bool | None,
) -> RunConfig:
    """The run of a ``pipeline`` / ``batch`` command line: the run file's (or the defaults),
    then the flags given."""
    from hsitool.errors import OptionError
    from hsitool.ingest.params import ingest_params
    from hsitool.runfile import RunConfig, read_run_file

    if config is not None:
        run = read_run_file(config).updated(values, fmt=fmt)
    elif fmt is None:
        raise OptionError("format", "is required (or a run file: --config RUN_FILE)")
    else:
        run = RunConfig(ingest=ingest_params(fmt, values.get("ingest", {}))).updated(
            {k: v for k, v in values.items() if k != "ingest"}
        )
    if with_viz is False:
        run = dataclasses.replace(run, viz=None)
    elif with_viz and run.viz is None:
        run = dataclasses.replace(run, viz=VizParams())
    return run


def register(app: typer.Typer) -> None:
    """Add the ``pipeline`` command."""
    app.command("pipeline")(pipeline_cmd)
