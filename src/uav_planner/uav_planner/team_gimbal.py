"""The team's joint gimbal choice: the paper's DWG (17) / MPC (18) manager for several aircraft.

A team (:func:`sequential_team_choice`, :class:`TeamDwgMpcManager`) extends Eq. (18) of
:mod:`uav_planner.dwg_mpc` to the joint choice of every aircraft's pose: *sequential in the fixed
team order*.  Aircraft 0 chooses as the single manager does; each later aircraft builds its own DWG
candidates and FOV test from its own position and camera, but scores them on the covariances the
earlier aircraft's chosen looks would leave, so its criterion is the team's sum of log posterior
traces given the earlier choices.  A second look at a target an earlier aircraft already measures
gains only what a second measurement adds, so it is chosen only when that beats every other
candidate.  Why sequential rather than the exhaustive joint argmin or an auction: it is Eq. (18)
itself for one aircraft (the same functions on the same inputs, so one UAV's choice is unchanged),
it costs one candidate evaluation per aircraft (``m C``, not ``C^m``), and it needs no negotiation:
every aircraft that holds the same tracks and hears the others' navigation computes the same joint
choice, and one that hears less computes it from what it knows.

The single-aircraft pieces (the DWG, its candidates, the FOV test, the measured covariances and
the criteria, :class:`~uav_planner.dwg_mpc.DwgMpcManager`) are :mod:`uav_planner.dwg_mpc`'s;
this module only composes them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.dwg_mpc import (
    Criterion,
    DwgMpcDecision,
    DwgMpcManager,
    FloatArray,
    dwg_candidates,
    dwg_matrix,
    footprint_length_scale_m,
    fov_membership,
    log_trace_criterion,
    measured_covariance,
    pairwise_distance_m,
    positive_definite,
)
from uav_planner.policy import PlanningContext, ground_point


@dataclass(frozen=True)
class TeamDwgMpcDecision:
    """One joint decision of a team (:func:`sequential_team_choice`).

    Attributes:
        t_s: decision time.
        order: the team indices in the order they chose.
        decisions: each aircraft's :class:`DwgMpcDecision`, by team index (its ``cost`` is the
            team's criterion given the earlier aircraft's choices).
        P_after: the covariances after every aircraft's chosen look, shape (n, 5, 5).
        team_cost: ``sum_i log tr P_after_i`` (lower is better).
    """

    t_s: float
    order: tuple[int, ...]
    decisions: tuple[DwgMpcDecision, ...]
    P_after: FloatArray
    team_cost: float


def sequential_team_choice(tracks: TrackArrays, navs: Sequence[NavState], ctxs: Sequence[PlanningContext],
                           t_s: float, pois_ned_m: Sequence[FloatArray | None] | None = None,
                           length_scale_m: float | None = None, top_k: int | None = None,
                           criterion: Criterion = log_trace_criterion,
                           order: Sequence[int] | None = None) -> TeamDwgMpcDecision:
    """The joint pose choice of a team: Eq. (18) sequentially, each aircraft given the earlier ones'.

    For aircraft ``u`` in ``order``, with ``P`` the covariances the earlier aircraft's chosen
    looks leave (the tracks' own, made positive definite, for the first): the DWG (17) on the
    estimates and ``P``'s variances, its candidates (:func:`dwg_candidates`), their FOV from
    ``u``'s position and camera (:func:`fov_membership`), the covariances after ``u``'s measurement
    (:func:`measured_covariance` with ``u``'s noise model), the criterion on ``P`` and those, and
    the argmin; then ``P_i`` becomes the posterior for every target ``i`` the choice holds.  With
    one aircraft this is :meth:`DwgMpcManager.decide` (bit-identical costs).

    Args:
        tracks: the team's tracks (at least one), as the deciding aircraft holds them.
        navs: every aircraft's navigation solution, by team index.
        ctxs: every aircraft's planning context (camera and noise model), by team index.
        t_s: the decision time.
        pois_ned_m: each aircraft's point being followed (for the default length scale of
            Eq. (17), :func:`footprint_length_scale_m`), or ``None`` (none yet).
        length_scale_m: the length scale of Eq. (17) for every aircraft (``None``: each one's
            footprint radius).
        top_k: how many candidates per aircraft (``None``: all).
        criterion: the MPC criterion (default :func:`log_trace_criterion`).
        order: the order of choice (default: team index order 0, 1, ...).

    Returns:
        The joint decision.

    Raises:
        ValueError: for mismatched team sizes, an order that is not a permutation, or no tracks.
    """
    m = len(navs)
    if len(ctxs) != m or (pois_ned_m is not None and len(pois_ned_m) != m) or m == 0:
        raise ValueError(f"one nav, context (and point of interest) per aircraft: got {len(navs)} navs, "
                         f"{len(ctxs)} contexts, {None if pois_ned_m is None else len(pois_ned_m)} points")
    seq = tuple(range(m)) if order is None else tuple(int(u) for u in order)
    if sorted(seq) != list(range(m)):
        raise ValueError(f"order must be a permutation of 0..{m - 1}, got {order!r}")
    if tracks.n == 0:
        raise ValueError("a joint gimbal choice needs at least one track")
    p = tracks.p_ne_m
    d = pairwise_distance_m(p)
    P = positive_definite(tracks.P)
    out: list[DwgMpcDecision | None] = [None] * m
    for u in seq:
        cam = ctxs[u].camera
        poi = None if pois_ned_m is None else pois_ned_m[u]
        scale = footprint_length_scale_m(navs[u], poi, cam) if length_scale_m is None else float(length_scale_m)
        G = dwg_matrix(p, P[:, 0, 0], P[:, 1, 1], scale, d)
        first, neighbour, points = dwg_candidates(G, p, top_k, d)
        in_fov = fov_membership(points, p, navs[u], cam)
        P_post = measured_covariance(tracks, navs[u], ctxs[u].ekf, P)
        cost = np.asarray(criterion(P, P_post, in_fov))
        choice = int(np.argmin(cost))
        out[u] = DwgMpcDecision(t_s, scale, G, tracks.ids[first], tracks.ids[neighbour], points, in_fov, cost,
                                choice)
        P = np.where(in_fov[choice][:, None, None], P_post, P)
    team_cost = float(np.log(np.trace(P, axis1=-2, axis2=-1)).sum())
    decisions = tuple(dec for dec in out if dec is not None)
    return TeamDwgMpcDecision(t_s, seq, decisions, P, team_cost)


class TeamDwgMpcManager:
    """The team's gimbal manager: :func:`sequential_team_choice` every decision period, pairs followed.

    Each aircraft's state is that of :class:`DwgMpcManager` (the pair it follows, the point of
    interest, the next decision time, its :attr:`stats`); one decision re-decides every aircraft.
    Run one per aircraft in a graph (each computes the team's choice from its own tracks and the
    navigation it hears, and uses its own row), or one for the whole team in process.

    Args:
        ctxs: every aircraft's planning context, by team index (the first one's decision period
            is the team's).
        length_scale_m, top_k, criterion: as :class:`DwgMpcManager`.

    Raises:
        ValueError: for no aircraft, or bad ``length_scale_m``/``top_k``/``criterion``.
    """

    def __init__(self, ctxs: Sequence[PlanningContext], length_scale_m: float | None = None,
                 top_k: int | None = None, criterion: Criterion = log_trace_criterion) -> None:
        if not ctxs:
            raise ValueError("a team gimbal manager needs at least one aircraft's context")
        self.ctxs = tuple(ctxs)
        self.members = [DwgMpcManager(c, length_scale_m, top_k, criterion) for c in self.ctxs]
        self.last_decision: TeamDwgMpcDecision | None = None
        self._next_decision_s = -math.inf

    def choose_team(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        """Every aircraft's point of interest, NED, shape (m, 3).

        Re-decides jointly every decision period, or when an aircraft's pair lost a track;
        between decisions each aircraft follows the mean of its pair's current estimates.  With
        no tracks every camera looks straight down.

        Args:
            tracks: the team's tracks.
            navs: every aircraft's navigation solution, by team index.
            t_s: the frame time.

        Returns:
            The points of interest, by team index.

        Raises:
            ValueError: for a number of navs that is not the team's.
        """
        m = len(self.members)
        if len(navs) != m:
            raise ValueError(f"one nav per aircraft: the team has {m}, got {len(navs)}")
        out = np.empty((m, 3))
        if tracks.n == 0:
            for k, (mgr, nav) in enumerate(zip(self.members, navs)):
                mgr._pair = None
                mgr._poi_ned_m = ground_point(nav.p_ned_m[:2])
                out[k] = mgr._poi_ned_m
            return out
        rows = [mgr._rows(tracks) for mgr in self.members]
        if t_s >= self._next_decision_s - 1e-9 or any(r is None for r in rows):
            m0 = self.members[0]
            team = sequential_team_choice(tracks, navs, self.ctxs, t_s, [mgr._poi_ned_m for mgr in self.members],
                                          m0.length_scale_m, m0.top_k, m0.criterion)
            for mgr, nav, dec in zip(self.members, navs, team.decisions):
                pair = (int(dec.first_ids[dec.choice]), int(dec.neighbour_ids[dec.choice]))
                mgr._count(pair, dec.points_ne_m[dec.choice], nav)
                mgr.last_decision = dec
                mgr._pair = pair
            self.last_decision = team
            self._next_decision_s = t_s + self.ctxs[0].decision_period_s
            rows = [mgr._rows(tracks) for mgr in self.members]
        p = tracks.p_ne_m
        for k, (mgr, r) in enumerate(zip(self.members, rows)):
            assert r is not None
            mgr._poi_ned_m = ground_point(0.5 * (p[r[0]] + p[r[1]]))
            out[k] = mgr._poi_ned_m
        return out
