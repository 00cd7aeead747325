"""``holdall``'s path (:mod:`uav_planner.holdall`): fly to the point that keeps every target in reach.

Pure numpy, no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.policy import PlanningContext, ground_point

FloatArray = NDArray[np.float64]
#: A source of the search belief at a frame ``(tracks, nav, t_s)``: (track ids, points (n, M, 2),
#: weights (n, M)), or None.
BeliefView = Callable[[TrackArrays, NavState, float], "tuple[NDArray[np.int64], FloatArray, FloatArray] | None"]


class LoiterPlanner:
    """Fly to the point from which every target stays within reach of the camera.

    The goal minimises ``sum_i w_i max(0, d_i - r_reach)^2 + eps d_i^2`` over a grid spanning the
    targets' estimated positions (then a finer grid around the best), where ``d_i`` is the
    horizontal distance to target i,
    ``r_reach`` is the ground distance at which the slant range is ``reach_fraction`` of the
    camera range, and ``w_i`` grows with the target's uncertainty.  The UAV then circles over the
    goal.  Departs from Eqs. (19)-(23), which fly toward one target and leave the others behind.

    With a ``belief`` (``holdall-v2+belief-loiter``: the gimbal manager's
    :meth:`DwellingManager.belief_at`) the hinge term is the expectation over the search
    belief's weighted points of each target, ``sum_k w_ik max(0, d_ik - r_reach)^2``, and ``d_i``
    is the distance to the belief's mean: the path keeps where a lost target may be in reach,
    not its drifting estimate.  The belief is read every frame (it may step a planner-only copy
    of the manager); without one, or for other tracks, the estimates are used.
    """

    def __init__(self, ctx: PlanningContext, reach_fraction: float = 0.85, grid: int = 15,
                 belief: BeliefView | None = None) -> None:
        if not 0.0 < reach_fraction <= 1.0 or grid < 2:
            raise ValueError("reach_fraction must lie in (0, 1] and grid be at least 2")
        self.ctx = ctx
        self.belief = belief
        slant = reach_fraction * ctx.camera.range_m
        self.reach_m = math.sqrt(max(slant**2 - ctx.altitude_m**2, 1.0))
        self._grid = grid
        self._goal: FloatArray | None = None
        self._next_plan_s = -math.inf
        u = np.linspace(0.0, 1.0, grid)
        self._unit = np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """The point the UAV should fly toward: the loiter point of every target, re-made each decision period.

        Args:
            tracks: the tracker's estimates at ``t_s``.
            nav: the UAV's navigation state.
            poi_ned_m: the gimbal manager's point of interest (the goal when there is no track).
            t_s: the frame's time, s.

        Returns:
            The goal point, NED m, shape (3,).
        """
        if tracks.n == 0:
            return np.asarray(poi_ned_m, dtype=float).copy()
        view = self.belief(tracks, nav, t_s) if self.belief is not None else None  # every frame: it may step a copy
        if self._goal is not None and t_s < self._next_plan_s - 1e-9:
            return self._goal  # re-planned once per decision period: the targets move ~5 m in it
        self._next_plan_s = t_s + self.ctx.decision_period_s
        self._goal = self._plan(tracks, view)
        return self._goal

    @staticmethod
    def _points(tracks: TrackArrays, view: tuple[NDArray[np.int64], FloatArray, FloatArray] | None
                ) -> tuple[FloatArray, FloatArray]:
        """Where each target may be: the belief's points (n, M, 2) and weights (n, M) when ``view``
        is a belief of these tracks, else each track's estimate ((n, 1, 2), weight 1)."""
        if view is not None and np.array_equal(view[0], tracks.ids):
            return view[1], view[2]
        return tracks.p_ne_m[:, None, :], np.ones((tracks.n, 1))

    def _plan(self, tracks: TrackArrays, view: tuple[NDArray[np.int64], FloatArray, FloatArray] | None) -> FloatArray:
        pts, wts = self._points(tracks, view)
        w = 1.0 + np.sqrt(tracks.P[:, 0, 0] + tracks.P[:, 1, 1]) / 10.0
        p = (wts[:, :, None] * pts).sum(axis=1)  # (n, 2)
        lo, hi = p.min(axis=0), p.max(axis=0)
        best = 0.5 * (lo + hi)
        for _ in range(2):  # a grid over the targets' bounding box, then a finer one around its best
            cand = lo + self._unit * (hi - lo)  # (G, 2)
            d = np.linalg.norm(cand[:, None, :] - p[None, :, :], axis=2)  # (G, n)
            dk = np.linalg.norm(cand[:, None, None, :] - pts[None], axis=3)  # (G, n, M)
            hinge = (np.maximum(dk - self.reach_m, 0.0) ** 2 * wts[None]).sum(axis=2)  # (G, n)
            cost = hinge @ w + 1e-3 * (d**2).sum(axis=1)
            best = cand[int(np.argmin(cost))]
            step = (hi - lo) / (self._grid - 1)
            lo, hi = best - step, best + step
        return ground_point(best)
