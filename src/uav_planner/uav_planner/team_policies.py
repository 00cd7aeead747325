"""The coordinated team policies, registered by name (imported by :mod:`uav_planner.policy`).

* ``team``: the joint gimbal choice of :class:`~uav_planner.dwg_mpc.TeamDwgMpcManager`
  (criterion (18) extended to the team by sequential choice in team order, each aircraft
  counting what the earlier ones will measure) and the assignment of aircraft to target groups
  of :class:`~uav_planner.team.TeamPathPlanner` (k-means on the predicted positions, then
  ``linear_sum_assignment``; Method 2 within each group).  The paper's EKF, as ``method2``:
  against ``method2`` flown solo by every aircraft the difference is the coordination alone.
* ``team-maneuver``: the same decisions with ``holdall``'s tracker options (maneuver gate,
  known area, velocity decay of unseen tracks): the team's best tracker.

Every aircraft builds its own copy and computes the team's decision from its own tracks and
the navigation solutions it knows, then uses its own row (as a per-aircraft node does); with a
perfect link every copy computes the same decision.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from uav_msgs_py.geometry.states import NavState, TrackArrays

from uav_planner.dwg_mpc import TeamDwgMpcManager
from uav_planner.policy import AircraftPolicy, FloatArray, PlanningContext, make_policy, register_team
from uav_planner.team import TeamPathPlanner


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

    def __init__(self, name: str, ctxs: Sequence[PlanningContext], index: int,
                 tracker_options: dict[str, Any] | None = None) -> None:
        super().__init__(name, index, tracker_options)
        self.manager = TeamDwgMpcManager(ctxs)
        self.planner = TeamPathPlanner(ctxs)
        self._pois = np.zeros((len(ctxs), 3))

    def choose(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        self._pois = self.manager.choose_team(tracks, navs, t_s)
        return np.array(self._pois[self.index])

    def plan(self, tracks: TrackArrays, navs: Sequence[NavState], poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        pois = self._pois.copy()
        pois[self.index] = poi_ned_m
        return np.array(self.planner.plan_team(tracks, navs, pois, t_s)[self.index])


@register_team("team")
def team(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """Joint DWG-MPC gimbal choice and target-group assignment, the paper's EKF."""
    return TeamAircraft("team", ctxs, index)


@register_team("team-maneuver")
def team_maneuver(ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """``team`` with ``holdall``'s tracker options."""
    return TeamAircraft("team-maneuver", ctxs, index, make_policy("holdall", ctxs[index]).tracker_options)
