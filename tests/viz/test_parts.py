"""Pieces of the viz stage: time axis, graph layout, prediction inputs, CLI address parsing,
the bounded per-agent buffer."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from viz_scene import AGENTS, GRAPH, Bundle
from viz_support import path, positions, read_rrd

from hsitool.errors import InputError, VizError
from hsitool.viz.cli import connect_url
from hsitool.viz.graph import graph_markdown, layout, read_graph
from hsitool.viz.prediction import nmae_markdown, read_predictions
from hsitool.viz.style import TimeAxis, entity


def test_time_axis_kind_and_nearest_sample() -> None:
    axis = TimeAxis()
    axis.decide(12.5)
    assert axis.epoch is False
    axis.add_frames(np.array([0.0, 0.1, 0.2]))
    axis.add_frames(np.array([0.3, 0.4]))
    np.testing.assert_array_equal(
        axis.samples_of(np.array([0.0, 0.14, 0.16, 0.4, 9.0])), [0, 1, 2, 4, 4]
    )
    epoch = TimeAxis()
    epoch.decide(1.7e9)
    assert epoch.epoch is True


def test_entity_escapes_each_part() -> None:
    assert entity("world", "agents", "a/b c") == "world/agents/a\\/b\\ c"
    assert entity("series", "p:7", "v").count("/") == 2


def test_graph_layout_label_nodes_and_markdown() -> None:
    g = read_graph_from(GRAPH)
    lay = layout(g)
    assert lay["ids"][:3] == ["d_g", "v", "risk"]
    assert len(lay["edges"]) == 2 * len(GRAPH["links"])
    # opposite links between v and d_g get label nodes on opposite sides of the edge
    pos = dict(zip(lay["ids"], lay["positions"], strict=True))
    assert not np.allclose(pos["v->d_g@1"], pos["d_g->v@1"])
    md = graph_markdown(g)
    assert "| risk -> v |" not in md and "| v -> v | 0.88 |" in md


def read_graph_from(data: dict, tmp: Path | None = None) -> dict:
    import tempfile

    folder = Path(tmp or tempfile.mkdtemp())
    (folder / "graph.json").write_text(json.dumps(data))
    return read_graph(folder)  # a folder holding graph.json is accepted


def test_graph_without_links_and_bad_shapes(tmp_path: Path) -> None:
    g = read_graph_from({"variables": ["v"], "links": []}, tmp_path)
    assert layout(g)["edges"] == [] and "(no cross links)" in graph_markdown(g)
    (tmp_path / "graph.json").write_text(json.dumps({"variables": "v"}))
    with pytest.raises(InputError, match="variables"):
        read_graph(tmp_path / "graph.json")
    (tmp_path / "graph.json").write_text(json.dumps({"variables": ["v"], "links": [{"x": 1}]}))
    with pytest.raises(InputError, match=r"links\[0\]"):
        read_graph(tmp_path / "graph.json")


def test_predictions_inputs(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such"):
        read_predictions(tmp_path / "none")
    (tmp_path / "p").mkdir()
    with pytest.raises(InputError, match="holds none"):
        read_predictions(tmp_path / "p")
    # issue 5 names the column 'agent', the contracts 'agent_id': both are read
    pq.write_table(
        pa.table(
            {
                "t": [0.0, 0.1],
                "agent": ["a", "a"],
                "variable": ["v", "v"],
                "actual": [1.0, 2.0],
                "causal": [1.0, 2.0],
                "non_causal": [1.5, 2.5],
            }
        ),
        tmp_path / "p" / "traces.parquet",
    )
    (tmp_path / "p" / "metrics.md").write_text("| my table |\n")
    pred = read_predictions(tmp_path / "p")
    assert pred.traces is not None and pred.traces.column("agent_id").to_pylist() == ["a", "a"]
    assert pred.variables() == ["v"] and pred.agents() == ["a"]
    assert nmae_markdown(pred) == "| my table |\n"  # metrics.md verbatim
    pq.write_table(pa.table({"t": [0.0]}), tmp_path / "p" / "traces.parquet")
    with pytest.raises(InputError, match="traces lack columns"):
        read_predictions(tmp_path / "p")


def test_connect_addresses() -> None:
    assert connect_url("9876") == "rerun+http://127.0.0.1:9876/proxy"
    assert connect_url("host:1234") == "rerun+http://host:1234/proxy"
    assert connect_url("rerun+http://h:1/proxy") == "rerun+http://h:1/proxy"
    with pytest.raises(VizError):
        connect_url("http://h:1")
    with pytest.raises(VizError):
        connect_url("not an address")


def test_flush_bound_does_not_change_the_data(bundle: Bundle, tmp_path: Path) -> None:
    """A tiny per-agent buffer (many sends) writes the same rows as one big flush."""
    import rerun as rr

    from hsitool.ingest import read_agents, read_tracks
    from hsitool.viz.world import WorldLogger, agent_styles

    styles = agent_styles(read_agents(bundle.log))
    outs = []
    for flush_rows in (3, 1 << 20):
        out = tmp_path / f"f{flush_rows}.rrd"
        rec = rr.RecordingStream("hsitool-test", recording_id=f"flush{flush_rows}")
        rec.save(out)
        world = WorldLogger(rec, TimeAxis(), styles, flush_rows=flush_rows)
        for batch in read_tracks(bundle.log, batch_rows=50):
            world.add_batch(batch)
        world.finish()
        rec.disconnect()
        outs.append(read_rrd(out))
        assert world.calls == (36 if flush_rows == 3 else 3)
    for aid in AGENTS:
        p = path("world", "agents", aid)
        assert positions(outs[0][p]) == positions(outs[1][p])
        t = path("world", "tracks", aid)
        assert outs[0][t].static_value("LineStrips2D:strips") == outs[1][t].static_value(
            "LineStrips2D:strips"
        )


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the real ``hsitool`` entry point in-process; (exit code, stdout, stderr)."""
    from hsitool.cli import main

    old = sys.argv
    sys.argv = ["hsitool", "-q", *args]
    code = 0
    try:
        main()
    except SystemExit as stop:
        code = int(stop.code or 0)
    finally:
        sys.argv = old
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_save_and_errors(
    bundle: Bundle, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli.rrd"
    base = ["viz", str(bundle.log)]
    code, stdout, stderr = _cli(
        [
            *base,
            "--features",
            str(bundle.features),
            "--graph",
            str(bundle.graph),
            "--agents",
            "p:7,robot/1",
            "--save",
            str(out),
        ],
        capsys,
    )
    assert code == 0, stderr
    assert "wrote" in stdout and out.is_file()
    ents = read_rrd(out)
    assert path("world", "agents", "robot/1") in ents
    assert path("world", "agents", "thor/helmet 2") not in ents
    code, _out, stderr = _cli(base, capsys)
    assert code == 2 and stderr.strip().count("\n") == 0 and "nothing to do" in stderr
    code, _out, stderr = _cli(
        [*base, "--agents", "ghost", "--save", str(tmp_path / "g.rrd")], capsys
    )
    assert code == 2 and str(bundle.log) in stderr and "ghost" in stderr
    assert not (tmp_path / "g.rrd").exists()


def test_cli_help_has_an_example() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "hsitool", "viz", "--help"], capture_output=True, text=True
    )
    assert res.returncode == 0 and "Example: hsitool viz" in res.stdout
