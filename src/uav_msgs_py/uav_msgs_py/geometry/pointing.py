"""Pointing of the optical axis: the angle between two pointings and the pose-change rule.

The paper gives a pose change of the gimbal a fixed duration (2 s, during which no frame is
usable) but not what counts as one; DESIGN.md resolves it: a re-aim of the pointing by more
than a quarter of the FOV angle, seen from the UAV, is a pose change, and smaller re-aims
(following a target) are free.  The simulated sensor, the DWG/MPC manager and the ``holdall``
manager all decide it with :func:`is_pose_change`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Up to this many lines of sight against one, :func:`pointing_angle_rad` multiplies Python floats.
_FEW_PAIRS = 16
#: The fraction of the FOV angle above which a re-aim is a pose change (DESIGN.md).
POSE_CHANGE_FOV_FRACTION = 0.25


def pointing_angle_rad(los_a: ArrayLike, los_b: ArrayLike) -> FloatArray:
    """The angle between two lines of sight from the UAV, ``atan2(|a x b|, a . b)``, radians.

    The ``atan2`` form is accurate for small and large angles alike (the ``acos`` of the
    normalised dot product loses half the digits near 0 and pi): identical pointings give
    exactly 0 and orthogonal ones pi/2.  A zero vector gives 0.

    Args:
        los_a: lines of sight (e.g. from the UAV to a ground point, NED), shape (..., 3); they
            need not be unit vectors.
        los_b: the other lines of sight, shape broadcastable with ``los_a``.

    Returns:
        Angles in ``[0, pi]``, shape the broadcast of the leading dimensions (a Python
        ``float`` when both inputs are single vectors).
    """
    a = np.asarray(los_a, dtype=float)
    b = np.asarray(los_b, dtype=float)
    if a.shape == (3,) and b.shape == (3,):  # one pair (the per-frame path): math, no arrays
        return pointing_angle_pair(a.tolist(), b.tolist())  # type: ignore[return-value]
    if b.shape == (3,) and a.ndim == 2 and a.shape[1] == 3 and a.shape[0] <= _FEW_PAIRS:
        return pointing_angles_few(a.tolist(), b.tolist())
    # by components (np.cross and einsum cost more per call than the arithmetic); the sums of
    # three terms are taken in einsum's order (terms 0 and 2, then 1), so the angles are those of
    # np.cross and einsum to the last bit
    u0, u1, u2 = a[..., 0], a[..., 1], a[..., 2]
    w0, w1, w2 = b[..., 0], b[..., 1], b[..., 2]
    cx = u1 * w2 - u2 * w1
    cy = u2 * w0 - u0 * w2
    cz = u0 * w1 - u1 * w0
    dot = (u0 * w0 + u2 * w2) + u1 * w1
    angle_rad: FloatArray = np.arctan2(np.sqrt((cx * cx + cz * cz) + cy * cy), dot)
    return angle_rad


def pointing_angle_pair(los_a: Sequence[float], los_b: Sequence[float]) -> float:
    """:func:`pointing_angle_rad` of one pair of lines of sight given as three Python floats each, in math.

    Args:
        los_a, los_b: the two lines of sight, three floats each.

    Returns:
        The angle between them, rad.
    """
    a0, a1, a2 = los_a
    b0, b1, b2 = los_b
    cx, cy, cz = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), a0 * b0 + a1 * b1 + a2 * b2)


def pointing_angles_few(los_a: Sequence[Sequence[float]], los_b: Sequence[float]) -> FloatArray:
    """:func:`pointing_angle_rad` of a few lines of sight against one, from Python floats (m,).

    The products of :func:`pointing_angle_rad`'s array path one pair at a time in Python floats
    (the same IEEE operations in the same order; the square root is correctly rounded either
    way) and numpy's ``arctan2`` on them, which gives the same angle for any array length: the
    same angles to the bit, without numpy's per-call cost.

    Args:
        los_a: lines of sight, each three floats (m of them, m may be 0).
        los_b: the other line of sight, three floats.

    Returns:
        The angles between each of ``los_a`` and ``los_b``, rad, shape (m,).
    """
    b0, b1, b2 = los_b
    norms: list[float] = []
    dots: list[float] = []
    for a0, a1, a2 in los_a:
        cx, cy, cz = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        norms.append(math.sqrt((cx * cx + cz * cz) + cy * cy))
        dots.append((a0 * b0 + a2 * b2) + a1 * b1)
    angle_rad: FloatArray = np.arctan2(np.array(norms, dtype=np.float64), np.array(dots, dtype=np.float64))
    return angle_rad


def pose_change_threshold_rad(fov_rad: float, fov_fraction: float = POSE_CHANGE_FOV_FRACTION) -> float:
    """The re-aim angle above which a move of the pointing is a pose change (DESIGN.md).

    Args:
        fov_rad: the camera's full field of view, radians.
        fov_fraction: the fraction of the FOV (a quarter by default).

    Returns:
        ``fov_fraction * fov_rad``, radians.
    """
    return fov_fraction * fov_rad


def is_pose_change(los_new: ArrayLike, los_old: ArrayLike, threshold_rad: float) -> NDArray[np.bool_]:
    """Whether re-aiming from ``los_old`` to ``los_new`` is a pose change (the angle exceeds the threshold).

    Args:
        los_new: the new lines of sight from the UAV, shape (..., 3).
        los_old: the current ones, shape broadcastable with ``los_new``.
        threshold_rad: see :func:`pose_change_threshold_rad`.

    Returns:
        ``pointing_angle_rad(los_new, los_old) > threshold_rad``, shape the broadcast of the
        leading dimensions (a Python ``bool`` for single vectors).
    """
    return pointing_angle_rad(los_new, los_old) > threshold_rad
