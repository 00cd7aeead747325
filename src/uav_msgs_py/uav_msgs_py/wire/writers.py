"""One writer per stream: the cores' numpy types -> rclpy messages (``*_to_msg``).

The only module of :mod:`uav_msgs_py.wire` that imports message classes.  Every writer
validates its input and raises :class:`~uav_msgs_py.errors.MalformedMessageError`, naming the
field, so a malformed message is never published; the layouts are those of the
:mod:`uav_msgs_py.wire` docstring, and each writer's reader in :mod:`uav_msgs_py.wire.readers`
inverts it.
"""

from __future__ import annotations

import array
import math
from collections.abc import Collection, Sequence
from functools import cache

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from numpy.typing import ArrayLike
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2, PointField
from std_msgs.msg import Header

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry import frames
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.topics import GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT, MAP_FRAME
from uav_msgs_py.wire.cloud import (
    CloudLayout,
    Fields,
    cloud_layout,
    encode_points,
    id_f8_grid,
    remember_field_objects,
)
from uav_msgs_py.wire.layouts import (
    CUE_FIELDS,
    DETECTION_FIELDS,
    MEASUREMENT_FIELDS,
    NO_DETECTION_ID,
    TARGET_FIELDS,
    TEAM_NAV_FIELDS,
    TRACK_FIELDS,
    TRACK_NFLOAT,
    principal_point_px,
)
from uav_msgs_py.wire.values import float_array, ids_int32, scalar, sec_nanosec, sigmas3, vec3

__all__ = [
    "camera_info_to_msg",
    "clock_to_msg",
    "cues_to_msg",
    "detections_to_msg",
    "gimbal_to_msg",
    "header",
    "heard_navs_to_msg",
    "measurements_to_msg",
    "cloud_to_msg",
    "nav_to_msg",
    "point_to_msg",
        "targets_to_msg",
    "time_to_msg",
    "tracks_to_msg",
]


def time_to_msg(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of a time in seconds (integer nanosecond arithmetic).

    Raises:
        MalformedMessageError: for NaN, inf, a negative time or one beyond int32 seconds.
    """
    sec, nanosec = sec_nanosec(t_s)
    return Time(sec=sec, nanosec=nanosec)


def header(t_s: float, frame_id: str) -> Header:
    """``std_msgs/Header`` stamped ``t_s`` in ``frame_id``.

    Raises:
        MalformedMessageError: as :func:`time_to_msg`.
    """
    return Header(stamp=time_to_msg(t_s), frame_id=frame_id)


def clock_to_msg(t_s: float) -> Clock:
    """``rosgraph_msgs/Clock`` for ``/clock``.

    Raises:
        MalformedMessageError: as :func:`time_to_msg`.
    """
    return Clock(clock=time_to_msg(t_s))


# ============================================================================================
# PointCloud2
# ============================================================================================


@cache
def _writer_layout(fields: Fields) -> tuple[CloudLayout, tuple[PointField, ...]]:
    """The layout of a field list and its PointField messages, shared by every cloud written
    with it (treat them as read-only)."""
    layout = cloud_layout(fields)
    objs = tuple(
        PointField(name=name, offset=offset, datatype=datatype, count=count)
        for name, offset, datatype, count in layout.signature
    )
    remember_field_objects(layout, objs)
    return layout, objs


_TRACKS = _writer_layout(TRACK_FIELDS)
_TARGETS = _writer_layout(TARGET_FIELDS)
_DETECTIONS = _writer_layout(DETECTION_FIELDS)
_CUES = _writer_layout(CUE_FIELDS)


def _cloud(
    payload: np.ndarray,
    n: int,
    written: tuple[CloudLayout, tuple[PointField, ...]],
    t_s: float,
    frame_id: str,
) -> PointCloud2:
    """Wrap the packed little-endian bytes of ``n`` points (a contiguous array) into a cloud."""
    layout, point_fields = written
    data = array.array("B")
    if n:
        data.frombytes(payload.reshape(-1).view(np.uint8).data)
    msg = PointCloud2()
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = sec_nanosec(t_s)
    msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = n
    msg.fields = list(point_fields)
    msg.is_bigendian = False
    msg.point_step = layout.point_step
    msg.row_step = layout.point_step * n
    msg.data = data  # an array.array('B') is stored as is (the constructor would copy it)
    msg.is_dense = True
    return msg


def cloud_to_msg(
    points: np.ndarray,
    *,
    t_s: float,
    frame_id: str,
    fields: Fields | None = None,
    allow_nonfinite: Collection[str] = (),
) -> PointCloud2:
    """A numpy structured array -> ``sensor_msgs/PointCloud2`` (exact; bytes copied once).

    Args:
        points: structured array, shape (n,).
        t_s: header stamp in seconds.
        frame_id: header frame.
        fields: the field list to write (default: that of ``points.dtype``).
        allow_nonfinite: float fields allowed to hold NaN/inf (default: none).

    Raises:
        MalformedMessageError: on a wrong shape, a missing field or a non-finite value.
    """
    layout, packed = encode_points(points, fields, allow_nonfinite=allow_nonfinite)
    return _cloud(packed, int(packed.shape[0]), _writer_layout(layout.fields), t_s, frame_id)


def tracks_to_msg(tracks: TrackArrays, frame_id: str = MAP_FRAME) -> PointCloud2:
    """Every track of a frame -> ``PointCloud2`` with :data:`TRACK_FIELDS` (exact).

    Args:
        tracks: n tracks, NED, with covariances (n, 5, 5) and ``last_seen_s`` (n,).
        frame_id: the world frame (``map``).

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite states or
            covariances, or a ``last_seen_s`` that is NaN or ``+inf``.
    """
    ids = ids_int32("tracks.ids", tracks.ids)
    n = ids.shape[0]
    x = float_array("tracks.x", tracks.x, (n, 5))
    P = float_array("tracks.P", tracks.P, (n, 5, 5))
    last_seen = float_array("tracks.last_seen_s", tracks.last_seen_s, (n,), finite=False)
    if not (last_seen < np.inf).all():  # False for NaN and +inf; -inf (never seen) is allowed
        raise MalformedMessageError("tracks.last_seen_s: NaN or +inf (use -inf for never seen)")
    grid, f = id_f8_grid(n, TRACK_NFLOAT)
    if n:
        grid[:, 0] = ids
        x_enu = frames.target_state_ned_to_enu(x)
        f[:, 0:2] = x_enu[:, 0:2]
        f[:, 2] = 0.0
        f[:, 3:6] = x_enu[:, 2:5]
        f[:, 6] = last_seen
        f[:, 7:] = frames.target_cov_ned_to_enu(P).reshape(n, 25)
    return _cloud(grid, n, _TRACKS, tracks.t_s, frame_id)


def targets_to_msg(truth: TargetTruth, frame_id: str = MAP_FRAME) -> PointCloud2:
    """Ground truth of every target -> ``PointCloud2`` with :data:`TARGET_FIELDS` (exact).

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values.
    """
    ids = ids_int32("truth.ids", truth.ids)
    n = ids.shape[0]
    p = float_array("truth.p_ne_m", truth.p_ne_m, (n, 2))
    v = float_array("truth.v_ne_mps", truth.v_ne_mps, (n, 2))
    grid, f = id_f8_grid(n, 5)
    if n:
        grid[:, 0] = ids
        f[:, 0:2] = frames.ned_to_enu(p)
        f[:, 2] = 0.0
        f[:, 3:5] = frames.ned_to_enu(v)
    return _cloud(grid, n, _TARGETS, truth.t_s, frame_id)


def detections_to_msg(det: Detections, *, frame_id: str, cx_px: float, cy_px: float) -> PointCloud2:
    """Pixel detections -> ``PointCloud2`` with :data:`DETECTION_FIELDS` (empty when none).

    Args:
        det: ids (n,) and ``eps_px`` (n, 2) measured from the image centre, Eq. (3).
        frame_id: the camera's optical frame (``<uav>/camera_optical``).
        cx_px, cy_px: principal point; ``u = cx + eps_x``, ``v = cy + eps_y``.

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values.
    """
    ids = ids_int32("detections.ids", det.ids)
    n = ids.shape[0]
    eps = float_array("detections.eps_px", det.eps_px, (n, 2))
    cx, cy = scalar("cx_px", cx_px), scalar("cy_px", cy_px)
    grid, f = id_f8_grid(n, 2)
    if n:
        grid[:, 0] = ids
        f[:, 0] = eps[:, 0] + cx
        f[:, 1] = eps[:, 1] + cy
    return _cloud(grid, n, _DETECTIONS, det.t_s, frame_id)


def cues_to_msg(
    ids: ArrayLike,
    p_ne_m: ArrayLike,
    v_ne_mps: ArrayLike,
    sigma_p_m: ArrayLike,
    sigma_v_mps: ArrayLike,
    *,
    t_s: float = 0.0,
    frame_id: str = MAP_FRAME,
) -> PointCloud2:
    """Initial cues -> ``PointCloud2`` with :data:`CUE_FIELDS` (exact).

    Args:
        ids: target ids (n,).
        p_ne_m, v_ne_mps: cued positions and velocities, NED horizontal, (n, 2).
        sigma_p_m, sigma_v_mps: 1-sigma errors, scalars (every target) or (n,), >= 0.
        t_s: stamp.
        frame_id: the world frame.

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values
            or negative sigmas.
    """
    ids32 = ids_int32("cues.ids", ids)
    n = ids32.shape[0]
    p = float_array("cues.p_ne_m", p_ne_m, (n, 2))
    v = float_array("cues.v_ne_mps", v_ne_mps, (n, 2))
    sp = float_array("cues.sigma_p_m", np.broadcast_to(np.asarray(sigma_p_m, float), (n,)), (n,))
    sv = float_array("cues.sigma_v_mps", np.broadcast_to(np.asarray(sigma_v_mps, float), (n,)), (n,))
    if (sp < 0).any() or (sv < 0).any():
        raise MalformedMessageError("cues.sigma_p_m / sigma_v_mps: sigmas must be >= 0")
    grid, f = id_f8_grid(n, 6)
    if n:
        grid[:, 0] = ids32
        f[:, 0:2] = frames.ned_to_enu(p)
        f[:, 2:4] = frames.ned_to_enu(v)
        f[:, 4] = sp
        f[:, 5] = sv
    return _cloud(grid, n, _CUES, t_s, frame_id)


# ============================================================================================
# Odometry, JointState, PointStamped, CameraInfo
# ============================================================================================


def nav_to_msg(
    nav: NavState,
    *,
    child_frame_id: str,
    sigma_p_ned_m: ArrayLike = 0.0,
    sigma_v_ned_mps: ArrayLike = 0.0,
    sigma_att_rad: ArrayLike = 0.0,
    frame_id: str = MAP_FRAME,
) -> Odometry:
    """A navigation solution (or the truth) -> ``nav_msgs/Odometry`` in ``map`` (ENU).

    Args:
        nav: NED position and velocity, ZYX Euler attitude of the FRD body.
        child_frame_id: the body frame, ``<uav>/base_link`` (:func:`uav_msgs_py.topics.base_link_frame`).
        sigma_p_ned_m: 1-sigma position error ``[n, e, d]`` (a scalar applies to all three).
        sigma_v_ned_mps: 1-sigma velocity error ``[n, e, d]``.
        sigma_att_rad: 1-sigma attitude error ``[roll, pitch, yaw]``.
        frame_id: the world frame.

    Returns:
        Position ENU, orientation FLU w.r.t. ENU, twist in the FLU body frame, covariances as
        in the :mod:`uav_msgs_py.wire` docstring.  Zero sigmas (the default, for truth) give
        zero covariance.

    Raises:
        MalformedMessageError: on wrong shapes, non-finite values or negative sigmas.
    """
    # one pose: floats and the math module (numpy's per-call overhead dwarfs 3-vectors)
    pn, pe, pd = vec3("nav.p_ned_m", nav.p_ned_m)
    vn, ve, vd = vec3("nav.v_ned_mps", nav.v_ned_mps)
    roll, pitch, yaw = vec3("nav.roll/pitch/yaw_rad", [nav.roll_rad, nav.pitch_rad, nav.yaw_rad])
    spn, spe, spd = sigmas3("sigma_p_ned_m", sigma_p_ned_m)
    svn, sve, svd = sigmas3("sigma_v_ned_mps", sigma_v_ned_mps)
    sar, sap, say = sigmas3("sigma_att_rad", sigma_att_rad)

    q = frames.euler_ned_to_quat_enu_scalar(roll, pitch, yaw)
    R = frames.quat_to_rotation_scalar(*q)  # R_flu_to_enu
    ex, ey, ez = ve, vn, -vd  # v_enu; the body velocity is R^T v_enu
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R

    msg = Odometry()
    hdr = msg.header
    hdr.stamp.sec, hdr.stamp.nanosec = sec_nanosec(nav.t_s)
    hdr.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pose = msg.pose.pose
    pos = pose.position
    pos.x, pos.y, pos.z = pe, pn, -pd
    o = pose.orientation
    o.x, o.y, o.z, o.w = q
    lin = msg.twist.twist.linear
    lin.x = r00 * ex + r10 * ey + r20 * ez
    lin.y = r01 * ex + r11 * ey + r21 * ez
    lin.z = r02 * ex + r12 * ey + r22 * ez

    # the covariances are zero-initialised numpy arrays of the message: fill them in place
    if spn or spe or spd or sar or sap or say:
        pc = msg.pose.covariance  # [n, e, d] -> [x = e, y = n, z], then roll, pitch, yaw
        pc[0], pc[7], pc[14] = spe * spe, spn * spn, spd * spd
        pc[21], pc[28], pc[35] = sar * sar, sap * sap, say * say
    if svn or sve or svd:
        # R^T diag(sigma_v_enu^2) R, symmetrised
        s2 = (sve * sve, svn * svn, svd * svd)
        P = [[sum(R[j][i] * s2[j] * R[j][k] for j in range(3)) for k in range(3)] for i in range(3)]
        tc = msg.twist.covariance
        for i in range(3):
            for k in range(3):
                tc[6 * i + k] = 0.5 * (P[i][k] + P[k][i])
    return msg


def gimbal_to_msg(gimbal: GimbalState, frame_id: str = "") -> JointState:
    """Gimbal angles and the usable flag -> ``sensor_msgs/JointState``.

    ``name = [gimbal_azimuth, gimbal_elevation]``, ``position = [az, el]`` (rad),
    ``velocity = []``, ``effort = [u, u]`` with ``u = 1.0`` usable, ``0.0`` during a pose change.

    Raises:
        MalformedMessageError: on a non-finite angle.
    """
    az = scalar("gimbal.azimuth_rad", gimbal.azimuth_rad)
    el = scalar("gimbal.elevation_rad", gimbal.elevation_rad)
    u = 1.0 if gimbal.usable else 0.0
    return JointState(
        header=header(gimbal.t_s, frame_id),
        name=[GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT],
        position=[az, el],
        velocity=[],
        effort=[u, u],
    )


def point_to_msg(p_ned_m: ArrayLike, t_s: float, frame_id: str = MAP_FRAME) -> PointStamped:
    """A NED point (3,) -> ``geometry_msgs/PointStamped`` in ``map`` (ENU; exact).

    Raises:
        MalformedMessageError: on a wrong shape or a non-finite value.
    """
    n, e, d = vec3("p_ned_m", p_ned_m)
    msg = PointStamped()
    hdr = msg.header
    hdr.stamp.sec, hdr.stamp.nanosec = sec_nanosec(t_s)
    hdr.frame_id = frame_id
    pt = msg.point
    pt.x, pt.y, pt.z = e, n, -d
    return msg


def camera_info_to_msg(
    *,
    width_px: int,
    height_px: int,
    focal_px: float,
    frame_id: str,
    t_s: float = 0.0,
    fov_rad: float | None = None,
) -> CameraInfo:
    """A pinhole camera -> ``sensor_msgs/CameraInfo`` (no distortion, principal point centred).

    Args:
        width_px, height_px: image size (the camera config's fields).
        focal_px: focal length in pixels.
        frame_id: the optical frame (``<uav>/camera_optical``).
        t_s: stamp.
        fov_rad: when given, checked against ``focal_px``: ``(W/2) / tan(fov/2)`` must equal
            it within 1e-9 relative (catches a config whose f and FOV disagree).

    Raises:
        MalformedMessageError: on non-positive sizes or focal length, or an inconsistent FOV.
    """
    if int(width_px) != width_px or int(height_px) != height_px or width_px <= 0 or height_px <= 0:
        raise MalformedMessageError(
            f"width_px, height_px: positive integers required, got {width_px}, {height_px}"
        )
    f = scalar("focal_px", focal_px)
    if f <= 0.0:
        raise MalformedMessageError(f"focal_px: must be > 0, got {focal_px}")
    if fov_rad is not None:
        f_fov = (width_px / 2.0) / math.tan(scalar("fov_rad", fov_rad) / 2.0)
        if not math.isclose(f, f_fov, rel_tol=1e-9):
            raise MalformedMessageError(
                f"focal_px: {f} px disagrees with fov_rad {fov_rad} (f = {f_fov} px)"
            )
    cx, cy = principal_point_px(int(width_px), int(height_px))
    return CameraInfo(
        header=header(t_s, frame_id),
        width=int(width_px),
        height=int(height_px),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=np.array([f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]),
        r=np.eye(3).reshape(9),
        p=np.array([f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
    )


def measurements_to_msg(items: Sequence[tuple[int, int, Detections, NavState, GimbalState]], t_s: float,
                        frame_id: str = MAP_FRAME) -> PointCloud2:
    """Delivered measurements -> ``PointCloud2`` with :data:`MEASUREMENT_FIELDS` (exact; empty
    when none): one row per detection, a measurement without detections one row of id
    :data:`~uav_msgs_py.wire.layouts.NO_DETECTION_ID` (its frame is still a miss of every track
    for a receiver with the negative information).

    Args:
        items: ``(sender, frame, detections, sender's nav, sender's gimbal)`` each.
        t_s: the stamp (the frame the receiver applies them in).
        frame_id: the header frame.

    Raises:
        MalformedMessageError: on a non-finite value.
    """
    n = sum(max(int(d.ids.shape[0]), 1) for _, _, d, _, _ in items)
    pts = np.zeros(n, cloud_layout(MEASUREMENT_FIELDS).dtype)
    r = 0
    for sender, frame, det, nav, g in items:
        m = int(det.ids.shape[0])
        rows = slice(r, r + max(m, 1))
        pts["sender"][rows], pts["frame"][rows] = sender, frame
        if m:
            pts["id"][rows], pts["eps"][rows] = det.ids, det.eps_px
        else:  # eps stays 0
            pts["id"][rows] = NO_DETECTION_ID
        pts["nav_t"][rows] = nav.t_s
        pts["nav_p"][rows], pts["nav_v"][rows] = nav.p_ned_m, nav.v_ned_mps
        pts["nav_att"][rows] = (nav.roll_rad, nav.pitch_rad, nav.yaw_rad)
        pts["gimbal"][rows] = (g.azimuth_rad, g.elevation_rad, 1.0 if g.usable else 0.0)
        r += max(m, 1)
    return cloud_to_msg(pts, t_s=t_s, frame_id=frame_id, fields=MEASUREMENT_FIELDS)


def heard_navs_to_msg(navs: Sequence[NavState], t_s: float, frame_id: str = MAP_FRAME) -> PointCloud2:
    """Every aircraft's navigation solution, by team index -> ``PointCloud2`` with
    :data:`TEAM_NAV_FIELDS` (exact).

    Raises:
        MalformedMessageError: on a non-finite value.
    """
    pts = np.zeros(len(navs), cloud_layout(TEAM_NAV_FIELDS).dtype)
    for k, nav in enumerate(navs):
        pts[k] = (k, nav.t_s, nav.p_ned_m, nav.v_ned_mps, (nav.roll_rad, nav.pitch_rad, nav.yaw_rad))
    return cloud_to_msg(pts, t_s=t_s, frame_id=frame_id, fields=TEAM_NAV_FIELDS)
