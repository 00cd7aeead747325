"""NED <-> ENU and FRD <-> FLU: every frame change between the cores and the wire.

The cores compute in the paper's frames: inertial NED (north, east, down) and an FRD body
(forward, right, down), as Beard and McLain.  Messages follow ROS REP-103: the world frame
``map`` is ENU (x = east, y = north, z = up) and the body frame ``base_link`` is FLU
(x = forward, y = left, z = up).  This module owns every conversion between the two.

Exactness:

* positions, velocities, 5-state target vectors and their covariances change frame by
  permutations and negations only, so every conversion here is bit exact and its inverse
  restores the input bit for bit (``-0.0`` may appear where ``0.0`` was; they compare equal);
* attitudes go through trigonometry and a quaternion, so Euler -> quaternion -> Euler is exact
  to a few ulp, with an error that grows as ``1 / cos(pitch)`` towards the gimbal lock
  (test/test_frames.py states the bounds).

The frame changes, with ``T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]`` (NED -> ENU, its own
inverse, a proper rotation: 180 deg about ``(1, 1, 0) / sqrt(2)``) and
``D = diag(1, -1, -1)`` (FRD -> FLU, 180 deg about x):

* ``v_enu = T v_ned``: ``[e, n, -d]``;
* horizontal ``(north, east) -> (x = east, y = north)``: a swap;
* target state ``[x_n, x_e, v_n, v_e, L] -> [x_e, x_n, v_e, v_n, L]`` (the ENU order used on
  the wire, ``[x, y, vx, vy, range]``); the covariance ``P_enu = S P_ned S^T`` with ``S`` that
  permutation;
* attitude ``R_flu_to_enu = T R_frd_to_ned D``, which in ZYX Euler angles is
  ``(roll, -pitch, pi/2 - yaw)``: a NED yaw of 0 (facing north) is an ENU yaw of +90 deg.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: NED -> ENU index permutation of a 3-vector and the signs applied after it.
_PERM3 = np.array([1, 0, 2])
_SIGN3 = np.array([1.0, 1.0, -1.0])
#: (north, east) <-> (east, north).
_PERM2 = np.array([1, 0])
#: ``[x_n, x_e, v_n, v_e, L] <-> [x_e, x_n, v_e, v_n, L]``; its own inverse.
_PERM5 = np.array([1, 0, 3, 2, 4])

#: ``1/sqrt(2)``: the quaternion of ``T`` is ``(x, y, z, w) = (a, a, 0, 0)``.
_A = math.sqrt(0.5)


def _as_vectors(v: ArrayLike, name: str, dims: tuple[int, ...]) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] not in dims:
        raise ValueError(
            f"{name}: expected shape (..., {' or '.join(map(str, dims))}), got {arr.shape}"
        )
    return arr


def _as_square(P: ArrayLike, name: str, dims: tuple[int, ...]) -> FloatArray:
    arr = np.asarray(P, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] not in dims:
        shapes = " or ".join(f"(..., {d}, {d})" for d in dims)
        raise ValueError(f"{name}: expected shape {shapes}, got {arr.shape}")
    return arr


# --------------------------------------------------------------------------------------------
# Points and vectors
# --------------------------------------------------------------------------------------------


def ned_to_enu(v_ned: ArrayLike) -> FloatArray:
    """NED coordinates of points or vectors to ENU (exact).

    Args:
        v_ned: shape (..., 3) as ``[north, east, down]``, or shape (..., 2) as the horizontal
            ``[north, east]``.

    Returns:
        A new array of the same shape: ``[east, north, up]`` with ``up = -down``, or the
        horizontal ``[x = east, y = north]``.

    Raises:
        ValueError: when the last dimension is neither 2 nor 3.
    """
    v = _as_vectors(v_ned, "v_ned", (2, 3))
    if v.shape[-1] == 2:
        swapped: FloatArray = v[..., _PERM2]
        return swapped
    flipped: FloatArray = v[..., _PERM3] * _SIGN3
    return flipped


def enu_to_ned(v_enu: ArrayLike) -> FloatArray:
    """ENU coordinates of points or vectors to NED (exact); the inverse of :func:`ned_to_enu`.

    Args:
        v_enu: shape (..., 3) as ``[east, north, up]``, or (..., 2) as ``[x = east, y = north]``.

    Returns:
        ``[north, east, down]`` (or ``[north, east]``), a new array of the same shape.

    Raises:
        ValueError: when the last dimension is neither 2 nor 3.
    """
    v = _as_vectors(v_enu, "v_enu", (2, 3))
    if v.shape[-1] == 2:
        swapped: FloatArray = v[..., _PERM2]
        return swapped
    flipped: FloatArray = v[..., _PERM3] * _SIGN3
    return flipped


def _permute_cov(P: FloatArray, perm: NDArray[np.intp], sign: FloatArray | None) -> FloatArray:
    """``S P S^T`` for ``S = diag(sign) @ Perm``, by indexing and sign flips only (exact)."""
    out = P[..., perm[:, None], perm[None, :]]
    if sign is not None:
        out = out * np.multiply.outer(sign, sign)
    return out


def cov_ned_to_enu(P_ned: ArrayLike) -> FloatArray:
    """Covariance of a NED point or vector to ENU (exact): ``P_enu = T P_ned T^T``.

    Args:
        P_ned: shape (..., 3, 3) over ``[n, e, d]`` or (..., 2, 2) over ``[n, e]``.

    Returns:
        Shape (..., 3, 3) over ``[e, n, u]`` (the n-d and e-d covariances change sign), or
        (..., 2, 2) over ``[x = e, y = n]``.  Symmetry is kept exactly.

    Raises:
        ValueError: on any other shape.
    """
    return _swap_cov(P_ned, "P_ned")


def _swap_cov(P_in: ArrayLike, name: str) -> FloatArray:
    """The NED <-> ENU covariance map; it is its own inverse, so both directions use it."""
    P = _as_square(P_in, name, (2, 3))
    if P.shape[-1] == 2:
        return _permute_cov(P, _PERM2, None)
    return _permute_cov(P, _PERM3, _SIGN3)


def cov_enu_to_ned(P_enu: ArrayLike) -> FloatArray:
    """Covariance of an ENU point or vector to NED (exact); the inverse of :func:`cov_ned_to_enu`.

    Args:
        P_enu: shape (..., 3, 3) over ``[e, n, u]`` or (..., 2, 2) over ``[x = e, y = n]``.

    Returns:
        Shape (..., 3, 3) over ``[n, e, d]`` or (..., 2, 2) over ``[n, e]``.

    Raises:
        ValueError: on any other shape.
    """
    return _swap_cov(P_enu, "P_enu")


# --------------------------------------------------------------------------------------------
# The 5-state target vector [x_n, x_e, v_n, v_e, L] of Eq. (10)
# --------------------------------------------------------------------------------------------


def target_state_ned_to_enu(x_ned: ArrayLike) -> FloatArray:
    """Target states ``[x_n, x_e, v_n, v_e, L]`` to the ENU order ``[x_e, x_n, v_e, v_n, L]``.

    The ENU order is the wire's ``[x, y, vx, vy, range]``.  A permutation only: exact.

    Args:
        x_ned: shape (..., 5), metres and m/s.

    Returns:
        A new array, shape (..., 5).

    Raises:
        ValueError: when the last dimension is not 5.
    """
    return _as_vectors(x_ned, "x_ned", (5,))[..., _PERM5]


def target_state_enu_to_ned(x_enu: ArrayLike) -> FloatArray:
    """Inverse of :func:`target_state_ned_to_enu`: ``[x, y, vx, vy, L] -> [x_n, x_e, v_n, v_e, L]``.

    Raises:
        ValueError: when the last dimension is not 5.
    """
    return _as_vectors(x_enu, "x_enu", (5,))[..., _PERM5]


def target_cov_ned_to_enu(P_ned: ArrayLike) -> FloatArray:
    """Target covariances over ``[x_n, x_e, v_n, v_e, L]`` to the ENU order (exact).

    ``P_enu[i, j] = P_ned[s(i), s(j)]`` with ``s = (1, 0, 3, 2, 4)``: variances move with
    their component (``P_enu[0, 0]`` is the east variance ``P_ned[1, 1]``), symmetry is kept.

    Args:
        P_ned: shape (..., 5, 5), e.g. a batch (n, 5, 5).

    Returns:
        A new array, shape (..., 5, 5), over ``[x_e, x_n, v_e, v_n, L]``.

    Raises:
        ValueError: on any other shape.
    """
    return _permute_cov(_as_square(P_ned, "P_ned", (5,)), _PERM5, None)


def target_cov_enu_to_ned(P_enu: ArrayLike) -> FloatArray:
    """Inverse of :func:`target_cov_ned_to_enu` (the same permutation; exact).

    Raises:
        ValueError: when the shape is not (..., 5, 5).
    """
    return _permute_cov(_as_square(P_enu, "P_enu", (5,)), _PERM5, None)


# --------------------------------------------------------------------------------------------
# Attitude
# --------------------------------------------------------------------------------------------


def wrap_pi(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles to ``[-pi, pi)``."""
    return (np.asarray(angle_rad, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_ned_to_enu(yaw_ned_rad: ArrayLike) -> FloatArray:
    """Heading (or course) clockwise from north to ENU yaw counter-clockwise from east.

    ``yaw_enu = pi/2 - yaw_ned``, wrapped to ``[-pi, pi)``.
    """
    return wrap_pi(0.5 * np.pi - np.asarray(yaw_ned_rad, dtype=np.float64))


def yaw_enu_to_ned(yaw_enu_rad: ArrayLike) -> FloatArray:
    """Inverse of :func:`yaw_ned_to_enu`: ``yaw_ned = pi/2 - yaw_enu``, wrapped to ``[-pi, pi)``."""
    return wrap_pi(0.5 * np.pi - np.asarray(yaw_enu_rad, dtype=np.float64))


def quat_ned_frd_from_euler(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike
) -> FloatArray:
    """Quaternion ``(x, y, z, w)`` of the FRD body w.r.t. NED from ZYX Euler angles.

    ``R_frd_to_ned = R_z(yaw) R_y(pitch) R_x(roll)`` (Beard and McLain; the transpose of the
    paper's Eq. (9)).  Broadcasts over the angles' shapes.

    Args:
        roll_rad, pitch_rad, yaw_rad: ZYX Euler angles, radians; broadcastable arrays.

    Returns:
        Shape (..., 4), unit norm.
    """
    hr = 0.5 * np.asarray(roll_rad, dtype=np.float64)
    hp = 0.5 * np.asarray(pitch_rad, dtype=np.float64)
    hy = 0.5 * np.asarray(yaw_rad, dtype=np.float64)
    cr, sr = np.cos(hr), np.sin(hr)
    cp, sp = np.cos(hp), np.sin(hp)
    cy, sy = np.cos(hy), np.sin(hy)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.stack(np.broadcast_arrays(x, y, z, w), axis=-1)


def euler_from_quat_ned_frd(q_xyzw: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` of an FRD body w.r.t. NED from its quaternion.

    Uses the homogeneous (scale-invariant) matrix entries, so the quaternion need not be
    exactly unit, and ``pitch = atan2(-r20, hypot(r00, r10))``, accurate at every pitch.

    Args:
        q_xyzw: shape (..., 4), non-zero.

    Returns:
        ``(roll in [-pi, pi], pitch in [-pi/2, pi/2], yaw in [-pi, pi])``, each shape (...).

    Raises:
        ValueError: when the last dimension is not 4.
    """
    q = _as_vectors(q_xyzw, "q_xyzw", (4,))
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    r00 = ww + xx - yy - zz
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = ww - xx - yy + zz
    roll = np.arctan2(r21, r22)
    pitch = np.arctan2(-r20, np.hypot(r00, r10))
    yaw = np.arctan2(r10, r00)
    return roll, pitch, yaw


def quat_ned_frd_to_enu_flu(q_ned_frd_xyzw: ArrayLike) -> FloatArray:
    """Re-express a body attitude: FRD w.r.t. NED -> FLU w.r.t. ENU (REP-103).

    ``q_enu_flu = q_T * q_ned_frd * q_D`` with ``q_T = (a, a, 0, 0)``, ``q_D = (1, 0, 0, 0)``,
    ``a = 1/sqrt(2)``, which expands to ``(x, y, z, w) = a (x + y, x - y, w - z, w + z)``
    (up to the overall sign, which does not change the rotation).  Its own inverse, see
    :func:`quat_enu_flu_to_ned_frd`.

    Returns:
        Shape (..., 4).

    Raises:
        ValueError: when the last dimension is not 4.
    """
    q = _as_vectors(q_ned_frd_xyzw, "q_ned_frd_xyzw", (4,))
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([_A * (x + y), _A * (x - y), _A * (w - z), _A * (w + z)], axis=-1)


def quat_enu_flu_to_ned_frd(q_enu_flu_xyzw: ArrayLike) -> FloatArray:
    """Inverse of :func:`quat_ned_frd_to_enu_flu` (the same linear map).

    Raises:
        ValueError: when the last dimension is not 4.
    """
    return quat_ned_frd_to_enu_flu(q_enu_flu_xyzw)


def _canonical(q: FloatArray) -> FloatArray:
    """Choose the sign of each quaternion so that ``w >= 0`` (q and -q are one rotation)."""
    return np.where(q[..., 3:4] < 0.0, -q, q)


def euler_ned_to_quat_enu(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike
) -> FloatArray:
    """Attitude of the cores -> ``geometry_msgs/Quaternion`` values of REP-103.

    Args:
        roll_rad, pitch_rad, yaw_rad: ZYX Euler angles (phi, theta, psi) of the FRD body w.r.t.
            NED, Eq. (9); broadcastable.

    Returns:
        Quaternion ``(x, y, z, w)`` of the FLU body w.r.t. ENU (the orientation of
        ``nav_msgs/Odometry``), shape (..., 4), unit norm, sign chosen with ``w >= 0``.
        Yaw 0 (facing north) gives a rotation of +90 deg about the ENU z axis.
    """
    return _canonical(
        quat_ned_frd_to_enu_flu(quat_ned_frd_from_euler(roll_rad, pitch_rad, yaw_rad))
    )


def quat_enu_to_euler_ned(q_enu_flu_xyzw: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse of :func:`euler_ned_to_quat_enu`.

    Args:
        q_enu_flu_xyzw: quaternion(s) ``(x, y, z, w)`` of the FLU body w.r.t. ENU, shape
            (..., 4); any non-zero norm (the formulas are scale invariant).

    Returns:
        ``(roll_rad, pitch_rad, yaw_rad)`` of the FRD body w.r.t. NED, ZYX; roll and yaw in
        ``[-pi, pi]``, pitch in ``[-pi/2, pi/2]``.

    Raises:
        ValueError: when the last dimension is not 4.
    """
    return euler_from_quat_ned_frd(quat_enu_flu_to_ned_frd(q_enu_flu_xyzw))


def quat_to_rotation(q_xyzw: ArrayLike) -> FloatArray:
    """Rotation matrix of a quaternion ``(x, y, z, w)``: ``v_parent = R @ v_child``.

    For an ``Odometry`` orientation this is ``R_flu_to_enu``.  The quaternion is normalised
    first (``R`` is computed with ``2 / |q|^2``).

    Args:
        q_xyzw: shape (..., 4), non-zero.

    Returns:
        Shape (..., 3, 3).

    Raises:
        ValueError: when the last dimension is not 4.
    """
    q = _as_vectors(q_xyzw, "q_xyzw", (4,))
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2.0 / (x * x + y * y + z * z + w * w)
    # fmt: off
    R = np.stack(
        [
            1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),
            s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x),
            s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y),
        ],
        axis=-1,
    )
    # fmt: on
    return R.reshape(q.shape[:-1] + (3, 3))


# --------------------------------------------------------------------------------------------
# Attitude of one pose, with floats (the math module): the per-message fast path
# --------------------------------------------------------------------------------------------
# The same formulas as the array functions above, in the same order, for a single attitude:
# numpy's per-call overhead on 4-element arrays outweighs the arithmetic.  The results agree
# with the array functions to an ulp or so (libm's and numpy's sin/cos/atan2/hypot may round
# differently); test/test_frames.py checks it.

Quat = tuple[float, float, float, float]
Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def euler_ned_to_quat_enu_scalar(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """:func:`euler_ned_to_quat_enu` of one attitude, with the math module.

    Args:
        roll_rad, pitch_rad, yaw_rad: ZYX Euler angles of the FRD body w.r.t. NED, radians.

    Returns:
        The FLU-w.r.t.-ENU quaternion ``(x, y, z, w)`` as floats, ``w >= 0``.
    """
    hr, hp, hy = 0.5 * roll_rad, 0.5 * pitch_rad, 0.5 * yaw_rad
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    q = (_A * (x + y), _A * (x - y), _A * (w - z), _A * (w + z))
    if q[3] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


def quat_enu_to_euler_ned_scalar(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """:func:`quat_enu_to_euler_ned` of one quaternion, with the math module.

    Args:
        x, y, z, w: the FLU-w.r.t.-ENU quaternion (unit norm).

    Returns:
        ``(roll, pitch, yaw)`` of the FRD body w.r.t. NED, radians, as floats.
    """
    x, y, z, w = _A * (x + y), _A * (x - y), _A * (w - z), _A * (w + z)
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    r00 = ww + xx - yy - zz
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = ww - xx - yy + zz
    return math.atan2(r21, r22), math.atan2(-r20, math.hypot(r00, r10)), math.atan2(r10, r00)


def quat_to_rotation_scalar(x: float, y: float, z: float, w: float) -> Mat3:
    """:func:`quat_to_rotation` of one quaternion, with the math module.

    Args:
        x, y, z, w: the quaternion (any non-zero norm: it is normalised).

    Returns:
        The rows of ``R`` (``v_parent = R @ v_child``) as tuples of floats.
    """
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return (
        (1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)),
        (s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)),
        (s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)),
    )
