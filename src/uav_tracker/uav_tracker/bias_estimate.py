"""Every aircraft's GPS bias estimated by a team's tracker, from the tracks (no landmark, no pairs).

The consider filter (:mod:`uav_tracker.consider`) carries each aircraft's Gauss-Markov GPS error
``b`` as a known spread: it keeps each track's cross covariance ``P_xb`` with it but never moves
its estimate from 0.  The error is common to every target an aircraft measures and nearly
constant over a run (``tau`` 1,100 s), so once several aircraft have measured the same targets
from different directions the tracks say where each aircraft's fixes lie; the consider filter
throws that away.  Here the biases of the whole team, ``beta = [b_0; b_1; ...]`` (3 per
aircraft), are *estimated*: a mean ``beta^`` and a covariance ``P_beta`` (3A x 3A) beside the
tracks, whose cross covariances with ``beta`` are the tracker's ``P_xb`` (own aircraft) and
``cross_bias`` (every other).

**The joint filter without the tracks' cross covariances.**  The tracks' errors are
independent of one another *given the biases*: ``e_k = A_k e_beta + n_k`` with ``n_k``
independent over targets and of ``e_beta`` (every track starts from its own cue, uncorrelated
with the biases; a measurement of target j involves only ``x_j`` and ``beta``; each target's
motion is its own).  So ``A_k = C_k P_beta^-1`` (``C_k = cov(e_k, e_beta)``) and the cross
covariance of two tracks is ``C_k P_beta^-1 C_j^T``: the Kalman filter over every track and
every bias together is exactly this filter, with each track keeping only ``x_k, P_k, C_k``.
A measurement of track j by aircraft a, ``z = H x_j + E_a beta + v`` (the ground point,
``H = [I_2, 0]``, ``E_a`` the ground projection ``T`` in a's columns), with
``nu = z - H x_j - E_a beta^`` and ``S = H P_j H^T + H C_j E_a^T + E_a C_j^T H^T + E_a P_beta E_a^T + R``:

* track j: the consider update of :func:`uav_tracker.consider.ground_point_update_terms` with
  ``H_b = E_a`` and ``P_bb = P_beta`` (its gain ``K_x`` and its ``P_xb+ = M C_j - K_x E_a P_beta``
  are those of the joint filter too: the consider gain is the optimal gain for ``x``);
* the biases (:func:`bias_gain`): ``K_b = (C_j^T H^T + P_beta E_a^T) S^-1``,
  ``beta^+ = beta^ + K_b nu``, ``P_beta+ = P_beta - K_b S K_b^T``;
* every other track k (:func:`carry_to_others`): its gain is ``A_k K_b``, so
  ``x_k += A_k (beta^+ - beta^)``, ``P_k -= A_k (K_b S K_b^T) A_k^T``, ``C_k -= A_k (K_b S K_b^T)``
  (and ``A_k`` is the same after: ``C_k+ = A_k P_beta+``).

The rows of one camera frame are applied one after another (each sees the biases and the other
tracks as the rows before left them), as the filter over all of them would with independent
noise per row.  test/test_bias_estimate.py checks every step against the Kalman filter over the
whole stacked state written out.

**Between frames** each bias decays as its Gauss-Markov model says (:meth:`TeamBias.predict`:
``beta^ <- a beta^``, ``P_beta <- a^2 P_beta + (1 - a^2) P_steady`` per aircraft block), and the
tracks' cross covariances as the consider filter predicts them (``a F C``): every track's and the
biases' marginals are exact, but the tracks' cross covariance the structure implies,
``C_k P_beta^-1 C_j^T``, falls short of the filter's ``F P_kj F^T`` by about ``F A_k Q A_j^T F^T``
per step (``Q = (1 - a^2) P_steady``, the biases' driving noise, which the structure cannot
carry).  Exact for a constant bias (``gps_bias_tau_s`` None); over a 100 s run of ``tau`` 1,100 s
the driving noise adds up to about 0.17 ``P_steady``, not small beside what the team has learnt
of the biases, and not shown to be conservative: the runs' NEES (the README, "A team of UAVs")
is the check.

**Approximations**, beside the EKF's own (Jacobians at the predicted line of sight): a miss
(negative information, the particle estimate's footprints) is cut from the sender's corrected
position (:meth:`uav_tracker.fusion.TeamTracker.nav_of`) and moves the tracks and carries their
cross covariances but does not move the biases; the detections of one frame are applied as
independent rows (they share the frame's attitude error, so ``P_beta`` may come out a little
narrow); the decisions (gimbal and path) still aim from the navigation solutions as they are;
``P_beta`` and the tracks' covariances are updated in the standard form (symmetrised), not
Joseph's; the range entries are derived from the own aircraft's corrected position with its
own block of ``P_beta`` (:func:`uav_tracker.consider.range_from_geometry`; the other biases'
cross covariances' range rows are ``J C_k`` only, without ``u^T P_beta[own, k]``: nothing reads
them); the ground point is
cut from the corrected position with the measured line of sight, its projection ``T`` taken at
the predicted one (their difference times the bias: second order).  Only a team's tracker
(:class:`uav_tracker.fusion.TeamTracker`, ``EkfConfig.estimate_gps_bias``) estimates the biases:
one aircraft alone cannot tell its horizontal bias from the targets' positions.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.states import LR, VE, VN, NavState, bits_key
from uav_tracker.consider import (
    KIN,
    ground_innovation,
    ground_point_update_terms,
    ground_terms,
    predicted_los,
)
from uav_tracker.ekf import inflate_maneuvers
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import attitude_covariance, euler_error_axes, measurement_covariance_of

FloatArray = NDArray[np.float64]


class TeamBias:
    """The estimate of every aircraft's GPS bias, ``beta^`` (3A,) and ``P_beta`` (3A, 3A).

    Args:
        n_uavs: aircraft of the team (more are added by :meth:`ensure` as they are heard).
        steady_cov: the steady covariance of one aircraft's bias (3, 3) (``EkfConfig.gps_bias_cov``).
        tau_s: the Gauss-Markov time constant, s (None: a constant bias).

    Attributes:
        mean: ``beta^``, aircraft a's bias at ``[3a, 3a + 3)``, NED m.
        cov: ``P_beta``.
    """

    def __init__(self, n_uavs: int, steady_cov: FloatArray, tau_s: float | None) -> None:
        self.steady = np.array(steady_cov, dtype=float)
        self.tau_s = tau_s
        self.mean = np.zeros(0)
        self.cov = np.zeros((0, 0))
        self.ensure(max(int(n_uavs), 1))

    @property
    def n_uavs(self) -> int:
        """Aircraft whose biases are held."""
        return self.mean.shape[0] // 3

    def ensure(self, n_uavs: int) -> None:
        """Hold at least ``n_uavs`` aircraft: a new one's bias starts at 0 with the steady
        covariance, uncorrelated with everything (nothing has measured it)."""
        extra = n_uavs - self.n_uavs
        if extra <= 0:
            return
        m = self.mean.shape[0]
        mean, cov = np.zeros(m + 3 * extra), np.zeros((m + 3 * extra, m + 3 * extra))
        mean[:m], cov[:m, :m] = self.mean, self.cov
        for a in range(self.n_uavs, n_uavs):
            cov[3 * a:3 * a + 3, 3 * a:3 * a + 3] = self.steady
        self.mean, self.cov = mean, cov

    def of(self, a: int) -> FloatArray:
        """Aircraft a's bias estimate (3,) (a view)."""
        return self.mean[3 * a:3 * a + 3]

    def cov_of(self, a: int) -> FloatArray:
        """Aircraft a's block of ``P_beta`` (3, 3) (a view)."""
        return self.cov[3 * a:3 * a + 3, 3 * a:3 * a + 3]

    def predict(self, dt_s: float) -> None:
        """``beta^ <- a beta^``, ``P_beta <- a^2 P_beta + (1 - a^2) P_steady`` per block, ``a = exp(-dt/tau)``."""
        if dt_s <= 0.0 or self.tau_s is None:
            return
        a = math.exp(-dt_s / self.tau_s)
        self.mean = a * self.mean
        cov = (a * a) * self.cov
        driven = (1.0 - a * a) * self.steady  # every block's, the same numbers
        for k in range(self.n_uavs):
            cov[3 * k:3 * k + 3, 3 * k:3 * k + 3] += driven
        self.cov = cov

    def copy(self) -> TeamBias:
        """An independent copy (the tracker's history keeps one per frame)."""
        out = TeamBias.__new__(TeamBias)
        out.steady, out.tau_s = self.steady, self.tau_s
        out.mean, out.cov = self.mean.copy(), self.cov.copy()
        return out


def bias_columns(T: FloatArray, a: int, n_uavs: int) -> FloatArray:
    """``E_a``: the ground projection ``T`` (m, 2, 3) in aircraft a's columns of the team's biases, (m, 2, 3A)."""
    E = np.zeros((T.shape[0], 2, 3 * n_uavs))
    E[:, :, 3 * a:3 * a + 3] = T
    return E


def bias_gain(C: FloatArray, E: FloatArray, P_beta: FloatArray, S: FloatArray) -> FloatArray:
    """``K_b = (C^T H^T + P_beta E^T) S^-1`` of one row's ground-point measurement, (3A, 2).

    Args:
        C: the row's cross covariance with the biases over its position and velocity (4, 3A).
        E: the bias columns of the measurement (2, 3A) (:func:`bias_columns`).
        P_beta: the biases' covariance (3A, 3A).
        S: the innovation covariance (2, 2), bias included.
    """
    PzbT = C[:2].T + P_beta @ E.T  # cov(beta - beta^, nu): H picks the position rows
    out: FloatArray = linalg.solve(S, PzbT.T).T  # (S symmetric)
    return out


def carry_to_others(x: FloatArray, P: FloatArray, C: FloatArray, P_beta: FloatArray, d_beta: FloatArray,
                    d_P_beta: FloatArray) -> None:
    """A bias update seen by tracks that were not measured, in place (position and velocity rows).

    With ``A_k = C_k P_beta^-1`` (the prior ``P_beta``): ``x_k += A_k d_beta``,
    ``P_k -= A_k dP A_k^T``, ``C_k -= A_k dP`` (module docstring).

    Args:
        x, P, C: the tracks' states (n, 5), covariances (n, 5, 5), cross covariances with the
            biases (n, 5, 3A).
        P_beta: the biases' covariance before the update (3A, 3A).
        d_beta: ``beta^+ - beta^`` (3A,).
        d_P_beta: ``P_beta - P_beta+ = K_b S K_b^T`` (3A, 3A).
    """
    n = x.shape[0]
    if n == 0:
        return
    width = P_beta.shape[0]
    # A_k^T = P_beta^-1 C_k^T for every track at once (one solve; P_beta symmetric)
    A = linalg.solve(P_beta, C[:, KIN].reshape(n * 4, width).T).T.reshape(n, 4, width)
    x[:, KIN] += A @ d_beta
    AdP = A @ d_P_beta
    P[:, KIN, KIN] -= AdP @ A.swapaxes(-1, -2)
    C[:, KIN] -= AdP
    Pk = P[:, KIN, KIN]
    P[:, KIN, KIN] = 0.5 * (Pk + Pk.swapaxes(-1, -2))


def estimated_rows_update(cfg: EkfConfig, x: FloatArray, P: FloatArray, C: FloatArray, bias: TeamBias, sender: int,
                          nav: NavState, rows: NDArray[np.intp], los_ned: FloatArray
                          ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Aircraft ``sender``'s detections of ``rows`` applied with every bias estimated, in place.

    Row by row (module docstring): the ground point cut from the sender's corrected position
    ``p - b^_sender``; the maneuver gate on the innovation with the estimated biases' covariance
    (:func:`~uav_tracker.ekf.inflate_maneuvers`, whose innovation the update takes when it reset
    nothing); the biases' update (:func:`bias_gain`), carried to every other track
    (:func:`carry_to_others`); the row's own update
    (:func:`~uav_tracker.consider.ground_point_update_terms` with ``H_b = E_a``, ``P_bb = P_beta``).
    The range entries are neither read nor written (stale, derived after the frame) but for a
    reset row's velocity entries, zeroed with its velocity rows and columns.

    Args:
        cfg: the bank's filter configuration (with the consider GPS bias).
        x, P, C: every track's state (n, 5), covariance (n, 5, 5) and cross covariance with the
            team's biases (n, 5, 3A), changed in place.
        bias: the team's biases (``bias.n_uavs`` > ``sender``), changed in place.
        sender: the team index of the aircraft whose camera measured.
        nav: its navigation solution of the frame.
        rows: the measured tracks (m,), each once; los_ned: their measured lines of sight (m, 3).

    Returns:
        ``(nis, reset)`` per row (m,), as the bank's update notes them.
    """
    sigma_att = attitude_covariance(euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), cfg)
    nis, reset = np.zeros(rows.shape[0]), np.zeros(rows.shape[0], dtype=bool)
    everyone = np.arange(x.shape[0])
    for i, j in enumerate(rows.tolist()):
        z = nav.p_ned_m - bias.of(sender)
        xj, Pj, Cj = x[j:j + 1], P[j:j + 1], C[j:j + 1]
        los_pred, L_pred = predicted_los(xj, z)
        R = measurement_covariance_of(L_pred, los_pred, sigma_att, cfg)
        nu, H, T, R_g = ground_terms(xj, z, los_ned[i:i + 1], los_pred, R)
        terms = (nu, H, bias_columns(T, sender, bias.n_uavs), R_g)
        innovation = None
        if cfg.maneuver_nis_gate is not None:  # its innovation is the update's when it resets nothing
            Pj, Cj_gated, bad, innovation = inflate_maneuvers(cfg, xj, Pj, Cj, z, los_ned[i:i + 1], R, terms,
                                                              bias.cov)
            assert Cj_gated is not None
            Cj, reset[i] = Cj_gated, bool(bad[0])
        if innovation is None:
            innovation = ground_innovation(Pj, Cj, terms, bias.cov)
        S = innovation[3][0]
        K_b = bias_gain(Cj[0, KIN], terms[2][0], bias.cov, S)
        d_beta, d_P = K_b @ nu[0], K_b @ S @ K_b.T
        others = everyone[everyone != j]
        xo, Po, Co = x[others], P[others], C[others]
        carry_to_others(xo, Po, Co, bias.cov, d_beta, d_P)
        x[others], P[others], C[others] = xo, Po, Co
        x1, P1, C1, nis_j, _ = ground_point_update_terms(xj, Pj, Cj, terms, bias.cov, innovation)
        x[j], P[j], C[j], nis[i] = x1[0], P1[0], C1[0], nis_j[0]
        bias.mean = bias.mean + d_beta
        cov = bias.cov - d_P
        bias.cov = 0.5 * (cov + cov.T)
    return nis, reset


def _kin_inputs(x: FloatArray, P: FloatArray, C: FloatArray, bias: TeamBias, rows: NDArray[np.intp],
                los_ned: FloatArray) -> tuple[object, ...]:
    """The bits :func:`estimated_rows_update` reads besides its configuration, sender and navigation
    solution: the tracks' position and velocity block, the biases, the rows and their lines of sight
    (each array's :func:`~uav_msgs_py.geometry.states.bits_key`)."""
    arrays = (x[:, KIN], P[:, KIN, KIN], C[:, KIN], bias.mean, bias.cov, rows, los_ned)
    return tuple(bits_key(a) for a in arrays)


class SharedUpdates:
    """One :func:`~uav_tracker.team_step.step_team` call's :func:`estimated_rows_update` of every measurement, for the trackers that apply it alike.

    Over a perfect link the team's trackers apply the same measurements in the same order to the
    same position and velocity estimates and biases (the range entries, anchored on each own
    aircraft, differ, but the update neither reads them nor writes them but for a reset row's
    velocity entries, which it sets to 0): the same numbers, once per tracker.  :meth:`update`
    computes an update once and hands its result to every later call whose inputs are the same
    (to the bit: the tracks' position and velocity block, the team's biases, the rows, the lines
    of sight; equal: the configuration and the sender; the same object: the navigation solution):
    a tracker's numbers are always those it would have computed itself.  One per
    :func:`~uav_tracker.team_step.step_team` call (it keeps what it computed; the history replays
    of that call's trackers go through it too).
    """

    def __init__(self) -> None:
        self._done: list[tuple[EkfConfig, int, NavState, tuple[object, ...], tuple[FloatArray, ...],
                               NDArray[np.bool_]]] = []

    @property
    def computed(self) -> int:
        """How many updates it computed (the others were written from them)."""
        return len(self._done)

    def update(self, cfg: EkfConfig, x: FloatArray, P: FloatArray, C: FloatArray, bias: TeamBias, sender: int,
               nav: NavState, rows: NDArray[np.intp], los_ned: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:func:`estimated_rows_update` of these arguments (in place, the same returns), computed
        or, when an earlier call read the same inputs, that call's result written."""
        key = _kin_inputs(x, P, C, bias, rows, los_ned)
        for cfg_d, sender_d, nav_d, key_d, (x_k, P_k, C_k, mean, cov, nis), reset in self._done:
            if sender_d == sender and nav_d is nav and key_d == key and (cfg_d is cfg or cfg_d == cfg):
                x[:, KIN], P[:, KIN, KIN], C[:, KIN] = x_k, P_k, C_k
                if reset.any():  # the maneuver gate's resets dropped their velocity rows and columns
                    r = rows[reset]
                    P[r, VN:VE + 1, LR] = 0.0
                    P[r, LR, VN:VE + 1] = 0.0
                bias.mean, bias.cov = mean.copy(), cov.copy()
                return nis.copy(), reset.copy()
        nis, reset = estimated_rows_update(cfg, x, P, C, bias, sender, nav, rows, los_ned)
        self._done.append((cfg, sender, nav, key, (x[:, KIN].copy(), P[:, KIN, KIN].copy(), C[:, KIN].copy(),
                                                   bias.mean.copy(), bias.cov.copy(), nis.copy()), reset.copy()))
        return nis, reset
