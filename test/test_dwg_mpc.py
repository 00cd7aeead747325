"""The paper's gimbal manager: DWG (17), candidates, FOV test, MPC (18), decisions over time."""

import dataclasses
import math

import numpy as np
import pytest

from uav_geoloc_sim.components import make_sensor, planning_context
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_geoloc_sim.sensor import gimbal_command_angles
from uav_geoloc_sim.streams import make_streams
from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.ground import ground_offsets_ned
from uav_msgs_py.geometry.rotations import (
    R_inertial_to_body,
    R_inertial_to_camera_via,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import NavState, TargetTruth, TrackArrays
from uav_planner.dwg_mpc import (
    DwgMpcManager,
    dwg_candidates,
    dwg_matrix,
    footprint_length_scale_m,
    fov_membership,
    log_trace_criterion,
    measured_covariance,
    pose_rotations,
    positive_definite,
    product_trace_criterion,
)
from uav_planner.policy import PlanningContext, make_policy
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import euler_error_axes, measurement_covariance, measurement_model


@pytest.fixture(scope="module")
def ctx() -> PlanningContext:
    return planning_context(load_scenario("paper"))


def _nav(p=(0.0, 0.0, -100.0), yaw=0.0, roll=0.0, pitch=0.0, t=0.0) -> NavState:
    return NavState(t, np.array(p, dtype=float), np.array([13.0, 0.0, 0.0]), roll, pitch, yaw)


def _tracks(p_ne, sig_pos, sig_vel=1.0, nav=None, t=0.0) -> TrackArrays:
    """Tracks with diagonal covariances: position sigma per track, velocity sigma, L from geometry."""
    nav = nav or _nav()
    p = np.asarray(p_ne, dtype=float)
    n = p.shape[0]
    sp = np.broadcast_to(np.asarray(sig_pos, dtype=float), (n,))
    L = np.sqrt(np.sum((p - nav.p_ned_m[:2]) ** 2, axis=1) + nav.p_ned_m[2] ** 2)
    x = np.column_stack([p, np.zeros((n, 2)), L])
    P = np.zeros((n, 5, 5))
    P[:, 0, 0] = P[:, 1, 1] = sp**2
    P[:, 2, 2] = P[:, 3, 3] = sig_vel**2
    P[:, 4, 4] = 4.0
    return TrackArrays(t, np.arange(10, 10 + n, dtype=np.int64), x, P, np.full(n, -np.inf))


# --- Eq. (17) -------------------------------------------------------------------------------

def test_dwg_matches_hand_computed_values_on_three_targets():
    p = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 10.0]])
    var_n = np.array([1.0, 2.0, 3.0])
    var_e = np.array([1.0, 1.0, 2.0])
    G = dwg_matrix(p, var_n, var_e, length_scale_m=5.0)
    # d01 = 5, d02 = 10, d12 = sqrt(45); denominators sqrt(3^2 + 2^2), sqrt(4^2 + 3^2), sqrt(5^2 + 3^2)
    g01 = math.exp(-5.0 / 5.0) / math.sqrt(13.0)         # 0.102032
    g02 = math.exp(-10.0 / 5.0) / 5.0                    # 0.027067
    g12 = math.exp(-math.sqrt(45.0) / 5.0) / math.sqrt(34.0)  # 0.044833
    expected = np.array([[0.0, g01, g02], [g01, 0.0, g12], [g02, g12, 0.0]])
    np.testing.assert_allclose(G, expected, rtol=1e-12, atol=0.0)
    assert G[0, 1] == pytest.approx(0.102032, abs=1e-6)


def test_dwg_is_symmetric_with_zero_diagonal():
    rng = np.random.default_rng(17)
    p = rng.uniform(-250.0, 250.0, (30, 2))
    G = dwg_matrix(p, rng.uniform(1.0, 400.0, 30), rng.uniform(1.0, 400.0, 30), length_scale_m=50.0)
    np.testing.assert_allclose(G, G.T, rtol=0.0, atol=0.0)
    assert np.all(np.diag(G) == 0.0) and np.all(G >= 0.0)


def test_literal_length_scale_of_one_metre_vanishes_beyond_tens_of_metres():
    p = np.array([[0.0, 0.0], [50.0, 0.0]])
    G = dwg_matrix(p, np.ones(2), np.ones(2), length_scale_m=1.0)
    assert G[0, 1] == pytest.approx(math.exp(-50.0) / math.sqrt(8.0), rel=1e-12)
    assert G[0, 1] < 1e-20


@pytest.mark.parametrize("scale", [-1.0, 0.0, math.nan, math.inf])
def test_dwg_refuses_a_bad_length_scale(scale):
    with pytest.raises(ValueError, match="length_scale_m"):
        dwg_matrix(np.zeros((2, 2)), np.ones(2), np.ones(2), length_scale_m=scale)


def test_default_length_scale_is_the_footprint_radius_at_the_slant_range(ctx):
    nav = _nav()
    tan = math.tan(ctx.camera.half_fov_rad)
    assert footprint_length_scale_m(nav, None, ctx.camera) == pytest.approx(100.0 * tan)
    poi = np.array([100.0, 0.0, 0.0])
    assert footprint_length_scale_m(nav, poi, ctx.camera) == pytest.approx(math.sqrt(2.0) * 100.0 * tan)
    far = np.array([1000.0, 0.0, 0.0])  # beyond the camera's range: capped at it
    assert footprint_length_scale_m(nav, far, ctx.camera) == pytest.approx(ctx.camera.range_m * tan)


# --- candidates -----------------------------------------------------------------------------

def test_candidates_are_top_k_column_sums_with_nearest_neighbour_means():
    p = np.array([[0.0, 0.0], [10.0, 0.0], [12.0, 0.0], [200.0, 0.0]])
    G = dwg_matrix(p, np.ones(4), np.ones(4), length_scale_m=20.0)
    first, nb, pts = dwg_candidates(G, p)
    col = G.sum(axis=0)
    assert list(first) == list(np.argsort(-col, kind="stable"))
    assert first[0] == 1  # target 1 sits between 0 and 2: the densest
    nearest = {0: 1, 1: 2, 2: 1, 3: 2}
    assert [nearest[int(i)] for i in first] == list(nb)
    np.testing.assert_allclose(pts, 0.5 * (p[first] + p[nb]))
    f2, nb2, pts2 = dwg_candidates(G, p, top_k=2)
    assert list(f2) == list(first[:2]) and pts2.shape == (2, 2)
    assert len(dwg_candidates(G, p, top_k=99)[0]) == 4


def test_a_lone_target_is_its_own_candidate():
    p = np.array([[30.0, -20.0]])
    first, nb, pts = dwg_candidates(dwg_matrix(p, np.ones(1), np.ones(1)), p)
    assert list(first) == [0] and list(nb) == [0]
    np.testing.assert_allclose(pts, p)


# --- FOV test -------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fov_membership_agrees_with_the_simulated_camera(seed):
    """Each candidate's predicted membership equals what the sensor sees with the gimbal settled on it."""
    s = load_scenario("paper")
    rng = np.random.default_rng(seed)
    nav = _nav(p=(rng.uniform(-50, 50), rng.uniform(-50, 50), -100.0), yaw=rng.uniform(-math.pi, math.pi),
               roll=math.radians(rng.uniform(-20, 20)), pitch=math.radians(rng.uniform(-5, 5)))
    # clusters so that several targets share footprints
    centres = rng.uniform(-150.0, 150.0, (4, 2))
    p = (centres[:, None, :] + rng.normal(0.0, 15.0, (4, 5, 2))).reshape(-1, 2)
    points = np.vstack([centres, p[:6]])
    pred = fov_membership(points, p, nav, s.camera.model())
    assert pred.shape == (points.shape[0], p.shape[0])
    sensor = make_sensor(s, make_streams(seed, 0))
    truth = TargetTruth(0.0, np.arange(p.shape[0]), p, np.zeros_like(p))
    for c, q in enumerate(points):
        sensor.azimuth_rad, sensor.elevation_rad = gimbal_command_angles(np.array([q[0], q[1], 0.0]), nav)
        dets, _ = sensor.observe(nav, truth)
        assert set(dets.ids.tolist()) == set(np.flatnonzero(pred[c]).tolist())
    assert pred.any() and not pred.all()


# --- Eq. (18) -------------------------------------------------------------------------------

def test_measured_covariance_is_the_information_form_of_eq18(ctx):
    nav = _nav(yaw=0.4, roll=0.1)
    tracks = _tracks([[60.0, 20.0], [-40.0, 90.0]], [8.0, 15.0])
    P_post = measured_covariance(tracks, nav, ctx.ekf)
    rel = np.column_stack([tracks.p_ne_m - nav.p_ned_m[:2], np.full(2, 100.0)])
    rng = np.linalg.norm(rel, axis=1)
    los = rel / rng[:, None]
    _, H = measurement_model(tracks.x, los)
    R = measurement_covariance(rng, los, euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), ctx.ekf)
    R = R + ctx.ekf.gps_bias_cov  # the consider GPS bias counts as an error of every look
    info = np.linalg.inv(tracks.P) + np.swapaxes(H, 1, 2) @ np.linalg.inv(R) @ H
    np.testing.assert_allclose(P_post, np.linalg.inv(info), rtol=1e-8, atol=1e-9)
    assert np.all(np.trace(P_post, axis1=1, axis2=2) < np.trace(tracks.P, axis1=1, axis2=2))


def test_log_form_has_the_argmin_of_the_product_form():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 5, 5))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(5)
    P_post = 0.3 * P
    in_fov = rng.random((8, 6)) < 0.4
    log_cost = log_trace_criterion(P, P_post, in_fov)
    prod_cost = product_trace_criterion(P, P_post, in_fov)
    np.testing.assert_allclose(log_cost, np.log(prod_cost), rtol=1e-12)
    assert np.argmin(log_cost) == np.argmin(prod_cost)


def _two_pair_scene():
    """Pair A (targets 0, 1) well known, pair B (2, 3) very uncertain, target 4 out of range."""
    p = [[60.0, 0.0], [68.0, 0.0], [-60.0, 30.0], [-68.0, 30.0], [600.0, 600.0]]
    return _tracks(p, [3.0, 3.0, 40.0, 40.0, 5.0])


def test_mpc_picks_the_candidate_that_covers_the_most_uncertain_pair(ctx):
    mgr = DwgMpcManager(ctx)
    tracks, nav = _two_pair_scene(), _nav()
    dec = mgr.decide(tracks, nav, 0.0)
    chosen = {int(dec.first_ids[dec.choice]), int(dec.neighbour_ids[dec.choice])}
    assert chosen == {12, 13}
    # the chosen pose holds both uncertain targets and nothing else
    assert list(np.flatnonzero(dec.in_fov[dec.choice])) == [2, 3]
    # the DWG ranks the certain pair first (small variances in the denominator of (17)) ...
    assert {int(dec.first_ids[0]), int(dec.neighbour_ids[0])} == {10, 11}
    # ... so with only the top 2 column sums as candidates, the MPC can only choose pair A
    dec2 = DwgMpcManager(ctx, top_k=2).decide(tracks, nav, 0.0)
    assert {int(dec2.first_ids[dec2.choice]), int(dec2.neighbour_ids[dec2.choice])} == {10, 11}


def test_choose_follows_the_chosen_pair_between_decisions(ctx):
    mgr = DwgMpcManager(ctx)
    tracks, nav = _two_pair_scene(), _nav()
    poi0 = mgr.choose(tracks, nav, 0.0)
    np.testing.assert_allclose(poi0, [-64.0, 30.0, 0.0])
    # the estimates move and pair B becomes the well-known one: no re-decision before 1 s
    x = tracks.x.copy()
    x[2:4, 0] += 2.0
    P = tracks.P.copy()
    P[2:4, :2, :2] /= 100.0
    P[0:2, :2, :2] *= 400.0
    moved = TrackArrays(0.5, tracks.ids, x, P, tracks.last_seen_s)
    np.testing.assert_allclose(mgr.choose(moved, nav, 0.5), [-62.0, 30.0, 0.0])
    assert mgr.stats["decisions"] == 1
    poi1 = mgr.choose(moved, nav, 1.0)  # a decision: pair A is now the uncertain one
    np.testing.assert_allclose(poi1, [64.0, 0.0, 0.0])
    assert mgr.stats == {"decisions": 2, "switches": 1, "predicted_pose_changes": 1}


def test_a_pluggable_criterion_is_used(ctx):
    calls = []

    def most_targets(P_prior, P_post, in_fov):
        calls.append(in_fov.shape)
        return -in_fov.sum(axis=1).astype(float)

    mgr = DwgMpcManager(ctx, criterion=most_targets)
    dec = mgr.decide(_two_pair_scene(), _nav(), 0.0)
    assert calls == [(5, 5)] and dec.in_fov[dec.choice].sum() == 2


def test_no_tracks_looks_straight_down(ctx):
    empty = TrackArrays(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 5)), np.zeros((0, 5, 5)), np.zeros(0))
    np.testing.assert_allclose(DwgMpcManager(ctx).choose(empty, _nav(p=(5.0, 6.0, -100.0)), 0.0), [5.0, 6.0, 0.0])


@pytest.mark.parametrize("kwargs,message", [
    ({"length_scale_m": -3.0}, "length_scale_m"),
    ({"length_scale_m": 0.0}, "length_scale_m"),
    ({"top_k": 0}, "top_k"),
    ({"top_k": 2.5}, "top_k"),
    ({"criterion": "log"}, "criterion"),
])
def test_bad_arguments_are_refused(ctx, kwargs, message):
    with pytest.raises(ValueError, match=message):
        DwgMpcManager(ctx, **kwargs)


# --- policies -------------------------------------------------------------------------------

def test_method1_pairs_the_manager_with_fly_to_poi(ctx):
    pol = make_policy("method1", ctx)
    assert isinstance(pol.manager, DwgMpcManager) and type(pol.planner).__name__ == "FlyToPoiPlanner"


def test_a_user_planner_class_gets_the_papers_manager(ctx):
    pol = make_policy("uav_planner.paths:Method2Planner", ctx)
    assert isinstance(pol.manager, DwgMpcManager)


def test_method1_runs_through_the_pipeline():
    r = run_pipeline(load_scenario("paper"), seed=1, planner="method1", duration_s=20)
    assert r.frames == 200
    assert all(math.isfinite(v) and v >= 0.0 for v in r.overall().values())
    assert sum(t["frames_detected"] for t in r.per_target()) > 0


def test_works_with_a_hand_built_context():
    cam = CameraModel(math.radians(30.0), 640, 640, 250.0, 2.0)
    ekf = EkfConfig(0.1, 1.0, (0.2, 0.2, 0.4), (0.01, 0.01, 0.03), 0.01, 0.1)
    ctx = PlanningContext(cam, ekf, 13.0, 100.0, 1.0, 2.0, 0.25 * cam.fov_rad, 0.1)
    poi = DwgMpcManager(ctx, length_scale_m=1.0).choose(_two_pair_scene(), _nav(), 0.0)
    assert poi.shape == (3,) and np.all(np.isfinite(poi))


def test_a_slightly_indefinite_track_covariance_still_gives_finite_costs(ctx):
    """Regression: a never-seen track of `paper` seed 6 (method2, t = 39 s) whose P came out of
    the Euler prediction (11) with an eigenvalue of -0.09; the Kalman form of Eq. (18) then gave
    a posterior trace of -33.6 and log() a NaN."""
    P = np.array([
        [8430.516, 0.0, 231.855, 0.0, 164.011002533],
        [0.0, 8430.516, 0.0, 231.855, 6674.24854560],
        [231.855, 0.0, 7.9, 0.0, 4.22016996611],
        [0.0, 231.855, 0.0, 7.9, 183.512092373],
        [164.011002533, 6674.24854560, 4.22016996611, 183.512092373, 5286.94378562]])
    x = np.array([46.98994229596, 53.85631464041, -1.870053478918, -0.8762925756230, 167.6798657560])
    nav = NavState(39.0, np.array([45.6526467390, -78.8635822503, -99.2067851568]),
                   np.array([-12.816351394, 2.177415200, 0.0]), 0.30610053638, -0.02845832361, 3.01815030376)
    assert np.linalg.eigvalsh(P).min() < -0.05
    one = TrackArrays(39.0, np.array([2]), x[None], P[None], np.array([-np.inf]))
    no_bias = dataclasses.replace(ctx.ekf, gps_bias_sigma_ned_m=(0.0, 0.0, 0.0))  # R as it was then
    assert np.trace(measured_covariance(one, nav, no_bias)[0]) < 0.0  # the unguarded formula
    tracks = _two_pair_scene()
    bad = TrackArrays(39.0, tracks.ids, np.vstack([tracks.x[:2], x, tracks.x[3:]]),
                      np.concatenate([tracks.P[:2], P[None], tracks.P[3:]]), tracks.last_seen_s)
    with np.errstate(invalid="raise", divide="raise"):
        dec = DwgMpcManager(ctx).decide(bad, nav, 39.0)
    assert np.all(np.isfinite(dec.cost))
    repaired = positive_definite(bad.P)
    assert np.linalg.eigvalsh(repaired).min() > 0.0
    np.testing.assert_allclose(repaired[2], P, atol=0.2)  # a change of the size of the bad eigenvalue
    assert positive_definite(tracks.P) is tracks.P  # untouched when already positive definite


def test_one_poses_rotation_is_the_array_paths():
    """One point (the angles' and the rotation's scalar paths) gives the array path's rotation of
    its line of sight (1, 3): at random attitudes, straight below the UAV (a vertical line of sight
    when level), a point not a number, and a UAV on the ground over a point (a zero line of sight:
    the array path's NaNs, no division by zero).  (Not its row among many points: the line of
    sight's product with the attitude of one row and of many may differ in the last bit.)  To the
    bit where numpy's ``arctan2`` / ``arcsin`` are the C library's (this project's machines); within
    1e-15 so that a machine where numpy takes its own SIMD routines (AVX-512) passes too."""
    rng = np.random.default_rng(8)
    nans = 0
    for trial in range(21):
        height = 0.0 if trial == 20 else rng.uniform(50.0, 150.0)
        level = trial % 4 == 0
        nav = _nav(p=(rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0), -height), yaw=rng.uniform(-3.0, 3.0),
                   roll=0.0 if level else rng.uniform(-0.4, 0.4), pitch=0.0 if level else rng.uniform(-0.2, 0.2))
        R_i_b = R_inertial_to_body(nav.roll_rad, nav.pitch_rad, nav.yaw_rad)
        pts = np.vstack([rng.uniform(-300.0, 300.0, (50, 2)), nav.p_ned_m[:2], [np.nan, 0.0]])
        with np.errstate(invalid="ignore", divide="ignore"):
            for k in range(pts.shape[0]):
                az, el = gimbal_angles_from_los_body(ground_offsets_ned(pts[k:k + 1], nav.p_ned_m) @ R_i_b.T)
                want = R_inertial_to_camera_via(R_i_b, az, el)
                got = pose_rotations(pts[k:k + 1], nav)
                assert got.shape == (1, 3, 3) and np.array_equal(np.isnan(got), np.isnan(want)), (trial, k)
                np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-15)  # the bits on this machine (see below)
                nans += bool(np.isnan(got).any())
    assert nans == 21 + 1  # every trial's NaN point, and the zero line of sight
