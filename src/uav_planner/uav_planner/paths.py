"""Path planners: the paper's two-step cost, Eqs. (19)-(23) ("Method 2").

The UAV flies toward the first target ``i`` of the ordered pair ``(i, j)``, ``i != j``, that
maximises the two-step cost of Eq. (19) over two horizon steps:

``J(i, j) = f1(i) + f2(i, j)`` with

* ``f1(i) = w1 |P_i| + w2 / d_ui + w3 int_0^{t_ui} Pdot_in(t) Pdot_ie(t) dt`` (Eq. (20)),
* ``f2(i, j) = exp(-beta t_uj) (w1 |P_j| + w2 / d_ij + w3 int_0^{t_uj} Pdot_jn Pdot_je dt)``
  (Eq. (22)),
* ``t_ui = d_ui / V_a`` (Eq. (21)), ``t_uj = (d_ui + d_ij) / V_a`` (Eq. (23)).

Choices where the paper is silent or ambiguous (DESIGN.md, "Paper ambiguities"):

* ``|P|`` is the determinant of the 2x2 horizontal (north-east) position covariance, in m^4: the
  quantity the integral term speaks about too, and free of the units of velocity and range that
  the full 5x5 determinant would mix in.
* Distances are horizontal (the UAV flies at constant altitude; the travel times (21), (23) are
  horizontal), measured between the estimated positions, floored at ``min_distance_m`` so that
  ``1/d`` stays finite when the UAV is over a target.
* The integral of ``Pdot_n Pdot_e`` is taken on the predicted (no-measurement) covariance of
  the tracker's constant-velocity model: per axis ``P(t) = P_pp + 2 t P_pv + t^2 P_vv + q t^3/3``
  (the exact solution of the EKF's continuous prediction ``Pdot = A P + P A^T + Q`` for the
  position-velocity block), so ``Pdot(t) = 2 P_pv + 2 t P_vv + q t^2`` and the integral of the
  product of the two quadratics is a closed-form quartic (:func:`variance_rate_product_integral`).
* "In our implementation, we normalize each term in Eqn. (20) to find the weights": by default
  (``normalisation="per_term"``) each of the six terms (three of Eq. (20), three of Eq. (22)) is
  divided by its largest magnitude over the candidates (the ordered pairs), so every normalised
  term lies in [-1, 1] and the user weights ``(w1, w2, w3)`` (default 1, 1, 1) weigh comparable,
  dimensionless numbers.  The alternative reading, ``normalisation="eq20"``, takes the divisors
  from Eq. (20)'s terms only and reuses them in Eq. (22) ("w1, w2 and w3 have the same
  meanings"); then the second leg's integral, taken over the longer ``t_uj``, can outweigh every
  other term by two orders of magnitude (it grows like ``q^2 t^5``).  A term that is zero over
  every candidate contributes zero.
* ``beta`` (not given in the paper) defaults to 0.05 1/s: a second leg reached 20 s later (about
  the 260 m half-diagonal of the ``paper`` block at 13 m/s) counts ``1/e`` of its value.
* The plan is re-made every ``decision_period_s`` (the paper: "in each iteration"); between
  plans the goal follows the chosen target's current estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import VE, VN, XE, XN, NavState, TrackArrays
from uav_planner.policy import PlanningContext, ground_point

FloatArray = NDArray[np.float64]

#: Default discount rate of the second leg, Eq. (22), 1/s (chosen; see module docstring).
DEFAULT_BETA_PER_S = 0.05
NORMALISATIONS = ("per_term", "eq20")


def horizontal_covariance_det_m4(P: FloatArray) -> FloatArray:
    """``|P_i|`` of Eqs. (20), (22): determinant of the 2x2 north-east position covariance, (n,)."""
    return P[:, XN, XN] * P[:, XE, XE] - P[:, XN, XE] * P[:, XE, XN]


def variance_rate_product_integral(P: FloatArray, q_velocity: float, T_s: FloatArray) -> FloatArray:
    """``int_0^T Pdot_n(t) Pdot_e(t) dt`` of Eqs. (20), (22) on the predicted covariance.

    Without measurements the constant-velocity model gives, per axis,
    ``Pdot(t) = 2 P_pv + 2 t P_vv + q t^2`` (``q`` the velocity process-noise density).  The
    product of the north and east quadratics is ``c0 + c1 t + ... + c4 t^4`` and its integral is
    evaluated in closed form (Horner), batched.

    Args:
        P: covariances of the n targets, shape (n, 5, 5).
        q_velocity: process-noise density on each velocity component, (m/s)^2/s.
        T_s: horizons, shape (..., n): the last axis indexes the targets (broadcast over rows).

    Returns:
        Integrals, shape of ``T_s``, in m^4/s.
    """
    a0, a1, a2 = 2.0 * P[:, XN, VN], 2.0 * P[:, VN, VN], q_velocity
    b0, b1, b2 = 2.0 * P[:, XE, VE], 2.0 * P[:, VE, VE], q_velocity
    c0 = a0 * b0
    c1 = a0 * b1 + a1 * b0
    c2 = a0 * b2 + a1 * b1 + a2 * b0
    c3 = a1 * b2 + a2 * b1
    c4 = a2 * b2
    T = np.asarray(T_s, dtype=float)
    return T * (c0 + T * (c1 / 2.0 + T * (c2 / 3.0 + T * (c3 / 4.0 + T * (c4 / 5.0)))))


def _scale(*terms: FloatArray) -> float:
    """The largest magnitude of a term over the candidates (1 when it is zero everywhere)."""
    m = max(float(np.maximum.reduce(np.abs(t), axis=None)) if t.size else 0.0 for t in terms)  # np.max, unwrapped
    return m if m > 0.0 and math.isfinite(m) else 1.0


def method2_costs(tracks: TrackArrays, nav: NavState, uav_speed_mps: float, q_velocity: float,
                  beta_per_s: float = DEFAULT_BETA_PER_S, weights: Sequence[float] = (1.0, 1.0, 1.0),
                  normalisation: str = "per_term", min_distance_m: float = 1.0) -> FloatArray:
    """The two-step cost ``J(i, j) = f1(i) + f2(i, j)`` of Eqs. (19)-(23) for every ordered pair.

    Args:
        tracks: the tracks (estimated positions and covariances), n of them.
        nav: the UAV's navigation solution (its horizontal position).
        uav_speed_mps: airspeed ``V_a`` of Eqs. (21), (23).
        q_velocity: the tracker's velocity process-noise density, (m/s)^2/s.
        beta_per_s: discount rate ``beta`` of Eq. (22), 1/s.
        weights: user weights ``(w1, w2, w3)`` applied after normalisation (module docstring).
        normalisation: ``"per_term"`` or ``"eq20"`` (module docstring).
        min_distance_m: floor of every distance, metres.

    Returns:
        ``J``, shape (n, n), row = first target i, column = second target j; ``-inf`` on the
        diagonal (``i != j``).  Larger is better.
    """
    w1, w2, w3 = (float(w) for w in weights)
    P = tracks.P
    p = tracks.p_ne_m
    n = tracks.n
    det = horizontal_covariance_det_m4(P)                                   # |P_i|, (n,)
    d_u = np.maximum(np.hypot(p[:, 0] - nav.p_ned_m[0], p[:, 1] - nav.p_ned_m[1]), min_distance_m)
    diff = p[:, None, :] - p[None, :, :]
    d_ij = np.maximum(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)), min_distance_m)
    t_ui = d_u / uav_speed_mps                                              # Eq. (21)
    t_uj = (d_u[:, None] + d_ij) / uav_speed_mps                            # Eq. (23), (n, n)
    inv_d_u = 1.0 / d_u
    inv_d_ij = 1.0 / d_ij
    I_i = variance_rate_product_integral(P, q_velocity, t_ui)               # (n,)
    I_j = variance_rate_product_integral(P, q_velocity, t_uj)               # (n, n), column j
    off = ~np.eye(n, dtype=bool)
    if normalisation == "per_term":
        s_det, s_du, s_Ii = _scale(det), _scale(inv_d_u), _scale(I_i)
        s_dj = s_det  # |P_j| takes the same values over the pairs as |P_i|
        s_dij = _scale(inv_d_ij[off])
        s_Ij = _scale(I_j[off])
    elif normalisation == "eq20":
        s_det = s_dj = _scale(det)
        s_du = s_dij = _scale(inv_d_u)
        s_Ii = s_Ij = _scale(I_i)
    else:
        raise ValueError(f"normalisation must be one of {NORMALISATIONS}, got {normalisation!r}")
    f1 = w1 * det / s_det + w2 * inv_d_u / s_du + w3 * I_i / s_Ii          # Eq. (20), (n,)
    f2 = np.exp(-beta_per_s * t_uj) * (w1 * det[None, :] / s_dj + w2 * inv_d_ij / s_dij
                                       + w3 * I_j / s_Ij)                   # Eq. (22), (n, n)
    J: FloatArray = f1[:, None] + f2                                        # Eq. (19), two steps
    J[~off] = -np.inf
    return J


class Method2Planner:
    """The paper's path planner ("Method 2"): fly to the first target of the best pair, Eq. (19).

    Args:
        ctx: the planning context (airspeed, EKF noise model, decision period).
        beta: discount rate of Eq. (22), 1/s, non-negative (default 0.05, chosen).
        weights: ``(w1, w2, w3)`` of Eqs. (20), (22), non-negative, applied after normalisation.
        normalisation: ``"per_term"`` (default) or ``"eq20"`` (see the module docstring).
        min_distance_m: floor of the distances in ``1/d``, metres, positive.

    Raises:
        ValueError: for a negative or non-finite beta, bad weights, an unknown normalisation or a
            non-positive distance floor.

    Attributes:
        last_costs: the cost matrix of the latest plan (``None`` before the first).
        target_id: the target being flown to.
        stats: ``plans`` made and ``switches`` of the destination target.
    """

    def __init__(self, ctx: PlanningContext, beta: float = DEFAULT_BETA_PER_S,
                 weights: Sequence[float] = (1.0, 1.0, 1.0), normalisation: str = "per_term",
                 min_distance_m: float = 1.0) -> None:
        if not (math.isfinite(float(beta)) and beta >= 0.0):
            raise ValueError(f"beta must be a non-negative finite rate in 1/s (0 = no discount), got {beta!r}")
        w = tuple(float(x) for x in weights)
        if len(w) != 3 or not all(math.isfinite(x) and x >= 0.0 for x in w):
            raise ValueError(f"weights must be three non-negative finite numbers (w1, w2, w3), got {weights!r}")
        if normalisation not in NORMALISATIONS:
            raise ValueError(f"normalisation must be one of {NORMALISATIONS}, got {normalisation!r}")
        if not (math.isfinite(float(min_distance_m)) and min_distance_m > 0.0):
            raise ValueError(f"min_distance_m must be a positive number of metres, got {min_distance_m!r}")
        self.ctx = ctx
        self.beta = float(beta)
        self.weights = w
        self.normalisation = normalisation
        self.min_distance_m = float(min_distance_m)
        self.last_costs: FloatArray | None = None
        self.target_id: int | None = None
        self.stats = {"plans": 0, "switches": 0}
        self._next_plan_s = -math.inf

    def best_pair(self, tracks: TrackArrays, nav: NavState) -> tuple[int, int]:
        """Rows ``(i, j)`` of the ordered pair that maximises Eq. (19) (needs at least two tracks)."""
        J = method2_costs(tracks, nav, self.ctx.uav_speed_mps, self.ctx.ekf.q_velocity, self.beta,
                          self.weights, self.normalisation, self.min_distance_m)
        self.last_costs = J
        k = int(np.argmax(J))
        return divmod(k, tracks.n)

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """The goal (NED, (3,)): the estimate of the first target of the best pair, re-planned
        every decision period and followed between plans."""
        if tracks.n == 0:
            return np.asarray(poi_ned_m, dtype=float).copy()
        rows = np.flatnonzero(tracks.ids == self.target_id) if self.target_id is not None else np.zeros(0)
        if t_s >= self._next_plan_s - 1e-9 or rows.size == 0:
            i = self.best_pair(tracks, nav)[0] if tracks.n > 1 else 0
            new_id = int(tracks.ids[i])
            self.stats["plans"] += 1
            if self.target_id is not None and new_id != self.target_id:
                self.stats["switches"] += 1
            self.target_id = new_id
            self._next_plan_s = t_s + self.ctx.decision_period_s
            row = i
        else:
            row = int(rows[0])
        return ground_point(tracks.p_ne_m[row])
