"""Compute a log's features and analyse them with pandas, polars and DuckDB.

The features folder is Hive-partitioned Parquet (``features/dataset=<d>/part-<n>.parquet``), so
any Parquet reader takes it as it is.

    python examples/features_dataframes.py [OUT_DIR]
"""

from __future__ import annotations

from pathlib import Path

from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams
from hsitool.view.samples import example_args


def main(out_dir: Path, samples: Path) -> None:
    feats = out_dir / "features"
    compute_features(
        samples / "human_goal_thor.mcap", feats, FeatureParams(scenario="human-goal", rate=5.0)
    )

    # pandas, through hsitool's loader (sorted by agent, segment, time)
    df = load_features(feats, columns=["agent_id", "t", "theta_g", "d_g", "v"]).to_pandas()
    per_agent = df.groupby("agent_id")["v"].mean().sort_values()
    slowest, speed = per_agent.index[0], per_agent.iloc[0]
    print(f"pandas: {len(df)} samples, slowest agent {slowest} ({speed:.2f} m/s)")

    # polars, straight from the Parquet files
    import polars as pl

    lazy = pl.scan_parquet(feats / "features" / "**" / "*.parquet", hive_partitioning=True)
    near = lazy.filter(pl.col("d_g") < 1.0).select(pl.len()).collect().item()
    print(f"polars: {near} samples within 1 m of the current goal")

    # DuckDB SQL over the same files
    import duckdb

    pattern = str(feats / "features" / "**" / "*.parquet")
    ((mean_v, n_agents),) = duckdb.sql(
        f"SELECT avg(v), count(DISTINCT agent_id) FROM read_parquet('{pattern}', "
        "hive_partitioning = true) WHERE v IS NOT NULL"
    ).fetchall()
    print(f"duckdb: mean speed {mean_v:.2f} m/s over {n_agents} agents")


if __name__ == "__main__":
    args = example_args(__doc__.splitlines()[0])
    main(args.out_dir, args.samples)
