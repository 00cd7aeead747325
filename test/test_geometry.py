"""Rotations (1), (2), (9), the camera model (3)-(5), (7), geolocation (8), the footprint and the
pose-change rule: analytic checks; the small-matrix linear algebra against numpy's own."""

import math

import numpy as np
import pytest

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.camera import (
    CameraModel,
    focal_length_px,
    in_view,
    los_body_from_camera,
    los_camera_from_pixels,
    pixels_from_camera_point,
    seen_in_view,
)
from uav_msgs_py.geometry.ground import (
    GeolocationError,
    flat_ground_range,
    fov_footprint_ne,
    geolocate,
    ground_offsets_ned,
    los_inertial,
)
from uav_msgs_py.geometry.pointing import (
    is_pose_change,
    pointing_angle_rad,
    pointing_angles_few,
    pose_change_threshold_rad,
)
from uav_msgs_py.geometry.rotations import (
    R_CAMERA_TO_GIMBAL,
    R_GIMBAL_TO_CAMERA,
    R_body_to_gimbal,
    R_body_to_inertial,
    R_camera_to_inertial,
    R_inertial_to_body,
    R_inertial_to_camera,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import GimbalState, NavState

CAM = CameraModel(fov_rad=math.radians(30.0), width_px=640, height_px=640, range_m=250.0, pixel_sigma_px=2.0)


def _random_angles(rng, n):
    roll = rng.uniform(-math.radians(45), math.radians(45), n)
    pitch = rng.uniform(-math.radians(20), math.radians(20), n)
    yaw = rng.uniform(-math.pi, math.pi, n)
    az = rng.uniform(-math.pi, math.pi, n)
    el = rng.uniform(math.radians(10), math.radians(89), n)
    return roll, pitch, yaw, az, el


@pytest.mark.parametrize("fn", ["inertial_to_body", "body_to_gimbal", "camera_to_inertial", "inertial_to_camera"])
def test_rotations_are_orthonormal_batched_and_scalar(fn):
    rng = np.random.default_rng(7)
    roll, pitch, yaw, az, el = _random_angles(rng, 200)
    R = {"inertial_to_body": lambda: R_inertial_to_body(roll, pitch, yaw),
         "body_to_gimbal": lambda: R_body_to_gimbal(az, el),
         "camera_to_inertial": lambda: R_camera_to_inertial(roll, pitch, yaw, az, el),
         "inertial_to_camera": lambda: R_inertial_to_camera(roll, pitch, yaw, az, el)}[fn]()
    assert R.shape == (200, 3, 3)
    I = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), I, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # the scalar fast path gives the same matrices as the batched one
    k = 17
    scalar = {"inertial_to_body": lambda: R_inertial_to_body(roll[k], pitch[k], yaw[k]),
              "body_to_gimbal": lambda: R_body_to_gimbal(az[k], el[k]),
              "camera_to_inertial": lambda: R_camera_to_inertial(roll[k], pitch[k], yaw[k], az[k], el[k]),
              "inertial_to_camera": lambda: R_inertial_to_camera(roll[k], pitch[k], yaw[k], az[k], el[k])}[fn]()
    np.testing.assert_allclose(scalar, R[k], atol=1e-15)


def test_eq2_gimbal_to_camera_maps_optical_axis():
    # camera z (optical axis) is gimbal x
    np.testing.assert_array_equal(R_CAMERA_TO_GIMBAL @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(R_GIMBAL_TO_CAMERA @ R_CAMERA_TO_GIMBAL, np.eye(3))


def test_eq9_yaw_only_is_a_heading_rotation():
    R = R_body_to_inertial(0.0, 0.0, math.pi / 2)  # facing east
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("az,el", [(0.0, math.pi / 2 - 1e-3), (0.3, 0.5), (-2.0, 1.2), (3.0, 0.1)])
def test_eq7_inverts_eq1(az, el):
    optical_axis_body = R_body_to_gimbal(az, el)[0]  # gimbal x in body coordinates
    az_c, el_c = gimbal_angles_from_los_body(optical_axis_body * 3.7)
    assert az_c == pytest.approx(az, abs=1e-6)
    assert el_c == pytest.approx(el, abs=1e-9)


def test_eq7_of_one_line_of_sight_is_the_array_paths():
    """The math path of one line of sight (3,) gives the numbers of the array path (1, 3), at the
    edges too: signed zero components, vertical, zero length (no division by zero), under- and
    overflowing squares, infinite and not-a-number components (NaN, not a clamped angle).

    To the bit where numpy's ``arctan2`` / ``arcsin`` are the C library's (this project's x86-64
    machines without AVX-512); within one unit in the last place (signs and NaNs the same) so that
    a machine where numpy takes its own SIMD routines (AVX-512: SVML) passes too."""
    rng = np.random.default_rng(5)
    los = rng.standard_normal((2000, 3)) * rng.uniform(1.0, 1000.0, (2000, 1))
    z, big, tiny = 0.0, 1e200, 1e-200
    edges = [(z, z, 5.0), (-z, z, 5.0), (z, -z, -5.0), (-z, -z, 3.0), (z, z, -7.0), (3.0, -z, z), (-3.0, z, -z),
             (-3.0, -z, z), (z, z, z), (-z, -z, -z), (z, -z, z), (tiny, tiny, tiny), (tiny, -tiny, z),
             (big, big, big), (-big, z, big), (np.inf, 1.0, 1.0), (1.0, 1.0, -np.inf), (np.nan, 1.0, 1.0),
             (1.0, np.nan, 1.0), (1.0, 1.0, np.nan), (np.nan, np.nan, np.nan)]
    los = np.concatenate([los, np.array(edges)])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # the array path's 0 / 0, inf / inf, big squares
        az, el = gimbal_angles_from_los_body(los)
        for k, lb in enumerate(los):
            got, want = np.array(gimbal_angles_from_los_body(lb), dtype=float), np.array([az[k], el[k]])
            assert np.array_equal(np.isnan(got), np.isnan(want)) and np.array_equal(np.signbit(got), np.signbit(want)), lb
            finite = np.isfinite(want)
            np.testing.assert_array_max_ulp(got[finite], want[finite], maxulp=1)
    assert math.isnan(float(gimbal_angles_from_los_body([1.0, 1.0, np.nan])[1]))


def test_eq5_image_centre_is_the_optical_axis():
    l_c = los_camera_from_pixels([0.0, 0.0], CAM.focal_px)
    np.testing.assert_array_equal(l_c, [0.0, 0.0, 1.0])
    l_b = los_body_from_camera(l_c, 0.4, 0.7)
    np.testing.assert_allclose(l_b, R_body_to_gimbal(0.4, 0.7)[0], atol=1e-15)


def test_eq3_4_unit_and_inverse_of_projection():
    rng = np.random.default_rng(3)
    eps = rng.uniform(-320, 320, (50, 2))
    l = los_camera_from_pixels(eps, CAM.focal_px)
    np.testing.assert_allclose(np.linalg.norm(l, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(pixels_from_camera_point(l * 123.0, CAM.focal_px), eps, atol=1e-9)


def test_focal_length_from_fov():
    assert focal_length_px(math.radians(90.0), 640) == pytest.approx(320.0)
    assert CAM.focal_px == pytest.approx(320.0 / math.tan(math.radians(15.0)))


def test_in_view_edges_and_range():
    t = math.tan(CAM.half_fov_rad)
    pts = np.array([[0.0, 0.0, 100.0], [0.99 * t * 100, 0.0, 100.0], [1.01 * t * 100, 0.0, 100.0],
                    [0.0, 0.0, -100.0], [0.0, 0.0, 251.0], [0.0, 0.99 * t * 100, 100.0]])
    np.testing.assert_array_equal(in_view(pts, CAM), [True, True, False, False, False, True])


def test_seen_in_view_is_in_view_or_none_when_nothing_is_seen():
    """The few points' test on Python floats and the array test agree to the point, boundaries included."""
    rng = np.random.default_rng(2)
    t = math.tan(CAM.half_fov_rad)
    for m in (1, 5, 16, 17, 40):
        for _ in range(50):
            z = rng.choice([-50.0, 0.0, 100.0, 200.0, 260.0], size=m)
            pts = np.stack([rng.choice([-1.0, 0.5, 1.0, 1.5], size=m) * t * z, rng.uniform(-1.5, 1.5, m) * t * z, z], axis=1)
            ok = in_view(pts, CAM)
            array_test = in_view(np.concatenate([pts, np.zeros((20, 3))]), CAM)[:m]  # more than a few points
            np.testing.assert_array_equal(ok, array_test)
            seen = seen_in_view(pts, CAM)
            assert (seen is None) == (not ok.any()) and (seen is None or np.array_equal(seen, ok))


def _random_pointing(rng):
    """A random attitude, UAV position and ground target, and the gimbal angles that point at it
    by Eqs. (5), (7)."""
    roll, pitch, yaw, _, _ = (float(a[0]) for a in _random_angles(rng, 1))
    p_u = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), -rng.uniform(50, 200)])
    target = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), 0.0])
    az, el = gimbal_angles_from_los_body(R_inertial_to_body(roll, pitch, yaw) @ (target - p_u))
    return roll, pitch, yaw, p_u, target, az, el


def test_geolocation_of_image_centre_returns_the_pointed_ground_point():
    """Without noise, the ground point at the image centre geolocates back to itself (1e-6 m)."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        roll, pitch, yaw, p_u, target, az, el = _random_pointing(rng)
        los = los_inertial(np.zeros((1, 2)), CAM.focal_px, roll, pitch, yaw, az, el)
        p_hat = geolocate(p_u, los)[0]
        np.testing.assert_allclose(p_hat, target, atol=1e-6)
        assert flat_ground_range(p_u[2], los)[0] == pytest.approx(np.linalg.norm(target - p_u), rel=1e-9)


def test_geolocation_refuses_lines_of_sight_above_the_horizon():
    with pytest.raises(GeolocationError, match="horizon"):
        flat_ground_range(-100.0, np.array([[1.0, 0.0, -0.1]]))


def _nav(p_ned, roll=0.0, pitch=0.0, yaw=0.0):
    return NavState(0.0, np.asarray(p_ned, dtype=float), np.zeros(3), roll, pitch, yaw)


def test_inertial_to_camera_inverts_camera_to_inertial_and_broadcasts_over_gimbal_poses():
    rng = np.random.default_rng(5)
    roll, pitch, yaw, az, el = _random_angles(rng, 30)
    R_ic = R_inertial_to_camera(roll, pitch, yaw, az, el)
    np.testing.assert_allclose(R_ic @ R_camera_to_inertial(roll, pitch, yaw, az, el),
                               np.broadcast_to(np.eye(3), R_ic.shape), atol=1e-15)
    # one attitude, C candidate gimbal poses (the DWG/MPC manager's use): shape (C, 3, 3)
    R_c = R_inertial_to_camera(float(roll[0]), float(pitch[0]), float(yaw[0]), az, el)
    assert R_c.shape == (30, 3, 3)
    np.testing.assert_allclose(R_c[4], R_inertial_to_camera(roll[0], pitch[0], yaw[0], az[4], el[4]), atol=1e-15)


def test_pointed_ground_point_is_at_the_image_centre():
    """A ground point the gimbal points at (Eqs. (5), (7)) lies on the camera z axis, pixel (0, 0)."""
    rng = np.random.default_rng(13)
    for _ in range(50):
        roll, pitch, yaw, p_u, target, az, el = _random_pointing(rng)
        p_cam = R_inertial_to_camera(roll, pitch, yaw, az, el) @ (target - p_u)
        assert p_cam[2] == pytest.approx(np.linalg.norm(target - p_u), rel=1e-12)
        np.testing.assert_allclose(pixels_from_camera_point(p_cam, CAM.focal_px), [0.0, 0.0], atol=1e-8)


@pytest.mark.parametrize("h_m", [50.0, 100.0, 237.0])
@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_footprint_of_a_nadir_camera_is_a_square_of_half_width_h_tan_half_fov(h_m, yaw):
    """Level flight, gimbal straight down (el = pi/2): corners at +-h tan(fov/2) about the UAV."""
    p_u = np.array([12.0, -40.0, -h_m])
    fp = fov_footprint_ne(_nav(p_u, yaw=yaw), GimbalState(0.0, 0.0, math.pi / 2), CAM.focal_px,
                          CAM.width_px, CAM.height_px)
    assert fp is not None and fp.shape == (4, 2)
    half = h_m * math.tan(CAM.half_fov_rad)
    rel = fp - p_u[:2]
    np.testing.assert_allclose(rel.mean(axis=0), [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), math.sqrt(2.0) * half, rtol=1e-12)
    sides = np.linalg.norm(np.roll(rel, -1, axis=0) - rel, axis=1)  # consecutive corners: the sides
    np.testing.assert_allclose(sides, 2.0 * half, rtol=1e-12)


def test_footprint_corners_project_back_to_the_image_corners():
    rng = np.random.default_rng(17)
    roll, pitch, yaw, az, _ = (float(a[0]) for a in _random_angles(rng, 1))
    nav, gimbal = _nav([30.0, 20.0, -120.0], roll, pitch, yaw), GimbalState(0.0, az, 1.2)
    fp = fov_footprint_ne(nav, gimbal, CAM.focal_px, 640, 480)
    assert fp is not None
    ground = np.column_stack([fp, np.zeros(4)])
    p_cam = (ground - nav.p_ned_m) @ R_inertial_to_camera(roll, pitch, yaw, az, 1.2).T
    np.testing.assert_allclose(pixels_from_camera_point(p_cam, CAM.focal_px),
                               [[-320, -240], [320, -240], [320, 240], [-320, 240]], atol=1e-7)


def test_footprint_is_none_when_a_corner_looks_above_the_horizon():
    # elevation 10 deg below the body's x-y plane, half FOV 15 deg: the upper corners see the sky
    fp = fov_footprint_ne(_nav([0.0, 0.0, -100.0]), GimbalState(0.0, 0.0, math.radians(10.0)),
                          CAM.focal_px, CAM.width_px, CAM.height_px)
    assert fp is None


@pytest.mark.parametrize("a,b,angle", [
    ([1.0, 2.0, -3.0], [1.0, 2.0, -3.0], 0.0),
    ([0.0, 0.0, 5.0], [0.0, 0.0, 1.0], 0.0),
    ([1.0, 0.0, 0.0], [0.0, 3.0, 0.0], math.pi / 2),
    ([1.0, 1.0, 0.0], [-2.0, 2.0, 7.0], math.pi / 2),
    ([0.0, 0.0, 1.0], [0.0, 0.0, -2.0], math.pi),
    ([1.0, 0.0, 0.0], [1.0, 1.0, 0.0], math.pi / 4),
])
def test_pointing_angle_analytic(a, b, angle):
    assert pointing_angle_rad(a, b) == pytest.approx(angle, abs=1e-15)
    assert pointing_angle_rad(np.array([a, b]), np.array([b, a])) == pytest.approx([angle, angle], abs=1e-15)


def test_pointing_angle_of_identical_pointings_is_exactly_zero():
    rng = np.random.default_rng(19)
    v = rng.normal(size=(100, 3)) * 300.0
    assert pointing_angle_rad(v, v).tolist() == [0.0] * 100
    assert all(pointing_angle_rad(x, x) == 0.0 for x in v[:10])


def test_pointing_angle_batched_equals_scalar_and_broadcasts():
    rng = np.random.default_rng(23)
    a, b = rng.normal(size=(40, 3)), rng.normal(size=3)
    batched = pointing_angle_rad(a, b)
    assert batched.shape == (40,)
    np.testing.assert_allclose(batched, [pointing_angle_rad(x, b) for x in a], atol=1e-15)
    cos = (a @ b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b))
    np.testing.assert_allclose(batched, np.arccos(cos), atol=1e-7)


def test_a_few_pointing_angles_from_floats_equal_the_array_path_to_the_bit():
    """pointing_angles_few (taken by pointing_angle_rad for up to 16 lines of sight against one)
    gives the array path's angles exactly, signed zeros, zero vectors and NaN included."""
    rng = np.random.default_rng(29)
    a, b = rng.normal(size=(40, 3)) * 300.0, rng.normal(size=3) * 300.0
    a[1] = 0.0
    a[2] = [-0.0, 0.0, -0.0]
    a[3] = 2.0 * b  # parallel
    a[4, 1] = np.nan
    full = pointing_angle_rad(a, b)  # 40 lines of sight: the array path
    for m in (0, 1, 5, 16):
        assert np.array_equal(pointing_angles_few(a[:m].tolist(), b.tolist()), full[:m], equal_nan=True)
        assert np.array_equal(pointing_angle_rad(a[:m], b), full[:m], equal_nan=True)
    assert pointing_angle_rad(a[:17], b).tolist()[:4] == full[:4].tolist()
    for k in range(16):  # one at a time (holdall's free steps): the same angles
        assert np.array_equal(pointing_angles_few([a[k].tolist()], b.tolist()), full[k:k + 1], equal_nan=True)


def test_pose_change_is_a_re_aim_above_a_quarter_fov():
    thr = pose_change_threshold_rad(math.radians(30.0))
    assert thr == pytest.approx(math.radians(7.5), abs=1e-15)
    down = np.array([0.0, 0.0, 100.0])
    tilt = [100.0 * math.tan(math.radians(d)) for d in (7.4, 7.6)]  # ground points 7.4 and 7.6 deg off nadir
    assert not is_pose_change([tilt[0], 0.0, 100.0], down, thr)
    assert is_pose_change([0.0, tilt[1], 100.0], down, thr)
    np.testing.assert_array_equal(is_pose_change(np.array([[tilt[0], 0, 100], [tilt[1], 0, 100]]), down, thr),
                                  [False, True])


@pytest.mark.parametrize("k", [2, 3, 4])
@pytest.mark.parametrize("m", [1, 3])
def test_small_linalg_is_numpys_to_the_bit(k, m):
    rng = np.random.default_rng(k * 10 + m)
    a = rng.standard_normal((m, k, k))
    spd = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(k)
    b = rng.standard_normal((m, k, 2))
    assert np.array_equal(linalg.cholesky(spd), np.linalg.cholesky(spd))
    assert np.array_equal(linalg.inv(a), np.linalg.inv(a))
    assert np.array_equal(linalg.solve(a, b), np.linalg.solve(a, b))
    view = spd[:, ::-1, ::-1]  # not contiguous: the same numbers as numpy's
    assert np.array_equal(linalg.cholesky(view), np.linalg.cholesky(view))


def test_small_linalg_raises_numpys_error():
    not_pd = np.array([[[1.0, 2.0], [2.0, 1.0]]])
    singular = np.array([[[1.0, 2.0], [2.0, 4.0]]])
    with pytest.raises(np.linalg.LinAlgError):
        linalg.cholesky(not_pd)
    with pytest.raises(np.linalg.LinAlgError):
        linalg.inv(singular)
    with pytest.raises(np.linalg.LinAlgError):
        linalg.solve(singular, np.ones((1, 2, 1)))


@pytest.mark.parametrize("angles", [(0.0, 0.1, 0.2), (-0.0, 0.1, 0.2), (0.1, -0.0, -0.0), (0.3, -0.2, 3.0)])
def test_scalar_attitude_cache_gives_the_array_paths_matrix_read_only(angles):
    """Eq. (9) for plain numbers (kept by its angles, signed zeros apart) is the array path's
    matrix to the bit, on the first call and on the cached second; it cannot be written."""
    want = R_inertial_to_body(*(np.array([a]) for a in angles))[0]
    first = R_inertial_to_body(*angles)
    second = R_inertial_to_body(*angles)
    assert first.tobytes() == want.tobytes() and second.tobytes() == want.tobytes()
    assert not second.flags.writeable
    with pytest.raises(ValueError):
        second[0, 0] = 1.0


@pytest.mark.parametrize("shape", [(2,), (5, 2), (16, 2), (17, 2), (3, 300, 2), (4, 7, 9, 2), (0, 2)])
def test_ground_offsets_are_the_points_less_the_uav_at_its_height_for_few_points_and_many(shape):
    """Few points (one subtraction) and many (column by column): the same numbers, to the bit."""
    rng = np.random.default_rng(5)
    p_uav = rng.uniform(-100.0, 100.0, 3)
    for pts in (rng.uniform(-300.0, 300.0, shape), rng.uniform(-300.0, 300.0, shape[:-1] + (4,))[..., ::2]):
        rel = ground_offsets_ned(pts, p_uav)
        assert rel.shape == shape[:-1] + (3,)
        np.testing.assert_array_equal(rel[..., :2], pts - p_uav[:2])
        assert np.all(rel[..., 2] == -p_uav[2])
