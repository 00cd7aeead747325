"""Every aircraft's tracker of a team in one process, stepped as one stack.

**A team in one process.**  :func:`step_team` steps every aircraft's tracker of a frame and
applies a measurement that several of them got (with a perfect link, every aircraft's) to all of
them in one stacked update (:func:`_step_stack`), with a fraction of numpy's per-call cost.  A
tracker node runs :meth:`TeamTracker.step`, the in-process pipeline :func:`step_team`: separate
code that computes every row with the same operations in the same order, so a row's numbers do
not depend on the rows stacked with it (the sums ``np.einsum`` would add in another order for
one row than for several are written by components, :func:`uav_tracker.consider.bilinear_form`);
test/test_team_pipeline.py keeps the two equal to the bit on several link draws.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import (
    LR,
    STATE_DIM,
    VE,
    VN,
    XE,
    XN,
    NavState,
    TrackArrays,
    ids_key,
)
from uav_tracker.bias_estimate import SharedUpdates
from uav_tracker.consider import (
    KIN,
    predict_cross,
    range_from_geometry,
)
from uav_tracker.ekf import (
    consider_rows_update,
    consider_rows_update_at,
    predict_rows,
)
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.fusion import Measurement, TeamTracker
from uav_tracker.measurement import attitude_covariance, euler_error_axes
from uav_tracker.particles import EstimateFrame, MomentsMemo, step_estimates

FloatArray = NDArray[np.float64]


def step_team(trackers: Sequence[TeamTracker], frame: int, navs: Sequence[NavState],
              own: Sequence[Measurement | None], heard: Sequence[Iterable[Measurement]]) -> list[TrackArrays]:
    """Every aircraft's :meth:`TeamTracker.step` of one frame, each measurement applied to all its receivers at once.

    The same numbers as ``[t.step(frame, navs[k], own[k], heard[k]) for k, t in ...]``: the
    trackers are independent and each applies its measurements in its own order; the trackers
    whose banks hold the same ids, noise model, focal length and time are stepped as one stack
    (:func:`_step_stack`: one prediction, each measurement one update of all its receivers, one
    re-anchoring; with the negative information, each measurement's misses after its update,
    tracker by tracker on its rows of the stack; with the particle estimate, then every tracker's
    estimate at once, :func:`~uav_tracker.particles.step_estimates`).  The trackers that may not
    stack (without the consider bias, of one aircraft, keeping a history (the link's latency) or
    estimating the biases, ``EkfConfig.estimate_gps_bias``) run their own :meth:`TeamTracker.step`
    with one :class:`~uav_tracker.bias_estimate.SharedUpdates` of the call (an estimated update
    whose inputs are the same as an earlier one's is computed once), their particle estimates'
    steps put off and then run at once.  A group of one tracker or of empty banks runs its own
    :meth:`TeamTracker.step` too, alone: nothing shared, nothing put off.

    Args:
        trackers: the team's trackers.
        frame, navs, own, heard: per tracker, the arguments of :meth:`TeamTracker.step`.

    Returns:
        Every tracker's tracks after the frame, in the order of ``trackers``.
    """
    out: list[TrackArrays | None] = [None] * len(trackers)
    # (kind, bank time, nav time) -> the trackers of the group, in order; a list searched by
    # equality, not a dict: a tuple's == takes its identical members (every bank's one config)
    # as equal without the frozen config's hash of every field, which a dict would take each frame
    stacked: list[tuple[tuple[object, float, float], list[int]]] = []
    shared = SharedUpdates()  # the estimated updates of the frame, for the trackers that apply them alike
    alone: list[int] = []  # the trackers stepped alone whose particle estimates' steps wait in `waiting`
    waiting: list[EstimateFrame] = []
    for k, t in enumerate(trackers):
        if t.stackable():
            b = t.bank
            key = ((b.cfg, b.focal_px, ids_key(b.ids)), b.t_s, navs[k].t_s)
            for group_key, ks in stacked:
                if group_key == key:
                    ks.append(k)
                    break
            else:
                stacked.append((key, [k]))
        else:
            waits = len(waiting)
            out[k] = t.step(frame, navs[k], own[k], heard[k], shared, waiting)
            if len(waiting) > waits:
                alone.append(k)
    if waiting:  # their particle estimates at once, then their tracks with them (as their own steps)
        step_estimates(waiting)
        taken: MomentsMemo = {}  # a shared belief's moments, taken once
        for k in alone:
            published = out[k]
            assert published is not None  # (set above)
            trackers[k].bank.publish_estimate(published.x, published.P, taken)
    for (_, _, t_s), ks in stacked:
        group = [trackers[k] for k in ks]
        if len(group) == 1 or group[0].bank.ids.shape[0] == 0:  # nothing to stack
            for k in ks:
                out[k] = trackers[k].step(frame, navs[k], own[k], heard[k])
            continue
        # the frame's measurements: each with the trackers (positions in the group) that apply it
        by_key: dict[tuple[int, int, int], tuple[Measurement, list[int]]] = {}
        nows: list[list[Measurement]] = []  # each tracker's measurements of the frame (for the particle estimate)
        for i, k in enumerate(ks):
            t = group[i]
            mine = own[k]
            now: list[Measurement] = [] if mine is None else [mine]
            for h in heard[k]:
                if h.frame == frame:
                    now.append(h)
                elif h.frame < frame:
                    t.stale += 1
            nows.append(now)
            seen: dict[int, int] = {}
            misses = t.bank.applies_misses
            for m in sorted(now, key=lambda m: m.sender):
                if not m.gimbal.usable or not (m.detections.ids.shape[0] or misses):
                    continue  # the bank would change nothing
                occurrence = seen.get(m.sender, 0)
                seen[m.sender] = occurrence + 1
                by_key.setdefault((m.sender, occurrence, id(m)), (m, []))[1].append(i)
        order = [by_key[key] for key in sorted(by_key)]
        before = [t.bank.last_seen_s.copy() if t.steps_estimate else None for t in group]
        estimates: list[EstimateFrame] = []
        for i, (k, tracks) in enumerate(zip(ks, _step_stack(group, t_s, [navs[k] for k in ks], order))):
            out[k] = tracks
            seen_before = before[i]
            if seen_before is not None:  # the particle estimate, as TeamTracker.step: over the frame's cameras
                step = group[i].estimate_frame(seen_before, nows[i])
                assert step is not None  # (steps_estimate: the bank keeps one)
                estimates.append(step)
        if estimates:  # every tracker's at once, then their tracks (the stack's copies) with it
            step_estimates(estimates)
            moments: MomentsMemo = {}  # a shared belief's, taken once
            for i, k in enumerate(ks):
                published = out[k]
                assert published is not None  # (set above for every k of the group)
                if before[i] is not None:
                    group[i].bank.publish_estimate(published.x, published.P, moments)
    return [tr for tr in out if tr is not None]


def _step_stack(group: Sequence[TeamTracker], t_s: float, navs: Sequence[NavState],
                order: Sequence[tuple[Measurement, list[int]]]) -> list[TrackArrays]:
    """One frame of team trackers whose banks share ids, noise model, focal length and time, as one stack.

    The steps of :meth:`TeamTracker.step` (the prediction, :meth:`TeamTracker._apply_consider` of
    each measurement in ``order`` by the trackers it names and, with the negative information,
    its misses by each of them (:meth:`~uav_tracker.track_bank.TrackBank.miss_update_on` on the
    tracker's rows and cross covariances in its bank's order), the re-anchoring on the own
    aircraft) on the trackers' rows stacked:
    states, covariances and times (T n rows), and every cross covariance with every aircraft's
    bias in one array ``B`` (T, A, n, 5, 3), ``B[i, a]`` tracker i's with aircraft a's bias (its
    bank's ``P_xb`` at its own index; zeros where it has not heard a).  Every step is row by row,
    so stacking changes no number.  The banks and ``cross_bias`` then hold views of the stack.

    Args:
        group: the trackers (at least one track each).
        t_s: the frame time.
        navs: each tracker's navigation solution of the frame.
        order: the frame's measurements in the order applied, each with the positions in
            ``group`` of the trackers that apply it.

    Returns:
        Each tracker's tracks after the frame.
    """
    T = len(group)
    b0 = group[0].bank
    cfg, n = b0.cfg, b0.ids.shape[0]
    own_of = [t.uav_index for t in group]
    heard = [list(t.cross_bias) for t in group]  # in the order first heard, as cross_bias keeps them
    A = 1 + max(own_of + [a for h in heard for a in h] + [m.sender for m, _ in order])
    kept = _kept_stack(group, A)
    if kept is not None:  # the banks still hold the views of the last frame's stack: it is their stack
        x, P, seen_s, B = kept.x, kept.P, kept.seen_s, kept.B
    else:
        zeros = np.zeros((n, STATE_DIM, 3))
        blocks: list[FloatArray] = []
        for t in group:
            assert t.bank.P_xb is not None  # a stacking tracker has the consider bias
            blocks += [t.bank.P_xb if a == t.uav_index else t.cross_bias.get(a, zeros) for a in range(A)]
        B = np.stack(blocks).reshape(T, A, n, STATE_DIM, 3)
        x = np.concatenate([t.bank.x for t in group])
        P = np.concatenate([t.bank.P for t in group])
        seen_s = np.concatenate([t.bank.last_seen_s for t in group])
    own_idx = _own_index(own_of)  # B[own_idx]: every tracker's block of its own aircraft's bias
    dt = t_s - b0.t_s
    p = np.repeat(np.array([nav.p_ned_m for nav in navs], dtype=float), n, axis=0)  # read only
    if dt > 0.0:
        v0 = x[:, VN:VE + 1]  # (predict_rows changes no input)
        # a team's tracker derives L after the frame's updates (so the UAV's velocity, Eq. (11)'s
        # range rate, is not read: p stands in for it)
        x, P, P_own = predict_rows(cfg, b0._Q, x, P, B[own_idx].reshape(T * n, STATE_DIM, 3), seen_s, t_s, dt,
                                   p, p, derive_range=False)
        assert P_own is not None
        B[own_idx] = P_own.reshape(T, n, STATE_DIM, 3)
        pt, pa = _pairs(heard)
        if pt.shape[0]:  # every other bias's cross covariance, as TeamTracker._predict_cross
            G = predict_cross(B[pt, pa].reshape(-1, STATE_DIM, 3), dt, cfg.gps_bias_decay(dt))
            G = G.reshape(pt.shape[0], n, STATE_DIM, 3)
            if cfg.unseen_velocity_decay_s is not None:
                unseen = (t_s - seen_s > cfg.unseen_decay_after_s).reshape(T, n)[pt]
                if unseen.any():  # every row by its factor (1 for the seen: no bit changes), as predict_rows
                    rho = np.where(unseen, math.exp(-dt / cfg.unseen_velocity_decay_s), 1.0)
                    G[:, :, VN:VE + 1] *= rho[:, :, None, None]
            flipped = (v0 * x[:, VN:VE + 1] < 0.0).reshape(T, n, 2)[pt]
            if flipped.any():
                G[:, :, VN:VE + 1, :] *= np.where(flipped, -1.0, 1.0)[..., None]
            B[pt, pa] = G
    x3 = x.reshape(T, n, STATE_DIM)
    P3 = P.reshape(T, n, STATE_DIM, STATE_DIM)
    seen3 = seen_s.reshape(T, n)
    pending: list[_Pending] = []  # measurements on disjoint rows: one update for all of them
    taken: set[int] = set()
    misses = b0.applies_misses
    heard_before = sum(len(h) for h in heard)
    for m, receivers in order:
        j = m.sender
        rows, los, rejected = b0.select(m.detections, m.nav, m.gimbal, m.los_ned(b0.focal_px))
        detected = m.detections.ids.shape[0] > 0  # (without detections: only its misses)
        for i in receivers:
            group[i].bank.rejected += rejected
            if detected and j != own_of[i] and j not in heard[i]:
                heard[i].append(j)  # its cross covariance starts at zero (B's zeros)
        if rows.shape[0]:
            rows_list = rows.tolist()
            row_set = set(rows_list)
            if not taken.isdisjoint(row_set):  # a row the pending ones update: they go first
                _apply_pending(cfg, pending, x3, P3, B, seen3, group)
                pending, taken = [], set()
            # the other biases whose cross covariance the update carries: those heard by now
            slots = [(q_i, i, a) for q_i, i in enumerate(receivers) for a in [own_of[i]] + heard[i] if a != j]
            pending.append(_Pending(m, receivers, rows, los, slots, rows_list))
            taken |= row_set
        if misses:  # after the measurement's update, before the next one's: each receiver's rows as its bank
            _apply_pending(cfg, pending, x3, P3, B, seen3, group)
            pending, taken = [], set()
            for i in receivers:
                group[i].bank.miss_update_on(x3[i], P3[i], [B[i, a] for a in [own_of[i]] + heard[i]], m.detections,
                                             m.nav, m.gimbal, range_m=group[i].camera_range_of(j))
    _apply_pending(cfg, pending, x3, P3, B, seen3, group)
    # the tracks' L from the own aircraft, and every other bias's L row (as _anchor_own)
    P_own = B[own_idx].reshape(T * n, STATE_DIM, 3)
    u, _ = range_from_geometry(x, P, P_own, p, cfg.gps_bias_cov)
    B[own_idx] = P_own.reshape(T, n, STATE_DIM, 3)
    if not dt > 0.0 or sum(len(h) for h in heard) != heard_before:  # (heard only grows; the complement of the prediction's test)
        pt, pa = _pairs(heard)
    if pt.shape[0]:
        G = B[pt, pa]
        u3 = u.reshape(T, n, 3)[pt]
        B[pt, pa, :, LR] = u3[..., 0:1] * G[:, :, XN] + u3[..., 1:2] * G[:, :, XE]
    xc, Pc, seen_c = x.copy(), P.copy(), seen_s.copy()
    out = []
    stack = KeptStack(tuple(group), A, x, P, seen_s, B)
    for i, t in enumerate(group):
        k_i = slice(i * n, (i + 1) * n)
        b = t.bank
        b.x, b.P, b.P_xb, b.last_seen_s = x[k_i], P[k_i], B[i, own_of[i]], seen_s[k_i]
        if dt > 0.0:
            b.t_s = float(t_s)
        for a in heard[i]:
            t.cross_bias[a] = B[i, a]
        stack.views.append((b.x, b.P, b.P_xb, b.last_seen_s, dict(t.cross_bias)))
        t.stack_cache = stack
        out.append(TrackArrays(b.t_s, b.ids.copy(), xc[k_i], Pc[k_i], seen_c[k_i]))
    return out


@dataclass
class KeptStack:
    """The stack :func:`_step_stack` left its group's banks holding views of, and those views."""

    group: tuple[TeamTracker, ...]
    A: int
    x: FloatArray
    P: FloatArray
    seen_s: FloatArray
    B: FloatArray
    views: list[tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, dict[int, FloatArray]]] = field(
        default_factory=list)


def _kept_stack(group: Sequence[TeamTracker], A: int) -> KeptStack | None:
    """The last frame's stack of ``group`` when every bank and cross covariance is still its view.

    The stack is then what stacking the banks afresh would give (the same memory): the blocks of
    aircraft not heard are still zeros, since :func:`_step_stack` writes only the own and heard ones.
    """
    kept = group[0].stack_cache
    if kept is None or kept.A != A or kept.group != tuple(group):
        return None
    for t, (x, P, P_xb, seen, cross) in zip(group, kept.views):
        b = t.bank
        if (b.x is not x or b.P is not P or b.P_xb is not P_xb or b.last_seen_s is not seen
                or t.cross_bias.keys() != cross.keys()
                or any(t.cross_bias[a] is not C for a, C in cross.items())):
            return None
    return kept


@dataclass(frozen=True)
class _Pending:
    """A measurement :func:`_step_stack` applies: its receivers (group positions), rows (an
    array and the same as a list, which the index of :func:`_apply_pending` is built from), lines
    of sight, and the ``(receiver position, tracker, aircraft)`` of every other bias it carries."""

    m: Measurement
    receivers: list[int]
    rows: NDArray[np.int64]
    los: FloatArray
    slots: list[tuple[int, int, int]]
    rows_list: list[int]


def _apply_pending(cfg: EkfConfig, pending: Sequence[_Pending], x3: FloatArray, P3: FloatArray, B: FloatArray,
                   seen3: FloatArray, group: Sequence[TeamTracker]) -> None:
    """The updates of measurements on disjoint rows, in one :func:`~uav_tracker.ekf.consider_rows_update_at`.

    The stack (``x3`` (T, n, 5), ``P3``, ``B``, ``seen3``) is changed in place; each
    measurement's rows of every receiver are those the receiver's own
    :meth:`TeamTracker._apply_consider` gives (no row is updated twice, and every row's numbers
    are its own).  Every measurement's (receiver, row) pairs are gathered and scattered with one
    index of the stack (:func:`_pending_index`: the rows in the order of the measurements, then
    their receivers, then their rows), and every other bias's cross covariance goes through its
    update in one product; no row's numbers change with the rows beside it.
    """
    if not pending:
        return
    ti, ji, ri, ti_s, ai_s, ri_s, mi_s = _pending_index(pending)
    x_a, P_a, C_a = x3[ti, ri], P3[ti, ri], B[ti, ji, ri]
    los_a = np.concatenate([q.los for q in pending for _ in q.receivers])
    if len(pending) == 1:
        xs, Ps, C, nis, M, reset = consider_rows_update(cfg, x_a, P_a, C_a, pending[0].m.nav, los_a)
    else:
        sizes = [len(q.receivers) * q.rows.shape[0] for q in pending]
        navs = [q.m.nav for q in pending]
        z = np.repeat(np.array([nav.p_ned_m for nav in navs]), sizes, axis=0)  # each measurement's, per row
        sigma_rows: FloatArray | None = None
        if cfg.attitude_var_rad2 is not None:
            sigmas = [attitude_covariance(euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), cfg)
                      for nav in navs]
            sigma_rows = np.repeat(np.array(sigmas), sizes, axis=0)
        xs, Ps, C, nis, M, reset = consider_rows_update_at(cfg, x_a, P_a, C_a, z, sigma_rows, los_a)
    x3[ti, ri] = xs
    P3[ti, ri] = Ps
    B[ti, ji, ri] = C
    seen3[ti, ri] = [q.m.nav.t_s for q in pending for _ in q.receivers for _ in q.rows_list]
    any_reset = bool(reset.any())
    start = 0
    for q in pending:
        k, r = len(q.receivers), q.rows.shape[0]
        stop = start + k * r
        nis_q = nis[start:stop].reshape(k, r).sum(axis=1).tolist()
        resets = np.count_nonzero(reset[start:stop].reshape(k, r), axis=1).tolist() if any_reset else [0] * k
        start = stop
        for i, nis_i, resets_i in zip(q.receivers, nis_q, resets):
            b = group[i].bank
            b.nis_sum += nis_i
            b.nis_count += r
            b.maneuvers += resets_i
    # every other bias's cross covariance through its row's update, (I - K H) P_xk
    if mi_s.shape[0] == 0:
        return
    G = B[ti_s, ai_s, ri_s]
    if any_reset:
        G[reset[mi_s], VN:VE + 1, :] = 0.0
    G[:, KIN] = M[mi_s] @ G[:, KIN]
    B[ti_s, ai_s, ri_s] = G


def _pending_index(pending: Sequence[_Pending]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                                                         NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                                                         NDArray[np.int64]]:
    """The stack's index of :func:`_apply_pending`'s updates.

    Returns:
        Seven arrays: ``(t, j, r)``: per updated row, the receiver (its position in the group), the sender
        and the row, measurement by measurement, receiver by receiver, row by row; and
        ``(t, a, r, m)``: per row of another bias's cross covariance the update carries (a
        measurement's slots), the receiver, the aircraft, the row and the updated row's
        position in the first index.
    """
    t: list[int] = []
    j: list[int] = []
    r: list[int] = []
    ts: list[int] = []
    as_: list[int] = []
    rs: list[int] = []
    ms: list[int] = []
    start = 0
    for q in pending:
        rows, n_r = q.rows_list, len(q.rows_list)
        for i in q.receivers:
            t += [i] * n_r
            r += rows
        j += [q.m.sender] * (len(q.receivers) * n_r)
        for q_i, i, a in q.slots:
            ts += [i] * n_r
            as_ += [a] * n_r
            rs += rows
            ms += range(start + q_i * n_r, start + (q_i + 1) * n_r)
        start += len(q.receivers) * n_r
    t_a, j_a, r_a, ts_a, as_a, rs_a, ms_a = (np.array(c, dtype=np.int64) for c in (t, j, r, ts, as_, rs, ms))
    return t_a, j_a, r_a, ts_a, as_a, rs_a, ms_a


def _own_index(own_of: list[int]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(arange(T), own_of)``: the index of a stack's own-bias blocks (kept by the aircraft, read-only)."""
    key = tuple(own_of)
    idx = _OWN_INDEX.get(key)
    if idx is None:
        idx = (np.arange(len(own_of)), np.array(own_of, dtype=np.int64))
        for a in idx:
            a.flags.writeable = False
        _OWN_INDEX[key] = idx
    return idx


_OWN_INDEX: dict[tuple[int, ...], tuple[NDArray[np.int64], NDArray[np.int64]]] = {}


def _pairs(heard: Sequence[Sequence[int]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(i, a)`` index arrays of every tracker i's cross covariance with a heard aircraft a."""
    pt = [i for i, h in enumerate(heard) for _ in h]
    pa = [a for h in heard for a in h]
    return np.array(pt, dtype=np.int64), np.array(pa, dtype=np.int64)
