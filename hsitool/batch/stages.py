"""The batch stages: the pipeline's steps per log, and stages of your own.

A built-in stage (``ingest``, ``features``, ``discover``, ``predict``, ``viz``) is the
pipeline's step of that name (:data:`hsitool.steps.STEPS`), run with the batch's
:class:`~hsitool.runfile.RunConfig` (:func:`batch_config`: the stage options built into the
stages' parameter objects once, before any work), so a log's folder is what ``hsitool pipeline``
writes for it (one layout, :class:`hsitool.steps.RunLayout`)::

    OUT_DIR/<log>/log.mcap          ingest (a link to the input with --format mcap)
    OUT_DIR/<log>/features/         features (FEATURES_DIR, readable by load_features)
    OUT_DIR/<log>/graph/            discover (graph.json, graph.png, graph.md)
    OUT_DIR/<log>/predict/          predict (metrics.json, traces.parquet, plots)
    OUT_DIR/<log>/recording.rrd     viz
    OUT_DIR/<log>/report.md         when features, discover and predict ran
    OUT_DIR/<log>/manifest.json     the batch manifest (input hash, stages, the run)

A stage of your own is ``Stage(name, func, requires)``: ``func(ctx, options) -> StageOutcome``
runs inside a worker with the log's paths (:class:`StageContext`) and its ``options`` as given
(your function refuses the ones it does not take).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hsitool.errors import BatchError, OptionError
from hsitool.ingest.params import FORMATS  # every format, mcap (the input is the log) too
from hsitool.steps import STEPS, RunLayout

if TYPE_CHECKING:
    from hsitool.runfile import RunConfig
    from hsitool.steps import RunState

__all__ = [
    "FORMATS",
    "STAGES",
    "STAGE_ORDER",
    "Stage",
    "StageContext",
    "StageOutcome",
    "batch_config",
    "normalise_options",
    "resolve_stages",
    "stage_outcome",
]

STAGE_ORDER: tuple[str, ...] = tuple(STEPS)


@dataclass(frozen=True)
class StageContext:
    """Where one log's stages read and write (``work`` is the log's temporary folder)."""

    source: Path
    fmt: str
    work: Path

    @property
    def layout(self) -> RunLayout:
        return RunLayout(self.source, self.fmt, self.work)

    @property
    def log(self) -> Path:
        """The common-schema MCAP log: the input itself with ``--format mcap``."""
        return self.layout.read_log

    @property
    def features_dir(self) -> Path:
        return self.layout.features

    @property
    def graph_dir(self) -> Path:
        return self.layout.graph

    @property
    def predict_dir(self) -> Path:
        return self.layout.predict

    @property
    def recording(self) -> Path:
        return self.layout.recording


@dataclass
class StageOutcome:
    """What a stage produced: artefacts relative to the log folder, the log's track rows, the
    input rows it dropped (bad lines, duplicates...), and small facts for the summary."""

    artefacts: list[str]
    rows: int | None = None
    info: dict[str, Any] = field(default_factory=dict)
    dropped: int = 0


StageFunc = Callable[[StageContext, dict[str, Any]], StageOutcome]


@dataclass(frozen=True)
class Stage:
    """A batch stage; ``func`` None is the built-in step of that name (the pipeline's);
    ``requires`` names stages that must run before it in the same batch (``ingest`` is implied
    with ``--format mcap``)."""

    name: str
    func: StageFunc | None = None
    requires: tuple[str, ...] = ()


STAGES: dict[str, Stage] = {
    "ingest": Stage("ingest"),
    "features": Stage("features", requires=("ingest",)),
    "discover": Stage("discover", requires=("features",)),
    "predict": Stage("predict", requires=("features", "discover")),
    "viz": Stage("viz", requires=("ingest",)),
}


def _small(obj: Any) -> dict[str, Any]:
    """Scalar fields of a stage's summary object (a dataclass), JSON-safe."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, bool | int | float | str) or value is None:
            out[f.name] = value
        elif isinstance(value, Mapping) and all(
            isinstance(v, bool | int | float | str) for v in value.values()
        ):
            out[f.name] = {str(k): v for k, v in value.items()}
    return out


def _listing(ctx: StageContext, path: Path) -> list[str]:
    rel = path.relative_to(ctx.work).as_posix()
    return [rel + "/" if path.is_dir() else rel] if path.exists() else []


def stage_outcome(name: str, state: RunState, ctx: StageContext) -> StageOutcome:
    """The summary facts of the built-in step ``name`` just run on ``state``."""
    lay = state.layout
    if name == "ingest":
        if state.ingest is None:  # an MCAP input: its metadata, checked by the step
            meta = state.metadata
            rows = int(meta["rows_written"]) if meta.get("rows_written", "").isdigit() else None
            return StageOutcome(_listing(ctx, lay.log), rows, {"dataset": meta.get("dataset", "")})
        info = _small(state.ingest)
        info.pop("path", None)
        dropped = sum(int(n) for n in state.ingest.dropped.values())
        return StageOutcome(_listing(ctx, lay.log), int(state.ingest.rows_written), info, dropped)
    if name == "features":
        assert state.features is not None
        info = _small(state.features)
        rows = info.get("rows_read")  # the log's track rows
        return StageOutcome(
            _listing(ctx, lay.features), rows if isinstance(rows, int) else None, info
        )
    if name == "discover":
        assert state.graph is not None
        links = ", ".join(f"{x.source}->{x.target}" for x in state.graph.links)
        return StageOutcome(_listing(ctx, lay.graph), None, {"links": links})
    if name == "predict":
        assert state.prediction is not None
        mean = state.prediction.to_dict()["mean"]  # as in metrics.json: None where not finite
        info = {f"nmae_{k}": v for k, v in mean.items() if isinstance(v, int | float)}
        return StageOutcome(_listing(ctx, lay.predict), None, info)
    return StageOutcome(_listing(ctx, lay.recording))


def batch_config(
    fmt: str, options: Mapping[str, Mapping[str, Any]], stages: Sequence[str]
) -> RunConfig:
    """The run of every log: the built-in stages' options as their parameter objects
    (validated; an unknown name or a bad value is a :class:`BatchError` naming the stage);
    ``viz`` is None unless it is one of ``stages``."""
    from hsitool.ingest.params import McapIngest, ingest_params
    from hsitool.params import from_plain
    from hsitool.runfile import STAGE_PARAMS, RunConfig

    def build(stage: str) -> Any:
        values = options.get(stage, {})
        try:
            if stage == "ingest":
                return ingest_params(fmt, values)
            return from_plain(STAGE_PARAMS[stage], values)
        except OptionError as err:
            raise BatchError(f"stage '{stage}': {err}") from err

    # a raw log's converter options are built when ingest runs (a batch of your own stages
    # on raw files needs none); an MCAP input is the log
    ingest = build("ingest") if fmt != "mcap" and "ingest" in stages else McapIngest()
    objects = {name: build(name) for name in ("features", "discover", "predict", "viz")}
    return RunConfig(
        ingest=ingest,
        features=objects["features"],
        discover=objects["discover"],
        predict=objects["predict"],
        viz=objects["viz"] if "viz" in stages else None,
    )


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and callable(value.item):
        return value.item()
    if isinstance(value, set | frozenset):
        return sorted(value)
    raise TypeError(f"option value {value!r} is not JSON-serialisable")


def normalise_options(options: Mapping[str, Mapping[str, Any]] | None) -> dict[str, Any]:
    """Stage options as plain JSON values (Paths become strings, tuples lists), so that the
    parameters compared on resume are exactly the ones stored in the manifest."""
    try:
        result: dict[str, Any] = json.loads(
            json.dumps(dict(options or {}), default=_json_default, sort_keys=True)
        )
    except TypeError as err:
        raise BatchError(f"stage options: {err}") from err
    return result


def resolve_stages(
    stages: Sequence[str | Stage],
    fmt: str,
    options: Mapping[str, Mapping[str, Any]],
    also: Sequence[str] = (),
) -> tuple[Stage, ...]:
    """Check stage names, order, requirements and options; return the stages to run.

    Built-in stages given by name run in the canonical order ingest -> ... -> viz. ``also``
    names built-in stages whose options are used besides the per-log stages (the pooled
    discovery). The built-in stages' options are checked by building their parameter objects
    (:func:`batch_config`).
    """
    if fmt not in FORMATS:
        raise BatchError(f"unknown format '{fmt}'; choose one of {', '.join(FORMATS)}")
    chosen: list[Stage] = []
    for item in stages:
        if isinstance(item, Stage):
            chosen.append(item)
        elif item in STAGES:
            chosen.append(STAGES[item])
        else:
            raise BatchError(f"unknown stage '{item}'; choose from {', '.join(STAGE_ORDER)}")
    if not chosen:
        raise BatchError("no stages chosen")
    if all(isinstance(item, str) for item in stages):
        chosen.sort(key=lambda s: STAGE_ORDER.index(s.name))
    names = [s.name for s in chosen]
    if len(set(names)) != len(names):
        raise BatchError(f"stage listed twice in {names}")
    unknown = sorted(set(options) - set(names) - set(also))
    if unknown:
        raise BatchError(f"options given for stage(s) {unknown} that are not run")
    if fmt == "mcap" and options.get("ingest"):
        raise BatchError("ingest takes no options with --format mcap (the input is the log)")
    for i, stage in enumerate(chosen):
        for need in stage.requires:
            if need == "ingest" and fmt == "mcap":
                continue
            if need not in names[:i]:
                hint = " (or give MCAP logs with --format mcap)" if need == "ingest" else ""
                raise BatchError(f"stage '{stage.name}' needs '{need}' before it{hint}")
    batch_config(fmt, options, names)
    return tuple(chosen)
