"""Benchmark: MCAP message layout for agent states, one message per time step vs per sample.

Writes N agent-states (default 1 M: 20 agents x 50 000 steps at 100 Hz) both ways, zstd:

* ``per-step``: the schema-v1 layout, one ``foxglove.PointCloud`` per time step holding every
  agent (``TrackWriter``), read back with ``read_tracks``;
* ``per-sample``: one protobuf message per agent-sample (``AgentState``: t, id, x, y, z, vx, vy,
  heading), written with the same chunk writer (and, for reference, ``mcap.writer.Writer``),
  read back with the standard mcap reader and decoded message by message.

Prints write time, read time and file size for each.

    python bench/bench_layout.py --states 1000000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa


def make_tracks(states: int, agents: int = 20, seed: int = 0) -> pa.Table:
    rng = np.random.default_rng(seed)
    steps = states // agents
    t = np.repeat(np.arange(steps) / 100.0, agents)
    ids = np.tile(np.array([f"bench/run/agent_{i:03d}" for i in range(agents)]), steps)
    n = steps * agents
    return pa.table(
        {
            "t": t,
            "agent_id": ids,
            "kind": np.full(n, "human"),
            "x": np.cumsum(rng.normal(0, 0.01, n)),
            "y": np.cumsum(rng.normal(0, 0.01, n)),
            "z": np.full(n, 1.7),
            "vx": rng.normal(0, 1, n),
            "vy": rng.normal(0, 1, n),
            "heading": rng.uniform(-3.14, 3.14, n),
        }
    )


def state_message() -> Any:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fdp = descriptor_pb2.FileDescriptorProto(name="bench_state.proto", package="bench")
    msg = fdp.message_type.add(name="AgentState")
    t = descriptor_pb2.FieldDescriptorProto
    for i, (name, typ) in enumerate(
        [("t", t.TYPE_DOUBLE), ("id", t.TYPE_STRING)]
        + [(n, t.TYPE_DOUBLE) for n in ("x", "y", "z", "vx", "vy", "heading")],
        start=1,
    ):
        msg.field.add(name=name, number=i, type=typ, label=t.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    fd = pool.Add(fdp)
    return message_factory.GetMessageClass(fd.message_types_by_name["AgentState"])


def per_step(table: pa.Table, path: Path) -> tuple[float, float]:
    from hsitool.ingest import SourceInfo, TrackWriter, read_tracks

    start = time.perf_counter()
    with TrackWriter(path, SourceInfo("bench", "bench", "bench")) as w:
        for batch in table.to_batches(max_chunksize=65_536):
            w.write_batch(batch)
    write = time.perf_counter() - start
    start = time.perf_counter()
    n = sum(b.num_rows for b in read_tracks(path))
    read = time.perf_counter() - start
    assert n == table.num_rows
    return write, read


def per_sample(table: pa.Table, path: Path, library_writer: bool) -> tuple[float, float]:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    from hsitool.ingest.mcapfile import McapChunkWriter
    from hsitool.ingest.schema import file_descriptor_set

    cls = state_message()
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    start = time.perf_counter()
    with open(path, "wb") as fh:
        if library_writer:
            w: Any = Writer(fh, chunk_size=4 << 20, compression=CompressionType.ZSTD)
            w.start()
        else:
            w = McapChunkWriter(fh, chunk_size=4 << 20, compression="zstd", level=1)
        sid = w.register_schema("bench.AgentState", "protobuf", file_descriptor_set(cls))
        ch = w.register_channel("/states", "protobuf", sid, {})
        for i in range(table.num_rows):
            stamp = round(float(cols["t"][i]) * 1e6) * 1000
            data = cls(
                t=cols["t"][i],
                id=cols["agent_id"][i],
                x=cols["x"][i],
                y=cols["y"][i],
                z=cols["z"][i],
                vx=cols["vx"][i],
                vy=cols["vy"][i],
                heading=cols["heading"][i],
            ).SerializeToString()
            if library_writer:
                w.add_message(ch, log_time=stamp, data=data, publish_time=stamp)
            else:
                w.add_message(ch, stamp, data)
        w.finish()
    write = time.perf_counter() - start
    start = time.perf_counter()
    n = 0
    with open(path, "rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages(log_time_order=True):
            cls.FromString(m.data)
            n += 1
    read = time.perf_counter() - start
    assert n == table.num_rows
    return write, read


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=1_000_000)
    ap.add_argument("--skip-library", action="store_true", help="skip mcap.writer.Writer run")
    args = ap.parse_args()
    table = make_tracks(args.states)
    work = Path(tempfile.mkdtemp(prefix="bench_layout."))
    rows = []
    p = work / "step.mcap"
    rows.append(("per-step PointCloud (schema v1)", *per_step(table, p), p.stat().st_size))
    p = work / "sample.mcap"
    rows.append(
        ("per-sample protobuf, chunk writer", *per_sample(table, p, False), p.stat().st_size)
    )
    if not args.skip_library:
        p = work / "sample_lib.mcap"
        rows.append(
            ("per-sample protobuf, mcap Writer", *per_sample(table, p, True), p.stat().st_size)
        )
    print(f"{table.num_rows:,} agent-states, zstd")
    print(f"{'layout':<36} {'write s':>8} {'read s':>8} {'MB':>7}")
    for name, w, r, size in rows:
        print(f"{name:<36} {w:>8.2f} {r:>8.2f} {size / 1e6:>7.1f}")
    for f in work.iterdir():
        f.unlink()
    work.rmdir()


if __name__ == "__main__":
    main()
