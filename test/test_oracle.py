"""The oracles: exact lines of sight without noise, the run they shadow untouched, the same draws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uav_geoloc_sim import scoring
from uav_geoloc_sim.oracle import OracleSensor, oracle_streams
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import Scenario, load_scenario
from uav_msgs_py.geometry.ground import geolocate, los_inertial
from uav_msgs_py.geometry.states import NavState, TargetTruth


def _noise_free() -> Scenario:
    """``ideal`` (no attitude, encoder or GPS noise) without pixel noise either."""
    s = load_scenario("ideal")
    return dataclasses.replace(s, camera=dataclasses.replace(s.camera, pixel_sigma_px=0.0))


def _targets() -> TargetTruth:
    p = np.array([[0.0, 0.0], [300.0, -50.0], [-400.0, 420.0], [30.0, 150.0]])
    return TargetTruth(t_s=0.0, ids=np.arange(4, dtype=np.int64), p_ne_m=p, v_ne_mps=np.zeros_like(p))


def _nav(roll: float = 0.4, pitch: float = -0.1, yaw: float = 2.0) -> NavState:
    return NavState(0.0, np.array([20.0, -30.0, -100.0]), np.array([13.0, 0.0, 0.0]), roll, pitch, yaw)


@pytest.mark.parametrize("attitude", [(0.0, 0.0, 0.0), (0.4, -0.1, 2.0), (-0.7, 0.2, -1.0)])
def test_without_noise_every_detection_geolocates_its_target_exactly(attitude):
    cam = _noise_free().camera.model()
    sensor = OracleSensor(cam, 0.0, *oracle_streams(1, 0))
    nav = _nav(*attitude)
    targets = _targets()
    dets, gimbal, in_range = sensor.observe(nav, nav, targets)
    assert gimbal.usable and dets.ids.tolist() == [0, 1, 2, 3]  # every target, near or far
    assert in_range.tolist() == [True, False, False, True]
    los = los_inertial(dets.eps_px, cam.focal_px, nav.roll_rad, nav.pitch_rad, nav.yaw_rad,
                       gimbal.azimuth_rad, gimbal.elevation_rad)
    np.testing.assert_allclose(geolocate(nav.p_ned_m, los)[:, :2], targets.p_ne_m, atol=1e-6)


def test_the_oracle_streams_are_the_runs_own_and_repeat():
    a, b = oracle_streams(3, 2), oracle_streams(3, 2)
    assert [g.standard_normal(3).tolist() for g in a] == [g.standard_normal(3).tolist() for g in b]
    c = oracle_streams(3, 1)
    assert a[0].standard_normal() != c[0].standard_normal()


def test_the_oracle_on_noise_free_settings_has_no_error():
    r = run_pipeline(_noise_free(), 1, "baseline", duration_s=20.0, oracle=True)
    o = scoring.overall(r.oracles["every_frame"])
    # the first frame's update takes the 20 m cue error to the 0.1 m measurement floor's size
    assert o["mean_abs_error_north_m"] < 0.2 and o["mean_abs_error_east_m"] < 0.2
    assert scoring.held_fraction(r.oracles["every_frame"]) == 1.0
    assert r.oracles["every_frame"].sums.detected.min() == r.frames  # every target, every frame


def test_running_the_oracles_changes_nothing_in_the_run():
    s = load_scenario("paper")
    a = run_pipeline(s, 5, "holdall", run=1, duration_s=10.0)
    b = run_pipeline(s, 5, "holdall", run=1, duration_s=10.0, oracle=True)
    assert a.overall() == b.overall() and a.per_target() == b.per_target()
    assert not a.oracles and set(b.oracles) == set(scoring.ORACLE_NAMES)


def test_the_in_range_oracle_sees_only_what_is_in_range():
    r = run_pipeline(load_scenario("paper"), 2, "baseline", duration_s=20.0, oracle=True)
    every, in_range = r.oracles["every_frame"].sums.detected, r.oracles["in_range"].sums.detected
    assert (every == r.frames).all() and (in_range <= every).all() and in_range.sum() < every.sum()


def test_the_team_oracle_of_one_aircraft_is_the_one_uav_oracle():
    from uav_geoloc_sim.pipeline import run_team_pipeline

    s = load_scenario("paper")
    one = run_pipeline(s, 2, "holdall", duration_s=8.0, oracle=True)
    team = run_team_pipeline(s, 2, "holdall", duration_s=8.0, oracle=True)
    for name in scoring.ORACLE_NAMES:
        a, b = one.oracles[name].sums, team.oracles[name].sums
        np.testing.assert_array_equal(a.abs_n, b.abs_n)
        np.testing.assert_array_equal(a.held, b.held)


def test_a_team_oracle_measures_with_every_aircraft_and_each_has_its_own_streams():
    s = load_scenario("team2")
    r = run_pipeline(s, 2, "team-holdall", duration_s=8.0, oracle=True)
    assert set(r.oracles) == set(scoring.ORACLE_NAMES)
    assert np.all(r.oracles["every_frame"].sums.detected == r.frames)
    a, b = (oracle_streams(2, 0, k)[0].standard_normal(3) for k in (0, 1))
    assert not np.allclose(a, b)


def test_truth_view_puts_the_means_at_the_truth_and_keeps_the_rest():
    from uav_geoloc_sim.oracle import truth_view
    from uav_msgs_py.geometry.states import TrackArrays

    truth = _targets()
    ids = np.array([3, 0], dtype=np.int64)
    x = np.zeros((2, 5))
    x[:, 4] = 150.0
    P = np.tile(np.eye(5), (2, 1, 1))
    view = truth_view(TrackArrays(1.0, ids, x, P, np.array([0.5, -np.inf])), truth)
    np.testing.assert_array_equal(view.x[:, :2], truth.p_ne_m[[3, 0]])
    np.testing.assert_array_equal(view.x[:, 4], 150.0)
    assert view.P is P and view.last_seen_s[0] == 0.5
    with pytest.raises(ValueError, match=r"tracks \[7\] have no true target"):
        truth_view(TrackArrays(1.0, np.array([3, 7]), x, P, np.array([0.5, -np.inf])), truth)


def test_a_clairvoyant_holdall_looks_where_a_lost_target_is():
    """Its search belief is the truth: a target unseen for 20 s is looked at where it is."""
    from uav_geoloc_sim.components import planning_context
    from uav_geoloc_sim.oracle import ClairvoyantManager
    from uav_msgs_py.geometry.states import TrackArrays
    from uav_planner.holdall import DwellingManager

    ctx = planning_context(load_scenario("paper"))
    m = ClairvoyantManager(DwellingManager(ctx))
    P = np.diag([900.0, 900.0, 4.0, 4.0, 4.0])[None]
    tracks = TrackArrays(20.0, np.array([0]), np.array([[60.0, -40.0, 0.0, 5.0, 150.0]]), P, np.array([0.0]))
    poi = m.choose(tracks, _nav(roll=0.0, pitch=0.0, yaw=0.0), 20.0)
    np.testing.assert_allclose(poi[:2], [60.0, -40.0])


def test_clairvoyant_decisions_run_and_differ_and_leave_the_tracker_on_the_camera():
    s = load_scenario("paper")
    own = run_pipeline(s, 2, "holdall", duration_s=15.0)
    seer = run_pipeline(s, 2, "holdall", duration_s=15.0, clairvoyant=True)
    assert own.overall() != seer.overall()
    assert (own.planner, seer.planner) == ("holdall", "holdall@truth")  # never reported as the planner's own
    assert all(np.isfinite(v) for v in seer.overall().values())
    # the scored estimates are the tracker's, not the truth the decisions saw
    assert seer.overall()["mean_abs_error_north_m"] > 0.5
    team = run_pipeline(load_scenario("team2"), 2, "team-holdall", duration_s=8.0, clairvoyant=True)
    assert all(np.isfinite(v) for v in team.overall().values())
    assert team.planner == "team-holdall@truth"
