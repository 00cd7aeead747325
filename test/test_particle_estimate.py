"""The tracker's particle estimate of long-unseen tracks (uav_tracker.particles.ParticleEstimate in TrackBank)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from particle_reference import step_frames_as_before

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TrackArrays
from uav_tracker import particles
from uav_tracker.ekf_config import EkfConfig, without_negative_info
from uav_tracker.fusion import Measurement, TeamTracker
from uav_tracker.particle_share import same_bits
from uav_tracker.particles import (
    EstimateFrame,
    MomentsMemo,
    ParticleBelief,
    ParticleEstimate,
    ParticleModel,
    _factor_times,
    step_estimates,
)
from uav_tracker.track_bank import TrackBank

CAM = CameraModel(fov_rad=math.radians(30.0), width_px=640, height_px=640, range_m=250.0, pixel_sigma_px=2.0)
# level flight at 100 m over the origin, the camera straight down: the footprint is the square |n|, |e| <= 26.8 m
NAV = NavState(0.0, np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)
DOWN = GimbalState(0.0, 0.0, math.pi / 2.0, True)
CFG = EkfConfig(q_velocity=0.1, q_range=1.0, gps_sigma_ned_m=(0.2, 0.2, 0.4), attitude_sigma_rad=(0.0, 0.0, 0.0),
                los_sigma_rad=0.001, floor_sigma_m=0.1)
PEST = dataclasses.replace(CFG, particle_estimate_count=300, particle_estimate_seed=3, area_half_width_m=300.0)
NONE = Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))


def _tracks(*ne: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([[n, e, 0.0, 0.0, math.sqrt(n * n + e * e + 100.0**2)] for n, e in ne])  # L from the geometry
    P = np.stack([np.diag([400.0, 400.0, 1.0, 1.0, 4.0])] * len(ne))
    return x, P


def _frame(bank: TrackBank, k: int, dets: Detections = NONE, usable: bool = True) -> TrackArrays:
    """Frame ``k`` at 10 Hz over the origin: predict, update, misses; the published tracks."""
    t = 0.1 * k
    nav = dataclasses.replace(NAV, t_s=t)
    gimbal = dataclasses.replace(DOWN, t_s=t, usable=usable)
    bank.predict_to(t, nav)
    bank.update(dataclasses.replace(dets, t_s=t), nav, gimbal)
    bank.miss_update(dataclasses.replace(dets, t_s=t), nav, gimbal)
    return bank.arrays()


def _spd(P: np.ndarray) -> bool:
    return bool(np.array_equal(P, np.swapaxes(P, -1, -2)) and (np.linalg.eigvalsh(P) > 0.0).all())


@pytest.mark.parametrize("covariance", [False, True])
def test_an_unseen_track_behind_a_miss_footprint_is_published_outside_it_the_ekf_unchanged(covariance: bool) -> None:
    x, P = _tracks((0.0, 10.0))  # east of the footprint's centre, never seen
    cfg = dataclasses.replace(PEST, particle_estimate_covariance=covariance)
    bank = TrackBank([1], x, P, 0.0, cfg, CAM.focal_px, camera=CAM)
    plain = TrackBank([1], x, P, 0.0, CFG, CAM.focal_px, camera=CAM)
    for k in range(10):
        pub = _frame(bank, k)
        ekf = _frame(plain, k)
    assert np.array_equal(bank.x, plain.x) and np.array_equal(bank.P, plain.P)  # the EKF's own state
    assert np.array_equal(ekf.x, plain.x)
    half = 0.8 * 100.0 * math.tan(math.radians(15.0))
    assert pub.x[0, 1] > 10.0 + 5.0  # pushed east, out of the footprint
    assert abs(pub.x[0, 1]) > 0.5 * half
    assert pub.x[0, 4] == plain.x[0, 4] and pub.P[0, 4, 4] == plain.P[0, 4, 4]  # the range entry is the EKF's
    if not covariance:  # the mean only: the EKF's covariance
        assert np.array_equal(pub.P, plain.P)
        return
    assert pub.P[0, 1, 1] != plain.P[0, 1, 1]
    assert np.all(pub.P[0, :4, 4] == 0.0) and np.all(pub.P[0, 4, :4] == 0.0)


def test_a_track_seen_within_after_s_publishes_the_ekfs_state_exactly() -> None:
    x, P = _tracks((0.0, 0.0), (0.0, 10.0))
    bank = TrackBank([1, 2], x, P, 0.0, PEST, CAM.focal_px, camera=CAM)
    seen_1 = Detections(0.0, np.array([1]), np.zeros((1, 2)))  # track 1 at the image centre
    pub = _frame(bank, 0, seen_1)
    for k in range(1, 20):  # 1.9 s unseen: still under particle_estimate_after_s (2 s)
        assert np.array_equal(pub.x[0], bank.x[0]) and np.array_equal(pub.P[0], bank.P[0])
        assert not np.array_equal(pub.x[1], bank.x[1])  # never seen: the particles'
        pub = _frame(bank, k)
    assert np.array_equal(pub.x[0], bank.x[0]) and np.array_equal(pub.P[0], bank.P[0])
    for k in range(20, 23):  # past it: the particles'
        pub = _frame(bank, k)
    assert not np.array_equal(pub.x[0], bank.x[0])


def test_a_rejected_detection_is_no_miss_for_the_particles() -> None:
    """A track detected in the footprint's centre every frame but with a NaN pixel (rejected): the
    EKF takes neither an update nor a miss, and the particles are not weighted down either (they
    were, before: the mass of the search went to ~1e-6 in four frames)."""
    x, P = _tracks((0.0, 0.0))
    bank = TrackBank([1], x, P, 0.0, PEST, CAM.focal_px, camera=CAM)
    nan = Detections(0.0, np.array([1]), np.array([[np.nan, 0.0]]))
    for k in range(4):
        _frame(bank, k, nan)
    assert bank.rejected == 4 and bank.misses == 0
    assert bank._particles is not None and bank._particles.belief.mass[0] == 1.0
    for k in range(4, 6):  # no detection at all: now it is a miss
        _frame(bank, k)
    assert bank._particles.belief.mass[0] < 0.9


def test_the_published_covariance_stays_symmetric_positive_definite() -> None:
    x, P = _tracks((0.0, 0.0), (15.0, -10.0), (200.0, 50.0))
    x[:, 2:4] = [[0.0, 0.0], [0.0, -5.0], [3.0, 3.0]]  # track 1 holds still under the camera: seen now and then
    from uav_geoloc_sim.components import ekf_config
    from uav_geoloc_sim.scenario import load_scenario

    # paper's noise model (the consider GPS bias: the range from the geometry) with holdall's tracker options
    cfg = dataclasses.replace(ekf_config(load_scenario("paper")), negative_info_p_detect=0.1, maneuver_nis_gate=16.0,
                              particle_estimate_count=300, particle_estimate_covariance=True,
                              area_half_width_m=300.0)
    bank = TrackBank([1, 2, 3], x, P, 0.0, cfg, CAM.focal_px, NAV.p_ned_m, camera=CAM)
    rng = np.random.default_rng(0)
    for k in range(500):
        ids = np.array([1]) if k % 97 == 0 else np.zeros(0, dtype=np.int64)
        pub = _frame(bank, k, Detections(0.0, ids, np.zeros((ids.shape[0], 2))), usable=bool(rng.random() < 0.7))
        assert _spd(pub.P), k
        assert np.isfinite(pub.x).all()


def test_banks_of_one_seed_publish_the_same_arrays() -> None:
    x, P = _tracks((0.0, 5.0), (20.0, -20.0))
    a, b = (TrackBank([1, 2], x, P, 0.0, PEST, CAM.focal_px, camera=CAM) for _ in range(2))
    other = TrackBank([1, 2], x, P, 0.0, dataclasses.replace(PEST, particle_estimate_seed=4), CAM.focal_px, camera=CAM)
    for k in range(40):
        pa, pb, po = _frame(a, k), _frame(b, k), _frame(other, k)
        assert np.array_equal(pa.x, pb.x) and np.array_equal(pa.P, pb.P)
    assert not np.array_equal(pa.x, po.x)


def test_off_the_bank_publishes_its_ekf_and_arrays_before_a_step_do_too() -> None:
    x, P = _tracks((0.0, 10.0))
    bank = TrackBank([1], x, P, 0.0, PEST, CAM.focal_px, camera=CAM)
    assert np.array_equal(bank.arrays().x, x)  # not stepped at the bank's time: the EKF's
    _frame(bank, 0)
    bank.predict_to(0.1, dataclasses.replace(NAV, t_s=0.1))
    assert np.array_equal(bank.arrays().x, bank.x)  # predicted past the last step: the EKF's


@pytest.mark.parametrize(("change", "name"), [
    ({"particle_estimate_count": -1}, "particle_estimate_count"),
    ({"particle_estimate_p_detect": 1.0}, "particle_estimate_p_detect"),
    ({"particle_estimate_fov_scale": 0.0}, "particle_estimate_fov_scale"),
    ({"target_turn_interval_s": 0.0}, "target_turn_interval_s"),
])
def test_a_bank_refuses_a_bad_particle_setting_by_name(change: dict[str, float], name: str) -> None:
    x, P = _tracks((0.0, 0.0))
    with pytest.raises(ValueError, match=name):
        TrackBank([1], x, P, 0.0, dataclasses.replace(PEST, **change), CAM.focal_px, camera=CAM)
    with pytest.raises(ValueError, match="camera"):
        TrackBank([1], x, P, 0.0, PEST, CAM.focal_px)


def _team_frame(tk: TeamTracker, k: int, own_usable: bool, heard_dets: Detections | None) -> TrackArrays:
    """Frame ``k`` of aircraft 0's team tracker: its own camera straight down over (0, -300) (usable or
    not, seeing nothing), and aircraft 1's frame over the origin delivered (None: nothing heard)."""
    t = 0.1 * k
    nav0 = dataclasses.replace(NAV, t_s=t, p_ned_m=np.array([0.0, -300.0, -100.0]))
    own = Measurement(k, 0, dataclasses.replace(NONE, t_s=t), nav0, dataclasses.replace(DOWN, t_s=t, usable=own_usable))
    heard = [] if heard_dets is None else [Measurement(k, 1, dataclasses.replace(heard_dets, t_s=t),
                                                       dataclasses.replace(NAV, t_s=t), dataclasses.replace(DOWN, t_s=t))]
    return tk.step(k, nav0, own, heard)


@pytest.mark.parametrize("consider", [False, True], ids=["paper-ekf", "consider"])
def test_a_teams_tracker_pushes_its_particles_out_of_a_delivered_frames_footprint(consider: bool) -> None:
    """Aircraft 0 is blind or looks elsewhere; aircraft 1's frames over the origin, delivered, miss
    the track at (0, 10): its published mean leaves aircraft 1's footprint, the EKF's does not (no
    negative information), and without the link, or with aircraft 1's camera range short of its
    altitude (its footprint holds nothing), it stays where it was."""
    bias = {"gps_bias_sigma_ned_m": (2.0, 2.0, 4.0), "gps_bias_tau_s": 60.0} if consider else {}
    cfg = dataclasses.replace(PEST, **bias)
    x, P = _tracks((0.0, 10.0))
    out = {}
    for label, usable, dets, ranges in (("link", False, NONE, None), ("link+own", True, NONE, None),
                                        ("deaf", True, None, None), ("short", False, NONE, (250.0, 90.0))):
        bank = TrackBank([1], x, P, 0.0, cfg, CAM.focal_px, np.array([0.0, -300.0, -100.0]), camera=CAM)
        tk = TeamTracker(bank, 0, camera_ranges_m=ranges)
        for k in range(10):
            pub = _team_frame(tk, k, usable, dets)
        assert tk.bank.misses == 0 and abs(tk.bank.x[0, 1] - 10.0) < 1.0  # the EKF takes no miss
        out[label] = pub.x[0, 1]
    half = 0.8 * 100.0 * math.tan(math.radians(15.0))
    assert out["link"] > 10.0 + 5.0 and out["link"] > 0.5 * half  # pushed east, out of aircraft 1's footprint
    assert out["link+own"] == out["link"]  # the own frame over (0, -300) holds none of the particles
    assert abs(out["deaf"] - 10.0) < 3.0 and abs(out["short"] - 10.0) < 3.0


def test_a_teams_tracker_redraws_a_track_detected_by_another_aircraft() -> None:
    """A delivered detection re-anchors the track's particles on the EKF: while it is recent the
    published track is the EKF's to the bit; once unseen past after_s again, the particles', drawn
    when it left view: around the EKF's estimate, not where the misses had pushed the old ones."""
    x, P = _tracks((0.0, 10.0))
    pubs = []
    for detect in (True, False):
        tk = TeamTracker(TrackBank([1], x, P, 0.0, PEST, CAM.focal_px, np.array([0.0, -300.0, -100.0]), camera=CAM), 0)
        for k in range(25):
            pub = _team_frame(tk, k, False, NONE)
        assert pub.x[0, 1] > 15.0  # unseen, never detected: the particles', pushed east
        pub = _team_frame(tk, 25, False, Detections(0.0, np.array([1]), np.zeros((1, 2))) if detect else NONE)
        assert (tk.bank.last_seen_s[0] == pytest.approx(2.5)) == detect
        for k in range(26, 45):
            if detect:
                assert np.array_equal(pub.x, tk.bank.x) and np.array_equal(pub.P, tk.bank.P)
            pub = _team_frame(tk, k, False, None)
        for k in range(45, 48):
            pub = _team_frame(tk, k, False, None)
        assert not np.array_equal(pub.x, tk.bank.x)
        pubs.append((pub.x[0, :2], tk.bank.x[0, :2]))
    (mean, ekf), (pushed, _) = pubs
    assert abs(ekf[1]) < 2.0 and np.linalg.norm(mean - ekf) < 3.0  # the detection at the image centre
    assert pushed[1] > 15.0


def test_run_all_takes_the_particle_estimate_for_a_team() -> None:
    from bringup import run_all

    args = run_all.build_parser().parse_args(["--duration", "1", "--domain-id", "7", "--scenario", "team2",
                                             "--planner", "holdall"])
    plan = run_all.validate(args)
    assert plan.tracker_options["particle_estimate_count"] == 300


def test_holdall_is_holdall_v4_with_the_particle_estimate_and_a_no_camera_yardstick_drops_it() -> None:
    from uav_geoloc_sim.components import ekf_config, planning_context
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.policy import make_policy

    s = load_scenario("paper")
    ctx = planning_context(s)
    opts = make_policy("holdall", ctx).tracker_options
    assert opts == {**make_policy("holdall-v4", ctx).tracker_options, "particle_estimate_count": 300}
    assert make_policy("holdall+pestcov", ctx).tracker_options == {**opts, "particle_estimate_covariance": True}
    assert without_negative_info(opts) == make_policy("none-holdall", ctx).tracker_options
    assert "particle_estimate_count" not in without_negative_info(opts)
    cfg = ekf_config(s)  # the scenario's turn model, as the planning context's
    assert (cfg.target_turn_angle_rad, cfg.target_turn_interval_s) == (ctx.target_turn_angle_rad,
                                                                       ctx.target_turn_interval_s)


def test_the_moved_particle_belief_repeats_and_reads_any_config_of_its_attributes() -> None:
    from uav_planner.holdall_config import HoldAllConfig
    from uav_planner.search import ParticleBelief as FromSearch

    assert FromSearch is ParticleBelief  # one place
    hc = HoldAllConfig(search_particles=50, particle_seed=5, p_detect=0.5)
    plain = ParticleModel(search_particles=50, particle_seed=5, turn_rate_per_s=hc.turn_rate_per_s,
                          turn_angle_rad=hc.turn_angle_rad, p_detect=0.5)
    x, P = _tracks((0.0, 10.0), (40.0, 0.0))
    x[:, 2] = 5.0
    tracks = TrackArrays(0.0, np.array([1, 2]), x, P, np.full(2, -np.inf))
    out = []
    for cfg in (hc, hc, plain):
        b = ParticleBelief(tracks.ids, cfg, 300.0)
        b.anchor(np.ones(2, dtype=bool), tracks, 0.0)
        for k in range(1, 30):
            p, _ = b.hypotheses(0.1 * k)
            b.record_miss(np.ones(2, dtype=bool), (np.abs(p) < 20.0).all(axis=2).astype(float))
        out.append((b.p.copy(), b.v.copy(), b.w.copy()))
    for o in out[1:]:
        assert all(np.array_equal(u, v) for u, v in zip(out[0], o))


def test_the_draws_times_their_factors_row_by_row_are_einsums_to_the_bit() -> None:
    rng = np.random.default_rng(4)
    for r in (1, 2, 3, 5):
        A = rng.standard_normal((r, 4, 4)) * rng.uniform(0.1, 100.0, size=(r, 1, 1))
        L = np.linalg.cholesky(A @ A.transpose(0, 2, 1) + np.eye(4))
        z = rng.standard_normal((r, 300, 4))
        assert _factor_times(L, z).tobytes() == np.einsum("rij,rkj->rki", L, z).tobytes()


def test_holdall_v4_and_holdall_runs_repeat() -> None:
    from uav_geoloc_sim.pipeline import run_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    s = load_scenario("paper")
    for planner in ("holdall-v4", "holdall", "holdall+pestcov"):
        a, b = (run_pipeline(s, 3, planner=planner, duration_s=15.0) for _ in range(2))
        for f in dataclasses.fields(a.sums):
            assert np.array_equal(getattr(a.sums, f.name), getattr(b.sums, f.name)), (planner, f.name)


def _two_cameras(k: int) -> list[tuple[np.ndarray, NavState, GimbalState, CameraModel]]:
    """Frame ``k`` at 10 Hz of two cameras, the rows each missed: over the origin, and another
    aircraft's 10 m north, 5 m east (its camera of range 200 m)."""
    t = 0.1 * k
    other = dataclasses.replace(NAV, t_s=t, p_ned_m=np.array([10.0, 5.0, -100.0]))
    gimbal = dataclasses.replace(DOWN, t_s=t)
    return [(np.array([True, True, k % 3 != 0]), dataclasses.replace(NAV, t_s=t), gimbal, CAM),
            (np.array([True, k % 2 == 0, True]), other, gimbal, dataclasses.replace(CAM, range_m=200.0))]


def test_step_estimates_of_several_estimates_is_each_ones_step_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three estimates (different seeds) stepped together equal each stepped alone as before the
    stack (:mod:`particle_reference`), to the bit: the same camera frames for two of them, another
    aircraft's frame in one's second round, a frame one of them lacks, the misses heavy enough to
    resample, and two frames in which one is stepped apart (their stack is then made anew)."""
    ids = np.array([1, 2, 3])
    x, P = _tracks((0.0, 10.0), (5.0, -5.0), (40.0, 0.0))
    model = ParticleModel(search_particles=60, particle_seed=0, turn_rate_per_s=0.2, turn_angle_rad=math.pi / 2.0,
                          p_detect=0.9)

    def estimates() -> list[ParticleEstimate]:
        return [ParticleEstimate(ids, dataclasses.replace(model, particle_seed=s), 300.0, CAM) for s in (1, 2, 3)]

    alone, together = estimates(), estimates()
    resampled = [0]  # rows resampled
    resample = ParticleBelief._resample

    def counting(self: ParticleBelief, low: np.ndarray) -> None:
        resampled[0] += low.size
        resample(self, low)

    monkeypatch.setattr(ParticleBelief, "_resample", counting)
    kept = []  # the stack each frame left the second estimate's belief views of
    for k in range(15):
        t = 0.1 * k
        tracks = TrackArrays(t, ids, x, P, np.full(3, -np.inf))
        two = _two_cameras(k)
        frames = [two, two, [two[1]] if k % 4 else []]
        redraw = np.array([k % 5 == 0, False, False])
        no_miss = np.array([False, False, k == 3])
        for e, f in zip(alone, frames):
            step_frames_as_before(e, tracks, redraw, no_miss, f)
        steps = [EstimateFrame(e, tracks, redraw, no_miss, f) for e, f in zip(together, frames)]
        if k in (7, 8):  # one stepped alone (7), then the pair (8): the stack of three is not theirs
            alone_now = steps.pop(0 if k == 7 else 2)
            alone_now.estimate.step_frames(alone_now.tracks, redraw, no_miss, alone_now.frames)
        step_estimates(steps)
        kept.append(together[1].belief.stack)
        for a, b in zip(alone, together):
            assert a.t_s == b.t_s == t
            for name in ("p", "v", "w", "mass", "anchored"):
                np.testing.assert_array_equal(getattr(a.belief, name), getattr(b.belief, name))
    assert kept[6] is kept[5] and kept[14] is kept[10]  # kept from frame to frame: the same memory
    assert kept[7] is not kept[6] and kept[9] is not kept[8] is not kept[7]  # made anew for a new group
    assert resampled[0] > 0  # some row was resampled: the resampling's path is compared too
    assert not np.array_equal(alone[0].belief.p, alone[1].belief.p)  # the seeds differ


def test_step_estimates_stacks_by_turn_model_particles_detection_and_area_to_the_bit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Nine estimates stepped together equal each stepped as before the stack, to the bit: a pair
    with renewal turns (a stack of its own that turns), a pair with the Poisson turns otherwise the
    same (stacked apart), a pair of fewer particles (with the resampling's jitter), a pair of
    detection probability 1 without an area, and one alone without an area; one frame redraws
    every row (the move's draws alone, the belief redrawn whole).  Row 0 is a tight
    cloud under the camera: with detection probability 1 every particle of it is ruled out (its
    weights kept, its mass zero) in the same weighing as rows that keep some mass."""
    ids = np.array([1, 2, 3])
    x, P = _tracks((0.0, 0.0), (5.0, -5.0), (295.0, 0.0))  # row 2 at an edge (reflections)
    P[0] = np.diag([1.0, 1.0, 0.01, 0.01, 4.0])
    base = ParticleModel(search_particles=60, particle_seed=0, turn_rate_per_s=0.5, turn_angle_rad=math.pi / 2.0,
                         p_detect=0.9)
    kinds = [(dataclasses.replace(base, turn_interval_spread_s=1.0), 300.0)] * 2 + [(base, 300.0)] * 2 + \
        [(dataclasses.replace(base, search_particles=40, particle_roughen_m=0.5), 300.0)] * 2 + \
        [(dataclasses.replace(base, p_detect=1.0), None)] * 2 + [(dataclasses.replace(base, p_detect=0.8), None)]

    def estimates() -> list[ParticleEstimate]:
        return [ParticleEstimate(ids, dataclasses.replace(m, particle_seed=s), area, CAM)
                for s, (m, area) in enumerate(kinds)]

    alone, together = estimates(), estimates()
    mixed = [0]  # stacked weighings of two beliefs' rows in which a row is ruled out and another is not
    weigh = particles._weigh_misses

    def watching(w, mass, rows, inside, p_detect):
        total = (w[rows] * (1.0 - p_detect * inside)).sum(axis=1)
        if rows.any(axis=-1).sum() == 2 and (total == 0.0).any() and (total > 0.0).any():
            mixed[0] += 1
        return weigh(w, mass, rows, inside, p_detect)

    monkeypatch.setattr(particles, "_weigh_misses", watching)
    for k in range(30):
        t = 0.1 * k
        tracks = TrackArrays(t, ids, x, P, np.full(3, -np.inf))
        frames = _two_cameras(k)
        redraw = np.array([k % 10 == 0, False, False]) | (k == 12)  # at 1.2 s every row (anchor's whole redraw)
        no_miss = np.array([False, False, k == 3])
        for e in alone:
            step_frames_as_before(e, tracks, redraw, no_miss, frames)
        step_estimates([EstimateFrame(e, tracks, redraw, no_miss, frames) for e in together])
        for a, b in zip(alone, together):
            assert a.t_s == b.t_s == t
            for name in ("p", "v", "w", "mass", "anchored", "next_turn_s"):
                np.testing.assert_array_equal(getattr(a.belief, name), getattr(b.belief, name))
        stacks = [e.belief.stack for e in together]
        for i in range(0, 8, 2):  # each pair its own stack (of two), none of the lone one
            assert stacks[i] is stacks[i + 1] and stacks[i] is not None and len(stacks[i].beliefs) == 2
            assert all(stacks[i] is not stacks[j] for j in range(0, 8, 2) if j != i)
        assert stacks[8] is None
    # the first turn times are at most 3 s (one interval from 0): a later one is a turn's next (taken)
    assert (together[0].belief.next_turn_s > 3.0).any()
    assert together[1].belief.next_turn_s is not None and together[2].belief.next_turn_s is None
    assert mixed[0] > 0
    assert (together[6].belief.mass[0] == 0.0) and (together[6].belief.mass[1:] > 0.0).all()


def _share_setting() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, ParticleModel]:
    """Three tracks' ids, states and covariances, the states with the second's velocity off by 0.5 m/s, a model."""
    ids = np.array([1, 2, 3])
    x, P = _tracks((0.0, 10.0), (5.0, -5.0), (40.0, 0.0))
    x_off = x.copy()
    x_off[1, 2] += 0.5
    model = ParticleModel(search_particles=60, particle_seed=4, turn_rate_per_s=0.2, turn_angle_rad=math.pi / 2.0,
                          p_detect=0.9)
    return ids, x, P, x_off, model


def _assert_same_belief(a: ParticleEstimate, b: ParticleEstimate) -> None:
    """Two estimates' beliefs hold the same numbers to the bit (bytes, dtype, shape) and generator state."""
    for name in ("p", "v", "w", "mass", "anchored"):
        assert same_bits(getattr(a.belief, name), getattr(b.belief, name)), name
    assert a.belief.rng.bit_generator.state == b.belief.rng.bit_generator.state


def test_estimates_that_step_alike_share_one_belief_and_take_their_own_when_they_part() -> None:
    """Four estimates of one seed, each compared with itself stepped alone as before the stack
    (:mod:`particle_reference`), to the bit, every frame: while their steps read the same they hold
    one belief (stepped once; its moments published once per memo); the fourth's tracks differ
    in a velocity from frame 6 (it takes its own copy; its numbers part from the others' when
    the row is redrawn, at 7); the third steps alone at frame 9 (its own copy: the others' are unchanged by it),
    shares again at 10 (it stepped as they did: the same state) and parts with other frames at
    11-12 for good (its weights are others)."""
    ids, x, P, x_off, model = _share_setting()

    def estimates() -> list[ParticleEstimate]:
        return [ParticleEstimate(ids, model, 300.0, CAM) for _ in range(4)]

    alone, together = estimates(), estimates()
    for k in range(15):
        t = 0.1 * k
        tracks = TrackArrays(t, ids, x, P, np.full(3, -np.inf))
        off = TrackArrays(t, ids, x_off if k >= 6 else x, P, np.full(3, -np.inf))
        two = _two_cameras(k)
        frames = [two, two, two[1:] if k in (11, 12) else two, two]
        redraw = np.array([k % 5 == 0, k == 7, False])
        no_miss = np.array([False, False, k == 3])
        inputs = [tracks, tracks, tracks, off]
        for e, tr, f in zip(alone, inputs, frames):
            step_frames_as_before(e, tr, redraw, no_miss, f)
        steps = [EstimateFrame(e, tr, redraw, no_miss, f) for e, tr, f in zip(together, inputs, frames)]
        if k == 9:  # the third alone, then the others
            lone = steps.pop(2)
            lone.estimate.step_frames(lone.tracks, redraw, no_miss, lone.frames)
        step_estimates(steps)
        for a, b in zip(alone, together):
            assert a.t_s == b.t_s == t
            _assert_same_belief(a, b)
        beliefs = [e.belief for e in together]
        third = k < 9 or k == 10
        assert beliefs[0] is beliefs[1] and (beliefs[2] is beliefs[0]) == third and (beliefs[3] is beliefs[0]) == (k < 6)
        assert beliefs[0].holders == 2 + third + (k < 6)
        memo: MomentsMemo = {}
        for a, b in zip(alone, together):
            xa, Pa, xb, Pb = x.copy(), P.copy(), x.copy(), P.copy()
            rows = np.array([True, k % 2 == 0, True])
            a.publish(xa, Pa, rows, True)
            b.publish(xb, Pb, rows, True, memo)
            assert same_bits(xa, xb) and same_bits(Pa, Pb)
        assert len(memo) == len({id(b) for b in beliefs})
    assert not np.array_equal(together[3].belief.p, together[0].belief.p)  # parted: the check is not vacuous
    assert not np.array_equal(together[2].belief.w, together[0].belief.w)


def test_an_estimate_outside_the_call_keeps_a_belief_its_stepped_holders_leave() -> None:
    """Three estimates share one belief; the next call steps two of them with other inputs (the
    first leaves the belief for its own copy, the second takes it over), the third later, alone:
    the second's step must not move the third's numbers (it still holds the belief: the second
    takes its own copy too), each to the bit as it would step alone. And with four, the fourth
    not stepped: two alike and a third with other tracks leave the fourth's belief unchanged."""
    ids, x, P, x_off, model = _share_setting()
    no_miss = np.zeros(3, dtype=bool)
    E = [ParticleEstimate(ids, model, 300.0, CAM) for _ in range(3)]
    alone = [ParticleEstimate(ids, model, 300.0, CAM) for _ in range(3)]
    for k in range(3):
        tracks = TrackArrays(0.1 * k, ids, x, P, np.full(3, -np.inf))
        off = TrackArrays(0.1 * k, ids, x_off, P, np.full(3, -np.inf))
        redraw = np.array([k == 0, k == 1, False])
        inputs = [tracks, tracks, tracks] if k == 0 else [tracks, off, tracks]
        two = _two_cameras(k)  # one frame's navigation objects, read by every step alike
        for e, tr in zip(alone, inputs):
            step_frames_as_before(e, tr, redraw, no_miss, two)
        if k == 0:
            step_estimates([EstimateFrame(e, tr, redraw, no_miss, two) for e, tr in zip(E, inputs)])
            assert E[0].belief is E[1].belief is E[2].belief and E[0].belief.holders == 3
        else:
            step_estimates([EstimateFrame(e, tr, redraw, no_miss, two) for e, tr in zip(E[:2], inputs)])
            step_estimates([EstimateFrame(E[2], inputs[2], redraw, no_miss, two)])
            assert len({id(e.belief) for e in E}) == 3 and all(e.belief.holders == 1 for e in E)
        for a, b in zip(alone, E):
            _assert_same_belief(a, b)
    assert not same_bits(E[1].belief.p, E[2].belief.p)  # the second's inputs differ: the check is not vacuous

    F = [ParticleEstimate(ids, model, 300.0, CAM) for _ in range(4)]
    tracks = TrackArrays(0.0, ids, x, P, np.full(3, -np.inf))
    two = _two_cameras(0)
    step_estimates([EstimateFrame(e, tracks, redraw, no_miss, two) for e in F])
    kept = ParticleEstimate(ids, model, 300.0, CAM)
    step_frames_as_before(kept, tracks, redraw, no_miss, two)
    two = _two_cameras(1)
    tracks = TrackArrays(0.1, ids, x, P, np.full(3, -np.inf))
    off = TrackArrays(0.1, ids, x_off, P, np.full(3, -np.inf))
    step_estimates([EstimateFrame(F[0], tracks, redraw, no_miss, two),
                    EstimateFrame(F[1], tracks, redraw, no_miss, two),
                    EstimateFrame(F[2], off, redraw, no_miss, two)])
    assert F[0].belief is F[1].belief and F[2].belief is not F[3].belief and F[3].belief.holders == 1
    assert F[3].t_s == 0.0
    _assert_same_belief(kept, F[3])


def test_a_step_shares_the_run_step_on_its_own_belief_and_parts_on_its_own_redraw_or_no_miss() -> None:
    """Five estimates step with the same tracks and frames: the first of another seed (it holds
    another state), the others alike but the fourth redraws a row at the second frame and the
    fifth spares a missed row from it. The third shares the second's belief although the first
    run step reads the same inputs; the fourth shares it at the first frame and takes its own
    copy at the second, the fifth too; each estimate's numbers to the bit as stepped alone."""
    ids, x, P, _, model = _share_setting()
    models = [dataclasses.replace(model, particle_seed=5)] + [model] * 4
    E = [ParticleEstimate(ids, m, 300.0, CAM) for m in models]
    alone = [ParticleEstimate(ids, m, 300.0, CAM) for m in models]
    for k in range(2):
        tracks = TrackArrays(0.1 * k, ids, x, P, np.full(3, -np.inf))
        two = _two_cameras(k)
        plain = np.zeros(3, dtype=bool)
        row = np.array([False, k == 1, False])
        redraws = [plain, plain, plain, row, plain]
        no_misses = [plain, plain, plain, plain, np.array([k == 1, False, False])]
        for e, rd, nm in zip(alone, redraws, no_misses):
            step_frames_as_before(e, tracks, rd, nm, two)
        step_estimates([EstimateFrame(e, tracks, rd, nm, two) for e, rd, nm in zip(E, redraws, no_misses)])
        for a, b in zip(alone, E):
            _assert_same_belief(a, b)
        b = E[1].belief
        assert E[2].belief is b and E[0].belief is not b
        assert (E[3].belief is b) == (E[4].belief is b) == (k == 0) and b.holders == 2 + 2 * (k == 0)
    assert not same_bits(E[3].belief.p, E[1].belief.p) and not same_bits(E[4].belief.w, E[1].belief.w)
