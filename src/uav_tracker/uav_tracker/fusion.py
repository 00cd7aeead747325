"""One aircraft's tracker in a team: its own camera plus what the link delivered, in time order.

Each aircraft of a team runs one :class:`TeamTracker` around its own
:class:`~uav_tracker.ekf.TrackBank` (built as for one UAV).  Every frame it predicts the bank
to the frame time with its own navigation solution and applies the frame's measurements: its
own, and every other aircraft's (detections with that aircraft's navigation solution and
gimbal state) that the link delivered.  The same class serves the in-process pipeline and a
per-aircraft tracker node (no ROS here).

**The range state of another camera.**  The state's ``L`` (Eq. (10)) is the slant range from
*one* aircraft.  Before a measurement of aircraft j is applied, every track's ``L`` is
re-anchored on j (:func:`reanchor_range`): ``L_j = |[x_n, x_e, 0] - p_j|`` from the track's
ground position and j's navigation solution, with its covariance rows from the position's
(``J P``, ``J P_xb``, ``J = dL_j/d[x_n, x_e]``) plus the white down variance of the GPS
(``EkfConfig.R_white[2, 2]``) on its diagonal.  On flat ground ``L`` is a function of the
position, so nothing of the position is lost; after the frame's updates the tracks are
re-anchored on the own aircraft.  The prediction of the position and velocity block (and of
their covariance and cross covariance with the consider bias) does not involve ``L``, so with
the re-anchoring the ground estimate depends only on *which* measurements were applied and in
what order, not on whose navigation solution predicted the bank: with a perfect link every
aircraft's tracker holds the same ground estimate as one central filter over all cameras.

**Approximation (documented):** the consider GPS bias of the bank (``P_xb``) is the own
aircraft's; another aircraft's measurement is applied as if its GPS bias were that same bias
(every aircraft has the same GPS model, so ``P_bb`` is the same).  That treats the biases of
different aircraft as fully correlated: it never averages them down, so it errs on the
cautious side.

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
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import LR, XE, XN, Detections, GimbalState, NavState, TrackArrays

from uav_tracker.ekf import TrackBank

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


def reanchor_range(bank: TrackBank, p_uav_ned_m: FloatArray) -> None:
    """Re-anchor every track's range state ``L`` on the aircraft at ``p_uav_ned_m`` (module docstring).

    Args:
        bank: the track bank (changed in place: ``x[:, L]``, ``P``'s ``L`` row and column,
            ``P_xb``'s ``L`` row).
        p_uav_ned_m: that aircraft's navigation-solution position, NED, (3,).
    """
    n = bank.ids.shape[0]
    if n == 0:
        return
    p = np.asarray(p_uav_ned_m, dtype=float)
    x, P = bank.x, bank.P
    d = x[:, XN:XE + 1] - p[:2]
    L = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + p[2] ** 2)
    L = np.maximum(L, _MIN_RANGE_M)
    J = d / L[:, None]  # dL/d[x_n, x_e], (n, 2)
    row = np.einsum("nk,nkj->nj", J, P[:, XN:XE + 1, :])  # J P over the position rows, (n, 5)
    var = np.einsum("nk,nk->n", row[:, XN:XE + 1], J) + float(bank.cfg.R_white[2, 2])
    row[:, LR] = var
    P[:, LR, :] = row
    P[:, :, LR] = row
    x[:, LR] = L
    if bank.P_xb is not None:
        bank.P_xb[:, LR, :] = np.einsum("nk,nkj->nj", J, bank.P_xb[:, XN:XE + 1, :])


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
    """

    def __init__(self, bank: TrackBank, uav_index: int, history_frames: int = 0, reanchor: bool = True) -> None:
        if history_frames < 0:
            raise ValueError(f"history_frames must be >= 0, got {history_frames}")
        self.bank = bank
        self.uav_index = int(uav_index)
        self.history_frames = int(history_frames)
        self.reanchor = reanchor
        self.stale = 0
        self._history: deque[_Frame] = deque()

    def _save(self) -> _BankState:
        b = self.bank
        return _BankState(b.t_s, b.x.copy(), b.P.copy(), None if b.P_xb is None else b.P_xb.copy(),
                          b.last_seen_s.copy(), b.rejected, b.maneuvers, b.nis_sum, b.nis_count)

    def _restore(self, state: _BankState) -> None:
        b = self.bank
        b.t_s, b.x, b.P = state.t_s, state.x.copy(), state.P.copy()
        b.P_xb = None if state.P_xb is None else state.P_xb.copy()
        b.last_seen_s = state.last_seen_s.copy()
        b.rejected, b.maneuvers, b.nis_sum, b.nis_count = state.rejected, state.maneuvers, state.nis_sum, state.nis_count

    def _apply(self, measurements: Iterable[Measurement]) -> None:
        for m in sorted(measurements, key=lambda m: m.sender):
            if self.reanchor:
                reanchor_range(self.bank, m.nav.p_ned_m)
            self.bank.update(m.detections, m.nav, m.gimbal)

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
        self.bank.predict_to(nav.t_s, nav)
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
                    self.bank.predict_to(e.t_s, e.nav)
                    e.state = self._save()
                else:
                    self._restore(e.state)
                    replay = True
                self._apply(e.measurements.values())
        if self.reanchor:
            reanchor_range(self.bank, nav.p_ned_m)
        return self.bank.arrays()
