"""Features: per-agent interaction variables, goals, VO risk and subsampling, into Parquet."""

from hsitool.features.store import agent_key, iter_segments, load_features

__all__ = ["agent_key", "iter_segments", "load_features"]
