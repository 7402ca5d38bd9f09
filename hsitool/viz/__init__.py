"""Viz: Rerun recordings of logs, features, causal graphs and predictions (headless .rrd files)."""

from hsitool.viz.blueprint import Layout, build_blueprint
from hsitool.viz.recording import (
    APPLICATION_ID,
    RecordingInputs,
    RecordingSummary,
    load_inputs,
    record,
    serve_recording,
    write_recording,
)
from hsitool.viz.style import SAMPLE_TIMELINE, TIME_TIMELINE, entity

__all__ = [
    "APPLICATION_ID",
    "SAMPLE_TIMELINE",
    "TIME_TIMELINE",
    "Layout",
    "RecordingInputs",
    "RecordingSummary",
    "build_blueprint",
    "entity",
    "load_inputs",
    "record",
    "serve_recording",
    "write_recording",
]
