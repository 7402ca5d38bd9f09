"""Ingest: raw tracking logs (THÖR, THÖR-MAGNI, ATC, CSV) to common-schema MCAP, and back."""

from hsitool.ingest.convert import FORMATS, convert
from hsitool.ingest.goals import BUILTIN_GOALS, load_goals
from hsitool.ingest.reader import (
    iter_frames,
    read_agents,
    read_goals,
    read_metadata,
    read_obstacles,
    read_tracks,
)
from hsitool.ingest.schema import GOAL_SCHEMA, SCHEMA_VERSION, TRACK_SCHEMA
from hsitool.ingest.writer import Obstacle, SourceInfo, TrackWriter, WriteSummary

__all__ = [
    "BUILTIN_GOALS",
    "FORMATS",
    "GOAL_SCHEMA",
    "SCHEMA_VERSION",
    "TRACK_SCHEMA",
    "Obstacle",
    "SourceInfo",
    "TrackWriter",
    "WriteSummary",
    "convert",
    "iter_frames",
    "load_goals",
    "read_agents",
    "read_goals",
    "read_metadata",
    "read_obstacles",
    "read_tracks",
]
