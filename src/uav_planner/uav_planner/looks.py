"""The value of a look for ``holdall`` (:mod:`uav_planner.holdall`): the error models its choice scores.

Each target's expected squared error now or ``h`` s on without a look (:func:`predicted_variance`),
the time after which an unseen target may have left a radius (:func:`relook_deadline_s`), the
points a pose must hold (:func:`pair_midpoints`, :func:`sigma_spread`) and the value of a look
(:func:`look_value`).  Pure numpy, no ROS.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def predicted_variance(P: FloatArray, pts: FloatArray, vel: FloatArray | None, wts: FloatArray, horizon_s: float,
                       turn_angle_rad: float, turn_rate_per_s: float) -> FloatArray:
    """Each target's expected squared position error ``horizon_s`` from now if it is not measured, (n,).

    The sum of three terms: the EKF's position variance predicted by constant velocity,
    ``tr(P_pp + h (P_pv + P_vp) + h^2 P_vv)``; the spread of the search belief's points each
    moved straight on for ``h`` (``pts + h vel``, weighted; without ``vel``, the points as they
    are); and the spread the turns to come add: a turn of ``+-theta`` at a Poisson time
    ``tau`` in ``[0, h]`` (rate ``lambda``) displaces the target by ``(R(+-theta) - I) v (h -
    tau)``, of squared norm ``2 (1 - cos theta) |v|^2 (h - tau)^2``, so to first order in
    ``lambda h`` the added variance is ``lambda 2 (1 - cos theta) E|v|^2 h^3 / 3`` (``E|v|^2``
    over the points' weighted velocities; without them only the trace of the EKF's velocity
    covariance, the mean speed not being passed: a coarse stand-in no registered policy uses).
    With ``h = 0`` this is the error now (the EKF's variance plus the belief's spread).

    Args:
        P: the tracks' covariances (n, >=4, >=4), position then velocity.
        pts: the belief's points (n, M, 2); vel: their velocities (n, M, 2) or ``None``.
        wts: the points' weights (n, M), rows summing to one.
        horizon_s: h, s.
        turn_angle_rad, turn_rate_per_s: the turn model (theta, lambda).
    """
    h = float(horizon_s)
    moved = pts if vel is None or h == 0.0 else pts + h * vel
    mean = (wts[:, :, None] * moved).sum(axis=1)
    spread = (wts * _squared_norms(moved - mean[:, None, :])).sum(axis=1)
    Ppp = P[:, 0, 0] + P[:, 1, 1]
    if h == 0.0:  # the error now (the sum as the choice has always made it, to the bit)
        now: FloatArray = Ppp + spread
        return now
    Pvv = P[:, 2, 2] + P[:, 3, 3]
    ekf = Ppp + 2.0 * h * (P[:, 0, 2] + P[:, 1, 3]) + h * h * Pvv
    v2 = (wts * _squared_norms(vel)).sum(axis=1) if vel is not None else Pvv
    turns = turn_rate_per_s * 2.0 * (1.0 - math.cos(turn_angle_rad)) * v2 * h**3 / 3.0
    out: FloatArray = ekf + spread + turns
    return out


def _squared_norms(d: FloatArray) -> FloatArray:
    """``(d**2).sum(axis=-1)`` of vectors (..., 2), its numbers (``d_0^2 + d_1^2``) by columns: one
    long loop each, where a sum over a last axis of 2 loops once per vector."""
    out: FloatArray = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    return out


def relook_deadline_s(speed_mps: FloatArray, radius_m: float, turn_angle_rad: float,
                      turn_rate_per_s: float) -> FloatArray:
    """How long a target may go unseen before the turns it may have made put it ``radius_m`` off, (n,).

    The turn term of :func:`predicted_variance` after ``u`` unseen seconds is
    ``lambda 2 (1 - cos theta) v^2 u^3 / 3``; it reaches ``r^2`` at
    ``u = (3 r^2 / (lambda 2 (1 - cos theta) v^2))^(1/3)`` (infinite for a target standing still
    or a model without turns).

    Args:
        speed_mps: each target's speed estimate (n,).
        radius_m: r.
        turn_angle_rad, turn_rate_per_s: the turn model (theta, lambda).
    """
    rate = turn_rate_per_s * 2.0 * (1.0 - math.cos(turn_angle_rad)) * np.asarray(speed_mps, float) ** 2 / 3.0
    with np.errstate(divide="ignore"):
        out: FloatArray = np.cbrt(np.where(rate > 0.0, radius_m**2 / np.where(rate > 0.0, rate, 1.0), np.inf))
    return out


def pair_midpoints(points_ne_m: FloatArray) -> FloatArray:
    """The midpoint of every pair of points (C, 2) -> (C (C - 1) / 2, 2), pairs (i < j) in order."""
    i, j = _pair_rows(points_ne_m.shape[0])
    out: FloatArray = 0.5 * (points_ne_m[i] + points_ne_m[j])
    return out


@functools.lru_cache(maxsize=64)
def _pair_rows(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.triu_indices(n, k=1)``, made once per ``n`` (read-only: callers only index with them)."""
    i, j = np.triu_indices(n, k=1)
    i.flags.writeable = False
    j.flags.writeable = False
    return i, j


def sigma_spread(points_ne_m: FloatArray, P_ne: FloatArray) -> FloatArray:
    """Each hypothesis point and +-1 sigma along the principal axes of its track's ``P_ne``.

    A pose then only counts a target as covered as far as its uncertainty is covered.

    Args:
        points_ne_m: (n, M, 2); P_ne: (n, 2, 2).

    Returns:
        (n, M, 5, 2).
    """
    evals, evecs = np.linalg.eigh(P_ne)
    axes = evecs * np.sqrt(np.maximum(evals, 0.0))[:, None, :]  # columns: the sigma axes
    offsets = np.zeros((P_ne.shape[0], 5, 2))
    offsets[:, 1], offsets[:, 2] = axes[:, :, 0], -axes[:, :, 0]
    offsets[:, 3], offsets[:, 4] = axes[:, :, 1], -axes[:, :, 1]
    return points_ne_m[:, :, None, :] + offsets[:, None, :, :]


def look_value(variance_m2: FloatArray, covered: FloatArray, slewing: NDArray[np.bool_], slew_s: float,
               dwell_s: float) -> FloatArray:
    """Expected information of each candidate look per second of camera time, shape (C,).

    ``sum_i var_i * covered_ci / (dwell + slew_c)``: every target the pose would hold contributes
    its current positional variance times the probability that it is inside (its hypothesis
    weight within the FOV); a pose change adds ``slew_s`` blind seconds to the cost.
    """
    return (covered @ variance_m2) / (dwell_s + np.where(slewing, slew_s, 0.0))
