"""/tracks payloads as packed agent states (ingest.points): the writer's layout sliced without
decoding, any other PointCloud layout decoded by field name and offset, bad ones named."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

from hsitool.errors import InputError
from hsitool.ingest.points import points_bytes, seconds, track_points
from hsitool.ingest.schema import POINT_DTYPE, pointcloud_template, varint


def _points(n: int) -> np.ndarray:
    pts = np.zeros(n, dtype=POINT_DTYPE)
    pts["x"] = np.arange(n) * 1.5
    pts["y"] = -np.arange(n) / 3
    pts["vx"] = np.nan
    pts["agent"] = np.arange(n) * 7
    return pts


def test_the_writers_layout_is_sliced_as_protobuf_decodes_it() -> None:
    _cls, template = pointcloud_template()
    pts = _points(300)  # a data length over one varint byte
    stamp = b"\x08\x0c\x10\xf4\x03"  # google.protobuf.Timestamp 12 s 500 ns
    # as TrackWriter writes it: the template, then timestamp (field 1) and data (field 6)
    data = template + b"\x0a" + varint(len(stamp)) + stamp + b"\x32" + varint(len(pts) * 56)
    data += pts.tobytes()
    decoded = PointCloud.FromString(data)
    assert (decoded.timestamp.seconds, decoded.timestamp.nanos) == (12, 500)
    n, raw = points_bytes(data)
    assert n == 300 and raw == pts.tobytes() == decoded.data


def test_another_layout_is_converted_by_field_name() -> None:
    """agent first, no z / vx / vy / heading, a 20-byte stride: z 0, the rest NaN."""
    f = PackedElementField
    fields = [
        f(name="agent", offset=0, type=f.UINT32),
        f(name="x", offset=4, type=f.FLOAT64),
        f(name="y", offset=12, type=f.FLOAT64),
    ]
    src = np.zeros(
        4,
        dtype=np.dtype(
            {
                "names": ["agent", "x", "y"],
                "formats": ["<u4", "<f8", "<f8"],
                "offsets": [0, 4, 12],
                "itemsize": 20,
            }
        ),
    )
    src["agent"], src["x"], src["y"] = [3, 1, 2, 0], [1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]
    data = PointCloud(point_stride=20, fields=fields, data=src.tobytes()).SerializeToString()
    n, raw = points_bytes(data)
    got = np.frombuffer(raw, dtype=POINT_DTYPE, count=n)
    assert n == 4 and got["agent"].tolist() == [3, 1, 2, 0] and got["y"].tolist() == [5, 6, 7, 8]
    assert (got["z"] == 0).all() and np.isnan(got["vx"]).all() and np.isnan(got["heading"]).all()


@pytest.mark.parametrize(
    "data",
    [
        b"\x0a\xff\xff garbage",
        PointCloud(point_stride=0).SerializeToString(),
        PointCloud(point_stride=8).SerializeToString(),
    ],
    ids=["undecodable", "stride 0", "no x / agent"],
)
def test_bad_payload_names_chunk_and_time(data: bytes) -> None:
    with pytest.raises(
        InputError, match=r"bad /tracks message \(in the chunk at byte 12, log time 5 ns\)"
    ):
        track_points("log.mcap", 5, data, 12)


def test_seconds_of_microsecond_stamps_are_the_decimal_times() -> None:
    assert seconds(1_352_913_600_123_000_000) == 1352913600.123
    assert seconds(1_500_000_001) == 1.500000001
