"""The measurement of Eq. (12) and its noise model R: the geolocation geometry the tracker and the planners share.

``h(x) = [x_n, x_e, 0] - L l^i`` with ``l^i`` the measured unit line of sight in NED; R is the
GPS white noise plus the line-of-sight angle errors (attitude, gimbal encoder, pixel) scaled by
the slant range, linearised, plus an isotropic floor.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import LR, STATE_DIM, XE, XN

if TYPE_CHECKING:
    from uav_tracker.ekf_config import EkfConfig

FloatArray = NDArray[np.float64]
_I3 = np.eye(3)


def camera_los_sigma_rad(pixel_sigma_px: float, focal_px: float, encoder_sigma_rad: float) -> float:
    """Combined isotropic angle noise of the pixel (``sigma_px / f``) and the gimbal encoder."""
    return math.sqrt((pixel_sigma_px / focal_px) ** 2 + encoder_sigma_rad**2)


def measurement_model(x: FloatArray, los_ned: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The measurement of Eq. (12): ``h(x) = [x_n, x_e, 0] - L l^i`` and ``H = dh/dx``.

    Args:
        x: states, shape (m, 5).
        los_ned: unit lines of sight in NED, shape (m, 3).

    Returns:
        ``(h, H)``, shapes (m, 3) and (m, 3, 5).
    """
    m = x.shape[0]
    L = x[:, LR:LR + 1]
    h = -L * los_ned
    h[:, 0] += x[:, XN]
    h[:, 1] += x[:, XE]
    H = np.zeros((m, 3, STATE_DIM))
    H[:, 0, XN] = 1.0
    H[:, 1, XE] = 1.0
    H[:, :, LR] = -los_ned
    return h, H


#: Where each entry of ``[v]_x`` is in ``[0, v_0, v_1, v_2, -v_0, -v_1, -v_2]`` (row by row).
_SKEW_TAKE = np.array([0, 6, 2, 3, 0, 4, 5, 1, 0])


def _skew(v: FloatArray) -> FloatArray:
    """``[v]_x``, the cross-product matrix, batched: ``[v]_x w = v x w``."""
    if v.shape == (1, 3):  # one vector (a row of its own): its entries and their negations as Python floats, the same numbers
        v0, v1, v2 = v[0].tolist()
        one: FloatArray = np.array([[[0.0, -v2, v1], [v2, 0.0, -v0], [-v1, v0, 0.0]]])
        return one
    u = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v, -v], axis=-1)
    S: FloatArray = u[..., _SKEW_TAKE].reshape(v.shape[:-1] + (3, 3))
    return S


def euler_error_axes(roll: float, pitch: float, yaw: float) -> FloatArray:
    """The inertial (NED) axes about which small errors of the ZYX Euler angles rotate, (3, 3).

    ``R_b^i = R_z(psi) R_y(theta) R_x(phi)``: an error in yaw rotates about the inertial down
    axis ``e_z``, in pitch about ``R_z(psi) e_y``, in roll about ``R_z(psi) R_y(theta) e_x`` (the
    body x axis).  Columns in the order roll, pitch, yaw.
    """
    cp, sp = math.cos(yaw), math.sin(yaw)
    ct, st = math.cos(pitch), math.sin(pitch)
    return np.array([[ct * cp, -sp, 0.0],
                     [ct * sp, cp, 0.0],
                     [-st, 0.0, 1.0]])


def measurement_covariance(L_m: FloatArray, los_ned: FloatArray, attitude_error_axes: FloatArray,
                           cfg: EkfConfig) -> FloatArray:
    """R of Eq. (12) from the noise model, shape (m, 3, 3).

    A small rotation error ``delta`` of the line of sight moves the measured point by
    ``L (delta x l)``.  With the roll, pitch and yaw errors about their axes
    (:func:`euler_error_axes`, ``E``), ``Sigma_att = E diag(sigma_roll^2, sigma_pitch^2,
    sigma_yaw^2) E^T``, and isotropic camera-gimbal errors ``sigma_los^2 I``:
    ``R = R_gps + L^2 [l]_x (Sigma_att + sigma_los^2 I) [l]_x^T + sigma_floor^2 I``.  For a unit
    ``l`` the isotropic part is ``sigma_los^2 (I - l l^T)``.  ``R_gps`` is the Gauss-Markov
    driving sigma per axis: the slow drift itself is not in R (see the module docstring).
    """
    return measurement_covariance_of(L_m, los_ned, attitude_covariance(attitude_error_axes, cfg), cfg)


def attitude_covariance(attitude_error_axes: FloatArray, cfg: EkfConfig) -> FloatArray | None:
    """``Sigma_att = E diag(sigma_roll^2, sigma_pitch^2, sigma_yaw^2) E^T`` (3, 3) of one attitude
    (:func:`euler_error_axes`, ``E``); None when the noise model has no attitude errors."""
    if cfg.attitude_var_rad2 is None:
        return None
    sigma: FloatArray = (attitude_error_axes * cfg.attitude_var_rad2) @ attitude_error_axes.T
    return sigma


def measurement_covariance_of(L_m: FloatArray, los_ned: FloatArray, sigma_att: FloatArray | None,
                              cfg: EkfConfig) -> FloatArray:
    """:func:`measurement_covariance` from the attitude errors' covariance (:func:`attitude_covariance`).

    Args:
        L_m: the slant ranges (m,).
        los_ned: unit lines of sight (m, 3).
        sigma_att: (3, 3), or one per row (m, 3, 3) (rows of several measurements), or None.
        cfg: the noise model.
    """
    R = los_ned[:, :, None] * los_ned[:, None, :]
    R -= _I3
    R *= -(cfg.los_sigma_rad**2)
    if sigma_att is not None:
        S = _skew(los_ned)
        R += S @ sigma_att @ S.swapaxes(-1, -2)
    R *= (L_m * L_m)[:, None, None]
    R += cfg.R_white
    return R


def los_range_m(p_uav_ned_m: FloatArray, los_ned: FloatArray) -> FloatArray:
    """The slant range to flat ground along each measured line of sight: ``-p_d / l_d`` (m,).

    R's angle terms scale with it rather than with the estimated L: R then does not depend on
    the estimate, so an L that is too short cannot make R too small and itself shorter still.
    """
    return np.asarray(-p_uav_ned_m[2] / los_ned[:, 2], dtype=np.float64)
