"""End to end over MCAP logs: chunk-size independence, gaps, output format, CLI."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hsitool.errors import FeaturesError, InputError, OptionError
from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams
from hsitool.features.store import REPORT_NAME


def crowd(seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """Agents with irregular sampling, a tracking gap each, staggered starts, some crossing."""
    rng = np.random.default_rng(seed)
    agents = {}
    for i in range(6):
        t = np.unique(np.round(np.sort(rng.uniform(i, 30 + i, 700)), 3))
        t = t[(t < 10 + i) | (t > 12 + i)]  # a 2 s tracking gap
        phase = i * math.pi / 3
        agents[f"p{i}"] = {
            "t": t,
            "x": 3 * np.cos(t / 4 + phase) + rng.normal(0, 0.01, len(t)),
            "y": 3 * np.sin(t / 3 - phase),
            "kind": "robot" if i == 0 else "human",
        }
    return agents


def digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*.parquet"))
    }


@pytest.mark.parametrize("scenario", ["human-goal", "moving-obstacles"])
def test_chunk_size_does_not_change_the_output(log_factory, tmp_path: Path, scenario: str) -> None:  # type: ignore[no-untyped-def]
    log = log_factory(crowd(), goals=[("A", 3, 0, 1.0), ("B", -3, 0, 1.0)], rate=None)
    kw = dict(
        scenario=scenario,
        rate=20.0,
        risk="sim-code",
        block_seconds=4.0,
        subsample="static:2+entropy-static:40,0.05",
    )
    one = compute_features(log, tmp_path / "one", FeatureParams(chunk_rows=10**7, **kw))  # type: ignore[arg-type]
    tiny = compute_features(log, tmp_path / "tiny", FeatureParams(chunk_rows=3, **kw))  # type: ignore[arg-type]
    assert one.samples == tiny.samples > 0
    assert digest(tmp_path / "one") == digest(tmp_path / "tiny")  # byte-identical files
    a = load_features(tmp_path / "one").to_pandas()
    b = load_features(tmp_path / "tiny").to_pandas()
    assert a.equals(b)
    if scenario == "moving-obstacles":
        assert a.inside_vo.any()  # the crowd does produce interactions


def test_segments_split_at_gaps_and_resampling_is_linear(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.r_[np.arange(0, 5, 0.25), np.arange(8, 10, 0.25)]  # 4 Hz, then a 3 s gap
    x = 2.0 * t
    log = log_factory({"a": {"t": t, "x": x, "y": 0 * t}}, rate=4.0)
    hold = load_features(
        compute_features(log, tmp_path / "h", FeatureParams(rate=10.0)).out_dir
    ).to_pandas()
    # the default (hold): the last observation at or before each step, the backward slope
    assert hold.x.to_numpy() == pytest.approx(2.0 * np.floor(hold.t.to_numpy() * 4 + 1e-9) / 4)
    assert hold.vx.to_numpy() == pytest.approx(2.0) and hold.t.min() == pytest.approx(0.3)
    s = compute_features(log, tmp_path / "f", FeatureParams(rate=10.0, resample="interpolate"))
    df = load_features(tmp_path / "f").to_pandas()
    assert s.rate_hz == 10.0 and sorted(df.segment.unique()) == [0, 1]
    seg0, seg1 = df[df.segment == 0], df[df.segment == 1]
    assert seg0.t.max() == pytest.approx(4.7) and seg1.t.min() == pytest.approx(8.0)
    assert not ((df.t > 4.75) & (df.t < 8.0)).any()  # nothing interpolated across the gap
    assert df.x.to_numpy() == pytest.approx(2.0 * df.t.to_numpy())  # linear interpolation
    assert np.diff(seg0.t.to_numpy()) == pytest.approx(0.1)
    assert df.vx.to_numpy() == pytest.approx(2.0)
    # a short max_segment cuts long runs into numbered pieces
    compute_features(
        log, tmp_path / "g", FeatureParams(rate=10.0, max_segment=20, resample="interpolate")
    )
    counts = load_features(tmp_path / "g").to_pandas().groupby("segment").size()
    assert counts.max() == 20 and counts.sum() == len(df)


def test_rate_from_the_median_step_when_the_log_has_none(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.round(np.arange(0, 30, 0.04), 6)  # 25 Hz, no frame rate in the metadata
    log = log_factory({"a": {"t": t, "x": t, "y": 0 * t}}, rate=None)
    s = compute_features(log, tmp_path / "f", FeatureParams(rate="log"))
    assert s.rate_hz == pytest.approx(25.0) and s.max_gap_s == pytest.approx(0.5)
    assert s.samples == len(t) - 1 and s.segments == 1  # hold: from the second observation
    auto = compute_features(log, tmp_path / "auto")  # the default: at most 10 Hz
    assert auto.rate_hz == pytest.approx(10.0) and auto.segments == 1


def test_readable_by_pandas_polars_duckdb_and_manifest(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import duckdb
    import pandas as pd
    import polars as pl

    log = log_factory(crowd(1), goals=[("A", 3, 0, 1.0)], rate=None)
    out = tmp_path / "f"
    s = compute_features(
        log, out, FeatureParams(scenario="moving-obstacles", subsample="entropy-static:50,0.05")
    )
    n = s.samples
    assert len(pd.read_parquet(out / "features")) == n
    lf = pl.scan_parquet(str(out / "features" / "**" / "*.parquet"), hive_partitioning=True)
    assert lf.select(pl.len()).collect().item() == n
    glob = str(out / "features" / "**" / "*.parquet")
    got = duckdb.sql(
        f"select count(*), count(distinct agent_id) from read_parquet('{glob}', "
        "hive_partitioning = true)"
    ).fetchall()
    assert got == [(n, 6)]
    cols = set(pd.read_parquet(out / "features").columns)
    for c in (
        "t",
        "agent_id",
        "segment",
        "goal_id",
        "goal_x",
        "goal_y",
        "x",
        "y",
        "vx",
        "vy",
        "theta_g",
        "d_g",
        "v",
        "kept",
        "obstacle_id",
        "obstacle_kind",
        "obstacle_dist",
        "inside_vo",
        "d_op",
        "d_bp",
        "risk",
        "vo_apex_x",
        "vo_apex_y",
        "vo_left_x",
        "vo_left_y",
        "vo_right_x",
        "vo_right_y",
    ):
        assert c in cols
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stage"] == "features"
    assert manifest["params"]["scenario"] == "moving-obstacles"
    assert manifest["params"]["rate"] == pytest.approx(s.rate_hz)
    assert manifest["inputs"][0]["sha256"] == hashlib.sha256(log.read_bytes()).hexdigest()
    assert manifest["hsitool_version"]
    report = pd.read_parquet(out / REPORT_NAME)
    assert report.samples_in.sum() == n and report.kept.sum() == s.kept


def test_bad_inputs(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "not.mcap"
    bad.write_text("hello\n")
    with pytest.raises(InputError):
        compute_features(bad, tmp_path / "out")
    log = log_factory(crowd())
    with pytest.raises(FeaturesError, match="nobody"):
        compute_features(log, tmp_path / "out", FeatureParams(agents=["nobody"]))
    with pytest.raises(OptionError, match="subsample"):
        compute_features(log, tmp_path / "out", FeatureParams(subsample="entropy-static:10"))
    with pytest.raises(OptionError, match="risk"):
        compute_features(log, tmp_path / "out", FeatureParams(risk="nope"))
    (tmp_path / "goals.csv").write_text("id,x,y\nA,1,zz\n")
    with pytest.raises(InputError, match=r"goals\.csv:2"):
        compute_features(
            log, tmp_path / "out", FeatureParams(goal_source=str(tmp_path / "goals.csv"))
        )
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_log_without_samples_still_has_the_schema(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # two observations 10 s apart: both isolated, no sample at all
    log = log_factory({"a": {"t": np.array([0.0, 10.0]), "x": np.zeros(2), "y": np.zeros(2)}})
    s = compute_features(log, tmp_path / "f", FeatureParams(scenario="moving-obstacles"))
    assert s.samples == 0 and s.isolated_rows == 2
    table = load_features(tmp_path / "f")
    assert table.num_rows == 0 and "risk" in table.column_names


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsitool", *args], capture_output=True, text=True, timeout=120
    )


def test_cli(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    r = _cli("features", str(bad), "-o", str(tmp_path / "o"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "bad.mcap" in r.stderr and "Traceback" not in r.stderr
    log = log_factory(crowd(), goals=[("A", 3, 0, 1.0)])
    r = _cli(
        "-q",
        "features",
        str(log),
        "-o",
        str(tmp_path / "o"),
        "--scenario",
        "moving-obstacles",
        "--subsample",
        "static:5",
        "--risk",
        "thor-code",
    )
    assert r.returncode == 0, r.stderr
    assert "samples" in r.stdout and r.stdout.count("\n") == 1
    df = load_features(tmp_path / "o").to_pandas()
    assert df.kept.mean() == pytest.approx(0.2, abs=0.02)
    assert "risk" in df.columns
