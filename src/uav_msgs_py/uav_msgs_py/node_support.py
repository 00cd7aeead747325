"""What every node of the graph shares (the ROS glue): declared parameters, stamp-matched
subscriptions, dropped messages, and waiting for matched endpoints (the executor loop and the
exit codes are :mod:`uav_msgs_py.node_runner`'s).  The rules themselves are ROS-free:
parameter specs in :mod:`uav_msgs_py.params`, the stepping rule
(:class:`~uav_msgs_py.stepping.StampSync`) in :mod:`uav_msgs_py.stepping`.

The cores never see any of this; the ``*_node.py`` modules use it to stay thin.

Inputs (issue 10, "hostile input"): every node decodes each message on arrival, checks it
against the physical bounds of :mod:`uav_msgs_py.plausibility`, and hands it to the stepping
rule (:class:`~uav_msgs_py.stepping.StampSync`: first valid message per stream and stamp wins,
stale and far-future stamps dropped, :data:`uav_msgs_py.stepping.MAX_STAMP_LEAD`).  Whatever is
dropped is counted per topic and reason by :class:`DropCounter`; publishers of other nodes than
the graph's own on an input topic are counted by :class:`ForeignPublishers`.  At exit every
node prints one line on stdout, ``drops: {"<topic>": {"<reason>": <count>}}`` (JSON, sorted;
``drops: {}`` when nothing was dropped), which run_all's log of the node keeps.  The reasons:
``malformed``, ``implausible``, ``stale``, ``duplicate``, ``future stamp``, ``evicted``,
``skipped`` (messages) and ``foreign publisher`` (endpoints, not messages).

Start-up protocol (README.md, "The node graph"): a node creates its publishers and the
subscriptions that close a feedback loop (the world's ``goal``/``point_of_interest``, the
sensor's ``point_of_interest``) in ``__init__``; :func:`wait_for_matches` then waits until each
publisher has matched the number of subscribers the launcher expects (``wait_subscribers``
parameter); only then does the node create its remaining input subscriptions (``start``).  So an
upstream publisher that sees a downstream node's input subscription knows that everything
further downstream is matched too, and the world, the root, steps only when the whole graph is.
"""

from __future__ import annotations

import functools
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from uav_msgs_py import discovery
from uav_msgs_py.discovery import Peers
from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.params import COMMON_SPECS, MODES, ParameterError, ParamSpec
from uav_msgs_py.stepping import StampSync

__all__ = ["DROPS_PREFIX", "FOREIGN_PUBLISHER", "IMPLAUSIBLE", "MALFORMED", "MODES", "DropCounter",
           "ForeignPublishers", "FrameAck", "GraphTimeoutError", "ParameterError", "StampSync", "clock_ns", "declare_common",
           "declare_specs", "declare_stamp_lead", "descriptor", "fail", "format_wait_spec", "on_parameter_change",
           "parse_wait_spec", "subscribe_raw", "subscribe_synced", "wait_for_matches"]

T = TypeVar("T")

class GraphTimeoutError(RuntimeError):
    """The graph did not match within the start-up timeout; the message names the topics."""


# ============================================================================================
# Parameters: specs (uav_msgs_py.params) declared with descriptors, settable ones applied live
# ============================================================================================


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of a spec: its text, range (numbers) and read-only flag."""
    d = ParameterDescriptor(description=spec.full_description, read_only=spec.read_only,
                            additional_constraints=spec.range_text)
    if spec.kind == "double":
        assert spec.ros_lo is not None and spec.hi is not None
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.ros_lo), to_value=float(spec.hi),
                                                     step=0.0)]
    elif spec.kind == "integer":
        assert spec.lo is not None and spec.hi is not None
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    return d


def declare_specs(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec's parameter and return the values, checked, as the config holds them
    (keyed by ROS name; see :func:`uav_msgs_py.params.config_kwargs`).

    Raises:
        ParameterError: for a value the spec refuses (rclpy's own
            ``InvalidParameterValueException`` for one outside the descriptor's range).
    """
    out: dict[str, Any] = {}
    for s in specs:
        value = node.declare_parameter(s.name, s.to_ros(s.default), descriptor(s)).value
        out[s.name] = s.from_ros(value)
    return out


def on_parameter_change(node: Node, specs: Iterable[ParamSpec], apply: Callable[[str, Any], None]) -> None:
    """Apply changes of the settable (``read_only=False``) specs while the node runs.

    A change is checked by its spec first (a refused value leaves the parameter as it was, the
    reason in the set result); once set, ``apply(name, value)`` receives the value as the
    config holds it.  Read-only parameters are refused by rclpy itself.
    """
    settable = {s.name: s for s in specs if not s.read_only}

    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in settable:
                try:
                    settable[p.name].from_ros(p.value)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def applied(params: list[Parameter]) -> None:
        for p in params:
            if p.name in settable:
                apply(p.name, settable[p.name].from_ros(p.value))

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(applied)


#: The nodes wait for their peers by node name (``bringup.launch`` then passes names, not counts).
WAIT_BY_NAME = True


def declare_common(node: Node) -> tuple[str, str, float, dict[str, Peers]]:
    """The parameters every node of the graph has (:data:`uav_msgs_py.params.COMMON_SPECS`):
    ``uav``, ``mode``, ``startup_timeout_s``, ``wait_subscribers``, in that order (the last parsed).

    A node started in a one-token namespace (``-r __ns:=/uav1``) with ``uav`` left at its default
    is that namespace's UAV: its topics, ``/uav1/...``, then move with a remap of the namespace
    (the names are the topic table's, relative to the UAV namespace).

    Raises:
        ParameterError: for a UAV token that is not one, an unknown mode or a bad wait spec.
    """
    from uav_msgs_py.topics import DEFAULT_UAV, check_uav

    v = declare_specs(node, COMMON_SPECS)
    namespace = node.get_namespace().strip("/")
    if v["uav"] == DEFAULT_UAV and namespace and "/" not in namespace:
        v["uav"] = namespace
    try:
        check_uav(v["uav"])
    except ValueError as exc:
        raise ParameterError(f"parameter 'uav': {exc}") from None
    try:
        waits = discovery.parse_peer_spec(v["wait_subscribers"])
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    return v["uav"], v["mode"], v["startup_timeout_s"], waits


def parse_wait_spec(spec: str | Iterable[str]) -> dict[str, int]:
    """``'/uav0/tracks=3,/uav0/nav=2'`` (or a list of items) -> ``{'/uav0/tracks': 3, ...}``.

    Raises:
        ParameterError: on an item that is not ``topic=count`` with a count >= 0.
    """
    items = [i.strip() for i in spec.split(",") if i.strip()] if isinstance(spec, str) else list(spec)
    out: dict[str, int] = {}
    for item in items:
        topic, sep, count = item.rpartition("=")
        if not sep or not topic.startswith("/") or not count.isdigit():
            raise ParameterError(f"parameter 'wait_subscribers': {item!r} is not '/topic=count'")
        out[topic] = int(count)
    return out


def format_wait_spec(counts: dict[str, int]) -> str:
    """Inverse of :func:`parse_wait_spec`."""
    return ",".join(f"{t}={n}" for t, n in sorted(counts.items()))


# ============================================================================================
# Matching at start-up
# ============================================================================================


class _CountsSubscribers(Protocol):
    def get_subscription_count(self) -> int: ...


class _CountsPublishers(Protocol):
    def get_publisher_count(self) -> int: ...


def wait_for_matches(publishers: Mapping[str, tuple[Any, Peers]],
                     subscriptions: Mapping[str, tuple[Any, Peers]] | None = None,
                     timeout_s: float = 60.0, poll_s: float = 0.01,
                     ok: Callable[[], bool] = rclpy.ok, *, node: Node | None = None) -> float:
    """Block until every publisher has matched its subscribers (and every subscription its
    publishers); returns the seconds waited.  Discovery runs in DDS threads, so no spinning is
    needed here.

    Args:
        publishers: ``{topic: (publisher, peers)}``: the subscribers' node names, or a count.
        subscriptions: ``{topic: (subscription, peers)}``: the publishers' node names, or a count.
        timeout_s: how long to wait.
        poll_s: how often to look.
        ok: keep waiting while this returns True.
        node: the node owning the endpoints; with it, named peers are matched by node name
            (:func:`uav_msgs_py.discovery.wait_for_peers`: a passive viewer on the domain is not
            one of them); without it every peer spec must be a count.

    Raises:
        GraphTimeoutError: after ``timeout_s``, naming each topic that is short and by how much.
    """
    if node is not None:
        try:
            return discovery.wait_for_peers(node, publishers, subscriptions, timeout_s=timeout_s, poll_s=poll_s,
                                            ok=ok)
        except discovery.PeersNotMatchedError as exc:
            raise GraphTimeoutError(str(exc)) from None
    subscriptions = subscriptions or {}
    t0 = time.monotonic()
    while True:
        short = [f"{t}: {p.get_subscription_count()}/{n} subscribers"
                 for t, (p, n) in publishers.items() if p.get_subscription_count() < _count(n)]
        short += [f"{t}: {s.get_publisher_count()}/{n} publishers"
                  for t, (s, n) in subscriptions.items() if s.get_publisher_count() < _count(n)]
        waited = time.monotonic() - t0
        if not short:
            return waited
        if waited > timeout_s or not ok():
            raise GraphTimeoutError(f"graph not matched after {waited:.1f} s: " + "; ".join(short))
        time.sleep(poll_s)


def _count(peers: Peers) -> int:
    """How many peers a spec asks for (a count, or the number of names)."""
    return peers if isinstance(peers, int) else len(peers)


# ============================================================================================
# Dropped inputs: counted per topic and reason, logged (throttled), summed up at exit
# ============================================================================================

#: Why a node drops an input, besides the stepping rule's :data:`uav_msgs_py.stepping.DROP_REASONS`.
MALFORMED = "malformed"                  # the decoder refused it (layout, shape, NaN, frame id)
IMPLAUSIBLE = "implausible"              # well formed, outside the bounds of uav_msgs_py.plausibility
FOREIGN_PUBLISHER = "foreign publisher"  # a publisher of another node than the graph's own (counted once each)

#: How a node's drop summary line starts (:meth:`DropCounter.summary_line`).
DROPS_PREFIX = "drops: "


class DropCounter:
    """Convert a message or drop it; count every drop per topic and reason, log it (throttled).

    A :class:`MalformedMessageError` from a decoder or a check is counted (reason
    :data:`MALFORMED`, or :data:`IMPLAUSIBLE` for an
    :class:`~uav_msgs_py.plausibility.ImplausibleValueError`) and ``None`` returned; nothing
    else is caught.  The stepping rule's drops (stale, duplicate, future stamp, ...) reach it
    through :meth:`attach`.  :meth:`summary_line` is the machine-readable line every node prints
    at exit (:func:`run_node`).

    Attributes:
        counts: dropped messages per topic (every reason).
        reasons: drops per topic and reason (with foreign publishers, which are not messages).
    """

    def __init__(self, node: Node, throttle_s: float = 5.0) -> None:
        self.node = node
        self.counts: Counter[str] = Counter()
        self.reasons: dict[str, Counter[str]] = {}
        self.throttle_s = throttle_s
        self._last_log = -math.inf
        self._stream_topics: dict[tuple[int, str], str] = {}
        #: Called after each dropped message (:class:`ForeignPublishers` looks at the graph).
        self.on_message_drop: Callable[[], None] | None = None

    def convert(self, topic: str, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T | None:
        """``fn(*args, **kwargs)``, or None when it raises a :class:`MalformedMessageError` (counted)."""
        from uav_msgs_py.plausibility import ImplausibleValueError

        try:
            return fn(*args, **kwargs)
        except MalformedMessageError as exc:
            self.drop(topic, str(exc), IMPLAUSIBLE if isinstance(exc, ImplausibleValueError) else MALFORMED)
            return None

    def drop(self, topic: str, why: str, reason: str = MALFORMED, message: bool = True) -> None:
        """Count one dropped message of ``topic`` for ``reason`` and log ``why`` (throttled).

        ``message=False`` counts an event that is not a message (a foreign publisher) under
        :attr:`reasons` only, not in :attr:`counts`.
        """
        if message:
            self.counts[topic] += 1
            if self.on_message_drop is not None:
                self.on_message_drop()
        self.reasons.setdefault(topic, Counter())[reason] += 1
        now = time.monotonic()
        if now - self._last_log >= self.throttle_s:
            self._last_log = now
            self.node.get_logger().warning(f"dropped a message on {topic} ({reason}): {why} "
                                           f"(dropped so far: {json.dumps(self.summary(), sort_keys=True)})")

    def attach(self, sync: StampSync, stream: str, topic: str) -> None:
        """Count what ``sync``'s rules drop of ``stream`` as drops of ``topic``."""
        self._stream_topics[(id(sync), stream)] = topic
        key = id(sync)

        def on_drop(s: str, reason: str) -> None:
            self.drop(self._stream_topics.get((key, s), s), f"the stepping rule dropped it ({reason})", reason)

        sync.on_drop = on_drop

    def summary(self) -> dict[str, dict[str, int]]:
        """``{topic: {reason: count}}`` of every drop so far."""
        return {t: dict(sorted(c.items())) for t, c in sorted(self.reasons.items())}

    def summary_line(self) -> str:
        """``drops: {"<topic>": {"<reason>": n}}``: one line of JSON after :data:`DROPS_PREFIX`
        (``drops: {}`` when nothing was dropped)."""
        return DROPS_PREFIX + json.dumps(self.summary(), sort_keys=True)

    @property
    def total(self) -> int:
        """Messages dropped on every topic, for every reason."""
        return sum(self.counts.values())


#: The node name the graph API reports for an endpoint whose participant is not discovered yet.
_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


class ForeignPublishers:
    """Look at the publishers of a node's input topics: one whose node is not the graph's own
    (``expected[topic]``, the role's node name) is logged and counted once per endpoint
    (reason :data:`FOREIGN_PUBLISHER`).

    The graph is looked at when the node starts, after a dropped message (at most every
    ``min_interval_s``: a foreign publisher is the usual suspect) and at exit (:func:`run_node`),
    never on a timer in the stepping loop.  rclpy 7.1 does not tell a subscription callback which
    publisher sent a message (its message info has no publisher GID, and the EventsExecutor
    refuses two-argument callbacks), so a foreign publisher's messages cannot be told apart and
    refused one by one; they meet the checks every message meets (decode, bounds, stamp rules,
    first valid wins).

    Args:
        node: the node whose inputs are watched.
        drops: where foreign publishers are counted (and whose drops trigger a look).
        expected: ``{topic: node names allowed to publish it}``.
        min_interval_s: the least wall time between two looks triggered by drops, s.
    """

    def __init__(self, node: Node, drops: DropCounter, expected: Mapping[str, Iterable[str]],
                 min_interval_s: float = 1.0) -> None:
        self.node = node
        self.drops = drops
        self.expected = {t: frozenset(n) for t, n in expected.items()}
        self.seen: set[bytes] = set()
        self.min_interval_s = min_interval_s
        self._last = -math.inf
        drops.on_message_drop = self._after_drop
        self.check()

    def _after_drop(self) -> None:
        if time.monotonic() - self._last >= self.min_interval_s:
            self.check()

    def check(self) -> None:
        """Look at the graph once; count each new foreign publisher endpoint."""
        self._last = time.monotonic()
        for topic, names in self.expected.items():
            for info in self.node.get_publishers_info_by_topic(topic):
                gid = bytes(info.endpoint_gid)
                if info.node_name in names or gid in self.seen or info.node_name == _UNKNOWN_NODE:
                    continue  # an unknown name: discovery has not told it yet, look again later
                self.seen.add(gid)
                who = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                self.drops.drop(topic, f"publisher {who} is not the graph's {'/'.join(sorted(names))}",
                                FOREIGN_PUBLISHER, message=False)


class FrameAck:
    """A consumer's acknowledgements (flow control, :data:`uav_msgs_py.graph.ACK_KEYS`): the stamp
    of the last frame it has completely handled, published on its ack topic each time it moves
    (``std_msgs/Header``, the stamp; latched, :func:`uav_msgs_py.qos.qos_for_topic`).

    Args:
        node: the consumer's node.
        topic: its absolute ack topic (:func:`uav_msgs_py.graph.ack_topic`).
    """

    def __init__(self, node: Node, topic: str) -> None:
        from std_msgs.msg import Header

        from uav_msgs_py import qos

        self._header = Header
        self.topic = topic
        self.publisher = node.create_publisher(Header, topic, qos.qos_for_topic(topic))
        #: The stamp acknowledged last, ns (-1: nothing yet).
        self.last_ns = -1

    def handled(self, stamp_ns: int) -> None:
        """Acknowledge every frame up to ``stamp_ns`` (published only when it moves forward)."""
        if stamp_ns > self.last_ns:
            self.last_ns = stamp_ns
            msg = self._header()
            msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            self.publisher.publish(msg)


def declare_stamp_lead(node: Node, frame_period_s: float | None = None) -> int:
    """Declare ``max_stamp_lead_s`` (:data:`uav_msgs_py.stepping.MAX_STAMP_LEAD`) and return the
    lead an input's stamp may have on the node's clock, ns: the parameter, and at least
    :data:`uav_msgs_py.stepping.MIN_LEAD_FRAMES` frame periods when the node knows its period."""
    from uav_msgs_py.stepping import MAX_STAMP_LEAD, lead_ns

    return lead_ns(declare_specs(node, (MAX_STAMP_LEAD,))[MAX_STAMP_LEAD.name], frame_period_s)


def fail(node: Any, text: str, code: int) -> None:
    """End ``node`` (a :class:`uav_msgs_py.node_runner.GraphNode`) with exit ``code``: ``text``
    logged as an error and printed on stderr as ``<node name>: error: <text>`` (one line)."""
    node.get_logger().error(text)
    print(f"{node.get_name()}: error: {text}", file=sys.stderr, flush=True)
    node.exit_code = code


def clock_ns(node: Node) -> int:
    """The node's clock (sim time from ``/clock`` under ``use_sim_time``), ns."""
    return int(node.get_clock().now().nanoseconds)


# ============================================================================================
# Matching streams by stamp
# ============================================================================================


def subscribe_synced(node: Node, drops: DropCounter, sync: StampSync, stream: str, msg_type: Any,
                     topic: str, decode: Callable[[Any], tuple[int, Any]], on_frame: Callable[[], None],
                     qos_profile: Any, raw: bool = False, check: Callable[[Any], Any] | None = None,
                     now_ns: Callable[[], int] | None = None) -> Any:
    """Subscribe ``topic``: decode each message to ``(stamp_ns, value)`` and ``check`` the value
    (a malformed or implausible one is dropped and counted by ``drops``, never passed on), put it
    into ``sync`` as ``stream`` (at ``now_ns()`` for the lead rule; what the rules drop is counted
    too) and call ``on_frame`` (which pops the complete frames).  ``raw`` hands ``decode`` the
    CDR bytes, or the message itself when a node of the same process published it
    (:func:`subscribe_raw`: the :mod:`uav_msgs_py.wire.cdr` readers take both).  A
    ``sensor_msgs/PointCloud2`` is always subscribed raw: its CDR is read into a
    :class:`~uav_msgs_py.wire.cdr.CdrCloud`, which ``decode`` takes as it takes the message
    (:func:`~uav_msgs_py.wire.cdr.from_cloud_cdr`; no message objects are built)."""
    from sensor_msgs.msg import PointCloud2

    drops.attach(sync, stream, topic)
    if msg_type is PointCloud2 and not raw:
        from uav_msgs_py.wire.cdr import from_cloud_cdr

        decode, raw = from_cloud_cdr(decode), True

    def callback(msg: Any) -> None:
        got = drops.convert(topic, decode, msg)
        if got is None or (check is not None and drops.convert(topic, check, got[1]) is None):
            return
        if sync.put(stream, got[0], got[1], None if now_ns is None else now_ns()):
            on_frame()

    if raw:
        return subscribe_raw(node, msg_type, topic, callback, qos_profile)
    return node.create_subscription(msg_type, topic, callback, qos_profile)


def subscribe_raw(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None], qos_profile: Any) -> Any:
    """A raw subscription (``callback`` gets the CDR bytes) whose callback also takes the
    message object, which a publisher in the same process delivers as it is
    (:mod:`uav_msgs_py.intra`; the :mod:`uav_msgs_py.wire.cdr` readers take both)."""
    from uav_msgs_py import intra

    sub = node.create_subscription(msg_type, topic, callback, qos_profile, raw=True)
    intra.takes_messages(sub)
    return sub


def publish_each_frame(node: Any, sync: StampSync, publisher: Any, decide: Callable[[dict[str, Any], float], Any],
                       refused: tuple[type[Exception], ...], what: str, exit_code: int) -> None:
    """Answer every complete frame of ``sync`` with one point, stamped like the frame.

    ``decide(frame, t_s)`` returns the NED point; when it raises one of ``refused`` (a policy's
    bad output) the node fails with ``exit_code`` and a message naming ``what`` and the time.

    Args:
        node: the decision node (its ``exit_code`` stops the loop once set).
        sync: the node's stamp pairing.
        publisher: the point's publisher (``geometry_msgs/PointStamped``).
        decide: the policy call for one frame.
        refused: the exceptions that mean "refuse this output".
        what: names the policy in the message.
        exit_code: the node's exit code for a refused output.
    """
    from uav_msgs_py.wire.values import time_ns_to_s
    from uav_msgs_py.wire.writers import point_to_msg

    for key, frame in sync.pop_ready():
        if node.exit_code is not None:
            return
        t_s = time_ns_to_s(key)
        try:
            point = decide(frame, t_s)
        except refused as exc:
            fail(node, f"{what} at t = {t_s:.3f} s: {exc}", exit_code)
            return
        publisher.publish(point_to_msg(point, t_s))


def subscribe_tracks_and_nav(node: Node, drops: DropCounter, sync: StampSync, uav: str,
                             on_frame: Callable[[], None]) -> tuple[str, str]:
    """Subscribe a decision node's two inputs as the ``tracks`` and ``nav`` streams of ``sync``.

    Both are decoded and checked on arrival (:mod:`uav_msgs_py.plausibility`); the navigation
    solution is subscribed raw and decoded straight from the CDR, as ``nav_from_msg`` would.

    Args:
        node: the gimbal manager or path planner node.
        drops: its drop counter.
        sync: its stamp pairing, with the streams ``tracks`` and ``nav``.
        uav: the UAV namespace token.
        on_frame: called after each accepted message (pops the complete frames).

    Returns:
        ``(tracks topic, nav topic)``.
    """
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2

    from uav_msgs_py import plausibility as pl
    from uav_msgs_py import qos, topics
    from uav_msgs_py.wire.cdr import nav_from_cdr
    from uav_msgs_py.wire.readers import stamped_tracks_from_msg

    t_tracks, t_nav = topics.tracks_topic(uav), topics.nav_topic(uav)
    now = functools.partial(clock_ns, node)
    subscribe_synced(node, drops, sync, "tracks", PointCloud2, t_tracks, stamped_tracks_from_msg, on_frame,
                     qos.DATA_QOS, check=pl.check_tracks, now_ns=now)
    subscribe_synced(node, drops, sync, "nav", Odometry, t_nav, nav_from_cdr, on_frame, qos.DATA_QOS,
                     raw=True, check=pl.check_nav, now_ns=now)
    return t_tracks, t_nav


def subscribe_heard_navs(node: Node, drops: DropCounter, sync: StampSync, uav: str,
                         on_frame: Callable[[], None]) -> str:
    """Subscribe a team decision node's table of heard navigation solutions (the comms node's
    ``/<uav>/comms/navs``) as the ``navs`` stream of ``sync``; returns the topic."""
    from sensor_msgs.msg import PointCloud2

    from uav_msgs_py import qos, topics
    from uav_msgs_py.wire.readers import heard_navs_from_msg

    topic = topics.heard_navs_topic(uav)
    subscribe_synced(node, drops, sync, "navs", PointCloud2, topic, heard_navs_from_msg, on_frame, qos.DATA_QOS,
                     now_ns=functools.partial(clock_ns, node))
    return topic
