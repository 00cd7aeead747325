"""Topic names and frame ids of the graph (DESIGN.md, "Topics"; README.md is the contract).

Every per-UAV name is built from the UAV's namespace, e.g. ``nav_topic('uav0') ==
'/uav0/nav'``.  The relative names (``NAV``, ``TRACKS``, ...) are exported too, for a node
started inside its namespace (``--ros-args -r __ns:=/uav0``) that prefers relative names.

| topic | type | QoS (:mod:`uav_msgs_py.qos`) |
|---|---|---|
| ``/clock`` | rosgraph_msgs/Clock | ``CLOCK_QOS`` |
| ``/world/targets`` | sensor_msgs/PointCloud2 (id, x, y, z, vx, vy) | ``DATA_QOS`` |
| ``/<uav>/truth`` | nav_msgs/Odometry | ``DATA_QOS`` |
| ``/<uav>/nav`` | nav_msgs/Odometry (with covariance) | ``DATA_QOS`` |
| ``/<uav>/camera/camera_info`` | sensor_msgs/CameraInfo | ``LATCHED_QOS`` |
| ``/<uav>/gimbal/joint_states`` | sensor_msgs/JointState | ``DATA_QOS`` |
| ``/<uav>/camera/detections`` | sensor_msgs/PointCloud2 (id, u, v) | ``DATA_QOS`` |
| ``/<uav>/tracks`` | sensor_msgs/PointCloud2 (tracks) | ``DATA_QOS`` |
| ``/<uav>/gimbal/point_of_interest`` | geometry_msgs/PointStamped | ``DATA_QOS`` |
| ``/<uav>/goal`` | geometry_msgs/PointStamped | ``DATA_QOS`` |
| ``/<uav>/markers`` | visualization_msgs/MarkerArray | ``MARKER_QOS`` |

Frame ids: the world frame is ``map`` (ENU, REP-103); per UAV ``<uav>/base_link`` (FLU body),
``<uav>/gimbal`` and ``<uav>/camera_optical`` (x right, y down, z along the optical axis:
REP-103's optical frame, which is also the paper's camera frame of Eqs. (2)-(3)).
"""

from __future__ import annotations

import re

#: Default UAV namespace of a single-UAV run.
DEFAULT_UAV = "uav0"

# ---- global topics -------------------------------------------------------------------------
CLOCK_TOPIC = "/clock"
WORLD_TARGETS_TOPIC = "/world/targets"
#: Initial cues (sensor_msgs/PointCloud2: id, x, y, vx, vy, sigma_p, sigma_v; latched), world -> tracker.
WORLD_CUES_TOPIC = "/world/cues"

# ---- per-UAV topics, relative to the UAV namespace -----------------------------------------
TRUTH = "truth"
NAV = "nav"
CAMERA_INFO = "camera/camera_info"
GIMBAL_JOINT_STATES = "gimbal/joint_states"
DETECTIONS = "camera/detections"
TRACKS = "tracks"
POINT_OF_INTEREST = "gimbal/point_of_interest"
GOAL = "goal"
MARKERS = "markers"

#: Every per-UAV relative topic name, in the order of the table above.
# fmt: off
UAV_TOPICS: tuple[str, ...] = (
    TRUTH, NAV, CAMERA_INFO, GIMBAL_JOINT_STATES, DETECTIONS, TRACKS, POINT_OF_INTEREST, GOAL,
    MARKERS,
)
# fmt: on

# ---- frames and joints ---------------------------------------------------------------------
#: The world frame: ENU, metres (REP-103).
MAP_FRAME = "map"
#: Joint names of ``/<uav>/gimbal/joint_states`` (plain names: the topic is namespaced).
GIMBAL_AZIMUTH_JOINT = "gimbal_azimuth"
GIMBAL_ELEVATION_JOINT = "gimbal_elevation"
GIMBAL_JOINTS: tuple[str, str] = (GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT)

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def check_uav(uav: str) -> str:
    """Validate a UAV namespace token (``uav0``; no slashes) and return it.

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
    """The absolute name of a per-UAV topic: ``uav_topic(NAV, 'uav0') == '/uav0/nav'``."""
    return f"{uav_namespace(uav)}/{relative}"


def truth_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/truth``: nav_msgs/Odometry, the UAV's true state (world -> sensor, evaluation)."""
    return uav_topic(TRUTH, uav)


def nav_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/nav``: nav_msgs/Odometry, the noisy navigation solution with covariance."""
    return uav_topic(NAV, uav)


def camera_info_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/camera/camera_info``: sensor_msgs/CameraInfo, latched (transient local)."""
    return uav_topic(CAMERA_INFO, uav)


def gimbal_joint_states_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/gimbal/joint_states``: sensor_msgs/JointState (azimuth, elevation, usable)."""
    return uav_topic(GIMBAL_JOINT_STATES, uav)


def detections_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/camera/detections``: sensor_msgs/PointCloud2 (id, u, v), empty when none."""
    return uav_topic(DETECTIONS, uav)


def tracks_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/tracks``: sensor_msgs/PointCloud2 of every track with its covariance."""
    return uav_topic(TRACKS, uav)


def point_of_interest_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/gimbal/point_of_interest``: geometry_msgs/PointStamped in ``map``."""
    return uav_topic(POINT_OF_INTEREST, uav)


def goal_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/goal``: geometry_msgs/PointStamped in ``map`` (path planner -> autopilot)."""
    return uav_topic(GOAL, uav)


def markers_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/markers``: visualization_msgs/MarkerArray (FOV footprint, ellipses, path)."""
    return uav_topic(MARKERS, uav)


def base_link_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/base_link``: the FLU body frame, ``child_frame_id`` of truth and nav."""
    return f"{check_uav(uav)}/base_link"


def gimbal_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/gimbal``: the gimbal frame of Eq. (1)."""
    return f"{check_uav(uav)}/gimbal"


def camera_optical_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/camera_optical``: x right, y down, z forward; CameraInfo and detections."""
    return f"{check_uav(uav)}/camera_optical"
