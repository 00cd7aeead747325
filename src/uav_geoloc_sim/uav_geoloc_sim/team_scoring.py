"""A team's frame as it is scored: the team's estimate of each target, detected by any usable camera.

The in-process team run (:mod:`uav_geoloc_sim.pipeline`), the graph's evaluation and the bag
analyser score a team's frame with :func:`team_frame`, then add it to a
:class:`~uav_geoloc_sim.scoring.RecordBuilder` as one aircraft's.  Pure numpy, no ROS.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.states import TrackArrays

IntArray = NDArray[np.int64]


def team_estimate(tracks: Sequence[TrackArrays]) -> TrackArrays:
    """The team's estimate of each target: the track of the aircraft most certain of it.

    Every aircraft's tracker holds the same cued ids in the same order; per target the track
    with the smallest horizontal covariance trace is taken (what an operator reading every
    aircraft would report).
    """
    if len(tracks) == 1:
        return tracks[0]
    P = np.array([tr.P for tr in tracks])  # (m, n, 5, 5); np.stack's array (the same shapes), with less per-call cost
    best = np.argmin(P[:, :, 0, 0] + P[:, :, 1, 1], axis=0)
    cols = np.arange(best.shape[0])
    x = np.array([tr.x for tr in tracks])[best, cols]
    seen = np.array([tr.last_seen_s for tr in tracks]).max(axis=0)
    t0 = tracks[0]
    return TrackArrays(t0.t_s, t0.ids.copy(), x, P[best, cols], seen)


def team_frame(tracks: Sequence[TrackArrays], detection_ids: Sequence[ArrayLike],
               usable: Sequence[bool] | None = None) -> tuple[TrackArrays, IntArray, bool]:
    """One frame of a team as it is scored: the team's estimate, detected by any usable camera.

    The in-process team run, the graph's evaluation and the bag analyser score a team's frame
    with this, then add it to a :class:`RecordBuilder` as one aircraft's.

    Args:
        tracks: every aircraft's tracks of the frame (the same ids in the same order).
        detection_ids: every aircraft's detection ids of the frame.
        usable: every aircraft's gimbal usable flag (None: every gimbal usable, for detections
            that are reported only in usable frames).

    Returns:
        ``(estimate, ids, any_usable)``: :func:`team_estimate` of ``tracks``, the sorted union
        (int64) of the detection ids of the aircraft whose gimbal is usable, and whether any is.
    """
    flags = [True] * len(detection_ids) if usable is None else [bool(u) for u in usable]
    seen = [np.asarray(d, dtype=np.int64).reshape(-1) for d, ok in zip(detection_ids, flags, strict=True) if ok]
    any_ids = any(d.size for d in seen)
    # np.unique's sorted ids, by a set (a few ids: numpy's per-call cost is what counts)
    ids = np.array(sorted(set(np.concatenate(seen).tolist())), dtype=np.int64) if any_ids else np.zeros(0, dtype=np.int64)
    return team_estimate(tracks), ids, bool(seen)
