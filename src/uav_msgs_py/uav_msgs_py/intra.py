"""In-process delivery between the nodes of one process (intra-process comms, as rclcpp's).

When several graph nodes share a process (:func:`uav_msgs_py.node_runner.run_nodes`: the
``--processes one`` and ``per-uav`` layouts), a message one of them publishes reaches the
subscribers in the same process through an :class:`IntraBus`: the message object itself, queued
per subscription and handed to its callback by :meth:`IntraBus.spin_some` in the executor's
loop, never serialised, sent through DDS or decoded from CDR.  The message goes out on DDS too
whenever DDS has a matched subscriber (another process: the evaluation, the recorder, a viewer,
a user's node), and always for a transient-local publisher (a late joiner outside the process
gets the latched message from DDS).

So that a local subscriber does not get a DDS copy as well, the process's DDS participant
ignores its own endpoints (Fast DDS's ``fastdds.ignore_local_endpoints``, :func:`configure_dds`,
set before rclpy starts): DDS then matches and delivers only between processes, and this bus
only inside one.  Without that guarantee (another RMW, a profiles file of the user's, a process
that started rclpy before: :func:`ignores_local_endpoints` probes it) there is no bus and the
nodes talk through DDS as they do in a process of their own.  Fast DDS reads the profile once per
process: a process whose DDS ignores its own endpoints but that has no bus (``UAV_INTRA=0`` after
an earlier run with the bus) ends at start with :class:`LocalEndpointsIgnoredError`
(:func:`attach`), and the profile variable leaves the environment once the participant is made
(:func:`unset_dds`: child processes do not inherit it).

The bus carries topics only: since DDS ignores the process's own endpoints, a service or action
client and its server in one process do not match (the graph's nodes use none; a node's
parameter services still answer clients in other processes).

What a subscriber sees is what DDS would give it:

* order: the deliveries of the process run first in, first out, in publishing order;
* QoS: a subscription's history keeps the last ``depth`` messages (``KEEP_LAST``; a newer one
  evicts the oldest not yet handled, as a DDS reader's history does), a transient-local
  subscription gets the last ``depth`` messages of a transient-local publisher that published
  before it existed, and an incompatible pair (a best-effort publisher and a reliable
  subscription, a volatile publisher and a transient-local subscription) does not match;
* counts: ``get_subscription_count()`` of a publisher and ``get_publisher_count()`` of a
  subscription add the matched endpoints of the process to DDS's (the start-up waits count them);
* raw subscriptions: those declared to take message objects too (:meth:`IntraBus.takes_messages`;
  the :mod:`uav_msgs_py.wire.cdr` readers take either) get the message, any other one its CDR
  bytes (``rclpy.serialization.serialize_message``).

A local subscriber receives the published object itself, shared with the other local
subscribers: a publisher must not change a message after publishing it, nor a subscriber a
message it received (the graph's nodes build a new message per publish and only read theirs;
the arrays the :mod:`uav_msgs_py.wire` readers return over a message's memory are read-only, so
an in-place edit raises instead of changing another subscriber's input).

:func:`install` routes every ``create_publisher``/``create_subscription`` of the nodes of one
context through the bus (a patch of ``rclpy.node.Node``'s methods, undone by :func:`uninstall`),
so rclpy's own endpoints (the ``/clock`` subscription of the time source) take part too.
"""

from __future__ import annotations

import os
import tempfile
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uav_msgs_py.errors import UavMsgsError

__all__ = ["DDS_PROFILE", "ENV", "IntraBus", "LocalEndpointsIgnoredError", "active_bus", "attach", "compatible",
           "configure_dds", "ignores_local_endpoints", "install", "profile_path", "takes_messages", "uninstall",
           "unset_dds"]

#: ``UAV_INTRA=0`` in a process's environment turns the bus off (every message through DDS).
ENV = "UAV_INTRA"

#: The Fast DDS profile a process of several nodes runs with: its participant ignores its own endpoints.
DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="uav_geoloc_intra" is_default_profile="true">
      <rtps>
        <propertiesPolicy>
          <properties>
            <property><name>fastdds.ignore_local_endpoints</name><value>true</value></property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>
  </profiles>
</dds>
"""

_FASTRTPS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def profile_path() -> Path:
    """Where :func:`configure_dds` writes :data:`DDS_PROFILE` (the system's temporary directory)."""
    return Path(tempfile.gettempdir()) / "uav_geoloc_intra_fastdds.xml"


def configure_dds(environ: dict[str, str] | None = None) -> bool:
    """Make this process's DDS participant ignore its own endpoints (:data:`DDS_PROFILE`), before
    rclpy starts; True when it is set (the bus may then run), False when it cannot be: ``UAV_INTRA=0``,
    an RMW other than Fast DDS, or a profiles file of the user's in the environment (a variable
    naming :func:`profile_path`, left by an earlier call, is this module's own, not the user's).

    Args:
        environ: the environment to set (default ``os.environ``, which Fast DDS reads at ``rclpy.init``).
    """
    env = os.environ if environ is None else environ
    if env.get(ENV, "1") == "0" or env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") not in _FASTRTPS:
        return False
    path = profile_path()
    if any(env.get(v) and env[v] != str(path) for v in _PROFILE_VARS):
        return False
    try:
        if not path.exists() or path.read_text() != DDS_PROFILE:
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(DDS_PROFILE)
            tmp.replace(path)
    except OSError:
        return False
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return True


def unset_dds(environ: dict[str, str] | None = None) -> None:
    """Take :func:`configure_dds`'s profiles variable out of the environment again (once the
    process's participant is made: its first node), so that child processes do not inherit it; a
    user's own profiles file stays.

    Args:
        environ: the environment (default ``os.environ``).
    """
    env = os.environ if environ is None else environ
    for v in _PROFILE_VARS:
        if env.get(v) == str(profile_path()):
            del env[v]


class LocalEndpointsIgnoredError(UavMsgsError, RuntimeError):
    """The process's DDS participant ignores its own endpoints but it has no bus: its nodes could
    not hear each other (the message names the profiles file)."""


def attach(context: Any, wanted: bool) -> IntraBus | None:
    """The process's bus, probed (:func:`ignores_local_endpoints`, which makes the process's
    participant; :func:`unset_dds` then): installed (:func:`install`) when ``wanted`` and DDS
    ignores the process's own endpoints, None when DDS matches them.

    Args:
        context: the started rclpy context of the process's nodes.
        wanted: :func:`configure_dds` returned True (several nodes, a bus allowed).

    Returns:
        The installed bus, or None (the nodes talk through DDS).

    Raises:
        LocalEndpointsIgnoredError: DDS ignores the process's own endpoints and no bus is
            wanted (``UAV_INTRA=0``, a user's profiles file that sets ``ignore_local_endpoints``,
            or a process whose Fast DDS read :data:`DDS_PROFILE` before): the nodes would never
            match each other.
    """
    try:
        ignored = ignores_local_endpoints(context)
    finally:
        unset_dds()  # the participant is made (the probe's node): no child inherits the profile
    if not ignored:
        return None
    if wanted:
        return install(context)
    files = [f"{v}={os.environ[v]}" for v in _PROFILE_VARS if os.environ.get(v)]
    source = f"from {', '.join(files)}" if files else "from a profile Fast DDS read earlier in this process"
    off = f" ({ENV}=0)" if os.environ.get(ENV) == "0" else ""
    raise LocalEndpointsIgnoredError(
        f"this process's DDS participant ignores its own endpoints (fastdds.ignore_local_endpoints, {source})"
        f" but it has no intra-process bus{off}: its nodes could not hear each other; run them without"
        " that profile")


def ignores_local_endpoints(context: Any) -> bool:
    """Whether DDS leaves the endpoints of this process unmatched with each other (:func:`configure_dds`
    took effect: Fast DDS reads its profiles once per process, so not in a process that started
    rclpy before): a probe publisher and subscription on a private topic, looked at right after
    they are made (Fast DDS matches the endpoints of one participant as it makes them).

    Args:
        context: the started rclpy context whose participant is probed (call before :func:`install`).
    """
    from rclpy.node import Node
    from std_msgs.msg import Header

    name = f"intra_probe_{os.getpid()}"
    node = Node(name, context=context, use_global_arguments=False, start_parameter_services=False,
                enable_rosout=False)
    try:
        publisher = node.create_publisher(Header, f"/_{name}", 1)
        node.create_subscription(Header, f"/_{name}", lambda _msg: None, 1)
        return bool(publisher.get_subscription_count() == 0)
    finally:
        node.destroy_node()


def compatible(pub_qos: Any, sub_qos: Any) -> bool:
    """Whether DDS would match a publisher of ``pub_qos`` with a subscription of ``sub_qos``
    (reliability and durability; the graph sets no deadline or liveliness)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    if pub_qos.reliability == ReliabilityPolicy.BEST_EFFORT and sub_qos.reliability == ReliabilityPolicy.RELIABLE:
        return False
    return not (pub_qos.durability == DurabilityPolicy.VOLATILE
                and sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)


def _keeps(qos: Any) -> int | None:
    """How many messages a history of ``qos`` keeps (None: all)."""
    from rclpy.qos import HistoryPolicy

    return None if qos.history == HistoryPolicy.KEEP_ALL else max(int(qos.depth), 1)


def _transient(qos: Any) -> bool:
    from rclpy.qos import DurabilityPolicy

    return bool(qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)


class _Reader:
    """A subscription of the process: its callback, its history of undelivered messages."""

    __slots__ = ("callback", "handle", "history", "messages", "qos", "raw", "topic")

    def __init__(self, handle: Any, topic: str, callback: Callable[[Any], None], qos: Any, raw: bool) -> None:
        self.handle = handle
        self.topic = topic
        self.callback = callback
        self.qos = qos
        self.raw = raw
        self.messages = False  # a raw callback that takes message objects too
        self.history: deque[Any] = deque(maxlen=_keeps(qos))


class _Writer:
    """A publisher of the process: its DDS side, its latched history (transient local)."""

    __slots__ = ("dds_count", "dds_publish", "handle", "history", "msg_type", "qos", "readers", "topic", "transient")

    def __init__(self, handle: Any, topic: str, qos: Any) -> None:
        self.handle = handle
        self.topic = topic
        self.qos = qos
        self.msg_type: type = handle.msg_type
        self.dds_publish: Callable[[Any], None] = handle.publish
        self.dds_count: Callable[[], int] = handle.get_subscription_count
        self.transient = _transient(qos)
        self.history: deque[Any] = deque(maxlen=_keeps(qos) if self.transient else 0)
        self.readers: list[_Reader] = []  # the matched readers of the process


class IntraBus:
    """The publishers and subscriptions of one process's nodes, and the deliveries between them.

    :meth:`add_publisher` and :meth:`add_subscription` take the rclpy endpoints (anything with
    ``msg_type``, ``publish`` and ``get_subscription_count``, or ``get_publisher_count``) and replace, on that
    object, ``publish`` and the match counts by the bus's; :meth:`spin_some` runs the pending
    deliveries.  Endpoints may be added from several threads (the nodes' start-up); deliveries
    run in the thread that calls :meth:`spin_some`.
    """

    def __init__(self) -> None:
        self._writers: dict[str, list[_Writer]] = {}
        self._readers: dict[str, list[_Reader]] = {}
        self._by_handle: dict[int, _Reader] = {}
        self._pending: deque[_Reader] = deque()
        self._lock = threading.Lock()
        #: Messages handed to local subscribers, and messages written to DDS, so far.
        self.delivered = 0
        self.sent_dds = 0

    # ---- endpoints ------------------------------------------------------------------------

    def add_publisher(self, publisher: Any, topic: str, qos: Any) -> None:
        """Route ``publisher``'s ``publish`` through the bus; its subscription count adds the
        matched subscriptions of the process."""
        w = _Writer(publisher, topic, qos)
        with self._lock:
            w.readers = [r for r in self._readers.get(topic, ()) if compatible(qos, r.qos)]
            self._writers.setdefault(topic, []).append(w)
        publisher.publish = lambda msg: self.publish(w, msg)
        publisher.get_subscription_count = lambda: w.dds_count() + len(w.readers)

    def add_subscription(self, subscription: Any, topic: str, callback: Callable[[Any], None], qos: Any,
                         raw: bool = False) -> None:
        """Deliver the messages the process publishes on ``topic`` to ``callback``; the
        subscription's publisher count adds the matched publishers of the process.  A
        transient-local subscription gets what the process's transient-local publishers hold."""
        r = _Reader(subscription, topic, callback, qos, raw)
        dds_count = subscription.get_publisher_count
        with self._lock:
            self._readers.setdefault(topic, []).append(r)
            self._by_handle[id(subscription)] = r
            writers = [w for w in self._writers.get(topic, ()) if compatible(w.qos, qos)]
            for w in writers:
                w.readers = [*w.readers, r]
                if _transient(qos):
                    for msg in w.history:
                        r.history.append(msg)
                        self._pending.append(r)
        subscription.get_publisher_count = lambda: dds_count() + sum(
            1 for w in self._writers.get(topic, ()) if r in w.readers)

    def takes_messages(self, subscription: Any) -> None:
        """A raw ``subscription`` whose callback also takes the message object (the
        :mod:`uav_msgs_py.wire.cdr` readers do): it gets the message, not its CDR."""
        r = self._by_handle.get(id(subscription))
        if r is not None:
            r.messages = True

    def remove(self, endpoint: Any) -> None:
        """Forget a publisher or subscription (destroyed)."""
        with self._lock:
            r = self._by_handle.pop(id(endpoint), None)
            if r is not None:
                self._readers[r.topic].remove(r)
                for w in self._writers.get(r.topic, ()):
                    w.readers = [x for x in w.readers if x is not r]
                r.history.clear()
            for topic, writers in self._writers.items():
                for w in writers:
                    if w.handle is endpoint:
                        w.readers = []
                self._writers[topic] = [w for w in writers if w.handle is not endpoint]

    # ---- messages -------------------------------------------------------------------------

    def publish(self, writer: _Writer, msg: Any) -> None:
        """Queue ``msg`` for each matched reader of the process; write it on DDS when DDS has a
        matched subscriber, or always for a transient-local publisher.  As rclpy's ``publish``,
        ``msg`` is a message of the publisher's type or its CDR bytes (the local readers get the
        message it decodes to).

        Raises:
            TypeError: rclpy's, for anything else (before any delivery).
        """
        cdr = None
        if not isinstance(msg, writer.msg_type):
            if not isinstance(msg, bytes):
                raise TypeError(f"Expected {writer.msg_type}, got {type(msg)}")
            from rclpy.serialization import deserialize_message

            cdr, msg = msg, deserialize_message(msg, writer.msg_type)
        for r in writer.readers:
            r.history.append(msg)
            self._pending.append(r)
        self.delivered += len(writer.readers)
        if writer.transient:
            writer.history.append(msg)
        if writer.transient or writer.dds_count() > 0:
            writer.dds_publish(msg if cdr is None else cdr)
            self.sent_dds += 1

    def pending(self) -> int:
        """Deliveries waiting for :meth:`spin_some`."""
        return len(self._pending)

    def spin_some(self) -> int:
        """Run the deliveries pending now, first in first out (those they queue wait for the
        next call); returns how many ran.  A reader whose history a newer message evicted
        from gets that one (and nothing for the evicted event)."""
        n = len(self._pending)
        ran = 0
        for _ in range(n):
            r = self._pending.popleft()
            if not r.history:
                continue
            msg = r.history.popleft()
            if r.raw and not r.messages:
                from rclpy.serialization import serialize_message

                msg = serialize_message(msg)
            r.callback(msg)
            ran += 1
        return ran


# ============================================================================================
# The process's bus: rclpy's Node methods routed through it
# ============================================================================================

_ACTIVE: list[tuple[IntraBus, Any, dict[str, Any]]] = []  # (bus, context, Node's original methods)


def active_bus() -> IntraBus | None:
    """The bus :func:`install` set up in this process, or None."""
    return _ACTIVE[0][0] if _ACTIVE else None


def takes_messages(subscription: Any) -> None:
    """:meth:`IntraBus.takes_messages` on the process's bus (nothing without one)."""
    bus = active_bus()
    if bus is not None:
        bus.takes_messages(subscription)


def install(context: Any) -> IntraBus:
    """Route the endpoints of every node of ``context`` through a new :class:`IntraBus` (a patch
    of ``rclpy.node.Node``'s ``create_publisher``, ``create_subscription``, ``destroy_publisher``
    and ``destroy_subscription``; the nodes of other contexts are left as they are).  Call it after
    :func:`configure_dds` returned True, ``rclpy.init`` and :func:`ignores_local_endpoints`
    returned True, before the nodes are built.

    Raises:
        RuntimeError: when a bus is installed already.
    """
    from rclpy.node import Node

    if _ACTIVE:
        raise RuntimeError("an intra-process bus is installed already")
    bus = IntraBus()
    names = ("create_publisher", "create_subscription", "destroy_publisher", "destroy_subscription")
    original = {n: getattr(Node, n) for n in names}

    def create_publisher(node: Any, msg_type: Any, topic: str, qos_profile: Any, *args: Any, **kwargs: Any) -> Any:
        pub = original["create_publisher"](node, msg_type, topic, qos_profile, *args, **kwargs)
        if node.context is context:
            bus.add_publisher(pub, pub.topic_name, pub.qos_profile)
        return pub

    def create_subscription(node: Any, msg_type: Any, topic: str, callback: Callable[[Any], None], qos_profile: Any,
                            *args: Any, **kwargs: Any) -> Any:
        sub = original["create_subscription"](node, msg_type, topic, callback, qos_profile, *args, **kwargs)
        if node.context is context:
            bus.add_subscription(sub, sub.topic_name, callback, sub.qos_profile, raw=bool(kwargs.get("raw", False)))
        return sub

    def destroy_publisher(node: Any, publisher: Any) -> Any:
        bus.remove(publisher)
        return original["destroy_publisher"](node, publisher)

    def destroy_subscription(node: Any, subscription: Any) -> Any:
        bus.remove(subscription)
        return original["destroy_subscription"](node, subscription)

    for name, fn in (("create_publisher", create_publisher), ("create_subscription", create_subscription),
                     ("destroy_publisher", destroy_publisher), ("destroy_subscription", destroy_subscription)):
        setattr(Node, name, fn)
    _ACTIVE.append((bus, context, original))
    return bus


def uninstall() -> None:
    """Undo :func:`install` (rclpy's methods restored; the endpoints made so far keep the bus's)."""
    from rclpy.node import Node

    while _ACTIVE:
        _, _, original = _ACTIVE.pop()
        for name, fn in original.items():
            setattr(Node, name, fn)
