"""Track start-up: the cues of the targets and the first navigation solution -> a :class:`TrackBank`.

One function for every caller: the in-process pipeline (``uav_geoloc_sim.components``) and the
tracker node both start their tracks here, so the graph and the pipeline begin from the same
state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import LR, STATE_DIM, NavState
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.track_bank import TrackBank

FloatArray = NDArray[np.float64]


def bank_from_cues(ids: ArrayLike, p_ne_m: ArrayLike, v_ne_mps: ArrayLike, sigma_p_m: ArrayLike,
                   sigma_v_mps: ArrayLike, nav0: NavState, cfg: EkfConfig, focal_px: float,
                   camera: CameraModel | None = None) -> TrackBank:
    """One EKF per cued target, with P0 matching the cue and L from the geometry (first frame).

    Args:
        ids: target ids, shape (n,).
        p_ne_m: cued positions north, east, shape (n, 2), m.
        v_ne_mps: cued velocities, shape (n, 2), m/s.
        sigma_p_m: 1-sigma cue position error, one for all (scalar) or per target (n,), m.
        sigma_v_mps: 1-sigma cue velocity error, scalar or (n,), m/s.
        nav0: the navigation solution of the first frame (its time starts the bank).
        cfg: the filter's noise model.
        focal_px: the camera's focal length, px.
        camera: the camera model (:class:`TrackBank`'s, for the negative information).

    Returns:
        The bank at ``nav0.t_s``; with one sigma for all targets the states come from one
        batched :func:`initial_state` call, per-target sigmas one target at a time.
    """
    p = np.asarray(p_ne_m, dtype=float).reshape(-1, 2)
    v = np.asarray(v_ne_mps, dtype=float).reshape(-1, 2)
    n = p.shape[0]
    sp = np.broadcast_to(np.asarray(sigma_p_m, dtype=float), (n,))
    sv = np.broadcast_to(np.asarray(sigma_v_mps, dtype=float), (n,))
    if n and (sp == sp[0]).all() and (sv == sv[0]).all():
        x, P = initial_state(p, v, float(sp[0]), float(sv[0]), nav0.p_ned_m)
    else:
        x = np.zeros((n, STATE_DIM))
        P = np.zeros((n, STATE_DIM, STATE_DIM))
        for i in range(n):
            x[i:i + 1], P[i:i + 1] = initial_state(p[i], v[i], float(sp[i]), float(sv[i]), nav0.p_ned_m)
    return TrackBank(np.asarray(ids), x, P, nav0.t_s, cfg, focal_px, nav0.p_ned_m, camera)


def initial_state(p_ne_m: ArrayLike, v_ne_mps: ArrayLike, sigma_p_m: float, sigma_v_mps: float,
                  p_uav_ned_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tracks from cues: ``x = [p, v, L(p)]`` with ``L = |p_t - p_u|`` and P0 by the Jacobian of L.

    The range state is correlated with the cued position: ``P0 = G diag(sp^2, sp^2, sv^2,
    sv^2) G^T`` with ``G = [I_4; dL/dp, 0]``, plus ``(sp^2 / L)^2`` on L: the spread of the
    second-order term of ``|p - p_u|`` that the linear map leaves out.
    """
    p = np.atleast_2d(np.asarray(p_ne_m, dtype=float))
    v = np.atleast_2d(np.asarray(v_ne_mps, dtype=float))
    n = p.shape[0]
    rel = np.column_stack([p - p_uav_ned_m[:2], np.full(n, -p_uav_ned_m[2])])
    L = np.linalg.norm(rel, axis=1)
    x = np.column_stack([p, v, L])
    G = np.zeros((n, STATE_DIM, 4))
    G[:, :4, :4] = np.eye(4)
    G[:, LR, 0] = rel[:, 0] / L
    G[:, LR, 1] = rel[:, 1] / L
    D = np.diag([sigma_p_m**2, sigma_p_m**2, sigma_v_mps**2, sigma_v_mps**2])
    P = G @ D @ np.swapaxes(G, -1, -2)
    # L is a function of p only to first order: the second-order term of |p - p_u|,
    # (|e|^2 - (u.e)^2) / (2 L), has a spread of at most sigma_p^2 / L; it keeps P0 positive
    # definite and stops the filter from trusting a linearised L-p relation the data do not obey
    P[:, LR, LR] += 1e-6 * sigma_p_m**2 + (sigma_p_m**2 / L) ** 2
    return x, P
