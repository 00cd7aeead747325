"""The registered ``holdall`` policies: ``holdall`` itself, its ablations, ``holdall+pestcov`` (``holdall``
with the particle estimate's covariance), the earlier releases' ``holdall-v1`` to ``holdall-v4``,
``holdall-v2``'s development variants ``holdall-v2+<x>`` and ``holdall-v3``'s with the tracker's negative
information ``holdall-v3+neginfo<x>``.

Each name is :mod:`uav_planner.holdall`'s manager with a :class:`~uav_planner.holdall_config.HoldAllConfig`
of its own switches, the loiter path (or the fly-to-point one without it) and the tracker options
the configuration turns on.  Imported by :func:`uav_planner.policy.make_policy`'s registry.

Pure numpy, no ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uav_planner.holdall import DwellingManager
from uav_planner.holdall_config import HoldAllConfig
from uav_planner.loiter import LoiterPlanner
from uav_planner.policy import FlyToPoiPlanner, PlanningContext, Policy, register


def _make(name: str, tracker_extra: dict[str, float | int] | None = None, **switches: Any
          ) -> Callable[[PlanningContext], Policy]:
    """The factory of the policy ``name``: holdall with ``switches`` on the context's turn model
    (and ``tracker_extra``, tracker options no switch of the manager sets)."""
    def factory(ctx: PlanningContext) -> Policy:
        cfg = HoldAllConfig.for_context(ctx, **switches)
        manager = DwellingManager(ctx, cfg)
        planner: LoiterPlanner | FlyToPoiPlanner = (
            LoiterPlanner(ctx, belief=manager.belief_at if cfg.loiter_belief else None)
            if cfg.use_loiter else FlyToPoiPlanner(ctx))
        tracker: dict[str, float | int] = {}
        if cfg.use_maneuver:
            tracker["maneuver_nis_gate"] = cfg.maneuver_nis_gate
            if ctx.area_half_width_m is not None:
                tracker["area_half_width_m"] = ctx.area_half_width_m
            if cfg.unseen_velocity_decay_s > 0.0:
                tracker["unseen_velocity_decay_s"] = cfg.unseen_velocity_decay_s
                tracker["unseen_decay_after_s"] = cfg.unseen_decay_after_s
        tracker.update(tracker_extra or {})
        return Policy(name, manager, planner, tracker)

    return factory


# holdall-v3: the holdall of two releases ago, the configuration's defaults with the search's softened
# negative information and 300 particles per target (README, "The search belief")
HOLDALL_V3: dict[str, Any] = {"miss_fov_scale": 0.8, "p_detect": 0.5, "search_particles": 300}
# holdall-v4's tracker options: the tracker's own negative information at p_detect 0.1 over 0.8 of the
# FOV (README, "The tracker's own negative information")
HOLDALL_V4_TRACKER: dict[str, float | int] = {"negative_info_p_detect": 0.1, "negative_info_fov_scale": 0.8}
# holdall's: holdall-v4's and the tracker's particle estimate of long-unseen tracks
# (uav_tracker.particles.ParticleEstimate: 300 particles per track, their mean published for tracks unseen
# over 2 s, with the EKF's covariance; issue 9's re-acquisition after unseen turns; README, "The tracker's
# particle estimate")
_PEST: dict[str, float | int] = {"particle_estimate_count": 300}
HOLDALL_TRACKER: dict[str, float | int] = {**HOLDALL_V4_TRACKER, **_PEST}
# holdall: the best measured single-UAV policy, holdall-v3's manager and path with holdall's tracker options
# (the previous release's holdall+pest, to the bit)
register("holdall")(_make("holdall", HOLDALL_TRACKER, **HOLDALL_V3))
# holdall-v4: the previous release's holdall (holdall-v3 with the tracker's negative information), which is
# also holdall without the particle estimate (so there is no holdall-no-pest)
register("holdall-v4")(_make("holdall-v4", HOLDALL_V4_TRACKER, **HOLDALL_V3))
register("holdall-v3")(_make("holdall-v3", **HOLDALL_V3))
# holdall-v2, the holdall of three releases ago: the configuration's defaults (the team policies' aircraft
# run it)
register("holdall-v2")(_make("holdall-v2"))
# the first release's holdall (one-turn hypotheses, one pose per target, no sweep, every variance worth a look)
register("holdall-v1")(_make("holdall-v1", search_particles=0, pair_poses=False, look_floor_m2=0.0,
                             sweep_poses=False))
# holdall with the particles' covariance published too (ekf.particle_estimate_covariance): a variant only
register("holdall+pestcov")(_make("holdall+pestcov", {**HOLDALL_TRACKER, "particle_estimate_covariance": True},
                                  **HOLDALL_V3))
# holdall (its tracker options, the particle estimate among them) with one piece of the manager or path
# switched off, or the dwell on: the ablations (holdall-no-maneuver drops the three maneuver options only)
_ABLATIONS: dict[str, dict[str, Any]] = {
    "holdall-no-particles": {"search_particles": 0},
    "holdall-no-pairs": {"pair_poses": False},
    "holdall-no-floor": {"look_floor_m2": 0.0},
    "holdall+dwell": {"use_dwell": True},
    "holdall-no-slew": {"use_slew_cost": False},
    "holdall-no-search": {"use_search": False},
    "holdall-no-loiter": {"use_loiter": False},
    "holdall-no-sweep": {"sweep_poses": False},
    "holdall-no-maneuver": {"use_maneuver": False},
    "holdall-no-soft": {"miss_fov_scale": 1.0, "p_detect": 0.9},
    "holdall-no-p300": {"search_particles": 100},
}
for _name, _switches in _ABLATIONS.items():
    register(_name)(_make(_name, HOLDALL_TRACKER, **{**HOLDALL_V3, **_switches}))
# holdall without the tracker's negative information (the particle estimate kept)
register("holdall-no-neginfo")(_make("holdall-no-neginfo", _PEST, **HOLDALL_V3))
# the development variants, each holdall-v2 with its switches (measured against holdall-v2: README,
# "Paths tried", "The search belief", "A team of UAVs"): the loiter over the search belief; a look
# valued by the error the target would have a few seconds on; no look floor for a target unseen past
# its re-look deadline, or never fixed; the search belief's and the look value's options of issue 9
# (holdall-v2+renewal assumes paper's 20-40 s turn intervals: the context carries the mean interval only)
_V2_VARIANTS: dict[str, dict[str, Any]] = {
    "belief-loiter": {"loiter_belief": True},
    "lookahead": {"lookahead_s": 3.0},
    "lookahead6": {"lookahead_s": 6.0},
    "lookahead2": {"lookahead_s": 2.0},
    "lookahead4": {"lookahead_s": 4.0},
    "relook": {"relook_radius_m": 10.0},
    "relook20": {"relook_radius_m": 20.0},
    "lookahead2+first": {"lookahead_s": 2.0, "unfixed_weight": 1.0},
    "soft5": {"miss_fov_scale": 0.8, "p_detect": 0.5},
    "soft": {"miss_fov_scale": 0.8, "p_detect": 0.7},
    "soft3": {"miss_fov_scale": 0.8, "p_detect": 0.3},
    "soft7": {"miss_fov_scale": 0.7, "p_detect": 0.7},
    "soft5m9": {"miss_fov_scale": 0.9, "p_detect": 0.5},
    "pd07": {"p_detect": 0.7},
    "pd05": {"p_detect": 0.5},
    "margin": {"miss_fov_scale": 0.8},
    "margin9": {"miss_fov_scale": 0.9},
    "p300": {"search_particles": 300},
    "roughen": {"particle_roughen_m": 3.0},
    "reseed": {"reseed_mass": 0.05},
    "renewal": {"turn_interval_spread_s": 10.0},
    "first": {"unfixed_weight": 1.0},
    "eps03": {"exhausted_eps": 0.3},
    "eps003": {"exhausted_eps": 0.03},
    "sqrtgain": {"gain_power": 0.5},
    "gain075": {"gain_power": 0.75},
    "gain15": {"gain_power": 1.5},
}
# holdall-v2+soft5 with one more switch each (+p300 is holdall-v3's configuration, holdall's manager)
_SOFT5 = _V2_VARIANTS["soft5"]
_V2_VARIANTS.update({
    "soft5+p300": {**_SOFT5, "search_particles": 300},
    "soft5+roughen": {**_SOFT5, "particle_roughen_m": 3.0},
    "soft5+eps003": {**_SOFT5, "exhausted_eps": 0.03},
    "soft5+p600": {**_SOFT5, "search_particles": 600},
    "lookahead2+soft5": {**_SOFT5, "lookahead_s": 2.0},
    "lookahead2+soft5+idlepair": {**_SOFT5, "lookahead_s": 2.0, "idle_pair": True},
})
for _suffix, _switches in _V2_VARIANTS.items():
    register(f"holdall-v2+{_suffix}")(_make(f"holdall-v2+{_suffix}", **_switches))


# holdall-v3 with the tracker's own negative information (uav_tracker.negative_info, in process and in
# the tracker node): p_detect 0.5, 0.9, 0.3, 0.1 over 0.8 of the FOV, 0.5 and 0.3 over all of it (README,
# "The tracker's own negative information"; +neginfo1 is holdall-v4's configuration)
_NEGINFO: dict[str, dict[str, float]] = {
    "neginfo": {"negative_info_p_detect": 0.5, "negative_info_fov_scale": 0.8},
    "neginfo9": {"negative_info_p_detect": 0.9, "negative_info_fov_scale": 0.8},
    "neginfo3": {"negative_info_p_detect": 0.3, "negative_info_fov_scale": 0.8},
    "neginfo5f": {"negative_info_p_detect": 0.5, "negative_info_fov_scale": 1.0},
    "neginfo1": HOLDALL_V4_TRACKER,
    "neginfo3f": {"negative_info_p_detect": 0.3, "negative_info_fov_scale": 1.0},
}
for _suffix, _opts in _NEGINFO.items():
    register(f"holdall-v3+{_suffix}")(_make(f"holdall-v3+{_suffix}", _opts, **HOLDALL_V3))
