"""tracker_node: one EKF per target (Eqs. (10)-(12)) on the graph's messages.

Subscribes ``/world/cues`` and ``/<uav>/camera/camera_info`` (latched), ``/<uav>/nav``,
``/<uav>/gimbal/joint_states`` and ``/<uav>/camera/detections``; publishes ``/<uav>/tracks``
(one cloud per frame, stamped like the frame) and, every ``markers_every_n`` frames while it
has a subscriber, ``/<uav>/markers`` (2-sigma covariance ellipses of the tracks, the camera's
ground footprint and the last 120 samples of the navigation path, sampled at the marker rate
whether or not anyone listens).

Per frame k (nav, joint_states and detections all stamped k, matched by stamp in any arrival
order): at the first frame the bank starts from the cues with ``P0`` matching them and ``L``
from the geometry (:func:`uav_tracker.ekf.initial_state`, as ``make_track_bank``), then
``predict_to(t_k, nav_k)`` and ``update(detections_k, nav_k, gimbal_k)``: the call order of
the in-process pipeline.  The noise model comes in as ROS parameters (``ekf.*``; run_all fills
them from the scenario), so this package never reads a scenario file.

    python -m uav_tracker.tracker_node --ros-args -p uav:=uav0
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from uav_msgs_py import conversions as cv
from uav_msgs_py import node_support as ns
from uav_msgs_py import qos, topics
from uav_msgs_py.geometry import frames
from uav_msgs_py.geometry.camera import los_camera_from_pixels
from uav_msgs_py.geometry.rotations import R_camera_to_inertial
from uav_msgs_py.geometry.states import GimbalState, NavState, TrackArrays

from uav_tracker.ekf import EkfConfig, TrackBank, camera_los_sigma_rad, initial_state

#: The paper scenario's noise model (defaults when the node runs on its own).
_PAPER_FOCAL_PX = 320.0 / math.tan(math.radians(15.0))
DEFAULT_EKF = EkfConfig(
    q_velocity=0.1,
    q_range=1.0,
    gps_sigma_ned_m=(0.21, 0.21, 0.40),
    attitude_sigma_rad=(math.radians(1.0), math.radians(1.0), math.radians(2.0)),
    los_sigma_rad=camera_los_sigma_rad(2.0, _PAPER_FOCAL_PX, math.radians(0.5)),
    floor_sigma_m=0.1,
)


def declare_ekf_config(node: Node, default: EkfConfig = DEFAULT_EKF) -> EkfConfig:
    """Declare the ``ekf.*`` parameters (the filter's noise model) and build the config.

    Also used by the gimbal manager and path planner nodes (their predicted covariances use
    the same model).
    """
    return EkfConfig(
        q_velocity=ns.declare_float(node, "ekf.q_velocity", default.q_velocity,
                                    "process noise density on each velocity, (m/s)^2/s", 0.0),
        q_range=ns.declare_float(node, "ekf.q_range", default.q_range,
                                 "process noise density on the range state L, m^2/s", 0.0),
        gps_sigma_ned_m=ns.declare_float_array(  # type: ignore[arg-type]
            node, "ekf.gps_sigma_ned_m", default.gps_sigma_ned_m,
            "white GPS noise per axis north, east, down, m", 3, 0.0),
        attitude_sigma_rad=ns.declare_float_array(  # type: ignore[arg-type]
            node, "ekf.attitude_sigma_rad", default.attitude_sigma_rad,
            "roll, pitch, yaw noise, rad", 3, 0.0),
        los_sigma_rad=ns.declare_float(node, "ekf.los_sigma_rad", default.los_sigma_rad,
                                       "isotropic line-of-sight noise (pixel + encoder), rad", 0.0),
        floor_sigma_m=ns.declare_float(node, "ekf.floor_sigma_m", default.floor_sigma_m,
                                       "isotropic noise floor of the measured point, m", 1e-12),
        # options a policy may turn on (Policy.tracker_options); -1 means off (the paper's EKF)
        maneuver_nis_gate=_optional(ns.declare_float(
            node, "ekf.maneuver_nis_gate", _or_off(default.maneuver_nis_gate),
            "NIS above which a detection resets the velocity covariance (maneuver); -1: off", -1.0)),
        maneuver_velocity_sigma_mps=ns.declare_float(
            node, "ekf.maneuver_velocity_sigma_mps", default.maneuver_velocity_sigma_mps,
            "velocity sigma after a detected maneuver, m/s", 0.0),
        area_half_width_m=_optional(ns.declare_float(
            node, "ekf.area_half_width_m", _or_off(default.area_half_width_m),
            "half width of the known square the targets stay in (predictions turn back); -1: off", -1.0)),
        unseen_velocity_decay_s=_optional(ns.declare_float(
            node, "ekf.unseen_velocity_decay_s", _or_off(default.unseen_velocity_decay_s),
            "time constant of the expected-velocity decay of unseen tracks, s; -1: off", -1.0)),
        unseen_decay_after_s=ns.declare_float(
            node, "ekf.unseen_decay_after_s", default.unseen_decay_after_s,
            "how long a track is unseen before its velocity decays, s", 0.0),
        gps_bias_sigma_ned_m=ns.declare_float_array(  # type: ignore[arg-type]
            node, "ekf.gps_bias_sigma_ned_m", default.gps_bias_sigma_ned_m or (0.0, 0.0, 0.0),
            "steady sigma per axis of the Gauss-Markov GPS error, consider states; zeros: off", 3, 0.0),
        gps_bias_tau_s=_optional(ns.declare_float(
            node, "ekf.gps_bias_tau_s", _or_off(default.gps_bias_tau_s),
            "time constant of that GPS error, s; -1: a constant bias", -1.0)),
    )


def _or_off(value: float | None) -> float:
    return -1.0 if value is None else float(value)


def _optional(value: float) -> float | None:
    """A parameter's ``-1`` (any negative value) as None: the option is off."""
    return None if value < 0.0 else value


def bank_from_cues(cues: cv.CueArrays, nav0: NavState, cfg: EkfConfig, focal_px: float) -> TrackBank:
    """The track bank of the first frame, as ``uav_geoloc_sim.components.make_track_bank``."""
    sp, sv = cues.sigma_p_m, cues.sigma_v_mps
    if sp.size and (sp == sp[0]).all() and (sv == sv[0]).all():
        x, P = initial_state(cues.p_ne_m, cues.v_ne_mps, float(sp[0]), float(sv[0]), nav0.p_ned_m)
    else:  # per-target sigmas (a foreign cue source): one target at a time
        x = np.zeros((sp.size, 5))
        P = np.zeros((sp.size, 5, 5))
        for i in range(sp.size):
            x[i:i + 1], P[i:i + 1] = initial_state(cues.p_ne_m[i], cues.v_ne_mps[i], float(sp[i]),
                                                   float(sv[i]), nav0.p_ned_m)
    return TrackBank(cues.ids, x, P, nav0.t_s, cfg, focal_px, nav0.p_ned_m)


class TrackerNode(Node):
    """The tracker of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tracker", **kwargs)
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        self.cfg = declare_ekf_config(self)
        self.markers_every_n = ns.declare_int(
            self, "markers_every_n", 10, "publish /<uav>/markers every n frames (0: never)", 0)
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        self.sync = ns.StampSync(("nav", "joint_states", "detections"))
        self.bank: TrackBank | None = None
        self.cues: cv.CueArrays | None = None
        self.camera: cv.PinholeParams | None = None
        self.frames = 0
        self._path: deque[tuple[float, float, float]] = deque(maxlen=120)

        u = self.uav
        self.t_tracks = topics.tracks_topic(u)
        self.t_markers = topics.markers_topic(u)
        self.pub_tracks = self.create_publisher(PointCloud2, self.t_tracks, qos.DATA_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, self.t_markers, qos.MARKER_QOS)

    # ---- start-up -------------------------------------------------------------------------

    def wait_ready(self) -> None:
        need = {self.t_tracks: (self.pub_tracks, self.wait_subscribers.get(self.t_tracks, 1))}
        ns.wait_for_matches(need, timeout_s=self.startup_timeout_s)

    def start(self) -> None:
        u = self.uav
        self.t_nav = topics.nav_topic(u)
        self.t_joint = topics.gimbal_joint_states_topic(u)
        self.t_det = topics.detections_topic(u)
        self.t_info = topics.camera_info_topic(u)
        self.create_subscription(CameraInfo, self.t_info, self._on_camera_info, qos.LATCHED_QOS)
        self.create_subscription(PointCloud2, topics.WORLD_CUES_TOPIC, self._on_cues, qos.LATCHED_QOS)
        self.create_subscription(Odometry, self.t_nav, self._on_nav, qos.DATA_QOS, raw=True)
        self.create_subscription(JointState, self.t_joint, self._on_joint, qos.DATA_QOS)
        self.create_subscription(PointCloud2, self.t_det, self._on_det, qos.DATA_QOS)

    # ---- callbacks ------------------------------------------------------------------------

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cam = self.drops.convert(self.t_info, cv.camera_info_from_msg, msg)
        if cam is not None:
            self.camera = cam
            self._advance()

    def _on_cues(self, msg: PointCloud2) -> None:
        cues = self.drops.convert(topics.WORLD_CUES_TOPIC, cv.cues_from_msg, msg)
        if cues is not None and self.cues is None:
            self.cues = cues
            self._advance()

    def _on_nav(self, data: bytes) -> None:
        # a raw subscription: decoded straight from the CDR, as nav_from_msg would (~5x faster)
        got = self.drops.convert(self.t_nav, cv.nav_from_cdr, data)
        if got is not None:
            self.sync.put("nav", got[0], got[1])
            self._advance()

    def _on_joint(self, msg: JointState) -> None:
        gimbal = self.drops.convert(self.t_joint, cv.gimbal_from_msg, msg)
        if gimbal is not None:
            self.sync.put("joint_states", cv.stamp_ns(msg.header.stamp), gimbal)
            self._advance()

    def _on_det(self, msg: PointCloud2) -> None:
        # decoded once the principal point is known (camera_info): keep the message until then
        try:
            key = cv.stamp_ns(msg.header.stamp)
        except cv.MalformedMessageError as exc:
            self.drops.drop(self.t_det, str(exc))
            return
        self.sync.put("detections", key, msg)
        self._advance()

    # ---- the frame ------------------------------------------------------------------------

    def _advance(self) -> None:
        if self.camera is None or self.cues is None:
            return
        cam = self.camera
        for key, f in self.sync.pop_ready():
            det = self.drops.convert(self.t_det, cv.detections_from_msg, f["detections"],
                                     cx_px=cam.cx_px, cy_px=cam.cy_px)
            if det is None:
                continue  # never fed to the filter; in lockstep the world stalls and says so
            nav: NavState = f["nav"]
            t_s = cv.time_ns_to_s(key)
            if self.bank is None:
                self.bank = bank_from_cues(self.cues, nav, self.cfg, cam.focal_px)
            self.bank.predict_to(t_s, nav)
            self.bank.update(det, nav, f["joint_states"])
            tracks = self.bank.arrays()
            self.pub_tracks.publish(cv.tracks_to_msg(tracks))
            self.frames += 1
            if self.markers_every_n and (self.frames - 1) % self.markers_every_n == 0:
                # the path is sampled at the marker rate: a few hundred points cost ~1 ms to build
                self._path.append((float(nav.p_ned_m[1]), float(nav.p_ned_m[0]), float(-nav.p_ned_m[2])))
                # built only when someone listens (RViz, Foxglove, a recorder): ~3 ms a time
                if self.pub_markers.get_subscription_count() > 0:
                    fov = fov_footprint_ne(nav, f["joint_states"], cam)
                    self.pub_markers.publish(track_markers(tracks, self._path, self.uav, fov))

    def destroy_node(self) -> None:
        if self.drops.total:
            self.get_logger().warning(f"dropped {self.drops.total} malformed message(s): {dict(self.drops.counts)}")
        super().destroy_node()


def covariance_ellipse(P_ne: NDArray[np.float64], n_sigma: float = 2.0) -> tuple[float, float, float]:
    """Semi-axes (m) and the ENU yaw (rad) of the ``n_sigma`` ellipse of a NED 2x2 covariance."""
    P_enu = frames.cov_ned_to_enu(P_ne)
    w, V = np.linalg.eigh(0.5 * (P_enu + P_enu.T))
    w = np.maximum(w, 0.0)
    return (n_sigma * math.sqrt(w[1]), n_sigma * math.sqrt(w[0]), math.atan2(V[1, 1], V[0, 1]))


def fov_footprint_ne(nav: NavState, gimbal: GimbalState, cam: cv.PinholeParams) -> NDArray[np.float64] | None:
    """The camera's footprint on the ground (NED north, east of the 4 image corners, (4, 2)),
    from the navigation solution and the gimbal angles, Eq. (8); None when a corner ray does
    not hit the ground."""
    w, h = cam.width_px / 2.0, cam.height_px / 2.0
    corners = los_camera_from_pixels(np.array([[-w, -h], [w, -h], [w, h], [-w, h]]), cam.focal_px)
    rays = corners @ R_camera_to_inertial(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, gimbal.azimuth_rad,
                                          gimbal.elevation_rad).T
    if (rays[:, 2] <= 1e-3).any():
        return None
    t = -nav.p_ned_m[2] / rays[:, 2]
    return nav.p_ned_m[:2] + t[:, None] * rays[:, :2]


def track_markers(tracks: TrackArrays, path_enu: Any, uav: str,
                  fov_ne: NDArray[np.float64] | None = None) -> MarkerArray:
    """2-sigma covariance ellipses of every track, the UAV's navigation path and the camera's
    ground footprint, in ``map``."""
    out = MarkerArray()
    stamp = cv.time_to_msg(tracks.t_s)
    if fov_ne is not None:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = topics.MAP_FRAME
        m.ns, m.id, m.type, m.action = f"{uav}/fov", 0, Marker.LINE_STRIP, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 1.0
        m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 1.0, 0.2, 1.0
        m.points = [Point(x=float(p[1]), y=float(p[0]), z=0.0) for p in (*fov_ne, fov_ne[0])]
        out.markers.append(m)
    for i in range(tracks.n):
        a, b, yaw = covariance_ellipse(tracks.P_ne[i])
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = topics.MAP_FRAME
        m.ns, m.id, m.type, m.action = f"{uav}/tracks", int(tracks.ids[i]), Marker.CYLINDER, Marker.ADD
        m.pose.position.x, m.pose.position.y = float(tracks.x[i, 1]), float(tracks.x[i, 0])
        m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
        m.scale.x, m.scale.y, m.scale.z = max(2.0 * a, 0.1), max(2.0 * b, 0.1), 0.2
        m.color.r, m.color.g, m.color.b, m.color.a = 1.0, 0.6, 0.0, 0.5
        out.markers.append(m)
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = topics.MAP_FRAME
    m.ns, m.id, m.type, m.action = f"{uav}/path", 0, Marker.LINE_STRIP, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 0.6, 1.0, 1.0
    m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in path_enu]
    out.markers.append(m)
    return out


def main(args: list[str] | None = None) -> int:
    return ns.run_node(TrackerNode, args, name="tracker")


if __name__ == "__main__":
    raise SystemExit(main())
