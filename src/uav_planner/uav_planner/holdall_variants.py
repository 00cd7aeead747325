"""The registered ``holdall`` policies: ``holdall`` itself, its ablations and its variants.

Each name is :mod:`uav_planner.holdall`'s manager with a :class:`~uav_planner.holdall.HoldAllConfig`
of its own switches, the loiter path (or the fly-to-point one without it) and the tracker options
the configuration turns on.  Imported by :func:`uav_planner.policy.make_policy`'s registry.

Pure numpy, no ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uav_planner.holdall import DwellingManager, HoldAllConfig
from uav_planner.loiter import LoiterPlanner
from uav_planner.policy import FlyToPoiPlanner, PlanningContext, Policy, register


def _make(name: str, **switches: Any) -> Callable[[PlanningContext], Policy]:
    """The factory of the policy ``name``: holdall with ``switches`` on the context's turn model."""
    def factory(ctx: PlanningContext) -> Policy:
        cfg = HoldAllConfig.for_context(ctx, **switches)
        manager = DwellingManager(ctx, cfg)
        planner: LoiterPlanner | FlyToPoiPlanner = (
            LoiterPlanner(ctx, belief=manager.belief_at if cfg.loiter_belief else None)
            if cfg.use_loiter else FlyToPoiPlanner(ctx))
        tracker: dict[str, float] = {}
        if cfg.use_maneuver:
            tracker["maneuver_nis_gate"] = cfg.maneuver_nis_gate
            if ctx.area_half_width_m is not None:
                tracker["area_half_width_m"] = ctx.area_half_width_m
            if cfg.unseen_velocity_decay_s > 0.0:
                tracker["unseen_velocity_decay_s"] = cfg.unseen_velocity_decay_s
                tracker["unseen_decay_after_s"] = cfg.unseen_decay_after_s
        return Policy(name, manager, planner, tracker)

    return factory


register("holdall")(_make("holdall"))
# the first release's holdall (one-turn hypotheses, one pose per target, no sweep, every variance worth a look)
register("holdall-v1")(_make("holdall-v1", search_particles=0, pair_poses=False, look_floor_m2=0.0,
                             sweep_poses=False))
register("holdall-no-particles")(_make("holdall-no-particles", search_particles=0))
register("holdall-no-pairs")(_make("holdall-no-pairs", pair_poses=False))
register("holdall-no-floor")(_make("holdall-no-floor", look_floor_m2=0.0))
register("holdall+dwell")(_make("holdall+dwell", use_dwell=True))
register("holdall-no-slew")(_make("holdall-no-slew", use_slew_cost=False))
register("holdall-no-search")(_make("holdall-no-search", use_search=False))
register("holdall-no-loiter")(_make("holdall-no-loiter", use_loiter=False))
register("holdall-no-sweep")(_make("holdall-no-sweep", sweep_poses=False))
register("holdall-no-maneuver")(_make("holdall-no-maneuver", use_maneuver=False))
register("holdall+belief-loiter")(_make("holdall+belief-loiter", loiter_belief=True))
# a look valued by the error the target would have a few seconds on (team-holdall+lookahead's piece)
register("holdall+lookahead")(_make("holdall+lookahead", lookahead_s=3.0))
register("holdall+lookahead6")(_make("holdall+lookahead6", lookahead_s=6.0))
register("holdall+lookahead2")(_make("holdall+lookahead2", lookahead_s=2.0))
register("holdall+lookahead4")(_make("holdall+lookahead4", lookahead_s=4.0))
# no look floor for a target unseen past its re-look deadline (team-holdall+relook's piece)
register("holdall+relook")(_make("holdall+relook", relook_radius_m=10.0))
register("holdall+relook20")(_make("holdall+relook20", relook_radius_m=20.0))
# the 2 s look-ahead, and no look floor for a target never fixed (team-holdall+lookahead2+first's piece)
register("holdall+lookahead2+first")(_make("holdall+lookahead2+first", lookahead_s=2.0, unfixed_weight=1.0))
# the search belief's and the look value's options of issue 9 (measured on paper's development
# seeds: README, "The search belief"); holdall+renewal assumes paper's 20-40 s turn intervals
# (the context carries the mean interval only)
_SEARCH_VARIANTS: dict[str, dict[str, Any]] = {
    "holdall+soft5": {"miss_fov_scale": 0.8, "p_detect": 0.5},
    "holdall+soft": {"miss_fov_scale": 0.8, "p_detect": 0.7},
    "holdall+soft3": {"miss_fov_scale": 0.8, "p_detect": 0.3},
    "holdall+soft7": {"miss_fov_scale": 0.7, "p_detect": 0.7},
    "holdall+soft5m9": {"miss_fov_scale": 0.9, "p_detect": 0.5},
    "holdall+pd07": {"p_detect": 0.7},
    "holdall+pd05": {"p_detect": 0.5},
    "holdall+margin": {"miss_fov_scale": 0.8},
    "holdall+margin9": {"miss_fov_scale": 0.9},
    "holdall+p300": {"search_particles": 300},
    "holdall+roughen": {"particle_roughen_m": 3.0},
    "holdall+reseed": {"reseed_mass": 0.05},
    "holdall+renewal": {"turn_interval_spread_s": 10.0},  # paper's 20-40 s (the context gives the mean only)
    "holdall+first": {"unfixed_weight": 1.0},
    "holdall+eps03": {"exhausted_eps": 0.3},
    "holdall+eps003": {"exhausted_eps": 0.03},
    "holdall+sqrtgain": {"gain_power": 0.5},
    "holdall+gain075": {"gain_power": 0.75},
    "holdall+gain15": {"gain_power": 1.5},
}
for _name, _switches in _SEARCH_VARIANTS.items():
    register(_name)(_make(_name, **_switches))
# holdall+soft5 with one more switch each (the last: team-holdall+lookahead2+soft5's piece)
_SOFT5_WITH: dict[str, dict[str, Any]] = {
    "holdall+soft5+p300": {"search_particles": 300},
    "holdall+soft5+roughen": {"particle_roughen_m": 3.0},
    "holdall+soft5+eps003": {"exhausted_eps": 0.03},
    "holdall+soft5+p600": {"search_particles": 600},
    "holdall+lookahead2+soft5": {"lookahead_s": 2.0},
}
for _name, _switches in _SOFT5_WITH.items():
    register(_name)(_make(_name, **_switches, **_SEARCH_VARIANTS["holdall+soft5"]))
