"""QoS profiles of the graph, chosen per stream (never left to the defaults).

Compatibility rules that shaped these choices (DDS request/offer): a RELIABLE publisher
serves both RELIABLE and BEST_EFFORT subscriptions, a BEST_EFFORT publisher serves only
BEST_EFFORT ones; a TRANSIENT_LOCAL publisher serves both durabilities, a VOLATILE publisher
serves only VOLATILE subscriptions.  So every publisher here offers the stronger policy, and
a subscriber (or a recorder) that uses the same profile always matches.

* :data:`DATA_QOS` for every per-frame stream (targets, truth, nav, joint_states,
  detections, tracks, point_of_interest, goal): RELIABLE, KEEP_LAST 50, VOLATILE.  In
  lockstep the world waits for replies stamped k before it steps to k+1, so a single lost
  message stalls the run: reliability is required.  Only one or two messages per stream are
  ever outstanding in lockstep; the depth of 50 (5 s at 10 Hz) covers real-time mode and a
  slow recorder without dropping, at no cost when idle.  VOLATILE: a late joiner must not
  receive stale frames (nodes wait for matched endpoints before the first step instead).
* :data:`LATCHED_QOS` for the camera info and the initial cues: RELIABLE, KEEP_LAST 1,
  TRANSIENT_LOCAL.
  It is published once (or on change) and a late-joining tracker must still get it.
  Subscribers must request TRANSIENT_LOCAL to receive the stored sample.
* :data:`CLOCK_QOS` for ``/clock``: RELIABLE, KEEP_LAST 50, VOLATILE.  rclpy's own
  ``TimeSource`` (``use_sim_time``) subscribes BEST_EFFORT depth 1, which a reliable
  publisher serves (only the latest time matters to a clock: a node's "now" jumps to the
  newest tick and sim-time timers fire on the jump).  The writer keeps 50 ticks, as the data
  streams do, so that a reliable recorder that lags a few frames still gets every tick: with
  depth 1 a bag of a fast lockstep run misses ticks (docs/design-notes.md).  In lockstep no tick is lost in effect, because nothing is decided from
  ``/clock``: every node steps on its data messages and stamps each reply with the stamp of
  the message it answers (never with ``get_clock().now()``), so even a dropped best-effort
  tick cannot desynchronise the loop.
* :data:`MARKER_QOS` for ``markers``: RELIABLE, KEEP_LAST 10, VOLATILE, what RViz and
  Foxglove request by default.  Visualisation must never hold up the loop: with KEEP_LAST a
  full writer history drops its oldest sample instead of making ``publish`` wait for a slow
  reader (the same holds for :data:`DATA_QOS`; lockstep is enforced by the world waiting for
  replies, not by the transport).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uav_msgs_py import graph

#: Depth of the per-frame streams (5 s at 10 Hz).
DATA_DEPTH = 50


def data_qos(depth: int = DATA_DEPTH) -> QoSProfile:
    """Per-frame data stream: RELIABLE, KEEP_LAST ``depth``, VOLATILE (see module docstring)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


#: Per-frame data streams: RELIABLE, KEEP_LAST 50, VOLATILE.
DATA_QOS: QoSProfile = data_qos()

#: Latched state (camera info, cues): RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL.
LATCHED_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: ``/clock`` publisher: RELIABLE, KEEP_LAST 50, VOLATILE (serves rclpy's BEST_EFFORT TimeSource).
CLOCK_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The world's subscriptions to the consumers' acknowledgements (published with
#: :data:`LATCHED_QOS`, :func:`uav_msgs_py.graph.ack_topic`): transient local, so a late match
#: still delivers the last one; deeper than 1, so that copies from another publisher cannot
#: overwrite a real acknowledgement before the world has read it.
ACK_READER_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=DATA_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: Visualisation: RELIABLE, KEEP_LAST 10, VOLATILE.
MARKER_QOS: QoSProfile = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


_PROFILES: dict[graph.QosKind, QoSProfile] = {
    "data": DATA_QOS, "latched": LATCHED_QOS, "clock": CLOCK_QOS, "marker": MARKER_QOS,
}


def profile(kind: graph.QosKind) -> QoSProfile:
    """The profile of a QoS kind of the topic table (:data:`uav_msgs_py.graph.TOPICS`)."""
    return _PROFILES[kind]


def qos_for_topic(topic: str) -> QoSProfile:
    """The profile of any topic of the graph, by name (for recorders and generic tools).

    Args:
        topic: an absolute topic name such as ``'/uav0/tracks'`` or ``'/clock'``.

    Returns:
        The profile of the topic's row in :data:`uav_msgs_py.graph.TOPICS` (any UAV
        namespace), :data:`DATA_QOS` for a topic that is not in the table.
    """
    row = graph.lookup(topic)
    return DATA_QOS if row is None else _PROFILES[row.qos]
