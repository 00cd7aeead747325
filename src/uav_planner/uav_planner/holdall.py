"""``holdall``: a policy that holds every target, built from the paper's ideas plus what it leaves out.

The literal methods (``method1``, ``method2``) lose targets in the canonical scenario: a 2 s pose
change blinds a gimbal that re-decides every second, a target that turns while unseen leaves the
footprint and is never searched for, and a planner that rewards the largest uncertainty chases
estimates that are already wrong.  ``holdall`` is separate pieces, each of which can be
switched off for the ablation (``holdall-no-<piece>``; the dwell, off by default, is switched on
by ``holdall+dwell``; ``holdall-v1`` is the first release's, without the look floor, the pair
poses, the sweep and the particles; ``holdall-v2`` the release after it, this configuration's
defaults, without the softened negative information and with 100 particles; ``holdall-v3`` the
one after (``holdall-v4`` without the tracker's own negative information,
:mod:`uav_tracker.negative_info`, a tracker option the policy turns on); ``holdall-v4`` the
previous release's, ``holdall`` without the tracker's particle estimate of long-unseen tracks
(:class:`uav_tracker.particles.ParticleEstimate`, another tracker option); the registered names
are in :mod:`uav_planner.holdall_variants`):

* **dwell** (:class:`DwellingManager`, off by default, ``holdall+dwell`` turns it on): a look is
  a commitment.  The manager keeps the camera on its focus target until that target has been
  measured for ``dwell_frames`` frames (or its search is exhausted), and only then chooses
  again.  Departs from the paper, which re-decides on a fixed period whatever the camera has
  seen.  Off by default: without it the choice is re-made every frame, with the slew cost as
  the only hysteresis (what it costs is in the README's ablation and docs/design-notes.md).
* **slew-aware choice** (:func:`look_value`): the next focus maximises the information it is
  expected to bring per second, counting the frames a pose change costs (``slew_time_s``) and
  the targets that the same pose would hold besides the focus (the DWG idea of Eq. (17):
  targets close together are worth looking at together).  Departs from Eq. (18), which scores
  one frame and ignores the time a pose change takes.
* **look floor** (``look_floor_m2``): a look is worth the variance above a floor, not the
  variance: a target whose expected squared error is already under the floor (what a look
  would not bring much lower: the GPS drift every fix carries, the held radius) gets no look,
  and the camera moves on to the targets that need one.  Short looks at many targets beat long
  looks at a few: one fix resets a target's error, more frames of the same target add little.
* **look-ahead** (``lookahead_s``, off by default; ``holdall-v2+lookahead2`` etc.): a look is worth
  the expected squared error the target would have ``lookahead_s`` on without it
  (:func:`predicted_variance`: the EKF's constant-velocity prediction, the belief's points moved
  straight on, the turns to come), not the error now, so a target whose cloud is spreading
  is re-fixed before it crosses the floor.  A re-look deadline (``relook_radius_m``, off by
  default; ``holdall-v2+relook``) drops the floor for a target unseen past
  :func:`relook_deadline_s` instead.
* **first fixes** (``unfixed_weight``, off by default; ``holdall-v2+lookahead2+first``): a target
  never fixed (its cue only) has no look floor, so the first looks go to the targets not found
  yet even when their cue's variance is near the floor.
* **pair poses** (:func:`pair_midpoints`): besides each candidate target's own pose, the midpoint
  of every pair of candidates is a candidate pose; its value counts every target it holds, so two
  targets close together are looked at in one pose (one pose change) instead of two.  The focus
  is then the pair's member it holds most of.
* **sweep** (:meth:`DwellingManager._free_steps`): besides the targets' poses, the current
  pointing moved by a free re-aim (within ``follow_margin`` of the pose-change threshold) in
  each of ``sweep_directions`` directions is a candidate pose, valued as any other (no slew in
  its cost).  A search that missed can then move the footprint across the target's cloud one
  frame at a time, where a pose change to the next place blinds the camera for 2 s.  Departs
  from the paper, which has no search.
* **search** (:mod:`uav_planner.search`: :class:`~uav_planner.search.ParticleBelief`, or
  :func:`~uav_planner.search.turn_hypotheses` / :class:`~uav_planner.search.SearchBelief` with
  ``search_particles=0``, the first release's): where a target unseen since its last fix may be,
  as weighted samples moved as the scenario's targets move (any number of turns, reflection at
  the area's edges), or as a mixture of the straight prediction and two lines of one-turn
  hypotheses.  Frames in which a sample lay inside a usable FOV without a detection lower its
  weight (negative information), so the camera goes to where the target still may be.  Departs
  from the paper, whose EKF prediction alone says where to look.
* **softened negative information** (``p_detect`` below its 0.9 and ``miss_fov_scale`` below 1;
  off in the configuration's defaults, on in ``holdall``: 0.5 and 0.8): a frame without a detection is weaker evidence against
  the points it covered.  The frames of one pose share their pointing and attitude errors, so a
  point that one frame wrongly rules out (the target near the footprint's edge, outside the
  real footprint) is ruled out by the next frames too, where independent misses at the
  detection rate would multiply.  A smaller per-frame ``p_detect`` and a footprint shrunk by
  ``miss_fov_scale`` for the misses temper that.
* **loiter** (:class:`LoiterPlanner`): the UAV flies to the point that keeps every estimated
  target within reach of the camera (the most uncertain ones weigh most), so that every target
  stays within reach of the gimbal.  Departs from Eqs. (19)-(23), which fly toward one target and
  leave the others behind.

The tracker is the paper's EKF with three options the policy sets (``Policy.tracker_options``,
all off for the literal methods): the maneuver NIS gate, the edge reflection of the prediction,
and the expected-velocity decay of tracks unseen for more than a second
(``EkfConfig.unseen_velocity_decay_s``): a target that turns by +-theta (random sign) at random
times, mean interval T, has the expected velocity ``v0 exp(-t (1 - cos theta) / T)``, so the
reported position of a lost target stays near where it can be instead of running off along its
last heading (what the option is worth: docs/design-notes.md).

The turn model (theta, T) is the policy's prior of target motion: it comes from the scenario's
targets section through :class:`~uav_planner.policy.PlanningContext`
(``target_turn_angle_rad``, ``target_turn_interval_s``; :meth:`HoldAllConfig.for_context`).

The settings are :class:`~uav_planner.holdall_config.HoldAllConfig`'s (their own module).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.ground import ground_offsets_ned
from uav_msgs_py.geometry.pointing import pointing_angle_rad, pointing_angles_few
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.dwg_mpc import fov_inside
from uav_planner.holdall_config import HoldAllConfig
from uav_planner.looks import (
    look_value,
    pair_midpoints,
    predicted_variance,
    relook_deadline_s,
    sigma_spread,
)
from uav_planner.policy import PlanningContext, ground_point
from uav_planner.search import ParticleBelief, SearchBelief

FloatArray = NDArray[np.float64]


def _fraction_in_view(inside: NDArray[np.bool_]) -> NDArray[Any]:
    """The share of each hypothesis's points in view, (P, M), from :func:`fov_inside`'s (P, M, S)
    (one point: its flag, which is the mean's 0.0 / 1.0 without the reduction)."""
    return inside[:, :, 0] if inside.shape[2] == 1 else inside.mean(axis=2)


class DwellingManager:
    """The ``holdall`` gimbal manager: dwell, slew-aware choice, search (see the module docstring).

    Batched over targets and hypotheses: one FOV test of every (target, hypothesis, sigma point)
    per frame for the miss evidence, and one per candidate set when a choice is made.
    """

    def __init__(self, ctx: PlanningContext, cfg: HoldAllConfig | None = None) -> None:
        self.ctx = ctx
        self.cfg = cfg or HoldAllConfig.for_context(ctx)
        self.belief: SearchBelief | ParticleBelief | None = None
        self.focus: int | None = None  # a row of the tracks
        self.focus_since_s = -math.inf
        self.measured_frames = 0
        self.poi: FloatArray | None = None
        self.blind_until_s = -math.inf
        self.pose_ne_m: FloatArray | None = None  # a pose chosen for more than its focus (a pair)
        self._belief_view: tuple[NDArray[np.int64], FloatArray, FloatArray] | None = None
        self._belief_t_s: float | None = None
        self._miss_camera = ctx.camera.with_fov_scale(self.cfg.miss_fov_scale)  # the footprint misses rule out
        ang = 2.0 * math.pi * np.arange(self.cfg.sweep_directions) / self.cfg.sweep_directions
        self._sweep_dirs = np.column_stack([np.cos(ang), np.sin(ang)])  # (D, 2): the sweep's ground directions
        self._free_step: FloatArray | None = None  # the last point _approach re-aimed to without a pose change

    def _reaim_angle(self, poi_ne_m: FloatArray, nav: NavState) -> FloatArray:
        """The re-aim angle, seen from the UAV, from the current pointing to ground points (C, 2)."""
        pts = np.atleast_2d(poi_ne_m)
        if self.poi is None:
            return np.full(pts.shape[0], np.inf)
        return pointing_angle_rad(ground_offsets_ned(pts, nav.p_ned_m), self.poi - nav.p_ned_m)

    def _is_pose_change(self, poi_ne_m: FloatArray, nav: NavState) -> NDArray[np.bool_]:
        """Which ground points (C, 2) are a pose change away from the current pointing."""
        return self._reaim_angle(poi_ne_m, nav) > self.ctx.slew_threshold_rad

    _APPROACH_STEPS = np.array([1.0, 0.8, 0.6, 0.45, 0.3, 0.2, 0.1])
    _APPROACH_STEPS_LIST = _APPROACH_STEPS.tolist()

    def _approach(self, target_ned_m: FloatArray, nav: NavState) -> FloatArray:
        """Re-centre on a target in view without a pose change: the largest step toward it that is free.

        A detected target lies inside the current footprint, up to half a FOV (15 deg) from its
        centre, while a re-aim of more than a quarter FOV (7.5 deg) costs the 2 s pose change.
        Jumping to the new estimate after a detection, or after the maneuver gate moves it, would
        blind the camera just as it found its target; instead the pointing moves toward the
        estimate by the largest of a few fractions of the way whose re-aim angle stays within
        ``follow_margin`` of the threshold (a few frames to centre it).  Following, not a sweep:
        the point stays on the way to a target that is being seen.
        """
        if self.poi is None or not self.cfg.use_smooth_follow:
            return target_ned_m
        # the steps' points and their re-aim angles (:meth:`_reaim_angle`) with Python floats: the
        # same operations as on arrays, ``poi + s (target - poi)`` per entry, the same numbers;
        # the steps in order, each angle alone (the same angle however many are taken at once),
        # up to the first free one (most often the whole way)
        q0, q1, q2 = self.poi.tolist()
        u0, u1, u2 = nav.p_ned_m.tolist()
        d0, d1 = float(target_ned_m[0]) - q0, float(target_ned_m[1]) - q1
        pointing = (q0 - u0, q1 - u1, q2 - u2)
        limit = self.cfg.follow_margin * self.ctx.slew_threshold_rad
        for s in self._APPROACH_STEPS_LIST:
            c0, c1 = q0 + s * d0, q1 + s * d1
            if float(pointing_angles_few([(c0 - u0, c1 - u1, -u2)], pointing)[0]) <= limit:  # the largest free step
                self._free_step = np.array([c0, c1, 0.0])
                return self._free_step
        return target_ned_m  # too far for small steps: a pose change

    def _free_steps(self, nav: NavState) -> FloatArray:
        """Ground points a free re-aim away from the current pointing, one per direction, (D, 2).

        In each of ``sweep_directions`` directions on the ground, the farthest of a few steps
        whose re-aim angle stays within ``follow_margin`` of the pose-change threshold (no
        blind frames): a look there sweeps the footprint across the ground, one frame at a time,
        where a pose change costs ``slew_time_s``.  Only points within the camera's range of
        the UAV are kept (a free step grows with the slant range, so steps from a far pointing
        would otherwise walk it off toward the horizon).  Empty before the first command.
        """
        if self.poi is None:
            return np.zeros((0, 2))
        limit = self.cfg.follow_margin * self.ctx.slew_threshold_rad
        reach = 2.0 * float(np.linalg.norm(self.poi - nav.p_ned_m)) * math.tan(limit)
        cand = self.poi[None, None, :2] + (reach * self._APPROACH_STEPS)[:, None, None] * self._sweep_dirs[None]  # (S, D, 2)
        ok = (self._reaim_angle(cand.reshape(-1, 2), nav) <= limit).reshape(cand.shape[:2])
        first = np.argmax(ok, axis=0)  # the largest free step per direction
        keep = ok.any(axis=0)
        out: FloatArray = cand[first[keep], np.flatnonzero(keep)]
        slant = np.hypot(np.linalg.norm(out - nav.p_ned_m[:2], axis=1), nav.p_ned_m[2])
        kept: FloatArray = out[slant <= self.ctx.camera.range_m]
        return kept

    def _coverage(self, cand_ne_m: FloatArray, spread: FloatArray, wts: FloatArray, nav: NavState) -> FloatArray:
        """Probability mass of every target inside each candidate pose's FOV, shape (C, n)."""
        poses, rows, inside = fov_inside(cand_ne_m, spread, nav, self.ctx.camera)
        # a pair left out holds none of its target's points: its mass is the sum of zero fractions
        mass: FloatArray = np.repeat((0.0 * wts).sum(axis=1)[None, :], cand_ne_m.shape[0], axis=0)
        frac = _fraction_in_view(inside)
        mass[poses, rows] = (frac * wts[rows]).sum(axis=1)
        return mass

    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> FloatArray:
        """The ground point the camera should look at now: the focus target's best look.

        Updates the miss evidence of every target from the last frame, re-anchors the measured ones
        and keeps the focus, or chooses a new one by :func:`look_value` when it is done.

        Args:
            tracks: the tracker's estimates at ``t_s``.
            nav: the UAV's navigation state.
            t_s: the frame's time, s.

        Returns:
            The point of interest, NED m, shape (3,) (on the ground).
        """
        if tracks.n == 0:
            return ground_point(nav.p_ned_m[:2])
        if self.belief is None or not _same_ids(self.belief.ids, tracks.ids):
            self.belief = (ParticleBelief(tracks.ids, self.cfg, self.ctx.area_half_width_m)
                           if self.cfg.search_particles > 0 else SearchBelief(tracks.ids, self.cfg))
            self.focus = None
        b = self.belief
        seen_now = tracks.last_seen_s >= t_s - 1e-9
        b.anchor(seen_now | ~b.anchored, tracks, t_s)
        pts, wts = self._hypotheses(tracks, t_s)
        usable = t_s >= self.blind_until_s - 1e-9 and self.poi is not None
        if usable and self.cfg.use_search and not seen_now.all():
            # the camera looked at self.poi during the last frame: misses are evidence
            spread = self._spread(pts, tracks.P_ne)
            assert self.poi is not None  # usable implies a previous command
            _, rows, inside = fov_inside(self.poi[None, :2], spread, nav, self._miss_camera)
            inside_fraction = np.zeros(spread.shape[:2])  # a target left out: no point in view
            inside_fraction[rows] = _fraction_in_view(inside)
            b.record_miss(~seen_now, inside_fraction)
            if isinstance(b, ParticleBelief) and self.cfg.reseed_mass > 0.0:
                b.reseed(tracks)  # in place: pts are b.p
            wts = b.posterior()
        if self.cfg.use_search:
            self._belief_view, self._belief_t_s = (tracks.ids, pts, wts), t_s
        if self.focus is not None and seen_now[self.focus]:
            self.measured_frames += 1
        if not usable and self.poi is not None:
            return self.poi  # slewing: hold the command, nothing to learn yet
        if self._focus_done(tracks, t_s):
            self._choose_focus(tracks, nav, t_s, pts, wts)
        poi = self._pointing_for_focus(tracks, nav, pts, wts)
        free = poi is self._free_step and self.cfg.follow_margin < 1.0  # a free step of _approach is no pose change
        if not free and self._is_pose_change(poi[:2], nav)[0]:
            self.blind_until_s = t_s + self.ctx.slew_time_s  # as the sensor counts it
        self.poi = poi
        return poi

    def belief_at(self, tracks: TrackArrays, nav: NavState,
                  t_s: float) -> tuple[NDArray[np.int64], FloatArray, FloatArray] | None:
        """The search belief at frame ``t_s``: track ids (n,), points (n, M, 2), weights (n, M).

        When :meth:`choose` has not run at ``t_s`` (a copy of the policy that only plans, as the
        graph's path planner node holds), it runs here on the same inputs first, so that copy's
        belief is the one the gimbal manager has.  ``None`` with the search off or no tracks.
        """
        if self._belief_t_s is None or abs(self._belief_t_s - t_s) > 1e-9:
            self.choose(tracks, nav, t_s)
        return self._belief_view if self._belief_t_s is not None and abs(self._belief_t_s - t_s) <= 1e-9 else None

    def _spread(self, pts: FloatArray, P_ne: FloatArray) -> FloatArray:
        """The points a pose must hold, (n, M, S, 2): particles as they are (they were drawn
        from P), turn hypotheses with their track's sigma points (:func:`sigma_spread`)."""
        if isinstance(self.belief, ParticleBelief) and self.cfg.use_search:
            return pts[:, :, None, :]
        return sigma_spread(pts, P_ne)

    def _hypotheses(self, tracks: TrackArrays, t_s: float) -> tuple[FloatArray, FloatArray]:
        if self.cfg.use_search:
            assert self.belief is not None
            return self.belief.hypotheses(t_s)
        return tracks.p_ne_m[:, None, :], np.ones((tracks.n, 1))

    def _focus_done(self, tracks: TrackArrays, t_s: float) -> bool:
        if self.focus is None:
            return True
        if not self.cfg.use_dwell:
            return True  # re-decide every frame (hysteresis only through the slew cost)
        if self.measured_frames >= self.cfg.dwell_frames:
            P = tracks.P[self.focus]
            sigma_v = math.sqrt(max(float(P[2, 2] + P[3, 3]), 0.0))
            if sigma_v <= self.cfg.dwell_velocity_sigma_mps or self.measured_frames >= self.cfg.max_dwell_frames:
                return True
        if t_s - self.focus_since_s > self.cfg.max_look_s:
            return True  # give up on this look (out of reach, or lost): choose again
        return self.cfg.use_search and self.belief is not None and bool(self.belief.mass[self.focus] < 1e-3)

    @staticmethod
    def _variances(tracks: TrackArrays, pts: FloatArray, wts: FloatArray) -> FloatArray:
        """Per-target expected squared error: EKF position variance plus hypothesis spread (n,)."""
        return predicted_variance(tracks.P, pts, None, wts, 0.0, 0.0, 0.0)

    def _choose_focus(self, tracks: TrackArrays, nav: NavState, t_s: float, pts: FloatArray,
                      wts: FloatArray) -> None:
        """The next focus by :func:`look_value`, discounting targets whose search is exhausted.

        The posterior weights are renormalised, so a target whose every hypothesis has been
        searched in vain still looks like a fine place to look; but the miss evidence says the
        target is not where the hypotheses are.  With a prior ``eps`` that the target is outside
        them, the probability that it is inside is ``mass / (mass + eps)`` (``mass``: the prior
        mass the misses left); each target's coverage is scaled by it, so the camera does not
        slew, again and again, to a target it cannot find.  Departs from the paper (no search).
        """
        if self.cfg.lookahead_s > 0.0:
            vel = self.belief.v if isinstance(self.belief, ParticleBelief) and self.cfg.use_search else None
            var = predicted_variance(tracks.P, pts, vel, wts, self.cfg.lookahead_s, self.cfg.turn_angle_rad,
                                     self.cfg.turn_rate_per_s)
        else:
            var = self._variances(tracks, pts, wts)
        # candidate poses: the own best pose (hypothesis mean) of the most uncertain targets; the
        # best look is one of them, and scoring only these keeps a decision cheap for many targets
        k = self.cfg.max_focus_candidates
        cand = np.arange(tracks.n) if tracks.n <= k else np.argsort(-var, kind="stable")[:k]
        floor: FloatArray | float = self.cfg.look_floor_m2  # one scalar for every target, unless a target's is lowered (np.where below)
        if self.cfg.relook_radius_m > 0.0:
            deadline = relook_deadline_s(np.linalg.norm(tracks.x[:, 2:4], axis=1), self.cfg.relook_radius_m,
                                         self.cfg.turn_angle_rad, self.cfg.turn_rate_per_s)
            floor = np.where(t_s - tracks.last_seen_s > deadline, 0.0, floor)
        unfixed = np.isneginf(tracks.last_seen_s) if self.cfg.unfixed_weight > 0.0 else None
        if unfixed is not None:
            floor = np.where(unfixed, 0.0, floor)
        if self.cfg.gain_power != 1.0:  # the error's power above the floor's (1: the squared error)
            gain = np.maximum(np.maximum(var, 0.0)**self.cfg.gain_power - floor**self.cfg.gain_power, 0.0)
        else:
            gain = np.maximum(var - floor, 0.0)
        if unfixed is not None:
            gain = np.where(unfixed, self.cfg.unfixed_weight * gain, gain)
        if not gain.any():  # no target is worth a look: every pose is worth 0, and the first is chosen
            pair = self._idle_pair(tracks, nav, cand, pts, wts) if self.cfg.idle_pair and cand.shape[0] > 1 else None
            self.focus, self.pose_ne_m = pair if pair is not None else (int(cand[0]), None)
            self.focus_since_s = t_s
            self.measured_frames = 0
            return
        means = (wts[cand, :, None] * pts[cand]).sum(axis=1)
        if self.cfg.pair_poses and cand.shape[0] > 1:
            means = np.vstack([means, pair_midpoints(means)])
        if self.cfg.sweep_poses and self.cfg.use_search:
            means = np.vstack([means, self._free_steps(nav)])
        cov = self._coverage(means, self._spread(pts, tracks.P_ne), wts, nav)  # (C, n)
        if self.cfg.use_search and self.cfg.exhausted_eps > 0.0 and self.belief is not None:
            mass = self.belief.mass
            cov = cov * (mass / (mass + self.cfg.exhausted_eps))[None, :]
        slewing = (self._is_pose_change(means, nav) if self.cfg.use_slew_cost
                   else np.zeros(means.shape[0], bool))
        dwell_s = self.cfg.dwell_frames * self.ctx.frame_period_s
        best = int(np.argmax(look_value(gain, cov, slewing, self.ctx.slew_time_s, dwell_s)))
        if best >= cand.shape[0]:  # a pair or sweep pose: the focus is the candidate it holds most of
            best_rows = cand
            self.focus = int(best_rows[np.argmax(cov[best, cand] * gain[cand])])
            self.pose_ne_m = means[best]
        else:
            self.focus = int(cand[best])
            self.pose_ne_m = None
        self.focus_since_s = t_s
        self.measured_frames = 0

    #: ``idle_pair``: a pair's pose is held when its two members' coverage sums to at least this.
    IDLE_PAIR_HELD = 1.8

    def _idle_pair(self, tracks: TrackArrays, nav: NavState, cand: NDArray[np.intp], pts: FloatArray,
                   wts: FloatArray) -> tuple[int, FloatArray] | None:
        """The focus and pose to hold when no look is worth anything and one pose holds two
        candidates (``HoldAllConfig.idle_pair``): the pair's midpoint that holds the most of the
        two, its focus the member it holds most of; None when no pair is held well enough."""
        means = (wts[cand, :, None] * pts[cand]).sum(axis=1)
        mids = pair_midpoints(means)
        cov = self._coverage(mids, self._spread(pts, tracks.P_ne), wts, nav)[:, cand]  # (pairs, candidates)
        i, j = np.triu_indices(cand.shape[0], k=1)  # pair_midpoints' order of the pairs
        pairs = np.arange(mids.shape[0])
        held = cov[pairs, i] + cov[pairs, j]
        best = int(np.argmax(held))
        if held[best] < self.IDLE_PAIR_HELD:
            return None
        a, b = int(i[best]), int(j[best])
        focus = int(cand[a] if cov[best, a] >= cov[best, b] else cand[b])
        return focus, mids[best]

    def _pointing_for_focus(self, tracks: TrackArrays, nav: NavState, pts: FloatArray,
                            wts: FloatArray, max_candidates: int = 12) -> FloatArray:
        assert self.focus is not None
        row = self.focus
        if self.pose_ne_m is not None:
            return self._approach(ground_point(self.pose_ne_m), nav)
        seen_recently = tracks.last_seen_s[row] >= tracks.t_s - 2 * self.ctx.frame_period_s
        if seen_recently or not self.cfg.use_search:
            # follow the estimate (small re-aims are free)
            return self._approach(ground_point(tracks.x[row, :2]), nav)
        # candidates: the focus's most probable hypotheses and their mean, scored by the share of
        # the focus's probability mass each would hold
        order = np.argsort(-wts[row])[:max_candidates]
        mean = (wts[row, :, None] * pts[row]).sum(axis=0)
        cand = np.vstack([pts[row, order], mean[None, :]])
        sel = slice(row, row + 1)  # the focus's own hypotheses only: the search is for it
        score = self._coverage(cand, self._spread(pts[sel], tracks.P_ne[sel]), wts[sel], nav)[:, 0]
        if self.poi is not None and self.cfg.use_slew_cost:
            # staying on the current pose costs no slew: prefer it unless a move pays
            score = score * np.where(self._is_pose_change(cand, nav), 0.5, 1.0)
        return ground_point(cand[int(np.argmax(score))])


def _same_ids(a: NDArray[np.int64], b: NDArray[np.int64]) -> bool:
    """``np.array_equal`` of two id arrays: by their bytes when they share an integer dtype (cheaper per call)."""
    if a.dtype == b.dtype and a.dtype.kind in "iu":
        return a.shape == b.shape and a.tobytes() == b.tobytes()
    return bool(np.array_equal(a, b))
