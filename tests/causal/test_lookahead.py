"""The look-ahead test: observations after a time t_cut are moved; no feature, model input or
one-step prediction of a time up to t_cut may change (with the default, causal resampling and
online goals), with the model held fixed (trained on the unchanged log)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from hsitool import sim
from hsitool.causal import AutoLink, CausalGraph, Link, predict
from hsitool.causal.params import PredictParams
from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams
from hsitool.ingest import SourceInfo, TrackWriter

#: between two observations (they are 0.4 s apart from t = 0): moved are those from 30.0 s on
T_CUT = 29.95
NAMES = ["theta_g", "d_g", "v"]


def _log(path: Path, shift: float) -> Path:
    """The simulator's human-goal walkers at 2.5 Hz (three 10 Hz grid points between two
    observations); observations after T_CUT moved by ``shift`` metres."""
    result = sim.simulate("human-goal", seed=4, duration=50.0, rate=2.5)
    tracks = result.tracks
    later = np.asarray(tracks.column("t").to_numpy()) > T_CUT
    for name in ("x", "y"):
        col = np.asarray(tracks.column(name).to_numpy(), np.float64)
        tracks = tracks.set_column(
            tracks.column_names.index(name), name, pa.array(col + shift * later)
        )
    with TrackWriter(
        path, SourceInfo("sim", "sim", "test", frame_rate_hz=2.5), goals=result.goals
    ) as w:
        w.write_batch(tracks)
    return path


def _features(tmp_path: Path, name: str, shift: float, resample: str) -> Path:
    log = _log(tmp_path / f"{name}.mcap", shift)
    out = tmp_path / name
    compute_features(
        log,
        out,
        FeatureParams(rate=10.0, goal_mode="online", speed_source="positions", resample=resample),
    )
    return out


def _graph() -> CausalGraph:
    return CausalGraph(
        variables=NAMES,
        tau_min=1,
        tau_max=1,
        test="parcorr",
        alpha=0.05,
        links=[Link("d_g", "v", 1, 0.3, 0.001), Link("v", "d_g", 1, 0.3, 0.001)],
        autodependency={v: AutoLink(1, 0.5, 0.0) for v in NAMES},
        params={"only_kept": True},
    )


def _early(table: pa.Table, cols: list[str]) -> dict[str, np.ndarray]:
    t = np.asarray(table.column("t").to_numpy())
    keep = t <= T_CUT
    return {c: np.asarray(table.column(c).to_numpy(zero_copy_only=False))[keep] for c in cols}


@pytest.mark.slow
@pytest.mark.parametrize("resample", ["hold", "interpolate"])
def test_moving_later_observations_changes_nothing_earlier(tmp_path: Path, resample: str) -> None:
    base = _features(tmp_path, "base", 0.0, resample)
    moved = _features(tmp_path, "moved", 0.7, resample)
    cols = ["x", "y", "vx", "vy", *NAMES]
    a, b = (_early(load_features(f), cols) for f in (base, moved))  # sorted by agent, t
    same_features = all(np.array_equal(a[c], b[c], equal_nan=True) for c in cols)
    assert same_features == (resample == "hold")
    if resample != "hold":
        return
    # the same fitted models (trained on the unchanged log) on both logs: every prediction
    # of a time up to T_CUT, and its inputs, are the same
    graph = _graph()
    params = PredictParams(max_train=100, ci_resamples=0, horizon=2)
    pa_ = predict(base, graph, params, train=base).traces
    pb = predict(moved, graph, params, train=base).traces
    keys = ["variable", "agent_id", "t", "horizon"]
    methods = ["actual", "causal", "non_causal", "persistence", "constant_velocity"]
    ea, eb = (tr.to_pandas().query(f"t <= {T_CUT}") for tr in (pa_, pb))
    both = ea.merge(eb, on=keys, suffixes=("", "_moved"))
    # a series shortened by a later goal switch can fall under the minimum length as a whole:
    # nearly every early origin is scored in both runs, and with the same numbers
    assert len(both) > 100 and len(both) >= 0.98 * max(len(ea), len(eb))
    for c in methods:
        np.testing.assert_array_equal(both[c].to_numpy(), both[f"{c}_moved"].to_numpy())
    # and later ones do change (the test would see a leak)
    assert not np.array_equal(pa_.column("actual").to_numpy(), pb.column("actual").to_numpy())
