"""The paper's gimbal manager: Dynamic Weighted Graph (17) candidates, MPC criterion (18) choice.

Every ``decision_period_s`` the manager

1. builds the DWG ``G`` of Eq. (17) from the estimated positions and variances
   (:func:`dwg_matrix`);
2. takes the targets with the ``top_k`` largest column sums of ``G`` and, for each, the mean of
   that target and its nearest neighbour as a candidate pointing (:func:`dwg_candidates`);
3. tests, for every candidate, which targets the camera would hold in its FOV and range if the
   gimbal pointed at the candidate from the UAV's current position (:func:`fov_membership`);
4. scores each candidate with Eq. (18) (:func:`log_trace_criterion` by default) and points at
   the best one.

Between decisions it follows the chosen pair: the point of interest is the mean of the pair's
*current* estimates, so the re-aims that follow the targets are small (free, not pose changes).

Paper ambiguities resolved here (DESIGN.md, "Paper ambiguities and how they are resolved"):

* Eq. (17)'s ``exp(-|d_ij|)`` with ``d`` in metres is zero beyond ~40 m, so ``|d_ij|`` is
  divided by a length scale; ``length_scale_m=1`` is the literal paper, and the default is the
  FOV footprint radius at the current slant range (:func:`footprint_length_scale_m`).
* "the n largest column sums" is a top-k choice; ``top_k`` is a parameter (default: all).
  With every target a candidate, the candidate *set* (each target with its nearest neighbour)
  does not depend on ``G``: the DWG then only orders the candidates, which decides ties of the
  criterion (every candidate holding no target).  ``G`` and its length scale matter for
  ``top_k < n``.
* A candidate points at the pair mean even when the pair is further apart than the footprint,
  so that it may hold neither target (literal); when no candidate holds a target, the DWG order
  decides.
* Eq. (18)'s product of traces is minimised in log form (a sum of log traces): the same argmin
  without overflow or underflow for many targets.
* Eq. (18)'s ``H`` and ``R`` are the tracker's measurement model (Eq. (12) as resolved in
  :mod:`uav_tracker.ekf`), evaluated on the predicted line of sight from the UAV to each
  estimate; ``P`` is the full 5x5 covariance.
* The paper does not say how often the gimbal re-decides; the scenario's ``decision.period_s``
  does (1 s in ``paper``).  The 2 s pose change is *not* counted in the criterion: that is the
  literal method (the manager counts the pose changes it predicts in :attr:`DwgMpcManager.stats`).
* A track covariance that is not positive definite is repaired before Eq. (18)
  (:func:`positive_definite`); the tracker is not changed.

A team's joint choice, sequential in the team order, is :mod:`uav_planner.team_gimbal`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.camera import CameraModel, footprint_radius_m, in_view
from uav_msgs_py.geometry.ground import ground_offsets_ned
from uav_msgs_py.geometry.pointing import is_pose_change
from uav_msgs_py.geometry.rotations import (
    R_inertial_to_body,
    R_inertial_to_camera_via,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import NavState, TrackArrays, ids_key
from uav_planner.policy import PlanningContext, ground_point
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import euler_error_axes, measurement_covariance, measurement_model

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: A pluggable MPC criterion: ``criterion(P_prior, P_post, in_fov) -> cost`` with the prior
#: covariances (n, 5, 5), the covariances after one measurement (n, 5, 5), and the FOV
#: membership of every candidate (C, n); returns the cost of every candidate (C,), lower is better.
Criterion = Callable[[FloatArray, FloatArray, BoolArray], FloatArray]


def _check_length_scale(length_scale_m: float) -> float:
    s = float(length_scale_m)
    if not (math.isfinite(s) and s > 0.0):
        raise ValueError(f"length_scale_m must be a positive finite number of metres (1.0 is the literal "
                         f"paper, None the FOV footprint radius), got {length_scale_m!r}")
    return s


def pairwise_distance_m(p_ne_m: FloatArray) -> FloatArray:
    """Horizontal distances between every two estimated positions, shape (n, 2) -> (n, n)."""
    diff = p_ne_m[:, None, :] - p_ne_m[None, :, :]
    d_m: FloatArray = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return d_m


def dwg_matrix(p_ne_m: ArrayLike, var_n_m2: ArrayLike, var_e_m2: ArrayLike,
               length_scale_m: float = 1.0, d_m: FloatArray | None = None) -> FloatArray:
    """Eq. (17): the Dynamic Weighted Graph ``G = [g_ij]`` of the targets.

    ``g_ij = exp(-|d_ij| / s) / sqrt((dx_i + dx_j)^2 + (dy_i + dy_j)^2)`` for ``i != j`` and
    ``g_ii = 0``, with ``d_ij`` the estimated horizontal distance between targets i and j and
    ``dx, dy`` their estimated position variances north and east (the paper's deltas are
    variances, so the denominator is in m^2).  ``s`` is the length scale (see the module
    docstring: ``s = 1 m`` is the literal paper).

    Args:
        p_ne_m: estimated horizontal positions, shape (n, 2), NED metres.
        var_n_m2, var_e_m2: north and east position variances, shape (n,), m^2 (positive).
        length_scale_m: ``s`` in metres, positive.
        d_m: the distances of :func:`pairwise_distance_m`, when already at hand.

    Returns:
        ``G``, shape (n, n): symmetric, zero diagonal, non-negative.

    Raises:
        ValueError: for a length scale that is not a positive finite number, or mismatched shapes.
    """
    s = _check_length_scale(length_scale_m)
    p = np.asarray(p_ne_m, dtype=float)
    vn = np.asarray(var_n_m2, dtype=float)
    ve = np.asarray(var_e_m2, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or vn.shape != (p.shape[0],) or ve.shape != (p.shape[0],):
        raise ValueError(f"dwg_matrix needs positions (n, 2) and variances (n,), got {p.shape}, "
                         f"{vn.shape}, {ve.shape}")
    d = pairwise_distance_m(p) if d_m is None else d_m
    sn = vn[:, None] + vn[None, :]
    se = ve[:, None] + ve[None, :]
    G: FloatArray = np.exp(-d / s) / np.sqrt(sn * sn + se * se)
    np.fill_diagonal(G, 0.0)
    return G


def footprint_length_scale_m(nav: NavState, poi_ned_m: FloatArray | None, camera: CameraModel) -> float:
    """The default length scale of Eq. (17): the FOV footprint radius at the current slant range.

    The slant range is that from the UAV to the point the camera is following (the manager's
    last point of interest), or the altitude when there is none yet (the gimbal starts looking
    straight down); it is capped at the camera's range, beyond which nothing is seen.

    Args:
        nav: the UAV's navigation solution.
        poi_ned_m: the point being followed in NED, shape (3,), or None.
        camera: the camera model (FOV and range).

    Returns:
        The length scale in metres (positive).
    """
    if poi_ned_m is None:
        slant = -float(nav.p_ned_m[2])
    else:
        r = np.asarray(poi_ned_m, dtype=float) - nav.p_ned_m
        slant = math.sqrt(float(r @ r))
    slant = min(max(slant, 1e-3), camera.range_m)
    return float(footprint_radius_m(slant, camera))


def dwg_candidates(G: FloatArray, p_ne_m: FloatArray, top_k: int | None = None,
                   d_m: FloatArray | None = None) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """Candidates of the gimbal pose from the DWG: the ``top_k`` largest column sums of ``G``.

    For each selected target ``i`` the candidate pointing is the mean of the estimated positions
    of ``i`` and of its nearest neighbour (smallest estimated distance, paper: "the mean between
    the i-th target and its closest neighbor").  A lone target is its own neighbour.  Ties of
    column sums keep the lower row first (a stable sort).

    Args:
        G: the DWG of Eq. (17), shape (n, n).
        p_ne_m: estimated horizontal positions, shape (n, 2).
        top_k: how many candidates (``None``: all n; more than n is n).
        d_m: the distances of :func:`pairwise_distance_m`, when already at hand.

    Returns:
        ``(first, neighbour, points_ne_m)``: row indices (C,), their neighbours' rows (C,) and the
        candidate points, shape (C, 2).
    """
    n = G.shape[0]
    k = n if top_k is None else min(int(top_k), n)
    col_sum = G.sum(axis=0)
    first = np.argsort(-col_sum, kind="stable")[:k]
    d = (pairwise_distance_m(p_ne_m) if d_m is None else d_m)[first]  # (k, n), a copy
    d[np.arange(k), first] = np.inf
    neighbour = np.argmin(d, axis=1) if n > 1 else first.copy()
    points = 0.5 * (p_ne_m[first] + p_ne_m[neighbour])
    return first, neighbour, points


def pose_rotations(points_ne_m: FloatArray, nav: NavState) -> FloatArray:
    """The inertial-to-camera rotation of the gimbal pointed at each candidate ground point, (C, 3, 3).

    The gimbal angles of Eqs. (5), (7) for the line of sight from the UAV's current position to
    each point, in the navigation solution's body frame (:func:`fov_membership`'s poses).

    Args:
        points_ne_m: candidate ground points, shape (C, 2).
        nav: the UAV's navigation solution (position and attitude).
    """
    R_i_b = R_inertial_to_body(nav.roll_rad, nav.pitch_rad, nav.yaw_rad)
    los_b = ground_offsets_ned(points_ne_m, nav.p_ned_m) @ R_i_b.T
    if los_b.shape == (1, 3):  # one pose (the miss evidence's): the angles' and the rotation's scalar paths, the same numbers
        az1, el1 = gimbal_angles_from_los_body(los_b[0])
        return R_inertial_to_camera_via(R_i_b, float(az1), float(el1))[None]
    az, el = gimbal_angles_from_los_body(los_b)
    R_i_c: FloatArray = R_inertial_to_camera_via(R_i_b, az, el)
    return R_i_c


def fov_membership(points_ne_m: FloatArray, p_targets_ne_m: FloatArray, nav: NavState,
                   camera: CameraModel) -> BoolArray:
    """Which targets each candidate pose would hold in the FOV and range, batched (C, n).

    For candidate ground point ``q_c`` the gimbal angles are those of Eqs. (5), (7) for the line
    of sight from the UAV's current position to ``q_c`` (in the navigation solution's body
    frame); each target's estimated ground position is then expressed in that pose's camera
    frame, ``p^c = R_g^c R_b^g R_i^b (p_k - p_u)`` (the chain of Eqs. (1), (2), (9)), and tested
    with :func:`uav_msgs_py.geometry.camera.in_view` (inside the image and within range).

    Args:
        points_ne_m: candidate ground points, shape (C, 2).
        p_targets_ne_m: estimated target positions on the ground, shape (n, 2).
        nav: the UAV's navigation solution (position and attitude).
        camera: the camera model.

    Returns:
        Boolean membership, shape (C, n).
    """
    R_i_c = pose_rotations(points_ne_m, nav)
    p_cam = ground_offsets_ned(p_targets_ne_m, nav.p_ned_m) @ np.swapaxes(R_i_c, -1, -2)  # (C, n, 3)
    return in_view(p_cam, camera)


#: The margin (rad) by which a target's points must lie outside a pose's view for
#: :func:`fov_inside` to leave the pair out, far above the rounding of the exact test.
_CONE_MARGIN_RAD = 1e-6
#: :func:`fov_inside` bounds the pairs of at least this many (pose, target) pairs, and tests every
#: pair of fewer (a cost, not a result: both give the same membership).
_PRUNE_MIN_PAIRS = 16


def fov_inside(cand_ne_m: FloatArray, spread: FloatArray, nav: NavState, camera: CameraModel
               ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """Which points of each target each candidate pose holds in view, for the pairs that may hold any.

    The membership of :func:`uav_planner.dwg_mpc.fov_membership` (the same rotations, products and
    :func:`~uav_msgs_py.geometry.camera.in_view` test, so the same booleans to the bit), without
    testing the (pose, target) pairs none of whose points can be in view: a target's points lie
    in the ball around the centre of their bounding box through its corners (widened); when
    the ball lies beyond the camera's range, or its angular distance from the pose's optical
    axis exceeds the FOV's half diagonal by :data:`_CONE_MARGIN_RAD`, every point of it fails
    the test, and the pair is left out (none of its points in view).

    Args:
        cand_ne_m: candidate ground points, shape (C, 2).
        spread: the points of each target, shape (n, M, S, 2) (M hypotheses, S points each).
        nav: the UAV's navigation solution (position and attitude).
        camera: the camera model.

    Returns:
        ``(poses (P,), targets (P,), inside (P, M, S))``: the pairs kept and their points' membership.
    """
    n, M, S = spread.shape[:3]
    C = cand_ne_m.shape[0]
    ground = spread.reshape(n, M * S, 2)
    if C * n < _PRUNE_MIN_PAIRS:  # too few pairs for the bounds to pay: every pair, as fov_membership tests it
        inside = fov_membership(cand_ne_m, ground.reshape(-1, 2), nav, camera).reshape(C * n, M, S)
        pair = np.arange(C * n)  # np.repeat(np.arange(C), n) and np.tile(np.arange(n), C), the same integers
        return pair // n, pair % n, inside
    p_u = nav.p_ned_m
    R_i_c = pose_rotations(cand_ne_m, nav)  # (C, 3, 3)
    by_axis = np.ascontiguousarray(ground.transpose(0, 2, 1))  # (n, 2, M S): contiguous reductions
    lo, hi = by_axis.min(axis=2), by_axis.max(axis=2)  # (n, 2); NaN points keep every pair
    centre = 0.5 * (lo + hi) - p_u[:2]  # the bounding box's centre, from the UAV
    half = 0.5 * (hi - lo)
    radius = np.sqrt(half[:, 0] * half[:, 0] + half[:, 1] * half[:, 1]) * (1.0 + 1e-9) + 1e-6
    dist = np.sqrt(centre[:, 0] * centre[:, 0] + centre[:, 1] * centre[:, 1] + p_u[2] * p_u[2])  # (n,)
    # a ball at distance d of radius r < d spans asin(r / d) around its centre's direction; its
    # points are out of view when the centre is more than that plus the half diagonal off axis
    sin_b = radius / dist
    t = math.tan(camera.half_fov_rad)
    half_diagonal = math.atan(math.hypot(t, t * camera.height_px / camera.width_px)) + _CONE_MARGIN_RAD
    with np.errstate(invalid="ignore"):  # a NaN bound keeps its pairs
        cos_limit = np.where(sin_b < 1.0, np.sqrt(1.0 - sin_b * sin_b) * math.cos(half_diagonal)
                             - sin_b * math.sin(half_diagonal), -np.inf)  # cos(asin(r / d) + half diagonal)
    axis = R_i_c[:, 2, :]  # each pose's optical axis (the camera's z), (C, 3)
    dot = axis[:, :2] @ centre.T - (axis[:, 2] * p_u[2])[:, None]  # (C, n): axis . centre
    out = dot < cos_limit[None, :] * (np.sqrt((axis * axis).sum(axis=1))[:, None] * dist[None, :])
    out |= (dist - radius > camera.range_m * (1.0 + 1e-9) + 1e-6)[None, :]
    poses, rows = np.nonzero(~out)
    rel = ground_offsets_ned(ground, p_u)  # (n, M S, 3)
    p_cam = rel[rows] @ np.swapaxes(R_i_c[poses], -1, -2)  # (P, M S, 3): fov_membership's products, row by row
    return poses, rows, in_view(p_cam, camera).reshape(rows.shape[0], M, S)


def positive_definite(P: FloatArray, floor: float = 1e-6) -> FloatArray:
    """``P`` itself when every matrix is positive definite, else with eigenvalues clipped at ``floor``.

    A guard for Eq. (18): the trace of ``(P^-1 + H^T R^-1 H)^-1`` means nothing for an indefinite
    ``P``, and the Kalman form of it then cancels to negative variances.  The tracker keeps P
    positive semidefinite (its prediction is ``F P F^T + Ts Q``), but tracks may come from
    another tracker or be rounded on the wire; this keeps the criterion defined for them.

    Args:
        P: covariances, shape (n, k, k), symmetric.
        floor: the smallest eigenvalue kept when a matrix is repaired.

    Returns:
        ``P`` (the same object) or the repaired copy, shape (n, k, k).
    """
    try:
        linalg.cholesky(P)
        return P
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(P)
        repaired: FloatArray = (V * np.maximum(w, floor)[:, None, :]) @ np.swapaxes(V, -1, -2)
        return repaired


def measured_covariance(tracks: TrackArrays, nav: NavState, cfg: EkfConfig,
                        P: FloatArray | None = None) -> FloatArray:
    """The covariance of every track after one measurement: ``(P^-1 + H^T R^-1 H)^-1`` of Eq. (18).

    ``H`` and ``R`` are the tracker's (Eq. (12), :func:`uav_tracker.ekf.measurement_model` and
    :func:`~uav_tracker.ekf.measurement_covariance`) at the predicted unit line of sight from the
    UAV to the estimate, ``l = (p_k - p_u) / |p_k - p_u|`` with range ``|p_k - p_u|``.  It is
    computed in the equivalent Kalman form ``P - P H^T (H P H^T + R)^-1 H P`` (the matrix
    inversion lemma), which never inverts ``P``: the tracker's P is nearly singular where the
    range state is correlated with the position.  The GPS bias the tracker carries as consider
    states (``cfg.gps_bias_cov``, zero without it) is added to ``R``: a planned look cannot take a
    track below the navigation error common to every look (a conservative stand-in for the
    tracker's consider update, which this 5-state prediction has no cross covariance for).

    Args:
        tracks: the tracks (estimates, and covariances unless ``P`` is given).
        nav: the UAV's navigation solution.
        cfg: the tracker's noise model.
        P: covariances to use instead of ``tracks.P`` (e.g. from :func:`positive_definite`).

    Returns:
        Posterior covariances, shape (n, 5, 5).
    """
    rel = ground_offsets_ned(tracks.p_ne_m, nav.p_ned_m)
    rng = np.sqrt(np.einsum("nk,nk->n", rel, rel))
    los = rel / rng[:, None]
    _, H = measurement_model(tracks.x, los)
    R = measurement_covariance(rng, los, euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), cfg)
    R = R + cfg.gps_bias_cov
    if P is None:
        P = tracks.P
    HP = H @ P  # (n, 3, 5)
    S = HP @ np.swapaxes(H, -1, -2) + R
    P_post = P - np.swapaxes(HP, -1, -2) @ linalg.solve(S, HP)
    return 0.5 * (P_post + np.swapaxes(P_post, -1, -2))


def log_trace_criterion(P_prior: FloatArray, P_post: FloatArray, in_fov: BoolArray) -> FloatArray:
    """Eq. (18) in log form: ``J_c = sum_i log tr((P_i^-1 + a_ci H_i^T R_i^-1 H_i)^-1)``.

    ``a_ci = 1`` when candidate c holds target i in its FOV.  The log of the paper's product of
    traces has the same argmin and neither overflows nor underflows.  Since ``a`` is 0 or 1,
    ``J = sum_i log tr P_i + a @ (log tr P_post_i - log tr P_i)``: one matrix-vector product.

    Args:
        P_prior: the tracks' covariances, shape (n, 5, 5).
        P_post: their covariances after one measurement, shape (n, 5, 5).
        in_fov: FOV membership ``a``, shape (C, n).

    Returns:
        Costs, shape (C,); lower is better.
    """
    lt_prior = np.log(np.trace(P_prior, axis1=-2, axis2=-1))
    lt_post = np.log(np.trace(P_post, axis1=-2, axis2=-1))
    cost: FloatArray = lt_prior.sum() + in_fov.astype(float) @ (lt_post - lt_prior)
    return cost


def product_trace_criterion(P_prior: FloatArray, P_post: FloatArray, in_fov: BoolArray) -> FloatArray:
    """Eq. (18) as printed: ``prod_i tr(P_i^-1 + a_ci H^T R^-1 H)^-1`` (may overflow for many targets).

    The arguments and the result are those of :func:`log_trace_criterion` (a :data:`Criterion`).
    """
    tr_prior = np.trace(P_prior, axis1=-2, axis2=-1)
    tr_post = np.trace(P_post, axis1=-2, axis2=-1)
    cost: FloatArray = np.prod(np.where(in_fov, tr_post, tr_prior), axis=-1)
    return cost


@dataclass(frozen=True)
class DwgMpcDecision:
    """One decision of :class:`DwgMpcManager`, kept for diagnostics and tests.

    Attributes:
        t_s: decision time.
        length_scale_m: the length scale used in Eq. (17).
        G: the DWG, shape (n, n).
        first_ids, neighbour_ids: target ids of each candidate's pair, shape (C,).
        points_ne_m: candidate pointings, shape (C, 2).
        in_fov: FOV membership, shape (C, n) (columns in the order of ``tracks.ids``).
        cost: the criterion of every candidate, shape (C,).
        choice: index of the chosen candidate.
    """

    t_s: float
    length_scale_m: float
    G: FloatArray
    first_ids: NDArray[np.int64]
    neighbour_ids: NDArray[np.int64]
    points_ne_m: FloatArray
    in_fov: BoolArray
    cost: FloatArray
    choice: int


class DwgMpcManager:
    """The paper's gimbal manager: DWG (17) candidates, MPC (18) choice, re-decided periodically.

    Args:
        ctx: the planning context (camera, EKF noise model, decision period, slew threshold).
        length_scale_m: the length scale of Eq. (17) in metres; ``None`` (default) is the FOV
            footprint radius at the current slant range, ``1.0`` the literal paper.
        top_k: how many of the largest DWG column sums become candidates (``None``: all).
        criterion: the MPC criterion (default :func:`log_trace_criterion`, Eq. (18)).

    Raises:
        ValueError: for a length scale that is not positive, or ``top_k < 1``.

    Attributes:
        last_decision: the latest :class:`DwgMpcDecision` (``None`` before the first).
        stats: counts of ``decisions``, ``switches`` (the chosen pair changed) and
            ``predicted_pose_changes`` (the new pointing is more than the slew threshold away, seen
            from the UAV, from the point being followed: the sensor will be blind for the slew time).
    """

    def __init__(self, ctx: PlanningContext, length_scale_m: float | None = None, top_k: int | None = None,
                 criterion: Criterion = log_trace_criterion) -> None:
        if length_scale_m is not None:
            _check_length_scale(length_scale_m)
        if top_k is not None and (int(top_k) != top_k or top_k < 1):
            raise ValueError(f"top_k must be a whole number >= 1 (or None for every target), got {top_k!r}")
        if not callable(criterion):
            raise ValueError(f"criterion must be callable (P_prior, P_post, in_fov) -> cost, got {criterion!r}")
        self.ctx = ctx
        self.length_scale_m = None if length_scale_m is None else float(length_scale_m)
        self.top_k = None if top_k is None else int(top_k)
        self.criterion = criterion
        self.last_decision: DwgMpcDecision | None = None
        self.stats = {"decisions": 0, "switches": 0, "predicted_pose_changes": 0}
        self._pair: tuple[int, int] | None = None
        self._poi_ned_m: FloatArray | None = None
        self._next_decision_s = -math.inf
        self._rows_of: tuple[tuple[bytes, tuple[int, int]], tuple[int, int] | None] | None = None

    def decide(self, tracks: TrackArrays, nav: NavState, t_s: float) -> DwgMpcDecision:
        """One decision, Eqs. (17)-(18): candidates, FOV test, criterion, argmin.

        Batched over targets and candidates (no Python loops).

        Args:
            tracks: the current tracks (at least one).
            nav: the UAV's navigation solution.
            t_s: the decision time.

        Returns:
            The decision, with every intermediate result.
        """
        p = tracks.p_ne_m
        scale = (footprint_length_scale_m(nav, self._poi_ned_m, self.ctx.camera)
                 if self.length_scale_m is None else self.length_scale_m)
        d = pairwise_distance_m(p)
        G = dwg_matrix(p, tracks.P[:, 0, 0], tracks.P[:, 1, 1], scale, d)
        first, neighbour, points = dwg_candidates(G, p, self.top_k, d)
        in_fov = fov_membership(points, p, nav, self.ctx.camera)
        P = positive_definite(tracks.P)
        cost = np.asarray(self.criterion(P, measured_covariance(tracks, nav, self.ctx.ekf, P), in_fov))
        choice = int(np.argmin(cost))
        return DwgMpcDecision(t_s, scale, G, tracks.ids[first], tracks.ids[neighbour], points, in_fov, cost, choice)

    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> FloatArray:
        """The point of interest: re-decided every decision period, followed between.

        Between decisions the point is the mean of the chosen pair's current estimates; a pair
        whose track is gone forces a new decision.  With no tracks the camera looks straight
        down.

        Args:
            tracks: the current tracks.
            nav: the UAV's navigation solution.
            t_s: the frame time.

        Returns:
            The point of interest on the ground, NED, shape (3,).
        """
        if tracks.n == 0:
            self._pair = None
            self._poi_ned_m = ground_point(nav.p_ned_m[:2])
            return self._poi_ned_m.copy()
        rows = self._rows(tracks)
        if t_s >= self._next_decision_s - 1e-9 or rows is None:
            dec = self.decide(tracks, nav, t_s)
            pair = (int(dec.first_ids[dec.choice]), int(dec.neighbour_ids[dec.choice]))
            self._count(pair, dec.points_ne_m[dec.choice], nav)
            self.last_decision = dec
            self._pair = pair
            self._next_decision_s = t_s + self.ctx.decision_period_s
            rows = self._rows(tracks)
            assert rows is not None
        (an, ae), (bn, be) = tracks.x[list(rows), :2].tolist()  # the pair's mean in floats: numpy's IEEE sums, cheaper
        self._poi_ned_m = np.array([0.5 * (an + bn), 0.5 * (ae + be), 0.0])
        return self._poi_ned_m.copy()

    def _rows(self, tracks: TrackArrays) -> tuple[int, int] | None:
        if self._pair is None:
            return None
        key = (ids_key(tracks.ids), self._pair)  # the same ids and pair every frame between decisions
        if self._rows_of is not None and self._rows_of[0] == key:
            return self._rows_of[1]
        ra = np.flatnonzero(tracks.ids == self._pair[0])
        rb = np.flatnonzero(tracks.ids == self._pair[1])
        rows = None if ra.size == 0 or rb.size == 0 else (int(ra[0]), int(rb[0]))
        self._rows_of = (key, rows)
        return rows

    def _count(self, pair: tuple[int, int], point_ne_m: FloatArray, nav: NavState) -> None:
        self.stats["decisions"] += 1
        if self._pair is not None and set(pair) != set(self._pair):
            self.stats["switches"] += 1
        if self._poi_ned_m is not None:
            new = ground_point(point_ne_m) - nav.p_ned_m
            if is_pose_change(new, self._poi_ned_m - nav.p_ned_m, self.ctx.slew_threshold_rad):
                self.stats["predicted_pose_changes"] += 1
