"""The tracker's negative information (uav_tracker.negative_info, TrackBank.miss_update) on hand-built cases."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState
from uav_tracker import negative_info
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.negative_info import (
    footprint_inside,
    may_touch_footprint,
    miss_update,
    standard_samples,
)
from uav_tracker.track_bank import TrackBank

CAM = CameraModel(fov_rad=math.radians(30.0), width_px=640, height_px=640, range_m=250.0, pixel_sigma_px=2.0)
# level flight at 100 m over the origin, the camera straight down: the footprint is the square |n|, |e| <= 26.8 m
NAV = NavState(0.0, np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)
DOWN = GimbalState(0.0, 0.0, math.pi / 2.0, True)
CFG = EkfConfig(q_velocity=0.1, q_range=1.0, gps_sigma_ned_m=(0.2, 0.2, 0.4), attitude_sigma_rad=(0.0, 0.0, 0.0),
                los_sigma_rad=0.001, floor_sigma_m=0.1)


def _track(n: float, e: float, sigma_m: float) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([[n, e, 5.0, 0.0, 100.0]])
    P = np.diag([sigma_m**2, sigma_m**2, 1.0, 1.0, 4.0])[None]
    P[0, 0, 2] = P[0, 2, 0] = 0.5 * sigma_m  # position-velocity correlation: the velocity follows the position
    return x, P


def _spd(P: np.ndarray) -> bool:
    return bool(np.allclose(P, np.swapaxes(P, -1, -2)) and (np.linalg.eigvalsh(P) > 0.0).all())


def test_samples_have_exact_standard_moments() -> None:
    z = standard_samples(100)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z / 100, np.eye(2), atol=1e-12)


def test_footprint_straight_down_is_the_ground_square() -> None:
    half = 100.0 * math.tan(math.radians(15.0))
    pts = np.array([[0.0, 0.0], [half - 0.5, 0.0], [0.0, -(half - 0.5)], [half + 0.5, 0.0], [0.0, 40.0]])
    assert footprint_inside(pts, NAV, DOWN, CAM).tolist() == [True, True, True, False, False]


def test_miss_at_the_footprint_centre_spreads_the_track() -> None:
    x, P = _track(0.0, 0.0, 20.0)
    x1, P1, _, changed = miss_update(x, P, None, NAV, DOWN, CAM, 0.9, standard_samples(100))
    assert changed.tolist() == [True]
    assert np.abs(x1[0, :2]).max() < 1.0  # the footprint is symmetric about the mean: it barely moves
    assert P1[0, 0, 0] > P[0, 0, 0] and P1[0, 1, 1] > P[0, 1, 1]  # the mass left is outside: wider
    assert _spd(P1[:, :4, :4])


def test_miss_off_centre_pushes_the_mean_away_and_the_velocity_with_it() -> None:
    x, P = _track(0.0, 10.0, 20.0)  # east of the centre
    x1, P1, _, _ = miss_update(x, P, None, NAV, DOWN, CAM, 0.9, standard_samples(100))
    assert x1[0, 1] > x[0, 1] + 5.0  # pushed east, out of the footprint
    assert abs(x1[0, 0] - x[0, 0]) < 1.0
    # the north velocity follows the north position by their correlation, the east one nothing
    assert x1[0, 2] - x[0, 2] == pytest.approx(P[0, 0, 2] / P[0, 0, 0] * (x1[0, 0] - x[0, 0]), abs=1e-9)
    assert x1[0, 3] == x[0, 3]
    assert _spd(P1[:, :4, :4])
    # a weaker detection probability moves it less
    x5, _, _, _ = miss_update(x, P, None, NAV, DOWN, CAM, 0.5, standard_samples(100))
    assert x[0, 1] < x5[0, 1] < x1[0, 1]


def test_a_track_far_outside_is_unchanged_to_the_bit() -> None:
    x, P = _track(150.0, -120.0, 5.0)
    B = np.ones((1, 5, 3))
    x1, P1, B1, changed = miss_update(x, P, B, NAV, DOWN, CAM, 0.9, standard_samples(100))
    assert changed.tolist() == [False]
    assert np.array_equal(x1, x) and np.array_equal(P1, P) and B1 is not None and np.array_equal(B1, B)


@pytest.mark.parametrize("seed", range(4))
def test_the_prefilter_changes_nothing_to_the_bit(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    r = 400
    x = np.zeros((r, 5))
    x[:, :2] = rng.uniform(-400.0, 400.0, (r, 2))
    x[:, 2:4] = rng.normal(0.0, 5.0, (r, 2))
    x[:, 4] = 150.0
    A = rng.normal(0.0, 1.0, (r, 5, 5)) * np.exp(rng.uniform(0.0, 4.0, (r, 1, 1)))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(5)[None]
    B = rng.normal(0.0, 0.1, (r, 5, 3))
    nav = NavState(0.0, np.array([20.0, -30.0, -rng.uniform(60.0, 200.0)]), np.array([13.0, 0.0, 0.0]),
                   0.05, -0.03, rng.uniform(-math.pi, math.pi))
    gimbal = GimbalState(0.0, rng.uniform(-math.pi, math.pi), rng.uniform(0.3, math.pi / 2.0), True)
    samples = standard_samples(100)
    got = miss_update(x, P, B, nav, gimbal, CAM, 0.5, samples)
    near = may_touch_footprint(x[:, :2], P[:, :2, :2], nav, gimbal, CAM, samples)
    pts = x[:, None, :2] + samples @ np.swapaxes(np.linalg.cholesky(P[:, :2, :2]), -1, -2)
    assert not footprint_inside(pts[~near], nav, gimbal, CAM).any(), "a skipped track had a sample inside"
    assert 0 < near.sum() < r and got[3].any()
    monkeypatch.setattr(negative_info, "may_touch_footprint", lambda m, *_: np.ones(m.shape[0], dtype=bool))
    want = miss_update(x, P, B, nav, gimbal, CAM, 0.5, samples)
    for g, w in zip(got, want):
        assert g is not None and w is not None and np.array_equal(g, w)


def test_the_joint_covariance_with_the_consider_bias_stays_psd() -> None:
    x, P = _track(0.0, 8.0, 15.0)
    P_bb = np.diag([4.0, 4.0, 9.0])
    B = np.zeros((1, 5, 3))
    B[0, 0, 0] = B[0, 1, 1] = 0.6 * math.sqrt(P[0, 0, 0] * 4.0)  # correlated with the bias
    prior = np.block([[P[0, :4, :4], B[0, :4]], [B[0, :4].T, P_bb]])
    assert (np.linalg.eigvalsh(prior) > 0.0).all()
    _, P1, B1, _ = miss_update(x, P, B, NAV, DOWN, CAM, 0.9, standard_samples(100))
    assert B1 is not None
    joint = np.block([[P1[0, :4, :4], B1[0, :4]], [B1[0, :4].T, P_bb]])
    assert (np.linalg.eigvalsh(joint) > -1e-9).all()


def test_bank_applies_it_to_undetected_tracks_of_usable_frames_only() -> None:
    x = np.array([[0.0, 10.0, 5.0, 0.0, 100.0], [5.0, 5.0, 0.0, 5.0, 100.0]])
    P = np.stack([np.diag([400.0, 400.0, 1.0, 1.0, 4.0])] * 2)
    cfg = dataclasses.replace(CFG, negative_info_p_detect=0.9)
    bank = TrackBank([1, 2], x, P, 0.0, cfg, CAM.focal_px, camera=CAM)
    seen_2 = Detections(0.0, np.array([2]), np.zeros((1, 2)))
    assert bank.miss_update(seen_2, NAV, dataclasses.replace(DOWN, usable=False)) == 0
    assert np.array_equal(bank.x, x)
    assert bank.miss_update(seen_2, NAV, DOWN) == 1
    assert bank.x[0, 1] > 12.0 and np.array_equal(bank.x[1], x[1])
    assert _spd(bank.P[:, :4, :4])
    with pytest.raises(ValueError, match="camera"):
        TrackBank([1], x[:1], P[:1], 0.0, cfg, CAM.focal_px)
    off = TrackBank([1], x[:1], P[:1], 0.0, CFG, CAM.focal_px)  # the option off: nothing, without a camera
    assert off.miss_update(Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2))), NAV, DOWN) == 0


def test_a_degenerate_position_covariance_is_left_unchanged_and_the_others_still_update() -> None:
    """A singular (or NaN) S among the tracks near the footprint: that track is left as it is, the
    frame goes on for the others (one bad row does not stop the Cholesky of all)."""
    x1, P1 = _track(0.0, 10.0, 20.0)
    x = np.concatenate([x1, x1, x1])
    P = np.concatenate([P1, P1, P1])
    P[1, :2, :2] = [[400.0, 400.0], [400.0, 400.0]]  # singular
    P[2, 0, 0] = np.nan
    x2, P2, _, changed = miss_update(x, P, None, NAV, DOWN, CAM, 0.9, standard_samples(100))
    assert changed.tolist() == [True, False, False]
    np.testing.assert_array_equal(x2[1:], x[1:])
    np.testing.assert_array_equal(P2[1:], P[1:])
    assert x2[0, 1] > x[0, 1] + 5.0


@pytest.mark.parametrize(("p_detect", "fov_scale", "name"), [(1.0, 0.8, "negative_info_p_detect"),
                                                              (0.0, 0.8, "negative_info_p_detect"),
                                                              (0.5, 0.0, "negative_info_fov_scale"),
                                                              (0.5, 1.5, "negative_info_fov_scale")])
def test_a_bank_refuses_a_bad_negative_information_setting_by_name(p_detect: float, fov_scale: float,
                                                                    name: str) -> None:
    cfg = dataclasses.replace(CFG, negative_info_p_detect=p_detect, negative_info_fov_scale=fov_scale)
    x, P = _track(0.0, 0.0, 20.0)
    with pytest.raises(ValueError, match=name):
        TrackBank([0], x, P, 0.0, cfg, 1000.0, camera=CAM)


def test_a_no_camera_yardstick_drops_the_trackers_negative_information_and_particle_estimate() -> None:
    from uav_geoloc_sim.components import planning_context
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.policy import Policy, make_policy, without_camera

    ctx = planning_context(load_scenario("paper"))
    shadowed = make_policy("holdall", ctx)
    assert shadowed.tracker_options["negative_info_p_detect"] == 0.1
    blind: Policy = without_camera("none-neginfo", "holdall")(ctx)
    assert not blind.uses_camera and not any(k.startswith(("negative_info_", "particle_estimate_"))
                                             for k in blind.tracker_options)
    assert blind.tracker_options == make_policy("holdall-v3", ctx).tracker_options
    assert make_policy("none-holdall", ctx).tracker_options == blind.tracker_options


def test_a_delivered_miss_moves_a_team_trackers_track_out_of_the_senders_footprint() -> None:
    """Aircraft 0's tracker (its own frame unusable) applies aircraft 1's delivered frame without a
    detection: the track east of 1's footprint centre is pushed east, out of it; the far one is
    unchanged to the bit; every bias's cross covariance goes through the same map, so the joint
    covariance of the state with the three aircraft's (independent) biases stays PSD; L is the
    range from aircraft 0 after the frame."""
    from uav_tracker.fusion import Measurement, TeamTracker

    cfg = dataclasses.replace(CFG, gps_bias_sigma_ned_m=(2.0, 2.0, 3.0), gps_bias_tau_s=100.0,
                              negative_info_p_detect=0.9)
    nav0 = NavState(0.0, np.array([300.0, -300.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)
    x = np.array([[0.0, 10.0, 5.0, 0.0, 100.0], [400.0, 400.0, 0.0, 5.0, 100.0]])
    P = np.stack([np.diag([400.0, 400.0, 1.0, 1.0, 4.0])] * 2)
    bank = TrackBank([1, 2], x, P, 0.0, cfg, CAM.focal_px, p_uav_ned_m=nav0.p_ned_m, camera=CAM)
    assert bank.P_xb is not None
    P_bb = cfg.gps_bias_cov
    tracker = TeamTracker(bank, 0)
    for k, C in enumerate([bank.P_xb, np.zeros((2, 5, 3)), np.zeros((2, 5, 3))]):  # correlated with each bias
        C[:, 0, 0] = C[:, 1, 1] = (0.3 + 0.1 * k) * math.sqrt(400.0 * P_bb[0, 0])
        if k:
            tracker.cross_bias[k] = C
    none = Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    before = [bank.P_xb.copy()] + [C.copy() for C in tracker.cross_bias.values()]
    x0, P0 = bank.x.copy(), bank.P.copy()
    tracker.step(0, nav0, Measurement(0, 0, none, nav0, dataclasses.replace(DOWN, usable=False)),
                 [Measurement(0, 1, none, NAV, DOWN)])
    assert bank.misses == 1
    assert bank.x[0, 1] > x[0, 1] + 4.0  # pushed east, away from aircraft 1's footprint centre
    scaled = dataclasses.replace(CAM, fov_rad=0.8 * CAM.fov_rad)

    def mass_inside(m: np.ndarray, S: np.ndarray) -> float:  # of the position Gaussian, in the footprint
        z = np.random.default_rng(0).standard_normal((20000, 2))
        return float(footprint_inside(m + z @ np.linalg.cholesky(S).T, NAV, DOWN, scaled).mean())

    assert mass_inside(bank.x[0, :2], bank.P[0, :2, :2]) < 0.8 * mass_inside(x0[0, :2], P0[0, :2, :2])
    np.testing.assert_array_equal(bank.x[1, :4], x0[1, :4])
    np.testing.assert_array_equal(bank.P[1, :4, :4], P0[1, :4, :4])
    after = [bank.P_xb] + list(tracker.cross_bias.values())
    assert all(np.array_equal(a[1, :4], b[1, :4]) for a, b in zip(after, before))
    assert all(not np.array_equal(a[0, :4], b[0, :4]) for a, b in zip(after, before))
    # the same map of the errors as one miss_update over the three biases side by side
    want = miss_update(x0[:1], P0[:1], np.concatenate([b[:1] for b in before], axis=2), NAV, DOWN,
                       scaled, 0.9, standard_samples(100))[2]
    assert want is not None
    np.testing.assert_allclose(np.concatenate([a[:1, :4] for a in after], axis=2), want[:, :4], rtol=0, atol=1e-12)
    B = np.concatenate([a[0, :4] for a in after], axis=1)  # (4, 9)
    joint = np.block([[bank.P[0, :4, :4], B], [B.T, np.kron(np.eye(3), P_bb)]])
    assert (np.linalg.eigvalsh(joint) > -1e-9).all()
    d = bank.x[:, :2] - nav0.p_ned_m[:2]
    np.testing.assert_allclose(bank.x[:, 4], np.sqrt((d**2).sum(axis=1) + nav0.p_ned_m[2] ** 2))


def test_a_senders_frame_misses_at_the_senders_camera_range() -> None:
    """In a team each aircraft's frame rules out its own footprint: at 100 m a camera of 90 m range
    sees nothing, one of 250 m the ground square; a receiver with the short camera applies a
    sender's frame with the sender's range (``camera_ranges_m``), not its own."""
    from uav_tracker.fusion import Measurement, TeamTracker

    short = dataclasses.replace(CAM, range_m=90.0)
    cfg = dataclasses.replace(CFG, negative_info_p_detect=0.9)
    none = Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    x, P = _track(0.0, 0.0, 20.0)

    def misses(ranges: tuple[float, float] | None) -> int:
        bank = TrackBank([1], x.copy(), P.copy(), 0.0, cfg, short.focal_px, camera=short)
        tracker = TeamTracker(bank, 0, camera_ranges_m=ranges)
        tracker.step(0, NAV, Measurement(0, 0, none, NAV, DOWN), [Measurement(0, 1, none, NAV, DOWN)])
        return bank.misses

    assert misses(None) == 0 and misses((90.0, 90.0)) == 0  # both frames at 90 m: out of range, nothing
    assert misses((90.0, 250.0)) == 1  # the sender's frame at its 250 m: the track is in its footprint
    bank = TrackBank([1], x.copy(), P.copy(), 0.0, cfg, short.focal_px, camera=short)
    assert bank.miss_update(none, NAV, DOWN) == 0 and bank.miss_update(none, NAV, DOWN, range_m=250.0) == 1
