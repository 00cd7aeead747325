"""The topic table of the graph: every topic, its type, QoS, publisher and subscribers, once.

:data:`TOPICS` is the one place a topic is spelled (DESIGN.md, "Topics"; README.md is the
contract).  Everything else is computed from it: the names of :mod:`uav_msgs_py.topics`, the
profiles :func:`uav_msgs_py.qos.qos_for_topic` returns, the recorder's topic list
(:func:`graph_topics_multi`) and the subscriber counts every publisher of ``bringup.run_all``
waits for before frame 0 (:func:`wait_counts`).

| key | name | type | QoS | publisher | subscribers (``?``: not in the minimal set) |
|---|---|---|---|---|---|
| clock | ``/clock`` | rosgraph_msgs/Clock | clock | world | (every ``use_sim_time`` node) |
| targets | ``/world/targets`` | sensor_msgs/PointCloud2 | data | world | sensor, evaluation |
| cues | ``/world/cues`` | sensor_msgs/PointCloud2 | latched | world | tracker |
| tf | ``/tf`` | tf2_msgs/TFMessage | data | tf | (RViz, Foxglove, tf2 listeners) |
| tf_static | ``/tf_static`` | tf2_msgs/TFMessage | latched | tf | (RViz, Foxglove, tf2 listeners) |
| truth | ``truth`` | nav_msgs/Odometry | data | world | sensor, tf, comms, evaluation? |
| nav | ``nav`` | nav_msgs/Odometry | data | world | tracker, gimbal_manager, tf, comms, path_planner? |
| camera_info | ``camera/camera_info`` | sensor_msgs/CameraInfo | latched | sensor | tracker, tf |
| joint_states | ``gimbal/joint_states`` | sensor_msgs/JointState | data | sensor | tracker, tf, comms |
| detections | ``camera/detections`` | sensor_msgs/PointCloud2 | data | sensor | tracker, tf, comms, evaluation |
| detections_ground | ``camera/detections_ground`` | sensor_msgs/PointCloud2 | data | tf | (RViz, Foxglove) |
| tracks | ``tracks`` | sensor_msgs/PointCloud2 | data | tracker | gimbal_manager, path_planner, evaluation |
| point_of_interest | ``gimbal/point_of_interest`` | geometry_msgs/PointStamped | data | gimbal_manager | sensor, world, path_planner? |
| goal | ``goal`` | geometry_msgs/PointStamped | data | path_planner | world |
| markers | ``markers`` | visualization_msgs/MarkerArray | marker | tracker | (RViz, Foxglove) |
| delivered | ``comms/delivered`` | sensor_msgs/PointCloud2 | data | comms | tracker (team only) |
| heard_navs | ``comms/navs`` | sensor_msgs/PointCloud2 | data | comms | gimbal_manager, path_planner? (team only) |
| ack_tf | ``ack/tf`` | std_msgs/Header | latched | tf | world |
| ack_evaluation | ``/ack/evaluation`` | std_msgs/Header | latched | evaluation | world |
| ack_recorder | ``/ack/recorder`` | std_msgs/Header | latched | recorder | world |

The ``comms`` rows (``team=True``) exist only in a graph of two or more UAVs: the comms node
(``uav_geoloc_sim.comms_node``) publishes them per receiving UAV, and a one-UAV graph has none.

The recorder subscribes to every topic (its own acknowledgements too).  Global names are absolute; per-UAV names are relative
to the UAV namespace (``/uav0/tracks``), so the table generates the topics of any team.

A role may run *reduced*: it then takes only its minimal inputs.  A planner of your own
(``run_all --no-planner``) is a reduced ``path_planner`` (``tracks`` is the contract's one
required input), the evaluation without the per-frame dump a reduced ``evaluation`` (no truth).

This module imports no rclpy: ROS-free readers (``uav_geoloc_sim.bag``) use it too.  The
profiles behind the QoS kinds live in :mod:`uav_msgs_py.qos`.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from uav_msgs_py.discovery import Peers

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

#: Default UAV namespace of a single-UAV run.
DEFAULT_UAV = "uav0"

# ---- node roles --------------------------------------------------------------------------
WORLD, SENSOR, TRACKER = "world", "sensor", "tracker"
GIMBAL_MANAGER, PATH_PLANNER = "gimbal_manager", "path_planner"
#: ``uav_geoloc_sim.tf_node``: the TF tree (``/tf``, ``/tf_static``) and the detections' ground points.
TF = "tf"
#: ``uav_geoloc_sim.comms_node``: the link between the aircraft of a team (two or more UAVs).
COMMS = "comms"
#: run_all's in-process scoring node.
EVALUATION = "evaluation"
#: ``bringup.recorder``: subscribes to every topic of the table.
RECORDER = "recorder"
#: Every role that may publish or subscribe, graph nodes in start order of their consumers.
ROLES: tuple[str, ...] = (WORLD, SENSOR, TRACKER, GIMBAL_MANAGER, PATH_PLANNER, TF, COMMS, EVALUATION, RECORDER)

#: How a role takes part in a run: all its subscriptions, or only the minimal ones.
Presence = Literal["full", "reduced"]

#: QoS kinds; :mod:`uav_msgs_py.qos` maps each to its profile.
QosKind = Literal["data", "latched", "clock", "marker"]


@dataclass(frozen=True)
class Subscriber:
    """One subscriber of a topic.

    Attributes:
        role: the subscribing role (one of :data:`ROLES`).
        minimal: whether a reduced role (see the module docstring) still subscribes.
    """

    role: str
    minimal: bool = True


@dataclass(frozen=True)
class Topic:
    """One row of the topic table.

    Attributes:
        key: short identifier (``'tracks'``).
        name: absolute for a global topic (``'/clock'``), relative to the UAV namespace for
            a per-UAV one (``'camera/detections'``).
        msgtype: ROS 2 interface name, ``pkg/msg/Name`` (also how rosbag2 spells it).
        qos: the QoS kind its publisher offers and its subscribers request.
        publisher: the publishing role.
        subscribers: the subscribing roles, the recorder last.
        per_frame: one message per frame; the publisher of a per-frame topic waits for its
            subscribers before frame 0 (latched topics need no wait, markers are optional).
        team: a topic of a team only (the comms node's outputs): left out of a one-UAV graph.
    """

    key: str
    name: str
    msgtype: str
    qos: QosKind
    publisher: str
    subscribers: tuple[Subscriber, ...]
    per_frame: bool
    team: bool = False

    @property
    def per_uav(self) -> bool:
        """Whether the name is relative to a UAV namespace."""
        return not self.name.startswith("/")

    def absolute(self, uav: str = DEFAULT_UAV) -> str:
        """The absolute name of the topic (in the namespace of ``uav`` when per UAV)."""
        return uav_topic(self.name, uav) if self.per_uav else self.name


POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
CLOCK = "rosgraph_msgs/msg/Clock"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
HEADER = "std_msgs/msg/Header"


def _row(key: str, name: str, msgtype: str, qos: QosKind, publisher: str, subscribers: str,
         per_frame: bool, team: bool = False) -> Topic:
    """A table row; ``subscribers`` is space-separated roles, ``?`` marking a non-minimal one."""
    subs = tuple(Subscriber(r.rstrip("?"), not r.endswith("?")) for r in subscribers.split())
    return Topic(key, name, msgtype, qos, publisher, (*subs, Subscriber(RECORDER)), per_frame, team)


# The ``/clock`` subscriptions of rclpy's TimeSource (``use_sim_time``) are best effort and
# never waited for: only the recorder is listed.
#: The topic table, in the recorder's order: global topics, then per-UAV ones.
# fmt: off
TOPICS: tuple[Topic, ...] = (
    _row("clock", "/clock", CLOCK, "clock", WORLD, "", True),
    _row("targets", "/world/targets", POINT_CLOUD2, "data", WORLD, "sensor evaluation", True),
    _row("cues", "/world/cues", POINT_CLOUD2, "latched", WORLD, "tracker", False),
    _row("tf", "/tf", TF_MESSAGE, "data", TF, "", True),
    _row("tf_static", "/tf_static", TF_MESSAGE, "latched", TF, "", False),
    _row("truth", "truth", ODOMETRY, "data", WORLD, "sensor tf comms evaluation?", True),
    _row("nav", "nav", ODOMETRY, "data", WORLD, "tracker gimbal_manager tf comms path_planner?", True),
    _row("camera_info", "camera/camera_info", CAMERA_INFO, "latched", SENSOR, "tracker tf", False),
    _row("joint_states", "gimbal/joint_states", JOINT_STATE, "data", SENSOR, "tracker tf comms", True),
    _row("detections", "camera/detections", POINT_CLOUD2, "data", SENSOR, "tracker tf comms evaluation", True),
    _row("detections_ground", "camera/detections_ground", POINT_CLOUD2, "data", TF, "", True),
    _row("tracks", "tracks", POINT_CLOUD2, "data", TRACKER,
         "gimbal_manager path_planner evaluation", True),
    _row("point_of_interest", "gimbal/point_of_interest", POINT_STAMPED, "data", GIMBAL_MANAGER,
         "sensor world path_planner?", True),
    _row("goal", "goal", POINT_STAMPED, "data", PATH_PLANNER, "world", True),
    _row("markers", "markers", MARKER_ARRAY, "marker", TRACKER, "", False),
    _row("delivered", "comms/delivered", POINT_CLOUD2, "data", COMMS, "tracker", True, team=True),
    _row("heard_navs", "comms/navs", POINT_CLOUD2, "data", COMMS, "gimbal_manager path_planner?", True, team=True),
    # flow control (:data:`ACK_KEYS`): the stamp of the last frame a consumer outside the lockstep loop handled
    _row("ack_tf", "ack/tf", HEADER, "latched", TF, "world", False),
    _row("ack_evaluation", "/ack/evaluation", HEADER, "latched", EVALUATION, "world", False),
    _row("ack_recorder", "/ack/recorder", HEADER, "latched", RECORDER, "world", False),
)
# fmt: on

#: The rows by key.
BY_KEY: dict[str, Topic] = {t.key: t for t in TOPICS}

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def check_uav(uav: str) -> str:
    """Validate a UAV namespace token (``uav0``; no slashes) and return it.

    Args:
        uav: the token.

    Returns:
        ``uav`` unchanged.

    Raises:
        ValueError: unless ``uav`` is a ROS name token: a letter, then letters, digits, ``_``.
    """
    if not isinstance(uav, str) or not _NAME_RE.match(uav):
        raise ValueError(
            f"UAV namespace must match {_NAME_RE.pattern!r} (e.g. 'uav0'), got {uav!r}"
        )
    return uav


def uav_namespace(uav: str = DEFAULT_UAV) -> str:
    """The absolute namespace of a UAV: ``'/uav0'``."""
    return "/" + check_uav(uav)


def uav_topic(relative: str, uav: str = DEFAULT_UAV) -> str:
    """The absolute name of a per-UAV topic: ``uav_topic('nav', 'uav0') == '/uav0/nav'``."""
    return f"{uav_namespace(uav)}/{relative}"


def lookup(topic: str) -> Topic | None:
    """The row of an absolute topic name (any UAV namespace), or None for a foreign topic."""
    for row in TOPICS:
        if not row.per_uav and row.name == topic:
            return row
    ns, sep, rel = topic.removeprefix("/").partition("/")
    if topic.startswith("/") and sep and _NAME_RE.match(ns):
        for row in TOPICS:
            if row.per_uav and row.name == rel:
                return row
    return None


def topic_names(uavs: Iterable[str] = (DEFAULT_UAV,)) -> list[tuple[str, Topic]]:
    """Every topic of a team: ``(absolute name, row)``, global topics once, then per UAV.

    Args:
        uavs: the UAV namespace tokens.

    Returns:
        The global topics in table order, then each UAV's topics in table order (the ``team``
        rows only for two or more UAVs).

    Raises:
        ValueError: for a UAV name that is not a ROS name token.
    """
    team = list(dict.fromkeys(check_uav(u) for u in uavs))
    out = [(t.name, t) for t in TOPICS if not t.per_uav]
    for uav in team:
        out.extend((t.absolute(uav), t) for t in TOPICS if t.per_uav and (len(team) > 1 or not t.team))
    return out


def topic_qos(topic: str) -> QoSProfile:
    """The profile publishers of ``topic`` offer (:func:`uav_msgs_py.qos.qos_for_topic`)."""
    from uav_msgs_py import qos

    return qos.qos_for_topic(topic)


def graph_topics(uav: str = DEFAULT_UAV) -> list[tuple[str, str, QoSProfile]]:
    """Every topic of a one-UAV graph: ``(absolute name, type, QoS)`` (see :func:`topic_names`)."""
    return graph_topics_multi([uav])


def graph_topics_multi(uavs: Iterable[str]) -> list[tuple[str, str, QoSProfile]]:
    """Every topic of a team, ``(absolute name, type, QoS)``: what the recorder records."""
    from uav_msgs_py import qos

    return [(name, t.msgtype, qos.profile(t.qos)) for name, t in topic_names(uavs)]


def subscribers_of(row: Topic, roles: Mapping[str, Presence]) -> list[str]:
    """The roles present in a run that subscribe to ``row``.

    Args:
        row: a table row.
        roles: every role of the run and how it takes part (``'full'`` or ``'reduced'``).

    Returns:
        The subscribing roles in table order.
    """
    return [s.role for s in row.subscribers
            if s.role in roles and (s.minimal or roles[s.role] == "full")]


def run_roles(*, planner: bool, external_planner: bool, recorder: bool,
              eval_truth: bool, tf: bool = True, comms: bool = False) -> dict[str, Presence]:
    """The roles of a ``bringup.run_all`` run from its options.

    Args:
        planner: the path planner node runs.
        external_planner: a planner of your own runs (a reduced path planner).
        recorder: the recorder runs.
        eval_truth: the evaluation also takes the truth (its per-frame dump).
        tf: the TF node runs (``/tf``, ``/tf_static``, the detections' ground points).
        comms: the comms node runs (a team of two or more UAVs).

    Returns:
        ``{role: presence}`` for every role taking part.
    """
    roles: dict[str, Presence] = {r: "full" for r in (WORLD, SENSOR, TRACKER, GIMBAL_MANAGER)}
    if tf:
        roles[TF] = "full"
    if comms:
        roles[COMMS] = "full"
    roles[EVALUATION] = "full" if eval_truth else "reduced"
    if planner or external_planner:
        roles[PATH_PLANNER] = "full" if planner else "reduced"
    if recorder:
        roles[RECORDER] = "full"
    return roles


def wait_counts(roles: Mapping[str, Presence], uavs: Collection[str] = (DEFAULT_UAV,)
                ) -> dict[str, dict[str, int]]:
    """For each publishing role: the matched subscribers each per-frame publisher waits for.

    Args:
        roles: the roles of the run (:func:`run_roles`).
        uavs: the UAV namespaces of the run.

    Returns:
        ``{role: {absolute topic: count}}`` for every present role that publishes a per-frame
        topic (the nodes' ``wait_subscribers`` parameter).
    """
    out: dict[str, dict[str, int]] = {}
    for name, row in topic_names(uavs):
        if row.per_frame and roles.get(row.publisher) == "full":
            out.setdefault(row.publisher, {})[name] = len(subscribers_of(row, roles))
    return out


#: The node name each role runs under (``-r __node:=NAME``); the graph nodes' names are their roles.
NODE_NAMES: dict[str, str] = {**{r: r for r in (WORLD, SENSOR, TRACKER, GIMBAL_MANAGER, PATH_PLANNER, COMMS)},
                              EVALUATION: "run_all_eval", RECORDER: RECORDER}


def node_name(role: str) -> str:
    """The node name of a role (:data:`NODE_NAMES`); a role of your own is its own name."""
    return NODE_NAMES.get(role, role)


def wait_peers(roles: Mapping[str, Presence], uavs: Collection[str] = (DEFAULT_UAV,)
               ) -> dict[str, dict[str, tuple[str, ...]]]:
    """For each publishing role: the node names each per-frame publisher waits for.

    The names version of :func:`wait_counts` (same topics, same subscribers): a publisher that
    waits for these names is not fooled by a passive subscriber (a viewer) on the topic.

    Args:
        roles: the roles of the run (:func:`run_roles`).
        uavs: the UAV namespaces of the run.

    Returns:
        ``{role: {absolute topic: (node name, ...)}}`` in table order of the subscribers.
    """
    out: dict[str, dict[str, tuple[str, ...]]] = {}
    for name, row in topic_names(uavs):
        if row.per_frame and roles.get(row.publisher) == "full":
            out.setdefault(row.publisher, {})[name] = tuple(node_name(r) for r in subscribers_of(row, roles))
    return out


def publisher_node(topic: str, roles: Mapping[str, Presence] | None = None) -> str | None:
    """The node name that publishes an absolute topic of the table (None for a foreign topic).

    Args:
        topic: absolute topic name.
        roles: the run's roles; a reduced publisher (a planner of your own) is named
            ``'<role> (yours)'``.

    Returns:
        The node name, or None when the topic is not in the table.
    """
    row = lookup(topic)
    if row is None:
        return None
    if roles is not None and roles.get(row.publisher) == "reduced":
        return f"{node_name(row.publisher)} (yours)"
    return node_name(row.publisher)


# ---- acknowledgements: flow control of the consumers outside the lockstep loop ---------------
#
# The TF node, run_all's evaluation and the recorder take every frame but the world does not wait
# for a reply from them.  Each publishes on its ack topic (``std_msgs/Header``, latched: a late
# match still gets the last one) the stamp of the last frame it has completely handled, and the
# lockstep world publishes frame k only once each of them present has acknowledged frame
# k - window (:class:`uav_msgs_py.stepping.AckGate`), so none falls behind by more than its
# queues hold.

#: The ack topic (row key) of each acknowledging role.
ACK_KEYS: dict[str, str] = {TF: "ack_tf", EVALUATION: "ack_evaluation", RECORDER: "ack_recorder"}


def ack_topic(role: str, uav: str = DEFAULT_UAV) -> str:
    """The absolute ack topic of an acknowledging role (:data:`ACK_KEYS`).

    Raises:
        KeyError: for a role that does not acknowledge.
    """
    return BY_KEY[ACK_KEYS[role]].absolute(uav)


def ack_peers(roles: Mapping[str, Presence], uavs: Collection[str] = (DEFAULT_UAV,)
              ) -> dict[str, tuple[str, ...]]:
    """The acknowledgements the world waits for: ``{absolute ack topic: (node name,)}`` of every
    acknowledging role present in the run (the world's ``wait_acks`` parameter)."""
    keys = {k: r for r, k in ACK_KEYS.items()}
    return {name: (node_name(keys[row.key]),) for name, row in topic_names(uavs)
            if row.key in keys and keys[row.key] in roles}


def publisher_peers(role: str, roles: Mapping[str, Presence], uavs: Collection[str] = (DEFAULT_UAV,)
                    ) -> dict[str, Peers]:
    """For each per-frame topic ``role`` subscribes: the publisher's node name it waits for, or
    the count 1 for a reduced publisher (a planner of your own: its name is not ours to know).

    The world waits so for its replies: a count could be met by another node publishing the
    same topic (a viewer's bag replay, an intruder) before the real publisher has matched.

    Args:
        role: the subscribing role.
        roles: the roles of the run (:func:`run_roles`).
        uavs: the UAV namespaces of the run.

    Returns:
        ``{absolute topic: (node name,) or 1}`` for every such topic whose publisher is present.
    """
    out: dict[str, Peers] = {}
    for name, row in topic_names(uavs):
        if row.per_frame and row.publisher in roles and role in subscribers_of(row, roles):
            out[name] = 1 if roles[row.publisher] == "reduced" else (node_name(row.publisher),)
    return out


def acked_topics(roles: Mapping[str, Presence], uavs: Collection[str] = (DEFAULT_UAV,)) -> list[str]:
    """The topics the recorder's acknowledgement covers: every per-frame topic of the run (its
    publisher present), in :func:`topic_names` order."""
    return [name for name, row in topic_names(uavs) if row.per_frame and row.publisher in roles]


#: What each QoS kind is, as the README's topic table says it.
QOS_TEXT: dict[str, str] = {
    "data": "`DATA_QOS` (reliable, keep last 50, volatile)",
    "latched": "`LATCHED_QOS` (reliable, keep last 1, transient local)",
    "clock": "`CLOCK_QOS` (reliable, keep last 50)",
    "marker": "`MARKER_QOS` (reliable, keep last 10)",
}


def render_topic_table(uav: str = "<uav>") -> str:
    """The README's markdown topic table, generated from :data:`TOPICS` (a test keeps it in sync).

    Args:
        uav: how the UAV namespace is written in per-UAV names.

    Returns:
        One markdown table: topic, type, QoS, publisher, subscribers (``*`` marks a subscriber
        that a reduced role leaves out; the recorder subscribes to every topic).
    """
    lines = ["| topic | type | QoS (`uav_msgs_py.qos`) | publisher | subscribers |", "|---|---|---|---|---|"]
    for row in TOPICS:
        name = f"/{uav}/{row.name}" if row.per_uav else row.name
        subs = [s.role + ("" if s.minimal else "*") for s in row.subscribers if s.role != RECORDER]
        lines.append(f"| `{name}` | {row.msgtype.replace('/msg/', '/')} | {QOS_TEXT[row.qos]} | {row.publisher} | "
                     f"{', '.join(subs) or '(viewers)'}, recorder |")
    return "\n".join(lines) + "\n"
