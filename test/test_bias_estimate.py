"""The team's GPS biases estimated from the tracks (uav_tracker.bias_estimate) against the Kalman
filter over the whole stacked state (every track and every bias) written out, and in a team run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uav_geoloc_sim.components import ekf_config, make_cues, make_team, make_track_bank
from uav_geoloc_sim.pipeline import run_team_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import Detections, NavState
from uav_tracker.bias_estimate import SharedUpdates, TeamBias, estimated_rows_update
from uav_tracker.consider import ground_terms, predicted_los
from uav_tracker.fusion import Measurement, TeamTracker
from uav_tracker.measurement import attitude_covariance, euler_error_axes, measurement_covariance_of
from uav_tracker.particle_share import same_bits

N_TRACKS, N_UAVS = 4, 3
W = 3 * N_UAVS  # the team's bias columns
CFG = dataclasses.replace(ekf_config(load_scenario("team3")), maneuver_nis_gate=None, estimate_gps_bias=True)


def _spd(rng: np.random.Generator, k: int, scale: float) -> np.ndarray:
    a = rng.standard_normal((k, k))
    return scale * (a @ a.T / k + np.eye(k))


def _prior(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tracks (n, 5) and biases whose errors are independent given the biases: ``e_k = A_k e_b + n_k``."""
    x = np.zeros((N_TRACKS, 5))
    x[:, :2] = rng.uniform(-150.0, 150.0, (N_TRACKS, 2))
    x[:, 2:4] = rng.normal(0.0, 4.0, (N_TRACKS, 2))
    x[:, 4] = 150.0
    P_b = _spd(rng, W, 20.0)
    A = rng.normal(0.0, 0.3, (N_TRACKS, 4, W))
    P = np.zeros((N_TRACKS, 5, 5))
    C = np.zeros((N_TRACKS, 5, W))
    for k in range(N_TRACKS):
        P[k, :4, :4] = _spd(rng, 4, 10.0) + A[k] @ P_b @ A[k].T
        P[k, 4, 4] = 30.0
        C[k, :4] = A[k] @ P_b
    return x, P, C, rng.normal(0.0, 3.0, W), P_b, A


def _joint(x: np.ndarray, P: np.ndarray, C: np.ndarray, beta: np.ndarray, P_b: np.ndarray, A: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """The stacked state ``[x_0 .. x_{n-1}, beta]`` (position and velocity rows) and its full covariance."""
    n = x.shape[0]
    mean = np.concatenate([x[:, :4].ravel(), beta])
    cov = np.zeros((4 * n + W, 4 * n + W))
    for k in range(n):
        cov[4 * k:4 * k + 4, 4 * k:4 * k + 4] = P[k, :4, :4]
        cov[4 * k:4 * k + 4, 4 * n:] = C[k, :4]
        cov[4 * n:, 4 * k:4 * k + 4] = C[k, :4].T
        for j in range(n):
            if j != k:
                cov[4 * k:4 * k + 4, 4 * j:4 * j + 4] = A[k] @ P_b @ A[j].T
    cov[4 * n:, 4 * n:] = P_b
    return mean, cov


def _nav(rng: np.random.Generator) -> NavState:
    p = np.array([rng.uniform(-200.0, 200.0), rng.uniform(-200.0, 200.0), -100.0])
    return NavState(1.0, p, np.array([13.0, 0.0, 0.0]), 0.05, 0.0, rng.uniform(-3.0, 3.0))


def _los_to(x: np.ndarray, nav: NavState, rng: np.random.Generator) -> np.ndarray:
    d = np.array([x[0] - nav.p_ned_m[0], x[1] - nav.p_ned_m[1], -nav.p_ned_m[2]]) + rng.normal(0.0, 2.0, 3)
    return d / np.linalg.norm(d)


def _stacked_update(mean: np.ndarray, cov: np.ndarray, j: int, sender: int, nav: NavState, los: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """One ground-point measurement of track j by aircraft ``sender`` in the Kalman filter over the stack."""
    n = N_TRACKS
    xj = np.zeros((1, 5))
    xj[0, :4] = mean[4 * j:4 * j + 4]
    z = nav.p_ned_m - mean[4 * n + 3 * sender:4 * n + 3 * sender + 3]
    los_pred, L_pred = predicted_los(xj, z)
    sigma_att = attitude_covariance(euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), CFG)
    R = measurement_covariance_of(L_pred, los_pred, sigma_att, CFG)
    nu, _, T, R_g = ground_terms(xj, z, los[None], los_pred, R)
    Hs = np.zeros((2, 4 * n + W))
    Hs[0, 4 * j], Hs[1, 4 * j + 1] = 1.0, 1.0
    Hs[:, 4 * n + 3 * sender:4 * n + 3 * sender + 3] = T[0]
    S = Hs @ cov @ Hs.T + R_g[0]
    K = cov @ Hs.T @ np.linalg.inv(S)
    return mean + K @ nu[0], cov - K @ S @ K.T


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimated_update_is_the_kalman_filter_over_every_track_and_bias(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, P, C, beta, P_b, A = _prior(rng)
    mean, cov = _joint(x, P, C, beta, P_b, A)
    bias = TeamBias(N_UAVS, CFG.gps_bias_cov, None)
    bias.mean, bias.cov = beta.copy(), P_b.copy()
    # two frames: aircraft 2 measures tracks 0 and 3 (one after the other), then aircraft 0 track 1
    for sender, rows in ((2, [0, 3]), (0, [1])):
        nav = _nav(rng)
        los = np.array([_los_to(x[j], nav, rng) for j in rows])
        for i, j in enumerate(rows):  # the stacked filter row by row, each linearised where the last left it
            mean, cov = _stacked_update(mean, cov, j, sender, nav, los[i])
        estimated_rows_update(CFG, x, P, C, bias, sender, nav, np.array(rows), los)
    n = N_TRACKS
    np.testing.assert_allclose(bias.mean, mean[4 * n:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(bias.cov, cov[4 * n:, 4 * n:], rtol=0, atol=1e-9)
    for k in range(n):
        np.testing.assert_allclose(x[k, :4], mean[4 * k:4 * k + 4], rtol=0, atol=1e-9)
        np.testing.assert_allclose(P[k, :4, :4], cov[4 * k:4 * k + 4, 4 * k:4 * k + 4], rtol=0, atol=1e-9)
        np.testing.assert_allclose(C[k, :4], cov[4 * k:4 * k + 4, 4 * n:], rtol=0, atol=1e-9)
        for j in range(n):  # the tracks' cross covariances are those the biases explain
            if j != k:
                explained = C[k, :4] @ np.linalg.solve(bias.cov, C[j, :4].T)
                np.testing.assert_allclose(explained, cov[4 * k:4 * k + 4, 4 * j:4 * j + 4], rtol=0, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(bias.cov) > 0.0)
    assert np.all(np.linalg.eigvalsh(P[:, :4, :4]) > 0.0)


def test_a_new_aircraft_starts_at_the_steady_covariance_uncorrelated() -> None:
    bias = TeamBias(1, CFG.gps_bias_cov, 1100.0)
    bias.cov[:] = 0.5 * bias.cov
    bias.ensure(3)
    assert bias.n_uavs == 3 and bias.mean.shape == (9,)
    np.testing.assert_array_equal(bias.cov_of(2), CFG.gps_bias_cov)
    np.testing.assert_array_equal(bias.cov[:3, 3:], 0.0)
    bias.predict(1100.0)  # one time constant: back toward the steady covariance, the mean toward 0
    a2 = np.exp(-2.0)
    np.testing.assert_allclose(bias.cov_of(0), (0.5 * a2 + 1.0 - a2) * CFG.gps_bias_cov)


def test_a_team_run_estimates_every_aircrafts_bias() -> None:
    """team3, 40 s: the trackers' estimates of the aircraft's down GPS errors are closer to the
    truth than 0 (the consider filter's estimate), and every tracker's P_beta stays positive definite."""
    s = load_scenario("team3")
    errors_est, errors_zero = [], []
    for run in range(3):
        res = run_team_pipeline(s, 3, planner="team-holdall+lookahead2+soft5+pest+bias", run=run, duration_s=40.0,
                                record=True)
        assert res.bias_estimates, "the run reports its trackers' bias estimates"
        truth = np.asarray(res.gps_errors_ned_m)  # (A, 3)
        for est, cov in res.bias_estimates:
            assert np.all(np.linalg.eigvalsh(cov) > 0.0)
            errors_est.append(np.abs(est.reshape(-1, 3)[:, 2] - truth[:, 2]))
            errors_zero.append(np.abs(truth[:, 2]))
    assert np.mean(errors_est) < 0.6 * np.mean(errors_zero)


def _team_tracker(options: dict) -> tuple[TeamTracker, Measurement]:
    s = load_scenario("team2")
    field, team, shared = make_team(s, 1, 0)
    truths = [a.uav.truth() for a in team]
    targets = field.truth()
    navs = [a.navigation.sample(tr) for a, tr in zip(team, truths)]
    cues = make_cues(s, targets, shared["cue"])
    dets, gimbal = team[1].sensor.observe(truths[1], targets)
    tracker = TeamTracker(make_track_bank(s.for_uav(0), cues, navs[0], options), 0, camera_ranges_m=[250.0, 250.0])
    return tracker, Measurement(0, 1, dets, navs[1], gimbal)


def test_a_footprint_is_cut_from_the_senders_corrected_position() -> None:
    """With the biases estimated, a frame's misses and the particle estimate's footprints are cut
    where the tracks are: the sender's navigation solution less its bias estimate."""
    tracker, m = _team_tracker({"estimate_gps_bias": True})
    assert tracker.nav_of(m).p_ned_m is not m.nav.p_ned_m
    np.testing.assert_array_equal(tracker.nav_of(m).p_ned_m, m.nav.p_ned_m)  # the estimate starts at 0
    assert tracker.bias is not None
    tracker.bias.mean[3:6] = [1.0, -2.0, 3.0]
    np.testing.assert_array_equal(tracker.nav_of(m).p_ned_m, m.nav.p_ned_m - [1.0, -2.0, 3.0])
    assert tracker.nav_of(m).t_s == m.nav.t_s and tracker.nav_of(m).yaw_rad == m.nav.yaw_rad
    consider, m = _team_tracker({})
    assert consider.bias is None and consider.nav_of(m) is m.nav


def test_a_measurement_is_selected_once_per_track_ids() -> None:
    """Every tracker whose bank has the same ids reads one selection of a measurement, the bank's own."""
    tracker, m = _team_tracker({"estimate_gps_bias": True})
    other, _ = _team_tracker({})
    b = tracker.bank
    # a frame of uav1 that sees the first track at the image centre (and an unknown id)
    dets = Detections(m.nav.t_s, np.array([b.ids[0], 10**6]), np.zeros((2, 2)))
    m = Measurement(0, 1, dets, m.nav, dataclasses.replace(m.gimbal, usable=True))
    rows, los, rejected = m.selected_by(b)
    want = b.select(m.detections, m.nav, m.gimbal, m.los_ned(b.focal_px))
    assert rows.tolist() == [0] and rejected == 1
    assert same_bits(rows, want[0]) and same_bits(los, want[1]) and rejected == want[2]
    assert m.selected_by(other.bank)[0] is rows


@pytest.mark.parametrize("sigma", [(0.0, 0.0, 0.0), (4.9, 4.9, 0.0)], ids=["none", "one-axis-zero"])
def test_estimating_the_bias_needs_it_on_every_axis(sigma: tuple[float, float, float]) -> None:
    with pytest.raises(ValueError, match="every axis"):
        _team_tracker({"estimate_gps_bias": True, "gps_bias_sigma_ned_m": sigma})


@pytest.mark.parametrize("gate", [None, 0.05], ids=["no-gate", "resets"])
def test_shared_updates_are_each_callers_own_update_to_the_bit(gate: float | None) -> None:
    """SharedUpdates computes an update once and writes it to a caller whose inputs are the same
    (the arrays to the bit, the sender, the navigation solution object, an equal configuration;
    range entries aside, which it keeps as the update would: a reset row's velocity entries
    zeroed); an input that differs (a bias one bit apart, another sender, a navigation solution of
    equal values but another object, another maneuver gate, the rows reordered) is computed
    afresh. Every caller's numbers equal to the bit (bytes) those it computes itself."""
    cfg = dataclasses.replace(CFG, maneuver_nis_gate=gate)
    rng = np.random.default_rng(4)
    x, P, C, beta, P_b, _ = _prior(rng)
    P[:, 4, :4] = P[:, :4, 4] = rng.normal(0.0, 1.0, (N_TRACKS, 4))  # range entries the update leaves alone
    C[:, 4] = rng.normal(0.0, 1.0, (N_TRACKS, W))
    nav = _nav(rng)
    rows = np.array([2, 0])
    los = np.array([_los_to(x[j], nav, rng) for j in rows])
    other_gate = dataclasses.replace(cfg, maneuver_nis_gate=0.05 if gate is None else None)
    changes: list[dict] = [{}, {}, {"bit": True}, {"sender": 2}, {"nav": dataclasses.replace(nav)},
                           {"cfg": other_gate}, {"rows": rows[::-1].copy(), "los": los[::-1].copy()},
                           {"cfg": dataclasses.replace(cfg)}]  # the last: an equal configuration
    shared = SharedUpdates()
    calls = []
    for k, change in enumerate(changes):  # callers, their range entries different (anchored on other aircraft)
        xk, Pk, Ck = x.copy(), P.copy(), C.copy()
        xk[:, 4] += k
        Pk[:, 4, :4] += k
        Pk[:, :4, 4] += k
        Ck[:, 4] += k
        own = TeamBias(N_UAVS, CFG.gps_bias_cov, None)
        own.mean, own.cov = beta.copy(), P_b.copy()
        if change.get("bit"):  # one bit of a bias apart
            own.mean[4] = np.nextafter(own.mean[4], np.inf)
        args = (change.get("sender", 1), change.get("nav", nav), change.get("rows", rows), change.get("los", los))
        cfg_k = change.get("cfg", cfg)
        ref = (xk.copy(), Pk.copy(), Ck.copy(), TeamBias(N_UAVS, CFG.gps_bias_cov, None))
        ref[3].mean, ref[3].cov = own.mean.copy(), own.cov.copy()
        want = estimated_rows_update(cfg_k, *ref, *args)
        got = shared.update(cfg_k, xk, Pk, Ck, own, *args)
        calls.append(shared.computed)
        for a, b in zip((*want, ref[0], ref[1], ref[2], ref[3].mean, ref[3].cov),
                        (*got, xk, Pk, Ck, own.mean, own.cov)):
            assert same_bits(a, b)
        assert gate is None or k == 5 or want[1].all()  # the gate reset every row: their zeroed entries are checked
    assert calls == [1, 1, 2, 3, 4, 5, 6, 6]  # the second and last shared the first's update, the others computed
