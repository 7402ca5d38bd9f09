"""The segment writer's part files (features.segment): required numeric columns that keep NaN,
min / max statistics on the columns readers filter on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hsitool.features import FeatureParams, compute_features, load_features
from hsitool.features.store import part_files


def test_part_files_required_numbers_key_statistics(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.arange(0, 20, 0.1)
    agents = {
        "a": {"t": t, "x": t / 10, "y": np.zeros_like(t)},  # walks into goal G
        "b": {"t": t, "x": np.full_like(t, -50.0), "y": t / 10, "kind": "robot"},  # no goal
    }
    log = log_factory(agents, goals=[("G", 1.9, 0.0, 0.3)])
    compute_features(log, tmp_path / "f", FeatureParams(scenario="moving-obstacles"))
    (part,) = part_files(tmp_path / "f")
    meta = pq.read_metadata(part)
    schema = meta.schema.to_arrow_schema()
    for name in ("goal_x", "theta_g", "obstacle_dist", "vo_apex_x", "inside_vo", "kept"):
        assert not schema.field(name).nullable, name  # no definition levels written
    for name in ("goal_id", "obstacle_id", "obstacle_kind"):
        assert schema.field(name).nullable, name  # strings keep their nulls
    group = meta.row_group(0)
    columns = [group.column(i) for i in range(group.num_columns)]
    stats = {c.path_in_schema: c.statistics for c in columns}
    for name in ("t", "agent_id", "segment", "kept"):
        assert stats[name] is not None and stats[name].has_min_max, name
    assert stats["risk"] is None or not stats["risk"].has_min_max
    # missing values read back as before: NaN in the numeric columns, null in the strings
    table = load_features(tmp_path / "f")
    b = table.filter(pc.equal(table.column("agent_id"), "b"))
    assert b.column("goal_id").null_count == b.num_rows
    assert np.isnan(b.column("goal_x").to_numpy()).all()
    assert np.isnan(b.column("obstacle_dist").to_numpy()).all()  # 50 m apart: none in range
    # the readers' row filters (agent, kept) work on them
    kept = load_features(tmp_path / "f", agents=["a"], only_kept=True)
    assert kept.num_rows == table.num_rows - b.num_rows > 0
