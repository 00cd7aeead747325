"""The TF tree of one UAV, ROS-free: every transform of ``/tf`` and ``/tf_static`` from the
graph's values, and the ground points of the detections.

The tree (REP-103 frames: ``map`` ENU, bodies FLU; REP-105 names)::

    map ─┬─ <uav>/base_link ── <uav>/gimbal ── <uav>/camera_optical
         └─ <uav>/base_link_nav

* ``map -> <uav>/base_link``: the true pose (``/<uav>/truth``), as a simulator publishes it;
  position and orientation are the Odometry's own values, copied bit for bit.
* ``map -> <uav>/base_link_nav``: the navigation solution (``/<uav>/nav``), a second estimate
  of the same body placed beside the truth.  REP-105's alternative, ``map -> odom ->
  base_link``, fits a drifting, continuous odometry corrected by a localiser; this nav solution
  is an absolute GPS/INS-like fix with white errors per frame, not odometry, and giving
  ``base_link`` two parents is impossible in TF, so the estimate gets its own child of ``map``
  (the sensors hang off the true body, which is what the simulated camera saw).
* ``<uav>/base_link -> <uav>/gimbal``: the gimbal angles of ``/<uav>/gimbal/joint_states``,
  Eq. (1) (:func:`uav_msgs_py.geometry.rotations.R_body_to_gimbal`); the gimbal frame is the
  paper's (x along the optical axis, the paper's FRD body at zero angles), at the body origin
  as Eq. (8) assumes (no lever arm).
* ``<uav>/gimbal -> <uav>/camera_optical``: Eq. (2), fixed, on ``/tf_static``; the optical frame
  is x right, y down, z along the optical axis (REP-103's ``*_optical``, the paper's camera frame).

Composed, ``map -> camera_optical`` is ``T R_b^i R_g^b R_c^g`` (``T``: NED -> ENU), the chain
of Eq. (8) that the sensor and the tracker use, so a viewer draws the camera where the
simulation pointed it.  :func:`tf_message_cdr` encodes transforms as ``tf2_msgs/msg/TFMessage``
CDR with rosbags' typestore (for bags written without ROS, and for tests against rclpy).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py import topics
from uav_msgs_py.geometry import frames, ground
from uav_msgs_py.geometry.states import GimbalState, NavState
from uav_msgs_py.wire.values import time_s_to_ns

FloatArray = NDArray[np.float64]

#: ``tf2_msgs/msg/TFMessage``: the type of ``/tf`` and ``/tf_static``.
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

#: The camera frame in the gimbal frame, Eq. (2): 120 deg about ``(1, 1, 1)/sqrt(3)``
#: (camera x = gimbal y, camera y = gimbal z, camera z = gimbal x), ``(x, y, z, w)``.
Q_CAMERA_IN_GIMBAL: tuple[float, float, float, float] = (0.5, 0.5, 0.5, 0.5)

#: The smallest downward component of a unit line of sight that is geolocated on the ground.
GROUND_MIN_DOWN = ground.FOOTPRINT_MIN_DOWN


@dataclass(frozen=True)
class Transform:
    """One ``geometry_msgs/TransformStamped``: the pose of ``child`` in ``parent``.

    Attributes:
        stamp_ns: header stamp, integer nanoseconds (0 for a static transform).
        parent: ``header.frame_id``.
        child: ``child_frame_id``.
        translation_m: the child's origin in parent coordinates, metres.
        rotation_xyzw: the child's orientation in the parent, ``v_parent = R(q) v_child``.
    """

    stamp_ns: int
    parent: str
    child: str
    translation_m: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


@dataclass(frozen=True)
class UavFrames:
    """The frame ids of one UAV's tree (see the module docstring)."""

    uav: str
    map: str
    base_link: str
    base_link_nav: str
    gimbal: str
    camera_optical: str

    def edges(self) -> tuple[tuple[str, str], ...]:
        """``(parent, child)`` of every transform of the tree, dynamic ones first."""
        return ((self.map, self.base_link), (self.map, self.base_link_nav),
                (self.base_link, self.gimbal), (self.gimbal, self.camera_optical))

    def names(self) -> frozenset[str]:
        """Every frame of the tree."""
        return frozenset(f for e in self.edges() for f in e)


def uav_frames(uav: str = topics.DEFAULT_UAV) -> UavFrames:
    """The frame ids of ``uav``'s tree.

    Raises:
        ValueError: for a UAV name that is not a ROS name token.
    """
    return UavFrames(uav, topics.MAP_FRAME, topics.base_link_frame(uav), topics.base_link_nav_frame(uav),
                     topics.gimbal_frame(uav), topics.camera_optical_frame(uav))


def pose_transform(stamp_ns: int, parent: str, child: str, p_m: Sequence[float],
                   q_xyzw: Sequence[float]) -> Transform:
    """A pose as a transform, its values copied unchanged (an Odometry's ``pose.pose``).

    Args:
        stamp_ns: the stamp, ns.
        parent, child: the frames.
        p_m: the position ``(x, y, z)`` in ``parent``.
        q_xyzw: the orientation in ``parent``.

    Raises:
        ValueError: unless 3 and 4 finite values are given.
    """
    p = tuple(float(v) for v in p_m)
    q = tuple(float(v) for v in q_xyzw)
    if len(p) != 3 or len(q) != 4 or not all(math.isfinite(v) for v in p + q):
        raise ValueError(f"pose of {child!r}: need 3 + 4 finite values, got {p!r}, {q!r}")
    return Transform(int(stamp_ns), parent, child, (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]))


def gimbal_quat_in_flu(azimuth_rad: float, elevation_rad: float) -> tuple[float, float, float, float]:
    """The gimbal frame's orientation in the FLU body frame: ``R = D R_g^b`` of Eq. (1).

    ``D = diag(1, -1, -1)`` takes the paper's FRD body to FLU, so ``q = q_D q_z(az) q_y(-el)``,
    which expands to ``(c_a c_e, -s_a c_e, -c_a s_e, -s_a s_e)`` with the half-angle sines and
    cosines ``s_a, c_a, s_e, c_e`` (a positive elevation points below the body's x-y plane).

    Args:
        azimuth_rad, elevation_rad: the gimbal angles, radians.

    Returns:
        The unit quaternion ``(x, y, z, w)``.
    """
    sa, ca = math.sin(0.5 * azimuth_rad), math.cos(0.5 * azimuth_rad)
    se, ce = math.sin(0.5 * elevation_rad), math.cos(0.5 * elevation_rad)
    return (ca * ce, -sa * ce, -ca * se, -sa * se)


def gimbal_transform(f: UavFrames, gimbal: GimbalState) -> Transform:
    """``<uav>/base_link -> <uav>/gimbal`` at the gimbal state's stamp (see the module docstring).

    Raises:
        ValueError: for a non-finite angle.
    """
    az, el = float(gimbal.azimuth_rad), float(gimbal.elevation_rad)
    if not (math.isfinite(az) and math.isfinite(el)):
        raise ValueError(f"gimbal angles must be finite, got {az!r}, {el!r}")
    return Transform(time_s_to_ns(gimbal.t_s), f.base_link, f.gimbal, (0.0, 0.0, 0.0), gimbal_quat_in_flu(az, el))


def static_transforms(f: UavFrames) -> tuple[Transform, ...]:
    """The transforms of ``/tf_static`` (stamp 0: valid at every time): ``gimbal -> camera_optical``."""
    return (Transform(0, f.gimbal, f.camera_optical, (0.0, 0.0, 0.0), Q_CAMERA_IN_GIMBAL),)


def detection_ground_points_enu(nav: NavState, gimbal: GimbalState, eps_px: ArrayLike,
                                focal_px: float, min_down: float = GROUND_MIN_DOWN
                                ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Eq. (8) on flat ground for detections: where each pixel's line of sight meets ``d = 0``.

    Uses the navigation solution (what the tracker knows), so the points show the
    measurement as the filter sees it, navigation errors included.

    Args:
        nav: the UAV's position and attitude at the detections' stamp.
        gimbal: the gimbal angles at that stamp.
        eps_px: pixel coordinates from the image centre, shape (n, 2).
        focal_px: focal length in pixels.
        min_down: rays whose unit downward component is at most this are left out.

    Returns:
        ``(points, kept)``: ENU ground points (``z = 0`` up to rounding) of the kept rays,
        shape (m, 3), and the mask over the n detections, shape (n,).
    """
    eps = np.asarray(eps_px, dtype=np.float64).reshape(-1, 2)
    if eps.shape[0] == 0:
        return np.empty((0, 3)), np.zeros(0, dtype=bool)
    rays = ground.los_inertial(eps, focal_px, nav.roll_rad, nav.pitch_rad, nav.yaw_rad,
                               gimbal.azimuth_rad, gimbal.elevation_rad)
    kept = rays[:, 2] > min_down
    p_ned = ground.geolocate(nav.p_ned_m, rays[kept]) if kept.any() else np.empty((0, 3))
    return frames.ned_to_enu(p_ned), kept


def frames_in_tree(uavs: Iterable[str]) -> frozenset[str]:
    """Every frame of the trees of a team (``map`` once)."""
    out: set[str] = set()
    for u in uavs:
        out |= uav_frames(u).names()
    return frozenset(out)


def tf_message_cdr(transforms: Sequence[Transform]) -> bytes:
    """``tf2_msgs/msg/TFMessage`` as little-endian CDR (what rclpy serialises), via rosbags.

    Args:
        transforms: the message's transforms, in order.

    Returns:
        The serialised message, with its 4-byte encapsulation header.
    """
    from uav_geoloc_sim.bag import typestore

    store = typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Tf, Stamped = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"]
    items = []
    for t in transforms:
        sec, nanosec = divmod(int(t.stamp_ns), 1_000_000_000)
        items.append(Stamped(
            header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=t.parent),
            child_frame_id=t.child,
            transform=Tf(translation=Vector3(*t.translation_m), rotation=Quaternion(*t.rotation_xyzw))))
    return bytes(store.serialize_cdr(T[TF_MESSAGE](transforms=items), TF_MESSAGE))


__all__ = ["GROUND_MIN_DOWN", "Q_CAMERA_IN_GIMBAL", "TF_MESSAGE", "Transform", "UavFrames",
           "detection_ground_points_enu", "frames_in_tree", "gimbal_quat_in_flu", "gimbal_transform",
           "pose_transform", "static_transforms", "tf_message_cdr", "uav_frames"]
