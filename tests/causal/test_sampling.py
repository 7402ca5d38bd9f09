"""Stratified discovery samples of large features folders (hsitool.causal.sampling)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from causal_synth import expected_links, links_of, simulate_scm, write_features

from hsitool.causal import discover
from hsitool.causal.data import build_series
from hsitool.causal.params import DiscoverParams
from hsitool.causal.sampling import AUTO_MAX_SAMPLES, auto_max_samples, sample_features


def _day(n_agents: int = 300, length: int = 120, seed: int = 0) -> pa.Table:
    """Agents entering one after another over a long span (like a shopping-centre day)."""
    table = simulate_scm("human-goal", seed=seed, n_agents=n_agents, length=length)
    agent = pc.dictionary_encode(table.column("agent_id")).combine_chunks().indices.to_numpy()
    t = table.column("t").to_numpy() + agent * 5.0  # agent k enters at 5 k s
    return table.set_column(0, "t", pa.array(t))


def _write(table: pa.Table, folder: Path, parts: int) -> Path:
    """The features layout with ``parts`` Parquet files in time order (as the features stage)."""
    root = folder / "features" / "dataset=synthetic"
    root.mkdir(parents=True)
    table = table.sort_by("t")
    for k, chunk in enumerate(np.array_split(np.arange(table.num_rows), parts)):
        pq.write_table(table.take(pa.array(chunk)), root / f"part-{k:05d}.parquet")
    (folder / "manifest.json").write_text(
        json.dumps({"stage": "features", "params": {"scenario": "human-goal"}})
    )
    return folder


def test_sample_spans_the_whole_log_and_many_agents(tmp_path: Path) -> None:
    table = _day()
    folder = _write(table, tmp_path / "f", parts=3)
    s = sample_features(folder, ["theta_g", "d_g", "v"], 2_000, seed=0)
    assert s is not None
    assert s.table.num_rows <= 2_000
    assert s.blocks == 40 and s.agents == 40  # one block per agent while agents remain
    t = s.table.column("t").to_numpy()
    t_all = table.column("t").to_numpy()
    # every tenth of the log's time holds sampled blocks (the old cap kept the first agents)
    edges = np.linspace(t_all.min(), t_all.max(), 11)
    assert (np.histogram(t, edges)[0] > 0).all()
    # a block is a contiguous run of one agent's segment (0.1 s steps), its own series
    seg = s.table.column("segment").to_numpy()
    for k in np.unique(seg):
        steps = np.diff(t[seg == k])
        assert np.allclose(steps, 0.1)


def test_sample_is_seeded_and_independent_of_the_file_layout(tmp_path: Path) -> None:
    table = _day()
    one = _write(table, tmp_path / "one", parts=1)
    many = _write(table, tmp_path / "many", parts=7)
    a = sample_features(one, ["theta_g", "d_g", "v"], 1_500, seed=3)
    b = sample_features(many, ["theta_g", "d_g", "v"], 1_500, seed=3)
    c = sample_features(one, ["theta_g", "d_g", "v"], 1_500, seed=4)
    assert a is not None and b is not None and c is not None
    assert a.table.equals(b.table)
    assert not a.table.equals(c.table)


def test_no_sample_when_the_log_fits_the_cap(tmp_path: Path) -> None:
    folder = _write(_day(n_agents=5), tmp_path / "f", parts=1)
    assert sample_features(folder, ["theta_g", "d_g", "v"], 10_000) is None


def test_discover_on_a_sample_finds_the_graph_and_records_it(tmp_path: Path) -> None:
    table = simulate_scm("human-goal", seed=1, n_agents=60, length=200)
    folder = write_features(table, tmp_path / "f", "human-goal")
    graph = discover(
        folder, DiscoverParams(test="gpdc-fast", max_samples=4_000, seed=0, resamples=0)
    )
    sample = graph.params["data"]["sample"]
    assert sample["sampled_rows"] <= 4_000 and sample["total_rows"] == 12_000
    assert sample["agents"] == 60  # 80 blocks over 60 agents: every agent, then repeats
    assert graph.params["data"]["n_samples"] == sample["sampled_rows"]
    assert links_of(graph) == expected_links("human-goal")


def test_auto_cap_follows_the_test_cost() -> None:
    assert auto_max_samples("gpdc") < auto_max_samples("cmiknn") < auto_max_samples("gpdc-fast")
    assert auto_max_samples("gpdc-fast") < auto_max_samples("parcorr")
    assert set(AUTO_MAX_SAMPLES) == {"gpdc", "gpdc-fast", "cmiknn", "parcorr"}


def test_a_copied_part_file_is_refused_not_sampled_twice(tmp_path: Path) -> None:
    import shutil

    import pytest

    from hsitool.errors import InputError

    folder = _write(_day(), tmp_path / "f", parts=3)
    part = folder / "features" / "dataset=synthetic" / "part-00001.parquet"
    shutil.copy(part, part.with_name("part-00009.parquet"))  # the same rows twice
    with pytest.raises(InputError, match="duplicated rows"):
        sample_features(folder, ["theta_g", "d_g", "v"], 2_000, seed=0)


def test_sample_is_drawn_among_the_usable_rows(tmp_path: Path) -> None:
    """Rows without a goal (d_g, theta_g NaN) are not drawn: the cap is spent on samples
    discovery can use (an ATC 10 h log analysed 2 179 of 5 375 usable samples before)."""
    table = simulate_scm("human-goal", seed=2, n_agents=20, length=200)
    d_g = table.column("d_g").to_numpy().copy()
    step = np.arange(table.num_rows) % 200
    d_g[(step < 100) | (step == 150)] = np.nan  # half of every track has no goal, one gap
    table = table.set_column(table.schema.get_field_index("d_g"), "d_g", pa.array(d_g))
    folder = write_features(table, tmp_path / "f", "human-goal")
    sample = sample_features(folder, ["theta_g", "d_g", "v"], 1_000, seed=0)
    assert sample is not None
    assert sample.total_rows == 20 * 99  # the usable rows only
    assert sample.table.num_rows >= 900  # the cap filled with usable rows
    assert not np.isnan(sample.table.column("d_g").to_numpy()).any()
    # no series bridges the dropped row at step 150
    series = build_series(sample.table, ["theta_g", "d_g", "v"], min_length=2, warn=False)
    for s in series.series:
        assert np.allclose(np.diff(s.t), 0.1)
