"""sensor_node: the camera-gimbal (Eqs. (6)-(7), FOV, range, pixel noise) on the graph's messages.

Subscribes ``/<uav>/truth``, ``/world/targets`` and ``/<uav>/gimbal/point_of_interest``;
publishes ``/<uav>/camera/camera_info`` (latched, once), and per frame
``/<uav>/gimbal/joint_states`` and ``/<uav>/camera/detections`` (an empty cloud when nothing is
seen), both stamped like the frame's truth.

Order of the core calls, the in-process pipeline's exactly: for frame k (truth and targets
stamped k) the sensor first applies the point of interest chosen at frame k-1 with the truth
of k-1 (``command(poi_{k-1}, truth_{k-1})``, ``step(truth_{k-1}, Ts)``), then
``observe(truth_k, targets_k)``.  In lockstep it waits for that point of interest (matched by
stamp, whatever the arrival order); it does the gimbal step as soon as the point arrives, so
the step overlaps the world's.  In real time it uses the latest point received.  Its random
streams (pixels, encoder) come from ``make_streams(seed, run)``, as in the pipeline; in a team
scenario (a ``uavs`` section) they are the aircraft named by ``uav``'s own, and its camera is
that aircraft's (``components.make_team``, as in the team pipeline).

    python -m uav_geoloc_sim.sensor_node --ros-args -p scenario:=paper -p seed:=1
"""

from __future__ import annotations

from functools import partial
from typing import Any

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2

from uav_geoloc_sim.components import aircraft_named, make_sensor
from uav_geoloc_sim.params import RUN_SPECS, SENSOR_SPECS, load_run
from uav_geoloc_sim.streams import make_streams
from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py import plausibility as pl
from uav_msgs_py.geometry.states import Detections, NavState
from uav_msgs_py.stepping import STALE, StampSync
from uav_msgs_py.wire.cdr import nav_from_cdr
from uav_msgs_py.wire.layouts import principal_point_px
from uav_msgs_py.wire.readers import stamp_ns, stamped_point_from_msg, targets_from_msg
from uav_msgs_py.wire.values import time_ns_to_s
from uav_msgs_py.wire.writers import camera_info_to_msg, detections_to_msg, gimbal_to_msg


class SensorNode(Node):
    """The camera-gimbal of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sensor", **kwargs)
        self.scenario, self.seed, self.run = load_run(ns.declare_specs(self, RUN_SPECS))
        self.camera_enabled = bool(ns.declare_specs(self, SENSOR_SPECS)["camera_enabled"])
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        s = self.scenario
        self.dt_s = s.dt_s
        if s.uavs:  # a team: this aircraft's camera and streams, as the team pipeline builds them
            a = aircraft_named(s, self.seed, self.run, self.uav)
            s, self.sensor = a.scenario, a.sensor
        else:
            self.sensor = make_sensor(s, make_streams(self.seed, self.run))
        cam = s.camera.model()
        self.cx_px, self.cy_px = principal_point_px(cam.width_px, cam.height_px)
        self.optical_frame = topics.camera_optical_frame(self.uav)
        self.body_frame = topics.base_link_frame(self.uav)
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        lead_ns = ns.declare_stamp_lead(self, self.dt_s)
        self.frames = ns.StampSync(("truth", "targets"), max_lead_ns=lead_ns)
        self.pois = StampSync(("poi",), max_lead_ns=lead_ns)  # lockstep: the points of interest, by stamp
        self.latest_poi: Any = None
        self.prev_key: int | None = None       # stamp of the last observed frame
        self.prev_truth: NavState | None = None
        self.stepped = True                    # the gimbal has been advanced past prev_key

        u = self.uav
        self.t_info = topics.camera_info_topic(u)
        self.t_joint = topics.gimbal_joint_states_topic(u)
        self.t_det = topics.detections_topic(u)
        self.t_poi = topics.point_of_interest_topic(u)
        info_pub = self.create_publisher(CameraInfo, self.t_info, qos.LATCHED_QOS)
        info_pub.publish(camera_info_to_msg(width_px=cam.width_px, height_px=cam.height_px,
                                               focal_px=cam.focal_px, frame_id=self.optical_frame,
                                               fov_rad=cam.fov_rad))
        self._info_pub = info_pub
        self.pub_joint = self.create_publisher(JointState, self.t_joint, qos.DATA_QOS)
        self.pub_det = self.create_publisher(PointCloud2, self.t_det, qos.DATA_QOS)
        # the feedback input exists from the start (it closes a loop, see node_support)
        self.drops.attach(self.pois, "poi", self.t_poi)
        self.create_subscription(PointStamped, self.t_poi, self._on_poi, qos.DATA_QOS)

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        ws = self.wait_subscribers
        ns.wait_for_matches({self.t_joint: (self.pub_joint, ws.get(self.t_joint, 1)),
                             self.t_det: (self.pub_det, ws.get(self.t_det, 1))},
                            timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Subscribe to the truth and the targets; each synced pair is one sensed frame."""
        self.t_truth = topics.truth_topic(self.uav)
        now = partial(ns.clock_ns, self)
        # raw: decoded straight from the CDR, as nav_from_msg would (~5x faster)
        ns.subscribe_synced(self, self.drops, self.frames, "truth", Odometry, self.t_truth,
                            partial(nav_from_cdr, expected_child_frame_id=self.body_frame), self._advance,
                            qos.DATA_QOS, raw=True, check=pl.check_nav, now_ns=now)
        ns.subscribe_synced(self, self.drops, self.frames, "targets", PointCloud2, topics.WORLD_TARGETS_TOPIC,
                            _stamped_targets, self._advance, qos.DATA_QOS, check=pl.check_targets, now_ns=now)
        self.foreign = ns.ForeignPublishers(self, self.drops, {
            self.t_truth: ("world",), topics.WORLD_TARGETS_TOPIC: ("world",), self.t_poi: ("gimbal_manager",),
            topics.CLOCK_TOPIC: ("world",)})

    # ---- callbacks ------------------------------------------------------------------------

    def _on_poi(self, msg: PointStamped) -> None:
        got = self.drops.convert(self.t_poi, stamped_point_from_msg, msg)
        if got is None or self.drops.convert(self.t_poi, pl.check_point, got[1]) is None:
            return
        key, poi = got
        if self.prev_key is not None and key < self.prev_key:
            self.drops.drop(self.t_poi, "stamped before the last frame observed", STALE)
            return
        if self.pois.put("poi", key, poi, ns.clock_ns(self)):  # a duplicate: the first is kept
            self.latest_poi = poi
            self._advance()

    # ---- the frame ------------------------------------------------------------------------

    def _step_gimbal(self, poi: Any, dt_s: float) -> None:
        assert self.prev_truth is not None
        self.sensor.command(poi, self.prev_truth)
        self.sensor.step(self.prev_truth, dt_s)
        self.stepped = True
        if self.prev_key is not None:
            self.pois.discard_through(self.prev_key)

    def _advance(self) -> None:
        lockstep = self.mode == "lockstep"
        if lockstep and not self.stepped and self.prev_key is not None and self.pois.has(self.prev_key, "poi"):
            self._step_gimbal(self.pois.get(self.prev_key, "poi"), self.dt_s)
        if lockstep and not self.stepped:
            return  # frame k waits for the point of interest of frame k-1
        while (item := self.frames.pop_next()) is not None:
            key, f = item
            if not self.stepped:  # real time: the latest point, over the time since the last frame
                dt = self.dt_s if self.prev_key is None else time_ns_to_s(key - self.prev_key)
                self._step_gimbal(self.latest_poi, dt)
            truth: NavState = f["truth"]
            det, gimbal = self.sensor.observe(truth, f["targets"])
            if not self.camera_enabled:  # a policy without camera: the sensor runs, nothing is seen
                det = Detections(det.t_s, det.ids[:0], det.eps_px[:0])
            self.pub_joint.publish(gimbal_to_msg(gimbal, frame_id=self.body_frame))
            self.pub_det.publish(detections_to_msg(det, frame_id=self.optical_frame,
                                                      cx_px=self.cx_px, cy_px=self.cy_px))
            self.prev_key, self.prev_truth, self.stepped = key, truth, False
            if lockstep:
                if self.pois.has(key, "poi"):
                    self._step_gimbal(self.pois.get(key, "poi"), self.dt_s)
                else:
                    return


def _stamped_targets(msg: PointCloud2) -> tuple[int, Any]:
    return stamp_ns(msg.header.stamp), targets_from_msg(msg)


def main(args: list[str] | None = None) -> int:
    """Run the ``sensor`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(SensorNode, args, name="sensor")


if __name__ == "__main__":
    raise SystemExit(main())
