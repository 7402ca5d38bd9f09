"""Features: per-agent interaction variables, goals, VO risk and subsampling, into Parquet."""

from hsitool.features.compute import FeaturesSummary, compute_features
from hsitool.features.params import SCENARIO_VARIABLES, FeatureParams
from hsitool.features.store import agent_key, iter_segments, load_features

__all__ = [
    "SCENARIO_VARIABLES",
    "FeatureParams",
    "FeaturesSummary",
    "agent_key",
    "compute_features",
    "iter_segments",
    "load_features",
]
