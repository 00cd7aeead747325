"""The per-target EKF (10)-(12): convergence, positive definiteness, consistency (NEES)."""

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from uav_geoloc_sim.components import ekf_config
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.camera import pixels_from_camera_point
from uav_msgs_py.geometry.rotations import (
    R_GIMBAL_TO_CAMERA,
    R_body_to_gimbal,
    R_inertial_to_body,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState
from uav_tracker import track_bank
from uav_tracker.consider import (
    KIN,
    _ground_H,
    bilinear_form,
    chi2_3_gate_as_2,
    consider_innovation,
    consider_update,
    gauss_markov_steady_sigma,
    ground_innovation,
    ground_point_innovation,
    ground_projection,
    predict_cross,
    range_from_geometry,
)
from uav_tracker.ekf import (
    geolocation_update,
    joseph_update,
    measurement_model,
    predict,
    predict_kinematics,
    state_derivative,
)
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.track_bank import TrackBank
from uav_tracker.tracks import initial_state

FOCAL = 320.0 / math.tan(math.radians(15.0))


def _circle_nav(t, radius=150.0, speed=13.0, alt=100.0):
    w = speed / radius
    p = np.array([radius * math.cos(w * t), radius * math.sin(w * t), -alt])
    v = np.array([-radius * w * math.sin(w * t), radius * w * math.cos(w * t), 0.0])
    yaw = math.atan2(v[1], v[0])
    roll = math.atan(speed * w / 9.81)
    return NavState(t, p, v, roll, 0.0, yaw)


def _observe(nav, p_target_ne, rng=None, sigma_px=0.0):
    """Point the gimbal exactly at the target and return its pixel detection and the gimbal."""
    rel = np.array([p_target_ne[0] - nav.p_ned_m[0], p_target_ne[1] - nav.p_ned_m[1], -nav.p_ned_m[2]])
    R_i_b = R_inertial_to_body(nav.roll_rad, nav.pitch_rad, nav.yaw_rad)
    # aim a little off the target so that its pixel is not exactly zero
    az, el = gimbal_angles_from_los_body(R_i_b @ rel + np.array([3.0, -2.0, 0.0]))
    p_cam = R_GIMBAL_TO_CAMERA @ R_body_to_gimbal(az, el) @ R_i_b @ rel
    eps = pixels_from_camera_point(p_cam[None, :], FOCAL)
    if rng is not None:
        eps = eps + sigma_px * rng.standard_normal(eps.shape)
    return Detections(nav.t_s, np.array([0]), eps), GimbalState(nav.t_s, float(az), float(el), True)


def test_state_derivative_jacobian_matches_finite_differences():
    rng = np.random.default_rng(5)
    x = np.array([[30.0, -40.0, 3.0, -4.0, 150.0], [-80.0, 10.0, -5.0, 0.5, 170.0]])
    pu, vu = np.array([5.0, 7.0, -100.0]), np.array([13.0, 0.0, 0.0])
    _, A = state_derivative(x, pu, vu)
    h = 1e-6
    for j in range(5):
        dx = np.zeros(5)
        dx[j] = h
        y_plus, _ = state_derivative(x + dx, pu, vu)
        y_minus, _ = state_derivative(x - dx, pu, vu)
        np.testing.assert_allclose(A[:, :, j], (y_plus - y_minus) / (2 * h), atol=1e-7)
    del rng


def test_measurement_jacobian_matches_finite_differences():
    x = np.array([[30.0, -40.0, 3.0, -4.0, 150.0]])
    los = np.array([[0.2, -0.3, 0.9]])
    los /= np.linalg.norm(los)
    h0, H = measurement_model(x, los)
    for j in range(5):
        dx = np.zeros(5)
        dx[j] = 1e-3
        h1, _ = measurement_model(x + dx, los)
        np.testing.assert_allclose(H[0, :, j], (h1 - h0)[0] / 1e-3, atol=1e-9)


def test_joseph_update_matches_textbook_form():
    rng = np.random.default_rng(9)
    M = rng.standard_normal((3, 5, 5))
    P = M @ np.swapaxes(M, -1, -2) + 5 * np.eye(5)
    H = rng.standard_normal((3, 3, 5))
    R = np.tile(np.diag([1.0, 2.0, 3.0]), (3, 1, 1))
    x, z, h = rng.standard_normal((3, 5)), rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    x1, P1 = joseph_update(x, P, z, h, H, R)
    for k in range(3):
        S = H[k] @ P[k] @ H[k].T + R[k]
        C = P[k] @ H[k].T @ np.linalg.inv(S)
        np.testing.assert_allclose(x1[k], x[k] + C @ (z[k] - h[k]), atol=1e-10)
        np.testing.assert_allclose(P1[k], (np.eye(5) - C @ H[k]) @ P[k], atol=1e-10)


def test_sparse_geolocation_update_equals_the_general_joseph_update():
    rng = np.random.default_rng(4)
    M = rng.standard_normal((6, 5, 5))
    P = M @ np.swapaxes(M, -1, -2) + np.eye(5)
    x = rng.standard_normal((6, 5)) + [0, 0, 0, 0, 150]
    los = rng.standard_normal((6, 3)) + [0, 0, 2]
    los /= np.linalg.norm(los, axis=1, keepdims=True)
    R = np.tile(np.diag([0.5, 0.7, 0.9]), (6, 1, 1))
    z = rng.standard_normal((6, 3))
    h, H = measurement_model(x, los)
    xa, Pa = joseph_update(x, P, z, h, H, R)
    xb, Pb = geolocation_update(x, P, z, los, R)
    np.testing.assert_allclose(xb, xa, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Pb, Pa, rtol=1e-12, atol=1e-12)


def test_exact_measurements_converge_on_a_stationary_target():
    cfg = EkfConfig(q_velocity=1e-4, q_range=1e-4, gps_sigma_ned_m=(0.05, 0.05, 0.05),
                    attitude_sigma_rad=(0.0, 0.0, 0.0), los_sigma_rad=1e-3, floor_sigma_m=0.01)
    target = np.array([40.0, -25.0])
    nav0 = _circle_nav(0.0)
    x0, P0 = initial_state([target + [15.0, -12.0]], [[1.5, -1.0]], 20.0, 2.0, nav0.p_ned_m)
    bank = TrackBank([0], x0, P0, 0.0, cfg, FOCAL)
    for k in range(1, 600):
        nav = _circle_nav(0.1 * k)
        bank.predict_to(nav.t_s, nav)
        det, gim = _observe(nav, target)
        assert bank.update(det, nav, gim) == 1
    x = bank.x[0]
    np.testing.assert_allclose(x[:2], target, atol=0.05)
    np.testing.assert_allclose(x[2:4], [0.0, 0.0], atol=0.05)
    true_L = np.linalg.norm(np.array([*target, 0.0]) - nav.p_ned_m)
    assert x[4] == pytest.approx(true_L, abs=0.1)


def test_covariances_stay_symmetric_positive_definite_over_10000_frames():
    s = load_scenario("paper")
    cfg = ekf_config(s)
    rng = np.random.default_rng(21)
    n = 4
    targets = rng.uniform(-150, 150, (n, 2))
    nav0 = _circle_nav(0.0)
    x0, P0 = initial_state(targets, np.zeros((n, 2)), 20.0, 2.0, nav0.p_ned_m)
    bank = TrackBank(np.arange(n), x0, P0, 0.0, cfg, FOCAL)
    for k in range(1, 10001):
        nav = _circle_nav(0.1 * k)
        bank.predict_to(nav.t_s, nav)
        if rng.uniform() < 0.5:  # seen on half of the frames, one target at a time
            i = int(rng.integers(n))
            det, gim = _observe(nav, targets[i], rng, 2.0)
            det = Detections(det.t_s, np.array([i]), det.eps_px)
            bank.update(det, nav, gim)
        if k % 50 == 0:
            P = bank.P
            np.testing.assert_allclose(P, np.swapaxes(P, -1, -2), atol=1e-9 * np.abs(P).max())
            assert np.linalg.eigvalsh(P).min() > 0.0, f"P lost positive definiteness at frame {k}"


def test_average_nees_on_ideal_lies_in_the_95_percent_chi_square_band():
    """On `ideal` (exact navigation) with a truth that follows the filter's own motion model.

    The targets' velocities random-walk with the filter's q_velocity; pixels get the scenario's
    2 px noise.  The average NEES of the position-velocity state (4 dof) over M runs and the
    frames after a burn-in must lie in the two-sided 95% chi-square band.
    """
    s = load_scenario("ideal")
    cfg = ekf_config(s)
    dt, q, M, K, burn = 0.1, cfg.q_velocity, 40, 400, 100
    rng = np.random.default_rng(1234)
    nees = []
    for _ in range(M):
        p = rng.uniform(-60, 60, 2)
        v = rng.normal(0, 3, 2)
        nav0 = _circle_nav(0.0)
        x0, P0 = initial_state([p + rng.normal(0, 20.0, 2)], [v + rng.normal(0, 2.0, 2)], 20.0, 2.0, nav0.p_ned_m)
        bank = TrackBank([0], x0, P0, 0.0, cfg, FOCAL)
        for k in range(1, K):
            p = p + dt * v
            v = v + math.sqrt(q * dt) * rng.standard_normal(2)
            nav = _circle_nav(0.1 * k)
            bank.predict_to(nav.t_s, nav)
            det, gim = _observe(nav, p, rng, s.camera.pixel_sigma_px)
            bank.update(det, nav, gim)
            if k >= burn:
                e = bank.x[0, :4] - np.concatenate([p, v])
                nees.append(float(e @ np.linalg.solve(bank.P[0, :4, :4], e)))
    avg = np.mean(nees)
    dof, runs = 4, M
    lo, hi = stats.chi2.ppf([0.025, 0.975], dof * runs) / runs
    print(f"average NEES {avg:.3f}, band [{lo:.3f}, {hi:.3f}]")
    assert lo <= avg <= hi, f"average NEES {avg:.2f} outside the 95% band [{lo:.2f}, {hi:.2f}]"


def test_predict_without_measurements_grows_the_position_covariance():
    x = np.array([[0.0, 0.0, 5.0, 0.0, 150.0]])
    P = np.diag([1.0, 1.0, 1.0, 1.0, 1.0])[None]
    Q = np.diag([0, 0, 0.1, 0.1, 1.0])
    pu, vu = np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0])
    x1, P1 = predict(x, P, 1.0, pu, vu, Q)
    assert x1[0, 0] == pytest.approx(5.0)
    # F P F^T + Ts Q with F = I + Ts A: per axis [[1, 1], [0, 1]] I [[1, 0], [1, 1]] + Q
    assert P1[0, 2, 2] == pytest.approx(1.1)
    assert P1[0, 0, 2] == pytest.approx(1.0)
    assert P1[0, 0, 0] == pytest.approx(2.0)


def test_predict_matches_the_dense_discrete_form_and_stays_positive_definite():
    rng = np.random.default_rng(8)
    n = 50
    x = np.column_stack([rng.uniform(-200, 200, (n, 2)), rng.normal(0, 5, (n, 2)), rng.uniform(100, 250, n)])
    pu, vu = np.array([10.0, -20.0, -100.0]), np.array([0.0, 0.0, 0.0])
    _, P = initial_state(x[:, :2], x[:, 2:4], 20.0, 2.0, pu)  # nearly singular: L ~ f(position)
    Q = np.diag([0, 0, 0.1, 0.1, 1.0])
    _, A = state_derivative(x, pu, vu)
    F = np.eye(5) + 0.1 * A
    _, P1 = predict(x, P, 0.1, pu, vu, Q)
    np.testing.assert_allclose(P1, F @ P @ np.swapaxes(F, -1, -2) + 0.1 * Q, rtol=1e-12, atol=1e-9)
    for _ in range(1000):  # 100 s without a measurement (targets drift 500 m)
        x, P = predict(x, P, 0.1, pu, vu, Q)
    assert np.linalg.eigvalsh(P).min() > 0.0


def test_unusable_detections_never_knock_out_a_good_one():
    """An unknown id (or a line of sight above the horizon) listed first must not hide the
    real detection of a target that maps to the same row."""
    cfg = ekf_config(load_scenario("paper"))
    nav = _circle_nav(0.0)
    x0, P0 = initial_state([[40.0, 0.0], [-30.0, 20.0]], np.zeros((2, 2)), 20.0, 2.0, nav.p_ned_m)
    bank = TrackBank([0, 1], x0, P0, 0.0, cfg, FOCAL)
    det, gim = _observe(nav, np.array([-30.0, 20.0]))
    both = Detections(0.0, np.array([99, 1]), np.vstack([det.eps_px, det.eps_px]))
    assert bank.update(both, nav, gim) == 1
    assert bank.rejected == 1 and bank.last_seen_s[1] == 0.0
    twice = Detections(0.0, np.array([1, 1]), np.vstack([det.eps_px, det.eps_px + 1.0]))
    assert bank.update(twice, nav, gim) == 1 and bank.rejected == 2
    nan = Detections(0.0, np.array([0]), np.array([[np.nan, 0.0]]))
    x_before = bank.x.copy()
    assert bank.update(nan, nav, gim) == 0 and bank.rejected == 3
    np.testing.assert_array_equal(bank.x, x_before)


def _random_augmented(rng, m, s=5):
    """SPD augmented covariances [[P, P_xb], [P_xb^T, P_bb]] with a common P_bb, and states."""
    P_bb = np.diag([24.0, 24.0, 88.0])
    A = rng.standard_normal((m, s, s))
    P = A @ A.swapaxes(-1, -2) + 50.0 * np.eye(s)
    P_xb = 0.3 * rng.standard_normal((m, s, 3)) * np.sqrt(np.diag(P_bb))
    x = np.column_stack([rng.normal(0, 50, (m, 2)), rng.normal(0, 5, (m, 2)), np.full(m, 180.0)])[:, :s]
    return x, P, P_xb, P_bb


def _random_los(rng, m):
    los = rng.standard_normal((m, 3))
    los[:, 2] = np.abs(los[:, 2]) + 0.3
    return los / np.linalg.norm(los, axis=1, keepdims=True)


def test_consider_update_equals_the_augmented_joseph_update_with_zero_bias_gain():
    """Schmidt-Kalman: the augmented Joseph form with gain [K; 0] and H_a = [H, H_b], by hand."""
    rng = np.random.default_rng(3)
    m = 4
    x, P, P_xb, P_bb = _random_augmented(rng, m, 4)
    H = np.zeros((m, 2, 4))
    H[:, 0, 0] = H[:, 1, 1] = 1.0
    H_b = ground_projection(_random_los(rng, m))
    R = np.broadcast_to(0.5 * np.eye(2), (m, 2, 2)).copy()
    nu = rng.standard_normal((m, 2))
    x1, P1, P_xb1, nis = consider_update(x, P, P_xb, nu, H, H_b, R, P_bb)
    Pa = np.block([[P, P_xb], [P_xb.swapaxes(-1, -2), np.broadcast_to(P_bb, (m, 3, 3))]])
    Ha = np.concatenate([H, H_b], axis=2)
    S = Ha @ Pa @ Ha.swapaxes(-1, -2) + R
    K = Pa[:, :4] @ Ha.swapaxes(-1, -2) @ np.linalg.inv(S)
    Ka = np.concatenate([K, np.zeros((m, 3, 2))], axis=1)
    IKH = np.eye(7) - Ka @ Ha
    Pa1 = IKH @ Pa @ IKH.swapaxes(-1, -2) + Ka @ R @ Ka.swapaxes(-1, -2)
    np.testing.assert_allclose(x1, x + (K @ nu[:, :, None])[:, :, 0], atol=1e-10)
    np.testing.assert_allclose(P1, Pa1[:, :4, :4], atol=1e-9)
    np.testing.assert_allclose(P_xb1, Pa1[:, :4, 4:], atol=1e-9)
    np.testing.assert_allclose(Pa1[:, 4:, 4:], np.broadcast_to(P_bb, (m, 3, 3)), atol=1e-9)
    np.testing.assert_allclose(nis, np.einsum("mi,mij,mj->m", nu, np.linalg.inv(S), nu), rtol=1e-10)


def test_ground_point_is_the_measured_line_of_sight_cut_with_the_ground_and_T_kills_the_line_of_sight():
    rng = np.random.default_rng(8)
    los = _random_los(rng, 5)
    z = np.array([12.0, -40.0, -100.0])
    T = ground_projection(los)
    np.testing.assert_allclose(T @ los[:, :, None], 0.0, atol=1e-12)
    x, P, P_xb, P_bb = _random_augmented(rng, 5)
    nu, S = ground_point_innovation(x, P, P_xb, z, los, los, np.broadcast_to(np.eye(3), (5, 3, 3)), P_bb)
    ground = z + (-z[2] / los[:, 2:3]) * los  # the ray from z along l down to d = 0
    np.testing.assert_allclose(ground[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(nu, ground[:, :2] - x[:, :2], atol=1e-9)
    assert np.all(np.linalg.eigvalsh(S) > 0.0)


def test_range_from_geometry_is_the_linearised_covariance_of_the_range_with_the_bias():
    """``L = |[x_n, x_e, 0] - (p_u + b)|``: its row of the augmented covariance by a numerical Jacobian."""
    rng = np.random.default_rng(9)
    m = 3
    x, P, P_xb, P_bb = _random_augmented(rng, m)
    z = np.array([30.0, 10.0, -100.0])
    P0 = P.copy()
    range_from_geometry(x, P, P_xb, z, P_bb)
    for i in range(m):
        def L(y, e_b):  # y = [x_n, x_e, v_n, v_e]; e_b = -b shifts the measured UAV position by -e_b
            return np.linalg.norm(np.r_[y[:2], 0.0] - (z - e_b))
        J = np.zeros(7)
        for j in range(7):
            d = np.zeros(7)
            d[j] = 1e-6
            J[j] = (L(x[i, :4] + d[:4], d[4:]) - L(x[i, :4] - d[:4], -d[4:])) / 2e-6
        Pa = np.block([[P0[i, :4, :4], P_xb[i, :4]], [P_xb[i, :4].T, P_bb]])
        assert x[i, 4] == pytest.approx(L(x[i, :4], np.zeros(3)))
        np.testing.assert_allclose(P[i, 4, :4], J @ Pa[:, :4], rtol=1e-6)
        np.testing.assert_allclose(P_xb[i, 4], J @ Pa[:, 4:], rtol=1e-6)
        floor = (0.5 * (P0[i, 0, 0] + P0[i, 1, 1]) / x[i, 4]) ** 2
        assert P[i, 4, 4] == pytest.approx(J @ Pa @ J + floor, rel=1e-6)
        np.testing.assert_array_equal(P[i, 4, :4], P[i, :4, 4])


def test_predict_cross_is_the_constant_velocity_transition_times_the_bias_decay():
    rng = np.random.default_rng(10)
    _, _, P_xb, _ = _random_augmented(rng, 2)
    F = np.eye(5)
    F[0, 2] = F[1, 3] = 0.1
    out = predict_cross(P_xb, 0.1, 0.9)
    np.testing.assert_allclose(out[:, :4], 0.9 * (F @ P_xb)[:, :4], atol=1e-12)


def test_a_three_dof_gate_maps_to_the_two_dof_value_of_the_same_tail_probability():
    for g in (7.81, 11.34, 16.27):
        assert stats.chi2.sf(chi2_3_gate_as_2(g), 2) == pytest.approx(stats.chi2.sf(g, 3), rel=1e-9)


def test_gauss_markov_steady_sigma_is_the_stationary_sigma_of_the_recursion():
    rng = np.random.default_rng(6)
    a = math.exp(-1.0 / 50.0)
    b = np.zeros(4000)
    for _ in range(1500):
        b = a * b + 0.3 * rng.standard_normal(b.shape)
    assert gauss_markov_steady_sigma(0.3, 1.0, 50.0) == pytest.approx(0.3 / math.sqrt(1 - a * a))
    assert np.std(b) == pytest.approx(gauss_markov_steady_sigma(0.3, 1.0, 50.0), rel=0.05)


@pytest.mark.parametrize("bias_scale", [1.0, 0.0])
def test_nees_with_a_consider_gps_bias_lies_in_the_95_percent_band(bias_scale):
    """A stationary target seen every frame from a circling UAV whose GPS has a constant bias.

    The consider covariance is the paper's steady one on all three axes; the actual bias is drawn
    per run from it (scale 1), or is zero (scale 0: the estimate must not slide toward the UAV, as
    it did with the range as a free state or the bias Jacobian at the measured line of sight).
    Pixels carry the whole line-of-sight noise of the model.  Scale 1: the 2-D position NEES
    averaged over the frames after a burn-in, one sample per run, lies in the 95% band of
    ``chi2(2 M) / M``, and so does the NIS (2 dof).  Scale 0: the mean position error is within
    its standard error and the NEES below the band (P holds a bias that is not there).
    """
    base = ekf_config(load_scenario("paper"))
    cfg = dataclasses.replace(base, gps_bias_tau_s=None, attitude_sigma_rad=(0.0, 0.0, 0.0))
    sig = np.asarray(cfg.gps_bias_sigma_ned_m)
    assert np.all(sig > 0.0)
    rng = np.random.default_rng(11)
    M, K, burn = 20, 300, 100
    per_run, nis, err = [], [], []
    for _ in range(M):
        b = bias_scale * sig * rng.standard_normal(3)
        p = rng.uniform(-60, 60, 2)
        nav0 = _circle_nav(0.0)
        p_meas = nav0.p_ned_m + b
        x0, P0 = initial_state([p + rng.normal(0, 20.0, 2)], [rng.normal(0, 2.0, 2)], 20.0, 2.0, p_meas)
        bank = TrackBank([0], x0, P0, 0.0, cfg, FOCAL, p_meas)
        nees = []
        for k in range(1, K):
            nav = _circle_nav(0.1 * k)
            nav_meas = dataclasses.replace(nav, p_ned_m=nav.p_ned_m + b)
            bank.predict_to(nav.t_s, nav_meas)
            det, gim = _observe(nav, p, rng, cfg.los_sigma_rad * FOCAL)
            bank.update(det, nav_meas, gim)
            if k >= burn:
                e = bank.x[0, :2] - p
                nees.append(float(e @ np.linalg.solve(bank.P[0, :2, :2], e)))
        per_run.append(np.mean(nees))
        nis.append(bank.nis_sum / bank.nis_count)
        err.append(bank.x[0, :2] - p)
    assert bank.nis_dof == 2
    lo, hi = stats.chi2.ppf([0.025, 0.975], 2 * M) / M
    avg = float(np.mean(per_run))
    if bias_scale > 0.0:
        assert lo <= avg <= hi, f"average NEES {avg:.2f} outside the 95% band [{lo:.2f}, {hi:.2f}]"
        assert lo <= np.mean(nis) <= hi, np.mean(nis)
    else:
        assert avg < lo
        err_arr = np.array(err)
        assert np.all(np.abs(err_arr.mean(axis=0)) < 3.0 * err_arr.std(axis=0) / math.sqrt(M)), err_arr.mean(axis=0)


@pytest.mark.parametrize("m", [1, 2, 7])
@pytest.mark.parametrize("k, l", [(2, 2), (2, 3), (1, 1)])
def test_bilinear_form_adds_term_by_term_whatever_the_rows(m, k, l):
    """``v^T A w`` summed in the order (i, then j), one term after another, for any row count."""
    rng = np.random.default_rng(m * 100 + k * 10 + l)
    v, w = rng.standard_normal((m, k)) * 1e3, rng.standard_normal((m, l)) * 1e-3
    A = rng.standard_normal((m, k, l))
    out = bilinear_form(v, A, w)
    for r in range(m):
        terms = [float(v[r, i] * A[r, i, j] * w[r, j]) for i in range(k) for j in range(l)]
        acc = terms[0]
        for t in terms[1:]:
            acc = acc + t
        assert out[r] == acc
    assert np.array_equal(bilinear_form(v[:1], A[:1], w[:1]), out[:1])  # a row alone: the same bits


def test_predict_kinematics_equals_predicts_position_and_velocity_entries_to_the_bit():
    """The team trackers' prediction (range entries left for the geometry) equals Eq. (11)'s
    position and velocity entries, with signed zeros, a zero velocity and a NaN range."""
    rng = np.random.default_rng(21)
    n = 40
    x = np.column_stack([rng.uniform(-200, 200, (n, 2)), rng.normal(0, 5, (n, 2)), rng.uniform(100, 250, n)])
    x[0, 2:4] = 0.0
    x[1, 2:4] = -0.0
    x[2, 4] = np.nan
    A = rng.standard_normal((n, 5, 5))
    P = A @ A.swapaxes(-1, -2) + 10.0 * np.eye(5)
    P[3, 0, 2] = P[3, 2, 0] = -0.0
    Q = np.diag([0, 0, 0.1, 0.1, 1.0])
    pu, vu = np.array([10.0, -20.0, -100.0]), np.array([13.0, 0.0, 0.0])
    x_ref, P_ref = predict(x, P, 0.1, pu, vu, Q)
    x_k, P_k = predict_kinematics(x, P, 0.1, Q)
    assert x_k[:, :4].tobytes() == x_ref[:, :4].tobytes()
    assert P_k[:, :4, :4].tobytes() == P_ref[:, :4, :4].tobytes()
    assert x_k[:, 4].tobytes() == x[:, 4].tobytes() and P_k[:, 4].tobytes() == P[:, 4].tobytes()


def test_ground_innovation_by_slices_equals_the_product_with_h():
    rng = np.random.default_rng(22)
    m = 7
    _, P, P_xb, P_bb = _random_augmented(rng, m)
    T = rng.standard_normal((m, 2, 3))
    B = rng.standard_normal((m, 2, 2))
    terms = (rng.standard_normal((m, 2)), _ground_H(m), T, B @ B.swapaxes(-1, -2) + np.eye(2))
    got = ground_innovation(P, P_xb, terms, P_bb)
    want = consider_innovation(P[:, KIN, KIN], P_xb[:, KIN], terms[1], T, terms[3], P_bb)
    for g, w in zip(got, want):
        assert g.tobytes() == w.tobytes()


def test_select_of_a_few_detections_equals_the_array_path(monkeypatch):
    """:meth:`TrackBank.select`'s list path (up to 16 detections) against its array path: unknown
    ids, duplicates, lines of sight above the horizon and NaN, in random order."""
    cfg = ekf_config(load_scenario("paper"))
    nav = _circle_nav(0.0)
    ids = np.array([4, 1, 7, 3])
    x0, P0 = initial_state(np.zeros((4, 2)), np.zeros((4, 2)), 20.0, 2.0, nav.p_ned_m)
    bank = TrackBank(ids, x0, P0, 0.0, cfg, FOCAL)
    gim = GimbalState(0.0, 0.0, -1.0, True)
    rng = np.random.default_rng(23)
    cases = []
    for _ in range(300):
        m = int(rng.integers(1, 9))
        det_ids = rng.choice([1, 3, 4, 7, 9, 1, 4], size=m)
        los = _random_los(rng, m)
        los[rng.random(m) < 0.2, 2] *= -1.0
        los[rng.random(m) < 0.1, 2] = np.nan
        cases.append((Detections(0.0, det_ids, np.zeros((m, 2))), los))
    few = [bank.select(d, nav, gim, los) for d, los in cases]
    monkeypatch.setattr(track_bank, "_FEW_DETECTIONS", -1)
    for (d, los), (rows, los_f, rej) in zip(cases, few):
        rows_a, los_a, rej_a = bank.select(d, nav, gim, los)
        assert rows.tolist() == rows_a.tolist() and rej == rej_a
        assert los_f.tobytes() == los_a.tobytes()
