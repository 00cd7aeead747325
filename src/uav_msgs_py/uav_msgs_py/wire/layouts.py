"""The per-stream layouts of the graph's messages and the value types readers return (no ROS).

See the :mod:`uav_msgs_py.wire` docstring for the contract of every stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.wire.cloud import Fields, Signature, cloud_layout
from uav_msgs_py.wire.values import FloatArray

#: The track state on the wire, ENU order (the covariance's rows and columns).
ENU_STATE_NAMES = ("x", "y", "vx", "vy", "range")

#: ``/world/targets`` fields (ENU, ``z = 0``).
TARGET_FIELDS: Fields = (
    ("id", "i4"),
    ("x", "f8"),
    ("y", "f8"),
    ("z", "f8"),
    ("vx", "f8"),
    ("vy", "f8"),
)

#: ``/<uav>/tracks`` fields: those of the targets (id, position/velocity ENU), then range L,
#: last_seen, and ``cov``: one float64 field with ``count = 25``, the 5x5 covariance over
#: ``[x, y, vx, vy, range]`` row major.
TRACK_FIELDS: Fields = TARGET_FIELDS + (("range", "f8"), ("last_seen", "f8"), ("cov", "f8", 25))
#: The float64 values of a track after its int32 id: x, y, z, vx, vy, range, last_seen, cov (25).
TRACK_NFLOAT = 7 + 25

#: The tracks layout of bags recorded before ``cov`` was one field: the same bytes, the 25
#: covariance entries as float64 fields named ``cov_<row>_<col>`` (e.g. ``cov_x_vy``).
TRACK_FIELDS_LEGACY: Fields = TRACK_FIELDS[:-1] + tuple(
    (f"cov_{a}_{b}", "f8") for a in ENU_STATE_NAMES for b in ENU_STATE_NAMES
)
#: Signatures a tracks reader accepts besides :data:`TRACK_FIELDS`' own.
TRACK_SIGNATURES_ALSO: tuple[Signature, ...] = (cloud_layout(TRACK_FIELDS_LEGACY).signature,)

#: ``/<uav>/camera/detections`` fields: pixel coordinates from the top-left corner.
DETECTION_FIELDS: Fields = (("id", "i4"), ("u", "f8"), ("v", "f8"))

#: ``/world/cues`` fields (frame ``map``, ENU): where each track starts and how uncertain it is.
#: ``sigma_p`` (m) and ``sigma_v`` (m/s) are the 1-sigma cue errors per axis (P0, DESIGN.md).
CUE_FIELDS: Fields = (
    ("id", "i4"),
    ("x", "f8"),
    ("y", "f8"),
    ("vx", "f8"),
    ("vy", "f8"),
    ("sigma_p", "f8"),
    ("sigma_v", "f8"),
)

#: ``/<uav>/comms/delivered`` fields (NED, as the cores hold them: the link's payload, not a
#: geometry a viewer draws): one row per detection of a delivered measurement (a measurement
#: without detections: one row of id :data:`NO_DETECTION_ID`, a frame's miss), the sender's
#: team index and frame, the target id and the pixel offsets ``eps`` from the image centre
#: (Eq. (3)), then the sender's navigation solution (time, ``p_ned``, ``v_ned``, roll, pitch,
#: yaw) and gimbal state (azimuth, elevation, usable 1.0/0.0) of that frame.
MEASUREMENT_FIELDS: Fields = (
    ("sender", "i4"),
    ("frame", "i4"),
    ("id", "i4"),
    ("eps", "f8", 2),
    ("nav_t", "f8"),
    ("nav_p", "f8", 3),
    ("nav_v", "f8", 3),
    ("nav_att", "f8", 3),
    ("gimbal", "f8", 3),
)

#: The ``id`` of the one ``comms/delivered`` row of a measurement without detections (target ids
#: are >= 0): the receiver still applies the frame's negative information.
NO_DETECTION_ID = -1

#: ``/<uav>/comms/navs`` fields (NED): one row per aircraft, its team index, then the latest
#: navigation solution of it the receiving UAV has heard (time, ``p_ned``, ``v_ned``, roll,
#: pitch, yaw).
TEAM_NAV_FIELDS: Fields = (
    ("uav", "i4"),
    ("t", "f8"),
    ("p", "f8", 3),
    ("v", "f8", 3),
    ("att", "f8", 3),
)


def principal_point_px(width_px: int, height_px: int) -> tuple[float, float]:
    """The principal point ``(cx, cy) = (W/2, H/2)`` in pixels, as CameraInfo carries it."""
    return width_px / 2.0, height_px / 2.0


@dataclass(frozen=True)
class NavCovarianceNed:
    """The covariances an Odometry carries, back in the cores' frames.

    Attributes:
        P_p_ned: position covariance (3, 3) over ``[n, e, d]``, m^2.
        P_att: attitude covariance (3, 3) over ``[roll, pitch, yaw]``, rad^2.
        P_v_ned: velocity covariance (3, 3) over ``[v_n, v_e, v_d]``, (m/s)^2.
    """

    P_p_ned: FloatArray
    P_att: FloatArray
    P_v_ned: FloatArray


@dataclass(frozen=True)
class PinholeParams:
    """What a CameraInfo of this graph carries: a square-pixel pinhole without distortion.

    Attributes:
        width_px, height_px: image size.
        focal_px: focal length f in pixels (``fx = fy``).
        cx_px, cy_px: principal point (``W/2, H/2`` from ``camera_info_to_msg``).
        frame_id: the optical frame.
    """

    width_px: int
    height_px: int
    focal_px: float
    cx_px: float
    cy_px: float
    frame_id: str

    @property
    def fov_rad(self) -> float:
        """Full horizontal field of view, ``2 atan(W / (2 f))``."""
        return 2.0 * math.atan(self.width_px / (2.0 * self.focal_px))


@dataclass(frozen=True)
class CueArrays:
    """The initial cue of every target, NED: ids (n,), ``p_ne_m`` and ``v_ne_mps`` (n, 2),
    per-target 1-sigma errors ``sigma_p_m`` and ``sigma_v_mps`` (n,)."""

    t_s: float
    ids: NDArray[np.int64]
    p_ne_m: FloatArray
    v_ne_mps: FloatArray
    sigma_p_m: FloatArray
    sigma_v_mps: FloatArray
