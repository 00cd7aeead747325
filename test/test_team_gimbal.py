"""The joint gimbal choice of a team: Eq. (18) sequentially, each aircraft given the earlier ones' looks."""

import numpy as np
import pytest

from uav_geoloc_sim.components import planning_context
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.dwg_mpc import DwgMpcManager
from uav_planner.team_gimbal import TeamDwgMpcManager, sequential_team_choice

# two pairs of targets 100 m apart; each pair fits one footprint, no pose holds both pairs
_PAIR_A = [[0.0, 0.0], [0.0, 10.0]]
_PAIR_B = [[100.0, 0.0], [100.0, 10.0]]
_UAVS = [(50.0, -60.0, -100.0), (50.0, 70.0, -100.0)]


@pytest.fixture(scope="module")
def ctx():
    return planning_context(load_scenario("paper"))


def _nav(p) -> NavState:
    return NavState(0.0, np.array(p, dtype=float), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)


def _tracks(sig_a: float, sig_b: float) -> TrackArrays:
    p = np.array(_PAIR_A + _PAIR_B)
    sig = np.array([sig_a, sig_a, sig_b, sig_b])
    L = np.sqrt(np.sum((p - np.array(_UAVS[0][:2])) ** 2, axis=1) + 100.0**2)
    x = np.column_stack([p, np.zeros((4, 2)), L])
    P = np.zeros((4, 5, 5))
    P[:, 0, 0] = P[:, 1, 1] = sig**2
    P[:, 2, 2] = P[:, 3, 3] = 1.0
    P[:, 4, 4] = 4.0
    return TrackArrays(0.0, np.arange(10, 14, dtype=np.int64), x, P, np.full(4, -np.inf))


def _held(dec) -> set[int]:
    """The rows of the targets the chosen candidate holds."""
    return set(np.flatnonzero(dec.in_fov[dec.choice]).tolist())


def test_one_aircraft_is_the_single_manager_bit_identical(ctx):
    tracks, nav = _tracks(20.0, 17.0), _nav(_UAVS[0])
    single = DwgMpcManager(ctx).decide(tracks, nav, 3.0)
    team = sequential_team_choice(tracks, [nav], [ctx], 3.0)
    (dec,) = team.decisions
    np.testing.assert_array_equal(dec.cost, single.cost)
    np.testing.assert_array_equal(dec.G, single.G)
    np.testing.assert_array_equal(dec.in_fov, single.in_fov)
    assert dec.choice == single.choice and dec.length_scale_m == single.length_scale_m


def test_two_cameras_do_not_stare_at_one_pair_while_the_other_goes_stale(ctx):
    tracks = _tracks(20.0, 17.0)  # both pairs uncertain; pair A a little more
    navs = [_nav(p) for p in _UAVS]
    # alone, each aircraft would look at pair A (the uncoordinated choice doubles up) ...
    alone = [DwgMpcManager(ctx).decide(tracks, nav, 0.0) for nav in navs]
    assert [_held(d) for d in alone] == [{0, 1}, {0, 1}]
    # ... jointly, the second sees A measured already and takes the stale pair B
    team = sequential_team_choice(tracks, navs, [ctx, ctx], 0.0)
    assert [_held(d) for d in team.decisions] == [{0, 1}, {2, 3}]
    # the joint choice leaves the team less uncertain than the doubled-up one
    doubled = np.log(np.trace(_after(tracks, navs, ctx, [alone[0], alone[1]]), axis1=-2, axis2=-1)).sum()
    assert team.team_cost < doubled
    # and it is the exhaustive joint optimum of Eq. (18) here (every pair of candidates tried)
    assert team.team_cost == pytest.approx(_exhaustive_best(tracks, navs, ctx), rel=1e-12)


def test_both_look_at_one_pair_when_the_criterion_says_it_pays(ctx):
    # pair B was just measured well (0.5 m): a second look at A gains more than a look at B
    tracks = _tracks(20.0, 0.5)
    navs = [_nav(p) for p in _UAVS]
    team = sequential_team_choice(tracks, navs, [ctx, ctx], 0.0)
    assert [_held(d) for d in team.decisions] == [{0, 1}, {0, 1}]
    d1 = team.decisions[1]
    on_b = [c for c in range(d1.cost.size) if set(np.flatnonzero(d1.in_fov[c])) == {2, 3}]
    assert on_b and d1.cost[d1.choice] < d1.cost[on_b].min()


def test_the_order_of_choice_is_a_parameter_and_is_checked(ctx):
    tracks = _tracks(20.0, 17.0)
    navs = [_nav(p) for p in _UAVS]
    rev = sequential_team_choice(tracks, navs, [ctx, ctx], 0.0, order=[1, 0])
    assert rev.order == (1, 0) and [_held(d) for d in rev.decisions] == [{2, 3}, {0, 1}]
    with pytest.raises(ValueError, match="permutation"):
        sequential_team_choice(tracks, navs, [ctx, ctx], 0.0, order=[0, 0])
    with pytest.raises(ValueError, match="one nav, context"):
        sequential_team_choice(tracks, navs, [ctx], 0.0)


def test_team_manager_points_each_camera_at_its_pair_and_follows_it(ctx):
    navs = [_nav(p) for p in _UAVS]
    mgr = TeamDwgMpcManager([ctx, ctx])
    pois = mgr.choose_team(_tracks(20.0, 17.0), navs, 0.0)
    np.testing.assert_allclose(pois, [[0.0, 5.0, 0.0], [100.0, 5.0, 0.0]])
    assert [m.stats["decisions"] for m in mgr.members] == [1, 1]
    moved = _tracks(20.0, 17.0)
    moved.x[:, 0] += 1.0  # every target 1 m north, before the next decision: followed, not re-decided
    pois = mgr.choose_team(moved, navs, 0.5)
    np.testing.assert_allclose(pois, [[1.0, 5.0, 0.0], [101.0, 5.0, 0.0]])
    assert [m.stats["decisions"] for m in mgr.members] == [1, 1]
    empty = TrackArrays(1.0, np.zeros(0, np.int64), np.zeros((0, 5)), np.zeros((0, 5, 5)), np.zeros(0))
    np.testing.assert_allclose(mgr.choose_team(empty, navs, 1.0)[:, :2], [p[:2] for p in _UAVS])


def _after(tracks, navs, ctx, decisions):
    from uav_planner.dwg_mpc import measured_covariance, positive_definite

    P = positive_definite(tracks.P)
    for nav, dec in zip(navs, decisions):
        P = np.where(dec.in_fov[dec.choice][:, None, None], measured_covariance(tracks, nav, ctx.ekf, P), P)
    return P


def _exhaustive_best(tracks, navs, ctx):
    from uav_planner.dwg_mpc import measured_covariance, positive_definite

    single = [DwgMpcManager(ctx).decide(tracks, nav, 0.0) for nav in navs]
    best = np.inf
    P0 = positive_definite(tracks.P)
    for a in range(single[0].in_fov.shape[0]):
        P1 = np.where(single[0].in_fov[a][:, None, None], measured_covariance(tracks, navs[0], ctx.ekf, P0), P0)
        for b in range(single[1].in_fov.shape[0]):
            P2 = np.where(single[1].in_fov[b][:, None, None], measured_covariance(tracks, navs[1], ctx.ekf, P1), P1)
            best = min(best, float(np.log(np.trace(P2, axis1=-2, axis2=-1)).sum()))
    return best
