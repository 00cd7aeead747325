"""One aircraft's tracker in a team: its own camera plus what the link delivered, in time order.

Each aircraft of a team runs one :class:`TeamTracker` around its own
:class:`~uav_tracker.ekf.TrackBank` (built as for one UAV).  Every frame it predicts the bank
to the frame time with its own navigation solution and applies the frame's measurements: its
own, and every other aircraft's (detections with that aircraft's navigation solution and
gimbal state) that the link delivered.  The same class serves the in-process pipeline and a
per-aircraft tracker node (no ROS here).

**The range state of another camera.**  The state's ``L`` (Eq. (10)) is the slant range from
*one* aircraft.  With the consider GPS bias the bank measures the ground point and derives
``L`` from the geometry of the measurement's navigation solution
(:func:`uav_tracker.consider.range_from_geometry`), so a measurement of aircraft j leaves the
tracks anchored on j; after the frame's updates they are re-anchored on the own aircraft.
Without it (the paper's EKF, where ``L`` is a filter state that the measurement uses) every
track's ``L`` is re-anchored on j before j's measurement (:func:`reanchor_range`): ``L_j =
|[x_n, x_e, 0] - p_j|`` from the track's ground position, its covariance row ``J P`` with
``J = dL_j/d[x_n, x_e]`` and the white down variance of the GPS on its diagonal.  The
prediction of the position and velocity block does not involve ``L``, so the ground estimate
depends only on *which* measurements were applied and in what order, not on whose navigation
solution predicted the bank: with a perfect link every aircraft's tracker holds the same
ground estimate as one central filter over all cameras.

**Every aircraft's GPS bias.**  The bank's consider GPS bias (``P_xb``) is the own aircraft's.
The tracker keeps the cross covariance of the tracks with every other aircraft's bias too
(:attr:`TeamTracker.cross_bias`, each aircraft's Gauss-Markov error independent of the others',
with the same steady ``P_bb``): a measurement of aircraft j is applied by the bank with j's
cross covariance in place of its own (so the bank's consider update sees j's bias), and every
other bias's cross covariance is carried through the update as ``(I - K H) P_xk`` with the
gain K of that update (:func:`uav_tracker.ekf.consider_rows_update`, the bank's ground-point
update and maneuver gate).  The range entries are derived once per frame, after the frame's
updates (the position and velocity rows never read them), not after each update.  Between
frames each bias's cross covariance is predicted as the bank predicts its own
(:func:`uav_tracker.consider.predict_cross`, the decay of unseen velocities, the edge
reflection of the known area).

**Out of sequence.**  Measurements within a frame are applied in team order (sender 0 first),
whoever sent them.  A measurement that arrives late (the link's latency) is applied as if it
had arrived on time: the tracker keeps, for the last ``history_frames`` frames, the bank's
state after the frame's prediction and before its updates, with the frame's navigation
solution and measurements; a late one rolls the bank back to its frame and re-runs the frames
since (re-prediction from the stored state).  The result is exactly the filter that had every
measurement at its own frame.  A measurement older than the history is dropped and counted
in :attr:`TeamTracker.stale`.

With ``reanchor=False`` (one aircraft) :meth:`TeamTracker.step` is the one-UAV tracker's
``predict_to`` then ``update``, nothing else.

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
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.ground import los_inertial
from uav_msgs_py.geometry.states import (
    LR,
    STATE_DIM,
    VE,
    VN,
    XE,
    XN,
    Detections,
    GimbalState,
    NavState,
    TrackArrays,
)
from uav_tracker.consider import (
    KIN,
    horizontal_dot,
    predict_cross,
    range_from_geometry,
)
from uav_tracker.ekf import (
    TrackBank,
    consider_rows_update,
    consider_rows_update_at,
    predict_rows,
)
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import attitude_covariance, euler_error_axes

FloatArray = NDArray[np.float64]
_MIN_RANGE_M = 1.0


@dataclass(frozen=True)
class Measurement:
    """One aircraft's camera output of one frame, as the trackers apply it.

    Attributes:
        frame: the frame it was taken in.
        sender: the team index of the aircraft whose camera took it.
        detections, nav, gimbal: its detections, that aircraft's navigation solution and
            gimbal state of the frame.
    """

    frame: int
    sender: int
    detections: Detections
    nav: NavState
    gimbal: GimbalState
    _los: dict[float, FloatArray] = field(default_factory=dict, init=False, repr=False, compare=False)

    def los_ned(self, focal_px: float) -> FloatArray:
        """The detections' unit lines of sight in NED (``los_inertial``), computed once per focal length.

        Every aircraft that applies the measurement reads the same array (not to be changed).
        """
        los = self._los.get(focal_px)
        if los is None:
            nav, gimbal = self.nav, self.gimbal
            los = los_inertial(self.detections.eps_px, focal_px, nav.roll_rad, nav.pitch_rad, nav.yaw_rad,
                               gimbal.azimuth_rad, gimbal.elevation_rad)
            self._los[focal_px] = los
        return los


def reanchor_range(bank: TrackBank, p_uav_ned_m: FloatArray) -> None:
    """Re-anchor every track's range state ``L`` on the aircraft at ``p_uav_ned_m`` (paper's EKF).

    For the bank without the consider bias, whose measurement uses ``L``: ``L = |[x_n, x_e, 0] -
    p|``, ``P``'s ``L`` row ``J P`` over the position rows (``J = dL/d[x_n, x_e]``), its variance
    ``J P J^T`` plus the white down variance of the GPS (``EkfConfig.R_white[2, 2]``).

    Args:
        bank: the track bank (changed in place: ``x[:, L]``, ``P``'s ``L`` row and column).
        p_uav_ned_m: the anchor's navigation-solution position, NED, (3,).
    """
    if bank.ids.shape[0] == 0:
        return
    p = np.asarray(p_uav_ned_m, dtype=float)
    x, P = bank.x, bank.P
    d = x[:, XN:XE + 1] - p[:2]
    L = np.maximum(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + p[2] ** 2), _MIN_RANGE_M)
    J = d / L[:, None]  # dL/d[x_n, x_e], (n, 2)
    row = np.einsum("nk,nkj->nj", J, P[:, XN:XE + 1, :])  # J P over the position rows, (n, 5)
    row[:, LR] = np.einsum("nk,nk->n", row[:, XN:XE + 1], J) + float(bank.cfg.R_white[2, 2])
    P[:, LR, :] = row
    P[:, :, LR] = row
    x[:, LR] = L


def _anchor_own(bank: TrackBank, p_uav_ned_m: FloatArray, cross_bias: dict[int, FloatArray]) -> None:
    """The tracks' ``L`` from the own aircraft, and every other bias's ``L`` row ``J P_xk``."""
    if bank.ids.shape[0] == 0:
        return
    if bank.P_xb is None:
        reanchor_range(bank, p_uav_ned_m)
        return
    u, _ = range_from_geometry(bank.x, bank.P, bank.P_xb, np.asarray(p_uav_ned_m, dtype=float),
                               bank.cfg.gps_bias_cov)
    for C in cross_bias.values():
        C[:, LR] = horizontal_dot(u, C[:, XN:XE + 1])


def step_team(trackers: Sequence[TeamTracker], frame: int, navs: Sequence[NavState],
              own: Sequence[Measurement | None], heard: Sequence[Iterable[Measurement]]) -> list[TrackArrays]:
    """Every aircraft's :meth:`TeamTracker.step` of one frame, each measurement applied to all its receivers at once.

    The same numbers as ``[t.step(frame, navs[k], own[k], heard[k]) for k, t in ...]``: the
    trackers are independent and each applies its measurements in its own order; the trackers
    whose banks hold the same ids, noise model, focal length and time are stepped as one stack
    (:func:`_step_stack`: one prediction, each measurement one update of all its receivers, one
    re-anchoring).  Trackers without the consider bias, of one aircraft, or keeping a history
    (the link's latency), and a group of one tracker or of empty banks, run their own
    :meth:`TeamTracker.step`.

    Args:
        trackers: the team's trackers.
        frame, navs, own, heard: per tracker, the arguments of :meth:`TeamTracker.step`.

    Returns:
        Every tracker's tracks after the frame, in the order of ``trackers``.
    """
    out: list[TrackArrays | None] = [None] * len(trackers)
    stacked: dict[tuple[object, float, float], list[int]] = {}
    for k, t in enumerate(trackers):
        if t._stacks():
            b = t.bank
            kind: object = (b.cfg, b.focal_px, b.ids.dtype.str, b.ids.tobytes())
            stacked.setdefault((kind, b.t_s, navs[k].t_s), []).append(k)
        else:
            out[k] = t.step(frame, navs[k], own[k], heard[k])
    for (_, _, t_s), ks in stacked.items():
        group = [trackers[k] for k in ks]
        if len(group) == 1 or group[0].bank.ids.shape[0] == 0:  # nothing to stack
            for k in ks:
                out[k] = trackers[k].step(frame, navs[k], own[k], heard[k])
            continue
        # the frame's measurements: each with the trackers (positions in the group) that apply it
        by_key: dict[tuple[int, int, int], tuple[Measurement, list[int]]] = {}
        for i, k in enumerate(ks):
            t = group[i]
            mine = own[k]
            now: list[Measurement] = [] if mine is None else [mine]
            for h in heard[k]:
                if h.frame == frame:
                    now.append(h)
                elif h.frame < frame:
                    t.stale += 1
            seen: dict[int, int] = {}
            for m in sorted(now, key=lambda m: m.sender):
                if m.detections.ids.shape[0] == 0 or not m.gimbal.usable:
                    continue  # the bank would change nothing
                occurrence = seen.get(m.sender, 0)
                seen[m.sender] = occurrence + 1
                by_key.setdefault((m.sender, occurrence, id(m)), (m, []))[1].append(i)
        order = [by_key[key] for key in sorted(by_key)]
        for k, tracks in zip(ks, _step_stack(group, t_s, [navs[k] for k in ks], order)):
            out[k] = tracks
    return [tr for tr in out if tr is not None]


def _step_stack(group: Sequence[TeamTracker], t_s: float, navs: Sequence[NavState],
                order: Sequence[tuple[Measurement, list[int]]]) -> list[TrackArrays]:
    """One frame of team trackers whose banks share ids, noise model, focal length and time, as one stack.

    The steps of :meth:`TeamTracker.step` (the prediction, :meth:`TeamTracker._apply_consider` of
    each measurement in ``order`` by the trackers it names, the re-anchoring on the own aircraft)
    on the trackers' rows stacked:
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
    tt = np.arange(T)
    dt = t_s - b0.t_s
    p = np.repeat(np.array([nav.p_ned_m for nav in navs], dtype=float), n, axis=0)  # read only
    if dt > 0.0:
        v0 = x[:, VN:VE + 1].copy()
        v = np.repeat(np.array([nav.v_ned_mps for nav in navs], dtype=float), n, axis=0)
        # a team's tracker derives L after the frame's updates
        x, P, P_own = predict_rows(cfg, b0._Q, x, P, B[tt, own_of].reshape(T * n, STATE_DIM, 3), seen_s, t_s, dt,
                                   p, v, derive_range=False)
        assert P_own is not None
        B[tt, own_of] = P_own.reshape(T, n, STATE_DIM, 3)
        pt, pa = _pairs(heard)
        if pt.shape[0]:  # every other bias's cross covariance, as TeamTracker._predict_cross
            G = predict_cross(B[pt, pa].reshape(-1, STATE_DIM, 3), dt, cfg.gps_bias_decay(dt))
            G = G.reshape(pt.shape[0], n, STATE_DIM, 3)
            if cfg.unseen_velocity_decay_s is not None:
                unseen = (t_s - seen_s > cfg.unseen_decay_after_s).reshape(T, n)[pt]
                G[unseen, VN:VE + 1] *= math.exp(-dt / cfg.unseen_velocity_decay_s)
            flipped = (v0 * x[:, VN:VE + 1] < 0.0).reshape(T, n, 2)[pt]
            if flipped.any():
                G[:, :, VN:VE + 1, :] *= np.where(flipped, -1.0, 1.0)[..., None]
            B[pt, pa] = G
    x3 = x.reshape(T, n, STATE_DIM)
    P3 = P.reshape(T, n, STATE_DIM, STATE_DIM)
    seen3 = seen_s.reshape(T, n)
    pending: list[_Pending] = []  # measurements on disjoint rows: one update for all of them
    taken: set[int] = set()
    for m, receivers in order:
        j = m.sender
        rows, los, rejected = b0.select(m.detections, m.nav, m.gimbal, m.los_ned(b0.focal_px))
        for i in receivers:
            group[i].bank.rejected += rejected
            if j != own_of[i] and j not in heard[i]:
                heard[i].append(j)  # its cross covariance starts at zero (B's zeros)
        if rows.shape[0] == 0:
            continue
        row_set = set(rows.tolist())
        if not taken.isdisjoint(row_set):  # a row the pending ones update: they go first
            _apply_pending(cfg, pending, x3, P3, B, seen3, group)
            pending, taken = [], set()
        # the other biases whose cross covariance the update carries: those heard by now
        slots = [(q_i, i, a) for q_i, i in enumerate(receivers) for a in [own_of[i]] + heard[i] if a != j]
        pending.append(_Pending(m, receivers, rows, los, slots))
        taken |= row_set
    _apply_pending(cfg, pending, x3, P3, B, seen3, group)
    # the tracks' L from the own aircraft, and every other bias's L row (as _anchor_own)
    P_own = B[tt, own_of].reshape(T * n, STATE_DIM, 3)
    u, _ = range_from_geometry(x, P, P_own, p, cfg.gps_bias_cov)
    B[tt, own_of] = P_own.reshape(T, n, STATE_DIM, 3)
    pt, pa = _pairs(heard)
    if pt.shape[0]:
        G = B[pt, pa]
        u3 = u.reshape(T, n, 3)[pt]
        B[pt, pa, :, LR] = u3[..., 0:1] * G[:, :, XN] + u3[..., 1:2] * G[:, :, XE]
    xc, Pc, seen_c = x.copy(), P.copy(), seen_s.copy()
    out = []
    stack = _Stack(tuple(group), A, x, P, seen_s, B)
    for i, t in enumerate(group):
        k_i = slice(i * n, (i + 1) * n)
        b = t.bank
        b.x, b.P, b.P_xb, b.last_seen_s = x[k_i], P[k_i], B[i, own_of[i]], seen_s[k_i]
        if dt > 0.0:
            b.t_s = float(t_s)
        for a in heard[i]:
            t.cross_bias[a] = B[i, a]
        stack.views.append((b.x, b.P, b.P_xb, b.last_seen_s, dict(t.cross_bias)))
        t._stack = stack
        out.append(TrackArrays(b.t_s, b.ids.copy(), xc[k_i], Pc[k_i], seen_c[k_i]))
    return out


@dataclass
class _Stack:
    """The stack :func:`_step_stack` left its group's banks holding views of, and those views."""

    group: tuple[TeamTracker, ...]
    A: int
    x: FloatArray
    P: FloatArray
    seen_s: FloatArray
    B: FloatArray
    views: list[tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, dict[int, FloatArray]]] = field(
        default_factory=list)


def _kept_stack(group: Sequence[TeamTracker], A: int) -> _Stack | None:
    """The last frame's stack of ``group`` when every bank and cross covariance is still its view.

    The stack is then what stacking the banks afresh would give (the same memory): the blocks of
    aircraft not heard are still zeros, since :func:`_step_stack` writes only the own and heard ones.
    """
    kept = group[0]._stack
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
    """A measurement :func:`_step_stack` applies: its receivers (group positions), rows, lines of
    sight, and the ``(receiver position, tracker, aircraft)`` of every other bias it carries."""

    m: Measurement
    receivers: list[int]
    rows: NDArray[np.int64]
    los: FloatArray
    slots: list[tuple[int, int, int]]


def _apply_pending(cfg: EkfConfig, pending: Sequence[_Pending], x3: FloatArray, P3: FloatArray, B: FloatArray,
                   seen3: FloatArray, group: Sequence[TeamTracker]) -> None:
    """The updates of measurements on disjoint rows, in one :func:`~uav_tracker.ekf.consider_rows_update_at`.

    The stack (``x3`` (T, n, 5), ``P3``, ``B``, ``seen3``) is changed in place; each
    measurement's rows of every receiver are those the receiver's own
    :meth:`TeamTracker._apply_consider` gives (no row is updated twice, and every row's numbers
    are its own).
    """
    if not pending:
        return
    T = x3.shape[0]
    parts = []
    for q in pending:
        k, r, j = len(q.receivers), q.rows.shape[0], q.m.sender
        if k == T:  # every tracker (the perfect link's case): np.take, cheaper than index pairs
            x_r, P_r, C_r = x3.take(q.rows, axis=1), P3.take(q.rows, axis=1), B[:, j].take(q.rows, axis=1)
        else:
            ri, rr = np.array(q.receivers)[:, None], q.rows[None, :]
            x_r, P_r, C_r = x3[ri, rr], P3[ri, rr], B[ri, j, rr]
        parts.append((x_r.reshape(k * r, STATE_DIM), P_r.reshape(k * r, STATE_DIM, STATE_DIM),
                      C_r.reshape(k * r, STATE_DIM, 3), np.concatenate([q.los] * k) if k > 1 else q.los))
    if len(pending) == 1:
        result = consider_rows_update(cfg, *parts[0][:3], pending[0].m.nav, parts[0][3])
    else:
        sizes = [p[0].shape[0] for p in parts]
        navs = [q.m.nav for q in pending]
        z = np.concatenate([np.broadcast_to(nav.p_ned_m, (size, 3)) for nav, size in zip(navs, sizes)])
        sigma_rows: FloatArray | None = None
        if cfg.attitude_var_rad2 is not None:
            blocks = []
            for nav, size in zip(navs, sizes):
                sigma = attitude_covariance(euler_error_axes(nav.roll_rad, nav.pitch_rad, nav.yaw_rad), cfg)
                assert sigma is not None
                blocks.append(np.broadcast_to(sigma, (size, 3, 3)))
            sigma_rows = np.concatenate(blocks)
        x_a, P_a, C_a, los_a = (np.concatenate([p[c] for p in parts]) for c in range(4))
        result = consider_rows_update_at(cfg, x_a, P_a, C_a, z, sigma_rows, los_a)
    start = 0
    for q in pending:
        k, r, j = len(q.receivers), q.rows.shape[0], q.m.sender
        stop = start + k * r
        xs, Ps, C, nis, M, reset = (a[start:stop] for a in result)
        start = stop
        ri_: slice | NDArray[np.int64] = slice(None) if k == T else np.array(q.receivers)[:, None]
        rr_ = q.rows if k == T else q.rows[None, :]
        x3[ri_, rr_] = xs.reshape(k, r, STATE_DIM)
        P3[ri_, rr_] = Ps.reshape(k, r, STATE_DIM, STATE_DIM)
        B[ri_, j, rr_] = C.reshape(k, r, STATE_DIM, 3)
        seen3[ri_, rr_] = q.m.nav.t_s
        reset2 = reset.reshape(k, r)
        any_reset = bool(reset.any())
        resets = np.count_nonzero(reset2, axis=1).tolist() if any_reset else [0] * k
        for i, nis_i, resets_i in zip(q.receivers, nis.reshape(k, r).sum(axis=1).tolist(), resets):
            b = group[i].bank
            b.nis_sum += nis_i
            b.nis_count += r
            b.maneuvers += resets_i
        # every other bias's cross covariance through the update, (I - K H) P_xk
        if not q.slots:
            continue
        qa, ta, aa = (np.array(c) for c in zip(*q.slots))
        ta, aa = ta[:, None], aa[:, None]
        G = B[ta, aa, rr_]
        if any_reset:
            G[reset2[qa], VN:VE + 1, :] = 0.0
        G[:, :, KIN] = M.reshape(k, r, 4, 4)[qa] @ G[:, :, KIN]
        B[ta, aa, rr_] = G


def _pairs(heard: Sequence[Sequence[int]]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(i, a)`` index arrays of every tracker i's cross covariance with a heard aircraft a."""
    pt = [i for i, h in enumerate(heard) for _ in h]
    pa = [a for h in heard for a in h]
    return np.array(pt, dtype=np.int64), np.array(pa, dtype=np.int64)


@dataclass(frozen=True)
class _BankState:
    """What :class:`TeamTracker` stores of a bank to roll it back (every field the filter changes)."""

    t_s: float
    x: FloatArray
    P: FloatArray
    P_xb: FloatArray | None
    last_seen_s: FloatArray
    rejected: int
    maneuvers: int
    nis_sum: float
    nis_count: int
    cross_bias: dict[int, FloatArray]


@dataclass
class _Frame:
    frame: int
    t_s: float
    nav: NavState
    state: _BankState
    measurements: dict[int, Measurement] = field(default_factory=dict)


class TeamTracker:
    """One aircraft's tracker over its own and the link's measurements (module docstring).

    Args:
        bank: the aircraft's track bank (as for one UAV); the tracker owns it from now on.
        uav_index: the aircraft's team index.
        history_frames: how many past frames a late measurement may reach back (the link's
            latency in frames; 0: none is kept).
        reanchor: re-anchor ``L`` on each measurement's aircraft (True for a team; False for
            one aircraft, which then runs exactly as the one-UAV tracker).

    Attributes:
        bank: the track bank.
        stale: measurements dropped for arriving later than the history reaches.
        cross_bias: the tracks' cross covariances (n, 5, 3) with each other aircraft's GPS bias,
            by team index (filled as aircraft are heard; empty without the consider bias).
    """

    def __init__(self, bank: TrackBank, uav_index: int, history_frames: int = 0, reanchor: bool = True) -> None:
        if history_frames < 0:
            raise ValueError(f"history_frames must be >= 0, got {history_frames}")
        self.bank = bank
        self.uav_index = int(uav_index)
        self.history_frames = int(history_frames)
        self.reanchor = reanchor
        self.stale = 0
        self.cross_bias: dict[int, FloatArray] = {}
        self._history: deque[_Frame] = deque()
        self._stack: _Stack | None = None  # the stack step_team's last frame left the bank a view of

    def _save(self) -> _BankState:
        b = self.bank
        return _BankState(b.t_s, b.x.copy(), b.P.copy(), None if b.P_xb is None else b.P_xb.copy(),
                          b.last_seen_s.copy(), b.rejected, b.maneuvers, b.nis_sum, b.nis_count,
                          {k: v.copy() for k, v in self.cross_bias.items()})

    def _restore(self, state: _BankState) -> None:
        b = self.bank
        b.t_s, b.x, b.P = state.t_s, state.x.copy(), state.P.copy()
        b.P_xb = None if state.P_xb is None else state.P_xb.copy()
        b.last_seen_s = state.last_seen_s.copy()
        b.rejected, b.maneuvers, b.nis_sum, b.nis_count = state.rejected, state.maneuvers, state.nis_sum, state.nis_count
        self.cross_bias = {k: v.copy() for k, v in state.cross_bias.items()}

    def _predict(self, t_s: float, nav: NavState) -> None:
        """The bank's prediction, and every other bias's cross covariance as the bank's own."""
        b = self.bank
        dt = t_s - b.t_s
        v0 = b.x[:, VN:VE + 1].copy() if self.cross_bias else b.x[:0, VN:VE + 1]
        # a team's tracker derives L after the frame's updates
        b.predict_to(t_s, nav, derive_range=not self.reanchor)
        self._predict_cross(t_s, dt, v0)

    def _predict_cross(self, t_s: float, dt: float, v0: FloatArray) -> None:
        """Every other bias's cross covariance predicted as the bank's own (after the bank's prediction)."""
        b = self.bank
        if dt <= 0.0 or not self.cross_bias:
            return
        cfg = b.cfg
        unseen = np.zeros(0, dtype=np.int64)
        if cfg.unseen_velocity_decay_s is not None:
            unseen = np.flatnonzero(t_s - b.last_seen_s > cfg.unseen_decay_after_s)
        rho = 1.0 if cfg.unseen_velocity_decay_s is None else math.exp(-dt / cfg.unseen_velocity_decay_s)
        # a velocity whose sign the prediction changed was reflected at the area's edge
        flipped = v0 * b.x[:, VN:VE + 1] < 0.0
        for k, C in self.cross_bias.items():
            C = predict_cross(C, dt, cfg.gps_bias_decay(dt))
            C[unseen, VN:VE + 1] *= rho
            if flipped.any():
                C[:, VN:VE + 1, :] *= np.where(flipped, -1.0, 1.0)[:, :, None]
            self.cross_bias[k] = C

    def _apply(self, measurements: Iterable[Measurement]) -> None:
        b = self.bank
        for m in sorted(measurements, key=lambda m: m.sender):
            if not self.reanchor:
                b.update(m.detections, m.nav, m.gimbal)
                continue
            if m.detections.ids.shape[0] == 0 or not m.gimbal.usable:
                continue  # the bank would change nothing
            if b.P_xb is None:  # the paper's EKF: L is a state the measurement uses
                reanchor_range(b, m.nav.p_ned_m)
                b.update(m.detections, m.nav, m.gimbal)
                continue
            self._apply_consider(m)

    def _apply_consider(self, m: Measurement) -> None:
        """One measurement of aircraft j with the consider bias.

        The bank applies it with its cross covariance with j's bias as the consider bias
        (:func:`~uav_tracker.ekf.consider_rows_update`), and every other bias's cross covariance
        is carried through the update as ``(I - K H) P_xk``.
        """
        b = self.bank
        rows, los, rejected = b.select(m.detections, m.nav, m.gimbal, m.los_ned(b.focal_px))
        bias, others = self._biases(m.sender)
        b.rejected += rejected
        if rows.shape[0] == 0:
            return
        x, P, C, nis, M, reset = consider_rows_update(b.cfg, b.x[rows], b.P[rows], bias[rows], m.nav, los)
        b.x[rows], b.P[rows], bias[rows] = x, P, C
        b.note_update(rows, nis, reset, m.nav.t_s)
        any_reset = bool(reset.any())
        for Ck in others:
            Cr = Ck[rows]
            if any_reset:
                Cr[reset, VN:VE + 1, :] = 0.0
            Cr[:, KIN] = M @ Cr[:, KIN]
            Ck[rows] = Cr

    def _biases(self, j: int) -> tuple[FloatArray, list[FloatArray]]:
        """The cross covariance with aircraft j's bias (made on first hearing j) and with every other's."""
        assert self.bank.P_xb is not None
        own = self.bank.P_xb
        if j == self.uav_index:
            return own, list(self.cross_bias.values())
        if j not in self.cross_bias:
            self.cross_bias[j] = np.zeros_like(own)
        return self.cross_bias[j], [own] + [C for k, C in self.cross_bias.items() if k != j]

    def _stacks(self) -> bool:
        """Whether :func:`step_team` may apply this tracker's frame with other trackers' (see there)."""
        return self.reanchor and self.bank.P_xb is not None and self.history_frames == 0

    def step(self, frame: int, nav: NavState, own: Measurement | None,
             heard: Iterable[Measurement] = ()) -> TrackArrays:
        """Predict to this frame and apply its measurements and the late ones heard now.

        Args:
            frame: the frame index (increasing by one each call).
            nav: the own navigation solution of the frame (its time is the frame time).
            own: the own camera's measurement of the frame (None: none, e.g. no camera).
            heard: the other aircraft's measurements the link delivered this frame (of this
                frame or, late, of earlier ones).

        Returns:
            The tracks after the frame (``L`` anchored on the own aircraft).
        """
        self._predict(nav.t_s, nav)
        now = [] if own is None else [own]
        late: dict[int, list[Measurement]] = {}
        for m in heard:
            if m.frame == frame:
                now.append(m)
            elif m.frame < frame:
                late.setdefault(m.frame, []).append(m)
        if self.history_frames == 0:
            self.stale += sum(len(v) for v in late.values())
            self._apply(now)
        else:
            entry = _Frame(frame, nav.t_s, nav, self._save(), {m.sender: m for m in now})
            self._history.append(entry)
            while self._history and self._history[0].frame < frame - self.history_frames:
                self._history.popleft()
            by_frame = {e.frame: e for e in self._history}
            first = frame
            for f, ms in late.items():
                e = by_frame.get(f)
                if e is None:
                    self.stale += len(ms)
                    continue
                for m in ms:
                    e.measurements[m.sender] = m
                first = min(first, f)
            replay = False
            for e in self._history:
                if e.frame < first:
                    continue
                if replay:
                    self._predict(e.t_s, e.nav)
                    e.state = self._save()
                else:
                    self._restore(e.state)
                    replay = True
                self._apply(e.measurements.values())
        if self.reanchor:
            _anchor_own(self.bank, nav.p_ned_m, self.cross_bias)
        return self.bank.arrays()
