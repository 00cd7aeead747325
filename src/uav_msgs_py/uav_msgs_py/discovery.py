"""Who is on the graph: the peers a publisher waits for by node name, and a second graph on the domain.

A count of matched subscribers cannot tell run_all's evaluation from a viewer (``ros2 topic
echo``, RViz) that subscribed to the same topic: with a viewer present, a publisher that waits
for *n* subscribers may start before one of the nodes it needs has matched, and the frames that
node misses are lost.  :func:`wait_for_peers` waits until the named nodes have an endpoint on
each topic (the graph API gives the node name of every endpoint) *and* the publisher has matched
at least that many subscribers; extra endpoints (a viewer) neither help nor block.

:func:`graph_nodes_present` finds the nodes of another graph on the domain (a node named
``world`` that is not ours) and :func:`foreign_publishers` its publishers (a topic of the graph
that someone already publishes); :mod:`bringup.run_all` refuses to share a domain with either.

The wait spec of the nodes' ``wait_subscribers`` parameter names the peers
(:func:`format_peer_spec`): ``'/uav0/tracks=gimbal_manager+path_planner+run_all_eval'``; the
count form ``'/uav0/tracks=3'`` of :func:`uav_msgs_py.node_support.parse_wait_spec` still
parses (:func:`parse_peer_spec` returns the count then).
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any, Literal

#: A topic's expected peers: their node names, or a bare count (the old form).
Peers = tuple[str, ...] | int

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class PeersNotMatchedError(RuntimeError):
    """The named peers did not appear within the timeout; the message names topics and nodes."""


def parse_peer_spec(spec: str | Iterable[str], parameter: str = "wait_subscribers") -> dict[str, Peers]:
    """``'/uav0/tracks=a+b,/uav0/nav=2'`` (or a list of items) -> ``{'/uav0/tracks': ('a', 'b'), '/uav0/nav': 2}``.

    Args:
        spec: comma-separated ``topic=name+name`` or ``topic=count`` items.
        parameter: the parameter ``spec`` is the value of, as the error names it.

    Returns:
        Each topic's expected peers (names in the given order, or a count).

    Raises:
        ValueError: on an item that is neither form (a relative topic, an empty or bad name).
    """
    items = [i.strip() for i in spec.split(",") if i.strip()] if isinstance(spec, str) else list(spec)
    out: dict[str, Peers] = {}
    for item in items:
        topic, sep, value = item.rpartition("=")
        if not sep or not topic.startswith("/"):
            raise ValueError(f"parameter {parameter!r}: {item!r} is not '/topic=name+name' or '/topic=count'")
        if value.isdigit():
            out[topic] = int(value)
            continue
        names = tuple(value.split("+"))
        bad = [n for n in names if not _NAME_RE.match(n)]
        if bad:
            raise ValueError(f"parameter {parameter!r}: {item!r}: {bad[0]!r} is not a node name")
        out[topic] = names
    return out


def format_peer_spec(peers: Mapping[str, Peers]) -> str:
    """Inverse of :func:`parse_peer_spec` (topics sorted; no names is the count 0)."""
    return ",".join(f"{t}={p if isinstance(p, int) else '+'.join(p) or 0}" for t, p in sorted(peers.items()))


def endpoint_nodes(node: Any, topic: str, kind: Literal["subscriptions", "publishers"]) -> Counter[str]:
    """How many subscriptions (or publishers) each node name has on ``topic``, as the graph knows.

    Args:
        node: an rclpy ``Node`` (its graph cache is read; no spinning needed).
        topic: absolute topic name.
        kind: which endpoints.

    Returns:
        ``Counter({node_name: endpoints})``.
    """
    get = node.get_subscriptions_info_by_topic if kind == "subscriptions" else node.get_publishers_info_by_topic
    return Counter(info.node_name for info in get(topic))


def missing_peers(node: Any, topic: str, want: Peers, kind: Literal["subscriptions", "publishers"],
                  matched: int) -> str | None:
    """What a topic still lacks, or None when every expected peer is there.

    Args:
        node: the rclpy node that owns the endpoint.
        topic: absolute topic name.
        want: the expected node names (or a count).
        kind: the kind of the *peer* endpoints (``'subscriptions'`` for a publisher's peers).
        matched: the endpoint's matched count (``get_subscription_count()`` of a publisher).

    Returns:
        ``'/t: no subscriber from node(s) a, b'``, ``'/t: 1/2 subscribers matched'`` or None.
    """
    noun = "subscriber" if kind == "subscriptions" else "publisher"
    if isinstance(want, int):
        return None if matched >= want else f"{topic}: {matched}/{want} {noun}s"
    seen = endpoint_nodes(node, topic, kind)
    absent = [n for n in dict.fromkeys(want) if seen[n] == 0]
    if absent:
        return f"{topic}: no {noun} from node(s) {', '.join(absent)}"
    if matched < len(want):
        return f"{topic}: {matched}/{len(want)} {noun}s matched"
    return None


def wait_for_peers(node: Any, publishers: Mapping[str, tuple[Any, Peers]],
                   subscriptions: Mapping[str, tuple[Any, Peers]] | None = None, *, timeout_s: float = 60.0,
                   poll_s: float = 0.01, ok: Callable[[], bool] | None = None) -> float:
    """Block until every publisher's named subscribers (and every subscription's named publishers)
    are on the graph and matched; returns the seconds waited.

    Args:
        node: the rclpy node owning the endpoints (its graph is read; discovery runs in DDS
            threads, so no spinning is needed).
        publishers: ``{topic: (publisher, peers)}``; peers are node names or a count.
        subscriptions: ``{topic: (subscription, peers)}``.
        timeout_s: how long to wait.
        poll_s: how often to look.
        ok: keep waiting while this returns True (default: the node's context is ok).

    Returns:
        Seconds waited.

    Raises:
        PeersNotMatchedError: after ``timeout_s`` (or when ``ok()`` turns False), naming each
            topic that is short and the nodes missing on it.
    """
    subscriptions = subscriptions or {}
    keep_going = ok if ok is not None else node.context.ok
    t0 = time.monotonic()
    while True:
        short = [m for t, (p, want) in publishers.items()
                 if (m := missing_peers(node, t, want, "subscriptions", p.get_subscription_count()))]
        short += [m for t, (s, want) in subscriptions.items()
                  if (m := missing_peers(node, t, want, "publishers", s.get_publisher_count()))]
        waited = time.monotonic() - t0
        if not short:
            return waited
        if waited > timeout_s or not keep_going():
            raise PeersNotMatchedError(f"graph not matched after {waited:.1f} s: " + "; ".join(short))
        time.sleep(poll_s)


def graph_nodes_present(node: Any, names: Collection[str]) -> list[str]:
    """The nodes named ``names`` on the graph that are not ``node`` itself (sorted, once each).

    A name equal to ``node``'s own counts only when the graph holds it twice (rclpy lists
    every node of the domain, ours too).
    """
    own = node.get_name()
    seen = Counter(n for n, _ in node.get_node_names_and_namespaces())
    return sorted(n for n in set(names) if seen[n] > (1 if n == own else 0))


def foreign_publishers(node: Any, topics: Collection[str]) -> list[str]:
    """The topics of ``topics`` that have a publisher on the graph that is not ``node``'s (sorted).

    Endpoints are known before node names are (both come through discovery, the names later),
    so a running graph shows here first; a viewer, which only subscribes, never does.
    """
    own = node.get_name()
    return sorted(t for t in set(topics)
                  if any(i.node_name != own for i in node.get_publishers_info_by_topic(t)))


def wait_for_foreign_nodes(node: Any, names: Collection[str], settle_s: float, poll_s: float = 0.02,
                           topics: Collection[str] = ()) -> list[str]:
    """Watch the graph for ``settle_s``: the nodes of :func:`graph_nodes_present` and the topics of
    :func:`foreign_publishers` seen, as ``['world', 'publisher on /clock', ...]``, as soon as any
    appears (an empty list after ``settle_s``)."""
    deadline = time.monotonic() + settle_s
    while True:
        found = graph_nodes_present(node, names) + [f"publisher on {t}" for t in foreign_publishers(node, topics)]
        if found or time.monotonic() >= deadline:
            return found
        time.sleep(poll_s)
