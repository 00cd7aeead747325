"""Geolocation of image points on flat ground, Eq. (8), and the camera's ground footprint.

Eq. (8) is ``p_k = p_u + L R_b^i R_g^b R_c^g l^c``: the UAV position plus the range ``L``
along the line of sight in NED.  On flat ground (``d = 0``) the range is ``L = h / (k^i . l^i)``
with ``h = -p_d`` (Beard and McLain ch. 13).  The tracker's EKF does not call these functions:
its measurement model (Eq. (12)) carries ``L`` as a state; Eq. (8) is that model's noise-free
inverse, and it gives the footprint drawn by the tracker node.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.camera import los_camera_from_pixels
from uav_msgs_py.geometry.rotations import R_camera_to_inertial
from uav_msgs_py.geometry.states import GimbalState, NavState

FloatArray = NDArray[np.float64]

#: The smallest downward component of a unit corner ray that still gives a footprint: a ray
#: closer to the horizon would meet the ground kilometres away.
FOOTPRINT_MIN_DOWN = 1e-3
#: Up to this many points :func:`ground_offsets_ned` subtracts both coordinates in one call.
_FEW_POINTS = 16


class GeolocationError(ValueError):
    """A line of sight that never meets the ground (it points at or above the horizon)."""


def ground_offsets_ned(points_ne_m: ArrayLike, p_uav_ned_m: FloatArray) -> FloatArray:
    """The NED vectors from the UAV to ground points (on the flat ground, down 0): ``p_k - p_u``.

    Args:
        points_ne_m: ground points north, east, shape (..., 2), m.
        p_uav_ned_m: the UAV's position in NED, shape (3,), m.

    Returns:
        The vectors, shape (..., 3).
    """
    p = np.asarray(points_ne_m, dtype=float)
    rel = np.empty(p.shape[:-1] + (3,))
    if p.size <= 2 * _FEW_POINTS:
        rel[..., :2] = p - p_uav_ned_m[:2]
    else:  # column by column: one long loop each (over a last axis of 2, numpy loops once per point)
        np.subtract(p[..., 0], p_uav_ned_m[0], out=rel[..., 0])
        np.subtract(p[..., 1], p_uav_ned_m[1], out=rel[..., 1])
    rel[..., 2] = -p_uav_ned_m[2]
    return rel


def los_inertial(eps_px: ArrayLike, focal_px: float, roll: float, pitch: float, yaw: float,
                 azimuth: float, elevation: float) -> FloatArray:
    """Unit lines of sight in NED to pixels: ``R_b^i R_g^b R_c^g l^c`` of Eq. (8).

    Args:
        eps_px: pixel coordinates from the image centre, shape (n, 2).
        focal_px: focal length in pixels.
        roll, pitch, yaw: body attitude, Eq. (9), radians.
        azimuth, elevation: gimbal angles, Eq. (1), radians.

    Returns:
        Unit vectors in NED, shape (n, 3).
    """
    R = R_camera_to_inertial(roll, pitch, yaw, azimuth, elevation)
    return los_camera_from_pixels(eps_px, focal_px) @ R.T


def flat_ground_range(p_d_m: float, los_ned: ArrayLike) -> FloatArray:
    """The range L of Eq. (8) on flat ground: ``L = h / (k^i . l^i)`` with ``h = -p_d``.

    Args:
        p_d_m: the UAV's down coordinate (negative in flight); the ground is ``d = 0``.
        los_ned: unit lines of sight in NED, shape (..., 3).

    Returns:
        Ranges in metres, shape (...).

    Raises:
        GeolocationError: where a line of sight does not point below the horizon.
    """
    los = np.asarray(los_ned, dtype=float)
    down = los[..., 2]
    if np.any(down <= 0.0):
        raise GeolocationError("a line of sight points at or above the horizon: no ground intersection")
    return (-p_d_m) / down


def geolocate(p_uav_ned_m: ArrayLike, los_ned: ArrayLike) -> FloatArray:
    """Eq. (8): ``p_k = p_u + L l^i`` with the flat-ground range L of :func:`flat_ground_range`.

    Args:
        p_uav_ned_m: UAV position in NED, shape (3,).
        los_ned: unit lines of sight in NED, shape (n, 3).

    Returns:
        Ground points in NED (down coordinate 0 up to rounding), shape (n, 3).

    Raises:
        GeolocationError: where a line of sight does not point below the horizon.
    """
    p_u = np.asarray(p_uav_ned_m, dtype=float)
    los = np.asarray(los_ned, dtype=float)
    L = flat_ground_range(float(p_u[2]), los)
    p_ground_ned_m: FloatArray = p_u + L[..., None] * los
    return p_ground_ned_m


def fov_footprint_ne(nav: NavState, gimbal: GimbalState, focal_px: float, width_px: float,
                     height_px: float, min_down: float = FOOTPRINT_MIN_DOWN) -> FloatArray | None:
    """The camera's footprint on flat ground: the four image corners geolocated by Eq. (8).

    Args:
        nav: the UAV's position and attitude.
        gimbal: the gimbal angles.
        focal_px: focal length in pixels.
        width_px, height_px: image size in pixels (the corners are ``(+-W/2, +-H/2)`` from the
            image centre).
        min_down: the smallest downward component of a unit corner ray that is accepted.

    Returns:
        North and east of the corners ``(-W/2, -H/2)``, ``(W/2, -H/2)``, ``(W/2, H/2)``,
        ``(-W/2, H/2)`` in that order, shape (4, 2); None when a corner ray points less than
        ``min_down`` below the horizon (it does not meet the ground nearby).
    """
    w, h = width_px / 2.0, height_px / 2.0
    eps = np.array([[-w, -h], [w, -h], [w, h], [-w, h]])
    rays = los_inertial(eps, focal_px, nav.roll_rad, nav.pitch_rad, nav.yaw_rad,
                        gimbal.azimuth_rad, gimbal.elevation_rad)
    if (rays[:, 2] <= min_down).any():
        return None
    return geolocate(nav.p_ned_m, rays)[:, :2]
