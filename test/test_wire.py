"""The wire readers take an rclpy message or a rosbags message alike: one rule per malformed case.

Every case builds one (possibly malformed) rclpy message and reads it along each path: the
rclpy message as a subscriber receives it (serialised and deserialised with
``rclpy.serialization``), and the rosbags message of the same bytes (Jazzy typestore, what a
bag reader sees); Odometry also straight from its bytes (``nav_from_cdr``).  Every path must
give the same result or the same error.  No rclpy.init is needed.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState, PointCloud2, PointField

from uav_geoloc_sim.bag import deserialize
from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.wire import cdr, cloud, layouts, readers, writers

PATHS = ("rclpy", "rosbags")
_TYPES = {
    "PointCloud2": "sensor_msgs/msg/PointCloud2",
    "Odometry": "nav_msgs/msg/Odometry",
    "JointState": "sensor_msgs/msg/JointState",
    "PointStamped": "geometry_msgs/msg/PointStamped",
    "CameraInfo": "sensor_msgs/msg/CameraInfo",
    "Clock": "rosgraph_msgs/msg/Clock",
}


def received(msg: Any, path: str) -> Any:
    """``msg`` as a reader on ``path`` gets it: after CDR, as an rclpy or a rosbags object."""
    data = serialize_message(msg)
    if path == "rclpy":
        return deserialize_message(data, type(msg))
    return deserialize(data, _TYPES[type(msg).__name__])


def _tracks(n: int = 3, seed: int = 14) -> TrackArrays:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 5, 5))
    P = A @ A.transpose(0, 2, 1) * 50.0 + np.eye(5)
    P[:, 0, 1] += 1e-13  # asymmetric in the last bits: must still round-trip exactly
    seen = rng.uniform(0.0, 12.3, n)
    if n:
        seen[0] = -np.inf
    ids = rng.permutation(np.arange(n, dtype=np.int64) * 7 + 3)
    return TrackArrays(12.3, ids, rng.normal(size=(n, 5)) * [200.0, 200.0, 5.0, 5.0, 150.0], P, seen)


def _nav(seed: int = 61) -> NavState:
    rng = np.random.default_rng(seed)
    return NavState(float(rng.integers(0, 10**6)) / 10.0,
                    rng.normal(size=3) * [300.0, 300.0, 10.0] + [0.0, 0.0, -100.0],
                    rng.normal(size=3) * [13.0, 13.0, 1.0], float(rng.uniform(-0.8, 0.8)),
                    float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-np.pi, np.pi)))


def _odom() -> Any:
    return writers.nav_to_msg(_nav(), child_frame_id="uav0/base_link", sigma_p_ned_m=[1.0, 2.0, 3.0],
                              sigma_v_ned_mps=0.5, sigma_att_rad=0.01)


def _camera() -> Any:
    return writers.camera_info_to_msg(width_px=640, height_px=640, focal_px=500.0, frame_id="c")


def _cues() -> Any:
    return writers.cues_to_msg(np.arange(3), np.ones((3, 2)), np.zeros((3, 2)), 5.0, [0.5, 1.0, 0.0],
                               t_s=0.5)


def _changed(msg: Any, **changes: Any) -> Any:
    msg = deserialize_message(serialize_message(msg), type(msg))  # a private copy
    for key, value in changes.items():
        setattr(msg, key, value)
    return msg


def _set(path: str, value: Any) -> Callable[[Any], Any]:
    """A mutation ``msg.<path> = value`` (dotted path), returning the message."""
    *head, last = path.split(".")

    def mutate(msg: Any) -> Any:
        obj = msg
        for name in head:
            obj = getattr(obj, name)
        setattr(obj, last, value)
        return msg

    return mutate


def _fields(msg: Any, index: int, **changes: Any) -> list[PointField]:
    out = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in msg.fields]
    for key, value in changes.items():
        setattr(out[index], key, value)
    return out


def _poke_f8(msg: Any, point: int, field: str, value: float, entry: int = 0) -> Any:
    layout = cloud.cloud_layout(layouts.TRACK_FIELDS)
    raw = bytearray(msg.data)
    off = point * layout.point_step + layout.offset(field) + 8 * entry
    raw[off: off + 8] = np.float64(value).tobytes()
    return _changed(msg, data=array.array("B", bytes(raw)))


# ==== round trips: both paths read what the writer wrote =====================================


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("n", [0, 1, 5])
def test_tracks_targets_detections_both_paths(path: str, n: int) -> None:
    tr = _tracks(n, seed=20 + n)
    back = readers.tracks_from_msg(received(writers.tracks_to_msg(tr), path))
    assert back.t_s == tr.t_s and np.array_equal(back.ids, tr.ids) and back.ids.dtype == np.int64
    assert np.array_equal(back.x, tr.x) and np.array_equal(back.P, tr.P)
    assert np.array_equal(back.last_seen_s, tr.last_seen_s)
    truth = TargetTruth(3.2, np.arange(n), tr.x[:, :2], tr.x[:, 2:4])
    got = readers.targets_from_msg(received(writers.targets_to_msg(truth), path))
    assert np.array_equal(got.p_ne_m, truth.p_ne_m) and np.array_equal(got.v_ne_mps, truth.v_ne_mps)
    det = Detections(0.7, tr.ids, np.round(tr.x[:, :2] * 64) / 1024)
    msg = received(writers.detections_to_msg(det, frame_id="c", cx_px=320.0, cy_px=320.0), path)
    d = readers.detections_from_msg(msg, cx_px=320.0, cy_px=320.0, expected_frame_id="c")
    assert np.array_equal(d.eps_px, det.eps_px) and np.array_equal(d.ids, det.ids)
    assert np.array_equal(readers.detection_ids_from_msg(msg), det.ids)


@pytest.mark.parametrize("path", PATHS)
def test_other_streams_both_paths(path: str) -> None:
    cov = readers.nav_covariance_from_msg(received(_odom(), path))
    assert np.array_equal(cov.P_p_ned, np.diag([1.0, 4.0, 9.0]))
    g = GimbalState(4.5, 0.123456789, -0.987654321, False)
    assert readers.gimbal_from_msg(received(writers.gimbal_to_msg(g), path)) == g
    t_s, p = readers.point_from_msg(received(writers.point_to_msg([1.0, 2.0, 3.0], 2.5), path))
    assert t_s == 2.5 and p.tolist() == [1.0, 2.0, 3.0]
    key, p2 = readers.stamped_point_from_msg(received(writers.point_to_msg([1.0, 2.0, 3.0], 2.5), path))
    assert key == 2_500_000_000 and np.array_equal(p, p2)
    cam = readers.camera_info_from_msg(received(_camera(), path), expected_frame_id="c")
    assert (cam.width_px, cam.focal_px, cam.cx_px, cam.frame_id) == (640, 500.0, 320.0, "c")
    cues = readers.cues_from_msg(received(_cues(), path))
    assert cues.sigma_v_mps.tolist() == [0.5, 1.0, 0.0] and cues.t_s == 0.5
    assert readers.clock_from_msg(received(writers.clock_to_msg(3.7), path)) == 3.7


@pytest.mark.parametrize("path", PATHS)
def test_generic_cloud_both_paths(path: str) -> None:
    fields: cloud.Fields = (("id", "i4"), ("a", "f4", 3), ("b", "f8"), ("flag", "u1"))
    pts = np.zeros(4, cloud.cloud_layout(fields).dtype)
    pts["id"], pts["a"], pts["b"], pts["flag"] = np.arange(4), np.arange(12).reshape(4, 3), 0.25, 7
    msg = received(writers.cloud_to_msg(pts, t_s=0.0, frame_id="map"), path)
    assert cloud.decode_points(msg, fields).tobytes() == pts.tobytes()
    assert cloud.decode_points(msg).tobytes() == pts.tobytes()  # by the cloud's own field list
    assert cloud.fields_of_cloud(msg) == fields


@pytest.mark.parametrize("path", PATHS)
def test_tracks_read_the_legacy_named_covariance(path: str) -> None:
    """Bags recorded before ``cov`` was one field carry 25 fields ``cov_<row>_<col>``: same bytes."""
    tr = _tracks(4)
    new = writers.tracks_to_msg(tr)
    old = _changed(new, fields=[PointField(name=n, offset=o, datatype=d, count=c)
                                for n, o, d, c in cloud.cloud_layout(layouts.TRACK_FIELDS_LEGACY).signature])
    back = readers.tracks_from_msg(received(old, path))
    assert np.array_equal(back.x, tr.x) and np.array_equal(back.P, tr.P)


# ==== malformed messages: the same error on every path =======================================

_CLOUD_CASES = [
    (lambda m: _changed(m, fields=_fields(m, 1, name="xx")), "fields.*'x'"),
    (lambda m: _changed(m, fields=_fields(m, 2, datatype=PointField.FLOAT32)), "fields.*'y'"),
    (lambda m: _changed(m, fields=_fields(m, 3, offset=21)), "fields.*'z'"),
    (lambda m: _changed(m, fields=_fields(m, 0, count=2)), "fields.*'id'"),
    (lambda m: _changed(m, fields=list(m.fields)[:-1]), "fields.*'cov'"),
    (lambda m: _changed(m, fields=_fields(m, 8, count=24)), "fields.*'cov'"),
    (lambda m: _changed(m, fields=_fields(m, 8, name="cov_x_x", count=1)), "fields.*'cov'"),
    (lambda m: _changed(m, fields=list(m.fields) + [PointField(name="extra", offset=260, datatype=8, count=1)]),
     "extra"),
    (lambda m: _changed(m, point_step=m.point_step + 4, row_step=(m.point_step + 4) * m.width), "point_step"),
    (lambda m: _changed(m, row_step=m.row_step - 1), "row_step"),
    (lambda m: _changed(m, data=array.array("B", bytes(m.data)[:-1])), "data"),
    (lambda m: _changed(m, width=m.width + 1), "row_step"),
    (lambda m: _poke_f8(m, 1, "x", math.nan), "'x'.*non-finite|non-finite.*'x'"),
    (lambda m: _poke_f8(m, 1, "vy", math.inf), "'vy'"),
    (lambda m: _poke_f8(m, 1, "range", -math.inf), "'range'"),
    (lambda m: _poke_f8(m, 1, "z", math.nan), "'z'"),
    (lambda m: _poke_f8(m, 1, "cov", math.nan, 3), r"'cov\[x, vy\]'"),
    (lambda m: _poke_f8(m, 1, "cov", math.inf, 24), r"'cov\[range, range\]'"),
    (lambda m: _poke_f8(m, 2, "last_seen", math.nan), "last_seen"),
    (lambda m: _poke_f8(m, 2, "last_seen", math.inf), "last_seen"),
    (_set("header.frame_id", "odom"), "'map'"),
    (_set("header.stamp.nanosec", 1_000_000_000), "nanosec"),
]


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize(("make", "match"), _CLOUD_CASES)
def test_malformed_tracks(path: str, make: Callable[[Any], Any], match: str) -> None:
    bad = received(make(writers.tracks_to_msg(_tracks())), path)
    with pytest.raises(MalformedMessageError, match=match):
        readers.tracks_from_msg(bad)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize(("make", "match"), _CLOUD_CASES[:12])
def test_malformed_cloud_layout_generic(path: str, make: Callable[[Any], Any], match: str) -> None:
    with pytest.raises(MalformedMessageError):
        cloud.decode_points(received(make(writers.tracks_to_msg(_tracks())), path), layouts.TRACK_FIELDS)


_DET = Detections(0.0, np.array([1, 2]), np.zeros((2, 2)))
_OTHER_CASES: list[tuple[Callable[[], Any], Callable[[Any], Any], str]] = [
    (lambda: _changed(writers.targets_to_msg(TargetTruth(0.0, np.arange(2), np.ones((2, 2)), np.ones((2, 2)))),
                      width=1), readers.targets_from_msg, "row_step"),
    (lambda: writers.detections_to_msg(_DET, frame_id="c", cx_px=1.0, cy_px=1.0),
     lambda m: readers.detection_ids_from_msg(m, expected_frame_id="cam"), "frame"),
    (lambda: writers.detections_to_msg(_DET, frame_id="c", cx_px=1.0, cy_px=1.0),
     lambda m: readers.detections_from_msg(m, cx_px=math.nan, cy_px=0.0), "cx_px"),
    (lambda: JointState(name=["gimbal_azimuth"], position=[0.0]), readers.gimbal_from_msg, "gimbal_elevation"),
    (lambda: JointState(name=["gimbal_azimuth", "gimbal_elevation"], position=[0.0]), readers.gimbal_from_msg,
     "position"),
    (lambda: JointState(name=["gimbal_azimuth", "gimbal_elevation"], position=[0.0, math.nan]),
     readers.gimbal_from_msg, "gimbal_elevation"),
    (lambda: JointState(name=["gimbal_azimuth", "gimbal_elevation"], position=[0.0, 0.0], effort=[1.0, 0.0]),
     readers.gimbal_from_msg, "effort"),
    (lambda: JointState(name=["gimbal_azimuth", "gimbal_elevation"], position=[0.0, 0.0], effort=[0.5, 0.5]),
     readers.gimbal_from_msg, "effort"),
    (lambda: JointState(name=["gimbal_azimuth", "gimbal_elevation"], position=[0.0, 0.0], effort=[1.0]),
     readers.gimbal_from_msg, "effort"),
    (lambda: writers.point_to_msg([0.0, 0.0, 0.0], 0.0, frame_id="uav0/base_link"), readers.point_from_msg,
     "frame"),
    (lambda: _set("point.y", math.inf)(writers.point_to_msg([0.0, 0.0, 0.0], 0.0)), readers.point_from_msg,
     "point"),
    (lambda: _changed(_camera(), d=[0.1, 0.0, 0.0, 0.0, 0.0]), readers.camera_info_from_msg, "distortion"),
    (lambda: _changed(_camera(), k=np.array([500.0, 0, 320, 0, 501, 320, 0, 0, 1])), readers.camera_info_from_msg,
     "fx = fy"),
    (lambda: _changed(_camera(), k=np.array([500.0, 1, 320, 0, 500, 320, 0, 0, 1])), readers.camera_info_from_msg,
     "skew"),
    (lambda: _changed(_camera(), k=np.array([500.0, 0, math.nan, 0, 500, 320, 0, 0, 1])),
     readers.camera_info_from_msg, "non-finite"),
    (lambda: _changed(_camera(), width=0), readers.camera_info_from_msg, "width"),
    (lambda: _poke_cue_sigma(-1.0), readers.cues_from_msg, "sigmas"),
    (lambda: _set("clock.nanosec", 2_000_000_000)(writers.clock_to_msg(1.0)), readers.clock_from_msg, "nanosec"),
]


def _poke_cue_sigma(value: float) -> Any:
    msg = _cues()
    raw = bytearray(msg.data)
    off = cloud.cloud_layout(layouts.CUE_FIELDS).offset("sigma_p")
    raw[off: off + 8] = np.float64(value).tobytes()
    return _changed(msg, data=array.array("B", bytes(raw)))


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize(("make", "read", "match"), _OTHER_CASES)
def test_malformed_other_streams(path: str, make: Callable[[], Any], read: Callable[[Any], Any],
                                 match: str) -> None:
    bad = received(make(), path)
    with pytest.raises(MalformedMessageError, match=match):
        read(bad)


_NAV_CASES = [
    (_set("pose.pose.position.x", math.nan), "pose.pose.position"),
    (_set("twist.twist.linear.z", math.inf), "twist.twist.linear"),
    (_set("pose.pose.orientation.w", 0.5), "orientation"),
    (_set("pose.pose.orientation.y", math.nan), "orientation"),
    (_set("header.frame_id", "odom"), "frame_id"),
    (_set("child_frame_id", "uav1/base_link"), "child_frame_id"),
    (_set("header.stamp.nanosec", 2_000_000_000), "nanosec"),
    (_set("header.stamp.sec", -1), "sec"),
]


def _read_nav(msg: Any, path: str) -> NavState:
    if path == "cdr":
        return cdr.nav_from_cdr(serialize_message(msg), expected_child_frame_id="uav0/base_link")[1]
    return readers.nav_from_msg(received(msg, path), expected_child_frame_id="uav0/base_link")


@pytest.mark.parametrize("path", PATHS + ("cdr",))
@pytest.mark.parametrize(("mutate", "match"), _NAV_CASES)
def test_malformed_odometry(path: str, mutate: Callable[[Any], Any], match: str) -> None:
    bad = mutate(writers.nav_to_msg(_nav(), child_frame_id="uav0/base_link"))
    with pytest.raises(MalformedMessageError, match=match):
        _read_nav(bad, path)


@pytest.mark.parametrize("path", PATHS)
def test_malformed_odometry_covariance(path: str) -> None:
    bad = _set("pose.pose.orientation.w", 0.5)(_odom())
    with pytest.raises(MalformedMessageError, match="orientation"):
        readers.nav_covariance_from_msg(received(bad, path))


def test_nav_paths_agree_exactly() -> None:
    got = {p: _read_nav(_odom(), p) for p in PATHS + ("cdr",)}
    for nav in got.values():
        assert nav.t_s == got["rclpy"].t_s
        assert np.array_equal(nav.p_ned_m, got["rclpy"].p_ned_m)
        assert np.array_equal(nav.v_ned_mps, got["rclpy"].v_ned_mps)
        assert (nav.roll_rad, nav.pitch_rad, nav.yaw_rad) == (
            got["rclpy"].roll_rad, got["rclpy"].pitch_rad, got["rclpy"].yaw_rad)


def test_rosbags_cloud_data_is_numpy() -> None:
    """The rosbags path really is a different object: PointField dataclasses, uint8 numpy data."""
    msg = received(writers.tracks_to_msg(_tracks()), "rosbags")
    assert not isinstance(msg, PointCloud2) and isinstance(msg.data, np.ndarray)
    assert type(msg.fields[0]).__module__.startswith("rosbags")


# ==== stamps straight from CDR ===============================================================


def _markers(stamps: list[float]) -> Any:
    from visualization_msgs.msg import Marker, MarkerArray

    return MarkerArray(markers=[Marker(header=writers.header(t, "map")) for t in stamps])


@pytest.mark.parametrize(
    ("msgtype", "make", "expected_ns"),
    [
        ("sensor_msgs/msg/PointCloud2",
         lambda: writers.targets_to_msg(TargetTruth(12.5, np.arange(2), np.ones((2, 2)), np.ones((2, 2)))),
         12_500_000_000),
        ("rosgraph_msgs/msg/Clock", lambda: writers.clock_to_msg(3.7), 3_700_000_000),
        ("geometry_msgs/msg/PointStamped", lambda: writers.point_to_msg(np.ones(3), 0.0), 0),
        ("sensor_msgs/msg/JointState", lambda: writers.gimbal_to_msg(GimbalState(1e-9, 0.0, 0.0)), 1),
        ("nav_msgs/msg/Odometry",
         lambda: writers.nav_to_msg(NavState(86_400.5, np.zeros(3), np.zeros(3), 0, 0, 0), child_frame_id="b"),
         86_400_500_000_000),
        ("visualization_msgs/msg/MarkerArray", lambda: _markers([4.25, 9.0]), 4_250_000_000),
        ("visualization_msgs/msg/MarkerArray", lambda: _markers([]), None),
    ],
)
def test_stamp_from_cdr(msgtype: str, make: Callable[[], Any], expected_ns: int | None) -> None:
    assert cdr.stamp_ns_from_cdr(msgtype, serialize_message(make())) == expected_ns


def test_stamp_from_cdr_unstamped_types() -> None:
    from std_msgs.msg import String

    assert cdr.stamp_ns_from_cdr("std_msgs/msg/String", serialize_message(String(data="x" * 20))) is None
    assert cdr.stamp_ns_from_cdr("sensor_msgs/msg/PointCloud2", b"\x00\x07\x00\x00" + bytes(20)) is None


def test_only_the_writers_import_message_classes() -> None:
    """cloud, cdr and readers run where no ROS is installed (a bag reader, an analysis)."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from uav_msgs_py.wire import cdr, cloud, layouts, readers, values\n"
            "ros = ('rclpy', 'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'nav_msgs', 'geometry_msgs',\n"
            "       'rosgraph_msgs', 'visualization_msgs', 'rosbags')\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ros)\n"
            "assert not bad, bad\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
