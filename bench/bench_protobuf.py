"""Benchmark: hand-encoded /tracks PointCloud messages against protobuf's message classes.

The writer builds each ``/tracks`` message from a serialized template (frame, pose, layout) plus
a hand-encoded timestamp and data field; the reader slices the points out of that layout by
hand. This compares both with the ``foxglove_schemas_protobuf`` PointCloud class (protobuf's
upb runtime): encoding N messages of P agents, checking the bytes are identical, and decoding
them back. Prints times, ratios and the load average.

    python bench/bench_protobuf.py --frames 100000 --agents 22
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--agents", type=int, default=22)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    from hsitool.ingest.points import points_bytes as _points_bytes
    from hsitool.ingest.schema import POINT_DTYPE, pointcloud_template, varint, varint_cached

    _cls, template = pointcloud_template()
    proto = PointCloud.FromString(template)
    rng = np.random.default_rng(0)
    pts = np.zeros(args.agents, dtype=POINT_DTYPE)
    for name in ("x", "y", "vx", "vy"):
        pts[name] = rng.normal(size=args.agents)
    data = pts.tobytes()
    stamps = (1_351_651_200_000_000_000 + np.arange(args.frames) * 33_000_000).tolist()

    def hand() -> list[bytes]:
        out = []
        join = b"".join
        for stamp in stamps:
            sec, nsec = divmod(stamp, 1_000_000_000)
            ts = b"\x08" + varint(sec) + (b"\x10" + varint(nsec) if nsec else b"")
            out.append(
                join(
                    (
                        template,
                        b"\x0a",
                        varint_cached(len(ts)),
                        ts,
                        b"\x32",
                        varint_cached(len(data)),
                        data,
                    )
                )
            )
        return out

    def library() -> list[bytes]:
        out = []
        msg = PointCloud()
        for stamp in stamps:
            msg.CopyFrom(proto)
            msg.timestamp.FromNanoseconds(stamp)
            msg.data = data
            out.append(msg.SerializeToString())
        return out

    def hand_decode(msgs: list[bytes]) -> int:
        return sum(_points_bytes(m)[0] for m in msgs)

    def library_decode(msgs: list[bytes]) -> int:
        stride = POINT_DTYPE.itemsize
        return sum(len(PointCloud.FromString(m).data) // stride for m in msgs)

    best: dict[str, float] = {}
    results: dict[str, object] = {}
    for _ in range(args.repeat):
        for name, fn in (("encode hand", hand), ("encode protobuf class", library)):
            t0 = time.perf_counter()
            results[name] = fn()
            best[name] = min(best.get(name, float("inf")), time.perf_counter() - t0)
        msgs = results["encode hand"]
        assert isinstance(msgs, list)
        for name, dec in (("decode hand", hand_decode), ("decode protobuf class", library_decode)):
            t0 = time.perf_counter()
            results[name] = dec(msgs)
            best[name] = min(best.get(name, float("inf")), time.perf_counter() - t0)
    identical = results["encode hand"] == results["encode protobuf class"]
    print(f"{args.frames} messages of {args.agents} agents; byte-identical: {identical}")
    for name, secs in best.items():
        print(f"{name:24s} {secs:7.3f} s  ({1e6 * secs / args.frames:.2f} us/message)")
    for what in ("encode", "decode"):
        ratio = best[f"{what} protobuf class"] / best[f"{what} hand"]
        print(f"{what}: protobuf class / hand = {ratio:.2f}x")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
