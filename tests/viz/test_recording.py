"""write_recording: the .rrd read back with rerun's reader holds the entities, rows and values."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from viz_scene import AGENTS, GAP, GAP_AGENT, GOALS, Bundle, write_log
from viz_support import blueprint_views, path, positions, read_rrd, scalars

from hsitool.errors import InputError, OptionError
from hsitool.viz import entity, write_recording
from hsitool.viz.params import VizParams


@pytest.fixture(scope="module")
def full(bundle: Bundle, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("rec") / "out.rrd"
    ret = write_recording(
        bundle.log,
        out,
        features=bundle.features,
        graph=bundle.graph,
        predictions=bundle.predictions,
    )
    assert ret == out
    # read back at once: LazyStore only opens files whose footer (manifest) is written
    return out, read_rrd(out)


def test_entities_of_every_part(full: tuple[Path, dict]) -> None:
    _out, ents = full
    expected = [
        path("world", "goals"),
        path("world", "obstacles", "table/A"),
        path("world", "obstacles", "pillar"),
        path("world", "goal_current"),
        path("world", "goal_current", "link"),
        path("causal", "graph"),
        path("causal", "links"),
        path("prediction", "nmae"),
    ]
    for aid in AGENTS:
        expected += [path("world", "agents", aid), path("world", "tracks", aid)]
    for aid in ("thor/helmet 2", "p:7"):
        expected += [path("series", aid, v) for v in ("theta_g", "d_g", "v", "risk")]
        expected += [path("series", aid, "v", "kept"), path("world", "vo", aid)]
        expected += [path("world", "vo", aid, "velocity")]
        expected += [path("prediction", v, aid, s) for v in ("d_g", "v") for s in ("actual",)]
    missing = [e for e in expected if e not in ents]
    assert not missing
    # ids with '/' stay one path part: no entity named after a fragment of an id
    assert "/world/agents/thor" not in ents and "/world/agents/robot" not in ents
    # the robot has no goal: its speed is plotted, its goal variables (all NaN) are not
    assert path("series", "robot/1", "v") in ents
    assert path("series", "robot/1", "theta_g") not in ents
    assert path("series", "robot/1", "v", "kept") in ents
    assert path("series", "robot/1", "d_g", "kept") not in ents


def test_agent_rows_positions_and_style(full: tuple[Path, dict], bundle: Bundle) -> None:
    _out, ents = full
    tracks = bundle.tracks
    for aid, (kind, _start, _goals) in AGENTS.items():
        ent = ents[path("world", "agents", aid)]
        mine = tracks.filter(pc.equal(tracks.column("agent_id"), aid))
        pos = positions(ent)
        data = [p for p in pos if p]
        assert len(data) == mine.num_rows  # one row per sample, never dropped
        xy = np.array([p[0] for p in data])
        np.testing.assert_allclose(xy[:, 0], mine.column("x").to_numpy(), atol=1e-5)
        np.testing.assert_allclose(xy[:, 1], mine.column("y").to_numpy(), atol=1e-5)
        assert ent.static_value("Points2D:labels") == [aid.rsplit("/", 1)[-1]]  # short label
        if kind == "robot":
            assert ent.static_value("Points2D:radii")[0] > 0.3
    robot = ents[path("world", "agents", "robot/1")].static_value("Points2D:colors")
    human = ents[path("world", "agents", "p:7")].static_value("Points2D:colors")
    assert robot != human


def test_gap_clears_the_agent_and_splits_its_track(full: tuple[Path, dict]) -> None:
    _out, ents = full
    ent = ents[path("world", "agents", GAP_AGENT)]
    table = ent.table()
    t = table.column("time").cast(pa.int64()).to_numpy() / 1e9
    empty = [i for i, p in enumerate(table.column("Points2D:positions").to_pylist()) if not p]
    # one empty row right after the agent leaves (at 8 s), none at the end (still present)
    assert len(empty) == 1
    assert GAP[0] - 0.15 < t[empty[0]] < GAP[1]
    strips = ents[path("world", "tracks", GAP_AGENT)].static_value("LineStrips2D:strips")
    assert len(strips) == 2


def test_timelines_and_sample_index(full: tuple[Path, dict]) -> None:
    _out, ents = full
    table = ents[path("world", "agents", "p:7")].table()
    assert pa.types.is_duration(table.schema.field("time").type)  # relative clock
    t = table.column("time").cast(pa.int64()).to_numpy() / 1e9
    s = table.column("sample").to_numpy()
    np.testing.assert_allclose(t, s * 0.1, atol=1e-6)  # 10 Hz, every frame has this agent


def test_series_values_breaks_and_kept(full: tuple[Path, dict], bundle: Bundle) -> None:
    _out, ents = full
    feats = bundle.feats
    mine = feats.filter(pc.equal(feats.column("agent_id"), GAP_AGENT))
    t, vals = scalars(ents[path("series", GAP_AGENT, "d_g")])
    expected = mine.column("d_g").to_numpy()
    got = [v[0] for v in vals if v]
    np.testing.assert_allclose(got, expected[np.isfinite(expected)])
    # a break row (empty) between the two segments, inside the gap
    breaks = [ti for ti, v in zip(t, vals, strict=True) if not v and ti > 1.0]
    assert len(breaks) == 1 and GAP[0] - 0.1 < breaks[0] < GAP[1]
    kt, kv = scalars(ents[path("series", GAP_AGENT, "v", "kept")])
    kept = mine.filter(mine.column("kept"))
    np.testing.assert_allclose(kt, kept.column("t").to_numpy(), atol=1e-6)
    np.testing.assert_allclose([v[0] for v in kv], kept.column("v").to_numpy())


def test_vo_cones_only_while_interacting(full: tuple[Path, dict], bundle: Bundle) -> None:
    _out, ents = full
    feats = bundle.feats
    mine = feats.filter(pc.equal(feats.column("agent_id"), "p:7"))
    active = np.isfinite(mine.column("vo_apex_x").to_numpy())
    table = ents[path("world", "vo", "p:7")].table()
    strips = table.column("LineStrips2D:strips").to_pylist()
    cones = [s for s in strips if s]
    assert len(cones) == int(active.sum())
    first = np.array(cones[0][0])
    assert first.shape == (4, 2) and np.allclose(first[0], first[-1])  # closed polygon
    apex = mine.filter(pa.array(active)).slice(0, 1)
    np.testing.assert_allclose(
        first[0], [apex["vo_apex_x"][0].as_py(), apex["vo_apex_y"][0].as_py()], atol=1e-5
    )
    colours = [c for c in table.column("LineStrips2D:colors").to_pylist() if c]
    inside = mine.filter(pa.array(active)).column("inside_vo").to_pylist()
    assert len({c[0] for c in colours}) == 2 and len(colours) == len(inside)
    arrows = ents[path("world", "vo", "p:7", "velocity")].table()
    vec = [v for v in arrows.column("Arrows2D:vectors").to_pylist() if v]
    assert len(vec) == int(active.sum())


def test_current_goal_of_the_selected_agent(full: tuple[Path, dict]) -> None:
    _out, ents = full
    rings = ents[path("world", "goal_current")].table().column("LineStrips2D:strips").to_pylist()
    centres = [np.mean(np.array(r[0])[:-1], axis=0) for r in rings if r]
    # the selected agent (most feature rows: p:7) heads to G3 only: one ring, sent once
    assert len(centres) == 1
    np.testing.assert_allclose(centres[0], GOALS["G3"][:2], atol=1e-3)


def test_graph_and_tables(full: tuple[Path, dict]) -> None:
    _out, ents = full
    g = ents[path("causal", "graph")]
    ids = g.static_value("GraphNodes:node_ids")
    labels = dict(zip(ids, g.static_value("GraphNodes:labels"), strict=True))
    assert {"d_g", "v", "risk"} <= set(ids)
    assert labels["v"] == "v (auto 0.88)" and labels["v->d_g@1"] == "0.61"
    edges = {(e["first"], e["second"]) for e in g.static_value("GraphEdges:edges")}
    assert ("v", "v->d_g@1") in edges and ("v->d_g@1", "d_g") in edges
    assert g.static_value("GraphEdges:graph_type") == [2]  # directed
    links = ents[path("causal", "links")].static_value("TextDocument:text")[0]
    assert "| v | d_g | 1 | 0.61 |" in links and "pc_alpha" in links
    nmae = ents[path("prediction", "nmae")].static_value("TextDocument:text")[0]
    assert "| d_g | v | 0.011 | 0.022 |" in nmae
    info = ents[path("log", "info")].static_value("TextDocument:text")[0]
    assert "| dataset | synthetic |" in info and "| agents | 3 |" in info
    assert "| selected agent | p:7 |" in info


def test_prediction_traces(full: tuple[Path, dict], bundle: Bundle) -> None:
    _out, ents = full
    import pyarrow.parquet as pq

    traces = pq.read_table(bundle.predictions / "traces.parquet")
    sel = traces.filter(
        pc.and_(pc.equal(traces["agent_id"], "p:7"), pc.equal(traces["variable"], "v"))
    )
    for series in ("actual", "causal", "non_causal"):
        _t, vals = scalars(ents[path("prediction", "v", "p:7", series)])
        np.testing.assert_allclose([v[0] for v in vals if v], sel.column(series).to_numpy())


def test_default_blueprint_in_the_file(full: tuple[Path, dict]) -> None:
    out, _ents = full
    views = blueprint_views(out)
    assert views["World"][:2] == ("2D", "world")
    assert views["Causal graph"][:2] == ("Graph", "causal/graph")
    assert views["Links"][:2] == ("TextDocument", "causal/links")
    assert views["NMAE"][:2] == ("TextDocument", "prediction/nmae")
    assert views["Log"][:2] == ("TextDocument", "log/info")
    units = {"d_g": "m", "v": "m/s", "risk": "0-1"}
    # moving-obstacles (the features' manifest): its variables only, no theta_g view
    assert not [n for n in views if n.startswith("theta_g")]
    for var in ("d_g", "v", "risk"):
        [name] = [n for n in views if n.startswith(f"{var} [")]
        assert name.startswith(f"{var} [{units[var]}], ") and name.endswith(" agents")
        kind, origin, contents = views[name]
        assert (kind, origin) == ("TimeSeries", "series")
        assert f"+ {entity('series', 'p:7', var)}/**" in contents  # escaped ids in filters
    assert views["prediction v [m/s], p:7"][:2] == ("TimeSeries", "prediction/v")


def test_views_only_for_variables_with_data(bundle: Bundle, tmp_path: Path) -> None:
    from hsitool.viz import load_inputs

    lay = load_inputs(bundle.log, VizParams(agents=["robot/1"]), features=bundle.features).layout
    assert lay.series_vars == ["v"]  # the robot has no goal (theta_g, d_g) and no risk
    views = blueprint_views(
        write_recording(
            bundle.log, tmp_path / "r.rrd", VizParams(agents=["robot/1"]), features=bundle.features
        )
    )
    assert set(views) == {"World", "v [m/s], 1 agent"}


def test_rerun_rrd_verify_passes(full: tuple[Path, dict], rerun_env: dict[str, str]) -> None:
    out, _ents = full
    cli = Path(sys.executable).with_name("rerun")
    res = subprocess.run(
        [str(cli), "rrd", "verify", str(out)], env=rerun_env, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr


def test_footer_is_what_the_reader_checks(tmp_path: Path) -> None:
    """Control: a stream that is never disconnected lacks the footer the tests rely on."""
    import rerun as rr
    from rerun.chunk import RrdReader

    rec = rr.RecordingStream("hsitool-test", recording_id="no-footer")
    rec.save(tmp_path / "open.rrd")
    rec.log("x", rr.Points2D([[0, 0]]))
    rec.flush()
    with (
        pytest.warns(Warning, match="no footer"),
        pytest.raises(RuntimeError, match="without footer"),
    ):
        RrdReader(tmp_path / "open.rrd").store()
    rec.disconnect()
    assert len(RrdReader(tmp_path / "open.rrd").store()) > 0


def test_chunk_size_does_not_change_the_data(bundle: Bundle, tmp_path: Path) -> None:
    a = write_recording(bundle.log, tmp_path / "a.rrd", VizParams(batch_rows=7))
    b = write_recording(bundle.log, tmp_path / "b.rrd", VizParams(batch_rows=1_000_000))
    ea, eb = read_rrd(a), read_rrd(b)
    assert set(ea) == set(eb)
    for aid in AGENTS:
        p = path("world", "agents", aid)
        assert positions(ea[p]) == positions(eb[p])
        ta, tb = ea[p].table(), eb[p].table()
        assert ta.column("sample").to_pylist() == tb.column("sample").to_pylist()
        t = path("world", "tracks", aid)
        assert ea[t].static_value("LineStrips2D:strips") == eb[t].static_value(
            "LineStrips2D:strips"
        )


def test_agents_and_time_span_limit_the_recording(bundle: Bundle, tmp_path: Path) -> None:
    out = write_recording(
        bundle.log,
        tmp_path / "sel.rrd",
        VizParams(agents=["thor/helmet 2", "robot/1"], start=5.0, end=15.0),
        features=bundle.features,
        predictions=bundle.predictions,
    )
    ents = read_rrd(out)
    assert path("world", "agents", "p:7") not in ents
    assert path("series", "p:7", "v") not in ents
    assert path("prediction", "v", "p:7", "actual") not in ents
    t, vals = scalars(ents[path("series", GAP_AGENT, "v")])
    data_t = [ti for ti, v in zip(t, vals, strict=True) if v]
    assert min(data_t) >= 5.0 and max(data_t) < 15.0
    robot = ents[path("world", "agents", "robot/1")].table()
    rt = robot.column("time").cast(pa.int64()).to_numpy() / 1e9
    assert len([p for p in robot.column("Points2D:positions").to_pylist() if p]) == 100
    assert rt.min() >= 5.0
    # the selected (first) agent's current goal is the highlighted one
    rings = ents[path("world", "goal_current")].table().column("LineStrips2D:strips").to_pylist()
    centres = [np.mean(np.array(r[0])[:-1], axis=0) for r in rings if r]
    assert any(np.allclose(c, GOALS["G1"][:2], atol=1e-3) for c in centres)


def test_epoch_clock_gives_a_timestamp_timeline(bundle: Bundle, tmp_path: Path) -> None:
    shifted = bundle.tracks.set_column(0, "t", pc.add(bundle.tracks.column("t"), 1_700_000_000.0))
    write_log(tmp_path / "epoch.mcap", shifted)
    ents = read_rrd(write_recording(tmp_path / "epoch.mcap", tmp_path / "epoch.rrd"))
    table = ents[path("world", "agents", "p:7")].table()
    assert pa.types.is_timestamp(table.schema.field("time").type)
    assert table.column("time").cast(pa.int64())[0].as_py() == 1_700_000_000 * 10**9


def test_bad_inputs_raise_one_clear_error(bundle: Bundle, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no agents"):
        write_recording(bundle.log, tmp_path / "x.rrd", VizParams(agents=["nobody"]))
    bad = tmp_path / "graph.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"graph\.json"):
        write_recording(bundle.log, tmp_path / "x.rrd", graph=bad)
    with pytest.raises(OptionError, match="end"):  # options have their own error class
        write_recording(bundle.log, tmp_path / "x.rrd", VizParams(start=5.0, end=2.0))
    with pytest.raises(InputError):
        write_recording(tmp_path / "missing.mcap", tmp_path / "x.rrd")
    assert list(tmp_path.glob("*.rrd*")) == []


def test_failure_leaves_no_file(
    bundle: Bundle, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import hsitool.viz.recording as recording

    def boom(rec: object, graph: object) -> None:
        raise RuntimeError("interrupted")

    monkeypatch.setattr(recording, "log_graph", boom)
    with pytest.raises(RuntimeError):
        write_recording(bundle.log, tmp_path / "x.rrd", graph=bundle.graph)
    assert list(tmp_path.iterdir()) == []
