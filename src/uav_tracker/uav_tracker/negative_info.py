"""Negative information for the EKF: a usable frame without a detection of a track moves it out of the footprint.

A frame whose gimbal was usable (no pose change under way) and that held no detection of a track
is evidence that the target was not inside the camera's footprint.  With the per-frame
detection probability ``p_d`` of a target inside it, the track's position density after the miss
is ``N(p; m, S) (1 - p_d 1[p inside]) / Z``: a mixture of the Gaussian truncated to the outside
of the footprint and, with weight ``1 - p_d``, to its inside.  :func:`miss_update` replaces it
by the Gaussian of the same mean and covariance (moment matching), computed on a fixed set of
sample points of the position Gaussian whose own first two moments are exactly ``N(0, I)``'s:
a track whose samples all lie outside the footprint is unchanged to the bit (one whose samples
all lie inside has the same density after normalising: it changes by rounding only).  A track
whose position covariance is not positive definite (or not finite) is left unchanged.

The likelihood depends on the position only, so the whole state follows from the position's
moments exactly as for a linear-Gaussian conditional: ``x' = x + A (m' - m)`` and ``P' = P +
A (S' - S) A^T`` with ``A = P_{x,p} S^-1``; ``P'`` is ``E[Cov(x | p)] + A S' A^T``, positive
semidefinite whatever ``S'``.  The consider cross covariances follow the same map of the
errors: with the whitened position error ``z = L^-1 (p - m)`` taken to ``L_C z`` (``L_C L_C^T``
the whitened posterior covariance ``C``), the state error goes through ``M = I + G (L_C - I)
L^-1 H_p`` (``G = P_{x,p} L^-T``, ``H_p`` picking the position), so ``M P M^T = P'`` and
``P_xb' = M P_xb``: the joint covariance with the consider bias stays positive semidefinite
(the bias's own covariance is fixed, as in every consider update).

The footprint is what the tracker itself knows: the navigation solution's position and
attitude, the gimbal's measured angles and the camera model, each sample point on the flat
ground tested with :func:`uav_msgs_py.geometry.camera.in_view`, the FOV scaled by
``fov_scale`` (a margin for the pointing's and attitude's errors).

Pure numpy, no ROS.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.camera import CameraModel, in_view
from uav_msgs_py.geometry.ground import fov_footprint_ne, ground_offsets_ned
from uav_msgs_py.geometry.rotations import R_inertial_to_camera
from uav_msgs_py.geometry.states import GimbalState, NavState

FloatArray = NDArray[np.float64]
_I2 = np.eye(2)


def standard_samples(k: int) -> FloatArray:
    """``k`` fixed points in the plane whose sample mean is 0 and sample covariance exactly I.

    A sunflower pattern: the i-th point at the radius of the ``(i + 1/2) / k`` quantile of the
    2-D standard normal's radius, at the golden angle times i; then whitened (centred and
    multiplied by the inverse Cholesky factor of its own covariance).

    Args:
        k: the number of points (at least 3).

    Returns:
        The points (k, 2).
    """
    u = (np.arange(k) + 0.5) / k
    r = np.sqrt(-2.0 * np.log1p(-u))
    a = np.arange(k) * math.pi * (3.0 - math.sqrt(5.0))
    z = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    z -= z.mean(axis=0)
    L = np.linalg.cholesky(z.T @ z / k)
    out: FloatArray = np.linalg.solve(L, z.T).T
    return out


def footprint_inside(points_ne_m: FloatArray, nav: NavState, gimbal: GimbalState, camera: CameraModel) -> NDArray[np.bool_]:
    """Which ground points (on the flat ground, down 0) the camera held in its FOV and range.

    Args:
        points_ne_m: ground points north, east, shape (..., 2), m.
        nav: the navigation solution of the frame (position and attitude).
        gimbal: the gimbal's measured angles of the frame.
        camera: the camera model (its FOV already scaled by the caller when wanted).

    Returns:
        The membership, shape (...).
    """
    R_i_c = R_inertial_to_camera(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, gimbal.azimuth_rad, gimbal.elevation_rad)
    return in_view(ground_offsets_ned(points_ne_m, nav.p_ned_m) @ R_i_c.T, camera)


def may_touch_footprint(m_ne: FloatArray, S: FloatArray, nav: NavState, gimbal: GimbalState, camera: CameraModel,
                        samples: FloatArray) -> NDArray[np.bool_]:
    """Which tracks may have a sample point in the footprint (a cheap, conservative prefilter).

    The footprint lies in the ground disk the camera's range reaches around the UAV (radius
    ``sqrt(range^2 - h^2)`` at height ``h``) and, when every corner ray of the image (made
    square, of the larger side) meets the ground, in the circle about those four ground points'
    mean through the farthest of them (the footprint is inside their convex hull).  A sample
    point ``m + L z`` is at most ``max|z| sqrt(trace S)`` from the mean.  A track whose bound
    stays outside either circle (with a margin for rounding) has no sample inside:
    :func:`miss_update` leaves it unchanged, as the sample test would.

    Args:
        m_ne: the tracks' position means (r, 2), m.
        S: their position covariances (r, 2, 2), m^2.
        nav, gimbal: the frame's navigation solution and measured gimbal angles.
        camera: the (scaled) camera model.
        samples: :func:`standard_samples` (k, 2).

    Returns:
        The tracks that need the sample test (r,).
    """
    h = float(-nav.p_ned_m[2])
    reach = math.sqrt(max(camera.range_m**2 - h * h, 0.0)) * (1.0 + 1e-9) + 1e-3
    spread = float(np.sqrt(np.max(np.sum(samples * samples, axis=1)))) * np.sqrt(S[:, 0, 0] + S[:, 1, 1])
    out: NDArray[np.bool_] = np.hypot(m_ne[:, 0] - nav.p_ned_m[0], m_ne[:, 1] - nav.p_ned_m[1]) - spread <= reach
    if not out.any():  # every track beyond the range's disk: the footprint's circle cannot add one
        return out
    side = float(max(camera.width_px, camera.height_px))
    corners = fov_footprint_ne(nav, gimbal, camera.focal_px, side, side)
    if corners is not None:
        centre = corners.mean(axis=0)
        radius = float(np.max(np.hypot(*(corners - centre).T))) * (1.0 + 1e-9) + 1e-3
        out &= np.hypot(m_ne[:, 0] - centre[0], m_ne[:, 1] - centre[1]) - spread <= radius
    return out


def miss_update(x: FloatArray, P: FloatArray, P_xb: FloatArray | None, nav: NavState, gimbal: GimbalState,
                camera: CameraModel, p_detect: float, samples: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray | None, NDArray[np.bool_]]:
    """The moment-matched "not detected in this frame" update of tracks (module docstring).

    Args:
        x: states (r, d), the position north, east in the first two entries.
        P: covariances (r, d, d), symmetric positive definite.
        P_xb: the consider cross covariances (r, d, b), or None; several biases' side by side
            (a team's aircraft) each go through the same map (it does not depend on them).
        nav, gimbal: the frame's navigation solution and measured gimbal angles.
        camera: the camera whose footprint the misses rule out (FOV scaled by the caller).
        p_detect: the detection probability of a target inside the footprint, in (0, 1).
        samples: :func:`standard_samples` (k, 2).

    Returns:
        ``(x', P', P_xb', changed)``: the updated states, covariances and cross covariances (new
        arrays; None without ``P_xb``) and which rows had a sample inside the footprint (the
        others are returned unchanged; :func:`may_touch_footprint` spares them the sample test).
    """
    x1, P1 = x.copy(), P.copy()
    B1 = None if P_xb is None else P_xb.copy()
    changed: NDArray[np.bool_] = np.zeros(x.shape[0], dtype=bool)
    near = np.flatnonzero(may_touch_footprint(x[:, :2], P[:, :2, :2], nav, gimbal, camera, samples))
    if near.shape[0] == 0:
        return x1, P1, B1, changed
    S = P[near, :2, :2]
    a, b, d = S[:, 0, 0], S[:, 1, 0], S[:, 1, 1]
    with np.errstate(invalid="ignore", divide="ignore"):  # a degenerate S is left out, unchanged
        factor = (a > 0.0) & (d - (b / np.sqrt(a)) ** 2 > 0.0)  # the Cholesky factor's pivots, positive
    near, S = near[factor], S[factor]
    if near.shape[0] == 0:
        return x1, P1, B1, changed
    m = x[near, :2]
    L = linalg.cholesky(S)
    pts = m[:, None, :] + samples @ np.swapaxes(L, -1, -2)  # (r, k, 2)
    inside = footprint_inside(pts, nav, gimbal, camera)
    hit = inside.any(axis=1)
    changed[near] = hit
    if not hit.any():
        return x1, P1, B1, changed
    c = near[hit]
    inside, Lc = inside[hit], L[hit]
    w = 1.0 - p_detect * inside  # (c, k), each at least 1 - p_detect > 0
    w /= w.sum(axis=1, keepdims=True)
    z = samples[None, :, :]  # in whitened coordinates: S' = L C L^T, m' = m + L mu
    mu = np.einsum("ck,kj->cj", w, samples)
    d = z - mu[:, None, :]
    C = np.einsum("ck,cki,ckj->cij", w, d, d)
    # A = P_xp S^-1 = P_xp L^-T L^-1; with G = P_xp L^-T: x' = x + G mu, P' = P + G (C - I) G^T
    G = linalg.solve(Lc, np.swapaxes(P[c][:, :, :2], -1, -2))  # L^-1 P_px  (c, 2, d)
    G = np.swapaxes(G, -1, -2)  # (c, d, 2)
    x1[c] = x[c] + np.einsum("cij,cj->ci", G, mu)
    Pn = P[c] + G @ (C - _I2) @ np.swapaxes(G, -1, -2)
    P1[c] = 0.5 * (Pn + np.swapaxes(Pn, -1, -2))
    if B1 is not None and P_xb is not None:
        # P_xb' = P_xb + G (L_C - I) L^-1 P_pb
        W = linalg.solve(Lc, P_xb[c][:, :2, :])  # L^-1 P_pb  (c, 2, b)
        B1[c] = P_xb[c] + G @ (linalg.cholesky(C) - _I2) @ W
    return x1, P1, B1, changed
