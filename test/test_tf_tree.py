"""The TF tree core (uav_geoloc_sim.tf_tree) against the paper's rotation chain, and its CDR.

No ROS graph here: the transforms are checked against Eqs. (1), (2), (8), (9) of
uav_msgs_py.geometry, and the rosbags-built TFMessage bytes against rclpy's serialisation of the
tf2_msgs message that `make venv` builds.  test/test_tf_bag.py checks a recorded run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_geoloc_sim import tf_tree
from uav_msgs_py.geometry import frames, ground, rotations
from uav_msgs_py.geometry.states import GimbalState, NavState

ATTITUDES = [(0.0, 0.0, 0.0), (0.1, -0.05, 0.3), (-0.4, 0.2, -2.9), (0.3, 0.1, math.pi / 2)]
GIMBALS = [(0.0, 0.0), (0.7, 0.4), (-1.2, 1.4), (3.0, -0.2), (0.0, math.pi / 2)]


def _R(q: tuple[float, ...]) -> np.ndarray:
    return frames.quat_to_rotation(np.array(q))


def test_the_tree_has_the_rep105_frames_of_each_uav() -> None:
    f = tf_tree.uav_frames("uav3")
    assert f.edges() == (("map", "uav3/base_link"), ("map", "uav3/base_link_nav"),
                         ("uav3/base_link", "uav3/gimbal"), ("uav3/gimbal", "uav3/camera_optical"))
    assert tf_tree.frames_in_tree(["uav0", "uav1"]) == {"map"} | {
        f"uav{i}/{n}" for i in (0, 1) for n in ("base_link", "base_link_nav", "gimbal", "camera_optical")}
    with pytest.raises(ValueError, match="UAV namespace"):
        tf_tree.uav_frames("a/b")


@pytest.mark.parametrize(("az", "el"), GIMBALS)
def test_gimbal_quaternion_is_eq1_in_the_flu_body(az: float, el: float) -> None:
    q = tf_tree.gimbal_quat_in_flu(az, el)
    assert math.isclose(float(np.linalg.norm(q)), 1.0, rel_tol=0, abs_tol=1e-15)
    D = np.diag([1.0, -1.0, -1.0])  # FRD -> FLU
    np.testing.assert_allclose(_R(q), D @ rotations.R_gimbal_to_body(az, el), rtol=0, atol=1e-15)
    # the optical axis (gimbal x) in the FRD body is Eq. (1)'s first row
    axis_frd = D @ _R(q)[:, 0]
    np.testing.assert_allclose(axis_frd, [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                          math.sin(el)], rtol=0, atol=1e-15)


def test_static_camera_transform_is_eq2() -> None:
    (t,) = tf_tree.static_transforms(tf_tree.uav_frames("uav0"))
    assert (t.parent, t.child, t.stamp_ns, t.translation_m) == ("uav0/gimbal", "uav0/camera_optical", 0,
                                                                (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(_R(t.rotation_xyzw), rotations.R_CAMERA_TO_GIMBAL)


@pytest.mark.parametrize("att", ATTITUDES)
@pytest.mark.parametrize(("az", "el"), GIMBALS)
def test_map_to_camera_chain_is_eq8(att: tuple[float, float, float], az: float, el: float) -> None:
    """map -> base_link (the Odometry's quaternion) -> gimbal -> camera_optical equals
    T R_b^i R_g^b R_c^g, the chain the sensor projects with, re-expressed in ENU."""
    q_body = frames.euler_ned_to_quat_enu(*att)
    f = tf_tree.uav_frames("uav0")
    g = tf_tree.gimbal_transform(f, GimbalState(t_s=1.0, azimuth_rad=az, elevation_rad=el, usable=True))
    (c,) = tf_tree.static_transforms(f)
    chain = _R(tuple(q_body)) @ _R(g.rotation_xyzw) @ _R(c.rotation_xyzw)
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # NED -> ENU
    np.testing.assert_allclose(chain, T @ rotations.R_camera_to_inertial(*att, az, el), rtol=0, atol=1e-14)
    assert g.stamp_ns == 1_000_000_000 and (g.parent, g.child) == ("uav0/base_link", "uav0/gimbal")


def test_pose_transform_copies_the_values_and_rejects_bad_ones() -> None:
    t = tf_tree.pose_transform(5, "map", "uav0/base_link", (1.5, -2.0, 100.0), (0.0, 0.0, 0.6, 0.8))
    assert t == tf_tree.Transform(5, "map", "uav0/base_link", (1.5, -2.0, 100.0), (0.0, 0.0, 0.6, 0.8))
    with pytest.raises(ValueError, match="finite"):
        tf_tree.pose_transform(5, "map", "x", (1.0, math.nan, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="3 \\+ 4"):
        tf_tree.pose_transform(5, "map", "x", (1.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        tf_tree.gimbal_transform(tf_tree.uav_frames(), GimbalState(0.0, math.inf, 0.0, True))


def test_ground_points_are_eq8_on_flat_ground_in_enu() -> None:
    nav = NavState(t_s=0.0, p_ned_m=np.array([10.0, -20.0, -100.0]), v_ned_mps=np.zeros(3),
                   roll_rad=0.05, pitch_rad=-0.02, yaw_rad=0.4)
    gimbal = GimbalState(t_s=0.0, azimuth_rad=0.3, elevation_rad=1.1, usable=True)
    eps = np.array([[0.0, 0.0], [120.0, -40.0], [-300.0, 200.0]])
    p_enu, kept = tf_tree.detection_ground_points_enu(nav, gimbal, eps, focal_px=800.0)
    assert kept.all() and p_enu.shape == (3, 3)
    rays = ground.los_inertial(eps, 800.0, 0.05, -0.02, 0.4, 0.3, 1.1)
    np.testing.assert_array_equal(p_enu, frames.ned_to_enu(ground.geolocate(nav.p_ned_m, rays)))
    np.testing.assert_allclose(p_enu[:, 2], 0.0, atol=1e-9)
    # straight down from level flight: the point under the aircraft
    level = NavState(0.0, np.array([3.0, 4.0, -50.0]), np.zeros(3), 0.0, 0.0, 0.0)
    down = GimbalState(0.0, 0.0, math.pi / 2, True)
    p, _ = tf_tree.detection_ground_points_enu(level, down, [[0.0, 0.0]], focal_px=500.0)
    np.testing.assert_allclose(p, [[4.0, 3.0, 0.0]], atol=1e-12)


def test_rays_at_or_above_the_horizon_are_left_out() -> None:
    level = NavState(0.0, np.array([0.0, 0.0, -50.0]), np.zeros(3), 0.0, 0.0, 0.0)
    ahead = GimbalState(0.0, 0.0, 0.0, True)  # the optical axis on the horizon
    p, kept = tf_tree.detection_ground_points_enu(level, ahead, [[0.0, 0.0], [0.0, 100.0], [0.0, -100.0]],
                                                  focal_px=500.0)
    assert kept.tolist() == [False, True, False] and p.shape == (1, 3)
    empty, none = tf_tree.detection_ground_points_enu(level, ahead, np.empty((0, 2)), focal_px=500.0)
    assert empty.shape == (0, 3) and none.shape == (0,)


def _sample_transforms() -> list[tf_tree.Transform]:
    f = tf_tree.uav_frames("uav0")
    return [tf_tree.pose_transform(1_500_000_123, f.map, f.base_link, (1.0, 2.0, 3.0), (0.0, 0.0, 0.6, 0.8)),
            tf_tree.gimbal_transform(f, GimbalState(1.5, 0.2, 0.9, True)),
            *tf_tree.static_transforms(f)]


def test_tf_message_cdr_decodes_as_tf2_msgs_with_rosbags() -> None:
    from uav_geoloc_sim.bag import typestore

    ts = _sample_transforms()
    msg = typestore().deserialize_cdr(tf_tree.tf_message_cdr(ts), tf_tree.TF_MESSAGE)
    got = [(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.child_frame_id,
            (m.transform.translation.x, m.transform.translation.y, m.transform.translation.z),
            (m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w))
           for m in msg.transforms]
    assert got == [(t.stamp_ns // 10**9, t.stamp_ns % 10**9, t.parent, t.child, t.translation_m, t.rotation_xyzw)
                   for t in ts]


def test_rclpy_tf2_msgs_and_rosbags_agree() -> None:
    """The tf2_msgs package `make venv` builds reads and writes the bytes of rosbags' Jazzy
    definition (either way round; Fast CDR leaves alignment padding unset, so the bytes are
    compared decoded), and rosbags' type hash is the upstream one."""
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    from uav_geoloc_sim.bag import typestore
    from uav_geoloc_sim.tf_node import tf_message

    ts = _sample_transforms()
    msg = tf_message(ts)
    assert isinstance(msg, TFMessage)
    assert deserialize_message(tf_tree.tf_message_cdr(ts), TFMessage) == msg
    ours = typestore().deserialize_cdr(serialize_message(msg), tf_tree.TF_MESSAGE)
    assert ours == typestore().deserialize_cdr(tf_tree.tf_message_cdr(ts), tf_tree.TF_MESSAGE)
    assert typestore().hash_rihs01(tf_tree.TF_MESSAGE) == (
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087")


def test_the_dds_type_hash_is_the_upstream_one() -> None:
    """What rclpy announces on the wire for the built tf2_msgs: rosbags' (upstream Jazzy) hash."""
    import rclpy
    from ros_support import leased_context
    from tf2_msgs.msg import TFMessage

    from uav_geoloc_sim.bag import typestore

    with leased_context() as context:  # leased: no other graph's publisher on the probe's topic
        node = rclpy.create_node("tf_hash_probe", context=context)
        node.create_publisher(TFMessage, "/tf_hash_probe", 1)
        (info,) = node.get_publishers_info_by_topic("/tf_hash_probe")
        assert str(info.topic_type_hash) == typestore().hash_rihs01(tf_tree.TF_MESSAGE)
        assert info.topic_type == tf_tree.TF_MESSAGE
        node.destroy_node()
