"""tracker_node: one EKF per target (Eqs. (10)-(12)) on the graph's messages.

Subscribes ``/world/cues`` and ``/<uav>/camera/camera_info`` (latched), ``/<uav>/nav``,
``/<uav>/gimbal/joint_states`` and ``/<uav>/camera/detections``; publishes ``/<uav>/tracks``
(one cloud per frame, stamped like the frame) and, every ``markers_every_n`` frames while it
has a subscriber, ``/<uav>/markers`` (2-sigma covariance ellipses of the tracks, the camera's
ground footprint and the last 120 samples of the navigation path, sampled at the marker rate
whether or not anyone listens).

Every input is decoded and checked (:mod:`uav_msgs_py.plausibility`) on arrival and the first
valid message per stream and stamp is kept (:mod:`uav_msgs_py.stepping`): a malformed, absurd,
duplicate, stale or future-stamped one is dropped and counted (``drops: {...}`` at exit), never
filtered.  Detections that arrive before the camera_info are held (raw) until it does.

Per frame k (nav, joint_states and detections all stamped k, matched by stamp in any arrival
order): at the first frame the bank starts from the cues with ``P0`` matching them and ``L``
from the geometry (:func:`uav_tracker.tracks.bank_from_cues`, as the pipeline), then
``predict_to(t_k, nav_k)``, ``update(detections_k, nav_k, gimbal_k)`` and ``miss_update`` (the
same arguments: the negative information with ``ekf.negative_info_p_detect``, the particle
estimate with ``ekf.particle_estimate_count``, their camera model the CameraInfo's with
``camera.range_m``): the call order of the in-process pipeline.  The noise model comes in as ROS parameters (``ekf.*``,
:mod:`uav_tracker.params`; run_all fills them from the scenario), so this package never reads a
scenario file.  ``markers_every_n`` may be changed while the node runs.

In a team (``team.index`` >= 0) the bank is wrapped in the aircraft's
:class:`~uav_tracker.fusion.TeamTracker` (``team.latency_frames`` of history) and, with two or
more aircraft (``team.size``), frame k also waits for ``/<uav>/comms/delivered`` stamped k (what
the comms node's link delivered to this UAV, possibly nothing): ``TeamTracker.step(k, nav_k,
own_k, delivered_k)``, the team pipeline's call (k counts the frames from 0: lockstep), with the
negative information of every camera frame it applies when ``ekf.negative_info_p_detect`` is set
(each aircraft's frames at its camera range, ``team.camera_ranges_m``).

    python -m uav_tracker.tracker_node --ros-args -p uav:=uav0
"""

from __future__ import annotations

import math
from collections import deque
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py import plausibility as pl
from uav_msgs_py.geometry import frames, ground
from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_msgs_py.params import TEAM_INDEX, TEAM_SIZE
from uav_msgs_py.stepping import EVICTED
from uav_msgs_py.wire.cdr import CdrCloud, cloud_from_cdr, nav_from_cdr
from uav_msgs_py.wire.layouts import CueArrays, PinholeParams
from uav_msgs_py.wire.readers import (
    camera_info_from_msg,
    cues_from_msg,
    detections_from_msg,
    gimbal_from_msg,
    measurements_from_msg,
    stamp_ns,
)
from uav_msgs_py.wire.values import time_ns_to_s
from uav_msgs_py.wire.writers import time_to_msg, tracks_to_msg
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.fusion import Measurement, TeamTracker
from uav_tracker.params import (
    CAMERA_RANGE_M,
    EKF_SPECS,
    MARKERS_EVERY_N,
    TEAM_CAMERA_RANGES_M,
    TEAM_LATENCY_FRAMES,
    TRACKER_SPECS,
    camera_ranges_from,
    ekf_config_from,
)
from uav_tracker.track_bank import TrackBank
from uav_tracker.tracks import bank_from_cues


def declare_ekf_config(node: Node) -> EkfConfig:
    """Declare the ``ekf.*`` parameters (:data:`uav_tracker.params.EKF_SPECS`) and build the config."""
    return ekf_config_from(ns.declare_specs(node, EKF_SPECS))


class TrackerNode(Node):
    """The tracker of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tracker", **kwargs)
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        values = ns.declare_specs(self, TRACKER_SPECS)
        self.cfg = ekf_config_from(values)
        self.markers_every_n: int = values[MARKERS_EVERY_N.name]
        self.range_m: float = values[CAMERA_RANGE_M.name]
        ns.on_parameter_change(self, TRACKER_SPECS, self._on_parameter)
        self.team_index: int = values[TEAM_INDEX.name]
        self.team_size: int = values[TEAM_SIZE.name]
        self.latency_frames: int = values[TEAM_LATENCY_FRAMES.name]
        self.camera_ranges_m = camera_ranges_from(values[TEAM_CAMERA_RANGES_M.name], self.team_size)
        self.linked = self.team_index >= 0 and self.team_size > 1  # frames also wait for the link's delivery
        self.team: TeamTracker | None = None
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        streams = ("nav", "joint_states", "detections") + (("delivered",) if self.linked else ())
        self.sync = ns.StampSync(streams, max_lead_ns=ns.declare_stamp_lead(self))
        self._early_det: deque[CdrCloud] = deque(maxlen=self.sync.max_pending)  # before camera_info
        self.bank: TrackBank | None = None
        self.cues: CueArrays | None = None
        self.camera: PinholeParams | None = None
        self.frames = 0
        self._path: deque[tuple[float, float, float]] = deque(maxlen=120)

        u = self.uav
        self.t_tracks = topics.tracks_topic(u)
        self.t_markers = topics.markers_topic(u)
        self.pub_tracks = self.create_publisher(PointCloud2, self.t_tracks, qos.DATA_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, self.t_markers, qos.MARKER_QOS)

    def _on_parameter(self, name: str, value: Any) -> None:
        if name == MARKERS_EVERY_N.name:
            self.markers_every_n = value

    # ---- start-up -------------------------------------------------------------------------

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        need = {self.t_tracks: (self.pub_tracks, self.wait_subscribers.get(self.t_tracks, 1))}
        ns.wait_for_matches(need, timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Subscribe to the camera info, the cues, the navigation state, the gimbal and the detections."""
        u = self.uav
        self.t_nav = topics.nav_topic(u)
        self.t_joint = topics.gimbal_joint_states_topic(u)
        self.t_det = topics.detections_topic(u)
        self.t_info = topics.camera_info_topic(u)
        self.create_subscription(CameraInfo, self.t_info, self._on_camera_info, qos.LATCHED_QOS)
        self.create_subscription(PointCloud2, topics.WORLD_CUES_TOPIC, self._on_cues, qos.LATCHED_QOS)
        now = partial(ns.clock_ns, self)
        # raw: decoded straight from the CDR, as nav_from_msg would (~5x faster)
        ns.subscribe_synced(self, self.drops, self.sync, "nav", Odometry, self.t_nav, nav_from_cdr,
                            self._advance, qos.DATA_QOS, raw=True, check=pl.check_nav, now_ns=now)
        ns.subscribe_synced(self, self.drops, self.sync, "joint_states", JointState, self.t_joint,
                            _stamped_gimbal, self._advance, qos.DATA_QOS, check=pl.check_gimbal, now_ns=now)
        self.drops.attach(self.sync, "detections", self.t_det)
        ns.subscribe_raw(self, PointCloud2, self.t_det, self._on_det, qos.DATA_QOS)  # CdrCloud views
        expected = {self.t_nav: ("world",), topics.WORLD_CUES_TOPIC: ("world",), self.t_info: ("sensor",),
                    self.t_joint: ("sensor",), self.t_det: ("sensor",), topics.CLOCK_TOPIC: ("world",)}
        if self.linked:
            t_link = topics.delivered_topic(u)
            ns.subscribe_synced(self, self.drops, self.sync, "delivered", PointCloud2, t_link, measurements_from_msg,
                                self._advance, qos.DATA_QOS, now_ns=now)
            expected[t_link] = ("comms",)
        self.foreign = ns.ForeignPublishers(self, self.drops, expected)

    # ---- callbacks ------------------------------------------------------------------------

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cam = self.drops.convert(self.t_info, camera_info_from_msg, msg)
        if cam is not None and self.camera is None:  # latched, once: the first valid one is kept
            self.camera = cam
            while self._early_det:
                self._put_det(self._early_det.popleft())
            self._advance()

    def _on_cues(self, msg: PointCloud2) -> None:
        cues = self.drops.convert(topics.WORLD_CUES_TOPIC, cues_from_msg, msg)
        if cues is not None and self.drops.convert(topics.WORLD_CUES_TOPIC, pl.check_cues, cues) is None:
            return
        if cues is not None and self.cues is None:
            self.cues = cues
            self._advance()

    def _on_det(self, data: bytes) -> None:
        msg = self.drops.convert(self.t_det, cloud_from_cdr, data)
        if msg is None:
            return
        if self.camera is None:  # decoded once the principal point is known
            if len(self._early_det) == self._early_det.maxlen:
                self.drops.drop(self.t_det, "too many held before the camera_info", EVICTED)
            self._early_det.append(msg)
        elif self._put_det(msg):
            self._advance()

    def _put_det(self, msg: CdrCloud) -> bool:
        """Decode and check detections on arrival; hold the first valid ones per stamp."""
        cam = self.camera
        assert cam is not None
        det = self.drops.convert(self.t_det, _checked_detections, msg, cam)
        return det is not None and self.sync.put("detections", det[0], det[1], ns.clock_ns(self))

    # ---- the frame ------------------------------------------------------------------------

    def _camera_model(self, cam: PinholeParams) -> CameraModel:
        """The camera model of the CameraInfo (FOV from its focal length and width) and ``camera.range_m``.

        The footprint of the negative information needs no pixel noise (0 here).
        """
        return CameraModel(fov_rad=cam.fov_rad, width_px=cam.width_px, height_px=cam.height_px,
                           range_m=self.range_m, pixel_sigma_px=0.0)

    def _advance(self) -> None:
        if self.camera is None or self.cues is None:
            return
        cam = self.camera
        for key, f in self.sync.pop_ready():
            det = f["detections"]
            nav: NavState = f["nav"]
            t_s = time_ns_to_s(key)
            if self.bank is None:
                c = self.cues
                self.bank = bank_from_cues(c.ids, c.p_ne_m, c.v_ne_mps, c.sigma_p_m, c.sigma_v_mps, nav,
                                           self.cfg, cam.focal_px, self._camera_model(cam))
                if self.team_index >= 0:
                    self.team = TeamTracker(self.bank, self.team_index, history_frames=self.latency_frames,
                                            reanchor=self.team_size > 1, camera_ranges_m=self.camera_ranges_m)
            if self.team is not None:
                heard = [Measurement(frame, sender, d, n, g) for sender, frame, d, n, g in f.get("delivered", ())]
                tracks = self.team.step(self.frames, nav, Measurement(self.frames, self.team_index, det, nav,
                                                                      f["joint_states"]), heard)
            else:
                self.bank.predict_to(t_s, nav)
                self.bank.update(det, nav, f["joint_states"])
                self.bank.miss_update(det, nav, f["joint_states"])  # ekf.negative_info_p_detect; steps the particle estimate
                tracks = self.bank.arrays()
            self.pub_tracks.publish(tracks_to_msg(tracks))
            self.frames += 1
            if self.markers_every_n and (self.frames - 1) % self.markers_every_n == 0:
                # the path is sampled at the marker rate: a few hundred points cost ~1 ms to build
                self._path.append((float(nav.p_ned_m[1]), float(nav.p_ned_m[0]), float(-nav.p_ned_m[2])))
                # built only when someone listens (RViz, Foxglove, a recorder): ~3 ms a time
                if self.pub_markers.get_subscription_count() > 0:
                    fov = ground.fov_footprint_ne(nav, f["joint_states"], cam.focal_px, cam.width_px, cam.height_px)
                    self.pub_markers.publish(track_markers(tracks, self._path, self.uav, fov))



def _stamped_gimbal(msg: JointState) -> tuple[int, Any]:
    return stamp_ns(msg.header.stamp), gimbal_from_msg(msg)


def _checked_detections(msg: CdrCloud, cam: PinholeParams) -> tuple[int, Any]:
    key = stamp_ns(msg.header.stamp)
    det = detections_from_msg(msg, cx_px=cam.cx_px, cy_px=cam.cy_px)
    return key, pl.check_detections(det, cam.width_px, cam.height_px)


def covariance_ellipse(P_ne: NDArray[np.float64], n_sigma: float = 2.0) -> tuple[float, float, float]:
    """Semi-axes (m) and the ENU yaw (rad) of the ``n_sigma`` ellipse of a NED 2x2 covariance."""
    P_enu = frames.cov_ned_to_enu(P_ne)
    w, V = np.linalg.eigh(0.5 * (P_enu + P_enu.T))
    w = np.maximum(w, 0.0)
    return (n_sigma * math.sqrt(w[1]), n_sigma * math.sqrt(w[0]), math.atan2(V[1, 1], V[0, 1]))


def track_markers(tracks: TrackArrays, path_enu: Any, uav: str,
                  fov_ne: NDArray[np.float64] | None = None) -> MarkerArray:
    """2-sigma covariance ellipses of every track, the UAV's navigation path and the camera's
    ground footprint, in ``map``."""
    out = MarkerArray()
    stamp = time_to_msg(tracks.t_s)
    if fov_ne is not None:
        out.markers.append(_line_strip(stamp, f"{uav}/fov", (0.2, 1.0, 0.2),
                                       [Point(x=float(p[1]), y=float(p[0]), z=0.0) for p in (*fov_ne, fov_ne[0])]))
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
    out.markers.append(_line_strip(stamp, f"{uav}/path", (0.2, 0.6, 1.0),
                                   [Point(x=p[0], y=p[1], z=p[2]) for p in path_enu]))
    return out


def _line_strip(stamp: Any, ns_name: str, rgb: tuple[float, float, float], points: list[Point]) -> Marker:
    """A 1 m wide, opaque line strip in ``map`` (the footprint, the path)."""
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = topics.MAP_FRAME
    m.ns, m.id, m.type, m.action = ns_name, 0, Marker.LINE_STRIP, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 1.0)
    m.points = points
    return m


def main(args: list[str] | None = None) -> int:
    """Run the ``tracker`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(TrackerNode, args, name="tracker")


if __name__ == "__main__":
    raise SystemExit(main())
