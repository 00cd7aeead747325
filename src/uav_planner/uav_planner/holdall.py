"""``holdall``: a policy that holds every target, built from the paper's ideas plus what it leaves out.

The literal methods (``method1``, ``method2``) lose targets in the canonical scenario: a 2 s pose
change blinds a gimbal that re-decides every second, a target that turns while unseen leaves the
footprint and is never searched for, and a planner that rewards the largest uncertainty chases
estimates that are already wrong.  ``holdall`` is four separate pieces, each of which can be
switched off for the ablation (``holdall-no-<piece>``):

* **dwell** (:class:`DwellingManager`): a look is a commitment.  The manager keeps the camera on
  its focus target until that target has been measured for ``dwell_frames`` frames (or its
  search is exhausted), and only then chooses again.  Departs from the paper, which re-decides
  on a fixed period whatever the camera has seen.
* **slew-aware choice** (:func:`look_value`): the next focus maximises the information it is
  expected to bring per second, counting the frames a pose change costs (``slew_time_s``) and
  the targets that the same pose would hold besides the focus (the DWG idea of Eq. (17):
  targets close together are worth looking at together).  Departs from Eq. (18), which scores
  one frame and ignores the time a pose change takes.
* **search** (:func:`turn_hypotheses`, :class:`SearchBelief`): a target unseen since ``t0`` may
  have turned by +-``turn_angle`` at any time since; its position is a mixture of the straight
  prediction and two lines of turn hypotheses.  Frames in which a hypothesis lay inside a usable
  FOV without a detection lower its weight (negative information), so the camera goes to where
  the target still may be.  Departs from the paper, whose EKF prediction alone says where to look.
* **loiter** (:class:`LoiterPlanner`): the UAV flies toward an uncertainty-weighted centre of the
  targets, pulled toward the focus only when the focus is out of sensor range, so that every
  target stays within reach of the gimbal.  Departs from Eqs. (19)-(23), which fly toward one
  target and leave the others behind.

The tracker is the paper's EKF, unchanged: everything here is on the decision side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import NavState, TrackArrays

from uav_planner.dwg_mpc import fov_membership
from uav_planner.policy import FlyToPoiPlanner, PlanningContext, Policy, ground_point, register

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HoldAllConfig:
    """Parameters of ``holdall`` (defaults chosen, see each piece's docstring).

    Attributes:
        dwell_frames: frames of measurement before the focus may move on.
        dwell_velocity_sigma_mps: ... and until the track's velocity is known this well
            (after a maneuver the filter needs a longer look to learn the new velocity);
        max_dwell_frames: ... but never longer than this.
        turn_angle_rad: the turn the search assumes a target may make (the scenario's +-90 deg).
        turn_rate_per_s: prior rate of turns (1 / mean interval between turns, 1/30 s).
        hypothesis_step_s: spacing of the turn-time hypotheses.
        max_unseen_s: the search horizon (hypotheses older than this are not extended).
        p_detect: probability of a detection of a target inside a usable FOV.
        max_look_s: the longest a focus is kept without its dwell being met (slew included).
        use_dwell, use_slew_cost, use_search, use_loiter, use_maneuver: the ablation switches.
        maneuver_nis_gate: the tracker's maneuver gate (see ``EkfConfig.maneuver_nis_gate``).
    """

    dwell_frames: int = 5
    dwell_velocity_sigma_mps: float = 0.7
    max_dwell_frames: int = 30
    turn_angle_rad: float = math.pi / 2
    turn_rate_per_s: float = 1.0 / 30.0
    hypothesis_step_s: float = 0.5
    max_unseen_s: float = 40.0
    p_detect: float = 0.9
    max_look_s: float = 8.0
    use_dwell: bool = True
    use_slew_cost: bool = True
    use_search: bool = True
    use_loiter: bool = True
    use_maneuver: bool = True
    maneuver_nis_gate: float = 16.27  # chi-square, 3 dof, 99.9%

    def __post_init__(self) -> None:
        if self.dwell_frames < 1:
            raise ValueError(f"dwell_frames must be at least 1, got {self.dwell_frames}")
        if not 0.0 < self.p_detect < 1.0:
            raise ValueError(f"p_detect must lie in (0, 1), got {self.p_detect}")
        if self.hypothesis_step_s <= 0.0 or self.max_unseen_s <= 0.0 or self.turn_rate_per_s < 0.0:
            raise ValueError("hypothesis_step_s and max_unseen_s must be positive, turn_rate_per_s non-negative")


def turn_hypotheses(p0_ne_m: FloatArray, v0_ne_mps: FloatArray, unseen_s: float, turn_angle_rad: float,
                    step_s: float, turn_rate_per_s: float) -> tuple[FloatArray, FloatArray]:
    """Where a target last seen at ``p0`` moving at ``v0`` may be ``unseen_s`` later.

    Hypothesis 0 goes straight on (the EKF's prediction).  Hypotheses ``1 + 2j`` and ``2 + 2j``
    turn left and right by ``turn_angle_rad`` at ``tau_j = j * step_s``:
    ``p = p0 + v0 tau_j + R(+-angle) v0 (unseen - tau_j)``.  Prior weights follow a Poisson
    turn process of rate ``lambda``: ``exp(-lambda unseen)`` for straight, the rest split evenly
    over the turn times (each side half).  One turn at most: targets turn every 20-40 s.  (Folding
    the hypotheses back at the area's edges, as the tracker's prediction does, was measured
    worse: 59.8/58.0 m against 53.5/53.3 m north/east over 30 runs.)

    Returns:
        ``(points (1 + 2J, 2), prior weights (1 + 2J,))``, weights summing to one.
    """
    J = int(math.floor(max(unseen_s, 0.0) / step_s)) + 1 if unseen_s > 0.0 else 0
    tau = step_s * np.arange(J)
    pts = np.empty((1 + 2 * J, 2))
    pts[0] = p0_ne_m + v0_ne_mps * unseen_s
    c, s = math.cos(turn_angle_rad), math.sin(turn_angle_rad)
    v_left = np.array([c * v0_ne_mps[0] - s * v0_ne_mps[1], s * v0_ne_mps[0] + c * v0_ne_mps[1]])
    v_right = np.array([c * v0_ne_mps[0] + s * v0_ne_mps[1], -s * v0_ne_mps[0] + c * v0_ne_mps[1]])
    if J:
        base = p0_ne_m + tau[:, None] * v0_ne_mps
        rest = (unseen_s - tau)[:, None]
        pts[1::2] = base + rest * v_left
        pts[2::2] = base + rest * v_right
    w = np.empty(1 + 2 * J)
    w[0] = math.exp(-turn_rate_per_s * unseen_s)
    if J:
        w[1:] = (1.0 - w[0]) / (2 * J)
    return pts, w / w.sum()


@dataclass
class SearchBelief:
    """The search state of one target: its anchor (last measured state) and miss evidence.

    ``log_miss[k]`` accumulates ``log(1 - p_d)`` for every usable frame in which hypothesis ``k``
    lay inside the FOV and the target was not detected.  Hypotheses keep their index as the
    unseen time grows (turn time ``tau_j`` is fixed relative to the anchor), so the evidence
    stays attached to the right hypothesis.
    """

    t0_s: float
    p0_ne_m: FloatArray
    v0_ne_mps: FloatArray
    log_miss: FloatArray = field(default_factory=lambda: np.zeros(1))

    def hypotheses(self, t_s: float, cfg: HoldAllConfig) -> tuple[FloatArray, FloatArray]:
        """Hypothesis points and posterior weights (prior x miss evidence), normalised."""
        unseen = min(t_s - self.t0_s, cfg.max_unseen_s)
        pts, w = turn_hypotheses(self.p0_ne_m, self.v0_ne_mps, unseen, cfg.turn_angle_rad,
                                 cfg.hypothesis_step_s, cfg.turn_rate_per_s)
        if self.log_miss.shape[0] < w.shape[0]:
            self.log_miss = np.concatenate([self.log_miss, np.zeros(w.shape[0] - self.log_miss.shape[0])])
        w = w * np.exp(self.log_miss[: w.shape[0]])
        total = w.sum()
        return pts, (w / total if total > 0 else np.full_like(w, 1.0 / w.shape[0]))

    def record_miss(self, inside_fraction: FloatArray, p_detect: float) -> None:
        """Negative information: a usable frame without a detection.

        ``inside_fraction[k]`` is how much of hypothesis ``k``'s uncertainty lay inside the FOV;
        its weight is multiplied by ``1 - p_detect * inside_fraction[k]``.
        """
        k = inside_fraction.shape[0]
        self.log_miss[:k] += np.log1p(-p_detect * inside_fraction)

    def exhausted(self, t_s: float, cfg: HoldAllConfig, floor: float = 1e-3) -> bool:
        """True when the miss evidence has ruled out nearly all prior mass (search failed)."""
        unseen = min(t_s - self.t0_s, cfg.max_unseen_s)
        _, prior = turn_hypotheses(self.p0_ne_m, self.v0_ne_mps, unseen, cfg.turn_angle_rad,
                                   cfg.hypothesis_step_s, cfg.turn_rate_per_s)
        n = prior.shape[0]
        return float((prior * np.exp(self.log_miss[:n])).sum()) < floor


def look_value(variance_m2: FloatArray, covered: FloatArray, slewing: bool, slew_s: float,
               dwell_s: float) -> float:
    """Expected information of a look per second of camera time.

    ``sum_i var_i * covered_i / (dwell + slew)``: every target the pose would hold contributes
    its current positional variance times the probability that it is inside (its hypothesis
    weight within the FOV); a pose change adds ``slew_s`` blind seconds to the cost.
    """
    return float(variance_m2 @ covered) / (dwell_s + (slew_s if slewing else 0.0))


class DwellingManager:
    """The ``holdall`` gimbal manager: dwell, slew-aware choice, search (see the module docstring)."""

    def __init__(self, ctx: PlanningContext, cfg: HoldAllConfig | None = None) -> None:
        self.ctx = ctx
        self.cfg = cfg or HoldAllConfig()
        self.beliefs: dict[int, SearchBelief] = {}
        self.focus: int | None = None
        self.focus_since_s = -math.inf
        self.measured_frames = 0
        self.poi: FloatArray | None = None
        self.blind_until_s = -math.inf
        self._last_t: float | None = None

    # --- bookkeeping -------------------------------------------------------------------
    def _refresh_beliefs(self, tracks: TrackArrays, t_s: float) -> NDArray[np.bool_]:
        """Re-anchor the beliefs of the tracks measured this frame; returns that mask."""
        seen_now = tracks.last_seen_s >= t_s - 1e-9
        for k, tid in enumerate(tracks.ids.tolist()):
            b = self.beliefs.get(tid)
            if b is None or seen_now[k]:
                t0 = t_s if seen_now[k] or not math.isfinite(tracks.last_seen_s[k]) else float(tracks.last_seen_s[k])
                # anchor at the current estimate, back-dated to the last measurement
                p = tracks.x[k, :2] - tracks.x[k, 2:4] * (t_s - t0)
                self.beliefs[tid] = SearchBelief(t0, p.copy(), tracks.x[k, 2:4].copy())
        return seen_now

    def _hypotheses(self, tracks: TrackArrays, t_s: float) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """All targets' hypotheses: points (N, 2), weights (N,) per target, owner row (N,).

        Each hypothesis point stands for a Gaussian with the track's horizontal covariance:
        it is spread into five points (itself and +-1 sigma along the principal axes of
        ``P_ne``), so that a pose only counts a target as covered when its uncertainty is.
        """
        pts, wts, own = [], [], []
        for k, tid in enumerate(tracks.ids.tolist()):
            if self.cfg.use_search:
                p, w = self.beliefs[tid].hypotheses(t_s, self.cfg)
            else:
                p, w = tracks.x[k:k + 1, :2], np.ones(1)
            pts.append(p)
            wts.append(w)
            own.append(np.full(w.shape[0], k))
        P, W, O = np.concatenate(pts), np.concatenate(wts), np.concatenate(own)
        evals, evecs = np.linalg.eigh(tracks.P_ne)  # (n, 2), (n, 2, 2)
        axes = evecs * np.sqrt(np.maximum(evals, 0.0))[:, None, :]  # columns: sigma axes
        offsets = np.stack([np.zeros((tracks.n, 2)), axes[:, :, 0], -axes[:, :, 0], axes[:, :, 1],
                            -axes[:, :, 1]], axis=1)  # (n, 5, 2)
        P5 = (P[:, None, :] + offsets[O]).reshape(-1, 2)
        return P5, np.repeat(W / 5.0, 5), np.repeat(O, 5)

    def _is_pose_change(self, poi: FloatArray, nav: NavState) -> bool:
        if self.poi is None:
            return True
        a = poi - nav.p_ned_m
        b = self.poi - nav.p_ned_m
        c = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
        return math.acos(max(-1.0, min(1.0, c))) > self.ctx.slew_threshold_rad

    # --- the decision ------------------------------------------------------------------
    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> FloatArray:
        if tracks.n == 0:
            return ground_point(nav.p_ned_m[:2])
        seen_now = self._refresh_beliefs(tracks, t_s)
        pts, wts, own = self._hypotheses(tracks, t_s)
        usable = t_s >= self.blind_until_s - 1e-9 and self.poi is not None
        if usable and self.cfg.use_search:
            # the camera looked at self.poi during the last frame: misses are evidence
            inside = fov_membership(self.poi[None, :2], pts, nav, self.ctx.camera)[0]
            for k, tid in enumerate(tracks.ids.tolist()):
                if not seen_now[k]:
                    frac = inside[own == k].reshape(-1, 5).mean(axis=1)  # 5 sigma points each
                    self.beliefs[tid].record_miss(frac, self.cfg.p_detect)
            pts, wts, own = self._hypotheses(tracks, t_s)
        if self.focus is not None and self.focus in tracks.ids:
            row = int(np.flatnonzero(tracks.ids == self.focus)[0])
            if seen_now[row]:
                self.measured_frames += 1
        if not usable and self.poi is not None:
            return self.poi  # slewing: hold the command, nothing to learn yet
        if self._focus_done(tracks, t_s):
            self._choose_focus(tracks, nav, t_s, pts, wts, own)
        poi = self._pointing_for_focus(tracks, nav, pts, wts, own)
        if self._is_pose_change(poi, nav):
            self.blind_until_s = t_s + self.ctx.frame_period_s + self.ctx.slew_time_s
        self.poi = poi
        return poi

    def _focus_done(self, tracks: TrackArrays, t_s: float) -> bool:
        if self.focus is None or self.focus not in tracks.ids:
            return True
        if not self.cfg.use_dwell:
            return True  # re-decide every frame (hysteresis only through the slew cost)
        if self.measured_frames >= self.cfg.dwell_frames:
            row = int(np.flatnonzero(tracks.ids == self.focus)[0])
            sigma_v = math.sqrt(max(float(tracks.P[row, 2, 2] + tracks.P[row, 3, 3]), 0.0))
            if sigma_v <= self.cfg.dwell_velocity_sigma_mps or self.measured_frames >= self.cfg.max_dwell_frames:
                return True
        if t_s - self.focus_since_s > self.cfg.max_look_s:
            return True  # give up on this look (out of reach, or lost): choose again
        return self.cfg.use_search and self.beliefs[self.focus].exhausted(t_s, self.cfg)

    def _variances(self, tracks: TrackArrays, pts: FloatArray, wts: FloatArray, own: NDArray[np.int64]) -> FloatArray:
        """Per-target expected squared error: EKF position variance plus hypothesis spread."""
        n = tracks.n
        var = tracks.P[:, 0, 0] + tracks.P[:, 1, 1]
        mean = np.zeros((n, 2))
        np.add.at(mean, own, wts[:, None] * pts)
        d2 = ((pts - mean[own]) ** 2).sum(axis=1)
        spread = np.zeros(n)
        np.add.at(spread, own, wts * d2)
        return var + spread

    def _candidates(self, pts: FloatArray, wts: FloatArray, own: NDArray[np.int64], row: int,
                    max_candidates: int = 12) -> FloatArray:
        """Candidate pointings for a target: its most probable hypotheses (plus their mean)."""
        sel = np.flatnonzero(own == row)
        order = sel[np.argsort(-wts[sel])][:max_candidates]
        mean = (wts[sel, None] * pts[sel]).sum(axis=0) / max(float(wts[sel].sum()), 1e-12)
        return np.vstack([pts[order], mean[None, :]])

    def _coverage(self, cand: FloatArray, pts: FloatArray, wts: FloatArray, own: NDArray[np.int64],
                  n: int, nav: NavState) -> FloatArray:
        """Probability mass of every target inside each candidate pose's FOV, shape (C, n)."""
        inside = fov_membership(cand, pts, nav, self.ctx.camera)  # (C, N)
        cov = np.zeros((cand.shape[0], n))
        for k in range(n):  # n targets: one masked sum each (per target, not per hypothesis)
            sel = own == k
            cov[:, k] = inside[:, sel] @ wts[sel]
        return cov

    def _choose_focus(self, tracks: TrackArrays, nav: NavState, t_s: float, pts: FloatArray, wts: FloatArray,
                      own: NDArray[np.int64]) -> None:
        var = self._variances(tracks, pts, wts, own)
        dwell_s = self.cfg.dwell_frames * self.ctx.frame_period_s
        best, best_value = None, -math.inf
        # the target's own best pose: the mean of its hypotheses, scored with its neighbours
        means = np.zeros((tracks.n, 2))
        np.add.at(means, own, wts[:, None] * pts)
        cov = self._coverage(means, pts, wts, own, tracks.n, nav)
        for k in range(tracks.n):
            slewing = self.cfg.use_slew_cost and self._is_pose_change(ground_point(means[k]), nav)
            value = look_value(var, cov[k], slewing, self.ctx.slew_time_s, dwell_s)
            if value > best_value:
                best, best_value = int(tracks.ids[k]), value
        self.focus = best
        self.focus_since_s = t_s
        self.measured_frames = 0

    def _pointing_for_focus(self, tracks: TrackArrays, nav: NavState, pts: FloatArray, wts: FloatArray,
                            own: NDArray[np.int64]) -> FloatArray:
        assert self.focus is not None
        row = int(np.flatnonzero(tracks.ids == self.focus)[0])
        seen_recently = tracks.last_seen_s[row] >= tracks.t_s - 2 * self.ctx.frame_period_s
        if seen_recently or not self.cfg.use_search:
            return ground_point(tracks.x[row, :2])  # follow the estimate (small re-aims are free)
        cand = self._candidates(pts, wts, own, row)
        var = self._variances(tracks, pts, wts, own)
        cov = self._coverage(cand, pts, wts, own, tracks.n, nav)
        score = cov[:, row] * var[row] + 0.1 * (cov @ var)
        if self.poi is not None and self.cfg.use_slew_cost:
            # staying on the current pose costs no slew: prefer it unless a move pays
            stay = np.array([not self._is_pose_change(ground_point(c), nav) for c in cand])
            score = score * np.where(stay, 1.0, 0.5)
        return ground_point(cand[int(np.argmax(score))])


class LoiterPlanner:
    """Fly to the point from which every target stays within reach of the camera.

    The goal minimises ``sum_i w_i max(0, d_i - r_reach)^2 + eps d_i^2`` over a grid spanning the
    targets' hypothesis-weighted positions, where ``d_i`` is the horizontal distance to target i,
    ``r_reach`` is the ground distance at which the slant range is ``reach_fraction`` of the
    camera range, and ``w_i`` grows with the target's uncertainty.  The UAV then circles over the
    goal.  Departs from Eqs. (19)-(23), which fly toward one target and leave the others behind.
    """

    def __init__(self, ctx: PlanningContext, reach_fraction: float = 0.85, grid: int = 15) -> None:
        if not 0.0 < reach_fraction <= 1.0 or grid < 2:
            raise ValueError("reach_fraction must lie in (0, 1] and grid be at least 2")
        self.ctx = ctx
        slant = reach_fraction * ctx.camera.range_m
        self.reach_m = math.sqrt(max(slant**2 - ctx.altitude_m**2, 1.0))
        u = np.linspace(0.0, 1.0, grid)
        self._unit = np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        if tracks.n == 0:
            return np.asarray(poi_ned_m, dtype=float).copy()
        p = tracks.p_ne_m
        lo, hi = p.min(axis=0), p.max(axis=0)
        cand = lo + self._unit * (hi - lo)  # (G, 2) grid over the targets' bounding box
        d = np.linalg.norm(cand[:, None, :] - p[None, :, :], axis=2)  # (G, n)
        w = 1.0 + np.sqrt(tracks.P[:, 0, 0] + tracks.P[:, 1, 1]) / 10.0
        excess = np.maximum(d - self.reach_m, 0.0)
        cost = (excess**2) @ w + 1e-3 * (d**2).sum(axis=1)
        return ground_point(cand[int(np.argmin(cost))])


def _make(name: str, **switches: bool):  # type: ignore[no-untyped-def]
    def factory(ctx: PlanningContext) -> Policy:
        cfg = HoldAllConfig(**switches)
        planner = LoiterPlanner(ctx) if cfg.use_loiter else FlyToPoiPlanner(ctx)
        tracker: dict[str, float] = {}
        if cfg.use_maneuver:
            tracker["maneuver_nis_gate"] = cfg.maneuver_nis_gate
            if ctx.area_half_width_m is not None:
                tracker["area_half_width_m"] = ctx.area_half_width_m
        return Policy(name, DwellingManager(ctx, cfg), planner, tracker)

    return factory


register("holdall")(_make("holdall"))
register("holdall-no-dwell")(_make("holdall-no-dwell", use_dwell=False))
register("holdall-no-slew")(_make("holdall-no-slew", use_slew_cost=False))
register("holdall-no-search")(_make("holdall-no-search", use_search=False))
register("holdall-no-loiter")(_make("holdall-no-loiter", use_loiter=False))
register("holdall-no-maneuver")(_make("holdall-no-maneuver", use_maneuver=False))
