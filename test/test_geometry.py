"""Rotations (1), (2), (9), the camera model (3)-(5), (7) and geolocation (8): analytic checks."""

import math

import numpy as np
import pytest

from uav_msgs_py.geometry.camera import (
    CameraModel,
    focal_length_px,
    in_view,
    los_body_from_camera,
    los_camera_from_pixels,
    pixels_from_camera_point,
)
from uav_msgs_py.geometry.rotations import (
    R_CAMERA_TO_GIMBAL,
    R_GIMBAL_TO_CAMERA,
    R_body_to_gimbal,
    R_body_to_inertial,
    R_camera_to_inertial,
    R_inertial_to_body,
    gimbal_angles_from_los_body,
)
from uav_tracker.geolocation import GeolocationError, flat_ground_range, geolocate, los_inertial

CAM = CameraModel(fov_rad=math.radians(30.0), width_px=640, height_px=640, range_m=250.0, pixel_sigma_px=2.0)


def _random_angles(rng, n):
    roll = rng.uniform(-math.radians(45), math.radians(45), n)
    pitch = rng.uniform(-math.radians(20), math.radians(20), n)
    yaw = rng.uniform(-math.pi, math.pi, n)
    az = rng.uniform(-math.pi, math.pi, n)
    el = rng.uniform(math.radians(10), math.radians(89), n)
    return roll, pitch, yaw, az, el


@pytest.mark.parametrize("fn", ["inertial_to_body", "body_to_gimbal", "camera_to_inertial"])
def test_rotations_are_orthonormal_batched_and_scalar(fn):
    rng = np.random.default_rng(7)
    roll, pitch, yaw, az, el = _random_angles(rng, 200)
    R = {"inertial_to_body": lambda: R_inertial_to_body(roll, pitch, yaw),
         "body_to_gimbal": lambda: R_body_to_gimbal(az, el),
         "camera_to_inertial": lambda: R_camera_to_inertial(roll, pitch, yaw, az, el)}[fn]()
    assert R.shape == (200, 3, 3)
    I = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), I, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # the scalar fast path gives the same matrices as the batched one
    k = 17
    scalar = {"inertial_to_body": lambda: R_inertial_to_body(roll[k], pitch[k], yaw[k]),
              "body_to_gimbal": lambda: R_body_to_gimbal(az[k], el[k]),
              "camera_to_inertial": lambda: R_camera_to_inertial(roll[k], pitch[k], yaw[k], az[k], el[k])}[fn]()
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


def test_geolocation_of_image_centre_returns_the_pointed_ground_point():
    """Without noise, the ground point at the image centre geolocates back to itself (1e-6 m)."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        roll, pitch, yaw, _, _ = (float(a[0]) for a in _random_angles(rng, 1))
        p_u = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), -rng.uniform(50, 200)])
        target = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), 0.0])
        # point the gimbal at the target by Eqs. (5), (7)
        l_b = R_inertial_to_body(roll, pitch, yaw) @ (target - p_u)
        az, el = gimbal_angles_from_los_body(l_b)
        los = los_inertial(np.zeros((1, 2)), CAM.focal_px, roll, pitch, yaw, az, el)
        p_hat = geolocate(p_u, los)[0]
        np.testing.assert_allclose(p_hat, target, atol=1e-6)
        assert flat_ground_range(p_u[2], los)[0] == pytest.approx(np.linalg.norm(target - p_u), rel=1e-9)


def test_geolocation_refuses_lines_of_sight_above_the_horizon():
    with pytest.raises(GeolocationError, match="horizon"):
        flat_ground_range(-100.0, np.array([[1.0, 0.0, -0.1]]))
