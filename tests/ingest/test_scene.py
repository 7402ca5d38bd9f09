"""The viewer channels of a log, decoded with a generic protobuf decoder (google.protobuf's
message_factory over each channel's FileDescriptorSet from the MCAP schema record, not
hsitool's reader) and checked against the rows the writer was given."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from hsitool.ingest.writer import SourceInfo, TrackWriter

GOALS = pa.table({"goal_id": ["G1", "G2"], "x": [0.0, 5.0], "y": [1.0, 5.0], "radius": [0.5, 1]})


def rows() -> pa.Table:
    """Three unsynchronised walkers sampled at 2.5 Hz with offsets of 0.1 / 0.25 s (no message
    of /tracks holds more than one), straight lines at known speeds; p2 has a 3 s hole."""
    t_all, ids, xs, ys = [], [], [], []
    for i, offset in enumerate((0.0, 0.1, 0.25)):
        t = offset + np.arange(0, 40) * 0.4
        if i == 2:
            t = t[(t < 6.0) | (t > 9.0)]
        t_all.append(t)
        ids += [f"eth/seq/p{i}"] * len(t)
        xs.append(1.0 + (i + 1) * 0.5 * t)
        ys.append(2.0 * i - 0.25 * t)
    t = np.concatenate(t_all)
    order = np.argsort(t, kind="stable")
    return pa.table(
        {
            "t": t[order],
            "agent_id": np.array(ids)[order],
            "kind": ["robot" if a.endswith("p1") else "human" for a in np.array(ids)[order]],
            "x": np.concatenate(xs)[order],
            "y": np.concatenate(ys)[order],
        }
    )


def write(path: Path, table: pa.Table, batch_rows: int) -> Path:
    with TrackWriter(path, SourceInfo("eth", "seq.txt", "test"), goals=GOALS) as w:
        for b in table.to_batches(max_chunksize=batch_rows):
            w.count_read(b.num_rows)
            w.write_batch(b)
    return path


def decode_all(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message by topic, decoded with classes built from the file's own schemas."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    classes: dict[int, Any] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "protobuf"
            if schema.id not in classes:
                fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
                pool = descriptor_pool.DescriptorPool()
                for fd in fds.file:
                    pool.Add(fd)
                desc = pool.FindMessageTypeByName(schema.name)
                classes[schema.id] = message_factory.GetMessageClass(desc)
            out[channel.topic].append(
                (message.log_time, classes[schema.id].FromString(message.data))
            )
    return dict(out)


def expected(table: pa.Table, stamp_s: float, max_gap: float, half: float) -> dict[str, float]:
    """x of each agent live at ``stamp_s``: interpolated between samples at most ``max_gap``
    apart, or a sample within half a period (the rule of hsitool.ingest.sync)."""
    out = {}
    for agent in sorted(set(table.column("agent_id").to_pylist())):
        sel = table.filter(pa.compute.equal(table["agent_id"], agent))
        t, x = sel["t"].to_numpy(), sel["x"].to_numpy()
        i = int(np.searchsorted(t, stamp_s + 1e-9, side="right")) - 1
        if 0 <= i < len(t) - 1 and t[i + 1] - t[i] <= max_gap + 1e-9:
            out[agent] = x[i] + (stamp_s - t[i]) / (t[i + 1] - t[i]) * (x[i + 1] - x[i])
        else:
            near = np.abs(t - stamp_s)
            if near.min() < half - 1e-9 or np.isclose(near.min(), 0):
                out[agent] = x[int(np.argmin(near))]
    return out


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write(tmp_path_factory.mktemp("scene") / "seq.mcap", rows(), batch_rows=7)


def test_scene_entities_carry_every_live_agent_with_id_label_and_position(log: Path) -> None:
    msgs = decode_all(log)
    meta_period = 0.4  # the sample period of rows() (2.5 Hz)
    scenes = msgs["/scene/agents"]
    assert len(scenes) >= 39  # 15.8 s at 0.4 s
    table = rows()
    live_before: set[str] = set()
    checked = 0
    for stamp, update in scenes:
        t = stamp / 1e9
        want = expected(table, t, max_gap=2.0, half=meta_period / 2)
        got = {e.id: e for e in update.entities}
        assert set(got) == set(want), t
        for agent_id, e in got.items():
            assert e.frame_id == "world"
            assert e.timestamp.seconds * 10**9 + e.timestamp.nanos == stamp
            assert [tx.text for tx in e.texts] == [agent_id.rsplit("/", 1)[-1]]
            kind = {kv.key: kv.value for kv in e.metadata}["kind"]
            assert kind == ("robot" if agent_id.endswith("p1") else "human")
            assert e.spheres[0].pose.position.x == pytest.approx(want[agent_id], abs=1e-3)
            checked += 1
        # an agent that left is deleted by id
        assert {d.id for d in update.deletions} == live_before - set(got)
        live_before = set(got)
    assert checked > 100
    # p2's 3 s hole (> max_gap 2 s) is not bridged
    holes = [s / 1e9 for s, u in scenes if "eth/seq/p2" not in {e.id for e in u.entities}]
    assert any(6.5 < h < 8.5 for h in holes)


def test_sync_cloud_matches_the_scene_and_every_message_holds_all_live_agents(log: Path) -> None:
    msgs = decode_all(log)
    agents = {m.index: m.id for _s, m in msgs["/agents"]}
    clouds, scenes = msgs["/tracks_sync"], msgs["/scene/agents"]
    assert [s for s, _ in clouds] == [s for s, _ in scenes]
    raw_sizes, sync_sizes = [], []
    for (_stamp, cloud), (_s, scene) in zip(clouds, scenes, strict=True):
        layout = np.dtype(
            {
                "names": [f.name for f in cloud.fields],
                "formats": [{8: "<f8", 5: "<u4", 1: "u1"}[f.type] for f in cloud.fields],
                "offsets": [f.offset for f in cloud.fields],
                "itemsize": cloud.point_stride,
            }
        )
        pts = np.frombuffer(cloud.data, dtype=layout)
        by_id = {e.id: e.spheres[0].pose.position.x for e in scene.entities}
        assert {agents[int(a)] for a in pts["agent"]} == set(by_id)
        for a, x in zip(pts["agent"], pts["x"], strict=True):
            assert x == pytest.approx(by_id[agents[int(a)]], abs=1e-3)
        robot = pts["agent"] == next(k for k, v in agents.items() if v.endswith("p1"))
        assert (pts["red"][robot] == 245).all() and (pts["blue"][~robot] == 245).all()
        sync_sizes.append(len(pts))
    for _s, cloud in msgs["/tracks"]:
        raw_sizes.append(len(cloud.data) // cloud.point_stride)
    assert max(raw_sizes) == 1  # the raw records are unsynchronised
    assert np.mean(sync_sizes) > 2.5


def test_goals_frame_and_metadata(log: Path) -> None:
    from mcap.reader import make_reader

    msgs = decode_all(log)
    [(_s, goals)] = msgs["/scene/goals"]
    assert [e.id for e in goals.entities] == ["goal/G1", "goal/G2"]
    assert [e.cylinders[0].size.x for e in goals.entities] == [1.0, 2.0]
    assert [e.texts[0].text for e in goals.entities] == ["goal G1", "goal G2"]
    [(_s, tf)] = msgs["/tf"]
    assert (tf.parent_frame_id, tf.child_frame_id, tf.rotation.w) == ("map", "world", 1.0)
    with open(log, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}["hsitool"]
    assert meta["clock"] == "relative" and meta["schema_version"] == "1"
    assert float(meta["sample_period_s"]) == pytest.approx(0.4)
    assert float(meta["sync_period_s"]) == pytest.approx(0.4)
    assert float(meta["sync_max_gap_s"]) == pytest.approx(2.0)


def test_viewer_channels_do_not_depend_on_batch_sizes(tmp_path: Path, log: Path) -> None:
    other = write(tmp_path / "b.mcap", rows(), batch_rows=1000)
    a, b = decode_all(log), decode_all(other)
    for topic in ("/tracks_sync", "/scene/agents", "/tracks"):
        assert [(s, m.SerializeToString()) for s, m in a[topic]] == [
            (s, m.SerializeToString()) for s, m in b[topic]
        ]


def test_file_stays_in_log_time_order(log: Path) -> None:
    from mcap.reader import make_reader

    from hsitool.ingest.mcapwalk import chunks_in_time_order

    with open(log, "rb") as fh:
        reader = make_reader(fh)
        stamps = [m.log_time for _s, _c, m in reader.iter_messages(log_time_order=False)]
        summary = reader.get_summary()
    assert stamps == sorted(stamps)
    assert summary is not None and chunks_in_time_order(summary.chunk_indexes)


def test_implausible_units_are_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Metre data read as millimetres: one line for the whole log, not one per agent."""
    table = rows()
    mm = table.set_column(3, "x", pa.compute.multiply(table["x"], 0.001))
    mm = mm.set_column(4, "y", pa.compute.multiply(mm["y"], 0.001))
    with caplog.at_level("WARNING", logger="hsitool.ingest.writer"):
        write(tmp_path / "ok.mcap", table, batch_rows=50)
        assert not caplog.records
        write(tmp_path / "mm.mcap", mm, batch_rows=50)
    [record] = caplog.records
    assert "seq.txt: implausible for people: median speed" in record.getMessage()
    assert "--units" in record.getMessage()
