"""The team's path planner: k-means groups on predicted positions, groups to aircraft by travel time."""

import numpy as np
import pytest

from uav_geoloc_sim.components import planning_context
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.paths import Method2Planner
from uav_planner.team import (
    SharedAssignments,
    TeamPathPlanner,
    assign_groups,
    farthest_point_seeds,
    kmeans_ne,
    predicted_ne_m,
    team_assignment,
)

# two clusters 400 m apart: ids 10-12 in the west, 13-14 in the east
_WEST = [[0.0, -200.0], [20.0, -210.0], [-15.0, -190.0]]
_EAST = [[10.0, 200.0], [-10.0, 215.0]]


@pytest.fixture(scope="module")
def ctx():
    return planning_context(load_scenario("paper"))


def _nav(n, e) -> NavState:
    return NavState(0.0, np.array([n, e, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)


def _tracks(p_ne, sig=None, v_ne=None) -> TrackArrays:
    p = np.asarray(p_ne, dtype=float)
    n = p.shape[0]
    v = np.zeros((n, 2)) if v_ne is None else np.asarray(v_ne, dtype=float)
    s = np.full(n, 10.0) if sig is None else np.asarray(sig, dtype=float)
    P = np.zeros((n, 5, 5))
    P[:, 0, 0] = P[:, 1, 1] = s**2
    P[:, 2, 2] = P[:, 3, 3] = 1.0
    P[:, 4, 4] = 4.0
    x = np.column_stack([p, v, np.full(n, 150.0)])
    return TrackArrays(0.0, np.arange(10, 10 + n, dtype=np.int64), x, P, np.full(n, -np.inf))


def test_predicted_positions_follow_the_constant_velocity_model():
    tr = _tracks([[0.0, 0.0], [10.0, 5.0]], v_ne=[[1.0, -2.0], [0.0, 3.0]])
    np.testing.assert_allclose(predicted_ne_m(tr, 2.0), [[2.0, -4.0], [10.0, 11.0]], rtol=0, atol=1e-12)


@pytest.mark.parametrize("uavs,expected", [
    ([(0.0, -100.0), (0.0, 100.0)], ([10, 11, 12], [13, 14])),
    ([(0.0, 100.0), (0.0, -100.0)], ([13, 14], [10, 11, 12])),
    # both east: the least summed travel time sends the western one west (352 + 45 m < 55 + 452 m)
    ([(0.0, 150.0), (0.0, 250.0)], ([10, 11, 12], [13, 14])),
])
def test_two_aircraft_two_separated_clusters_each_gets_one_cluster(uavs, expected):
    tr = _tracks(_WEST + _EAST)
    a = team_assignment(tr, np.array(uavs), np.array([13.0, 13.0]), 1.0)
    assert [sorted(ids.tolist()) for ids in a.ids_of_uav] == [list(e) for e in expected]


def test_shared_assignments_compute_once_per_inputs_and_equal_team_assignment():
    tr = _tracks(_WEST + _EAST, v_ne=[[1.0, 0.5]] * 5)
    uavs, speeds = np.array([[0.0, -100.0], [0.0, 100.0]]), np.array([13.0, 13.0])
    shared = SharedAssignments(size=2)
    a = shared.assignment(tr, uavs, speeds, 1.0)
    own = team_assignment(tr, uavs, speeds, 1.0)
    assert [x.tobytes() for x in a.ids_of_uav] == [x.tobytes() for x in own.ids_of_uav]
    assert a.centroids_ne_m.tobytes() == own.centroids_ne_m.tobytes()
    # another aircraft's copy of the same inputs: the same result, which none may change
    same = TrackArrays(tr.t_s, tr.ids.copy(), tr.x.copy(), tr.P.copy(), tr.last_seen_s.copy())
    assert shared.assignment(same, uavs.copy(), speeds.copy(), 1.0) is a
    with pytest.raises(ValueError):
        a.labels[0] = 1
    # any input a bit off, or another previous assignment: computed anew
    moved = tr.x.copy()
    moved[0, 2] = np.nextafter(moved[0, 2], np.inf)
    b = shared.assignment(TrackArrays(tr.t_s, tr.ids, moved, tr.P, tr.last_seen_s), uavs, speeds, 1.0)
    assert b is not a
    assert shared.assignment(tr, uavs, speeds, 1.0, previous=b) is not a
    assert shared.assignment(tr, uavs[::-1].copy(), speeds, 1.0) is not a


def test_kmeans_is_deterministic_and_recovers_separated_clusters():
    rng = np.random.default_rng(4)
    centres = np.array([[-200.0, -200.0], [200.0, 0.0], [0.0, 220.0]])
    p = np.concatenate([c + rng.normal(0.0, 15.0, (6, 2)) for c in centres])
    labels, c = kmeans_ne(p, 3)
    labels2, c2 = kmeans_ne(p, 3)
    np.testing.assert_array_equal(labels, labels2)
    np.testing.assert_array_equal(c, c2)
    assert {tuple(np.unique(labels[i:i + 6])) for i in (0, 6, 12)} == {(0,), (1,), (2,)}
    for g in range(3):
        np.testing.assert_allclose(c[g], p[labels == g].mean(axis=0), rtol=0, atol=1e-9)


def test_an_empty_group_is_reseeded_so_every_group_keeps_a_point():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [100.0, 0.0], [101.0, 0.0]])
    labels, _ = kmeans_ne(p, 3, init_ne_m=np.array([[0.0, 0.0], [0.0, 0.0], [100.0, 0.0]]))
    assert sorted(np.bincount(labels, minlength=3).tolist()) == [1, 1, 2]
    assert farthest_point_seeds(p, 2).tolist() in ([[0.0, 0.0], [101.0, 0.0]], [[101.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="1 <= k <= n"):
        kmeans_ne(p, 5)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 7])
def test_every_target_has_an_owner_for_any_team_size(m):
    rng = np.random.default_rng(m)
    tr = _tracks(rng.uniform(-250.0, 250.0, (5, 2)), v_ne=rng.normal(0.0, 5.0, (5, 2)))
    a = team_assignment(tr, rng.uniform(-250.0, 250.0, (m, 2)), np.full(m, 13.0), 1.0)
    owned = np.concatenate(a.ids_of_uav)
    assert set(owned.tolist()) == set(tr.ids.tolist())
    if m <= 5:  # a partition: nobody shares a target
        assert owned.size == tr.n
    else:  # more aircraft than targets: each target's group has at least one aircraft, spares join
        assert all(ids.size >= 1 for ids in a.ids_of_uav)


def test_group_assignment_is_the_least_summed_travel_time():
    c = np.array([[0.0, 0.0], [100.0, 0.0]])
    u = np.array([[90.0, 0.0], [60.0, 0.0], [-5.0, 0.0]])
    # two aircraft: uav0 -> 1 (10 s) + uav1 -> 0 (60 s) = 70 s beats 90 + 40 = 130 s
    assert assign_groups(c, u[:2], np.ones(2)).tolist() == [1, 0]
    # three: uav0 -> 1 (10 s) + uav2 -> 0 (5 s) is the best one-to-one; spare uav1 joins its nearest, 1
    assert assign_groups(c, u, np.ones(3)).tolist() == [1, 1, 0]
    # travel time, not distance: a fast uav0 (10 m/s) takes the far group, 9 + 40 s < 1 + 60 s
    assert assign_groups(c, u[:2], np.array([10.0, 1.0])).tolist() == [0, 1]


def test_one_aircraft_team_is_method2(ctx):
    rng = np.random.default_rng(9)
    tr = _tracks(rng.uniform(-250.0, 250.0, (5, 2)), sig=rng.uniform(5.0, 30.0, 5))
    nav, poi = _nav(0.0, 0.0), np.zeros(3)
    team = TeamPathPlanner([ctx]).plan_team(tr, [nav], poi[None, :], 0.0)
    np.testing.assert_array_equal(team[0], Method2Planner(ctx).plan(tr, nav, poi, 0.0))


def test_team_sends_each_aircraft_to_its_cluster_where_method2_doubles_up(ctx):
    # the west cluster is far more uncertain: alone, Method 2 sends both aircraft west
    tr = _tracks(_WEST + _EAST, sig=[40.0, 40.0, 40.0, 5.0, 5.0])
    navs = [_nav(0.0, -100.0), _nav(0.0, 100.0)]
    pois = np.array([[0.0, -200.0, 0.0], [0.0, 200.0, 0.0]])
    alone = [Method2Planner(ctx).plan(tr, nav, poi, 0.0) for nav, poi in zip(navs, pois)]
    assert all(g[1] < 0.0 for g in alone)
    planner = TeamPathPlanner([ctx, ctx])
    goals = planner.plan_team(tr, navs, pois, 0.0)
    assert goals[0][1] < -150.0 and goals[1][1] > 150.0
    assert planner.stats == {"assignments": 1, "reassignments": 0}
    # the next plan (1 s later, targets moved a little) keeps the groups: warm-started, no relabel
    moved = _tracks(np.array(_WEST + _EAST) + 2.0, sig=[40.0, 40.0, 40.0, 5.0, 5.0])
    planner.plan_team(moved, navs, pois, 1.0)
    assert planner.stats == {"assignments": 2, "reassignments": 0}


def test_misuse_is_refused(ctx):
    planner = TeamPathPlanner([ctx, ctx])
    with pytest.raises(ValueError, match="one nav and one point"):
        planner.plan_team(_tracks(_WEST), [_nav(0.0, 0.0)], np.zeros((1, 3)), 0.0)
    with pytest.raises(ValueError, match="horizon_s"):
        TeamPathPlanner([ctx], horizon_s=-1.0)
    with pytest.raises(ValueError, match="at least one aircraft"):
        TeamPathPlanner([])


def test_team_holdall_share_also_holds_the_other_group_s_targets_in_reach(ctx):
    """+share: aircraft 0 (west) also holds an eastern target that lies within its reach."""
    from uav_planner.team_policies import TeamHoldAll

    p = np.array(_WEST + _EAST)
    n = p.shape[0]
    x = np.column_stack([p, np.zeros((n, 2)), np.full(n, 150.0)])
    tracks = TrackArrays(0.0, np.arange(10, 10 + n), x, np.tile(np.eye(5), (n, 1, 1)), np.zeros(n))
    navs = [_nav(0.0, -20.0), _nav(0.0, 300.0)]  # the eastern pair is 220-235 m from aircraft 0
    plain, share = TeamHoldAll([ctx, ctx], 0), TeamHoldAll([ctx, ctx], 0, share_in_reach=True)
    assert share.name == "team-holdall+share" and share.reach_m is not None
    reach = share.reach_m
    d = np.linalg.norm(p - navs[0].p_ned_m[:2], axis=1)
    assert plain._mine(tracks, navs, 0.0).ids.tolist() == [10, 11, 12]
    assert share._mine(tracks, navs, 0.0).ids.tolist() == [10, 11, 12] + [int(i) for i in np.arange(13, 15)[d[3:] <= reach]]
    assert (d[3:] <= reach).any() and not (d[3:] <= reach).all()


def test_team_holdall_belief_loiter_runs_holdall_belief_loiter_per_aircraft(ctx):
    from uav_planner.policy import make_aircraft_policy
    from uav_planner.team_policies import TeamHoldAll

    pol = make_aircraft_policy("team-holdall+belief-loiter", [ctx, ctx], 1)
    assert isinstance(pol, TeamHoldAll) and pol.name == "team-holdall+belief-loiter"
    assert pol.policy.name == "holdall-v2+belief-loiter" and pol.policy.planner.belief is not None
    assert TeamHoldAll([ctx, ctx], 1).policy.planner.belief is None  # team-holdall: the estimates' loiter


@pytest.mark.parametrize(("name", "lookahead_s", "relook_m", "unfixed"), [
    ("team-holdall", 0.0, 0.0, 0.0), ("team-holdall+lookahead2", 2.0, 0.0, 0.0), ("team-holdall+lookahead", 3.0, 0.0, 0.0),
    ("team-holdall+lookahead4", 4.0, 0.0, 0.0), ("team-holdall+lookahead6", 6.0, 0.0, 0.0),
    ("team-holdall+relook", 0.0, 10.0, 0.0), ("team-holdall+relook20", 0.0, 20.0, 0.0),
    ("team-holdall+lookahead2+first", 2.0, 0.0, 1.0)])
def test_team_holdall_variants_run_their_holdall_variant_per_aircraft(ctx, name, lookahead_s, relook_m, unfixed):
    from uav_planner.policy import make_aircraft_policy
    from uav_planner.team_policies import TeamHoldAll

    pol = make_aircraft_policy(name, [ctx, ctx], 1)
    assert isinstance(pol, TeamHoldAll) and pol.name == name
    cfg = pol.policy.manager.cfg
    assert (cfg.lookahead_s, cfg.relook_radius_m, cfg.unfixed_weight) == (lookahead_s, relook_m, unfixed)
    assert cfg.look_floor_m2 == 800.0  # only the value of a look changes, not the floor


def test_team_holdall_lookahead2_soft5_runs_the_softened_search_per_aircraft(ctx):
    from uav_planner.policy import make_aircraft_policy

    pol = make_aircraft_policy("team-holdall+lookahead2+soft5", [ctx, ctx], 0)
    cfg = pol.policy.manager.cfg
    base = make_aircraft_policy("team-holdall+lookahead2", [ctx, ctx], 0).policy.manager.cfg
    assert pol.policy.name == "holdall-v2+lookahead2+soft5" and cfg.lookahead_s == 2.0
    assert (cfg.p_detect, cfg.miss_fov_scale) == (0.5, 0.8) != (base.p_detect, base.miss_fov_scale)


def test_team_holdall_idlepair_runs_holdall_v2_s_idle_pair_per_aircraft(ctx):
    from uav_planner.policy import make_aircraft_policy

    pol = make_aircraft_policy("team-holdall+lookahead2+soft5+idlepair+pest", [ctx, ctx], 1)
    base = make_aircraft_policy("team-holdall+lookahead2+soft5+pest", [ctx, ctx], 1)
    assert pol.policy.manager.cfg.idle_pair and not base.policy.manager.cfg.idle_pair
    assert pol.tracker_options == base.tracker_options and pol.tracker_options["particle_estimate_count"] == 300
    assert pol.policy.manager.cfg.lookahead_s == base.policy.manager.cfg.lookahead_s == 2.0
