"""Rotations between the paper's frames: inertial (NED), body, gimbal, camera.

Every function is named by its frames: ``R_a_to_b`` maps a vector's coordinates in frame ``a``
to its coordinates in frame ``b`` (``v_b = R_a_to_b @ v_a``).  Angles are radians.  Every
function broadcasts over leading dimensions, so the per-frame paths can work on many
targets or many candidate poses at once.

Paper ambiguities resolved here (DESIGN.md):

* Eq. (9) is printed as ``R_b^i`` but its entries are those of the inertial-to-body rotation
  (Beard and McLain Eq. 2.4); :func:`R_inertial_to_body` is the matrix as printed, and
  :func:`R_body_to_inertial` is its transpose, which Eq. (8) needs.
* Eq. (1) as printed is not inverted by Eq. (7): its elevation enters with the opposite sign.
  We use Beard and McLain's Eq. (13.2), ``R_b^g = R_y(el) R_z(az)``, whose optical axis in the
  body frame is ``[c_el c_az, c_el s_az, s_el]``; then Eq. (7) returns exactly the angles
  that produced it, and a positive elevation points below the body's x-y plane (towards +z
  body, i.e. down in level flight).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Eq. (2): gimbal to camera. Camera x = gimbal y, camera y = gimbal z, camera z (the optical
#: axis) = gimbal x.
R_GIMBAL_TO_CAMERA: FloatArray = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
R_CAMERA_TO_GIMBAL: FloatArray = R_GIMBAL_TO_CAMERA.T.copy()


def _scalars(*values: object) -> bool:
    """True for plain numbers (``np.float64`` is a ``float``): then the ``math`` path is taken."""
    for v in values:  # noqa: SIM110 - a loop, not all() over a generator: this runs several times a frame
        if not isinstance(v, (float, int)):
            return False
    return True


def _stack(rows: list[list[Any]]) -> FloatArray:
    """Build (..., 3, 3) from nine broadcastable arrays."""
    flat = [e for row in rows for e in row]
    first = flat[0]
    if isinstance(first, np.ndarray) and all(isinstance(e, np.ndarray) and e.shape == first.shape for e in flat):
        same: FloatArray = np.empty(first.shape + (9,))  # one shape (the common case): no broadcast to work out
        for k, e in enumerate(flat):
            same[..., k] = e
        return same.reshape(first.shape + (3, 3))
    shape = np.broadcast_shapes(*[np.shape(e) for e in flat])
    out: FloatArray = np.empty(shape + (3, 3))
    for i, row in enumerate(rows):
        for j, e in enumerate(row):
            out[..., i, j] = e
    return out


def R_inertial_to_body(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Eq. (9) as printed: the rotation from the inertial (NED) frame to the body frame.

    ZYX Euler angles (yaw psi, pitch theta, roll phi).  The paper labels this matrix ``R_b^i``;
    its entries are those of the inertial-to-body rotation (see module docstring).  Plain
    numbers take a ``math`` path that gives the same matrix as the array path.

    Args:
        roll, pitch, yaw: body attitude, radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3) over the broadcast shape of the angles.  For plain
        numbers a shared, read-only array (:func:`_R_inertial_to_body_scalar`'s cache): copy it
        before writing into it.
    """
    if _scalars(roll, pitch, yaw):
        return _R_inertial_to_body_scalar(float(roll), float(pitch), float(yaw))  # type: ignore[arg-type]
    cf, sf = np.cos(roll), np.sin(roll)
    ct, st = np.cos(pitch), np.sin(pitch)
    cp, sp = np.cos(yaw), np.sin(yaw)
    return _stack(
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
        ]
    )


#: The last few attitudes' :func:`_R_inertial_to_body_scalar` (read-only arrays), by their angles.
_BODY_CACHE: dict[tuple[float, ...], FloatArray] = {}
_BODY_CACHE_SIZE = 32


def _R_inertial_to_body_scalar(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Eq. (9) for one attitude, with the math module (the per-frame path).

    A frame asks for the same attitude several times (the sensor's view and its gimbal
    command, a measurement's line of sight and the planner's FOV test), so up to
    ``_BODY_CACHE_SIZE`` matrices are kept (then all are dropped and the cache starts again),
    read-only, by their angles (with the sign of a zero angle, which the
    signs of the matrix's zero entries follow): the same array, the same numbers.
    """
    key: tuple[float, ...] = (roll, pitch, yaw)
    if roll == 0.0 or pitch == 0.0 or yaw == 0.0:
        key = (roll, pitch, yaw, math.copysign(1.0, roll), math.copysign(1.0, pitch), math.copysign(1.0, yaw))
    R = _BODY_CACHE.get(key)
    if R is not None:
        return R
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    R = np.array([ct * cp, ct * sp, -st,  # (a flat list reshaped: less per-call cost than nested rows)
                  sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct,
                  cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct]).reshape(3, 3)
    R.flags.writeable = False
    if len(_BODY_CACHE) >= _BODY_CACHE_SIZE:
        _BODY_CACHE.clear()
    _BODY_CACHE[key] = R
    return R


def R_body_to_inertial(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Transpose of Eq. (9): body to inertial (NED), the ``R_b^i`` that Eq. (8) needs.

    Args:
        roll, pitch, yaw: body attitude, radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3); for plain numbers a read-only view of a shared array
        (see :func:`R_inertial_to_body`).
    """
    return R_inertial_to_body(roll, pitch, yaw).swapaxes(-1, -2)


def R_body_to_gimbal(azimuth: ArrayLike, elevation: ArrayLike) -> FloatArray:
    """Eq. (1), in Beard and McLain's sign convention (see module docstring).

    ``R_b^g = R_y(el) R_z(az)``: azimuth about the body z axis, then elevation about the
    rotated y axis.  The gimbal x axis (the optical axis) is, in body coordinates, the first
    row: ``[c_el c_az, c_el s_az, s_el]``.

    Args:
        azimuth, elevation: gimbal angles, radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3) over the broadcast shape of the angles.
    """
    if _scalars(azimuth, elevation):
        return _R_body_to_gimbal_scalar(float(azimuth), float(elevation))  # type: ignore[arg-type]
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    ce, se = np.cos(elevation), np.sin(elevation)
    return _stack(
        [
            [ce * ca, ce * sa, se],
            [-sa, ca, np.zeros_like(ca * ce)],
            [-se * ca, -se * sa, ce],
        ]
    )


def _R_body_to_gimbal_scalar(azimuth: float, elevation: float) -> FloatArray:
    """Eq. (1) for one gimbal pose, with the math module (the per-frame path)."""
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    ce, se = math.cos(elevation), math.sin(elevation)
    return np.array([ce * ca, ce * sa, se, -sa, ca, 0.0, -se * ca, -se * sa, ce]).reshape(3, 3)


def R_gimbal_to_body(azimuth: ArrayLike, elevation: ArrayLike) -> FloatArray:
    """Transpose of Eq. (1): gimbal to body (``R_g^b`` of Eq. (5) and (8)).

    Args:
        azimuth, elevation: gimbal angles, radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3).
    """
    return R_body_to_gimbal(azimuth, elevation).swapaxes(-1, -2)


def R_camera_to_inertial(
    roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike
) -> FloatArray:
    """The chain of Eq. (8): ``R_b^i R_g^b R_c^g``, camera coordinates to inertial (NED).

    Args:
        roll, pitch, yaw: body attitude of Eq. (9), radians; scalars or broadcastable arrays.
        azimuth, elevation: gimbal angles of Eq. (1), radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3) over the broadcast shape of the angles.
    """
    return R_body_to_inertial(roll, pitch, yaw) @ R_gimbal_to_body(azimuth, elevation) @ R_CAMERA_TO_GIMBAL


def R_inertial_to_camera(
    roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike, azimuth: ArrayLike, elevation: ArrayLike
) -> FloatArray:
    """The chain of Eqs. (9), (1), (2): ``R_g^c R_b^g R_i^b``, inertial (NED) to camera coordinates.

    The inverse of :func:`R_camera_to_inertial`; its last row is the optical axis (camera z)
    in NED.  Used to express a target's relative position in the camera frame, ``p^c =
    R_i^c (p_k - p_u)``, before the projection and FOV test.

    Args:
        roll, pitch, yaw: body attitude of Eq. (9), radians; scalars or broadcastable arrays.
        azimuth, elevation: gimbal angles of Eq. (1), radians; scalars or broadcastable arrays
            (e.g. one attitude and C candidate gimbal poses give shape (C, 3, 3)).

    Returns:
        The rotation(s), shape (..., 3, 3) over the broadcast shape of the angles.
    """
    return R_inertial_to_camera_via(R_inertial_to_body(roll, pitch, yaw), azimuth, elevation)


def R_inertial_to_camera_via(R_i_b: FloatArray, azimuth: ArrayLike, elevation: ArrayLike) -> FloatArray:
    """:func:`R_inertial_to_camera` from the attitude's :func:`R_inertial_to_body` already at hand.

    Args:
        R_i_b: ``R_inertial_to_body(roll, pitch, yaw)``, shape (..., 3, 3).
        azimuth, elevation: gimbal angles of Eq. (1), radians; scalars or broadcastable arrays.

    Returns:
        The rotation(s), shape (..., 3, 3).
    """
    R_i_c: FloatArray = R_GIMBAL_TO_CAMERA @ R_body_to_gimbal(azimuth, elevation) @ R_i_b
    return R_i_c


def gimbal_angles_from_los_body(l_body: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Eq. (7): commanded azimuth and elevation that put the optical axis along ``l_body``.

    Args:
        l_body: desired line of sight in body coordinates, shape (..., 3); need not be unit.

    Returns:
        ``(azimuth_rad, elevation_rad)``: ``atan2(l_y, l_x)`` and ``asin(l_z / |l|)``.

    One line of sight (3,) of finite non-zero length takes the math module (without numpy's
    per-call cost; Python floats): the same IEEE products, sum and division as the array path,
    then the platform's C library's ``atan2`` and ``asin`` where the array path takes numpy's
    ufuncs.  Those are the same numbers where numpy's ufuncs call the C library's (this
    project's machines, x86-64 without AVX-512), not necessarily where numpy dispatches its own
    SIMD routines (AVX-512 machines: Intel's SVML), which may differ in the last bit (the test
    allows one unit in the last place).  A zero, infinite or not-a-number one takes the array
    path (its NaN, and no division by zero).
    """
    lb = np.asarray(l_body, dtype=float)
    if lb.shape == (3,):  # one line of sight: the math module, without numpy's per-call cost
        x, y, z = lb.tolist()
        r = math.sqrt(x * x + y * y + z * z)
        if 0.0 < r < math.inf:  # (False for a NaN)
            return math.atan2(y, x), math.asin(max(-1.0, min(1.0, z / r)))  # type: ignore[return-value]
    norm = np.sqrt(np.add.reduce(lb * lb, axis=-1))  # np.linalg.norm(lb, axis=-1)'s sum, without its wrapper
    az = np.arctan2(lb[..., 1], lb[..., 0])
    el = np.arcsin(np.minimum(np.maximum(lb[..., 2] / norm, -1.0), 1.0))  # np.clip's values, two ufunc calls
    return az, el
