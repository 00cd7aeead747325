"""The team in process: per-aircraft trackers over the link, out-of-sequence measurements, the team loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from particle_reference import step_frames_as_before

from uav_geoloc_sim.components import make_cues, make_team, make_track_bank, team_planning_contexts
from uav_geoloc_sim.pipeline import first_aircraft, run_pipeline, run_team_pipeline
from uav_geoloc_sim.scenario import CommsConfig, ScenarioError, load_scenario
from uav_msgs_py.geometry.states import NavState
from uav_planner.policy import SoloAircraft, make_aircraft_policy, policy_names, team_policy_names
from uav_tracker import bias_estimate, particle_share, particles
from uav_tracker.fusion import Measurement, TeamTracker, reanchor_range
from uav_tracker.team_step import step_team


def _camera_frames(name: str, frames: int, seed: int = 2):
    """Every aircraft's measurement and nav per frame, each camera on the target nearest it."""
    s = load_scenario(name)
    field, team, shared = make_team(s, seed, 0)
    out: list[tuple[list[Measurement], list[NavState]]] = []
    cues = None
    for k in range(frames):
        truths = [a.uav.truth() for a in team]
        targets = field.truth()
        navs = [a.navigation.sample(tr) for a, tr in zip(team, truths)]
        if cues is None:
            cues = make_cues(s, targets, shared["cue"])
        meas = []
        for j, (a, tr, nav) in enumerate(zip(team, truths, navs)):
            dets, gimbal = a.sensor.observe(tr, targets)
            meas.append(Measurement(k, j, dets, nav, gimbal))
            near = int(np.argmin(np.linalg.norm(targets.p_ne_m - tr.p_ned_m[:2], axis=1)))
            poi = np.array([*targets.p_ne_m[near], 0.0])
            a.sensor.command(poi, tr)
            a.sensor.step(tr, s.dt_s)
            a.uav.step(poi, s.dt_s)
        field.step(s.dt_s)
        out.append((meas, navs))
    assert cues is not None
    return s, cues, out


@pytest.fixture(scope="module")
def team2_frames():
    return _camera_frames("team2", 150)


def _bank(s, cues, nav, k=0, options=None):
    return make_track_bank(s.for_uav(k), cues, nav, options)


def _central_filter(s, cues, frames, options=None, bias_out=None):
    """One filter over every camera: predicted with aircraft 0's nav, every measurement applied
    (its estimated biases, if any, left in ``bias_out[0]``)."""
    central = TeamTracker(_bank(s, cues, frames[0][1][0], 0, options), 0)
    out = []
    for f, (meas, navs) in enumerate(frames):
        tr = central.step(f, navs[0], None, meas)
        out.append((tr.x, tr.P, tr.last_seen_s))
    if bias_out is not None:
        bias_out[0] = central.bias
    return out


def _central_bank(s, cues, frames, options, bias_out=None):
    """One TrackBank over every camera (the paper's EKF): predicted with aircraft 0's nav; per
    camera in team order, L re-anchored on it, its update, its misses."""
    bank = _bank(s, cues, frames[0][1][0], 0, options)
    assert bank.P_xb is None and bank.applies_misses
    out = []
    for meas, navs in frames:
        bank.predict_to(navs[0].t_s, navs[0])
        for m in meas:
            if m.gimbal.usable:
                reanchor_range(bank, m.nav.p_ned_m)
            bank.update(m.detections, m.nav, m.gimbal)
            bank.miss_update(m.detections, m.nav, m.gimbal)
        out.append((bank.x.copy(), bank.P.copy(), bank.last_seen_s.copy()))
    return out


#: the consider GPS bias (the default) and the paper's EKF without it
PAPER_EKF = {"gps_bias_sigma_ned_m": (0.0, 0.0, 0.0)}
BIAS_MODELS = [None, PAPER_EKF]
#: the tracker's own negative information (a detection probability that moves the tracks far)
NEGATIVE_INFO = {"negative_info_p_detect": 0.5, "negative_info_fov_scale": 0.8}
#: every aircraft's GPS bias estimated from the tracks (uav_tracker.bias_estimate)
ESTIMATED_BIAS = {"estimate_gps_bias": True}


@pytest.mark.parametrize("options", [*BIAS_MODELS, NEGATIVE_INFO, {**PAPER_EKF, **NEGATIVE_INFO}, ESTIMATED_BIAS,
                                     {**ESTIMATED_BIAS, **NEGATIVE_INFO}],
                         ids=["consider", "paper-ekf", "consider+neginfo", "paper-ekf+neginfo", "estimated-bias",
                              "estimated-bias+neginfo"])
def test_full_comms_every_tracker_equals_one_central_filter(team2_frames, options):
    """With the negative information too: the central filter takes every camera's misses after its
    update (the paper's EKF: one TrackBank doing just that, camera by camera).  With the biases
    estimated, every tracker's estimate of them is the central filter's too."""
    s, cues, frames = team2_frames
    navs0 = frames[0][1]
    trackers = [TeamTracker(_bank(s, cues, navs0[k], k, options), k) for k in range(2)]
    paper_ekf = options is not None and "gps_bias_sigma_ned_m" in options
    neginfo = options is not None and "negative_info_p_detect" in options
    assert (trackers[0].bank.P_xb is None) == paper_ekf
    central_bias: list = [None]
    central = (_central_bank if paper_ekf and neginfo else _central_filter)(s, cues, frames, options, central_bias)
    for f, (meas, navs) in enumerate(frames):
        outs = [tk.step(f, navs[k], meas[k], [m for m in meas if m.sender != k]) for k, tk in enumerate(trackers)]
        x, P, seen = central[f]
        for tr in outs:
            np.testing.assert_allclose(tr.x[:, :4], x[:, :4], rtol=0, atol=1e-9)
            np.testing.assert_allclose(tr.P[:, :4, :4], P[:, :4, :4], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(tr.last_seen_s, seen)
    assert np.isfinite(central[-1][2]).sum() >= 2  # the cameras saw targets: the check is not vacuous
    assert all((tk.bank.misses > 20) == neginfo for tk in trackers)
    if options is not None and "estimate_gps_bias" in options:
        ref = central_bias[0]
        assert ref is not None and np.abs(ref.mean).max() > 0.5  # the biases moved: not vacuous
        for tk in trackers:
            assert tk.bias is not None
            np.testing.assert_allclose(tk.bias.mean, ref.mean, rtol=0, atol=1e-9)
            np.testing.assert_allclose(tk.bias.cov, ref.cov, rtol=0, atol=1e-9)
    if not paper_ekf:
        assert sorted(trackers[0].cross_bias) == [1] and sorted(trackers[1].cross_bias) == [0]
    # each tracker's L is the range from its own aircraft (its corrected position, the biases estimated)
    for k, tk in enumerate(trackers):
        p = frames[-1][1][k].p_ned_m - (0.0 if tk.bias is None else tk.bias.of(k))
        d = tk.bank.x[:, :2] - p[:2]
        np.testing.assert_allclose(tk.bank.x[:, 4], np.sqrt((d**2).sum(axis=1) + p[2] ** 2))


@pytest.fixture(scope="module")
def team3_frames():
    return _camera_frames("team3", 120)


def _assert_same_bits(a, b):
    """Two arrays (or both None) equal to the bit: dtype, shape and bytes."""
    assert (a is None and b is None) or particle_share.same_bits(np.asarray(a), np.asarray(b))


def _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links, history=(0, 0, 0), stacks=True):
    """Step two copies of a team's trackers, one by ``TeamTracker.step``, one by ``step_team``, and
    compare everything to the bit (bytes, dtype and shape).  ``links(f, meas)`` gives each tracker's heard list of frame f;
    ``stacks``: whether trackers without history stack (not with the biases estimated)."""
    navs0 = frames[0][1]

    def trackers():
        return [TeamTracker(_bank(s, cues, navs0[k], k, options), k, history_frames=history[k]) for k in range(3)]

    alone, together = trackers(), trackers()
    for f, (meas, navs) in enumerate(frames):
        heard = links(f, meas)
        outs = [tk.step(f, navs[k], meas[k], heard[k]) for k, tk in enumerate(alone)]
        for a, b in zip(outs, step_team(together, f, navs, meas, heard)):
            for name in ("x", "P", "last_seen_s"):
                _assert_same_bits(getattr(a, name), getattr(b, name))
    for a, b in zip(alone, together):
        assert (a.stale, a.bank.rejected, a.bank.maneuvers, a.bank.nis_count, a.bank.nis_sum) == \
            (b.stale, b.bank.rejected, b.bank.maneuvers, b.bank.nis_count, b.bank.nis_sum)
        _assert_same_bits(a.bank.P_xb, b.bank.P_xb)
        assert list(a.cross_bias) == list(b.cross_bias)
        for j, C in a.cross_bias.items():
            _assert_same_bits(C, b.cross_bias[j])
        assert (a.bias is None) == (b.bias is None)
        if a.bias is not None and b.bias is not None:
            _assert_same_bits(a.bias.mean, b.bias.mean)
            _assert_same_bits(a.bias.cov, b.bias.cov)
    assert sum(tk.bank.nis_count for tk in alone) > 50  # the cameras saw targets: the check is not vacuous
    assert all((tk.stack_cache is not None) == (stacks and h == 0 and history.count(0) > 1)
               for tk, h in zip(together, history))
    for a, b in zip(alone, together):
        assert a.bank.misses == b.bank.misses
    return alone


@pytest.mark.parametrize(("lossy", "seed", "history"),
                         [(True, 7, (0, 0, 2)), (True, 8, (0, 0, 2)), (True, 9, (0, 2, 2)), (False, 0, (0, 0, 0))],
                         ids=["lossy-7", "lossy-8", "lossy-9", "perfect"])
@pytest.mark.parametrize("policy", ["method2", "team-holdall"])
def test_step_team_is_every_trackers_own_step(team3_frames, policy, lossy, seed, history):
    """A lossy link (each receiver hears a random subset drawn with ``seed``, some of it late)
    and trackers with history (with two of them, the third is a group of one); and a perfect
    link (every tracker in one stack, every measurement to all of them)."""
    s, cues, frames = team3_frames
    options = make_aircraft_policy(policy, team_planning_contexts(s), 0).tracker_options
    rng = np.random.default_rng(seed)

    def links(f, meas):
        heard = []
        for k in range(3):
            mine = [m for m in meas if m.sender != k and (not lossy or rng.random() < 0.7)]
            if lossy and f >= 2 and rng.random() < 0.3:
                mine.append(frames[f - 2][0][(k + 1) % 3])  # a late one
            heard.append(mine)
        return heard

    _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links, history)


def _links(frames, lossy, rng):
    """Each tracker's heard list of a frame: every other aircraft's measurement (perfect), or 70% of
    them and 30% of the time the next aircraft's of two frames before, late (lossy, drawn with rng)."""
    def links(f, meas):
        if not lossy:
            return [[m for m in meas if m.sender != k] for k in range(3)]
        return [[m for m in meas if m.sender != k and rng.random() < 0.7]
                + ([frames[f - 2][0][(k + 1) % 3]] if f >= 2 and rng.random() < 0.3 else []) for k in range(3)]

    return links


@pytest.mark.parametrize(("lossy", "history"), [(True, (0, 0, 2)), (False, (0, 0, 0))], ids=["lossy", "perfect"])
def test_step_team_with_the_negative_information_is_every_trackers_own_step(team3_frames, lossy, history):
    """The stack applies each measurement's misses after its update, tracker by tracker: the
    per-tracker numbers to the bit (misses counted alike), over a lossy link with a late message
    and a tracker with history (not stacked), and a perfect one (all three stacked)."""
    s, cues, frames = team3_frames
    options = make_aircraft_policy("team-holdall+neginfo1", team_planning_contexts(s), 0).tracker_options
    assert options["negative_info_p_detect"] == 0.1
    links = _links(frames, lossy, np.random.default_rng(7))
    alone = _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links, history)
    assert all(tk.bank.misses > 20 for tk in alone)


def _count_belief_sharing(monkeypatch):
    """Counters, filled as the particle estimates run: the steps that took an earlier step's belief
    (:func:`~uav_tracker.particle_share.share_beliefs`) and the beliefs copied for an estimate to step apart."""
    shared, copies = [0], [0]
    share, own_copy = particles.share_beliefs, particle_share.own_copy

    def counting_share(steps):
        run, alike = share(steps)
        shared[0] += len(alike)
        return run, alike

    def counting_copy(b):
        copies[0] += 1
        return own_copy(b)

    monkeypatch.setattr(particles, "share_beliefs", counting_share)
    monkeypatch.setattr(particle_share, "own_copy", counting_copy)
    return shared, copies


@pytest.mark.parametrize(("link", "history"), [("lossy", (0, 0, 2)), ("perfect", (0, 0, 0)),
                                              ("perfect-then-lossy", (0, 0, 0))],
                         ids=["lossy", "perfect", "perfect-then-lossy"])
@pytest.mark.parametrize("neginfo", [False, True], ids=["plain", "neginfo"])
def test_step_team_with_the_particle_estimate_is_every_trackers_own_step(team3_frames, link, history, neginfo,
                                                                        monkeypatch):
    """Each tracker's particle estimate is stepped once after the stack's frame over the cameras it
    applied: the published tracks (the particles' mean for tracks unseen past after_s) to the bit.
    A tracker's own step runs its estimate's step as before the stack (:mod:`particle_reference`),
    so the stacked trackers' estimates are held to it.  Over the perfect link the three estimates
    share one belief (:mod:`uav_tracker.particle_share`); a link perfect for 60 frames and lossy
    after parts them (each takes its own copy) with all three still stacked."""
    shared, copies = _count_belief_sharing(monkeypatch)

    def step_estimate_as_before(self, seen_before, measurements):
        step = self.estimate_frame(seen_before, measurements)
        if step is not None:
            step_frames_as_before(step.estimate, step.tracks, step.redraw, step.no_miss, step.frames)

    monkeypatch.setattr(TeamTracker, "step_estimate", step_estimate_as_before)
    s, cues, frames = team3_frames
    policy = "team-holdall+neginfo1" if neginfo else "team-holdall"
    options = {**make_aircraft_policy(policy, team_planning_contexts(s), 0).tracker_options,
               "particle_estimate_count": 40, "particle_estimate_after_s": 0.5}
    perfect, lossy = _links(frames, False, None), _links(frames, True, np.random.default_rng(3))

    def links(f, meas):
        return perfect(f, meas) if link == "perfect" or (link != "lossy" and f < 60) else lossy(f, meas)

    alone = _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links, history)
    for tk in alone:  # the estimate is published: not the EKF's state for the long-unseen tracks
        assert tk.bank.keeps_estimate and not np.array_equal(tk.bank.arrays().x, tk.bank.x)
    if link == "perfect":  # every frame the other two estimates take the first one's step
        assert shared[0] == 2 * len(frames) and copies[0] == 0
    else:  # shared while the link delivered alike (the first frames, or 60), then parted
        assert (shared[0] >= 2 * 60) == (link == "perfect-then-lossy") and shared[0] < 2 * len(frames)
        assert copies[0] > 0


@pytest.mark.parametrize(("lossy", "history", "gate"), [(True, (0, 0, 2), None), (False, (0, 0, 0), None),
                                                      (False, (0, 0, 0), 1.0)], ids=["lossy", "perfect", "resets"])
def test_step_team_shares_the_estimated_work_to_the_bit(team3_frames, lossy, history, gate, monkeypatch):
    """With the biases estimated each tracker steps alone, its updates through the frame's
    SharedUpdates and its particle estimate stepped with the others' after the frame: every number
    as its own step's, over a lossy link (a late message, a tracker with history) and a perfect one
    (the updates computed once for all three, the particle estimates one belief: the frames'
    corrected navigation solutions one object), with a maneuver gate low enough to reset rows."""
    computed, applied = [0], [0]
    update, shared_update = bias_estimate.estimated_rows_update, bias_estimate.SharedUpdates.update

    def counted(*args):
        computed[0] += 1
        return update(*args)

    def counted_shared(self, *args):
        applied[0] += 1
        return shared_update(self, *args)

    monkeypatch.setattr(bias_estimate, "estimated_rows_update", counted)  # (the trackers alone: fusion's own)
    monkeypatch.setattr(bias_estimate.SharedUpdates, "update", counted_shared)
    shared_beliefs, copies = _count_belief_sharing(monkeypatch)
    s, cues, frames = team3_frames
    options = {**make_aircraft_policy("team-holdall+lookahead2+soft5+pest+bias", team_planning_contexts(s), 0)
               .tracker_options, "particle_estimate_after_s": 0.5}
    assert options["estimate_gps_bias"] and options["particle_estimate_count"]
    if gate is not None:
        options = {**options, "maneuver_nis_gate": gate}
    links = _links(frames, lossy, np.random.default_rng(5))
    alone = _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links, history, stacks=False)
    assert all(tk.bias is not None for tk in alone)
    for tk in alone:  # the particle estimate (stepped with the others' after the frame) is published
        assert tk.bank.keeps_estimate and not np.array_equal(tk.bank.arrays().x, tk.bank.x)
    assert gate is None or all(tk.bank.maneuvers > 5 for tk in alone)
    assert 0 < computed[0] < applied[0] if not lossy else 0 < computed[0] <= applied[0]
    if not lossy:  # every tracker the same estimates and biases: each update computed once, the beliefs one
        assert 3 * computed[0] == applied[0]
        assert shared_beliefs[0] == 2 * len(frames) and copies[0] == 0
    else:  # shared while the link delivered alike, then parted (own copies)
        assert 0 < shared_beliefs[0] < 2 * len(frames) and copies[0] > 0


def test_step_team_carries_the_other_biases_through_gate_resets(team3_frames):
    """A maneuver gate low enough to reset often: a reset row's velocity rows of every other
    bias's cross covariance are zeroed before the update's gain carries them."""
    s, cues, frames = team3_frames
    options = {**make_aircraft_policy("team-holdall", team_planning_contexts(s), 0).tracker_options,
               "maneuver_nis_gate": 1.0}
    alone = _assert_step_team_is_every_trackers_own_step(
        s, cues, frames, options, lambda f, meas: [[m for m in meas if m.sender != k] for k in range(3)])
    assert all(tk.bank.maneuvers > 0 for tk in alone) and all(len(tk.cross_bias) == 2 for tk in alone)


def test_step_team_applies_a_measurement_of_unknown_ids_as_each_tracker(team3_frames):
    """Tracker k hears aircraft k+1 and, of aircraft k+2, a measurement whose ids the bank does not
    hold (it selects no row: rejected, and k+2's cross covariance starts at zero)."""
    s, cues, frames = team3_frames
    options = make_aircraft_policy("method2", team_planning_contexts(s), 0).tracker_options

    def foreign(m):
        return dataclasses.replace(m, detections=dataclasses.replace(m.detections, ids=m.detections.ids + 1000))

    def links(f, meas):
        return [[meas[(k + 1) % 3], foreign(meas[(k + 2) % 3])] for k in range(3)]

    alone = _assert_step_team_is_every_trackers_own_step(s, cues, frames, options, links)
    assert all(tk.bank.rejected > 0 and len(tk.cross_bias) == 2 for tk in alone)
    assert all(not tk.cross_bias[(k + 2) % 3].any() for k, tk in enumerate(alone))


@pytest.mark.parametrize("options", [None, NEGATIVE_INFO, ESTIMATED_BIAS],
                         ids=["consider", "consider+neginfo", "estimated-bias"])
def test_late_measurements_equal_the_in_sequence_filter(team2_frames, options):
    """A late frame is re-run with its misses (the negative information) as on time, and with
    the biases estimated, with the biases as they were in its frame."""
    s, cues, frames = team2_frames
    lat = 3
    navs0 = frames[0][1]
    late = TeamTracker(_bank(s, cues, navs0[0], 0, options), 0, history_frames=lat)
    ref = TeamTracker(_bank(s, cues, navs0[0], 0, options), 0)
    last = len(frames) - 1
    for f, (meas, navs) in enumerate(frames):
        heard_late = [frames[f - lat][0][1]] if f >= lat else []
        out_late = late.step(f, navs[0], meas[0], heard_late)
        # the reference hears the other aircraft at once, except what the late one cannot have yet
        out_ref = ref.step(f, navs[0], meas[0], [meas[1]] if f <= last - lat else [])
    np.testing.assert_allclose(out_late.x, out_ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(out_late.P, out_ref.P, rtol=0, atol=1e-9)
    assert late.stale == 0
    assert late.bank.misses == ref.bank.misses and (late.bank.misses > 20) == (options == NEGATIVE_INFO)
    if options == ESTIMATED_BIAS:
        assert late.bias is not None and ref.bias is not None
        np.testing.assert_allclose(late.bias.mean, ref.bias.mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(late.bias.cov, ref.bias.cov, rtol=0, atol=1e-9)
    # the replayed frames themselves (the range rows too) are the frames of a tracker that had
    # every measurement on time: each replayed frame ends re-anchored on the own aircraft
    on_time = TeamTracker(_bank(s, cues, navs0[0], 0, options), 0, history_frames=lat)
    late = TeamTracker(_bank(s, cues, navs0[0], 0, options), 0, history_frames=lat)
    for f, (meas, navs) in enumerate(frames[:40]):
        on_time.step(f, navs[0], meas[0], [meas[1]])
        late.step(f, navs[0], meas[0], [frames[f - lat][0][1]] if f >= lat else [])
        if f >= 2 * lat:  # every frame of the history has had its late measurement
            e_late, e_on = late._history[0], on_time._history[0]
            assert e_late.frame == e_on.frame
            np.testing.assert_allclose(e_late.state.x, e_on.state.x, rtol=0, atol=1e-9)
            np.testing.assert_allclose(e_late.state.P, e_on.state.P, rtol=0, atol=1e-6)
    # the late tracker without history would have dropped every remote measurement
    stale = TeamTracker(_bank(s, cues, navs0[0], 0, options), 0)
    for f, (meas, navs) in enumerate(frames[:10]):
        stale.step(f, navs[0], meas[0], [frames[f - lat][0][1]] if f >= lat else [])
    assert stale.stale == 10 - lat


def test_one_aircraft_team_loop_is_the_one_uav_pipeline():
    s = load_scenario("paper").with_duration(15.0)
    for planner in ("method2", "holdall-v3", "holdall"):
        one = run_pipeline(s, 4, planner)
        team = run_team_pipeline(s, 4, planner)
        assert team.overall() == one.overall()
        assert team.per_target() == one.per_target()


def test_a_team_takes_the_trackers_negative_information_at_each_aircrafts_camera_range():
    """Every aircraft's tracker applies it, each sender's frames at the sender's camera range (a
    team whose ranges differ runs; test_negative_info.py has the hand-built case)."""
    s = load_scenario("team2").with_duration(3.0)
    ctxs = team_planning_contexts(s)
    for name, base in (("team-holdall+neginfo1", "team-holdall"),
                       ("team-holdall+lookahead2+soft5+neginfo1", "team-holdall+lookahead2+soft5")):
        pol, ref = make_aircraft_policy(name, ctxs, 1), make_aircraft_policy(base, ctxs, 1)
        assert pol.name == name and pol.tracker_options == {**ref.tracker_options, "negative_info_p_detect": 0.1,
                                                            "negative_info_fov_scale": 0.8}
    for planner in ("holdall", "team-holdall+neginfo1"):
        r = run_team_pipeline(s, 1, planner)
        assert r.frames == 30 and len(r.per_uav) == 2
    a1 = s.aircraft[1]
    far = dataclasses.replace(s, uavs=(s.aircraft[0], dataclasses.replace(a1, camera=dataclasses.replace(
        a1.camera, range_m=300.0))))
    same = run_team_pipeline(s, 1, "holdall").overall()
    other = run_team_pipeline(far, 1, "holdall").overall()
    assert all(math.isfinite(v) for v in other.values()) and set(other) == set(same)  # it runs


def test_adding_an_aircraft_leaves_the_targets_motion_alone():
    s = load_scenario("team3").with_duration(5.0)
    runs = [run_team_pipeline(first_aircraft(s, n), 7, "method2", record=True) for n in (1, 2, 3)]
    truth = [r.history.p_true_ne_m for r in runs]
    np.testing.assert_array_equal(truth[0], truth[1])
    np.testing.assert_array_equal(truth[0], truth[2])
    assert [len(r.per_uav) for r in runs] == [1, 2, 3]
    with pytest.raises(ScenarioError):
        first_aircraft(s, 4)


def test_full_comms_trackers_agree_and_a_deaf_aircraft_tracks_alone():
    s = load_scenario("team2").with_duration(20.0)
    full = run_team_pipeline(s, 1, "team", record=True)
    a, b = (r.history.x_est[:, :, :4] for r in full.per_uav)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    deaf = run_team_pipeline(dataclasses.replace(s, comms=CommsConfig(drop_probability=1.0)), 1, "team", record=True)
    assert deaf.comms["delivered"] == 0 and deaf.comms["dropped"] > 0
    for r in deaf.per_uav:
        assert r.sums.detected.sum() > 0
        assert np.isfinite(r.history.x_est).all()
    a, b = (r.history.x_est[:, :, :2] for r in deaf.per_uav)
    assert np.abs(a - b).max() > 1.0  # each tracks with its own camera only


def test_team_policies_registered_and_holdall_flies_any_team():
    assert {"team", "team-maneuver", "team-holdall"} <= set(team_policy_names()) <= set(policy_names())
    ctxs = team_planning_contexts(load_scenario("team3"))
    pols = [make_aircraft_policy("holdall", ctxs, k) for k in range(3)]
    assert all(isinstance(p, SoloAircraft) and p.index == k for k, p in enumerate(pols))
    assert pols[0].tracker_options  # holdall's tracker options reach each aircraft's tracker
    s = load_scenario("team3").with_duration(3.0)
    for planner in ("holdall", "team-maneuver", "team-holdall"):
        r = run_team_pipeline(s, 2, planner)
        assert r.frames == 30 and len(r.per_uav) == 3


def test_team_holdall_divides_the_targets():
    from uav_planner.team_policies import TeamHoldAll

    s = load_scenario("team3").with_duration(5.0)
    ctxs = team_planning_contexts(s)
    pols = [make_aircraft_policy("team-holdall", ctxs, k) for k in range(3)]
    assert all(isinstance(p, TeamHoldAll) for p in pols)
    assert pols[1].tracker_options == make_aircraft_policy("holdall-v3", ctxs, 1).tracker_options
    r = run_team_pipeline(s, 3, "team-holdall", record=True)
    # every aircraft has looked at its own part of the block: their points of interest differ
    pois = np.stack([u.history.poi_ned_m[-1, :2] for u in r.per_uav])
    assert np.min([np.linalg.norm(pois[i] - pois[j]) for i in range(3) for j in range(i)]) > 1.0


def test_experiment_puts_team_sizes_side_by_side(tmp_path):
    from uav_geoloc_sim.experiment import (
        ExperimentConfig,
        ExperimentError,
        run_experiment,
        validate,
    )
    from uav_geoloc_sim.runs import split_label

    cfg = ExperimentConfig(scenario="team2", runs=2, duration_s=3.0, planners=("team", "method2"), workers=1,
                           oracle=False, uavs=(1, 2))
    res = run_experiment(cfg, tmp_path, progress=False)
    assert list(res.summary["planners"]) == ["team@1", "method2@1", "team@2", "method2@2"]
    assert res.summary["identical_target_motion"]
    assert (tmp_path / "fig_team.png").exists()
    assert split_label("team-maneuver@3") == ("team-maneuver", 3) and split_label("holdall") == ("holdall", None)
    with pytest.raises(ExperimentError):
        validate(dataclasses.replace(cfg, uavs=(3,)))


def test_error_budget_counts_a_target_in_reach_of_any_aircraft():
    from uav_geoloc_sim.budget import error_budget

    s = load_scenario("team2").with_duration(5.0)
    r = run_team_pipeline(s, 1, "holdall", record=True)
    h = r.history
    team_ne = np.stack([u.history.uav_ned_m[:, :2] for u in r.per_uav], axis=1)
    alone = error_budget([h], 1e9, s.dt_s, [team_ne[:, :1]])
    assert alone == error_budget([h], 1e9, s.dt_s)  # uav0 is the record's own aircraft
    one = error_budget([h], 200.0, s.dt_s, [team_ne[:, :1]])
    both = error_budget([h], 200.0, s.dt_s, [team_ne])
    assert both.out_of_reach_frames < one.out_of_reach_frames


def test_a_lossy_late_link_runs_and_counts():
    s = load_scenario("team3").with_duration(4.0)
    lossy = dataclasses.replace(s, comms=CommsConfig(drop_probability=0.5, latency_frames=3, range_m=300.0))
    r = run_team_pipeline(lossy, 5, "team-holdall", record=True)
    c = r.comms
    in_flight = c["sent"] - c["delivered"] - c["dropped"] - c["out_of_range"]
    assert 0 < in_flight <= 3 * 3 * 6  # at most the last 3 frames: 3 kinds x 6 ordered pairs
    assert c["stale"] == 0 and c["dropped"] > 0
    assert all(np.isfinite(u.history.x_est).all() for u in r.per_uav)
    assert set(r.to_json_dict()) >= {"per_uav", "comms", "overall"}
