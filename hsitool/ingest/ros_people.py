"""Message-type extractors of ROS recordings: people, the robot, its goals.

Each extractor takes a deserialised message (rosbags' dataclasses; field names as in the .msg
definitions, ROS 1 type names normalised to ``pkg/msg/Type``) and returns :class:`Observed`
groups: the agents' names, positions, velocities and orientations in one frame. Velocities are
in the group's frame (``nav_msgs/Odometry`` twists, given in the child frame, are rotated into
the header frame here); NaN where the message has none. Orientation is the all-zero quaternion
where the message has none (heading NaN).

People (kind human): people_msgs ``People`` and ``PositionMeasurementArray``,
spencer_tracking_msgs ``TrackedPersons``, pedsim_msgs ``AgentStates`` (type 2 agents are robots)
and ``TrackedPersons``, leg_tracker ``PersonArray``, and the generic ``geometry_msgs/PoseArray``
(ids by tracker order) and ``visualization_msgs/MarkerArray`` (marker namespace and id), which
count as people only on topics whose name says so (:func:`is_person_topic`) or when chosen, and
ROS4HRI's ``hri_msgs/IdsList`` on /humans/persons/tracked (or /humans/bodies/tracked): each id
is located by its tf frame ``person_<id>`` (``body_<id>``).
Robot: ``nav_msgs/Odometry``, ``geometry_msgs/PoseWithCovarianceStamped``, ``PoseStamped``.
Goals: ``geometry_msgs/PoseStamped`` on a topic whose name has ``goal`` (move_base_simple/goal,
goal_pose).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hsitool.errors import InputError
from hsitool.ingest.ros_tf import quat_rotate

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

__all__ = [
    "GENERIC_PERSON_TYPES",
    "GOAL_TYPES",
    "HRI_IDS",
    "PERSON_TYPES",
    "ROBOT_TYPES",
    "TF_TYPE",
    "Observed",
    "Topic",
    "TopicPlan",
    "extract",
    "is_goal_topic",
    "is_person_topic",
    "plan_topics",
    "stamp_of",
    "topic_notes",
]

F64 = np.ndarray
Extractor = Callable[[Any], list["Observed"]]


@dataclass
class Observed:
    """Agents seen by one message in one frame; arrays have one row per agent."""

    frame: str
    names: list[str]
    pos: F64  # (n, 3) metres
    vel: F64  # (n, 3) m/s, NaN where unknown
    quat: F64  # (n, 4) x, y, z, w; zeros where unknown
    kinds: list[str] | None = None  # None: every agent has the topic's kind
    frame_optional: bool = False  # a frame missing from tf: no state (not an error)

    def __len__(self) -> int:
        return len(self.names)


def stamp_of(msg: Any) -> float | None:
    """The header stamp in seconds, or None for a message without one (or a zero stamp)."""
    header = getattr(msg, "header", None)
    if header is None:
        return None
    t = float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9
    return t if t > 0 else None


def _xyz(p: Any) -> tuple[float, float, float]:
    return (float(p.x), float(p.y), float(p.z))


def _quat(q: Any) -> tuple[float, float, float, float]:
    return (float(q.x), float(q.y), float(q.z), float(q.w))


_NAN3 = (np.nan, np.nan, np.nan)
_NOQ = (0.0, 0.0, 0.0, 0.0)


def _group(
    frame: str,
    names: list[str],
    pos: list[tuple[float, float, float]],
    vel: list[tuple[float, float, float]] | None = None,
    quat: list[tuple[float, float, float, float]] | None = None,
    kinds: list[str] | None = None,
) -> list[Observed]:
    n = len(names)
    return [
        Observed(
            frame=frame,
            names=names,
            pos=np.asarray(pos, dtype=float).reshape(n, 3),
            vel=np.asarray(vel if vel is not None else [_NAN3] * n, dtype=float).reshape(n, 3),
            quat=np.asarray(quat if quat is not None else [_NOQ] * n, dtype=float).reshape(n, 4),
            kinds=kinds,
        )
    ]


def _frame(msg: Any) -> str:
    return str(msg.header.frame_id).lstrip("/")


def _people(msg: Any) -> list[Observed]:
    people = list(msg.people)
    return _group(
        _frame(msg),
        [str(p.name) for p in people],
        [_xyz(p.position) for p in people],
        [_xyz(p.velocity) for p in people],
    )


def _position_measurements(msg: Any) -> list[Observed]:
    people = list(msg.people)
    frame = _frame(msg) or (_frame(people[0]) if people else "")
    return _group(frame, [str(p.object_id) for p in people], [_xyz(p.pos) for p in people])


def _tracked_persons(msg: Any) -> list[Observed]:
    tracks = list(msg.tracks)
    return _group(
        _frame(msg),
        [str(int(p.track_id)) for p in tracks],
        [_xyz(p.pose.pose.position) for p in tracks],
        [_xyz(p.twist.twist.linear) for p in tracks],
        [_quat(p.pose.pose.orientation) for p in tracks],
    )


#: pedsim_msgs/AgentState.type of the robot agent (0, 1: ordinary; 3: standing / elderly)
PEDSIM_ROBOT_TYPE = 2


def _agent_states(msg: Any) -> list[Observed]:
    agents = list(msg.agent_states)
    frame = _frame(msg) or (_frame(agents[0]) if agents else "")
    return _group(
        frame,
        [str(int(a.id)) for a in agents],
        [_xyz(a.pose.position) for a in agents],
        [_xyz(a.twist.linear) for a in agents],
        [_quat(a.pose.orientation) for a in agents],
        ["robot" if int(a.type) == PEDSIM_ROBOT_TYPE else "human" for a in agents],
    )


def _person_array(msg: Any) -> list[Observed]:
    people = list(msg.people)
    return _group(
        _frame(msg),
        [str(int(p.id)) for p in people],
        [_xyz(p.pose.position) for p in people],
        quat=[_quat(p.pose.orientation) for p in people],
    )


def _pose_array(msg: Any) -> list[Observed]:
    poses = list(msg.poses)
    return _group(
        _frame(msg),
        [str(i) for i in range(len(poses))],
        [_xyz(p.position) for p in poses],
        quat=[_quat(p.orientation) for p in poses],
    )


#: visualization_msgs/Marker actions that remove markers (DELETE, DELETEALL): no agent state
_MARKER_DELETE = (2, 3)


def _marker_array(msg: Any) -> list[Observed]:
    by_frame: dict[str, list[Any]] = {}
    for m in msg.markers:
        if int(m.action) in _MARKER_DELETE:
            continue
        by_frame.setdefault(_frame(m), []).append(m)
    out: list[Observed] = []
    for frame, markers in by_frame.items():
        out += _group(
            frame,
            [f"{m.ns}-{int(m.id)}" if m.ns else str(int(m.id)) for m in markers],
            [_xyz(m.pose.position) for m in markers],
            quat=[_quat(m.pose.orientation) for m in markers],
        )
    return out


#: ROS4HRI (REP-155): the ids of the tracked persons / bodies, located by the tf frames
#: ``person_<id>`` / ``body_<id>`` (a person without a frame has no position at that stamp)
HRI_IDS = "hri_msgs/msg/IdsList"
_HRI_TOPIC = re.compile(r"/humans/(persons|bodies)/tracked$")


def _ids_list(msg: Any, topic: str) -> list[Observed]:
    prefix = "body_" if "/bodies/" in topic else "person_"
    origin = np.zeros((1, 3))
    return [
        Observed(
            f"{prefix}{i}",
            [str(i)],
            origin,
            np.full((1, 3), np.nan),
            np.array([[0.0, 0.0, 0.0, 1.0]]),
            frame_optional=True,
        )
        for i in msg.ids
    ]


def _odometry(msg: Any) -> list[Observed]:
    q = _quat(msg.pose.pose.orientation)
    # the twist of an Odometry is given in its child frame (the robot's base): into the header's
    v = quat_rotate(
        np.asarray(q) if any(q) else np.array([0, 0, 0, 1.0]),
        np.asarray(_xyz(msg.twist.twist.linear)),
    )
    return _group(_frame(msg), ["robot"], [_xyz(msg.pose.pose.position)], [tuple(v)], [q])


def _pose_cov(msg: Any) -> list[Observed]:
    p = msg.pose.pose
    return _group(_frame(msg), ["robot"], [_xyz(p.position)], quat=[_quat(p.orientation)])


def _pose_stamped(msg: Any) -> list[Observed]:
    p = msg.pose
    return _group(_frame(msg), ["robot"], [_xyz(p.position)], quat=[_quat(p.orientation)])


PERSON_TYPES: dict[str, Extractor] = {
    "people_msgs/msg/People": _people,
    "people_msgs/msg/PositionMeasurementArray": _position_measurements,
    "spencer_tracking_msgs/msg/TrackedPersons": _tracked_persons,
    "pedsim_msgs/msg/AgentStates": _agent_states,
    "pedsim_msgs/msg/TrackedPersons": _tracked_persons,
    "leg_tracker/msg/PersonArray": _person_array,
}

#: person types that are also used for other things (amcl's particle cloud is a PoseArray)
GENERIC_PERSON_TYPES: dict[str, Extractor] = {
    "geometry_msgs/msg/PoseArray": _pose_array,
    "visualization_msgs/msg/MarkerArray": _marker_array,
    HRI_IDS: lambda msg: _ids_list(msg, ""),
}

#: robot pose types, in order of preference (Odometry carries a twist)
ROBOT_TYPES: dict[str, Extractor] = {
    "nav_msgs/msg/Odometry": _odometry,
    "geometry_msgs/msg/PoseWithCovarianceStamped": _pose_cov,
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
}

TF_TYPE = "tf2_msgs/msg/TFMessage"

GOAL_TYPES: dict[str, Extractor] = {"geometry_msgs/msg/PoseStamped": _pose_stamped}

_PERSON_WORDS = re.compile(r"people|person|human|pedestrian|ped_|agent|track|leg", re.IGNORECASE)


def is_person_topic(topic: str, msgtype: str = "") -> bool:
    """Whether a topic's name says it carries people (for the generic array types)."""
    if msgtype == HRI_IDS:
        return bool(_HRI_TOPIC.search(topic))
    return bool(_PERSON_WORDS.search(topic))


def is_goal_topic(topic: str) -> bool:
    """``move_base_simple/goal``, ``goal_pose`` and the like."""
    return "goal" in topic.lower()


def extract(msgtype: str, msg: Any, topic: str = "") -> list[Observed]:
    """The agents of one message of a person or robot type, on ``topic``."""
    if msgtype == HRI_IDS:
        return _ids_list(msg, topic)
    for table in (PERSON_TYPES, GENERIC_PERSON_TYPES, ROBOT_TYPES):
        func = table.get(msgtype)
        if func is not None:
            return func(msg)
    raise KeyError(msgtype)


@dataclass
class Topic:
    name: str
    msgtype: str
    count: int
    connections: list[Any]
    role: str = ""


@dataclass
class TopicPlan:
    people: list[Topic] = field(default_factory=list)
    robot: Topic | None = None
    robot_frame: str | None = None
    goals: list[Topic] = field(default_factory=list)
    tf: list[Topic] = field(default_factory=list)
    all: list[Topic] = field(default_factory=list)


def understood() -> str:
    return ", ".join(t.replace("/msg/", "/") for t in PERSON_TYPES)


def _wanted(
    src: Path, topics: dict[str, Topic], people: Sequence[str], plan: TopicPlan
) -> set[str]:
    """The ``--people-topic`` names (a leading ``/`` added), each a person topic of the bag."""
    wanted = {t if t.startswith("/") else "/" + t for t in people}
    for name in sorted(wanted):
        topic = topics.get(name)
        if topic is None:
            raise InputError(src, f"no topic {name} in the bag (topics: {listing(plan)})")
        if topic.msgtype not in PERSON_TYPES and topic.msgtype not in GENERIC_PERSON_TYPES:
            raise InputError(
                src, f"topic {name} has type {topic.msgtype}: not a person type ({understood()})"
            )
    return wanted


def _is_people(topic: Topic, wanted: set[str]) -> bool:
    """A person topic: one of ``wanted``, else by type (generic types: by name too)."""
    t = topic.msgtype
    if wanted:
        return topic.name in wanted
    return t in PERSON_TYPES or (t in GENERIC_PERSON_TYPES and is_person_topic(topic.name, t))


def _persons_over_bodies(people: list[Topic]) -> list[Topic]:
    """ROS4HRI ids lists: the persons' when there are any (bodies are parts of persons)."""
    hri = [t for t in people if t.msgtype == HRI_IDS]
    if any("/persons/" in t.name for t in hri):
        return [t for t in people if t not in hri or "/persons/" in t.name]
    return people


def _by_role(plan: TopicPlan, wanted: set[str]) -> None:
    """tf, person and goal topics of ``plan.all``, with their roles."""
    for topic in plan.all:
        if topic.msgtype == TF_TYPE:
            plan.tf.append(topic)
        elif _is_people(topic, wanted):
            plan.people.append(topic)
        if topic.msgtype in GOAL_TYPES and is_goal_topic(topic.name):
            plan.goals.append(topic)
    if not wanted:
        plan.people = _persons_over_bodies(plan.people)
    for role, chosen in (("people", plan.people), ("goal", plan.goals), ("tf", plan.tf)):
        for topic in chosen:
            topic.role = role


def _robot(
    src: Path, topics: dict[str, Topic], plan: TopicPlan, robot_topic: str | None
) -> Topic | None:
    """``--robot-topic`` (a robot type), else the preferred robot type's busiest topic."""
    if robot_topic is None:
        candidates = [
            t
            for t in plan.all
            if t.msgtype in ROBOT_TYPES and not is_goal_topic(t.name) and t.role == ""
        ]
        order = list(ROBOT_TYPES)
        candidates.sort(key=lambda t: (order.index(t.msgtype), -t.count, t.name))
        return candidates[0] if candidates else None
    name = robot_topic if robot_topic.startswith("/") else "/" + robot_topic
    chosen = topics.get(name)
    if chosen is None or chosen.msgtype not in ROBOT_TYPES:
        what = "no such topic" if chosen is None else f"type {chosen.msgtype}"
        raise InputError(
            src, f"--robot-topic {name}: {what} (robot types: {', '.join(ROBOT_TYPES)})"
        )
    return chosen


def plan_topics(
    src: Path, reader: AnyReader, people: Sequence[str], robot_topic: str | None
) -> TopicPlan:
    """Which topics of the bag give people, the robot, goals and tf (each with its role)."""
    topics = {
        name: Topic(name, str(info.msgtype), int(info.msgcount), list(info.connections))
        for name, info in reader.topics.items()
    }
    plan = TopicPlan(all=list(topics.values()))
    _by_role(plan, _wanted(src, topics, people, plan))
    if not plan.people:
        raise InputError(
            src,
            f"no person topics (topics: {listing(plan)}; person types understood: "
            f"{understood()}, geometry_msgs/PoseArray, visualization_msgs/MarkerArray on a "
            "topic named people/person/human/track/leg/agent, hri_msgs/IdsList on "
            "/humans/persons/tracked; choose with --people-topic)",
        )
    plan.robot = _robot(src, topics, plan, robot_topic)
    if plan.robot is not None:
        plan.robot.role = "robot"
    return plan


def listing(plan: TopicPlan) -> str:
    return ", ".join(f"{t.name} ({t.msgtype}, {t.count})" for t in plan.all) or "none"


def topic_notes(plan: TopicPlan, fixed: str | None) -> dict[str, str]:
    """Metadata entries: the bag's topics with their types and roles, the frames used."""
    robot = (
        f"{plan.robot.name} ({plan.robot.msgtype})"
        if plan.robot
        else (f"tf {fixed} -> {plan.robot_frame}" if plan.robot_frame else "none")
    )
    return {
        "ros_topics": "; ".join(
            f"{t.name} {t.msgtype} x{t.count}" + (f" [{t.role}]" if t.role else "")
            for t in plan.all
        ),
        "ros_people": ", ".join(t.name for t in plan.people),
        "ros_robot": robot,
        "ros_goals": ", ".join(t.name for t in plan.goals) or "none",
        "ros_fixed_frame": fixed or "",
    }
