"""The paper's path planner, Eqs. (19)-(23): pair costs, the integral term, planning over time."""

import itertools
import math

import numpy as np
import pytest

from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.dwg_mpc import DwgMpcManager
from uav_planner.paths import (
    Method2Planner,
    horizontal_covariance_det_m4,
    method2_costs,
    variance_rate_product_integral,
)
from uav_planner.policy import PlanningContext, make_policy
from uav_tracker.ekf import predict
from uav_tracker.ekf_config import EkfConfig


def _ctx(speed=10.0, q=0.0) -> PlanningContext:
    cam = CameraModel(math.radians(30.0), 640, 640, 250.0, 2.0)
    ekf = EkfConfig(q, 1.0, (0.2, 0.2, 0.4), (0.01, 0.01, 0.03), 0.01, 0.1)
    return PlanningContext(cam, ekf, speed, 100.0, 1.0, 2.0, 0.25 * cam.fov_rad, 0.1)


NAV = NavState(0.0, np.array([0.0, 0.0, -100.0]), np.array([10.0, 0.0, 0.0]), 0.0, 0.0, 0.0)


def _three_targets() -> TrackArrays:
    """T0 at (100, 0), T1 at (0, 200), T2 at (100, 100); position sigma^2 100, 400, 50 m^2;
    velocity sigma^2 1, 0.25, 4 (m/s)^2; no position-velocity correlation."""
    p = np.array([[100.0, 0.0], [0.0, 200.0], [100.0, 100.0]])
    pp, pv = np.array([100.0, 400.0, 50.0]), np.array([1.0, 0.25, 4.0])
    P = np.zeros((3, 5, 5))
    P[:, 0, 0] = P[:, 1, 1] = pp
    P[:, 2, 2] = P[:, 3, 3] = pv
    P[:, 4, 4] = 1.0
    x = np.column_stack([p, np.zeros((3, 2)), np.full(3, 150.0)])
    return TrackArrays(0.0, np.array([7, 8, 9]), x, P, np.full(3, -np.inf))


def test_method2_picks_the_hand_computed_best_pair():
    """With q = 0 and no position-velocity correlation, Pdot_n Pdot_e = 4 P_vn P_ve t^2 and the
    integral is 4/3 P_vn P_ve T^3.  V_a = 10 m/s, beta = 0.05 1/s, w = (1, 1, 1), per-term max
    normalisation over the six ordered pairs:

    * divisors: max |P| = 400^2; max 1/d_ui = 1/100; max I_i(t_ui) = I_2(sqrt(2) 10 s) = 60339.8;
      max 1/d_ij = 1/100; max I_j(t_uj) = I_2(t_u1 + d_12 / V_a = 34.142 s) = 849045.
    * f1(2) = 2500/160000 + 100/141.42 + 1 = 1.72273 (Eq. (20)).
    * f2(2, 1): t_u1 = (141.42 + 141.42)/10 = 28.284 s (Eq. (23));
      I_1 = 4/3 0.0625 28.284^3 = 1885.6; f2 = exp(-1.41421) (1 + 100/141.42 + 1885.6/849045)
      = 0.243117 x 1.709328 = 0.41557 (Eq. (22)).
    * J(2, 1) = 2.13830, ahead of J(2, 0) = 2.0471 and J(1, 2) = 1.8235.
    """
    tracks = _three_targets()
    J = method2_costs(tracks, NAV, uav_speed_mps=10.0, q_velocity=0.0, beta_per_s=0.05)
    assert np.all(np.isneginf(np.diag(J)))
    I2 = 4.0 / 3.0 * 16.0 * (math.sqrt(2.0) * 10.0) ** 3
    I2_far = 4.0 / 3.0 * 16.0 * ((200.0 + math.sqrt(2.0) * 100.0) / 10.0) ** 3
    t_u1 = 2.0 * math.sqrt(2.0) * 100.0 / 10.0
    I1 = 4.0 / 3.0 * 0.0625 * t_u1**3
    f1 = 2500.0 / 160000.0 + 100.0 / (math.sqrt(2.0) * 100.0) + 1.0
    f2 = math.exp(-0.05 * t_u1) * (1.0 + 100.0 / (math.sqrt(2.0) * 100.0) + I1 / I2_far)
    assert pytest.approx(60339.78, rel=1e-6) == I2 and I2_far == pytest.approx(849045.1, rel=1e-6)
    assert J[2, 1] == pytest.approx(f1 + f2, rel=1e-12)
    assert J[2, 1] == pytest.approx(2.13830, abs=1e-5)
    assert np.unravel_index(np.argmax(J), J.shape) == (2, 1)
    planner = Method2Planner(_ctx(), beta=0.05)
    np.testing.assert_allclose(planner.plan(tracks, NAV, np.zeros(3), 0.0), [100.0, 100.0, 0.0])
    assert planner.target_id == 9


def test_the_eq20_normalisation_changes_the_choice():
    """Eq. (20)'s divisors reused in (22): the second leg's integral (to 34 s) dominates, 14.07."""
    J = method2_costs(_three_targets(), NAV, 10.0, 0.0, 0.05, normalisation="eq20")
    assert np.unravel_index(np.argmax(J), J.shape) == (1, 2)
    assert J[1, 2] == pytest.approx(4.1945, abs=1e-4)


def _reference_costs(tracks, nav, V, q, beta, w, min_d=1.0):
    """Eqs. (19)-(23) one pair at a time, the integral by fine quadrature of the predicted variances."""
    n = tracks.n
    p, P = tracks.p_ne_m, tracks.P

    def var_rate(k, t):
        Pn = 2 * P[k, 0, 2] + 2 * t * P[k, 2, 2] + q * t * t
        Pe = 2 * P[k, 1, 3] + 2 * t * P[k, 3, 3] + q * t * t
        return Pn * Pe

    def integral(k, T):
        ts = np.linspace(0.0, T, 4001)
        return float(np.trapezoid(var_rate(k, ts), ts))

    det = [P[k, 0, 0] * P[k, 1, 1] - P[k, 0, 1] ** 2 for k in range(n)]
    du = [max(math.hypot(*(p[k] - nav.p_ned_m[:2])), min_d) for k in range(n)]
    raw1 = {i: (det[i], 1 / du[i], integral(i, du[i] / V)) for i in range(n)}
    raw2 = {}
    for i, j in itertools.permutations(range(n), 2):
        dij = max(math.dist(p[i], p[j]), min_d)
        tuj = (du[i] + dij) / V
        raw2[i, j] = (math.exp(-beta * tuj), det[j], 1 / dij, integral(j, tuj))
    s1 = [max(abs(r[k]) for r in raw1.values()) for k in range(3)]
    s2 = [max(abs(r[k + 1]) for r in raw2.values()) for k in range(3)]
    J = np.full((n, n), -np.inf)
    for (i, j), (disc, *terms) in raw2.items():
        f1 = sum(w[k] * raw1[i][k] / s1[k] for k in range(3))
        f2 = disc * sum(w[k] * terms[k] / s2[k] for k in range(3))
        J[i, j] = f1 + f2
    return J


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_batched_costs_match_a_pair_by_pair_reference(seed):
    rng = np.random.default_rng(seed)
    n = 4
    A = rng.normal(size=(n, 5, 5))
    P = A @ np.swapaxes(A, 1, 2) * 20.0 + np.eye(5)
    x = np.column_stack([rng.uniform(-250, 250, (n, 2)), rng.normal(0, 5, (n, 2)), np.full(n, 150.0)])
    tracks = TrackArrays(0.0, np.arange(n), x, P, np.zeros(n))
    w = (1.0, 0.5, 2.0)
    J = method2_costs(tracks, NAV, 13.0, 0.1, 0.05, w)
    np.testing.assert_allclose(J, _reference_costs(tracks, NAV, 13.0, 0.1, 0.05, w), rtol=1e-6)


def test_the_integral_term_is_that_of_the_trackers_prediction():
    """Closed form vs. the EKF's own prediction (11) stepped finely, differentiated numerically."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 5, 5))
    P0 = A @ np.swapaxes(A, 1, 2) + np.eye(5)
    x = np.column_stack([rng.normal(0, 50, (3, 2)), rng.normal(0, 3, (3, 2)), np.full(3, 150.0)])
    q, T, dt = 0.1, 12.0, 1e-3
    Q = np.diag([0.0, 0.0, q, q, 1.0])
    P, rates = P0.copy(), []
    pu, vu = np.array([0.0, 0.0, -100.0]), np.zeros(3)
    for _ in range(int(round(T / dt))):
        xn, Pn = predict(x, P, dt, pu, vu, Q)
        rates.append(((Pn[:, 0, 0] - P[:, 0, 0]) / dt) * ((Pn[:, 1, 1] - P[:, 1, 1]) / dt))
        x, P = xn, Pn
    numeric = np.sum(rates, axis=0) * dt
    closed = variance_rate_product_integral(P0, q, np.full(3, T))
    np.testing.assert_allclose(closed, numeric, rtol=2e-3)


def test_determinant_is_of_the_horizontal_block():
    P = np.zeros((1, 5, 5))
    P[0, :2, :2] = [[4.0, 1.0], [1.0, 9.0]]
    P[0, 2:, 2:] = 1e6 * np.eye(3)
    assert horizontal_covariance_det_m4(P)[0] == pytest.approx(35.0)


def test_plan_holds_the_target_between_plans_and_follows_its_estimate():
    planner = Method2Planner(_ctx(), beta=0.05)
    tracks = _three_targets()
    planner.plan(tracks, NAV, np.zeros(3), 0.0)
    x = tracks.x.copy()
    x[2, :2] += [5.0, -3.0]
    x[1, :2] = [20.0, 20.0]  # T1 close to the UAV, its velocity uncertain: T1 now wins (J(1, 0) =
    P = tracks.P.copy()      # 2.913), but it is not yet time to re-plan
    P[1, 2:4, 2:4] *= 100.0
    moved = TrackArrays(0.5, tracks.ids, x, P, tracks.last_seen_s)
    np.testing.assert_allclose(planner.plan(moved, NAV, np.zeros(3), 0.5), [105.0, 97.0, 0.0])
    assert planner.stats == {"plans": 1, "switches": 0}
    goal = planner.plan(moved, NAV, np.zeros(3), 1.0)
    assert planner.target_id == 8 and planner.stats == {"plans": 2, "switches": 1}
    np.testing.assert_allclose(goal, [20.0, 20.0, 0.0])


def test_one_track_is_the_goal_and_no_track_keeps_the_poi():
    planner = Method2Planner(_ctx())
    t = _three_targets()
    one = TrackArrays(0.0, t.ids[:1], t.x[:1], t.P[:1], t.last_seen_s[:1])
    np.testing.assert_allclose(planner.plan(one, NAV, np.zeros(3), 0.0), [100.0, 0.0, 0.0])
    empty = TrackArrays(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 5)), np.zeros((0, 5, 5)), np.zeros(0))
    np.testing.assert_allclose(planner.plan(empty, NAV, np.array([1.0, 2.0, 0.0]), 5.0), [1.0, 2.0, 0.0])


@pytest.mark.parametrize("kwargs,message", [
    ({"beta": -0.01}, "beta"),
    ({"beta": math.nan}, "beta"),
    ({"weights": (1.0, -1.0, 1.0)}, "weights"),
    ({"weights": (1.0, 1.0)}, "weights"),
    ({"normalisation": "sum"}, "normalisation"),
    ({"min_distance_m": 0.0}, "min_distance_m"),
])
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Method2Planner(_ctx(), **kwargs)


def test_method2_policy_pairs_the_papers_manager_and_planner():
    pol = make_policy("method2", _ctx())
    assert isinstance(pol.manager, DwgMpcManager) and isinstance(pol.planner, Method2Planner)


def test_method2_runs_through_the_pipeline():
    r = run_pipeline(load_scenario("paper"), seed=1, planner="method2", duration_s=20)
    assert r.frames == 200
    assert all(math.isfinite(v) and v >= 0.0 for v in r.overall().values())
    assert sum(t["frames_detected"] for t in r.per_target()) > 0
