"""tf_node: the TF tree of one UAV on ``/tf`` and ``/tf_static``, and the detections' ground points.

Subscribes ``/<uav>/truth``, ``/<uav>/nav``, ``/<uav>/gimbal/joint_states``,
``/<uav>/camera/detections`` and ``/<uav>/camera/camera_info`` (latched); publishes

* ``/tf_static`` once (latched): ``<uav>/gimbal -> <uav>/camera_optical``, Eq. (2);
* ``/tf`` once per frame (truth, nav and joint_states stamped k, matched by stamp), one
  ``tf2_msgs/msg/TFMessage`` holding ``map -> <uav>/base_link`` (truth),
  ``map -> <uav>/base_link_nav`` (the navigation solution) and ``<uav>/base_link -> <uav>/gimbal``;
* ``/<uav>/camera/detections_ground`` once per frame (nav, joint_states and detections stamped
  k, once the camera info is known): a ``PointCloud2`` in ``map`` with fields ``id, x, y, z``,
  where each detection's line of sight meets the ground (Eq. (8) with the navigation solution;
  rays at or above the horizon are left out);
* ``/<uav>/ack/tf`` (flow control, :class:`uav_msgs_py.node_support.FrameAck`): the stamp of the
  last frame whose transforms and ground points are both published; the lockstep world waits
  for it to stay within its window (:class:`uav_msgs_py.stepping.AckGate`).

The transforms and the ground points are computed by :mod:`uav_geoloc_sim.tf_tree` (ROS-free);
this node converts and publishes.  ``tf2_msgs`` has no PyPI wheel: ``make venv`` builds the
message package of ``src/tf2_msgs`` into the venv (README.md, "TF tree").

    python -m uav_geoloc_sim.tf_node --ros-args -p uav:=uav0
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2
from tf2_msgs.msg import TFMessage

from uav_geoloc_sim import tf_tree
from uav_msgs_py import graph, node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py.wire import readers, values, writers
from uav_msgs_py.wire.cdr import cloud_from_cdr, pose_from_cdr
from uav_msgs_py.wire.layouts import PinholeParams

#: The point layout of ``camera/detections_ground`` (ENU metres in ``map``).
GROUND_POINT_DTYPE = np.dtype([("id", "<i4"), ("x", "<f8"), ("y", "<f8"), ("z", "<f8")])


def transform_to_msg(t: tf_tree.Transform) -> TransformStamped:
    """A :class:`~uav_geoloc_sim.tf_tree.Transform` as ``geometry_msgs/TransformStamped``."""
    msg = TransformStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t.stamp_ns, 1_000_000_000)
    msg.header.frame_id = t.parent
    msg.child_frame_id = t.child
    tr, q = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = t.translation_m
    q.x, q.y, q.z, q.w = t.rotation_xyzw
    return msg


def tf_message(transforms: list[tf_tree.Transform]) -> TFMessage:
    """``tf2_msgs/msg/TFMessage`` of transforms, in order."""
    return TFMessage(transforms=[transform_to_msg(t) for t in transforms])


def _odometry(data: bytes) -> tuple[int, tuple[Any, Any, Any]]:
    """``(stamp_ns, (position, orientation, NavState))`` of a validated Odometry's CDR."""
    key, position, orientation, nav = pose_from_cdr(data)
    return key, (position, orientation, nav)


class TfNode(Node):
    """The TF publisher of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tf", **kwargs)
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        self.exit_code: int | None = None
        self.frames = tf_tree.uav_frames(self.uav)
        self.drops = ns.DropCounter(self)
        # a copy stamped far ahead (of /clock, or of the last frame) is dropped: it must not move the
        # node past the real frames (the world waits for this node's acknowledgements)
        lead = ns.declare_stamp_lead(self)
        self.tf_sync = ns.StampSync(("truth", "nav", "joint_states"), max_lead_ns=lead)
        self.det_sync = ns.StampSync(("nav", "joint_states", "detections"), max_lead_ns=lead)
        self.camera: PinholeParams | None = None
        self.t_ground = topics.detections_ground_topic(self.uav)
        self.pub_tf = self.create_publisher(TFMessage, topics.TF_TOPIC, qos.qos_for_topic(topics.TF_TOPIC))
        self.pub_static = self.create_publisher(TFMessage, topics.TF_STATIC_TOPIC,
                                                qos.qos_for_topic(topics.TF_STATIC_TOPIC))
        self.pub_ground = self.create_publisher(PointCloud2, self.t_ground, qos.DATA_QOS)
        self.ack = ns.FrameAck(self, graph.ack_topic(graph.TF, self.uav))

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        w = self.wait_subscribers
        ns.wait_for_matches({topics.TF_TOPIC: (self.pub_tf, w.get(topics.TF_TOPIC, 0)),
                             self.t_ground: (self.pub_ground, w.get(self.t_ground, 0))},
                            timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Publish the static transforms and subscribe to the inputs of the dynamic ones."""
        u = self.uav
        self.pub_static.publish(tf_message(list(tf_tree.static_transforms(self.frames))))
        self.t_truth, self.t_nav = topics.truth_topic(u), topics.nav_topic(u)
        self.t_joint, self.t_det = topics.gimbal_joint_states_topic(u), topics.detections_topic(u)
        self.t_info = topics.camera_info_topic(u)
        for sync, streams in ((self.tf_sync, (("truth", self.t_truth), ("nav", self.t_nav), ("joint_states", self.t_joint))),
                              (self.det_sync, (("nav", self.t_nav), ("joint_states", self.t_joint),
                                               ("detections", self.t_det)))):
            for stream, topic in streams:
                self.drops.attach(sync, stream, topic)
        self.create_subscription(CameraInfo, self.t_info, self._on_camera_info, qos.LATCHED_QOS)
        # raw: the Odometry and the detections read straight from their CDR (no message objects)
        ns.subscribe_raw(self, Odometry, self.t_truth, self._on_truth, qos.DATA_QOS)
        ns.subscribe_raw(self, Odometry, self.t_nav, self._on_nav, qos.DATA_QOS)
        self.create_subscription(JointState, self.t_joint, self._on_joint, qos.DATA_QOS)
        ns.subscribe_raw(self, PointCloud2, self.t_det, self._on_det, qos.DATA_QOS)

    # ---- callbacks ------------------------------------------------------------------------

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cam = self.drops.convert(self.t_info, readers.camera_info_from_msg, msg)
        if cam is not None:
            self.camera = cam
            self._ground()

    def _on_truth(self, msg: bytes) -> None:
        got = self.drops.convert(self.t_truth, _odometry, msg)
        if got is not None:
            self.tf_sync.put("truth", *got, ns.clock_ns(self))
            self._tf()

    def _on_nav(self, msg: bytes) -> None:
        got = self.drops.convert(self.t_nav, _odometry, msg)
        if got is not None:
            now = ns.clock_ns(self)
            self.tf_sync.put("nav", *got, now)
            self.det_sync.put("nav", got[0], got[1][2], now)
            self._tf()
            self._ground()

    def _on_joint(self, msg: JointState) -> None:
        gimbal = self.drops.convert(self.t_joint, readers.gimbal_from_msg, msg)
        if gimbal is not None:
            key = values.stamp_ns(msg.header.stamp)
            now = ns.clock_ns(self)
            self.tf_sync.put("joint_states", key, gimbal, now)
            self.det_sync.put("joint_states", key, gimbal, now)
            self._tf()
            self._ground()

    def _on_det(self, data: bytes) -> None:
        # decoded once the principal point is known (camera_info): kept as the CDR's view until then
        msg = self.drops.convert(self.t_det, cloud_from_cdr, data)
        key = None if msg is None else self.drops.convert(self.t_det, values.stamp_ns, msg.header.stamp)
        if key is not None:
            self.det_sync.put("detections", key, msg, ns.clock_ns(self))
            self._ground()

    # ---- the frame ------------------------------------------------------------------------

    def _tf(self) -> None:
        f = self.frames
        for key, fr in self.tf_sync.pop_ready():
            (p_t, q_t, _), (p_n, q_n, _) = fr["truth"], fr["nav"]
            self.pub_tf.publish(tf_message([
                tf_tree.pose_transform(key, f.map, f.base_link, p_t, q_t),
                tf_tree.pose_transform(key, f.map, f.base_link_nav, p_n, q_n),
                tf_tree.gimbal_transform(f, fr["joint_states"]),
            ]))
        self._acknowledge()

    def _acknowledge(self) -> None:
        """Acknowledge the frames whose transforms and ground points are both out."""
        self.ack.handled(min(self.tf_sync.last_ns, self.det_sync.last_ns))

    def _ground(self) -> None:
        cam = self.camera
        if cam is None:
            return
        for key, fr in self.det_sync.pop_ready():
            det = self.drops.convert(self.t_det, readers.detections_from_msg, fr["detections"],
                                     cx_px=cam.cx_px, cy_px=cam.cy_px)
            if det is None:
                continue
            p_enu, kept = tf_tree.detection_ground_points_enu(fr["nav"], fr["joint_states"], det.eps_px,
                                                              cam.focal_px)
            pts = np.zeros(p_enu.shape[0], GROUND_POINT_DTYPE)
            pts["id"] = det.ids[kept]
            pts["x"], pts["y"], pts["z"] = p_enu[:, 0], p_enu[:, 1], p_enu[:, 2]
            self.pub_ground.publish(writers.cloud_to_msg(pts, t_s=values.time_ns_to_s(key), frame_id=self.frames.map))
        self._acknowledge()

    def destroy_node(self) -> None:
        """Log the malformed messages dropped over the run, then destroy the node."""
        if self.drops.total:
            self.get_logger().warning(f"dropped {self.drops.total} malformed message(s): {dict(self.drops.counts)}")
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy leaves Node.destroy_node unannotated


def main(args: list[str] | None = None) -> int:
    """Run the ``tf`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(TfNode, args, name="tf")


if __name__ == "__main__":
    raise SystemExit(main())
