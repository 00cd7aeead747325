"""The error budget of recorded runs: where a planner's mean error comes from.

For every scored target-frame of records whose per-frame arrays were kept
(:class:`~uav_geoloc_sim.scoring.RecordBuilder` with ``keep=True``): was the target detected,
was it beyond the camera's reach from the aircraft, how long had it been unseen
(:func:`time_unseen_s`); and the shares of frames and of the summed horizontal error those
account for (:func:`error_budget`, :class:`ErrorBudget`).  ``diagnose`` prints it per planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from uav_geoloc_sim.scoring import FloatArray, RunRecord, advance_unseen

#: The error budget's "unseen for long": more than this many seconds since the last detection.
UNSEEN_LONG_S = 10.0


def time_unseen_s(detected: ArrayLike, frame_period_s: float) -> FloatArray:
    """Seconds since each target's last detection at every frame (since the start if none).

    Args:
        detected: detections per frame and target (F, n).
        frame_period_s: the frame period Ts.

    Returns:
        (F, n): the counts of :func:`~uav_geoloc_sim.scoring.advance_unseen` times Ts.

    Raises:
        ValueError: when ``detected`` is not two-dimensional.
    """
    det = np.asarray(detected, dtype=bool)
    if det.ndim != 2:
        raise ValueError(f"detected must have shape (frames, targets), got {det.shape}")
    out = np.zeros(det.shape, dtype=np.int64)
    unseen = np.zeros(det.shape[1], dtype=np.int64)
    for f in range(det.shape[0]):
        advance_unseen(unseen, det[f])
        out[f] = unseen
    return np.asarray(out * frame_period_s, dtype=np.float64)


@dataclass(frozen=True)
class ErrorBudget:
    """Shares of target-frames and of the summed horizontal error, over runs.

    Attributes:
        mean_error_m: mean horizontal error.
        detected_frames: share of target-frames with a detection.
        out_of_reach_frames, out_of_reach_error: share of frames (and of the error) in which the
            target was beyond the camera's reach from the UAV.
        unseen_long_frames, unseen_long_error: the same for targets unseen for more than
            :data:`UNSEEN_LONG_S`.
        median_error_detected_m: median error in the frames with a detection (the noise floor).
        longest_unseen_s: mean over targets of the longest time unseen in a run.
        never_seen_targets: share of targets never detected in a whole run.
    """

    mean_error_m: float
    detected_frames: float
    out_of_reach_frames: float
    out_of_reach_error: float
    unseen_long_frames: float
    unseen_long_error: float
    median_error_detected_m: float
    longest_unseen_s: float
    never_seen_targets: float


def error_budget(records: list[RunRecord], reach_m: float, frame_period_s: float,
                 aircraft_ne_m: list[FloatArray] | None = None) -> ErrorBudget:
    """The :class:`ErrorBudget` of the scored frames of records whose per-frame arrays were kept.

    Args:
        records: the runs (built with ``keep=True``).
        reach_m: the camera's horizontal reach from the UAV, metres.
        frame_period_s: the frame period Ts.
        aircraft_ne_m: for a team, per record every aircraft's true north/east, (F, m, 2): a
            target is out of reach when it is beyond the reach of every aircraft (None: the
            record's own UAV).

    Raises:
        ValueError: when a record has no per-frame arrays or there is no frame at all.
    """
    if any(not r.kept for r in records):
        raise ValueError("the error budget needs records built with keep=True")
    err, det, out, long_, longest, never = [], [], [], [], [], []
    for i, h in enumerate(records):
        s = h.scored
        e = np.linalg.norm(h.x_est[s, :, :2] - h.p_true_ne_m[s], axis=2)
        if aircraft_ne_m is None:
            d = np.linalg.norm(h.p_true_ne_m[s] - h.uav_ned_m[s, None, :2], axis=2)
        else:  # (F, n, m) distances to every aircraft; the nearest counts
            a = np.asarray(aircraft_ne_m[i], dtype=float)[s]
            d = np.linalg.norm(h.p_true_ne_m[s][:, :, None, :] - a[:, None, :, :], axis=3).min(axis=2)
        unseen = time_unseen_s(h.detected[s], frame_period_s)
        err.append(e.ravel())
        det.append(h.detected[s].ravel())
        out.append((d > reach_m).ravel())
        long_.append((unseen > UNSEEN_LONG_S).ravel())
        longest.append(unseen.max(axis=0) if unseen.shape[0] else np.zeros(0))
        never.append(~h.detected[s].any(axis=0))
    E, D, O, U = (np.concatenate(a) if a else np.zeros(0) for a in (err, det, out, long_))
    if E.size == 0:
        raise ValueError("the error budget needs at least one frame")
    D, O, U = D.astype(bool), O.astype(bool), U.astype(bool)
    total = max(float(E.sum()), 1e-12)
    return ErrorBudget(
        mean_error_m=float(E.mean()),
        detected_frames=float(D.mean()),
        out_of_reach_frames=float(O.mean()),
        out_of_reach_error=float(E[O].sum() / total),
        unseen_long_frames=float(U.mean()),
        unseen_long_error=float(E[U].sum() / total),
        median_error_detected_m=float(np.median(E[D])) if D.any() else math.nan,
        longest_unseen_s=float(np.concatenate(longest).mean()),
        never_seen_targets=float(np.concatenate(never).mean()),
    )
