"""ROS recordings (ROS 1 ``.bag``, ROS 2 bag folders with sqlite3 or mcap storage, single ROS 2
``.mcap`` files) to common-schema MCAP, with rosbags' ``AnyReader`` (no ROS install needed: the
bags carry their message definitions).

Topics are chosen by message type (:mod:`hsitool.ingest.ros_people`): person topics give agents
of kind human, one robot source (Odometry, the tf chain fixed frame -> ``--robot-frame``, a
PoseWithCovarianceStamped such as amcl_pose, a PoseStamped) gives the agent ``robot``, goal
topics (move_base_simple/goal, goal_pose) give ``/goals``. Every position, velocity and heading
is transformed into one fixed frame through /tf and /tf_static at the message's header stamp
(:mod:`hsitool.ingest.ros_tf`).

Streaming: two passes over the bag. The first reads only the tf and goal connections (small) and
builds the transform buffer and the goal set (goals are written at the log's start); the second
reads the person and robot connections in time order. Header stamps are not strictly ordered
across topics (tracker latency), so rows wait in a reorder buffer of ``REORDER_S`` seconds of
stamps before they are written; a row older than that is dropped and counted
(``stamp_out_of_order``), as is a state without a transform at its stamp (``no_tf_at_stamp``)
or with a non-finite position.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from hsitool.errors import HsiError, IngestError, InputError
from hsitool.ingest.common import AgentIds, ConvertContext, id_part
from hsitool.ingest.params import RosIngest
from hsitool.ingest.ros_frames import FixedFrame, Seen
from hsitool.ingest.ros_people import (
    GOAL_TYPES,
    Observed,
    Topic,
    TopicPlan,
    extract,
    plan_topics,
    stamp_of,
    topic_notes,
)
from hsitool.ingest.ros_tf import FrameTrack, TfBuffer, TfInvalid, TfMissing
from hsitool.ingest.writer import SourceInfo, TrackWriter, WriteSummary

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

__all__ = [
    "REORDER_S",
    "ROBOT_FRAMES",
    "bag_kind",
    "convert_ros",
    "is_ros_bag",
    "looks_like_ros",
]

log = logging.getLogger(__name__)

#: seconds of header stamps a row may arrive late (tracker latency) and still be written in order
REORDER_S = 2.0
#: messages transformed together (one vectorised tf lookup per frame); the output is the same
BLOCK_MESSAGES = 512
#: buffered rows that trigger writing what is safely behind the reorder window
FLUSH_ROWS = 4096
#: default robot base frames looked for in the tf tree
ROBOT_FRAMES = ("base_link", "base_footprint")
GOAL_RADIUS = 0.5


def is_ros_bag(path: Path) -> bool:
    """A ROS 1 ``.bag``, a ROS 2 bag folder (``metadata.yaml``) or a ``.mcap`` / ``.db3`` file."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in (".bag", ".mcap", ".db3")


def bag_kind(path: Path) -> str:
    """``ros1``, ``ros2-folder`` or ``ros2-file``; an InputError for anything else."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError(path, "not a ROS 2 bag folder (no metadata.yaml)")
        return "ros2-folder"
    if not path.is_file():
        raise InputError(path, "no such file or folder")
    if path.suffix == ".bag":
        return "ros1"
    if path.suffix in (".mcap", ".db3"):
        return "ros2-file"
    with open(path, "rb") as fh:
        head = fh.read(13)
    if head.startswith(b"#ROSBAG V2.0"):
        raise InputError(path, "a ROS 1 bag must be named *.bag for the reader (rename it)")
    raise InputError(path, "not a ROS bag (expected *.bag, *.mcap, *.db3 or a ROS 2 bag folder)")


def looks_like_ros(path: Path) -> bool:
    """A ROS 1 bag, a ROS 2 bag folder or an MCAP file of the ``ros1`` / ``ros2`` profile."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError:
        return False
    if head.startswith(b"#ROSBAG"):
        return True
    # MCAP: magic (8 bytes), Header record (opcode 0x01, u64 length, profile: u32 length + text)
    if not head.startswith(b"\x89MCAP") or len(head) < 21 or head[8] != 1:
        return False
    size = int.from_bytes(head[17:21], "little")
    return head[21 : 21 + size] in (b"ros1", b"ros2")


@contextmanager
def _open(src: Path) -> Iterator[AnyReader]:
    from rosbags.highlevel import AnyReader

    bag_kind(src)
    try:
        reader = AnyReader([src])
        reader.open()
    except HsiError:
        raise
    except Exception as err:  # rosbags raises its own errors and OSError/KeyError/struct.error
        hint = ""
        if src.suffix == ".bag" and "index" in str(err).lower():
            hint = " (an unfinished ROS 1 recording can be repaired with `rosbag reindex`)"
        raise InputError(src, f"not a readable ROS bag: {_why(err)}{hint}") from err
    try:
        yield reader
    finally:
        reader.close()


def _why(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) < 200 else text[:197] + "..."


def _messages(src: Path, reader: AnyReader, topics: Sequence[Topic]) -> Iterator[Any]:
    """(topic, receive time [s], connection, raw bytes) in time order; rosbags' errors become
    InputErrors."""
    conns = [c for t in topics for c in t.connections]
    if not conns:  # an empty list would mean every connection to rosbags
        return
    by_conn = {id(c): t for t in topics for c in t.connections}
    it = reader.messages(connections=conns)
    while True:
        try:
            conn, stamp_ns, raw = next(it)
        except StopIteration:
            return
        except Exception as err:
            raise InputError(src, f"corrupt or truncated bag: {_why(err)}") from err
        yield by_conn[id(conn)], stamp_ns * 1e-9, conn, raw


@dataclass
class _Rows:
    """Rows of agent states waiting for their stamp to be safely behind (reorder buffer).

    A row is late when its stamp is more than ``window`` seconds before the newest stamp added
    before it: it is dropped and counted (``stamp_out_of_order``). Rows are written once the
    newest stamp is ``window`` past them, so the output does not depend on ``flush_rows``.
    """

    writer: TrackWriter
    dataset: str
    run: str
    window: float = REORDER_S
    flush_rows: int = FLUSH_ROWS
    parts: list[dict[str, np.ndarray]] = field(default_factory=list)
    buffered: int = 0
    newest: float = -np.inf
    written: int = 0
    agent_ids: AgentIds = field(init=False)
    topics: str = "the bag"  # the topics the states come from, for error messages

    def __post_init__(self) -> None:
        self.agent_ids = AgentIds(self.writer.source.source_file, self.dataset, self.run, "name")

    def add(self, cols: dict[str, np.ndarray]) -> None:
        if not cols or not len(cols["t"]):
            return
        t = cols["t"]  # in message order: late against the newest stamp before each row
        before = np.maximum.accumulate(np.r_[self.newest, t[:-1]])
        late = t < before - self.window
        if late.any():
            self.writer.count_dropped("stamp_out_of_order", int(late.sum()))
            cols = {k: v[~late] for k, v in cols.items()}
            if not len(cols["t"]):
                return
        self.parts.append(cols)
        self.buffered += len(cols["t"])
        self.newest = max(self.newest, float(cols["t"].max()))
        if self.buffered >= self.flush_rows:
            self.flush(self.newest - self.window)

    def flush(self, until: float = np.inf) -> None:
        """Write the buffered rows stamped at or before ``until``, in time order."""
        if not self.parts:
            return
        cols = {k: np.concatenate([p[k] for p in self.parts]) for k in self.parts[0]}
        order = np.argsort(cols["t"], kind="stable")
        cols = {k: v[order] for k, v in cols.items()}
        cut = int(np.searchsorted(cols["t"], until, side="right"))
        out = {k: v[:cut] for k, v in cols.items()}
        rest = {k: v[cut:] for k, v in cols.items()}
        self.parts = [rest] if len(rest["t"]) else []
        self.buffered = len(rest["t"])
        if cut:
            self.written += cut
            names = pa.array(out.pop("name").tolist(), pa.string())
            kinds = pa.array(out.pop("kind").tolist(), pa.string())
            batch = {"t": out.pop("t"), "agent_id": self.agent_ids(names)}
            try:
                self.writer.write_batch(pa.RecordBatch.from_pydict({**batch, "kind": kinds, **out}))
            except IngestError as err:  # a state refused by the writer's checks: where from
                raise IngestError(f"{err} [read from {self.topics}]") from err


def _decode(src: Path, reader: AnyReader, conn: Any, raw: bytes, topic: Topic, on_bad: str) -> Any:
    """The message, or None when it does not decode and ``on_bad`` is ``skip``."""
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as err:
        if on_bad == "error":
            raise InputError(
                src, f"message does not decode ({topic.msgtype}): {_why(err)}", field=topic.name
            ) from err
        return None


def _tf_and_goals(
    src: Path, reader: AnyReader, plan: TopicPlan, on_bad: str
) -> tuple[TfBuffer, list[tuple[float, Observed]], int]:
    """First pass, over the tf and goal connections only: the tf buffer and the goal poses."""
    tf = TfBuffer()
    goals: list[tuple[float, Observed]] = []
    bad = 0
    for topic, recv_t, conn, raw in _messages(src, reader, [*plan.tf, *plan.goals]):
        msg = _decode(src, reader, conn, raw, topic, on_bad)
        if msg is None:
            bad += 1
        elif topic.role == "tf":
            static = topic.name.rstrip("/").endswith("tf_static")
            for edge in msg.transforms:
                tr, rot = edge.transform.translation, edge.transform.rotation
                t = stamp_of(edge) or recv_t
                try:
                    tf.add(
                        str(edge.header.frame_id),
                        str(edge.child_frame_id),
                        t,
                        (float(tr.x), float(tr.y), float(tr.z)),
                        (float(rot.x), float(rot.y), float(rot.z), float(rot.w)),
                        static=static,
                    )
                except TfInvalid as err:  # never applied to people rows
                    if on_bad != "skip":
                        raise InputError(
                            src,
                            f"topic {topic.name} at t = {t:.6f} s: {edge.header.frame_id} -> "
                            f"{edge.child_frame_id}: {err} (--on-bad skip drops such transforms)",
                        ) from err
                    bad += 1
        else:
            t = stamp_of(msg) or recv_t
            goals += [(t, obs) for obs in GOAL_TYPES[topic.msgtype](msg)]
    return tf, goals, bad


def _robot_tf_problem(tf: TfBuffer, frame: str, fixed: str | None) -> str:
    """Why the tf chain ``fixed -> frame`` cannot place the robot ("" when it can)."""
    if fixed is None:
        return f"tf has no map or odom frame above '{frame}'; choose --fixed-frame"
    try:
        tf.lookup_many(fixed, frame, np.zeros(0))
        FrameTrack(tf, frame)
    except TfMissing as err:
        return str(err)
    return ""


def _goal_table(
    goal_obs: list[tuple[float, Observed]], frames: FixedFrame, extra: pa.Table | None
) -> pa.Table | None:
    """The robot's goals in the fixed frame (``robot_goal_<k>``), after the ``--goals`` set."""
    from hsitool.ingest.schema import GOAL_SCHEMA

    ids: list[str] = []
    xy: list[tuple[float, float]] = []
    for t, obs in goal_obs:
        tf = frames.lookup(obs.frame, t)
        if tf is not None:
            p = tf.apply(obs.pos)[0]
            if xy and np.hypot(p[0] - xy[-1][0], p[1] - xy[-1][1]) < 1e-6:
                continue  # the same goal sent again
            ids.append(f"robot_goal_{len(ids) + 1}")
            xy.append((float(p[0]), float(p[1])))
    if not ids:
        return extra
    table = pa.table(
        {
            "goal_id": ids,
            "x": [p[0] for p in xy],
            "y": [p[1] for p in xy],
            "radius": [GOAL_RADIUS] * len(ids),
        },
        schema=GOAL_SCHEMA,
    )
    return table if extra is None else pa.concat_tables([extra.cast(GOAL_SCHEMA), table])


def convert_ros(src: Path, out: Path, ctx: ConvertContext, params: RosIngest) -> WriteSummary:
    """Convert the ROS recording ``src`` into a common-schema MCAP log at ``out``.

    ``params.people_topics`` replaces the person topics found by type; ``robot_topic`` the
    robot topic (else Odometry, then the tf chain to ``robot_frame`` (default base_link /
    base_footprint), then a PoseWithCovarianceStamped such as amcl_pose, then a PoseStamped);
    ``fixed_frame`` defaults to ``map`` when the tf tree has it, else ``odom``, else the first
    message's frame.
    """
    dataset = params.dataset
    run = params.run or (src.name if src.is_dir() else src.stem)
    if params.robot_topic is not None and params.robot_frame is not None:
        raise InputError(src, "--robot-frame and --robot-topic exclude each other")
    with _open(src) as reader:
        robot_topic = params.robot_topic if params.robot_frame is None else None
        plan = plan_topics(src, reader, params.people_topics, robot_topic)
        tf, goal_obs, bad_tf = _tf_and_goals(src, reader, plan, params.on_bad)
        fixed = _choose_frames(src, plan, tf, params)
        frames = FixedFrame(tf, fixed, src, on_bad=params.on_bad)
        goals = _goal_table(goal_obs, frames, ctx.goals)
        source = SourceInfo(dataset=dataset, source_file=src.name, converter="ros", run=run)
        # no checksum in ROS 1 payloads: an overwritten byte is caught by its step speed
        writer = TrackWriter(out, source, goals=goals, on_bad=params.on_bad, check_jumps=True)
        with writer:
            frames.writer = writer
            rows = _Rows(writer, dataset, run, flush_rows=FLUSH_ROWS)
            _stream(src, reader, plan, frames, rows, ctx)
            if rows.written == 0:
                dropped = ", ".join(f"{k} {v}" for k, v in sorted(frames.dropped.items()))
                raise InputError(src, f"no agent states written (dropped: {dropped or 'none'})")
            notes = [
                f"positions, velocities, headings: header frames -> '{frames.fixed}' through tf "
                "at each header stamp (translation interpolated, rotation slerp)",
                f"agent_id = {dataset}/{run}/<person id>; robot: {dataset}/{run}/robot",
            ]
            if frames.empty_frames:
                notes.append(f"{frames.empty_frames} messages without frame_id: fixed frame")
            if bad_tf:
                notes.append(f"{bad_tf} tf or goal messages did not decode (skipped)")
            source.conversions = "; ".join([*notes, *ctx.conversions])
            source.extra.update(topic_notes(plan, frames.fixed))
    return writer.summary


def _choose_frames(src: Path, plan: TopicPlan, tf: TfBuffer, params: RosIngest) -> str | None:
    """The robot's source (its topic, else the tf chain to its base frame: ``plan``) and the
    fixed frame: ``--fixed-frame``, else map or odom when the tf tree has them (else None: the
    first message's frame)."""
    robot_frame = params.robot_frame
    if robot_frame is not None:
        if plan.robot is not None:
            plan.robot.role = ""
        plan.robot = None
    if plan.robot is None:
        plan.robot_frame = robot_frame or next((f for f in ROBOT_FRAMES if tf.has_frame(f)), None)
    if plan.robot_frame is not None and not tf.has_frame(plan.robot_frame):
        raise InputError(src, f"--robot-frame {plan.robot_frame}: not in the tf tree")
    fixed = params.fixed_frame or next((f for f in ("map", "odom") if tf.has_frame(f)), None)
    if plan.robot_frame is not None and robot_frame is None:  # a default: may not apply
        _check_default_robot_frame(src, plan, tf, fixed)
    return fixed


def _check_default_robot_frame(src: Path, plan: TopicPlan, tf: TfBuffer, fixed: str | None) -> None:
    """No robot (a warning) when the default base frame cannot be placed in ``fixed``."""
    assert plan.robot_frame is not None
    problem = _robot_tf_problem(tf, plan.robot_frame, fixed)
    if problem:
        log.warning("%s: no robot agent (%s)", src, problem)
        plan.robot_frame = None


def _robot_from_tf(
    src: Path, frames: FixedFrame, frame: str | None
) -> Callable[[float], list[Seen]]:
    """The robot's states from the tf chain to ``frame`` (none when None): a function giving
    those not yet taken at stamps up to ``t``, each the frame's origin."""
    if frame is None:
        return lambda _t: []
    try:
        track = FrameTrack(frames.tf, frame)
    except TfMissing as err:
        raise InputError(src, str(err)) from err
    origin = Observed(
        frame,
        ["robot"],
        np.zeros((1, 3)),
        np.full((1, 3), np.nan),
        np.array([[0.0, 0.0, 0.0, 1.0]]),
    )
    tf_name = f"tf {frame}"
    return lambda t: [Seen(origin, s, "", "robot", tf_name) for s in track.until(t).tolist()]


def _announce(src: Path, plan: TopicPlan) -> bool:
    """Warn of several person topics and of id-less PoseArrays; whether there are several."""
    multi = len(plan.people) > 1
    if multi:
        log.warning(
            "%s: %d person topics (%s): the same people may appear under each; choose with "
            "--people-topic",
            src,
            len(plan.people),
            ", ".join(t.name for t in plan.people),
        )
    generic = [t.name for t in plan.people if t.msgtype == "geometry_msgs/msg/PoseArray"]
    if generic:
        log.warning("%s: PoseArray %s has no ids: ids by tracker order", src, ", ".join(generic))
    return multi


def _seen(topic: Topic, msg: Any, t: float, multi: bool) -> list[Seen]:
    """The agents of one message; with several person topics, ids prefixed by the topic."""
    kind = "robot" if topic.role == "robot" else "human"
    prefix = f"{id_part(topic.name.lstrip('/'))}." if multi and kind == "human" else ""
    observed = extract(topic.msgtype, msg, topic.name)
    return [Seen(obs, t, prefix, kind, topic.name) for obs in observed]


def _stream(
    src: Path,
    reader: AnyReader,
    plan: TopicPlan,
    frames: FixedFrame,
    rows: _Rows,
    ctx: ConvertContext,
) -> None:
    """Second pass: person and robot messages in time order, through the reorder buffer."""
    from hsitool.ingest.convert import input_bytes

    assert frames.writer is not None
    robot_until = _robot_from_tf(src, frames, plan.robot_frame)
    pending: list[Seen] = []  # a block of messages, transformed together
    multi = _announce(src, plan)
    topics = [*plan.people, *([plan.robot] if plan.robot else [])]
    robot_tf = [f"tf {plan.robot_frame}"] if plan.robot_frame is not None else []
    rows.topics = ", ".join([f"{t.name} ({t.msgtype})" for t in topics] + robot_tf)
    total = max(1, sum(t.count for t in topics))
    step = max(1, total // 100)
    size = input_bytes(src)
    for done, (topic, recv_t, conn, raw) in enumerate(_messages(src, reader, topics), 1):
        if ctx.advance is not None and done % step == 0:
            ctx.advance(int(size * step / total))
        msg = _decode(src, reader, conn, raw, topic, frames.on_bad)
        if msg is None:
            frames.writer.count_read(1)
            frames.drop("undecodable_message", 1)
            continue
        t = stamp_of(msg) or recv_t
        pending += robot_until(t)
        pending += _seen(topic, msg, t, multi)
        if len(pending) >= BLOCK_MESSAGES:
            rows.add(frames.states(pending))
            pending.clear()
    pending += robot_until(np.inf)
    rows.add(frames.states(pending))
    rows.flush()
