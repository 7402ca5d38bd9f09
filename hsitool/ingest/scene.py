"""Viewer-facing messages of a log: Foxglove scene entities, the synchronous point cloud and
the fixed frame's transform.

* ``/tracks_sync`` (``foxglove.PointCloud``): one message per grid step of
  :class:`~hsitool.ingest.sync.SyncGrid` with every live agent: packed ``x, y, z`` (float64),
  ``agent`` (uint32) and ``red, green, blue, alpha`` (uint8, by kind). Rerun 0.41's MCAP importer
  draws it as coloured ``Points3D``, Foxglove as a point cloud.
* ``/scene/agents`` (``foxglove.SceneUpdate``): the same steps as one entity per live agent, id
  = the agent id, an ellipsoid of a person's size and a text label (the short name), metadata
  ``kind``; agents that left since the previous step are deleted by id.
* ``/scene/goals`` (``foxglove.SceneUpdate``): one message at the log's start, a flat disc of
  the goal's radius and a label per goal.
* ``/tf`` (``foxglove.FrameTransform``): one identity transform ``map`` -> ``world`` at the start,
  so the fixed frame exists in both viewers' transform trees.

Messages are encoded without building protobuf objects per agent: each agent's entity is
serialized once with placeholder coordinates, and each step copies it and writes the
coordinates in place (the doubles are fixed-size, so lengths never change).
"""

from __future__ import annotations

import functools
import struct
from typing import TYPE_CHECKING, Any

import numpy as np

from hsitool.ingest.schema import (
    FRAME_ID,
    GOALS_SCENE_TOPIC,
    SCENE_TOPIC,
    SYNC_TOPIC,
    TF_TOPIC,
    varint,
)
from hsitool.ingest.sync import SyncGrid, SyncStep

if TYPE_CHECKING:
    from collections.abc import Callable

    AddMessage = Callable[[int, int, bytes], None]

__all__ = [
    "KIND_RGBA",
    "SYNC_DTYPE",
    "SceneEncoder",
    "ViewerChannels",
    "clock_kind",
    "frame_transform",
    "goals_scene",
    "sync_pointcloud_template",
    "timestamp_field",
    "viewer_topics",
]

#: Packed layout of a ``/tracks_sync`` point: 32-byte stride.
SYNC_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "agent", "red", "green", "blue", "alpha"],
        "formats": ["<f8", "<f8", "<f8", "<u4", "u1", "u1", "u1", "u1"],
        "offsets": [0, 8, 16, 24, 28, 29, 30, 31],
        "itemsize": 32,
    }
)

#: Colours by agent kind (RGBA 0-255): people blue, robots orange, objects grey.
KIND_RGBA = {
    "human": (66, 135, 245, 255),
    "robot": (245, 130, 32, 255),
    "object": (150, 150, 150, 255),
}
PERSON_DIAMETER_M = 0.5
PERSON_HEIGHT_M = 1.7
_LABEL_Z_M = 2.0
_SCENE_GRID = 1024.0
_GROUP_ROWS = 2048  # entities encoded together (a ~0.6 MB byte matrix)
_XYZ = struct.Struct("<dBdBd")  # x, tag of y, y, tag of z, z inside a Vector3
_PLACEHOLDER = (1.25, 2.5, 3.75)  # non-zero: proto3 writes every coordinate


def timestamp_field(stamp: int, number: int = 1) -> bytes:
    """A ``google.protobuf.Timestamp`` field ``number`` of log time ``stamp`` [ns]."""
    sec, nsec = divmod(stamp, 1_000_000_000)
    body = (b"\x08" + varint(sec) if sec else b"") + (b"\x10" + varint(nsec) if nsec else b"")
    return bytes([number << 3 | 2]) + varint(len(body)) + body


@functools.cache
def sync_pointcloud_template() -> tuple[Any, bytes]:
    """(PointCloud class, serialized fixed part of every ``/tracks_sync`` message)."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    types = {"<f8": PackedElementField.FLOAT64, "<u4": PackedElementField.UINT32}
    layout: Any = SYNC_DTYPE.fields
    fields = [
        PackedElementField(
            name=name,
            offset=layout[name][1],
            type=types.get(layout[name][0].str, PackedElementField.UINT8),
        )
        for name in SYNC_DTYPE.names or ()
    ]
    msg = PointCloud(frame_id=FRAME_ID, point_stride=SYNC_DTYPE.itemsize, fields=fields)
    msg.pose.orientation.w = 1.0
    return PointCloud, msg.SerializeToString()


def _entity_template(
    entity_id: str, label: str, meta: dict[str, str], rgba: tuple[int, ...]
) -> tuple[bytes, list[int]]:
    """Serialized ``SceneEntity`` (no timestamp) and the byte offsets of its coordinates."""
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity

    e = SceneEntity(frame_id=FRAME_ID, id=entity_id)
    for k, v in meta.items():
        e.metadata.add(key=k, value=v)
    body = e.spheres.add()  # an ellipsoid of a person's size (a sphere needs no scales)
    body.pose.position.x, body.pose.position.y, body.pose.position.z = _PLACEHOLDER
    body.pose.orientation.w = 1.0
    r, g, b, a = (c / 255 for c in rgba)
    body.color.r, body.color.g, body.color.b, body.color.a = r, g, b, a
    body.size.x = body.size.y = PERSON_DIAMETER_M
    body.size.z = PERSON_HEIGHT_M
    text = e.texts.add(text=label, billboard=True, font_size=14.0, scale_invariant=True)
    text.pose.position.x, text.pose.position.y, text.pose.position.z = _PLACEHOLDER
    text.pose.orientation.w = 1.0
    text.color.r = text.color.g = text.color.b = text.color.a = 1.0
    data = e.SerializeToString()
    needle = _XYZ.pack(*_PLACEHOLDER[:1], 0x11, _PLACEHOLDER[1], 0x19, _PLACEHOLDER[2])
    offsets, at = [], data.find(needle)
    while at >= 0:
        offsets.append(at)
        at = data.find(needle, at + 1)
    assert len(offsets) == 2, "placeholder coordinates must occur once per primitive"
    return data, offsets


class SceneEncoder:
    """``/scene/agents`` messages: one entity per live agent, deletions of agents that left.

    ``ids`` and ``kinds`` are the writer's agent registry (index -> id / kind), read when an
    agent first appears on a step. :meth:`encode` builds the messages of many steps at once:
    every entity is a row of a byte matrix (its agent's template, the step's timestamp, the
    coordinates written in place), compacted by a mask (no Python loop per entity).
    """

    def __init__(self, ids: list[str], kinds: list[str]) -> None:
        self._ids = ids
        self._kinds = kinds
        self._pool = np.zeros(0, dtype=np.uint8)
        self._start = np.zeros(0, dtype=np.int64)  # per agent: template offset in _pool
        self._len = np.zeros(0, dtype=np.int64)
        self._off = np.zeros((0, 2), dtype=np.int64)  # per agent: coordinate offsets
        self._live: set[int] = set()
        self._pad: np.ndarray | None = None

    def _padded(self) -> np.ndarray:
        """The templates as rows of a matrix padded to the longest (rebuilt when agents come)."""
        if self._pad is None or len(self._pad) != len(self._start):
            width = int(self._len.max())
            pad = np.zeros((len(self._start), width), dtype=np.uint8)
            for i, (a, n) in enumerate(zip(self._start.tolist(), self._len.tolist(), strict=True)):
                pad[i, :n] = self._pool[a : a + n]
            self._pad = pad
        return self._pad

    def _templates(self, upto: int) -> None:
        """Serialize the templates of agents ``len(self._start) .. upto - 1``."""
        n0 = len(self._start)
        if upto <= n0:
            return
        blobs, starts, lens, offs = [], [], [], []
        at = len(self._pool)
        for agent in range(n0, upto):
            agent_id, kind = self._ids[agent], self._kinds[agent]
            data, (o1, o2) = _entity_template(
                agent_id,
                agent_id.rsplit("/", 1)[-1],
                {"kind": kind},
                KIND_RGBA.get(kind, KIND_RGBA["object"]),
            )
            blobs.append(data)
            starts.append(at)
            lens.append(len(data))
            offs.append((o1, o2))
            at += len(data)
        self._pool = np.concatenate([self._pool, np.frombuffer(b"".join(blobs), np.uint8)])
        self._start = np.r_[self._start, starts].astype(np.int64)
        self._len = np.r_[self._len, lens].astype(np.int64)
        self._off = np.concatenate([self._off, np.array(offs, dtype=np.int64)])

    def encode(self, steps: list[SyncStep], ts_list: list[bytes]) -> list[bytes]:
        """One serialized ``SceneUpdate`` per step (``ts_list``: their timestamp fields), built
        in groups of about :data:`_GROUP_ROWS` entities (the byte matrix stays in cache)."""
        out: list[bytes] = []
        i = 0
        while i < len(steps):
            j, rows = i, 0
            while j < len(steps) and (rows == 0 or rows + len(steps[j].agent) <= _GROUP_ROWS):
                rows += len(steps[j].agent)
                j += 1
            out += self._encode(steps[i:j], ts_list[i:j])
            i = j
        return out

    def _encode(self, steps: list[SyncStep], ts_list: list[bytes]) -> list[bytes]:
        if not steps:
            return []
        agents = np.concatenate([st.agent for st in steps]).astype(np.int64)
        if not len(agents):
            return [self._deletions(st, ts) for st, ts in zip(steps, ts_list, strict=True)]
        self._templates(int(agents.max()) + 1)
        counts = np.array([len(st.agent) for st in steps])
        step_of = np.repeat(np.arange(len(steps)), counts)
        ts_len = np.array([len(t) for t in ts_list], dtype=np.int64)
        body = ts_len[step_of] + self._len[agents]  # entity length
        if len(body) and body.max() >= 1 << 14:
            raise ValueError("scene entity longer than 16 KiB (agent id too long)")
        vlen = np.where(body < 128, 1, 2)
        # one row per entity: [tag, length varint (1-2 bytes)] [timestamp] [template], each
        # region padded to its widest; the mask of valid bytes compacts the rows (C speed)
        ts_w, tpl_w = int(ts_len.max()), int(self._len.max())
        ts_pad = np.zeros((len(steps), ts_w), dtype=np.uint8)
        for i, t in enumerate(ts_list):
            ts_pad[i, : len(t)] = np.frombuffer(t, np.uint8)
        rows = np.empty((len(agents), 3 + ts_w + tpl_w), dtype=np.uint8)
        rows[:, 0] = 0x12  # SceneUpdate.entities
        rows[:, 1] = np.where(body < 128, body, (body & 0x7F) | 0x80)
        rows[:, 2] = body >> 7
        rows[:, 3 : 3 + ts_w] = ts_pad[step_of]
        rows[:, 3 + ts_w :] = self._padded()[agents]
        self._place(rows, np.concatenate([st.xyz for st in steps]), agents, 3 + ts_w)
        valid = np.concatenate(
            [
                np.arange(3) < (1 + vlen)[:, None],
                np.arange(ts_w) < ts_len[step_of][:, None],
                np.arange(tpl_w) < self._len[agents][:, None],
            ],
            axis=1,
        )
        out = rows[valid]
        row_end = np.cumsum(1 + vlen + body)
        row_start = row_end - (1 + vlen + body)
        bounds = np.r_[0, np.cumsum(counts)].tolist()
        starts, ends = row_start.tolist(), row_end.tolist()
        blob = out.tobytes()
        msgs = []
        for i, st in enumerate(steps):
            b0, b1 = bounds[i], bounds[i + 1]
            entities = blob[starts[b0] : ends[b1 - 1]] if b1 > b0 else b""
            msgs.append(self._deletions(st, ts_list[i]) + entities)
        return msgs

    def _place(self, rows: np.ndarray, xyz: np.ndarray, agents: np.ndarray, start: int) -> None:
        """Write the cube's and the label's positions into the entity rows (templates at
        column ``start``), on a 1/1024 m (~1 mm) grid: short mantissas, a third smaller after
        zstd."""
        xyz = np.round(xyz * _SCENE_GRID) / _SCENE_GRID + 0.0
        r = np.arange(len(agents))[:, None]
        for slot, dz in ((0, PERSON_HEIGHT_M / 2), (1, _LABEL_Z_M)):
            base = start + self._off[agents, slot]
            for axis, shift in ((0, 0), (1, 9), (2, 18)):
                vals = xyz[:, axis] + (dz if axis == 2 else 0.0)
                raw = vals.astype("<f8").view(np.uint8).reshape(-1, 8)
                rows[r, (base + shift)[:, None] + np.arange(8)] = raw

    def _deletions(self, step: SyncStep, ts: bytes) -> bytes:
        """Deletions (by id, type MATCHING_ID = 0) of the agents that left before ``step``."""
        now = set(step.agent.tolist())
        gone = self._live - now
        self._live = now
        parts = []
        for agent in sorted(gone):
            deletion = ts + b"\x1a" + _str(self._ids[agent])
            parts.append(b"\x0a" + varint(len(deletion)) + deletion)
        return b"".join(parts)


def _str(text: str) -> bytes:
    raw = text.encode("utf-8")
    return varint(len(raw)) + raw


def goals_scene(stamp: int, goals: list[dict[str, Any]]) -> bytes:
    """``/scene/goals``: a flat disc of radius ``radius`` and a label per goal."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    msg = SceneUpdate()
    for g in goals:
        e = msg.entities.add(frame_id=FRAME_ID, id=f"goal/{g['goal_id']}")
        e.timestamp.FromNanoseconds(stamp)
        e.metadata.add(key="radius_m", value=repr(float(g["radius"])))
        disc = e.cylinders.add()
        disc.pose.position.x, disc.pose.position.y = float(g["x"]), float(g["y"])
        disc.pose.orientation.w = 1.0
        disc.size.x = disc.size.y = max(2 * float(g["radius"]), 0.1)
        disc.size.z = 0.02
        disc.bottom_scale = disc.top_scale = 1.0
        disc.color.r, disc.color.g, disc.color.b, disc.color.a = 0.2, 0.8, 0.3, 0.5
        text = e.texts.add(text=f"goal {g['goal_id']}", billboard=True, font_size=14.0)
        text.scale_invariant = True
        text.pose.position.x, text.pose.position.y = float(g["x"]), float(g["y"])
        text.pose.position.z = 0.3
        text.pose.orientation.w = 1.0
        text.color.r, text.color.g, text.color.b, text.color.a = 0.2, 0.9, 0.3, 1.0
    return bytes(msg.SerializeToString())


def frame_transform(stamp: int, parent: str = "map") -> bytes:
    """``/tf``: identity transform ``parent`` -> the fixed frame."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

    msg = FrameTransform(parent_frame_id=parent, child_frame_id=FRAME_ID)
    msg.timestamp.FromNanoseconds(stamp)
    msg.rotation.w = 1.0
    return bytes(msg.SerializeToString())


def sync_points(agents: np.ndarray, xyz: np.ndarray, kinds: list[str]) -> np.ndarray:
    """Packed ``/tracks_sync`` points of one step."""
    pts = np.zeros(len(agents), dtype=SYNC_DTYPE)
    pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pts["agent"] = agents
    if len(agents):
        table = np.array([KIND_RGBA.get(k, KIND_RGBA["object"]) for k in kinds], dtype=np.uint8)
        rgba = table[agents]
        for i, name in enumerate(("red", "green", "blue", "alpha")):
            pts[name] = rgba[:, i]
    return pts


#: Times below this [s] (2000-01-01 as unix time) are a clock relative to the run's start.
_UNIX_FROM_S = 946_684_800.0


def clock_kind(t_start: float | None) -> str:
    """``unix`` for unix times, ``relative`` for seconds from the start of a run (Rerun and
    Foxglove still show both as dates: 1970-01-01 for a relative clock)."""
    return "unix" if t_start is not None and t_start >= _UNIX_FROM_S else "relative"


def viewer_topics() -> list[tuple[str, Any]]:
    """(topic, protobuf class) of the viewer channels, registered after the data channels."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    return [
        (SYNC_TOPIC, PointCloud),
        (SCENE_TOPIC, SceneUpdate),
        (GOALS_SCENE_TOPIC, SceneUpdate),
        (TF_TOPIC, FrameTransform),
    ]


class ViewerChannels:
    """The writer's viewer channels: the synchronous grid, its messages, and a queue that holds
    the data messages back until the grid steps before them are final (the file stays in
    log-time order: chunks never overlap in time)."""

    def __init__(self, channels: dict[str, int], ids: list[str], kinds: list[str]) -> None:
        self._ch = channels
        self._kinds = kinds
        self.grid = SyncGrid()
        self._scene = SceneEncoder(ids, kinds)
        _cls, self._template = sync_pointcloud_template()
        self._queue: list[tuple[int, int, bytes]] = []  # (log time, channel, data)
        self._ready: list[tuple[int, int, bytes]] = []
        self.steps = 0
        self.states = 0

    def queue_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        self._queue.append((log_time, channel_id, data))

    def write_static(self, add: AddMessage, stamp: int, goals: list[dict[str, Any]]) -> None:
        add(self._ch[TF_TOPIC], stamp, frame_transform(stamp))
        if goals:
            add(self._ch[GOALS_SCENE_TOPIC], stamp, goals_scene(stamp, goals))

    def feed(self, stamps: np.ndarray, agents: np.ndarray, xyz: np.ndarray) -> None:
        self._steps(self.grid.feed(stamps, agents, xyz))

    def _steps(self, steps: list[SyncStep]) -> None:
        if not steps:
            return
        sync_ch, scene_ch = self._ch[SYNC_TOPIC], self._ch[SCENE_TOPIC]
        agents = np.concatenate([st.agent for st in steps])
        xyz = np.concatenate([st.xyz for st in steps])
        raw = memoryview(sync_points(agents, xyz, self._kinds).tobytes())
        stride = SYNC_DTYPE.itemsize
        at = 0
        ts_list = [timestamp_field(st.stamp) for st in steps]
        scenes = self._scene.encode(steps, ts_list)
        for st, ts, scene in zip(steps, ts_list, scenes, strict=True):
            data = raw[at * stride : (at + len(st.agent)) * stride]
            at += len(st.agent)
            cloud = b"".join((self._template, ts, b"\x32", varint(len(data)), data))
            self._ready.append((st.stamp, sync_ch, cloud))
            self._ready.append((st.stamp, scene_ch, scene))
        self.states += len(agents)
        self.steps += len(steps)

    def drain(self, add: AddMessage, final: bool = False) -> None:
        """Write the queued messages up to the grid's horizon, merged with the grid steps."""
        horizon = None if final else self.grid.horizon
        if horizon is None and not final:
            return
        queue, ready = self._queue, self._ready
        i = j = 0
        while i < len(queue) and (final or queue[i][0] <= horizon):  # type: ignore[operator]
            while j < len(ready) and ready[j][0] < queue[i][0]:
                stamp, ch, data = ready[j]
                add(ch, stamp, data)
                j += 1
            stamp, ch, data = queue[i]
            add(ch, stamp, data)
            i += 1
        for stamp, ch, data in ready[j:]:
            add(ch, stamp, data)
        del queue[:i]
        ready.clear()

    def finish(self, add: AddMessage) -> dict[str, str]:
        """Write the last steps and everything queued; the metadata keys of the grid."""
        self._steps(self.grid.finish())
        self.drain(add, final=True)
        g = self.grid
        meta = {"sync_steps": str(self.steps), "sync_states": str(self.states)}
        if g.period_s is not None:
            meta["sync_period_s"] = repr(g.period_s)
            meta["sync_max_gap_s"] = repr(g.max_gap_s)
            meta["sample_period_s"] = repr(g.sample_period_s)
        return meta

    def units_warning(self, source: str, extent_m: float) -> str | None:
        """A one-line doubt about the units, or None: people walk at 0.5-2 m/s in rooms of a few
        metres to a few hundred; a median speed 20x off or a scene under half a metre across
        means the --units (or the --time-scale) are likely wrong."""
        speed = self.grid.median_speed
        odd_speed = speed is not None and not 0.05 <= speed <= 20.0
        tiny = len(self._kinds) > 1 and extent_m < 0.5
        if not (odd_speed or tiny):
            return None
        said = f"median speed {speed:.3g} m/s, " if speed is not None else ""
        return (
            f"{source}: implausible for people: {said}scene {extent_m:.3g} m across; "
            "are --units (m, cm, mm) and the time scale right?"
        )
