"""Every topic of the graph with its message type and QoS, in one list (recorders, tools).

:func:`graph_topics` is the single source of ``(topic, type, QoS)`` for anything that must
subscribe to the whole graph without knowing it, such as ``bringup.recorder``.  The names come
from :mod:`uav_msgs_py.topics`, the profiles from :mod:`uav_msgs_py.qos`; the types are the
ROS 2 interface names (``pkg/msg/Name``), which is also how rosbag2 and rosbags spell them.

Besides the table of :mod:`uav_msgs_py.topics` the list holds ``/world/cues``: the initial
cue of every target (sensor_msgs/PointCloud2, ``conversions.CUE_FIELDS``), published once by
the world node and latched (transient local), so a late joiner and the recorder still get it.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.qos import QoSProfile

from uav_msgs_py import qos, topics

#: ``/world/cues``: the initial cues (PointCloud2, transient local), world -> tracker.
WORLD_CUES_TOPIC: str = getattr(topics, "WORLD_CUES_TOPIC", "/world/cues")

POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
CLOCK = "rosgraph_msgs/msg/Clock"

#: Message type of every per-UAV topic, by its relative name (:data:`topics.UAV_TOPICS`).
UAV_TOPIC_TYPES: dict[str, str] = {
    topics.TRUTH: ODOMETRY,
    topics.NAV: ODOMETRY,
    topics.CAMERA_INFO: CAMERA_INFO,
    topics.GIMBAL_JOINT_STATES: JOINT_STATE,
    topics.DETECTIONS: POINT_CLOUD2,
    topics.TRACKS: POINT_CLOUD2,
    topics.POINT_OF_INTEREST: POINT_STAMPED,
    topics.GOAL: POINT_STAMPED,
    topics.MARKERS: MARKER_ARRAY,
}

#: Message type of every global topic.
GLOBAL_TOPIC_TYPES: dict[str, str] = {
    topics.CLOCK_TOPIC: CLOCK,
    topics.WORLD_TARGETS_TOPIC: POINT_CLOUD2,
    WORLD_CUES_TOPIC: POINT_CLOUD2,
}


def topic_qos(topic: str) -> QoSProfile:
    """The profile publishers of ``topic`` offer (and a matching subscriber requests).

    ``/world/cues`` is latched (:data:`uav_msgs_py.qos.LATCHED_QOS`); every other topic is
    :func:`uav_msgs_py.qos.qos_for_topic`.
    """
    if topic == WORLD_CUES_TOPIC:
        return qos.LATCHED_QOS
    return qos.qos_for_topic(topic)


def graph_topics(uav: str = topics.DEFAULT_UAV) -> list[tuple[str, str, QoSProfile]]:
    """Every topic of a one-UAV graph: ``(absolute name, type, QoS)``.

    Args:
        uav: the UAV namespace token (``uav0``).

    Returns:
        The global topics (``/clock``, ``/world/targets``, ``/world/cues``), then the UAV's
        topics in the order of :data:`uav_msgs_py.topics.UAV_TOPICS`.

    Raises:
        ValueError: for a UAV name that is not a ROS name token.
    """
    topics.check_uav(uav)
    out = [(name, msgtype, topic_qos(name)) for name, msgtype in GLOBAL_TOPIC_TYPES.items()]
    for rel in topics.UAV_TOPICS:
        name = topics.uav_topic(rel, uav)
        out.append((name, UAV_TOPIC_TYPES[rel], topic_qos(name)))
    return out


def graph_topics_multi(uavs: Iterable[str]) -> list[tuple[str, str, QoSProfile]]:
    """:func:`graph_topics` of several UAVs, the global topics once, in first-seen order."""
    seen: dict[str, tuple[str, str, QoSProfile]] = {}
    for uav in uavs:
        for entry in graph_topics(uav):
            seen.setdefault(entry[0], entry)
    return list(seen.values())
