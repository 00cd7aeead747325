"""The coordinated team policies, registered by name (imported by :mod:`uav_planner.policy`).

* ``team``: the joint gimbal choice of :class:`~uav_planner.team_gimbal.TeamDwgMpcManager`
  (criterion (18) extended to the team by sequential choice in team order, each aircraft
  counting what the earlier ones will measure) and the assignment of aircraft to target groups
  of :class:`~uav_planner.team.TeamPathPlanner` (k-means on the predicted positions, then
  ``linear_sum_assignment``; Method 2 within each group).  The paper's EKF, as ``method2``:
  against ``method2`` flown solo by every aircraft the difference is the coordination alone.
* ``team-maneuver``: the same decisions with ``holdall``'s tracker options (maneuver gate,
  known area, velocity decay of unseen tracks).
* ``team-holdall``: the targets partitioned among the aircraft as ``team`` does
  (:func:`~uav_planner.team.team_assignment`, re-assigned every ``reassign_period_s``), and
  each aircraft runs ``holdall-v2`` (the previous release's ``holdall``: its manager, planner and
  tracker options) on its own group's tracks only (all tracks while its group is empty):
  coordination by division of labour.  The team policies keep ``holdall-v2`` and its variants
  ``holdall-v2+<x>`` (``team-holdall+<x>``): ``holdall``'s softened search without the
  look-ahead does not pay on ``team3`` (README, "A team of UAVs").
* ``team-holdall+share``: the same, and each aircraft also looks at the other groups' targets
  within its camera's reach (:meth:`TeamHoldAll._mine`).  A target two aircraft can reach may
  then be fixed by both, and their independent GPS drifts average in the shared track; the
  division of labour still keeps every target some aircraft's.
* ``team-holdall+lookahead2`` (and ``+lookahead`` / ``+lookahead4`` / ``+lookahead6``: 3, 4, 6
  s): the same, each aircraft valuing a look by the error its target would have 2 s on
  without it (:func:`~uav_planner.looks.predicted_variance`), so that a group member whose
  cloud is spreading is re-fixed before it crosses the look floor.
* ``team-holdall+relook`` (``+relook20``): the same, a target unseen past its re-look deadline
  (:func:`~uav_planner.looks.relook_deadline_s`, radius 10 m / 20 m) worth a look without
  the floor.
* ``team-holdall+lookahead2+first``: ``+lookahead2``, and a target the team has never fixed
  (its cue only) worth a look without the floor (``HoldAllConfig.unfixed_weight``).
* ``team-holdall+lookahead2+soft5``: ``+lookahead2``, each aircraft's search belief taking a
  frame without a detection as weaker evidence (``holdall-v2+soft5``: detection probability 0.5,
  misses counted over 0.8 of the FOV).
* ``team-holdall+neginfo1`` (``team-holdall+lookahead2+soft5+neginfo1``): ``team-holdall``
  (``+lookahead2+soft5``) whose aircraft's trackers take the tracker's own negative information
  (as ``holdall``'s: detection probability 0.1 over 0.8 of the FOV), of every camera
  frame a tracker applies, its own and the link's (:mod:`uav_tracker.fusion`).
* ``team-holdall+pest`` (``team-holdall+lookahead2+soft5+pest``): ``team-holdall``
  (``+lookahead2+soft5``) whose aircraft's trackers keep the particle estimate of long-unseen
  tracks (300 particles per track, as ``holdall``'s), stepped over every camera frame a tracker
  applies on time (:mod:`uav_tracker.fusion`).
* ``team-holdall+lookahead2+soft5+idlepair+pest``: ``team-holdall+lookahead2+soft5+pest`` whose
  aircraft, when no look of their group is worth anything, hold the midpoint of two members that
  one pose holds (``HoldAllConfig.idle_pair``) instead of the first member: a development variant
  (better on ``team2``'s development seeds, level on ``team3``'s; README, "A team of UAVs").
* ``team-holdall+lookahead2+soft5+pest+bias``: ``team-holdall+lookahead2+soft5+pest`` whose
  aircraft's trackers estimate every aircraft's GPS bias from the tracks instead of considering it
  (``EkfConfig.estimate_gps_bias``, :mod:`uav_tracker.bias_estimate`).

Every aircraft builds its own copy and computes the team's decision from its own tracks and
the navigation solutions it knows, then uses its own row (as a per-aircraft node does); with a
perfect link every copy computes the same decision.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import NavState, TrackArrays, ids_key
from uav_planner.holdall_variants import HOLDALL_V4_TRACKER
from uav_planner.policy import (
    AircraftPolicy,
    FloatArray,
    PlanningContext,
    make_policy,
    register_team,
)
from uav_planner.team import SHARED_ASSIGNMENTS, TeamAssignment, TeamPathPlanner
from uav_planner.team_gimbal import TeamDwgMpcManager


class TeamAircraft(AircraftPolicy):
    """One aircraft of a coordinated team: the team's choice, its own row.

    Args:
        name: the policy name.
        ctxs: every aircraft's planning context, by team index.
        index: this aircraft's team index.
        tracker_options: as :attr:`~uav_planner.policy.Policy.tracker_options`.

    Attributes:
        manager, planner: the team gimbal manager and team path planner this aircraft runs.
    """

    #: :meth:`plan` uses the other aircraft's points of the team choice :meth:`choose` made.
    plan_needs_choose = True

    def __init__(self, name: str, ctxs: Sequence[PlanningContext], index: int,
                 tracker_options: dict[str, Any] | None = None) -> None:
        super().__init__(name, index, tracker_options)
        self.manager = TeamDwgMpcManager(ctxs)
        self.planner = TeamPathPlanner(ctxs)
        self._pois = np.zeros((len(ctxs), 3))

    def choose(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        """This aircraft's row of the team's joint gimbal choice."""
        self._pois = self.manager.choose_team(tracks, navs, t_s)
        return np.array(self._pois[self.index])

    def plan(self, tracks: TrackArrays, navs: Sequence[NavState], poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """This aircraft's goal from the team's assignment of target groups to aircraft."""
        pois = self._pois.copy()
        pois[self.index] = poi_ned_m
        return np.array(self.planner.plan_team(tracks, navs, pois, t_s)[self.index])


@register_team("team")
def team(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """Joint DWG-MPC gimbal choice and target-group assignment, the paper's EKF."""
    return TeamAircraft("team", ctxs, index)


@register_team("team-maneuver")
def team_maneuver(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """``team`` with ``holdall-v2``'s tracker options (``holdall``'s add the tracker's negative information)."""
    return TeamAircraft("team-maneuver", ctxs, index, make_policy("holdall-v2", ctxs[index]).tracker_options)


class TeamHoldAll(AircraftPolicy):
    """One aircraft of ``team-holdall``: ``holdall-v2`` on the targets the team assignment gives it.

    Args:
        ctxs: every aircraft's planning context, by team index.
        index: this aircraft's team index.
        reassign_period_s: how often the targets are re-partitioned (``None``: every decision
            period of the first aircraft).
        share_in_reach: also hold the other groups' targets whose estimate lies within this
            aircraft's reach (the ground distance at which the slant range is the camera's
            range); the name is then ``team-holdall+share``.
        base: the one-UAV policy each aircraft runs on its group (``holdall-v2`` or one of its
            variants ``holdall-v2+<x>``); the name is then ``team-holdall+<x>`` (without
            ``share_in_reach``).
        tracker_extra: tracker options added to the base policy's (e.g. the negative
            information), under the name ``name``.
        name: the policy name (None: from ``share_in_reach`` and ``base`` as above).

    Attributes:
        policy: the aircraft's own ``holdall-v2`` (variant) policy.
        assignment: the latest team assignment (``None`` before the first).
    """

    def __init__(self, ctxs: Sequence[PlanningContext], index: int, reassign_period_s: float | None = None,
                 share_in_reach: bool = False, base: str = "holdall-v2", tracker_extra: dict[str, Any] | None = None,
                 name: str | None = None) -> None:
        if base != "holdall-v2" and not base.startswith("holdall-v2+"):
            raise ValueError(f"team-holdall's base must be holdall-v2 or holdall-v2+<x>, not {base!r}")
        self.policy = make_policy(base, ctxs[index])
        if name is None:
            name = "team-holdall+share" if share_in_reach else "team-holdall" + base.removeprefix("holdall-v2")
        super().__init__(name, index, {**self.policy.tracker_options, **(tracker_extra or {})})
        own = ctxs[index]
        self.reach_m = (math.sqrt(max(own.camera.range_m**2 - own.altitude_m**2, 0.0)) if share_in_reach
                        else None)
        self.ctxs = tuple(ctxs)
        self.period_s = ctxs[0].decision_period_s if reassign_period_s is None else float(reassign_period_s)
        self.assignment: TeamAssignment | None = None
        self._speeds = np.array([c.uav_speed_mps for c in self.ctxs])
        self._next_s = -np.inf
        # the group's rows of the last ids under the last assignment, and the last call's tracks,
        # rows, subset and assignment (choose and plan read the same tracks in a frame: the subset
        # is taken once)
        self._rows_of: tuple[TeamAssignment, bytes, NDArray[np.bool_], NDArray[np.int64]] | None = None
        self._last: tuple[TrackArrays, NDArray[np.bool_], TrackArrays, TeamAssignment | None] | None = None

    def _group_rows(self, tracks: TrackArrays) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
        """Which rows of ``tracks`` are the ids of this aircraft's group, as a mask and as an index
        (computed once per assignment and ids)."""
        assert self.assignment is not None
        key = ids_key(tracks.ids)
        cached = self._rows_of
        if cached is not None and cached[0] is self.assignment and cached[1] == key:
            return cached[2], cached[3]
        keep = np.isin(tracks.ids, self.assignment.ids_of_uav[self.index])
        self._rows_of = (self.assignment, key, keep, np.flatnonzero(keep))
        return keep, self._rows_of[3]

    def _mine(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> TrackArrays:
        if tracks.n == 0:
            return tracks
        if t_s >= self._next_s - 1e-9 or self.assignment is None:
            uav_ne = np.array([nav.p_ned_m[:2] for nav in navs])
            # the team's assignment: every aircraft computes it, one computation for the same inputs
            self.assignment = SHARED_ASSIGNMENTS.assignment(tracks, uav_ne, self._speeds, self.period_s, self.assignment)
            self._next_s = t_s + self.period_s
        last = self._last
        if last is not None and last[0] is tracks and last[3] is self.assignment and self.reach_m is None:
            return last[2]  # choose's subset, for plan: the same tracks and assignment
        keep, rows = self._group_rows(tracks)
        if self.reach_m is None:  # the group's rows, by their index (the mask's rows, a cheaper take)
            if rows.shape[0] == 0:
                return tracks
            mine = TrackArrays(tracks.t_s, tracks.ids.take(rows), tracks.x.take(rows, axis=0),
                               tracks.P.take(rows, axis=0), tracks.last_seen_s.take(rows))
            self._last = (tracks, keep, mine, self.assignment)
            return mine
        if keep.any():
            d = np.linalg.norm(tracks.p_ne_m - navs[self.index].p_ned_m[:2], axis=1)
            keep = keep | (d <= self.reach_m)
        if not keep.any():
            return tracks
        if last is not None and last[0] is tracks and (last[1] is keep or np.array_equal(last[1], keep)):
            return last[2]
        mine = TrackArrays(tracks.t_s, tracks.ids[keep], tracks.x[keep], tracks.P[keep], tracks.last_seen_s[keep])
        self._last = (tracks, keep, mine, self.assignment)
        return mine

    def choose(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        """holdall's look, over the targets of this aircraft's group."""
        return self.policy.manager.choose(self._mine(tracks, navs, t_s), navs[self.index], t_s)

    def plan(self, tracks: TrackArrays, navs: Sequence[NavState], poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """holdall's goal, over the targets of this aircraft's group."""
        return self.policy.planner.plan(self._mine(tracks, navs, t_s), navs[self.index], poi_ned_m, t_s)


@register_team("team-holdall")
def team_holdall(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """``holdall-v2`` per aircraft on the targets the team assignment gives it."""
    return TeamHoldAll(ctxs, index)


@register_team("team-holdall+share")
def team_holdall_share(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """``team-holdall``, each aircraft also holding the other groups' targets within its reach."""
    return TeamHoldAll(ctxs, index, share_in_reach=True)


def _team_on(base: str, tracker_extra: dict[str, Any] | None = None,
             name: str | None = None) -> Callable[[Sequence[PlanningContext], int], AircraftPolicy]:
    """The ``team-holdall+<x>`` factory: ``team-holdall`` whose aircraft run ``holdall-v2+<x>`` (``base``),
    their trackers with ``tracker_extra`` too (named ``name``)."""
    def factory(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
        return TeamHoldAll(ctxs, index, base=base, tracker_extra=tracker_extra, name=name)

    return factory


# team-holdall whose aircraft fly holdall-v2+belief-loiter's path (the search belief kept in reach), with
# the value of a look 2 (3, 4, 6) s on, or with a re-look deadline (radius 10 m, 20 m), or 2 s on and
# the targets never fixed without the floor, or 2 s on with the softened negative information
for _x in ("belief-loiter", "lookahead2", "lookahead", "lookahead4", "lookahead6", "relook", "relook20",
           "lookahead2+first", "lookahead2+soft5"):
    register_team(f"team-holdall+{_x}")(_team_on(f"holdall-v2+{_x}"))
# team-holdall (and the best team policy, +lookahead2+soft5) with holdall-v4's negative information in
# every aircraft's tracker: p_detect 0.1 over 0.8 of the FOV (uav_tracker.fusion)
for _base, _x in (("holdall-v2", ""), ("holdall-v2+lookahead2+soft5", "+lookahead2+soft5")):
    _name = f"team-holdall{_x}+neginfo1"
    register_team(_name)(_team_on(_base, HOLDALL_V4_TRACKER, _name))
# team-holdall (and +lookahead2+soft5, and that with the idle pair pose: holdall-v2's idle_pair) with the
# tracker's particle estimate of long-unseen tracks in every aircraft's tracker (300 particles per track,
# stepped over every camera frame the tracker applies on time; uav_tracker.fusion)
for _base, _x in (("holdall-v2", ""), ("holdall-v2+lookahead2+soft5", "+lookahead2+soft5"),
                  ("holdall-v2+lookahead2+soft5+idlepair", "+lookahead2+soft5+idlepair")):
    register_team(f"team-holdall{_x}+pest")(_team_on(_base, {"particle_estimate_count": 300}, f"team-holdall{_x}+pest"))
# the best team policy whose aircraft's trackers estimate every aircraft's GPS bias from the tracks
# instead of considering it (EkfConfig.estimate_gps_bias; uav_tracker.bias_estimate)
register_team("team-holdall+lookahead2+soft5+pest+bias")(_team_on(
    "holdall-v2+lookahead2+soft5", {"particle_estimate_count": 300, "estimate_gps_bias": True},
    "team-holdall+lookahead2+soft5+pest+bias"))
