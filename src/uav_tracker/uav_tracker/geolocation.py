"""Geolocation of image points on flat ground, Eq. (8), batched over detections."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.camera import los_camera_from_pixels
from uav_msgs_py.geometry.rotations import R_camera_to_inertial

FloatArray = NDArray[np.float64]


class GeolocationError(ValueError):
    """A line of sight that never meets the ground (it points at or above the horizon)."""


def los_inertial(eps_px: ArrayLike, focal_px: float, roll: float, pitch: float, yaw: float,
                 azimuth: float, elevation: float) -> FloatArray:
    """Unit lines of sight in NED to pixels: ``R_b^i R_g^b R_c^g l^c`` of Eq. (8), shape (n, 3)."""
    R = R_camera_to_inertial(roll, pitch, yaw, azimuth, elevation)
    return los_camera_from_pixels(eps_px, focal_px) @ R.T


def flat_ground_range(p_d_m: float, los_ned: ArrayLike) -> FloatArray:
    """The range L of Eq. (8) on flat ground: ``L = h / (k^i . l^i)`` (Beard and McLain ch. 13).

    ``h = -p_d`` is the height above the ground plane ``d = 0``.

    Raises:
        GeolocationError: where a line of sight does not point below the horizon.
    """
    los = np.asarray(los_ned, dtype=float)
    down = los[..., 2]
    if np.any(down <= 0.0):
        raise GeolocationError("a line of sight points at or above the horizon: no ground intersection")
    return (-p_d_m) / down


def geolocate(p_uav_ned_m: ArrayLike, los_ned: ArrayLike) -> FloatArray:
    """Eq. (8): ``p_k = p_u + L l^i`` with the flat-ground L, for unit lines of sight (n, 3)."""
    p_u = np.asarray(p_uav_ned_m, dtype=float)
    los = np.asarray(los_ned, dtype=float)
    L = flat_ground_range(float(p_u[2]), los)
    return p_u + L[..., None] * los
