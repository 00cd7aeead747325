"""One per-frame record of a run and the one scorer of it, for every route a run takes.

The in-process pipeline, the Monte Carlo experiment, the error budget
(:mod:`uav_geoloc_sim.budget`), the bag analyser and the graph's evaluation all build a
:class:`RunRecord` with a :class:`RecordBuilder`, one frame at a time, and score it with the
functions below; scoring a bag and scoring the pipeline is the same code on the same type.

A frame is given as the cores have it: tracks and truth with their target ids, the ids of the
frame's detections and the gimbal's usable flag.  Nothing from the wire is trusted: every id is
mapped to a target index through the known target ids; a detection id outside them (or -1) is
dropped and counted (:attr:`RunRecord.dropped_detections`), and a frame in which a known target
has no track estimate or no truth is not scored and is counted
(:attr:`RunRecord.skipped_frames`, :attr:`RunRecord.scored`).

Measures (per target and over all targets; every target has the same frames):

* mean absolute error north and east, RMSE of the horizontal error;
* the share of frames whose horizontal error is under :data:`HELD_RADIUS_M`;
* frames detected (a detection in a frame with a usable gimbal);
* the longest time unseen (the time since the last detection at every frame is
  :func:`uav_geoloc_sim.budget.time_unseen_s`);
* the 2-D position NEES of tracks detected within :data:`MEASURED_WINDOW_S` and of every
  track (frames that give track covariances), and the frames with the gimbal mid pose change;
* a run's whole-run row (:func:`run_row`) with its oracles' errors
  (:mod:`uav_geoloc_sim.oracle`).

Sums run over frames in frame order, so a record built from a bag equals, to the last bit, the
record the pipeline built while it ran the same frames.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.states import TargetTruth, TrackArrays

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: A target is *held* in a frame when its horizontal error is under this radius, metres.
HELD_RADIUS_M = 20.0
#: A track is *measured* (for its NEES) when it was detected at most this many seconds ago.
MEASURED_WINDOW_S = 1.0


# --------------------------------------------------------------------------- running sums

def advance_unseen(unseen_frames: IntArray, detected: BoolArray) -> None:
    """Frames since each target's last detection, one frame on (in place): 0 if detected, else +1.

    Before the first frame every count is 0, so a target never detected counts every frame
    including the current one.

    Args:
        unseen_frames: the counts after the previous frame (n,), updated in place.
        detected: this frame's detections per target (n,).
    """
    unseen_frames += 1
    unseen_frames[detected] = 0


@dataclass
class ErrorSums:
    """Running sums over frames of the errors against truth, per target.

    Attributes:
        n: number of targets.
        frames: frames added.
        abs_n, abs_e: sums of the absolute north and east errors (n,), metres.
        sq: sums of the squared horizontal errors (n,), m^2.
        held: frames with a horizontal error under :data:`HELD_RADIUS_M` (n,).
        detected: frames detected (n,).
        unseen_frames: frames since the last detection, after the last frame added (n,).
        longest_unseen_frames: the largest ``unseen_frames`` so far (n,).
        measured_window_frames: a track is *measured* in a frame when it has been detected at
            most this many frames before it (0: in that frame); see :data:`MEASURED_WINDOW_S`.
        ever_detected: whether each target has been detected so far (n,).
        nees_measured, nees_measured_frames: sums of the 2-D position NEES
            ``d^T P_ne^-1 d`` of measured tracks, and their frames (n,).
        nees_all, nees_all_frames: the same over every track (n,).
        blind_frames: frames whose gimbal was not usable (mid pose change).
    """

    n: int
    frames: int = 0
    measured_window_frames: int = 0
    blind_frames: int = 0
    abs_n: FloatArray = field(init=False)
    abs_e: FloatArray = field(init=False)
    sq: FloatArray = field(init=False)
    held: FloatArray = field(init=False)
    detected: IntArray = field(init=False)
    unseen_frames: IntArray = field(init=False)
    longest_unseen_frames: IntArray = field(init=False)
    ever_detected: BoolArray = field(init=False)
    nees_measured: FloatArray = field(init=False)
    nees_measured_frames: IntArray = field(init=False)
    nees_all: FloatArray = field(init=False)
    nees_all_frames: IntArray = field(init=False)

    def __post_init__(self) -> None:
        self.abs_n = np.zeros(self.n)
        self.abs_e = np.zeros(self.n)
        self.sq = np.zeros(self.n)
        self.held = np.zeros(self.n)
        self.detected = np.zeros(self.n, dtype=np.int64)
        self.unseen_frames = np.zeros(self.n, dtype=np.int64)
        self.longest_unseen_frames = np.zeros(self.n, dtype=np.int64)
        self.ever_detected = np.zeros(self.n, dtype=bool)
        self.nees_measured = np.zeros(self.n)
        self.nees_measured_frames = np.zeros(self.n, dtype=np.int64)
        self.nees_all = np.zeros(self.n)
        self.nees_all_frames = np.zeros(self.n, dtype=np.int64)

    def add(self, est_ne: FloatArray, true_ne: FloatArray, detected: BoolArray,
            P_ne: FloatArray | None = None, usable: bool = True) -> None:
        """Add one frame.

        Args:
            est_ne, true_ne: estimated and true north/east (n, 2), metres.
            detected: detections (n,).
            P_ne: the tracks' north/east covariances (n, 2, 2), m^2, for the NEES sums (none
                added without them; a covariance that is not positive definite is left out).
            usable: the gimbal's usable flag (a frame not usable counts in ``blind_frames``).
        """
        self.accumulate(est_ne - true_ne, detected, P_ne)
        self.blind_frames += not usable
        self.frames += 1

    def accumulate(self, d: FloatArray, detected: BoolArray, P_ne: FloatArray | None = None,
                   any_detected: bool = True) -> None:
        """The per-target sums of one frame (what :meth:`add` adds but its frame counts), element by element.

        Args:
            d: estimate minus truth, north/east (..., n, 2), metres: the sums' own shape
                (:class:`StackedBuilders` keeps several records' sums in one (B, n) array).
            detected: detections (..., n).
            P_ne: as :meth:`add`'s, (..., n, 2, 2).
            any_detected: False only when ``detected`` is all False (unchecked): the sums it adds to are left alone.
        """
        a = np.abs(d)
        self.abs_n += a[..., 0]
        self.abs_e += a[..., 1]
        d2 = d * d  # (d ** 2's squares)
        sq = d2[..., 0] + d2[..., 1]
        self.sq += sq
        self.held += sq < HELD_RADIUS_M**2
        if any_detected:
            self.detected += detected
            advance_unseen(self.unseen_frames, detected)
            self.ever_detected |= detected
        else:
            self.unseen_frames += 1
        np.maximum(self.longest_unseen_frames, self.unseen_frames, out=self.longest_unseen_frames)
        if P_ne is not None:
            nees = position_nees(d, P_ne)
            ok = np.isfinite(nees)
            measured = ok & self.ever_detected & (self.unseen_frames <= self.measured_window_frames)
            self.nees_all += np.where(ok, nees, 0.0)
            self.nees_all_frames += ok
            # nothing measured: adding zeros changes no sum (one from +0.0 is never -0.0)
            if measured.any():
                self.nees_measured += np.where(measured, nees, 0.0)
                self.nees_measured_frames += measured


def position_nees(d_ne: FloatArray, P_ne: FloatArray) -> FloatArray:
    """The 2-D NEES ``d^T P^-1 d`` of position errors, batched (NaN where P is not positive definite).

    Args:
        d_ne: estimate minus truth, north/east (..., n, 2), metres.
        P_ne: the estimates' covariances (..., n, 2, 2), m^2.

    Returns:
        (..., n): the normalised estimation error squared of each row.
    """
    a, b, c = P_ne[..., 0, 0], 0.5 * (P_ne[..., 0, 1] + P_ne[..., 1, 0]), P_ne[..., 1, 1]
    det = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):  # (c dn) dn and (a de) de in one product, then:
        sq = np.diagonal(P_ne, axis1=-2, axis2=-1)[..., ::-1] * d_ne * d_ne
        nees = (sq[..., 0] - 2.0 * b * d_ne[..., 0] * d_ne[..., 1] + sq[..., 1]) / det
    return np.where((det > 0.0) & (a > 0.0), nees, math.nan)


# --------------------------------------------------------------------------- the record

@dataclass
class RunRecord:
    """One run, frame by frame: its running sums and, when kept, its per-frame arrays.

    The arrays have one row per frame added when the builder kept them (``kept``), and none
    otherwise (the sums alone score a run; memory stays flat however long it is).

    Attributes:
        ids: the known target ids (n,), in the order of every per-target axis.
        frame_period_s: the frame period Ts, seconds (times unseen are frames times Ts).
        sums: the running sums of the scored frames.
        kept: whether the per-frame arrays were kept.
        t_s: frame times (F,).
        x_est: track states ``[x_n, x_e, v_n, v_e, L]`` (F, n, 5).
        P_diag: track variances (F, n, 5).
        p_true_ne_m: true target north/east (F, n, 2).
        detected: target detected in a frame with a usable gimbal (F, n).
        usable: the gimbal's usable flag (F,).
        scored: whether the frame was scored (F,); an unscored frame lacks a track or truth of
            some target (NaN there) and is left out of the sums.
        uav_ned_m: the UAV's true position (F, 3) (NaN where not given).
        poi_ned_m: the gimbal's point of interest (F, 3) (NaN where not given).
        goal_ned_m: the path planner's goal (F, 3) (NaN where not given).
        dropped_detections: detection ids outside the known targets, dropped.
        skipped_frames: frames not scored because a known target had no track or no truth.
    """

    ids: IntArray
    frame_period_s: float
    sums: ErrorSums
    kept: bool
    t_s: FloatArray
    x_est: FloatArray
    P_diag: FloatArray
    p_true_ne_m: FloatArray
    detected: BoolArray
    usable: BoolArray
    scored: BoolArray
    uav_ned_m: FloatArray
    poi_ned_m: FloatArray
    goal_ned_m: FloatArray
    dropped_detections: int = 0
    skipped_frames: int = 0

    @property
    def frames(self) -> int:
        """Frames scored."""
        return self.sums.frames


class _IdIndex:
    """Maps ids to positions in the known ids, exactly; anything else is reported unknown."""

    def __init__(self, known: IntArray) -> None:
        self.known = known
        self._order = np.argsort(known, kind="stable")
        self._sorted = known[self._order]
        self._dense = bool(np.array_equal(known, np.arange(known.size)))  # ids 0..n-1, as simulated
        self._known_bytes = known.tobytes()

    def is_known_order(self, ids: IntArray) -> bool:
        """Whether ``ids`` (int64) are the known ids in their order (then no mapping is needed)."""
        return ids.shape == self.known.shape and ids.tobytes() == self._known_bytes

    def lookup(self, ids: ArrayLike) -> tuple[IntArray, BoolArray]:
        """``(index, ok)``: the positions in the known ids of the known ``ids``, and which are known."""
        a = np.asarray(ids, dtype=np.int64).reshape(-1)
        if self._dense:
            ok = (a >= 0) & (a < self.known.size)
            return a[ok], ok
        if self._sorted.size == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(a.size, dtype=bool)
        pos = np.minimum(np.searchsorted(self._sorted, a), self._sorted.size - 1)
        ok = self._sorted[pos] == a
        return self._order[pos[ok]], ok


class RecordBuilder:
    """Builds a :class:`RunRecord` frame by frame (the only way a record is made).

    Args:
        ids: the known target ids (n,): the scenario's targets, never ids read from the wire.
        frame_period_s: the frame period Ts, seconds.
        keep: keep the per-frame arrays (figures, the error budget, frame-by-frame checks).
    """

    def __init__(self, ids: ArrayLike, frame_period_s: float, keep: bool = False) -> None:
        self.ids = np.array(ids, dtype=np.int64).reshape(-1)
        if np.unique(self.ids).size != self.ids.size:
            raise ValueError(f"target ids must be unique, got {self.ids.tolist()}")
        self.frame_period_s = float(frame_period_s)
        self.keep = keep
        window = int(math.floor(MEASURED_WINDOW_S / self.frame_period_s + 1e-9)) if self.frame_period_s > 0 else 0
        self.sums = ErrorSums(self.ids.size, measured_window_frames=window)
        self.dropped_detections = 0
        self.skipped_frames = 0
        self._index = _IdIndex(self.ids)
        self._rows: dict[str, list[Any]] = {k: [] for k in _ARRAY_FIELDS}

    def _per_target(self, ids: ArrayLike, values: ArrayLike, width: tuple[int, ...]) -> tuple[FloatArray, bool]:
        """``values`` (m, *width) moved to the known ids (n, *width), NaN where absent; and whether none is."""
        a = np.asarray(ids, dtype=np.int64).reshape(-1)
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (a.size, *width):
            raise ValueError(f"expected values of shape {(a.size, *width)} for {a.size} ids, got {v.shape}")
        if self._index.is_known_order(a):
            return (v.copy() if self.keep else v), True
        idx, ok = self._index.lookup(a)
        out = np.full((self.ids.size, *width), math.nan)
        out[idx] = v[ok]
        present = np.zeros(self.ids.size, dtype=bool)
        present[idx] = True
        return out, bool(present.all())

    def add_frame(self, t_s: float, *, track_ids: ArrayLike, x: ArrayLike, target_ids: ArrayLike,
                  p_true_ne_m: ArrayLike, detection_ids: ArrayLike, usable: bool = True,
                  P: ArrayLike | None = None, uav_ned_m: ArrayLike | None = None,
                  poi_ned_m: ArrayLike | None = None, goal_ned_m: ArrayLike | None = None) -> bool:
        """Score one frame (and keep its arrays when the builder keeps them).

        Args:
            t_s: the frame's time, seconds.
            track_ids: the ids of the track states (m,).
            x: track states ``[x_n, x_e, v_n, v_e, L]`` (m, 5).
            target_ids: the ids of the true positions (k,).
            p_true_ne_m: true target north/east (k, 2), metres.
            detection_ids: the ids of the frame's detections; unknown ids (and -1) are dropped
                and counted.
            usable: the gimbal's usable flag; a detection counts only in a usable frame.
            P: track covariances (m, 5, 5), for the kept variances (NaN when not given).
            uav_ned_m, poi_ned_m, goal_ned_m: the UAV's true position, the point of interest
                and the goal (3,), NED, kept as given (NaN when not given).

        Returns:
            Whether the frame was scored: False (counted in ``skipped_frames``, kept with NaN
            for what is missing) when a known target has no track or no truth in it.
        """
        n = self.ids.size
        det_idx, det_ok = self._index.lookup(detection_ids)
        self.dropped_detections += int(det_ok.size - det_ok.sum())
        detected = np.zeros(n, dtype=bool)
        detected[det_idx] = bool(usable)
        x_k, have_tracks = self._per_target(track_ids, x, (5,))
        p_k, have_truth = self._per_target(target_ids, p_true_ne_m, (2,))
        scored = have_tracks and have_truth
        P_ne = None
        if P is not None and scored:
            P_ne, _ = self._per_target(track_ids, np.asarray(P, dtype=np.float64)[:, :2, :2], (2, 2))
        if scored:
            self.sums.add(x_k[:, :2], p_k, detected, P_ne, usable)
        else:
            self.skipped_frames += 1
        if self.keep:
            if P is None:
                var = np.full((n, 5), math.nan)
            else:
                var, _ = self._per_target(track_ids, np.diagonal(np.asarray(P, dtype=np.float64), axis1=1, axis2=2),
                                          (5,))
            r = self._rows
            r["t_s"].append(float(t_s))
            r["x_est"].append(x_k)
            r["P_diag"].append(var)
            r["p_true_ne_m"].append(p_k)
            r["detected"].append(detected)
            r["usable"].append(bool(usable))
            r["scored"].append(scored)
            for name, v in (("uav_ned_m", uav_ned_m), ("poi_ned_m", poi_ned_m), ("goal_ned_m", goal_ned_m)):
                r[name].append(np.full(3, math.nan) if v is None else np.array(v, dtype=np.float64))
        return scored

    def add_decoded(self, t_s: float, tracks: TrackArrays, targets: TargetTruth, detection_ids: ArrayLike,
                    usable: bool = True, uav_ned_m: ArrayLike | None = None, poi_ned_m: ArrayLike | None = None,
                    goal_ned_m: ArrayLike | None = None) -> bool:
        """:meth:`add_frame` from the cores' (or the wire readers') frame objects."""
        return self.add_frame(t_s, track_ids=tracks.ids, x=tracks.x, P=tracks.P, target_ids=targets.ids,
                              p_true_ne_m=targets.p_ne_m, detection_ids=detection_ids, usable=usable,
                              uav_ned_m=uav_ned_m, poi_ned_m=poi_ned_m, goal_ned_m=goal_ned_m)

    @property
    def frames(self) -> int:
        """Frames scored so far."""
        return self.sums.frames

    def record(self) -> RunRecord:
        """The record of the frames added so far (arrays copied; the builder may go on)."""
        n, r = self.ids.size, self._rows
        shapes = {"t_s": (), "x_est": (n, 5), "P_diag": (n, 5), "p_true_ne_m": (n, 2), "detected": (n,),
                  "usable": (), "scored": (), "uav_ned_m": (3,), "poi_ned_m": (3,), "goal_ned_m": (3,)}
        arrays: dict[str, Any] = {k: (np.array(r[k]) if r[k] else np.zeros((0, *shapes[k]))) for k in _ARRAY_FIELDS}
        for k in ("detected", "usable", "scored"):
            arrays[k] = arrays[k].astype(bool)
        return RunRecord(ids=self.ids.copy(), frame_period_s=self.frame_period_s, sums=_copy_sums(self.sums),
                         kept=self.keep, dropped_detections=self.dropped_detections,
                         skipped_frames=self.skipped_frames, **arrays)


class StackedBuilders:
    """Several :class:`RecordBuilder` of the same known ids, fed one frame at a time with their sums stacked.

    A team's run scores every aircraft's tracker and the team's estimate on the same frames;
    the builders' running sums are rows of one (B, n) array each, so a frame is added to all of
    them with one set of numpy calls.  Every sum is element by element: each builder's numbers
    are those of its own :meth:`RecordBuilder.add_decoded`.  A frame whose tracks or truth are
    not in the known ids' order, or builders that keep their per-frame arrays, go through each
    builder's own :meth:`RecordBuilder.add_decoded` (on the same sums).

    Args:
        builders: fresh builders (no frame added yet) of the same ids, frame period and ``keep``.

    Raises:
        ValueError: for builders that differ in those or already hold frames.
    """

    def __init__(self, builders: Sequence[RecordBuilder]) -> None:
        self.builders = list(builders)
        b0 = self.builders[0]
        for b in self.builders:
            if (not np.array_equal(b.ids, b0.ids) or b.frame_period_s != b0.frame_period_s or b.keep != b0.keep
                    or b.sums.frames != 0):
                raise ValueError("stacked builders must be fresh and share ids, frame period and keep")
        self.keep = b0.keep
        self._index = b0._index
        n, m = b0.ids.size, len(self.builders)
        self._sums = ErrorSums(n, measured_window_frames=b0.sums.measured_window_frames)
        for name in _SUM_ARRAYS:
            stacked = np.zeros((m, n), dtype=getattr(self._sums, name).dtype)
            setattr(self._sums, name, stacked)
            for i, b in enumerate(self.builders):
                setattr(b.sums, name, stacked[i])  # a view: the builder's own sums

    def add_decoded(self, t_s: float, tracks: Sequence[TrackArrays], targets: TargetTruth,
                    detection_ids: Sequence[ArrayLike], usable: Sequence[bool],
                    uav_ned_m: Sequence[ArrayLike | None], poi_ned_m: Sequence[ArrayLike | None],
                    goal_ned_m: Sequence[ArrayLike | None]) -> None:
        """Every builder's :meth:`RecordBuilder.add_decoded` of one frame (per builder, one entry of each sequence)."""
        known = self._index
        if self.keep or not known.is_known_order(targets.ids) or not all(known.is_known_order(tr.ids) for tr in tracks):
            for b, tr, ids, u, uav, poi, goal in zip(self.builders, tracks, detection_ids, usable, uav_ned_m,
                                                     poi_ned_m, goal_ned_m, strict=True):
                b.add_decoded(t_s, tr, targets, ids, u, uav, poi, goal)
            return
        detected = np.zeros((len(self.builders), known.known.size), dtype=bool)
        any_detected = False
        for i, (b, ids, u) in enumerate(zip(self.builders, detection_ids, usable, strict=True)):
            if np.size(ids) == 0:
                continue  # most frames: nothing detected, nothing dropped
            det_idx, det_ok = known.lookup(ids)
            b.dropped_detections += int(det_ok.size - np.count_nonzero(det_ok))
            detected[i, det_idx] = bool(u)
            any_detected = True
        x = np.array([tr.x for tr in tracks])  # np.stack's array (the same shapes), with less per-call cost
        P = np.array([tr.P for tr in tracks])
        self._sums.accumulate(x[:, :, :2] - np.asarray(targets.p_ne_m, dtype=np.float64), detected, P[:, :, :2, :2],
                              any_detected)
        for b, u in zip(self.builders, usable):
            b.sums.blind_frames += not u
            b.sums.frames += 1


_SUM_ARRAYS = ("abs_n", "abs_e", "sq", "held", "detected", "unseen_frames", "longest_unseen_frames",
               "ever_detected", "nees_measured", "nees_measured_frames", "nees_all", "nees_all_frames")


_ARRAY_FIELDS = ("t_s", "x_est", "P_diag", "p_true_ne_m", "detected", "usable", "scored", "uav_ned_m",
                 "poi_ned_m", "goal_ned_m")


def _copy_sums(s: ErrorSums) -> ErrorSums:
    c = ErrorSums(s.n, s.frames, s.measured_window_frames, s.blind_frames)
    for name in _SUM_ARRAYS:
        setattr(c, name, getattr(s, name).copy())
    return c


def record_from_arrays(ids: ArrayLike, est_ne_m: ArrayLike, true_ne_m: ArrayLike, detected: ArrayLike,
                       frame_period_s: float, keep: bool = False) -> RunRecord:
    """The record of per-frame arrays already aligned to ``ids`` (what an array holder has).

    Args:
        ids: target ids (n,), in the order of the arrays' second axis.
        est_ne_m, true_ne_m: estimated and true north/east (F, n, 2), metres.
        detected: detections with a usable gimbal (F, n).
        frame_period_s: the frame period Ts.
        keep: keep the per-frame arrays (the states hold only north/east, the rest NaN).

    Raises:
        ValueError: when the shapes do not agree.
    """
    ids_a = np.asarray(ids, dtype=np.int64).reshape(-1)
    est, true = np.asarray(est_ne_m, dtype=np.float64), np.asarray(true_ne_m, dtype=np.float64)
    det = np.asarray(detected, dtype=bool)
    if est.ndim != 3 or est.shape[2] != 2 or est.shape != true.shape:
        raise ValueError(f"est_ne_m and true_ne_m must have one shape (F, n, 2), got {est.shape}, {true.shape}")
    if det.shape != est.shape[:2] or ids_a.size != est.shape[1]:
        raise ValueError(f"detected must have shape {est.shape[:2]} and ids {est.shape[1]} entries, "
                         f"got {det.shape} and {ids_a.size}")
    b = RecordBuilder(ids_a, frame_period_s, keep=keep)
    x = np.full((ids_a.size, 5), math.nan)
    for f in range(est.shape[0]):
        x[:, :2] = est[f]
        b.add_frame(f * frame_period_s, track_ids=ids_a, x=x, target_ids=ids_a, p_true_ne_m=true[f],
                    detection_ids=ids_a[det[f]])
    return b.record()


# --------------------------------------------------------------------------- scores

class Scored(Protocol):
    """What the scores read: the known target ids and the running sums (a :class:`RunRecord`)."""

    @property
    def ids(self) -> IntArray:
        """The known target ids (n,), in the order of the sums' per-target arrays."""

    @property
    def sums(self) -> ErrorSums:
        """The running sums of the scored frames."""


def per_target(record: Scored) -> list[dict[str, Any]]:
    """Per target: ``id``, mean absolute error north and east, RMSE (m), frames detected."""
    s, f = record.sums, max(record.sums.frames, 1)
    return [
        {"id": int(i), "mean_abs_error_north_m": float(s.abs_n[k] / f),
         "mean_abs_error_east_m": float(s.abs_e[k] / f), "rmse_m": float(np.sqrt(s.sq[k] / f)),
         "frames_detected": int(s.detected[k])}
        for k, i in enumerate(record.ids)
    ]


def overall(record: Scored) -> dict[str, float]:
    """Over every target-frame: mean absolute error north and east and RMSE (m)."""
    s = record.sums
    f = max(s.frames, 1) * max(record.ids.size, 1)
    return {"mean_abs_error_north_m": float(s.abs_n.sum() / f),
            "mean_abs_error_east_m": float(s.abs_e.sum() / f),
            "rmse_m": float(np.sqrt(s.sq.sum() / f))}


def held_fraction(record: Scored) -> float:
    """The share of target-frames with a horizontal error under :data:`HELD_RADIUS_M`."""
    s = record.sums
    return float(s.held.sum() / max(s.frames * record.ids.size, 1))


def held_fraction_per_target(record: Scored) -> FloatArray:
    """Per target (n,): the share of frames with a horizontal error under :data:`HELD_RADIUS_M`."""
    return np.asarray(record.sums.held / max(record.sums.frames, 1), dtype=np.float64)


def longest_unseen_s(record: RunRecord) -> FloatArray:
    """Per target (n,): the longest stretch of frames without a detection, frames times Ts, seconds.

    A stretch may start at the first frame or end at the last one; a target never detected
    gives ``F * Ts``.
    """
    out = record.sums.longest_unseen_frames * record.frame_period_s
    return np.round(out, 9)  # frames x Ts, without the 47.800000000000004 of binary rounding


def result_rows(record: RunRecord, planner: str, run: int, seed: int) -> list[dict[str, Any]]:
    """One ``results.csv`` row per target (the columns of ``report.RESULT_COLUMNS``)."""
    held = held_fraction_per_target(record)
    unseen = longest_unseen_s(record)
    return [{"planner": planner, "run": int(run), "seed": int(seed), "target_id": pt["id"],
             "mean_abs_error_north_m": pt["mean_abs_error_north_m"],
             "mean_abs_error_east_m": pt["mean_abs_error_east_m"], "rmse_m": pt["rmse_m"],
             "frames_detected": pt["frames_detected"], "held_20m_fraction": float(held[k]),
             "longest_unseen_s": float(unseen[k])}
            for k, pt in enumerate(per_target(record))]


#: The oracles a run may be scored against (:mod:`uav_geoloc_sim.oracle`): every target detected
#: in every frame, and every target within the camera's slant range detected.
ORACLE_NAMES: tuple[str, ...] = ("every_frame", "in_range")


def run_row(record: RunRecord, planner: str, run: int, seed: int,
            oracles: Mapping[str, Scored] | None = None) -> dict[str, Any]:
    """One ``runs.csv`` row (the columns of ``report.RUN_COLUMNS``): a run's whole-run measures.

    Args:
        record: the run's record.
        planner, run, seed: copied into the row.
        oracles: the records of the run's oracles by name (:data:`ORACLE_NAMES`); the oracle
            columns are NaN for an oracle not given.

    Returns:
        The frames and blind frames (gimbal mid pose change), the NEES sums and their frames
        (measured tracks, every track), and each oracle's overall north / east error and
        held-under-20 m share.
    """
    s = record.sums
    row: dict[str, Any] = {
        "planner": planner, "run": int(run), "seed": int(seed), "frames": int(s.frames),
        "blind_frames": int(s.blind_frames),
        "nees_pos_measured_sum": float(s.nees_measured.sum()),
        "nees_pos_measured_frames": int(s.nees_measured_frames.sum()),
        "nees_pos_all_sum": float(s.nees_all.sum()), "nees_pos_all_frames": int(s.nees_all_frames.sum())}
    for name in ORACLE_NAMES:
        o = (oracles or {}).get(name)
        ov = overall(o) if o is not None else None
        row[f"{name}_north_m"] = ov["mean_abs_error_north_m"] if ov else math.nan
        row[f"{name}_east_m"] = ov["mean_abs_error_east_m"] if ov else math.nan
        row[f"{name}_held_20m_fraction"] = held_fraction(o) if o is not None else math.nan
    return row
