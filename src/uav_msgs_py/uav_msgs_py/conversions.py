"""Message <-> numpy conversions: a re-export of :mod:`uav_msgs_py.wire` under its old name.

Kept so that the nodes' ``from uav_msgs_py import conversions as cv`` keeps working while they
move to :mod:`uav_msgs_py.wire.readers` / :mod:`uav_msgs_py.wire.writers`; it imports the
writers, hence the message classes (a ROS-free reader imports :mod:`uav_msgs_py.wire.readers`).
The layouts are in the :mod:`uav_msgs_py.wire` docstring.
"""

from __future__ import annotations

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.wire.cdr import nav_from_cdr, stamp_ns_from_cdr
from uav_msgs_py.wire.cloud import CloudLayout, Fields, cloud_layout, fields_of
from uav_msgs_py.wire.layouts import (
    CUE_FIELDS,
    DETECTION_FIELDS,
    TARGET_FIELDS,
    TRACK_FIELDS,
    TRACK_FIELDS_LEGACY,
    CueArrays,
    NavCovarianceNed,
    PinholeParams,
    principal_point_px,
)
from uav_msgs_py.wire.readers import (
    camera_info_from_msg,
    clock_from_msg,
    cues_from_msg,
    detection_ids_from_msg,
    detections_from_msg,
    gimbal_from_msg,
    heard_navs_from_msg,
    measurements_from_msg,
    nav_covariance_from_msg,
    nav_from_msg,
    point_from_msg,
    stamp_ns,
    stamped_point_from_msg,
    stamped_tracks_from_msg,
    targets_from_msg,
    time_from_msg,
    tracks_from_msg,
)
from uav_msgs_py.wire.values import time_ns_to_s, time_s_to_ns
from uav_msgs_py.wire.writers import (
    camera_info_to_msg,
    clock_to_msg,
    cues_to_msg,
    detections_to_msg,
    gimbal_to_msg,
    header,
    heard_navs_to_msg,
    measurements_to_msg,
    nav_to_msg,
    point_to_msg,
    targets_to_msg,
    time_to_msg,
    tracks_to_msg,
)

__all__ = [
    "CUE_FIELDS",
    "DETECTION_FIELDS",
    "TARGET_FIELDS",
    "TRACK_FIELDS",
    "TRACK_FIELDS_LEGACY",
    "CloudLayout",
    "CueArrays",
    "Fields",
    "MalformedMessageError",
    "NavCovarianceNed",
    "PinholeParams",
    "camera_info_from_msg",
    "camera_info_to_msg",
    "clock_from_msg",
    "clock_to_msg",
    "cloud_layout",
    "cues_from_msg",
    "cues_to_msg",
    "detection_ids_from_msg",
    "detections_from_msg",
    "detections_to_msg",
    "fields_of",
    "gimbal_from_msg",
    "gimbal_to_msg",
    "header",
    "heard_navs_from_msg",
    "heard_navs_to_msg",
    "measurements_from_msg",
    "measurements_to_msg",
    "nav_covariance_from_msg",
    "nav_from_cdr",
    "nav_from_msg",
    "nav_to_msg",
    "point_from_msg",
    "point_to_msg",
    "principal_point_px",
    "stamp_ns",
    "stamp_ns_from_cdr",
    "stamped_point_from_msg",
    "stamped_tracks_from_msg",
    "targets_from_msg",
    "targets_to_msg",
    "time_from_msg",
    "time_ns_to_s",
    "time_s_to_ns",
    "time_to_msg",
    "tracks_from_msg",
    "tracks_to_msg",
]
