"""One aircraft's tracker in a team: its own camera plus what the link delivered, in time order.

Each aircraft of a team runs one :class:`TeamTracker` around its own
:class:`~uav_tracker.track_bank.TrackBank` (built as for one UAV).  Every frame it predicts the bank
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
with the same steady ``P_bb``; a team may estimate them instead, ``EkfConfig.estimate_gps_bias``:
:mod:`uav_tracker.bias_estimate`, :attr:`TeamTracker.bias`): a measurement of aircraft j is applied by the bank with j's
cross covariance in place of its own (so the bank's consider update sees j's bias), and every
other bias's cross covariance is carried through the update as ``(I - K H) P_xk`` with the
gain K of that update (:func:`uav_tracker.ekf.consider_rows_update`, the bank's ground-point
update and maneuver gate).  The range entries are derived once per frame, after the frame's
updates (the position and velocity rows never read them), not after each update.  Between
frames each bias's cross covariance is predicted as the bank predicts its own
(:func:`uav_tracker.consider.predict_cross`, the decay of unseen velocities, the edge
reflection of the known area).

**Negative information** (``EkfConfig.negative_info_p_detect``, :mod:`uav_tracker.negative_info`).
Every camera frame the tracker applies is also a miss of the tracks it did not detect: after
aircraft j's detection update, :meth:`~uav_tracker.track_bank.TrackBank.miss_update` moves them
out of j's footprint (j's navigation solution, j's measured gimbal angles, the tracker's own
camera model with the FOV scaled, at j's camera range: the team shares the FOV and image size,
each aircraft has its range, ``camera_ranges_m``).  A
frame of j with a usable gimbal and no detection is a miss of every track, so it is applied too
(the link delivers it, the graph's ``comms/delivered`` carries it as a row without a
detection).  The miss maps the state's errors whatever they are correlated with, so the bank's
own bias's and every other bias's cross covariance go through the same map; the range entries
are derived after the frame, as for the updates.

**The particle estimate** (``EkfConfig.particle_estimate_count``, :mod:`uav_tracker.particles`).
A team's tracker steps it once per frame, after the frame's updates and re-anchoring
(:meth:`TeamTracker.step_estimate`; :func:`~uav_tracker.team_step.step_team` steps its
trackers' at once: :func:`~uav_tracker.particles.step_estimates` of their
:meth:`TeamTracker.estimate_frame` steps): the tracks that *left view* (measured in the tracker's
previous frame, by any camera or a late measurement, and not in this one) are re-drawn from the
EKF (its prediction, with the frame's misses when the tracker takes the negative information:
those rows then take no more of the frame's misses), every particle is moved once, and each
usable camera frame applied on time weights the tracks it missed and no camera measured down
inside its own footprint (its aircraft's navigation solution and gimbal, the estimate's FOV, its
camera range).  A team sees
a track in long runs of frames (three cameras: about half the target-frames), and a track's
particles are read only once it has been unseen for ``particle_estimate_after_s``: a draw at
every detection (as the one-UAV bank does, whose detections are rare) would be overwritten by
the next one, so the team's tracker draws once, from the EKF's prediction one frame past the
last detection (the same estimate as a draw at the detection moved one frame, without that
frame's turns).  A late measurement's misses are not applied to the particles (an
approximation: they have moved on since its frame, and the EKF's replay has the misses).

**Out of sequence.**  Measurements within a frame are applied in team order (sender 0 first),
whoever sent them.  A measurement that arrives late (the link's latency) is applied as if it
had arrived on time: the tracker keeps, for the last ``history_frames`` frames, the bank's
state after the frame's prediction and before its updates, with the frame's navigation
solution and measurements; a late one rolls the bank back to its frame and re-runs the frames
since (re-prediction from the stored state; each frame's updates and misses).  The result is
exactly the filter that had every measurement at its own frame.  A measurement older than the
history is dropped and counted in :attr:`TeamTracker.stale`.

With ``reanchor=False`` (one aircraft) :meth:`TeamTracker.step` is the one-UAV tracker's
``predict_to``, ``update`` and ``miss_update`` (which steps the particle estimate), nothing else.

**A team in one process.**  :func:`uav_tracker.team_step.step_team` steps every aircraft's
tracker of a frame as one stack (the in-process pipeline); a tracker node runs
:meth:`TeamTracker.step`.  Trackers that estimate the biases run their own step there, an
estimated update whose inputs are the same as another tracker's taken from it
(:class:`~uav_tracker.bias_estimate.SharedUpdates`), their particle estimates stepped together.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.ground import los_inertial
from uav_msgs_py.geometry.states import (
    LR,
    VE,
    VN,
    XE,
    XN,
    Detections,
    GimbalState,
    NavState,
    TrackArrays,
    ids_key,
)
from uav_tracker.bias_estimate import SharedUpdates, TeamBias, estimated_rows_update
from uav_tracker.consider import (
    KIN,
    horizontal_dot,
    predict_cross,
    range_from_geometry,
)
from uav_tracker.ekf import MIN_RANGE_M, consider_rows_update
from uav_tracker.particles import EstimateFrame, step_estimates
from uav_tracker.track_bank import TrackBank

if TYPE_CHECKING:  # the stack step_team leaves a tracker's bank a view of
    from uav_tracker.team_step import KeptStack

FloatArray = NDArray[np.float64]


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
    _corrected: dict[bytes, NavState] = field(default_factory=dict, init=False, repr=False, compare=False)
    _selected: dict[tuple[bytes, float], tuple[NDArray[np.int64], FloatArray, int]] = field(
        default_factory=dict, init=False, repr=False, compare=False)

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

    def selected_by(self, bank: TrackBank) -> tuple[NDArray[np.int64], FloatArray, int]:
        """``bank.select`` of its detections (rows, lines of sight, rejected), made once per track ids and
        focal length (what a bank selects depends on nothing else of it): every tracker whose bank has
        the same ids reads the same arrays (not to be changed)."""
        key = (ids_key(bank.ids), bank.focal_px)
        out = self._selected.get(key)
        if out is None:
            out = bank.select(self.detections, self.nav, self.gimbal, self.los_ned(bank.focal_px))
            self._selected[key] = out
        return out

    def nav_less(self, bias: FloatArray) -> NavState:
        """Its navigation solution with the position less ``bias`` (3,), made once per bias to the bit.

        Every tracker that asks with the same bias estimate reads the same object (not to be changed).
        """
        key = bias.tobytes()
        nav = self._corrected.get(key)
        if nav is None:
            nav = dataclasses.replace(self.nav, p_ned_m=self.nav.p_ned_m - bias)
            self._corrected[key] = nav
        return nav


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
    L = np.maximum(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + p[2] ** 2), MIN_RANGE_M)
    J = d / L[:, None]  # dL/d[x_n, x_e], (n, 2)
    row = np.einsum("nk,nkj->nj", J, P[:, XN:XE + 1, :])  # J P over the position rows, (n, 5)
    row[:, LR] = np.einsum("nk,nk->n", row[:, XN:XE + 1], J) + float(bank.cfg.R_white[2, 2])
    P[:, LR, :] = row
    P[:, :, LR] = row
    x[:, LR] = L


def _anchor_own(bank: TrackBank, p_uav_ned_m: FloatArray, cross_bias: dict[int, FloatArray],
                bias: TeamBias | None = None, own: int = 0) -> None:
    """The tracks' ``L`` from the own aircraft, and every other bias's ``L`` row ``J P_xk``.

    With the team's biases estimated (``bias``), from the own aircraft's corrected position with
    its own block of their covariance (aircraft ``own``)."""
    if bank.ids.shape[0] == 0:
        return
    if bank.P_xb is None:
        reanchor_range(bank, p_uav_ned_m)
        return
    p = np.asarray(p_uav_ned_m, dtype=float)
    if bias is None:
        u, _ = range_from_geometry(bank.x, bank.P, bank.P_xb, p, bank.cfg.gps_bias_cov)
    else:
        u, _ = range_from_geometry(bank.x, bank.P, bank.P_xb, p - bias.of(own), bias.cov_of(own))
    for C in cross_bias.values():
        C[:, LR] = horizontal_dot(u, C[:, XN:XE + 1])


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
    misses: int
    nis_sum: float
    nis_count: int
    cross_bias: dict[int, FloatArray]
    bias: TeamBias | None = None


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
        camera_ranges_m: every aircraft's camera range by team index, m: the footprint of its
            frames' misses (None: every aircraft's as the bank's own camera's).

    Raises:
        ValueError: ``history_frames`` negative; ``estimate_gps_bias`` without the consider GPS
            bias on every axis (``gps_bias_sigma_ned_m`` all positive).

    Attributes:
        bank: the track bank.
        stale: measurements dropped for arriving later than the history reaches.
        cross_bias: the tracks' cross covariances (n, 5, 3) with each other aircraft's GPS bias,
            by team index (filled as aircraft are heard; empty without the consider bias).
        stack_cache: the stack :func:`uav_tracker.team_step.step_team`'s last frame left this
            tracker's bank a view of (None: none; only step_team reads it).
        bias: every aircraft's GPS bias as estimated from the tracks (``EkfConfig.estimate_gps_bias``,
            :mod:`uav_tracker.bias_estimate`; None: considered only, the default), sized by
            ``camera_ranges_m`` (or grown as aircraft are heard).
    """

    def __init__(self, bank: TrackBank, uav_index: int, history_frames: int = 0, reanchor: bool = True,
                 camera_ranges_m: Sequence[float] | None = None) -> None:
        if history_frames < 0:
            raise ValueError(f"history_frames must be >= 0, got {history_frames}")
        self.camera_ranges_m = None if camera_ranges_m is None else tuple(float(r) for r in camera_ranges_m)
        self.bank = bank
        self.uav_index = int(uav_index)
        self.history_frames = int(history_frames)
        self.reanchor = reanchor
        self.stale = 0
        self.cross_bias: dict[int, FloatArray] = {}
        self._history: deque[_Frame] = deque()
        self.stack_cache: KeptStack | None = None  # the stack step_team's last frame left the bank a view of
        self._in_view: NDArray[np.bool_] | None = None  # the particle estimate's rows measured in the last frame
        self.bias: TeamBias | None = None
        if bank.cfg.estimate_gps_bias and reanchor:
            var = bank.cfg.gps_bias_var_ned_m2
            if bank.P_xb is None or var is None or not np.all(var > 0.0):
                raise ValueError("estimate_gps_bias needs the consider GPS bias on every axis (gps_bias_sigma_ned_m "
                                 f"all positive), got {bank.cfg.gps_bias_sigma_ned_m}")
            size = len(self.camera_ranges_m) if self.camera_ranges_m is not None else self.uav_index + 1
            self.bias = TeamBias(max(size, self.uav_index + 1), bank.cfg.gps_bias_cov, bank.cfg.gps_bias_tau_s)

    def camera_range_of(self, j: int) -> float | None:
        """Aircraft j's camera range for its frames' misses (None: the bank's own camera's)."""
        r = self.camera_ranges_m
        return r[j] if r is not None and 0 <= j < len(r) else None

    def _save(self) -> _BankState:
        b = self.bank
        return _BankState(b.t_s, b.x.copy(), b.P.copy(), None if b.P_xb is None else b.P_xb.copy(),
                          b.last_seen_s.copy(), b.rejected, b.maneuvers, b.misses, b.nis_sum, b.nis_count,
                          {k: v.copy() for k, v in self.cross_bias.items()},
                          None if self.bias is None else self.bias.copy())

    def _restore(self, state: _BankState) -> None:
        b = self.bank
        b.t_s, b.x, b.P = state.t_s, state.x.copy(), state.P.copy()
        b.P_xb = None if state.P_xb is None else state.P_xb.copy()
        b.last_seen_s = state.last_seen_s.copy()
        b.rejected, b.maneuvers, b.misses = state.rejected, state.maneuvers, state.misses
        b.nis_sum, b.nis_count = state.nis_sum, state.nis_count
        self.cross_bias = {k: v.copy() for k, v in state.cross_bias.items()}
        self.bias = None if state.bias is None else state.bias.copy()

    def _predict(self, t_s: float, nav: NavState) -> None:
        """The bank's prediction, and every other bias's cross covariance as the bank's own."""
        b = self.bank
        dt = t_s - b.t_s
        v0 = b.x[:, VN:VE + 1].copy() if self.cross_bias else b.x[:0, VN:VE + 1]
        # a team's tracker derives L after the frame's updates
        b.predict_to(t_s, nav, derive_range=not self.reanchor)
        self._predict_cross(t_s, dt, v0)
        if self.bias is not None:
            self.bias.predict(dt)

    def _predict_cross(self, t_s: float, dt: float, v0: FloatArray) -> None:
        """Every other bias's cross covariance predicted as the bank's own (after the bank's prediction)."""
        b = self.bank
        if dt <= 0.0 or not self.cross_bias:
            return
        cfg = b.cfg
        rho: FloatArray | None = None  # the unseen velocity decay's factor per row (1 for a seen row), as predict_rows
        if cfg.unseen_velocity_decay_s is not None:
            unseen = t_s - b.last_seen_s > cfg.unseen_decay_after_s
            if unseen.any():
                rho = np.where(unseen, math.exp(-dt / cfg.unseen_velocity_decay_s), 1.0)[:, None, None]
        # a velocity whose sign the prediction changed was reflected at the area's edge
        flipped = v0 * b.x[:, VN:VE + 1] < 0.0
        for k, C in self.cross_bias.items():
            C = predict_cross(C, dt, cfg.gps_bias_decay(dt))
            if rho is not None:
                C[:, VN:VE + 1] *= rho
            if flipped.any():
                C[:, VN:VE + 1, :] *= np.where(flipped, -1.0, 1.0)[:, :, None]
            self.cross_bias[k] = C

    def _apply(self, measurements: Iterable[Measurement], shared: SharedUpdates | None = None) -> None:
        """Each measurement in team order: its camera's update, then its camera's misses (``shared``: as :meth:`step`)."""
        b = self.bank
        misses = b.applies_misses
        for m in sorted(measurements, key=lambda m: m.sender):
            if not self.reanchor:
                b.update(m.detections, m.nav, m.gimbal)
                b.miss_update(m.detections, m.nav, m.gimbal)  # the negative information and the particle estimate
                continue
            range_m = self.camera_range_of(m.sender)
            detected = m.detections.ids.shape[0] > 0
            if not m.gimbal.usable or not (detected or misses):
                continue  # the bank would change nothing
            if b.P_xb is None:  # the paper's EKF: L is a state the measurement uses
                reanchor_range(b, m.nav.p_ned_m)
                b.update(m.detections, m.nav, m.gimbal)
                b.miss_update(m.detections, m.nav, m.gimbal, range_m=range_m, estimate=False)
                continue
            if detected and self.bias is not None:
                self._apply_estimated(m, shared)
            elif detected:
                self._apply_consider(m)
            if misses:  # every bias's cross covariance through the miss's map; L after the frame
                b.miss_update(m.detections, self.nav_of(m), m.gimbal, list(self.cross_bias.values()), derive_range=False,
                              range_m=range_m, estimate=False)

    def _apply_consider(self, m: Measurement) -> None:
        """One measurement of aircraft j with the consider bias.

        The bank applies it with its cross covariance with j's bias as the consider bias
        (:func:`~uav_tracker.ekf.consider_rows_update`), and every other bias's cross covariance
        is carried through the update as ``(I - K H) P_xk``.
        """
        b = self.bank
        rows, los, rejected = m.selected_by(b)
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

    def _apply_estimated(self, m: Measurement, shared: SharedUpdates | None = None) -> None:
        """One measurement of aircraft j with every aircraft's bias estimated
        (:func:`~uav_tracker.bias_estimate.estimated_rows_update`): the tracks' cross covariances
        with the team's biases side by side (own ``P_xb`` and ``cross_bias``), updated (through
        ``shared`` when given), and put back."""
        b = self.bank
        assert self.bias is not None and b.P_xb is not None
        rows, los, rejected = m.selected_by(b)
        b.rejected += rejected
        if rows.shape[0] == 0:
            return
        bias = self.bias
        bias.ensure(m.sender + 1)
        n, A = b.x.shape[0], bias.n_uavs
        C = np.zeros((n, b.x.shape[1], 3 * A))
        for a in range(A):
            block = b.P_xb if a == self.uav_index else self.cross_bias.get(a)
            if block is not None:
                C[:, :, 3 * a:3 * a + 3] = block
        update = estimated_rows_update if shared is None else shared.update
        nis, reset = update(b.cfg, b.x, b.P, C, bias, m.sender, m.nav, rows, los)
        b.note_update(rows, nis, reset, m.nav.t_s)
        for a in range(A):  # every aircraft's: the update correlates each track with every bias
            if a == self.uav_index:
                b.P_xb[:] = C[:, :, 3 * a:3 * a + 3]
            else:
                self.cross_bias[a] = C[:, :, 3 * a:3 * a + 3].copy()

    def nav_of(self, m: Measurement) -> NavState:
        """The navigation solution a measurement's footprint is cut from: its own, or with the
        team's biases estimated its position less the sender's bias estimate (where the tracks
        are: the consider filter's tracks and footprints carry the same bias, these do not).
        One object per bias estimate to the bit, kept by the measurement
        (:meth:`Measurement.nav_less`): trackers with the same estimate read the same one (not to
        be changed; :mod:`uav_tracker.particle_share` shares the particle estimates of steps whose
        frames have the same navigation solution objects)."""
        if self.bias is None:
            return m.nav
        self.bias.ensure(m.sender + 1)
        return m.nav_less(self.bias.of(m.sender))

    def _biases(self, j: int) -> tuple[FloatArray, list[FloatArray]]:
        """The cross covariance with aircraft j's bias (made on first hearing j) and with every other's."""
        assert self.bank.P_xb is not None
        own = self.bank.P_xb
        if j == self.uav_index:
            return own, list(self.cross_bias.values())
        if j not in self.cross_bias:
            self.cross_bias[j] = np.zeros_like(own)
        return self.cross_bias[j], [own] + [C for k, C in self.cross_bias.items() if k != j]

    def stackable(self) -> bool:
        """Whether :func:`uav_tracker.team_step.step_team` may apply this tracker's frame with other
        trackers' (see there)."""
        return self.reanchor and self.bank.P_xb is not None and self.history_frames == 0 and self.bias is None

    def step(self, frame: int, nav: NavState, own: Measurement | None,
             heard: Iterable[Measurement] = (), shared: SharedUpdates | None = None,
             estimates: list[EstimateFrame] | None = None) -> TrackArrays:
        """Predict to this frame and apply its measurements and the late ones heard now.

        Args:
            frame: the frame index (increasing by one each call).
            nav: the own navigation solution of the frame (its time is the frame time).
            own: the own camera's measurement of the frame (None: none, e.g. no camera).
            heard: the other aircraft's measurements the link delivered this frame (of this
                frame or, late, of earlier ones).
            shared: the estimated updates of the team's other trackers in this
                :func:`~uav_tracker.team_step.step_team` call, which passes one
                (:class:`~uav_tracker.bias_estimate.SharedUpdates`, ``EkfConfig.estimate_gps_bias``):
                an update whose inputs are the same as one of them is taken from it (the same
                numbers).  None: none.
            estimates: when given, the particle estimate's step of the frame
                (:meth:`estimate_frame`) is appended to it, not run, and the tracks are returned
                without the estimate: the caller runs it (with other trackers',
                :func:`~uav_tracker.particles.step_estimates`) before anything changes the bank,
                then puts it into the tracks (the bank's ``publish_estimate``).

        Returns:
            The tracks after the frame (``L`` anchored on the own aircraft).
        """
        seen_before = self.bank.last_seen_s.copy() if self.steps_estimate else None
        self._predict(nav.t_s, nav)
        now = [] if own is None else [own]
        late: dict[int, list[Measurement]] = {}
        for m in heard:
            if m.frame == frame:
                now.append(m)
            elif m.frame < frame:
                late.setdefault(m.frame, []).append(m)
        on_time: Iterable[Measurement] = now  # the frame's own measurements, as applied
        if self.history_frames == 0:
            self.stale += sum(len(v) for v in late.values())
            self._apply(now, shared)
        else:
            entry = _Frame(frame, nav.t_s, nav, self._save(), {m.sender: m for m in now})
            on_time = entry.measurements.values()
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
                self._apply(e.measurements.values(), shared)
                if self.reanchor and e.frame != frame:  # as the frame ended on time (the last: below)
                    _anchor_own(self.bank, e.nav.p_ned_m, self.cross_bias, self.bias, self.uav_index)
        if self.reanchor:
            _anchor_own(self.bank, nav.p_ned_m, self.cross_bias, self.bias, self.uav_index)
        if seen_before is not None and estimates is not None:
            step = self.estimate_frame(seen_before, on_time)
            assert step is not None  # (steps_estimate: the bank keeps one)
            estimates.append(step)
            return self.bank.arrays(publish=False)
        if seen_before is not None:
            self.step_estimate(seen_before, on_time)
        return self.bank.arrays()

    @property
    def steps_estimate(self) -> bool:
        """Whether :meth:`step` steps the bank's particle estimate itself (a team's, re-anchoring tracker)."""
        return self.reanchor and self.bank.keeps_estimate

    def step_estimate(self, seen_before: FloatArray, measurements: Iterable[Measurement]) -> None:
        """The bank's particle estimate after a frame: once, over every camera frame applied on time.

        :meth:`estimate_frame`'s step, run (:func:`~uav_tracker.particles.step_estimates`).

        Args:
            seen_before, measurements: as :meth:`estimate_frame`.
        """
        step = self.estimate_frame(seen_before, measurements)
        if step is not None:
            step_estimates([step])

    def estimate_frame(self, seen_before: FloatArray, measurements: Iterable[Measurement]) -> EstimateFrame | None:
        """The bank's particle estimate's step of a frame, to run (by :meth:`step_estimate`, or with other trackers').

        The rows whose last detection time moved on in the frame (``seen_before``: the bank's
        :attr:`~uav_tracker.track_bank.TrackBank.last_seen_s` before it; a late measurement's
        rows too) are this frame's seen rows; those seen in the previous frame and not in this
        one (the rows that left view) are re-drawn from the EKF; then each usable frame of
        ``measurements`` weights its misses of the other unseen rows down inside its own camera's
        footprint (:meth:`~uav_tracker.track_bank.TrackBank.estimate_frame`; module docstring).
        With the negative information the rows drawn take none of this frame's misses (the EKF
        they are drawn from has them).  The tracker takes the frame's seen rows as the
        previous frame's for the next one: run the step returned before the next frame (it
        holds the bank's own state: nothing may change the bank before it runs).
        None without the particle estimate or for one aircraft (``reanchor=False``: its bank
        steps the estimate in ``miss_update``, as one UAV's).

        Args:
            seen_before: the bank's last detection times before the frame (n,).
            measurements: the frame's measurements applied on time (the own one and the link's,
                as :meth:`step` applied them).
        """
        if not self.steps_estimate:
            return None
        b = self.bank
        frames = [(m.detections, self.nav_of(m), m.gimbal, self.camera_range_of(m.sender))
                  for m in sorted(measurements, key=lambda m: m.sender) if m.gimbal.usable]
        seen = b.last_seen_s > seen_before  # (a replay's gate may move a row's last detection back: not seen)
        before = self._in_view if self._in_view is not None else np.zeros_like(seen)
        left = before & ~seen
        self._in_view = seen
        # with the negative information the EKF a left row is drawn from already took the frame's misses
        return b.estimate_frame(left, seen | left if b.applies_misses else seen, frames)
