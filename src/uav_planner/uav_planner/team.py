"""The team's path planner: a partition of the targets among the aircraft, Method 2 within each part.

Method 2 (:mod:`uav_planner.paths`) flown by every aircraft on every track is the uncoordinated
baseline: each aircraft chases the same most rewarding pair, and the targets far from it go
unwatched.  The team planner instead, every decision period,

1. predicts every target's position ``horizon_s`` ahead with the tracker's constant-velocity
   model (:func:`predicted_ne_m`);
2. partitions the targets into ``k = min(m, n)`` groups by k-means on those positions
   (:func:`kmeans_ne`), warm-started from the previous plan's centroids so the groups do not
   relabel from one plan to the next (the first plan seeds by farthest points,
   :func:`farthest_point_seeds`);
3. assigns the groups to the aircraft with :func:`scipy.optimize.linear_sum_assignment`
   minimising the summed travel time ``|c_g - p_u| / V_u`` from each aircraft to its group's
   centroid (:func:`assign_groups`); aircraft beyond ``k`` (more aircraft than targets) join the
   group nearest them in travel time;
4. lets each aircraft fly Method 2 on its own group's tracks (:class:`TeamPathPlanner`).

So every target has an aircraft whose job is to keep it in reach, and no two aircraft chase the
same target unless there are more aircraft than targets.

Why a k-means partition rather than ``linear_sum_assignment`` on Method 2's two-step cost:
the two-step cost (19) of each aircraft is normalised by its own candidates' largest terms, so
the costs of two aircraft are not on one scale and their sum means nothing; and assigning one
target (or one pair) per aircraft leaves ``n - m`` targets to nobody, while a partition gives
every target an owner.  The assignment that remains (groups to aircraft) is a pure travel-time
problem, where ``linear_sum_assignment`` is exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from uav_msgs_py.geometry.states import NavState, TrackArrays, bits_key
from uav_planner.paths import Method2Planner
from uav_planner.policy import PlanningContext

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Most Lloyd iterations of one k-means partition (it stops earlier when the labels settle).
KMEANS_MAX_ITER = 100


def predicted_ne_m(tracks: TrackArrays, horizon_s: float) -> FloatArray:
    """Every target's horizontal position ``horizon_s`` ahead, ``p + T v`` (constant velocity).

    The prediction of the tracker's constant-velocity model (the EKF's ``F``, Eq. (11) as
    resolved in :mod:`uav_tracker.ekf`), without process noise.

    Args:
        tracks: the tracks (estimates ``[x_n, x_e, v_n, v_e, L]``).
        horizon_s: the look-ahead ``T``, seconds (non-negative).

    Returns:
        Predicted positions, shape (n, 2), NED metres.
    """
    return tracks.x[:, 0:2] + float(horizon_s) * tracks.x[:, 2:4]


def farthest_point_seeds(points_ne_m: FloatArray, k: int) -> FloatArray:
    """``k`` initial centroids by farthest-point traversal, deterministic.

    The first seed is the point farthest from the points' mean; each next one is the point
    farthest from every seed so far (ties: the lower row).

    Args:
        points_ne_m: the points, shape (n, 2), ``n >= k >= 1``.
        k: how many seeds.

    Returns:
        Seeds, shape (k, 2) (rows of ``points_ne_m``).
    """
    p = np.asarray(points_ne_m, dtype=float)
    d = np.sum((p - p.mean(axis=0)) ** 2, axis=1)
    rows = [int(np.argmax(d))]
    nearest = np.sum((p - p[rows[0]]) ** 2, axis=1)
    for _ in range(1, k):
        rows.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.sum((p - p[rows[-1]]) ** 2, axis=1))
    return p[rows].copy()


def kmeans_ne(points_ne_m: FloatArray, k: int, init_ne_m: FloatArray | None = None,
              max_iter: int = KMEANS_MAX_ITER) -> tuple[IntArray, FloatArray]:
    """Partition points into ``k`` groups by k-means (Lloyd's iterations), batched and deterministic.

    Each iteration labels every point with its nearest centroid (ties: the lower group) and
    moves each centroid to its group's mean; a group left empty is re-seeded at the point
    farthest from its centroid among the groups of two or more, so every group keeps a point.  Stops when the
    labels settle or after ``max_iter`` iterations.

    Args:
        points_ne_m: the points, shape (n, 2), ``n >= 1``.
        k: how many groups, ``1 <= k <= n``.
        init_ne_m: initial centroids, shape (k, 2) (``None``: :func:`farthest_point_seeds`).
        max_iter: most iterations.

    Returns:
        ``(labels, centroids)``: each point's group, shape (n,), in ``0 .. k-1``, and the
        groups' means, shape (k, 2).

    Raises:
        ValueError: for ``k`` outside ``1 .. n`` or initial centroids of the wrong shape.
    """
    p = np.asarray(points_ne_m, dtype=float)
    n = p.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k-means needs 1 <= k <= n points, got k={k}, n={n}")
    c = farthest_point_seeds(p, k) if init_ne_m is None else np.array(init_ne_m, dtype=float)
    if c.shape != (k, 2):
        raise ValueError(f"initial centroids must have shape ({k}, 2), got {c.shape}")
    labels = np.full(n, -1, dtype=np.int64)
    for _ in range(max(int(max_iter), 1)):
        d2 = np.sum((p[:, None, :] - c[None, :, :]) ** 2, axis=2)  # (n, k)
        new = np.argmin(d2, axis=1).astype(np.int64)
        counts = np.bincount(new, minlength=k)
        for g in np.flatnonzero(counts == 0):  # an empty group takes the worst-fitting point
            fit = d2[np.arange(n), new]
            fit[counts[new] <= 1] = -1.0  # of a group that keeps a point (k <= n: one exists)
            worst = int(np.argmax(fit))
            counts[new[worst]] -= 1
            new[worst] = g
            counts[g] = 1
        if np.array_equal(new, labels):
            break
        labels = new
        sums = np.zeros((k, 2))
        np.add.at(sums, labels, p)
        c = sums / counts[:, None]
    return labels, c


def assign_groups(centroids_ne_m: FloatArray, uav_ne_m: FloatArray, speeds_mps: FloatArray) -> IntArray:
    """Which group each aircraft owns: least summed travel time (``linear_sum_assignment``).

    The cost of aircraft ``u`` owning group ``g`` is its travel time ``|c_g - p_u| / V_u``.  With
    ``m <= k`` aircraft each gets a different group (the optimal assignment); with more aircraft
    than groups, ``k`` of them get the optimal one-to-one assignment and each other aircraft
    joins the group nearest it in travel time.

    Args:
        centroids_ne_m: the groups' centroids, shape (k, 2).
        uav_ne_m: the aircraft's horizontal positions, shape (m, 2).
        speeds_mps: their airspeeds, shape (m,) (positive).

    Returns:
        The group of every aircraft, shape (m,).
    """
    c = np.asarray(centroids_ne_m, dtype=float)
    u = np.asarray(uav_ne_m, dtype=float)
    t = np.sqrt(np.sum((u[:, None, :] - c[None, :, :]) ** 2, axis=2)) / np.asarray(speeds_mps, dtype=float)[:, None]
    rows, cols = linear_sum_assignment(t)
    group: NDArray[np.int64] = np.argmin(t, axis=1).astype(np.int64)  # the spare aircraft's: nearest group
    group[rows] = cols
    return group


@dataclass(frozen=True)
class TeamAssignment:
    """One partition of the targets among the aircraft (:func:`team_assignment`).

    Attributes:
        labels: each track's group, shape (n,) (in the order of ``tracks.ids``).
        centroids_ne_m: the groups' centroids on the predicted positions, shape (k, 2).
        group_of_uav: each aircraft's group, shape (m,).
        ids_of_uav: the target ids each aircraft owns, one array per aircraft.
    """

    labels: IntArray
    centroids_ne_m: FloatArray
    group_of_uav: IntArray
    ids_of_uav: tuple[IntArray, ...]


def team_assignment(tracks: TrackArrays, uav_ne_m: FloatArray, speeds_mps: FloatArray, horizon_s: float,
                    previous: TeamAssignment | None = None) -> TeamAssignment:
    """Partition the tracks into groups and give each aircraft one (module docstring, steps 1-3).

    Args:
        tracks: the team's tracks (at least one).
        uav_ne_m: the aircraft's horizontal positions, shape (m, 2).
        speeds_mps: their airspeeds, shape (m,).
        horizon_s: the look-ahead of the predicted positions, seconds.
        previous: the last plan's assignment; its centroids warm-start k-means when the number
            of groups is unchanged.

    Returns:
        The assignment.

    Raises:
        ValueError: for no tracks or no aircraft.
    """
    m = np.asarray(uav_ne_m).shape[0]
    if tracks.n == 0 or m == 0:
        raise ValueError(f"a team assignment needs tracks and aircraft, got {tracks.n} tracks, {m} aircraft")
    k = min(m, tracks.n)
    init = previous.centroids_ne_m if previous is not None and previous.centroids_ne_m.shape[0] == k else None
    labels, centroids = kmeans_ne(predicted_ne_m(tracks, horizon_s), k, init)
    group = assign_groups(centroids, uav_ne_m, speeds_mps)
    ids = tuple(tracks.ids[labels == g].copy() for g in group)
    return TeamAssignment(labels, centroids, group, ids)


class SharedAssignments:
    """The last few :func:`team_assignment` results by their inputs, to the bit.

    Every aircraft of a team computes the team's assignment from its own tracks and the
    navigation solutions it knows; over a perfect link those inputs are the same for every
    aircraft (the ids, the position and velocity estimates, the aircraft's positions, the last
    assignment's centroids), and so is the assignment.  :meth:`assignment` computes it once and
    hands the same (read-only) result to every later call whose inputs are the same bits: an
    aircraft's assignment is always the one it would have computed itself.

    Args:
        size: how many results are kept (the latest), at least 1.
    """

    def __init__(self, size: int = 4) -> None:
        if int(size) < 1:
            raise ValueError(f"SharedAssignments keeps at least one result, not {size}")
        self.size = int(size)
        self._done: list[tuple[tuple[object, ...], TeamAssignment]] = []

    def assignment(self, tracks: TrackArrays, uav_ne_m: FloatArray, speeds_mps: FloatArray, horizon_s: float,
                   previous: TeamAssignment | None = None) -> TeamAssignment:
        """:func:`team_assignment` of these arguments, computed or, for inputs an earlier call had, its result."""
        key = (bits_key(tracks.ids), bits_key(tracks.x[:, 0:4]), bits_key(np.asarray(uav_ne_m)),
               bits_key(np.asarray(speeds_mps)), float(horizon_s), None if previous is None else bits_key(previous.centroids_ne_m))
        for key_d, done in self._done:
            if key_d == key:
                return done
        out = team_assignment(tracks, uav_ne_m, speeds_mps, horizon_s, previous)
        for a in (out.labels, out.centroids_ne_m, out.group_of_uav, *out.ids_of_uav):
            a.flags.writeable = False  # one result for several aircraft: none may change it
        self._done = [*self._done[1 - self.size:], (key, out)] if self.size > 1 else [(key, out)]
        return out


#: The assignments of the in-process team (:class:`uav_planner.team_policies.TeamHoldAll`'s aircraft).
SHARED_ASSIGNMENTS = SharedAssignments()


def _subset(tracks: TrackArrays, ids: IntArray) -> TrackArrays:
    keep = np.isin(tracks.ids, ids)
    return TrackArrays(tracks.t_s, tracks.ids[keep], tracks.x[keep], tracks.P[keep], tracks.last_seen_s[keep])


class TeamPathPlanner:
    """The team's path planner: :func:`team_assignment` every decision period, Method 2 per group.

    Run one for the whole team in process, or one per aircraft in a graph (each computes the
    team's assignment from its own tracks and the navigation it hears, and flies its own row).

    Args:
        ctxs: every aircraft's planning context, by team index (airspeeds; the first one's
            decision period is the team's).
        horizon_s: look-ahead of the predicted positions (``None``: the decision period).
        **method2: keyword arguments of every aircraft's :class:`~uav_planner.paths.Method2Planner`
            (``beta``, ``weights``, ``normalisation``, ``min_distance_m``).

    Raises:
        ValueError: for no aircraft, a negative or non-finite horizon, or bad Method 2 arguments.

    Attributes:
        members: each aircraft's Method 2 planner (its ``stats`` and ``target_id``).
        assignment: the latest :class:`TeamAssignment` (``None`` before the first plan).
        stats: ``assignments`` made and ``reassignments`` (an aircraft's owned ids changed).
    """

    def __init__(self, ctxs: Sequence[PlanningContext], horizon_s: float | None = None, **method2: Any) -> None:
        if not ctxs:
            raise ValueError("a team path planner needs at least one aircraft's context")
        self.ctxs = tuple(ctxs)
        h = self.ctxs[0].decision_period_s if horizon_s is None else float(horizon_s)
        if not (math.isfinite(h) and h >= 0.0):
            raise ValueError(f"horizon_s must be a non-negative number of seconds, got {horizon_s!r}")
        self.horizon_s = h
        self.members = [Method2Planner(c, **method2) for c in self.ctxs]
        self.assignment: TeamAssignment | None = None
        self.stats = {"assignments": 0, "reassignments": 0}
        self._speeds = np.array([c.uav_speed_mps for c in self.ctxs])
        self._next_plan_s = -math.inf

    def plan_team(self, tracks: TrackArrays, navs: Sequence[NavState], pois_ned_m: FloatArray,
                  t_s: float) -> FloatArray:
        """Every aircraft's goal, NED, shape (m, 3).

        Re-assigns every decision period, or when an aircraft's group has no track left; each
        aircraft then plans with Method 2 on its group's tracks (re-planned on its own period,
        followed between).  With no tracks each goal is the aircraft's point of interest.

        Args:
            tracks: the team's tracks.
            navs: every aircraft's navigation solution, by team index.
            pois_ned_m: every aircraft's point of interest, shape (m, 3).
            t_s: the frame time.

        Returns:
            The goals, by team index.

        Raises:
            ValueError: for a number of navs or points that is not the team's.
        """
        m = len(self.members)
        pois = np.asarray(pois_ned_m, dtype=float)
        if len(navs) != m or pois.shape != (m, 3):
            raise ValueError(f"one nav and one point of interest (m, 3) per aircraft: the team has {m}, "
                             f"got {len(navs)} navs and points {pois.shape}")
        if tracks.n == 0:
            return pois.copy()
        a = self.assignment
        owned_gone = a is None or any(not np.isin(ids, tracks.ids).any() for ids in a.ids_of_uav)
        if t_s >= self._next_plan_s - 1e-9 or owned_gone:
            uav_ne = np.array([nav.p_ned_m[:2] for nav in navs])
            new = team_assignment(tracks, uav_ne, self._speeds, self.horizon_s, a)
            self.stats["assignments"] += 1
            if a is not None and any(not np.array_equal(np.sort(x), np.sort(y))
                                     for x, y in zip(a.ids_of_uav, new.ids_of_uav)):
                self.stats["reassignments"] += 1
            self.assignment = a = new
            self._next_plan_s = t_s + self.ctxs[0].decision_period_s
        assert a is not None
        goals = np.empty((m, 3))
        for u, (planner, nav, ids) in enumerate(zip(self.members, navs, a.ids_of_uav)):
            mine = _subset(tracks, ids)
            goals[u] = planner.plan(mine if mine.n else tracks, nav, pois[u], t_s)
        return goals
