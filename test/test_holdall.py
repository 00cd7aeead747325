"""The `holdall` pieces on hand-built cases, and the policy on more targets than it can hold."""

import dataclasses
import math

import numpy as np
import pytest

from uav_geoloc_sim.components import planning_context
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.holdall import DwellingManager
from uav_planner.holdall_config import HoldAllConfig
from uav_planner.loiter import LoiterPlanner
from uav_planner.looks import look_value, pair_midpoints, predicted_variance, relook_deadline_s
from uav_planner.policy import make_aircraft_policy, make_policy, policy_names
from uav_planner.search import ParticleBelief, SearchBelief, turn_hypotheses
from uav_planner.team_policies import TeamHoldAll
from uav_tracker.particles import _reflect_at, _rotate

#: the first release's pieces (one-turn hypotheses, one pose per target, no sweep, no look floor),
#: for the tests of the pieces that it has and the current holdall keeps
V1 = {"search_particles": 0, "pair_poses": False, "look_floor_m2": 0.0, "sweep_poses": False}


@pytest.fixture(scope="module")
def ctx():
    return planning_context(load_scenario("paper"))


def _nav(t=0.0, p=(0.0, 0.0)):
    return NavState(t, np.array([p[0], p[1], -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)


def _tracks(t, p, v, last_seen, sigma=3.0):
    n = len(p)
    P = np.tile(np.diag([sigma**2, sigma**2, 0.25, 0.25, 4.0]), (n, 1, 1))
    x = np.column_stack([np.asarray(p, float), np.asarray(v, float), np.full(n, 150.0)])
    return TrackArrays(t, np.arange(n), x, P, np.asarray(last_seen, float))


def test_turn_hypotheses_cover_a_turn_made_while_unseen():
    p0, v0 = np.array([[0.0, 0.0]]), np.array([[5.0, 0.0]])
    truth = p0[0] + v0[0] * 3.3 + np.array([0.0, 5.0]) * (8.0 - 3.3)  # left turn at 3.3 s, seen at 8 s
    pts, w = turn_hypotheses(p0, v0, np.array([8.0]), math.pi / 2, 1.0, 1.0 / 30.0, 31)
    assert w.shape == (1, 63) and w[0].sum() == pytest.approx(1.0)
    assert np.all(w[0, 2 * 9 + 1:] == 0.0)  # no turn after the 8 s that have passed
    d = np.linalg.norm(pts[0] - truth, axis=1)
    nearest = int(np.argmin(d))
    assert d[nearest] <= 5.0 * 1.0 / math.sqrt(2) + 1e-9  # within half a step of the turn line
    assert w[0, nearest] > 0.0 and nearest % 2 == 1  # a left-turn hypothesis
    # straight on is the EKF's own prediction
    np.testing.assert_allclose(pts[0, 0], [40.0, 0.0])


def test_negative_information_moves_weight_off_the_searched_hypotheses():
    cfg = HoldAllConfig()
    tracks = _tracks(10.0, [[50.0, 0.0]], [[5.0, 0.0]], [0.0])
    b = SearchBelief(tracks.ids, cfg)
    b.anchor(np.array([True]), _tracks(0.0, [[0.0, 0.0]], [[5.0, 0.0]], [0.0]), 0.0)
    _, w0 = b.hypotheses(10.0)
    frac = np.zeros_like(w0)
    frac[0, 0] = 1.0  # the straight hypothesis was fully inside a usable FOV, no detection
    b.record_miss(np.array([True]), frac)
    _, w1 = b.hypotheses(10.0)
    assert w1[0, 0] == pytest.approx(w0[0, 0] * (1 - cfg.p_detect) / (1 - cfg.p_detect * w0[0, 0]))
    assert w1[0, 1:].sum() > w0[0, 1:].sum()


def test_dwell_keeps_the_camera_on_a_target_until_it_is_measured(ctx):
    # targets that are never detected exhaust their search within a few usable frames; the
    # discount of exhausted searches (tested below) would then move on: this test is the dwell's
    m = DwellingManager(ctx, HoldAllConfig(use_dwell=True, dwell_frames=3, exhausted_eps=0.0, **V1))
    p = [[60.0, 0.0], [-60.0, 30.0]]
    v = [[0.0, 0.0], [0.0, 0.0]]
    nav = _nav()
    # frame 0: nothing measured yet; the manager picks a focus and slews to it
    poi0 = m.choose(_tracks(0.0, p, v, [-np.inf, -np.inf], sigma=20.0), nav, 0.0)
    focus = m.focus
    t = 0.1
    while t < m.blind_until_s + 1.0:  # through the slew and a second more, still unmeasured
        poi = m.choose(_tracks(t, p, v, [-np.inf, -np.inf], sigma=20.0), nav, t)
        assert m.focus == focus
        np.testing.assert_allclose(poi, poi0, atol=25.0)
        t += 0.1
    # measured for three frames: then (and only then) the focus may move on
    seen = [-np.inf, -np.inf]
    for k in range(3):
        seen[focus] = t
        m.choose(_tracks(t, p, v, seen, sigma=3.0), nav, t)
        if k < 2:
            assert m.focus == focus and m.measured_frames == k + 1
        t += 0.1
    assert m.measured_frames >= 3 or m.focus != focus


def test_re_acquisition_points_at_the_hypothesis_the_target_is_in(ctx):
    """A target unseen for 10 s turned left; straight and right have been searched in vain."""
    cfg = HoldAllConfig()
    m = DwellingManager(ctx, cfg)
    t = 10.0
    tracks = _tracks(t, [[50.0, 0.0]], [[5.0, 0.0]], [0.0], sigma=3.0)
    m.belief = SearchBelief(tracks.ids, cfg)
    m.belief.anchor(np.array([True]), _tracks(0.0, [[0.0, 0.0]], [[5.0, 0.0]], [0.0]), 0.0)
    m.belief.log_miss[0, 0] = -20.0  # straight on: not there
    m.belief.log_miss[0, 2::2] = -20.0  # right turns: not there
    m.focus, m.focus_since_s, m.poi, m.blind_until_s = 0, t, np.array([50.0, 0.0, 0.0]), -np.inf
    pts, wts = m._hypotheses(tracks, t)
    poi = m._pointing_for_focus(tracks, _nav(t, (0.0, -60.0)), pts, wts)
    truth = np.array([25.0, 25.0])  # turned left at 5 s
    assert poi[1] > 5.0, "must look to the left of the straight prediction"
    assert np.linalg.norm(poi[:2] - truth) < 40.0


def test_look_value_counts_the_slew():
    var = np.array([100.0, 400.0])
    cov = np.array([[1.0, 0.0], [0.0, 1.0]])
    v = look_value(var, cov, np.array([False, True]), slew_s=2.0, dwell_s=0.5)
    np.testing.assert_allclose(v, [100.0 / 0.5, 400.0 / 2.5])


def test_loiter_keeps_every_target_in_reach_when_it_can(ctx):
    planner = LoiterPlanner(ctx)
    p = [[150.0, 150.0], [-130.0, 140.0], [60.0, -140.0]]  # fits in a 187 m circle, not around the origin
    tracks = _tracks(0.0, p, np.zeros((3, 2)), [0.0, 0.0, 0.0])
    goal = planner.plan(tracks, _nav(), np.array([0.0, 0.0, 0.0]), 0.0)
    d = np.linalg.norm(np.asarray(p) - goal[:2], axis=1)
    assert d.max() <= planner.reach_m + 1.0


def _cloud_view(ids, points):
    """A belief view of one cloud per target: the given points, equal weights."""
    pts = np.asarray(points, float)
    return lambda tracks, nav, t_s: (np.asarray(ids), pts, np.full(pts.shape[:2], 1.0 / pts.shape[1]))


def test_belief_loiter_keeps_the_cloud_in_reach_not_the_estimate(ctx):
    # two targets: one at the origin, one estimated 200 m north whose search cloud has run on to ~350 m
    tracks = _tracks(0.0, [[0.0, 0.0], [200.0, 0.0]], np.zeros((2, 2)), [0.0, 0.0])
    cloud = np.array([[[0.0, 0.0]] * 4, [[340.0, -10.0], [340.0, 10.0], [360.0, -10.0], [360.0, 10.0]]])
    plain = LoiterPlanner(ctx).plan(tracks, _nav(), np.zeros(3), 0.0)
    planner = LoiterPlanner(ctx, belief=_cloud_view([0, 1], cloud))
    goal = planner.plan(tracks, _nav(), np.zeros(3), 0.0)
    assert abs(plain[0] - 100.0) < 10.0 and goal[0] > plain[0] + 50.0  # the goal follows the cloud north
    d = np.linalg.norm(cloud.reshape(-1, 2) - goal[:2], axis=1)
    assert d.max() <= planner.reach_m + 1.0  # and holds all of it


def test_belief_loiter_falls_back_to_the_estimates_on_other_tracks(ctx):
    p = [[150.0, 150.0], [-130.0, 140.0], [60.0, -140.0]]
    tracks = _tracks(0.0, p, np.zeros((3, 2)), [0.0, 0.0, 0.0])
    stale = _cloud_view([0, 1, 7], np.zeros((3, 4, 2)))  # a belief of another track set
    plain = LoiterPlanner(ctx).plan(tracks, _nav(), np.zeros(3), 0.0)
    np.testing.assert_array_equal(LoiterPlanner(ctx, belief=stale).plan(tracks, _nav(), np.zeros(3), 0.0), plain)
    np.testing.assert_array_equal(LoiterPlanner(ctx, belief=lambda tracks, nav, t_s: None).plan(tracks, _nav(), np.zeros(3), 0.0),
                                  plain)


def test_belief_loiter_reads_the_managers_belief(ctx):
    pol = make_policy("holdall-v2+belief-loiter", ctx)
    assert pol.planner.belief is not None and make_policy("holdall", ctx).planner.belief is None
    tracks = _tracks(0.0, [[0.0, 0.0], [100.0, 0.0]], np.zeros((2, 2)), [0.0, 0.0])
    pol.manager.choose(tracks, _nav(), 0.0)
    ids, pts, wts = pol.planner.belief(tracks, _nav(), 0.0)
    np.testing.assert_array_equal(ids, tracks.ids)
    assert pts.shape == (2, HoldAllConfig().search_particles, 2) and wts.shape == pts.shape[:2]


def test_a_planner_only_copy_of_belief_loiter_plans_as_the_policy_does(ctx):
    """The graph's path planner node holds a copy whose manager never chooses: its planner steps
    that manager itself, so its goals are those of the in-process policy (manager, then planner)."""
    both, alone = make_policy("holdall-v2+belief-loiter", ctx), make_policy("holdall-v2+belief-loiter", ctx)
    for k in range(40):
        t = 0.1 * k
        seen = [t if k % 7 == 0 else 0.0, t if k < 5 else 0.0, 0.0]
        tracks = _tracks(t, [[50.0 + 5 * t, 0.0], [-120.0, 30.0 - 4 * t], [260.0, 200.0]],
                         [[5.0, 0.0], [0.0, -4.0], [0.0, 0.0]], seen, sigma=3.0 + t)
        nav = _nav(t, (13.0 * t, 0.0))
        poi = both.manager.choose(tracks, nav, t)
        np.testing.assert_array_equal(alone.planner.plan(tracks, nav, poi, t), both.planner.plan(tracks, nav, poi, t))
    assert alone.manager.belief_at(tracks, nav, t)[0].tolist() == [0, 1, 2]


@pytest.mark.parametrize("bad", [{"dwell_frames": 0}, {"p_detect": 1.0}, {"hypothesis_step_s": 0.0},
                                 {"search_particles": -1}, {"look_floor_m2": -1.0}, {"sweep_directions": 0},
                                 {"lookahead_s": -1.0}, {"relook_radius_m": -1.0},
                                 {"miss_fov_scale": 0.0}, {"particle_roughen_m": -1.0}, {"reseed_mass": -1.0},
                                 {"turn_interval_spread_s": 30.0}, {"gain_power": 0.0}, {"gain_power": 2.5},
                                 {"p_detect": 0.0}, {"reseed_mass": 1.0},
                                 {"turn_interval_spread_s": 5.0, "turn_rate_per_s": 0.0},
                                 {"turn_interval_spread_s": -1.0}])
def test_bad_configuration_is_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        HoldAllConfig(**bad)


def test_every_ablation_is_registered():
    names = set(policy_names())
    assert {"holdall", "holdall+dwell", "holdall-no-slew", "holdall-no-search", "holdall-no-loiter",
            "holdall-no-maneuver", "holdall-v1", "holdall-no-particles", "holdall-no-pairs",
            "holdall-no-floor", "holdall-no-sweep", "holdall-v2+belief-loiter"} <= names
    ctx = planning_context(load_scenario("paper"))
    assert make_policy("holdall", ctx).tracker_options["maneuver_nis_gate"] > 0
    # the maneuver's tracker options go, the tracker's negative information and particle estimate stay
    assert make_policy("holdall-no-maneuver", ctx).tracker_options == {"negative_info_p_detect": 0.1,
                                                                       "negative_info_fov_scale": 0.8,
                                                                       "particle_estimate_count": 300}


def test_holdall_is_v4_with_the_particle_estimate_and_its_ablations_switch_one_piece():
    """``holdall`` is ``holdall-v4`` (the previous release's: ``holdall-v3``, holdall-v2's configuration
    with p_detect 0.5, misses over 0.8 of the FOV and 300 particles, with the tracker's negative
    information, p_detect 0.1 over 0.8 of the FOV) with the tracker's particle estimate (300 particles
    per track); ``holdall-v4`` is holdall without it; each ablation differs from holdall in its own
    switches only (``holdall-no-neginfo`` keeps the particle estimate); ``holdall+pest`` is gone (it
    is holdall); the development variants and the team's aircraft keep holdall-v2 (the configuration's
    defaults)."""
    from uav_planner.holdall_variants import HOLDALL_TRACKER, HOLDALL_V3, HOLDALL_V4_TRACKER

    ctx = planning_context(load_scenario("paper"))

    def cfg(name):
        return make_policy(name, ctx).manager.cfg

    def tracker(name):
        return make_policy(name, ctx).tracker_options

    v2 = cfg("holdall-v2")
    assert v2 == HoldAllConfig.for_context(ctx)
    assert (cfg("holdall").p_detect, cfg("holdall").miss_fov_scale, cfg("holdall").search_particles) == (0.5, 0.8, 300)
    assert (cfg("holdall") == dataclasses.replace(v2, **HOLDALL_V3) == cfg("holdall-v2+soft5+p300") == cfg("holdall-v3")
            == cfg("holdall-v4"))
    assert tracker("holdall-v4") == {**tracker("holdall-v3"), "negative_info_p_detect": 0.1, "negative_info_fov_scale": 0.8}
    assert tracker("holdall-v4") == {**tracker("holdall-v3"), **HOLDALL_V4_TRACKER} == tracker("holdall-v3+neginfo1")
    assert tracker("holdall") == {**tracker("holdall-v4"), "particle_estimate_count": 300}
    assert tracker("holdall") == {**tracker("holdall-v3"), **HOLDALL_TRACKER}
    assert tracker("holdall+pestcov") == {**tracker("holdall"), "particle_estimate_covariance": True}
    assert "holdall+pest" not in policy_names() and "holdall-no-pest" not in policy_names()
    assert "negative_info_p_detect" not in tracker("holdall-v3")
    assert cfg("holdall-no-neginfo") == cfg("holdall")
    assert tracker("holdall-no-neginfo") == {**tracker("holdall-v3"), "particle_estimate_count": 300}
    assert tracker("holdall-no-floor") == tracker("holdall") == tracker("holdall-no-soft") == tracker("holdall+dwell")
    assert cfg("holdall-no-floor") == dataclasses.replace(cfg("holdall"), look_floor_m2=0.0)
    assert cfg("holdall-no-soft") == dataclasses.replace(v2, search_particles=300) == cfg("holdall-v2+p300")
    assert cfg("holdall-no-p300") == cfg("holdall-v2+soft5")
    assert cfg("holdall-v2+lookahead2") == dataclasses.replace(v2, lookahead_s=2.0)
    team = make_aircraft_policy("team-holdall", [ctx, ctx], 0)
    assert team.name == "team-holdall" and team.policy.name == "holdall-v2" and team.policy.manager.cfg == v2
    assert make_aircraft_policy("team-holdall+lookahead2", [ctx, ctx], 1).policy.name == "holdall-v2+lookahead2"
    with pytest.raises(ValueError, match="holdall-v2"):
        TeamHoldAll([ctx, ctx], 0, base="holdall")


def test_holdall_runs_unchanged_on_ten_targets_and_degrades_gracefully():
    s = load_scenario("paper")
    ten = dataclasses.replace(s, name="paper-10", targets=dataclasses.replace(s.targets, count=10))
    r = run_pipeline(ten, seed=2, planner="holdall", duration_s=30.0)
    assert len(r.per_target()) == 10
    assert all(math.isfinite(v) for v in r.overall().values())
    assert sum(t["frames_detected"] for t in r.per_target()) > 0


def test_error_budget_time_unseen_and_shares():
    from uav_geoloc_sim.diagnose import budget, reach_m, time_unseen_s

    det = np.array([[False, True], [True, False], [False, False], [False, True]])
    np.testing.assert_allclose(time_unseen_s(det, 0.1), [[0.1, 0.0], [0.0, 0.1], [0.1, 0.2], [0.2, 0.0]])
    s = load_scenario("paper")
    r = run_pipeline(s, seed=3, planner="baseline", duration_s=20.0, record=True)
    b = budget([r.history], reach_m(s), s.dt_s)
    assert 0.0 <= b.out_of_reach_error <= 1.0 and 0.0 <= b.unseen_long_error <= 1.0
    e = np.linalg.norm(r.history.x_est[:, :, :2] - r.history.p_true_ne_m, axis=2)
    assert b.mean_error_m == pytest.approx(e.mean())


def test_a_seen_focus_is_re_centred_in_free_steps(ctx):
    """A target detected 12 deg off the pointing is followed without a pose change."""
    m = DwellingManager(ctx, HoldAllConfig())
    nav = _nav()
    m.poi = np.array([100.0, 0.0, 0.0])
    target = np.array([100.0, 40.0, 0.0])  # ~12 deg away from the UAV at (0, 0, -100)
    assert m._is_pose_change(target[None, :2], nav)[0]
    for _ in range(6):
        poi = m._approach(target, nav)
        assert not m._is_pose_change(poi[None, :2], nav)[0]
        m.poi = poi
    np.testing.assert_allclose(m.poi, target, atol=1e-9)
    off = DwellingManager(ctx, HoldAllConfig(use_smooth_follow=False))
    off.poi = np.array([100.0, 0.0, 0.0])
    np.testing.assert_allclose(off._approach(target, nav), target)


def test_hypotheses_keep_moving_past_the_search_horizon():
    cfg = HoldAllConfig(max_unseen_s=10.0)
    tracks = _tracks(0.0, [[0.0, 0.0]], [[5.0, 0.0]], [0.0])
    b = SearchBelief(tracks.ids, cfg)
    b.anchor(np.array([True]), tracks, 0.0)
    p20, _ = b.hypotheses(20.0)
    np.testing.assert_allclose(p20[0, 0], [100.0, 0.0])  # straight on, 20 s later
    frozen = SearchBelief(tracks.ids, dataclasses.replace(cfg, extend_hypotheses=False))
    frozen.anchor(np.array([True]), tracks, 0.0)
    np.testing.assert_allclose(frozen.hypotheses(20.0)[0][0, 0], [50.0, 0.0])


def test_an_exhausted_search_is_not_chosen_again(ctx):
    """Two equal targets; one has been searched everywhere in vain: the other is chosen."""
    cfg = HoldAllConfig(**V1)
    m = DwellingManager(ctx, cfg)
    t = 10.0
    tracks = _tracks(t, [[80.0, 0.0], [-80.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]], [0.0, 0.0], sigma=10.0)
    m.belief = SearchBelief(tracks.ids, cfg)
    m.belief.anchor(np.array([True, True]), _tracks(0.0, [[80.0, 0.0], [-80.0, 0.0]], [[0.0, 0.0]] * 2,
                                                     [0.0, 0.0]), 0.0)
    for exhausted in (0, 1):
        m.belief.log_miss[:] = 0.0
        m.belief.log_miss[exhausted] = -30.0
        pts, wts = m._hypotheses(tracks, t)
        m._choose_focus(tracks, _nav(t), t, pts, wts)
        assert m.focus == 1 - exhausted


def test_unseen_velocity_decay_is_off_for_the_paper_and_slows_only_unseen_tracks(ctx):
    from uav_tracker.track_bank import TrackBank

    assert ctx.ekf.unseen_velocity_decay_s is None  # the paper's EKF
    assert make_policy("holdall", ctx).tracker_options["unseen_velocity_decay_s"] == pytest.approx(30.0)
    cfg = dataclasses.replace(ctx.ekf, unseen_velocity_decay_s=30.0, unseen_decay_after_s=1.0)
    x = np.array([[0.0, 0.0, 5.0, 0.0, 150.0], [50.0, 0.0, 5.0, 0.0, 150.0]])
    P = np.tile(np.diag([9.0, 9.0, 0.25, 0.25, 4.0]), (2, 1, 1))
    bank = TrackBank([0, 1], x, P, 0.0, cfg, 1000.0)
    bank.last_seen_s[:] = [9.95, 0.0]  # track 0 seen just now, track 1 10 s ago
    bank.t_s = 10.0
    bank.predict_to(10.1, _nav(10.1))
    assert bank.x[0, 2] == pytest.approx(5.0)
    assert bank.x[1, 2] == pytest.approx(5.0 * math.exp(-0.1 / 30.0))
    paper = TrackBank([0, 1], x, P, 10.0, ctx.ekf, 1000.0)
    paper.predict_to(10.1, _nav(10.1))
    np.testing.assert_allclose(paper.x[:, 2], [5.0, 5.0])


def test_a_pose_that_holds_two_close_targets_is_chosen_over_two_poses(ctx):
    """Two targets 60 m apart are worth more together than a third, more uncertain one alone.

    The footprint 156 m away is about 84 m wide: a pose on one of the two barely holds the other.
    """
    p = [[120.0, 30.0], [120.0, -30.0], [-120.0, 0.0]]
    sig = np.array([8.0, 8.0, 10.0])  # each of the pair is worth less than the third alone
    tracks = _tracks(0.0, p, np.zeros((3, 2)), [0.0, 0.0, 0.0])
    tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = sig**2
    cfg = {"look_floor_m2": 0.0}
    pair = DwellingManager(ctx, HoldAllConfig(**cfg)).choose(tracks, _nav(), 0.0)
    np.testing.assert_allclose(pair[:2], [120.0, 0.0], atol=2.0)  # between the two: both in view
    alone = DwellingManager(ctx, HoldAllConfig(pair_poses=False, **cfg)).choose(tracks, _nav(), 0.0)
    np.testing.assert_allclose(alone[:2], [-120.0, 0.0], atol=2.0)


def test_pair_midpoints_are_every_pair_in_order():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]])
    np.testing.assert_allclose(pair_midpoints(pts), [[1.0, 0.0], [0.0, 2.0], [1.0, 2.0]])
    assert pair_midpoints(pts[:1]).shape == (0, 2)


def test_the_look_floor_moves_on_from_a_target_held_well(ctx):
    """The camera holds A (variance 400 m^2, no slew); B (1500 m^2) needs a pose change.

    Without a floor A's look is worth 400 / 0.5 s and B's 1500 / 2.5 s: it stays.  With a floor of
    800 m^2 (what a look cannot bring below) A's look is worth nothing and B's 700 / 2.5 s: it moves.
    """
    p = [[100.0, 0.0], [-100.0, 80.0]]
    tracks = _tracks(5.0, p, np.zeros((2, 2)), [5.0, 5.0])
    tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = np.array([200.0, 750.0])
    for floor, focus in ((0.0, 0), (800.0, 1)):
        m = DwellingManager(ctx, HoldAllConfig(look_floor_m2=floor, pair_poses=False))
        m.poi = np.array([100.0, 0.0, 0.0])
        m.choose(tracks, _nav(5.0), 5.0)
        assert m.focus == focus


def test_predicted_variance_is_the_error_now_at_zero_horizon_and_grows_as_the_model_says():
    """h = 0: the EKF variance plus the belief's spread (``_variances``).  h > 0: the constant-velocity
    prediction of P, the points moved straight on, and lambda 2 (1 - cos theta) E|v|^2 h^3 / 3."""
    P = np.tile(np.diag([4.0, 9.0, 0.25, 1.0, 4.0]), (1, 1, 1))
    P[0, 0, 2] = P[0, 2, 0] = 0.5
    pts = np.array([[[0.0, 0.0], [10.0, 0.0]]])
    vel = np.array([[[5.0, 0.0], [0.0, 5.0]]])
    wts = np.array([[0.5, 0.5]])
    tracks = TrackArrays(0.0, np.arange(1), np.zeros((1, 5)), P, np.zeros(1))
    now = predicted_variance(P, pts, vel, wts, 0.0, math.pi / 2, 1.0 / 30.0)
    np.testing.assert_allclose(now, DwellingManager._variances(tracks, pts, wts))
    np.testing.assert_allclose(now, 13.0 + 25.0)  # spread of two points 10 m apart: 5^2
    h = 2.0
    ekf = 13.0 + 2 * h * 0.5 + h * h * 1.25
    # moved: (10, 0) and (10, 10), still 10 m apart: spread 25
    turns = (1.0 / 30.0) * 2.0 * 1.0 * 25.0 * h**3 / 3.0
    np.testing.assert_allclose(predicted_variance(P, pts, vel, wts, h, math.pi / 2, 1.0 / 30.0),
                               ekf + 25.0 + turns)
    h = 4.0  # the points cross: (20, 0) and (10, 20), 10 and 20 m apart: spread (100 + 400) / 4
    ekf = 13.0 + 2 * h * 0.5 + h * h * 1.25
    turns = (1.0 / 30.0) * 2.0 * 25.0 * h**3 / 3.0
    np.testing.assert_allclose(predicted_variance(P, pts, vel, wts, h, math.pi / 2, 1.0 / 30.0),
                               ekf + 125.0 + turns)
    # without the points' velocities the points stay and the EKF's velocity variance stands for E|v|^2
    turns = (1.0 / 30.0) * 2.0 * 1.25 * h**3 / 3.0
    np.testing.assert_allclose(predicted_variance(P, pts, None, wts, h, math.pi / 2, 1.0 / 30.0),
                               ekf + 25.0 + turns)


@pytest.mark.parametrize("field", ["lookahead_s", "relook_radius_m", "look_floor_m2", "unfixed_weight"])
@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_a_negative_nan_or_infinite_lookahead_radius_or_floor_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        HoldAllConfig(**{field: value})


def test_the_lookahead_re_fixes_a_spreading_target_before_it_crosses_the_floor(ctx):
    """A (600 m^2 now, its cloud splitting at 10 m/s either way) and B (850 m^2, standing still):
    now only B is over the 800 m^2 floor and gets the look; 3 s on A's cloud has spread to
    600 + (30 m)^2 (and the turns to come) and A is the one worth a look."""
    p = [[100.0, 0.0], [-100.0, 80.0]]
    tracks = _tracks(5.0, p, np.zeros((2, 2)), [0.0, 0.0])
    tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = np.array([300.0, 425.0])
    tracks.P[:, 2, 2] = tracks.P[:, 3, 3] = 0.0
    cfg = dict(look_floor_m2=800.0, pair_poses=False, sweep_poses=False, exhausted_eps=0.0)
    focus = {}
    for h in (0.0, 3.0):
        m = DwellingManager(ctx, HoldAllConfig(lookahead_s=h, **cfg))
        m.poi = np.array([0.0, 200.0, 0.0])
        b = ParticleBelief(tracks.ids, m.cfg, None)
        b.t_s = 5.0
        b.anchored[:] = True
        b.p[:] = np.array(p)[:, None, :]
        b.v[:] = 0.0
        b.v[0, ::2] = [10.0, 0.0]
        b.v[0, 1::2] = [-10.0, 0.0]
        m.belief = b
        m._choose_focus(tracks, _nav(5.0), 5.0, b.p, b.w)
        focus[h] = m.focus
    assert focus == {0.0: 1, 3.0: 0}


def test_the_relook_deadline_is_when_the_turn_term_reaches_the_radius():
    """lambda 2 (1 - cos theta) v^2 u^3 / 3 = r^2: 5 m/s, right-angle turns every 30 s, r = 10 m:
    u^3 = 3 * 100 * 30 / (2 * 25) = 180 s^3; a target standing still never needs a re-look."""
    u = relook_deadline_s(np.array([5.0, 0.0]), 10.0, math.pi / 2, 1.0 / 30.0)
    np.testing.assert_allclose(u[0], 180.0 ** (1.0 / 3.0))
    assert u[1] == math.inf
    assert relook_deadline_s(np.array([5.0]), 10.0, 0.0, 1.0 / 30.0)[0] == math.inf
    P = np.zeros((1, 5, 5))
    pts, vel, wts = np.zeros((1, 1, 2)), np.array([[[5.0, 0.0]]]), np.ones((1, 1))
    np.testing.assert_allclose(predicted_variance(P, pts, vel, wts, u[0], math.pi / 2, 1.0 / 30.0), 100.0)


def test_a_target_past_its_relook_deadline_gets_a_look_under_the_floor(ctx):
    """A (600 m^2, moving at 5 m/s, unseen for 8 s: past its 5.6 s deadline for r = 10 m) and B
    (850 m^2, standing still, just seen): the floor gives B the look; without the floor for A
    (the re-look) A's 600 m^2 beats B's 50 m^2 over the floor."""
    p = [[100.0, 0.0], [-100.0, 80.0]]
    tracks = _tracks(8.0, p, [[5.0, 0.0], [0.0, 0.0]], [0.0, 8.0])
    tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = np.array([300.0, 425.0])
    tracks.P[:, 2, 2] = tracks.P[:, 3, 3] = 0.0
    focus = {}
    for r in (0.0, 10.0):
        m = DwellingManager(ctx, HoldAllConfig(relook_radius_m=r, look_floor_m2=800.0, pair_poses=False,
                                               sweep_poses=False, use_search=False))
        m.poi = np.array([0.0, 200.0, 0.0])
        m.choose(tracks, _nav(8.0), 8.0)
        focus[r] = m.focus
    assert focus == {0.0: 1, 10.0: 0}


def test_a_target_never_fixed_gets_the_look_over_a_fixed_one_above_the_floor(ctx):
    """A (fixed at 5 s, 900 m^2, in view) and B (never fixed: only its cue, 700 m^2, a pose change
    away): with the 800 m^2 floor A's 100 m^2 over it is worth 100 / 0.5 s and B nothing; with
    ``unfixed_weight`` B has no floor and its 700 m^2 / 2.5 s beats A.  A fix ends B's priority."""
    p = [[100.0, 0.0], [-100.0, 80.0]]
    focus = {}
    for w, seen_b in ((0.0, -math.inf), (1.0, -math.inf), (1.0, 4.0)):
        tracks = _tracks(5.0, p, np.zeros((2, 2)), [5.0, seen_b])
        tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = np.array([450.0, 350.0])
        m = DwellingManager(ctx, HoldAllConfig(unfixed_weight=w, look_floor_m2=800.0, pair_poses=False,
                                               sweep_poses=False, use_search=False))
        m.poi = np.array([100.0, 0.0, 0.0])
        m.choose(tracks, _nav(5.0), 5.0)
        focus[(w, seen_b)] = m.focus
    assert focus == {(0.0, -math.inf): 0, (1.0, -math.inf): 1, (1.0, 4.0): 0}


def test_idle_pair_holds_two_close_targets_in_one_pose_and_not_two_far_ones(ctx):
    """Both targets under the floor: two 16 m apart are held by their midpoint's pose with the
    option (the focus one of them), one pose per target without it; two 200 m apart never."""
    got = {}
    for pair in (False, True):
        for sep in (16.0, 200.0):
            tracks = _tracks(5.0, [[80.0, -sep / 2], [80.0, sep / 2]], np.zeros((2, 2)), [5.0, 5.0])
            m = DwellingManager(ctx, HoldAllConfig(idle_pair=pair, sweep_poses=False, use_search=False))
            m.choose(tracks, _nav(5.0), 5.0)
            got[pair, sep] = (m.focus, None if m.pose_ne_m is None else m.pose_ne_m.round(6).tolist())
    assert got[False, 16.0] == got[False, 200.0] == got[True, 200.0] == (0, None)
    assert got[True, 16.0][0] in (0, 1) and got[True, 16.0][1] == [80.0, 0.0]
    # three targets, the close pair rows 1 and 2 (pairs in pair_midpoints' order, not the first pair)
    tracks = _tracks(5.0, [[-150.0, 0.0], [80.0, -8.0], [80.0, 8.0]], np.zeros((3, 2)), [5.0, 5.0, 5.0])
    m = DwellingManager(ctx, HoldAllConfig(idle_pair=True, sweep_poses=False, use_search=False))
    m.choose(tracks, _nav(5.0), 5.0)
    assert m.focus in (1, 2) and m.pose_ne_m is not None and m.pose_ne_m.round(6).tolist() == [80.0, 0.0]


def test_particles_move_as_the_scenario_s_targets_do():
    """Straight lines without turns; the outward velocity reflected at the area's edge."""
    cfg = HoldAllConfig(turn_rate_per_s=0.0, search_particles=50)
    tracks = _tracks(0.0, [[0.0, 0.0], [240.0, 0.0]], [[3.0, 4.0], [5.0, 0.0]], [0.0, 0.0], sigma=1e-3)
    tracks.P[:, 2, 2] = tracks.P[:, 3, 3] = 1e-8
    b = ParticleBelief(tracks.ids, cfg, area_half_width_m=250.0)
    b.anchor(np.array([True, True]), tracks, 0.0)
    for k in range(1, 41):
        pts, w = b.hypotheses(0.1 * k)
    np.testing.assert_allclose(pts[0], np.tile([12.0, 16.0], (50, 1)), atol=1e-2)
    np.testing.assert_allclose(pts[1], np.tile([240.0, 0.0], (50, 1)), atol=1.1)  # turned back at 250 m
    assert np.all(b.v[1, :, 0] < 0.0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)


def test_particles_redrawn_at_a_fix_are_where_the_fix_is():
    """A target measured at t has its particles at its estimate of t, not one frame further on."""
    cfg = HoldAllConfig(turn_rate_per_s=0.0, search_particles=20)
    first = _tracks(0.0, [[0.0, 0.0], [50.0, 0.0]], [[0.0, 5.0], [0.0, 5.0]], [0.0, 0.0], sigma=1e-3)
    first.P[:, 2, 2] = first.P[:, 3, 3] = 1e-8
    b = ParticleBelief(first.ids, cfg, area_half_width_m=None)
    b.anchor(np.array([True, True]), first, 0.0)
    b.hypotheses(0.1)
    # target 0 measured at 0.2 s where it then is (1.0 m east); target 1 not measured
    fix = _tracks(0.2, [[0.0, 1.0], [50.0, 1.0]], [[0.0, 5.0], [0.0, 5.0]], [0.2, 0.0], sigma=1e-3)
    fix.P[:, 2, 2] = fix.P[:, 3, 3] = 1e-8
    b.anchor(np.array([True, False]), fix, 0.2)
    pts, _ = b.hypotheses(0.2)
    np.testing.assert_allclose(pts[0], np.tile([0.0, 1.0], (20, 1)), atol=1e-2)
    np.testing.assert_allclose(pts[1], np.tile([50.0, 1.0], (20, 1)), atol=1e-2)  # moved once to 0.2 s


def test_particles_all_redrawn_take_only_the_move_s_draws():
    """Every target fixed: the skipped move leaves the particles and the generator as the full move would."""
    cfg = HoldAllConfig(search_particles=30, turn_rate_per_s=0.5)  # many turns: the second draw is taken
    start = _tracks(0.0, [[0.0, 0.0], [240.0, 0.0]], [[3.0, 4.0], [5.0, 0.0]], [0.0, 0.0], sigma=2.0)
    fix = _tracks(0.3, [[1.0, 1.0], [241.0, 0.0]], [[3.0, 4.0], [5.0, 0.0]], [0.3, 0.3], sigma=2.0)
    fast, full = (ParticleBelief(start.ids, cfg, area_half_width_m=250.0) for _ in range(2))
    for b in (fast, full):
        b.anchor(np.array([True, True]), start, 0.0)
    full.hypotheses(0.3)  # the move taken in full, then the redraw
    full.anchor(np.array([True, True]), fix, 0.3)
    fast.anchor(np.array([True, True]), fix, 0.3)  # the redraw with the move's draws only
    for name in ("p", "v", "w", "mass"):
        assert np.array_equal(getattr(fast, name), getattr(full, name)), name
    assert fast.rng.random() == full.rng.random()


def test_particle_misses_lower_the_mass_and_resample_onto_what_is_left():
    cfg = HoldAllConfig(search_particles=40, p_detect=0.9)
    tracks = _tracks(0.0, [[0.0, 0.0]], [[0.0, 0.0]], [0.0], sigma=10.0)
    b = ParticleBelief(tracks.ids, cfg, None)
    b.anchor(np.array([True]), tracks, 0.0)
    south = b.p[0, :, 0] < -8.0  # about a fifth of the particles
    inside = (~south[None, :]).astype(float)  # all but the southern ones in view, no detection
    share = float(inside.mean())
    b.record_miss(np.array([True]), inside)
    assert b.mass[0] == pytest.approx(1.0 - 0.9 * share)
    np.testing.assert_allclose(b.w[0][~south] / b.w[0][south][0], 0.1)
    b.record_miss(np.array([True]), inside)  # again: the effective size drops under a quarter
    # drawn again, nearly all from the particles the misses left (those hold 96 % of the weight)
    assert (b.p[0, :, 0] < -8.0).mean() >= 0.9
    np.testing.assert_allclose(b.w[0], 1.0 / 40)


@pytest.mark.parametrize("name", [n for n in policy_names() if n.startswith("holdall")])
def test_every_holdall_variant_runs(name):
    r = run_pipeline(load_scenario("paper"), seed=2, planner=name, duration_s=5.0)
    assert all(math.isfinite(v) for v in r.overall().values())


def test_holdall_repeats_itself():
    s = load_scenario("paper")
    a, b = (run_pipeline(s, seed=3, planner="holdall", duration_s=20.0).overall() for _ in range(2))
    assert a == b


@pytest.mark.parametrize("north_m", [150.0, 220.0, 5000.0])
def test_the_sweep_never_walks_the_pointing_out_of_the_camera_range(ctx, north_m):
    """A free step grows with the slant range: from a pointing near (or past) the range, the steps
    that would leave it are dropped (they walked a widecam pointing off toward the horizon)."""
    nav = _nav(20.0)
    m = DwellingManager(ctx, HoldAllConfig())
    m.poi = np.array([north_m, 0.0, 0.0])
    steps = m._free_steps(nav)
    slant = np.hypot(np.linalg.norm(steps - nav.p_ned_m[:2], axis=1), nav.p_ned_m[2])
    assert (slant <= ctx.camera.range_m).all()
    if north_m == 150.0:
        assert steps.shape == (16, 2)  # well inside the range: every direction has its step
    if north_m == 5000.0:
        assert steps.shape == (0, 2)  # past the range: no step is kept


def test_a_lost_target_beside_the_footprint_is_swept_to_without_a_pose_change(ctx):
    """A lost target's cloud lies ~18 deg beside the pointing (out of view, a pose change away).

    A free step toward it (within ``follow_margin`` of the 7.5 deg threshold) brings the cloud
    into the footprint at once: the sweep takes it (no blind frames); without the sweep the
    manager slews to the cloud and is blind for 2 s.
    """
    t, nav = 20.0, _nav(20.0)
    tracks = _tracks(t, [[100.0, 45.0]], [[0.0, 0.0]], [5.0], sigma=20.0)
    cloud = np.array([100.0, 45.0]) + np.random.default_rng(0).normal(0.0, 2.0, (100, 2))
    for sweep in (True, False):
        m = DwellingManager(ctx, HoldAllConfig(sweep_poses=sweep))
        m.poi = np.array([100.0, 0.0, 0.0])
        b = m.belief = ParticleBelief(tracks.ids, m.cfg, ctx.area_half_width_m)
        b.p[0], b.v[0], b.t_s, b.anchored[:] = cloud, 0.0, t, True
        assert m._is_pose_change(cloud.mean(axis=0)[None, :], nav)[0]
        steps = m._free_steps(nav)
        assert steps.shape == (16, 2) and not m._is_pose_change(steps, nav).any()
        poi = m.choose(tracks, nav, t)
        assert m.focus == 0
        if sweep:
            assert m.blind_until_s < t and poi[1] > 5.0  # moved toward the cloud, still usable
            assert m._coverage(poi[None, :2], b.p[:, :, None, :], b.w, nav)[0, 0] > 0.9
        else:
            assert m.blind_until_s == pytest.approx(t + ctx.slew_time_s)


def test_renewal_turns_wait_the_shortest_interval_then_come():
    """Turn clocks: no particle turns within the shortest interval; by the longest, every one has."""
    cfg = HoldAllConfig(search_particles=50, turn_interval_spread_s=10.0)  # intervals 20-40 s, as paper's targets
    tracks = _tracks(0.0, [[0.0, 0.0]], [[5.0, 0.0]], [0.0], sigma=1e-3)
    tracks.P[:, 2, 2] = tracks.P[:, 3, 3] = 1e-8
    b = ParticleBelief(tracks.ids, cfg, area_half_width_m=None)
    b.anchor(np.array([True]), tracks, 0.0)
    for k in range(1, 196):
        b.hypotheses(0.1 * k)
    np.testing.assert_allclose(b.v[0], np.tile([5.0, 0.0], (50, 1)), atol=1e-3)  # 19.5 s: no turn yet
    for k in range(196, 401):
        b.hypotheses(0.1 * k)
    assert np.all(np.abs(b.v[0, :, 0] - 5.0) > 1.0)  # 40 s: each has turned (once or more, +-90 deg each)
    np.testing.assert_allclose(np.linalg.norm(b.v[0], axis=1), 5.0, atol=1e-3)  # at the same speed
    assert np.all(b.next_turn_s[0] >= 40.0)
    poisson = ParticleBelief(tracks.ids, HoldAllConfig(search_particles=50), area_half_width_m=None)
    poisson.anchor(np.array([True]), tracks, 0.0)
    for k in range(1, 196):
        poisson.hypotheses(0.1 * k)
    assert np.any(np.abs(poisson.v[0, :, 0] - 5.0) > 1.0)  # the Poisson model turns some before 20 s


def test_roughening_spreads_the_copies_a_resampling_makes():
    for rough, distinct in ((0.0, lambda d: d < 20), (2.0, lambda d: d == 40)):
        cfg = HoldAllConfig(search_particles=40, particle_roughen_m=rough)
        tracks = _tracks(0.0, [[0.0, 0.0]], [[0.0, 0.0]], [0.0], sigma=10.0)
        b = ParticleBelief(tracks.ids, cfg, None)
        b.anchor(np.array([True]), tracks, 0.0)
        keep = np.zeros((1, 40))
        keep[0, np.argsort(b.p[0, :, 0])[8:]] = 1.0  # all but the 8 southernmost missed in view
        b.record_miss(np.array([True]), keep)
        b.record_miss(np.array([True]), keep)  # resampled, nearly all onto the 8
        assert distinct(np.unique(b.p[0].round(9), axis=0).shape[0]), rough


def test_a_used_up_search_is_drawn_again_from_the_track():
    cfg = HoldAllConfig(search_particles=40, reseed_mass=0.05)
    tracks = _tracks(0.0, [[0.0, 0.0]], [[0.0, 0.0]], [0.0], sigma=5.0)
    b = ParticleBelief(tracks.ids, cfg, None)
    b.anchor(np.array([True]), tracks, 0.0)
    b.record_miss(np.array([True]), np.ones((1, 40)))  # everything searched: mass 0.1
    assert not b.reseed(tracks).any() and b.mass[0] == pytest.approx(0.1)
    b.record_miss(np.array([True]), np.ones((1, 40)))  # 0.01: under the threshold
    moved = _tracks(0.0, [[100.0, 0.0]], [[0.0, 0.0]], [0.0], sigma=5.0)
    assert b.reseed(moved).all() and b.mass[0] == 1.0
    assert abs(float(b.p[0, :, 0].mean()) - 100.0) < 5.0
    off = ParticleBelief(tracks.ids, HoldAllConfig(search_particles=40), None)
    off.anchor(np.array([True]), tracks, 0.0)
    off.record_miss(np.array([True]), np.ones((1, 40)))
    off.record_miss(np.array([True]), np.ones((1, 40)))
    assert not off.reseed(moved).any()


def test_the_miss_margin_leaves_a_point_at_the_footprint_s_edge_possible(ctx):
    from uav_planner.dwg_mpc import fov_membership
    nav = _nav()
    edge = np.array([[100.0 * math.tan(math.radians(14.0)), 0.0]])  # 14 deg off nadir: inside the 15 deg half FOV
    for scale, inside in ((1.0, True), (0.8, False)):
        m = DwellingManager(ctx, HoldAllConfig.for_context(ctx, miss_fov_scale=scale))
        assert bool(fov_membership(np.zeros((1, 2)), edge, nav, m._miss_camera)[0, 0]) is inside


def test_a_gain_power_under_one_weighs_a_large_error_less_against_a_re_fix(ctx):
    """A (1,200 m^2, in view) and B (3,000 m^2, a pose change away), floor 800 m^2: the squared error
    (power 1) makes B's 2,200 / 2.5 s beat A's 400 / 0.5 s; its root (power 0.5) makes A's
    (34.6 - 28.3) / 0.5 s beat B's (54.8 - 28.3) / 2.5 s."""
    p = [[100.0, 0.0], [-100.0, 80.0]]
    tracks = _tracks(5.0, p, np.zeros((2, 2)), [5.0, 5.0])
    tracks.P[:, 0, 0] = tracks.P[:, 1, 1] = np.array([600.0, 1500.0])
    for power, focus in ((1.0, 1), (0.5, 0)):
        m = DwellingManager(ctx, HoldAllConfig(gain_power=power, look_floor_m2=800.0, pair_poses=False,
                                               sweep_poses=False, use_search=False))
        m.poi = np.array([100.0, 0.0, 0.0])
        m.choose(tracks, _nav(5.0), 5.0)
        assert m.focus == focus, power


def _random_frames(seed, frames):
    """Random UAV states, candidate poses and target clouds, some wide, some on the FOV's edges."""
    rng = np.random.default_rng(seed)
    for _ in range(frames):
        p_u = np.array([*rng.uniform(-300.0, 300.0, 2), -rng.uniform(60.0, 200.0)])
        nav = NavState(0.0, p_u, np.array([13.0, 0.0, 0.0]), *rng.normal(0.0, 0.2, 2), rng.uniform(-math.pi, math.pi))
        C, n, S = int(rng.integers(1, 40)), int(rng.integers(1, 7)), int(rng.choice([1, 5]))
        M = int(rng.choice([int(rng.integers(1, 120)), 50, 300]))  # 25 points and more a multiple of 25: grouped
        cand = p_u[:2] + rng.normal(0.0, 150.0, (C, 2))
        centre = p_u[:2] + rng.normal(0.0, 200.0, (n, 1, 1, 2))
        spread = centre + rng.normal(0.0, 1.0, (n, M, S, 2)) * rng.choice([1.0, 10.0, 100.0], (n, 1, 1, 1))
        yield cand, spread, nav


@pytest.mark.parametrize("scale", [1.0, 0.8])
def test_fov_inside_is_fov_membership_to_the_bit_for_the_pairs_it_keeps_and_none_it_leaves_out(ctx, scale):
    from uav_planner.dwg_mpc import fov_inside, fov_membership
    camera = dataclasses.replace(ctx.camera, fov_rad=scale * ctx.camera.fov_rad)
    left_out = 0
    for cand, spread, nav in _random_frames(3, 300):
        C, (n, M, S) = cand.shape[0], spread.shape[:3]
        ref = fov_membership(cand, spread.reshape(-1, 2), nav, camera).reshape(C, n, M, S)
        poses, rows, inside = fov_inside(cand, spread, nav, camera)
        np.testing.assert_array_equal(inside, ref[poses, rows])
        kept = np.zeros((C, n), bool)
        kept[poses, rows] = True
        assert not ref[~kept].any()
        left_out += int((~kept).sum())
    assert left_out > 0  # the bounds leave pairs out


def test_coverage_is_the_full_membership_s_weighted_mass_to_the_bit(ctx):
    from uav_planner.dwg_mpc import fov_membership
    m = DwellingManager(ctx, HoldAllConfig.for_context(ctx))
    rng = np.random.default_rng(5)
    for cand, spread, nav in _random_frames(4, 200):
        C, (n, M, S) = cand.shape[0], spread.shape[:3]
        wts = rng.random((n, M))
        wts /= wts.sum(axis=1, keepdims=True)
        # the expression _coverage had before it left out the pairs fov_inside bounds
        inside = fov_membership(cand, spread.reshape(-1, 2), nav, ctx.camera)
        ref = (inside.reshape(C, n, M, S).mean(axis=3) * wts[None]).sum(axis=2)
        np.testing.assert_array_equal(m._coverage(cand, spread, wts, nav), ref)


@pytest.mark.parametrize("height_px", [640, 480])
def test_in_view_is_its_previous_expression_to_the_bit(ctx, height_px):
    from uav_msgs_py.geometry.camera import in_view
    camera = dataclasses.replace(ctx.camera, height_px=height_px)
    t = math.tan(camera.half_fov_rad)
    t_y, r2 = t * camera.height_px / camera.width_px, camera.range_m**2
    rng = np.random.default_rng(6)
    p = rng.normal(0.0, 100.0, (7, 400, 3))
    p[0, :, 0] = t * p[0, :, 2]  # on the edges, at the range, behind, at the centre, not a number
    p[1, :, 1] = -t_y * p[1, :, 2]
    p[2] *= camera.range_m / np.linalg.norm(p[2], axis=1, keepdims=True)
    p[3, :, 2] = -np.abs(p[3, :, 2])
    p[4, :50] = 0.0
    p[5, :50, 1] = np.nan
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    ref = (np.abs(x) <= t * z) & (np.abs(y) <= t_y * z) & (z > 0.0) & ((x * x + y * y) + z * z <= r2)
    np.testing.assert_array_equal(in_view(p, camera), ref)
    np.testing.assert_array_equal(in_view(p[:, ::3], camera), ref[:, ::3])  # a strided view


def test_particle_turns_and_reflections_are_their_previous_expressions_to_the_bit():
    cfg = HoldAllConfig(search_particles=300)
    rng = np.random.default_rng(7)
    for _ in range(20):
        b = ParticleBelief(np.arange(5), cfg, 500.0)
        b.p, b.v = rng.uniform(-520.0, 520.0, (5, 300, 2)), rng.normal(0.0, 5.0, (5, 300, 2))
        p, v = b.p.copy(), b.v.copy()
        turn = rng.random((5, 300)) < 0.05
        ang = rng.choice([-1.0, 1.0], int(turn.sum())) * cfg.turn_angle_rad
        _rotate(b.v, turn, ang)
        c, s = np.cos(ang), np.sin(ang)
        vn, ve = v[turn, 0], v[turn, 1]
        v[turn] = np.array([c * vn - s * ve, s * vn + c * ve]).T  # the expressions the belief's _turn had
        np.testing.assert_array_equal(b.v, v)
        _reflect_at(b.p, b.v, b.area)
        outward = (np.abs(p) >= 500.0) & (p * v > 0.0)  # and its _reflect had
        np.testing.assert_array_equal(b.v, np.where(outward, -v, v))


@pytest.mark.parametrize("h", [0.0, 2.0])
def test_predicted_variance_takes_its_squared_norms_as_sums_over_the_last_axis_to_the_bit(h):
    """The squared norms by columns are the numbers of ``(d**2).sum(axis=2)``, the sum the choice was made with."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((5, 5, 5))
    P = A @ A.transpose(0, 2, 1)
    pts, vel = 100.0 * rng.standard_normal((5, 300, 2)), 5.0 * rng.standard_normal((5, 300, 2))
    wts = rng.random((5, 300))
    wts /= wts.sum(axis=1, keepdims=True)
    moved = pts + h * vel if h else pts
    mean = (wts[:, :, None] * moved).sum(axis=1)
    spread = (wts * ((moved - mean[:, None, :]) ** 2).sum(axis=2)).sum(axis=1)
    if h == 0.0:
        want = P[:, 0, 0] + P[:, 1, 1] + spread
    else:
        ekf = P[:, 0, 0] + P[:, 1, 1] + 2.0 * h * (P[:, 0, 2] + P[:, 1, 3]) + h * h * (P[:, 2, 2] + P[:, 3, 3])
        v2 = (wts * (vel**2).sum(axis=2)).sum(axis=1)
        want = ekf + spread + (1.0 / 30.0) * 2.0 * (1.0 - math.cos(math.pi / 2)) * v2 * h**3 / 3.0
    np.testing.assert_array_equal(predicted_variance(P, pts, vel, wts, h, math.pi / 2, 1.0 / 30.0), want)
