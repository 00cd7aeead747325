"""Tests of the streams of uav_msgs_py.wire (readers and writers): exact round trips, layouts, and malformed messages.

No rclpy.init is needed: messages are plain Python objects, and rclpy.serialization runs
without a context (it is used to check that the layouts survive CDR).
"""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState, PointCloud2, PointField

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.wire import cloud, writers
from uav_msgs_py.wire.cdr import cloud_from_cdr, nav_from_cdr, pose_from_cdr
from uav_msgs_py.wire.cloud import Fields, cloud_layout, fields_of
from uav_msgs_py.wire.layouts import (
    DETECTION_FIELDS,
    TARGET_FIELDS,
    TRACK_FIELDS,
    principal_point_px,
)
from uav_msgs_py.wire.readers import (
    camera_info_from_msg,
    clock_from_msg,
    detections_from_msg,
    gimbal_from_msg,
    nav_covariance_from_msg,
    nav_from_msg,
    point_from_msg,
    stamp_ns,
    targets_from_msg,
    time_from_msg,
    tracks_from_msg,
)
from uav_msgs_py.wire.writers import (
    camera_info_to_msg,
    clock_to_msg,
    detections_to_msg,
    gimbal_to_msg,
    nav_to_msg,
    point_to_msg,
    targets_to_msg,
    time_to_msg,
    tracks_to_msg,
)


def _cdr(msg):
    """Serialise and deserialise: what a subscriber receives."""
    return deserialize_message(serialize_message(msg), type(msg))


def _tracks(rng: np.random.Generator, n: int, t_s: float = 12.3) -> TrackArrays:
    A = rng.normal(size=(n, 5, 5))
    P = A @ A.transpose(0, 2, 1) * 50.0 + np.eye(5)
    P[:, 0, 1] += 1e-13  # asymmetric in the last bits: must still round-trip exactly
    last_seen = rng.uniform(0.0, t_s, n)
    if n:
        last_seen[0] = -np.inf
    return TrackArrays(
        t_s=t_s,
        ids=rng.permutation(np.arange(n, dtype=np.int64) * 7 + 3),
        x=rng.normal(size=(n, 5)) * [200.0, 200.0, 5.0, 5.0, 150.0],
        P=P,
        last_seen_s=last_seen,
    )


# ==== time ====================================================================================


@pytest.mark.parametrize(
    ("t_s", "sec", "nanosec"),
    [
        (0.0, 0, 0),
        (0.1, 0, 100_000_000),
        (1.5, 1, 500_000_000),
        (100.0, 100, 0),
        (3 * 0.1, 0, 300_000_000),
        (1e-9, 0, 1),
        (86_400.123456789, 86_400, 123_456_789),
    ],
)
def test_time_analytic(t_s: float, sec: int, nanosec: int) -> None:
    msg = time_to_msg(t_s)
    assert (msg.sec, msg.nanosec) == (sec, nanosec)
    assert stamp_ns(msg) == sec * 10**9 + nanosec


def test_time_round_trip_exact_for_whole_nanoseconds() -> None:
    rng = np.random.default_rng(10)
    for t_ns in rng.integers(0, 10**15, 2000).tolist() + [k * 100_000_000 for k in range(2000)]:
        t_s = t_ns / 1e9
        assert time_from_msg(time_to_msg(t_s)) == t_s
        assert clock_from_msg(_cdr(clock_to_msg(t_s))) == t_s


def test_time_round_trip_within_half_a_nanosecond() -> None:
    rng = np.random.default_rng(11)
    for t_s in rng.uniform(0, 1e4, 1000):
        assert abs(time_from_msg(time_to_msg(t_s)) - t_s) <= 0.5e-9 + 1e-12


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -0.1, 2.0**31])
def test_time_rejects(bad: float) -> None:
    with pytest.raises(MalformedMessageError, match="stamp"):
        time_to_msg(bad)


def test_stamp_rejects_bad_nanosec() -> None:
    with pytest.raises(MalformedMessageError, match="nanosec"):
        time_from_msg(Time(sec=1, nanosec=1_000_000_000))


# ==== generic PointCloud2 =====================================================================

_FIELDS_MIXED: Fields = (("id", "i4"), ("a", "f8"), ("flag", "u4"), ("b", "f4"), ("c", "f8"))


def _mixed_points(rng: np.random.Generator, n: int) -> np.ndarray:
    pts = np.empty(n, cloud_layout(_FIELDS_MIXED).dtype)
    pts["id"] = rng.integers(-(2**31), 2**31 - 1, n)
    pts["a"] = rng.normal(size=n) * 1e6
    pts["flag"] = rng.integers(0, 2**32 - 1, n, dtype=np.uint64)
    pts["b"] = rng.normal(size=n).astype(np.float32)
    pts["c"] = rng.normal(size=n) * 1e-300
    return pts


def test_layout_is_packed_and_cached() -> None:
    layout = cloud_layout(_FIELDS_MIXED)
    assert cloud_layout(_FIELDS_MIXED) is layout
    assert layout.point_step == 4 + 8 + 4 + 4 + 8
    assert [s[:3] for s in layout.signature] == [
        ("id", 0, PointField.INT32),
        ("a", 4, PointField.FLOAT64),
        ("flag", 12, PointField.UINT32),
        ("b", 16, PointField.FLOAT32),
        ("c", 20, PointField.FLOAT64),
    ]


@pytest.mark.parametrize("n", [0, 1, 5, 1000])
def test_generic_round_trip_exact(n: int) -> None:
    pts = _mixed_points(np.random.default_rng(12), n)
    msg = writers.cloud_to_msg(pts, t_s=1.0, frame_id="map")
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, n, 28, 28 * n)
    assert msg.is_dense and not msg.is_bigendian
    for m in (msg, _cdr(msg)):
        back = cloud.decode_points(m, _FIELDS_MIXED)
        assert back.dtype == pts.dtype
        assert back.tobytes() == pts.tobytes()
        assert back.flags.writeable and back.flags.owndata


def test_generic_converts_foreign_dtype() -> None:
    rng = np.random.default_rng(13)
    pts = np.zeros(4, dtype=np.dtype([("a", ">f8"), ("id", "<i8")], align=True))
    pts["a"] = rng.normal(size=4)
    pts["id"] = [1, 2, 3, 4]
    msg = writers.cloud_to_msg(pts, t_s=0.0, frame_id="map", fields=(("id", "i4"), ("a", "f8")))
    back = cloud.decode_points(msg, (("id", "i4"), ("a", "f8")))
    assert np.array_equal(back["a"], pts["a"]) and np.array_equal(back["id"], pts["id"])


def _track_cloud(n: int = 3) -> PointCloud2:
    return tracks_to_msg(_tracks(np.random.default_rng(14), n))


def _mutate(msg: PointCloud2, **changes) -> PointCloud2:
    msg = _cdr(msg)  # a private copy
    for key, value in changes.items():
        setattr(msg, key, value)
    return msg


def _renamed(msg: PointCloud2, index: int, **changes) -> list[PointField]:
    fields = [
        PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
        for f in msg.fields
    ]
    for key, value in changes.items():
        setattr(fields[index], key, value)
    return fields


def test_non_strict_reads_padding_and_extra_fields() -> None:
    rng = np.random.default_rng(15)
    dtype = np.dtype(
        {
            "names": ["v", "pad_id", "u", "id"],
            "formats": ["<f8", "<f4", "<f8", "<i4"],
            "offsets": [16, 0, 4, 32],
            "itemsize": 40,
        }
    )
    pts = np.zeros(3, dtype)
    pts["u"], pts["v"], pts["id"] = rng.normal(size=3), rng.normal(size=3), [5, 6, 7]
    msg = PointCloud2(
        height=1,
        width=3,
        point_step=40,
        row_step=120,
        is_dense=True,
        fields=[
            PointField(name=n, offset=o, datatype=d, count=1)
            for n, o, d in (("v", 16, 8), ("pad_id", 0, 7), ("u", 4, 8), ("id", 32, 5))
        ],
        data=array.array("B", pts.tobytes()),
    )
    with pytest.raises(MalformedMessageError):
        cloud.decode_points(msg, DETECTION_FIELDS)
    back = cloud.decode_points(msg, DETECTION_FIELDS, strict=False)
    assert np.array_equal(back["u"], pts["u"]) and np.array_equal(back["v"], pts["v"])
    assert back["id"].tolist() == [5, 6, 7]


def test_cloud_field_with_count_round_trips() -> None:
    """A ``(name, code, count)`` field is a numpy sub-array and one PointField with that count."""
    fields = (("id", "i4"), ("a", "f4", 3), ("b", "f8"))
    layout = cloud_layout(fields)
    assert layout.point_step == 4 + 12 + 8 and layout.signature[1] == ("a", 4, PointField.FLOAT32, 3)
    assert fields_of(layout.dtype) == fields
    pts = np.zeros(4, layout.dtype)
    pts["id"], pts["a"], pts["b"] = np.arange(4), np.arange(12).reshape(4, 3), np.linspace(0, 1, 4)
    msg = writers.cloud_to_msg(pts, t_s=0.0, frame_id="map")
    for m in (msg, _cdr(msg)):
        assert cloud.decode_points(m, fields).tobytes() == pts.tobytes()
        assert cloud.decode_points(m, fields, strict=False).tobytes() == pts.tobytes()
    with pytest.raises(MalformedMessageError, match="count 3"):
        cloud.decode_points(_mutate(msg, fields=_renamed(msg, 1, count=2)), fields, strict=False)
    pts["a"][2, 1] = np.nan
    with pytest.raises(MalformedMessageError, match=r"'a'.*index \(2, 1\)"):
        writers.cloud_to_msg(pts, t_s=0.0, frame_id="map")


def _big_endian_cloud(seed: int, n: int) -> tuple[np.ndarray, PointCloud2]:
    """Mixed points and a big-endian cloud of them."""
    pts = _mixed_points(np.random.default_rng(seed), n)
    big = pts.astype(cloud_layout(_FIELDS_MIXED, big_endian=True).dtype)
    msg = writers.cloud_to_msg(pts, t_s=0.0, frame_id="map")
    msg.is_bigendian = True
    msg.data = array.array("B", big.tobytes())
    return pts, msg


def test_big_endian_cloud_is_read() -> None:
    pts, msg = _big_endian_cloud(16, 6)
    back = cloud.decode_points(msg, _FIELDS_MIXED)
    assert back.tobytes() == pts.tobytes()


# ==== tracks ==================================================================================


def test_track_fields_layout() -> None:
    names = [f[0] for f in TRACK_FIELDS]
    assert names == ["id", "x", "y", "z", "vx", "vy", "range", "last_seen", "cov"]
    layout = cloud_layout(TRACK_FIELDS)
    assert layout.point_step == 260 and layout.offset("cov") == 60
    msg = tracks_to_msg(_tracks(np.random.default_rng(19), 2))
    got = [(f.name, f.offset, f.datatype, f.count) for f in _cdr(msg).fields]
    assert got[-1] == ("cov", 60, PointField.FLOAT64, 25)
    assert all(c == 1 for *_, c in got[:-1]) and msg.point_step == 260


@pytest.mark.parametrize("n", [0, 1, 5, 1000])
def test_tracks_round_trip_exact(n: int) -> None:
    tr = _tracks(np.random.default_rng(20 + n), n)
    msg = tracks_to_msg(tr)
    assert msg.header.frame_id == "map" and msg.width == n
    for m in (msg, _cdr(msg)):
        back = tracks_from_msg(m)
        assert back.t_s == tr.t_s
        assert np.array_equal(back.ids, tr.ids) and back.ids.dtype == np.int64
        assert np.array_equal(back.x, tr.x)
        assert np.array_equal(back.P, tr.P)
        assert np.array_equal(back.last_seen_s, tr.last_seen_s)


def test_tracks_enu_values() -> None:
    """A track 1 m north, 2 m east, moving north: y = 1, x = 2, vy = speed; variances follow."""
    P = np.diag([1.0, 4.0, 9.0, 16.0, 25.0])[None].copy()
    P[0, 0, 2] = P[0, 2, 0] = 0.5  # north position - north velocity
    tr = TrackArrays(
        1.0, np.array([42]), np.array([[1.0, 2.0, 5.0, 0.0, 120.0]]), P, np.array([0.5])
    )
    pts = cloud.decode_points(tracks_to_msg(tr), TRACK_FIELDS, allow_nonfinite=("last_seen",))
    p = pts[0]
    assert (p["id"], p["x"], p["y"], p["z"], p["vx"], p["vy"], p["range"], p["last_seen"]) == (
        42,
        2.0,
        1.0,
        0.0,
        0.0,
        5.0,
        120.0,
        0.5,
    )
    cov = p["cov"].reshape(5, 5)  # [x, y, vx, vy, range], row major
    assert tuple(np.diag(cov)) == (4.0, 1.0, 16.0, 9.0, 25.0)
    assert cov[1, 3] == 0.5 and cov[3, 1] == 0.5 and cov[0, 2] == 0.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"x": np.zeros((3, 4))}, "tracks.x"),
        ({"P": np.zeros((3, 5))}, "tracks.P"),
        ({"last_seen_s": np.zeros(2)}, "last_seen"),
        ({"ids": np.array([0, 1, 2**31])}, "int32"),
        ({"ids": np.array([0.0, 1.0, 2.0])}, "integers"),
    ],
)
def test_tracks_to_msg_rejects_shapes(change: dict, match: str) -> None:
    tr = _tracks(np.random.default_rng(30), 3)
    fields = {k: getattr(tr, k) for k in ("t_s", "ids", "x", "P", "last_seen_s")} | change
    with pytest.raises(MalformedMessageError, match=match):
        tracks_to_msg(TrackArrays(**fields))


@pytest.mark.parametrize("attr", ["x", "P"])
def test_tracks_to_msg_rejects_nan(attr: str) -> None:
    tr = _tracks(np.random.default_rng(31), 3)
    getattr(tr, attr)[(1,) + (0,) * (getattr(tr, attr).ndim - 1)] = np.nan
    with pytest.raises(MalformedMessageError, match=f"tracks.{attr}"):
        tracks_to_msg(tr)


def test_tracks_frame_checked() -> None:
    msg = tracks_to_msg(_tracks(np.random.default_rng(32), 2), frame_id="odom")
    with pytest.raises(MalformedMessageError, match="'map'"):
        tracks_from_msg(msg)
    assert tracks_from_msg(msg, expected_frame_id=None).n == 2


# ==== targets and detections ==================================================================


@pytest.mark.parametrize("n", [0, 1, 5])
def test_targets_round_trip_exact(n: int) -> None:
    rng = np.random.default_rng(40 + n)
    truth = TargetTruth(
        3.2, np.arange(n), rng.normal(size=(n, 2)) * 250, rng.normal(size=(n, 2)) * 5
    )
    back = targets_from_msg(_cdr(targets_to_msg(truth)))
    assert back.t_s == truth.t_s
    assert np.array_equal(back.ids, truth.ids)
    assert np.array_equal(back.p_ne_m, truth.p_ne_m) and np.array_equal(
        back.v_ne_mps, truth.v_ne_mps
    )


def test_targets_enu_values() -> None:
    truth = TargetTruth(0.0, np.array([1]), np.array([[1.0, 0.0]]), np.array([[0.0, 5.0]]))
    p = cloud.decode_points(targets_to_msg(truth), TARGET_FIELDS)[0]
    assert (p["x"], p["y"], p["z"], p["vx"], p["vy"]) == (0.0, 1.0, 0.0, 5.0, 0.0)


@pytest.mark.parametrize("n", [0, 1, 7])
def test_detections_round_trip(n: int) -> None:
    rng = np.random.default_rng(50 + n)
    eps = rng.uniform(-320, 320, (n, 2))
    det = Detections(0.7, rng.permutation(n), eps)
    msg = detections_to_msg(det, frame_id="uav0/camera_optical", cx_px=320.0, cy_px=320.0)
    assert msg.width == n and len(msg.fields) == 3
    back = detections_from_msg(
        _cdr(msg), cx_px=320.0, cy_px=320.0, expected_frame_id="uav0/camera_optical"
    )
    assert back.t_s == det.t_s and np.array_equal(back.ids, det.ids)
    assert back.eps_px.shape == (n, 2)
    assert np.allclose(back.eps_px, eps, atol=1e-12, rtol=0)  # + cx - cx costs ~1e-13 px
    dyadic = np.round(eps * 1024) / 1024  # exactly representable after adding 320
    det2 = Detections(0.7, det.ids, dyadic)
    back2 = detections_from_msg(
        detections_to_msg(det2, frame_id="c", cx_px=320.0, cy_px=320.0), cx_px=320.0, cy_px=320.0
    )
    assert np.array_equal(back2.eps_px, dyadic)


def test_detections_pixel_convention() -> None:
    det = Detections(0.0, np.array([3]), np.array([[0.0, -10.0]]))  # centre column, 10 px up
    p = cloud.decode_points(
        detections_to_msg(det, frame_id="c", cx_px=320.0, cy_px=240.0), DETECTION_FIELDS
    )
    assert (p["id"][0], p["u"][0], p["v"][0]) == (3, 320.0, 230.0)


def test_detections_reject_nan() -> None:
    with pytest.raises(MalformedMessageError, match="eps_px"):
        detections_to_msg(
            Detections(0.0, np.array([1]), np.array([[np.nan, 0.0]])),
            frame_id="c",
            cx_px=0.0,
            cy_px=0.0,
        )


# ==== nav / truth =============================================================================


def _nav(rng: np.random.Generator) -> NavState:
    return NavState(
        t_s=float(rng.integers(0, 10**6)) / 10.0,
        p_ned_m=rng.normal(size=3) * [300.0, 300.0, 10.0] + [0.0, 0.0, -100.0],
        v_ned_mps=rng.normal(size=3) * [13.0, 13.0, 1.0],
        roll_rad=float(rng.uniform(-0.8, 0.8)),
        pitch_rad=float(rng.uniform(-0.5, 0.5)),
        yaw_rad=float(rng.uniform(-np.pi, np.pi)),
    )


@pytest.mark.parametrize("seed", range(20))
def test_nav_round_trip(seed: int) -> None:
    nav = _nav(np.random.default_rng(seed))
    msg = nav_to_msg(nav, child_frame_id="uav0/base_link", sigma_p_ned_m=[1.0, 2.0, 3.0])
    back = nav_from_msg(_cdr(msg), expected_child_frame_id="uav0/base_link")
    assert back.t_s == nav.t_s
    assert np.array_equal(back.p_ned_m, nav.p_ned_m)  # a permutation: exact
    for a, b in (
        (back.roll_rad, nav.roll_rad),
        (back.pitch_rad, nav.pitch_rad),
        (back.yaw_rad, nav.yaw_rad),
    ):
        assert abs(a - b) <= 1e-15
    speed = float(np.linalg.norm(nav.v_ned_mps))
    assert (
        np.abs(back.v_ned_mps - nav.v_ned_mps).max() <= 4e-15 * speed
    )  # rotated to the body and back


def test_nav_analytic_level_flight_north() -> None:
    nav = NavState(1.0, np.array([10.0, 20.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)
    msg = nav_to_msg(nav, child_frame_id="uav0/base_link")
    pos, o, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    assert (pos.x, pos.y, pos.z) == (20.0, 10.0, 100.0)
    assert np.allclose([o.x, o.y, o.z, o.w], [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-16)
    assert np.allclose([v.x, v.y, v.z], [13.0, 0.0, 0.0], atol=1e-14)  # forward, in the body frame
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "uav0/base_link")
    assert not np.any(msg.pose.covariance) and not np.any(msg.twist.covariance)  # truth


def test_nav_covariance() -> None:
    nav = _nav(np.random.default_rng(60))
    msg = nav_to_msg(
        nav,
        child_frame_id="b",
        sigma_p_ned_m=[0.2, 0.3, 0.5],
        sigma_v_ned_mps=[0.1, 0.2, 0.4],
        sigma_att_rad=[0.01, 0.02, 0.03],
    )
    pose_cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    assert np.array_equal(np.diag(pose_cov), [0.3**2, 0.2**2, 0.5**2, 0.01**2, 0.02**2, 0.03**2])
    assert np.count_nonzero(pose_cov - np.diag(np.diag(pose_cov))) == 0
    twist_cov = np.asarray(msg.twist.covariance).reshape(6, 6)
    assert (
        np.array_equal(twist_cov, twist_cov.T)
        and not np.any(twist_cov[3:, :])
        and not np.any(twist_cov[:, 3:])
    )
    cov = nav_covariance_from_msg(_cdr(msg))
    assert np.array_equal(cov.P_p_ned, np.diag([0.2**2, 0.3**2, 0.5**2]))
    assert np.array_equal(cov.P_att, np.diag([0.01**2, 0.02**2, 0.03**2]))
    assert np.allclose(cov.P_v_ned, np.diag([0.1**2, 0.2**2, 0.4**2]), atol=1e-16, rtol=0)
    assert np.isclose(
        np.trace(twist_cov), 0.1**2 + 0.2**2 + 0.4**2, rtol=1e-14
    )  # a rotation keeps the trace


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sigma_p_ned_m": [1.0, 2.0]}, "sigma_p_ned_m"),
        ({"sigma_att_rad": -1.0}, "sigma_att_rad"),
        ({"sigma_v_ned_mps": [0.0, math.nan, 0.0]}, "sigma_v_ned_mps"),
    ],
)
def test_nav_to_msg_rejects_sigmas(kwargs: dict, match: str) -> None:
    with pytest.raises(MalformedMessageError, match=match):
        nav_to_msg(_nav(np.random.default_rng(62)), child_frame_id="b", **kwargs)


def test_nav_to_msg_rejects_nan_state() -> None:
    nav = NavState(0.0, np.array([0.0, np.nan, 0.0]), np.zeros(3), 0.0, 0.0, 0.0)
    with pytest.raises(MalformedMessageError, match="p_ned_m"):
        nav_to_msg(nav, child_frame_id="b")
    with pytest.raises(MalformedMessageError, match="roll/pitch/yaw"):
        nav_to_msg(
            NavState(0.0, np.zeros(3), np.zeros(3), 0.0, math.inf, 0.0), child_frame_id="b"
        )


@pytest.mark.parametrize("seed", range(10))
def test_nav_from_cdr_equals_nav_from_msg(seed: int) -> None:
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(70 + seed)
    msg = nav_to_msg(_nav(rng), child_frame_id="uav0/base_link" + "x" * seed,
                        sigma_p_ned_m=[1.0, 2.0, 3.0], sigma_v_ned_mps=0.5, sigma_att_rad=0.01)
    key, got = nav_from_cdr(serialize_message(msg), expected_child_frame_id="uav0/base_link" + "x" * seed)
    want = nav_from_msg(_cdr(msg))
    assert key == stamp_ns(msg.header.stamp) and got.t_s == want.t_s
    assert np.array_equal(got.p_ned_m, want.p_ned_m) and np.array_equal(got.v_ned_mps, want.v_ned_mps)
    assert (got.roll_rad, got.pitch_rad, got.yaw_rad) == (want.roll_rad, want.pitch_rad, want.yaw_rad)
    key2, position, orientation, nav = pose_from_cdr(serialize_message(msg))
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    assert key2 == key and position == (p.x, p.y, p.z) and orientation == (o.x, o.y, o.z, o.w)
    assert np.array_equal(nav.p_ned_m, got.p_ned_m) and nav.yaw_rad == got.yaw_rad


@pytest.mark.parametrize("seed", range(5))
def test_pose_from_cdr_of_a_message_equals_its_cdr(seed: int) -> None:
    """A message delivered in-process (uav_msgs_py.intra) reads as its CDR does, checks included."""
    from rclpy.serialization import serialize_message

    msg = nav_to_msg(_nav(np.random.default_rng(90 + seed)), child_frame_id="uav0/base_link")
    k1, p1, o1, n1 = pose_from_cdr(msg, expected_child_frame_id="uav0/base_link")
    k2, p2, o2, n2 = pose_from_cdr(serialize_message(msg), expected_child_frame_id="uav0/base_link")
    assert (k1, p1, o1) == (k2, p2, o2) and n1.t_s == n2.t_s
    assert np.array_equal(n1.p_ned_m, n2.p_ned_m) and np.array_equal(n1.v_ned_mps, n2.v_ned_mps)
    assert (n1.roll_rad, n1.pitch_rad, n1.yaw_rad) == (n2.roll_rad, n2.pitch_rad, n2.yaw_rad)
    assert nav_from_cdr(msg, expected_child_frame_id="uav0/base_link")[0] == k2
    with pytest.raises(MalformedMessageError, match="child_frame_id"):
        pose_from_cdr(msg, expected_child_frame_id="uav1/base_link")
    with pytest.raises(MalformedMessageError, match="not an Odometry"):
        pose_from_cdr(Time())


def test_cloud_from_cdr_passes_a_message_through() -> None:
    msg = _track_cloud(2)
    assert cloud_from_cdr(msg) is msg


def test_nav_from_cdr_rejects_bytes_that_are_not_odometry() -> None:
    from rclpy.serialization import serialize_message

    good = serialize_message(nav_to_msg(_nav(np.random.default_rng(63)), child_frame_id="b"))
    for bad, match in ((good[:-8], "truncated"), (good[:30], "CDR"), (b"", "encapsulation"),
                       (b"\x07\x07" + good[2:], "encapsulation"),
                       (good[:12] + b"\xff\xff\x00\x00" + good[16:], "frame_id")):
        with pytest.raises(MalformedMessageError, match=match):
            nav_from_cdr(bad)


def _same_cloud(view, msg) -> None:
    """A :class:`CdrCloud` carries the attributes of the message it was read from."""
    assert (view.header.stamp.sec, view.header.stamp.nanosec, view.header.frame_id) == (
        msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id)
    assert [(f.name, f.offset, f.datatype, f.count) for f in view.fields] == [
        (f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    assert (view.height, view.width, view.is_bigendian, view.point_step, view.row_step, view.is_dense) == (
        msg.height, msg.width, msg.is_bigendian, msg.point_step, msg.row_step, msg.is_dense)
    assert bytes(view.data) == bytes(msg.data)


@pytest.mark.parametrize("n", [0, 1, 5])
def test_cloud_from_cdr_reads_like_the_message(n: int) -> None:
    rng = np.random.default_rng(80 + n)
    tracks = _tracks(rng, n)
    odd = tracks_to_msg(tracks, frame_id="map" + "x" * n)  # a frame_id of another length
    _same_cloud(cloud_from_cdr(serialize_message(odd)), _cdr(odd))
    msg = tracks_to_msg(tracks)
    buf = serialize_message(msg)
    for _ in range(2):  # the second read reuses the field list read first
        view = cloud_from_cdr(buf)
        _same_cloud(view, _cdr(msg))
    got, want = tracks_from_msg(view), tracks_from_msg(_cdr(msg))
    assert np.array_equal(got.ids, want.ids) and np.array_equal(got.x, want.x)
    assert np.array_equal(got.P, want.P) and np.array_equal(got.last_seen_s, want.last_seen_s)
    pts = _mixed_points(rng, 4)  # another field list of the same count must not be mistaken
    other = writers.cloud_to_msg(pts, t_s=1.5, frame_id="map")
    _same_cloud(cloud_from_cdr(serialize_message(other)), _cdr(other))


def test_the_field_list_cache_stays_bounded() -> None:
    from uav_msgs_py.wire import cdr

    for n in range(1, 3 * cdr.FIELDS_SEEN_MAX):  # a stream of ever new field counts
        names = tuple(f"f{i}" for i in range(n))
        pts = np.zeros(2, dtype=[(name, "<f4") for name in names])
        msg = writers.cloud_to_msg(pts, t_s=0.0, frame_id="map")
        assert [f.name for f in cloud_from_cdr(serialize_message(msg)).fields] == list(names)
        assert len(cdr._FIELDS_SEEN) <= cdr.FIELDS_SEEN_MAX


def test_cloud_from_cdr_big_endian_points() -> None:
    pts, msg = _big_endian_cloud(17, 3)
    back = cloud.decode_points(cloud_from_cdr(serialize_message(msg)), _FIELDS_MIXED)
    assert back.tobytes() == pts.tobytes()


def test_cloud_from_cdr_rejects_bytes_that_are_not_a_cloud() -> None:
    good = serialize_message(tracks_to_msg(_tracks(np.random.default_rng(64), 3)))
    for bad, match in ((good[:-8], "truncated|fit"), (good[:30], "CDR"), (b"", "encapsulation"),
                       (b"\x07\x07" + good[2:], "encapsulation"),
                       (good[:12] + b"\xff\xff\x00\x00" + good[16:], "frame_id"),
                       (good[:28] + b"\xff\xff\xff\x0f" + good[32:], "fields do not fit")):
        with pytest.raises(MalformedMessageError, match=match):
            cloud_from_cdr(bad)


# ==== gimbal ==================================================================================


@pytest.mark.parametrize("usable", [True, False])
def test_gimbal_round_trip_exact(usable: bool) -> None:
    g = GimbalState(4.5, 0.123456789, -0.987654321, usable)
    msg = gimbal_to_msg(g)
    assert list(msg.name) == ["gimbal_azimuth", "gimbal_elevation"]
    assert list(msg.effort) == ([1.0, 1.0] if usable else [0.0, 0.0]) and list(msg.velocity) == []
    assert gimbal_from_msg(_cdr(msg)) == g


def test_gimbal_joints_by_name_and_default_usable() -> None:
    g = gimbal_from_msg(
        JointState(
            name=["gimbal_elevation", "other", "gimbal_azimuth"], position=[0.5, 9.0, -0.25]
        )
    )
    assert (g.azimuth_rad, g.elevation_rad, g.usable) == (-0.25, 0.5, True)


def test_gimbal_to_msg_rejects_nan() -> None:
    with pytest.raises(MalformedMessageError, match="azimuth"):
        gimbal_to_msg(GimbalState(0.0, math.nan, 0.0))


# ==== points and camera =======================================================================


def test_point_analytic_and_round_trip() -> None:
    msg = point_to_msg([1.0, 0.0, 0.0], 2.0)  # 1 m north
    assert (msg.point.x, msg.point.y, msg.point.z, msg.header.frame_id) == (0.0, 1.0, -0.0, "map")
    rng = np.random.default_rng(70)
    p = rng.normal(size=3) * 500
    t_s, back = point_from_msg(_cdr(point_to_msg(p, 3.5)))
    assert t_s == 3.5 and np.array_equal(back, p)


@pytest.mark.parametrize("bad", [[1.0, 2.0], [0.0, math.inf, 0.0], [[1.0, 2.0, 3.0]]])
def test_point_rejects(bad) -> None:
    with pytest.raises(MalformedMessageError, match="p_ned_m"):
        point_to_msg(bad, 0.0)


def test_camera_info_round_trip() -> None:
    fov = math.radians(30.0)
    f = 320.0 / math.tan(fov / 2)
    msg = camera_info_to_msg(
        width_px=640, height_px=640, focal_px=f, frame_id="uav0/camera_optical", fov_rad=fov
    )
    assert list(msg.k) == [f, 0.0, 320.0, 0.0, f, 320.0, 0.0, 0.0, 1.0]
    assert list(msg.d) == [0.0] * 5 and msg.distortion_model == "plumb_bob"
    cam = camera_info_from_msg(_cdr(msg), expected_frame_id="uav0/camera_optical")
    assert (cam.width_px, cam.height_px, cam.focal_px, cam.cx_px, cam.cy_px) == (
        640,
        640,
        f,
        320.0,
        320.0,
    )
    assert cam.fov_rad == pytest.approx(fov, abs=1e-15)
    assert (cam.cx_px, cam.cy_px) == principal_point_px(640, 640)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"focal_px": 1000.0, "fov_rad": math.radians(30)}, "disagrees"),
        ({"focal_px": -1.0}, "focal_px"),
        ({"focal_px": math.nan}, "focal_px"),
        ({"focal_px": 500.0, "width_px": 0}, "width_px"),
    ],
)
def test_camera_info_to_msg_rejects(kwargs: dict, match: str) -> None:
    args = {"width_px": 640, "height_px": 640, "frame_id": "c"} | kwargs
    with pytest.raises(MalformedMessageError, match=match):
        camera_info_to_msg(**args)



# ==== shared messages =========================================================================


def _views(value: object) -> list[np.ndarray]:
    """The arrays of a reader's result (a dataclass, a tuple, an array)."""
    if isinstance(value, np.ndarray):
        return [value]
    if isinstance(value, (tuple, list)):
        return [a for v in value for a in _views(v)]
    return [a for v in getattr(value, "__dict__", {}).values() for a in _views(v)]


def test_readers_return_no_writable_view_of_a_message() -> None:
    """A message delivered in-process is shared by its subscribers (its ``data`` an array.array,
    whose frombuffer view would be writable): what a reader returns over the message's memory is
    read-only, and the message itself stays as it was."""
    rng = np.random.default_rng(5)
    truth = TargetTruth(1.0, np.arange(3), rng.normal(size=(3, 2)), rng.normal(size=(3, 2)))
    odom = nav_to_msg(_nav(rng), child_frame_id="uav0/base_link", sigma_p_ned_m=[1.0, 2.0, 3.0])
    cases = [(tracks_to_msg(_tracks(rng, 4)), tracks_from_msg), (targets_to_msg(truth), targets_from_msg),
             (odom, nav_covariance_from_msg), (odom, nav_from_msg)]
    for msg, read in cases:
        memory = [msg.data] if hasattr(msg, "data") else [msg.pose.covariance, msg.twist.covariance]
        before = [bytes(np.asarray(m)) for m in memory]
        for arr in _views(read(msg)):
            shared = any(np.shares_memory(arr, np.asarray(m)) for m in memory)
            assert not (shared and arr.flags.writeable), read.__name__
        assert [bytes(np.asarray(m)) for m in memory] == before
        assert all(np.asarray(m).flags.writeable for m in memory if isinstance(m, np.ndarray))
    ids, f = cloud.id_f8_read(tracks_to_msg(_tracks(rng, 2)), 2, 32)
    assert not f.flags.writeable and ids.flags.writeable  # the ids are a new array
    with pytest.raises(ValueError, match="read-only"):
        f[0, 0] = 1.0
