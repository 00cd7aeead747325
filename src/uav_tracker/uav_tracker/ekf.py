"""One EKF per target, Eqs. (10)-(12), batched over targets (Beard and McLain's geolocation filter).

State of target i: ``x_i = [x_n, x_e, v_n, v_e, L]`` (Eq. (10)): ground position and velocity
in NED and the slant range L from the UAV.  Each frame every track is predicted (11); tracks
with a detection are updated (12).

Resolutions of the paper (DESIGN.md):

* The measurement of Eq. (12) is the UAV's GPS position, with
  ``h(x) = p_target - L l^i`` where ``l^i = R_b^i R_g^b R_c^g l^c`` is the measured unit line of
  sight and ``p_target = [x_n, x_e, 0]`` (flat ground); ``H = dh/dx`` is its Jacobian with
  respect to ``[x_n, x_e, v_n, v_e, L]``.
* ``L_dot = (p_t - p_u) . (v_t - v_u) / L`` (Beard and McLain Eq. 13.19).
* R comes from the noise model: GPS white noise plus the line-of-sight angle errors scaled by
  the slant range (attitude, gimbal encoder and pixel noise, linearised), the range to flat
  ground along the measured line of sight (not the estimated L).  These are white in the
  simulation (drawn afresh every frame), so R describes them.
* The slow Gauss-Markov GPS error ``b`` is not white.  With ``EkfConfig.gps_bias_sigma_ned_m``
  set it is carried as Schmidt-Kalman *consider* states (:mod:`uav_tracker.consider`): not
  estimated, but its covariance ``P_bb`` and each track's cross covariance ``P_xb`` (n, 5, 3)
  are propagated and used in the gain and the Joseph update, so P is the honest error
  covariance.  The tracker then measures the ground point (the measured line of sight cut with
  the ground, Jacobians at the predicted line of sight) and derives L from the geometry instead
  of carrying it as a free state (docs/consistent-filter.md); the range entries of x and P keep
  their meaning for the planners.  Without it (the paper's EKF, e.g. the ``ideal`` scenario) the
  drift is a common bias of all tracks that P does not describe.
* The covariance update uses the Joseph form (stays symmetric positive definite).

The measurement model and R live in :mod:`uav_tracker.measurement`; the bank of every target's
filter that applies these steps, :class:`uav_tracker.track_bank.TrackBank`, in
:mod:`uav_tracker.track_bank`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.states import (
    LR,
    STATE_DIM,
    VE,
    VN,
    XE,
    XN,
    NavState,
)
from uav_tracker.consider import (
    KIN,
    GroundTerms,
    Innovation,
    chi2_3_gate_as_2,
    ground_innovation,
    ground_point_update_terms,
    ground_terms,
    predict_cross,
    predicted_los,
    range_from_geometry,
)
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import (  # dwg_mpc and the tests import these from here too
    attitude_covariance,
    euler_error_axes,
    measurement_covariance_of,
    measurement_model,
)

FloatArray = NDArray[np.float64]
_I5 = np.eye(STATE_DIM)
SMALL_BATCH = 16
#: The least slant range a track may have, m (Eq. (10) divides by L; a guard no consistent run reaches).
MIN_RANGE_M = 1.0


def state_derivative(x: FloatArray, p_uav_ned_m: FloatArray, v_uav_ned_mps: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. (10): ``y(x, u) = [v_n, v_e, 0, 0, L_dot]`` and its Jacobian ``A = dy/dx``.

    Args:
        x: states, shape (n, 5).
        p_uav_ned_m, v_uav_ned_mps: the UAV's position and velocity, shape (3,).

    Returns:
        ``(y, A)`` with shapes (n, 5) and (n, 5, 5).
    """
    n = x.shape[0]
    y, a = _range_rate(x, p_uav_ned_m, v_uav_ned_mps)
    A = np.zeros((n, STATE_DIM, STATE_DIM))
    A[:, XN, VN] = 1.0
    A[:, XE, VE] = 1.0
    A[:, LR] = a
    return y, A


def _range_rate(x: FloatArray, p_uav_ned_m: FloatArray, v_uav_ned_mps: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``y`` of Eq. (10) and the one dense row of its Jacobian, ``dL_dot/dx`` (n, 5).

    ``L_dot = (p_t - p_u) . (v_t - v_u) / L`` with ``p_t = [x_n, x_e, 0]``, ``v_t = [v_n, v_e, 0]``:
    ``dL_dot/d[x_n, x_e, v_n, v_e, L] = [w_n, w_e, d_n, d_e, -L_dot] / L``.
    """
    # row = [d_n, d_e, w_n, w_e] with d = p_t - p_u, w = v_t - v_u (horizontal); the UAV's
    # position and velocity are (3,) or one per track (n, 3)
    dw = x[:, :4] - np.concatenate([p_uav_ned_m[..., :2], v_uav_ned_mps[..., :2]], axis=-1)
    L = x[:, LR]
    L_dot = (dw[:, 0] * dw[:, 2] + dw[:, 1] * dw[:, 3] + p_uav_ned_m[..., 2] * v_uav_ned_mps[..., 2]) / L
    a = np.empty_like(x)
    a[:, :2] = dw[:, 2:]
    a[:, 2:4] = dw[:, :2]
    a[:, LR] = -L_dot
    a /= L[:, None]
    y = np.zeros_like(x)
    y[:, :2] = x[:, VN:VE + 1]
    y[:, LR] = L_dot
    return y, a


def _apply_A(a: FloatArray, M: FloatArray) -> FloatArray:
    """``A M`` for the Jacobian of Eq. (10): rows ``v_n, v_e`` of M, zeros, and ``a M`` (n, 5, 5)."""
    AM = np.zeros_like(M)
    AM[:, :2] = M[:, VN:VE + 1]
    AM[:, LR] = (a[:, None, :] @ M)[:, 0]
    return AM


def predict(x: FloatArray, P: FloatArray, dt_s: float, p_uav_ned_m: FloatArray, v_uav_ned_mps: FloatArray,
            Q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. (11), batched: ``x <- x + Ts y(x, u)``, ``P <- F P F^T + Ts Q`` with ``F = I + Ts A``.

    Eq. (11) prints ``P + Ts (A P + P A^T + Q)``, the first-order Euler step of the covariance
    ODE.  ``F P F^T + Ts Q`` equals it to first order in Ts (it adds ``Ts^2 A P A^T``) and, unlike
    it, keeps P positive semidefinite: the literal form loses definiteness when P is nearly
    singular, which the range state makes it (L is almost a function of the position), and
    seen here within a few 100 s runs.  The UAV's position and velocity ``u`` are those at the end
    of the interval (the navigation solution of the frame being predicted to), as a tracker node
    has them.  ``A`` (:func:`state_derivative`) has two unit entries and
    one dense row, so ``A M`` is formed from rows of M rather than by full 5x5 products.
    """
    y, a = _range_rate(x, p_uav_ned_m, v_uav_ned_mps)
    FP = _apply_A(a, P)
    FP *= dt_s
    FP += P
    FPFt = _apply_A(a, FP.swapaxes(-1, -2)).swapaxes(-1, -2)
    FPFt *= dt_s
    FPFt += FP
    FPFt += dt_s * Q
    FPFt += FPFt.swapaxes(-1, -2)
    FPFt *= 0.5
    y *= dt_s
    y += x
    return y, FPFt


def predict_kinematics(x: FloatArray, P: FloatArray, dt_s: float, Q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. (11) (:func:`predict`) of the position and velocity entries alone; the range entries are left as they were.

    For a filter whose range is derived from the geometry after the frame's updates (the consider
    bias: :func:`~uav_tracker.consider.range_from_geometry` writes every range entry of ``x``
    and ``P``).  No position or velocity entry of :func:`predict` reads a range entry or the
    range rate (A's position rows are unit entries on the velocity, its velocity rows zeros),
    and each is computed here with :func:`predict`'s operations in its order (the zero rows of
    ``A`` included: ``0 + P``), so they are :func:`predict`'s to the bit (test_ekf checks it:
    a change to :func:`predict` must be made here too).

    Returns:
        New ``(x, P)`` (the inputs are not changed).
    """
    # each ``v dt + p`` computed into its place (out=: no temporary, no copy back)
    x_new = x.copy()
    pos = x_new[:, XN:XE + 1]
    np.add(np.multiply(x[:, VN:VE + 1], dt_s, out=pos), x[:, XN:XE + 1], out=pos)
    x_new[:, VN:VE + 1] += 0.0
    FP = P[:, KIN, KIN] + 0.0  # F P = P + dt A P: the position rows gain dt times the velocity rows
    pos = FP[:, XN:XE + 1]
    np.add(np.multiply(P[:, VN:VE + 1, KIN], dt_s, out=pos), P[:, XN:XE + 1, KIN], out=pos)
    FPFt = FP + 0.0  # (F P) F^T: the same on the columns
    pos = FPFt[:, :, XN:XE + 1]
    np.add(np.multiply(FP[:, :, VN:VE + 1], dt_s, out=pos), FP[:, :, XN:XE + 1], out=pos)
    FPFt += (dt_s * Q)[KIN, KIN]
    FPFt += FPFt.swapaxes(-1, -2)
    FPFt *= 0.5
    P_new = P.copy()
    P_new[:, KIN, KIN] = FPFt
    return x_new, P_new


def inv_sym3(S: FloatArray) -> FloatArray:
    """Inverse of symmetric positive definite 3x3 matrices, batched, by the adjugate.

    Several times faster than ``np.linalg.inv`` on large (n, 3, 3) stacks, and exact to rounding
    for the well-conditioned innovation covariances of Eq. (12) (R has a positive floor); small
    stacks, where numpy's per-call overhead dominates, go to its LAPACK call
    (:func:`uav_msgs_py.geometry.linalg.inv`).
    """
    if S.shape[0] <= SMALL_BATCH:
        return linalg.inv(S)
    a, b, c = S[:, 0, 0], S[:, 0, 1], S[:, 0, 2]
    d, e, f = S[:, 1, 1], S[:, 1, 2], S[:, 2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    out = np.empty_like(S)
    out[:, 0, 0] = A
    out[:, 0, 1] = out[:, 1, 0] = B
    out[:, 0, 2] = out[:, 2, 0] = C
    out[:, 1, 1] = a * f - c * c
    out[:, 1, 2] = out[:, 2, 1] = b * c - a * e
    out[:, 2, 2] = a * d - b * b
    out /= det[:, None, None]
    return out


def joseph_update(x: FloatArray, P: FloatArray, z: FloatArray, h: FloatArray, H: FloatArray,
                  R: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. (12) with the Joseph-form covariance, batched, for any measurement Jacobian H.

    ``C = P H^T (R + H P H^T)^-1``, ``x <- x + C (z - h)``,
    ``P <- (I - C H) P (I - C H)^T + C R C^T`` (algebraically Eq. (12)'s ``(I - C H) P`` for the
    optimal gain, but symmetric positive definite by construction).
    """
    PHt = P @ H.swapaxes(-1, -2)
    return _joseph(x, P, z - h, PHt, H @ PHt + R, H=H, R=R)


def _joseph(x: FloatArray, P: FloatArray, innovation: FloatArray, PHt: FloatArray, S: FloatArray,
            H: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    C = PHt @ inv_sym3(S)
    x_new = x + (C @ innovation[:, :, None])[:, :, 0]
    IKH = _I5 - C @ H
    P_new = IKH @ P @ IKH.swapaxes(-1, -2)
    P_new += C @ R @ C.swapaxes(-1, -2)
    P_new += P_new.swapaxes(-1, -2)
    P_new *= 0.5
    return x_new, P_new


def _times_Ht(M: FloatArray, los_ned: FloatArray) -> FloatArray:
    """``M H^T`` for the geolocation H (see :func:`geolocation_update`): columns of M, (m, k, 3)."""
    MHt = -M[:, :, LR, None] * los_ned[:, None, :]
    MHt[:, :, 0] += M[:, :, XN]
    MHt[:, :, 1] += M[:, :, XE]
    return MHt


def geolocation_update(x: FloatArray, P: FloatArray, z: FloatArray, los_ned: FloatArray,
                       R: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. (12) for the geolocation measurement, exploiting the sparsity of its H.

    ``H = [[1, 0, 0, 0, -l_n], [0, 1, 0, 0, -l_e], [0, 0, 0, 0, -l_d]]`` (see
    :func:`measurement_model`), so products with ``H^T`` are columns of the other factor.  The
    Joseph form is expanded through ``(I - C H) P = P - C (P H^T)^T``:
    ``P+ = M - (M H^T) C^T + C R C^T`` with ``M = P - C (P H^T)^T``, which is
    ``(I - C H) P (I - C H)^T + C R C^T`` exactly (no optimal-gain identity is used), with 5x3
    products instead of 5x5 ones.  Same numbers as :func:`joseph_update` with that H, to rounding.
    """
    h = -x[:, LR:LR + 1] * los_ned
    h[:, 0] += x[:, XN]
    h[:, 1] += x[:, XE]
    PHt = _times_Ht(P, los_ned)  # (m, 5, 3)
    S = _times_Ht(PHt.swapaxes(-1, -2), los_ned)  # H P H^T, (m, 3, 3)
    S += R
    C = PHt @ inv_sym3(S)
    Ct = C.swapaxes(-1, -2)
    x_new = x + (C @ (z - h)[:, :, None])[:, :, 0]
    M = P - C @ PHt.swapaxes(-1, -2)
    P_new = M - _times_Ht(M, los_ned) @ Ct
    P_new += C @ (R @ Ct)
    P_new += P_new.swapaxes(-1, -2)
    P_new *= 0.5
    return x_new, P_new


def edge_signs(x: FloatArray, half_width_m: float) -> FloatArray | None:
    """Where predictions turn back at the edges of the square ``|n|, |e| <= half_width_m``.

    Where a track is at or beyond an edge and moving outward, its velocity component changes
    sign, ``v <- D v``, and ``P <- D P D`` (``P_xb <- D P_xb``) with ``D`` the matching sign flip:
    the same rule as the simulated targets follow (a known operating area, e.g. an urban block).

    Returns:
        The diagonal of ``D`` per track, (n, 5), or None when no track turns.
    """
    outward = (np.abs(x[:, :2]) >= half_width_m) & (x[:, :2] * x[:, 2:4] > 0.0)
    if not outward.any():
        return None
    d = np.ones_like(x)
    d[:, 2:4] = np.where(outward, -1.0, 1.0)
    return d


def inflate_maneuvers(cfg: EkfConfig, x: FloatArray, P: FloatArray, P_xb: FloatArray | None, z: FloatArray,
                      los: FloatArray, R: FloatArray, terms: GroundTerms | None, P_bb: FloatArray | None = None
                      ) -> tuple[FloatArray, FloatArray | None, NDArray[np.bool_], Innovation | None]:
    """Reset the velocity covariance of rows whose innovation fails the NIS gate (see EkfConfig).

    The gate's S includes the consider bias when it is modelled (``P_xb`` and ``terms``, the
    ground point's :func:`~uav_tracker.consider.ground_terms`); a reset drops the velocity rows of
    ``P_xb`` too (cross terms dropped).  ``P_bb``: the bias covariance, when it is not the
    consider bias's steady ``cfg.gps_bias_cov`` (a team's estimated biases:
    :mod:`uav_tracker.bias_estimate`, whose ``terms`` carry the bias columns in place of ``T``).

    Returns:
        ``(P, P_xb, reset, innovation)``, ``reset`` the rows reset (m,) (the inputs are not
        changed), ``innovation`` the gate's :func:`~uav_tracker.consider.ground_innovation` when
        no row was reset (the update's own then; None otherwise or without the consider bias).
    """
    assert cfg.maneuver_nis_gate is not None
    innovation: Innovation | None = None
    gate = cfg.maneuver_nis_gate
    if P_xb is None or terms is None:
        h, H = measurement_model(x, los)
        nu = z - h
        S = H @ P @ H.swapaxes(-1, -2) + R
    else:
        nu = terms[0]
        innovation = ground_innovation(P, P_xb, terms, cfg.gps_bias_cov if P_bb is None else P_bb)
        S = innovation[3]
        gate = chi2_3_gate_as_2(gate)
    nis = (nu[:, None, :] @ linalg.solve(S, nu[:, :, None]))[:, 0, 0]
    bad = nis > gate
    if not bad.any():
        return P, P_xb, bad, innovation
    P = P.copy()
    k = np.flatnonzero(bad)
    P[k, VN:VE + 1, :] = 0.0
    P[k, :, VN:VE + 1] = 0.0
    if P_xb is not None:
        P_xb = P_xb.copy()
        P_xb[k, VN:VE + 1, :] = 0.0
    var_v = cfg.maneuver_velocity_sigma_mps**2
    P[k, VN, VN] = var_v
    P[k, VE, VE] = var_v
    grow = (nu[k, 0] ** 2 + nu[k, 1] ** 2)
    P[k, XN, XN] += grow
    P[k, XE, XE] += grow
    return P, P_xb, bad, None


def consider_rows_update(cfg: EkfConfig, x: FloatArray, P: FloatArray, P_xb: FloatArray, nav: NavState,
                         los_ned: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
                                                       NDArray[np.bool_]]:
    """Eq. (12) on the ground point with the consider bias, for rows gathered from one or more banks.

    R and the bias Jacobian at the predicted line of sight from ``nav``, the maneuver gate
    (:func:`inflate_maneuvers`) when ``cfg`` has one, then
    :func:`~uav_tracker.consider.ground_point_update_terms`.  Each row is computed on its own,
    so rows of several aircraft's banks (the same measurement) may be stacked in one call.  The
    range entries of the result are stale (:func:`~uav_tracker.consider.range_from_geometry`).

    Args:
        cfg: the noise model.
        x, P, P_xb: the rows' states (m, 5), covariances (m, 5, 5) and cross covariances with the
            measurement's GPS bias (m, 5, 3).
        nav: the measurement's navigation solution.
        los_ned: the rows' measured unit lines of sight (m, 3).

    Returns:
        ``(x+, P+, P_xb+, nis, M, reset)``: ``M = I - K H`` (m, 4, 4), ``reset`` the rows the
        maneuver gate reset (m,).
    """
    return consider_rows_update_at(cfg, x, P, P_xb, nav.p_ned_m,
                                   attitude_covariance(euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), cfg),
                                   los_ned)


def consider_rows_update_at(cfg: EkfConfig, x: FloatArray, P: FloatArray, P_xb: FloatArray, z: FloatArray,
                            sigma_att: FloatArray | None, los_ned: FloatArray
                            ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`consider_rows_update` from the navigation solution's position and attitude errors, per row if need be.

    Rows of several measurements (different aircraft's navigation solutions) are updated in
    one call with ``z`` (m, 3) and ``sigma_att`` (m, 3, 3) per row; each row's numbers are
    those of its own measurement's :func:`consider_rows_update`.

    Args:
        cfg, x, P, P_xb, los_ned: as :func:`consider_rows_update`.
        z: the navigation solution's UAV position (3,), or one per row (m, 3).
        sigma_att: :func:`~uav_tracker.measurement.attitude_covariance` of its attitude (3, 3),
            one per row (m, 3, 3), or None.

    Returns:
        As :func:`consider_rows_update`.
    """
    los_pred, L_pred = predicted_los(x, z)
    R = measurement_covariance_of(L_pred, los_pred, sigma_att, cfg)
    terms = ground_terms(x, z, los_ned, los_pred, R)
    reset = np.zeros(x.shape[0], dtype=bool)
    P_xb_gated: FloatArray | None = P_xb
    innovation: Innovation | None = None
    if cfg.maneuver_nis_gate is not None:
        P, P_xb_gated, reset, innovation = inflate_maneuvers(cfg, x, P, P_xb, z, los_ned, R, terms)
    assert P_xb_gated is not None
    x, P, P_xb, nis, M = ground_point_update_terms(x, P, P_xb_gated, terms, cfg.gps_bias_cov, innovation)
    return x, P, P_xb, nis, M, reset


def predict_rows(cfg: EkfConfig, Q: FloatArray, x: FloatArray, P: FloatArray, P_xb: FloatArray | None,
                 last_seen_s: FloatArray, t_s: float, dt: float, p: FloatArray, v: FloatArray,
                 derive_range: bool = True) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """The prediction of :meth:`uav_tracker.track_bank.TrackBank.predict_to` on rows (new arrays;
    the inputs are not changed).

    Every step is row by row (Eq. (11) with each row's UAV position and velocity, the unseen
    decay, the edge reflection, the range from the geometry), so rows of several banks stacked
    (a team's, :func:`uav_tracker.team_step.step_team`) get the numbers each bank gets alone.

    Args:
        cfg: the noise model; Q: its ``cfg.Q()``.
        x, P, P_xb: the rows' states (m, 5), covariances (m, 5, 5) and consider cross covariances
            (m, 5, 3) or None.
        last_seen_s: the rows' times of their last update (m,).
        t_s: the time predicted to; dt: the step from the rows' time (positive).
        p, v: the UAV's navigation position and velocity, (3,) or one per row (m, 3); ``v`` is read
            only where the range rows are derived (not with ``P_xb`` and ``derive_range=False``).
        derive_range: as :meth:`uav_tracker.track_bank.TrackBank.predict_to`'s; False with the
            consider bias leaves the range entries as they were (:func:`predict_kinematics`).

    Returns:
        ``(x, P, P_xb)`` at ``t_s``.
    """
    if P_xb is not None and not derive_range:  # the caller derives the range entries
        x, P = predict_kinematics(x, P, dt, Q)
    else:
        x, P = predict(x, P, dt, p, v, Q)
    if P_xb is not None:
        P_xb = predict_cross(P_xb, dt, cfg.gps_bias_decay(dt))
    # a guard, inactive in any consistent run (L >= the altitude): Eq. (10) divides by L
    np.maximum(x[:, LR], MIN_RANGE_M, out=x[:, LR])
    if cfg.unseen_velocity_decay_s is not None:
        unseen = t_s - last_seen_s > cfg.unseen_decay_after_s
        if unseen.any():
            # the transition v <- rho v of a first-order Gauss-Markov velocity, on x, P and P_xb;
            # every row is multiplied by its factor, the seen rows' 1 changing no bit (cheaper
            # than indexing the unseen rows)
            rho = np.where(unseen, math.exp(-dt / cfg.unseen_velocity_decay_s), 1.0)
            x[:, VN:VE + 1] *= rho[:, None]
            rho3 = rho[:, None, None]
            P[:, VN:VE + 1] *= rho3
            P[:, :, VN:VE + 1] *= rho3
            if P_xb is not None:
                P_xb[:, VN:VE + 1] *= rho3
    if cfg.area_half_width_m is not None:
        d = edge_signs(x, cfg.area_half_width_m)
        if d is not None:
            x, P = x * d, P * d[:, :, None] * d[:, None, :]
            if P_xb is not None:
                P_xb = P_xb * d[:, :, None]
    if P_xb is not None and derive_range:
        range_from_geometry(x, P, P_xb, p, cfg.gps_bias_cov)
    return x, P, P_xb
