"""The payloads of ``/tracks`` messages (``foxglove.PointCloud``) as packed agent states.

Every reader of a log (:mod:`hsitool.ingest.reader`, :mod:`hsitool.ingest.follow`,
:mod:`hsitool.ingest.recover`) turns a message into ``(number of points, bytes in``
:data:`~hsitool.ingest.schema.POINT_DTYPE` ``)`` here: the writer's own layout is sliced out
of the protobuf bytes without decoding them, any other layout is decoded and converted by field
name and offset (the schema's versioning rule).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from hsitool.errors import InputError
from hsitool.ingest.schema import POINT_DTYPE

__all__ = ["points_bytes", "seconds", "track_points", "where"]


#: foxglove PackedElementField.NumericType -> numpy type
_FIELD_TYPES = {1: "u1", 2: "i1", 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}
_POINT_FIELDS: Any = POINT_DTYPE.fields
_STANDARD = tuple(
    (name, int(_POINT_FIELDS[name][1]), 5 if name == "agent" else 8)
    for name in POINT_DTYPE.names or ()
)


@functools.lru_cache(maxsize=64)
def _layout(stride: int, fields: tuple[tuple[str, int, int], ...]) -> np.dtype[Any] | None:
    """numpy dtype of a PointCloud layout; None when it is the standard :data:`POINT_DTYPE`."""
    if stride == POINT_DTYPE.itemsize and fields == _STANDARD:
        return None
    known = [(n, o, _FIELD_TYPES[t]) for n, o, t in fields if t in _FIELD_TYPES]
    if not any(n == "x" for n, _o, _t in known) or not any(n == "agent" for n, _o, _t in known):
        raise ValueError(f"PointCloud without x / agent fields: {fields}")
    return np.dtype(
        {
            "names": [n for n, _o, _t in known],
            "formats": [t for _n, _o, t in known],
            "offsets": [o for _n, o, _t in known],
            "itemsize": stride,
        }
    )


@functools.cache
def _standard_prefix() -> bytes:
    from hsitool.ingest.schema import pointcloud_template

    return pointcloud_template()[1]


def points_bytes(data: bytes) -> tuple[int, bytes]:
    """(number of points, packed bytes in :data:`POINT_DTYPE`) of one /tracks payload."""
    return _sliced(data) or _decoded(data)


def _sliced(data: bytes) -> tuple[int, bytes] | None:
    """TrackWriter's layout (the template, then timestamp and data: fields 1 and 6) sliced
    out without decoding; None for any other layout."""
    prefix = _standard_prefix()
    if not data.startswith(prefix):
        return None
    pos = len(prefix)
    if data[pos] != 0x0A or data[pos + 1] >= 0x80:
        return None
    pos += 2 + data[pos + 1]
    if data[pos] != 0x32:
        return None
    length, shift, pos = 0, 0, pos + 1
    while True:
        byte = data[pos]
        length |= (byte & 0x7F) << shift
        pos += 1
        if byte < 0x80:
            break
        shift += 7
    if pos + length != len(data) or length % POINT_DTYPE.itemsize:
        return None
    return length // POINT_DTYPE.itemsize, data[pos:]


def _decoded(data: bytes) -> tuple[int, bytes]:
    """Any PointCloud layout, decoded and converted by field name and offset."""
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    m = PointCloud.FromString(data)
    stride = m.point_stride
    if stride <= 0:
        raise ValueError("point_stride is 0")
    layout = _layout(stride, tuple((f.name, f.offset, f.type) for f in m.fields))
    n = len(m.data) // stride
    if layout is None:
        return n, m.data
    src = np.frombuffer(m.data, dtype=layout, count=n)
    out = np.zeros(n, dtype=POINT_DTYPE)
    for name in POINT_DTYPE.names or ():
        if name in (layout.names or ()):
            out[name] = src[name]
        elif name != "agent":
            out[name] = 0.0 if name == "z" else np.nan
    return n, out.tobytes()


def seconds(stamp: int) -> float:
    """A log time [ns] in seconds: microsecond stamps (the writer's rounding) convert exactly
    (µs / 1e6 is the double nearest the decimal time, as the source's text parsed)."""
    return (stamp // 1000) / 1e6 if stamp % 1000 == 0 else stamp / 1e9


def where(stamp: int, offset: int) -> str:
    """``(in the chunk at byte N, log time T ns)`` for error lines (``offset`` -1: unknown)."""
    at = f"in the chunk at byte {offset}, " if offset >= 0 else ""
    return f"({at}log time {stamp} ns)"


def track_points(path: str | Path, stamp: int, data: bytes, offset: int) -> tuple[int, bytes]:
    """:func:`points_bytes` of one /tracks message; a bad one is an :class:`InputError`
    naming the chunk and the log time."""
    try:
        return points_bytes(data)
    except Exception as err:  # protobuf DecodeError and layout errors
        raise InputError(path, f"bad /tracks message {where(stamp, offset)} ({err})") from err
