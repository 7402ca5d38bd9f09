"""Ingest: raw tracking logs (THÖR, THÖR-MAGNI, ATC, CSV) to common-schema MCAP, and back."""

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
    "GOAL_SCHEMA",
    "SCHEMA_VERSION",
    "TRACK_SCHEMA",
    "Obstacle",
    "SourceInfo",
    "TrackWriter",
    "WriteSummary",
    "iter_frames",
    "read_agents",
    "read_goals",
    "read_metadata",
    "read_obstacles",
    "read_tracks",
]
