"""Topic names and frame ids of the graph, as constants and per-UAV functions.

The names are views of the topic table :data:`uav_msgs_py.graph.TOPICS` (name, type, QoS,
publisher and subscribers of every topic; DESIGN.md, "Topics"; README.md is the contract).
Every per-UAV name is built from the UAV's namespace, e.g. ``nav_topic('uav0') ==
'/uav0/nav'``.  The relative names (``NAV``, ``TRACKS``, ...) are exported too, for a node
started inside its namespace (``--ros-args -r __ns:=/uav0``) that prefers relative names.

Frame ids: the world frame is ``map`` (ENU, REP-103); per UAV ``<uav>/base_link`` (FLU body),
``<uav>/base_link_nav`` (the body where the navigation solution puts it), ``<uav>/gimbal`` and
``<uav>/camera_optical`` (x right, y down, z along the optical axis: REP-103's optical frame,
which is also the paper's camera frame of Eqs. (2)-(3)).  The TF tree joining them is
:mod:`uav_geoloc_sim.tf_tree`'s.
"""

from __future__ import annotations

from uav_msgs_py.graph import BY_KEY, DEFAULT_UAV, TOPICS, check_uav, uav_namespace, uav_topic

__all__ = ["DEFAULT_UAV", "check_uav", "uav_namespace", "uav_topic"]

# ---- global topics -------------------------------------------------------------------------
CLOCK_TOPIC = BY_KEY["clock"].name
WORLD_TARGETS_TOPIC = BY_KEY["targets"].name
#: Initial cues (sensor_msgs/PointCloud2: id, x, y, vx, vy, sigma_p, sigma_v; latched), world -> tracker.
WORLD_CUES_TOPIC = BY_KEY["cues"].name
#: The TF tree (tf2_msgs/TFMessage): per frame, and latched (uav_geoloc_sim.tf_node).
TF_TOPIC = BY_KEY["tf"].name
TF_STATIC_TOPIC = BY_KEY["tf_static"].name

# ---- per-UAV topics, relative to the UAV namespace -----------------------------------------
TRUTH = BY_KEY["truth"].name
NAV = BY_KEY["nav"].name
CAMERA_INFO = BY_KEY["camera_info"].name
GIMBAL_JOINT_STATES = BY_KEY["joint_states"].name
DETECTIONS = BY_KEY["detections"].name
DETECTIONS_GROUND = BY_KEY["detections_ground"].name
TRACKS = BY_KEY["tracks"].name
POINT_OF_INTEREST = BY_KEY["point_of_interest"].name
GOAL = BY_KEY["goal"].name
MARKERS = BY_KEY["markers"].name
#: The team's link (two or more UAVs), comms node -> the receiving UAV's tracker and decisions.
DELIVERED = BY_KEY["delivered"].name
HEARD_NAVS = BY_KEY["heard_navs"].name

#: Every per-UAV relative topic name of a one-UAV graph, in table order.
UAV_TOPICS: tuple[str, ...] = tuple(t.name for t in TOPICS if t.per_uav and not t.team)
#: The per-UAV relative names a team adds (the comms node's outputs), in table order.
TEAM_TOPICS: tuple[str, ...] = tuple(t.name for t in TOPICS if t.per_uav and t.team)

# ---- frames and joints ---------------------------------------------------------------------
#: The world frame: ENU, metres (REP-103).
MAP_FRAME = "map"
#: Joint names of ``/<uav>/gimbal/joint_states`` (plain names: the topic is namespaced).
GIMBAL_AZIMUTH_JOINT = "gimbal_azimuth"
GIMBAL_ELEVATION_JOINT = "gimbal_elevation"
GIMBAL_JOINTS: tuple[str, str] = (GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT)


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


def detections_ground_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/camera/detections_ground``: sensor_msgs/PointCloud2 (id, x, y, z) in ``map``:
    where each detection's line of sight meets the ground (Eq. (8), the navigation solution)."""
    return uav_topic(DETECTIONS_GROUND, uav)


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


def delivered_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/comms/delivered``: sensor_msgs/PointCloud2, the other aircraft's measurements the
    link delivered to this UAV this frame (``uav_msgs_py.wire.layouts.MEASUREMENT_FIELDS``)."""
    return uav_topic(DELIVERED, uav)


def heard_navs_topic(uav: str = DEFAULT_UAV) -> str:
    """``/<uav>/comms/navs``: sensor_msgs/PointCloud2, every aircraft's latest navigation solution
    this UAV has heard (its own of the frame; ``uav_msgs_py.wire.layouts.TEAM_NAV_FIELDS``)."""
    return uav_topic(HEARD_NAVS, uav)


def base_link_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/base_link``: the FLU body frame, ``child_frame_id`` of truth and nav."""
    return f"{check_uav(uav)}/base_link"


def base_link_nav_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/base_link_nav``: the FLU body where the navigation solution puts it (TF only)."""
    return f"{check_uav(uav)}/base_link_nav"


def gimbal_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/gimbal``: the gimbal frame of Eq. (1)."""
    return f"{check_uav(uav)}/gimbal"


def camera_optical_frame(uav: str = DEFAULT_UAV) -> str:
    """``<uav>/camera_optical``: x right, y down, z forward; CameraInfo and detections."""
    return f"{check_uav(uav)}/camera_optical"
