"""Pinhole camera on the gimbal: line of sight (3)-(5), projection, FOV and range test.

Pixel coordinates ``(eps_x, eps_y)`` are measured from the image centre along the camera's x
and y axes (the paper's epsilon), so the image centre is ``(0, 0)`` and maps to the optical
axis ``k^c``.  All functions broadcast over leading dimensions (targets, candidates).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.rotations import R_CAMERA_TO_GIMBAL, R_gimbal_to_body

FloatArray = NDArray[np.float64]
#: Up to this many points :func:`in_view` tests one by one (numpy's per-call cost dominates there).
_FEW_POINTS = 16


@dataclass(frozen=True)
class CameraModel:
    """A square-pixel pinhole camera with a limited field of view and range.

    Attributes:
        fov_rad: full field of view across the image width (and height: the image is square
            in the canonical scenario).
        width_px, height_px: image size in pixels.
        range_m: the largest slant range at which a target is detected (paper: 250 m).
        pixel_sigma_px: 1-sigma pixel noise of a detection.
    """

    fov_rad: float
    width_px: int
    height_px: int
    range_m: float
    pixel_sigma_px: float

    @property
    def focal_px(self) -> float:
        """Focal length f in pixels, from the FOV: ``f = (W / 2) / tan(fov / 2)``."""
        return focal_length_px(self.fov_rad, self.width_px)

    @property
    def half_fov_rad(self) -> float:
        """Half the full field of view, radians."""
        return self.fov_rad / 2.0

    def with_fov_scale(self, scale: float) -> CameraModel:
        """This camera with its field of view scaled by ``scale`` (itself when 1): the footprint
        a frame without a detection rules out, with a margin for the pointing's errors."""
        return self if scale == 1.0 else dataclasses.replace(self, fov_rad=scale * self.fov_rad)


def focal_length_px(fov_rad: float, width_px: float) -> float:
    """Focal length in pixels of a pinhole whose full horizontal FOV is ``fov_rad``.

    Args:
        fov_rad: full horizontal field of view, radians.
        width_px: image width, pixels.

    Returns:
        ``f = (W / 2) / tan(fov / 2)``, pixels.
    """
    return (width_px / 2.0) / math.tan(fov_rad / 2.0)


def los_camera_from_pixels(eps_px: ArrayLike, focal_px: float) -> FloatArray:
    """Eqs. (3)-(4): unit line of sight in the camera frame to a pixel.

    ``l^c = [eps_x, eps_y, f] / F`` with ``F = sqrt(eps_x^2 + eps_y^2 + f^2)``.

    Args:
        eps_px: pixel coordinates from the image centre, shape (..., 2).
        focal_px: focal length f in pixels.

    Returns:
        Unit vectors, shape (..., 3).
    """
    eps = np.asarray(eps_px, dtype=float)
    v = np.empty(eps.shape[:-1] + (3,))
    v[..., :2] = eps
    v[..., 2] = focal_px
    v /= np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))  # the sum of .sum(), without its wrapper
    return v


def pixels_from_camera_point(p_cam: ArrayLike, focal_px: float) -> FloatArray:
    """Pinhole projection, the inverse of Eq. (3): ``eps = f [x/z, y/z]``.

    Args:
        p_cam: points in camera coordinates, shape (..., 3), in front of the camera (z > 0).
        focal_px: focal length f in pixels.

    Returns:
        Pixel coordinates from the image centre, shape (..., 2).
    """
    p = np.asarray(p_cam, dtype=float)
    eps_px: FloatArray = focal_px * p[..., :2] / p[..., 2:3]
    return eps_px


def in_view(p_cam: ArrayLike, camera: CameraModel) -> NDArray[np.bool_]:
    """FOV and range test of points in camera coordinates.

    A point is seen when it is in front of the camera, projects inside the image, and its slant
    range is at most ``camera.range_m``.

    Args:
        p_cam: points in camera coordinates, shape (..., 3).
        camera: the camera model (FOV, image size, range).

    Returns:
        Whether each point is seen, shape (...).
    """
    p = np.asarray(p_cam, dtype=float)
    if p.size <= _FEW_POINTS * 3:  # a few points (a camera's targets): Python floats, the same IEEE tests
        return np.array(in_view_flags(p.reshape(-1, 3).tolist(), camera), dtype=bool).reshape(p.shape[:-1])
    t, t_y, r2 = _view_bounds(camera)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    # two work arrays reused for every product (fresh temporaries cost more than the arithmetic)
    tz = t * z
    a = np.abs(x)
    ok: NDArray[np.bool_] = a <= tz  # also false behind the camera (z < 0)
    np.abs(y, out=a)
    if t_y != t:  # the same product when the image is square
        np.multiply(t_y, z, out=tz)
    ok &= a <= tz
    ok &= z > 0.0
    # the squared range by components, summed in order as a sum over the last axis is:
    # (x * x + y * y) + z * z
    np.multiply(x, x, out=a)
    np.multiply(y, y, out=tz)
    a += tz
    np.multiply(z, z, out=tz)
    a += tz
    ok &= a <= r2
    return ok


def in_view_flags(points: list[list[float]], camera: CameraModel) -> list[bool]:
    """:func:`in_view` of a few points given as Python floats (``p.tolist()`` of (m, 3)), as a list.

    The same IEEE tests one point at a time, without numpy's per-call cost (a sensor that sees
    nothing, most frames, needs no array at all).
    """
    t, t_y, r2 = _view_bounds(camera)
    return [abs(x) <= t * z and abs(y) <= t_y * z and z > 0.0 and (x * x + y * y) + z * z <= r2
            for x, y, z in points]


def seen_in_view(p_cam: FloatArray, camera: CameraModel) -> NDArray[np.bool_] | None:
    """:func:`in_view` of points (m, 3), or None when none is seen (for a few points, then no array is made)."""
    if p_cam.shape[0] <= _FEW_POINTS:
        flags = in_view_flags(p_cam.tolist(), camera)
        return np.array(flags, dtype=bool) if True in flags else None
    ok = in_view(p_cam, camera)
    return ok if ok.any() else None


def _view_bounds(camera: CameraModel) -> tuple[float, float, float]:
    """The tangents of the half FOV across and along the image, and the squared range."""
    t = math.tan(camera.half_fov_rad)
    return t, t * camera.height_px / camera.width_px, camera.range_m**2


def los_body_from_camera(l_cam: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike) -> FloatArray:
    """Eq. (5): a camera-frame line of sight expressed in the body frame, ``R_g^b R_c^g l^c``.

    Args:
        l_cam: lines of sight in camera coordinates, shape (..., 3).
        azimuth, elevation: gimbal angles of Eq. (1), radians, broadcastable with ``l_cam``'s
            leading dimensions.

    Returns:
        The lines of sight in body coordinates, shape (..., 3).
    """
    R = R_gimbal_to_body(azimuth, elevation) @ R_CAMERA_TO_GIMBAL
    l_body: FloatArray = np.einsum("...ij,...j->...i", R, np.asarray(l_cam, dtype=float))
    return l_body


def footprint_radius_m(slant_range_m: ArrayLike, camera: CameraModel) -> FloatArray:
    """Radius of the ground disc the FOV covers at a slant range (a small-angle measure).

    Args:
        slant_range_m: distance from the camera to the ground point at the image centre, m.
        camera: the camera model.

    Returns:
        ``range * tan(fov / 2)``, m, the shape of ``slant_range_m``.
    """
    return np.asarray(slant_range_m, dtype=float) * math.tan(camera.half_fov_rad)
