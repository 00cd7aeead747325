"""The GPS Gauss-Markov error as Schmidt-Kalman consider states, on the ground-point measurement.

Used by :class:`uav_tracker.track_bank.TrackBank` when ``EkfConfig.gps_bias_sigma_ned_m`` is set
(docs/consistent-filter.md has the derivation).

The GPS error per axis is ``b_{k+1} = a b_k + w_k``, ``a = exp(-T/tau)``, ``w ~ N(0, sigma_w^2)``
at the fix period T; its steady variance is ``sigma_b^2 = sigma_w^2 / (1 - a^2)``
(:func:`gauss_markov_steady_sigma`).  The bias is not estimated: its estimate stays 0, its error
is ``e_b = -b``, and each track carries the cross covariance ``P_xb = cov(e_x, e_b)`` (n, 5, 3);
``P_bb`` is the steady diagonal.

**The range is not a free state here.**  On flat ground the slant range is a function of the
target position and the UAV position, ``L = |[x_n, x_e, 0] - p_u|``.  Eq. (10) carries it as a
state of its own, and the measurement ``z = p_t - L l + b + v`` pins ``p_t - L l`` only up to the
bias; with the down bias (steady sigma several times the lateral one) the redundant range and the
position then slide together along the line of sight.  So with the consider bias the tracker
measures the **ground point** instead: the measured line of sight from the measured UAV position
cut with the ground plane,

    g = z_ne + rho (-z_d),   rho = l_ne / l_d,   g = p_t + T (b + v + L dl),   T = [I_2, -rho],

where ``dl`` is the line-of-sight error; ``T`` is the projection along the line of sight onto the
ground (``T l = 0``), so ``L`` drops out of the measurement, its Jacobian is ``H = [I_2, 0]`` and
the bias enters with ``H_b = T`` (the down bias through the altitude: ``-rho b_d``).  The range
entries of the state and of ``P`` become derived quantities (:func:`range_from_geometry`): what
the planners read keeps its meaning and shape.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.states import LR, VE, VN, XE, XN

FloatArray = NDArray[np.float64]
#: The rows of the state the consider filter estimates: position and velocity (L is derived).
KIN = slice(XN, VE + 1)
#: ``(nu, H, T, T R T^T)`` of a ground-point measurement (:func:`ground_terms`).
GroundTerms = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
#: ``(P_xz, P_xb H_b^T, H_b P_bb H_b^T + R, S)`` of an update (:func:`consider_innovation`).
Innovation = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
_I4 = np.eye(4)
_I4.flags.writeable = False


def gauss_markov_steady_sigma(driving_sigma: float, period_s: float, tau_s: float) -> float:
    """Steady sigma of ``b_{k+1} = exp(-T/tau) b_k + w``, ``w ~ N(0, sigma_w^2)``: ``sigma_w / sqrt(1 - a^2)``.

    Args:
        driving_sigma: sigma of the driving step ``w``.
        period_s: the step period T, s.
        tau_s: the time constant, s (positive).

    Returns:
        The stationary standard deviation.
    """
    a = math.exp(-period_s / tau_s)
    return driving_sigma / math.sqrt(max(1.0 - a * a, 1e-300))


def consider_innovation(P: FloatArray, P_xb: FloatArray, H: FloatArray, H_b: FloatArray, R: FloatArray,
                        P_bb: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The innovation's terms for ``z = h(x) + H_b b + v`` with the bias considered (see :func:`consider_update`).

    Returns:
        ``(P_xz, P_xb H_b^T, H_b P_bb H_b^T + R, S)``.
    """
    Ht, Hbt = H.swapaxes(-1, -2), H_b.swapaxes(-1, -2)
    PxbHbt = P_xb @ Hbt
    P_xz = P @ Ht + PxbHbt
    HPxbHbt = H @ PxbHbt
    Rb = H_b @ P_bb @ Hbt + R
    S = H @ P @ Ht + HPxbHbt + HPxbHbt.swapaxes(-1, -2) + Rb
    return P_xz, PxbHbt, Rb, S


def consider_update(x: FloatArray, P: FloatArray, P_xb: FloatArray, nu: FloatArray, H: FloatArray,
                    H_b: FloatArray, R: FloatArray, P_bb: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A Schmidt-Kalman update for ``z = h(x) + H_b b + v``: the bias ``b`` is considered, not estimated.

    With ``e_b = -b`` and ``P_xb = cov(e_x, e_b)``: ``P_xz = P H^T + P_xb H_b^T``,
    ``S = H P H^T + H P_xb H_b^T + H_b P_xb^T H^T + H_b P_bb H_b^T + R``, ``K = P_xz S^-1``.  The
    Joseph form of the augmented state ``[x; b]`` with ``H_a = [H, H_b]`` and gain ``K_a = [K; 0]``
    (valid for any gain) has, with ``M = I - K H``, the blocks
    ``P+ = M P M^T - M P_xb H_b^T K^T - K H_b P_xb^T M^T + K (H_b P_bb H_b^T + R) K^T``,
    ``P_xb+ = M P_xb - K H_b P_bb`` and ``P_bb+ = P_bb``.

    Args:
        x, P, P_xb: states (m, s), covariances (m, s, s), cross covariances with b (m, s, 3).
        nu: innovations ``z - h(x)`` (m, k).
        H: measurement Jacobians (m, k, s).
        H_b: how the bias enters the measurement (m, k, 3).
        R: white measurement covariances (m, k, k).
        P_bb: the bias covariance (3, 3).

    Returns:
        ``(x+, P+, P_xb+, nis)`` with the normalised innovation squared per row (m,).
    """
    return _consider_update(x, P, P_xb, nu, H, H_b, R, P_bb)[:4]


def _consider_update(x: FloatArray, P: FloatArray, P_xb: FloatArray, nu: FloatArray, H: FloatArray,
                     H_b: FloatArray, R: FloatArray, P_bb: FloatArray, innovation: Innovation | None = None
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`consider_update`, and ``M = I - K H`` of the update (m, s, s) last; ``innovation``:
    :func:`consider_innovation` of these arguments, when the caller has it already."""
    P_xz, PxbHbt, Rb, S = consider_innovation(P, P_xb, H, H_b, R, P_bb) if innovation is None else innovation
    Sinv = linalg.inv(S)
    K = P_xz @ Sinv
    Kt = K.swapaxes(-1, -2)
    x_new = x + (K @ nu[:, :, None])[:, :, 0]
    M = (_I4 if x.shape[1] == 4 else np.eye(x.shape[1])) - K @ H
    MPxbHbtKt = M @ PxbHbt @ Kt
    P_new = M @ P @ M.swapaxes(-1, -2)
    P_new -= MPxbHbtKt
    P_new -= MPxbHbtKt.swapaxes(-1, -2)
    P_new += K @ Rb @ Kt
    P_new += P_new.swapaxes(-1, -2)
    P_new *= 0.5
    P_xb_new = M @ P_xb - K @ H_b @ P_bb
    return x_new, P_new, P_xb_new, bilinear_form(nu, Sinv, nu), M


def bilinear_form(v: FloatArray, A: FloatArray, w: FloatArray) -> FloatArray:
    """``v^T A w`` per row, its terms ``(v_i A_ij) w_j`` added one by one (i, then j) whatever the row count.

    ``np.einsum`` adds the same terms in another order for one row than for several (this order
    is its order for several rows on this machine), so a row's result would depend on the rows
    stacked with it; this sum does not.

    Args:
        v: vectors (m, k).
        A: matrices (m, k, l), or one for every row (k, l).
        w: vectors (m, l).

    Returns:
        (m,).
    """
    terms = v[:, :, None] * A * w[:, None, :]
    # a running sum is added strictly in order (each partial sum from the one before): the last
    # one is ((v_0 A_00) w_0 + (v_0 A_01) w_1) + ..., term by term
    out: FloatArray = np.add.accumulate(terms.reshape(terms.shape[0], -1), axis=1)[:, -1]
    return out


def ground_projection(los_ned: FloatArray) -> FloatArray:
    """``T = [I_2, -l_ne / l_d]`` (m, 2, 3): a NED error of the measured point, carried along the
    line of sight onto the ground plane (``T l = 0``).
    """
    T = np.zeros((los_ned.shape[0], 2, 3))
    T[:, 0, 0] = 1.0
    T[:, 1, 1] = 1.0
    T[:, :, 2] = -los_ned[:, :2] / los_ned[:, 2:3]
    return T


def ground_point_update(x: FloatArray, P: FloatArray, P_xb: FloatArray, z_uav_ned_m: FloatArray,
                        los_ned: FloatArray, los_pred_ned: FloatArray, R: FloatArray,
                        P_bb: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Eq. (12) on the ground point, with the consider bias: the position and velocity rows.

    ``g = z_ne - z_d l_ne / l_d`` (the measured line of sight from the measured UAV position, cut
    with the ground) measures ``[x_n, x_e]`` with ``H = [I_2, 0]``, the white error ``T v`` of
    covariance ``T R T^T`` (``R`` the 3-D covariance of :func:`uav_tracker.ekf.measurement_covariance`)
    and the bias through ``H_b = T`` (:func:`ground_projection`).  ``T`` is taken at the
    *predicted* line of sight, from the measured UAV position to the estimate: at the measured one
    it would carry the measurement's own angle noise, and a gain that depends on the noise it
    multiplies is biased (with the down bias considered, ``T P_bb T^T`` is a large part of the
    innovation covariance, and the estimate slides toward the UAV).  The range rows of the result
    are stale: :func:`range_from_geometry` sets them.

    Args:
        x, P, P_xb: states (m, 5), covariances (m, 5, 5), cross covariances (m, 5, 3).
        z_uav_ned_m: the navigation solution's UAV position (3,).
        los_ned: measured unit lines of sight (m, 3), pointing below the horizon.
        los_pred_ned: predicted unit lines of sight (m, 3) (:func:`predicted_los`).
        R: the white 3-D measurement covariances (m, 3, 3), at the predicted line of sight.
        P_bb: the bias covariance (3, 3).

    Returns:
        ``(x+, P+, P_xb+, nis)``; the NIS has 2 degrees of freedom.
    """
    terms = ground_terms(x, z_uav_ned_m, los_ned, los_pred_ned, R)
    return ground_point_update_terms(x, P, P_xb, terms, P_bb)[:4]


def ground_point_update_terms(x: FloatArray, P: FloatArray, P_xb: FloatArray, terms: GroundTerms,
                              P_bb: FloatArray, innovation: Innovation | None = None
                              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`ground_point_update` from its measurement's terms (:func:`ground_terms`), and its gain.

    Args:
        x, P, P_xb: as :func:`ground_point_update`.
        terms: ``(nu, H, T, T R T^T)`` of the measurement (:func:`ground_terms`).
        P_bb: the bias covariance (3, 3).
        innovation: :func:`ground_innovation` of the same arguments, when the caller has it (the
            maneuver gate's, when it reset no row); None computes it.

    Returns:
        ``(x+, P+, P_xb+, nis, M)`` with ``M = I - K H`` (m, 4, 4) over the position and velocity
        rows (what the update applies to any other cross covariance of those rows).
    """
    nu, H, T, R_g = terms
    if innovation is None:
        innovation = ground_innovation(P, P_xb, terms, P_bb)
    x_new, P_new, P_xb_new = x.copy(), P.copy(), P_xb.copy()
    x_new[:, KIN], P_new[:, KIN, KIN], P_xb_new[:, KIN], nis, M = _consider_update(
        x[:, KIN], P[:, KIN, KIN], P_xb[:, KIN], nu, H, T, R_g, P_bb, innovation)
    return x_new, P_new, P_xb_new, nis, M


def ground_point_innovation(x: FloatArray, P: FloatArray, P_xb: FloatArray, z_uav_ned_m: FloatArray,
                            los_ned: FloatArray, los_pred_ned: FloatArray, R: FloatArray,
                            P_bb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The ground point's innovation ``g - [x_n, x_e]`` (m, 2) and its covariance S (m, 2, 2), bias included.

    The arguments are those of :func:`ground_point_update`.
    """
    return ground_innovation_terms(P, P_xb, ground_terms(x, z_uav_ned_m, los_ned, los_pred_ned, R), P_bb)


def ground_innovation_terms(P: FloatArray, P_xb: FloatArray, terms: GroundTerms,
                            P_bb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`ground_point_innovation` from the measurement's terms (:func:`ground_terms`)."""
    return terms[0], ground_innovation(P, P_xb, terms, P_bb)[3]


def ground_innovation(P: FloatArray, P_xb: FloatArray, terms: GroundTerms, P_bb: FloatArray) -> Innovation:
    """:func:`consider_innovation` of the ground-point update of ``P``, ``P_xb`` (position and velocity rows).

    ``H = [I_2, 0]``: ``P H^T`` is P's position columns and ``H P H^T`` its position block,
    taken as slices; each entry of those products is ``P_ik 1`` plus exact zeros, the same
    number for a finite P (the only kind a track holds).  A non-finite entry elsewhere in a row
    (a broken filter) no longer spreads into ``S`` as the product's ``0 * inf`` did.
    """
    _, _, T, R_g = terms
    Pk = P[:, KIN, KIN]
    PxbHbt = P_xb[:, KIN] @ T.swapaxes(-1, -2)
    HPxbHbt = PxbHbt[:, XN:XE + 1]
    Rb = T @ P_bb @ T.swapaxes(-1, -2) + R_g
    S = Pk[:, XN:XE + 1, XN:XE + 1] + HPxbHbt + HPxbHbt.swapaxes(-1, -2) + Rb
    return Pk[:, :, XN:XE + 1] + PxbHbt, PxbHbt, Rb, S


def ground_terms(x: FloatArray, z_uav_ned_m: FloatArray, los_ned: FloatArray, los_pred_ned: FloatArray,
                 R: FloatArray) -> GroundTerms:
    """``(nu, H, T, T R T^T)`` of the ground-point measurement (see :func:`ground_point_update`).

    ``z_uav_ned_m`` is the navigation solution's UAV position (3,), or one per row (m, 3).

    They depend on the state through the position only, so the maneuver gate's innovation and
    the update that follows it share them.
    """
    g = z_uav_ned_m[..., :2] - (z_uav_ned_m[..., 2:3] / los_ned[:, 2:3]) * los_ned[:, :2]
    T = ground_projection(los_pred_ned)
    return g - x[:, :2], _ground_H(x.shape[0]), T, T @ R @ T.swapaxes(-1, -2)


@functools.lru_cache(maxsize=64)
def _ground_H(m: int) -> FloatArray:
    """The ground point's ``H = [I_2, 0]`` over the position and velocity rows, (m, 2, 4), read-only."""
    H = np.zeros((m, 2, 4))
    H[:, 0, XN] = 1.0
    H[:, 1, XE] = 1.0
    H.flags.writeable = False
    return H


def predicted_los(x: FloatArray, z_uav_ned_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The unit line of sight from the measured UAV position to each estimate on the ground, and its length.

    Args:
        x: states (n, 5).
        z_uav_ned_m: the navigation solution's UAV position (3,), or one per state (n, 3).

    Returns:
        ``(u, L)``, shapes (n, 3) and (n,).
    """
    u = np.empty((x.shape[0], 3))
    np.subtract(x[:, :2], z_uav_ned_m[..., :2], out=u[:, :2])
    np.negative(z_uav_ned_m[..., 2], out=u[:, 2])
    L = np.sqrt(np.add.reduce(u * u, axis=1))  # np.linalg.norm(u, axis=1)'s sum, without its wrapper
    u /= L[:, None]
    return u, L


def predict_cross(P_xb: FloatArray, dt_s: float, decay: float) -> FloatArray:
    """``P_xb' = F P_xb a`` over the constant-velocity step (position and velocity rows; L stale).

    The prediction of the position and velocity does not use the UAV position, so the bias
    enters it only through its own decay ``b' = a b + w`` (``a = exp(-dt / tau)``, ``P_bb`` steady).
    """
    out = P_xb.copy()
    pos = out[:, XN:XE + 1]
    np.add(pos, dt_s * P_xb[:, VN:VE + 1], out=pos)
    out *= decay
    return out


def range_from_geometry(x: FloatArray, P: FloatArray, P_xb: FloatArray, z_uav_ned_m: FloatArray,
                        P_bb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Set the range entries from the flat-ground geometry, in place: ``L = |[x_n, x_e, 0] - z_uav|``.

    The range is computed from the *measured* UAV position ``z = p_u + b``, so its error is
    ``e_L = u_ne^T e_p + u^T e_b`` (``u`` the unit vector from the UAV to the target): the range
    row of ``P`` is ``J P + u^T P_xb^T`` with ``J = [u_n, u_e, 0, 0]``, its variance
    ``J P J^T + 2 J P_xb u + u^T P_bb u``, and ``P_xb[L] = J P_xb + u^T P_bb``.  The variance adds
    ``(tr P_pos / (2 L))^2``, the spread of the second-order term of ``|p - p_u|``, which keeps
    ``P`` positive definite.

    Args:
        x, P, P_xb: states (n, 5), covariances (n, 5, 5), cross covariances (n, 5, 3); changed.
        z_uav_ned_m: the navigation solution's UAV position (3,), or one per state (n, 3).
        P_bb: the bias covariance (3, 3).

    Returns:
        ``(u, L)`` of :func:`predicted_los`, the geometry the range was derived from.
    """
    u, L = predicted_los(x, z_uav_ned_m)
    if x.shape[0] == 0:
        return u, L
    x[:, LR] = L
    # the products are written out (few rows: numpy's per-call cost is what counts), each sum in
    # one order for any number of rows (that of np.einsum on several rows on this machine); the
    # einsum with the one P_bb for every row adds in the same order for one row as for several
    Pxb = P_xb[:, KIN]
    row = horizontal_dot(u, P[:, XN:XE + 1, KIN])
    row += (Pxb[:, :, 0] * u[:, 0:1] + Pxb[:, :, 2] * u[:, 2:3]) + Pxb[:, :, 1] * u[:, 1:2]
    var = (row[:, 0] * u[:, 0] + row[:, 1] * u[:, 1] + bilinear_form(u[:, :2], P_xb[:, XN:XE + 1], u)
           + np.einsum("nk,kj,nj->n", u, P_bb, u))
    var += (0.5 * (P[:, XN, XN] + P[:, XE, XE]) / L) ** 2
    P[:, LR, KIN] = row
    P[:, KIN, LR] = row
    P[:, LR, LR] = var
    np.add(horizontal_dot(u, P_xb[:, XN:XE + 1]), u @ P_bb, out=P_xb[:, LR])
    return u, L


def horizontal_dot(u: FloatArray, M: FloatArray) -> FloatArray:
    """``u_n M_n + u_e M_e`` per track: the horizontal part of ``u`` times the position rows of M.

    Args:
        u: vectors whose first two entries are used (n, >= 2).
        M: the position rows (north, east) of a matrix per track (n, 2, k).

    Returns:
        (n, k).
    """
    out: FloatArray = u[:, 0:1] * M[:, 0] + u[:, 1:2] * M[:, 1]
    return out


@functools.lru_cache(maxsize=16)
def chi2_3_gate_as_2(gate_3: float) -> float:
    """The chi-square (2 dof) value with the same upper tail probability as ``gate_3`` (3 dof).

    A gate set for the 3-D measurement of Eq. (12) applies to the 2-D ground point at the same
    false-alarm rate: ``Q_3(g) = erfc(sqrt(g / 2)) + sqrt(2 g / pi) exp(-g / 2)``, ``Q_2(g) =
    exp(-g / 2)``.
    """
    tail = math.erfc(math.sqrt(gate_3 / 2.0)) + math.sqrt(2.0 * gate_3 / math.pi) * math.exp(-gate_3 / 2.0)
    return -2.0 * math.log(max(tail, 1e-300))

