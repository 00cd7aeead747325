"""The one record and the one scorer: hand-computed scores, ids from the wire never trusted."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_geoloc_sim import budget, scoring, team_scoring
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import TargetTruth, TrackArrays


def _x(est_ne: np.ndarray) -> np.ndarray:
    x = np.zeros((est_ne.shape[0], 5))
    x[:, :2] = est_ne
    return x


def _add(b: scoring.RecordBuilder, ids, est_ne, true_ne, det_ids, **kw) -> bool:
    ids = np.asarray(ids)
    return b.add_frame(0.0, track_ids=ids, x=_x(np.asarray(est_ne, dtype=float)), target_ids=ids,
                       p_true_ne_m=np.asarray(true_ne, dtype=float), detection_ids=np.asarray(det_ids), **kw)


def test_scores_of_two_hand_computed_frames():
    """Errors (3, 4) and (12, 16) m for target 0, (0, 20) and (0, 0) m for target 1."""
    b = scoring.RecordBuilder([0, 1], 0.1)
    truth = np.zeros((2, 2))
    assert _add(b, [0, 1], [[3.0, 4.0], [0.0, 20.0]], truth, [0])
    assert _add(b, [0, 1], [[-12.0, 16.0], [0.0, 0.0]], truth, [])
    r = b.record()
    pt = scoring.per_target(r)
    assert pt[0] == {"id": 0, "mean_abs_error_north_m": 7.5, "mean_abs_error_east_m": 10.0,
                     "rmse_m": pytest.approx(math.sqrt((25 + 400) / 2)), "frames_detected": 1}
    assert pt[1]["mean_abs_error_east_m"] == 10.0 and pt[1]["rmse_m"] == pytest.approx(math.sqrt(200))
    o = scoring.overall(r)
    assert o["mean_abs_error_north_m"] == pytest.approx(15 / 4)
    assert o["rmse_m"] == pytest.approx(math.sqrt((25 + 400 + 400 + 0) / 4))
    # held: strictly under HELD_RADIUS_M; 20 m exactly (both targets once) is not held
    assert scoring.HELD_RADIUS_M == 20.0
    np.testing.assert_array_equal(scoring.held_fraction_per_target(r), [0.5, 0.5])
    assert scoring.held_fraction(r) == 0.5
    np.testing.assert_allclose(scoring.longest_unseen_s(r), [0.1, 0.2])
    rows = scoring.result_rows(r, "p", 3, 7)
    assert [(row["planner"], row["run"], row["seed"], row["target_id"]) for row in rows] == [("p", 3, 7, 0),
                                                                                               ("p", 3, 7, 1)]


def test_longest_unseen_counts_stretches_at_both_ends():
    det = np.zeros((10, 3), dtype=bool)
    det[[2, 3, 8], 0] = True   # unseen 0-1 (2), 4-7 (4), 9 (1) -> 4 frames
    det[:, 1] = True           # always seen -> 0
    # column 2 never seen -> 10 frames
    zeros = np.zeros((10, 3, 2))
    r = scoring.record_from_arrays([0, 1, 2], zeros, zeros, det, 0.5)
    assert scoring.longest_unseen_s(r) == pytest.approx([2.0, 0.0, 5.0])
    np.testing.assert_allclose(budget.time_unseen_s(det, 0.5).max(axis=0), [2.0, 0.0, 5.0])


def test_time_unseen_counts_since_the_start_when_never_seen():
    det = np.array([[False, True], [True, False], [False, False], [False, True]])
    np.testing.assert_allclose(budget.time_unseen_s(det, 0.1), [[0.1, 0.0], [0.0, 0.1], [0.1, 0.2], [0.2, 0.0]])


@pytest.mark.parametrize("known", [[0, 1, 2], [3, 7, 11]])
@pytest.mark.parametrize("bad", [-1, 99, 5, 2**40])
def test_a_detection_id_outside_the_known_targets_is_dropped_and_counted(known, bad):
    """Never an IndexError, never a wrap to the last target (id -1 was ``detected[-1]``)."""
    b = scoring.RecordBuilder(known, 0.1, keep=True)
    truth = np.zeros((3, 2))
    assert _add(b, known, truth, truth, [bad])
    assert _add(b, known, truth, truth, [bad, known[1], bad])
    r = b.record()
    assert r.dropped_detections == 3
    np.testing.assert_array_equal(r.detected, [[False, False, False], [False, True, False]])
    assert [p["frames_detected"] for p in scoring.per_target(r)] == [0, 1, 0]


def test_ids_are_mapped_not_assumed_in_order():
    known = np.array([3, 7, 11])
    est = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 3.0]])
    truth = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    a = scoring.RecordBuilder(known, 0.1)
    _add(a, known, est, truth, [7])
    b = scoring.RecordBuilder(known, 0.1)
    perm = [2, 0, 1]
    assert b.add_frame(0.0, track_ids=known[perm], x=_x(est[perm]), target_ids=known[::-1],
                       p_true_ne_m=truth[::-1], detection_ids=np.array([7]))
    assert scoring.per_target(a.record()) == scoring.per_target(b.record())


def test_a_frame_without_every_target_is_kept_but_not_scored():
    b = scoring.RecordBuilder([0, 1], 0.1, keep=True)
    truth = np.zeros((2, 2))
    assert _add(b, [0, 1], [[1.0, 0.0], [1.0, 0.0]], truth, [])
    assert not b.add_frame(0.1, track_ids=np.array([1, 5]), x=_x(np.ones((2, 2))), target_ids=np.array([0, 1]),
                           p_true_ne_m=truth, detection_ids=np.array([1]))
    r = b.record()
    assert r.frames == 1 and r.skipped_frames == 1
    np.testing.assert_array_equal(r.scored, [True, False])
    assert np.isnan(r.x_est[1, 0]).all() and r.x_est[1, 1, 0] == 1.0
    assert r.detected[1].tolist() == [False, True]
    assert scoring.overall(r)["mean_abs_error_north_m"] == 1.0
    assert r.sums.detected.tolist() == [0, 0]


def test_detections_count_only_in_usable_frames():
    b = scoring.RecordBuilder([0], 0.1)
    z = np.zeros((1, 2))
    _add(b, [0], z, z, [0], usable=False)
    _add(b, [0], z, z, [0], usable=True)
    r = b.record()
    assert r.sums.detected.tolist() == [1]
    np.testing.assert_allclose(scoring.longest_unseen_s(r), [0.1])


def test_add_decoded_takes_the_cores_frame_objects():
    ids = np.array([0, 1])
    tracks = TrackArrays(1.0, ids, _x(np.array([[1.0, 2.0], [3.0, 4.0]])), np.tile(np.eye(5), (2, 1, 1)),
                         np.full(2, -np.inf))
    targets = TargetTruth(1.0, ids, np.zeros((2, 2)), np.zeros((2, 2)))
    b = scoring.RecordBuilder(ids, 0.1, keep=True)
    assert b.add_decoded(1.0, tracks, targets, np.array([1, -1]), uav_ned_m=[0.0, 0.0, -100.0])
    r = b.record()
    assert r.dropped_detections == 1
    np.testing.assert_array_equal(r.P_diag, np.ones((1, 2, 5)))
    np.testing.assert_array_equal(r.uav_ned_m, [[0.0, 0.0, -100.0]])
    assert np.isnan(r.goal_ned_m).all()


def test_duplicate_known_ids_are_refused():
    with pytest.raises(ValueError, match="unique"):
        scoring.RecordBuilder([1, 1], 0.1)


def test_the_pipeline_and_the_array_route_score_to_the_same_bits():
    """The pipeline's record, re-scored from its arrays, gives identical rows (same function)."""
    s = load_scenario("paper")
    r = run_pipeline(s, seed=3, planner="baseline", duration_s=20.0, record=True)
    h = r.history
    assert h is not None and h.kept and h.scored.all() and h.dropped_detections == 0
    again = scoring.record_from_arrays(h.ids, h.x_est[:, :, :2], h.p_true_ne_m, h.detected, s.dt_s)
    assert scoring.result_rows(again, "baseline", 0, 3) == scoring.result_rows(h, "baseline", 0, 3)
    assert r.per_target() == scoring.per_target(again)
    assert r.overall() == scoring.overall(again)
    unrecorded = run_pipeline(s, seed=3, planner="baseline", duration_s=20.0)
    assert unrecorded.history is None and unrecorded.per_target() == r.per_target()


def test_the_error_budget_needs_kept_arrays_and_skips_unscored_frames():
    b = scoring.RecordBuilder([0], 0.1)
    z = np.zeros((1, 2))
    _add(b, [0], z, z, [])
    with pytest.raises(ValueError, match="keep=True"):
        budget.error_budget([b.record()], 100.0, 0.1)
    k = scoring.RecordBuilder([0], 0.1, keep=True)
    _add(k, [0], [[3.0, 4.0]], z, [0], uav_ned_m=[0.0, 0.0, -100.0])
    k.add_frame(0.1, track_ids=np.zeros(0, dtype=np.int64), x=np.zeros((0, 5)), target_ids=[0], p_true_ne_m=z,
                detection_ids=[])
    eb = budget.error_budget([k.record()], 100.0, 0.1)
    assert eb.mean_error_m == 5.0 and eb.detected_frames == 1.0 and eb.never_seen_targets == 0.0


def test_values_that_do_not_match_their_ids_are_refused():
    b = scoring.RecordBuilder([0, 1], 0.1)
    with pytest.raises(ValueError, match="shape"):
        b.add_frame(0.0, track_ids=[0, 1], x=np.zeros((3, 5)), target_ids=[0, 1], p_true_ne_m=np.zeros((2, 2)),
                    detection_ids=[])


# --------------------------------------------------------------------------- NEES and blind frames

def test_position_nees_of_hand_computed_errors():
    d = np.array([[3.0, 4.0], [1.0, 0.0], [1.0, 1.0]])
    P = np.array([np.diag([9.0, 16.0]), np.diag([0.25, 1.0]), [[2.0, 1.0], [1.0, 2.0]]])
    # (1 + 1), 1 / 0.25, [1 1] inv([[2 1] [1 2]]) [1 1]^T = 2 / 3
    np.testing.assert_allclose(scoring.position_nees(d, P), [2.0, 4.0, 2.0 / 3.0])
    bad = scoring.position_nees(d[:1], np.zeros((1, 2, 2)))
    assert np.isnan(bad).all()  # not positive definite: left out, never a division by zero


def test_position_nees_is_the_formula_term_by_term_to_the_bit():
    """The written-out products (one for both squared terms) give the formula's numbers, stacked or not."""
    rng = np.random.default_rng(5)
    d = rng.normal(0.0, 10.0, (4, 6, 2))
    P = rng.normal(0.0, 5.0, (4, 6, 5, 5))[:, :, :2, :2]  # a view of a larger stack; some not positive definite
    a, b, c = P[..., 0, 0], 0.5 * (P[..., 0, 1] + P[..., 1, 0]), P[..., 1, 1]
    dn, de = d[..., 0], d[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        formula = np.where((a * c - b * b > 0.0) & (a > 0.0),
                           (c * dn * dn - 2.0 * b * dn * de + a * de * de) / (a * c - b * b), math.nan)
    np.testing.assert_array_equal(scoring.position_nees(d, P), formula)
    np.testing.assert_array_equal(scoring.position_nees(d[1], P[1]), formula[1])
    assert np.isnan(formula).any() and np.isfinite(formula).any()


def _P(var: float, n: int = 2) -> np.ndarray:
    P = np.zeros((n, 5, 5))
    P[:, [0, 1, 2, 3, 4], [0, 1, 2, 3, 4]] = var
    return P


def test_nees_sums_split_measured_tracks_from_all_and_blind_frames_count():
    """Frame period 0.5 s: a track is measured up to 2 frames after its detection."""
    b = scoring.RecordBuilder([0, 1], 0.5)
    truth = np.zeros((2, 2))
    est = np.array([[2.0, 0.0], [0.0, 4.0]])  # NEES 4/4 = 1 and 16/4 = 4 with P = 4 I
    frames = [([0], True), ([], True), ([], False), ([], True)]  # target 0 seen in frame 0 only
    for det, usable in frames:
        assert _add(b, [0, 1], est, truth, det, P=_P(4.0), usable=usable)
    s = b.record().sums
    assert s.measured_window_frames == 2 and s.blind_frames == 1
    np.testing.assert_allclose(s.nees_all, [4 * 1.0, 4 * 4.0])
    np.testing.assert_array_equal(s.nees_all_frames, [4, 4])
    np.testing.assert_array_equal(s.nees_measured_frames, [3, 0])  # frames 0-2; never detected: never
    np.testing.assert_allclose(s.nees_measured, [3.0, 0.0])
    row = scoring.run_row(b.record(), "p", 3, 7)
    assert row["blind_frames"] == 1 and row["frames"] == 4
    assert row["nees_pos_measured_sum"] == 3.0 and row["nees_pos_measured_frames"] == 3
    assert row["nees_pos_all_sum"] == 20.0 and row["nees_pos_all_frames"] == 8
    assert all(math.isnan(row[f"{o}_north_m"]) for o in scoring.ORACLE_NAMES)  # no oracle given


def test_frames_without_covariances_add_no_nees():
    b = scoring.RecordBuilder([0], 0.1)
    _add(b, [0], [[1.0, 1.0]], [[0.0, 0.0]], [0])
    s = b.record().sums
    assert s.nees_all_frames.sum() == 0 and s.nees_measured_frames.sum() == 0


def test_the_run_row_carries_every_run_column():
    from uav_geoloc_sim import report

    r = run_pipeline(load_scenario("paper"), 2, "baseline", duration_s=5.0, record=True, oracle=True)
    assert r.history is not None
    row = scoring.run_row(r.history, "baseline", 0, 2, r.oracles)
    assert tuple(row) == report.RUN_COLUMNS
    assert all(math.isfinite(v) for k, v in row.items() if k != "planner")
    assert row["nees_pos_all_frames"] == 5 * r.frames


def test_a_team_frame_takes_each_targets_most_certain_track_and_every_usable_cameras_detections():
    """Two aircraft, three targets: per target the track with the smaller horizontal trace; the
    detections of the aircraft whose gimbal is usable, unique and sorted."""
    ids = np.array([0, 1, 2], dtype=np.int64)

    def tracks(trace_ne: list[float], x_n: float, seen: list[float]) -> TrackArrays:
        P = np.zeros((3, 5, 5))
        P[:, 0, 0] = P[:, 1, 1] = np.asarray(trace_ne) / 2.0
        x = np.zeros((3, 5))
        x[:, 0] = x_n
        return TrackArrays(2.0, ids, x, P, np.asarray(seen))

    a, b = tracks([4.0, 10.0, 6.0], 1.0, [1.0, -math.inf, 0.5]), tracks([8.0, 2.0, 6.0], 2.0, [0.0, 1.5, 1.0])
    est, det, usable = team_scoring.team_frame([a, b], [np.array([2, 0]), np.array([1, 2, 1])], [True, True])
    np.testing.assert_array_equal(est.x[:, 0], [1.0, 2.0, 1.0])  # a tie goes to the first aircraft
    np.testing.assert_array_equal(est.P[:, 0, 0], [2.0, 1.0, 3.0])
    np.testing.assert_array_equal(est.last_seen_s, [1.0, 1.5, 1.0])
    assert det.tolist() == [0, 1, 2] and det.dtype == np.int64 and usable
    _, det, usable = team_scoring.team_frame([a, b], [np.array([2, 0]), np.array([1])], [False, True])
    assert det.tolist() == [1] and usable
    _, det, usable = team_scoring.team_frame([a, b], [np.array([2, 0]), np.array([1])], [False, False])
    assert det.size == 0 and det.dtype == np.int64 and not usable
    assert team_scoring.team_frame([a], [np.array([0])])[0] is a  # one aircraft: its own tracks
    with pytest.raises(ValueError):
        team_scoring.team_frame([a, b], [np.array([0])], [True, True])


def test_stacked_builders_equal_each_builders_own_frames():
    """Three records fed as one stack equal three fed one by one, to the bit (detections, unknown
    ids, a blind frame, an indefinite P, tracks out of the known order)."""
    rng = np.random.default_rng(3)
    ids = np.array([0, 1, 2])
    targets = TargetTruth(0.0, ids, np.zeros((3, 2)), np.zeros((3, 2)))
    alone = [scoring.RecordBuilder(ids, 0.1) for _ in range(3)]
    stacked = scoring.StackedBuilders([scoring.RecordBuilder(ids, 0.1) for _ in range(3)])
    for f in range(40):
        order = ids[::-1] if f == 7 else ids  # one frame out of the known order
        tracks = []
        for _ in range(3):
            P = np.tile(np.eye(5), (3, 1, 1)) * rng.uniform(1.0, 30.0, (3, 1, 1))
            if f == 5:
                P[1, 1, 1] = -1.0  # not positive definite: left out of the NEES sums
            tracks.append(TrackArrays(0.1 * f, order, _x(rng.normal(0.0, 25.0, (3, 2))), P, np.zeros(3)))
        det = [rng.choice([0, 1, 2, 7, -1], rng.integers(0, 3), replace=False) for _ in range(3)]
        usable = [bool(rng.random() < 0.8) for _ in range(3)]
        truth = TargetTruth(0.1 * f, ids, rng.normal(0.0, 50.0, (3, 2)), targets.v_ne_mps)
        for b, tr, d, u in zip(alone, tracks, det, usable):
            b.add_decoded(0.1 * f, tr, truth, d, u)
        stacked.add_decoded(0.1 * f, tracks, truth, det, usable, [None] * 3, [None] * 3, [None] * 3)
    for a, b in zip(alone, stacked.builders):
        ra, rb = a.record(), b.record()
        assert (ra.sums.frames, ra.sums.blind_frames, ra.dropped_detections, ra.skipped_frames) == \
            (rb.sums.frames, rb.sums.blind_frames, rb.dropped_detections, rb.skipped_frames)
        for name in scoring._SUM_ARRAYS:
            np.testing.assert_array_equal(getattr(ra.sums, name), getattr(rb.sums, name))
    assert sum(a.record().dropped_detections for a in alone) > 0 and alone[0].sums.detected.sum() > 0
