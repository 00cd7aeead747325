"""One reader per stream: message -> the cores' numpy types (NED, FRD, seconds); no ROS import.

Every reader takes an rclpy message or the rosbags message of the same type alike: it reads
attributes by their ROS field names (duck typing, no message class is imported), and sequences
through the buffer protocol or iteration, which an ``array.array``, a list and a numpy array
all offer.  Each malformed case has one rule, the same for both kinds of message: raise
:class:`~uav_msgs_py.errors.MalformedMessageError` naming the field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry import frames
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.topics import GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT, MAP_FRAME
from uav_msgs_py.wire.cloud import check_cloud, decode_points, id_f8_read
from uav_msgs_py.wire.layouts import (
    CUE_FIELDS,
    DETECTION_FIELDS,
    ENU_STATE_NAMES,
    MEASUREMENT_FIELDS,
    NO_DETECTION_ID,
    TARGET_FIELDS,
    TEAM_NAV_FIELDS,
    TRACK_FIELDS,
    TRACK_NFLOAT,
    TRACK_SIGNATURES_ALSO,
    CueArrays,
    NavCovarianceNed,
    PinholeParams,
)
from uav_msgs_py.wire.values import (
    FloatArray,
    check_frame,
    finite_fields,
    float_array,
    require_finite_columns,
    scalar,
    stamp_ns,
    time_from_msg,
)

__all__ = [
    "camera_info_from_msg",
    "clock_from_msg",
    "cues_from_msg",
    "detection_ids_from_msg",
    "detections_from_msg",
    "gimbal_from_msg",
    "heard_navs_from_msg",
    "measurements_from_msg",
    "nav_covariance_from_msg",
    "nav_from_msg",
    "nav_state",
    "point_from_msg",
    "stamp_ns",
    "stamped_point_from_msg",
    "stamped_tracks_from_msg",
    "targets_from_msg",
    "time_from_msg",
    "tracks_from_msg",
]


def clock_from_msg(msg: Any) -> float:
    """Seconds of a ``rosgraph_msgs/Clock``.

    Raises:
        MalformedMessageError: on an invalid stamp (:func:`stamp_ns`).
    """
    return time_from_msg(msg.clock)


# ============================================================================================
# Tracks, targets, detections, cues: PointCloud2
# ============================================================================================

#: The name of each float column (the 25 of ``cov`` name their entry, ``cov[x, vy]``).
_TRACK_FLOAT_NAMES = tuple(f[0] for f in TRACK_FIELDS[1:-1]) + tuple(
    f"cov[{a}, {b}]" for a in ENU_STATE_NAMES for b in ENU_STATE_NAMES
)
_TARGET_FLOAT_NAMES = tuple(f[0] for f in TARGET_FIELDS[1:])
_CUE_FLOAT_NAMES = tuple(f[0] for f in CUE_FIELDS[1:])


def tracks_from_msg(msg: Any, expected_frame_id: str | None = MAP_FRAME) -> TrackArrays:
    """``/<uav>/tracks`` -> :class:`TrackArrays` in NED (inverse of ``tracks_to_msg``; exact).

    Args:
        msg: a cloud with exactly the :data:`TRACK_FIELDS` layout (or its legacy naming
            :data:`~uav_msgs_py.wire.layouts.TRACK_FIELDS_LEGACY`, the same bytes).
        expected_frame_id: the frame the header must name (None: not checked).

    Returns:
        The tracks in NED, ``t_s`` from the stamp; ``z`` is dropped.

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch, a non-finite value, or a
            ``last_seen`` that is NaN or ``+inf``.
    """
    check_frame("tracks header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = check_cloud(msg, TRACK_FIELDS, strict=True, also=TRACK_SIGNATURES_ALSO)
    if n == 0:
        return TrackArrays(
            t_s, np.empty(0, np.int64), np.empty((0, 5)), np.empty((0, 5, 5)), np.empty(0)
        )
    ids, f = id_f8_read(msg, n, TRACK_NFLOAT)
    ok = np.isfinite(f)
    ok[:, 6] = f[:, 6] < np.inf  # last_seen: finite or -inf (never seen); not NaN, not +inf
    require_finite_columns("tracks", f, _TRACK_FLOAT_NAMES, ok)
    values = np.concatenate([f[:, 0:2], f[:, 3:6]], axis=1)
    cov = f[:, 7:].reshape(n, 5, 5)
    return TrackArrays(
        t_s=t_s,
        ids=ids,
        x=frames.target_state_enu_to_ned(values),
        P=frames.target_cov_enu_to_ned(cov),
        last_seen_s=f[:, 6].astype(np.float64),
    )


def stamped_tracks_from_msg(msg: Any) -> tuple[int, TrackArrays]:
    """:func:`tracks_from_msg` keyed by the stamp in integer nanoseconds (for stamp matching).

    Raises:
        MalformedMessageError: as :func:`tracks_from_msg`.
    """
    return stamp_ns(msg.header.stamp), tracks_from_msg(msg)


def targets_from_msg(msg: Any, expected_frame_id: str | None = MAP_FRAME) -> TargetTruth:
    """``/world/targets`` -> :class:`TargetTruth` in NED (inverse of ``targets_to_msg``; exact,
    ``z`` is dropped).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch or a non-finite value.
    """
    check_frame("targets header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = check_cloud(msg, TARGET_FIELDS, strict=True)
    if n == 0:
        return TargetTruth(t_s, np.empty(0, np.int64), np.empty((0, 2)), np.empty((0, 2)))
    ids, f = id_f8_read(msg, n, 5)
    require_finite_columns("targets", f, _TARGET_FLOAT_NAMES)
    return TargetTruth(
        t_s=t_s,
        ids=ids,
        p_ne_m=frames.enu_to_ned(f[:, 0:2]),
        v_ne_mps=frames.enu_to_ned(f[:, 3:5]),
    )


def _detections(msg: Any, expected_frame_id: str | None) -> tuple[float, NDArray[np.int64], FloatArray]:
    """``(t_s, ids, [u, v])`` of a validated detections cloud."""
    check_frame("detections header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = check_cloud(msg, DETECTION_FIELDS, strict=True)
    if n == 0:
        return t_s, np.empty(0, np.int64), np.empty((0, 2))
    ids, f = id_f8_read(msg, n, 2)
    require_finite_columns("detections", f, ("u", "v"))
    return t_s, ids, f


def detections_from_msg(
    msg: Any, *, cx_px: float, cy_px: float, expected_frame_id: str | None = None
) -> Detections:
    """``/<uav>/camera/detections`` -> :class:`Detections` (inverse of ``detections_to_msg``,
    exact up to the addition of the principal point).

    Args:
        msg: a cloud with exactly the :data:`DETECTION_FIELDS` layout.
        cx_px, cy_px: principal point (from CameraInfo, :func:`camera_info_from_msg`).
        expected_frame_id: the frame the header must name (None: not checked).

    Returns:
        ``Detections`` with ``eps_px = [u - cx, v - cy]``, shape (n, 2) (n may be 0).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch or a non-finite value.
    """
    cx, cy = scalar("cx_px", cx_px), scalar("cy_px", cy_px)
    t_s, ids, f = _detections(msg, expected_frame_id)
    eps = np.empty((ids.shape[0], 2))
    eps[:, 0] = f[:, 0] - cx
    eps[:, 1] = f[:, 1] - cy
    return Detections(t_s=t_s, ids=ids, eps_px=eps)


def detection_ids_from_msg(msg: Any, expected_frame_id: str | None = None) -> NDArray[np.int64]:
    """The target ids of a detections cloud (empty when nothing was seen), validated as
    :func:`detections_from_msg` validates it (no principal point needed).

    Raises:
        MalformedMessageError: as :func:`detections_from_msg`.
    """
    return _detections(msg, expected_frame_id)[1]


def cues_from_msg(msg: Any, expected_frame_id: str | None = MAP_FRAME) -> CueArrays:
    """``/world/cues`` -> :class:`CueArrays` in NED (inverse of ``cues_to_msg``; exact).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch, a non-finite value or a
            negative sigma.
    """
    check_frame("cues header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = check_cloud(msg, CUE_FIELDS, strict=True)
    if n == 0:
        e = np.empty(0)
        return CueArrays(t_s, np.empty(0, np.int64), np.empty((0, 2)), np.empty((0, 2)), e, e.copy())
    ids, f = id_f8_read(msg, n, 6)
    require_finite_columns("cues", f, _CUE_FLOAT_NAMES)
    if (f[:, 4:6] < 0).any():
        raise MalformedMessageError("cues fields 'sigma_p', 'sigma_v': sigmas must be >= 0")
    return CueArrays(
        t_s=t_s,
        ids=ids,
        p_ne_m=frames.enu_to_ned(f[:, 0:2]),
        v_ne_mps=frames.enu_to_ned(f[:, 2:4]),
        sigma_p_m=f[:, 4].astype(np.float64),
        sigma_v_mps=f[:, 5].astype(np.float64),
    )


# ============================================================================================
# Navigation solution and truth: nav_msgs/Odometry
# ============================================================================================


def nav_from_msg(
    msg: Any,
    *,
    expected_frame_id: str | None = MAP_FRAME,
    expected_child_frame_id: str | None = None,
) -> NavState:
    """``nav_msgs/Odometry`` -> :class:`NavState` (inverse of ``nav_to_msg``: position exact,
    attitude to ~1e-15 rad, velocity to ~1e-15 relative: it is rotated into the body frame
    and back).

    Args:
        msg: an Odometry in the ENU world frame with the twist in the FLU body frame.
        expected_frame_id: the frame ``header.frame_id`` must name (None: not checked).
        expected_child_frame_id: the frame ``child_frame_id`` must name (None: not checked).

    Raises:
        MalformedMessageError: on a frame mismatch, a non-finite value or a quaternion whose
            norm differs from 1 by more than 1e-6.
    """
    check_frame("odometry header.frame_id", msg.header.frame_id, expected_frame_id)
    check_frame("odometry child_frame_id", msg.child_frame_id, expected_child_frame_id)
    pose = msg.pose.pose
    pos, o, lin = pose.position, pose.orientation, msg.twist.twist.linear
    return nav_state(
        time_from_msg(msg.header.stamp),
        (pos.x, pos.y, pos.z),
        (o.x, o.y, o.z, o.w),
        (lin.x, lin.y, lin.z),
    )


def _check_quat(qx: float, qy: float, qz: float, qw: float) -> None:
    if not (math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz) and math.isfinite(qw)):
        float_array("pose.pose.orientation", [qx, qy, qz, qw], (4,))  # raises, naming the index
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > 1e-6:
        raise MalformedMessageError(
            f"pose.pose.orientation: quaternion norm must be 1, got {norm!r}"
        )


def nav_state(
    t_s: float,
    p_enu: tuple[float, float, float],
    q: tuple[float, float, float, float],
    v_flu: tuple[float, float, float],
) -> NavState:
    """The validated NavState of an Odometry's values (:func:`nav_from_msg`, ``nav_from_cdr``).

    Args:
        t_s: the stamp in seconds.
        p_enu: ``pose.pose.position`` (ENU, m).
        q: ``pose.pose.orientation`` ``(x, y, z, w)``: the FLU body w.r.t. ENU.
        v_flu: ``twist.twist.linear`` (FLU body frame, m/s).

    Raises:
        MalformedMessageError: on a non-finite value or a quaternion whose norm differs from 1
            by more than 1e-6.
    """
    px, py, pz = p_enu
    finite_fields("pose.pose.position", px, py, pz)
    qx, qy, qz, qw = q
    _check_quat(qx, qy, qz, qw)
    lx, ly, lz = v_flu
    finite_fields("twist.twist.linear", lx, ly, lz)
    roll, pitch, yaw = frames.quat_enu_to_euler_ned_scalar(qx, qy, qz, qw)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = frames.quat_to_rotation_scalar(qx, qy, qz, qw)
    ve = r00 * lx + r01 * ly + r02 * lz  # v_enu = R_flu_to_enu v_flu
    vn = r10 * lx + r11 * ly + r12 * lz
    vu = r20 * lx + r21 * ly + r22 * lz
    return NavState(
        t_s=t_s,
        p_ned_m=np.array([py, px, -pz]),
        v_ned_mps=np.array([vn, ve, -vu]),
        roll_rad=roll,
        pitch_rad=pitch,
        yaw_rad=yaw,
    )


def nav_covariance_from_msg(msg: Any) -> NavCovarianceNed:
    """The covariances of an Odometry back in NED / roll-pitch-yaw (see :class:`NavCovarianceNed`).

    Position and attitude blocks are exact; the velocity block is rotated back from the body
    frame (and symmetrised), so it matches the sigmas given to ``nav_to_msg`` to ~1e-17.

    Raises:
        MalformedMessageError: when a covariance is not 36 finite values or the quaternion is bad.
    """
    pose_cov = float_array("pose.covariance", msg.pose.covariance, (36,)).reshape(6, 6)
    twist_cov = float_array("twist.covariance", msg.twist.covariance, (36,)).reshape(6, 6)
    o = msg.pose.pose.orientation
    q = (float(o.x), float(o.y), float(o.z), float(o.w))
    _check_quat(*q)
    R_flu_to_enu = frames.quat_to_rotation(np.array(q))
    P_v_enu = R_flu_to_enu @ twist_cov[:3, :3] @ R_flu_to_enu.T
    return NavCovarianceNed(
        P_p_ned=frames.cov_enu_to_ned(pose_cov[:3, :3]),
        P_att=pose_cov[3:, 3:].copy(),
        P_v_ned=frames.cov_enu_to_ned(0.5 * (P_v_enu + P_v_enu.T)),
    )


# ============================================================================================
# Gimbal, points, camera
# ============================================================================================


def gimbal_from_msg(msg: Any) -> GimbalState:
    """``sensor_msgs/JointState`` -> :class:`GimbalState` (inverse of ``gimbal_to_msg``; exact);
    joints found by name, in any order; an empty ``effort`` means usable.

    Raises:
        MalformedMessageError: when a gimbal joint is missing, the lengths of ``name``,
            ``position`` (and a non-empty ``effort``) differ, an angle is not finite, or the
            effort flags are not all 1.0 or all 0.0.
    """
    names = list(msg.name)
    position = msg.position
    if len(position) != len(names):
        raise MalformedMessageError(
            f"joint_states position: {len(position)} values for {len(names)} names"
        )
    effort = list(msg.effort)
    if effort and len(effort) != len(names):
        raise MalformedMessageError(
            f"joint_states effort: {len(effort)} values for {len(names)} names"
        )
    idx = {}
    for joint in (GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT):
        if joint not in names:
            raise MalformedMessageError(f"joint_states name: missing joint {joint!r} (got {names})")
        idx[joint] = names.index(joint)
    az = scalar(f"joint_states position[{GIMBAL_AZIMUTH_JOINT}]", position[idx[GIMBAL_AZIMUTH_JOINT]])
    el = scalar(
        f"joint_states position[{GIMBAL_ELEVATION_JOINT}]", position[idx[GIMBAL_ELEVATION_JOINT]]
    )
    usable = True
    if effort:
        flags = {float(effort[i]) for i in idx.values()}
        if flags == {0.0}:
            usable = False
        elif flags != {1.0}:
            raise MalformedMessageError(
                "joint_states effort: usable flag must be 1.0 or 0.0 on both gimbal joints, "
                f"got {sorted(flags)}"
            )
    return GimbalState(
        t_s=time_from_msg(msg.header.stamp), azimuth_rad=az, elevation_rad=el, usable=usable
    )


def point_from_msg(msg: Any, expected_frame_id: str | None = MAP_FRAME) -> tuple[float, FloatArray]:
    """``geometry_msgs/PointStamped`` (ENU) -> ``(t_s, p_ned_m)`` with ``p_ned_m`` shape (3,)
    (inverse of ``point_to_msg``; exact).

    Raises:
        MalformedMessageError: on a frame mismatch or a non-finite coordinate.
    """
    check_frame("point header.frame_id", msg.header.frame_id, expected_frame_id)
    pt = msg.point
    x, y, z = pt.x, pt.y, pt.z
    finite_fields("point", x, y, z)
    return time_from_msg(msg.header.stamp), np.array([y, x, -z])


def stamped_point_from_msg(msg: Any) -> tuple[int, FloatArray]:
    """:func:`point_from_msg` keyed by the stamp in integer nanoseconds (for stamp matching).

    Raises:
        MalformedMessageError: as :func:`point_from_msg`.
    """
    return stamp_ns(msg.header.stamp), point_from_msg(msg)[1]


def camera_info_from_msg(msg: Any, expected_frame_id: str | None = None) -> PinholeParams:
    """``sensor_msgs/CameraInfo`` -> :class:`PinholeParams` (inverse of ``camera_info_to_msg``).

    Raises:
        MalformedMessageError: on a frame mismatch, non-positive sizes, non-finite or
            non-positive focal length, ``fx != fy``, a skew, or a non-zero distortion.
    """
    check_frame("camera_info header.frame_id", msg.header.frame_id, expected_frame_id)
    if msg.width <= 0 or msg.height <= 0:
        raise MalformedMessageError(
            f"camera_info width, height: must be > 0, got {msg.width}, {msg.height}"
        )
    K = float_array("camera_info k", msg.k, (9,)).reshape(3, 3)
    if K[0, 0] <= 0.0 or K[0, 0] != K[1, 1]:
        raise MalformedMessageError(
            f"camera_info k: need fx = fy > 0 (square pixels), got fx={K[0, 0]}, fy={K[1, 1]}"
        )
    if K[0, 1] != 0.0 or K[1, 0] != 0.0 or K[2, 0] != 0.0 or K[2, 1] != 0.0 or K[2, 2] != 1.0:
        raise MalformedMessageError(
            f"camera_info k: not a pinhole matrix without skew: {K.tolist()}"
        )
    d = float_array("camera_info d", list(msg.d), (-1,))
    if (d != 0.0).any():
        raise MalformedMessageError(f"camera_info d: distortion is not supported, got {d.tolist()}")
    return PinholeParams(
        width_px=int(msg.width),
        height_px=int(msg.height),
        focal_px=float(K[0, 0]),
        cx_px=float(K[0, 2]),
        cy_px=float(K[1, 2]),
        frame_id=str(msg.header.frame_id),
    )


# ============================================================================================
# The team's link (comms node -> the receiving UAV): delivered measurements, heard navs
# ============================================================================================

#: One delivered measurement: ``(sender, frame, detections, sender's nav, sender's gimbal)``.
DeliveredMeasurement = tuple[int, int, Detections, NavState, GimbalState]


def _nav_of(t: Any, p: Any, v: Any, att: Any) -> NavState:
    return NavState(float(t), np.array(p, dtype=np.float64), np.array(v, dtype=np.float64),
                    float(att[0]), float(att[1]), float(att[2]))


def measurements_from_msg(msg: Any) -> tuple[int, list[DeliveredMeasurement]]:
    """``/<uav>/comms/delivered`` -> its stamp and the measurements it carries (inverse of
    ``measurements_to_msg``; exact).

    Rows of one ``(sender, frame)`` are one measurement, in the order they come; a row of id
    :data:`~uav_msgs_py.wire.layouts.NO_DETECTION_ID` is a measurement without detections.

    Returns:
        ``(stamp_ns, [(sender, frame, detections, nav, gimbal), ...])``.

    Raises:
        MalformedMessageError: on a wrong layout, a non-finite value, a negative index, an id
            below ``NO_DETECTION_ID`` or a row of ``NO_DETECTION_ID`` beside detections of its
            measurement.
    """
    pts = decode_points(msg, MEASUREMENT_FIELDS)
    key = stamp_ns(msg.header.stamp)
    if pts.shape[0] and ((pts["sender"] < 0).any() or (pts["frame"] < 0).any()):
        raise MalformedMessageError("delivered fields 'sender', 'frame': indices must be >= 0")
    if pts.shape[0] and (pts["id"] < NO_DETECTION_ID).any():
        raise MalformedMessageError(f"delivered field 'id': target ids must be >= 0 ({NO_DETECTION_ID}: "
                                    "a measurement without detections)")
    groups: dict[tuple[int, int], list[int]] = {}
    for r, (i, f) in enumerate(zip(pts["sender"].tolist(), pts["frame"].tolist())):
        groups.setdefault((i, f), []).append(r)
    out: list[DeliveredMeasurement] = []
    for (sender, frame), rows in groups.items():
        p = pts[rows]
        r0 = p[0]
        nav = _nav_of(r0["nav_t"], r0["nav_p"], r0["nav_v"], r0["nav_att"])
        g = r0["gimbal"]
        empty = p["id"] == NO_DETECTION_ID
        if empty.any() and p.shape[0] > 1:
            raise MalformedMessageError(f"delivered measurement of sender {sender}, frame {frame}: a row of id "
                                        f"{NO_DETECTION_ID} (no detections) beside detections")
        p = p[~empty]
        det = Detections(nav.t_s, p["id"].astype(np.int64), np.array(p["eps"], dtype=np.float64).reshape(-1, 2))
        out.append((sender, frame, det, nav, GimbalState(nav.t_s, float(g[0]), float(g[1]), bool(g[2] > 0.5))))
    return key, out


def heard_navs_from_msg(msg: Any) -> tuple[int, list[NavState]]:
    """``/<uav>/comms/navs`` -> its stamp and the navigation solutions by team index (inverse of
    ``heard_navs_to_msg``; exact).

    Raises:
        MalformedMessageError: on a wrong layout, a non-finite value or rows that are not the
            team indices ``0 .. n-1`` in order.
    """
    pts = decode_points(msg, TEAM_NAV_FIELDS)
    if not np.array_equal(pts["uav"], np.arange(pts.shape[0])):
        raise MalformedMessageError("heard navs field 'uav': rows must be the team indices 0 .. n-1 in order")
    return stamp_ns(msg.header.stamp), [_nav_of(r["t"], r["p"], r["v"], r["att"]) for r in pts]
