"""Decimation of huge logs (hsitool.viz.decimate): every k-th time step, capped series agents."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from viz_scene import AGENTS, Bundle
from viz_support import path, read_rrd

from hsitool.viz import write_recording
from hsitool.viz.decimate import FrameDecimator, top_feature_agents
from hsitool.viz.params import VizParams
from hsitool.viz.recording import info_markdown, load_inputs


def _agent_times(ents: dict, aid: str) -> np.ndarray:
    return np.sort(ents[path("world", "agents", aid)].table().column("time").to_numpy())


def test_every_kth_time_step_and_capped_series(bundle: Bundle, tmp_path: Path) -> None:
    rows = bundle.tracks.num_rows
    out = write_recording(
        bundle.log,
        tmp_path / "dec.rrd",
        VizParams(max_track_rows=rows // 3, max_series_agents=1),
        features=bundle.features,
    )
    full = write_recording(bundle.log, tmp_path / "full.rrd", features=bundle.features)
    dec, ref = read_rrd(out), read_rrd(full)
    for aid in AGENTS:  # every agent stays, at a quarter of the rate
        assert path("world", "agents", aid) in dec
        t_ref, t_dec = _agent_times(ref, aid), _agent_times(dec, aid)
        assert 0 < len(t_dec) <= len(t_ref) / 4 + 1  # ceil(rows / (rows // 3)) = 4
    # series of one agent only: the one with the most finite feature values
    series = {e.split("/")[2] for e in dec if e.startswith("/series/")}
    ref_series = {e.split("/")[2] for e in ref if e.startswith("/series/")}
    assert len(series) == 1 and len(ref_series) == 3
    inputs = load_inputs(
        bundle.log,
        VizParams(max_track_rows=rows // 3, max_series_agents=1),
        features=bundle.features,
    )
    assert inputs.decimation.track_step == 4
    text = info_markdown(inputs, _summary())
    assert "every 4th time step" in text and "1 of 3 agents" in text


def _summary():  # type: ignore[no-untyped-def]
    from hsitool.viz.recording import RecordingSummary

    return RecordingSummary(None, 0, 0, 0, {}, 0, None)


def test_decimator_is_independent_of_batch_sizes() -> None:
    t = np.repeat(np.arange(100) * 0.1, 3)
    table = pa.table({"t": t, "agent_id": pa.array(["a", "b", "c"] * 100)})
    whole = FrameDecimator(7)(table.to_batches()[0])
    parts = FrameDecimator(7)
    cut = [parts(b) for b in table.to_batches(max_chunksize=5)]
    assert pa.Table.from_batches(cut).equals(pa.Table.from_batches([whole]))
    assert np.array_equal(np.unique(whole.column("t").to_numpy()), np.arange(0, 100, 7) * 0.1)
    assert FrameDecimator.for_rows(1000, 0).step == 1
    assert FrameDecimator.for_rows(1000, 300).step == 4


def test_no_cap_on_small_logs_or_windows(bundle: Bundle) -> None:
    inputs = load_inputs(bundle.log, features=bundle.features)
    assert inputs.decimation.track_step == 1 and not inputs.decimation.lines()
    windowed = load_inputs(
        bundle.log, VizParams(start=0.0, end=5.0, max_track_rows=10), features=bundle.features
    )
    assert windowed.decimation.track_step == 1  # a window is recorded at the full rate
    top, n = top_feature_agents(bundle.features, ("theta_g", "d_g", "v", "risk"), 2)
    assert n == 3 and top is not None and len(top) == 2
    finite = {
        a: int(np.isfinite(np.asarray(pc.fill_null(rows.column("d_g"), np.nan))).sum())
        for a in AGENTS
        for rows in [bundle.feats.filter(pc.equal(bundle.feats.column("agent_id"), a))]
    }
    assert min(finite[a] for a in top) >= max(
        finite[a] for a in AGENTS if a not in top
    )  # the agents with the most values
