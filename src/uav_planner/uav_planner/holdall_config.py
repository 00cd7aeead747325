"""The settings of ``holdall``'s manager (:class:`uav_planner.holdall.DwellingManager`): one field
per piece, each documented, with the turn model from the scenario (:meth:`HoldAllConfig.for_context`).

The manager's pieces and the releases built from these settings: :mod:`uav_planner.holdall`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from uav_planner.policy import PlanningContext


@dataclass(frozen=True)
class HoldAllConfig:
    """Parameters of the ``holdall`` policies (see each piece's docstring).

    The defaults are ``holdall-v2``'s; ``holdall``, ``holdall-v4`` and ``holdall-v3`` set ``p_detect``
    0.5, ``miss_fov_scale`` 0.8 and ``search_particles`` 300 (:data:`uav_planner.holdall_variants.HOLDALL_V3`;
    ``holdall-v4`` turns the tracker's negative information on too, ``holdall`` also its particle estimate).

    Attributes:
        dwell_frames: frames of measurement before the focus may move on.
        dwell_velocity_sigma_mps: ... and until the track's velocity is known this well
            (after a maneuver the filter needs a longer look to learn the new velocity);
        max_dwell_frames: ... but never longer than this.
        turn_angle_rad: the turn the search assumes a target may make.
        turn_rate_per_s: prior rate of turns (1 / mean interval between turns).
            These two, and ``unseen_velocity_decay_s``, are the turn model: every registered
            policy takes them from its context (:meth:`for_context`); the defaults are those the
            ``paper`` scenario gives, for a configuration built by hand.
        hypothesis_step_s: spacing of the turn-time hypotheses.
        max_unseen_s: the latest turn time the search considers (turns later than this after the
            anchor are not hypothesised).
        extend_hypotheses: keep moving every hypothesis past ``max_unseen_s`` (see
            :meth:`~uav_planner.search.SearchBelief.hypotheses`); False freezes them there, as before.
        p_detect: the weight of a frame without a detection as evidence: a point inside a usable
            FOV keeps ``1 - p_detect`` of its weight (the detection probability, were the frames'
            misses independent; ``holdall``'s 0.5 is a softer weight than the 0.9 default).
        max_look_s: the longest a focus is kept without its dwell being met (slew included).
        max_focus_candidates: how many of the most uncertain targets are scored as the next focus.
        search_particles: samples per target of the search belief (:class:`~uav_tracker.particles.ParticleBelief`); 0
            uses the one-turn hypotheses (:class:`~uav_planner.search.SearchBelief`).
        particle_seed: the seed of the particles' random generator (a run repeats itself).
        pair_poses: also score the midpoint of every pair of focus candidates as a pose.
        sweep_poses: also score the current pointing moved by a free re-aim as a pose (the sweep).
        sweep_directions: how many directions on the ground the sweep's free steps go.
        look_floor_m2: a target's look is worth its expected squared error above this.
        lookahead_s: a look's worth is the expected squared error the target would have this
            long after the decision without it (:func:`~uav_planner.looks.predicted_variance`: the error's growth
            over the time the camera spends elsewhere, so a target whose cloud is spreading is
            re-fixed before it is lost); 0 uses the error now.
        relook_radius_m: a target unseen for longer than its re-look deadline
            (:func:`~uav_planner.looks.relook_deadline_s`: the time after which the turns it may have made since its
            last fix put it this far, RMS, from the straight prediction) is worth its whole
            expected squared error (no look floor); 0 turns it off.
        unfixed_weight: a target never fixed (no measurement since its cue) is worth its whole
            expected squared error (no look floor) times this, so the first looks go to the
            targets not found yet; 0 turns it off (the floor as for any target).
        idle_pair: when no look is worth anything, hold the midpoint of the pair of candidates that
            one pose holds best, when it holds both (their summed coverage at least
            :attr:`~uav_planner.holdall.DwellingManager.IDLE_PAIR_HELD`; the coverage as it is, not scaled down by
            ``exhausted_eps`` as a look's is): two members of a group close together are then
            measured in every frame, with no re-look of one away from the other; else the first
            candidate.  False: the first candidate (the most uncertain; the lowest row when every
            target is a candidate), as before.
        use_dwell, use_slew_cost, use_search, use_loiter, use_maneuver: the ablation switches.
        loiter_belief: the loiter planner keeps the search belief's points in reach (the
            particles, weighted) instead of the tracks' estimates (:class:`~uav_planner.loiter.LoiterPlanner`).
        miss_fov_scale: a frame without a detection is evidence against the points inside the
            FOV scaled by this (below 1: a margin inside the footprint, for the pointing's and the
            attitude's errors, so a point near the footprint's edge is not ruled out); 1 uses the FOV.
        particle_roughen_m: after a resampling, each particle's position moves by a normal draw
            of this standard deviation per axis (regularisation: the copies of one particle spread
            apart); 0 turns it off.  Like ``reseed_mass`` and ``turn_interval_spread_s``, an option
            of the particles: without them (``search_particles`` 0) it does nothing.
        reseed_mass: a target whose search mass fell below this (in [0, 1)) has its particles
            drawn again from its track (:meth:`~uav_tracker.particles.ParticleBelief.reseed`); 0 turns it off.
        gain_power: a look is worth ``var^p - floor^p`` (``p`` this, in (0, 2]) instead of
            ``var - floor``: below 1 a lost target's large expected squared error weighs less
            against the re-fixes (``0.5``: the error's RMS, as the mean error scores it).
        turn_interval_spread_s: the particles turn at renewal times, intervals uniform on the
            mean interval +- this (:meth:`~uav_tracker.particles.ParticleBelief._move_renewal`); 0: at the Poisson rate.
        maneuver_nis_gate: the tracker's maneuver gate (see ``EkfConfig.maneuver_nis_gate``).
        use_smooth_follow, follow_margin: re-centre on a seen focus in free steps (see
            :meth:`~uav_planner.holdall.DwellingManager._approach`).
        exhausted_eps: the prior probability that a target is outside every hypothesis; a
            target's looks are discounted by ``mass / (mass + eps)`` (see
            :meth:`~uav_planner.holdall.DwellingManager._choose_focus`); 0 turns it off.
        unseen_velocity_decay_s, unseen_decay_after_s: the tracker's expected-velocity decay of
            unseen tracks (``EkfConfig.unseen_velocity_decay_s``; 0 turns it off), the time
            constant of the expected velocity under the turn model (:func:`turn_velocity_decay_s`).
    """

    dwell_frames: int = 5
    dwell_velocity_sigma_mps: float = 0.7
    max_dwell_frames: int = 30
    turn_angle_rad: float = math.pi / 2
    turn_rate_per_s: float = 1.0 / 30.0
    hypothesis_step_s: float = 1.0
    max_unseen_s: float = 30.0
    p_detect: float = 0.9
    max_look_s: float = 8.0
    use_dwell: bool = False  # dwelling costs more than it brings (the README's ablation)
    use_slew_cost: bool = True
    use_search: bool = True
    use_loiter: bool = True
    use_maneuver: bool = True
    use_smooth_follow: bool = True
    extend_hypotheses: bool = True
    exhausted_eps: float = 0.1
    unseen_velocity_decay_s: float = 30.0
    unseen_decay_after_s: float = 1.0
    follow_margin: float = 0.8
    maneuver_nis_gate: float = 16.27  # chi-square, 3 dof, 99.9%
    max_focus_candidates: int = 8
    search_particles: int = 100
    particle_seed: int = 0
    pair_poses: bool = True
    sweep_poses: bool = True
    sweep_directions: int = 16
    look_floor_m2: float = 800.0  # tuned on paper seeds 7 and 11 (never on seed 1): README
    lookahead_s: float = 0.0
    relook_radius_m: float = 0.0
    unfixed_weight: float = 0.0
    idle_pair: bool = False
    loiter_belief: bool = False  # measured, does not pay on paper (README); holdall-v2+belief-loiter
    miss_fov_scale: float = 1.0
    particle_roughen_m: float = 0.0
    reseed_mass: float = 0.0
    turn_interval_spread_s: float = 0.0
    gain_power: float = 1.0

    def __post_init__(self) -> None:
        if self.dwell_frames < 1:
            raise ValueError(f"dwell_frames must be at least 1, got {self.dwell_frames}")
        if not 0.0 < self.p_detect < 1.0:
            raise ValueError(f"p_detect must lie in (0, 1), got {self.p_detect}")
        if self.hypothesis_step_s <= 0.0 or self.max_unseen_s <= 0.0 or self.turn_rate_per_s < 0.0:
            raise ValueError("hypothesis_step_s and max_unseen_s must be positive, turn_rate_per_s non-negative")
        if self.sweep_directions < 1:
            raise ValueError(f"sweep_directions must be at least 1, got {self.sweep_directions}")
        if not 0.0 < self.gain_power <= 2.0:
            raise ValueError(f"gain_power must lie in (0, 2], got {self.gain_power}")
        if not 0.0 < self.miss_fov_scale <= 1.0:
            raise ValueError(f"miss_fov_scale must lie in (0, 1], got {self.miss_fov_scale}")
        if self.search_particles < 0:
            raise ValueError(f"search_particles must be non-negative, got {self.search_particles}")
        for field in ("look_floor_m2", "lookahead_s", "relook_radius_m", "unfixed_weight", "particle_roughen_m",
                      "reseed_mass", "turn_interval_spread_s"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{field} must be a finite non-negative number, got {value}")
        if self.reseed_mass >= 1.0:
            raise ValueError(f"reseed_mass must lie in [0, 1) (a search's mass is at most 1), got {self.reseed_mass}")
        if self.turn_interval_spread_s > 0.0 and not (
                self.turn_rate_per_s > 0.0 and self.turn_interval_spread_s < 1.0 / self.turn_rate_per_s):
            raise ValueError(f"turn_interval_spread_s must lie below the mean turn interval (1 / turn_rate_per_s, "
                             f"which must be positive), got {self.turn_interval_spread_s} with turn_rate_per_s "
                             f"{self.turn_rate_per_s}")

    @classmethod
    def for_context(cls, ctx: PlanningContext, **changes: Any) -> HoldAllConfig:
        """The configuration with the turn model of ``ctx`` (the scenario's targets), plus ``changes``.

        Args:
            ctx: the planning context (``target_turn_angle_rad``, ``target_turn_interval_s``).
            changes: other fields (the ablation switches); they may not set the turn model.

        Raises:
            ValueError: when ``changes`` sets a field of the turn model.
        """
        turn, interval = ctx.target_turn_angle_rad, ctx.target_turn_interval_s
        model: dict[str, Any] = {"turn_angle_rad": turn, "turn_rate_per_s": 1.0 / interval,
                                 "unseen_velocity_decay_s": turn_velocity_decay_s(turn, interval)}
        clash = sorted(set(model) & set(changes))
        if clash:
            raise ValueError(f"{', '.join(clash)} come from the planning context, not from the switches")
        return cls(**model, **changes)


def turn_velocity_decay_s(turn_angle_rad: float, turn_interval_s: float) -> float:
    """The time constant of a turning target's expected velocity, 0 when it does not decay.

    A target turning by ``+-theta`` (random sign) at the events of a Poisson process of rate
    ``1 / T`` has ``E[v(t)] = v0 E[cos(theta)^N(t)] = v0 exp(-t (1 - cos theta) / T)``: the time
    constant is ``T / (1 - cos theta)`` (``1 - cos theta`` rounded to 12 decimals, so that a
    right-angle turn gives ``T`` exactly).

    Args:
        turn_angle_rad: theta.
        turn_interval_s: T, the mean time between turns.
    """
    loss = round(1.0 - math.cos(turn_angle_rad), 12)
    return turn_interval_s / loss if loss > 0.0 else 0.0
