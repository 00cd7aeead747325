"""A recorded run holds the TF tree: /tf and /tf_static as tf2_msgs/msg/TFMessage, read with
an independent MCAP reader; every frame_id any message uses is in the tree; the transforms are
the truth, nav and gimbal values of the same frame; the detections' ground points are Eq. (8).

One lockstep run of the node graph (``bringup.run_all --record``), bounded by a timeout.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from uav_geoloc_sim import bag as bagmod
from uav_geoloc_sim import tf_tree
from uav_msgs_py import topics
from uav_msgs_py.wire import readers
from uav_msgs_py.wire.values import stamp_ns

UAV = "uav0"
DURATION_S = 3.0
N_FRAMES = 30


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tf_bag")
    bag = out / "bag"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "bringup.run_all", "--scenario", "paper", "--seed", "3",
                           "--duration", str(DURATION_S), "--record", str(bag), "--log-dir", str(out / "logs")],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return bag


def test_an_independent_mcap_reader_sees_tf2_msgs(run_bag: Path) -> None:
    from mcap.reader import make_reader

    (path,) = sorted(run_bag.glob("*.mcap"))
    counts: dict[str, int] = defaultdict(int)
    with path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=[topics.TF_TOPIC, topics.TF_STATIC_TOPIC]):
            assert schema is not None
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                tf_tree.TF_MESSAGE, "ros2msg", "cdr")
            assert schema.data.decode().startswith("geometry_msgs/TransformStamped[] transforms")
            msg = bagmod.typestore().deserialize_cdr(message.data, tf_tree.TF_MESSAGE)
            assert msg.transforms, channel.topic
            counts[channel.topic] += 1
    assert counts == {topics.TF_TOPIC: N_FRAMES, topics.TF_STATIC_TOPIC: 1}


def _frames_used(msg: Any) -> set[str]:
    """Every frame id a message names: its header, an Odometry's child, markers, transforms."""
    used: set[str] = set()
    if hasattr(msg, "header"):
        used.add(msg.header.frame_id)
    if hasattr(msg, "child_frame_id"):
        used.add(msg.child_frame_id)
    for part in [*getattr(msg, "markers", ()), *getattr(msg, "transforms", ())]:
        used |= _frames_used(part)
    return used


def test_every_frame_id_of_every_message_is_in_the_tree(run_bag: Path) -> None:
    parent: dict[str, str] = {}
    used: dict[str, set[str]] = defaultdict(set)
    for topic, _, msg in bagmod.iter_messages(run_bag):
        for f in _frames_used(msg):
            used[f].add(topic)
        for t in getattr(msg, "transforms", ()):
            assert parent.setdefault(t.child_frame_id, t.header.frame_id) == t.header.frame_id
    assert set(parent.items()) == {(c, p) for p, c in tf_tree.uav_frames(UAV).edges()}

    def root(frame: str) -> str:
        while frame in parent:
            frame = parent[frame]
        return frame

    assert "" not in used, f"messages without a frame_id: {sorted(used.get('', ()))}"
    missing = {f: sorted(t) for f, t in used.items() if root(f) != topics.MAP_FRAME}
    assert not missing, f"frames outside the tree (frame: topics): {missing}"
    assert {"map", "uav0/base_link", "uav0/camera_optical"} <= set(used)


def test_transforms_are_the_values_of_their_frame(run_bag: Path) -> None:
    wanted = [topics.TF_TOPIC, topics.truth_topic(UAV), topics.nav_topic(UAV), topics.gimbal_joint_states_topic(UAV)]
    by_stamp: dict[int, dict[str, Any]] = defaultdict(dict)
    for topic, _, msg in bagmod.iter_messages(run_bag, wanted):
        key = stamp_ns(msg.transforms[0].header.stamp) if topic == topics.TF_TOPIC else stamp_ns(msg.header.stamp)
        by_stamp[key][topic] = msg
    assert len(by_stamp) == N_FRAMES
    f = tf_tree.uav_frames(UAV)
    for key, m in by_stamp.items():
        tf = {t.child_frame_id: t for t in m[topics.TF_TOPIC].transforms}
        assert all(stamp_ns(t.header.stamp) == key for t in tf.values())
        for frame, src in ((f.base_link, topics.truth_topic(UAV)), (f.base_link_nav, topics.nav_topic(UAV))):
            p, q = m[src].pose.pose.position, m[src].pose.pose.orientation
            tr, rot = tf[frame].transform.translation, tf[frame].transform.rotation
            assert (tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w) == (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        g = readers.gimbal_from_msg(m[topics.gimbal_joint_states_topic(UAV)])
        rot = tf[f.gimbal].transform.rotation
        assert (rot.x, rot.y, rot.z, rot.w) == tf_tree.gimbal_quat_in_flu(g.azimuth_rad, g.elevation_rad)


def test_detection_ground_points_are_the_detections_geolocated(run_bag: Path) -> None:
    ground_topic = topics.detections_ground_topic(UAV)
    wanted = [ground_topic, topics.detections_topic(UAV), topics.nav_topic(UAV),
              topics.gimbal_joint_states_topic(UAV), topics.camera_info_topic(UAV)]
    by_stamp: dict[int, dict[str, Any]] = defaultdict(dict)
    camera = None
    for topic, _, msg in bagmod.iter_messages(run_bag, wanted):
        if topic == topics.camera_info_topic(UAV):
            camera = readers.camera_info_from_msg(msg)
            continue
        by_stamp[stamp_ns(msg.header.stamp)][topic] = msg
    assert camera is not None and len(by_stamp) == N_FRAMES
    seen = 0
    for m in by_stamp.values():
        cloud = m[ground_topic]
        assert cloud.header.frame_id == topics.MAP_FRAME
        det = readers.detections_from_msg(m[topics.detections_topic(UAV)], cx_px=camera.cx_px, cy_px=camera.cy_px)
        want, kept = tf_tree.detection_ground_points_enu(readers.nav_from_msg(m[topics.nav_topic(UAV)]),
                                                         readers.gimbal_from_msg(m[topics.gimbal_joint_states_topic(UAV)]),
                                                         det.eps_px, camera.focal_px)
        pts = np.frombuffer(cloud.data.tobytes(), dtype=np.dtype([("id", "<i4"), ("x", "<f8"), ("y", "<f8"),
                                                                  ("z", "<f8")]))
        assert cloud.width == len(pts) == int(kept.sum())
        np.testing.assert_array_equal(pts["id"], det.ids[kept])
        np.testing.assert_array_equal(np.stack([pts["x"], pts["y"], pts["z"]], axis=-1), want)
        seen += len(pts)
    assert seen > 0  # seed 3 of the paper scenario detects a target at frame 20
